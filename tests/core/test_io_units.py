"""Units of mesh files: µm, free scale factors, glTF's metres only when plausible, rescale."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import stelaevis
from stelaevis import synthetic
from stelaevis._core import provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis.io import parse_units, read, rescale, write


def coin(R: float = 9.5, thickness: float = 1.8, spacing: float = 0.4):
    """A 19 mm coin (closed cylinder, mm): diameter 2R, the known ground truth."""
    return synthetic.cylinder(R=R, height=thickness, spacing=spacing, capped=True)


def test_parse_units_names_aliases_and_factors():
    assert parse_units("auto") == ("auto", None)
    assert parse_units("µm") == ("um", 0.001)
    assert parse_units("UM") == ("um", 0.001)
    assert parse_units("m") == ("m", 1000.0)
    assert parse_units(0.0102) == ("0.0102 mm", 0.0102)
    assert parse_units("0.0102 mm") == ("0.0102 mm", 0.0102)
    assert parse_units(10) == ("cm", 10.0)          # a factor equal to a unit is that unit
    for bad in ("furlong", "-1", 0, "nan", True):
        with pytest.raises(InvalidParameterError, match="units="):
            parse_units(bad)


@pytest.mark.parametrize("units,factor", [("um", 1e-3), ("µm", 1e-3), ("cm", 10.0),
                                          (0.0102, 0.0102), ("0.0102", 0.0102)])
def test_read_scales_by_the_unit_or_factor(tmp_path, units, factor):
    m = coin()
    path = tmp_path / "coin.ply"
    write(m, path)
    got = read(path, units=units)
    np.testing.assert_allclose(got.points, np.asarray(m.points) * factor,
                               rtol=1e-6, atol=1e-6 * factor)
    src = provenance.source(got)
    assert src["scale_to_mm"] == pytest.approx(factor)
    assert src["units_guessed"] is False
    # the recorded unit reads the file again the same way (projects reopen with it)
    again = read(path, units=src["file_unit"])
    np.testing.assert_allclose(again.points, got.points, rtol=1e-12)


def test_gltf_metres_trusted_only_when_the_size_is_plausible(tmp_path):
    m = coin()
    honest = tmp_path / "coin_m.glb"            # 19 mm, stored as 0.019 m: plausible
    write(m, honest)
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # a trusted unit is not announced
        got = read(honest)
    src = provenance.source(got)
    assert src["file_unit"] == "m" and src["units_guessed"] is False
    assert got.length == pytest.approx(m.length, rel=1e-5)
    # the same coin written in units of ~10 µm but labelled metres (as a photogrammetry app
    # did): 1.9 km across if trusted, so the unit is guessed, announced and asked
    big = m.copy()
    big.points = np.asarray(m.points) * 98.0 * 1000.0    # 1 file unit = 1/98 mm, as "m"
    bad = tmp_path / "coin_um.glb"
    write(big, bad)
    with pytest.warns(UserWarning, match="would then be"):
        got = read(bad)
    src = provenance.source(got)
    assert src["units_guessed"] is True
    assert "would then be" in src["units_reason"]
    diag_file = src["diagonal_file_units"]
    assert diag_file == pytest.approx(m.length * 98.0, rel=1e-4)
    # the user's factor gives the true size back
    fixed = read(bad, units=1 / 98.0)
    assert fixed.length == pytest.approx(m.length, rel=1e-4)


def test_rescale_by_factor_and_from_a_known_distance(tmp_path):
    m = coin()
    path = tmp_path / "coin.ply"
    write(m, path)
    wrong = read(path, units="m")                  # read 1000x too large
    halved = rescale(wrong, 0.5)
    np.testing.assert_allclose(halved.points, np.asarray(wrong.points) * 0.5, rtol=1e-12)
    # the diameter of the coin, picked on its rim, is known to be 19 mm
    P = np.asarray(wrong.points)
    a = P[np.argmin(P[:, 0])]
    b = P[np.argmax(P[:, 0])]
    fixed = rescale(wrong, a=a, b=b, length=19.0)
    Q = np.asarray(fixed.points)
    ia, ib = np.argmin(P[:, 0]), np.argmax(P[:, 0])
    assert np.linalg.norm(Q[ib] - Q[ia]) == pytest.approx(19.0, rel=1e-6)   # float32 points
    assert fixed.length == pytest.approx(m.length * 19.0 / np.linalg.norm(b - a) * 1e3,
                                         rel=1e-6)
    src = provenance.source(fixed)
    assert src["scale_to_mm"] == pytest.approx(1000 * 19.0 / np.linalg.norm(b - a), rel=1e-9)
    assert src["rescaled"] is True
    again = read(path, units=src["file_unit"])      # the recorded unit re-reads it this size
    np.testing.assert_allclose(again.points, Q, rtol=1e-5, atol=1e-5)
    entry = provenance.history(fixed)[-1]
    assert entry["operation"] == "rescale"
    assert entry["parameters"]["length"] == 19.0
    assert entry["parameters"]["factor"] == pytest.approx(19.0 / np.linalg.norm(b - a), rel=1e-9)
    # the accessor and the top-level function are the same capability
    assert stelaevis.rescale(m, 2.0).length == pytest.approx(2 * m.length, rel=1e-9)
    with pytest.raises(InvalidParameterError, match="either factor"):
        rescale(m, 2.0, a=a, b=b, length=1.0)
    with pytest.raises(InvalidParameterError, match="the two points a, b"):
        rescale(m)
    with pytest.raises(InvalidParameterError, match="same"):
        rescale(m, a=a, b=a, length=1.0)
