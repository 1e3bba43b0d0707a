"""``stelaevis blend`` (generated subcommand): read, blend, write; clear errors."""

from __future__ import annotations

import numpy as np

from stelaevis import synthetic as S
from stelaevis._core import names as N
from stelaevis.cli import main


def test_blend_cli_writes_the_blend(tmp_path, capsys):
    from stelaevis.io import files as io
    mesh = S.plane(size=20.0, spacing=1.0)
    mesh.point_data["a"] = np.linspace(0, 1, mesh.n_points)
    src, dst = tmp_path / "p.vtp", tmp_path / "b.vtp"
    io.write(mesh, src)
    rc = main(["blend", str(src), "-o", str(dst), "--units", "mm", "--layers",
               "a:multiply:100:0:1,a:normal:100:0:1", "--radius", "3"])
    assert rc == 0
    out = io.read(dst, units="mm")
    assert np.allclose(out.point_data[N.BLEND], np.asarray(mesh.point_data["a"]) ** 2,
                       atol=1e-6)
    rc = main(["blend", str(src), "-o", str(tmp_path / "c.vtp"), "--units", "mm",
               "--layers", "a:burn"])
    assert rc == 2
    assert "unknown mode" in capsys.readouterr().err
