"""Occlusion up to the open border (issue 15): an open scan gives what the closed object gives.

Every method, on a carved block with holes and cut sides versus the same block closed, and on
a plane with a hole (analytic values at every vertex, rim included).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from stelaevis import synthetic as S
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.context import context_of
from stelaevis.evaluate import wasserstein
from stelaevis.occlusion import ambient as O

R = 5.0
BANDS = [(0.0, 0.25), (0.25, 0.5), (0.5, 1.0)]     # distance to the open edge, in r


@pytest.fixture(scope="module")
def block():
    closed = S.carved_block((80.0, 60.0), 1.0, 30.0, seed=1)
    P = np.asarray(closed.points)
    tree = cKDTree(P[np.asarray(closed.point_data[N.TRUE_DEPTH]) > 0, :2])
    holes = []     # hole centres whose disc (radius 6) stays r clear of the carvings
    for hx in np.arange(-30.0, 31.0, 4.0):
        for hy in np.arange(-20.0, 21.0, 4.0):
            if tree.query([hx, hy])[0] > 6.0 + R and \
                    all(np.hypot(hx - a, hy - b) > 20 for a, b in holes):
                holes.append((hx, hy))
    assert len(holes) >= 2
    op = S.open_scan(closed, holes=holes[:2], hole_radius=[6.0, 4.0], cut=15.0)
    Vc, Fc = meshutil.triangles(closed)
    Vo, Fo = meshutil.triangles(op)
    src = np.asarray(op.point_data[S.SOURCE_INDEX])
    front = np.asarray(closed.point_data[S.SLAB_TOP])[src] == 1
    d = meshutil.distance_to_boundary(Vo, Fo)
    rng = np.random.default_rng(0)
    near = np.flatnonzero(front & (d < R))
    near = np.sort(rng.choice(near, min(1500, len(near)), replace=False))
    return dict(closed=closed, open=op, Vc=Vc, Fc=Fc, Vo=Vo, Fo=Fo, src=src, d=d, near=near)


def _run(m, V, F, idx, nrm):
    if m == "vo":
        return O.volumetric_obscurance(V, F, R, 64, vertices=idx, normals=nrm)["vo"]
    if m == "ao_sphere":
        return O.sphere_ao(V, F, R, 256, vertices=idx)
    if m == "ao_hemisphere":
        return O.sphere_ao(V, F, R, 256, vertices=idx, hemisphere=True, normals=nrm,
                           _tag=m)
    if m == "svf":
        return O.sky_view_factor(V, F, R, vertices=idx, normals=nrm)
    if m in ("po", "no"):
        return O.openness(V, F, R, vertices=idx, normals=nrm, negative=m == "no")
    return O.global_illumination(V, F, vertices=idx, lights=256, radius=R)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["vo", "ao_sphere", "ao_hemisphere", "svf", "po", "no",
                                    "gi"])
def test_open_block_matches_closed_up_to_the_border(block, method):
    b = block
    # vertex-normal frames on both: the same hashed samples at the same vertex, so the
    # difference is the open-border treatment, not Monte Carlo noise between two frames
    no_ = context_of(b["Vo"], b["Fo"]).vertex_normals
    nc = context_of(b["Vc"], b["Fc"]).vertex_normals
    idx = b["near"]
    a = _run(method, b["Vo"], b["Fo"], idx, no_)
    c = _run(method, b["Vc"], b["Fc"], b["src"][idx], nc)
    err = np.abs(a - c) / np.abs(c)
    d = b["d"][idx]
    for lo, hi in BANDS:
        k = (d >= lo * R) & (d < hi * R)
        assert k.sum() > 50
        # measured means 0.04-2.0 %; the hole's missing roughness (0.15 mm) is the limit
        assert err[k].mean() < 0.025, (method, lo, hi, err[k].mean())
    far = d >= 0.25 * R
    # measured maxima beyond r/4: VO 2.7 %, AO 3.2 %, GI 2.3 %, the others < 1.7 %
    assert err[far].max() < 0.05, (method, err[far].max())


@pytest.mark.slow
def test_exact_vo_open_block_matches_closed_up_to_the_border(block):
    """The exact VO (the default of method="vo") on the open block within 2 % of the closed."""
    from stelaevis.occlusion.exact import exact_volumetric_obscurance

    b = block
    a = exact_volumetric_obscurance(b["Vo"], b["Fo"], R)["vo"]
    c = exact_volumetric_obscurance(b["Vc"], b["Fc"], R)["vo"][b["src"]]
    err = np.abs(a - c) / np.abs(c)
    d = b["d"]
    front = np.asarray(b["closed"].point_data[S.SLAB_TOP])[b["src"]] == 1
    for lo, hi in BANDS:
        k = front & (d >= lo * R) & (d < hi * R)
        assert k.sum() > 100
        # measured means 1.45 / 0.61 / 0.13 %: the hole's missing roughness is the limit
        assert err[k].mean() < 0.02, (lo, hi, err[k].mean())
    # measured maxima 2.5 % (r/4-r/2), 0.7 % (r/2-r); beyond r at most 0.3 % (the kernel's
    # reach of r + 2.5 h): before the extension, block corners 12 mm from a hole were 5-8 % off,
    # as one missed crossing of a column grazing the rough front left the rest of it solid
    assert err[front & (d >= 0.25 * R)].max() < 0.05
    assert err[front & (d >= R)].max() < 0.01


def test_exact_vo_plane_with_holes_analytic_at_every_vertex(holed_plane):
    """Exact VO of a plane with two holes (and its outline): 1 at every vertex, rims included,
    also for the plane tilted to every grid axis; the tolerance is the exact VO's
    discretisation of a plane at h = r/10 (docs/exact_vo.md: within 0.2 %)."""
    from stelaevis.occlusion.exact import exact_volumetric_obscurance

    V, F = holed_plane
    c, s = np.cos([0.5, 0.3]), np.sin([0.5, 0.3])
    tilt = np.array([[c[1], 0, s[1]], [0, 1, 0], [-s[1], 0, c[1]]]) @ \
        np.array([[1, 0, 0], [0, c[0], -s[0]], [0, s[0], c[0]]])
    for P in (V, V @ tilt.T):
        out = exact_volumetric_obscurance(P, F, R)
        assert out["open_border"].mean() > 0.3      # the holes and the outline
        np.testing.assert_allclose(out["vo"], 1.0, atol=2e-3)


def test_exact_vo_occupancy_of_a_plane_with_holes_is_the_half_space(holed_plane):
    """The brick occupancy of the holed plane z = 0 is the half space z < 0, voxel for voxel,
    under the holes and beyond the outline too (clip(½ − z/h, 0, 1) for an axis-aligned
    plane); the columns alone (no extension) leave the hole's columns empty."""
    from stelaevis._core.rays import RayScene
    from stelaevis.occlusion import exact as X

    V, F = holed_plane
    edges, counts = meshutil.unique_edges(F)
    h, rk, Sz = 0.5, 11, 96
    g0 = np.array([-24.0, -24.0, -24.0]) + X._JITTER * h
    grid = X._Grid(g0=g0, h=h, rk=rk, B=Sz - 3 - 2 * rk, S=Sz,
                   start=V.min(0) - (rk + 4) * h, length=V.max(0) - V.min(0) + 2 * (rk + 4) * h)
    scene = RayScene(V, F)
    ext = X._extension(V, F, scene, edges[counts == 1], R, h, rk, 1.0, None)
    corner = np.zeros(3, dtype=np.int64)
    occ = X.brick_occupancy(scene, grid, corner, closed=False, extension=ext)
    z = g0[2] + np.arange(Sz) * h
    truth = np.clip(0.5 - z / h, 0.0, 1.0)
    np.testing.assert_allclose(occ, np.broadcast_to(truth, occ.shape), atol=1e-5)
    cols = X.brick_occupancy(scene, grid, corner, closed=False, fill_unknown=False)
    assert np.abs(cols - truth).max() == pytest.approx(1.0)


