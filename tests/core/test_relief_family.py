"""Relief extraction with its defaults: data-chosen scale, hysteresis cut, closed = open (issue 14).

Ground truth from :mod:`stelaevis.family` (true height per vertex, mask = |height| > the member's
threshold) and :mod:`stelaevis.synthetic`.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

from stelaevis import family, relief, synthetic
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis.relief._mesh import edge_list
from stelaevis.relief.base import claim_across_creases, crease_split
from stelaevis.relief.extraction import faces_with_relief
from stelaevis.relief.smoothing import connected_to_bucket
from stelaevis.relief.threshold import base_scatter, hysteresis_split


def _iou(a, b):
    a, b = np.asarray(a).astype(bool), np.asarray(b).astype(bool)
    return (a & b).sum() / max((a | b).sum(), 1)


def _path_graph(n):
    i = np.arange(n - 1)
    W = sparse.coo_matrix((np.ones(n - 1), (i, i + 1)), shape=(n, n))
    return (W + W.T).tocsr()


def test_hysteresis_grows_from_seeds_only():
    """A path of heights: the loose level (3 robust SDs of the base) is taken where it joins a
    seed; an isolated excursion beyond it is not."""
    rng = np.random.default_rng(0)
    h = rng.normal(0.0, 0.01, 200)
    h[50:60] = -np.array([0.05, 0.1, 0.3, 0.8, 1.0, 1.0, 0.8, 0.3, 0.1, 0.05])   # a groove
    h[150:153] = -0.045        # beyond the loose level (3 SD), short of the seed level (6 SD)
    seeds = h < -0.5
    base = np.ones(200, dtype=bool)
    base[45:65] = False
    sb = base_scatter(h, base)
    assert sb == pytest.approx(0.01, rel=0.25)
    mask, info = hysteresis_split(h, seeds, "sunken", _path_graph(200), base=base)
    expect = np.zeros(200, dtype=bool)
    expect[50:60] = h[50:60] < -3 * sb
    np.testing.assert_array_equal(mask, expect)
    assert info["loose_limit_mm"] == pytest.approx(3 * sb)
    assert info["detection_limit_mm"] == pytest.approx(6 * sb)      # the seed level
    assert not mask[150:153].any()


def test_auto_scale_recorded_and_user_value_wins():
    sq = synthetic.raised_square(side=6.0, size=40.0, spacing=0.5, noise=0.01)
    out = relief.extract_relief(sq)
    info = relief.relief_info(out)
    ch = info["chosen"]
    assert ch["base_scale"] == "auto" and ch["min_area"] == "auto"
    ss = ch["scale_space"]
    assert info["base_scale_mm"] == pytest.approx(ss["chosen_mm"])
    assert ss["ladder_mm"][0] <= info["base_scale_mm"] <= ss["ladder_mm"][-1]
    assert len(ss["change_ratio"]) == len(ss["ladder_mm"]) - 1
    # min_area: a disc of 1.5 mean edges
    assert info["min_area_mm2"] == pytest.approx(np.pi * (1.5 * info["mean_edge_mm"]) ** 2)
    assert info["method"] == "hysteresis" and info["detection_limit_mm"] > 0
    user = relief.relief_info(relief.extract_relief(sq, base_scale=5.0, min_area=4.0))
    assert user["base_scale_mm"] == 5.0 and user["min_area_mm2"] == 4.0
    assert user["chosen"] == {"base_scale": "user", "min_area": "user"}


def test_auto_scale_follows_the_relief_width():
    """A wider plateau needs (and gets) a larger base scale: at least its half-width."""
    scales = []
    for side, size in ((6.0, 40.0), (20.0, 80.0)):
        sq = synthetic.raised_square(side=side, size=size, spacing=0.5, noise=0.01)
        sc = relief.relief_info(relief.extract_relief(sq))["base_scale_mm"]
        assert sc >= side / 2
        scales.append(sc)
    assert scales[1] > scales[0]


def test_method_option():
    sq = synthetic.raised_square(side=6.0, size=30.0, spacing=0.5)
    old = relief.relief_info(relief.extract_relief(sq, base_scale=3.0, method="mixture"))
    assert old["method"] == "mixture" and old["hysteresis"] is None
    with pytest.raises(InvalidParameterError, match="method"):
        relief.extract_relief(sq, method="otsu")


@pytest.mark.slow
@pytest.mark.parametrize("name,iou_min", [("stela_faint", 0.9), ("coin", 0.9)])
def test_family_member_with_defaults(name, iou_min):
    """Defaults on a member (open, and open with holes): IoU with the truth mask."""
    for variant in ("open", "holes"):
        m = family.build(name, variant)
        out = relief.extract_relief(m)
        iou = _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE])
        assert iou >= iou_min, (variant, iou)
        kind = relief.relief_info(out)["kind"]
        assert kind == ("raised" if name == "coin" else "sunken")


@pytest.mark.slow
def test_deep_carvings_height_error_with_defaults():
    """Median height error on carvings deeper than 1 mm (stela_flat, open): <= 0.15 mm."""
    m = family.build("stela_flat", "open")
    out = relief.extract_relief(m)
    th = np.asarray(m.point_data[N.TRUE_HEIGHT])
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    deep = np.abs(th) > 1.0
    assert np.median(np.abs(h[deep] - th[deep])) <= 0.15
    assert _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE]) >= 0.9


@pytest.mark.slow
def test_closed_equals_open_on_the_carved_face():
    """The carved face of the closed member gets the open scan's mask (IoU >= 0.98) and heights
    (median |dh| <= 0.1 mm); sides and back get no relief."""
    op = family.build("stela_faint", "open")
    cl = family.build("stela_faint", "closed")
    oo, oc = relief.extract_relief(op), relief.extract_relief(cl)
    fi = np.asarray(cl.point_data[family.FRONT_INDEX])
    on = fi >= 0
    mo = np.asarray(oo.point_data[N.RELIEF_MASK]).astype(bool)[fi[on]]
    mc = np.asarray(oc.point_data[N.RELIEF_MASK]).astype(bool)
    assert _iou(mo, mc[on]) >= 0.98
    dh = np.asarray(oo.point_data[N.RELIEF_HEIGHT])[fi[on]] - np.asarray(
        oc.point_data[N.RELIEF_HEIGHT])[on]
    assert np.median(np.abs(dh)) <= 0.1
    assert not mc[~on].any()
    # the closed object's scale is that of its face (the same ladder; the ratios differ a little
    # because the face's border is a crease there: measured 8.8 vs 9.4 mm)
    assert relief.relief_info(oc)["base_scale_mm"] == pytest.approx(
        relief.relief_info(oo)["base_scale_mm"], rel=0.15)


def _grid_edges(nx, ny):
    """Edges of a regular triangulated nx x ny grid (vertex i*ny + j)."""
    idx = np.arange(nx * ny).reshape(nx, ny)
    e = [np.column_stack([idx[:-1, :].ravel(), idx[1:, :].ravel()]),
         np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()]),
         np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()])]
    return np.concatenate(e)


def test_base_residual_membrane_analytic():
    """The membrane of the base residual: a constant base is kept exactly (also over a hole in
    the base, filled from its border), and a sinusoid of wavenumber k is followed with the
    screened-Poisson response 1 / (1 + (k L)^2) of its length L."""
    from stelaevis.relief.heights import base_residual

    nx, ny, a = 240, 60, 0.5
    E = _grid_edges(nx, ny)
    X, Y = np.meshgrid(np.arange(nx) * a, np.arange(ny) * a, indexing="ij")
    x, y = X.ravel(), Y.ravel()
    hole = np.hypot(x - 60.0, y - 15.0) < 8.0
    h = np.where(hole, -2.0, 0.7)                    # a carving in a constant base
    r = base_residual(h, ~hole, E, 1.0, a)
    np.testing.assert_allclose(r, 0.7, atol=1e-5)
    # a sinusoid along x (wavelength 20 mm), no hole; compare the amplitude mid-grid
    lam, L = 20.0, 1.0
    h = np.sin(2 * np.pi * x / lam)
    r = base_residual(h, np.ones_like(h, dtype=bool), E, L, a)
    mid = (x > 30) & (x < 90)
    gain = float(np.sum(r[mid] * h[mid]) / np.sum(h[mid] ** 2))
    # the unit-weight Laplacian of this 6-neighbour grid (deg 6 inside) is ~(3/2) a^2 del^2 in
    # x: the discrete response is 1 / (1 + 4 lam' sin^2(k a / 2) / lam'' ...); within 10 % of
    # the continuous one at k a = 0.16
    k = 2 * np.pi / lam
    assert gain == pytest.approx(1.0 / (1.0 + (k * L) ** 2), rel=0.1)


def test_trim_to_fraction_path():
    """A region of peak p keeps the vertices beyond frac * p that join a seed."""
    from stelaevis.relief.threshold import trim_to_fraction

    h = np.zeros(100)
    h[20:40] = np.concatenate([np.linspace(0.05, 1.0, 10), np.linspace(1.0, 0.05, 10)])
    h[60:70] = 0.3                                  # a lower region: its own peak
    mask = h > 0.01
    seeds = h > 0.25
    out = trim_to_fraction(h, mask, seeds, "raised", _path_graph(100), 0.5)
    np.testing.assert_array_equal(out[20:40], h[20:40] >= 0.5 * np.percentile(h[20:40], 95))
    assert out[60:70].all()                         # a plateau is kept whole
    assert not out[:20].any() and not out[40:60].any()
    assert trim_to_fraction(h, mask, seeds, "raised", _path_graph(100), 0.0) is mask


def test_detection_limit_is_the_shallowest_relief_found():
    """relief_info["detection_limit_mm"]: on a plane with noise s, a groove deeper than the
    reported limit is found, one at half the limit is not (the limit is SEED_K = 6 robust
    scatters of the base: 6 * 0.03 mm here, within the scatter's sampling error)."""
    from stelaevis.relief.threshold import SEED_K

    s = 0.03

    def fn(x, y):
        z = np.zeros_like(x)
        for xc, d in ((-25.0, 1.0), (0.0, 0.3), (25.0, 0.09)):
            z = z - d * np.clip(1.0 - np.abs(x - xc) / 2.0, 0.0, None) * (np.abs(y) < 20)
        return z

    m = synthetic.height_field(fn, (80.0, 60.0), 0.5, noise=s, seed=3)
    out = relief.extract_relief(m, base_scale=6.0)
    info = relief.relief_info(out)
    dl = info["detection_limit_mm"]
    assert dl == pytest.approx(SEED_K * s, rel=0.15)
    # the outline's level is 3 s_b after the base residual, which takes a little of the noise
    # too (the larger scatter, before it, sets the detection limit)
    assert 0.8 * dl / 2 <= info["hysteresis"]["loose_limit_mm"] <= dl / 2 * (1 + 1e-9)
    x = np.asarray(out.points)[:, 0]
    y = np.asarray(out.points)[:, 1]
    mask = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    core = np.abs(y) < 15
    for xc, found in ((-25.0, True), (0.0, True), (25.0, False)):   # 1, 0.3 (1.7 dl), 0.09 mm
        on = core & (np.abs(x - xc) < 0.3)
        assert (mask[on].mean() > 0.9) == found, (xc, mask[on].mean(), dl)


@pytest.mark.slow
@pytest.mark.parametrize("name,iou_min", [("letters", 0.95), ("seal", 0.95),
                                          ("stela_wavy", 0.89), ("rock_panel", 0.75)])
def test_rough_and_clean_members_open(name, iou_min):
    """Defaults on the open variant: the base residual and the per-region cut (issue 14
    deliverable 3). Measured 2026-12-17: letters 0.978 (0.847 before), seal 0.975 (0.922),
    stela_wavy 0.910 (0.861), rock_panel 0.770 (0.050; 0.688 before the seed-area rule and
    the wall extension); the bounds leave room for the CPU-dependent mixture fits (rock_panel:
    its target, 0.75)."""
    m = family.build(name, "open")
    out = relief.extract_relief(m)
    iou = _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE])
    assert iou >= iou_min, iou
    hy = relief.relief_info(out)["hysteresis"]
    if name == "rock_panel":     # the rough panel's outline is noise-limited: both rules act
        assert hy["wall_extension"]["vertices"] > 0
        assert hy["regions_seeds_under_min_area"] > 0
    elif name in ("letters", "seal"):   # clean: the outline stands at the foot already
        assert hy["wall_extension"]["vertices"] == 0


