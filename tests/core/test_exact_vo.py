"""Exact VO (stelaevis.occlusion.exact) against analytic values (ALGORITHMS.md §A5, §D).

Tolerances: the method has no Monte Carlo noise; its error is the discretisation at h = r/10
(≈ 0.2 % of VO at a dimple bottom, 0.01 % on a plane, ≈ 1.5 % at a box corner where V_in(P) is
not smooth) plus the chord error of the fixture meshes (faces lie ≈ spacing²/(8R) inside curved
surfaces, which adds solid: ≈ 0.3 % of VO at a dimple bottom for spacing 0.5 mm).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis._core.meshutil import distance_to_boundary, signed_volume, triangles, vertex_normals
from stelaevis._core.rays import RayScene, crossings
from stelaevis.occlusion.exact import ball_kernel, brick_occupancy, exact_volumetric_obscurance


def _vo_dimple(R, r):
    return (8 * R - 3 * r) / (8 * R + 3 * r)


def _nearest(V, p):
    return int(np.argmin(np.linalg.norm(V - np.asarray(p, float), axis=1)))


# ----------------------------------------------------------------------------- building blocks
def test_ball_kernel_volume_and_symmetry():
    for R in (5.0, 10.0, 7.3):
        K = ball_kernel(R)
        assert abs(K.sum() / (4 / 3 * np.pi * R**3) - 1) < 2e-3
        assert np.allclose(K, K[::-1]) and np.allclose(K, K.transpose(1, 2, 0))
        assert K.min() >= 0 and K.max() <= 1


@pytest.mark.parametrize("fixture, h, tol", [
    ("sphere", 0.5, 1e-2), ("sphere", 0.25, 3e-3), ("box", 0.25, 1e-2)])
def test_occupancy_integrates_to_the_volume(fixture, h, tol):
    """Fractional occupancy sums to the mesh volume (walls off the voxel grid; the box's edge
    voxels, crossed by two sweeps, carry the largest error: O(h²) per unit edge length)."""
    from stelaevis.occlusion.exact import _Grid

    if fixture == "sphere":
        m = synthetic.sphere(R=3.0, spacing=0.3)
    else:
        m = synthetic.box(size=(7.3, 5.1, 3.7), spacing=0.7)
    V, F = triangles(m)
    S = int(round(12 / h))
    lo, hi = V.min(0), V.max(0)
    g0 = lo - 2.0 + np.array([0.31, 0.27, 0.14]) * h
    grid = _Grid(g0=g0, h=h, rk=1, B=S - 5, S=S, start=lo - 3.0, length=hi - lo + 6.0)
    occ = brick_occupancy(RayScene(V, F), grid, np.zeros(3, dtype=np.int64), closed=True)
    assert occ.min() >= 0 and occ.max() <= 1
    assert abs(occ.sum() * h**3 / signed_volume(V, F) - 1) < tol


# ----------------------------------------------------------------------------- analytic values
def test_plane_gives_one():
    V, F = triangles(synthetic.plane(size=30, spacing=0.5))
    out = exact_volumetric_obscurance(V, F, 5.0)
    inner = ~out["open_border"]
    assert inner.sum() > 500
    assert np.abs(out["vo"][inner] - 1).max() < 5e-3
    assert np.abs(out["solid_fraction"][inner] - 0.5).max() < 2e-3
    assert out["voxel"] == pytest.approx(0.5)
    # the flag marks the vertices within r of the open edge (up to the edge sampling, r/80)
    d = distance_to_boundary(V, F)
    clear = np.abs(d - 5.0) > 5.0 / 80
    assert np.array_equal(out["open_border"][clear], d[clear] < 5.0)


@pytest.mark.slow
def test_tilted_plane_gives_one():
    """A plane oblique to every grid axis (all three sweeps contribute)."""
    m = synthetic.height_field(lambda x, y: 0.7 * x + 0.4 * y, size=30, spacing=0.5)
    V, F = triangles(m)
    out = exact_volumetric_obscurance(V, F, 5.0)
    inner = ~out["open_border"]
    assert np.abs(out["vo"][inner] - 1).max() < 5e-3


@pytest.mark.parametrize("r", [5.0, 2.5])
def test_dimple_bottom(r):
    R = 5.0
    V, F = triangles(synthetic.dimple(R=R, size=24, spacing=0.25))
    out = exact_volumetric_obscurance(V, F, r)
    i = _nearest(V, (0, 0, -R))
    assert out["vo"][i] == pytest.approx(_vo_dimple(R, r), rel=1e-2)
    assert out["voxel"] == pytest.approx(r / 10)


def test_box_faces_edges_corners():
    """Closed box, r below the edge spacing: face 1, convex edge 3, corner 7 (§D)."""
    V, F = triangles(synthetic.box(size=(40, 30, 20), spacing=1.0))
    out = exact_volumetric_obscurance(V, F, 4.0)
    assert not out["open_mesh"] and not out["open_border"].any()
    vo = out["vo"]
    for p in [(0, 0, 10), (0, 15, 0), (20, 0, 0), (-5, -15, 3)]:
        assert vo[_nearest(V, p)] == pytest.approx(1.0, abs=3e-3)
    for p in [(20, 0, 10), (0, -15, -10), (-20, 5, 10)]:
        assert vo[_nearest(V, p)] == pytest.approx(3.0, rel=1e-2)
    for p in [(20, 15, 10), (-20, -15, -10), (20, -15, 10)]:
        assert vo[_nearest(V, p)] == pytest.approx(7.0, rel=2.5e-2)


def test_inverted_closed_mesh_is_detected():
    V, F = triangles(synthetic.box(size=(20, 16, 12), spacing=1.0))
    a = exact_volumetric_obscurance(V, F, 3.0)["vo"]
    b = exact_volumetric_obscurance(V, F[:, ::-1], 3.0)["vo"]
    assert np.allclose(a, b)


# ----------------------------------------------------------------------------- open meshes
@pytest.mark.slow
def test_open_with_holes_matches_closed_slab():
    """Open patch (no base) with holes near the dimple vs the closed slab: within 2 % (§0.6)."""
    top = synthetic.dimple(R=5, size=40, spacing=0.5)
    closed = synthetic.slab(top, 8.0)
    holed = synthetic.punch_holes(top, [(11, 0), (-6, -12)], 2.0)
    Vc, Fc = triangles(closed)
    Vo, Fo = triangles(holed)
    src = np.asarray(holed.point_data["source_index"])
    oc = exact_volumetric_obscurance(Vc, Fc, 5.0)
    oo = exact_volumetric_obscurance(Vo, Fo, 5.0)
    assert oo["open_mesh"] and not oc["open_mesh"]
    ok = ~oo["open_border"]
    assert ok.sum() > 2000
    # vertices next to the holes are in the comparison set (the holes are near the feature)
    dist_hole = np.min([np.hypot(Vo[:, 0] - cx, Vo[:, 1] - cy) for cx, cy in [(11, 0), (-6, -12)]],
                       axis=0)
    assert (ok & (dist_hole < 8)).sum() > 100
    rel = np.abs(oo["vo"][ok] / oc["vo"][src[ok]] - 1)
    assert rel.max() < 0.02
    # beyond the kernel's reach (r + 2.5 h) the two are the same to float precision
    far = ok & (distance_to_boundary(Vo, Fo) > 5.0 + 2.5 * 0.5)
    assert np.abs(oo["vo"][far] / oc["vo"][src[far]] - 1).max() < 1e-4


@pytest.mark.slow
def test_holes_are_closed_by_the_nearest_surface_side():
    """Vertices within r of a hole (flagged, but still computed) see the hole closed."""
    top = synthetic.dimple(R=5, size=40, spacing=0.5)
    holes = [(11, 0), (-6, -12)]
    holed = synthetic.punch_holes(top, holes, 2.0)
    Vc, Fc = triangles(synthetic.slab(top, 8.0))
    Vo, Fo = triangles(holed)
    src = np.asarray(holed.point_data["source_index"])
    ref = exact_volumetric_obscurance(Vc, Fc, 5.0)["vo"][src]
    d_hole = np.min([np.hypot(Vo[:, 0] - cx, Vo[:, 1] - cy) - 2 for cx, cy in holes], axis=0)
    d_out = 20 - np.abs(Vo[:, :2]).max(axis=1)
    near = (d_hole < 5) & (d_out > 7)
    assert near.sum() > 300
    closed = exact_volumetric_obscurance(Vo, Fo, 5.0)["vo"]
    well = exact_volumetric_obscurance(Vo, Fo, 5.0, close_holes=False)["vo"]
    # the holes lie in the flat part: the plane continued past their rims is the slab's own
    # surface, so only the discretisation of a plane remains (0.2 %; measured < 5e-5, 3.5 %
    # before 0.3, when the voxels under a hole took the x and y columns' states)
    assert np.abs(closed[near] / ref[near] - 1).max() < 2e-3
    assert np.abs(well[near] / ref[near] - 1).max() > 0.2


def test_open_orientation_from_normals():
    V, F = triangles(synthetic.dimple(R=5, size=24, spacing=0.5))
    vn = vertex_normals(V, F)
    a = exact_volumetric_obscurance(V, F, 5.0)["vo"]
    b = exact_volumetric_obscurance(V, F[:, ::-1], 5.0, normals=vn)["vo"]
    assert np.allclose(a, b)


# ----------------------------------------------------------------------------- tiling
def test_tiling_equals_untiled():
    """Smallest bricks (many tiles, vertices on every brick seam) vs one brick for all."""
    V, F = triangles(synthetic.dimple(R=4, size=16, spacing=0.5))
    big = exact_volumetric_obscurance(V, F, 3.0, voxel=0.5, tile=64)
    assert big["bricks"] == 1
    small = exact_volumetric_obscurance(V, F, 3.0, voxel=0.5, tile=2 * 7 + 11)
    assert small["bricks"] > 20
    assert np.allclose(small["vo"], big["vo"], rtol=2e-5, atol=0)


# ----------------------------------------------------------------------------- line-sampled VO
def _line_vo(scene, P, m, r, n, seed):
    """Reference line-sampled VO (§A5), independent of the voxel code: n area-uniform chords
    along m per vertex, split by oriented crossings on the chord extended by 3r each way."""
    rng = np.random.default_rng(seed)
    nv = len(P)
    rho = r * np.sqrt(rng.random((nv, n)))
    phi = 2 * np.pi * rng.random((nv, n))
    h = np.sqrt(r * r - rho * rho)
    t1 = np.cross(m, [0.6, 0.0, 0.8])
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(m, t1)
    q = (P[:, None] + (rho * np.cos(phi))[..., None] * t1[:, None]
         + (rho * np.sin(phi))[..., None] * t2[:, None])
    a = (q - h[..., None] * m[:, None]).reshape(-1, 3)
    d = (2 * h[..., None] * m[:, None]).reshape(-1, 3)
    ext = 3 * r / np.linalg.norm(d, axis=1)
    c = crossings(scene, a - ext[:, None] * d, d * (1 + 2 * ext)[:, None], tmax=1.0)
    keep = c.sign != 0
    ray, s = c.ray_ids[keep], c.sign[keep]
    T = c.t[keep] * (1 + 2 * ext[ray]) - ext[ray]       # chord parameter
    nr = len(a)
    nxt = np.where(np.r_[ray[1:] != ray[:-1], True], 2.0, np.r_[T[1:], 1.0])
    inside_after = np.where(s == -1, np.clip(nxt, 0, 1) - np.clip(T, 0, 1), 0.0)
    lin = np.bincount(ray, weights=inside_after, minlength=nr)
    cnt = np.bincount(ray, minlength=nr)
    first = np.r_[0, np.cumsum(cnt)][:-1]
    has = cnt > 0
    lin[has] += np.where(s[first[has]] == 1, np.clip(T[first[has]], 0, 1), 0.0)
    L = np.linalg.norm(d, axis=1)
    lin = (lin * L).reshape(nv, n).sum(1)
    return (L.reshape(nv, n).sum(1) - lin) / lin


@pytest.mark.slow
def test_agrees_with_1000_sample_line_vo():
    """Mean of 8 runs of 1000-chord line VO vs exact VO, within 4 standard errors (+0.3 %)."""
    V, F = triangles(synthetic.dimple(R=5, size=30, spacing=0.5))
    out = exact_volumetric_obscurance(V, F, 5.0)
    rho = np.hypot(V[:, 0], V[:, 1])
    sel = np.random.default_rng(3).choice(np.flatnonzero(rho < 9), 40, replace=False)
    scene = RayScene(V, F)
    vn = vertex_normals(V, F)[sel]
    runs = np.array([_line_vo(scene, V[sel], vn, 5.0, 1000, seed) for seed in range(8)])
    mean = runs.mean(axis=0)
    se = runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    ex = out["vo"][sel]
    assert se.max() < 0.02                     # the test has teeth: errors of 2 % would show
    assert np.all(np.abs(mean - ex) < 4 * se + 3e-3 * ex)
    # spread of values: the sample covers the dimple (VO < 0.6), its rim (> 1.3) and the plane
    assert ex.min() < 0.6 and ex.max() > 1.3


# ----------------------------------------------------------------------------- API behaviour
def test_errors_and_progress():
    V, F = triangles(synthetic.plane(size=10, spacing=1.0))
    with pytest.raises(InvalidParameterError, match="radius"):
        exact_volumetric_obscurance(V, F, -1.0)
    with pytest.raises(InvalidParameterError, match="voxel"):
        exact_volumetric_obscurance(V, F, 2.0, voxel=0.0)
    with pytest.raises(InvalidParameterError, match="tile"):
        exact_volumetric_obscurance(V, F, 2.0, tile=20)
    seen = []
    exact_volumetric_obscurance(V, F, 2.0, progress=lambda f, m: seen.append(f))
    assert seen and seen[-1] == pytest.approx(1.0)
    with pytest.raises(Cancelled):
        exact_volumetric_obscurance(V, F, 2.0, progress=lambda f, m: f < 0.5)


# ----------------------------------------------------------------------------- sample stela
@pytest.fixture(scope="module")
def stela_pair():
    from stelaevis import samples

    mo, mc = samples.stela("open"), samples.stela("closed")
    Vo, Fo = triangles(mo)
    Vc, Fc = triangles(mc)
    # h = r/5 keeps this test at a few seconds; the discretisation then costs ~0.5 %
    oo = exact_volumetric_obscurance(Vo, Fo, 10.0, voxel=2.0)
    oc = exact_volumetric_obscurance(Vc, Fc, 10.0, voxel=2.0)
    return mo, Vo, Fo, oo, oc


@pytest.mark.slow
def test_stela_open_matches_closed(stela_pair):
    """Open stela (front only, 3 holes, no base) vs the closed block: within 2 % off borders."""
    mo, Vo, Fo, oo, oc = stela_pair
    assert oo["open_mesh"] and not oc["open_mesh"]
    ok = ~oo["open_border"]
    ci = np.asarray(mo.point_data["closed_index"])
    rel = np.abs(oo["vo"][ok] / oc["vo"][ci[ok]] - 1)
    assert ok.sum() > 0.8 * len(Vo)
    assert rel.max() < 0.02
    # carvings are darker (lower VO) than the uncarved surface
    carved = np.asarray(mo.point_data["carved_mask"]) == 1
    assert np.median(oo["vo"][ok & carved]) < np.median(oo["vo"][ok & ~carved]) - 0.05


@pytest.mark.slow
def test_stela_agrees_with_1000_sample_line_vo(stela_pair):
    """On carved stela vertices: 8 runs of 1000-chord line VO vs exact, within 4 s.e. + 1 %."""
    mo, Vo, Fo, oo, _ = stela_pair
    carved = np.flatnonzero((np.asarray(mo.point_data["carved_mask"]) == 1)
                            & ~oo["open_border"])
    sel = np.random.default_rng(0).choice(carved, 30, replace=False)
    scene = RayScene(Vo, Fo)
    vn = vertex_normals(Vo, Fo)[sel]
    runs = np.array([_line_vo(scene, Vo[sel], vn, 10.0, 1000, seed) for seed in range(8)])
    mean = runs.mean(axis=0)
    se = runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    ex = oo["vo"][sel]
    assert np.all(np.abs(mean - ex) < 4 * se + 1e-2 * ex)
