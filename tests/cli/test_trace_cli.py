"""``stelaevis trace`` end to end (read, extract the relief when missing, trace, write)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis.cli import main


@pytest.fixture(scope="module")
def square_vtp(tmp_path_factory):
    from stelaevis.io import files as io

    m = synthetic.raised_square(side=10.0, size=30.0, spacing=0.5, noise=0.01)
    p = tmp_path_factory.mktemp("trace") / "square.vtp"
    io.write(m, p)
    return p


def test_trace_cli_extracts_and_writes_the_files(square_vtp, tmp_path, capsys):
    out = tmp_path / "t.svg"
    rc = main(["trace", str(square_vtp), "-o", str(out), "--units", "mm", "--largest", "1",
               "--fill", "grey", "--scale", "2", "--dpi", "150", "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "extract_relief with its defaults" in text and "1 region(s)" in text
    for ext in ("svg", "png", "json"):
        assert (tmp_path / f"t.{ext}").exists()
    root = ET.parse(out).getroot()
    assert root.get("width").endswith("mm")
    rec = json.loads((tmp_path / "t.json").read_text())
    assert rec["scale"] == 2.0 and rec["dpi"] == 150.0 and len(rec["regions"]) == 1
    # the raised 10 mm square: its traced area is within the walls' band (sigmoid walls of
    # 0.5 mm, the cut somewhere on them) of the design's 100 mm²
    area = rec["regions"][0]["projected_area_mm2"]
    assert 100.0 - 4 * 10 * 2.0 < area < 100.0 + 4 * 10 * 2.0
    # an existing file is refused before any work, with the fix
    rc = main(["trace", str(square_vtp), "-o", str(out), "--units", "mm", "--no-progress"])
    assert rc == 2
    assert "--overwrite" in capsys.readouterr().err


def test_trace_cli_names_a_missing_layer(square_vtp, tmp_path, capsys):
    rc = main(["trace", str(square_vtp), "-o", str(tmp_path / "x.svg"), "--units", "mm",
               "--layer", "carvings", "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "carvings" in err and "--layer" in err
    assert not (tmp_path / "x.svg").exists()


def test_trace_cli_options_follow_the_declaration():
    from stelaevis import registry
    from stelaevis.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["trace"]
    opts = {o for a in sub._actions for o in a.option_strings}
    for p in registry.get("trace").cli_params:
        assert p.cli_flag in opts
    assert {"--side", "--mm-per-pixel", "--fill", "--layer", "--largest", "--min-area",
            "--no-outline", "--lines", "--direction"} <= opts
    args = parser.parse_args(["trace", "a.vtp", "-o", "b.svg"])
    assert args.side == "best" and args.fill == "none" and args.dpi == 300.0
    assert np.isclose(args.dpi, registry.get("trace").param("dpi").default)
