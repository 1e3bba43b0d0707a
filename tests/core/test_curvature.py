"""Curvature tensors (§B0, §B1) and prominent-direction colouring (§B4) against analytic cases.

Tolerances: noise-free fits are exact up to the O(σ²/R²) bias of a quadric on a sphere (σ = r/2)
and the chord error of the mesh; the noisy cases use medians over thousands of vertices, whose
standard error is far below the stated tolerance (the per-vertex scatter is reported by the
P95 bound).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as syn
from stelaevis._core import names as N
from stelaevis._core.errors import Cancelled, InvalidMeshError, InvalidParameterError
from stelaevis._core.provenance import history
from stelaevis.dor._jet import cubic_form
from stelaevis.dor.curvatures import curvature, curvature_coloring


@pytest.fixture(scope="module")
def sphere():
    return syn.sphere(10.0, spacing=0.2)


def test_sphere_principal_curvatures_within_2_percent(sphere):
    out = curvature(sphere)
    for name in (N.K1, N.K2, N.MEAN_CURVATURE):
        rel = np.abs(np.asarray(out[name]) * 10.0 - 1.0)
        assert rel.max() < 0.02, name
    assert np.allclose(out[N.GAUSS_CURVATURE] * 100.0, 1.0, atol=0.04)
    assert np.allclose(out[N.SHAPE_INDEX], 1.0, atol=0.05)          # umbilic cap
    assert (out[N.K1] >= out[N.K2]).all()
    # principal directions are unit tangents
    d1 = np.asarray(out[N.DIR1])
    radial = np.asarray(sphere.points) / 10.0
    assert np.allclose(np.linalg.norm(d1, axis=1), 1.0)
    assert np.abs((d1 * radial).sum(1)).max() < 0.05
    assert history(out)[-1]["operation"] == "curvature"


@pytest.mark.slow
def test_rusinkiewicz_sphere_cylinder_and_derivative(sphere):
    out = curvature(sphere, method="rusinkiewicz")
    H = np.asarray(out[N.MEAN_CURVATURE]) * 10.0
    assert abs(np.median(H) - 1.0) < 0.01
    assert np.abs(np.asarray(out[N.K2]) * 10.0 - 1.0).max() < 0.07   # valence-5 vertices: 5.6 %
    c = syn.cylinder(10.0, 30.0, spacing=0.25, capped=False)
    oc = curvature(c, method="rusinkiewicz")
    P = np.asarray(c.points)
    inner = (P[:, 2] > 5) & (P[:, 2] < 25)
    assert np.abs(np.asarray(oc[N.K1])[inner] * 10.0 - 1.0).max() < 0.03
    assert np.abs(np.asarray(oc[N.K2])[inner] * 10.0).max() < 0.04
    s = syn.height_field(lambda x, y: 0.3 * x ** 3 / 6, size=4.0, spacing=0.05)
    o3 = curvature(s, radius=0.3, method="rusinkiewicz")
    i = int(np.argmin(np.linalg.norm(np.asarray(s.points)[:, :2], axis=1)))
    d1, d2 = o3[N.DIR1][i], o3[N.DIR2][i]
    C = np.asarray(o3[N.CURVATURE_DERIVATIVE])[i:i + 1]
    assert cubic_form(C, np.array([np.arctan2(d2[0], d1[0])]))[0] == pytest.approx(-0.3, rel=0.03)


def test_sphere_noisy_mean_curvature():
    m = syn.sphere(10.0, spacing=0.5, noise=0.02, seed=3)
    out = curvature(m, radius=3.0)
    H = np.asarray(out[N.MEAN_CURVATURE]) * 10.0
    assert abs(np.median(H) - 1.0) < 0.02
    assert np.percentile(np.abs(H - 1.0), 95) < 0.15
    k1, k2 = np.median(out[N.K1]) * 10, np.median(out[N.K2]) * 10
    assert 0.95 < k2 <= k1 < 1.07          # noise splits k1 ≥ k2 symmetrically by ~3 %


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_cylinder_curvatures_and_direction(noise):
    R = 10.0
    c = syn.cylinder(R, 30.0, spacing=0.25, capped=False, noise=noise, seed=1)
    out = curvature(c, radius=1.0 if noise == 0 else 2.0)
    P = np.asarray(c.points)
    inner = (P[:, 2] > 5) & (P[:, 2] < 25)
    k1 = np.asarray(out[N.K1])[inner] * R
    k2 = np.asarray(out[N.K2])[inner] * R
    circ = np.c_[-P[:, 1], P[:, 0], np.zeros(len(P))][inner] / R
    align = np.abs((np.asarray(out[N.DIR1])[inner] * circ).sum(1))
    if noise == 0:
        assert np.abs(k1 - 1).max() < 0.02
        assert np.abs(k2).max() < 0.02
        assert align.min() > 0.999
    else:
        assert abs(np.median(k1) - 1) < 0.03
        assert abs(np.median(k2)) < 0.03
        assert np.median(align) > 0.98


@pytest.mark.parametrize("noise", [0.0, 0.001])
def test_saddle_at_origin(noise):
    s = syn.height_field(lambda x, y: (x * x - y * y) / 2, size=2.0, spacing=0.02, noise=noise,
                         seed=2)
    out = curvature(s, radius=0.12 if noise == 0 else 0.3)   # exact quadric: no bias
    i = int(np.argmin(np.linalg.norm(np.asarray(s.points)[:, :2], axis=1)))
    # normal +z: z = (u² − v²)/2 bends toward the normal along x (concave, −1) and away from
    # it along y (convex, +1)
    assert out[N.K1][i] == pytest.approx(1.0, abs=0.03)
    assert out[N.K2][i] == pytest.approx(-1.0, abs=0.03)
    assert abs(out[N.DIR1][i][1]) > 0.99
    assert abs(out[N.SHAPE_INDEX][i]) < 0.05


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_plane_is_flat(noise):
    p = syn.plane(30.0, spacing=0.5, noise=noise, seed=4)
    out = curvature(p)
    H = np.asarray(out[N.MEAN_CURVATURE])
    if noise == 0:
        assert np.abs(out[N.K1]).max() < 1e-9 and np.abs(out[N.K2]).max() < 1e-9
    else:
        # unbiased: the median is ~0 to a small fraction of the per-vertex scatter
        assert abs(np.median(H)) < 0.1 * np.percentile(np.abs(H), 75)
        assert np.percentile(np.abs(H), 95) < 0.05


def test_cubic_derivative_tensor_on_cubic_surface():
    c3 = 0.3
    s = syn.height_field(lambda x, y: c3 * x ** 3 / 6 + 0.5 * 0.2 * y * y, size=4.0,
                         spacing=0.05)
    out = curvature(s, radius=0.3, method="cubic")
    i = int(np.argmin(np.linalg.norm(np.asarray(s.points)[:, :2], axis=1)))
    d1, d2 = out[N.DIR1][i], out[N.DIR2][i]
    C = np.asarray(out[N.CURVATURE_DERIVATIVE])[i:i + 1]
    theta = np.arctan2(d2[0], d1[0])              # the x axis in the (dir1, dir2) frame
    # C = −∂³z: convex-positive convention, like II = −Hess z
    assert cubic_form(C, np.array([theta]))[0] == pytest.approx(-c3, rel=0.03)
    assert cubic_form(C, np.array([theta + np.pi / 2]))[0] == pytest.approx(0.0, abs=0.01)
    assert out[N.K2][i] == pytest.approx(-0.2, abs=0.005)   # y: concave (bends toward +z)


def test_holes_leave_far_vertices_unchanged(sphere):
    holed = syn.punch_holes(sphere, [[0, 0, 10.0]], 2.0)
    a = curvature(sphere)
    b = curvature(holed)
    src = np.asarray(holed.point_data[syn.SOURCE_INDEX])
    far = np.linalg.norm(np.asarray(holed.points) - [0, 0, 10.0], axis=1) > 2.0 + 2.0
    # same ball, same fit: equal up to the float32 accumulation of the normal equations
    assert np.allclose(np.asarray(b[N.K1])[far], np.asarray(a[N.K1])[src[far]], rtol=1e-4)


def test_errors_and_cancel(sphere):
    with pytest.raises(InvalidParameterError, match="method"):
        curvature(sphere, method="taubin")
    with pytest.raises(InvalidParameterError, match="mean edge lengths"):
        curvature(sphere, radius=0.05)
    with pytest.raises(InvalidParameterError, match="> 0 mm"):
        curvature(sphere, radius=-1)
    quads = syn.plane(5.0, 1.0)
    import pyvista as pv
    with pytest.raises(InvalidMeshError, match="triangulate"):
        curvature(pv.Plane(i_resolution=4, j_resolution=4))
    seen = []

    def cb(f, msg):
        seen.append(f)
        return len(seen) < 3

    with pytest.raises(Cancelled):
        curvature(sphere, progress=cb)
    assert curvature(quads, progress=lambda f, m: None).n_points == quads.n_points


# --------------------------------------------------------------------------------------------
# colouring
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def groove():
    return syn.gaussian_groove(depth=1.0, sigma=2.0, size=30.0, spacing=0.25)


@pytest.fixture(scope="module")
def groove_colour(groove):
    return curvature_coloring(groove, base_scale=20.0)


def _profile(mesh, values):
    P = np.asarray(mesh.points)
    row = np.abs(P[:, 1]) < 1e-9
    x = np.round(P[row, 0] / 0.25).astype(int)
    v = np.asarray(values)[row]
    order = np.argsort(x)
    return x[order], v[order]


def test_groove_colour_symmetric_and_darkest_at_bottom(groove, groove_colour):
    x, c = _profile(groove, groove_colour[N.CURVATURE_COLOR])
    inner = np.abs(x) <= 40                        # |x| ≤ 10 mm, away from the patch border
    lut = dict(zip(x[inner], c[inner]))
    diffs = [abs(lut[k] - lut[-k]) for k in lut if -k in lut]
    assert max(diffs) < 0.03 * np.pi / 2
    assert abs(x[inner][np.argmin(c[inner])]) <= 1          # the bottom, within one spacing
    assert c[inner].min() < -0.5                            # concave: dark
    _, g = _profile(groove, groove_colour[N.RGB][:, 0])
    assert g[inner].min() == g[np.abs(x) <= 1].min()
    # κ_p at the bottom is the cross-section curvature −z''(0) = −depth/σ²
    _, kp = _profile(groove, groove_colour[N.PROMINENT_CURVATURE])
    assert kp[x == 0][0] == pytest.approx(-0.25, rel=0.12)
    # the prominent direction runs across the groove
    _, dy = _profile(groove, np.abs(groove_colour[N.PROMINENT_DIR][:, 1]))
    assert dy[(np.abs(x) > 2) & (np.abs(x) < 24)].max() < 0.01


def test_groove_colour_with_the_fast_estimator(groove, groove_colour):
    fast = curvature_coloring(groove, base_scale=20.0, method="rusinkiewicz")
    x, kp = _profile(groove, fast[N.PROMINENT_CURVATURE])
    inner = np.abs(x) <= 40
    lut = dict(zip(x[inner], kp[inner]))
    assert max(abs(lut[k] - lut[-k]) for k in lut if -k in lut) < 0.03 * np.abs(kp).max()
    assert abs(x[inner][np.argmin(kp[inner])]) <= 1
    assert kp[x == 0][0] == pytest.approx(-0.25, rel=0.2)


def test_colour_reuse_and_maps(groove, groove_colour):
    again = curvature_coloring(groove_colour, lam=5.0, reuse=True, colormap="diverging")
    assert np.array_equal(again[N.PROMINENT_CURVATURE], groove_colour[N.PROMINENT_CURVATURE])
    assert np.allclose(again[N.CURVATURE_COLOR],
                       np.arctan(5.0 * np.asarray(groove_colour[N.PROMINENT_CURVATURE])))
    rgb = np.asarray(again[N.RGB])
    x, _ = _profile(groove, again[N.CURVATURE_COLOR])
    P = np.asarray(groove.points)
    bottom = int(np.flatnonzero((np.abs(P[:, 0]) < 1e-9) & (np.abs(P[:, 1]) < 1e-9))[0])
    assert rgb[bottom, 2] > rgb[bottom, 0]                  # concave = blue side
    assert again.field_data["curvature_lambda"][0] == 5.0
    with pytest.raises(InvalidParameterError, match="colormap"):
        curvature_coloring(groove, colormap="jet")
    with pytest.raises(InvalidParameterError, match="base_scale"):
        curvature_coloring(groove, radius=1.0, base_scale=0.5)


def test_colour_on_open_groove_with_hole_matches_away_from_hole(groove, groove_colour):
    holed = syn.punch_holes(groove, [[0.0, 10.0]], 2.0)
    out = curvature_coloring(holed, base_scale=20.0)
    src = np.asarray(holed.point_data[syn.SOURCE_INDEX])
    P = np.asarray(holed.points)
    far = np.hypot(P[:, 0], P[:, 1] - 10.0) > 8.0 + 20.0 * 0 + 2.0 * 4
    a = np.asarray(out[N.PROMINENT_CURVATURE])[far]
    b = np.asarray(groove_colour[N.PROMINENT_CURVATURE])[src[far]]
    assert np.abs(a - b).max() < 0.01 * np.abs(b).max()


@pytest.mark.slow
def test_stela_colouring_separates_carvings_better_than_mean_curvature():
    from stelaevis import samples
    from stelaevis.evaluate import wasserstein

    m = samples.load("stela_open")
    mask = np.asarray(m.point_data[N.CARVED_MASK])
    colour = curvature_coloring(m)
    plain = curvature(m)
    w_col = wasserstein(colour[N.CURVATURE_COLOR], mask)
    w_h = wasserstein(plain[N.MEAN_CURVATURE], mask)
    # measured 2.25 vs 2.05 (standardised W1)
    assert w_col > w_h


@pytest.mark.slow
def test_public_names_are_callable_after_import():
    import stelaevis
    import stelaevis.dor.curvatures  # noqa: F401 - binds the package attribute to the module
    import stelaevis.dor.enhancement  # noqa: F401

    m = syn.plane(6.0, spacing=0.5)
    assert N.K1 in stelaevis.curvature(m).point_data.keys()
    assert stelaevis.enhance(m, bilateral_only=True).n_points == m.n_points
    assert N.K1 in m.stelaevis.curvature().point_data.keys()


@pytest.mark.slow
def test_real_scans_give_finite_results(shared_data):
    import warnings

    import stelaevis
    from stelaevis.dor.edges import relief_edges
    from stelaevis.dor.enhancement import enhance

    for name in ("birdbath_carved_birds_nikolov_sfm.vtp", "flask_0976_geomagic_holes_vcolor.obj"):
        m = stelaevis.read(shared_data / name, units="mm")
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            c = curvature(m)
            col = curvature_coloring(m)
            lines = relief_edges(m)
            e = enhance(m, iterations=1)
        assert np.isfinite(c[N.K1]).all() and np.isfinite(c[N.DIR1]).all(), name
        assert np.isfinite(col[N.CURVATURE_COLOR]).all(), name
        assert lines.n_points == 0 or np.isfinite(lines[N.EDGE_STRENGTH]).all()
        assert np.isfinite(e.points).all()
        assert history(col)[-1]["operation"] == "curvature_coloring"
