from __future__ import annotations

import numpy as np
import pytest

from stelaevis._core.neighbours import best_fit_planes, radius_neighbours, tangent_frame


def _sheet(n=120, spacing=0.5, fn=lambda x, y: 0 * x):
    x, y = np.meshgrid(np.arange(n) * spacing, np.arange(n) * spacing)
    x, y = x.ravel() - x.mean(), y.ravel() - y.mean()
    return np.c_[x, y, fn(x, y)]


def test_tilted_plane_normal_is_exact():
    th = 0.4
    V = _sheet()
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    V = V @ R.T
    n_true = R @ [0, 0, 1.0]
    N = np.tile(n_true, (len(V), 1))
    for exact in (False, True):
        P = best_fit_planes(V, 5.0, N, exact=exact)
        assert np.abs(P.normal - n_true).max() < 1e-8
        assert P.planarity.max() < 1e-10
        assert not P.degenerate.any()
        # right-handed frame
        assert np.allclose(np.cross(P.t1, P.t2), P.normal)


def test_blended_planes_match_exact_on_a_curved_surface():
    V = _sheet(200, 0.5, lambda x, y: 3 * np.sin(x / 8))
    g = 3 / 8 * np.cos(V[:, 0] / 8)
    N = np.c_[-g, np.zeros(len(V)), np.ones(len(V))]
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    sel = np.arange(0, len(V), 37)
    fast = best_fit_planes(V, 5.0, N)
    exact = best_fit_planes(V, 5.0, N, exact=True, query_points=V[sel], query_normals=N[sel])
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fast.normal[sel], exact.normal),
                                       -1, 1)))
    assert np.median(ang) < 0.5
    assert ang.max() < 3.0


def test_thin_plate_keeps_the_opposite_face_out():
    # two parallel sheets 1 mm apart with opposite normals: a 5 mm ball sees both
    top = _sheet(60, 0.5, lambda x, y: 0.3 * x)
    bottom = top - [0, 0, 1.0]
    V = np.vstack([top, bottom])
    n = np.array([-0.3, 0, 1.0]) / np.sqrt(1.09)
    N = np.vstack([np.tile(n, (len(top), 1)), np.tile(-n, (len(bottom), 1))])
    P = best_fit_planes(V, 5.0, N, exact=True)
    assert np.abs(P.normal[: len(top)] - n).max() < 1e-6
    assert np.abs(P.normal[len(top):] + n).max() < 1e-6


def test_isolated_points_are_degenerate():
    V = np.array([[0.0, 0, 0], [100, 0, 0], [0, 100, 0]])
    N = np.tile([0, 0, 1.0], (3, 1))
    P = best_fit_planes(V, 1.0, N, exact=True)
    assert P.degenerate.all()
    assert np.allclose(P.normal, N)


def test_radius_neighbours_includes_self_and_distances():
    V = _sheet(10, 1.0)
    A = radius_neighbours(V, 1.01)
    row = A.getrow(55)
    assert 55 in row.indices
    assert sorted(row.indices) == sorted([55, 54, 56, 45, 65])
    assert row.data.max() == pytest.approx(1.0)


