"""STL, OFF, VTK (legacy, VTP, VTU) and glTF/GLB readers and writers.

STL and OFF are parsed with numpy (STL vertices are merged by exact position, since STL stores
every triangle's corners separately). VTK files go through VTK's own readers, after a check of
the file's magic and of the counts it declares against its size, with VTK's error printing
silenced and its error events turned into :class:`MeshFileError`. glTF/GLB are read and written
here (POSITION, COLOR_0, TEXCOORD_0, NORMAL and ``_NAME`` custom attributes; node transforms
applied). glTF lengths are metres by specification: the writer converts mm → m and the reader
reports the unit as metres.
"""

from __future__ import annotations

import base64
import json
import os
import re
import struct

import numpy as np

from stelaevis._core import names, provenance
from stelaevis.io._common import (
    RawMesh,
    blank_comments,
    check_text,
    fail,
    line_prefix,
    line_token_counts,
    observe,
    parse_numbers,
    quiet_vtk,
    ranges,
    select_lines,
    text_lines,
    unique_rows,
    warn,
)

FIX = "the file is truncated or corrupted: export it again"
UNIT_FIELD = names.UNIT   # field data written to VTP: the unit of the coordinates
STL_DTYPE = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


# --------------------------------------------------------------------------------------- STL
def read_stl(path) -> RawMesh:
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        data = fh.read()
    n_bin = struct.unpack("<I", data[80:84])[0] if size >= 84 else None
    expect = None if n_bin is None else 84 + 50 * n_bin
    looks_ascii = data[:1024].lstrip().startswith(b"solid") and b"\x00" not in data[:1024]
    if expect is not None and size == expect:
        tris = _stl_binary(data, n_bin)
    elif looks_ascii:
        tris = _stl_ascii(path, data)
    elif expect is not None and size > expect:
        warn(path, f"binary STL has {size - expect} bytes after its {n_bin} triangles; ignored")
        tris = _stl_binary(data, n_bin)
    elif expect is not None:
        raise fail(path, f"binary STL is truncated: its header declares {n_bin:,} triangles "
                   f"({expect:,} bytes) but the file has {size:,} bytes", FIX)
    else:
        raise fail(path, f"is too short to be an STL file ({size} bytes)", FIX)
    P = tris.reshape(-1, 3)
    rep, inv = unique_rows(P)
    raw = RawMesh(points=P[rep])
    raw.set_triangles(inv.reshape(-1, 3))
    return raw


def _stl_binary(data: bytes, n: int) -> np.ndarray:
    rec = np.frombuffer(data, STL_DTYPE, n, 84)
    return rec["v"].astype(np.float32)


def _stl_ascii(path, data: bytes) -> np.ndarray:
    check_text(path, data, "ASCII STL")
    buf = np.frombuffer(data, dtype=np.uint8)
    s, e = text_lines(buf)
    is_v = line_prefix(buf, s, e, b"vertex")
    nv = int(is_v.sum())
    if nv == 0:
        raise fail(path, "ASCII STL contains no 'vertex' lines (or a binary STL whose size "
                   "does not match its header)", FIX)
    if nv % 3:
        raise fail(path, f"ASCII STL has {nv} vertex lines, not a multiple of 3", FIX)
    block = select_lines(buf, s[is_v], e[is_v], 6)
    counts, _ = line_token_counts(np.frombuffer(block, np.uint8))
    if np.any(counts != 3):
        raise fail(path, "ASCII STL has a 'vertex' line without exactly three numbers", FIX)
    vals = parse_numbers(path, block, 3 * nv, "ASCII STL vertex")
    return vals.reshape(-1, 3, 3)


