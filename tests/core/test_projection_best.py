"""Exports of issue 16: the best front (from the orientation), NaN in rasters, scale bars."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis.documents._common import length_label, nice_length
from stelaevis.measure.projection import best_front, project


@pytest.fixture(scope="module")
def carved():
    top = synthetic.gaussian_groove(depth=1.5, sigma=1.5, size=(60, 40), spacing=0.5)
    return synthetic.slab(top, 8.0)


def test_best_front_is_the_carved_face(carved):
    side, scores = best_front(carved)
    r = project(carved, sides=[side], pixel=1.0)[0]
    assert r.axes[2][2] == pytest.approx(-1.0, abs=1e-9)     # looking down at the carved top
    assert scores and max(scores.values()) > 0         # the orientation compared the sides
    # "best" as a side name projects that side and records the choice
    rb = project(carved, sides="best", pixel=1.0)[0]
    assert rb.side == side and rb.parameters["best_front"]["side"] == side
    np.testing.assert_allclose(rb.dem, r.dem, equal_nan=True)
    # the same slab upside down: the best front follows the carving
    flipped = carved.copy()
    flipped.points = np.asarray(carved.points) * [1.0, -1.0, -1.0]
    side2, _ = best_front(flipped)
    r2 = project(flipped, sides=[side2], pixel=1.0)[0]
    assert r2.axes[2][2] == pytest.approx(1.0, abs=1e-9)      # now looking up at it


def test_rasters_hold_nan_never_inf(carved, tmp_path):
    import tifffile

    m = carved.copy()
    vals = np.asarray(m.points[:, 0], dtype=np.float64).copy()
    vals[::7] = np.inf                               # e.g. a ratio over a zero area
    m.point_data["layer"] = vals
    r = project(m, sides=["back"], pixel=1.0, layer="layer")[0]
    assert not np.isinf(r.layers["layer"]).any()
    files = r.save(tmp_path, "m", layer="layer")
    for f in files:
        if f.endswith(".tif"):
            a = tifffile.imread(f)
            if a.dtype.kind == "f":
                assert not np.isinf(a).any(), f
    tif = tifffile.imread(next(p for p in files if p.endswith("_layer.tif")))
    assert np.isnan(tif).any() and np.isfinite(tif).any()
    assert json.loads(open(next(p for p in files if p.endswith(".json"))).read())["unit"] == "mm"


@pytest.mark.parametrize("width_mm,label", [(1.9, "200 µm"), (19.0, "2 mm"), (190.0, "20 mm"),
                                            (19000.0, "2 m")])
def test_scale_bar_labels_read_in_the_unit_of_the_object(width_mm, label):
    # the bar of a raster width_mm wide at 0.5 of its length per pixel, as write_png makes it
    L = nice_length(0.25 * width_mm * 0.5)            # the PNG's bar: ~ a quarter of the width
    assert length_label(L) == label
    assert length_label(0.05) == "50 µm" and length_label(1000.0) == "1 m"
    assert length_label(2.5) == "2.5 mm"
