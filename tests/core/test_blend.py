"""Blend stacks (stelaevis.occlusion.blend): modes, ranges, the VAT recipe, carvings on a mesh."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stelaevis
from stelaevis import synthetic as S
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis.evaluate import wasserstein
from stelaevis.occlusion import blend as B

# float64 arithmetic of a few operations on values in [0, 1]: 1e-12 is ~1e4 ulp
TOL = 1e-12


@pytest.mark.parametrize("mode, a, b, expect", [
    ("normal", 0.3, 0.8, 0.3),
    ("luminosity", 0.3, 0.8, 0.3),
    ("multiply", 0.5, 0.5, 0.25),
    ("multiply", 0.2, 0.0, 0.0),
    ("screen", 0.5, 0.5, 0.75),
    ("screen", 0.0, 0.4, 0.4),
    ("overlay", 0.5, 0.25, 0.25),            # 2ab where b <= 1/2
    ("overlay", 0.5, 0.75, 0.75),            # 1 - 2(1-a)(1-b)
    ("overlay", 0.2, 0.9, 1 - 2 * 0.8 * 0.1),
    ("soft_light", 0.25, 0.64, 2 * 0.25 * 0.64 + 0.64 ** 2 * 0.5),
    ("soft_light", 0.75, 0.64, 2 * 0.64 * 0.25 + 0.8 * 0.5),
])
def test_blend_modes_analytic(mode, a, b, expect):
    got = B.blend_modes(mode, np.array([a]), np.array([b]))
    assert got[0] == pytest.approx(expect, abs=TOL)


def test_blend_modes_stay_in_unit_interval():
    g = np.linspace(0, 1, 41)
    a, b = np.meshgrid(g, g)
    for mode in B.BLEND_MODES:
        r = B.blend_modes(mode, a, b)
        assert r.min() >= -TOL and r.max() <= 1 + TOL, mode
    # overlay is continuous at b = 1/2 and neutral grey a = 1/2 leaves b unchanged
    assert np.allclose(B.blend_modes("overlay", np.full_like(g, 0.5), g), g, atol=TOL)


def test_opacity_and_stack_order():
    arrays = {"top": np.array([0.2, 1.0]), "bottom": np.array([0.6, 0.6])}
    r, used = B.blend_arrays(arrays, "top:multiply:40:0:1,bottom:normal:100:0:1")
    # R = 0.4 * (a b) + 0.6 b
    assert np.allclose(r, 0.4 * np.array([0.12, 0.6]) + 0.6 * 0.6, atol=TOL)
    assert [u.array for u in used] == ["top", "bottom"]
    r0, _ = B.blend_arrays(arrays, "top:multiply:0:0:1,bottom:normal:100:0:1")
    assert np.allclose(r0, 0.6, atol=TOL)


def test_normalise_ranges_and_invert():
    v = np.array([-5.0, 0.0, 25.0, 50.0, 80.0, np.nan])
    t = B.normalise(v, 0.0, 50.0)
    assert np.allclose(t[:5], [0, 0, 0.5, 1, 1], atol=TOL) and np.isnan(t[5])
    ti = B.normalise(v, 0.0, 50.0, invert=True)
    assert np.allclose(ti[:5], [1, 1, 0.5, 0, 0], atol=TOL)
    with pytest.raises(InvalidParameterError, match="empty"):
        B.normalise(v, 1.0, 1.0)


def test_auto_range_is_the_deciles():
    v = np.arange(101, dtype=float)
    r, used = B.blend_arrays({"x": v}, "x")
    assert used[0].minimum == pytest.approx(10.0) and used[0].maximum == pytest.approx(90.0)
    assert r[0] == 0 and r[-1] == 1 and r[50] == pytest.approx(0.5, abs=TOL)


def test_parse_layers_and_errors():
    vat = B.parse_layers("vat")
    assert [(lay.array, lay.mode, lay.opacity) for lay in vat] == [
        ("svf", "multiply", 25), ("po", "overlay", 50), ("slope", "luminosity", 50),
        ("hillshade", "normal", 100)]
    assert vat[1].minimum == pytest.approx(math.radians(68)) and vat[2].invert
    lay = B.parse_layers("vo:screen:30:auto:2:invert")[0]
    assert (lay.mode, lay.opacity, lay.minimum, lay.maximum, lay.invert) == \
        ("screen", 30, None, 2.0, True)
    assert B.parse_layers([lay.spec()]) == (lay,)
    for bad, msg in (("vo:burn", "unknown mode"), ("vo:normal:150", "percentage"),
                     ("vo:normal:50:2:1", "must exceed"), ("", "empty"),
                     ("vo:normal:x", "not a number")):
        with pytest.raises(InvalidParameterError, match=msg):
            B.parse_layers(bad)


def test_slope_hillshade_analytic():
    # base (0, 0, 1), up = +y = north, east = +x: a normal tilted 30° toward the east
    s = math.radians(30)
    n = np.array([[math.sin(s), 0.0, math.cos(s)], [0.0, 0.0, 1.0]])
    b = np.array([[0.0, 0.0, 1.0]] * 2)
    slope, shade = B.slope_hillshade(n, b, np.array([0.0, 1.0, 0.0]))
    assert slope == pytest.approx([30.0, 0.0], abs=1e-9)
    el, az = math.radians(35), math.radians(315)
    light = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    assert shade == pytest.approx(n @ light, abs=1e-12)
    assert shade[1] == pytest.approx(math.sin(el), abs=1e-12)
    # RVT's form: cos z cos s + sin z sin s cos(az - aspect), aspect of the east slope 90°
    z = math.radians(55)
    rvt = math.cos(z) * math.cos(s) + math.sin(z) * math.sin(s) * math.cos(az - math.radians(90))
    assert shade[0] == pytest.approx(rvt, abs=1e-12)


def _vat_on_plane() -> float:
    hs = math.sin(math.radians(35))                        # hillshade of a flat vertex
    r = 0.5 * 1.0 + 0.5 * hs                               # slope 0 inverted = 1, luminosity
    t = (90 - 68) / (93 - 68)                              # openness pi/2
    r = 0.5 * (1 - 2 * (1 - t) * (1 - r)) + 0.5 * r        # overlay (r > 1/2)
    return 0.25 * (1.0 * r) + 0.75 * r                     # svf 1, multiply


def test_vat_on_a_plane_is_the_analytic_value():
    mesh = S.plane(size=30.0, spacing=1.0)
    out = stelaevis.blend(mesh, layers="vat", radius=3.0, up=(0.0, 1.0, 0.0))
    ok = np.asarray(out.point_data[N.OPEN_BORDER]) == 0
    v = np.asarray(out.point_data[N.BLEND])[ok]
    # the estimators are exact on a plane up to the bisection of the openness angle
    # (4 steps of 5°/16 = 0.3°: 0.3/25 of the po range, damped by the 50 % overlay)
    assert np.allclose(v, _vat_on_plane(), atol=5e-3)
    for k in (N.SVF, N.PO, N.SLOPE, N.HILLSHADE):
        assert k in out.point_data
    assert np.asarray(out.point_data[N.SLOPE])[ok].max() < 1e-3
    from stelaevis._core import provenance
    last = provenance.history(out)[-1]
    assert last["operation"] == "blend"
    assert last["parameters"]["layers"][0] == "svf:multiply:25:0.7:1"


def _carved_stone(seed: int = 0, holes: bool = True):
    """A rough open patch with two V-grooves and a cup: carved_mask where depth > 0.2 mm."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(6, 2))

    def rough(x, y):
        return 0.15 * sum(np.sin(k[i, 0] * x / 3 + k[i, 1] * y / 3 + i) for i in range(6)) / 3

    def depth(x, y):
        d1 = np.clip(1.0 - np.abs(x + 8) / 1.5, 0, 1) * (np.abs(y) < 15)
        d2 = np.clip(1.0 - np.abs(y - 10) / 1.5, 0, 1) * (np.abs(x - 5) < 10)
        cup = np.clip(1.0 - np.hypot(x - 8, y + 8) / 3.0, 0, 1) ** 0.5
        return 1.2 * np.maximum(np.maximum(d1, d2), cup)

    mesh = S.height_field(lambda x, y: rough(x, y) - depth(x, y), 50.0, 0.4)
    P = np.asarray(mesh.points)
    mesh.point_data[N.CARVED_MASK] = (depth(P[:, 0], P[:, 1]) > 0.2).astype(np.uint8)
    if holes:
        mesh = S.punch_holes(mesh, [(18.0, 18.0, 0.0), (-18.0, -18.0, 0.0)], 2.5)
    return mesh


