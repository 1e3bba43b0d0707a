"""The compiled kernels of the relief smoothing against their numpy/scipy definitions (issue 14).

:mod:`stelaevis.relief._kernels` replaced ``np.bincount`` splats, ``scipy.ndimage.gaussian_filter``
and ``einsum`` read-backs, computing only the voxels the read-back uses on a grid with a one-voxel
margin. Each is checked here against the plain definition on a padded grid (the former code), at
float32 rounding: the grid values are float32 (relative 6e-8 per operation), so 1e-6 of the
largest value bounds the difference of sums of a few hundred terms.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from stelaevis.relief import smoothing
from stelaevis.relief.smoothing import TRUNCATE, Grid, smooth_normals

#: float32 grids: relative rounding 6e-8 per operation, a few hundred operations per value
RTOL = 1e-6


def _reference_sums(V, X, sigma, pad_voxels):
    """Gaussian sums by the plain definition: bincount splat, ndimage filter, einsum read-back.

    The voxel size and kernel are the ones :class:`Grid` uses; the grid has ``pad_voxels`` of
    margin (the former code: the kernel's reach).
    """
    h = Grid(V, sigma, 12_000_000).h
    lo, hi = V.min(axis=0), V.max(axis=0)
    shape = tuple(int(s) for s in np.floor((hi - lo) / h).astype(np.int64) + 2 + 2 * pad_voxels)
    origin = lo - pad_voxels * h
    sg = np.sqrt(max(sigma ** 2 - h ** 2 / 3.0, (0.25 * sigma) ** 2)) / h
    P = (V - origin) / h
    i0 = np.floor(P).astype(np.int64)
    f = P - i0
    flat, ws = [], []
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                idx = np.ravel_multi_index((i0[:, 0] + a, i0[:, 1] + b, i0[:, 2] + c), shape)
                flat.append(idx)
                ws.append((f[:, 0] if a else 1 - f[:, 0]) * (f[:, 1] if b else 1 - f[:, 1])
                          * (f[:, 2] if c else 1 - f[:, 2]))
    flat, ws = np.stack(flat, axis=1), np.stack(ws, axis=1)
    out = np.zeros_like(X)
    for k in range(X.shape[1]):
        g = np.bincount(flat.ravel(), weights=(X[:, k][:, None] * ws).ravel(),
                        minlength=int(np.prod(shape)))
        g = ndimage.gaussian_filter(g.reshape(shape).astype(np.float32), sg,
                                    truncate=TRUNCATE, mode="constant").ravel()
        out[:, k] = np.einsum("ij,ij->i", g[flat], ws)
    return out


def _shell(n=20_000, seed=0):
    """Points on a curved, wavy sheet (a bent stela face) with unit-ish vectors."""
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(-60, 60, n), rng.uniform(-90, 90, n)
    z = -v ** 2 / 400.0 + 0.8 * np.sin(u / 7.0)
    V = np.column_stack([u, v, z])
    X = rng.normal(size=(n, 3)) + [0.0, 0.0, 3.0]
    return V, X


@pytest.mark.parametrize("sigma", [2.0, 6.0, 15.0])
def test_grid_sums_equal_the_plain_definition_on_a_padded_grid(sigma):
    """Margin of one voxel and compiled kernels: the sums of the padded bincount/ndimage grid."""
    V, X = _shell()
    ref = _reference_sums(V, X, sigma, int(np.ceil(TRUNCATE * 2.0)) + 2)
    got = Grid(V, sigma, 12_000_000)
    got = got.gather(got.convolve(X))
    assert np.abs(got - ref).max() <= RTOL * np.abs(ref).max()


def test_compiled_gaussian_equals_ndimage():
    """The three 1-D passes: ndimage's kernel and sums, zero outside (mode='constant')."""
    rng = np.random.default_rng(1)
    g = np.zeros((37, 45, 23), dtype=np.float32)
    g[5:30, 3:40, 9:13] = rng.normal(size=(25, 37, 4)).astype(np.float32)
    g[rng.random(g.shape) < 0.002] = 5.0          # isolated spikes near the borders
    for sd in (0.7, 1.4, 1.91, 3.3):
        ref = ndimage.gaussian_filter(g, sd, truncate=TRUNCATE, mode="constant")
        got = smoothing._gaussian(g.copy(), sd)
        assert np.abs(got - ref).max() <= RTOL * np.abs(ref).max()


def test_only_the_voxels_read_back_are_computed_and_they_are_right():
    """With the need masks: equal to the full filter at every voxel the read-back uses."""
    V, X = _shell(5_000, seed=2)
    G = Grid(V, 4.0, 12_000_000)
    need = G.needs(G._all, G._zero, G.shape)
    n1, n2, n3 = need
    assert n3.mean() < n2.mean() <= n1.mean() < 1.0   # less work in every pass
    from stelaevis.relief import _kernels

    acc = np.zeros(G.shape)
    _kernels.splat(G.i0, G.f, np.ascontiguousarray(X[:, 2]), G._all, G._zero, acc)
    full = ndimage.gaussian_filter(acc.astype(np.float32), G.sg, truncate=TRUNCATE,
                                   mode="constant")
    masked = smoothing._gaussian(acc, G.sg, need)
    assert np.abs(masked[n3] - full[n3]).max() <= RTOL * np.abs(full).max()
    assert not masked[~n1].any()


@pytest.mark.parametrize("normal_axis", [0, 1, 2])
def test_pass_order_puts_the_thin_axis_first(monkeypatch, normal_axis):
    """The passes' order: the sheet's thin axis first, fewer voxels, the same sums.

    A wavy sheet (the shell of ``_shell``) turned so that its normal lies along each grid axis
    in turn: the first pass runs along that axis, the masks of the first two passes hold fewer
    voxels than those of scipy's order (0, 1, 2) whenever that order does not already start
    there, and the sums read back equal the full ``ndimage`` filter's (another order of the
    float32 passes: rounding only).
    """
    V, X = _shell(5_000, seed=4)
    perm = {0: [2, 0, 1], 1: [0, 2, 1], 2: [0, 1, 2]}[normal_axis]
    V = V[:, perm]
    G = Grid(V, 4.0, 12_000_000)
    need = G.needs(G._all, G._zero, G.shape)
    assert need.order[0] == normal_axis
    monkeypatch.setattr(smoothing, "PASS_ORDER", False)
    plain = G.needs(G._all, G._zero, G.shape)
    assert plain.order == (0, 1, 2)
    work = sum(int(m.sum()) for m in need[:2])
    work0 = sum(int(m.sum()) for m in plain[:2])
    assert work <= work0 and (normal_axis == 0 or work < 0.7 * work0)
    from stelaevis.relief import _kernels

    acc = np.zeros(G.shape)
    _kernels.splat(G.i0, G.f, np.ascontiguousarray(X[:, 2]), G._all, G._zero, acc)
    full = ndimage.gaussian_filter(acc.astype(np.float32), G.sg, truncate=TRUNCATE,
                                   mode="constant")
    for nd in (need, plain):
        got = smoothing._gaussian(acc, G.sg, nd)
        assert np.abs(got[nd[2]] - full[nd[2]]).max() <= RTOL * np.abs(full).max()


def test_need_ranges_and_ranged_passes_equal_the_full_scan():
    """The masked passes given each line's needed range: the values of the full scan, exactly.

    :func:`~stelaevis.relief._kernels.need_ranges` against numpy's first and last set voxel of
    every line; :func:`~stelaevis.relief._kernels.gauss_axis_masked` against
    :func:`~stelaevis.relief._kernels.gauss_axis` (``masked``) along axis 2, on a grid with
    sparse input (spikes at the borders), a sparse need mask and empty lines: the same float32
    values at every voxel (the ranged pass skips only input farther than ``r`` from every
    needed voxel, whose terms the full pass never adds to a needed voxel).
    """
    from stelaevis.relief import _kernels

    rng = np.random.default_rng(7)
    shape = (23, 31, 17)
    g = np.zeros(shape)
    g[4:19, 2:29, 6:10] = rng.normal(size=(15, 27, 4))
    g[rng.random(shape) < 0.01] = 3.0
    need = rng.random(shape) < 0.05
    need[:, :, 11:] = False                       # lines with no needed voxel
    need[0, 0, :] = True
    w = smoothing._gaussian_weights(1.91)
    got = _kernels.need_ranges(need)
    anyv = need.any(axis=-1)
    lo = np.where(anyv, np.argmax(need, axis=-1), 0)
    hi = np.where(anyv, need.shape[-1] - np.argmax(need[..., ::-1], axis=-1), 0)
    assert np.array_equal(got[..., 0], lo) and np.array_equal(got[..., 1], hi)
    for src in (g, g.astype(np.float32)):
        ref = np.zeros(shape, dtype=np.float32)
        _kernels.gauss_axis_serial(src, ref, w, 2, need, True)
        for run in (_kernels.gauss_axis_masked, _kernels.gauss_axis_masked_serial):
            out = np.zeros(shape, dtype=np.float32)
            run(src, out, w, need, got)
            assert np.array_equal(out, ref)
    # the whole filter, with and without the ranges, on a grid's own need masks
    V, X = _shell(5_000, seed=5)
    G = Grid(V, 4.0, 12_000_000)
    need = G.needs(G._all, G._zero, G.shape)
    assert any(m is not None for m in need.ranges)
    acc = np.zeros(G.shape)
    _kernels.splat(G.i0, G.f, np.ascontiguousarray(X[:, 0]), G._all, G._zero, acc)
    plain = smoothing._Need(need)
    plain.order = need.order
    assert np.array_equal(smoothing._gaussian(acc, G.sg, need),
                          smoothing._gaussian(acc, G.sg, plain))


@pytest.mark.parametrize("nslab", [1, 2, 3, 7])
def test_splat_by_slabs_equals_the_serial_splat(nslab):
    """:func:`~stelaevis.relief._kernels.splat_slabs`: the serial splat's sums, exactly.

    All rows and a subset (a grid offset ``lo`` as a cropped call uses), values with zeros;
    each voxel gets its terms in vertex order from one thread, whatever the slab count (more
    slabs than the grid's first axis has voxels included). And against the plain bincount
    splat (:func:`_reference_sums`' corner lists) at float64 rounding.
    """
    from stelaevis.relief import _kernels

    V, X = _shell(6_000, seed=8)
    x = np.ascontiguousarray(X[:, 0])
    x[::5] = 0.0
    G = Grid(V, 3.0, 12_000_000)
    for rows, lo in ((G._all, G._zero), (np.flatnonzero(V[:, 0] > 5.0), None)):
        if lo is None:
            lo = G.i0[rows].min(axis=0).astype(np.int64)
        shape = tuple(int(v) for v in G.i0[rows].max(axis=0) + 2 - lo)
        ref = np.zeros(shape)
        _kernels.splat(G.i0, G.f, x, rows, lo, ref)
        got = np.zeros(shape)
        _kernels.splat_slabs(G.i0, G.f, x, rows, lo, got, min(nslab, shape[0] + 2))
        assert np.array_equal(got, ref)
    # the tent weights' sums: each vertex's value spread over its 8 corners
    tot = np.zeros(G.shape)
    _kernels.splat_slabs(G.i0, G.f, x, G._all, G._zero, tot, nslab)
    assert abs(tot.sum() - x.sum()) <= 1e-9 * np.abs(x).sum()


def test_reused_grids_equal_fresh_grids(monkeypatch):
    """:data:`~stelaevis.relief.smoothing.REUSE_GRIDS`: the kept, re-zeroed grids give the sums
    of fresh ones, exactly, over columns and calls of different inputs (a zero column, rows
    read, a cropped call); and both the plain definition (:func:`_reference_sums`)."""
    monkeypatch.setattr(smoothing, "PARALLEL_VOXELS", 1_000)
    V, X = _shell(seed=4)
    X2 = X[::-1].copy() * [1.0, 0.0, -2.0]
    rows = np.flatnonzero(V[:, 1] > 3.0)
    got = {}
    for flag in (False, True):
        monkeypatch.setattr(smoothing, "REUSE_GRIDS", flag)
        G = Grid(V, 4.0, 12_000_000)
        assert G.nvox >= smoothing.PARALLEL_VOXELS
        got[flag] = [G.gather(G.convolve(X)), G.gather(G.convolve(X2)),
                     smooth_normals(V, X, 4.0, grid=G, rows=rows),
                     G.convolve_gather_cropped(X2, rows, np.arange(len(V))),
                     G.gather(G.convolve(X))]
        assert (G._work is not None) is flag
    for a, b in zip(got[False], got[True], strict=True):
        assert np.array_equal(a, b)
    ref = _reference_sums(V, X, 4.0, int(np.ceil(TRUNCATE * 2.0)) + 2)
    assert np.abs(got[True][0] - ref).max() <= RTOL * np.abs(ref).max()


def test_cropped_sums_and_thin_slab_equal_the_plain_definition():
    """The crease-aware path (sums of some rows read at others) and the far-side subtraction."""
    V, X = _shell(8_000, seed=3)
    G = Grid(V, 5.0, 12_000_000)
    src = np.flatnonzero(V[:, 0] > 10.0)
    dst = np.arange(len(V))
    Xs = np.where((V[:, 0] > 10.0)[:, None], X, 0.0)
    ref = _reference_sums(V, Xs, 5.0, 12)
    got = G.convolve_gather_cropped(X, src, dst)
    assert np.abs(got - ref).max() <= RTOL * np.abs(ref).max()
    # a thin slab (two sheets 2 mm apart facing away): the far sheet is subtracted, as before
    top = np.column_stack([V[:, :2], np.full(len(V), 1.0)])
    bot = np.column_stack([V[:, :2], np.full(len(V), -1.0)])
    P = np.vstack([top, bot])
    N = np.vstack([np.tile([0, 0, 1.0], (len(V), 1)), np.tile([0, 0, -1.0], (len(V), 1))])
    S = smooth_normals(P, N, 4.0)
    nz = S[:, 2] / np.linalg.norm(S, axis=1)
    assert np.all(nz[: len(V)] > 0.99) and np.all(nz[len(V):] < -0.99)


@pytest.mark.parametrize("upto", [3.0, 40.0])
def test_compiled_border_distance_equals_the_kd_tree(monkeypatch, upto):
    """The relief's bounded distance to the open border (holes, creases given as extra border
    edges) is the k-d tree's on the same edge samples: the same vertices within ``upto`` and
    the same distances (both are the distance to the nearest sample, computed the same way)."""
    from stelaevis import family
    from stelaevis._core import meshutil
    from stelaevis.relief import _mesh

    m = family.build("stela_flat", "holes")
    V = np.asarray(m.points)
    F = meshutil.triangles(m)[1]
    E, cnt = _mesh.edge_list(F, len(V), counts=True)
    step = meshutil.mean_edge_length(V, F) / 4.0
    extra = E[::97][:500]
    out = {}
    for k, thr in (("compiled", 0), ("kd", 10 ** 12)):
        monkeypatch.setattr(_mesh, "COMPILED_VERTICES", thr)
        out[k] = _mesh.distance_to_border(V, E, cnt, step, upto=upto, extra=extra)
    fin = np.isfinite(out["kd"])
    assert 0 < fin.sum() < len(V)
    np.testing.assert_array_equal(np.isfinite(out["compiled"]), fin)
    np.testing.assert_allclose(out["compiled"][fin], out["kd"][fin], rtol=0, atol=1e-9)


def test_edge_sums_equal_the_bincounts():
    """The per-vertex sums over edges (support shift, recentring) equal the bincount formulas.

    The kernels add each end's terms in edge order, as ``np.bincount`` does, so the sums agree
    to the rounding of the final additions: 4 ulps of the sum of the terms' magnitudes.
    """
    from stelaevis.relief import _kernels

    rng = np.random.default_rng(3)
    n = 500
    V = rng.normal(size=(n, 3))
    E = np.unique(np.sort(rng.integers(0, n, size=(3000, 2)), axis=1), axis=0)
    E = E[E[:, 0] != E[:, 1]]
    d = V[E[:, 1]] - V[E[:, 0]]
    f = rng.normal(size=n)
    nB = rng.normal(size=(n, 3))
    eps = 4 * np.finfo(float).eps

    def bc(w):
        return np.bincount(E[:, 0], weights=w, minlength=n) + np.bincount(E[:, 1], weights=w,
                                                                           minlength=n)

    def babs(w):
        return bc(np.abs(w))

    M = _kernels.edge_moments(E, d, n)
    df = f[E[:, 1]] - f[E[:, 0]]
    r = _kernels.edge_gradient_sums(E, d, f, n)
    dn = nB[E[:, 1]] - nB[E[:, 0]]
    B = _kernels.edge_jacobian_sums(E, d, nB, n)
    for a in range(3):
        assert np.all(np.abs(r[:, a] - bc(d[:, a] * df)) <= eps * babs(d[:, a] * df))
        for b in range(3):
            w = d[:, a] * d[:, b]
            assert np.all(np.abs(M[:, a, b] - bc(w)) <= eps * babs(w))
            w = dn[:, a] * d[:, b]
            assert np.all(np.abs(B[:, a, b] - bc(w)) <= eps * babs(w))
    # the products with the metric: einsum's
    Minv = np.linalg.inv(M + np.eye(3))
    g = _kernels.apply_metric(Minv, r)
    ref = np.einsum("nij,nj->ni", Minv, r)
    assert np.all(np.abs(g - ref) <= eps * np.einsum("nij,nj->ni", np.abs(Minv), np.abs(r)))
    shift = rng.normal(size=(n, 3))
    J = np.einsum("nij,njk->nik", B, Minv)
    ref = nB - np.einsum("nij,nj->ni", J, shift)
    mag = np.abs(nB) + np.einsum("nij,njk,nk->ni", np.abs(B), np.abs(Minv), np.abs(shift))
    assert np.all(np.abs(_kernels.recentred(B, Minv, nB, shift) - ref) <= 2 * eps * mag)


def test_row_kernels_equal_numpy():
    """Row norms, normalised rows, facing buckets and the integration's right-hand side.

    Compiled one-pass versions (:mod:`stelaevis.relief._kernels`, issue 14 speed) against the
    numpy expressions they replace, and an analytic case: the rows (3, 4, 0) have length 5;
    the right-hand side of a plane z = 0 with normals +z is zero, and of a plane tilted by
    ``z = a x`` with the normals of the untilted one, ``g = a dx`` per edge. Tolerances: a
    few ulps of the terms' magnitudes (the sums are taken in numpy's order, without fused
    multiply-adds, so they agree to the last bits on every CPU; 4 ulps allow for a compiler
    that contracts them).
    """
    from stelaevis.relief import _kernels
    from stelaevis.relief._mesh import normalise, row_norms
    from stelaevis.relief.heights import _rhs
    from stelaevis.relief.smoothing import facing_bucket

    eps = 4 * np.finfo(float).eps
    rng = np.random.default_rng(5)
    S = rng.normal(size=(60_000, 3))
    zero, five, tie = slice(0, 100), slice(100, 200), slice(200, 300)
    S[zero] = 0.0
    S[five] = (3.0, 4.0, 0.0)
    S[tie] = (-1.0, 1.0, 0.5)           # a tie of |x| and |y|: the first axis wins
    n_ref = np.linalg.norm(S, axis=1)
    assert np.all(np.abs(row_norms(S) - n_ref) <= eps * n_ref)
    np.testing.assert_allclose(_kernels.row_norms(S)[five], 5.0, rtol=eps)
    u = normalise(S)
    ref = np.divide(S, n_ref[:, None], out=np.zeros_like(S), where=n_ref[:, None] > 0)
    assert np.all(np.abs(u - ref) <= eps)
    assert np.all(u[zero] == 0.0)
    np.testing.assert_allclose(u[five], [[0.6, 0.8, 0.0]] * 100, atol=eps)
    ax = np.argmax(np.abs(S), axis=1)
    fb = ax * 2 + (S[np.arange(len(S)), ax] > 0)
    np.testing.assert_array_equal(facing_bucket(S), fb)
    np.testing.assert_array_equal(facing_bucket(S)[tie], 0)

    # the right-hand side: a grid's edges on the plane z = a x, normals of z = 0
    m = 400
    x, y = np.meshgrid(np.arange(m, dtype=float), np.arange(m, dtype=float), indexing="ij")
    a = 0.01
    V = np.stack([x.ravel(), y.ravel(), a * x.ravel()], axis=1)
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    assert len(E) >= 100_000                        # the compiled path
    nB = np.tile([0.0, 0.0, 1.0], (m * m, 1))
    n = len(V)
    g = a * (V[E[:, 1], 0] - V[E[:, 0], 0])
    ref = np.bincount(E[:, 0], weights=-g, minlength=n) + np.bincount(E[:, 1], weights=g,
                                                                       minlength=n)
    b = _rhs(V, E, nB)
    np.testing.assert_allclose(b, ref, rtol=0, atol=1e-15)
    # the interior sums vanish (one edge in, one out along x), the borders carry -a / +a
    inner = ids[1:-1, 1:-1].ravel()
    np.testing.assert_allclose(b[inner], 0.0, atol=1e-15)
    np.testing.assert_allclose(b[ids[0, 1:-1]], -a, rtol=1e-12)
    # random normals: the numpy formula, to a few ulps of the terms
    nB = rng.normal(size=(n, 3))
    nij = np.linalg.norm(nB[E[:, 0]] + nB[E[:, 1]], axis=1)
    gr = np.einsum("ij,ij->i", V[E[:, 1]] - V[E[:, 0]],
                   (nB[E[:, 0]] + nB[E[:, 1]]) / nij[:, None])
    ref = np.bincount(E[:, 0], weights=-gr, minlength=n) + np.bincount(E[:, 1], weights=gr,
                                                                        minlength=n)
    mag = (np.bincount(E[:, 0], weights=np.abs(gr), minlength=n)
           + np.bincount(E[:, 1], weights=np.abs(gr), minlength=n))
    assert np.all(np.abs(_rhs(V, E, nB) - ref) <= 8 * eps * (mag + 1.0))


def test_vcycle_preconditioner_equals_pyamgs():
    """The bare V-cycle (``heights._vcycle``) is pyamg's preconditioner without its checks.

    Analytic case: the screened graph Laplacian of a 120 x 120 grid, ``(L + c I) u = b`` with
    ``b`` made from a known ``u``; the conjugate gradients preconditioned by the bare cycle
    (``heights._amg_cg``) give ``ml.solve(..., accel="cg")``'s iterates (the same operations in
    the same order: equal to 1e-12 of the solution's size, far below the solve's 1e-8) and
    recover ``u`` to the tolerance (the relative residual 1e-8 bounds the error by the
    condition number, here below 1e4: 1e-4).
    """
    from scipy import sparse

    from stelaevis.relief import heights

    m = 120
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    n = m * m
    W = sparse.csr_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]],
                                                  np.r_[E[:, 1], E[:, 0]])), shape=(n, n))
    deg = np.asarray(W.sum(axis=1)).ravel()
    A = (sparse.diags(deg + 1e-3) - W).tocsr()
    x, y = np.divmod(np.arange(n), m)
    u = np.sin(x / 9.0) * np.cos(y / 13.0)
    b = A @ u
    ml = heights._amg_hierarchy(A)
    assert heights._vcycle(ml) is not None
    r = np.random.default_rng(1).normal(size=n)
    np.testing.assert_allclose(heights._vcycle(ml) @ r, ml.aspreconditioner() @ r,
                               rtol=0, atol=1e-12 * np.abs(ml.aspreconditioner() @ r).max())
    res_a, res_b = [], []
    xa = heights._amg_cg(ml, b, x0=np.zeros(n), tol=1e-8, residuals=res_a)
    xb = ml.solve(b, x0=np.zeros(n), tol=1e-8, accel="cg", maxiter=500, residuals=res_b)
    assert len(res_a) == len(res_b)
    np.testing.assert_allclose(xa, xb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xa, u, rtol=0, atol=1e-4)


