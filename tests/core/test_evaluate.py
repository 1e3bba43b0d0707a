"""Part II evaluation metrics against closed forms (ALGORITHMS.md §A7, §D)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from stelaevis import evaluate as E
from stelaevis._core.errors import InvalidParameterError


def test_wasserstein_identical_and_shift():
    rng = np.random.default_rng(0)
    u = rng.normal(size=2000)
    vals = np.concatenate([u, u])
    carved = np.r_[np.ones(2000), np.zeros(2000)]
    assert E.wasserstein(vals, carved) == pytest.approx(0.0, abs=1e-12)
    delta = 0.7
    vals = np.concatenate([u + delta, u])
    assert E.wasserstein(vals, carved, standardize=False) == pytest.approx(delta, rel=1e-9)
    # standardised: delta in units of the pooled SD
    assert E.wasserstein(vals, carved) == pytest.approx(delta / vals.std(), rel=1e-9)
    # scale-free and sign-free
    assert E.wasserstein(-3 * vals + 5, carved) == pytest.approx(E.wasserstein(vals, carved))


def test_wasserstein_reliable_weights_and_errors():
    vals = np.r_[0.0, 0.0, 1.0, 1.0, 100.0]
    carved = np.r_[1, 1, 0, 0, 0]
    reliable = np.r_[1, 1, 1, 1, 0].astype(bool)
    assert E.wasserstein(vals, carved, reliable=reliable, standardize=False) == pytest.approx(1)
    w = np.r_[1, 1, 1, 3, 1.0]
    assert E.wasserstein(vals, carved, reliable=reliable, weights=w,
                         standardize=False) == pytest.approx(1)
    with pytest.raises(InvalidParameterError, match="carved and uncarved"):
        E.wasserstein(vals, np.zeros(5))
    with pytest.raises(InvalidParameterError, match="one per vertex"):
        E.wasserstein(vals, np.zeros(4))


def _grid(n=81, h=0.5):
    x = (np.arange(n) - n // 2) * h
    X, Y = np.meshgrid(x, x, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


def test_spatial_variability_constant_and_linear():
    V = _grid(41, 0.25)                # 10 mm wide: the centre's disc of r = 4 mm fits
    np.testing.assert_allclose(E.spatial_variability(V, np.full(len(V), 4.2), 3.0), 0,
                               atol=1e-20)
    g, r = 0.3, 4.0
    a = g * V[:, 0]
    centre = np.flatnonzero(np.linalg.norm(V, axis=1) < 1e-9)[0]
    for p in (0.0, 1.0):
        s2 = E.spatial_variability(V, a, r, power=p)[centre]
        expected = g * g * r * r * (2 - p) / (2 * (4 - p))    # disc, uniform density
        assert s2 == pytest.approx(expected, rel=0.04)        # grid: O(h / r) off
    # self excluded: a spike at one vertex changes its neighbours, not itself
    b = np.zeros(len(V))
    b[centre] = 10.0
    s = E.spatial_variability(V, b, 1.0)
    assert s[centre] == pytest.approx(0.0, abs=1e-30) and s[centre + 1] > 0.1


def test_spatial_variability_chunked_is_identical():
    V = _grid(41)
    a = np.sin(V[:, 0]) + V[:, 1] ** 2
    # a chunk may list a vertex's ~12 neighbours in another order, so its weighted sums are added
    # in another order: relative change <= k eps |a - mean|² / var = 12 * 1.1e-16 * 100² / 0.8
    # = 1.7e-11 here (|a - mean| <= 100, var >= 0.8); 1e-10 (measured: 0, same order)
    np.testing.assert_allclose(E.spatial_variability(V, a, 2.0),
                               E.spatial_variability(V, a, 2.0, max_pairs=500), rtol=1e-10)


def test_laplacian_variance():
    assert E.laplacian_variance(np.full((50, 60), 7.0)) == 0.0
    rng = np.random.default_rng(1)
    img = rng.random((80, 80))
    sharp = E.laplacian_variance(img)
    blurred = E.laplacian_variance(ndimage.gaussian_filter(img, 1.5))
    assert blurred < sharp
    # the mask edge does not count once eroded: a constant object on a black background
    obj = np.zeros((60, 60))
    obj[10:50, 10:50] = 200.0
    assert E.laplacian_variance(obj, mask=obj > 0, erode=2) == 0.0
    assert E.laplacian_variance(obj, mask=obj > 0, erode=0) > 0
    with pytest.raises(InvalidParameterError):
        E.laplacian_variance(np.zeros(10))
