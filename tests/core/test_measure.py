"""stelaevis.measure against analytic values (ALGORITHMS.md §C1–C3, §D) and the sample stela."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from stelaevis import samples, synthetic
from stelaevis._core.errors import IllPosedError, InvalidMeshError, InvalidParameterError
from stelaevis.measure import measurements as M


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def sphere():
    return synthetic.sphere(10.0, spacing=0.5)


@pytest.fixture(scope="module")
def stela_open():
    return samples.stela("open")


def _pairs(rng, candidates, V, n=16, min_dist=3.0):
    out = []
    for a, b in rng.choice(candidates, (4 * n, 2)):
        if np.linalg.norm(V[a] - V[b]) > min_dist:
            out.append((int(a), int(b)))
    return out[:n]


def _rel_errors(mesh, pairs, truth, method):
    e = np.array([M.geodesic_distance(mesh, a, b, method=method, path=False).value
                  / truth(a, b) - 1.0 for a, b in pairs])
    return np.abs(e).max(), np.abs(e).mean()


# ----------------------------------------------------------------------------- records
def test_record_to_dict_and_save_json_csv(tmp_path, sphere):
    rec = M.geodesic_distance(sphere, 0, 100)
    d = rec.to_dict()
    json.dumps(d)  # JSON-safe (numpy arrays converted)
    assert d["kind"] == "geodesic_distance" and d["unit"] == "mm"
    assert len(d["extra"]["path"]) >= 2
    back = M.Measurement.from_dict(d)
    assert back.value == pytest.approx(rec.value) and back.path.shape[1] == 3
    vol = M.volume(sphere)
    pj = M.save_measurements([rec, vol], tmp_path / "m.json")
    data = json.load(open(pj))
    assert [m["kind"] for m in data["measurements"]] == ["geodesic_distance", "volume"]
    assert data["measurements"][1]["value"] == pytest.approx(vol.value)
    pc = M.save_measurements([rec, vol], tmp_path / "m.csv")
    rows = list(csv.DictReader(open(pc)))
    assert float(rows[1]["value"]) == pytest.approx(vol.value)
    assert json.loads(rows[0]["inputs"])["method"] == "exact"  # the default
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp")]  # atomic, no leftovers
    with pytest.raises(InvalidParameterError, match="json or .csv"):
        M.save_measurements([rec], tmp_path / "m.txt")


# ----------------------------------------------------------------------------- distances
def test_euclidean_distance_snaps_points_to_the_surface(sphere):
    r = M.euclidean_distance(sphere, (0, 0, 12.0), (0, 0, -13.0))
    # the closest surface points are the poles (vertices of the geodesic sphere: z = ±10)
    assert r.value == pytest.approx(20.0, abs=1e-3)
    assert r.extra["a_snap_distance"] == pytest.approx(2.0, abs=1e-3)
    assert "snapped" in r.method
    v = np.asarray(sphere.points)
    r2 = M.euclidean_distance(sphere, 3, 7)
    assert r2.value == pytest.approx(np.linalg.norm(v[3] - v[7]))
    assert r2.extra["a_snap_distance"] == 0.0


def test_geodesic_plane_equals_euclidean():
    pl = synthetic.plane(size=40.0, spacing=0.5)
    V = np.asarray(pl.points)
    inner = np.flatnonzero(np.abs(V[:, :2]).max(1) < 15)
    pairs = _pairs(np.random.default_rng(1), inner, V, min_dist=5.0)

    def truth(a, b):
        return np.linalg.norm(V[a] - V[b])

    hmax, hmean = _rel_errors(pl, pairs, truth, "heat")
    emax, _ = _rel_errors(pl, pairs, truth, "exact")
    # heat method: ~1 % mean error (Crane et al. 2013); measured 2.6 % max / 0.7 % mean here
    assert hmax < 0.05 and hmean < 0.015
    assert emax < 1e-6  # a straight line is an exact polyhedral geodesic


def test_geodesic_sphere_arccos(sphere):
    R = 10.0
    V = np.asarray(sphere.points)
    pairs = _pairs(np.random.default_rng(2), np.arange(len(V)), V)

    def truth(a, b):
        return R * np.arccos(np.clip(V[a] @ V[b] / R**2, -1, 1))

    hmax, hmean = _rel_errors(sphere, pairs, truth, "heat")
    emax, emean = _rel_errors(sphere, pairs, truth, "exact")
    assert hmax < 0.03 and hmean < 0.015  # measured 1.4 % / 0.7 %
    # polyhedral geodesics on an inscribed mesh are shorter by ~ h²/(24 R²) ~ 1e-4
    assert emax < 2e-3 and emean < 1e-3


def test_geodesic_cylinder_unrolled():
    R = 10.0
    cy = synthetic.cylinder(R, 30.0, spacing=0.5, capped=False)
    V = np.asarray(cy.points)
    th = np.arctan2(V[:, 1], V[:, 0])
    ok = np.flatnonzero((V[:, 2] > 5) & (V[:, 2] < 25))
    rng = np.random.default_rng(3)
    pairs = [(a, b) for a, b in _pairs(rng, ok, V, n=60)
             if abs(np.angle(np.exp(1j * (th[a] - th[b])))) < 2.5][:16]

    def truth(a, b):
        return np.hypot(R * np.angle(np.exp(1j * (th[a] - th[b]))), V[a, 2] - V[b, 2])

    hmax, hmean = _rel_errors(cy, pairs, truth, "heat")
    emax, _ = _rel_errors(cy, pairs, truth, "exact")
    assert hmax < 0.05 and hmean < 0.015  # measured 2.9 % / 0.8 %
    assert emax < 2e-3


def test_geodesic_goes_around_a_hole():
    pl = synthetic.punch_holes(synthetic.plane(size=40.0, spacing=0.25), [[0.0, 0.0]], 5.0)
    r = M.geodesic_distance(pl, (-10.0, 0.0, 0.0), (10.0, 0.0, 0.0), method="exact")
    # tangent-arc-tangent around a disc of radius 5 between points 10 mm from its centre;
    # the punched hole is jagged (faces removed by centroid), at most ~1 edge larger
    expected = 2 * np.sqrt(100 - 25) + 5 * np.pi / 3
    assert expected < r.value < expected * 1.02
    P = r.path
    assert np.linalg.norm(P[:, :2], axis=1).min() > 4.9  # the path avoids the hole
    assert r.extra["path_length"] == pytest.approx(r.value)


def test_geodesic_solver_is_cached(sphere):
    from stelaevis._core.context import context_of

    M.clear_cache()
    M.geodesic_distance(sphere, 0, 50, method="heat")
    ctx = context_of(sphere)
    solver = ctx.get(("heat", 1.0))
    assert solver is not None
    M.geodesic_distance(sphere, 5, 60, method="heat")
    assert ctx.get(("heat", 1.0)) is solver
    # the reverse query 50 → 0 reads the field computed from 0: no new field
    d1 = M.geodesic_distance(sphere, 50, 0, method="heat", path=False).value
    assert sorted(k[1] for k in ctx.get("heat_fields").keys()) == [0, 5]
    assert d1 == pytest.approx(M.geodesic_distance(sphere, 0, 50, method="heat",
                                                       path=False).value)
    # a modified mesh is a different key: never a stale solver
    moved = sphere.copy()
    moved.points = moved.points * 1.5
    M.geodesic_distance(moved, 0, 50, method="heat", path=False)
    other = context_of(moved)
    assert other is not ctx and other.get(("heat", 1.0)) not in (None, solver)
    # the default (exact) reuses its cached edge-flip solver the same way
    M.geodesic_distance(sphere, 0, 50)
    flip = context_of(sphere).get("edgeflip")
    M.geodesic_distance(sphere, 7, 70)
    assert context_of(sphere).get("edgeflip") is flip


def test_geodesic_between_pieces_is_ill_posed(sphere):
    two = sphere.merge(synthetic.sphere(5.0, spacing=1.0).translate((30, 0, 0)))
    with pytest.raises(IllPosedError, match="different connected pieces"):
        M.geodesic_distance(two, (0, 0, 10), (30, 0, 5))
    with pytest.raises(InvalidParameterError, match="method"):
        M.geodesic_distance(sphere, 0, 1, method="dijkstra")
    with pytest.raises(InvalidParameterError, match="out of range"):
        M.geodesic_distance(sphere, 0, 10**9)


def test_geodesic_field(sphere):
    out = M.geodesic_field(sphere, (0, 0, 10.0))
    d = out.point_data["geodesic_distance"]
    V = np.asarray(sphere.points)
    src = int(np.argmin(d))
    truth = 10.0 * np.arccos(np.clip(V @ V[src] / 100.0, -1, 1))
    far = truth > 3
    assert d[src] == pytest.approx(0.0, abs=1e-9)
    assert np.abs(d[far] / truth[far] - 1).mean() < 0.015
    assert "geodesic_distance" not in sphere.point_data


# ----------------------------------------------------------------------------- volume
def test_volume_closed_box_and_sphere(sphere):
    box = synthetic.box((40.0, 30.0, 20.0), spacing=2.0)
    r = M.volume(box)
    # 2 600 positive terms of a few roundings each, summed in any order, on any CPU:
    # <= (n + 10) eps = 2.9e-13 relative; 1e-12 leaves 3x
    assert r.value == pytest.approx(24000.0, rel=1e-12)
    assert r.unit == "mm^3" and "divergence" in r.method
    R = 10.0
    vs = M.volume(sphere).value
    # inscribed polyhedron: under-estimate of order (h/R)² (measured 0.1 %)
    assert 0.995 * 4 / 3 * np.pi * R**3 < vs < 4 / 3 * np.pi * R**3
    import pyvista as pv

    flipped = pv.PolyData.from_regular_faces(np.asarray(box.points),
                                             np.asarray(box.regular_faces)[:, ::-1])
    rf = M.volume(flipped)
    assert rf.value == pytest.approx(24000.0) and rf.extra["inward_orientation"]


def test_volume_open_mesh_refused_or_capped():
    tube = synthetic.cylinder(10.0, 30.0, spacing=0.5, capped=False)
    with pytest.raises(InvalidMeshError, match="allow_open=True"):
        M.volume(tube)
    r = M.volume(tube, allow_open=True)
    assert r.extra["holes"] == 2 and "capping 2 hole" in r.method
    # fan caps are exact for the planar rim polygons: the inscribed prism's volume
    n = r.extra["boundary_edges"] // 2
    prism = 0.5 * n * 100.0 * np.sin(2 * np.pi / n) * 30.0
    assert r.value == pytest.approx(prism, rel=1e-9)
    assert r.extra["cap_area"] == pytest.approx(2 * prism / 30.0, rel=1e-9)


def test_volume_against_a_plane_and_errors():
    dim = synthetic.dimple(R=5.0, size=30.0, spacing=0.25)
    r = M.volume(dim, plane=((0, 0, 0), (0, 0, 1)))
    assert r.value == pytest.approx(-(2 / 3) * np.pi * 125, rel=5e-3)  # cavity below the plane
    # non-manifold: three faces on one edge
    import pyvista as pv

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(InvalidMeshError, match="non-manifold"):
        M.volume(pv.PolyData.from_regular_faces(V, F))


# ----------------------------------------------------------------------------- regions
def test_region_area():
    pl = synthetic.plane(size=20.0, spacing=0.5)
    r = M.region_area(pl, np.ones(pl.n_points, bool))
    assert r.value == pytest.approx(400.0)
    dim = synthetic.dimple(R=5.0, size=30.0, spacing=0.25)
    V = np.asarray(dim.points)
    cav = (V[:, 0] ** 2 + V[:, 1] ** 2) <= 25.0 + 1e-6  # cavity and its rim ring
    a = M.region_area(dim, cav).value
    # hemisphere 2πR² (chords: −0.05 %); the faces between the rim and the flat grid count for
    # their share of rim vertices: at most half of a strip ≤ 1.3 h wide (grid vertices closer
    # than 0.3 h to the rim are dropped) around the rim, 2πR·0.65h
    assert 2 * np.pi * 25 * 0.999 < a < 2 * np.pi * 25 + 2 * np.pi * 5 * 0.65 * 0.25
    with pytest.raises(InvalidParameterError, match="no point array"):
        M.region_area(dim, "nope")
    with pytest.raises(InvalidParameterError, match="selects no vertex"):
        M.region_area(dim, np.zeros(dim.n_points))


def test_carving_volume_dimple():
    R = 5.0
    dim = synthetic.dimple(R=R, size=30.0, spacing=0.25)
    V = np.asarray(dim.points)
    mask = V[:, 2] < -1e-9
    r = M.carving_volume(dim, mask)
    # chords lie at most spacing²/(8R) inside the sphere: volume within 0.2 %
    assert r.value == pytest.approx((2 / 3) * np.pi * R**3, rel=2e-3)
    assert r.extra["max_depth"] == pytest.approx(R, abs=1e-6)
    assert r.extra["reference"]["normal"][2] == pytest.approx(1.0)


def test_carving_volume_spherical_cap():
    R, d = 10.0, 2.0
    a = np.sqrt(2 * R * d - d * d)

    def cap(x, y):
        return -np.maximum(0.0, np.sqrt(np.maximum(R * R - x * x - y * y, 0)) - (R - d))

    m = synthetic.height_field(cap, size=30.0, spacing=0.2)
    V = np.asarray(m.points)
    mask = np.hypot(V[:, 0], V[:, 1]) < a
    r = M.carving_volume(m, mask, reference="quadric")
    # piecewise-linear interpolation of a smooth cap: error O(h²) (measured < 0.1 %)
    assert r.value == pytest.approx(np.pi * d * d * (3 * R - d) / 3, rel=5e-3)


def test_carving_volume_v_groove_clean_and_noisy_with_hole():
    w, d, L = 4.0, 1.0, 60.0
    g = synthetic.v_groove(w=w, d=d, length=L, size=100.0, spacing=0.5)
    V = np.asarray(g.points)
    mask = V[:, 2] < -1e-9
    r = M.carving_volume(g, mask)
    exact = float(g.field_data["volume"][0])  # d·w·(L − w)/2 + d·w²/3 (pyramidal ends)
    assert r.value == pytest.approx(exact, rel=1e-6)
    # L·w·d/2 of the text-book V-groove differs by the ends' d·w²/6
    assert abs(r.value - L * w * d / 2) <= d * w * w / 6 + 1e-6
    # scan noise, a hole near the groove, no base: the estimate stays within the noise bias
    noisy = synthetic.v_groove(w=w, d=d, length=L, size=100.0, spacing=0.5, noise=0.02, seed=4)
    holed = synthetic.punch_holes(noisy, [[15.0, 0.0]], 5.0)
    Vh = np.asarray(holed.points)
    mask_h = (np.abs(Vh[:, 0]) < w / 2) & (np.abs(Vh[:, 1]) < L / 2)
    rh = M.carving_volume(holed, mask_h)
    # E[max(0, ε)] ≈ 0.4σ over ~half the groove's 240 mm² where the depth is < σ: < 3 %
    assert rh.value == pytest.approx(exact, rel=0.03)


def test_carving_depth_groove_region_and_point():
    g = synthetic.v_groove(w=4.0, d=1.0, length=60.0, size=60.0, spacing=0.5)
    V = np.asarray(g.points)
    mask = V[:, 2] < -1e-9
    r = M.carving_depth(g, mask)
    assert r.extra["max_depth"] == pytest.approx(1.0, abs=1e-9)
    assert 0.9 < r.value <= 1.0  # 99th percentile of a linear V profile
    p = M.carving_depth(g, (0.0, 0.0, 5.0), radius=10.0)  # above the groove bottom
    assert p.value == pytest.approx(1.0, abs=2e-5)  # the hit point is float32 (Embree)
    assert "normal through" in p.extra["surface_point_is"]


def test_carving_depth_curved_surface_needs_quadric():
    Rc, d, w = 40.0, 1.0, 3.0

    def cyl(x, y):
        return np.sqrt(Rc**2 - y**2) - Rc - np.maximum(0, d * (1 - np.abs(x) / (w / 2)))

    m = synthetic.height_field(cyl, size=40.0, spacing=0.25)
    mask = np.abs(np.asarray(m.points)[:, 0]) < w / 2
    plane = M.carving_depth(m, mask, reference="plane").extra["max_depth"]
    quad = M.carving_depth(m, mask, reference="quadric").extra["max_depth"]
    # a quadric misses the circle by its quartic term y⁴/(8R³) = 0.31 mm at the patch ends
    # (y = ±20), of which a least-squares quadratic leaves 0.31·(1 − 6/7 + 3/35) = 0.07 mm;
    # the plane is off by the sagitta (~5 mm)
    assert quad == pytest.approx(d, abs=0.12)
    assert abs(plane - d) > 1.0


@pytest.mark.slow
def test_sample_stela_known_depths(stela_open):
    m = stela_open
    P = np.asarray(m.points)
    cid = np.asarray(m.point_data["carving_id"])
    td = np.asarray(m.point_data["true_depth"])
    ring = (cid == 1) & (np.hypot(P[:, 0] + 60, P[:, 1] - 120) < 40)  # the 4 mm ring
    for ref in ("plane", "quadric"):
        r = M.carving_depth(m, ring, reference=ref)
        # the sample's roughness (0.35 mm RMS, 5–50 mm wavelengths) is not in any fitted
        # reference: ±0.7 mm on the maximum, ±0.25 mm on average per vertex
        assert r.extra["max_depth"] == pytest.approx(4.0, abs=0.8)
        dm = M.depth_map(m, ring, reference=ref).point_data["depth"][ring]
        assert np.abs(dm - td[ring]).mean() < 0.25
        assert abs(np.mean(dm - td[ring])) < 0.15
    # volume of the ring: 2πR·w·(4/5)d for the profile d(1 − u⁴)
    v = M.carving_volume(m, ring).value
    assert v == pytest.approx(2 * np.pi * 30 * 9 * 0.8 * 4.0, rel=0.05)
    # depth at a point of the ring's bottom, seen from above
    bottom = P[np.argmax(np.where(ring, td, -1))]
    r = M.carving_depth(m, bottom + [0, 0, 20.0], radius=40.0)
    assert r.value == pytest.approx(4.0, abs=0.5)


def test_select_sphere_brush():
    import pyvista as pv

    from stelaevis._core.errors import InvalidParameterError
    from stelaevis.measure.measurements import select_sphere

    grid = pv.Plane(i_size=10, j_size=10, i_resolution=10, j_resolution=10).triangulate()
    m = select_sphere(grid, (0.0, 0.0, 0.0), 1.01)
    # the centre vertex and its 4 axis neighbours at 1 mm; diagonals at 1.41 mm are outside
    assert m.sum() == 5
    assert (select_sphere(grid, (0, 0, 0), 1.5) | m).sum() == 9
    with pytest.raises(InvalidParameterError, match="positive"):
        select_sphere(grid, (0, 0, 0), 0.0)