def test_tangent_frame_orthonormal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(100, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_frame(n)
    # unit vectors, ~6 operations: |t1·n| <= 6 eps = 7e-16; 1e-12
    assert np.allclose(np.einsum("ij,ij->i", t1, n), 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(t1, axis=1), 1)
    assert np.allclose(np.cross(t1, t2), n)


# ------------------------------------------------------------------------------------------
# the compiled kernels (stelaevis._core._plane_kernels) behind best_fit_planes
# ------------------------------------------------------------------------------------------
#
# Tolerance against the numpy implementation they replaced (neighbours._best_fit_planes_numpy):
# the cells, the balls and the blend are the same; only the order in which a ball's cell
# moments are summed differs (k-d tree traversal vs grid order) and the 3×3 eigensolver
# (Jacobi vs LAPACK). A sum of n terms in another order differs by at most (n − 1)·ε·Σ|terms|;
# the covariance is S2/W − m mᵀ with S2 the second moments about the origin, so each entry moves
# by δ ≤ 2n·ε·(|x|² + r²)_max, and the normal by δθ ≤ √2·δ / (λ1 − λ0) (Davis–Kahan). On the
# meshes below (|x| ≤ 60 mm, r ≤ 6 mm, n ≤ 500 cells, λ1 − λ0 ≥ 0.5 mm²) that is < 2e-9 rad;
# the typical error is √n smaller, so 1e-9 rad is a safe, still tight, test.
# Two decisions of the blend are discontinuous, and rounding decides them when the input sits
# exactly on the edge: the 4th and 5th nearest sites at the same distance (the k-d tree breaks
# the tie by its traversal, the kernel by grid block and index) and a site normal exactly
# perpendicular to the vertex normal (dot ±1e-17: facing or not). Both happen on the exact
# lattices of the synthetic meshes (not on scans), so the comparison meshes get a small random
# in-plane jitter of the vertices (flat faces stay flat).

TOL_RAD = 1e-9


def _mesh(kind):
    from stelaevis import synthetic as syn
    from stelaevis._core.meshutil import triangles

    if kind == "flat":
        m = syn.plane(40.0, spacing=0.5)
    elif kind == "curved":
        m = syn.height_field(lambda x, y: 3 * np.sin(x / 6) * np.cos(y / 9), size=50.0,
                             spacing=0.5)
    elif kind == "thin_plate":
        m = syn.slab(syn.plane(40.0, spacing=0.5), 2.0)
    elif kind == "holes":
        m = syn.punch_holes(syn.height_field(lambda x, y: 0.05 * x * y / 10, size=40.0,
                                             spacing=0.5), [(3.0, 2.0), (-8.0, -6.0)], 4.0)
    elif kind == "noisy":
        m = syn.height_field(lambda x, y: 2 * np.sin(x / 5), size=40.0, spacing=0.5,
                             noise=0.1, seed=2)
    elif kind == "sphere":
        m = syn.sphere(R=20.0, spacing=0.5)
    return triangles(m)


def _angle(a, b):
    """Angle between unit rows (rad), accurate for tiny angles."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


@pytest.mark.parametrize("kind", ["flat", "curved", "thin_plate", "holes", "noisy", "sphere"])
@pytest.mark.parametrize("exact", [False, True])
def test_compiled_planes_equal_the_numpy_implementation(kind, exact):
    from stelaevis._core import meshutil
    from stelaevis._core.neighbours import _best_fit_planes_numpy, mesh_best_fit_planes

    V, F = _mesh(kind)
    if kind != "sphere":
        V = V + np.c_[np.random.default_rng(5).uniform(-0.05, 0.05, (len(V), 2)), 0 * V[:, 0]]
    r = 5.0
    vn, va = meshutil.vertex_normals_and_areas(V, F)
    new = mesh_best_fit_planes(V, F, r, exact=exact)
    old = _best_fit_planes_numpy(V, r, vn, weights=va, exact=exact)
    assert _angle(new.normal, old.normal).max() < TOL_RAD
    assert np.abs(new.center - old.center).max() < 1e-9
    assert np.abs(new.planarity - old.planarity).max() < 1e-9
    assert np.allclose(new.support, old.support, rtol=1e-12, atol=1e-9)
    assert np.array_equal(new.degenerate, old.degenerate)
    assert np.allclose(np.cross(new.t1, new.t2), new.normal, atol=1e-12)
    assert np.abs(np.einsum("ij,ij->i", new.t1, new.normal)).max() < 1e-12


def test_mesh_normals_and_areas_identical_to_meshutil():
    from stelaevis._core import _plane_kernels as pk
    from stelaevis._core import meshutil

    for kind in ("holes", "sphere", "thin_plate"):
        V, F = _mesh(kind)
        vn, va = pk.normals_and_areas(V, F)
        vn0, va0 = meshutil.vertex_normals_and_areas(V, F)
        assert np.array_equal(vn, vn0) and np.array_equal(va, va0)


def test_compiled_frame_identical_to_tangent_frame():
    V, F = _mesh("sphere")
    from stelaevis._core.neighbours import mesh_best_fit_planes

    P = mesh_best_fit_planes(V, F, 4.0)
    t1, t2 = tangent_frame(P.normal)
    assert np.array_equal(P.t1, t1) and np.array_equal(P.t2, t2)


def test_random_plane_any_orientation_gives_its_exact_normal():
    # scattered (not gridded) points of one plane in a random orientation, both modes
    rng = np.random.default_rng(4)
    uv = rng.uniform(-20, 20, size=(20000, 2))
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    t1, t2 = tangent_frame(n[None])
    V = 7.0 + uv[:, :1] * t1 + uv[:, 1:] * t2
    N = np.tile(n, (len(V), 1))
    for exact in (False, True):
        P = best_fit_planes(V, 3.0, N, exact=exact)
        # a planar set: λ0 = 0 up to rounding of the covariance, ε·|x|²/λ1 ~ 1e-14
        assert _angle(P.normal, N).max() < 1e-9
        assert P.planarity.max() < 1e-12


def test_sphere_normals_are_radial_within_the_derived_bound():
    """Sphere of radius R, ball radius r, cells of c = r/6.

    Exact mode: every vertex within r − √3c of P is in the ball (its cell's centroid is within
    the cell diagonal √3c of it) and none beyond r + √3c, so the fitted set is the symmetric cap
    of radius r − √3c (normal radial by symmetry) plus any part of the annulus of width 2√3c.
    The worst part, a half annulus, tilts the plane by C_tz / C_tt with
    C_tz ≈ 2·r²·(r²/4R)·2√3c / (πr²) and C_tt ≈ r²/4: θ ≤ (4√3/π)·c/R (first order in r/R).
    Default mode: the normal is a normalised positive blend of the normals of the 4 nearest
    sites S_k, so its angle to P's radial direction is at most max_k [∠(radial S_k, radial P)
    + the site's own bound, the same (4√3/π)·c/R]; the S_k are recomputed here (area-weighted
    centroids of the r/3 cells split by normal direction)."""
    from scipy.spatial import cKDTree

    from stelaevis._core import meshutil
    from stelaevis._core.neighbours import mesh_best_fit_planes

    R, r = 20.0, 4.0
    c = r / 6
    V, F = _mesh("sphere")
    radial = V / np.linalg.norm(V, axis=1, keepdims=True)
    bound_site = 4 * np.sqrt(3) / np.pi * c / R
    P = mesh_best_fit_planes(V, F, r, exact=True)
    ang = _angle(P.normal, radial)
    assert ang.max() < bound_site
    # the sites, as §0.3's blend defines them
    vn, va = meshutil.vertex_normals_and_areas(V, F)
    origin = np.round(V.mean(axis=0) / r) * r
    g = r / 3
    kv = np.floor((V - origin) / g).astype(np.int64)
    ax = np.argmax(np.abs(vn), axis=1)
    b = ax * 2 + (vn[np.arange(len(vn)), ax] > 0)
    _, inv = np.unique(np.c_[kv, b], axis=0, return_inverse=True)
    inv = inv.ravel()
    W = np.bincount(inv, weights=va)
    S = np.stack([np.bincount(inv, weights=va * (V[:, k] - origin[k])) for k in range(3)], 1)
    S = S / W[:, None] + origin
    _, idx = cKDTree(S).query(V, k=4)
    rs = S[idx] / np.linalg.norm(S[idx], axis=2, keepdims=True)
    spread = np.arccos(np.clip(np.einsum("qkj,qj->qk", rs, radial), -1, 1)).max(axis=1)
    P = mesh_best_fit_planes(V, F, r)
    ang = _angle(P.normal, radial)
    assert (ang < spread + bound_site).all()
    assert np.median(ang) < 0.1 * r / R          # measured 0.008 r/R: far inside the bound


def test_thin_plate_two_faces_2mm_apart_keep_the_opposite_face_out():
    # a closed slab 2 mm thick, r = 5 mm: every ball holds both faces; the cells of the other
    # face (and of the sides) face away and must stay out: the flat faces' planes are exact
    V, F = _mesh("thin_plate")
    from stelaevis._core.neighbours import mesh_best_fit_planes

    r = 5.0
    top = V[:, 2] > -1.0
    inner = (np.abs(V[:, 0]) < 20 - r - 1) & (np.abs(V[:, 1]) < 20 - r - 1)
    for exact in (False, True):
        P = mesh_best_fit_planes(V, F, r, exact=exact)
        assert _angle(P.normal[top & inner], np.array([[0, 0, 1.0]])).max() < 1e-9
        assert _angle(P.normal[~top & inner], np.array([[0, 0, -1.0]])).max() < 1e-9
        # the centroid stays on the face: no pull towards the other one
        assert np.abs(P.center[top & inner, 2] - 0.0).max() < 1e-9
        assert np.abs(P.center[~top & inner, 2] + 2.0).max() < 1e-9


def test_results_do_not_depend_on_the_thread_count():
    import numba

    from stelaevis._core.neighbours import mesh_best_fit_planes

    V, F = _mesh("noisy")
    before = numba.get_num_threads()
    out = []
    try:
        for threads in sorted({1, before, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            for exact in (False, True):
                P = mesh_best_fit_planes(V, F, 4.0, exact=exact)
                out.append((exact, P))
    finally:
        numba.set_num_threads(before)
    for exact in (False, True):
        runs = [p for e, p in out if e == exact]
        for p in runs[1:]:
            for f in ("normal", "t1", "t2", "center", "planarity", "support", "degenerate"):
                assert np.array_equal(getattr(p, f), getattr(runs[0], f)), f


def test_vertex_order_does_not_matter():
    # the cell sums run in vertex order: a permutation changes only their rounding
    from stelaevis._core.neighbours import mesh_best_fit_planes

    V, F = _mesh("curved")
    V = V + np.c_[np.random.default_rng(5).uniform(-0.05, 0.05, (len(V), 2)), 0 * V[:, 0]]
    perm = np.random.default_rng(1).permutation(len(V))
    inv = np.argsort(perm)
    a = mesh_best_fit_planes(V, F, 5.0)
    b = mesh_best_fit_planes(V[perm], inv[F], 5.0)
    assert _angle(a.normal[perm], b.normal).max() < TOL_RAD
    assert np.abs(a.support[perm] - b.support).max() < 1e-9


def test_query_points_equal_the_vertices_planes_and_far_points_use_the_fallback():
    from stelaevis._core import meshutil
    from stelaevis._core.neighbours import _best_fit_planes_numpy

    V, F = _mesh("holes")
    vn, va = meshutil.vertex_normals_and_areas(V, F)
    sel = np.arange(0, len(V), 7)
    full = best_fit_planes(V, 5.0, vn, weights=va)
    at = best_fit_planes(V, 5.0, vn, weights=va, query_points=V[sel], query_normals=vn[sel])
    for f in ("normal", "center", "planarity", "support"):
        assert np.array_equal(getattr(at, f), getattr(full, f)[sel]), f
    # points off the surface (above it, in the holes): no site in their voxel, or the 4th
    # nearest beyond the grid block -> the k-d tree answers; same as the numpy code
    rng = np.random.default_rng(6)
    V = V + np.c_[rng.uniform(-0.05, 0.05, (len(V), 2)), 0 * V[:, 0]]
    vn, va = meshutil.vertex_normals_and_areas(V, F)
    Q = np.vstack([V[sel[:50]] + [0, 0, 1.5], V[sel[50:100]] + [0, 0, 3.0],
                   [[3.0, 2.0, 0.2], [-8.0, -6.0, 0.0]]])
    QN = np.tile([0, 0, 1.0], (len(Q), 1))
    a = best_fit_planes(V, 5.0, vn, weights=va, query_points=Q, query_normals=QN)
    b = _best_fit_planes_numpy(V, 5.0, vn, weights=va, query_points=Q, query_normals=QN)
    assert _angle(a.normal, b.normal).max() < TOL_RAD
    assert np.abs(a.support - b.support).max() < 1e-9
    assert np.array_equal(a.degenerate, b.degenerate)
    # far from the surface no site is within r: no support (the numpy code blended sites
    # 300 mm away), the point keeps its normal
    Qf = [[300.0, 0, 0], [0, -90, 40], [1e30, 0, 0]]     # 1e30: beyond any int64 voxel index
    QNf = [[0, 0, 1.0], [0, 1.0, 0], [0, 0, 1.0]]
    for exact in (False, True):
        far = best_fit_planes(V, 5.0, vn, weights=va, query_points=Qf, query_normals=QNf,
                              exact=exact)
        assert far.degenerate.all() and (far.support == 0).all()
        assert np.array_equal(far.normal, QNf)
    far = best_fit_planes(V, 5.0, vn, weights=va, query_points=Qf, query_normals=QNf)
    assert np.array_equal(far.center, Qf)          # blend: the point itself, no support


def test_too_little_support_is_degenerate_in_both_modes():
    # a sheet plus isolated points: 3 far apart, one group of 4 and one of 5 vertices within
    # r of each other (min_support = 5 counts vertices in the ball). The blend takes sites
    # within r only: the numpy code blended the sheet's sites, 93 mm away, into the isolated
    # points (support 7-9, not degenerate) and those of the group of 4 into the group of 5
    # (support 4.9993: degenerate)
    V = _sheet(30, 0.5)
    far = np.array([[100.0, 0, 0], [0, 100.0, 0], [-100.0, -100.0, 0]])
    four = np.array([[200.0, 0, 0], [200.2, 0, 0], [200, 0.2, 0], [200.2, 0.2, 0]])
    five = np.vstack([four + [0, 200.0, 0], [[200.1, 200.1, 0]]])
    V = np.vstack([V, far, four, five])
    N = np.tile([0, 0, 1.0], (len(V), 1))
    ns = 30 * 30
    for exact in (False, True):
        P = best_fit_planes(V, 1.0, N, exact=exact)
        assert not P.degenerate[:ns].any()
        assert P.degenerate[ns:ns + 7].all()            # the far ones and the group of 4
        assert np.array_equal(P.support[ns:], [1, 1, 1, 4, 4, 4, 4, 5, 5, 5, 5, 5])
        assert not P.degenerate[ns + 7:].any()           # the group of 5
        assert np.array_equal(P.normal[P.degenerate], N[P.degenerate])


def test_jacobi_eigensolver_against_lapack():
    from stelaevis._core import _plane_kernels as pk

    rng = np.random.default_rng(7)
    E = np.empty((3, 3))
    for trial in range(2000):
        M = rng.normal(size=(3, 3))
        A = M @ M.T * 10.0 ** rng.uniform(-6, 6)
        if trial % 4 == 0:             # near-planar: one tiny eigenvalue, as on smooth surfaces
            A = A + (A[0, 0] * 1e-8 - np.linalg.eigvalsh(A)[0]) * np.eye(3)
        w, v = np.linalg.eigh(A)
        lam = pk.eigh3(A.copy(), E)
        scale = np.abs(w).max()
        assert np.allclose(lam, w, rtol=0, atol=1e-13 * scale)
        gap = w[1] - w[0]
        if gap > 1e-6 * scale:       # backward stable: angle ≤ c·ε·‖A‖ / gap
            err = np.linalg.norm(np.cross(E[:, 0], v[:, 0]))
            assert err < 1e-13 * scale / gap
        assert np.allclose(E.T @ E, np.eye(3), atol=1e-13)


def test_cell_keys_are_numbered_like_np_unique():
    from stelaevis._core import _plane_kernels as pk

    rng = np.random.default_rng(3)
    key = rng.integers(0, 5000, size=100_000) * 7919 % 1_000_003
    ids, uniq, rep = pk.first_ids(key)
    assert np.array_equal(uniq[ids], key)
    assert np.array_equal(np.sort(uniq), np.unique(key))
    _, first = np.unique(key, return_index=True)
    assert np.array_equal(np.sort(rep), np.sort(first))     # numbered by first appearance
    assert np.array_equal(rep, np.sort(rep))


def test_extent_too_large_for_the_cell_keys_is_refused():
    from stelaevis._core.errors import InvalidParameterError

    V = np.array([[0.0, 0, 0], [1e7, 1e7, 1e7]])
    with pytest.raises(InvalidParameterError, match="64-bit"):
        best_fit_planes(V, 1e-3, np.tile([0, 0, 1.0], (2, 1)))


@pytest.mark.parametrize("kind", ["holes", "sphere", "thin_plate", "block", "open_scan"])
def test_one_compiled_call_equals_the_kernels_one_by_one(kind):
    """mesh_best_fit_planes' default path (pk.mesh_planes: the kernels and their glue in one
    GIL-free call) gives the planes of best_fit_planes on the same normals and areas (the
    kernels called one by one from Python) bit for bit: the same kernels on the same numbers.
    Also with ``on_kernel`` (called, and numba's thread count put back after the call)."""
    import numba

    from stelaevis import synthetic as syn
    from stelaevis._core import _plane_kernels as pk
    from stelaevis._core.meshutil import triangles
    from stelaevis._core.neighbours import best_fit_planes, mesh_best_fit_planes

    if kind == "block":
        V, F = triangles(syn.carved_block((40.0, 30.0), 0.5, 10.0, groove_width=2.0, seed=1))
    elif kind == "open_scan":
        block = syn.carved_block((40.0, 30.0), 0.5, 10.0, groove_width=2.0, seed=1)
        V, F = triangles(syn.open_scan(block, holes=np.array([[5.0, 4.0], [-8.0, -6.0]]),
                                       hole_radius=np.array([3.0, 4.0]), cut=5.0))
    else:
        V, F = _mesh(kind)
    vn, va = pk.normals_and_areas(np.ascontiguousarray(V, dtype=np.float64),
                                  np.ascontiguousarray(F, dtype=np.int64))
    before = numba.get_num_threads()
    calls = []

    def entered():
        calls.append(numba.get_num_threads())

    for r in (2.0, 5.0):
        calls.clear()
        one = mesh_best_fit_planes(V, F, r, on_kernel=entered)
        assert numba.get_num_threads() == before
        assert calls == [max(1, before - 1)]
        ref = best_fit_planes(V, r, vn, weights=va)
        plain = mesh_best_fit_planes(V, F, r)
        for f in ("normal", "t1", "t2", "center", "planarity", "support", "degenerate"):
            assert np.array_equal(getattr(one, f), getattr(ref, f)), (kind, r, f)
            assert np.array_equal(getattr(plain, f), getattr(ref, f)), (kind, r, f)


def test_one_compiled_call_sends_sparse_points_to_the_kd_tree():
    """A vertex alone far from the rest (its 4th nearest site may lie beyond the searched
    block) is answered by the k-d tree after the compiled call, as in best_fit_planes."""
    from stelaevis._core import _plane_kernels as pk
    from stelaevis._core.neighbours import best_fit_planes, mesh_best_fit_planes

    V, F = _mesh("flat")
    far = len(V)
    V = np.r_[V, [[0.0, 0.0, 9.0], [0.5, 0.0, 9.0], [0.0, 0.5, 9.0]]]   # a speck 9 mm above
    F = np.r_[F, [[far, far + 1, far + 2]]]
    vn, va = pk.normals_and_areas(V, np.ascontiguousarray(F, dtype=np.int64))
    one = mesh_best_fit_planes(V, F, 5.0)
    ref = best_fit_planes(V, 5.0, vn, weights=va)
    for f in ("normal", "t1", "t2", "center", "planarity", "support", "degenerate"):
        assert np.array_equal(getattr(one, f), getattr(ref, f)), f
    assert one.degenerate[far:].all()