def _screened_grid_hierarchies(m, rng):
    """The integration's AMG hierarchy of a screened Laplacian on an m x m grid with uneven
    edge weights (drawn from ``rng``), and the membrane's hierarchy rebased on it (a screening
    of 0.3 at 70 % of the vertices)."""
    from scipy import sparse

    from stelaevis.relief import heights

    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    n = m * m
    w = rng.uniform(0.5, 2.0, len(E))
    W = sparse.csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                          shape=(n, n))
    deg = np.asarray(W.sum(axis=1)).ravel()
    ml = heights._amg_hierarchy((sparse.diags(deg + 1e-3) - W).tocsr())
    lam = (rng.random(n) < 0.7) * 0.3 + 1e-9
    return ml, heights._rebased(ml, (sparse.diags(deg + lam) - W).tocsr())


def test_vcycle_from_zero_equals_pyamgs_recursion(monkeypatch):
    """``heights._cycle_from_zero`` (:data:`~stelaevis.relief.heights.ZERO_START`): pyamg's
    V-cycle from zero, the forward sweeps' zero terms left out: the same values, exactly.

    On a screened Laplacian with uneven weights (its hierarchy and the membrane's rebased
    one), against pyamg's own recursion, one cycle and the preconditioned conjugate
    gradients' whole solve; and the kernel's sweep alone against pyamg's symmetric
    Gauss-Seidel from zero, on a matrix with a row without a diagonal and unsorted columns.
    """
    from pyamg.relaxation.relaxation import gauss_seidel
    from scipy import sparse

    from stelaevis.relief import _kernels, heights

    n = 90 * 90
    rng = np.random.default_rng(5)
    ml, mb = _screened_grid_hierarchies(90, rng)
    b = rng.normal(size=n)
    for h in (ml, mb):
        assert len(h.levels) > 2 and heights._zero_start_ok(h)
        ref = np.zeros(n)
        h._MultilevelSolver__solve(0, ref, b, "V")
        assert np.array_equal(heights._cycle_from_zero(h, 0, b), ref)
        x = {}
        for flag in (False, True):
            monkeypatch.setattr(heights, "ZERO_START", flag)
            x[flag] = heights._amg_cg(h, b, x0=np.zeros(n), tol=1e-10)
        assert np.array_equal(x[True], x[False])
        assert np.linalg.norm(h.levels[0].A @ x[True] - b) <= 1e-9 * np.linalg.norm(b)
    # the sweep alone: a row without a diagonal, columns not sorted
    B = sparse.random(300, 300, density=0.05, random_state=3, format="csr")
    B = (B + B.T + sparse.diags(np.r_[np.zeros(1), np.full(299, 4.0)])).tocsr()
    perm = rng.permutation(B.indptr[-1])
    for i in range(300):
        sl = slice(B.indptr[i], B.indptr[i + 1])
        o = np.argsort(perm[sl])
        B.indices[sl], B.data[sl] = B.indices[sl][o], B.data[sl][o]
    assert not B.has_sorted_indices
    bb = rng.normal(size=300)
    ref = np.zeros(300)
    gauss_seidel(B, ref, bb, iterations=1, sweep="symmetric")
    got = np.zeros(300)
    _kernels.gauss_seidel_from_zero(B.indptr, B.indices, B.data, got, bb)
    assert np.array_equal(got, ref)


