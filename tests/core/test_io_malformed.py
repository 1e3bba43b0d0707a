"""A corpus of malformed mesh files, generated here: one clear MeshFileError each, never a crash.

Every case is read in-process (MeshFileError naming the file and the problem) and, all together,
through the command line in a subprocess with a timeout (exit status 2, one line per file, no
traceback, no VTK noise, no hang, no segfault).
"""

from __future__ import annotations

import ctypes
import os
import struct
import subprocess
import sys

import numpy as np
import pytest
import pyvista as pv

from stelaevis._core.errors import MeshFileError
from stelaevis.io.files import read, write


def _mesh():
    s = pv.Sphere(radius=10, theta_resolution=12, phi_resolution=8)
    return np.asarray(s.points, np.float64), np.asarray(s.regular_faces, np.int64)


def _ply_binary(V, F, n_declared=None) -> bytes:
    h = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n_declared or len(V)}\n"
         "property float x\nproperty float y\nproperty float z\n"
         f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    rec = np.zeros(len(F), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    rec["n"], rec["v"] = 3, F
    return h + V.astype("<f4").tobytes() + rec.tobytes()


def _ply_ascii(V, F) -> bytes:
    s = (f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
         f"property float z\nelement face {len(F)}\nproperty list uchar int vertex_indices\n"
         "end_header\n")
    s += "".join(f"{a} {b} {c}\n" for a, b, c in V)
    s += "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    return s.encode()


def _stl_binary(V, F) -> bytes:
    rec = np.zeros(len(F), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[F]
    return b"x" * 80 + struct.pack("<I", len(F)) + rec.tobytes()


def _obj(V, F) -> bytes:
    return ("".join(f"v {a} {b} {c}\n" for a, b, c in V)
            + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)).encode()


# name -> (bytes or a builder marker, expected fragment of the message)
def build_corpus(d) -> dict[str, tuple[str, str]]:
    V, F = _mesh()
    garbage = np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes()
    cases: dict[str, tuple[str, str]] = {}

    def add(name, data, expect):
        p = os.path.join(d, name)
        with open(p, "wb") as fh:
            fh.write(data)
        cases[name] = (p, expect)

    for ext in (".ply", ".obj", ".stl", ".vtp", ".glb"):
        add("empty" + ext, b"", "empty")
    good = _ply_binary(V, F)
    add("truncated.ply", good[: len(good) * 2 // 3], "truncated")
    add("truncated_header.ply", good[:60], "end_header")
    st = _stl_binary(V, F)
    add("truncated.stl", st[: len(st) // 2], "truncated")
    add("wrong_magic.ply", b"hello" + good[3:], "not a PLY file")
    add("unknown.abc", _obj(V, F), "supported formats")
    add("points.xyz", b"1 2 3\n4 5 6\n", "point-cloud")
    Vn = V.copy()
    Vn[5, 1] = np.nan
    add("nan.ply", _ply_ascii(Vn, F), "NaN or infinite")
    Vi = V.copy()
    Vi[3, 0] = np.inf
    add("inf.obj", _obj(Vi, F), "NaN or infinite")
    add("inf_binary.ply", _ply_binary(Vi, F), "NaN or infinite")
    Fo = F.copy()
    Fo[2, 1] = len(V) + 7
    add("index_out_of_range.ply", _ply_binary(V, Fo), "do not exist")
    add("index_out_of_range.obj", _obj(V, Fo), "do not exist")
    add("index_out_of_range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n".encode(),
        "do not exist")
    Fn = F.copy()
    Fn[0, 0] = -5
    add("negative_index.ply", _ply_binary(V, Fn), "do not exist")
    add("huge_count.ply", _ply_binary(V, F, n_declared=2_000_000_000), "2,000,000,000")
    add("huge_count_ascii.ply", _ply_ascii(V, F).replace(
        f"element vertex {len(V)}".encode(), b"element vertex 4000000000", 1), "4,000,000,000")
    add("huge_count.off", b"OFF\n900000000 900000000 0\n0 0 0\n", "900,000,000")
    add("huge_count.vtp", b'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1">'
        b'<PolyData><Piece NumberOfPoints="3000000000" NumberOfPolys="1"></Piece></PolyData>'
        b"</VTKFile>\n", "3,000,000,000")
    add("huge_count.vtk", b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\n"
        b"POINTS 2000000000 float\n0 0 0\n", "2,000,000,000")
    add("huge_count.stl", b"x" * 80 + struct.pack("<I", 4_000_000_000) + b"\0" * 100,
        "truncated")
    os.makedirs(os.path.join(d, "folder.ply"))
    cases["folder.ply"] = (os.path.join(d, "folder.ply"), "directory")
    cases["missing.ply"] = (os.path.join(d, "missing.ply"), "not found")
    os.mkfifo(os.path.join(d, "pipe.ply"))   # opening it would block: must be refused first
    cases["pipe.ply"] = (os.path.join(d, "pipe.ply"), "not a regular file")
    os.symlink("loop.ply", os.path.join(d, "loop.ply"))
    cases["loop.ply"] = (os.path.join(d, "loop.ply"), "cannot be opened")
    add("deep.gltf", b"[" * 100000 + b"]" * 100000, "")
    for ext in (".ply", ".stl", ".obj", ".off", ".vtp", ".vtk", ".vtu", ".glb", ".gltf"):
        add("garbage" + ext, garbage, "")
    add("faceless.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n", "no faces")
    add("faceless.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces")
    add("bad_token.ply", _ply_ascii(V, F).replace(b"\n3 ", b"\n3 x", 1), "not a number")
    add("bad_header.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty quad x\n"
        b"end_header\n", "header line")
    a, b, c = F[0]
    short = _ply_ascii(V, F).replace(f"\n3 {a} {b} {c}\n".encode(), f"\n3 {a} {b}\n".encode())
    assert short != _ply_ascii(V, F)
    add("short_face_line.ply", short, "does not match the header")
    s = pv.Sphere()
    tmp = os.path.join(d, "full.vtp")
    s.save(tmp)
    with open(tmp, "rb") as fh:
        data = fh.read()
    os.remove(tmp)
    add("truncated.vtp", data[: len(data) // 2], "")
    tmp = os.path.join(d, "full.glb")
    write(s, tmp)
    with open(tmp, "rb") as fh:
        data = fh.read()
    os.remove(tmp)
    add("truncated.glb", data[: len(data) // 2], "truncated")
    add("bad_json.gltf", b'{"asset": {"version": "2.0"}, "meshes": [ }', "glTF")
    add("no_mesh.gltf", b'{"asset": {"version": "2.0"}}', "no meshes")
    add("draco.gltf", b'{"asset": {"version": "2.0"}, "extensionsRequired": '
        b'["KHR_draco_mesh_compression"], "meshes": [{"primitives": [{"attributes": '
        b'{"POSITION": 0}}]}], "accessors": [{"componentType": 5126, "count": 3, '
        b'"type": "VEC3"}]}', "compressed")
    add("obj_bad_number.obj", b"# c\n\nv 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n",
        "'zero' on line 4 is not a number")
    add("stl_ascii_broken.stl", b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
        b"vertex 1 0\nendloop\nendfacet\nendsolid\n", "")
    return cases


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("malformed")
    return build_corpus(str(d))




def _names():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        return sorted(build_corpus(d))


@pytest.mark.parametrize("name", _names())
def test_malformed_file_gives_one_clear_error(corpus, name):
    path, expect = corpus[name]
    with pytest.raises(MeshFileError) as info:
        read(path)
    msg = str(info.value)
    assert msg.startswith(path + ": ")
    assert info.value.path == path and info.value.problem
    assert expect.lower() in msg.lower()
    assert "\n" not in msg


@pytest.mark.slow
def test_command_line_on_the_whole_corpus(corpus):
    """All cases through ``stelaevis info`` in one subprocess, with a timeout."""
    paths = [p for p, _ in corpus.values()]
    r = subprocess.run([sys.executable, "-m", "stelaevis", "info", *paths],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr
    assert len(lines) == len(paths), r.stderr[-3000:]   # exactly one line per file
    for line, path in zip(lines, paths, strict=True):
        assert line.startswith(f"stelaevis: error: {path}: "), line


def _drop_file_permission_override():
    """Child of a root process: lose CAP_DAC_OVERRIDE / CAP_DAC_READ_SEARCH (real EACCES)."""
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


@pytest.mark.slow
def test_no_permission(tmp_path):
    V, F = _mesh()
    p = tmp_path / "locked.ply"
    p.write_bytes(_ply_binary(V, F))
    p.chmod(0)
    code = ("import sys\nfrom stelaevis.io.files import read\nfrom stelaevis._core.errors import "
            "MeshFileError\ntry:\n    read(sys.argv[1])\nexcept MeshFileError as e:\n"
            "    print(e)\n    sys.exit(3)\n")
    if os.geteuid() != 0:
        with pytest.raises(MeshFileError, match="permission denied"):
            read(p)
        return
    # root reads anything: run the reader in a child without the capabilities that allow it
    try:
        r = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True,
                           text=True, timeout=60, preexec_fn=_drop_file_permission_override)
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"running as root and cannot drop CAP_DAC_OVERRIDE here ({exc})")
    if r.returncode != 3 and "PermissionError" not in r.stderr and "Permission" not in r.stdout:
        pytest.skip("running as root and the capability drop had no effect here")
    assert r.returncode == 3, r.stderr
    assert str(p) in r.stdout and "permission denied" in r.stdout
    cli = subprocess.run([sys.executable, "-m", "stelaevis", "info", str(p)],
                         capture_output=True, text=True, timeout=60,
                         preexec_fn=_drop_file_permission_override)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr
    assert cli.stderr.strip().splitlines() == [
        f"stelaevis: error: {p}: permission denied: the file cannot be read (ask the file's "
        "owner for read access, or copy it somewhere readable)"]


@pytest.mark.filterwarnings("ignore::UserWarning")  # dropped arrays, unit guesses, skips
def test_random_corruption_never_escapes_as_another_error(tmp_path):
    """Seeded mutations (truncation, overwritten, deleted and inserted bytes) of valid files
    of every format: each read either succeeds or raises MeshFileError, nothing else."""
    m = pv.Sphere(theta_resolution=8, phi_resolution=6)
    m.point_data["RGB"] = np.random.default_rng(0).integers(0, 256, (m.n_points, 3)).astype(
        np.uint8)
    m.point_data["c"] = np.arange(m.n_points, dtype=np.float32)
    sources = {}
    for name, kw in (("b.ply", {}), ("a.ply", {"binary": False}), ("m.obj", {}),
                     ("b.stl", {}), ("a.stl", {"binary": False}), ("m.off", {}),
                     ("m.vtp", {}), ("m.glb", {}), ("m.gltf", {})):
        write(m, tmp_path / name, **kw)
        sources[name] = (tmp_path / name).read_bytes()
    m.save(tmp_path / "m.vtk")
    sources["m.vtk"] = (tmp_path / "m.vtk").read_bytes()
    rng = np.random.default_rng(11)
    outcomes = {"read": 0, "refused": 0}
    for it in range(240):
        name = list(sources)[it % len(sources)]
        data = bytearray(sources[name])
        kind, at = it % 4, int(rng.integers(0, len(data)))
        if kind == 0:
            data = data[:at]
        elif kind == 1:
            for pos in rng.integers(0, len(data), 8):
                data[pos] = int(rng.integers(0, 256))
        elif kind == 2:
            del data[at:at + int(rng.integers(1, 40))]
        else:
            data[at:at] = rng.integers(0, 256, int(rng.integers(1, 30))).astype(np.uint8).tobytes()
        p = tmp_path / f"fuzz{it}_{name}"
        p.write_bytes(bytes(data))
        try:
            read(p, units="mm")
            outcomes["read"] += 1
        except MeshFileError as exc:
            assert str(exc).startswith(str(p))
            outcomes["refused"] += 1
        p.unlink()
    assert outcomes["refused"] > 100 and outcomes["read"] > 10   # both paths exercised
