"""RelightFilter and the shading-layer filters in real VTK pipelines (no mocks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from vtkmodules.vtkFiltersGeometry import vtkCompositeDataGeometryFilter
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

from stelaevis import registry, synthetic
from stelaevis.filters import (
    ExaggeratedShadingFilter,
    RadianceScalingFilter,
    RelightFilter,
    run,
)
from stelaevis.relight import exaggerated_shading_layer, radiance_scaling_layer, render

ELEVATIONS = (20.0, 45.0)


@pytest.fixture(scope="module")
def plane_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("relight") / "plane.vtp"
    synthetic.plane(40.0, spacing=1.0).save(str(path))
    return str(path)


@pytest.fixture(scope="module")
def dimple_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("relight") / "dimple.vtp"
    synthetic.dimple(R=5.0, size=30.0, spacing=0.5).save(str(path))
    return str(path)


def _reader(path):
    r = vtkXMLPolyDataReader()
    r.SetFileName(path)
    return r


def test_relight_filter_setters_follow_the_declaration():
    f = RelightFilter()
    for p in registry.get("relight").filter_params:
        assert f"Set{p.vtk_name}" in dir(f) and getattr(f, f"Get{p.vtk_name}")() == p.start
    mtime = f.GetMTime()
    f.SetPixel(0.2)                       # the default: no change, no re-execution
    assert f.GetMTime() == mtime
    f.SetPixel(0.5)
    assert f.GetMTime() > mtime
    f.ShadowsOff()
    assert f.GetShadows() is False


def test_relight_filter_in_a_pipeline_renders_a_lambertian_plane(plane_file):
    reader = _reader(plane_file)
    f = RelightFilter()
    f.SetInputConnection(reader.GetOutputPort())
    f.SetPixel(1.0)
    f.SetAzimuths(4)
    f.SetElevations(ELEVATIONS)
    # a plain VTK filter downstream of port 1 (the image's surface: its pixels as points)
    geo = vtkCompositeDataGeometryFilter()
    geo.SetInputConnection(f.GetOutputPort(1))
    points = run(geo)
    blocks = run(f, port=1)
    assert blocks.n_blocks == 1
    image = blocks[0]
    stack = f.stack
    H, W = stack.surface.shape
    assert image.dimensions == (W, H, 1)
    assert image.spacing == pytest.approx((1.0, 1.0, 1.0))
    arr = np.asarray(image.point_data["relight"])
    assert arr.shape == (W * H, 8)
    mask = np.asarray(image.point_data["mask"]).astype(bool)
    assert mask.sum() == stack.surface.mask.sum() > 0.8 * H * W - 4 * (H + W)
    # Lambert on a plane: sin(elevation) on every object pixel (the analytic case of the
    # library's tests, 2e-6 there; float32 images here)
    for k, el in enumerate(np.repeat(ELEVATIONS, 4)):
        np.testing.assert_allclose(arr[mask, k], np.sin(np.radians(el)), atol=1e-5)
    assert points.n_points == W * H
    # its points are the image's, in its own order: match them by position
    order = np.lexsort((points.points[:, 0], points.points[:, 1]))
    mine = np.lexsort((image.points[:, 0], image.points[:, 1]))
    np.testing.assert_allclose(points.points[order], image.points[mine], atol=1e-9)
    np.testing.assert_array_equal(np.asarray(points.point_data["relight"])[order], arr[mine])
    # the layout: image point (i, j) is raster pixel (H - 1 - j, i), as ProjectionFilter's
    np.testing.assert_array_equal(arr[:, 3].reshape(H, W)[::-1], stack.images[3])
    np.testing.assert_allclose(np.asarray(image.field_data["lights"]),
                               np.column_stack([stack.azimuth, stack.elevation]))
    side = image.field_data["side"]
    assert str(side[0]) == stack.surface.side
    assert json.loads(str(image.field_data["sidecar"][0]))["pixel_mm"] == 1.0
    # the pipeline re-executes only on a change
    first = f.stack
    run(f, port=1)
    assert f.stack is first
    f.SetElevations((30.0,))
    image = run(f, port=1)
    assert f.stack is not first and np.asarray(image[0].point_data["relight"]).shape[1] == 4


def test_relight_filter_equals_the_function_with_shadows(dimple_file):
    reader = _reader(dimple_file)
    reader.Update()
    import pyvista as pv

    mesh = pv.wrap(reader.GetOutput())
    f = RelightFilter()
    f.SetInputConnection(reader.GetOutputPort())
    f.SetPixel(0.5)
    f.SetAzimuth(90.0)
    f.SetElevation(15.0)
    image = run(f, port=1)[0]
    ref = render(mesh, pixel=0.5, azimuth=90.0, elevation=15.0)
    H, W = ref.surface.shape
    got = np.asarray(image.point_data["relight"]).reshape(H, W)[::-1]
    np.testing.assert_array_equal(got, ref.images[0])
    # the dimple's rim casts a shadow at 15°: pixels facing the light are black, as the
    # function's, and not so without shadows
    lit = render(mesh, pixel=0.5, azimuth=90.0, elevation=15.0, shadows=False).images[0]
    assert ((lit > 0.05) & (got == 0)).sum() > 20


def test_exaggerated_shading_filter_on_a_plane_is_the_base_coat(plane_file):
    # plane: every smoothed normal is n, so each pass's grazing light is ⊥ n (c_i = 0) and the
    # image is ½ + ½ k_b (n·l)
    L = np.array([0.0, np.cos(np.radians(30)), np.sin(np.radians(30))])
    reader = _reader(plane_file)     # kept alive while the pipeline runs
    f = ExaggeratedShadingFilter()
    f.SetInputConnection(reader.GetOutputPort())
    f.SetLight(tuple(L))
    f.SetScales((1.0, 2.0))
    out = run(f)
    val = np.asarray(out.point_data["exaggerated_shading"])
    np.testing.assert_allclose(val, 0.5 + 0.5 * 0.25 * np.sin(np.radians(30)), atol=1e-5)


def test_shading_filters_equal_their_functions(dimple_file):
    import pyvista as pv

    reader = _reader(dimple_file)
    reader.Update()
    mesh = pv.wrap(reader.GetOutput())
    L = (0.3, -0.4, 0.866)
    ex = ExaggeratedShadingFilter()
    ex.SetInputConnection(reader.GetOutputPort())
    ex.SetLight(L)
    ex.SetExaggeration(3.0)
    rs = RadianceScalingFilter()
    rs.SetInputConnection(ex.GetOutputPort())        # chained: both arrays come out
    rs.SetLight(L)
    rs.SetGamma(2.0)
    out = run(rs)
    ref_ex = exaggerated_shading_layer(mesh, light=L, exaggeration=3.0)
    ref_rs = radiance_scaling_layer(mesh, light=L, gamma=2.0)
    np.testing.assert_allclose(np.asarray(out.point_data["exaggerated_shading"]),
                               np.asarray(ref_ex.point_data["exaggerated_shading"]), atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.point_data["radiance_scaling"]),
                               np.asarray(ref_rs.point_data["radiance_scaling"]), atol=1e-6)


def test_radiance_scaling_filter_on_a_plane_is_lambert(plane_file):
    # H = 0 → k = 0 → σ(0, δ) = 1: the plain Lambert shading max(0, n·l)
    el = 35.0
    L = (np.cos(np.radians(el)), 0.0, np.sin(np.radians(el)))
    reader = _reader(plane_file)
    f = RadianceScalingFilter()
    f.SetInputConnection(reader.GetOutputPort())
    f.SetLight(L)
    f.SetGamma(5.0)
    out = run(f)
    np.testing.assert_allclose(np.asarray(out.point_data["radiance_scaling"]),
                               np.sin(np.radians(el)), atol=1e-5)