def test_strength_in_place_equals_pyamgs(monkeypatch):
    """``heights._strength``: pyamg's symmetric strength of connection (theta 0), exactly.

    On a screened grid Laplacian with a zero row (an isolated vertex: its scale stays 0) and
    uneven edge weights; and the hierarchy built with it has the same levels as with pyamg's
    own strength (every operator and transfer equal), and solves the analytic case as before.
    """
    from pyamg.strength import symmetric_strength_of_connection
    from scipy import sparse

    from stelaevis.relief import heights

    m = 60
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    n = m * m + 1                                   # the last vertex isolated
    w = np.random.default_rng(2).uniform(0.5, 2.0, len(E))
    W = sparse.csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                          shape=(n, n))
    deg = np.asarray(W.sum(axis=1)).ravel()
    A = (sparse.diags(deg + 1e-3 * (np.arange(n) < n - 1)) - W).tocsr()
    ref = symmetric_strength_of_connection(A, 0.0)
    got = heights._strength(A)
    for a in ("indptr", "indices", "data"):
        assert np.array_equal(getattr(ref, a), getattr(got, a))
    A = A[: n - 1][:, : n - 1].tocsr()
    ml = heights._amg_hierarchy(A)
    monkeypatch.setattr(heights, "STRENGTH_IN_PLACE", False)
    ml0 = heights._amg_hierarchy(A)
    assert len(ml.levels) == len(ml0.levels) > 1
    for la, lb in zip(ml.levels, ml0.levels, strict=True):
        for op in ("A", "P", "R"):
            if getattr(la, op, None) is not None:
                d = getattr(la, op) - getattr(lb, op)
                assert d.nnz == 0 or np.abs(d.data).max() == 0.0
    x, y = np.divmod(np.arange(n - 1), m)
    u = np.sin(x / 9.0) * np.cos(y / 13.0)
    xa = heights._amg_cg(ml, A @ u, x0=np.zeros(n - 1), tol=1e-8)
    np.testing.assert_allclose(xa, u, rtol=0, atol=1e-4)


