"""stelaevis.relight.render: raking-light renders with ray-traced shadows (analytic checks)."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.measure.projection import project
from stelaevis.relight import light_angles, light_grid, light_vector, render, surface

DOWN = (0.0, 0.0, -1.0)   # looking down z: image right = +x, image up = +y
NORTH = (0.0, 1.0, 0.0)
VIEW = dict(direction=DOWN, up=NORTH)


def _plane(size=20.0, spacing=1.0, tilt=(0.0, 0.0)):
    gx, gy = tilt
    return synthetic.height_field(lambda x, y: gx * x + gy * y, size=size, spacing=spacing)


def _wall(h=5.0, L=20.0, W=10.0, ny=5):
    """A plateau (x < 0, z = h), a vertical wall at x = 0 facing +x, a floor (x > 0, z = 0)."""
    prof = np.array([(-L, h), (0.0, h), (0.0, 0.0), (L, 0.0)])
    ys = np.linspace(-W, W, ny)
    P = np.array([(x, y, z) for (x, z) in prof for y in ys])
    F = []
    for i in range(len(prof) - 1):
        for j in range(ny - 1):
            a, b, c, d = i * ny + j, i * ny + j + 1, (i + 1) * ny + j, (i + 1) * ny + j + 1
            F += [(a, c, d), (a, d, b)]
    return pv.PolyData.from_regular_faces(P, np.array(F))


def test_light_convention():
    # azimuth clockwise from image up: 0 = from the top, 90 = from the right, 270 = from the left
    assert np.allclose(light_vector(0, 0), [0, 1, 0], atol=1e-12)
    assert np.allclose(light_vector(90, 0), [1, 0, 0], atol=1e-12)
    assert np.allclose(light_vector(270, 30), [-np.cos(np.pi / 6), 0, 0.5], atol=1e-12)
    assert np.allclose(light_vector(123, 90), [0, 0, 1], atol=1e-12)
    az, el = light_angles(light_vector([10, 200, 315], [5, 25, 60]))
    assert np.allclose(az, [10, 200, 315]) and np.allclose(el, [5, 25, 60])
    a, e = light_grid(16, (10, 25))
    assert len(a) == 32 and np.allclose(a[:16], np.arange(16) * 22.5) and set(e) == {10, 25}
    assert (e[:16] == 10).all()                     # elevation-major
    with pytest.raises(InvalidParameterError, match="elevations"):
        light_grid(4, (0, 25))


@pytest.mark.parametrize("shadows", [True, False])
def test_plane_intensity_is_sin_elevation(shadows):
    st = render(_plane(), pixel=0.5, azimuths=5, elevations=(10, 25, 60, 90), shadows=shadows,
                **VIEW)
    assert st.images.shape == (20, *st.shape) and st.images.dtype == np.float32
    for k in range(len(st)):
        vals = st.images[k][st.mask]
        assert np.allclose(vals, np.sin(np.radians(st.elevation[k])), atol=2e-6)
    assert (st.images[:, ~st.mask] == 0).all()


def test_wall_casts_a_shadow_of_length_h_over_tan_e():
    h, s = 5.0, 0.1
    for e in (15.0, 25.0, 40.0):
        st = render(_wall(h), pixel=s, azimuth=270.0, elevation=e, normals="face", margin_px=0,
                    **VIEW)
        img, surf = st.image, st.surface
        u = surf.u0 + (np.arange(img.shape[1]) + 0.5) * s + surf.center[0]
        floor = u > 0
        rows = slice(img.shape[0] // 4, 3 * img.shape[0] // 4)
        dark = ((img[rows] == 0) & floor & surf.mask[rows]).sum(axis=1)
        expected = h / np.tan(np.radians(e)) / s
        assert np.abs(dark - expected).max() <= 1.0, (e, dark.min(), dark.max(), expected)
        lit = img[rows][:, floor & (u > h / np.tan(np.radians(e)) + 2 * s)]
        assert np.allclose(lit, np.sin(np.radians(e)), atol=1e-5)   # lit floor: Lambert
        plateau = img[rows][:, u < -1.0]
        assert np.allclose(plateau, np.sin(np.radians(e)), atol=1e-5)
        # the light from the other side: no shadow on the floor (the wall faces away: dark)
        other = render(_wall(h), pixel=s, azimuth=90.0, elevation=e, normals="face",
                       margin_px=0, **VIEW).image
        assert (other[rows][:, floor & surf.mask[rows].all(axis=0)] > 0).all()


def test_same_pixel_grid_as_project_and_layers():
    m = _plane(size=10.0, spacing=0.5)
    m.point_data["label"] = (np.asarray(m.points)[:, 0] > 0).astype(np.uint8)
    r = project(m, pixel=0.3, sides=[], directions=[DOWN], up=NORTH, layer="label")[0]
    st = render(m, pixel=0.3, azimuth=45, elevation=30, layer="label", **VIEW)
    s = st.surface
    assert s.shape == r.shape and s.u0 == pytest.approx(r.u0) and s.v0 == pytest.approx(r.v0)
    assert np.array_equal(s.mask, r.mask)
    assert np.allclose(s.dem[s.mask], r.dem[r.mask], atol=1e-5)
    assert np.array_equal(s.layers["label"], r.layers["label"])
    assert np.allclose(s.normals[s.mask], [0, 0, 1], atol=1e-6)
    assert np.isnan(s.normals[~s.mask]).all()


def test_albedo_from_vertex_colours_and_flipped_faces():
    m = _plane()
    P = np.asarray(m.points)
    rgb = np.zeros((m.n_points, 3), np.uint8)
    rgb[:, 0] = 200
    rgb[:, 1] = np.where(P[:, 0] > 0, 100, 50)
    m.point_data["RGB"] = rgb
    st = render(m, pixel=0.5, azimuth=30, elevation=20, **VIEW)
    assert st.is_colour and st.images.shape[-1] == 3
    img = st.image[st.mask]
    s20 = np.sin(np.radians(20))
    assert np.allclose(img[:, 0], 200 / 255 * s20, atol=1e-5)
    assert np.allclose(img[:, 2], 0.0)
    assert set(np.round(img[:, 1] / s20 * 255).astype(int)) <= set(range(50, 101))
    grey = render(m, pixel=0.5, azimuth=30, elevation=20, albedo=None, **VIEW)
    assert not grey.is_colour and np.allclose(grey.image[grey.mask], s20, atol=1e-6)
    # a scan whose faces point away from the viewer is lit the same (normals turned to the view)
    flipped = pv.PolyData.from_regular_faces(P, np.asarray(m.regular_faces)[:, ::-1].copy())
    fl = render(flipped, pixel=0.5, azimuth=30, elevation=20, **VIEW)
    assert np.allclose(fl.image[fl.mask], s20, atol=1e-6)


def test_ambient_and_errors_and_cancel():
    m = _plane()
    st = render(m, pixel=1.0, azimuth=0, elevation=30, ambient=0.2, **VIEW)
    assert np.allclose(st.image[st.mask], 0.2 + 0.8 * 0.5, atol=1e-6)
    with pytest.raises(InvalidParameterError, match="both"):
        render(m, azimuth=10.0)
    with pytest.raises(InvalidParameterError, match="positive"):
        render(m, pixel=-1)
    with pytest.raises(InvalidParameterError, match="albedo"):
        render(m, albedo="nope", **VIEW)
    with pytest.raises(InvalidParameterError, match="normals"):
        surface(m, normals="smooth")
    seen = []

    def cancel_midway(f, msg):
        seen.append(f)
        return f < 0.5

    with pytest.raises(Cancelled):
        render(m, pixel=0.5, azimuths=8, elevations=(10, 30), progress=cancel_midway, **VIEW)
    assert seen == sorted(seen) and max(seen) >= 0.5


def test_progress_reaches_one():
    seen = []
    render(_plane(), pixel=1.0, azimuths=4, elevations=(20,), progress=lambda f, m: seen.append(f),
           **VIEW)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0)


def test_birdbath_scan_renders(shared_data):
    """The real SfM scan (open, 97 components, non-manifold edges, inconsistent faces): the basin
    seen from above renders finite, in [0, 1], lit almost everywhere from the zenith, and the
    rim's shadow grows as the light gets lower."""
    import warnings

    import stelaevis

    path = shared_data / "birdbath_carved_birds_nikolov_sfm.vtp"
    if not path.exists():
        pytest.skip(f"{path} not found")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = stelaevis.read(path, units="mm")
    st = render(mesh, pixel=3.0, side="back", lights=[(0, 90), (200, 40), (200, 10)])
    m = st.mask
    assert 0.6 < m.mean() < 0.9 and np.isfinite(st.images).all()
    assert st.images.min() >= 0 and st.images.max() <= 1
    dark = [(img[m] == 0).mean() for img in st.images]
    assert dark[0] < 0.02 and dark[0] < dark[1] < dark[2]


def test_relight_is_an_accessor_method_not_a_top_level_function():
    import stelaevis
    from stelaevis import registry

    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=1.0)
    via = mesh.stelaevis.relight(pixel=1.0, azimuth=90.0, elevation=20.0)
    ref = render(mesh, pixel=1.0, azimuth=90.0, elevation=20.0)
    np.testing.assert_array_equal(via.images, ref.images)
    assert registry.get("relight").vtk_class == "RelightFilter"
    # stelaevis.relight stays the package (the capability is declared lazy=False)
    import types

    assert isinstance(stelaevis.relight, types.ModuleType)
