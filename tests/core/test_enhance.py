"""Prominent-field bilateral filter and inverse curvature flow (§B4, §B6)."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import names as N
from stelaevis import synthetic as syn
from stelaevis.enhance import enhance
from stelaevis.errors import InvalidParameterError
from stelaevis.meshutil import boundary_vertices, triangles


@pytest.fixture(scope="module")
def noisy_plane():
    return syn.plane(20.0, spacing=0.25, noise=0.02, seed=7)


def _inner(mesh):
    return np.abs(np.asarray(mesh.points)[:, :2]).max(axis=1) < 8.0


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


def test_full_enhancement_does_not_amplify_noise(noisy_plane):
    inner = _inner(noisy_plane)
    out = enhance(noisy_plane, iterations=3, bilateral_iterations=2)
    assert np.std(np.asarray(out.points)[inner, 2]) < 0.3 * np.std(
        np.asarray(noisy_plane.points)[inner, 2])
    # open-border vertices stay fixed
    V, F = triangles(noisy_plane)
    b = boundary_vertices(F, len(V))
    assert np.array_equal(np.asarray(out.points)[b], V[b])


def test_blurred_step_gets_sharper_without_moving():
    m = syn.smoothed_step(h=1.0, s=1.5, size=20.0, spacing=0.25)
    out = enhance(m, sigma=1.0, iterations=8, tol=0.0)
    P0, P1 = np.asarray(m.points), np.asarray(out.points)
    row = np.abs(P0[:, 1]) < 1e-9
    o = np.argsort(P0[row, 0])
    x0, z0 = P0[row, 0][o], P0[row, 2][o]
    x1, z1 = P1[row, 0][o], P1[row, 2][o]
    s0 = np.max(np.diff(z0) / np.diff(x0))
    s1 = np.max(np.diff(z1) / np.diff(x1))
    assert s1 > 1.2 * s0                        # measured +51 % (2 flow steps, energy stop)
    ell = 0.25 * (2 + np.sqrt(2)) / 3           # mean edge of the grid
    assert abs(np.interp(0.5, z1, x1) - np.interp(0.5, z0, x0)) < ell
    d = np.asarray(out.point_data["enhance_displacement"])
    assert np.abs(d).max() <= 0.5 * 1.0 + 1e-9  # max_displacement = 0.5 σ_c
    assert out.field_data["enhance_iterations"][0] >= 1


@pytest.mark.slow
def test_enhanced_stela_colouring_separates_at_least_as_well():
    from stelaevis import samples
    from stelaevis.curvature import curvature_coloring
    from stelaevis.evaluate import wasserstein

    m = samples.load("stela_open")
    # the lower third: the faint and the pecked carvings (ids 3, 4), ~35 k vertices
    part = m.extract_points(np.asarray(m.points)[:, 1] < -85.0, adjacent_cells=False)
    part = part.extract_surface(algorithm="dataset_surface").triangulate()
    mask = np.asarray(part.point_data[N.CARVED_MASK])
    before = wasserstein(curvature_coloring(part)[N.CURVATURE_COLOR], mask)
    # σ_c below the carvings' width (the default 2 ℓ̄ = 2.3 mm smooths the narrow grooves);
    # one flow step: further steps also sharpen the stone's natural roughness (W1 1.64 after 3)
    enh = enhance(part, iterations=1, sigma=1.5)
    after = wasserstein(curvature_coloring(enh)[N.CURVATURE_COLOR], mask)
    assert after >= 0.98 * before, (before, after)


def test_enhance_parameter_errors(noisy_plane):
    with pytest.raises(InvalidParameterError, match="iterations"):
        enhance(noisy_plane, iterations=0)
    with pytest.raises(InvalidParameterError, match="iterations"):
        enhance(noisy_plane, bilateral_iterations=-1)
    with pytest.raises(InvalidParameterError, match="sigma"):
        enhance(noisy_plane, sigma=0)
    with pytest.raises(InvalidParameterError, match="tol"):
        enhance(noisy_plane, tol=2.0)