def test_untreated_border_was_wrong(block):
    """The same comparison without the treatment: the fix is what makes the test pass."""
    b = block
    idx = b["near"][b["d"][b["near"]] < 0.25 * R]
    tr = O._context_tracer(context_of(b["Vo"], b["Fo"]), R)
    P = tr.Vc[idx]
    n = context_of(b["Vo"], b["Fo"]).vertex_normals[idx]
    # anchors above the rim, samples 0.6 r below it: the crossing logic alone says "free"
    A = (P + 1e-3 * n).astype(np.float32)
    S_ = (P - 0.6 * R * n).astype(np.float32)
    Rb = np.hstack([A, S_ - A])
    free_rays = tr.point_rays_outside(Rb)
    free_side = ~tr.side_inside(S_)
    assert free_rays.mean() > free_side.mean() + 0.2
    assert free_side.mean() < 0.05


@pytest.fixture(scope="module")
def holed_plane():
    m = S.punch_holes(S.plane(40.0, 1.0), [(0.0, 0.0), (10.0, 9.0)], [5.0, 3.0])
    V, F = meshutil.triangles(m)
    return V, F


def test_plane_with_holes_analytic_at_every_vertex(holed_plane):
    V, F = holed_plane
    out = O.ambient_occlusion(_poly(V, F), method=["vo", "svf", "po", "gi"],
                              radius=R, samples=32)
    border = out.point_data[N.OPEN_BORDER] == 1
    assert border.mean() > 0.3          # the holes and the outline: a third of the plane
    # a plane continued past its open edges: VO 1, SVF 1, PO π/2, GI 1/2 everywhere
    np.testing.assert_allclose(out.point_data[N.VO], 1.0, atol=2e-3)
    np.testing.assert_allclose(out.point_data[N.SVF], 1.0, atol=1e-6)
    np.testing.assert_allclose(out.point_data[N.PO], np.pi / 2, atol=(np.pi / 2) / 17 / 2 ** 4)
    np.testing.assert_allclose(out.point_data[N.GI], 0.5, atol=8 / 1024)


