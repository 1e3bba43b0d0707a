"""``--units`` with µm and free factors, and ``stelaevis rescale`` from a known distance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis.cli import main
from stelaevis.io.files import read, write


@pytest.fixture
def coin_file(tmp_path):
    m = synthetic.cylinder(R=9.5, height=1.8, spacing=0.6)
    p = tmp_path / "coin.ply"
    write(m, p)
    return p, m


@pytest.mark.parametrize("units,factor", [("um", 1e-3), ("0.0102", 0.0102)])
def test_info_units_micrometres_and_factor(coin_file, capsys, units, factor):
    p, m = coin_file
    assert main(["info", "--json", "--units", units, str(p)]) == 0
    rep = json.loads(capsys.readouterr().out)[0]
    assert rep["scale_to_mm"] == pytest.approx(factor)
    assert rep["diagonal_mm"] == pytest.approx(m.length * factor, rel=1e-5)


def test_rescale_cli_from_a_known_distance(coin_file, tmp_path, capsys):
    p, m = coin_file
    P = np.asarray(m.points)
    a, b = P[np.argmin(P[:, 0])], P[np.argmax(P[:, 0])]
    d = float(np.linalg.norm(b - a))
    out = tmp_path / "coin_2x.ply"
    rc = main(["rescale", str(p), "-o", str(out), "--units", "mm", "--no-progress",
               "--a=" + ",".join(map(repr, a.tolist())), "--b=" + ",".join(map(repr, b.tolist())),
               "--length", repr(2 * d)])
    assert rc == 0, capsys.readouterr().err
    got = read(out, units="mm")
    np.testing.assert_allclose(got.points, P * 2.0, rtol=1e-5, atol=1e-5)
    assert main(["rescale", str(p), "-o", str(tmp_path / "bad.ply"), "--units", "furlong"]) == 2
    assert "units='furlong'" in capsys.readouterr().err
