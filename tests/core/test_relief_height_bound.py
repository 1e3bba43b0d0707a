"""The Bayes (kriging) bound of bench/relief_height_bound.py (issue 14).

The bench's predictor is checked on analytic cases (a Markov process across a gap: closed form;
the generator's own covariance on a small grid: dense Gaussian conditioning by brute force) and
its covariance against the empirical covariance of many ``family._roughness`` draws.
"""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from stelaevis import family

_PATH = pathlib.Path(__file__).resolve().parents[2] / "bench" / "relief_height_bound.py"


def _bench():
    spec = importlib.util.spec_from_file_location("relief_height_bound", _PATH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod                   # its dataclass looks its module up
    spec.loader.exec_module(mod)
    return mod


B = _bench()
ROCK = (40.0, 20.0, 10.0, 5.0, 3.0)    # rock_panel's roughness wavelengths, mm


def test_gap_variance_of_a_markov_process_has_its_closed_form():
    """An Ornstein-Uhlenbeck process (covariance s² exp(-|d| / l)) is Markov: across a gap only
    the two nearest observed points count, and at the centre of a gap of width w between them
    the conditional variance is s² tanh(w / (2 l)); off-centre the 2 x 2 conditioning on the
    two ends gives it. The bench's kriging (dense covariance path, no preconditioner) must
    reproduce both and the conditional mean."""
    n, ell, s2 = 121, 6.0, 0.3
    d = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    cov = B.OctaveCovariance([(s2 * np.exp(-d / ell), np.ones((1, 1)), 1.0)])
    assert cov.spec is None                        # not DCT-diagonal: the dense path
    lo, hi = 49, 71                                # last observed left, first observed right
    obs = np.ones((n, 1), bool)
    obs[lo + 1:hi] = False
    kr = B.Kriging(cov, obs, 0.0, rtol=1e-12)
    w = hi - lo
    c = (lo + hi) // 2
    v = kr.variance(np.array([[c, 0], [lo + 3, 0]]))
    assert v[0] == pytest.approx(s2 * np.tanh(w / (2 * ell)), rel=1e-8)
    a, b = 3, w - 3
    K = s2 * np.array([[1.0, np.exp(-w / ell)], [np.exp(-w / ell), 1.0]])
    k = s2 * np.array([np.exp(-a / ell), np.exp(-b / ell)])
    assert v[1] == pytest.approx(s2 - k @ np.linalg.solve(K, k), rel=1e-8)
    y = np.random.default_rng(1).normal(0.0, np.sqrt(s2), (n, 1))
    mu = kr.mean(y)
    rho = np.exp(-(w / 2) / ell)
    assert mu[c, 0] == pytest.approx(rho * (y[lo, 0] + y[hi, 0]) / (1 + rho * rho), rel=1e-7)
    # a wider gap must leave more variance: the test can fail
    obs[lo - 4:lo + 1] = False
    assert B.Kriging(cov, obs, 0.0).variance(np.array([[c, 0]]))[0] > v[0] * 1.01


def _dense(cov, shape):
    ii, jj = np.unravel_index(np.arange(shape[0] * shape[1]), shape)
    return cov.block(ii, jj, ii, jj)


def test_kriging_matches_dense_gaussian_conditioning_on_the_generator_covariance():
    """On a 30 x 36 grid with rock_panel's octaves (1.5 mm spacing, 0.6 mm rms, 0.1 mm noise)
    and a gap (a 10 x 12 block and a disc), the preconditioned CG kriging (DCT path) and the
    local-window kriging (window over the whole grid) equal dense conditioning with the full
    covariance matrix: mean and variance at every gap cell."""
    shape, n2 = (30, 36), 0.01
    cov = B.OctaveCovariance.of_generator(shape, 1.5, ROCK, 0.6)
    assert cov.spec is not None
    C = _dense(cov, shape)
    x = np.random.default_rng(2).standard_normal(shape)
    assert np.allclose(cov.apply(x).ravel(), C @ x.ravel(), atol=1e-12)
    i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    gap = ((i >= 8) & (i < 18) & (j >= 10) & (j < 22)) | ((i - 22) ** 2 + (j - 26) ** 2 < 16)
    obs = ~gap
    rng = np.random.default_rng(3)
    f = np.linalg.cholesky(C + 1e-12 * np.eye(len(C))) @ rng.standard_normal(len(C))
    y = (f + rng.normal(0.0, np.sqrt(n2), len(C))).reshape(shape)
    o, g = obs.ravel(), gap.ravel()
    K = C[np.ix_(o, o)] + n2 * np.eye(o.sum())
    A = np.linalg.solve(K, C[np.ix_(o, g)])
    mu_d = A.T @ y.ravel()[o]
    var_d = np.diag(C[np.ix_(g, g)]) - np.einsum("ij,ij->j", C[np.ix_(o, g)], A)
    kr = B.Kriging(cov, obs, n2, rtol=1e-10)
    cells = np.argwhere(gap)
    assert np.allclose(kr.mean(y)[gap], mu_d, rtol=1e-6, atol=1e-8)
    sub = slice(None, None, 4)                     # every 4th gap cell for the variances
    assert np.allclose(kr.variance(cells[sub]), var_d[sub], rtol=1e-6, atol=1e-10)
    assert kr.iterations[0] < 60                   # the preconditioner works
    for cell, m_d, v_d in list(zip(cells, mu_d, var_d, strict=True))[::60]:
        m_w, v_w, n_o = B.window_kriging(cov, obs, n2, y, cell, 40)
        assert n_o == o.sum()
        assert m_w == pytest.approx(m_d, abs=1e-9) and v_w == pytest.approx(v_d, rel=1e-9)
    # a small window sees less: its variance is not below the global one, somewhere above it
    v_small = np.array([B.window_kriging(cov, obs, n2, y, c, 4)[1] for c in cells[::40]])
    assert np.all(v_small >= var_d[::40] - 1e-12) and np.any(v_small > var_d[::40] * 1.05)
    # a smoothed target (the field low-passed by a Gaussian of 3 cells): covariances G C with
    # the field and G C G with itself
    cross, own = cov.smoothed(3.0)
    Gu = gaussian_filter1d(np.eye(shape[0]), 3.0, axis=0, mode="reflect")
    Gv = gaussian_filter1d(np.eye(shape[1]), 3.0, axis=0, mode="reflect")
    G = np.kron(Gu, Gv)
    GC = G @ C
    Ag = np.linalg.solve(K, GC[np.ix_(g, o)].T)
    assert np.allclose(kr.mean(y, cross)[gap], Ag.T @ y.ravel()[o], rtol=1e-6, atol=1e-8)
    vg = np.diag((GC @ G.T)[np.ix_(g, g)]) - np.einsum("ij,ji->i", GC[np.ix_(g, o)], Ag)
    assert np.allclose(kr.variance(cells[sub], cross, prior=own), vg[sub], rtol=1e-6,
                       atol=1e-10)
    assert np.all(vg < var_d)                      # the smoothed field is better known
    # the median of |e| over vertices with errors N(0, v_i)
    assert B.mixture_median([1.0]) == pytest.approx(B.MEDIAN_Z, rel=1e-9)
    e = np.random.default_rng(4).normal(0.0, np.sqrt(np.repeat([0.01, 0.09], 50000)))
    assert B.mixture_median([0.01, 0.09]) == pytest.approx(np.median(np.abs(e)), rel=0.02)


def test_derived_covariance_matches_the_generators_draws():
    """The covariance derived from the generator (each octave's filter matrix, mirrored borders,
    the theoretical normalisations) against 400 draws of ``family._roughness`` (rock_panel's
    octaves, 96 x 96 cells at 1.5 mm, 0.6 mm rms): the interior's mean products at five lags
    and a corner's variance. Tolerance: 4 standard errors of the draws' mean (measured: within
    1.2 SE at 600 draws; the sample-std normalisation's own randomness is left out of the
    model) plus 3 % of the variance. The analytic form of an octave's covariance,
    exp(-d² / (4 σ²)) with variance 1 / (2 sqrt(π) σ) per axis, holds for σ >= 1 cell
    (to 2e-4) and not below (0.07 off at rock_panel's 0.32 cells)."""
    shape, sp, rms = (96, 96), 1.5, 0.6
    cov = B.OctaveCovariance.of_generator(shape, sp, ROCK, rms)
    rng = np.random.default_rng(5)
    lags = [(0, 0), (1, 0), (0, 3), (5, 5), (12, 0)]
    m, n = 28, 400
    prods = np.zeros((n, len(lags)))
    corner = np.zeros(n)
    for k in range(n):
        f = family._roughness(shape, sp, rng, rms, ROCK)
        for q, (a, b) in enumerate(lags):
            prods[k, q] = np.mean(f[m:-m, m:-m] * f[m + a:shape[0] - m + a,
                                                    m + b:shape[1] - m + b])
        corner[k] = f[0, 0] ** 2
    c = (shape[0] // 2, shape[1] // 2)
    var0 = cov.block([c[0]], [c[1]], [c[0]], [c[1]])[0, 0]
    for q, (a, b) in enumerate(lags):
        derived = cov.block([c[0]], [c[1]], [c[0] + a], [c[1] + b])[0, 0]
        se = prods[:, q].std() / np.sqrt(n)
        assert abs(prods[:, q].mean() - derived) < 4 * se + 0.03 * var0, (a, b)
    d_corner = cov.block([0], [0], [0], [0])[0, 0]
    assert d_corner > 3 * var0                     # the mirrored corner: higher variance
    assert abs(corner.mean() - d_corner) < 4 * corner.std() / np.sqrt(n) + 0.03 * d_corner
    # the interior normalisation instead would miss: the test can tell them apart
    assert abs(prods[:, 0].mean() - var0 / 0.9) > 4 * prods[:, 0].std() / np.sqrt(n)
    # the analytic form
    dd = np.arange(12)
    for sg, ok in ((0.32, False), (1.0, True), (2.0, True), (4.0, True)):
        A = gaussian_filter1d(np.eye(201), sg, axis=0, mode="reflect")
        M = A @ A.T
        off = np.abs(M[100, 100 + dd] / M[100, 100] - np.exp(-dd ** 2 / (4 * sg * sg))).max()
        assert (off < 2e-4) == ok, (sg, off)
        if ok:
            assert M[100, 100] == pytest.approx(1 / (2 * np.sqrt(np.pi) * sg), rel=2e-3)


def test_recorded_member_is_the_generators_draw():
    """``record`` recovers the roughness octaves and the noise of a member exactly (its own
    checks raise otherwise) and the mesh is the generator's grid, vertex (i, j) at i nv + j."""
    rec = B.record("stela_flat")
    nu, nv = rec.shape
    V = np.asarray(rec.mesh.points)
    assert V[nv + 2, 0] > V[2, 0] and V[3, 1] > V[2, 1]     # u along i, v along j
    z = V[:, 2].reshape(rec.shape)                 # flat base: z = rough + height + noise
    assert np.max(np.abs(z - rec.rough - rec.th - rec.noise)) < 1e-9
    assert rec.noise.std() == pytest.approx(0.02, rel=0.05)
    assert rec.rough.std() == pytest.approx(0.05, rel=1e-9)