def test_plane_with_holes_sphere_ao(holed_plane):
    V, F = holed_plane
    n = 400
    a = O.sphere_ao(V, F, R, n)
    # binomial: 4σ of one vertex at A = ½
    assert np.abs(a - 0.5).max() < 4 * np.sqrt(0.25 / n) + 0.01
    h = O.sphere_ao(V, F, R, n, hemisphere=True)
    np.testing.assert_allclose(h, 1.0, atol=1e-9)


def _poly(V, F):
    import pyvista as pv

    return pv.PolyData(V, np.c_[np.full(len(F), 3), F].ravel())


# every method of issue 15, exact VO (the default of "vo") and the sampled one included
W1_METHODS = [("vo", {}), ("vo", {"samples": 16}), ("ao_sphere", {}), ("ao_hemisphere", {}),
              ("svf", {}), ("po", {}), ("gi", {"lights": 256})]


def _w1_ratios(values, carved, front, far):
    """W1 over the front / W1 away from the borders: standardised, and in the values' unit."""
    std = wasserstein(values, carved, reliable=front) / wasserstein(values, carved, reliable=far)
    raw = (wasserstein(values, carved, reliable=front, standardize=False)
           / wasserstein(values, carved, reliable=far, standardize=False))
    return std, raw


@pytest.mark.slow
@pytest.mark.parametrize("method, kw", W1_METHODS)
def test_open_block_w1_as_the_closed_block(block, method, kw):
    """Issue 15 'done when' on the open block: its front vertices separate carved from uncarved
    as the closed block's do, the vertices within r of the holes included.

    The ratio W1(all front) / W1(away from the borders) is the closed block's own on the same
    vertices (measured 0.93 for sphere AO to 1.03 for SVF, open and closed within 0.004): the
    border band is not a random sample of the face (no carvings by the holes; the front's
    convex edges, VO up to 7, are all "away"), so that ratio measures the stone as much as
    the border treatment, and the open scan must reproduce it, not 1.
    """
    b = block
    src = b["src"]
    carved = np.asarray(b["closed"].point_data[N.CARVED_MASK])[src].astype(bool)
    front = np.asarray(b["closed"].point_data[S.SLAB_TOP])[src] == 1
    name = O.ARRAY_NAMES[method]
    out = O.ambient_occlusion(b["open"], method=method, radius=R, **kw)
    ref = O.ambient_occlusion(b["closed"], method=method, radius=R, **kw)
    a = np.asarray(out.point_data[name])
    c = np.asarray(ref.point_data[name])[src]
    far = front & (out.point_data[N.OPEN_BORDER] == 0)
    assert (front & ~far).sum() > 300
    wa, wc = (wasserstein(x, carved, reliable=front) for x in (a, c))
    assert abs(wa / wc - 1) < 0.01, (method, wa, wc)
    ra, rc = _w1_ratios(a, carved, front, far)[0], _w1_ratios(c, carved, front, far)[0]
    assert abs(ra - rc) < 0.01, (method, ra, rc)


@pytest.fixture(scope="module")
def holed_stela():
    from stelaevis import family

    return family.build("stela_flat", "holes")      # 200 x 300 mm face, 3 holes, no back


def _stand_in(V, values, carved, border):
    """The values with each border vertex's replaced by its nearest non-border vertex's of
    the same class: what a border treatment that makes the band look like the rest of the
    face would give (deterministic)."""
    out = values.copy()
    for cls in (False, True):
        sel = np.flatnonzero(border & (carved == cls))
        pool = np.flatnonzero(~border & (carved == cls))
        if len(sel):
            out[sel] = values[pool[cKDTree(V[pool]).query(V[sel])[1]]]
    return out