def test_compiled_adjacency_equals_scipys():
    """``_mesh.adjacency`` from the compiled CSR kernel equals scipy's COO conversion.

    The same CSR arrays (row pointers, sorted column indices, ones) on a grid's edges; the
    analytic degrees of a grid (4 inside, 3 on a side, 2 at a corner); repeated edges and
    loops (entries of 2 in scipy's sum) go to scipy's conversion.
    """
    from scipy import sparse

    from stelaevis.relief import _mesh

    m = 300
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    E = E[np.random.default_rng(2).permutation(len(E))]
    assert len(E) >= _mesh.COMPILED_EDGES
    n = m * m

    def ref(E):
        return sparse.csr_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]],
                                                         np.r_[E[:, 1], E[:, 0]])), shape=(n, n))

    W, R = _mesh.adjacency(E, n), ref(E)
    np.testing.assert_array_equal(W.indptr, R.indptr)
    np.testing.assert_array_equal(W.indices, R.indices)
    np.testing.assert_array_equal(W.data, R.data)
    deg = np.asarray(W.sum(axis=1)).ravel().reshape(m, m)
    assert deg[1:-1, 1:-1].min() == deg[1:-1, 1:-1].max() == 4
    assert deg[0, 1:-1].min() == deg[0, 1:-1].max() == 3
    assert deg[0, 0] == deg[-1, -1] == 2
    Ed = np.vstack([E, E[:5], [[7, 7]]])
    W, R = _mesh.adjacency(Ed, n), ref(Ed)
    assert (W != R).nnz == 0 and W.max() == 2.0


