"""``stelaevis rollout`` end to end: read, unroll, write TIFF/PNG/JSON; clear errors."""

from __future__ import annotations

import json
import math

import numpy as np

from stelaevis import synthetic as S
from stelaevis.cli import main


def test_rollout_cli_writes_the_files(tmp_path, capsys):
    from stelaevis.io import files as io
    mesh = S.cylinder(R=20.0, height=30.0, spacing=0.5, capped=False)
    mesh.point_data["z"] = np.asarray(mesh.points)[:, 2].copy()
    src = tmp_path / "c.vtp"
    io.write(mesh, src)
    rc = main(["rollout", str(src), "-o", str(tmp_path / "out"), "--units", "mm",
               "--pixel", "0.5", "--layer", "z", "--axis-point", "0,0,0",
               "--axis-direction", "0,0,1", "--surface", "cylinder", "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "rollout (cylinder" in out and "linear distortion" in out
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    for n in ("c_rollout_dem.tif", "c_rollout_mask.tif", "c_rollout_z.tif", "c_rollout.png",
              "c_rollout.json", "c_rollout_areal_distortion.tif",
              "c_rollout_linear_distortion.tif"):
        assert n in names, n
    meta = json.loads((tmp_path / "out" / "c_rollout.json").read_text())
    assert meta["rollout"]["reference"]["circumference"] == \
        __import__("pytest").approx(2 * math.pi * 20.0, rel=1e-6)
    assert meta["pixel_size_mm"] == 0.5
    # refuses to overwrite, names the fix
    rc = main(["rollout", str(src), "-o", str(tmp_path / "out"), "--units", "mm",
               "--axis-point", "0,0,0", "--axis-direction", "0,0,1", "--no-progress"])
    assert rc == 2
    assert "overwrite" in capsys.readouterr().err


def test_rollout_cli_bad_axis(tmp_path, capsys):
    from stelaevis.io import files as io
    src = tmp_path / "c.vtp"
    io.write(S.cylinder(R=10.0, height=10.0, spacing=1.0), src)
    rc = main(["rollout", str(src), "-o", str(tmp_path / "o"), "--units", "mm",
               "--axis-point", "0,0,0", "--no-progress"])
    assert rc == 2
    assert "axis_direction" in capsys.readouterr().err