def write_stl(mesh, tmp: str, *, binary: bool = True) -> None:
    from stelaevis.io._common import fan_triangulate
    from stelaevis.io._ply import polygons

    V = np.asarray(mesh.points, dtype=np.float64)
    tris, _ = fan_triangulate(*polygons(mesh))
    T = V[tris]
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
    if binary:
        rec = np.zeros(len(tris), dtype=STL_DTYPE)
        rec["n"] = n
        rec["v"] = T
        with open(tmp, "wb") as fh:
            fh.write(b"stelaevis binary STL, unit mm".ljust(80, b" "))
            fh.write(struct.pack("<I", len(tris)))
            fh.write(rec.tobytes())
        return
    fmt = ("facet normal %.9g %.9g %.9g\n outer loop\n" + "  vertex %.9g %.9g %.9g\n" * 3
           + " endloop\nendfacet\n")
    with open(tmp, "w", encoding="ascii", newline="\n") as fh:
        fh.write("solid stelaevis\n")
        flat = np.column_stack([n, T.reshape(-1, 9)])
        for a in range(0, len(flat), 1 << 16):
            b = min(a + (1 << 16), len(flat))
            fh.write((fmt * (b - a)) % tuple(flat[a:b].ravel().tolist()))
        fh.write("endsolid stelaevis\n")


# --------------------------------------------------------------------------------------- OFF
def read_off(path) -> RawMesh:
    with open(path, "rb") as fh:
        data = fh.read()
    check_text(path, data, "OFF")
    buf = blank_comments(np.frombuffer(data, dtype=np.uint8))
    s, e = text_lines(buf)
    s, e = s[(buf[s] != 32) | (e > s)], e[(buf[s] != 32) | (e > s)]
    counts, _ = line_token_counts(buf)
    if len(s) == 0:
        raise fail(path, "OFF file has no content", FIX)
    first = bytes(buf[s[0]:e[0]]).split()
    if not first or not first[0].endswith(b"OFF"):
        raise fail(path, "is not an OFF file (the first line is not 'OFF')",
                   "check the file extension")
    kind = first[0][:-3].decode("ascii", "replace").upper()
    if b"BINARY" in first[1:2]:
        raise fail(path, "binary OFF is not supported", "save the mesh as PLY or ASCII OFF")
    rest = select_lines(buf, s[1:], e[1:])
    rb = np.frombuffer(rest, np.uint8)
    counts, _ = line_token_counts(rb)
    lines = np.flatnonzero(counts > 0)
    if len(first) >= 4:
        head_nums = first[1:4]
        body_counts = counts[lines]
    else:
        if len(lines) == 0:
            raise fail(path, "OFF file has no vertex/face counts line", FIX)
        head_nums = None
        body_counts = counts[lines]
    vals = parse_numbers(path, rest, int(counts.sum()), "OFF data", line_offset=1)
    tstart = np.cumsum(body_counts) - body_counts
    li = 0
    if head_nums is None:
        nums = vals[tstart[0]: tstart[0] + body_counts[0]]
        li = 1
    else:
        nums = np.array([float(x) for x in head_nums])
    if len(nums) < 2:
        raise fail(path, "OFF counts line needs the numbers of vertices and faces", FIX)
    nv, nf = int(nums[0]), int(nums[1])
    if nv < 0 or nf < 0 or 6 * nv + 2 * nf > len(data) + 2:
        raise fail(path, f"OFF header declares {nv:,} vertices and {nf:,} faces, far more "
                   f"than a {len(data):,}-byte file can hold", FIX)
    if li + nv + nf > len(body_counts):
        raise fail(path, f"OFF file is truncated: {nv} vertices and {nf} faces declared, "
                   f"{len(body_counts) - li} lines of data found", FIX)
    vl = slice(li, li + nv)
    vc, vs = body_counts[vl], tstart[vl]
    if np.any(vc < 3):
        raise fail(path, "an OFF vertex line has fewer than three numbers", FIX)
    P = np.stack([vals[vs], vals[vs + 1], vals[vs + 2]], axis=1)
    raw = RawMesh(points=P)
    col_at = 3 + (3 if "N" in kind else 0)
    if "C" in kind and np.all(vc >= col_at + 3):
        rgb = np.stack([vals[vs + col_at + j] for j in range(3)], axis=1)
        if rgb.max() <= 1.0:
            rgb = rgb * 255
        raw.point_data[names.RGB] = np.clip(np.round(rgb), 0, 255).astype(np.uint8)
    fl = slice(li + nv, li + nv + nf)
    fc, fs = body_counts[fl], tstart[fl]
    k = vals[fs].astype(np.int64)
    if np.any(k < 0) or np.any(1 + k > fc):
        raise fail(path, "an OFF face line has fewer indices than its vertex count says", FIX)
    conn = vals[ranges(fs + 1, k)]
    if np.any(conn != np.round(conn)):
        raise fail(path, "OFF face indices are not integers", FIX)
    raw.face_sizes = k
    raw.face_conn = conn.astype(np.int64)
    return raw