def test_regularised_inverse_equals_numpy():
    """``_kernels.regularised_inverse`` (the edge metric's) against ``np.linalg.inv``.

    Analytic: a diagonal moment diag(2, 8, 0) (a vertex whose edges span a plane) inverts to
    diag(1 / 2.01, 1 / 8.01, 1 / 0.01); a zero moment (no edges) to the identity. Random
    moments of a few edges (rank 2 or 3): numpy's inverse of the regularised matrices to 1e-9
    of its size (the condition numbers here stay under 1e5).
    """
    from stelaevis.relief import _kernels

    rng = np.random.default_rng(4)
    d = rng.normal(size=(2000, 5, 3))
    d[:1000, :, 2] = 0.0                                  # edges in a plane: rank 2
    M = np.einsum("nea,neb->nab", d, d)
    M[0] = np.diag([2.0, 8.0, 0.0])
    M[1] = 0.0
    tr = np.trace(M, axis1=1, axis2=2)
    ref = np.linalg.inv(M + np.where(tr > 0, 1e-3 * tr, 1.0)[:, None, None] * np.eye(3))
    out = _kernels.regularised_inverse(M)
    np.testing.assert_allclose(out[0], np.diag([1 / 2.01, 1 / 8.01, 1 / 0.01]), rtol=1e-12)
    np.testing.assert_array_equal(out[1], np.eye(3))
    scale = np.abs(ref).max(axis=(1, 2))[:, None, None]
    assert np.all(np.abs(out - ref) <= 1e-9 * scale)


def test_edge_curvature_equals_the_bincount_formula():
    """``base.base_curvature`` compiled (from 100,000 edges) against its numpy formula.

    Analytic: on a cylinder of radius R sampled on a grid, the normals turn by the edge's
    angle along the circumference and not along the axis, so the mean of
    ``|dn| / |dx|`` over a vertex's 4 edges is (2 / R + 2 * 0) / 4 = 1 / (2 R) to the chord's
    second order. Random normals: the formula's value to a few ulps of the sum.
    """
    from stelaevis.relief import base

    R, m = 50.0, 400
    t = np.linspace(0.0, np.pi, m)
    z = np.linspace(0.0, 100.0, m)
    T, Z = np.meshgrid(t, z, indexing="ij")
    V = np.stack([R * np.cos(T).ravel(), R * np.sin(T).ravel(), Z.ravel()], axis=1)
    nB = np.stack([np.cos(T).ravel(), np.sin(T).ravel(), np.zeros(m * m)], axis=1)
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    n = m * m
    k = base.base_curvature(V, E, nB, n)
    inner = ids[1:-1, 1:-1].ravel()
    np.testing.assert_allclose(k[inner], 1.0 / (2.0 * R), rtol=1e-4)

    def formula(V, E, nB):
        d = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
        kk = np.linalg.norm(nB[E[:, 1]] - nB[E[:, 0]], axis=1) / np.maximum(d, 1e-12)
        s = np.bincount(E.ravel(), weights=np.repeat(kk, 2), minlength=n)
        c = np.bincount(E.ravel(), minlength=n)
        return s / np.maximum(c, 1)

    nB = np.random.default_rng(6).normal(size=(n, 3))
    ref = formula(V, E, nB)
    np.testing.assert_allclose(base.base_curvature(V, E, nB, n), ref, rtol=1e-14, atol=0)


