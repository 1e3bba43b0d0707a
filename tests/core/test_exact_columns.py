"""The exact VO's compiled column crossings on closed meshes (``exact.LatticeColumns``) against
Embree's (:func:`stelaevis._core.rays.crossings`, the path of open meshes).

Tolerances, from float32 (Embree) against float64 (the rasteriser): Embree takes vertices and
ray origins as float32 in the frame of the vertex centroid and returns t in float32, so each of
its crossings lies up to δx = 8 · 2⁻²⁴ · (D + L) off the exact one (D the largest distance of a
vertex from the centroid, L the column length; eight roundings: the vertices, the origin, the
direction and the intersection's own edge functions, division and t·|d|). In
voxel units δu = δx / h. A crossing moved by δu changes its voxel's occupancy by at most δu, and
a ball of radius R voxels holds at most a · π R² crossed voxels per sweep for a surface of area
a · π R² inside it (a ≤ 4 on these meshes: a plane has 1, the carved block's grooves and
roughness a bit more), of a ball volume 4/3 π R³: |Δ f_solid| ≤ 0.75 a δu / R, plus the float32
rounding of the two FFT convolutions (≈ 6e-8 · log2(S³) ≈ 1.3e-6 each, of the ball's volume):
tol_f = 3 δu / R + 3e-6. VO = (1 − f) / f, so |ΔVO| / VO ≤ tol_f / (f (1 − f)).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core.meshutil import signed_volume, triangles
from stelaevis._core.rays import RayScene, crossings
from stelaevis.occlusion import exact
from stelaevis.occlusion.exact import (
    LatticeColumns,
    _Grid,
    brick_occupancy,
    exact_volumetric_obscurance,
)


def _delta_x(V, length):
    """δx of the module docstring: Embree's float32 position error of one crossing, mm."""
    D = np.linalg.norm(V - V.mean(axis=0), axis=1).max()
    return 8 * 2.0**-24 * (D + float(np.max(length)))


def _meshes():
    return {
        "sphere": (synthetic.sphere(R=12.0, spacing=0.6), 3.0),
        "box": (synthetic.box(size=(23.0, 17.0, 11.0), spacing=1.3), 3.0),
        "carved_block": (synthetic.carved_block((40.0, 30.0), 0.5, 12.0, groove_width=3.0,
                                                seed=3), 4.0),
    }


def _grid(V, h, S):
    lo, hi = V.min(0), V.max(0)
    g0 = lo - 2.0 * h + exact._JITTER * h
    margin = 4 * h
    return _Grid(g0=g0, h=h, rk=1, B=S - 5, S=S, start=lo - margin,
                 length=hi - lo + 2 * margin)


@pytest.mark.parametrize("name", ["sphere", "box", "carved_block"])
def test_crossings_match_embree(name):
    """Every column of a brick along each axis: the same crossings (count, sign, face normal
    weight) at the same t within Embree's float32 error δx / L (an ambiguous sign at a
    grazed rim may differ)."""
    m, r = _meshes()[name]
    V, F = triangles(m)
    h = r / 10
    S = 64
    grid = _grid(V, h, S)
    lat = LatticeColumns(V, F, grid)
    rs = RayScene(V, F)
    ii = np.arange(S)
    total = 0
    for a in range(3):
        o1, o2 = (a + 1) % 3, (a + 2) % 3
        # a brick across the middle of the mesh (its columns cross the surface)
        mid = np.floor((V.mean(0) - grid.g0) / h).astype(int) - S // 2
        k1, k2 = int(mid[o1]), int(mid[o2])
        A, Bm = np.meshgrid(grid.g0[o1] + (k1 + ii) * h, grid.g0[o2] + (k2 + ii) * h,
                            indexing="ij")
        o = np.empty((S * S, 3))
        o[:, o1], o[:, o2], o[:, a] = A.ravel(), Bm.ravel(), grid.start[a]
        d = np.zeros((S * S, 3))
        d[:, a] = grid.length[a]
        ref = crossings(rs, o, d, tmax=1.0)
        got = lat.crossings(a, k1, k2, S)
        assert np.array_equal(got.splits, ref.splits)
        assert np.array_equal(got.ray_ids, ref.ray_ids)
        # the sign: the same, but where a column grazes a rim (a crossing through the edge
        # between a wall and a face nearly parallel to the column) float32 and float64 may
        # merge different faces there, and one of them may find the group ambiguous (0)
        diff = got.sign != ref.sign
        assert np.all((got.sign[diff] == 0) | (ref.sign[diff] == 0))
        assert diff.sum() <= max(1, 1e-3 * len(ref.sign))
        tol = _delta_x(V, grid.length) / grid.length[a]
        dt = np.abs(got.t - ref.t)
        assert np.mean(dt <= tol) > 0.999
        # a merged group (a shared edge or vertex, a grazed rim) takes its first hit's t:
        # within the merge window of crossings() of each other
        assert np.all(dt <= tol + 1e-6 + 2e-6 * ref.t)
        # the blend weight n_a² of the crossed face (a shared edge may name either face)
        wg = lat.face_normals[got.faces, a] ** 2
        wr = rs.face_normals[ref.faces, a] ** 2
        assert np.mean(np.abs(wg - wr) < 1e-9) > 0.99
        total += len(ref.t)
    assert total > 1000