def test_crease_band_moves_only_along_the_edge():
    """A vertex moved to another face's bucket keeps the move only when joined, through moved
    vertices, to that face (the band along the edge); an island (the wall of a letter on the
    face, facing like a side) goes back to the face."""
    old = np.array([5] * 7 + [0] * 3)            # a path: 0-6 the face, 7-9 the side
    new = old.copy()
    new[[2, 3, 6]] = 0                           # 6: the edge row; 2-3: an island
    E = np.column_stack([np.arange(9), np.arange(1, 10)])
    expect = old.copy()
    expect[6] = 0
    np.testing.assert_array_equal(connected_to_bucket(old, new, E), expect)
    # nothing moved: returned as is
    np.testing.assert_array_equal(connected_to_bucket(old, old, E), old)


def test_faint_faces_drop_their_relief():
    """A face keeps its relief only when that relief's median |h| reaches 3 base scatters of
    the face with the most relief: a clean side's 0.05 mm ripple is dropped, a carved side's
    0.8 mm relief is kept."""
    rng = np.random.default_rng(1)
    h = np.concatenate([rng.normal(0.0, 0.1, 1000), rng.normal(0.0, 0.001, 1000),
                        rng.normal(0.0, 0.1, 1000)])
    mask = np.zeros(3000, dtype=bool)
    for lo, depth in ((0, -1.0), (1000, -0.05), (2000, -0.8)):
        h[lo:lo + 100] = depth
        mask[lo:lo + 100] = True
    patches = [np.arange(0, 1000), np.arange(1000, 2000), np.arange(2000, 3000)]
    out = faces_with_relief(h, mask, patches, np.ones(3000))
    expect = mask.copy()
    expect[1000:1100] = False
    np.testing.assert_array_equal(out, expect)
    assert faces_with_relief(h, mask, None, np.ones(3000)) is mask      # one face: as is


def test_thin_disc_face_is_one_patch():
    """The closed coin (1.5 mm thick, base scale 5.4 mm): at the base scale the outer half of the
    face leans to the side; the faces found again at a quarter of it keep the whole face (but
    its outermost 0.5 mm) in one bucket, cut from the side and the back."""
    m = family.build("coin", "closed")
    V, F = meshutil.triangles(m)
    V = V - V.mean(axis=0)
    E = edge_list(F, len(V))
    b, allow, crease = crease_split(V, E, meshutil.vertex_normals(V, F),
                                    meshutil.vertex_areas(V, F), 5.4, 30.0, {})
    fi = np.asarray(m.point_data[family.FRONT_INDEX])
    r = np.linalg.norm(V[:, :2] - V[fi >= 0, :2].mean(axis=0), axis=1)
    inner = (fi >= 0) & (r < 9.5)
    assert allow is not None and crease.any()
    face = np.bincount(b[inner]).argmax()
    assert np.all(b[inner] == face)
    assert not allow[face, b[fi < 0]].any()      # side and back cut from the face


def test_claim_across_creases_rim_wall_analytic():
    """A section through a coin's edge: the face (bucket 5, z up) carries a rim 0.3 mm high to
    its edge; the rim's outer wall (two vertices facing +x, like the side) and the side (x = 4)
    are in the side's bucket 0. The wall stands over the face's base (0.3 and 0.1 mm) and inside
    the side's (-0.5 and -0.2 mm): it joins the face with those heights, one ring per round;
    the corner and the side stay. A concave edge (the other face rising from this one's base,
    on its own base) keeps its vertices, and so does a carving below both bases."""
    X = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0.3], [3, 0, 0.3],      # face, rim plateau
                  [3.5, 0, 0.3], [3.8, 0, 0.1],                           # the rim's outer wall
                  [4, 0, 0], [4, 0, -1], [4, 0, -2]])                     # corner, side
    E = np.column_stack([np.arange(8), np.arange(1, 9)])
    h = np.array([0, 0, 0.3, 0.3, -0.5, -0.2, 0, 0, 0])
    nB = np.array([[0.0, 0, 1]] * 4 + [[1.0, 0, 0]] * 5)
    buckets = np.array([5] * 4 + [0] * 5)
    comp = np.array([0] * 4 + [1] * 5)
    allow = np.eye(6, dtype=bool)
    moved, nb, cp, hh, nn = claim_across_creases(X, E, h, nB, buckets, allow, comp, 0.05)
    np.testing.assert_array_equal(moved, np.isin(np.arange(9), [4, 5]))
    np.testing.assert_array_equal(nb, [5] * 6 + [0] * 3)
    np.testing.assert_array_equal(cp, [0] * 6 + [1] * 3)
    # one step of the face's integration: 0.3 + <(0.5, 0, 0), z>, then 0.3 + (0.1 - 0.3)
    np.testing.assert_allclose(hh[[4, 5]], [0.3, 0.1], atol=1e-12)
    np.testing.assert_allclose(nn[[4, 5]], [[0, 0, 1]] * 2, atol=1e-12)
    # concave edge: the side rises from the face's base (x = 3) on its own base (h = 0)
    Xc = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [3, 0, 1], [3, 0, 2]])
    Ec = np.column_stack([np.arange(5), np.arange(1, 6)])
    hc = np.zeros(6)
    nc = np.array([[0.0, 0, 1]] * 4 + [[-1.0, 0, 0]] * 2)
    bc, cc = np.array([5] * 4 + [1] * 2), np.array([0] * 4 + [1] * 2)
    moved, nb, *_ = claim_across_creases(Xc, Ec, hc, nc, bc, allow, cc, 0.05)
    assert not moved.any() and nb is bc
    # a groove across the edge: below both bases
    hg = h.copy()
    hg[[4, 5]] = -0.5
    Xg = X.copy()
    Xg[[4, 5], 2] = -0.5
    moved, *_ = claim_across_creases(Xg, E, hg, nB, buckets, allow, comp, 0.05)
    assert not moved.any()


def test_base_step_where_a_flat_meets_a_round_analytic():
    """Why the deer stone's flat sides get false relief beside their carvings, near the rounded
    corners: a flat strip meeting an arc of radius R = 30 mm (an extruded section, 1 mm
    spacing, no relief) integrated from its Gaussian-smoothed normals at sigma = 8 mm. The
    smoothing changes a normal field by (sigma^2 / 2) lap n = (sigma^2 / 2) grad div n, so the
    heights carry (sigma^2 / 2) div n: nothing on the plane or on the arc (smoothed normals of
    a circle are exact), but a step of sigma^2 / (2 R) = 1.07 mm across the transition, half of
    it on the flat side within about 2 sigma. The step is the 1-D convolution result for a
    curvature step, (1 - g*) K with K the double integral of kappa, computed here on a fine
    grid (within 5 %: the 3-D kernel on the curved strip and the voxel grid)."""
    from stelaevis.relief.base import base_normals
    from stelaevis.relief.heights import integrate_heights

    R, sp, sig = 30.0, 1.0, 8.0
    s = np.arange(-60.0, 80.0 + 1e-9, sp)
    ang = np.clip(s, 0.0, None) / R
    x = np.where(s < 0, s, R * np.sin(ang))
    y = np.where(s < 0, 0.0, R * (np.cos(ang) - 1.0))
    zs = np.arange(0.0, 60.0 + 1e-9, sp)
    nu, nv = len(s), len(zs)
    V = np.column_stack([np.repeat(x, nv), np.repeat(y, nv), np.tile(zs, nu)])
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a, b = (i * nv + j).ravel(), ((i + 1) * nv + j).ravel()
    F = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, a + 1], 1)])
    E = edge_list(F, len(V))
    vn = meshutil.vertex_normals(V, F)
    vn = vn if vn[:, 1].mean() > 0 else -vn
    ar = meshutil.vertex_areas(V, F)
    nB = base_normals(V, vn, ar, np.full(len(V), sig), [sig])
    h, _ = integrate_heights(V, E, nB, ar)
    h = h.reshape(nu, nv)[:, np.abs(zs - 30) < 10].mean(axis=1)
    h = h - h[np.argmin(np.abs(s + 40))]                  # the flat, 5 sigma from the arc
    # the 1-D prediction on a fine grid (s > 0: the arc)
    t = np.linspace(-100.0, 100.0, 40001)
    K = np.where(t > 0, t ** 2 / (2 * R), 0.0)
    g = np.exp(-0.5 * (t / sig) ** 2)
    g /= g.sum()
    pred = K - np.convolve(K, g, "same")
    step = sig ** 2 / (2 * R)
    assert pred[np.argmin(np.abs(t - 40))] == pytest.approx(-step, rel=1e-3)
    assert pred[np.argmin(np.abs(t))] == pytest.approx(-step / 2, rel=1e-3)
    at = [np.argmin(np.abs(s - v)) for v in (0.0, 40.0)]
    # the sign of h depends on the normals' orientation: compare magnitudes
    np.testing.assert_allclose(np.abs(h[at]), [step / 2, step], rtol=0.05)
    assert np.abs(h[np.abs(s + 40) < 20]).max() < 0.05 * step   # the flat far from the arc


def _strip(R, sp=1.0, length=120.0, height=60.0):
    """An open strip of a cylinder of radius R (axis z), its arc-length coordinate and normals."""
    a = np.arange(-length / 2, length / 2 + 1e-9, sp) / R
    zs = np.arange(0.0, height + 1e-9, sp)
    nu, nv = len(a), len(zs)
    V = np.column_stack([np.repeat(R * np.sin(a), nv), np.repeat(R * np.cos(a), nv),
                         np.tile(zs, nu)])
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    p, q = (i * nv + j).ravel(), ((i + 1) * nv + j).ravel()
    F = np.concatenate([np.stack([p, q, q + 1], 1), np.stack([p, q + 1, p + 1], 1)])
    vn = meshutil.vertex_normals(V, F)
    vn = vn if np.einsum("ij,ij->", vn, V * [1, 1, 0]) > 0 else -vn
    return V, F, vn, np.repeat(a * R, nv), np.tile(zs, nu)


