"""The compiled closest-point query (``_closest_kernels.ClosestPoints``) against a brute-force
float64 reference and against Embree's (``RayScene.closest``, float32), and the open exact VO
with it (``exact.COMPILED_CLOSEST``) against the Embree path.

Tolerances. The reference is exact in float64 up to rounding (≈ 1e-15 relative of the
coordinates: 1e-9 mm here). Embree takes the vertices and the query points as float32 in the
frame of the vertex centroid and returns float32 points: each coordinate is rounded to within
2⁻²⁴ (D + ρ) of itself (D the largest distance of a vertex from the centroid, ρ that of the
query point), the point-triangle arithmetic adds a few such roundings, and the returned point
one more: its distance and point are off by at most δ = 8 · 2⁻²⁴ (D + ρ) (eight roundings, as
``tests/core/test_exact_columns.py`` counts for the crossings). Where two faces are nearly
equally near (within δ), float32 and float64 may name different faces with points far apart:
the distances still agree within δ, and the points agree except at such ties (counted). The
closest point itself is less well conditioned than the distance: a point s from the foot point
on a surface at most flat is at least d + s²/(2d) away, so Embree's point is within
sqrt(2 d δ) + δ of the exact one.
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core.meshutil import triangles, unique_edges, vertex_normals
from stelaevis._core.rays import RayScene
from stelaevis.occlusion import exact
from stelaevis.occlusion._closest_kernels import ClosestPoints
from stelaevis.occlusion.exact import exact_volumetric_obscurance


def _brute(V, F, q):
    """Exact distance of each point to the mesh, by every face: the distance to the face's
    plane where the foot point lies inside the face, else the nearest of its three edges."""
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(B - A, C - A)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    best = np.full(len(q), np.inf)
    for i, p in enumerate(q):
        s = np.einsum("ij,ij->i", p - A, n)
        foot = p - s[:, None] * n
        inside = np.ones(len(F), dtype=bool)
        for P0, P1 in ((A, B), (B, C), (C, A)):
            inside &= np.einsum("ij,ij->i", np.cross(P1 - P0, foot - P0), n) >= 0
        d = np.where(inside, np.abs(s), np.inf)
        for P0, P1 in ((A, B), (B, C), (C, A)):
            e = P1 - P0
            t = np.clip(np.einsum("ij,ij->i", p - P0, e) / np.einsum("ij,ij->i", e, e), 0, 1)
            d = np.minimum(d, np.linalg.norm(P0 + t[:, None] * e - p, axis=1))
        best[i] = d.min()
    return best


@pytest.mark.parametrize("name", ["sphere", "holed_sheet", "open_block", "non_manifold"])
def test_pseudo_normals_where_needed_equal_the_whole_pass(name):
    """The vertex normals and opposite faces that ``ClosestPoints`` computes for the vertices
    and faces asked only: the same numbers as the whole-mesh kernels of ``pseudo_normals``
    (the same sums in the same order; -1 on open and non-manifold edges)."""
    from stelaevis._core import _mesh_kernels as mk
    from stelaevis._core.rays import face_normals

    if name == "non_manifold":
        V, F = _plane_with_holes(9, 1.0)
        # a fin on an inner edge (three faces), a face repeating a vertex, a lone face
        V = np.vstack([V, [[0.3, 0.2, 2.0], [30.0, 30.0, 0.0], [31.0, 30.0, 0.0]]])
        e = F[10, :2]
        F = np.vstack([F, [e[0], e[1], len(V) - 3], [F[20, 0], F[20, 0], F[20, 1]],
                       [len(V) - 2, len(V) - 1, F[0, 0]]])
    else:
        V, F = _meshes()[name]
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    fn = face_normals(V, F)
    vn = mk.angle_weighted_normals(V, F, fn)
    opp = mk.opposite_faces(F, len(V))
    cp = ClosestPoints(V, F, fn)
    vids = np.arange(len(V))
    np.testing.assert_array_equal(cp.vertex_normals(vids), vn)
    f = np.repeat(np.arange(len(F)), 3)
    k = np.tile(np.arange(3), len(F))
    np.testing.assert_array_equal(cp.opposite(f, k), opp[f, k])
    assert (opp >= 0).any() and (opp == -1).any() == (name != "sphere")


def test_near_cells_match_a_kd_tree():
    """The lattice cells near the open-edge points (the extension's queried cells): the same
    as a k-d tree's bounded query of every cell centre."""
    from scipy.spatial import cKDTree

    from stelaevis.occlusion._closest_kernels import near_cells

    rng = np.random.default_rng(5)
    P = rng.uniform(-5, 25, size=(300, 3))
    origin, step, n, bound = np.array([0.3, -0.2, 0.1]), 0.8, 24, 2.7
    got = near_cells(P, origin, step, n, bound)
    c = origin + np.argwhere(np.ones((n, n, n), dtype=bool)) * step
    d, _ = cKDTree(P).query(c, distance_upper_bound=bound)
    ref = np.isfinite(d).reshape(n, n, n)
    assert 0 < ref.mean() < 1
    np.testing.assert_array_equal(got, ref)


def _plane_with_holes(n=41, spacing=1.0):
    g = (np.arange(n) - (n - 1) / 2) * spacing
    X, Y = np.meshgrid(g, g)
    V = np.c_[X.ravel(), Y.ravel(), 0.1 * np.sin(X.ravel() / 3) * np.cos(Y.ravel() / 4)]
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    F = np.r_[np.c_[i.ravel(), i.ravel() + 1, i.ravel() + n + 1],
              np.c_[i.ravel(), i.ravel() + n + 1, i.ravel() + n]]
    c = V[F].mean(axis=1)
    keep = (np.hypot(c[:, 0] - 6, c[:, 1] - 4) > 4) & (np.hypot(c[:, 0] + 8, c[:, 1] + 5) > 3)
    return V, F[keep]


def _open_block():
    block = synthetic.carved_block((40.0, 30.0), 0.5, 10.0, groove_width=2.0, seed=1)
    return synthetic.open_scan(block, holes=np.array([[5.0, 4.0], [-8.0, -6.0]]),
                               hole_radius=np.array([3.0, 4.0]), cut=5.0)


def _meshes():
    return {
        "sphere": triangles(synthetic.sphere(R=8.0, spacing=0.8)),
        "holed_sheet": _plane_with_holes(),
        "open_block": triangles(_open_block()),
    }


def _queries(V, F, rng, n=4000):
    """Near the surface (vertices, edge midpoints, face points, lifted along the normal by
    0 or a little), exactly above vertices and edges, and far (the box widened by its size)."""
    vn = vertex_normals(V, F)
    ell = float(np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean())
    e, _ = unique_edges(F)
    k = rng.integers(0, len(V), n)
    above_v = V[k] + vn[k] * rng.choice([0.0, 0.3, 2.0], n)[:, None] * ell
    j = rng.integers(0, len(e), n)
    mid = 0.5 * (V[e[j, 0]] + V[e[j, 1]])
    above_e = mid + 0.5 * (vn[e[j, 0]] + vn[e[j, 1]]) * rng.choice([0.0, 0.5], n)[:, None] * ell
    f = rng.integers(0, len(F), n)
    w = rng.dirichlet(np.ones(3), n)
    face = np.einsum("ij,ijk->ik", w, V[F[f]]) + rng.normal(0, ell, (n, 3))
    lo, hi = V.min(0), V.max(0)
    far = lo - (hi - lo) + 3 * (hi - lo) * rng.uniform(size=(n, 3))
    return np.vstack([above_v, above_e, face, far])


@pytest.mark.parametrize("name", ["sphere", "holed_sheet", "open_block"])
def test_closest_matches_brute_force(name):
    """The distance is the exact one (float64), the point lies on the named face at it."""
    V, F = _meshes()[name]
    rng = np.random.default_rng(1)
    q = _queries(V, F, rng, n=60)
    got = ClosestPoints(V, F).closest(q)
    ref = _brute(V, F, q)
    assert np.abs(got["distance"] - ref).max() <= 1e-9 * (1 + np.abs(q).max())
    assert np.allclose(np.linalg.norm(got["points"] - q, axis=1), got["distance"], atol=1e-12)
    # the point is the barycentric point of its face, inside the face
    uv = got["uv"]
    assert uv.min() >= 0 and (uv.sum(axis=1) <= 1 + 1e-12).all()
    tri = V[F[got["face"]]]
    p = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
    assert np.allclose(p, got["points"], atol=1e-12)


@pytest.mark.parametrize("name", ["sphere", "holed_sheet", "open_block"])
def test_closest_matches_embree(name):
    V, F = _meshes()[name]
    rng = np.random.default_rng(2)
    q = _queries(V, F, rng)
    got = ClosestPoints(V, F).closest(q)
    ref = RayScene(V, F).closest(q)
    D = np.linalg.norm(V - V.mean(axis=0), axis=1).max()
    rho = np.linalg.norm(q - V.mean(axis=0), axis=1)
    delta = 8 * 2.0**-24 * (D + rho)
    assert np.all(np.abs(got["distance"] - ref["distance"]) <= delta)
    # the same point, whichever face is named (the queries above vertices and edges are ties
    # of the incident faces by design): a point s from the true one on a surface at most flat
    # is at least d + s² / (2d) away, so Embree's is within sqrt(2 d δ) + δ of ours; except
    # where the surface curves towards the point (a groove's bottom seen from above it, a
    # sheet's two sides) and another piece of it is as near (within δ: the distance test
    # above holds there too), a near-tie that may name another point (0.2 % of these queries
    # on the open block, 0.06 % on the sheet, none on the sphere, all of them lifted above
    # vertices or edges)
    tol_p = np.sqrt(2 * got["distance"] * delta) + delta
    far = np.linalg.norm(got["points"] - ref["points"], axis=1) > tol_p
    assert far.mean() < 0.01


def test_degenerate_and_tiny_meshes():
    """A zero-area face (collinear corners) takes its edges' nearest point; one face only."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2], [0, 1, 3]])
    q = np.array([[3.0, 0.5, 0.0], [0.5, 0.2, 1.0], [1.5, -1.0, 0.0]])
    got = ClosestPoints(V, F).closest(q)
    assert np.allclose(got["distance"], [np.hypot(1.0, 0.5), 1.0, 1.0], atol=1e-12)
    assert np.allclose(got["points"][[0, 2]], [[2.0, 0, 0], [1.5, 0, 0]], atol=1e-12)
    one = ClosestPoints(V, F[:1]).closest(q)
    assert np.allclose(one["distance"], [np.hypot(1.0, 0.5), np.hypot(0.2, 1.0), 1.0],
                       atol=1e-12)


def _bench_open(vertices):
    """The open object of ``bench/occlusion.py`` (the carved block's open scan, five holes,
    cut sides, no back), at ``vertices``."""
    return triangles(synthetic.carved_block_pair(vertices)[1])


def _open_meshes(name):
    if name == "bench_open":
        return _bench_open(100_000), 10.0
    if name == "open_block":
        return triangles(_open_block()), 4.0
    return _plane_with_holes(81, 0.5), 3.0


def _tol_f(V, r, h):
    """The solid-fraction tolerance of the open exact VO, compiled vs Embree (see below)."""
    D = np.linalg.norm(V - V.mean(axis=0), axis=1).max()
    lo, hi = V.min(0), V.max(0)
    length = float((hi - lo).max()) + 2 * (int(np.ceil(r / h + 0.5)) + 4) * h
    delta = 8 * 2.0**-24 * (D + length)
    return 3 * (delta / h) / (r / h) + delta / h + 3e-6


@pytest.mark.parametrize("name", ["open_block", "holed_sheet",
                                  pytest.param("bench_open", marks=pytest.mark.slow)])
def test_open_exact_vo_compiled_closest_matches_embree(name, monkeypatch):
    """The open exact VO with the lattice crossings and the compiled closest points against
    the Embree path (COMPILED_CLOSEST off): the same VO within the float32 error of Embree's
    crossings (tests/core/test_exact_columns.py: tol_f = 3 δu / R + 3e-6) and of its closest
    points (each moves ψ by at most δ, so each extension voxel's occupancy by δ / h, and the
    ball's solid fraction by at most δ / h)."""
    (V, F), r = _open_meshes(name)
    a = exact_volumetric_obscurance(V, F, r)
    monkeypatch.setattr(exact, "COMPILED_CLOSEST", False)
    b = exact_volumetric_obscurance(V, F, r)
    assert a["open_mesh"] and b["open_mesh"]
    tol_f = _tol_f(V, r, a["voxel"])
    fa, fb = a["solid_fraction"], b["solid_fraction"]
    assert np.abs(fa - fb).max() <= tol_f
    rel = np.abs(a["vo"] - b["vo"]) / b["vo"]
    assert np.all(rel <= tol_f / (fb * (1 - fb)))


def test_open_exact_vo_builds_no_scene_and_one_tree():
    """The default VO of an open mesh builds no ray scene in its context; its closest-point
    tree is built once and kept for another radius; the values are those of the Embree path
    (a ray scene given) within the tolerance of the test above."""
    import stelaevis
    from stelaevis._core.context import context_of

    m = _open_block()
    V, F = triangles(m)
    out = stelaevis.ambient_occlusion(m, method="vo", radius=4.0)
    ctx = context_of(V, F)
    assert ctx.get("ray_scene") is None and ctx.get("tracer_base") is None
    cp = ctx.get("closest_points")
    assert cp is not None and cp.built
    tree = cp.build()
    stelaevis.ambient_occlusion(m, method="vo", radius=3.0)
    assert ctx.get("closest_points") is cp and cp.build() is tree
    ref = exact_volumetric_obscurance(V, F, 4.0, scene=RayScene(V, F))
    fb = ref["solid_fraction"]
    got = np.asarray(out.point_data["vo"])
    assert np.all(np.abs(got - ref["vo"]) / ref["vo"] <= _tol_f(V, 4.0, ref["voxel"])
                  / (fb * (1 - fb)))
    assert np.asarray(out.point_data["open_border"]).any()


def test_fresh_process_open_exact_vo_imports_no_open3d():
    """A fresh process's default VO on an open mesh with holes never imports Open3D."""
    import os
    import subprocess
    import sys

    code = ("import sys, numpy as np, stelaevis\n"
            "from stelaevis import synthetic\n"
            "b = synthetic.carved_block((40.0, 30.0), 0.5, 10.0, groove_width=2.0, seed=1)\n"
            "m = synthetic.open_scan(b, holes=np.array([[5.0, 4.0]]), hole_radius=3.0, cut=5.0)\n"
            "out = stelaevis.ambient_occlusion(m, method='vo', radius=4.0)\n"
            "assert np.isfinite(out.point_data['vo']).all()\n"
            "assert out.point_data['open_border'].any()\n"
            "print('open3d' in sys.modules)\n")
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "False"
