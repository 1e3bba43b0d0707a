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