def test_recentred_base_normals_next_to_excluded_relief():
    """A R 50 mm cylinder strip smoothed at 8 mm with a 25 mm band left out (pass 2's excluded
    relief): next to the band the one-sided sums give the normal of the support's centre,
    about kappa * 0.8 sigma = 7 degrees off at the band's edge (measured 6.2, mean 5.0 over
    the 6 mm beside it). Recentred (x_bar - x = sigma^2 grad W / W, n - J (x_bar - x)) with
    J the one-sided sums' own derivative, too small by the rate 1 + D at which the support's
    centre follows the vertex, the tilt fell to 3.0 degrees only; with the shift divided by
    that rate (the half-space model, ``_centre_gain``, floored at 0.5) it is 0.84 (bound: a
    quarter of the plain tilt). Where the support is whole (2.5-4 sigma from the band and the
    borders) the shift read 0.44 sigma, mostly along the normal (the edges span little there and the
    regularised metric amplified the grid's ripple): its part along the surface alone is
    0.10 sigma at most (bound 0.15); the recentred normals there are off by up to 1.03
    degrees (0.80 before; plain 0.02-0.07): the derivative J of the grid-smoothed normals,
    from one ring of edges, carries the grid's ripple, multiplied by the small shift there
    (bound 1.25 degrees, mean 0.39 both, bound 0.5). On a plane nothing changes."""
    from stelaevis.relief.base import _edge_metric, _support_shift, base_normals
    from stelaevis.relief.smoothing import Grid, smooth_normals

    V, F, vn, s, z = _strip(50.0)
    E = edge_list(F, len(V))
    ar = meshutil.vertex_areas(V, F)
    true = V * [1, 1, 0] / 50.0
    excl = (s > 0) & (s < 25)
    near = (s > -6) & (s < 0) & (np.abs(z - 30) < 10)
    whole = (s > -35) & (s < -20) & (np.abs(z - 30) < 10)
    err = {}
    for rc in (None, E):
        nB = base_normals(V, vn, ar, np.full(len(V), 8.0), [8.0], exclude=excl, recentre=rc)
        err[rc is None] = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", nB, true), -1, 1)))
    assert 4.0 < err[True][near].mean() < 0.8 * 8.0 / 50.0 * 180 / np.pi
    assert err[False][near].mean() < 0.25 * err[True][near].mean()
    assert err[True][whole].max() < 0.1 and err[False][whole].max() < 1.25
    assert err[False][whole].mean() < 0.5
    # the shift where the support is whole
    G = Grid(V, 8.0, 12_000_000)
    vec = vn * ar[:, None]
    Sf = smooth_normals(V, vec, 8.0, normals=vn, grid=G)
    Se = smooth_normals(V, vec * (~excl)[:, None], 8.0, normals=vn, grid=G)
    shift = _support_shift(E, _edge_metric(V, E), Se, Sf, 8.0)
    assert np.linalg.norm(shift[whole], axis=1).max() < 0.15 * 8.0
    # a plane: dn/dx = 0
    Vp = V.copy()
    Vp[:, 0], Vp[:, 1] = s, 0.0
    np_ = np.tile([0.0, 1.0, 0.0], (len(V), 1))
    a = base_normals(Vp, np_, ar, np.full(len(V), 8.0), [8.0], exclude=excl)
    b = base_normals(Vp, np_, ar, np.full(len(V), 8.0), [8.0], exclude=excl, recentre=E)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_centre_gain_half_space_model():
    """The rate 1 + D at which the centre of a support cut by a straight edge follows the
    vertex, against finite differences of the half-space's shift r(u) = phi(u) / Phi(u)
    (in sigma; u the distance from the cut in sigma): 1 + dr/d(-u) at the shift r, for the
    vertices outside the cut (u >= 0); at the shift's cap (r = 1), where the shift no longer
    changes, the gain is 1 (on the holed stela_wavy the capped shifts doubled in the middle of
    the pecked band next to a hole read it 1.5 mm too shallow: IoU 0.927 -> 0.881)."""
    from scipy.stats import norm

    from stelaevis.relief.base import CENTRE_GAIN_FLOOR, _centre_gain

    assert _centre_gain(np.array([1.0]))[0] == pytest.approx(1.0)
    u = np.linspace(0.0, 4.0, 50)
    r = norm.pdf(u) / norm.cdf(u)
    du = 1e-5
    dr = (norm.pdf(u + du) / norm.cdf(u + du) - norm.pdf(u - du) / norm.cdf(u - du)) / (2 * du)
    rate = 1.0 + dr                       # d shift / dx = -dr/du . (-1): the shift points away
    np.testing.assert_allclose(1.0 / _centre_gain(r), np.maximum(rate, CENTRE_GAIN_FLOOR),
                               rtol=1e-3)
    assert _centre_gain(np.array([0.0]))[0] == pytest.approx(1.0)


def _flat_round_grid(R, flat, height, sp):
    """Arc length t (< 0 on a flat side x = R, >= 0 on the quarter round of radius R) and z
    of a flat-to-round section extruded along z, on a grid of spacing ``sp`` (T, Z)."""
    t = np.arange(-flat, np.pi * R / 2 + 1e-9, sp)
    zs = np.arange(0.0, height + 1e-9, sp)
    return np.meshgrid(t, zs, indexing="ij")


def _flat_round_mesh(T, Z, R, g, noise, seed):
    """The section of :func:`_flat_round_grid` displaced by ``g`` + Gaussian noise along its
    normal, triangulated."""
    import pyvista as pv

    t = T[:, 0]
    th = np.clip(t / R, 0.0, None)
    P2 = np.where((t < 0)[:, None], np.column_stack([np.full_like(t, R), t]),
                  np.column_stack([R * np.cos(th), R * np.sin(th)]))
    N2 = np.where((t < 0)[:, None], np.column_stack([np.ones_like(t), 0 * t]),
                  np.column_stack([np.cos(th), np.sin(th)]))
    hh = g + np.random.default_rng(seed).normal(0.0, noise, g.shape)
    P = np.stack([P2[:, 0][:, None] + hh * N2[:, 0][:, None],
                  P2[:, 1][:, None] + hh * N2[:, 1][:, None], Z], -1)
    nu, nv = T.shape
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    p, q = (i * nv + j).ravel(), ((i + 1) * nv + j).ravel()
    F = np.concatenate([np.stack([p, q, q + 1], 1), np.stack([p, q + 1, p + 1], 1)])
    mesh = pv.PolyData(P.reshape(-1, 3), np.column_stack([np.full(len(F), 3), F]).ravel())
    return mesh


def _corner_strip(R=30.0, flat=60.0, height=80.0, sp=1.0, depth=1.5, half=4.0, gap=6.0,
                  noise=0.02, seed=0):
    """A flat side (x = R) meeting a quarter round of radius R, extruded along z, with a U
    groove along z on the flat ``gap`` mm from the transition; its arc-length coordinate
    (< 0 on the flat, 0 at the transition), z and the true height."""
    T, Z = _flat_round_grid(R, flat, height, sp)
    u = np.abs(T + gap + half) / half
    g = np.where((u < 1) & (Z > 15) & (Z < height - 15), -depth * (1 - u ** 2), 0.0)
    mesh = _flat_round_mesh(T, Z, R, g, noise, seed)
    return mesh, T.ravel(), Z.ravel(), g.ravel()


def test_no_false_relief_between_a_carving_and_a_rounded_corner():
    """The closed deer stone's false relief on its flat sides (strips between a carving and
    the flat's transition to a R 30 mm corner) on a generated section: a flat meeting a
    quarter round, a U groove 8 mm wide, 1.5 mm deep, 6 mm from the transition, 0.02 mm
    noise, base scale 8 mm. With the groove left out of pass 2's sums the support of the
    vertices between it and the corner is one-sided and leans on the corner's turning
    normals; the recentring took out about half of that tilt and the strip read -0.19 to
    -0.37 mm (301 of its 546 vertices relief, measured 2026-12-18). With the shift along the
    surface and divided by the rate at which the support's centre follows the vertex
    (``base._support_shift``): none (bound 10), the groove whole, its depth within 0.1 mm."""
    mesh, t, z, g = _corner_strip()
    out = relief.extract_relief(mesh, base_scale=8.0)
    mk = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    between = (t > -4.5) & (t < 10.0) & (z > 20) & (z < 60)
    groove = g < -0.25
    assert (mk & between).sum() <= 10, (mk & between).sum()
    assert mk[groove].mean() > 0.98
    assert np.median(np.abs(h[groove] - g[groove])) < 0.1


def _seg_distance(P, a, b):
    """Distance of the 2-D points ``P`` to the segment ``a b``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ab = b - a
    u = np.clip(((P - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(P - (a + u[:, None] * ab), axis=1)


def _pocket_strip(R=30.0, flat=60.0, height=80.0, sp=1.0, depth=1.5, half=6.0, gap=4.0,
                  notch=10.0, span=20.0, noise=0.02, seed=0):
    """A flat side meeting a quarter round of radius R (as :func:`_corner_strip`), with a U
    groove (half-width ``half``) along z ``gap`` mm from the transition that steps back by
    ``notch`` mm over ``span`` mm of its length: the uncarved pocket it leaves between the
    groove and the corner is enclosed by the groove on three sides (the closed deer stone's
    +x face at z 183-200 mm). Returns the mesh, arc length t (< 0 on the flat), z, the true
    height and the distance to the groove's centre line."""
    T, Z = _flat_round_grid(R, flat, height, sp)
    c = -gap - half
    z0, z1 = height / 2 - span / 2 - half, height / 2 + span / 2 + half
    line = [(c, 12.0), (c, z0), (c - notch, z0), (c - notch, z1), (c, z1), (c, height - 12.0)]
    Q = np.column_stack([T.ravel(), Z.ravel()])
    dist = np.min([_seg_distance(Q, line[i], line[i + 1]) for i in range(len(line) - 1)],
                  axis=0)
    u = (dist / half).reshape(T.shape)
    g = np.where(u < 1, -depth * (1 - u ** 2), 0.0)
    mesh = _flat_round_mesh(T, Z, R, g, noise, seed)
    return mesh, T.ravel(), Z.ravel(), g.ravel(), dist


def test_no_false_relief_in_a_pocket_between_a_carving_and_a_rounded_corner():
    """The closed deer stone's last strip of false relief off its face (43 vertices on the +x
    face, between a carving that bends away and the flat's transition to its R 30 mm corner
    4 mm away, -0.2 to -0.5 mm over a truth of 0) on a generated section: a U groove 12 mm
    wide, 1.5 mm deep, 4 mm from the transition, stepping back by 10 mm over 20 mm of its
    length, 0.02 mm noise, base scale 8 mm. The local base level (a Gaussian mean of the
    heights over the base, the relief left out) is one-sided in the pocket and is the level of
    its support's centre, towards the corner, where the heights slope (the step (sigma^2 / 2)
    div n of smoothed normals at a flat-to-round transition): without the recentring
    (``extraction.RECENTRE_LEVEL = False``, main before 2026-12-18 07:00) the pocket reads
    down to -0.155 mm and 113 vertices are relief. With the defaults (the level recentred to
    the vertex along its own gradient, as the base normals are, the correction kept between 0
    and the step the base's curvature change explains: ``heights._curvature_step``): none
    beyond 1 mm of the groove (bound 5), no height there below -0.08 mm (measured -0.036;
    the noise is 0.02), the groove whole and its depth within 0.1 mm (measured 0.037 mm,
    0.050 without the recentring)."""
    mesh, t, z, g, dist = _pocket_strip()
    out = relief.extract_relief(mesh, base_scale=8.0)
    mk = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    far = (dist > 6.0 + 1.0) & (z > 15) & (z < 65)
    pocket = far & (t > -20.0) & (t < 0.0) & (np.abs(z - 40.0) < 10.0)
    groove = g < -0.25
    assert pocket.sum() > 100
    assert (mk & far).sum() <= 5, (mk & far).sum()
    assert h[far].min() > -0.08, h[far].min()
    assert mk[groove].mean() > 0.98
    assert np.median(np.abs(h[groove] - g[groove])) < 0.1


def _band_cylinder(R=300.0, width=20.0, depth=1.5, step=0.8, sp=1.0, noise=0.05, seed=0):
    """A R ``R`` mm cylinder face (200 x 160 mm, axis vertical) with a flat-bottomed band
    ``width`` mm wide and ``depth`` deep (walls 2 mm wide) over v 30-130 mm, the base's level
    ``step`` mm higher on one side of it than on the other (the change hidden under the band's
    bottom), a hole of radius 8 mm 20 mm beside the band, noise along the normal. Returns the
    mesh and its true relief mask (depth > 0.25 mm)."""
    import pyvista as pv

    us = np.arange(-100.0, 100.0 + 1e-9, sp)
    vs = np.arange(0.0, 160.0 + 1e-9, sp)
    U, Vv = np.meshgrid(us, vs, indexing="ij")
    half = width / 2
    wall = np.clip((np.abs(U) - (half - 2.0)) / 2.0, 0.0, 1.0)
    g = np.where((Vv > 30) & (Vv < 130), -depth * (1 - wall), 0.0)
    level = step * np.clip((U + half - 2.0) / (width - 4.0), 0.0, 1.0)
    hh = g + level + np.random.default_rng(seed).normal(0.0, noise, g.shape)
    th = U / R
    P = np.stack([(R + hh) * np.sin(th), (R + hh) * np.cos(th), Vv], -1).reshape(-1, 3)
    nu, nv = U.shape
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    p, q = (i * nv + j).ravel(), ((i + 1) * nv + j).ravel()
    F = np.concatenate([np.stack([p, q, q + 1], 1), np.stack([p, q + 1, p + 1], 1)])
    hole = np.hypot(U.ravel() - (half + 20.0), Vv.ravel() - 80.0) < 8.0
    F = F[~hole[F].any(axis=1)]
    used = np.unique(F)
    remap = np.full(len(P), -1)
    remap[used] = np.arange(len(used))
    mesh = pv.PolyData(P[used], np.column_stack([np.full(len(F), 3), remap[F]]).ravel())
    return mesh, (g.ravel() < -0.25)[used]


