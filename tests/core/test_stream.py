"""Streaming readers and writers (stelaevis.io.stream): same data and same errors as in-core."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import pyvista as pv

from stelaevis._core.errors import MeshFileError
from stelaevis.io import stream
from stelaevis.io.files import read, write


def _mesh(n=12):
    s = pv.Sphere(radius=10, theta_resolution=n, phi_resolution=n)
    s.point_data["confidence"] = np.linspace(0, 1, s.n_points).astype(np.float32)
    s.point_data["RGB"] = (np.arange(s.n_points * 3) % 256).astype(np.uint8).reshape(-1, 3)
    return s


def _ply_bytes(V, F, *, endian="<", header_extra="", count=3):
    fmt = "binary_little_endian" if endian == "<" else "binary_big_endian"
    h = (f"ply\nformat {fmt} 1.0\n{header_extra}element vertex {len(V)}\n"
         "property float x\nproperty float y\nproperty float z\n"
         f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.zeros(len(F), dtype=[("n", "u1"), ("v", endian + "i4", (count,))])
    rec["n"], rec["v"] = count, F
    return h.encode() + np.asarray(V, endian + "f4").tobytes() + rec.tobytes()


@pytest.fixture
def ply_path(tmp_path):
    p = tmp_path / "m.ply"
    write(_mesh(), p)
    return p


def test_chunks_equal_the_in_core_reader(ply_path):
    ply = stream.PlyFile(ply_path)
    ref = read(ply_path)
    V = np.concatenate([P for _, P in ply.vertex_chunks(17)])
    F = np.concatenate([F for _, F in ply.face_chunks(23)])
    assert np.array_equal(V, np.asarray(ref.points, np.float64))
    assert np.array_equal(F, ref.regular_faces)
    starts = [s for s, _ in ply.vertex_chunks(17)]
    assert starts == list(range(0, ply.n_vertices, 17))
    # memory-mapped gathers and structured blocks
    ids = np.array([3, 0, ply.n_vertices - 1])
    assert np.array_equal(ply.points(ids), V[ids])
    assert np.array_equal(ply.faces([1, 2]), F[[1, 2]])
    recs = next(ply.vertex_chunks(50, fields=["confidence", "red"]))[1]
    assert np.array_equal(recs["confidence"], ref.point_data["confidence"][:50])
    assert np.array_equal(recs["red"], ref.point_data["RGB"][:50, 0])
    assert ply.unit == "mm" and "confidence" in ply.vertex_properties


def test_big_endian(tmp_path):
    s = _mesh(8)
    V, F = np.asarray(s.points), s.regular_faces
    p = tmp_path / "be.ply"
    p.write_bytes(_ply_bytes(V, F, endian=">"))
    ply = stream.PlyFile(p)
    assert np.array_equal(np.concatenate([P for _, P in ply.vertex_chunks(10)]),
                          V.astype(np.float32).astype(np.float64))
    assert np.array_equal(np.concatenate([F for _, F in ply.face_chunks(10)]), F)
    assert np.array_equal(ply.points([2, 1]), V[[2, 1]].astype(np.float32))


def _expect(path, fragment):
    with pytest.raises(MeshFileError) as ei:
        p = stream.PlyFile(path)
        list(p.vertex_chunks())
        list(p.face_chunks())
    msg = str(ei.value)
    assert str(path) in msg and fragment in msg, msg
    assert ei.value.fix, "every error names a fix"
    return msg


def test_errors_name_the_file_the_problem_and_the_fix(tmp_path):
    s = _mesh(8)
    V, F = np.asarray(s.points), s.regular_faces
    good = _ply_bytes(V, F)
    cases = {
        "ascii.ply": (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                      b"property float y\nproperty float z\nend_header\n0 0 0\n", "ASCII"),
        "truncated.ply": (good[:-40], "truncated"),
        "notply.ply": (b"solid x\n" + good, "not a PLY"),
        "index.ply": (_ply_bytes(V, np.where(F == 5, 10_000, F)), "do not exist"),
        "nan.ply": (_ply_bytes(np.where(np.arange(len(V))[:, None] == 3, np.nan, V), F),
                    "NaN"),
        "quads.ply": (_ply_bytes(V, np.zeros((2, 4), int), count=4), "corners"),
        "noz.ply": (good.replace(b"property float z\n", b"property float w\n"), "'z'"),
        "empty.ply": (b"", "empty"),
    }
    for name, (data, frag) in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        _expect(p, frag)
    _expect(tmp_path / "missing.ply", "not found")
    _expect(tmp_path, "directory")


def test_writer_is_atomic_and_checks_counts(tmp_path):
    p = tmp_path / "w.ply"
    props = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("vo", "f8")]
    with pytest.raises(MeshFileError, match="only 2 of 3 vertices"):
        with stream.PlyWriter(p, 3, 1, props) as w:
            w.write_vertices({"x": [0, 1], "y": [0, 0], "z": [0, 0], "vo": [1, 2]})
    assert not p.exists() and not list(tmp_path.iterdir())
    with stream.PlyWriter(p, 3, 1, props) as w:
        w.write_vertices({"x": [0, 1, 0], "y": [0, 0, 1], "z": [0, 0, 0], "vo": [1, 2, 3]})
        w.write_faces([[0, 1, 2]])
    m = read(p)
    assert m.n_points == 3 and np.array_equal(m.point_data["vo"], [1.0, 2.0, 3.0])
    assert m.point_data["vo"].dtype == np.float64
    with pytest.raises(MeshFileError, match="already exists"):
        stream.PlyWriter(p, 3, 1, props)
    with pytest.raises(RuntimeError), stream.PlyWriter(p, 3, 1, props, overwrite=True):
        raise RuntimeError("boom")
    assert read(p).n_points == 3          # the old file is untouched


def test_copy_with_arrays(ply_path, tmp_path):
    ply = stream.PlyFile(ply_path)
    n = ply.n_vertices
    arrays = {"vo": np.linspace(0, 2, n), "grey": (np.arange(n) % 256).astype(np.uint8),
              "RGB": np.full((n, 3), 7, np.uint8), "prominent_dir": np.ones((n, 3))}
    out = stream.copy_with_arrays(ply_path, tmp_path / "o.ply", arrays, chunk=13)
    m, ref = read(out), read(ply_path)
    assert np.array_equal(m.points, ref.points)
    assert np.array_equal(m.regular_faces, ref.regular_faces)
    assert np.array_equal(m.point_data["vo"], arrays["vo"])
    assert np.array_equal(m.point_data["grey"], arrays["grey"])
    assert np.array_equal(m.point_data["RGB"], arrays["RGB"])       # replaced, not doubled
    assert np.array_equal(m.point_data["prominent_dir"], arrays["prominent_dir"])
    assert np.array_equal(m.point_data["confidence"], ref.point_data["confidence"])


def test_stl_streaming_round_trip(ply_path, tmp_path):
    stl = tmp_path / "m.stl"
    stream.ply_to_stl(ply_path, stl)
    f = stream.StlFile(stl)
    T = np.concatenate([t for _, t in f.triangle_chunks(7)])
    ref = read(ply_path)
    assert np.array_equal(T, np.asarray(ref.points, np.float32)[ref.regular_faces])
    back = tmp_path / "back.ply"
    stream.stl_to_ply(stl, back, buckets=3, chunk=11)
    a, b = read(back), read(stl, units="mm")
    assert np.array_equal(a.points, b.points)       # the in-core reader's vertex order
    assert np.array_equal(a.regular_faces, b.regular_faces)


def test_stl_errors(tmp_path):
    p = tmp_path / "t.stl"
    p.write_bytes(b"x" * 80 + struct.pack("<I", 10) + b"\0" * 100)
    with pytest.raises(MeshFileError, match="truncated"):
        stream.StlFile(p)
    p.write_bytes(b"solid x\nfacet normal 0 0 1\nendsolid\n")
    with pytest.raises(MeshFileError, match="ASCII STL"):
        stream.StlFile(p)