def write_off(mesh, tmp: str) -> None:
    from stelaevis.io._ply import polygons

    V = np.asarray(mesh.points, dtype=np.float64)
    sizes, conn = polygons(mesh)
    rgb = mesh.point_data[names.RGB] if names.RGB in mesh.point_data.keys() else None
    with open(tmp, "w", encoding="ascii", newline="\n") as fh:
        fh.write(("COFF" if rgb is not None else "OFF") + "\n# stelaevis unit mm\n")
        fh.write(f"{len(V)} {len(sizes)} 0\n")
        if rgb is not None:
            block = np.column_stack([V, np.asarray(rgb)[:, :3], np.full(len(V), 255)])
            fmt = "%.9g %.9g %.9g %d %d %d %d\n"
        else:
            block, fmt = V, "%.9g %.9g %.9g\n"
        fh.write((fmt * len(V)) % tuple(block.ravel().tolist()))
        starts = np.cumsum(sizes) - sizes
        for k in np.unique(sizes):
            sel = np.flatnonzero(sizes == k)
            c = conn[ranges(starts[sel], sizes[sel])].reshape(len(sel), k)
            block = np.column_stack([np.full(len(sel), k), c])
            fh.write((("%d " * k + "%d\n") * len(sel)) % tuple(block.ravel().tolist()))


# --------------------------------------------------------------------------------------- VTK
def _check_vtk_counts(path, head: bytes, size: int, legacy: bool) -> None:
    if legacy:
        binary = b"\nBINARY" in head[:1024]
        per = 12 if binary else 6
        for m in re.finditer(rb"POINTS\s+(\d+)", head):
            n = int(m.group(1))
            if n * per > size:
                raise fail(path, f"VTK header declares {n:,} points, more than a {size:,}-byte "
                           "file can hold", FIX)
        for m in re.finditer(rb"(POLYGONS|TRIANGLE_STRIPS|CELLS|VERTICES|LINES)\s+(\d+)\s+(\d+)",
                             head):
            n = int(m.group(3))
            if n * (4 if binary else 2) > size + 2:
                raise fail(path, f"VTK header declares {n:,} {m.group(1).decode()} entries, more "
                           f"than a {size:,}-byte file can hold", FIX)
        return
    # XML: zlib compresses by at most ~1032:1 and lzma by a few thousand to one on real arrays;
    # a generous bound still catches a small file that claims billions of points
    bound = 100_000 * size
    for key in (b"NumberOfPoints", b"NumberOfCells", b"NumberOfPolys", b"NumberOfStrips",
                b"NumberOfVerts", b"NumberOfLines"):
        for m in re.finditer(key + rb'\s*=\s*"(\d+)"', head):
            n = int(m.group(1))
            if n * 4 > bound:
                raise fail(path, f"VTK file declares {key.decode()}={n:,}, far more than a "
                           f"{size:,}-byte file can hold", FIX)


def read_vtk(path) -> RawMesh:
    import pyvista as pv
    from vtkmodules.vtkIOLegacy import vtkDataSetReader
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLUnstructuredGridReader

    ext = os.path.splitext(path)[1].lower()
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    legacy = ext == ".vtk"
    if legacy:
        if not head.startswith(b"# vtk DataFile"):
            raise fail(path, "is not a legacy VTK file (it does not start with "
                       "'# vtk DataFile')", "check the file extension")
    else:
        start = head.lstrip(b"\xef\xbb\xbf \t\r\n")
        if not (start.startswith(b"<?xml") or start.startswith(b"<VTKFile")):
            raise fail(path, "is not a VTK XML file (it does not start with '<?xml' or "
                       "'<VTKFile')", "check the file extension")
        want = b'type="PolyData"' if ext == ".vtp" else b'type="UnstructuredGrid"'
        if want not in head:
            raise fail(path, f"is not a VTK XML {want.decode()[6:-1]} file",
                       "check the file extension (.vtp PolyData, .vtu UnstructuredGrid)")
    _check_vtk_counts(path, head, size, legacy)
    with quiet_vtk() as messages:
        reader = {".vtk": vtkDataSetReader, ".vtp": vtkXMLPolyDataReader,
                  ".vtu": vtkXMLUnstructuredGridReader}[ext]()
        observe(reader, messages)
        reader.SetFileName(os.fspath(path))
        if legacy:
            reader.ReadAllScalarsOn()
            reader.ReadAllVectorsOn()
            reader.ReadAllFieldsOn()
            reader.ReadAllTCoordsOn()
            reader.ReadAllNormalsOn()
        reader.Update()
        out = reader.GetOutputDataObject(0)
    if messages:
        first = messages[0].strip().splitlines()[-1].strip() if messages[0].strip() else "error"
        raise fail(path, f"VTK could not read it: {first[:200]}", FIX)
    if out is None:
        raise fail(path, "VTK read no data set from it", FIX)
    mesh = pv.wrap(out)
    if not isinstance(mesh, pv.PolyData):
        if hasattr(mesh, "extract_surface") and mesh.n_points:
            with quiet_vtk():
                mesh = mesh.extract_surface()
        else:
            raise fail(path, f"holds a {type(out).__name__}, not a surface mesh",
                       "save the surface as VTP or PLY")
    if mesh.n_points == 0:
        raise fail(path, "VTK read no points from it (empty, truncated or corrupted)", FIX)
    return _polydata_to_raw(path, mesh)