def test_recentred_level_leaves_a_wide_relief_on_a_cylinder_alone(monkeypatch):
    """Where the base levels on the two sides of a wide relief differ, the Gaussian mean of
    the base blends them into a ramp; the plain recentring of the local level took that ramp
    for a slope and extrapolated it (the holed stela_cylinder_r300, a 20 mm band at sigma_B
    22.5 mm: IoU 0.954 -> 0.877). A generated case: a R 300 mm face with a flat-bottomed band
    20 mm wide, 1.5 mm deep, its base 0.8 mm higher on one side, a hole beside it, 0.05 mm
    noise, base scale 20 mm. The recentring kept between 0 and the step the base's curvature
    change explains (none on a cylinder) gives the mask of the level not recentred (measured:
    the same mask, no false vertex, the band whole); the plain recentring
    (``heights.LEVEL_GATE = False``) marks 241 false vertices beside the band (bound: more
    than 100, so the case exercises the mechanism)."""
    from stelaevis.relief import extraction, heights

    mesh, truth = _band_cylinder()

    def mask():
        out = relief.extract_relief(mesh, base_scale=20.0)
        return np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)

    gated = mask()
    monkeypatch.setattr(extraction, "RECENTRE_LEVEL", False)
    plain = mask()
    monkeypatch.setattr(extraction, "RECENTRE_LEVEL", True)
    monkeypatch.setattr(heights, "LEVEL_GATE", False)
    ungated = mask()
    assert _iou(gated, plain) > 0.995, _iou(gated, plain)
    assert (gated & ~truth).sum() <= 5, (gated & ~truth).sum()
    assert gated[truth].mean() > 0.98
    assert (ungated & ~truth).sum() > 100, (ungated & ~truth).sum()


def test_local_level_gate_analytic():
    """The recentring's correction of the local level kept between 0 and the curvature's step
    ``(sigma^2 / 2) (<div n>_base - <div n>_all)`` (``heights._curvature_step``), on two
    analytic cases at the pipeline's pieces. (a) A flat meeting a R 30 mm quarter round (1 mm
    spacing, no relief), its heights integrated from the base normals at 8 mm, the flat beyond
    6 mm from the transition left out: the plain level leaves the pocket between the cut and
    the transition at 0.150 mm on average (0.182 at most), the gated recentring 0.077 (the
    plain recentring 0.046); bound: at most 0.6 of the plain. (b) A R 300 mm cylinder strip
    with a 20 mm band left out and the base's level 0 on one side, 0.8 mm on the other (scale
    20 mm): the curvature is the same everywhere, so the gated level is the plain one (measured
    equal, bound 1e-3 mm) while the plain recentring moves it by 0.13 mm (bound: more than
    0.05)."""
    from stelaevis.relief import heights
    from stelaevis.relief.base import base_normals
    from stelaevis.relief.heights import integrate_heights, local_rereference

    R, sig, gap = 30.0, 8.0, 6.0
    T, Z = _flat_round_grid(R, 60.0, 60.0, 1.0)
    mesh = _flat_round_mesh(T, Z, R, np.zeros(T.shape), 0.0, 0)
    V = np.asarray(mesh.points)
    F = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]
    E = edge_list(F, len(V))
    vn = meshutil.vertex_normals(V, F)
    ar = meshutil.vertex_areas(V, F)
    t, z = T.ravel(), Z.ravel()
    base = t > -gap
    nB = base_normals(V, vn, ar, np.full(len(V), sig), [sig], exclude=~base, recentre=E)
    h, _ = integrate_heights(V, E, nB, ar)
    plain = local_rereference(V, nB, h, ar, base, sig, {})
    gated = local_rereference(V, nB, h, ar, base, sig, {}, recentre=E)
    pocket = base & (t < 0) & (np.abs(z - 30) < 10)
    assert np.abs(plain[pocket]).mean() > 0.1
    assert np.abs(gated[pocket]).mean() < 0.6 * np.abs(plain[pocket]).mean()
    # (b) the cylinder: no curvature change, no correction
    V, F, vn, a, z = _strip(300.0, length=160.0, height=80.0)
    E = edge_list(F, len(V))
    ar = meshutil.vertex_areas(V, F)
    band = np.abs(a) < 10.0
    h = np.where(a > 0, 0.8, 0.0)
    plain = local_rereference(V, vn, h, ar, ~band, 20.0, {})
    gated = local_rereference(V, vn, h, ar, ~band, 20.0, {}, recentre=E)
    old = heights.LEVEL_GATE
    heights.LEVEL_GATE = False
    try:
        free = local_rereference(V, vn, h, ar, ~band, 20.0, {}, recentre=E)
    finally:
        heights.LEVEL_GATE = old
    mid = ~band & (np.abs(z - 40) < 10) & (np.abs(a) < 40)
    assert np.abs(gated - plain)[mid].max() < 1e-3
    assert np.abs(free - plain)[mid].max() > 0.05
    # the one-ring divergence (compiled, without the (n, 3, 3) Jacobian sums): 1 / R on the
    # cylinder's normals (the vertex normals of a 1 mm mesh: within 1 %), and the trace of
    # the Jacobian sums times the metric on any field (within 1e-12 relative)
    from stelaevis.relief import _kernels
    from stelaevis.relief.base import _edge_metric

    metric = _edge_metric(V, E)
    div = heights._divergence(E, metric, vn)
    np.testing.assert_allclose(div[mid], 1.0 / 300.0, rtol=0.01)
    f = np.random.default_rng(0).normal(size=vn.shape)
    B = _kernels.edge_jacobian_sums(E, metric[1], f, len(V))
    ref = np.einsum("vij,vji->v", B, metric[0])
    assert np.abs(heights._divergence(E, metric, f) - ref).max() < 1e-12 * np.abs(ref).max()


def test_local_level_recentred_next_to_left_out_relief_analytic(monkeypatch):
    """The local base level next to left-out relief on a plane (1 mm grid, scale 8 mm, the
    half-plane x >= 0 left out) under heights that slope, h = 0.02 x: the plain Gaussian
    mean of the base is the level of its support's centre, shifted by up to 0.8 sigma from a
    vertex at the cut, so h minus that level reads 0.02 |x_bar - x|, about 0.13 mm at the cut;
    recentred (the shift sigma^2 grad W / W divided by the rate at which the centre follows
    the vertex, the level taken back along its own gradient) it is exact for a linear level
    where that rate is above its floor of 0.5 (more than about 0.6 sigma from the cut in the
    half-space model) up to the voxel grid's ripple in the level's one-ring gradient times the
    shift: 5-25 mm from the cut measured 0.0032 mm at most (plain up to 0.076), bound 0.005 (a
    quarter of the slope's rise over one edge); within 5 mm of the cut 0.029 at most (plain
    0.121), bound a third of the plain. A whole support is left as it was (within 1e-3 mm),
    a constant level within 1 % (the fade of the normalised convolution's regularisation).
    The recentring's mechanics without its gate (``heights.LEVEL_GATE = False``): with it, on
    a plane (no curvature, so no step that a slope could come from) the level is the plain
    mean (within 1e-9 mm)."""
    from stelaevis.relief import heights
    from stelaevis.relief.heights import local_rereference

    xs = np.arange(-60.0, 30.0 + 1e-9, 1.0)
    ys = np.arange(0.0, 80.0 + 1e-9, 1.0)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    nu, nv = X.shape
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    p, q = (i * nv + j).ravel(), ((i + 1) * nv + j).ravel()
    F = np.concatenate([np.stack([p, q, q + 1], 1), np.stack([p, q + 1, p + 1], 1)])
    E = edge_list(F, len(V))
    nrm = np.tile([0.0, 0.0, 1.0], (len(V), 1))
    ar = meshutil.vertex_areas(V, F)
    h = 0.02 * V[:, 0]
    base = V[:, 0] < 0
    mid = np.abs(V[:, 1] - 40.0) < 5.0
    plain = local_rereference(V, nrm, h, ar, base, 8.0, {})
    gated = local_rereference(V, nrm, h, ar, base, 8.0, {}, recentre=E)
    assert np.abs(gated - plain).max() < 1e-9
    monkeypatch.setattr(heights, "LEVEL_GATE", False)
    rec = local_rereference(V, nrm, h, ar, base, 8.0, {}, recentre=E)
    edge = mid & (V[:, 0] > -1.5) & (V[:, 0] < 0)
    near = mid & (V[:, 0] > -5.0) & (V[:, 0] < 0)
    away = mid & (V[:, 0] < -5.0) & (V[:, 0] > -25.0)
    assert 0.10 < plain[edge].mean() < 0.02 * 0.8 * 8.0 + 0.01
    assert np.abs(rec[away]).max() < 0.005
    assert np.abs(rec[near]).max() < np.abs(plain[near]).max() / 3.0
    # a whole support (nothing left out, away from the borders) and a constant level
    inner = mid & (V[:, 0] > -30.0) & (V[:, 0] < 0.0)
    whole = np.ones(len(V), dtype=bool)
    d = (local_rereference(V, nrm, h, ar, whole, 8.0, {}, recentre=E)
         - local_rereference(V, nrm, h, ar, whole, 8.0, {}))
    assert np.abs(d[inner]).max() < 1e-3          # measured 4.7e-5
    c = np.full(len(V), 0.7)
    d = (local_rereference(V, nrm, c, ar, base, 8.0, {}, recentre=E)
         - local_rereference(V, nrm, c, ar, base, 8.0, {}))
    # the normalised convolution's regularisation (1e-3 of the largest summed weight) fades
    # the level where the weights fall, and the recentring extrapolates the fade: measured
    # 0.0031 (0.44 % of the level), bound 1 %
    assert np.abs(d[mid & base]).max() < 0.01 * 0.7


