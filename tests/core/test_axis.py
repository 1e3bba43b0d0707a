"""Sherd axis (§B7): synthetic sherds under random rigid motions, the sample sherd, ill-posed
pieces, drawing position and profile export."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import pyvista as pv

from stelaevis import samples, synthetic
from stelaevis._core.errors import IllPosedError
from stelaevis.relief import axis


def vase_sherd(arc=0.25, z0=0.0, z1=60.0, thickness=6.0, spacing=0.8, noise=0.05, seed=0,
               profile=lambda z: 50 + 10 * np.sin(z / 20),
               dprofile=lambda z: 0.5 * np.cos(z / 20)):
    """Closed wall piece of a vessel rho(z) (inner surface offset by ``thickness`` along the
    profile normal; fracture facets and rims meshed across the wall), moved by a random rigid
    motion, with ``noise`` mm along the normals. Returns (mesh, axis point, axis direction)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    nphi = max(int(2 * np.pi * 55.0 * arc / spacing), 8)
    nz = max(int((z1 - z0) / spacing), 4)
    PH, Z, T = np.meshgrid(np.linspace(0, 2 * np.pi * arc, nphi), np.linspace(z0, z1, nz),
                           np.linspace(0, 1, 4), indexing="ij")
    dr = dprofile(Z)
    nrm = np.sqrt(1 + dr ** 2)
    R = profile(Z) - T * thickness / nrm
    Zz = Z + T * thickness * dr / nrm
    g = pv.StructuredGrid(R * np.cos(PH), R * np.sin(PH), Zz)
    surf = g.extract_surface(algorithm="dataset_surface").triangulate().clean()
    surf = surf.compute_normals(auto_orient_normals=True, split_vertices=False)
    Rm = Rotation.random(random_state=seed).as_matrix()
    tr = rng.uniform(-200, 200, 3)
    V = np.asarray(surf.points) @ Rm.T + tr
    V = V + noise * rng.standard_normal(len(V))[:, None] * (surf.point_normals @ Rm.T)
    return pv.PolyData(V, surf.faces), tr, Rm @ np.array([0.0, 0, 1])


def _errors(res, p, d):
    ang = np.degrees(np.arccos(min(abs(float(res.direction @ d)), 1.0)))
    q = res.point - p
    return ang, float(np.linalg.norm(q - (q @ d) * d))


@pytest.mark.slow
@pytest.mark.parametrize("arc,seed", [(0.2, 1), (0.25, 2), (0.3, 3)])
def test_synthetic_sherds_under_random_motion(arc, seed):
    m, p, d = vase_sherd(arc=arc, seed=seed)
    res = axis.fit_axis(m)
    ang, off = _errors(res, p, d)
    print(f"arc {arc} seed {seed}: {ang:.3f} deg, {off:.3f} mm "
          f"(estimate {res.angle_error_estimate:.3f} deg), condition {res.condition:.1f}")
    assert ang < 0.5 and off < 0.5
    assert res.refined and res.residual_rms == pytest.approx(0.05, rel=0.3)


@pytest.mark.slow
def test_cylinder_sherd_and_rim_orientation():
    m, p, d = vase_sherd(arc=0.25, seed=4, profile=lambda z: 30 + 0.5 * z,
                         dprofile=lambda z: 0.5 + 0 * z)
    res = axis.fit_axis(m)
    assert _errors(res, p, d)[0] < 0.5
    assert res.direction @ d > 0            # the wider end (z = 60) is the rim: up
    res2 = axis.fit_axis(m, up=-d)
    assert res2.direction @ d < 0


@pytest.mark.slow
def test_sample_sherd():
    m = samples.load("sherd")
    res = axis.fit_axis(m)
    ang, off = _errors(res, m.field_data["axis_point"], m.field_data["axis_direction"])
    print(f"sample sherd: {ang:.3f} deg, {off:.3f} mm")
    assert ang < 0.5 and off < 0.5


def test_flat_piece_is_ill_posed():
    with pytest.raises(IllPosedError, match="flat"):
        axis.fit_axis(synthetic.plane(size=60.0, spacing=1.0, noise=0.05))


@pytest.mark.slow
def test_near_spherical_pieces_are_ill_posed():
    m, _, _ = vase_sherd(arc=0.25, z0=-20, z1=20, seed=5,
                         profile=lambda z: np.sqrt(60.0 ** 2 - z ** 2),
                         dprofile=lambda z: -z / np.sqrt(60.0 ** 2 - z ** 2))
    with pytest.raises(IllPosedError, match="spherical"):
        axis.fit_axis(m)
    with pytest.raises(IllPosedError, match="spherical"):
        axis.fit_axis(synthetic.sphere(R=40.0, spacing=1.5, noise=0.05))