def _polydata_to_raw(path, mesh) -> RawMesh:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    from stelaevis.io._ply import polygons, strips_to_triangles

    raw = RawMesh(points=np.asarray(mesh.points))
    sizes, conn = polygons(mesh)
    strips = mesh.GetStrips()
    if strips is not None and strips.GetNumberOfCells():
        off = vtk_to_numpy(strips.GetOffsetsArray()).astype(np.int64)
        sc = vtk_to_numpy(strips.GetConnectivityArray()).astype(np.int64)
        tris = strips_to_triangles(np.diff(off), sc)
        sizes = np.concatenate([sizes, np.full(len(tris), 3, np.int64)])
        conn = np.concatenate([conn, tris.ravel()])
    raw.face_sizes, raw.face_conn = sizes, conn
    for key in mesh.point_data.keys():
        arr = np.asarray(mesh.point_data[key])
        if arr.dtype.kind in "biuf":
            raw.point_data[key] = arr
    tc_name = mesh.point_data.active_texture_coordinates_name
    if tc_name is not None and tc_name in raw.point_data:
        raw.texture = tc_name
    n_other = mesh.n_verts + mesh.n_lines
    n_polys = mesh.GetPolys().GetNumberOfCells() if mesh.GetPolys() else 0
    if mesh.n_cells and (mesh.n_strips == 0):
        for key in mesh.cell_data.keys():
            arr = np.asarray(mesh.cell_data[key])
            if arr.dtype.kind in "biuf" and len(arr) == mesh.n_cells:
                raw.cell_data[key] = arr[n_other:n_other + n_polys]
    for key in mesh.field_data.keys():
        if key == UNIT_FIELD:
            raw.file_unit = names.read_text(mesh, UNIT_FIELD)
            continue
        if key == provenance.SOURCE_KEY:
            src = provenance.source(mesh)
            if src and src.get("unit") == "mm" and src.get("scale_to_mm") is not None:
                raw.file_unit = "mm"   # written by stelaevis: already in mm
            continue
        try:
            raw.field_data[key] = np.asarray(mesh.field_data[key])
        except (TypeError, ValueError):
            continue
    if provenance.HISTORY_KEY in mesh.field_data.keys():
        raw.file_unit = "mm"
    return raw


def write_vtp(mesh, tmp: str) -> None:
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    out = mesh.copy(deep=False)
    out.field_data[UNIT_FIELD] = np.array(["mm"])
    with quiet_vtk() as messages:
        w = vtkXMLPolyDataWriter()
        observe(w, messages)
        w.SetFileName(tmp)
        w.SetInputData(out)
        w.SetDataModeToBinary()
        w.SetCompressorTypeToZLib()
        ok = w.Write()
    if not ok or messages:
        raise OSError(messages[0] if messages else "the VTK XML writer failed")


# -------------------------------------------------------------------------------------- glTF
GL_TYPES = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
GL_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