def _closed_vs_open(name):
    op, cl = family.build(name, "open"), family.build(name, "closed")
    oo, oc = relief.extract_relief(op), relief.extract_relief(cl)
    fi = np.asarray(cl.point_data[family.FRONT_INDEX])
    on = fi >= 0
    mo = np.asarray(oo.point_data[N.RELIEF_MASK]).astype(bool)[fi[on]]
    mc = np.asarray(oc.point_data[N.RELIEF_MASK]).astype(bool)
    dh = np.asarray(oo.point_data[N.RELIEF_HEIGHT])[fi[on]] - np.asarray(
        oc.point_data[N.RELIEF_HEIGHT])[on]
    truth = np.asarray(cl.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    return {"agree": _iou(mo, mc[on]), "dh": float(np.median(np.abs(dh))),
            "off": int((mc & ~on & ~truth).sum()), "iou": _iou(mc, truth)}


@pytest.mark.slow
@pytest.mark.parametrize("name,agree_min", [("seal", 0.98), ("coin", 0.98)])
def test_closed_thin_block_equals_open(name, agree_min):
    """Thin closed members against their open face: the seal on a 10 mm slab (its letters'
    walls were cut out of the face, which then read as sunken: IoU 0) and the 1.5 mm coin (its
    face leaned to the side at the base scale, and its rim's lone inner wall tilted the
    normals: IoU 0.29). Mask agreement on the face >= 0.98 (the target; the coin measured
    0.908, then 0.928, while its rim's outer wall went to the side: now the vertices across the
    crease that stand over the face's base and inside the side's join the face, 0.999),
    median |dh| <= 0.1 mm, no relief off the face, IoU with the truth >= 0.85."""
    r = _closed_vs_open(name)
    assert r["agree"] >= agree_min and r["dh"] <= 0.1, r
    assert r["off"] == 0 and r["iou"] >= 0.85, r


@pytest.mark.slow
def test_closed_rock_panel_scale_and_face_as_open():
    """The closed rock panel (a dome tilted 31 degrees at its x = -150 mm edge, closed by walls
    perpendicular to it) chose 11.3 mm where its open face chooses 16 mm (closed vs open 0.859):
    the crease along that edge was missed (the dome's edge band took the side's normal bucket
    and the angle across the buckets read 29.7 degrees), so its largest face ran down the side.
    With the band moved to its face before the buckets are compared the scale is the open
    scan's; with min_area from the mean edge of that face (1.84 mm, the open scan's; 2.26 mm over
    the block with its coarse walls and back) min_area is the open scan's too. Measured:
    agreement 0.955, |dh| 0.000 mm, nothing off the face. The rest was the base near the outline
    (the closed face's support ends at its crease, the open one's at its border, one row
    apart): the recentring of pass 2's one-sided sums took out about half of their tilt on
    the curved dome, so the heights differed by 0.1-0.2 mm within 13 mm of the outline and
    the growth took three regions further; with the shift along the surface and divided by
    the rate at which the support's centre follows the vertex (``base._support_shift``)
    0.9875 (target 0.98)."""
    r = _closed_vs_open("rock_panel")
    info_o = relief.relief_info(relief.extract_relief(family.build("rock_panel", "open")))
    info_c = relief.relief_info(relief.extract_relief(family.build("rock_panel", "closed")))
    assert info_c["base_scale_mm"] == pytest.approx(info_o["base_scale_mm"], rel=0.01)
    assert info_c["min_area_mm2"] == pytest.approx(info_o["min_area_mm2"], rel=0.01)
    assert r["agree"] >= 0.98 and r["dh"] <= 0.1 and r["off"] == 0, r
    assert r["iou"] >= 0.75, r


def test_min_area_of_a_closed_block_from_its_face():
    """A slab whose back and lower sides are meshed 5 times coarser than its top takes the
    default min_area (a disc of 1.5 mean edges) from the mean edge of its top, the face that
    set the scale, as the open patch does; the mean over all its edges is 10 % longer or more."""
    top = synthetic.gaussian_groove(depth=1.0, sigma=2.0, size=(60.0, 60.0), spacing=1.0,
                                    noise=0.02)
    closed = synthetic.slab(top, 30.0, back_spacing=5.0)
    Vc, Fc = meshutil.triangles(closed)
    Ec = edge_list(Fc, len(Vc))
    V, F = meshutil.triangles(top)
    E = edge_list(F, len(V))
    mean_all = float(np.linalg.norm(Vc[Ec[:, 0]] - Vc[Ec[:, 1]], axis=1).mean())
    mean_top = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    assert mean_all > 1.1 * mean_top
    info_o = relief.relief_info(relief.extract_relief(top))
    info_c = relief.relief_info(relief.extract_relief(closed))
    ss = info_c["chosen"]["scale_space"]
    assert ss["face_mean_edge_mm"] == pytest.approx(mean_top, rel=0.02)
    assert info_c["min_area_mm2"] == pytest.approx(info_o["min_area_mm2"], rel=0.04)
    assert info_c["min_area_mm2"] == pytest.approx(np.pi * (1.5 * mean_top) ** 2, rel=0.04)


@pytest.mark.slow
def test_closed_wavy_stela_no_relief_off_the_face():
    """Issue 14's stela closed: the clean sides and back got relief of their own (a mixture
    separates their few-hundredths-of-a-mm ripple) and the front's grew onto them (388 vertices
    off the face). A face's relief must reach 3 base scatters of the largest face, and the
    growth stays on its face: none off the face, the face's mask as open (IoU >= 0.97,
    measured 0.981)."""
    r = _closed_vs_open("stela_wavy")
    assert r["off"] == 0, r
    assert r["agree"] >= 0.97 and r["dh"] <= 0.1, r


@pytest.mark.slow
def test_closed_rounded_prism_equals_open():
    """The deer stone (a rounded prism carved on all four faces) closed against its front face.

    The closed stone chose its scale on the whole tube (the provisional 8 mm scale does not cut
    its R 30 mm corners), 16 mm, where its open face chooses 27.9 mm, finds nothing and falls
    back to the 8 mm curvature cap: mask IoU on the face 0.940, median |dh| 0.022 mm, height
    error 0.182 mm. Now its scale-space is taken again on its largest face as cut at the chosen
    scale (the open scan's face), and the fallback follows the same rule as the open scan's
    (nothing found by that face's own pass 1), keeping the faces found at the chosen scale.
    Targets of issue 14: agreement >= 0.98 (measured 0.987), |dh| <= 0.1 mm (0.006), height
    error on carvings deeper than 1 mm <= 0.15 mm (0.105), IoU with the truth >= 0.85 (0.870).
    The false relief on the other faces beside their carvings (683 vertices before, then 452:
    strips where a flat side meets its rounded corner, the base's sigma^2 / (2 R) step made
    worse by the one-sided sums beside the excluded carving) drops to 184-188 with pass 2's
    normals recentred (closed IoU 0.870 -> 0.901), and to 78 with the recentring's shift along
    the surface and divided by the rate at which the support's centre follows the vertex
    (``base._support_shift``; 2026-12-18: 37 of them at the other faces' carvings' outlines,
    within one edge of their true relief, as the face's own 13; one strip of 47 beside a
    carving 4 mm from a flat-to-round transition; bound 100, main 178; closed IoU 0.913,
    agreement 0.991)."""
    r = _closed_vs_open("deer_stone")
    assert r["agree"] >= 0.98 and r["dh"] <= 0.1, r
    assert r["iou"] >= 0.85 and r["off"] <= 100, r
    cl = family.build("deer_stone", "closed")
    out = relief.extract_relief(cl)
    info = relief.relief_info(out)
    assert info["chosen"]["fallback"] == "curvature_cap"
    ss = info["chosen"]["scale_space"]
    assert len(ss["crease_scales_mm"]) == 2              # the face taken again once
    assert info["base_scale_mm"] == pytest.approx(ss["curvature_cap_mm"])
    assert info["crease_scale_mm"] == pytest.approx(ss["chosen_mm"])
    th = np.asarray(cl.point_data[N.TRUE_HEIGHT])
    deep = np.abs(th) > 1.0
    assert np.median(np.abs(np.asarray(out.point_data[N.RELIEF_HEIGHT])[deep] - th[deep])) <= 0.15


@pytest.mark.slow
def test_final_residual_membrane_brings_the_heights_closer(monkeypatch):
    """The reported heights' own membrane (1 ring, 0.5 edges outside the final relief) on the
    rough ``stela_wavy``: the same mask, and the median height error on carvings deeper than
    1 mm lower than without it. Measured 2026-12-17: 0.157 mm against 0.192 (oracle bound with
    the true roughness and mask 0.122, bench/relief_height_bound.py); the bounds leave room
    for the CPU-dependent mixture fits."""
    from stelaevis.relief import extraction

    m = family.build("stela_wavy", "open")
    th = np.asarray(m.point_data[N.TRUE_HEIGHT])
    deep = np.abs(th) > 1.0
    out = relief.extract_relief(m)
    monkeypatch.setattr(extraction, "FINAL_RESIDUAL_EDGES", 0.0)
    before = relief.extract_relief(m)
    err = np.median(np.abs(np.asarray(out.point_data[N.RELIEF_HEIGHT])[deep] - th[deep]))
    err0 = np.median(np.abs(np.asarray(before.point_data[N.RELIEF_HEIGHT])[deep] - th[deep]))
    np.testing.assert_array_equal(out.point_data[N.RELIEF_MASK], before.point_data[N.RELIEF_MASK])
    assert err <= 0.17 and err <= 0.9 * err0, (err, err0)


def _rough_carved_grid(noise_mm, seed, hole=False):
    """A 80 x 60 mm grid (1 mm) with known carvings on a rough base, and a roughness dip apart.

    Carvings (true depth ``d``): a U line 8 mm wide, 2.5 mm deep; a bowl pit R 5 mm, 2 mm deep;
    a flat band 2 mm deep with 2 mm walls. Roughness: a Gaussian random field (1.5 mm
    correlation) of RMS ``noise_mm``; the dip: 1.1 mm deep, sigma 2 mm, 20 mm from the nearest
    carving. ``hole``: the faces within 2.5 mm of (-16, 5) removed (a hole across the U
    line's wall).
    Returns ``(points, W, h, d, dip)``.
    """
    from scipy.ndimage import gaussian_filter

    from stelaevis.relief._mesh import adjacency

    m = synthetic.height_field(lambda x, y: np.zeros_like(x), (80.0, 60.0), 1.0)
    P = np.asarray(m.points)
    x, y = P[:, 0], P[:, 1]
    u = np.abs(x + 20) / 4.0
    d = np.where(u < 1, 2.5 * (1 - u ** 4), 0.0) * (np.abs(y) < 20)
    r2 = ((x - 10) ** 2 + (y - 10) ** 2) / 25.0
    d = np.maximum(d, np.where(r2 < 1, 2.0 * (1 - r2), 0.0))
    band = np.clip((8 - np.abs(x - 10)) / 2, 0, 1) * np.clip((4 - np.abs(y + 12)) / 2, 0, 1)
    d = np.maximum(d, 2.0 * band)
    rng = np.random.default_rng(seed)
    nx, ny = len(np.unique(x)), len(np.unique(y))
    g = gaussian_filter(rng.normal(size=(ny, nx)), 1.5)
    rough = np.empty(len(x))
    rough[np.lexsort((x, y))] = (g * noise_mm / g.std()).ravel()
    dip = 1.1 * np.exp(-((x - 30) ** 2 + y ** 2) / (2 * 2.0 ** 2))
    F = m.faces.reshape(-1, 4)[:, 1:]
    if hole:
        c = P[F].mean(axis=1)
        F = F[np.hypot(c[:, 0] + 16, c[:, 1] - 5) > 2.5]
    W = adjacency(edge_list(F, len(x)), len(x))
    return P, W, -d + rough - dip, d, dip


@pytest.mark.parametrize("seed,hole", [(1, False), (2, False), (1, True)])
def test_wall_extension_reaches_the_true_outline_not_a_dip(seed, hole):
    """extend_walls against ground truth on a rough base (RMS 0.25 mm, truth = depth > 0.25 mm):
    the hysteresis outline (3 s_b ~ 0.75 mm) stops on the walls; the extension carries it one
    ring down them. Every vertex it adds lies within one spacing (1 mm) of the true outline
    (measured: all 16 / 10 / 16 added are true relief), at least 40 % of the true vertices
    missed next to the outline are taken (measured 50 %), nothing is added more than one ring
    from the hysteresis relief, and the separate roughness dip (1.1 mm, 4.4 s_b: beyond the
    loose level, short of the seeds) gets nothing."""
    from stelaevis.relief.regions import dilate
    from stelaevis.relief.threshold import HYSTERESIS_K, SEED_K, extend_walls

    P, W, h, d, dip = _rough_carved_grid(0.25, seed, hole)
    truth = d > 0.25
    sb = base_scatter(h, (d == 0) & (dip < 0.05))
    assert sb == pytest.approx(0.25, rel=0.1)
    mask0, _ = hysteresis_split(h, h < -SEED_K * sb, "sunken", W, base=d == 0)
    mask1, info = extend_walls(h, mask0, "sunken", W, P, np.full(len(h), sb))
    added = mask1 & ~mask0
    assert not (mask0 & ~mask1).any()
    assert info["vertices"] == int(added.sum()) > 0
    assert not (added & ~dilate(mask0, W, 1)).any()                 # one ring at most
    assert not (added & ~dilate(truth, W, 1)).any()                 # within 1 mm of the truth
    assert (added & truth).sum() >= 0.9 * added.sum()
    missed = lambda mk: int((dilate(mk, W, 1) & ~mk & truth).sum())   # noqa: E731
    assert missed(mask1) <= 0.6 * missed(mask0), (missed(mask0), missed(mask1))
    iou0, iou1 = _iou(mask0, truth), _iou(mask1, truth)
    assert iou1 > iou0, (iou0, iou1)
    on_dip = dip > 0.1
    assert (h[on_dip] < -HYSTERESIS_K * sb).any()                   # the dip passes the loose level
    assert not mask1[on_dip].any()


def test_wall_extension_leaves_a_clean_outline():
    """On a clean base (RMS 0.02 mm) the hysteresis outline stands at the carvings' foot: no
    region passes the gate (loose level 0.06 mm against 1/5 of 2-2.5 mm), nothing is added."""
    from stelaevis.relief.threshold import SEED_K, extend_walls

    P, W, h, d, dip = _rough_carved_grid(0.02, 1)
    sb = base_scatter(h, (d == 0) & (dip < 0.05))
    mask0, _ = hysteresis_split(h, h < -SEED_K * sb, "sunken", W, base=d == 0)
    mask1, info = extend_walls(h, mask0, "sunken", W, P, np.full(len(h), sb))
    assert info["regions_noise_limited"] == 0 and info["vertices"] == 0
    np.testing.assert_array_equal(mask1, mask0)


@pytest.mark.slow
def test_carvings_next_to_holes_keep_their_depth():
    """Deep carvings next to a hole get their true depth (stela_wavy with holes, the defaults).

    The issue's realistic stela (wavy base, 0.25 mm roughness, 1.5 mm spacing) with 3 holes;
    one cuts the 35 mm pecked band, 2 mm deep. Ground truth: the generated depth. Within
    40 mm (about 2 sigma_B) of a hole's rim the median error on carvings deeper than 1 mm is
    at most 0.2 mm in every distance band (0-5, 5-15, 15-40 mm; measured 0.15 / 0.11 / 0.18
    with the third base computed locally, 0.13 / 0.09 / 0.17 with the full one of branch
    relief-holes, without a third base 0.24 / 0.83 / 0.47: the band's middle read 0.7 mm too
    shallow and was lost), and the holed scan's mask is within 0.02 IoU of the open one's.
    """
    from scipy.spatial import cKDTree

    m = family.build("stela_wavy", "holes")
    out = relief.extract_relief(m)
    V = np.asarray(m.points)
    F = meshutil.triangles(m)[1]
    E, cnt = edge_list(F, len(V), counts=True)
    border = np.unique(E[cnt == 1].ravel())
    # the rims of the holes: border vertices off the sheet's outer frame (|x|, |y| extremes)
    lo, hi = V[:, :2].min(axis=0) + 1.0, V[:, :2].max(axis=0) - 1.0
    rim = border[np.all((V[border, :2] > lo) & (V[border, :2] < hi), axis=1)]
    assert len(rim) > 0
    d = cKDTree(V[rim]).query(V)[0]
    th = np.asarray(m.point_data[N.TRUE_HEIGHT])
    err = np.abs(np.asarray(out.point_data[N.RELIEF_HEIGHT]) - th)
    deep = np.abs(th) > 1.0
    for a, b in ((0.0, 5.0), (5.0, 15.0), (15.0, 40.0)):
        sel = deep & (d >= a) & (d < b)
        assert sel.sum() >= 50, (a, b, sel.sum())
        assert np.median(err[sel]) <= 0.2, (a, b, np.median(err[sel]))
    iou_h = _iou(out.point_data[N.RELIEF_MASK], m.point_data[N.RELIEF_MASK_TRUE])
    mo = family.build("stela_wavy", "open")
    oo = relief.extract_relief(mo)
    iou_o = _iou(oo.point_data[N.RELIEF_MASK], mo.point_data[N.RELIEF_MASK_TRUE])
    assert iou_h >= iou_o - 0.02, (iou_h, iou_o)
    hy = relief.relief_info(out)["hysteresis"]
    assert hy["grown_relief_excluded"]
    # the third base computed near what it added to the exclusion only
    assert hy["third_base"]["local"] and 0 < hy["third_base"]["vertices"] < m.n_points
    # third_pass=False: no third base, and the band's middle next to the hole reads too shallow
    # (measured 0.83 mm median error at 5-15 mm against 0.11 with it)
    off = relief.extract_relief(m, third_pass=False)
    hy_off = relief.relief_info(off)["hysteresis"]
    assert not hy_off["third_base"]["ran"] and not hy_off["grown_relief_excluded"]
    err_off = np.abs(np.asarray(off.point_data[N.RELIEF_HEIGHT]) - th)
    sel = deep & (d >= 5.0) & (d < 15.0)
    assert np.median(err_off[sel]) > 2.0 * np.median(err[sel]), (
        np.median(err_off[sel]), np.median(err[sel]))


def _holed_sheet():
    """A wavy 160 x 120 mm sheet at 1 mm with a 20 mm hole: vertices, faces, edges, areas."""
    import pyvista as pv

    g = pv.Plane(i_size=160.0, j_size=120.0, i_resolution=160, j_resolution=120).triangulate()
    V = np.asarray(g.points).copy()
    V[:, 2] = 3.0 * np.sin(V[:, 0] / 25.0) * np.cos(V[:, 1] / 30.0)
    r2 = (V[:, 0] - 30.0) ** 2 + (V[:, 1] - 10.0) ** 2
    F = meshutil.triangles(g)[1]
    F = F[~np.any(r2[F] < 10.0 ** 2, axis=1)]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    return V[used], remap[F]


def _holed_sheet_pass2():
    """The holed sheet after pass 1, pass 2's normals without a disc and a third exclusion.

    Returns ``(s, sigma, b, excl2, excl3, kw, n2)``: the surface, the base scale, the base
    set-up, pass 2's exclusion (a disc), the third pass's (a second disc that cuts the hole),
    the keywords of their :func:`~stelaevis.relief.base.base_normals` calls and pass 2's normals.
    """
    from stelaevis.relief import extraction as ex
    from stelaevis.relief.base import base_normals

    V, F = _holed_sheet()
    import pyvista as pv

    mesh = pv.PolyData(V, np.c_[np.full(len(F), 3), F].ravel())
    s, sigma, amin, _ = ex._surface(mesh, 8.0, None)
    o = ex._Options(base_scale=sigma, mode="auto", min_area=amin, two_pass=True, adaptive=True,
                    covariance="auto", local_reference=True, crease_angle=30.0, solver="auto",
                    seed=0)
    b = ex._set_up_base(s, o)
    ex._pass1_normals(s, b, o, None)
    d1 = np.hypot(s.V[:, 0] + 40.0, s.V[:, 1])
    d2 = np.hypot(s.V[:, 0] - 30.0, s.V[:, 1] + 4.0)
    excl2 = d1 < 12.0
    excl3 = excl2 | (d2 < 8.0)
    kw = dict(cache=b.ncache, recentre=b.Ei, keep=True, **b.bkw)
    n2 = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl2, **kw)
    return s, sigma, b, excl2, excl3, kw, n2