def _bench_block(vertices):
    """The closed object of ``bench/occlusion.py``, at ``vertices``."""
    return synthetic.carved_block_pair(vertices)[0], 10.0


@pytest.mark.parametrize("name", ["sphere", "box", "carved_block",
                                  pytest.param("bench_block", marks=pytest.mark.slow)])
def test_occupancy_and_vo_match_embree(name):
    m, r = _bench_block(100_000) if name == "bench_block" else _meshes()[name]
    V, F = triangles(m)
    a = exact_volumetric_obscurance(V, F, r)
    b = exact_volumetric_obscurance(V, F, r, scene=RayScene(V, F))
    assert not a["open_mesh"]
    h = a["voxel"]
    lo, hi = V.min(0), V.max(0)
    length = hi - lo + 2 * (int(np.ceil(r / h + 0.5)) + 4) * h
    tol_f = 3 * (_delta_x(V, length) / h) / (r / h) + 3e-6
    fa, fb = a["solid_fraction"], b["solid_fraction"]
    assert np.abs(fa - fb).max() <= tol_f
    rel = np.abs(a["vo"] - b["vo"]) / b["vo"]
    assert np.all(rel <= tol_f / (fb * (1 - fb)))


def test_brick_occupancy_integrates_to_the_volume():
    """The lattice columns' occupancy of a box (walls off the grid) sums to its volume, as the
    Embree columns' does (tests/core/test_exact_vo.py)."""
    V, F = triangles(synthetic.box(size=(7.3, 5.1, 3.7), spacing=0.7))
    h = 0.25
    S = int(round(12 / h))
    lo, hi = V.min(0), V.max(0)
    g0 = lo - 2.0 + np.array([0.31, 0.27, 0.14]) * h
    grid = _Grid(g0=g0, h=h, rk=1, B=S - 5, S=S, start=lo - 3.0, length=hi - lo + 6.0)
    corner = np.zeros(3, dtype=np.int64)
    occ = brick_occupancy(LatticeColumns(V, F, grid), grid, corner, closed=True)
    ref = brick_occupancy(RayScene(V, F), grid, corner, closed=True)
    assert occ.min() >= 0 and occ.max() <= 1
    assert abs(occ.sum() * h**3 / signed_volume(V, F) - 1) < 1e-2
    assert np.abs(occ - ref).max() <= 4 * _delta_x(V, grid.length) / h + 1e-6


def test_shared_edges_and_vertices_cross_once():
    """Columns exactly through the shared edges and vertices of a grid-aligned box: each
    crossing is counted once (the inclusive edge test hits every incident face, the merge
    keeps one), so the parity of every column is even and the occupancy is the volume."""
    V, F = triangles(synthetic.box(size=(8.0, 6.0, 4.0), spacing=1.0))
    h = 0.5
    S = 40
    lo, hi = V.min(0), V.max(0)
    g0 = lo - 4 * h            # no jitter: columns through the box's vertices and edges
    grid = _Grid(g0=g0, h=h, rk=1, B=S - 5, S=S, start=lo - 3.0, length=hi - lo + 6.0)
    lat = LatticeColumns(V, F, grid)
    for a in range(3):
        cr = lat.crossings(a, 0, 0, S)
        cnt = np.diff(cr.splits)
        assert np.all(cnt % 2 == 0)
        assert np.all(np.isin(cnt, (0, 2)))
        assert cnt.sum() > 0


def test_closed_exact_vo_builds_no_scene():
    """The default exact VO of a closed mesh builds no ray scene in its context (no BVH)."""
    import stelaevis
    from stelaevis._core.context import context_of

    m = synthetic.sphere(R=8.0, spacing=0.8)
    V, F = triangles(m)
    out = stelaevis.ambient_occlusion(m, method="vo", radius=3.0)
    assert context_of(V, F).get("ray_scene") is None
    ref = exact_volumetric_obscurance(V, F, 3.0, scene=RayScene(V, F))["vo"]
    assert np.allclose(out.point_data["vo"], ref, rtol=1e-4)


def test_fresh_process_closed_exact_vo_imports_no_open3d():
    """A fresh process's default VO on a closed mesh never imports Open3D (no ray scene)."""
    import os
    import subprocess
    import sys

    code = ("import sys, numpy as np, stelaevis\n"
            "from stelaevis import synthetic\n"
            "out = stelaevis.ambient_occlusion(synthetic.sphere(R=8.0, spacing=0.8), "
            "method='vo', radius=3.0)\n"
            "assert np.isfinite(out.point_data['vo']).all()\n"
            "print('open3d' in sys.modules)\n")
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "False"