class _Gltf:
    def __init__(self, path, doc: dict, buffers: list[bytes]):
        self.path, self.doc, self.buffers = path, doc, buffers

    def accessor(self, i: int) -> np.ndarray:
        path = self.path
        acc = self.doc["accessors"][i]
        if "sparse" in acc:
            raise fail(path, "glTF sparse accessors are not supported", "export without sparse")
        dt = np.dtype("<" + GL_TYPES[acc["componentType"]])
        k = GL_COMPONENTS[acc["type"]]
        count = int(acc["count"])
        if "bufferView" not in acc:
            return np.zeros((count, k), dtype=dt)
        bv = self.doc["bufferViews"][acc["bufferView"]]
        buf = self.buffers[bv["buffer"]]
        start = int(bv.get("byteOffset", 0)) + int(acc.get("byteOffset", 0))
        stride = int(bv.get("byteStride", 0)) or dt.itemsize * k
        need = (count - 1) * stride + dt.itemsize * k if count else 0
        end_view = int(bv.get("byteOffset", 0)) + int(bv["byteLength"])
        if count < 0 or start + need > min(end_view, len(buf)):
            raise fail(path, f"glTF accessor {i} reaches beyond its buffer (truncated file?)",
                       FIX)
        arr = np.ndarray((count, k), dtype=dt, buffer=buf, offset=start, strides=(stride,
                         dt.itemsize)).copy()
        if acc.get("normalized"):
            arr = arr.astype(np.float64) / np.iinfo(dt).max
        return arr


def _load_gltf(path) -> _Gltf:
    with open(path, "rb") as fh:
        data = fh.read()
    buffers: list[bytes] = []
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise fail(path, "GLB file is truncated (no chunks)", FIX)
        version, length = struct.unpack("<II", data[4:12])
        if version != 2:
            raise fail(path, f"glTF version {version} is not supported (only 2.0)",
                       "export as glTF 2.0")
        if length > len(data):
            raise fail(path, f"GLB file is truncated: header says {length:,} bytes, file has "
                       f"{len(data):,}", FIX)
        pos, chunks = 12, []
        while pos + 8 <= length:
            clen, ctype = struct.unpack("<II", data[pos:pos + 8])
            if pos + 8 + clen > length:
                raise fail(path, "GLB chunk runs past the end of the file", FIX)
            chunks.append((ctype, data[pos + 8:pos + 8 + clen]))
            pos += 8 + clen + (-clen % 4 if pos + 8 + clen < length else 0)
        if not chunks or chunks[0][0] != 0x4E4F534A:
            raise fail(path, "GLB file has no JSON chunk", FIX)
        doc = json.loads(chunks[0][1].decode("utf-8"))
        bin_chunk = next((c for t, c in chunks[1:] if t == 0x004E4942), None)
    else:
        if data[:1] != b"{" and not data.lstrip().startswith(b"{"):
            raise fail(path, "is not a glTF file (neither GLB magic 'glTF' nor JSON)",
                       "check the file extension")
        doc = json.loads(data.decode("utf-8"))
        bin_chunk = None
    if not isinstance(doc, dict) or "asset" not in doc:
        raise fail(path, "glTF JSON has no 'asset' (not a glTF file)", FIX)
    packed = [e for e in doc.get("extensionsRequired", [])
              if "draco" in e.lower() or "meshopt" in e.lower() or "quantiz" in e.lower()]
    if packed:
        raise fail(path, f"glTF geometry is compressed ({', '.join(packed)}), which stelaevis "
                   "does not decode", "export the glTF without mesh compression, or as PLY")
    for j, b in enumerate(doc.get("buffers", [])):
        uri = b.get("uri")
        if uri is None:
            if bin_chunk is None:
                raise fail(path, f"glTF buffer {j} has no data", FIX)
            buffers.append(bin_chunk)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            ext_path = os.path.join(os.path.dirname(os.path.abspath(path)), uri)
            if not os.path.isfile(ext_path):
                raise fail(path, f"glTF buffer file {uri!r} is missing",
                           "keep the .bin file next to the .gltf, or use GLB")
            with open(ext_path, "rb") as fh:
                buffers.append(fh.read())
    return _Gltf(path, doc, buffers)


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    M = np.eye(4)
    t = node.get("translation", [0, 0, 0])
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    s = node.get("scale", [1, 1, 1])
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    M[:3, :3] = R * np.asarray(s, dtype=np.float64)
    M[:3, 3] = t
    return M


