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


def test_screen_angles_analytic_and_against_the_raster_convention():
    from stelaevis import synthetic
    from stelaevis.relight import screen_angles

    # camera looking down -z, up +y: screen right = +x, toward the viewer = +z
    down, up = (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)
    assert screen_angles((1, 0, 0), direction=down, up=up) == pytest.approx((0.0, 0.0))
    az, el = screen_angles((0, 1, 1), direction=down, up=up)
    assert (az, el) == pytest.approx((90.0, 45.0))
    az, el = screen_angles((-1, -1, 0), direction=down, up=(0.0, 2.0, 5.0))  # up not ⊥ view
    assert (az, el) == pytest.approx((225.0, 0.0))
    assert screen_angles((0, 0, 1), direction=down, up=up)[1] == pytest.approx(90.0)
    with pytest.raises(InvalidParameterError, match="parallel"):
        screen_angles((1, 0, 0), direction=down, up=(0, 0, 3))
    # a raster light seen by a camera along the view's axes: azimuth 90° − raster azimuth
    surf = surface(synthetic.dimple(R=5.0, size=30.0, spacing=1.0), pixel=1.0)
    for a, e in ((0.0, 10.0), (37.5, 25.0), (200.0, 60.0), (315.0, 5.0)):
        L = surf.world_light(light_vector(a, e))
        saz, sel = screen_angles(L, direction=surf.axes[2], up=surf.axes[1])
        assert (saz - (90.0 - a)) % 360.0 == pytest.approx(0.0, abs=1e-9) or \
            (saz - (90.0 - a)) % 360.0 == pytest.approx(360.0, abs=1e-9)
        assert sel == pytest.approx(e, abs=1e-9)


def test_search_pixel_scales_with_the_object():
    from stelaevis import synthetic
    from stelaevis.relight import search_pixel

    coin = synthetic.dimple(R=2.0, size=20.0, spacing=0.25)
    assert search_pixel(coin) == pytest.approx(20.0 / 300, rel=1e-6)
    big = coin.scale(150.0, inplace=False)                   # a 3 m slab
    assert search_pixel(big) == pytest.approx(3000.0 / 300, rel=1e-6)
    assert search_pixel(coin, 100) == pytest.approx(0.2, rel=1e-6)
    with pytest.raises(InvalidParameterError, match="at least 8"):
        search_pixel(coin, 4)
    b = best_light(coin, pixel=None, azimuths=4, elevations=(20.0, 45.0), refine=False)
    assert b.surface.pixel == pytest.approx(search_pixel(coin))