@pytest.mark.slow
def test_done_when_w1_with_the_borders_as_without(holed_stela):
    """Issue 15 'done when' on an open stela with holes (the face only, 23 % of it within
    r = 10 mm of the outline or a hole): for every method the carved/uncarved W1 over all
    vertices is within 5 % of the W1 away from the borders.

    In the values' unit (``standardize=False``): adding border vertices whose values follow
    the rest of the face leaves both class distributions, and so W1, unchanged. The
    standardised W1 is divided by the pooled standard deviation, which depends on the class
    mix: the band holds 1.1 % carved vertices against 7.0 % on the face, so the standardised
    ratio is 1.08-1.10 even for a perfect band (the stand-in below gives the same), and it is
    compared with the stand-in's. Measured: unit ratios 0.96 (sphere AO) to 0.99,
    standardised / stand-in 0.97 (sphere AO) to 1.002.
    """
    m = holed_stela
    carved = np.asarray(m.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    V = np.asarray(m.points)
    allv = np.ones(len(V), dtype=bool)
    for method, kw in W1_METHODS:
        out = O.ambient_occlusion(m, method=method, radius=10.0, **kw)
        v = np.asarray(out.point_data[O.ARRAY_NAMES[method]])
        border = out.point_data[N.OPEN_BORDER] == 1
        assert 0.15 < border.mean() < 0.35
        std, raw = _w1_ratios(v, carved, allv, ~border)
        assert 0.95 <= raw <= 1.05, (method, kw, raw)
        ideal = _w1_ratios(_stand_in(V, v, carved, border), carved, allv, ~border)[0]
        assert 0.95 <= std / ideal <= 1.05, (method, kw, std, ideal)


def test_side_test_exact_at_the_edges_and_corners_of_a_box():
    """The nearest-point test with pseudo-normals classifies points around a box exactly,
    also those nearest to an edge or a corner (where one face's normal would be wrong)."""
    from stelaevis.occlusion._inside import Tracer

    V, F = meshutil.triangles(S.box((20.0, 16.0, 12.0), spacing=2.0))
    tr = Tracer(V, F, winding_radius=10.0)
    rng = np.random.default_rng(3)
    q = rng.uniform(-16, 16, size=(20000, 3))
    half = np.array([10.0, 8.0, 6.0])
    # signed distance to the box: keep points more than 1e-3 mm from its surface
    out_d = np.linalg.norm(np.maximum(np.abs(q) - half, 0), axis=1)
    in_d = np.min(half - np.abs(q), axis=1)
    inside = np.all(np.abs(q) < half, axis=1)
    keep = np.where(inside, in_d, out_d) > 1e-3
    got = tr.side_inside(q[keep] - tr.center)
    np.testing.assert_array_equal(got, inside[keep])
    # points nearest to an edge or a corner are many of them
    near_feature = (~inside[keep]) & (np.sum(np.abs(q[keep]) > half, axis=1) >= 2)
    assert near_feature.sum() > 2000


def test_skirt_stops_across_a_hole():
    """The skirt of a hole of radius a reaches past its middle but not to the far rim."""
    from stelaevis.occlusion._inside import Skirt

    a = 5.0
    m = S.punch_holes(S.plane(60.0, 0.5), [(0.0, 0.0)], a)
    V, F = meshutil.triangles(m)
    be = meshutil.boundary_edges(F)
    sk = Skirt(V, F, be, 20.0, np.zeros(3))
    P = sk.points.astype(np.float64)
    rim = np.hypot(P[:, 0], P[:, 1]) < 10.0
    n = len(P) // 4
    base, tip = P[:n], P[2 * n:3 * n]        # rim points and their band ends (first corners)
    reach = np.linalg.norm(tip - base, axis=1)[rim[:n]]
    # 4a/3 less one sample step (20/16 mm) for most; the jagged rim's corners stop at 5 mm
    assert reach.min() >= 0.75 * a and reach.max() < 2 * a
    assert 4 * a / 3 - 1.25 <= np.median(reach) <= 4 * a / 3
    np.testing.assert_allclose(P[:, 2], 0.0, atol=1e-9)   # in the plane
    outer = ~rim[:n]
    assert np.allclose(np.linalg.norm(tip - base, axis=1)[outer], 20.0)   # the outline: full