def test_third_base_normals_local_equal_full():
    """The third base's normals at the rows within reach equal the full pass; beyond, pass 2's.

    A wavy sheet with a hole (open mesh); pass 2 leaves out a disc, the third pass a second
    disc that cuts the hole. The normals are Gaussian sums truncated at 4 sigma on a voxel grid
    (float32 sums): the full third pass must give pass 2's normals outside
    :func:`~stelaevis.relief.base.normals_reach` (the same terms) and the local computation
    the full one inside it, both to float32 round-off of unit vectors (1e-6, about 16 ulps),
    while the change itself is large (> 1e-3) and local (under 70 % of the vertices).
    """
    from stelaevis.relief.base import base_normals, normals_reach
    from stelaevis.relief.regions import dilate

    s, sigma, b, excl2, excl3, kw, n2 = _holed_sheet_pass2()
    # (the local call uses the sums pass 2's call left in the cache; the full one replaces them)
    rows = normals_reach(excl3 & ~excl2, b.ladder, b.scales, b.ncache, b.Ei)
    local = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl3, rows=rows,
                         prev=n2, **kw)
    full = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl3, **kw)
    assert 0.05 < rows.mean() < 0.7, rows.mean()
    assert np.abs(full - n2)[~rows].max() <= 1e-6
    # the local sums are pass 2's minus the changed vertices' (float32 grids): at a vertex left
    # with a part of its support the round-off grows as |S_full| / |S_third| (the full sums
    # take over below 1e-3 of them), and the support's shift (<= sigma) multiplies the
    # normals' derivative (differences over an edge): 32 ulps x that ratio x (1 + sigma / l)
    ratio = np.max([np.linalg.norm(b.ncache[("full", k)], axis=1)
                    / np.maximum(np.linalg.norm(b.ncache[("excluded", k)], axis=1),
                                 1e-3 * np.linalg.norm(b.ncache[("full", k)], axis=1))
                    for k in range(len(b.ladder))], axis=0)
    tol = 32 * 2.0 ** -24 * ratio * (1.0 + sigma / s.ell)
    err = np.abs(local - full).max(axis=1)
    assert np.all(err <= tol), (err / tol).max()
    assert np.abs(full - n2)[rows].max() > 1e-3
    # the reach is not wider than it must be: the change reaches past the kernel's 2 sigma
    far = dilate(~rows, s.W, 1) & rows
    assert np.abs(full - n2)[far].max() < 1e-3
    # the second disc cuts the hole's rim (an open border: small scales there)
    rim = np.abs(np.hypot(s.V[:, 0] - 30.0, s.V[:, 1] - 10.0) - 10.5) < 1.0
    assert (rim & rows).sum() > 20


def test_third_base_normals_by_scale_equal_all_rows(monkeypatch):
    """Each ladder scale's sums only at the rows that blend it: the same local normals.

    :func:`~stelaevis.relief.base._normals_at` with :data:`~stelaevis.relief.base.
    ROWS_BY_SCALE` (a scale's sums at the rows of weight > 0 and one ring of edges) and
    without it (every scale at all rows): the other rows enter with weight 0, so the normals
    are the same to the last bit. The holed sheet's small scales (near the hole's rim) are
    blended by a part of the rows only, which the test checks.
    """
    from stelaevis.relief import base as bm
    from stelaevis.relief.base import base_normals, normals_reach

    s, sigma, b, excl2, excl3, kw, n2 = _holed_sheet_pass2()
    rows = normals_reach(excl3 & ~excl2, b.ladder, b.scales, b.ncache, b.Ei)
    seen = []
    blending = bm._blending

    def spy(wk, E):
        on = blending(wk, E)
        seen.append(float(on.mean()))
        return on

    monkeypatch.setattr(bm, "_blending", spy)
    out = {}
    for flag in (False, True):
        monkeypatch.setattr(bm, "ROWS_BY_SCALE", flag)
        out[flag] = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl3,
                                 rows=rows, prev=n2, **kw)
    # a scale blended by some of the rows only, and the normals the same
    assert min(seen) < 0.5, seen
    np.testing.assert_array_equal(out[True], out[False])
    assert np.abs(out[True] - n2)[rows].max() > 1e-3


