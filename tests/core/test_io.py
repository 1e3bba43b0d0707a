"""stelaevis.io: round trips of every format, units, atomic writes, validation and cleaning."""

from __future__ import annotations

import json
import os
import struct
import warnings

import numpy as np
import pytest
import pyvista as pv

from stelaevis._core import names, provenance
from stelaevis._core.errors import MeshFileError
from stelaevis.io.files import clean, read, validate, write


# ------------------------------------------------------------------------------ fixtures
def sphere(radius=20.0, res=16) -> pv.PolyData:
    """Closed triangulated UV sphere (manifold, outward)."""
    s = pv.Sphere(radius=radius, theta_resolution=res, phi_resolution=res)
    return pv.PolyData.from_regular_faces(np.asarray(s.points, np.float64), s.regular_faces)


def decorated(mesh: pv.PolyData) -> pv.PolyData:
    m = mesh.copy()
    n = m.n_points
    rng = np.random.default_rng(3)
    m.point_data[names.RGB] = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    m.point_data["confidence"] = rng.random(n).astype(np.float32)
    m.point_data["mask"] = (np.arange(n) % 3 == 0).astype(np.uint8)
    m.point_data["ids"] = np.arange(n, dtype=np.int32) - 5
    m.point_data["vec"] = rng.random((n, 3))
    return m


