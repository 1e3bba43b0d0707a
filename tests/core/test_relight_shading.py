"""Exaggerated shading and radiance scaling, as rasters of a view and as mesh layers."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import samples, synthetic
from stelaevis._core.errors import InvalidParameterError
from stelaevis.evaluate import wasserstein
from stelaevis.relight import (
    exaggerated_shading,
    exaggerated_shading_layer,
    light_vector,
    normal_curvature,
    radiance_scaling,
    radiance_scaling_layer,
    scaling_factor,
    surface,
)

VIEW = dict(direction=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0))


@pytest.fixture(scope="module")
def stela():
    return samples.load("stela_open")


@pytest.fixture(scope="module")
def stela_view(stela):
    return surface(stela, pixel=4.0, layer="carved_mask")


# ------------------------------------------------------------------ exaggerated shading
def _plane():
    return synthetic.height_field(lambda x, y: np.zeros_like(x), size=20.0, spacing=0.5)


def test_exaggerated_shading_of_a_plane_is_the_base_coat():
    s = surface(_plane(), pixel=0.5, **VIEW)
    e = 30.0
    img = exaggerated_shading(s, azimuth=315.0, elevation=e, base=0.25)
    # every pass sees a light perpendicular to the (flat) smoothed normal: c_i = 0
    assert np.allclose(img[s.mask], 0.5 + 0.5 * 0.25 * np.sin(np.radians(e)), atol=1e-6)
    assert (img[~s.mask] == 0).all()
    layer = exaggerated_shading_layer(_plane(), light=light_vector(315.0, e), base=0.25)
    v = layer.point_data["exaggerated_shading"]
    assert np.allclose(v, 0.5 + 0.5 * 0.25 * np.sin(np.radians(e)), atol=1e-6)
    with pytest.raises(InvalidParameterError, match="scales"):
        exaggerated_shading(s, scales=(2.0, 1.0))


def test_exaggerated_shading_separates_carvings_better_than_lambert(stela, stela_view):
    s = stela_view
    t = s.layers["carved_mask"] > 0
    L = light_vector(315.0, 45.0)
    lam = np.clip(np.nan_to_num(s.normals) @ L, 0, 1)
    ex = exaggerated_shading(s, light=L)
    w_ex = wasserstein(ex[s.mask], t[s.mask])
    w_lam = wasserstein(lam[s.mask], t[s.mask])
    assert w_ex > w_lam + 0.1, (w_ex, w_lam)       # 1.75 vs 1.54 at 4 mm (1.88 vs 1.56 at 1 mm)
    # the per-vertex layer on the mesh separates them too
    layer = exaggerated_shading_layer(stela, light=s.world_light(L))
    w_mesh = wasserstein(layer.point_data["exaggerated_shading"], stela.point_data["carved_mask"])
    assert w_mesh > w_lam


# ------------------------------------------------------------------ radiance scaling
def test_scaling_factor_properties():
    k = np.linspace(-1, 1, 11)
    assert np.allclose(scaling_factor(k, 0.5, gamma=2.0, alpha=0.5), 1.0)   # δ = α: invariant
    assert np.allclose(scaling_factor(k, 0.8, gamma=0.0), 1.0)              # γ = 0: identity
    assert np.allclose(scaling_factor(0.0, np.linspace(0, 1, 5)), 1.0)      # flat: identity
    conv = scaling_factor(0.5, np.array([0.1, 0.9]), gamma=1.0)
    conc = scaling_factor(-0.5, np.array([0.1, 0.9]), gamma=1.0)
    assert conv[0] < 1 < conv[1] and conc[0] > 1 > conc[1]   # convex: more contrast
    assert scaling_factor(0.5, 1.0, gamma=1.0) == pytest.approx(np.exp(0.5))
    with pytest.raises(InvalidParameterError):
        scaling_factor(k, 0.5, alpha=1.0)


def test_normal_curvature_of_a_sphere_cap_and_radiance_scaling():
    R = 30.0
    cap = synthetic.height_field(lambda x, y: np.sqrt(R * R - x * x - y * y), size=20.0,
                                 spacing=0.25)
    s = surface(cap, pixel=0.25, **VIEW)
    k = normal_curvature(s, sigma=0.5)
    inner = np.zeros_like(s.mask)
    inner[20:-20, 20:-20] = True
    assert np.nanmedian(k[inner & s.mask]) == pytest.approx(1 / R, rel=0.03)
    lam = np.clip(np.nan_to_num(s.normals) @ light_vector(315.0, 45.0), 0, 1)
    rs = radiance_scaling(s, gamma=1.0, alpha=0.5)
    bright = inner & (lam > 0.6)
    dark = inner & (lam < 0.4)
    assert (rs[bright] > lam[bright]).all() and (rs[dark] < lam[dark]).all()  # convex
    plane = surface(_plane(), pixel=0.5, **VIEW)
    assert np.allclose(radiance_scaling(plane, elevation=30.0)[plane.mask], 0.5, atol=1e-6)
    shaded = radiance_scaling(plane, shading=np.full(plane.shape, 0.3))
    assert np.allclose(shaded[plane.mask], 0.3, atol=1e-6)


def test_radiance_scaling_layer(stela):
    out = radiance_scaling_layer(stela, light=(0.0, 0.5, 0.866), gamma=1.5)
    v = out.point_data["radiance_scaling"]
    assert v.shape == (stela.n_points,) and np.isfinite(v).all() and v.min() >= 0
    assert out.field_data["stelaevis_provenance"] is not None


def test_shading_layers_are_accessor_methods_and_reuse_the_context():
    from stelaevis import synthetic
    from stelaevis._core.context import MeshContext

    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=0.5)
    L = (0.3, -0.4, 0.866)
    direct = exaggerated_shading_layer(mesh, light=L)
    via = mesh.stelaevis.exaggerated_shading_layer(light=L)
    np.testing.assert_allclose(via.point_data["exaggerated_shading"],
                               direct.point_data["exaggerated_shading"], atol=1e-7)
    rs = mesh.stelaevis.radiance_scaling_layer(light=L)
    assert rs.point_data["radiance_scaling"].shape == (mesh.n_points,)
    # a held context keeps the smoothed normals: a second light rebuilds nothing
    ctx = MeshContext(mesh)
    exaggerated_shading_layer(mesh, light=L, context=ctx)
    builds = dict(ctx.builds)
    other = exaggerated_shading_layer(mesh, light=(-0.3, 0.4, 0.866), context=ctx)
    assert dict(ctx.builds) == builds
    assert np.abs(other.point_data["exaggerated_shading"]
                  - direct.point_data["exaggerated_shading"]).max() > 0.05