def test_third_base_compiled_row_steps_equal_numpys(monkeypatch):
    """:data:`~stelaevis.relief.base.COMPILED_ROWS`: the third base's ring, kept edges and
    facing buckets in compiled passes, the same local normals to the last bit (the holed
    sheet, every size compiled); and each kernel equal to numpy's steps on random edges.
    """
    from stelaevis.relief import _kernels
    from stelaevis.relief import base as bm
    from stelaevis.relief.base import base_normals, normals_reach
    from stelaevis.relief.smoothing import facing_bucket

    rng = np.random.default_rng(3)
    n = 5000
    E = rng.integers(0, n, size=(20_000, 2))
    on = rng.random(n) < 0.3
    ring = on[E[:, 0]] | on[E[:, 1]]
    ref = on.copy()
    ref[E[ring].ravel()] = True
    assert np.array_equal(_kernels.edge_ring(on, E), ref) and not np.array_equal(ref, on)
    Es, rows = _kernels.kept_edges(on, E)
    keep = on[E[:, 0]] & on[E[:, 1]]
    assert np.array_equal(rows, np.flatnonzero(keep))
    assert np.array_equal(Es, (np.cumsum(on) - 1)[E[keep]])
    S = rng.normal(size=(n, 3))
    S[:50] = 0.0
    N = rng.normal(size=(n, 3))
    skip = rng.random(n) < 0.5
    for sk in (skip, np.zeros(n, dtype=bool)):
        k = ~sk
        want = np.bincount(facing_bucket(np.where(
            np.linalg.norm(S[k], axis=1)[:, None] > 0, S[k], N[k])), minlength=6) > 0
        assert np.array_equal(_kernels.buckets_present(S, N, sk), want)
    s, sigma, b, excl2, excl3, kw, n2 = _holed_sheet_pass2()
    rows = normals_reach(excl3 & ~excl2, b.ladder, b.scales, b.ncache, b.Ei)
    out = {}
    monkeypatch.setattr(bm, "COMPILED_ROWS_EDGES", 0)
    called = []

    def spying(name, f):
        def spy(*a):
            called.append(name)
            return f(*a)
        return spy

    for name in ("edge_ring", "kept_edges", "buckets_present"):
        monkeypatch.setattr(_kernels, name, spying(name, getattr(_kernels, name)))
    for flag in (False, True):
        monkeypatch.setattr(bm, "COMPILED_ROWS", flag)
        out[flag] = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl3,
                                 rows=rows, prev=n2, **kw)
        # the compiled steps ran (with the switch only)
        assert (set(called) == {"edge_ring", "kept_edges", "buckets_present"}) is flag, called
        called.clear()
    np.testing.assert_array_equal(out[True], out[False])
    assert np.abs(out[True] - n2)[rows].max() > 1e-3


@pytest.mark.slow
def test_third_base_consults_the_progress_and_cancels(monkeypatch):
    """The third base asks the progress callback (each smoothing, each solver iteration), and a
    stop asked for inside it raises Cancelled there (stela_wavy with holes, third base on)."""
    from stelaevis._core.errors import Cancelled
    from stelaevis.relief import extraction

    m = family.build("stela_wavy", "holes")
    calls, span = [], []
    orig = extraction._third_base

    def timed(*a, **k):
        span.append(len(calls))
        r = orig(*a, **k)
        span.append(len(calls))
        return r

    monkeypatch.setattr(extraction, "_third_base", timed)
    relief.extract_relief(m, progress=lambda f, msg="": calls.append(f))
    assert len(span) == 2 and span[1] - span[0] >= 3, span
    k = (span[0] + span[1]) // 2
    seen = []

    def stop(f, msg=""):
        seen.append(f)
        return len(seen) <= k

    with pytest.raises(Cancelled):
        relief.extract_relief(m, progress=stop)
    assert len(seen) == k + 1 and len(span) == 3   # stopped inside the third base


@pytest.mark.parametrize("from_zero", [True, False])
def test_base_residual_on_the_integrations_hierarchy(monkeypatch, from_zero):
    """The membrane solved on the integration's AMG transfers (``amg=``) meets its tolerance.

    Both solves stop at ``|A r - b| <= 1e-6 |b|``; so the two solutions differ by at most
    ``2e-6 |b| / lambda_min(A)`` (checked, with lambda_min from the matrix), whether the
    rebased solve starts from zero (:data:`~stelaevis.relief.heights.MEMBRANE_FROM_ZERO`) or
    from the heights.
    """
    from scipy import sparse
    from scipy.sparse.linalg import eigsh

    from stelaevis.relief import heights
    from stelaevis.relief._mesh import adjacency
    from stelaevis.relief.heights import base_residual, integrate_heights

    monkeypatch.setattr(heights, "MEMBRANE_FROM_ZERO", from_zero)

    nx, ny, a = 240, 60, 0.5
    E = _grid_edges(nx, ny)
    X, Y = np.meshgrid(np.arange(nx) * a, np.arange(ny) * a, indexing="ij")
    x, y = X.ravel(), Y.ravel()
    V = np.c_[x, y, 0.2 * np.sin(x / 7.0)]
    n = len(V)
    nB = np.tile([0.0, 0.0, 1.0], (n, 1))
    cache: dict = {}
    integrate_heights(V, E, nB, np.full(n, a * a), solver="amg", cache=cache)
    hole = np.hypot(x - 60.0, y - 15.0) < 8.0
    rng = np.random.default_rng(0)
    h = np.where(hole, -2.0, 0.7) + np.sin(x / 3.0) + 0.05 * rng.normal(size=n)
    for L in (1.0, 0.25):
        own = base_residual(h, ~hole, E, L, a, solver="amg")
        reb = base_residual(h, ~hole, E, L, a, solver="amg", amg=cache["amg"])
        W = adjacency(E, n)
        deg = np.asarray(W.sum(axis=1)).ravel()
        lam = float(deg.mean()) * a ** 2 / (4.0 * L ** 2)
        wb = lam * (~hole).astype(float) + 1e-9 * lam
        A = (sparse.diags(deg + wb) - W).tocsr()
        b = wb * h
        assert np.linalg.norm(A @ reb - b) <= 1e-6 * np.linalg.norm(b)
        lmin = float(eigsh(A, k=1, sigma=0, which="LM", return_eigenvectors=False)[0])
        assert np.linalg.norm(reb - own) <= 2e-6 * np.linalg.norm(b) / lmin


def _rough_plane_with(feature, seed=1, rms=0.2, size=(240.0, 240.0)):
    """A 240 x 240 mm plane (``size``) at 1.5 mm with a rough surface (16 plane waves of 8-30 mm,
    rms ``rms``) and 0.05 mm noise, a deep groove at x = -80 (3 mm, 8 mm wide: the mixture's
    relief) and ``feature(x, y)`` (mm, added) around (30, 0)."""
    rng = np.random.default_rng(seed)
    nw = 16
    lam, th, ph = rng.uniform(8.0, 30.0, nw), rng.uniform(0, np.pi, nw), rng.uniform(0, 2 * np.pi,
                                                                                      nw)
    amp = np.sqrt(2.0 / nw) * rms

    def fn(x, y):
        z = -3.0 * np.clip(1 - np.abs(x + 80) / 4.0, 0, None) ** 0.5 * (np.abs(y) < 80)
        for lk, tk, pk in zip(lam, th, ph, strict=True):
            z = z + amp * np.sin(2 * np.pi / lk * (x * np.cos(tk) + y * np.sin(tk)) + pk)
        return z + feature(x, y)

    return synthetic.height_field(fn, size, 1.5, noise=0.05, seed=seed)


def test_wide_flat_plateau_found_at_full_depth_analytic():
    """A flat-bottomed square 60 x 60 mm, 1 mm deep (3 mm walls), on a rough plane (0.2 mm rms,
    8-30 mm wavelengths) at a base scale of 30 mm: pass 2's base follows its floor (nothing of it
    in pass 1), it reads at about half its depth, under the seed level 6 s_b (1.2-1.3 mm here):
    without the plateau test nothing of it is found and its reported height is the base's (0).
    With it (``plateaus=True``) the square is the one candidate kept, at the base scale itself (its
    height left out of the base holds at 2 and 4 sigma_B), and it is found at full depth: its
    floor's median height within 0.15 mm (the issue's height target) of -1 mm. Measured
    2026-12-18 (seeds 1 and 2): without, found 0.00, median 0.002 / 0.003 mm; with, found 1.00,
    median -1.049 / -1.027 mm, 4.6 / 4.5 scatters at every scale."""
    from stelaevis.relief import extraction as X

    d, half = 1.0, 30.0
    m = _rough_plane_with(lambda x, y: -d * np.clip(
        -np.maximum(np.abs(x - 30) - half, np.abs(y) - half) / 3.0 + 0.5, 0, 1))
    P = np.asarray(m.points)
    floor = (np.abs(P[:, 0] - 30) < half - 3) & (np.abs(P[:, 1]) < half - 3)
    far = ((np.abs(P[:, 0] - 30) > half + 10) | (np.abs(P[:, 1]) > half + 10)) & (
        np.abs(P[:, 0] + 80) > 10)
    res = {}
    for on in (False, True):
        out = relief.extract_relief(m, base_scale=30.0, plateaus=on)
        mask = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
        h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
        res[on] = (mask, h, relief.relief_info(out)["hysteresis"])
        assert not mask[far].any()                      # nothing else, either way
        assert mask[np.abs(P[:, 0] + 80) < 1].mean() > 0.5   # the groove, either way
    mask, h, info = res[False]
    assert mask[floor].mean() < 0.05
    assert abs(np.median(h[floor])) < 0.5 * d           # too shallow: the base followed it
    mask, h, info = res[True]
    pl = info["plateaus"]
    assert pl["kept"] == 1 and pl["plateau_scale"].count(1.0) == 1
    kept = [hs for hs, k in zip(pl["heights_in_scatters"], pl["kept_candidates"], strict=True)
            if k][0]
    assert max(kept) / min(kept) <= X.PLATEAU_TOL
    assert mask[floor].mean() > 0.95
    assert np.median(h[floor]) == pytest.approx(-d, abs=0.15)


def test_smooth_basin_is_not_a_plateau_analytic():
    """A smooth Gaussian basin (sigma 40 mm, 1.5 mm deep) on the same rough plane is a candidate
    of the plateau test but keeps deepening as the base scale grows (left out of the base at
    30 mm its median reads 2.25 / 3.84 scatters at 1 / 2 sigma_B, measured 2026-12-18; the
    4 sigma_B base is then spared: no height can hold from a scale the base may take), as the
    base's own undulation does: it is not kept, and no relief is reported on it."""
    from stelaevis.relief import extraction as X

    m = _rough_plane_with(lambda x, y: -1.5 * np.exp(-((x - 30) ** 2 + y ** 2) / (2 * 40.0 ** 2)))
    out = relief.extract_relief(m, base_scale=30.0, plateaus=True)
    pl = relief.relief_info(out)["hysteresis"]["plateaus"]
    assert pl["testable"] >= 1 and pl["kept"] == 0
    H = np.array(pl["heights_in_scatters"], dtype=float)    # None (spared) -> nan
    assert (H[:, 1] / H[:, 0] > X.PLATEAU_TOL).all()
    P = np.asarray(out.points)
    mask = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    assert not mask[np.abs(P[:, 0] + 80) > 10].any()


def test_plateau_test_computed_near_its_candidates_analytic(monkeypatch):
    """The plateau test's heights computed on the submesh near its candidates equal the whole
    mesh's. The 60 x 60 mm square of the test above, 1 mm deep, at the end of a 480 x 240 mm
    rough plane (sigma_B = 30 mm): at sigma_B the vertices within the local level's reach of it
    (``4.5 sigma_B``) are about half the mesh, and only they are integrated. Their base normals
    are the whole mesh's to float32 round-off; what differs is the integration over less of the
    surface (the whole mesh's edge residuals on the cut edges, the base normals' lack of
    integrability). Tolerance, derived from what the heights decide: each candidate's median
    height (in base scatters) within a tenth of the test's resolution at the least height kept,
    ``(PLATEAU_TOL - 1) PLATEAU_K / 10`` = 0.025 scatters (a fifth of the median's own sampling
    error allowed by PLATEAU_MIN_COUNT), the same candidates kept at the same scales and the
    same mask. Measured 2026-12-18: 53 % of the vertices at sigma_B, medians within 6e-4
    scatters; on the 1 M vertex stela (3 candidates tested) at most 0.007 mm, 0.03 scatters,
    over any vertex."""
    from stelaevis.relief import extraction as X

    d, half, x0 = 1.0, 30.0, 150.0
    m = _rough_plane_with(lambda x, y: -d * np.clip(
        -np.maximum(np.abs(x - x0) - half, np.abs(y) - half) / 3.0 + 0.5, 0, 1),
        size=(480.0, 240.0))
    res = {}
    for local in (False, True):
        monkeypatch.setattr(X, "PLATEAU_LOCAL", local)
        out = relief.extract_relief(m, base_scale=30.0, plateaus=True)
        res[local] = (np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool),
                      relief.relief_info(out)["hysteresis"]["plateaus"])
    (mw, pw), (ml, pl) = res[False], res[True]
    assert pw["local_vertices"] == [None] * len(pw["local_vertices"])
    nv = pl["local_vertices"][0]
    assert nv is not None and nv < 0.6 * m.n_points            # a submesh at sigma_B
    assert pl["kept"] == pw["kept"] == 1
    assert pl["kept_candidates"] == pw["kept_candidates"]
    assert pl["plateau_scale"] == pw["plateau_scale"]
    Hw = np.array(pw["heights_in_scatters"], dtype=float)
    Hl = np.array(pl["heights_in_scatters"], dtype=float)
    assert np.array_equal(np.isnan(Hw), np.isnan(Hl))
    tol = (X.PLATEAU_TOL - 1.0) * X.PLATEAU_K / 10.0
    assert np.nanmax(np.abs(Hl - Hw)) <= tol
    assert np.array_equal(ml, mw)
    P = np.asarray(m.points)
    floor = (np.abs(P[:, 0] - x0) < half - 3) & (np.abs(P[:, 1]) < half - 3)
    assert ml[floor].mean() > 0.95


