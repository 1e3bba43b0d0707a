"""Prominent-field bilateral filter and inverse curvature flow (§B4, §B6)."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as syn
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.meshutil import boundary_vertices, triangles
from stelaevis.dor.enhancement import enhance


@pytest.fixture(scope="module")
def noisy_plane():
    return syn.plane(20.0, spacing=0.25, noise=0.02, seed=7)


def _inner(mesh):
    return np.abs(np.asarray(mesh.points)[:, :2]).max(axis=1) < 8.0


@pytest.mark.slow
def test_bilateral_reduces_noise_monotonically(noisy_plane):
    inner = _inner(noisy_plane)
    rms = [np.std(np.asarray(noisy_plane.points)[inner, 2])]
    for it in (1, 2, 3):
        out = enhance(noisy_plane, bilateral_only=True, bilateral_iterations=it)
        rms.append(np.std(np.asarray(out.points)[inner, 2]))
    assert all(b < a for a, b in zip(rms, rms[1:])), rms
    assert rms[-1] < 0.3 * rms[0]
    # the vertices move along their (smoothed, slightly tilted) normals: z, essentially
    dxy = np.asarray(out.points)[:, :2] - np.asarray(noisy_plane.points)[:, :2]
    assert np.abs(dxy).max() < 0.25 * np.abs(np.asarray(out.points)[:, 2] -
                                             np.asarray(noisy_plane.points)[:, 2]).max()


@pytest.mark.slow
def test_full_enhancement_does_not_amplify_noise(noisy_plane):
    inner = _inner(noisy_plane)
    out = enhance(noisy_plane, iterations=3, bilateral_iterations=2)
    assert np.std(np.asarray(out.points)[inner, 2]) < 0.3 * np.std(
        np.asarray(noisy_plane.points)[inner, 2])
    # open-border vertices stay fixed
    V, F = triangles(noisy_plane)
    b = boundary_vertices(F, len(V))
    assert np.array_equal(np.asarray(out.points)[b], V[b])


@pytest.mark.slow
def test_blurred_step_gets_sharper_without_moving():
    """Backward heat flow for the time τ on z = h sigmoid(x/s) steepens the inflection by
    Δz'/z' = τ |z'''| / z' = τ / 2s² (z' = h/4s, z''' = −h/8s³): with the fit at the step's
    scale (r = 3 mm, s = 1.5 mm) the default τ = r²/8 = 1.125 mm² gives +25 % (less the part of
    the step the 30 mm base follows and the gate's ramp); measured +19 % / +22 % in 2 / 5
    iterations (they share τ). 40 mm patch so that the base stays flat."""
    m = syn.smoothed_step(h=1.0, s=1.5, size=40.0, spacing=0.5)
    P0 = np.asarray(m.points)
    row = np.abs(P0[:, 1]) < 1e-9
    o = np.argsort(P0[row, 0])
    x0, z0 = P0[row, 0][o], P0[row, 2][o]
    s0 = np.max(np.diff(z0) / np.diff(x0))
    ell = 0.5 * (2 + np.sqrt(2)) / 3            # mean edge of the grid
    ratios = []
    for it in (2, 5):
        out = enhance(m, sigma=1.0, radius=3.0, iterations=it, tol=0.0)
        P1 = np.asarray(out.points)
        x1, z1 = P1[row, 0][o], P1[row, 2][o]
        ratios.append(np.max(np.diff(z1) / np.diff(x1)) / s0)
        assert abs(np.interp(0.5, z1, x1) - np.interp(0.5, z0, x0)) < ell
        d = np.asarray(out.point_data["enhance_displacement"])
        assert np.abs(d).max() <= 0.5 * 1.0 + 1e-9  # max_displacement = 0.5 σ_c
        assert out.field_data["enhance_iterations"][0] == it
    assert 1.15 < ratios[0] < 1.3 and 1.15 < ratios[1] < 1.3, ratios
    assert abs(ratios[1] - ratios[0]) < 0.05, ratios


@pytest.mark.slow
def test_flow_time_bounds_the_sharpening():
    m = syn.smoothed_step(h=1.0, s=1.5, size=40.0, spacing=0.5)
    short = enhance(m, sigma=1.0, radius=3.0, iterations=3, bilateral_iterations=0,
                    flow_time=0.3, tol=0.0)
    long = enhance(m, sigma=1.0, radius=3.0, iterations=3, bilateral_iterations=0,
                   flow_time=1.125, tol=0.0)
    d_short = np.abs(np.asarray(short.point_data["enhance_displacement"])).max()
    d_long = np.abs(np.asarray(long.point_data["enhance_displacement"])).max()
    # the displacement τ κ grows with τ (nearly linearly on this smooth profile)
    assert 2.5 < d_long / d_short < 4.5, (d_short, d_long)
    # the flow stops when its time is spent, whatever the iteration count
    done = enhance(m, sigma=1.0, radius=3.0, iterations=5, bilateral_iterations=0,
                   flow_step=0.6, flow_time=1.0, tol=0.0)
    assert done.field_data["enhance_iterations"][0] == 2
    assert done.field_data["enhance_stop"][0] == "flow_time"


@pytest.mark.slow
def test_enhanced_stela_colouring_separates_at_least_as_well():
    """Default enhancement of the lower third of the sample stela (35 k vertices: the faint line
    and the cup pits) colours the carvings at least as well as the raw scan, and iterating does
    not undo it. Measured W1 carved/uncarved: 1.721 raw; 1.763 / 1.763 / 1.762 after 1 / 3 / 5
    flow iterations (the previous defaults: 1.717 / 1.522 / 1.365)."""
    from stelaevis import samples
    from stelaevis.dor.curvatures import curvature_coloring
    from stelaevis.evaluate import wasserstein

    m = samples.load("stela_open")
    part = m.extract_points(np.asarray(m.points)[:, 1] < -85.0, adjacent_cells=False)
    part = part.extract_surface(algorithm="dataset_surface").triangulate()
    mask = np.asarray(part.point_data[N.CARVED_MASK])
    before = wasserstein(curvature_coloring(part)[N.CURVATURE_COLOR], mask)
    after = {}
    for it in (1, 3, 5):
        enh = enhance(part, iterations=it)
        after[it] = wasserstein(curvature_coloring(enh)[N.CURVATURE_COLOR], mask)
    # the gain (+0.04) is 40 × the spread between iteration counts (0.001)
    assert all(w >= before for w in after.values()), (before, after)
    assert after[5] >= after[1] - 0.01, after


def test_enhance_parameter_errors(noisy_plane):
    with pytest.raises(InvalidParameterError, match="iterations"):
        enhance(noisy_plane, iterations=0)
    with pytest.raises(InvalidParameterError, match="iterations"):
        enhance(noisy_plane, bilateral_iterations=-1)
    with pytest.raises(InvalidParameterError, match="sigma"):
        enhance(noisy_plane, sigma=0)
    with pytest.raises(InvalidParameterError, match="tol"):
        enhance(noisy_plane, tol=2.0)
    with pytest.raises(InvalidParameterError, match="flow_time"):
        enhance(noisy_plane, flow_time=-1.0)


@pytest.mark.slow
def test_enhance_reports_progress_and_can_be_cancelled():
    """Progress rises monotonically to 1 through every phase (set-up, first field, bilateral,
    each flow step), and a callback returning False stops the work with Cancelled."""
    from stelaevis._core.errors import Cancelled

    mesh = syn.smoothed_step(h=1.0, s=1.0, size=24.0, spacing=0.5)
    seen = []
    out = enhance(mesh, iterations=3, progress=lambda f, msg="": seen.append(f))
    assert out.n_points == mesh.n_points
    assert len(seen) > 10 and seen[-1] == pytest.approx(1.0)
    assert np.all(np.diff(seen) >= -1e-12), "progress went backwards"
    assert any(0.3 < f < 0.95 for f in seen)          # the flow steps report too
    for stop_at in (0.05, 0.5):
        calls = []

        def cb(f, msg="", stop_at=stop_at, calls=calls):
            calls.append(f)
            return f < stop_at

        with pytest.raises(Cancelled):
            enhance(mesh, iterations=3, progress=cb)
        assert calls[-1] >= stop_at and calls[-1] < stop_at + 0.35
