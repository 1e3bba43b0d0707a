"""Sample meshes: committed files reproduce (within the stated tolerance), truth is right."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from stelaevis import samples
from stelaevis._core import meshutil as mu
from stelaevis._core import names
from stelaevis._core.errors import InvalidParameterError


@pytest.fixture(scope="module")
def built():
    return {name: samples.build(name) for name in samples.names()}


def _closed_and_consistent(V, F):
    _, counts = mu.unique_edges(F)
    he = mu.edges(F)
    key = he[:, 0] * len(V) + he[:, 1]
    return bool((counts == 2).all()) and len(np.unique(key)) == len(key)


def _boundary_loops(F, n):
    be = mu.boundary_edges(F)
    A = coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
    ncomp, lab = connected_components(A, directed=False)
    return len(np.unique(lab[np.unique(be)]))


def _positive_fraction(f):
    """Fraction of each triangle where the linear interpolant of corner values f (M, 3) >= 0."""
    pos = f >= 0
    k = pos.sum(axis=1)
    out = (k == 3).astype(float)
    for n_single, sign in ((1, 1.0), (2, -1.0)):
        rows = np.flatnonzero(k == n_single)
        if len(rows) == 0:
            continue
        g = sign * f[rows]
        lone = np.argmax(g >= 0 if sign > 0 else g > 0, axis=1)  # the vertex alone on its side
        fl = g[np.arange(len(rows)), lone]
        others = g[np.arange(len(rows))[:, None], (lone[:, None] + [1, 2]) % 3]
        frac = fl ** 2 / ((fl - others[:, 0]) * (fl - others[:, 1]))
        out[rows] = frac if sign > 0 else 1 - frac
    return out


# --- the committed files ------------------------------------------------------------------

@pytest.mark.parametrize("name", ["stela_closed", "stela_open", "relief", "sherd"])
def test_committed_file_is_reproduced_within_tolerance(name, built, sample_data_dir):
    # across CPUs only within samples.POINT_ATOL / ARRAY_RTOL (their derivation is at their
    # definition): the files were written on another machine than the one running this
    committed = sample_data_dir / samples.FILES[name]
    assert committed.is_file(), "run `stelaevis sample --regenerate` and commit sample_data/"
    plain = pv.read(str(committed))
    assert samples.compare(built[name], plain) == []
    # what a user loads (through stelaevis.read) is the file's content exactly (one machine)
    loaded = samples.load(name)
    np.testing.assert_array_equal(np.asarray(loaded.points), np.asarray(plain.points))
    assert loaded.points.dtype == np.float64
    for k in built[name].point_data.keys():
        np.testing.assert_array_equal(loaded.point_data[k], plain.point_data[k])
        assert loaded.point_data[k].dtype == built[name].point_data[k].dtype


@pytest.mark.slow
def test_written_file_reads_back_bit_for_bit(built, tmp_path):
    # written and read on this machine: bit for bit
    out = tmp_path / "sherd.vtp"
    samples.write_sample(built["sherd"], out)
    assert samples.compare(built["sherd"], pv.read(str(out)), exact=True) == []
    with pytest.raises(Exception, match="already exists"):
        samples.write_sample(built["sherd"], out)


def test_compare_reports_a_change(built):
    a = built["relief"]
    b = a.copy()
    h = np.asarray(a.point_data[names.TRUE_HEIGHT])
    # one ulp-sized change (last bits, as between CPUs): accepted, but not bit for bit
    b.point_data[names.TRUE_HEIGHT] = h + 1e-15
    assert samples.compare(a, b) == []
    (msg,) = samples.compare(a, b, exact=True)
    assert msg.startswith("point array 'true_height' differs by up to 1.")  # 1e-15 + rounding
    # a real change (1e-6 mm on 1.5 mm: 1000 x the tolerance) is reported
    b.point_data[names.TRUE_HEIGHT] = h + np.where(np.arange(len(h)) == 7, 1e-6, 0.0)
    (msg,) = samples.compare(a, b)
    assert msg.startswith("point array 'true_height' differs by up to 1e-06 (tolerance 1e-09")
    b.point_data[names.TRUE_HEIGHT] = h
    # points: 1e-12 mm accepted (below POINT_ATOL = 1e-9 mm), 1e-8 mm is not
    P = np.asarray(a.points)
    b.points = P + 1e-12
    largest = {}
    assert samples.compare(a, b, largest=largest) == []
    assert 0 < largest["points"] <= 2e-12
    b.points = P + np.where(np.arange(len(P)) == 3, 1e-8, 0.0)[:, None]
    assert samples.compare(a, b) == ["points differ by up to 1e-08 mm (tolerance 1e-09 mm)"]
    b.points = P
    # integer arrays and faces: exactly
    m = np.asarray(a.point_data[names.RELIEF_MASK_TRUE]).copy()
    m[0] ^= 1
    b.point_data[names.RELIEF_MASK_TRUE] = m
    assert samples.compare(a, b) == ["point array 'true_relief_mask' differs"]
    b.point_data[names.RELIEF_MASK_TRUE] = a.point_data[names.RELIEF_MASK_TRUE]
    F = np.asarray(a.regular_faces).copy()
    F[0] = F[0, ::-1]
    c = pv.PolyData.from_regular_faces(P, F)
    c.point_data.update(a.point_data)
    c.field_data.update(a.field_data)
    assert samples.compare(a, c) == ["faces differ"]
    assert samples.compare(a, b) == []


def test_integer_truth_has_a_margin_over_the_tolerance():
    """Integer arrays and faces are compared exactly: the float values they are thresholded
    from must not lie within the tolerance of the threshold, or another CPU could flip them.

    ``carved_mask`` = ``true_depth > 0.2`` and the holes of the open stela (faces whose centroid
    lies within the radius) sit >= 6.9e-5 mm and 3.8e-3 mm from their thresholds (measured),
    i.e. >= 1e4 x the tolerance. (The relief mask, B >= 0.5, has points at B = 0.5 exactly in
    theory, 3.7e-15 off in practice; B is made of correctly rounded +, -, x, / and scipy's erf,
    one scalar implementation without CPU dispatch, so it is the same on every x86-64 CPU.)"""
    V, F, depth, kind, design, pits, _ = samples._stela_front(0)
    tol = samples.ARRAY_RTOL * depth.max()
    assert np.abs(depth - samples.MASK_DEPTH).min() > 1e3 * tol
    centers, radii = design["holes"]
    cen = V[F].mean(axis=1)[:, :2]
    gap = np.hypot(cen[:, None, 0] - centers[:, 0], cen[:, None, 1] - centers[:, 1]) - radii
    assert np.abs(gap).min() > 1e3 * samples.POINT_ATOL


def test_sample_folder_is_small(sample_data_dir):
    total = sum(p.stat().st_size for p in sample_data_dir.iterdir() if p.is_file())
    assert total < 10e6


def test_generator_is_seeded():
    # same seed, same process: bit for bit
    a = samples.relief_object(seed=0)
    b = samples.relief_object(seed=0)
    c = samples.relief_object(seed=1)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)


def test_load_generates_when_the_file_is_absent(monkeypatch, tmp_path, built):
    monkeypatch.setattr(samples, "SAMPLE_DIR", tmp_path)
    with pytest.warns(UserWarning, match="generating 'sherd' in memory"):
        m = samples.load("sherd")
    assert samples.compare(m, built["sherd"], exact=True) == []  # same process: bit for bit


def test_names_and_bad_names():
    assert samples.names() == ["stela_closed", "stela_open", "relief", "sherd"]
    with pytest.raises(InvalidParameterError, match="stela_open"):
        samples.load("stela")
    with pytest.raises(InvalidParameterError):
        samples.stela("half")


# --- stela ground truth -------------------------------------------------------------------

def test_stela_front_geometry_matches_the_truth():
    V, F, depth, kind, design, pits, parts = samples._stela_front(0)
    # z = uncarved surface - design depth + scan noise, exactly as documented
    np.testing.assert_array_equal(V[:, 2], parts["uncarved_z"] - depth + parts["noise"])
    # 120 701 iid samples: sd estimate within ~0.4 % (1/sqrt(2N)); allow 2 %
    assert parts["noise"].std() == pytest.approx(0.05, rel=0.02)
    rough = parts["uncarved_z"] - (-(V[:, 0] ** 2) / 3000 - V[:, 1] ** 2 / 8000
                                   + 1.5 * np.sin(2 * np.pi * (V[:, 0] + 0.3 * V[:, 1]) / 280
                                                  + 0.4))
    assert rough.std() == pytest.approx(0.35, rel=1e-6)
    assert 1.0 < np.ptp(rough) < 3.5


def test_stela_truth_arrays(built):
    m = built["stela_open"]
    d = np.asarray(m.point_data[names.TRUE_DEPTH])
    mask = np.asarray(m.point_data[names.CARVED_MASK])
    kind = np.asarray(m.point_data[names.CARVING_ID])
    assert mask.dtype == np.uint8 and kind.dtype == np.uint8
    assert d.min() == 0.0
    np.testing.assert_array_equal(mask, (d > samples.MASK_DEPTH).astype(np.uint8))
    np.testing.assert_array_equal(kind > 0, d > 0)
    P = np.asarray(m.points)
    # ring depths: 4 mm and 3 mm at the centre line (grid nodes within ~0.1 mm of it)
    for (cx, cy), rc, w, dd in samples._stela_design()["rings"]:
        on = (kind == samples.RING) & (np.hypot(P[:, 0] - cx, P[:, 1] - cy) < rc + w)
        assert d[on].max() == pytest.approx(dd, abs=0.01)
        assert 3.0 <= d[on].max() <= 4.0
        assert on.sum() > 0.9 * 2 * np.pi * rc * w  # footprint area (1 mm² per vertex)
    assert d[kind == samples.VGROOVE].max() == pytest.approx(2.0, abs=0.05)
    assert d[kind == samples.FAINT].max() == pytest.approx(1.0, abs=0.01)
    pecked = d[kind == samples.PECKED]
    assert 1.1 < pecked.max() <= 1.3 and len(pecked) > 1000
    # every kind is present with a fair share of carved vertices
    for k in (samples.RING, samples.VGROOVE, samples.FAINT, samples.PECKED):
        assert (mask[kind == k] == 1).sum() > 300
    assert 0.03 < mask.mean() < 0.15


@pytest.mark.slow
def test_stela_closed_is_a_watertight_outward_solid(built):
    m = built["stela_closed"]
    V, F = mu.triangles(m)
    assert _closed_and_consistent(V, F)
    assert m.n_points < 200_000
    vol = mu.signed_volume(V, F)
    assert vol > 0
    # 300 x 400 mm front, back 150 mm behind the lowest front point; the front bulges ~15 mm
    assert 300 * 400 * 150 < vol < 300 * 400 * 170
    front = np.asarray(m.point_data[samples.FRONT_FACE])
    n_front = 301 * 401
    assert front[:n_front].all() and not front[n_front:].any()
    # the back is flat (up to its 0.05 mm noise) and faces -z
    back = V[:, 2] < V[:, 2].min() + 0.5
    assert back.sum() >= 61 * 81
    assert np.asarray(m.point_data[names.TRUE_DEPTH])[~front.astype(bool)].max() == 0


def test_stela_open_is_the_closed_front_with_holes(built):
    o, c = built["stela_open"], built["stela_closed"]
    idx = np.asarray(o.point_data[samples.CLOSED_INDEX])
    np.testing.assert_array_equal(np.asarray(o.points), np.asarray(c.points)[idx])
    for k in (names.TRUE_DEPTH, names.CARVED_MASK, names.CARVING_ID):
        np.testing.assert_array_equal(o.point_data[k], np.asarray(c.point_data[k])[idx])
    assert (np.asarray(c.point_data[samples.FRONT_FACE])[idx] == 1).all()
    V, F = mu.triangles(o)
    # front only: no base, no back: every face looks to +z; outer outline plus three holes
    assert mu.face_normals(V, F)[:, 2].min() > 0.2  # the ring walls are the steepest
    assert np.ptp(V[:, 2]) < 40
    assert _boundary_loops(F, len(V)) == 4
    # the holes took no carved vertex and lie where the design says
    removed = np.setdiff1d(np.arange(301 * 401), idx)
    assert len(removed) > 0
    assert np.asarray(c.point_data[names.TRUE_DEPTH])[removed].max() == 0
    centers = np.asarray(o.field_data["hole_centers"])
    radii = np.asarray(o.field_data["hole_radius"])
    rem = np.asarray(c.points)[removed, :2]
    near = np.hypot(rem[:, None, 0] - centers[:, 0], rem[:, None, 1] - centers[:, 1])
    assert (near.min(axis=1) <= radii.max() + 1.0).all()
    clearance = np.asarray(o.field_data["hole_clearance"])
    assert (clearance > 5).all()
    assert 15 <= clearance[0] <= 20  # the hole next to the big ring


# --- relief object ------------------------------------------------------------------------

def test_relief_heights_mask_and_base(built):
    m = built["relief"]
    V, F = mu.triangles(m)
    th = np.asarray(m.point_data[names.TRUE_HEIGHT])
    mask = np.asarray(m.point_data[names.RELIEF_MASK_TRUE])
    assert mask.dtype == np.uint8
    assert th.min() >= 0 and th.max() == pytest.approx(1.5, abs=0.01)
    assert th[mask == 0].max() < 0.75 + 1e-9 and th[mask == 1].min() >= 0.75
    # radial distance from the cylinder axis (the y axis through z = -80) = 80 + height
    r = np.hypot(V[:, 0], V[:, 2] + 80.0)
    resid = r - 80.0 - th  # roughness 0.03 mm RMS + noise 0.02 mm
    assert abs(resid.mean()) < 0.01 and resid.std() < 0.05
    # area inside the half-height contour, on the base's (u, v) grid (0.4 mm, linear
    # interpolation per triangle) vs the design area: the contour of blurred rectangles is
    # the design outline except at corners (convex ones lose, concave ones gain: measured 0.1 %)
    f = th / 1.5 - 0.5
    area = 0.08 * _positive_fraction(f[F]).sum()
    assert area == pytest.approx(m.field_data["design_area"][0], rel=0.01)
    # counting vertices is biased by the grid (half a row per edge): a looser check
    assert mask.sum() * 0.16 == pytest.approx(m.field_data["design_area"][0], rel=0.08)
    # open patch with outward normals (away from the axis)
    assert _boundary_loops(F, len(V)) == 1
    n = mu.face_normals(V, F)
    c = V[F].mean(axis=1)
    radial = np.column_stack([c[:, 0], np.zeros(len(c)), c[:, 2] + 80.0])
    assert (np.einsum("ij,ij->i", n, radial) > 0).mean() > 0.99


# --- sherd --------------------------------------------------------------------------------

def test_sherd_axis_and_profile_match_the_motion(built):
    m = built["sherd"]
    V, F = mu.triangles(m)
    assert _closed_and_consistent(V, F)
    vol = mu.signed_volume(V, F)
    # shell volume: (π/2) ∫ (ρ² - (ρ-6)²)/2 dz over ~55 mm of height (outline wiggles)
    z = np.linspace(2.5, 57.5, 1000)
    rho = 50 + 10 * np.sin(z / 20)
    expect = np.pi / 2 * np.trapezoid((rho ** 2 - (rho - 6) ** 2) / 2, z)
    assert vol == pytest.approx(expect, rel=0.05)
    Rm = np.asarray(m.field_data["rotation"]).reshape(3, 3)
    np.testing.assert_allclose(Rm @ Rm.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(Rm) == pytest.approx(1.0)
    p0 = np.asarray(m.field_data["axis_point"])
    a = np.asarray(m.field_data["axis_direction"])
    assert np.linalg.norm(a) == pytest.approx(1.0)
    # from the recorded axis alone: outer vertices sit at the recorded profile radius
    outer = np.asarray(m.point_data["outer"]) == 1
    q = V[outer] - p0
    h = q @ a
    rad = np.linalg.norm(q - np.outer(h, a), axis=1)
    prof = np.interp(h, m.field_data["profile_z"], m.field_data["profile_r"])
    resid = rad - prof
    assert abs(resid.mean()) < 0.01 and resid.std() < 0.06  # 0.05 mm noise
    assert 0 < h.min() < 5 and 55 < h.max() < 60
    # a quarter of the circumference
    q2 = (V[outer] - p0) @ Rm
    ang = np.arctan2(q2[:, 1], q2[:, 0])
    assert np.ptp(ang) == pytest.approx(np.pi / 2, abs=0.15)