def _square_plateau():
    """The square of the plateau tests above (60 x 60 mm, 1 mm deep, 3 mm walls) on a rough
    plane."""
    d, half = 1.0, 30.0
    return _rough_plane_with(lambda x, y: -d * np.clip(
        -np.maximum(np.abs(x - 30) - half, np.abs(y) - half) / 3.0 + 0.5, 0, 1))


def _same_plateau_decisions(m0, p0, m1, p1):
    """Two runs of the plateau test, old path (``m0``, record ``p0``) and new: one candidate
    kept by both, the same kept flags, every median height equal to 1e-9 scatters (the same
    computed ones) and the same mask."""
    assert p1["kept"] == p0["kept"] == 1
    assert p1["kept_candidates"] == p0["kept_candidates"]
    H0 = np.array(p0["heights_in_scatters"], dtype=float)
    H1 = np.array(p1["heights_in_scatters"], dtype=float)
    assert np.array_equal(np.isnan(H0), np.isnan(H1))
    assert np.nanmax(np.abs(H1 - H0)) <= 1e-9
    assert np.array_equal(m1, m0)


def test_plateau_search_takes_pass_2s_sums_analytic(monkeypatch):
    """The plateau test's search base (2 sigma_B over pass 2's exclusion) takes pass 2's sums
    over that exclusion at the scales of pass 2's ladder (``PLATEAU_REUSE``) instead of
    convolving them again: fewer Gaussian sums, the same heights. The square of the tests
    above (60 x 60 mm, 1 mm deep, sigma_B = 30 mm): the same sums are the same floats (one
    process, the same calls), so the medians are asked equal to 1e-9 scatters, far below the
    test's resolution ``(PLATEAU_TOL - 1) PLATEAU_K`` = 0.25; the same candidates kept and the
    same mask. Measured 2026-12-18 on stela_wide and the 1 M vertex stela (every median equal
    to the last digit)."""
    from stelaevis.relief import base as bm
    from stelaevis.relief import extraction as X

    m = _square_plateau()
    orig = bm.smooth_normals
    res = {}
    for reuse in (False, True):
        calls = []

        def counted(*a, calls=calls, **k):
            calls.append(1)
            return orig(*a, **k)

        monkeypatch.setattr(X, "PLATEAU_REUSE", reuse)
        monkeypatch.setattr(bm, "smooth_normals", counted)
        out = relief.extract_relief(m, base_scale=30.0, plateaus=True)
        monkeypatch.setattr(bm, "smooth_normals", orig)
        res[reuse] = (np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool),
                      relief.relief_info(out)["hysteresis"]["plateaus"], len(calls))
    (m0, p0, n0), (m1, p1, n1) = res[False], res[True]
    assert n1 < n0                                  # sums not convolved again
    _same_plateau_decisions(m0, p0, m1, p1)


def test_plateau_bases_by_scale_analytic(monkeypatch):
    """The plateau test's bases compute each ladder scale at the vertices that blend it only
    (``PLATEAU_BY_SCALE``, ``base_normals(by_scale=True)``): the smaller scales of a base's
    ladder are blended by the vertices whose scale a border or the base's curvature lowered,
    and their sums and support shifts elsewhere enter with weight 0. The same terms (each
    vertex of weight > 0 keeps all its edges, in their order): on the square of the tests above
    the medians are asked equal to 1e-9 scatters (far below the test's resolution
    ``(PLATEAU_TOL - 1) PLATEAU_K`` = 0.25), the same candidates kept, the same mask, and the
    path taken for some scale. Measured 2026-12-18: equal to the last digit on stela_wide (4 of
    its 12 scale steps by rows) and the 1 M vertex stela."""
    from stelaevis.relief import base as bm
    from stelaevis.relief import extraction as X

    m = _square_plateau()
    orig = bm._scale_at_blending
    res = {}
    for flag in (False, True):
        taken = []

        def counted(*a, taken=taken, **k):
            r = orig(*a, **k)
            taken.append(r is not None)
            return r

        monkeypatch.setattr(X, "PLATEAU_BY_SCALE", flag)
        monkeypatch.setattr(bm, "_scale_at_blending", counted)
        out = relief.extract_relief(m, base_scale=30.0, plateaus=True)
        res[flag] = (np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool),
                     relief.relief_info(out)["hysteresis"]["plateaus"], sum(taken))
    (m0, p0, n0), (m1, p1, n1) = res[False], res[True]
    assert n0 == 0 and n1 >= 1
    _same_plateau_decisions(m0, p0, m1, p1)


def test_plateau_bases_in_threads_equal_the_main_threads_analytic(monkeypatch):
    """The plateau test's base normals begun in a thread (``PLATEAU_AHEAD``: the search base
    beside the first growth; ``PLATEAU_TEST_AHEAD``: the bases at 2 and 4 sigma_B while the one
    at sigma_B is integrated), on numba's one-thread kernels and views of the grids with work
    grids of their own: the same calls, so the same floats. On the square of the tests above
    (every size threaded, the test's bases over the whole mesh): the mask and the heights
    equal to the last bit (one process, the same machine), the same plateau record, and the
    threads' results taken (the main thread computes fewer bases). Measured 2026-12-18 on the
    1 M vertex stela: mask and heights equal, 0 of 981,552 vertices differ."""
    import threading

    from stelaevis.relief import extraction as X

    m = _square_plateau()
    orig = X._plateau_base
    monkeypatch.setattr(X, "PLATEAU_AHEAD_VERTICES", 0)
    monkeypatch.setattr(X, "PLATEAU_LOCAL", False)
    res = {}
    for flag in (False, True):
        where = []

        def counted(*a, where=where, **k):
            where.append(threading.current_thread() is threading.main_thread())
            return orig(*a, **k)

        monkeypatch.setattr(X, "PLATEAU_AHEAD", flag)
        monkeypatch.setattr(X, "PLATEAU_TEST_AHEAD", flag)
        monkeypatch.setattr(X, "_plateau_base", counted)
        out = relief.extract_relief(m, base_scale=30.0, plateaus=True)
        res[flag] = (np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool),
                     np.asarray(out.point_data[N.RELIEF_HEIGHT]),
                     relief.relief_info(out)["hysteresis"]["plateaus"], where)
    (m0, h0, p0, w0), (m1, h1, p1, w1) = res[False], res[True]
    assert all(w0) and len(w0) >= 3
    # the search and at least one test base in the threads, the main thread spared them
    assert w1.count(False) >= 2
    assert w1.count(True) <= len(w0) - 2
    _same_plateau_decisions(m0, p0, m1, p1)
    assert p1["heights_in_scatters"] == p0["heights_in_scatters"]
    assert np.array_equal(h1, h0)


def test_accelerating_deepening_is_not_a_plateau():
    """The rule of ``PLATEAU_ACCEL`` on the heights (in scatters) at 1, 2 and 4 sigma_B, all
    beyond ``PLATEAU_K`` and each step within ``PLATEAU_TOL``: a height that deepens at both
    octaves, the second faster by more than ``PLATEAU_ACCEL_MARGIN`` in log, is not kept (the
    stela_wide natural dip measured on branch relief-plateau3: 3.19 / 3.29 / 3.53); one that
    deepens slower at the second octave (a carved band: 3.47 / 3.65 / 3.78), equally at both
    (the closed face's band piece: 3.716 / 3.848 / 3.986, 4e-4 faster), or that first rises and
    then falls is kept at sigma_B; a dip still accelerating from 2 sigma_B on is not kept there
    either (the step into the plateau scale counts)."""
    from stelaevis.relief import extraction as X

    ks = np.array([1.0, 2.0, 4.0])
    M = np.array([[3.19, 3.29, 3.53], [3.47, 3.65, 3.78], [3.716, 3.848, 3.986],
                  [3.30, 3.20, 3.32], [2.45, 2.52, 2.73]]).T
    scale = np.full(M.shape[1], 10.0)           # k times it within sigma_B at every scale
    first = X._plateau_first(M, ks, scale, 40.0)
    assert first.tolist() == [-1, 0, 0, 0, -1]
    # the same heights without the rule: only the ratio test (the dip kept at sigma_B, the
    # last one from 2 sigma_B on, under PLATEAU_K at sigma_B)
    try:
        X.PLATEAU_ACCEL = False
        assert X._plateau_first(M, ks, scale, 40.0).tolist() == [0, 0, 0, 0, 1]
    finally:
        X.PLATEAU_ACCEL = True
    # the margin: a second octave faster by just under / over it
    g = 0.03
    for extra, kept in ((0.9, True), (1.1, False)):
        c = 3.0 * np.exp(g) * np.exp(g + extra * X.PLATEAU_ACCEL_MARGIN)
        Mm = np.array([[3.0], [3.0 * np.exp(g)], [c]])
        assert (X._plateau_first(Mm, ks, scale[:1], 40.0)[0] == 0) == kept


@pytest.mark.slow
def test_wide_weathered_stela_closed_equals_open_with_the_plateau_test():
    """stela_wide with the defaults (the plateau test on since 0.3.9): its closed slab's face
    gets the open scan's mask (IoU >= 0.98, issue 14), and no relief off the face. Before
    branch relief-plateau3 0.963: the open scan kept a natural dip 1.47 mm deep (now not kept:
    its heights deepen faster at the second octave, ``PLATEAU_ACCEL``) and the closed face
    lacked a band piece of 95 vertices (under the former 101-vertex rule,
    ``PLATEAU_MIN_COUNT``); measured 0.993."""
    o = family.build("stela_wide", "open")
    c = family.build("stela_wide", "closed")
    mo = np.asarray(relief.extract_relief(o).point_data[N.RELIEF_MASK]).astype(bool)
    mc = np.asarray(relief.extract_relief(c).point_data[N.RELIEF_MASK]).astype(bool)
    front = np.asarray(c.point_data["front_index"])
    on = front >= 0
    face = np.zeros(o.n_points, dtype=bool)
    face[front[on]] = mc[on]
    assert _iou(face, mo) >= 0.98
    truth = np.asarray(c.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    assert not (mc & ~on & ~truth).any()


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["open", "holes", "closed"])
def test_wide_weathered_stela_with_the_plateau_test(variant):
    """stela_wide (0.4 mm roughness correlated up to 50 mm, flat areas and bands 20-40 mm wide,
    1-5 mm deep) with the defaults (the plateau test on since 0.3.9): IoU >= 0.85 (issue 14).
    Two of its elements, flat areas 1.0 and 1.1 mm deep, were never found (0.793 / 0.792 /
    0.794 on open / holes / closed with ``plateaus=False``, the defaults before) until the
    plateau test kept them; measured 2026-12-18: 0.909 / 0.870 / 0.906."""
    m = family.build("stela_wide", variant)
    out = relief.extract_relief(m)
    truth = np.asarray(m.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    mask = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    assert relief.relief_info(out)["hysteresis"]["plateaus"]["kept"] >= 1
    assert _iou(mask, truth) >= 0.85
