"""``stelaevis relight``: the stack, the .lp, the .ptm and the .rti of a side, from the CLI."""

from __future__ import annotations

import os

import tifffile

from stelaevis import samples
from stelaevis.cli import main


def test_relight_writes_the_stack_and_rti_files(tmp_path, capsys):
    out = tmp_path / "relit"
    src = str(samples.path("stela_open"))
    rc = main(["relight", src, "--pixel", "4", "--azimuths", "8", "--elevations", "15,30",
               "-o", str(out), "--no-progress"])
    assert rc == 0
    stem = "stela_open_front"
    for ext in (".tif", ".lp", ".ptm", ".rti", ".json"):
        assert (out / f"{stem}{ext}").is_file(), ext
    lines = (out / f"{stem}.lp").read_text().split("\n")
    assert int(lines[0]) == 16                              # 8 azimuths x 2 elevations
    names = [ln.split()[0] for ln in lines[1:] if ln.strip()]
    assert len(names) == 16 and all((out / n).is_file() for n in names)
    with tifffile.TiffFile(out / f"{stem}.tif") as tif:
        assert len(tif.pages) == 16
        x_res = tif.pages[0].tags["XResolution"].value
        # resolution in pixels per centimetre: 10 mm / 4 mm per pixel = 2.5 px/cm
        assert abs(x_res[0] / x_res[1] - 2.5) < 1e-9
    assert (out / f"{stem}.ptm").read_bytes().startswith(b"PTM_1.2")
    assert (out / f"{stem}.rti").read_bytes().startswith(b"#HSH1.2")
    before = sorted(os.listdir(out))
    # a second run refuses to overwrite and writes nothing; --overwrite replaces
    rc = main(["relight", src, "--pixel", "4", "--azimuths", "8", "--elevations", "15,30",
               "-o", str(out), "--no-progress"])
    assert rc == 2 and "--overwrite" in capsys.readouterr().err
    assert sorted(os.listdir(out)) == before
    rc = main(["relight", src, "--pixel", "4", "--azimuths", "6", "--elevations", "20",
               "-o", str(out), "--no-progress", "--overwrite", "--stem", "four"])
    assert rc == 0 and int((out / "four.lp").read_text().split("\n")[0]) == 6


def test_relight_bad_elevations_is_one_clear_error(tmp_path, capsys):
    rc = main(["relight", str(samples.path("stela_open")), "--elevations", "low",
               "-o", str(tmp_path), "--no-progress"])
    assert rc == 2 and "--elevations" in capsys.readouterr().err


def test_shading_layer_subcommands_write_the_arrays(tmp_path):
    import numpy as np
    import pyvista as pv

    from stelaevis import synthetic

    src = str(tmp_path / "plane.vtp")
    synthetic.plane(30.0, spacing=1.0).save(src)
    el = 30.0
    L = f"{np.cos(np.radians(el))},0,{np.sin(np.radians(el))}"
    out = str(tmp_path / "ex.vtp")
    assert main(["exaggerated-shading", src, "-o", out, "--light", L, "--scales", "1,2"]) == 0
    val = np.asarray(pv.read(out).point_data["exaggerated_shading"])
    # a plane: the base coat only, ½ + ½ · 0.25 · sin(el)
    np.testing.assert_allclose(val, 0.5 + 0.125 * np.sin(np.radians(el)), atol=1e-5)
    out = str(tmp_path / "rs.vtp")
    assert main(["radiance-scaling", src, "-o", out, "--light", L, "--gamma", "3"]) == 0
    # a plane has H = 0: radiance scaling leaves the Lambert shading sin(el)
    np.testing.assert_allclose(np.asarray(pv.read(out).point_data["radiance_scaling"]),
                               np.sin(np.radians(el)), atol=1e-5)