def test_compiled_edge_list_equals_numpys(monkeypatch):
    """``_mesh.edge_list`` with the compiled half-edge keys equals the numpy keys' result.

    A grid of 200 x 200 vertices in two triangles per cell: (m - 1)^2 * 3 + 2 (m - 1) unique
    edges, 4 (m - 1) of them on the border (one face each).
    """
    from stelaevis.relief import _mesh

    m = 200
    ids = np.arange(m * m).reshape(m, m)
    a, b = ids[:-1, :-1].ravel(), ids[1:, :-1].ravel()
    c, d = ids[1:, 1:].ravel(), ids[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    n = m * m
    assert 3 * len(F) >= _mesh.COMPILED_EDGES
    E, cnt = _mesh.edge_list(F, n, counts=True)
    monkeypatch.setattr(_mesh, "COMPILED_EDGES", 10 ** 12)
    E0, cnt0 = _mesh.edge_list(F, n, counts=True)
    np.testing.assert_array_equal(E, E0)
    np.testing.assert_array_equal(cnt, cnt0)
    assert len(E) == 3 * (m - 1) ** 2 + 2 * (m - 1)
    assert int((cnt == 1).sum()) == 4 * (m - 1)


def test_threaded_csr_products_equal_scipys(monkeypatch):
    """The CG's products on numba's threads (``heights.PARALLEL_CG``): scipy's, exactly.

    The kernels alone against scipy's ``A @ x``, ``b - A @ x`` and ``x + P @ c`` on a random
    matrix with unsorted columns, an empty row and signed zeros; then the whole preconditioned
    solve (the integration's hierarchy and the membrane's rebased one) with every level
    threaded against scipy's products: the same iterates, to the last bit.
    """
    from scipy import sparse

    from stelaevis.relief import _kernels, heights

    rng = np.random.default_rng(7)
    B = sparse.random(400, 300, density=0.03, random_state=4, format="csr")
    B = (sparse.diags((np.arange(400) % 50 != 5).astype(float)) @ B).tocsr()
    B.eliminate_zeros()                      # rows 5, 55, ... empty
    B.data[::7] = -0.0
    for i in range(0, 400, 3):
        sl = slice(B.indptr[i], B.indptr[i + 1])
        o = rng.permutation(B.indptr[i + 1] - B.indptr[i])
        B.indices[sl], B.data[sl] = B.indices[sl][o], B.data[sl][o]
    assert (np.diff(B.indptr) == 0).any()
    x, b, y = rng.normal(size=300), rng.normal(size=400), rng.normal(size=400)
    out = np.empty(400)
    _kernels.csr_matvec(B.indptr, B.indices, B.data, x, out)
    assert np.array_equal(out, B @ x)
    _kernels.csr_residual(B.indptr, B.indices, B.data, x, b, out)
    assert np.array_equal(out, b - B @ x)
    ref = y + B @ x
    _kernels.csr_matvec_add(B.indptr, B.indices, B.data, x, y)
    assert np.array_equal(y, ref)
    # the whole solve, every level threaded (the row limit lowered; two threads asked for)
    n = 90 * 90
    ml, mb = _screened_grid_hierarchies(90, rng)
    rhs = rng.normal(size=n)
    monkeypatch.setattr(heights, "PARALLEL_CG_ROWS", 1)
    monkeypatch.setattr(_kernels, "threads", lambda: 2)
    for h in (ml, mb):
        assert all(heights._parallel_level(lvl) for lvl in h.levels[:-1])
        got = {}
        for flag in (False, True):
            monkeypatch.setattr(heights, "PARALLEL_CG", flag)
            res: list = []
            got[flag] = (heights._amg_cg(h, rhs, x0=np.zeros(n), tol=1e-10, residuals=res),
                         res)
        assert np.array_equal(got[True][0], got[False][0])
        assert got[True][1] == got[False][1] and len(got[True][1]) > 3


def test_scale_space_in_threads_equals_one_after_the_other(monkeypatch):
    """The scale-space's ladder in two threads (``scale.SCALE_THREADS``): the same heights.

    Each scale's one-pass heights computed side by side in worker threads (one-thread
    kernels there) against the scales one after the other with the parallel kernels: equal
    to the last bit at every scale, and so the same chosen scale and record; cancellation
    (``check`` raising) still stops the ladder.
    """
    from stelaevis.relief import _kernels, scale

    m = 160
    u, v = np.meshgrid(np.linspace(-80, 80, m), np.linspace(-80, 80, m), indexing="ij")
    z = 0.6 * np.sin(u / 11.0) + 2.0 * (u ** 2 + v ** 2 < 25.0 ** 2)
    V = np.column_stack([u.ravel(), v.ravel(), z.ravel()])
    N = np.tile([0.0, 0.0, 1.0], (len(V), 1))
    w = np.full(len(V), 1.0)
    ladder = [2.0 * 2.0 ** (k / 2.0) for k in range(6)]
    monkeypatch.setattr(scale, "THREAD_SAMPLES", 1000)
    monkeypatch.setattr(_kernels, "threads", lambda: 2)
    got = {}
    for nt in (1, 2):
        monkeypatch.setattr(scale, "SCALE_THREADS", nt)
        got[nt] = (scale._ladder_heights(V, N, w, ladder, None, None, None),
                   scale.auto_base_scale(V, N, w, 1.0))
    assert all(np.array_equal(a, b) for a, b in zip(got[1][0], got[2][0], strict=True))
    assert got[1][1] == got[2][1]
    assert any(np.abs(h).max() > 0.1 for h in got[2][0])
    calls = []

    def check():
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("cancelled")

    with pytest.raises(RuntimeError):
        scale._ladder_heights(V, N, w, ladder, None, None, check)
    # the one-thread switch of a thread's smoothings, nested and restored
    assert smoothing._parallel_here()
    with smoothing.serial_kernels():
        with smoothing.serial_kernels():
            assert not smoothing._parallel_here()
        assert not smoothing._parallel_here()
    assert smoothing._parallel_here()


def test_parallel_dilation_equals_the_serial_one_and_ndimage():
    """``_kernels.dilate_axis_parallel`` (``smoothing.PARALLEL_DILATE``): the same voxels.

    Along each axis of a random sparse bool grid, against the one-thread kernel and
    ``ndimage.binary_dilation`` with a segment of ``2 r + 1`` voxels (set voxels at the
    grid's faces included).
    """
    from stelaevis.relief import _kernels

    rng = np.random.default_rng(3)
    src = rng.random((23, 31, 17)) < 0.01
    src[0, 0, 0] = src[-1, -1, -1] = True
    for r in (1, 4):
        for ax in range(3):
            a, b = np.empty_like(src), np.empty_like(src)
            _kernels.dilate_axis(src, a, r, ax)
            _kernels.dilate_axis_parallel(src, b, r, ax)
            shape = [1, 1, 1]
            shape[ax] = 2 * r + 1
            ref = ndimage.binary_dilation(src, structure=np.ones(shape, dtype=bool))
            assert np.array_equal(a, ref) and np.array_equal(b, ref)


def test_unique_pairs_by_keys_equal_numpys_rows(monkeypatch):
    """``threshold._unique_pairs`` (``PAIR_KEYS``): ``np.unique(axis=0)``'s rows, in its order."""
    from stelaevis.relief import threshold

    rng = np.random.default_rng(11)
    a = rng.integers(0, 40, 5000)
    b = rng.integers(0, 900, 5000).astype(np.int32)
    ref = np.unique(np.column_stack([a, b]), axis=0)
    got = threshold._unique_pairs(a, b, 900)
    assert got.dtype == ref.dtype and np.array_equal(got, ref) and len(ref) < 5000
    monkeypatch.setattr(threshold, "PAIR_KEYS", False)
    assert np.array_equal(threshold._unique_pairs(a, b, 900), ref)


def test_prepared_solver_equals_the_integrations_own_set_up(monkeypatch):
    """``heights.prepare_solver`` (``PREPARE_AMG``): the set-up in a thread, the same heights.

    The integration's matrix and AMG hierarchy built in a worker thread while this thread
    works, then the heights integrated with them: equal to the last bit (and the same
    iterations) to those of the set-up made by the integration itself; small meshes and other
    solvers are not prepared; an error of the set-up is raised by the integration.
    """
    from stelaevis.relief import heights

    m = 120
    u, v = np.meshgrid(np.linspace(0, 100, m), np.linspace(0, 80, m), indexing="ij")
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    z = 1.5 * ((u - 50) ** 2 + (v - 40) ** 2 < 15 ** 2)
    V = np.column_stack([u.ravel(), v.ravel(), z.ravel()])
    rng = np.random.default_rng(2)
    nB = np.tile([0.0, 0.0, 1.0], (m * m, 1)) + 0.01 * rng.normal(size=(m * m, 3))
    areas = np.full(m * m, (100 / (m - 1)) * (80 / (m - 1)))
    own: dict = {}
    h0, i0 = heights.integrate_heights(V, E, nB, areas, solver="amg", cache=own)
    assert not heights.prepare_solver(E, m * m, areas, {}, solver="amg")   # too small
    monkeypatch.setattr(heights, "PREPARE_VERTICES", 1000)
    assert not heights.prepare_solver(E, m * m, areas, {}, solver="direct")
    cache: dict = {}
    assert heights.prepare_solver(E, m * m, areas, cache, solver="amg")
    assert "pending" in cache
    h1, i1 = heights.integrate_heights(V, E, nB, areas, solver="amg", cache=cache)
    assert "pending" not in cache and cache["amg"] is not None
    assert np.array_equal(h1, h0) and i1["iterations"] == i0["iterations"] > 0
    assert np.array_equal(cache["A"].data, own["A"].data)
    # a second integration with the prepared hierarchy, as with the own one
    h2, _ = heights.integrate_heights(V, E, nB, areas, solver="amg", cache=cache, x0=h1)
    h3, _ = heights.integrate_heights(V, E, nB, areas, solver="amg", cache=own, x0=h0)
    assert np.array_equal(h2, h3)

    def broken(A):
        raise RuntimeError("set-up failed")

    monkeypatch.setattr(heights, "_amg_hierarchy", broken)
    bad: dict = {}
    assert heights.prepare_solver(E, m * m, areas, bad, solver="amg")
    with pytest.raises(RuntimeError, match="set-up failed"):
        heights.integrate_heights(V, E, nB, areas, solver="amg", cache=bad)


def test_unsigned_index_views_give_the_same_sweeps_and_products(monkeypatch):
    """``heights.UNSIGNED_INDICES``: the kernels on unsigned views of the CSR indices, exactly.

    The Gauss-Seidel sweep from zero and the three products on a screened Laplacian with
    int32 and with int64 indices, against the signed arrays; the V-cycle's whole solve with
    and without the views.
    """
    from scipy import sparse

    from stelaevis.relief import _kernels, heights

    m = 70
    ids = np.arange(m * m).reshape(m, m)
    E = np.concatenate([np.stack([ids[:-1].ravel(), ids[1:].ravel()], 1),
                        np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], 1)])
    n = m * m
    rng = np.random.default_rng(9)
    w = rng.uniform(0.5, 2.0, len(E))
    W = sparse.csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                          shape=(n, n))
    A = (sparse.diags(np.asarray(W.sum(axis=1)).ravel() + 1e-3) - W).tocsr()
    b, c = rng.normal(size=n), rng.normal(size=n)
    for dt in (np.int32, np.int64):
        Ap, Aj = A.indptr.astype(dt), A.indices.astype(dt)
        Up, Uj = heights._unsigned(Ap), heights._unsigned(Aj)
        assert Up.dtype.kind == "u" and np.array_equal(Uj.astype(np.int64), Aj)
        x0, x1 = np.zeros(n), np.zeros(n)
        _kernels.gauss_seidel_from_zero(Ap, Aj, A.data, x0, b)
        _kernels.gauss_seidel_from_zero(Up, Uj, A.data, x1, b)
        assert np.array_equal(x0, x1)
        for kern in (_kernels.csr_matvec, ):
            o0, o1 = np.empty(n), np.empty(n)
            kern(Ap, Aj, A.data, c, o0)
            kern(Up, Uj, A.data, c, o1)
            assert np.array_equal(o0, o1) and np.array_equal(o0, A @ c)
        o0, o1 = np.empty(n), np.empty(n)
        _kernels.csr_residual(Ap, Aj, A.data, c, b, o0)
        _kernels.csr_residual(Up, Uj, A.data, c, b, o1)
        assert np.array_equal(o0, o1)
        y0, y1 = b.copy(), b.copy()
        _kernels.csr_matvec_add(Ap, Aj, A.data, c, y0)
        _kernels.csr_matvec_add(Up, Uj, A.data, c, y1)
        assert np.array_equal(y0, y1)
    ml = heights._amg_hierarchy(A)
    got = []
    for flag in (False, True):
        monkeypatch.setattr(heights, "UNSIGNED_INDICES", flag)
        got.append(heights._amg_cg(ml, b, x0=np.zeros(n), tol=1e-10))
    assert np.array_equal(got[0], got[1])


