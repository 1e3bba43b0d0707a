"""``stelaevis ao`` end to end: read, compute, write PLY with scalars + RGB, render a PNG."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as S
from stelaevis._core import names as N
from stelaevis.cli import main


@pytest.fixture(scope="module")
def groove_ply(tmp_path_factory):
    from stelaevis.io import files as io
    p = tmp_path_factory.mktemp("ao") / "groove.ply"
    io.write(S.v_groove(w=4.0, d=1.0, length=30.0, size=40.0, spacing=0.5, noise=0.03), p)
    return p


@pytest.mark.slow
def test_ao_writes_ply_with_scalars_and_colours(groove_ply, tmp_path, capsys):
    from stelaevis.io import files as io
    out = tmp_path / "vo.ply"
    rc = main(["ao", str(groove_ply), "-o", str(out), "--units", "mm", "--method", "vo",
               "--radius", "4", "--samples", "8", "--no-progress"])
    assert rc == 0
    m = io.read(out, units="mm")
    for k in (N.VO, N.VO_FRACTION, N.OPEN_BORDER, N.GREY):
        assert k in m.point_data
    assert N.RGB in m.point_data or "RGBA" in m.point_data
    P = np.asarray(m.points)
    ok = np.asarray(m.point_data[N.OPEN_BORDER]) == 0
    g = np.asarray(m.point_data[N.GREY])
    groove = ok & (np.abs(P[:, 0]) < 0.5) & (np.abs(P[:, 1]) < 10)
    assert g[groove].mean() < g[ok & (np.abs(P[:, 0]) > 8)].mean() - 50
    assert "open edge" in capsys.readouterr().err


@pytest.mark.slow
def test_ao_png_render(groove_ply, tmp_path):
    from PIL import Image

    out, png = tmp_path / "po.ply", tmp_path / "po.png"
    rc = main(["ao", str(groove_ply), "-o", str(out), "--units", "mm", "--method", "po",
               "--radius", "4", "--png", str(png), "--png-size", "320", "240",
               "--no-progress"])
    assert rc == 0
    img = np.asarray(Image.open(png).convert("L"))
    assert img.shape == (240, 320)
    assert img.min() < 60 and img.max() > 200          # dark groove on a light background


def test_ao_clear_errors(groove_ply, tmp_path, capsys):
    out = tmp_path / "x.ply"
    rc = main(["ao", str(groove_ply), "-o", str(out), "--units", "mm", "--radius", "0.1",
               "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "mean edge length" in err and "Traceback" not in err
    rc = main(["ao", str(groove_ply), "-o", str(out), "--units", "mm", "--samples", "many",
               "--no-progress"])
    assert rc == 2
    assert "--samples" in capsys.readouterr().err


@pytest.mark.slow
def test_render_failure_is_one_clear_error(tmp_path):
    from stelaevis._core.errors import StelaevisError
    from stelaevis.cli.ao import render_png
    from stelaevis.occlusion.ambient import ambient_occlusion

    m = ambient_occlusion(S.plane(size=10.0, spacing=1.0), method="svf", radius=2.0)
    with pytest.raises(StelaevisError, match="cannot render"):
        render_png(m, str(tmp_path / "missing" / "dir" / "x.png"), size=(64, 48))