def test_vat_separates_a_generated_carving():
    mesh = _carved_stone()
    out = mesh.stelaevis.blend(layers="vat", radius=4.0, up=(0.0, 1.0, 0.0))
    c = np.asarray(out.point_data[N.CARVED_MASK]).astype(bool)
    ok = np.asarray(out.point_data[N.OPEN_BORDER]) == 0
    v = np.asarray(out.point_data[N.BLEND])
    assert 0.0 <= v.min() and v.max() <= 1.0
    assert v[c & ok].mean() < v[~c & ok].mean() - 0.1      # carvings dark
    w_blend = wasserstein(v, c, reliable=ok)
    w_hill = wasserstein(out.point_data[N.HILLSHADE], c, reliable=ok)
    assert w_blend > 1.0 and w_blend > w_hill
    assert 0 <= np.nanmin(out.point_data[N.SVF]) and np.nanmax(out.point_data[N.SVF]) <= 1
    assert 0 <= np.nanmin(out.point_data[N.PO]) <= np.nanmax(out.point_data[N.PO]) <= math.pi


def test_user_blend_of_existing_layers_and_missing_layer():
    mesh = _carved_stone(holes=False)
    mesh.point_data["a"] = np.linspace(0, 1, mesh.n_points)
    mesh.point_data["b"] = np.full(mesh.n_points, 0.5)
    out = stelaevis.blend(mesh, layers="a:screen:50:0:1,b:normal:100:0:1", radius=4.0)
    a = np.asarray(mesh.point_data["a"])
    assert np.allclose(out.point_data[N.BLEND], 0.5 * (1 - (1 - a) * 0.5) + 0.25, atol=1e-6)
    assert N.SVF not in out.point_data          # nothing computed that the stack does not use
    with pytest.raises(InvalidParameterError, match="compute them first"):
        stelaevis.blend(mesh, layers="vo:multiply:50,b")


def test_blend_raster_uses_dem_slope_and_hillshade():
    from stelaevis.measure.projection import project
    mesh = stelaevis.blend(S.plane(size=30.0, spacing=1.0), layers="vat", radius=3.0)
    (r,) = project(mesh, pixel=0.5, sides="front", layer=[N.SVF, N.PO], margin_px=0)
    res, used = B.blend_raster(r, "vat")
    inner = r.mask.copy()
    inner[:8], inner[-8:], inner[:, :8], inner[:, -8:] = False, False, False, False
    assert np.allclose(res[inner], _vat_on_plane(), atol=5e-3)
    assert N.BLEND in r.layers and np.isnan(res[~r.mask]).all()
    assert r.parameters["blend_layers"][0].startswith("svf:multiply:25")