def _block_sweep_reference(A, x, b, starts, from_zero):
    """The block Gauss-Seidel sweep by its definition, row by row in Python (stored order)."""
    n = A.shape[0]
    for backward in (False, True):
        old = x.copy()
        for k in range(len(starts) - 1):
            lo, hi = int(starts[k]), int(starts[k + 1])
            rows = range(hi - 1, lo - 1, -1) if backward else range(lo, hi)
            for i in rows:
                s, diag = 0.0, 0.0
                for jj in range(A.indptr[i], A.indptr[i + 1]):
                    j, a = A.indices[jj], A.data[jj]
                    if j == i:
                        diag = a
                    elif lo <= j < hi:
                        if backward or not from_zero or j < i:
                            s += a * x[j]
                    elif backward or not from_zero:
                        s += a * old[j]
                if diag != 0.0:
                    x[i] = (b[i] - s) / diag
    assert n == len(x)
    return x


def test_block_gauss_seidel_equals_its_definition_and_one_block_pyamgs(monkeypatch):
    """``_kernels.gauss_seidel_blocks`` (:data:`~stelaevis.relief.heights.BLOCK_GS`): exactly
    the block sweep's definition (each block in row order with its own new values, the other
    blocks' columns at their values before the half-sweep), from zero and from any ``x``;
    one block is pyamg's symmetric Gauss-Seidel sweep (and the sweep from zero of
    ``gauss_seidel_from_zero``), to the last bit; the same values on one and on two threads.

    On a matrix with a row without a diagonal and unsorted columns.
    """
    import numba
    from pyamg.relaxation.relaxation import gauss_seidel
    from scipy import sparse

    from stelaevis.relief import _kernels

    rng = np.random.default_rng(11)
    n = 300
    B = sparse.random(n, n, density=0.05, random_state=4, format="csr")
    B = (B + B.T + sparse.diags(np.r_[np.zeros(1), np.full(n - 1, 4.0)])).tocsr()
    perm = rng.permutation(B.indptr[-1])
    for i in range(n):
        sl = slice(B.indptr[i], B.indptr[i + 1])
        o = np.argsort(perm[sl])
        B.indices[sl], B.data[sl] = B.indices[sl][o], B.data[sl][o]
    assert not B.has_sorted_indices
    b = rng.normal(size=n)
    x0 = rng.normal(size=n)
    for nb in (1, 2, 3, 7):
        starts = (np.arange(nb + 1, dtype=np.int64) * n) // nb
        halo = _kernels.block_halo(B.indptr, B.indices, starts)
        assert (nb == 1) == (len(halo) == 0)
        for from_zero in (True, False):
            start = np.zeros(n) if from_zero else x0
            ref = _block_sweep_reference(B, start.copy(), b, starts, from_zero)
            got = []
            for nt in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
                numba.set_num_threads(nt)
                try:
                    x = start.copy()
                    # the work array's values elsewhere than the halo are never read
                    _kernels.gauss_seidel_blocks(B.indptr, B.indices, B.data, x, b, starts,
                                                 halo, np.full(n, np.nan), from_zero)
                finally:
                    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
                got.append(x)
            assert np.array_equal(got[0], ref) and np.array_equal(got[1], ref)
            if nb == 1:
                pya = start.copy()
                gauss_seidel(B, pya, b, iterations=1, sweep="symmetric")
                assert np.array_equal(got[0], pya)
                if from_zero:
                    z = np.zeros(n)
                    _kernels.gauss_seidel_from_zero(B.indptr, B.indices, B.data, z, b)
                    assert np.array_equal(got[0], z)
        if nb > 1:
            # the sweep from zero is the general sweep started at zero
            x, y = np.zeros(n), np.zeros(n)
            _kernels.gauss_seidel_blocks(B.indptr, B.indices, B.data, x, b, starts, halo,
                                         np.zeros(n), True)
            _kernels.gauss_seidel_blocks(B.indptr, B.indices, B.data, y, b, starts, halo,
                                         np.zeros(n), False)
            assert np.array_equal(x, y)


