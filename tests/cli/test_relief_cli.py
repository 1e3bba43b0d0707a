"""``stelaevis relief`` and ``stelaevis axis`` end to end (read, compute, write, tables)."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core import names as N
from stelaevis.cli import main


@pytest.fixture(scope="module")
def square_ply(tmp_path_factory):
    from stelaevis.io import files as io
    p = tmp_path_factory.mktemp("relief") / "square.ply"
    io.write(synthetic.raised_square(side=10.0, size=30.0, spacing=0.5, noise=0.01), p)
    return p


@pytest.mark.slow
def test_relief_cli_writes_mesh_and_tables(square_ply, tmp_path, capsys):
    from stelaevis.io import files as io
    out = tmp_path / "out.ply"
    # the D.o.R. mixture cut (half height: the design's 100 mm²); the default hysteresis cut
    # goes down to the foot of the walls
    rc = main(["relief", str(square_ply), "-o", str(out), "--units", "mm", "--base-scale", "4",
               "--method", "mixture",
               "--table", str(tmp_path / "r.csv"), "--table", str(tmp_path / "r.json"),
               "--no-progress"])
    assert rc == 0
    m = io.read(out, units="mm")
    assert m.point_data[N.RELIEF_MASK].sum() > 0
    assert N.RELIEF_HEIGHT in m.point_data
    rows = list(csv.DictReader(open(tmp_path / "r.csv", newline="")))
    assert len(rows) == 1 and float(rows[0]["area_mm2"]) == pytest.approx(100, rel=0.1)
    assert json.loads(open(tmp_path / "r.json").read())["regions"][0]["kind"] == "raised"
    assert "relief: raised, 1 region" in capsys.readouterr().out


def test_relief_cli_reports_the_height_uncertainty(tmp_path, capsys):
    """Defaults: the regions' height uncertainty is printed and in the table (0.02 mm noise:
    median |noise| 0.0135 mm, the figure within 0.95-1.3 of it, tests/core/
    test_relief_uncertainty.py)."""
    from stelaevis.io import files as io
    src = tmp_path / "square.ply"
    io.write(synthetic.raised_square(side=20.0, size=100.0, spacing=0.5, noise=0.02, seed=4),
             src)
    rc = main(["relief", str(src), "-o", str(tmp_path / "out.ply"), "--units", "mm",
               "--table", str(tmp_path / "r.csv"), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "height uncertainty of the regions" in text, text
    rows = list(csv.DictReader(open(tmp_path / "r.csv", newline="")))
    assert len(rows) == 1
    u = float(rows[0]["height_uncertainty_mm"])
    assert 0.95 * 0.6745 * 0.02 <= u <= 1.3 * 0.6745 * 0.02, u
    assert f"{u:.3g}-{u:.3g} mm" in text


@pytest.mark.slow
def test_relief_cli_bad_table_extension(square_ply, tmp_path, capsys):
    rc = main(["relief", str(square_ply), "-o", str(tmp_path / "o.ply"), "--units", "mm",
               "--base-scale", "4", "--table", str(tmp_path / "t.xls"), "--no-progress"])
    assert rc == 2
    assert "csv" in capsys.readouterr().err


def test_axis_cli_positions_and_profiles(tmp_path, capsys):
    from stelaevis.io import files as io
    spec = importlib.util.spec_from_file_location(
        "_sherd_fixture_cli", Path(__file__).resolve().parents[1] / "core" / "test_axis.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_sherd_fixture_cli", mod)
    spec.loader.exec_module(mod)
    m, p, d = mod.vase_sherd(arc=0.3, seed=9, spacing=1.2)
    src = tmp_path / "sherd.ply"
    io.write(m, src)
    out = tmp_path / "pos.ply"
    rc = main(["axis", str(src), "-o", str(out), "--units", "mm", "--profile",
               str(tmp_path / "p.svg"), "--profile", str(tmp_path / "p.csv"), "--no-progress"])
    assert rc == 0
    pos = io.read(out, units="mm")
    P = np.asarray(pos.points)
    assert P[:, 2].min() == pytest.approx(0.0, abs=1e-3)
    assert (tmp_path / "p.svg").read_text().startswith("<?xml")
    assert len(list(csv.DictReader(open(tmp_path / "p.csv", newline="")))) > 20
    assert "axis: point" in capsys.readouterr().out


def test_axis_cli_ill_posed_is_one_line(tmp_path, capsys):
    from stelaevis.io import files as io
    src = tmp_path / "plane.ply"
    io.write(synthetic.plane(size=40.0, spacing=1.0), src)
    rc = main(["axis", str(src), "-o", str(tmp_path / "o.ply"), "--units", "mm",
               "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "flat" in err and err.count("\n") == 1