def quiet_read(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read(path, **kw)


def same_geometry(a: pv.PolyData, b: pv.PolyData, atol=1e-4) -> None:
    assert a.n_points == b.n_points
    assert a.n_cells == b.n_cells
    np.testing.assert_allclose(np.asarray(a.points), np.asarray(b.points), atol=atol)
    np.testing.assert_array_equal(a.regular_faces, b.regular_faces)


# ---------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip_keeps_points_faces_arrays_colours(tmp_path, binary):
    m = decorated(sphere())
    p = tmp_path / "m.ply"
    write(m, p, binary=binary)
    r = read(p)  # files written by stelaevis say mm: no guess, no warning
    same_geometry(m, r, atol=1e-5)
    np.testing.assert_array_equal(r.point_data[names.RGB], m.point_data[names.RGB])
    assert r.point_data[names.RGB].dtype == np.uint8
    np.testing.assert_array_equal(r.point_data["confidence"], m.point_data["confidence"])
    np.testing.assert_array_equal(r.point_data["mask"], m.point_data["mask"])
    assert r.point_data["mask"].dtype == np.uint8
    np.testing.assert_array_equal(r.point_data["ids"], m.point_data["ids"])
    np.testing.assert_allclose(r.point_data["vec"], m.point_data["vec"], rtol=1e-15)
    src = provenance.source(r)
    assert src["file_unit"] == "mm" and src["units_guessed"] is False
    assert src["sha256"] == provenance.sha256_file(p)


def test_ply_header_is_meshlab_style(tmp_path):
    m = decorated(sphere())
    p = tmp_path / "m.ply"
    write(m, p)
    head = p.read_bytes().split(b"end_header")[0].decode()
    assert "format binary_little_endian 1.0" in head
    for line in ("property uchar red", "property uchar green", "property uchar blue",
                 "property float confidence", "property uchar mask", "property int ids",
                 "property list uchar int vertex_indices", "comment stelaevis unit mm"):
        assert line in head


def test_ply_written_is_read_by_open3d_and_vtk(tmp_path):
    """Independent readers (Open3D, VTK's vtkPLYReader) see our geometry and colours."""
    import open3d as o3d

    m = decorated(sphere())
    p = tmp_path / "m.ply"
    write(m, p)
    t = o3d.io.read_triangle_mesh(str(p))
    np.testing.assert_allclose(np.asarray(t.vertices), m.points, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(t.triangles), m.regular_faces)
    np.testing.assert_allclose(np.asarray(t.vertex_colors) * 255, m.point_data[names.RGB],
                               atol=1e-6)
    v = pv.read(p)
    np.testing.assert_array_equal(v.point_data["RGB"], m.point_data[names.RGB])


def test_provenance_history_survives_ply_obj_vtp(tmp_path):
    m = provenance.stamp(sphere(), "test_op", {"radius": 3.0})
    for ext in (".ply", ".obj", ".vtp", ".glb"):
        p = tmp_path / f"h{ext}"
        write(m, p)
        r = read(p)
        hist = provenance.history(r)
        assert hist and hist[-1]["operation"] == "test_op", ext


def test_vtp_keeps_everything(tmp_path):
    m = decorated(sphere())
    m.cell_data["face_id"] = np.arange(m.n_cells, dtype=np.int32)
    m.field_data["note"] = np.array(["hello"])
    p = tmp_path / "m.vtp"
    write(m, p)
    r = read(p)
    same_geometry(m, r, atol=0)
    for k in m.point_data.keys():
        np.testing.assert_array_equal(r.point_data[k], m.point_data[k])
    np.testing.assert_array_equal(r.cell_data["face_id"], m.cell_data["face_id"])
    assert str(r.field_data["note"][0]) == "hello"
    assert provenance.source(r)["units_guessed"] is False


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_gltf_round_trip_in_metres(tmp_path, ext):
    m = decorated(sphere())
    p = tmp_path / f"m{ext}"
    write(m, p)
    if ext == ".glb":
        data = p.read_bytes()
        assert data[:4] == b"glTF" and struct.unpack("<I", data[8:12])[0] == len(data)
        jlen = struct.unpack("<I", data[12:16])[0]
        doc = json.loads(data[20:20 + jlen])
    else:
        doc = json.loads(p.read_text())
    pos = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    np.testing.assert_allclose(pos["max"], m.points.max(axis=0) / 1000, rtol=1e-6)  # mm -> m
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert "COLOR_0" in attrs and "_confidence" in attrs
    sizes = {5121: 1, 5123: 2, 5126: 4}
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    for a in attrs.values():   # glTF: vertex attribute elements aligned to 4 bytes
        acc = doc["accessors"][a]
        view = doc["bufferViews"][acc["bufferView"]]
        elem = sizes[acc["componentType"]] * ncomp[acc["type"]]
        assert view["byteOffset"] % 4 == 0 and view.get("byteStride", elem) % 4 == 0
        assert view["byteLength"] >= acc["count"] * view.get("byteStride", elem)
    r = read(p)  # glTF is metres by specification: not a guess
    src = provenance.source(r)
    assert src["file_unit"] == "m" and src["units_guessed"] is False
    same_geometry(m, r, atol=1e-5)
    np.testing.assert_array_equal(r.point_data[names.RGB], m.point_data[names.RGB])
    np.testing.assert_array_equal(r.point_data["mask"], m.point_data["mask"])
    np.testing.assert_allclose(r.point_data["confidence"], m.point_data["confidence"])


def test_glb_is_read_by_open3d(tmp_path):
    import open3d as o3d

    m = decorated(sphere())
    p = tmp_path / "m.glb"
    write(m, p)
    t = o3d.io.read_triangle_mesh(str(p))
    assert t.has_vertex_colors()
    np.testing.assert_allclose(np.asarray(t.vertices).max(axis=0), m.points.max(axis=0) / 1000,
                               rtol=1e-5)


def test_obj_round_trip_colours_groups(tmp_path):
    m = decorated(sphere())
    m.cell_data["group"] = (np.arange(m.n_cells) * 3 // m.n_cells).astype(np.int32)
    m.field_data["group_names"] = np.array([json.dumps(["top", "middle", "bottom"])])
    p = tmp_path / "m.obj"
    with pytest.warns(UserWarning, match=r"cannot store the arrays \['confidence', 'mask'"):
        write(m, p)
    text = p.read_text()
    assert text.count("\ng ") == 3 and "g middle" in text
    r = read(p)
    same_geometry(m, r, atol=1e-5)
    np.testing.assert_array_equal(r.point_data[names.RGB], m.point_data[names.RGB])
    np.testing.assert_array_equal(r.cell_data["group"], m.cell_data["group"])
    assert json.loads(str(r.field_data["group_names"][0])) == ["top", "middle", "bottom"]


@pytest.mark.parametrize("binary", [True, False])
def test_stl_round_trip_merges_corners(tmp_path, binary):
    m = sphere()
    p = tmp_path / "m.stl"
    write(m, p, binary=binary)
    r = quiet_read(p, units="mm")
    assert r.n_points == m.n_points and r.n_cells == m.n_cells
    rep = validate(r)
    assert rep.watertight and rep.orientation_consistent and rep.n_duplicate_vertices == 0
    assert rep.signed_volume_mm3 == pytest.approx(validate(m).signed_volume_mm3, rel=1e-5)


def test_stl_written_by_vtk_is_read(tmp_path):
    m = sphere()
    for binary in (True, False):
        p = tmp_path / f"vtk{int(binary)}.stl"
        m.save(p, binary=binary)
        r = quiet_read(p, units="mm")
        assert r.n_cells == m.n_cells and validate(r).watertight


def test_off_round_trip_with_colours(tmp_path):
    m = decorated(sphere())
    p = tmp_path / "m.off"
    with pytest.warns(UserWarning, match="OFF cannot store"):
        write(m, p)
    assert p.read_text().startswith("COFF")
    r = quiet_read(p, units="mm")
    same_geometry(m, r, atol=1e-5)
    np.testing.assert_array_equal(r.point_data[names.RGB], m.point_data[names.RGB])


def test_off_with_comments_and_polygons(tmp_path):
    p = tmp_path / "q.off"
    p.write_text("OFF # a comment\n# another\n4 1 0\n0 0 0\n10 0 0\n10 10 0\n0 10 0\n"
                 "4 0 1 2 3\n")
    r = quiet_read(p, units="mm")
    assert r.n_points == 4 and r.n_cells == 2
    assert validate(r).n_boundary_edges == 4


def test_legacy_vtk_and_vtu(tmp_path):
    m = decorated(sphere())
    pv_vtk = tmp_path / "m.vtk"
    m.save(pv_vtk)
    r = quiet_read(pv_vtk, units="mm")
    same_geometry(m, r, atol=0)
    np.testing.assert_array_equal(r.point_data["confidence"], m.point_data["confidence"])
    vtu = tmp_path / "m.vtu"
    m.cast_to_unstructured_grid().save(vtu)
    r = quiet_read(vtu, units="mm")
    assert r.n_points == m.n_points and r.n_cells == m.n_cells
    assert validate(r).watertight


# ----------------------------------------------------------------------------- PLY details
def _ply_ascii(body_header: str, body: str) -> bytes:
    return f"ply\nformat ascii 1.0\n{body_header}end_header\n{body}".encode()


QUAD_V = "0 0 0\n10 0 0\n10 10 0\n0 10 0\n20 0 0\n"


def test_ply_ascii_extra_properties_colours_texcoords(tmp_path):
    head = ("element vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
            "property float confidence\nproperty float intensity\nproperty float red\n"
            "property float green\nproperty float blue\nproperty float u\nproperty float v\n"
            "element face 2\nproperty list uchar int vertex_indices\nproperty uchar quality\n")
    verts = "".join(f"{x} {y} {z} {i / 10} 0.5 1.0 0.5 0.0 {i / 4} {1 - i / 4}\n"
                    for i, (x, y, z) in enumerate(np.fromstring(QUAD_V, sep=" ").reshape(-1, 3)))
    p = tmp_path / "e.ply"
    p.write_bytes(_ply_ascii(head, verts + "4 0 1 2 3 7\n3 1 4 2 9\n"))
    r = quiet_read(p, units="mm")
    assert r.n_cells == 3  # the quad is split in two
    np.testing.assert_allclose(r.point_data["confidence"], np.arange(5) / 10, atol=1e-7)
    np.testing.assert_allclose(r.point_data["intensity"], 0.5)
    np.testing.assert_array_equal(r.point_data[names.RGB][0], [255, 128, 0])
    np.testing.assert_allclose(r.active_texture_coordinates[:, 0], np.arange(5) / 4, atol=1e-7)
    np.testing.assert_array_equal(r.cell_data["quality"], [7, 7, 9])
    np.testing.assert_array_equal(r.regular_faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


def test_ply_binary_big_endian_and_mixed_polygons(tmp_path):
    V = np.fromstring(QUAD_V, sep=" ").reshape(-1, 3)
    head = ("ply\nformat binary_big_endian 1.0\nelement vertex 5\nproperty double x\n"
            "property double y\nproperty double z\nproperty ushort label\n"
            "element face 3\nproperty list uchar uint vertex_indices\nend_header\n").encode()
    vrec = np.zeros(5, dtype=[("p", ">f8", (3,)), ("l", ">u2")])
    vrec["p"], vrec["l"] = V, np.arange(5) + 100
    faces = (struct.pack(">B4I", 4, 0, 1, 2, 3) + struct.pack(">B3I", 3, 1, 4, 2)
             + struct.pack(">B4I", 4, 0, 1, 2, 3))
    p = tmp_path / "be.ply"
    p.write_bytes(head + vrec.tobytes() + faces)
    r = quiet_read(p, units="mm")
    np.testing.assert_array_equal(r.points, V)
    assert r.points.dtype == np.float64
    np.testing.assert_array_equal(r.point_data["label"], np.arange(5) + 100)
    np.testing.assert_array_equal(r.regular_faces,
                                  [[0, 1, 2], [0, 2, 3], [1, 4, 2], [0, 1, 2], [0, 2, 3]])


def test_ply_tristrips_keep_orientation(tmp_path):
    # a 2 x 3 grid strip: 0 1 2 3 4 5 then a second strip after -1
    head = ("element vertex 6\nproperty float x\nproperty float y\nproperty float z\n"
            "element tristrips 1\nproperty list int int vertex_indices\n")
    verts = "0 0 0\n0 10 0\n10 0 0\n10 10 0\n20 0 0\n20 10 0\n"
    p = tmp_path / "s.ply"
    p.write_bytes(_ply_ascii(head, verts + "9 0 1 2 3 4 5 -1 4 5\n"))
    r = quiet_read(p, units="mm")
    assert r.n_cells == 4  # the second strip has two vertices: no triangle
    rep = validate(r)
    assert rep.orientation_consistent and rep.n_boundary_edges == 6
    n = r.compute_normals(cell_normals=True, point_normals=False, auto_orient_normals=False,
                          consistent_normals=False)["Normals"]
    assert np.all(n[:, 2] < 0)  # strip (0, 1, 2) in this layout is clockwise seen from +z


def test_ply_unknown_element_skipped_with_warning(tmp_path):
    head = ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element edge 2\nproperty int vertex1\nproperty int vertex2\n"
            "element face 1\nproperty list uchar int vertex_indices\n"
            "element material 1\nproperty list uchar float stuff\n")
    for fmt in ("ascii", "binary"):
        p = tmp_path / f"x_{fmt}.ply"
        if fmt == "ascii":
            p.write_bytes(_ply_ascii(head, "0 0 0\n1 0 0\n0 1 0\n0 1\n1 2\n3 0 1 2\n2 0.5 0.25\n"))
        else:
            h = f"ply\nformat binary_little_endian 1.0\n{head}end_header\n".encode()
            data = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4").tobytes()
                    + np.array([0, 1, 1, 2], "<i4").tobytes() + struct.pack("<B3i", 3, 0, 1, 2)
                    + struct.pack("<B2f", 2, 0.5, 0.25))
            p.write_bytes(h + data)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = read(p, units="mm")
        text = " ".join(str(w.message) for w in caught)
        assert "skipped PLY element 'edge'" in text and "skipped PLY element 'material'" in text
        np.testing.assert_array_equal(r.regular_faces, [[0, 1, 2]])


def test_ply_large_binary_uses_vectorised_path(tmp_path):
    """A 200 k-vertex binary PLY reads back exactly (guards the structured fast path)."""
    rng = np.random.default_rng(0)
    n, m = 200_000, 400_000
    V = rng.random((n, 3)).astype(np.float32) * 100
    F = rng.integers(0, n, (m, 3))
    mesh = pv.PolyData.from_regular_faces(V, F)
    mesh.point_data["q"] = rng.random(n).astype(np.float32)
    p = tmp_path / "big.ply"
    write(mesh, p)
    r = read(p)
    np.testing.assert_array_equal(r.points, V)
    np.testing.assert_array_equal(r.regular_faces, F)
    np.testing.assert_array_equal(r.point_data["q"], mesh.point_data["q"])


# ----------------------------------------------------------------------------- OBJ details
def test_obj_colours_int_and_float_groups_quads_negative_indices(tmp_path):
    ints = ("# scan\ng part-a\nv 0 0 0 255 0 0\nv 10 0 0 0 255 0\nv 10 10 0 0 0 255\n"
            "v 0 10 0 10 20 30\nf 1 2 3 4\ng part-b\nv 20 0 0 1 2 3\nf -4 -1 -3\n")
    p = tmp_path / "i.obj"
    p.write_text(ints)
    r = quiet_read(p, units="mm")
    np.testing.assert_array_equal(r.point_data[names.RGB][:4],
                                  [[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]])
    np.testing.assert_array_equal(r.regular_faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    np.testing.assert_array_equal(r.cell_data["group"], [0, 0, 1])
    assert json.loads(str(r.field_data["group_names"][0])) == ["part-a", "part-b"]
    floats = "v 0 0 0 1.0 0.5 0.0\nv 1 0 0 0 0 0\nv 0 1 0 0.2 0.2 0.2\nf 1 2 3\n"
    p2 = tmp_path / "f.obj"
    p2.write_text(floats)
    r2 = quiet_read(p2, units="mm")
    np.testing.assert_array_equal(r2.point_data[names.RGB],
                                  [[255, 128, 0], [0, 0, 0], [51, 51, 51]])


def test_obj_comments_crlf_tabs_and_no_final_newline(tmp_path):
    p = tmp_path / "c.obj"
    p.write_bytes(b"# exported\r\nv 0 0 0 # origin\r\nv\t10 0 0\r\n\r\n  v 0 10 0\r\n"
                  b"f 1 2 3 # one face")
    r = read(p, units="mm")
    np.testing.assert_array_equal(r.points, [[0, 0, 0], [10, 0, 0], [0, 10, 0]])
    np.testing.assert_array_equal(r.regular_faces, [[0, 1, 2]])


def test_obj_slashes_texcoords_pentagon(tmp_path):
    text = ("v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0.5 1\nvt 0 1\nvn 0 0 1\n"
            "  f 1/1/1 2/2/1 3/3/1 4/4/1 5/5/1\n")
    p = tmp_path / "t.obj"
    p.write_text(text)
    r = quiet_read(p, units="mm")
    assert r.n_cells == 3
    np.testing.assert_array_equal(r.regular_faces, [[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    np.testing.assert_allclose(r.active_texture_coordinates[3], [0.5, 1.0])
    p2 = tmp_path / "n.obj"
    p2.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n")
    assert quiet_read(p2, units="mm").n_cells == 1


def test_triangulate_false_keeps_polygons(tmp_path):
    p = tmp_path / "q.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    r = read(p, units="mm", triangulate=False)
    assert r.n_cells == 1 and not r.is_all_triangles
    assert validate(r).n_non_triangles == 1


# ----------------------------------------------------------------------------------- units
def test_units_explicit_scale(tmp_path):
    m = sphere(radius=0.5)
    p = tmp_path / "m.obj"
    write(m, p)
    text = p.read_text().replace("# stelaevis unit mm\n", "")  # a foreign file: no unit
    p.write_text(text)
    for unit, s in (("mm", 1.0), ("cm", 10.0), ("m", 1000.0)):
        r = read(p, units=unit)
        np.testing.assert_allclose(r.points, m.points * s, rtol=1e-6)
        src = provenance.source(r)
        assert src["file_unit"] == unit and src["scale_to_mm"] == s
        assert src["units_guessed"] is False
    with pytest.raises(ValueError, match="units"):
        read(p, units="inch")


def test_units_auto_guess_is_announced(tmp_path, capsys):
    small, large = tmp_path / "small.obj", tmp_path / "large.obj"
    for path, r in ((small, 0.3), (large, 300.0)):
        write(sphere(radius=r), path)
        path.write_text(path.read_text().replace("# stelaevis unit mm\n", ""))
    with pytest.warns(UserWarning, match="guessed 'm'"):
        a = read(small, verbose=True)
    assert "unit m (guessed)" in capsys.readouterr().out
    src_pts = sphere(radius=0.3).points
    np.testing.assert_allclose(a.points, src_pts * 1000, rtol=1e-6)
    assert provenance.source(a)["units_guessed"] is True
    assert validate(a).units_guessed
    with pytest.warns(UserWarning, match="guessed 'mm'"):
        b = read(large)
    np.testing.assert_allclose(b.points, sphere(radius=300.0).points, rtol=1e-6)


# ----------------------------------------------------------------------- writing safely
def test_write_refuses_existing_and_the_input_file(tmp_path):
    p = tmp_path / "m.ply"
    write(sphere(), p)
    r = read(p)
    before = p.read_bytes()
    with pytest.raises(MeshFileError, match="read from.*--overwrite"):
        write(r, p)
    other = tmp_path / "other.ply"
    other.write_bytes(b"keep me")
    with pytest.raises(MeshFileError, match="already exists.*--overwrite"):
        write(r, other)
    assert p.read_bytes() == before and other.read_bytes() == b"keep me"
    write(r, other, overwrite=True)
    assert read(other).n_points == r.n_points


def test_failed_write_leaves_no_file_and_no_temp(tmp_path):
    m = sphere()
    bad = np.array([1.0] * (m.n_points - 1) + ["not a number"], dtype=object)
    m.point_data["bad"] = bad
    # pyvista stores object arrays as strings: put the object array back on a PLY write path
    m2 = m.copy()
    target = tmp_path / "out.ply"
    with pytest.raises(MeshFileError, match="cannot be stored"):
        write(m2, target)
    assert os.listdir(tmp_path) == []
    # an existing file survives a failed overwrite untouched
    target.write_bytes(b"old")
    with pytest.raises(MeshFileError):
        write(m2, target, overwrite=True)
    assert os.listdir(tmp_path) == ["out.ply"] and target.read_bytes() == b"old"


def test_write_unknown_extension_and_missing_folder(tmp_path):
    with pytest.raises(MeshFileError, match="cannot write extension"):
        write(sphere(), tmp_path / "m.xyz")
    with pytest.raises(MeshFileError, match="does not exist"):
        write(sphere(), tmp_path / "nope" / "m.ply")


# ------------------------------------------------------------------------------ validation
def test_validate_closed_sphere():
    m = sphere(radius=20.0, res=24)
    r = validate(m)
    assert r.is_clean and r.watertight and r.orientation_consistent
    assert (r.n_boundary_edges, r.n_holes, r.n_non_manifold_edges) == (0, 0, 0)
    assert r.n_components == r.n_vertex_components == 1
    assert r.n_edges == 3 * r.n_faces // 2 and r.n_vertices - r.n_edges + r.n_faces == 2
    assert r.signed_volume_mm3 == pytest.approx(m.volume, rel=1e-9)  # VTK's mass properties
    assert r.diagonal_mm == pytest.approx(np.linalg.norm(r.extent_mm))
    assert "watertight              yes" in str(r)
    assert json.loads(json.dumps(r.to_dict()))["is_clean"] is True


def test_validate_holes_and_boundary():
    m = sphere(res=24)
    F = m.regular_faces
    # remove two faces far apart (one at each pole cap) -> two triangular holes
    c = m.points[F].mean(axis=1)
    far = [int(np.argmax(c[:, 2])), int(np.argmin(c[:, 2]))]
    keep = np.setdiff1d(np.arange(len(F)), far)
    h = pv.PolyData.from_regular_faces(m.points, F[keep])
    r = validate(h)
    assert r.n_boundary_edges == 6 and r.n_holes == 2
    assert not r.watertight and r.signed_volume_mm3 is None
    assert r.orientation_consistent and r.n_unreferenced_vertices == 0


def test_validate_non_manifold_duplicates_degenerate_unreferenced():
    m = sphere()
    V = np.asarray(m.points)
    F = m.regular_faces
    n = len(V)
    a, b = F[0, 0], F[0, 1]
    extra_v = np.vstack([V, [[100.0, 0, 0]], V[:3], [[0, 0, 0], [1, 1, 1], [2, 2, 2]]])
    fin = [a, b, n]                              # third face on edge (a, b): non-manifold
    rep = [F[5, 0], F[5, 0], F[5, 1]]            # repeated index
    line = [n + 4, n + 5, n + 6]                 # collinear points: zero area
    r = validate(pv.PolyData.from_regular_faces(extra_v, np.vstack([F, fin, rep, line])))
    assert r.n_non_manifold_edges == 1
    assert r.n_degenerate_faces == 2
    assert r.n_duplicate_vertices == 3          # V[:3] repeated
    assert r.n_unreferenced_vertices == 3       # the copies of V[:3]
    assert not r.is_clean and not r.watertight and r.needs_cleaning
    fixed = validate(clean(pv.PolyData.from_regular_faces(extra_v, np.vstack([F, fin, rep,
                                                                              line]))))
    # clean repairs the non-manifold edge too (issue 16): the fin is split off the sphere
    assert fixed.n_non_manifold_edges == 0 and fixed.n_non_manifold_vertices == 0
    assert not fixed.needs_cleaning and fixed.is_clean


def test_validate_flipped_face_is_inconsistent():
    m = sphere()
    F = m.regular_faces.copy()
    F[10] = F[10][[0, 2, 1]]
    r = validate(pv.PolyData.from_regular_faces(m.points, F))
    assert not r.orientation_consistent and r.n_inconsistent_edges == 3


def test_validate_components_touching_at_a_vertex():
    a = sphere(radius=10)
    V, F = np.asarray(a.points), a.regular_faces
    p = V[np.argmax(V[:, 0])]
    Vb = 2 * p - V                 # point reflection through p: b touches a at p only
    both = pv.PolyData.from_regular_faces(np.vstack([V, Vb]),
                                          np.vstack([F, F[:, ::-1] + len(V)]))
    r = validate(both)
    # the two copies of p belong to different sheets: merging them would make a non-manifold
    # vertex (issue 16), so they are not a duplicate to clean and the mesh is clean as it is
    assert r.n_components == r.n_vertex_components == 2 and r.n_duplicate_vertices == 0
    assert r.is_clean
    # merged by hand, p is a vertex on two sheets: reported, and clean splits it again
    inv = np.arange(2 * len(V))
    inv[len(V) + int(np.argmin(np.linalg.norm(Vb - p, axis=1)))] = int(np.argmax(V[:, 0]))
    touching = pv.PolyData.from_regular_faces(np.vstack([V, Vb]),
                                              inv[np.vstack([F, F[:, ::-1] + len(V)])])
    r1 = validate(touching)
    assert r1.n_vertex_components == 1 and r1.n_non_manifold_vertices == 1 and not r1.is_clean
    r2 = validate(clean(touching))
    assert r2.n_vertex_components == 2 and r2.n_components == 2 and r2.is_clean
    assert r2.n_non_manifold_edges == 0 and r2.watertight


# ------------------------------------------------------------------------------------- clean
def _flip(F, mask):
    F = F.copy()
    F[mask] = F[mask][:, [0, 2, 1]]
    return F


def test_clean_orients_closed_sphere_outward():
    m = sphere(radius=20.0, res=24)
    rng = np.random.default_rng(0)
    for mask in (rng.random(m.n_cells) < 0.5, np.ones(m.n_cells, bool)):
        bad = pv.PolyData.from_regular_faces(m.points, _flip(m.regular_faces, mask))
        assert not validate(bad).is_clean or mask.all()
        out = clean(bad)
        r = validate(out)
        assert r.orientation_consistent and r.watertight
        assert r.signed_volume_mm3 == pytest.approx(m.volume, rel=1e-9)
        assert provenance.history(out)[-1]["operation"] == "clean"


def _hemisphere(R=20.0, res=32, holes=False):
    s = pv.Sphere(radius=R, theta_resolution=res, phi_resolution=res)
    c = s.cell_centers().points
    keep = c[:, 2] > 0
    if holes:  # two holes in the cap: an open mesh with holes and no base
        keep &= np.linalg.norm(c - [R * 0.5, 0, R * 0.85], axis=1) > 4
        keep &= np.linalg.norm(c - [-R * 0.6, 0, R * 0.75], axis=1) > 3
    F = s.regular_faces[keep]
    return pv.PolyData.from_regular_faces(np.asarray(s.points, np.float64), F).clean()


@pytest.mark.parametrize("holes", [False, True])
def test_clean_orients_open_hemisphere_outward(holes):
    h = _hemisphere(holes=holes)
    rng = np.random.default_rng(1)
    for mask in (rng.random(h.n_cells) < 0.5, np.ones(h.n_cells, bool)):
        bad = pv.PolyData.from_regular_faces(h.points, _flip(h.regular_faces, mask))
        out = clean(bad)
        r = validate(out)
        assert r.orientation_consistent and not r.watertight
        V, F = np.asarray(out.points), out.regular_faces
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        assert np.all(np.einsum("ij,ij->i", n, V[F].mean(axis=1)) > 0)  # away from the centre


def test_clean_merges_soup_and_keeps_arrays_aligned():
    m = sphere()
    V, F = np.asarray(m.points), m.regular_faces
    soup_V = V[F].reshape(-1, 3)                      # STL-like: corners not shared
    soup = pv.PolyData.from_regular_faces(soup_V, np.arange(len(soup_V)).reshape(-1, 3))
    soup.point_data["x"] = soup_V[:, 0].copy()
    soup.cell_data["fid"] = np.arange(len(F))
    extra = np.vstack([soup_V, [[50.0, 50, 50]]])     # plus an unreferenced vertex
    soup2 = pv.PolyData.from_regular_faces(extra, np.vstack([soup.regular_faces,
                                                              [[0, 0, 1]]]))
    soup2.point_data["x"] = extra[:, 0].copy()
    soup2.cell_data["fid"] = np.append(np.arange(len(F)), -1)
    before = validate(soup2)
    assert before.n_duplicate_vertices == len(soup_V) - len(V) and before.n_degenerate_faces == 1
    out = clean(soup2)
    r = validate(out)
    assert r.is_clean and r.watertight and r.n_vertices == len(V)
    np.testing.assert_array_equal(out.point_data["x"], np.asarray(out.points)[:, 0])
    assert sorted(out.cell_data["fid"]) == list(range(len(F)))  # the degenerate face is gone
    hist = provenance.history(out)[-1]["parameters"]
    assert hist["merged_vertices"] == len(soup_V) - len(V) and hist["dropped_vertices"] == 1


def test_clean_steps_can_be_switched_off():
    m = sphere()
    F = _flip(m.regular_faces, np.arange(m.n_cells) == 3)
    bad = pv.PolyData.from_regular_faces(m.points, F)
    assert not validate(clean(bad, orient=False)).orientation_consistent
    assert validate(clean(bad)).orientation_consistent


def test_gltf_node_transform_is_applied(tmp_path):
    m = sphere()
    p = tmp_path / "m.gltf"
    write(m, p)
    doc = json.loads(p.read_text())
    doc["nodes"] = [{"children": [1], "translation": [0.01, 0, 0]},   # +10 mm in metres
                    {"mesh": 0, "scale": [2, 2, 2]}]
    doc["scenes"] = [{"nodes": [0]}]
    p.write_text(json.dumps(doc))
    r = read(p)
    np.testing.assert_allclose(r.points, 2 * m.points + [10.0, 0, 0], atol=1e-4)


def test_obj_texture_coordinates_round_trip(tmp_path):
    m = sphere()
    uv = np.column_stack([np.linspace(0, 1, m.n_points), np.linspace(1, 0, m.n_points)])
    m.active_texture_coordinates = uv.astype(np.float32)
    for ext in (".obj", ".ply", ".vtp", ".glb"):
        p = tmp_path / f"t{ext}"
        write(m, p)
        with warnings.catch_warnings():
            warnings.simplefilter("error")   # nothing is dropped: no warning on write or read
            write(m, tmp_path / f"again{ext}")
            r = read(p)
        assert r.active_texture_coordinates is not None, ext
        assert sum(a.ndim == 2 and a.shape[1] == 2 for a in r.point_data.values()) == 1, ext
        np.testing.assert_allclose(r.active_texture_coordinates, uv, atol=1e-6, err_msg=ext)


def test_accessor_methods(tmp_path):
    m = sphere()
    assert m.stelaevis.validate().watertight
    assert m.stelaevis.clean().n_points == m.n_points
    p = tmp_path / "a.ply"
    m.stelaevis.write(p)
    assert read(p).n_points == m.n_points


def test_ply_binary_randomly_mixed_polygons(tmp_path):
    """Lengths that change every few records take the offset-walking path."""
    rng = np.random.default_rng(5)
    n, m = 500, 3000
    V = (rng.random((n, 3)) * 100).astype("<f4")
    k = rng.integers(3, 7, m)
    conn = rng.integers(0, n, int(k.sum()))
    starts = np.cumsum(k) - k
    body = b"".join(struct.pack("<H", k[i]) + conn[starts[i]:starts[i] + k[i]].astype(
        "<i4").tobytes() + struct.pack("<f", i * 0.5) for i in range(m))
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\n"
            "property float y\nproperty float z\n"
            f"element face {m}\nproperty list ushort int vertex_indices\nproperty float w\n"
            "end_header\n").encode()
    p = tmp_path / "mixed.ply"
    p.write_bytes(head + V.tobytes() + body)
    r = read(p, units="mm", triangulate=False)
    from stelaevis.io._ply import polygons

    sizes, flat = polygons(r)
    np.testing.assert_array_equal(sizes, k)
    np.testing.assert_array_equal(flat, conn)
    np.testing.assert_array_equal(r.cell_data["w"], np.arange(m) * 0.5)
    t = read(p, units="mm")
    assert t.n_cells == int((k - 2).sum())
    np.testing.assert_array_equal(t.cell_data["w"], np.repeat(np.arange(m) * 0.5, k - 2))
    p.write_bytes((head + V.tobytes() + body)[:-7])
    with pytest.raises(MeshFileError, match="truncated"):
        read(p, units="mm")


def test_clean_keeps_a_carved_open_sheet_facing_the_majority_way():
    """A flat open scan has no outside to vote on: the input majority decides, not the rays."""
    k = 41
    x, y = np.meshgrid(np.linspace(0, 40, k), np.linspace(0, 40, k))
    z = -np.clip(2.0 - np.abs(x - 20.0), 0, None)     # a 2 mm deep V-groove along y
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i = np.arange(k - 1)
    a = (i[:, None] * k + i[None, :]).ravel()
    F = np.vstack([np.column_stack([a, a + 1, a + k]), np.column_stack([a + 1, a + k + 1, a + k])])
    up = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])[:, 2] > 0
    F[up] = F[up][:, [0, 2, 1]]                        # all facing -z (a scan seen from below)
    mask = np.random.default_rng(2).random(len(F)) < 0.1
    out = clean(pv.PolyData.from_regular_faces(V, _flip(F, mask)))
    Vo, Fo = np.asarray(out.points), out.regular_faces
    n = np.cross(Vo[Fo[:, 1]] - Vo[Fo[:, 0]], Vo[Fo[:, 2]] - Vo[Fo[:, 0]])
    # the ray vote is a near tie here (|front - back| ~ 0.1 % of the rays) and would pick +z
    assert validate(out).orientation_consistent and np.all(n[:, 2] < 0)


@pytest.mark.parametrize("ext", [".ply", ".obj", ".off", ".vtp"])
def test_polygons_round_trip_untriangulated(tmp_path, ext):
    p = tmp_path / "q.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2 5 3\n")
    q = read(p, units="mm", triangulate=False)
    out = tmp_path / f"out{ext}"
    write(q, out)
    r = read(out, units="mm", triangulate=False)
    from stelaevis.io._ply import polygons

    sizes, conn = polygons(r)
    starts = np.cumsum(sizes) - sizes
    faces = {tuple(conn[a:a + k].tolist()) for a, k in zip(starts, sizes, strict=True)}
    assert faces == {(0, 1, 2, 3), (1, 4, 2)}        # PLY groups faces by size: order may change
    np.testing.assert_array_equal(r.points, q.points)
    assert read(out, units="mm").n_cells == 3