def read_gltf(path) -> RawMesh:
    g = _load_gltf(path)
    doc = g.doc
    meshes = doc.get("meshes", [])
    if not meshes:
        raise fail(path, "glTF file contains no meshes", "export the geometry as a mesh")
    # (mesh index, world matrix) from the scene graph; all meshes untransformed without one
    inst: list[tuple[int, np.ndarray]] = []
    nodes = doc.get("nodes", [])
    scenes = doc.get("scenes", [])
    if scenes and nodes:
        stack = [(n, np.eye(4)) for n in scenes[doc.get("scene", 0)].get("nodes", [])]
        seen = 0
        while stack and seen < 100000:
            seen += 1
            ni, parent = stack.pop()
            node = nodes[ni]
            M = parent @ _node_matrix(node)
            if "mesh" in node:
                inst.append((node["mesh"], M))
            stack.extend((c, M) for c in node.get("children", []))
    if not inst:
        inst = [(i, np.eye(4)) for i in range(len(meshes))]
    P_parts, F_parts, arrays = [], [], {}
    offset = 0
    for mi, M in inst:
        for prim in meshes[mi].get("primitives", []):
            mode = prim.get("mode", 4)
            attrs = prim.get("attributes", {})
            if mode not in (4, 5, 6) or "POSITION" not in attrs:
                warn(path, f"skipped a glTF primitive of mode {mode} (points or lines)")
                continue
            P = g.accessor(attrs["POSITION"]).astype(np.float64)[:, :3]
            P = P @ M[:3, :3].T + M[:3, 3]
            n = len(P)
            idx = (g.accessor(prim["indices"]).astype(np.int64).ravel() if "indices" in prim
                   else np.arange(n))
            if mode == 4:
                F = idx[: len(idx) // 3 * 3].reshape(-1, 3)
            elif mode == 5:
                from stelaevis.io._ply import strips_to_triangles

                F = strips_to_triangles(np.array([len(idx)]), idx)
            else:
                F = np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
            P_parts.append(P)
            F_parts.append(F + offset)
            for key, ai in attrs.items():
                if key == "POSITION":
                    continue
                a = g.accessor(ai)
                if key.startswith("COLOR_0"):
                    c = a[:, :3].astype(np.float64)
                    c = c * 255.0 if c.dtype.kind == "f" and c.max(initial=0) <= 1.0 else c
                    name, val = names.RGB, np.clip(np.round(c), 0, 255).astype(np.uint8)
                elif key == "TEXCOORD_0":
                    name, val = "TextureCoordinates", np.column_stack(
                        [a[:, 0], 1.0 - a[:, 1]]).astype(np.float32)
                elif key == "NORMAL":
                    name, val = "Normals", (a.astype(np.float64) @ M[:3, :3].T).astype(
                        np.float32)
                elif key.startswith("_"):
                    name, val = key[1:], (a[:, 0] if a.shape[1] == 1 else a)
                else:
                    continue
                arrays.setdefault(name, []).append((offset, val))
            offset += n
    if not P_parts:
        raise fail(path, "glTF file has no triangle primitives",
                   "stelaevis needs a triangle surface")
    raw = RawMesh(points=np.vstack(P_parts), file_unit="m")
    raw.set_triangles(np.vstack(F_parts))
    for name, parts in arrays.items():
        if sum(len(v) for _, v in parts) == offset:
            raw.point_data[name] = np.concatenate([v for _, v in parts])
        else:
            warn(path, f"glTF attribute {name!r} is missing on some primitives; skipped")
    if "TextureCoordinates" in raw.point_data:
        raw.texture = "TextureCoordinates"
    extras = doc.get("asset", {}).get("extras", {})
    if isinstance(extras, dict) and extras.get(provenance.HISTORY_KEY):
        raw.field_data[provenance.HISTORY_KEY] = json.dumps(extras[provenance.HISTORY_KEY])
    return raw


def write_gltf(mesh, tmp: str, *, glb: bool = True) -> None:
    """GlTF 2.0 (one mesh, one triangle primitive), coordinates converted mm → m."""
    from stelaevis._version import __version__
    from stelaevis.io._common import fan_triangulate
    from stelaevis.io._ply import polygons

    V = (np.asarray(mesh.points, dtype=np.float64) * 1e-3).astype(np.float32)
    tris, _ = fan_triangulate(*polygons(mesh))
    blobs: list[bytes] = []
    views, accessors = [], []

    def add(arr: np.ndarray, gltype: str, comp: int, target: int | None = None,
            normalized: bool = False, minmax: bool = False) -> int:
        arr = np.ascontiguousarray(arr)
        offset = sum(len(b) for b in blobs)
        elem = arr.dtype.itemsize * (arr.shape[1] if arr.ndim == 2 else 1)
        stride = None
        if target == 34962 and elem % 4:
            # vertex attribute elements must start on 4-byte boundaries: pad each one
            stride = elem + (-elem % 4)
            padded = np.zeros((len(arr), stride), dtype=np.uint8)
            padded[:, :elem] = arr.reshape(len(arr), -1).view(np.uint8).reshape(len(arr), elem)
            data = padded.tobytes()
        else:
            data = arr.tobytes()
        blobs.append(data + b"\x00" * (-len(data) % 4))
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if stride:
            view["byteStride"] = stride
        if target:
            view["target"] = target
        views.append(view)
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": len(arr),
               "type": gltype}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = arr.min(axis=0).tolist()
            acc["max"] = arr.max(axis=0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    attrs = {"POSITION": add(V, "VEC3", 5126, 34962, minmax=True)}
    pd = mesh.point_data
    n = mesh.n_points
    for key in pd.keys():
        arr = np.asarray(pd[key])
        if len(arr) != n or key == pd.active_texture_coordinates_name:
            continue
        if key == names.RGB and arr.ndim == 2 and arr.shape[1] >= 3:
            from stelaevis.io._ply import _to_uint8

            attrs["COLOR_0"] = add(_to_uint8(arr[:, :3]), "VEC3", 5121, 34962, normalized=True)
        elif key == "Normals" and arr.ndim == 2 and arr.shape[1] == 3:
            nn = arr.astype(np.float64)
            ln = np.linalg.norm(nn, axis=1, keepdims=True)
            nn = np.divide(nn, ln, out=np.tile([0.0, 0.0, 1.0], (n, 1)), where=ln > 0)
            attrs["NORMAL"] = add(nn.astype(np.float32), "VEC3", 5126, 34962)
        elif arr.ndim == 1 or (arr.ndim == 2 and arr.shape[1] <= 4):
            k = 1 if arr.ndim == 1 else arr.shape[1]
            gltype = "SCALAR" if k == 1 else f"VEC{k}"
            comp = {"u1": 5121, "i1": 5120, "u2": 5123, "i2": 5122}.get(arr.dtype.str[1:], 5126)
            val = arr if comp != 5126 else np.asarray(arr, dtype=np.float32)
            safe = re.sub(r"[^A-Za-z0-9_]", "_", key)
            attrs["_" + safe] = add(val, gltype, comp, 34962)
        else:
            warn(tmp, f"point array {key!r} with shape {arr.shape} is not written to glTF")
    tc = mesh.active_texture_coordinates
    if tc is not None:
        tca = np.asarray(tc, dtype=np.float64)
        attrs["TEXCOORD_0"] = add(np.column_stack([tca[:, 0], 1.0 - tca[:, 1]]).astype(
            np.float32), "VEC2", 5126, 34962)
    ind = add(tris.astype(np.uint32).ravel(), "SCALAR", 5125, 34963)
    body = b"".join(blobs)
    extras = {"stelaevis_unit_in_file": "m", "stelaevis_unit_inside": "mm"}
    hist = provenance.history(mesh)
    if hist:
        extras[provenance.HISTORY_KEY] = hist
    doc = {
        "asset": {"version": "2.0", "generator": f"stelaevis {__version__}", "extras": extras},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attrs, "indices": ind, "mode": 4}]}],
        "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(body)}],
    }
    if not glb:
        doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                    + base64.b64encode(body).decode("ascii"))
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, default=provenance._json_default)
        return
    js = json.dumps(doc, separators=(",", ":"), default=provenance._json_default).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(body)
    with open(tmp, "wb") as fh:
        fh.write(struct.pack("<4sII", b"glTF", 2, total))
        fh.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
        fh.write(struct.pack("<II", len(body), 0x004E4942) + body)