@pytest.fixture(scope="module")
def positioned():
    m, p, d = vase_sherd(arc=0.25, seed=6)
    return m, p, d, axis.sherd_axis(m)


@pytest.mark.slow
def test_drawing_position(positioned):
    m, p, d, out = positioned
    T = out.field_data["axis_transform"].reshape(4, 4)
    # the true axis maps onto the z axis, pointing up
    for t in (0.0, 60.0):
        q = T[:3, :3] @ (p + t * d) + T[:3, 3]
        assert np.hypot(q[0], q[1]) < 0.5
    assert (T[:3, :3] @ d)[2] > 0.9999
    P = np.asarray(out.points)
    assert P[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    c = P.mean(axis=0)
    assert c[0] > 40 and abs(c[1]) < 1.0                   # sherd on the +x side
    np.testing.assert_allclose(out.field_data["axis_direction"], [0, 0, 1])
    res = axis.axis_result(out)
    assert _errors(res, p, d)[0] < 0.5


@pytest.mark.slow
def test_profile_svg_and_csv(positioned, tmp_path):
    m, p, d, out = positioned
    res = axis.axis_result(out)
    svg = axis.write_profile(out, tmp_path / "profile.svg")
    text = open(svg).read()
    assert 'width="' in text and "mm" in text and "<polyline" in text
    path = axis.write_profile(res, tmp_path / "profile.csv")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    r = np.array([float(x["r_mm"]) for x in rows])
    z = np.array([float(x["z_mm"]) for x in rows])
    # the outer wall in the section follows rho(z) = 50 + 10 sin(z / 20) (z from the base)
    rho = 50 + 10 * np.sin(z / 20)
    outer = (r > rho - 1.0) & (z > 1) & (z < 59)
    assert outer.sum() > 30
    assert np.abs(r[outer] - rho[outer]).max() < 0.4
    assert r.max() < 60.5 and r.min() > 38


def test_accessor_and_result_roundtrip():
    m, p, d = vase_sherd(arc=0.3, seed=7, spacing=1.2)
    out = m.stelaevis.sherd_axis()
    res = axis.axis_result(out)
    again = axis.AxisResult.from_dict(res.to_dict())
    np.testing.assert_allclose(again.direction, res.direction)
    np.testing.assert_allclose(out.field_data["axis_source_direction"], res.direction)


def _jar(seed=3):
    """A whole jar: flat base (r 0..30 at z = 0), belly r = 50 at z = 35, neck r = 15 at z = 90,
    open at the mouth; wider at the belly than at the rim (the "wider" end is not the rim).
    Randomly moved. Returns (mesh, direction from the base to the mouth)."""
    from scipy.spatial.transform import Rotation

    zs = np.linspace(0, 90, 91)
    rs = np.interp(zs, [0, 35, 75, 90], [30, 50, 18, 15])
    prof = np.vstack([np.column_stack([np.linspace(0, 30, 16)[:-1], np.zeros(15)]),
                      np.column_stack([rs, zs])])
    line = pv.lines_from_points(np.column_stack([prof[:, 0], np.zeros(len(prof)), prof[:, 1]]))
    surf = line.extrude_rotate(resolution=90, capping=False).triangulate().clean()
    Rm = Rotation.random(random_state=seed).as_matrix()
    V = np.asarray(surf.points) @ Rm.T + np.array([10.0, -40.0, 25.0])
    return pv.PolyData(V, surf.faces), Rm @ np.array([0.0, 0, 1])


def test_whole_vessel_rim_up_not_the_wider_belly(tmp_path):
    import re

    mesh, d_true = _jar()
    res = axis.fit_axis(mesh)
    # the base closes across the axis: the direction points to the mouth (the rim)
    assert float(res.direction @ d_true) > np.cos(np.radians(1.0))
    out = axis.write_profile(res, tmp_path / "jar.svg")
    txt = open(out).read()
    pts = np.array([[float(a), float(b)] for a, b in re.findall(r"([\d.]+),([\d.]+)", txt)])
    top = pts[np.argmin(pts[:, 1])]         # SVG y grows downwards: the top of the drawing
    bottom = pts[np.argmax(pts[:, 1])]
    margin = 5.0
    # the rim (r = 15 mm) at the top of the drawing, the base (r 0..30, z = 0) at the bottom
    assert top[0] - margin == pytest.approx(15.0, abs=1.0)
    assert bottom[1] - top[1] == pytest.approx(90.0, abs=1.0)
    # the wall sherd keeps the rule of open forms (no end closes across its axis)
    assert axis._closed_end(np.linspace(0, 60, 50), np.full(50, 50.0)) is None
