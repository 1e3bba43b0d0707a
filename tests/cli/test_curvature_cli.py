"""``stelaevis curvature``, ``stelaevis edges`` and ``stelaevis enhance`` end to end."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic
from stelaevis._core import names as N
from stelaevis.cli import main


def _step_file(tmp_path):
    m = synthetic.smoothed_step(h=1.0, s=1.0, size=12.0, spacing=0.25)
    p = tmp_path / "step.vtp"
    pv.PolyData(m.points, faces=m.faces).save(p)
    return p


@pytest.mark.slow
def test_curvature_cli_tensors_and_colour(tmp_path, capsys):
    src = _step_file(tmp_path)
    out = tmp_path / "curv.vtp"
    assert main(["curvature", str(src), "-o", str(out), "--units", "mm", "--no-progress"]) == 0
    m = pv.read(out)
    for name in (N.K1, N.K2, N.DIR1, N.DIR2, N.SHAPE_INDEX, N.CURVEDNESS):
        assert name in m.point_data.keys(), name
    col = tmp_path / "col.vtp"
    assert main(["curvature", str(src), "-o", str(col), "--units", "mm", "--color",
                 "--lam", "5", "--base-scale", "40", "--no-progress"]) == 0
    m = pv.read(col)
    assert np.allclose(m[N.CURVATURE_COLOR], np.arctan(5 * m[N.PROMINENT_CURVATURE]))
    assert "lambda = 5" in capsys.readouterr().out
    # an existing output needs --overwrite; a bad radius is one clear line, exit 2
    assert main(["curvature", str(src), "-o", str(col), "--units", "mm", "--color"]) == 2
    assert main(["curvature", str(src), "-o", str(tmp_path / "x.vtp"), "--units", "mm",
                 "--radius", "0.01"]) == 2
    assert "mean edge lengths" in capsys.readouterr().err


def test_edges_cli_obj_and_svg(tmp_path, capsys):
    src = _step_file(tmp_path)
    obj = tmp_path / "lines.obj"
    svg = tmp_path / "lines.svg"
    assert main(["edges", str(src), "-o", str(obj), "--svg", str(svg), "--view", "front",
                 "--base-scale", "40", "--units", "mm", "--no-progress"]) == 0
    assert "\nl " in obj.read_text()
    text = svg.read_text()
    assert "<polyline" in text and 'mm" height="' in text
    assert "1 polylines" in capsys.readouterr().out
    assert main(["edges", str(src), "-o", str(obj), "--units", "mm"]) == 2   # exists


@pytest.mark.slow
def test_enhance_cli(tmp_path, capsys):
    src = _step_file(tmp_path)
    out = tmp_path / "enh.vtp"
    assert main(["enhance", str(src), "-o", str(out), "--units", "mm", "--iterations", "1",
                 "--bilateral-only", "--no-progress"]) == 0
    m = pv.read(out)
    assert m.n_points == pv.read(src).n_points
    assert "iterations" in capsys.readouterr().out


def test_enhance_cli_flow_time(tmp_path, capsys):
    src = _step_file(tmp_path)
    out = tmp_path / "enh_ft.vtp"
    assert main(["enhance", str(src), "-o", str(out), "--units", "mm", "--iterations", "4",
                 "--flow-step", "0.02", "--flow-time", "0.04", "--no-progress"]) == 0
    prov = " ".join(str(v) for v in pv.read(out).field_data["stelaevis_provenance"])
    assert '"flow_step": 0.02' in prov and '"flow_time": 0.04' in prov
