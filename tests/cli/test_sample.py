"""``stelaevis sample``: write one sample, list, regenerate and check a sample folder."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from stelaevis import samples
from stelaevis.cli import main


@pytest.mark.slow
def test_sample_writes_the_generated_mesh(tmp_path, capsys):
    out = tmp_path / "relief.vtp"
    assert main(["sample", "relief", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    m = pv.read(str(out))
    np.testing.assert_array_equal(m.points, samples.relief_object().points)
    # an existing file is not replaced without --overwrite: one clear line, status 2
    assert main(["sample", "relief", "-o", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["sample", "relief", "-o", str(out), "--overwrite", "--seed", "1"]) == 0
    assert not np.array_equal(pv.read(str(out)).points, m.points)


def test_sample_list_and_usage_errors(capsys):
    assert main(["sample", "--list"]) == 0
    listed = capsys.readouterr().out
    for name in samples.names():
        assert name in listed
    assert main(["sample", "relief"]) == 2
    assert "-o FILE" in capsys.readouterr().err
    assert main(["sample", "--check"]) == 2


@pytest.mark.slow
def test_regenerate_then_check_finds_a_changed_file(tmp_path, capsys):
    d = str(tmp_path)
    assert main(["sample", "--regenerate", "--only", "relief", "--only", "sherd",
                 "--dir", d]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["relief.vtp", "sherd.vtp"]
    capsys.readouterr()
    assert main(["sample", "--regenerate", "--check", "--dir", d]) == 1  # stela files missing
    out = capsys.readouterr().out
    assert "relief         identical" in out and "sherd          identical" in out
    assert "stela_open     DIFFERENT" in out and "missing" in out
    samples.write_sample(samples.relief_object(seed=5), tmp_path / "relief.vtp", overwrite=True)
    assert main(["sample", "--regenerate", "--check", "--only", "relief", "--dir", d]) == 1
    assert "relief         DIFFERENT: points differ" in capsys.readouterr().out


def test_check_of_the_committed_folder_passes(capsys):
    # the committed files come from another machine: equal within the stated tolerance
    assert main(["sample", "--regenerate", "--check"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"tolerance: points {samples.POINT_ATOL:g} mm, float arrays "
                          f"{samples.ARRAY_RTOL:g} x their largest magnitude")
    lines = [ln for ln in out.splitlines() if ln.split(" ", 1)[0] in samples.names()]
    assert len(lines) == 4
    for ln in lines:
        assert ln.split(None, 1)[1].startswith(("identical", "matches within tolerance (")), ln


@pytest.mark.slow
def test_check_within_tolerance_and_bit_for_bit(tmp_path, capsys):
    """A last-bit change (as between CPUs) passes the check and fails --exact; what was
    regenerated on this machine is identical bit for bit."""
    d = str(tmp_path)
    assert main(["sample", "--regenerate", "--only", "relief", "--dir", d]) == 0
    capsys.readouterr()
    assert main(["sample", "--regenerate", "--check", "--exact", "--only", "relief",
                 "--dir", d]) == 0
    out = capsys.readouterr().out
    assert "comparing bit for bit" in out and "relief         identical" in out
    m = samples.relief_object()
    m.points = np.asarray(m.points) * (1 + 4e-16)  # ~2 ulp: up to 1.5e-14 mm at 38 mm
    samples.write_sample(m, tmp_path / "relief.vtp", overwrite=True)
    assert main(["sample", "--regenerate", "--check", "--only", "relief", "--dir", d]) == 0
    assert "relief         matches within tolerance (points up to 1" in capsys.readouterr().out
    assert main(["sample", "--regenerate", "--check", "--exact", "--only", "relief",
                 "--dir", d]) == 1
    assert "relief         DIFFERENT: points differ by up to 1" in capsys.readouterr().out
    assert main(["sample", "--regenerate", "--exact", "--dir", d]) == 2  # --exact needs --check


def test_check_help_states_the_tolerance(capsys):
    with pytest.raises(SystemExit):
        main(["sample", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    # the help is built without importing the generators: its figures are the constants'
    assert "points within 1e-9 mm" in text and samples.POINT_ATOL == 1e-9
    assert "within 1e-9 x their largest magnitude" in text and samples.ARRAY_RTOL == 1e-9
    assert "bit for bit" in text and "machine that wrote the files" in text
