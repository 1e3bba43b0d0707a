"""``stelaevis info`` and ``stelaevis clean`` on generated meshes and on the real scans."""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv

from stelaevis.cli import main
from stelaevis.io.files import read, validate, write


def _sphere_file(tmp_path, name="s.ply", radius=20.0, flip_half=False):
    s = pv.Sphere(radius=radius, theta_resolution=16, phi_resolution=16)
    F = s.regular_faces.copy()
    if flip_half:
        m = np.random.default_rng(0).random(len(F)) < 0.5
        F[m] = F[m][:, [0, 2, 1]]
    p = tmp_path / name
    write(pv.PolyData.from_regular_faces(np.asarray(s.points, np.float64), F), p)
    return p


def test_info_text_report(tmp_path, capsys):
    p = _sphere_file(tmp_path)
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    for key in ("vertices", "faces", "size", "mean edge length", "boundary edges", "holes",
                "non-manifold edges", "components", "degenerate faces", "duplicate vertices",
                "unreferenced vertices", "watertight              yes",
                "orientation consistent  yes", "signed volume", "file unit"):
        assert key in out, key


def test_info_json_units_and_a_bad_file_does_not_stop_the_others(tmp_path, capsys):
    good = _sphere_file(tmp_path)
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"not a ply")
    rc = main(["info", "--json", "--units", "m", str(bad), str(good)])
    cap = capsys.readouterr()
    assert rc == 2
    data = json.loads(cap.out)
    assert data[0]["path"] == str(bad) and "not a PLY file" in data[0]["error"]
    rep = data[1]
    assert rep["file_unit"] == "m" and rep["scale_to_mm"] == 1000.0
    assert rep["units_guessed"] is False
    assert rep["diagonal_mm"] == pytest.approx(validate(read(good)).diagonal_mm * 1000)
    assert cap.err.strip().splitlines() == [f"stelaevis: error: {bad}: is not a PLY file (it "
                                            "does not start with 'ply') (check the file "
                                            "extension, or export the mesh again as PLY)"]


def test_info_reports_the_units_guess(tmp_path, capsys):
    p = tmp_path / "small.obj"
    p.write_text("v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\nf 1 2 3\n")
    assert main(["info", str(p)]) == 0
    cap = capsys.readouterr()
    assert "m (guessed from the size), ×1000 to mm" in cap.out
    assert "note:" in cap.err and "guessed 'm'" in cap.err


def test_clean_command_prints_before_after_and_writes(tmp_path, capsys):
    p = _sphere_file(tmp_path, flip_half=True)
    out = tmp_path / "clean.ply"
    assert main(["clean", str(p), "-o", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "before" in text and "after" in text and "inconsistent edges" in text
    r = validate(read(out))
    assert r.orientation_consistent and r.signed_volume_mm3 > 0
    # refuses to overwrite without --overwrite
    assert main(["clean", str(p), "-o", str(out), "--no-progress"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["clean", str(p), "-o", str(out), "--overwrite", "--no-progress"]) == 0


# ------------------------------------------------------------------------------ real scans
BIRDBATH = "birdbath_carved_birds_nikolov_sfm.vtp"
BUNNY = "bunny_stanford_zipper_ascii_holes.ply"
FLASK = "flask_0976_geomagic_holes_vcolor.obj"


def test_info_on_the_real_scans(shared_data, capsys):
    files = sorted(p for p in shared_data.iterdir() if p.suffix in (".vtp", ".ply", ".obj"))
    assert {p.name for p in files} >= {BIRDBATH, BUNNY, FLASK}
    assert main(["info", "--json", *map(str, files)]) == 0
    reports = {r["path"].rsplit("/", 1)[-1]: r for r in json.loads(capsys.readouterr().out)}
    b = reports[BIRDBATH]  # figures from ../shared/data/README.md
    assert b["n_vertices"] == 18796 and b["n_boundary_edges"] == 3333
    assert b["n_components"] == 97
    assert b["n_non_manifold_edges"] > 0 and b["n_degenerate_faces"] > 0
    assert b["n_duplicate_vertices"] > 0
    u = reports[BUNNY]
    assert u["n_unreferenced_vertices"] == 1113 and u["n_vertices"] == 35947
    assert {"confidence", "intensity"} <= set(u["point_arrays"])
    assert u["n_holes"] > 0 and u["file_unit"] == "m" and u["units_guessed"] is True
    f = reports[FLASK]
    assert f["n_components"] == 3 and f["n_non_manifold_edges"] == 1
    assert "RGB" in f["point_arrays"] and "group" in f["cell_arrays"] and f["n_holes"] > 0
    assert f["file_unit"] == "mm"


@pytest.mark.slow
def test_real_scans_read_clean_and_round_trip(shared_data, tmp_path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flask = read(shared_data / FLASK)
        bunny = read(shared_data / BUNNY)
        bird = read(shared_data / BIRDBATH)
    assert flask.point_data["RGB"].dtype == np.uint8 and flask.point_data["RGB"].max() > 0
    c = validate(_clean(bird))
    assert c.n_degenerate_faces == 0 and c.n_duplicate_vertices == 0
    assert c.n_unreferenced_vertices == 0 and c.orientation_consistent
    assert validate(_clean(bunny)).n_unreferenced_vertices == 0
    p = tmp_path / "bunny.ply"
    write(bunny, p)
    back = read(p)
    np.testing.assert_allclose(back.points, bunny.points, rtol=1e-6)
    np.testing.assert_array_equal(back.point_data["confidence"], bunny.point_data["confidence"])


def _clean(mesh):
    from stelaevis.io.files import clean

    return clean(mesh)
