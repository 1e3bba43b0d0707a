"""The best light: a search over light directions (stelaevis.relight.best_light)."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import samples
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.evaluate import wasserstein
from stelaevis.relight import best_light, light_score, light_vector, surface


@pytest.fixture(scope="module")
def stela():
    return samples.load("stela_open")


@pytest.fixture(scope="module")
def stela_view(stela):
    return surface(stela, pixel=4.0, layer="carved_mask")


def test_best_light_beats_the_zenith_by_w1(stela):
    b = best_light(stela, pixel=4.0, truth="carved_mask")
    assert b.measure == "separation"
    zen = stela_zenith_w1(b)
    assert b.zenith_score == pytest.approx(zen)
    assert b.score >= b.zenith_score                  # the search includes the zenith's neighbours
    # the score is what stelaevis.evaluate says of the returned image
    assert b.score == pytest.approx(wasserstein(b.image[b.surface.mask],
                                                b.truth[b.surface.mask]))
    # and no light of the search grid does better
    assert b.score >= b.tried[:, 2].max() - 1e-12
    assert np.allclose(b.light, light_vector(b.azimuth, b.elevation))


def stela_zenith_w1(b):
    img = b.surface.shade(0.0, 90.0)
    return wasserstein(img[b.surface.mask], b.truth[b.surface.mask])


def test_contrast_search_finds_a_raking_light(stela_view):
    b = best_light(stela_view, azimuths=8, elevations=(5, 10, 20, 30, 45, 60))
    assert b.measure == "contrast"
    assert 3.0 <= b.elevation <= 30.0                  # raking, not grazing, not overhead
    assert b.score > 3 * b.zenith_score
    assert b.score == pytest.approx(light_score(b.image, stela_view.mask, measure="contrast",
                                                sigma_px=2.0 / stela_view.pixel))


def test_best_light_errors_and_cancel(stela_view):
    with pytest.raises(InvalidParameterError, match="truth"):
        best_light(stela_view, measure="separation")
    with pytest.raises(InvalidParameterError, match="layer"):
        best_light(stela_view, truth="true_depth")          # not projected in this view
    with pytest.raises(InvalidParameterError, match="measure"):
        best_light(stela_view, measure="sharpness")
    with pytest.raises(Cancelled):
        best_light(stela_view, azimuths=4, elevations=(10, 20), progress=lambda f, m: f < 0.3)