def test_block_gauss_seidel_vcycle_is_symmetric_and_solves_within_tolerance(monkeypatch):
    """The V-cycle with the block sweeps (:data:`~stelaevis.relief.heights.BLOCK_GS`, every
    level of the test's grids blocked): a symmetric preconditioner (``<M u, v> = <u, M v>``
    to rounding: the conjugate gradients need it), and the preconditioned solve's heights
    within ``2 tol |b| / lambda_min(A)`` of those with pyamg's sequential sweeps (both
    residuals below ``tol |b|``), on the integration's and the membrane's hierarchies of a
    screened grid Laplacian.
    """
    from scipy.sparse.linalg import eigsh

    from stelaevis.relief import heights

    n = 90 * 90
    rng = np.random.default_rng(7)
    ml, mb = _screened_grid_hierarchies(90, rng)
    b = rng.normal(size=n)
    u, v = rng.normal(size=n), rng.normal(size=n)
    tol = 1e-8
    monkeypatch.setattr(heights, "BLOCK_GS_ROWS", 1)
    for h in (ml, mb):
        A = h.levels[0].A
        monkeypatch.setattr(heights, "BLOCK_GS", True)
        assert heights._gs_blocks(h.levels[0]) is not None
        Mu, Mv = heights._cycle_from_zero(h, 0, u), heights._cycle_from_zero(h, 0, v)
        assert abs(Mu @ v - u @ Mv) <= 1e-12 * np.linalg.norm(Mu) * np.linalg.norm(v)
        x = {}
        for flag in (False, True):
            monkeypatch.setattr(heights, "BLOCK_GS", flag)
            x[flag] = heights._amg_cg(h, b, x0=np.zeros(n), tol=tol)
            assert np.linalg.norm(A @ x[flag] - b) <= tol * np.linalg.norm(b)
        assert not np.array_equal(x[True], x[False])   # another smoother
        lmin = float(eigsh(A, k=1, sigma=0, which="LM", return_eigenvectors=False)[0])
        assert np.abs(x[True] - x[False]).max() <= 2 * tol * np.linalg.norm(b) / lmin


def test_prepared_edge_metric_gives_the_same_relief(monkeypatch):
    """``extraction.PREPARE_METRIC``: pass 2's edge metric made in a thread while pass 1 runs,
    the same relief to the last bit (mask and heights) as when pass 2 makes it; the thread
    made it (not the main thread), once, and pass 2 did not make it again.

    ``stela_wavy`` (open), every mesh prepared (``PREPARE_VERTICES`` lowered).
    """
    import threading

    from stelaevis import family
    from stelaevis._core import names
    from stelaevis.relief import base, extraction, heights

    mesh = family.build("stela_wavy", "open")
    monkeypatch.setattr(heights, "PREPARE_VERTICES", 1000)
    made = []
    edge_metric = base._edge_metric

    def spy(V, E):
        made.append((threading.current_thread() is threading.main_thread(), len(V), len(E)))
        return edge_metric(V, E)

    monkeypatch.setattr(base, "_edge_metric", spy)
    out = {}
    for flag in (False, True):
        monkeypatch.setattr(extraction, "PREPARE_METRIC", flag)
        made.clear()
        r = extraction.extract_relief(mesh)
        out[flag] = (np.asarray(r.point_data[names.RELIEF_MASK]),
                     np.asarray(r.point_data[names.RELIEF_HEIGHT]))
        whole = [m for m in made if m[1] == mesh.n_points]
        assert len(whole) == 1 and whole[0][0] is (not flag), made
    assert np.array_equal(out[True][0], out[False][0]) and out[True][0].any()
    assert np.array_equal(out[True][1], out[False][1])


def test_sorted_draw_equals_generator_choice(monkeypatch):
    """``threshold._draw`` (:data:`~stelaevis.relief.threshold.SORTED_DRAW`): the indices of
    ``Generator.choice`` with weights, to the last one (weights with zeros, fewer and more
    samples than the population), and the mixture of ``gmm_threshold`` the same either way.
    """
    from stelaevis.relief import threshold

    for n, m, seed in ((200_000, 100_000, 0), (30_000, 100_000, 3), (25_000, 25_000, 1)):
        w = np.random.default_rng(seed + 10).uniform(0.0, 2.0, n)
        w[::7] = 0.0
        p = w / w.sum()
        ref = np.random.default_rng(seed).choice(n, size=m, replace=True, p=p)
        got = threshold._draw(np.random.default_rng(seed), n, m, p)
        assert np.array_equal(got, ref) and got.dtype == ref.dtype
        assert (w[got] > 0).all()
    rng = np.random.default_rng(4)
    h = np.r_[rng.normal(0.0, 0.1, 150_000), rng.normal(1.0, 0.1, 30_000)]
    areas = rng.uniform(0.5, 1.5, len(h))
    out = {}
    for flag in (False, True):
        monkeypatch.setattr(threshold, "SORTED_DRAW", flag)
        out[flag] = threshold.gmm_threshold(h, areas)
    assert out[True] == out[False] and 0.3 < out[True]["tau"] < 0.7


def test_kept_face_areas_give_the_same_areas_and_table(monkeypatch):
    """``extraction.KEEP_FACE_AREAS``: the vertex areas made from kept face areas equal
    ``meshutil.vertex_areas`` to the last bit, and the relief (mask, heights) and its region
    table (the regions' areas from the kept face areas) are the same as without them.
    """
    from stelaevis import family
    from stelaevis._core import meshutil, names
    from stelaevis.relief import extraction

    mesh = family.build("seal", "open")
    V, F = meshutil.triangles(mesh)
    s, *_ = extraction._surface(mesh, 6.5, None)
    assert s.face_areas is not None
    assert np.array_equal(s.areas, meshutil.vertex_areas(V, F))
    assert np.array_equal(s.face_areas, meshutil.face_areas(V, F))
    out = {}
    for flag in (False, True):
        monkeypatch.setattr(extraction, "KEEP_FACE_AREAS", flag)
        r = extraction.extract_relief(mesh)
        out[flag] = (np.asarray(r.point_data[names.RELIEF_MASK]),
                     np.asarray(r.point_data[names.RELIEF_HEIGHT]),
                     names.read_json(r, extraction.TABLE_KEY))
    assert np.array_equal(out[True][0], out[False][0]) and out[True][0].any()
    assert np.array_equal(out[True][1], out[False][1])
    assert out[True][2] == out[False][2] and len(out[True][2]) > 0
    assert all(row["area_mm2"] > 0 for row in out[True][2])
