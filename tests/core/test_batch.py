"""Batch engine: local processes and a real Dask cluster run the same jobs; resume; failures."""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv

from stelaevis._core import provenance
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.batch import load_pipeline, run_batch
from stelaevis.io.files import read, write

PIPE = [{"op": "ambient_occlusion", "method": "vo", "radius": 3.0, "samples": 8}]


def _scans(tmp_path, n=3):
    files = []
    for i in range(n):
        m = pv.Sphere(radius=10 + i, theta_resolution=24, phi_resolution=24).triangulate()
        p = tmp_path / f"scan{i}.ply"
        write(m, p)
        files.append(p)
    return files


def test_pipeline_validation():
    assert load_pipeline('[{"op": "clean"}]') == [{"op": "clean"}]
    with pytest.raises(InvalidParameterError, match="unknown op"):
        load_pipeline([{"op": "nope"}])
    with pytest.raises(InvalidParameterError, match="valid JSON"):
        load_pipeline("[{op: clean}")
    with pytest.raises(InvalidParameterError, match="non-empty"):
        load_pipeline([])


def test_local_batch_outputs_manifest_and_resume(tmp_path):
    files = _scans(tmp_path)
    out = tmp_path / "out"
    res = run_batch(files, PIPE, out, units="mm", workers=1)
    assert [r.status for r in res] == ["done"] * 3
    for f, r in zip(files, res):
        mesh = read(r.outputs[0], units="mm")
        assert "vo" in mesh.point_data
        # a closed convex sphere: VO > 1 everywhere (more free than solid volume)
        assert np.median(mesh["vo"]) > 1.0
        man = json.loads((out / f.stem / "manifest.json").read_text())
        assert man["input_sha256"] == provenance.sha256_file(f)
        assert man["pipeline"] == PIPE
        assert man["provenance"]["history"][-1]["operation"]
    again = run_batch(files, PIPE, out, units="mm", workers=1)
    assert [r.status for r in again] == ["skipped"] * 3
    summary = json.loads((out / "batch_summary.json").read_text())
    assert len(summary["jobs"]) == 3


def test_one_bad_file_does_not_stop_the_batch(tmp_path):
    files = _scans(tmp_path, 2)
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\n")
    res = run_batch([files[0], bad, files[1]], PIPE, tmp_path / "out", units="mm", workers=1)
    assert [r.status for r in res] == ["done", "failed", "done"]
    assert "bad.ply" in res[1].error


@pytest.mark.slow
def test_process_pool_matches_serial(tmp_path):
    files = _scans(tmp_path, 2)
    a = run_batch(files, PIPE, tmp_path / "a", units="mm", workers=1)
    b = run_batch(files, PIPE, tmp_path / "b", units="mm", workers=2)
    for ra, rb in zip(a, b):
        va = read(ra.outputs[0], units="mm")["vo"]
        vb = read(rb.outputs[0], units="mm")["vo"]
        # same machine, same seed, another process: bit for bit (determinism, not a
        # cross-machine claim)
        assert np.array_equal(va, vb)


@pytest.mark.slow
def test_dask_engine_on_a_local_cluster(tmp_path):
    import dask.distributed  # noqa: F401  (a dependency of the product: fail, not skip)

    files = _scans(tmp_path, 2)
    serial = run_batch(files, PIPE, tmp_path / "s", units="mm", workers=1)
    res = run_batch(files, PIPE, tmp_path / "d", units="mm", engine="dask", workers=1)
    assert [r.status for r in res] == ["done", "done"]
    for rs, rd in zip(serial, res):
        assert np.array_equal(read(rs.outputs[0], units="mm")["vo"],
                              read(rd.outputs[0], units="mm")["vo"])


def test_progress_callback_cancels(tmp_path):
    files = _scans(tmp_path, 3)
    calls = []

    def cb(fraction, message):
        calls.append(fraction)
        return fraction < 0.3

    with pytest.raises(Cancelled):
        run_batch(files, PIPE, tmp_path / "out", units="mm", workers=1, progress=cb)
    assert max(calls) < 0.7  # stopped after the first job


def test_cli_batch(tmp_path, capsys):
    from stelaevis.cli import main

    files = _scans(tmp_path, 1)
    rc = main(["batch", str(files[0]), "-o", str(tmp_path / "o"), "--method", "vo",
               "--radius", "3", "--samples", "8", "--units", "mm", "--workers", "1",
               "--no-progress"])
    assert rc == 0
    assert '"done": 1' in capsys.readouterr().out
    rc = main(["batch", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "o"),
               "--method", "vo"])
    assert rc == 2
