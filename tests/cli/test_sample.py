"""``stelaevis sample``: write one sample, list, regenerate and check a sample folder."""

from __future__ import annotations

import numpy as np
import pyvista as pv

from stelaevis import samples
from stelaevis.cli import main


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
    assert main(["sample", "--regenerate", "--check"]) == 0
    assert capsys.readouterr().out.count("identical") == 4
