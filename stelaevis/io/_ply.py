"""PLY reader and writer (ASCII, binary little and big endian), numpy-vectorised.

Reading keeps every vertex property: ``x y z`` become the points, ``nx ny nz`` the ``Normals``
array, ``red green blue`` (also ``r g b``, ``diffuse_red ...``) the uint8 (N, 3) ``RGB`` array,
``u v`` / ``s t`` / ``texture_u texture_v`` the texture coordinates, properties named
``name_0 .. name_k`` one (N, k+1) array, and anything else (``confidence``, ``intensity``...) a
point array of its own name. Faces come from ``face`` (lists ``vertex_indices`` or
``vertex_index``; other scalar face properties become cell arrays) and ``tristrips`` (strips
separated by -1). Other elements are skipped with a warning.

Binary elements are read with ``np.frombuffer`` on a structured dtype; list elements whose lists
all have the same length (triangle meshes) take the same path, mixed lengths are walked in runs
of equal length. ASCII is parsed in one ``np.fromstring`` call plus vectorised per-line token
counts. Every count in the header is checked against the bytes left in the file before anything
is allocated.
"""

from __future__ import annotations

import json
import os
import re
from array import array

import numpy as np

from stelaevis._core import names, provenance
from stelaevis.io._common import (
    RawMesh,
    check_text,
    fail,
    line_token_counts,
    parse_numbers,
    ranges,
    warn,
)

TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
WRITE_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int",
               "u4": "uint", "f4": "float", "f8": "double"}
MAX_HEADER = 1 << 20
COLOUR_NAMES = [("red", "green", "blue"), ("r", "g", "b"),
                ("diffuse_red", "diffuse_green", "diffuse_blue")]
UV_NAMES = [("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")]
NORMALS = "Normals"
TCOORDS = "TextureCoordinates"
FIX_CORRUPT = "the file is truncated or corrupted: export it again from the scanning software"


class _Prop:
    __slots__ = ("name", "dtype", "count_dtype")

    def __init__(self, name: str, dtype: str, count_dtype: str | None = None):
        self.name, self.dtype, self.count_dtype = name, dtype, count_dtype

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


class _Element:
    def __init__(self, name: str, count: int):
        self.name, self.count, self.props = name, count, []

    @property
    def has_lists(self) -> bool:
        return any(p.is_list for p in self.props)


# ----------------------------------------------------------------------------------- header
def _read_header(path, fh):
    head = fh.read(MAX_HEADER)
    if not head.startswith(b"ply"):
        raise fail(path, "is not a PLY file (it does not start with 'ply')",
                   "check the file extension, or export the mesh again as PLY")
    m = re.search(rb"end_header[ \t]*(\r\n|\n|\r)", head)
    if m is None:
        raise fail(path, "PLY header has no 'end_header' line (truncated or not a PLY file)",
                   FIX_CORRUPT)
    text = head[: m.start()].decode("latin-1")
    data_start = m.end()
    fmt = None
    elements: list[_Element] = []
    comments: list[str] = []
    for lineno, raw in enumerate(text.splitlines()[1:], start=2):
        tok = raw.split()
        if not tok:
            continue
        key = tok[0]
        try:
            if key == "format":
                fmt = tok[1]
                if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                    raise ValueError(f"unknown PLY format {fmt!r}")
            elif key in ("comment", "obj_info"):
                comments.append(raw.split(None, 1)[1] if len(tok) > 1 else "")
            elif key == "element":
                count = int(tok[2])
                if count < 0:
                    raise ValueError("negative element count")
                elements.append(_Element(tok[1], count))
            elif key == "property":
                if not elements:
                    raise ValueError("property before any element")
                if tok[1] == "list":
                    elements[-1].props.append(_Prop(tok[4], TYPES[tok[3]], TYPES[tok[2]]))
                else:
                    elements[-1].props.append(_Prop(tok[2], TYPES[tok[1]]))
            else:
                raise ValueError(f"unknown header keyword {key!r}")
        except (IndexError, KeyError, ValueError) as exc:
            detail = f"unknown type {exc}" if isinstance(exc, KeyError) else str(exc) or "bad"
            raise fail(path, f"PLY header line {lineno} {raw.strip()!r} is invalid ({detail})",
                       FIX_CORRUPT) from None
    if fmt is None:
        raise fail(path, "PLY header has no 'format' line", FIX_CORRUPT)
    return fmt, elements, comments, data_start


def _min_bytes(el: _Element, binary: bool) -> int:
    """Fewest bytes one record of ``el`` can take (lists of length 0)."""
    if binary:
        return sum(np.dtype(p.count_dtype if p.is_list else p.dtype).itemsize for p in el.props)
    return 2 * len(el.props)  # one digit and one separator per value


# ----------------------------------------------------------------------------------- binary
def _scalar_dtype(el: _Element, endian: str, list_lengths=None) -> np.dtype:
    fields = []
    for i, p in enumerate(el.props):
        if p.is_list:
            fields.append((f"__n{i}", endian + p.count_dtype))
            k = int(list_lengths[i])
            fields.append((f"__l{i}", endian + p.dtype, (k,)) if k else (f"__l{i}", "V0"))
        else:
            fields.append((f"__s{i}", endian + p.dtype))
    return np.dtype(fields)


def _first_lengths(el: _Element, endian: str, buf: memoryview, pos: int, path) -> list[int]:
    lengths = [0] * len(el.props)
    for i, p in enumerate(el.props):
        if p.is_list:
            cs = np.dtype(p.count_dtype).itemsize
            if pos + cs > len(buf):
                raise _truncated(path, el)
            k = int(np.frombuffer(buf, endian + p.count_dtype, 1, pos)[0])
            if k < 0:
                raise fail(path, f"PLY element '{el.name}' has a negative list length", FIX_CORRUPT)
            lengths[i] = k
            pos += cs + k * np.dtype(p.dtype).itemsize
        else:
            pos += np.dtype(p.dtype).itemsize
    return lengths


def _truncated(path, el: _Element):
    return fail(path, f"PLY file is truncated: it ends inside the data of element "
                f"'{el.name}' ({el.count:,} records declared)", FIX_CORRUPT)


def _read_binary_element(path, el: _Element, endian: str, buf: memoryview, pos: int):
    """Return ({prop index: array or (lengths, flat items)}, new position)."""
    if not el.has_lists:
        dt = _scalar_dtype(el, endian)
        need = el.count * dt.itemsize
        if pos + need > len(buf):
            raise _truncated(path, el)
        rec = np.frombuffer(buf, dt, el.count, pos)
        return {i: _native(rec[f"__s{i}"]) for i in range(len(el.props))}, pos + need
    # runs of records whose lists have the same lengths, read as one structured block each
    cols: dict[int, list] = {i: [] for i in range(len(el.props))}
    done, window = 0, 1 << 14
    while done < el.count:
        lengths = _first_lengths(el, endian, buf, pos, path)
        dt = _scalar_dtype(el, endian, lengths)
        avail = min(el.count - done, window, (len(buf) - pos) // dt.itemsize)
        if avail <= 0:
            raise _truncated(path, el)
        rec = np.frombuffer(buf, dt, avail, pos)
        same = np.ones(avail, dtype=bool)
        for i, p in enumerate(el.props):
            if p.is_list:
                same &= rec[f"__n{i}"] == lengths[i]
        run = avail if same.all() else int(np.argmin(same))
        rec = rec[:run]
        for i, p in enumerate(el.props):
            if p.is_list:
                k = lengths[i]
                items = rec[f"__l{i}"].reshape(-1) if k else np.empty(0, endian + p.dtype)
                cols[i].append((np.full(run, k, dtype=np.int64), items))
            else:
                cols[i].append(rec[f"__s{i}"])
        done += run
        pos += run * dt.itemsize
        window = min(window * 2, 1 << 22) if run == avail else 64
        if run < 64 and done < el.count:
            # lengths change often (mixed polygons): walk the record offsets instead
            rest, pos = _walk(path, el, endian, buf, pos, el.count - done)
            for i, part in rest.items():
                cols[i].append(part)
            done = el.count
    out = {}
    for i, p in enumerate(el.props):
        if p.is_list:
            out[i] = (np.concatenate([c[0] for c in cols[i]]),
                      _native(np.concatenate([c[1] for c in cols[i]])))
        else:
            out[i] = _native(np.concatenate(cols[i]))
    return out, pos


def _walk(path, el: _Element, endian: str, buf: memoryview, pos: int, n: int):
    """Read ``n`` records with varying list lengths.

    One light Python step per record finds the record offsets (only the list counts are decoded),
    then every property is gathered from the bytes with vectorised fancy indexing.
    """
    layout = []
    for p in el.props:
        if p.is_list:
            cdt = np.dtype(endian + p.count_dtype)
            layout.append((True, cdt.itemsize, np.dtype(p.dtype).itemsize,
                           "little" if endian == "<" else "big", cdt.kind == "i"))
        else:
            layout.append((False, np.dtype(p.dtype).itemsize, 0, "", False))
    raw = bytes(buf[pos:])
    size = len(raw)
    starts = array("q")
    counts = [array("q") for _ in layout]
    o = 0
    frombytes = int.from_bytes
    for _ in range(n):
        starts.append(o)
        for j, (is_list, a, b, order, signed) in enumerate(layout):
            if is_list:
                if o + a > size:
                    raise _truncated(path, el)
                k = frombytes(raw[o:o + a], order, signed=signed)
                if k < 0:
                    raise fail(path, f"PLY element '{el.name}' has a negative list length",
                               FIX_CORRUPT)
                counts[j].append(k)
                o += a + k * b
            else:
                o += a
        if o > size:
            raise _truncated(path, el)
    data = np.frombuffer(raw, dtype=np.uint8)
    off = np.frombuffer(starts, dtype=np.int64).copy()
    out = {}
    for j, (p, (is_list, a, b, _, _)) in enumerate(zip(el.props, layout, strict=True)):
        if is_list:
            k = np.frombuffer(counts[j], dtype=np.int64)
            idx = ranges(off + a, k * b)
            items = data[idx].view(endian + p.dtype) if b else np.empty(0, endian + p.dtype)
            out[j] = (k.copy(), items)
            off = off + a + k * b
        else:
            idx = (off[:, None] + np.arange(a)).ravel()
            out[j] = data[idx].view(endian + p.dtype)
            off = off + a
    return out, pos + o


def _native(a: np.ndarray) -> np.ndarray:
    """Copy into native byte order (VTK and most numpy code assume it)."""
    return np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("="))


# ------------------------------------------------------------------------------------ ascii
class _AsciiBody:
    def __init__(self, path, data: bytes, header_lines: int):
        buf = np.frombuffer(data, dtype=np.uint8)
        counts, _ = line_token_counts(buf)
        self.lineno = np.flatnonzero(counts > 0) + header_lines + 1
        self.counts = counts[counts > 0]
        self.tstart = np.cumsum(self.counts) - self.counts
        self.values = parse_numbers(path, data, int(self.counts.sum()), "PLY data",
                                    line_offset=header_lines)
        self.line = 0
        self.path = path

    def element(self, el: _Element):
        n = el.count
        if self.line + n > len(self.counts):
            raise fail(self.path, f"PLY file is truncated: element '{el.name}' needs {n} lines "
                       f"but only {len(self.counts) - self.line} are left", FIX_CORRUPT)
        L = slice(self.line, self.line + n)
        self.line += n
        counts, start = self.counts[L], self.tstart[L]
        if not el.has_lists:
            k = len(el.props)
            bad = np.flatnonzero(counts != k)
            if len(bad):
                i = bad[0]
                raise fail(self.path, f"PLY line {self.lineno[L][i]} has {counts[i]} values, "
                           f"element '{el.name}' expects {k}", FIX_CORRUPT)
            s0 = int(start[0]) if n else 0
            block = self.values[s0: s0 + n * k].reshape(n, k)
            return {i: block[:, i].astype(p.dtype) for i, p in enumerate(el.props)}
        p = start.copy()
        end = start + counts
        out = {}
        for i, prop in enumerate(el.props):
            if np.any(p >= end):
                break
            if prop.is_list:
                lengths = self.values[p]
                if np.any(lengths < 0) or np.any(lengths != np.round(lengths)):
                    raise fail(self.path, f"PLY element '{el.name}' has an invalid list length",
                               FIX_CORRUPT)
                lengths = lengths.astype(np.int64)
                if np.any(p + 1 + lengths > end):
                    break
                out[i] = (lengths, self.values[ranges(p + 1, lengths)])
                p = p + 1 + lengths
            else:
                out[i] = self.values[p].astype(prop.dtype)
                p = p + 1
        bad = np.flatnonzero(p != end)
        if len(bad) or len(out) != len(el.props):
            i = bad[0] if len(bad) else 0
            raise fail(self.path, f"PLY line {self.lineno[L][i]} does not match the header's "
                       f"description of element '{el.name}'", FIX_CORRUPT)
        return out


# ----------------------------------------------------------------------------------- reader
def read_ply(path) -> RawMesh:
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        fmt, elements, comments, data_start = _read_header(path, fh)
        left = size - data_start
        binary = fmt != "ascii"
        need = sum(el.count * _min_bytes(el, binary) for el in elements)
        if need > left + 1:
            big = max(elements, key=lambda e: e.count * _min_bytes(e, binary))
            raise fail(path, f"PLY header declares {big.count:,} '{big.name}' records, which "
                       f"need at least {need:,} bytes, but only {left:,} bytes follow the header",
                       "the file is truncated or its header is wrong: export it again")
        fh.seek(data_start)
        data = fh.read()
    parsed = {}
    if binary:
        endian = "<" if fmt == "binary_little_endian" else ">"
        buf = memoryview(data)
        pos = 0
        for el in elements:
            parsed[el.name], pos = _read_binary_element(path, el, endian, buf, pos)
    else:
        with open(path, "rb") as fh:
            header_lines = fh.read(data_start).count(b"\n")
        check_text(path, data, "ASCII PLY")
        fast = _ascii_fast(data, elements)
        if fast is not None:
            parsed = fast
        else:  # irregular layout, or an error to locate: the line-by-line parser says where
            body = _AsciiBody(path, data, header_lines)
            for el in elements:
                parsed[el.name] = body.element(el)
    return _to_raw(path, elements, parsed, comments)


def _ascii_fast(data: bytes, elements) -> dict | None:
    """Parse an ASCII body as one stream of numbers when every element has a fixed layout.

    Parse an ASCII body as one stream of numbers when every element has a fixed layout
    (the lists of each element all as long as in its first record: triangle meshes). None when
    that does not hold, or when any token is not a number.
    """
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            vals = np.fromstring(data, dtype=np.float64, sep=" ")
    except (ValueError, DeprecationWarning):
        return None
    pos = 0
    out = {}
    for el in elements:
        n = el.count
        if n == 0:
            out[el.name] = {i: ((np.empty(0, np.int64), np.empty(0)) if p.is_list else
                                np.empty(0, p.dtype)) for i, p in enumerate(el.props)}
            continue
        offs, lengths, rec = [], [], 0
        for p in el.props:
            offs.append(rec)
            if p.is_list:
                if pos + rec >= len(vals):
                    return None
                k = vals[pos + rec]
                if k < 0 or k != int(k):
                    return None
                lengths.append(int(k))
                rec += 1 + int(k)
            else:
                lengths.append(0)
                rec += 1
        if pos + n * rec > len(vals):
            return None
        block = vals[pos: pos + n * rec].reshape(n, rec)
        cols = {}
        for i, p in enumerate(el.props):
            o = offs[i]
            if p.is_list:
                if not np.all(block[:, o] == lengths[i]):
                    return None
                items = block[:, o + 1: o + 1 + lengths[i]].reshape(-1)
                cols[i] = (np.full(n, lengths[i], dtype=np.int64), items)
            else:
                cols[i] = block[:, o].astype(p.dtype)
        out[el.name] = cols
        pos += n * rec
    return out if pos == len(vals) else None


def _to_raw(path, elements, parsed, comments) -> RawMesh:
    by_name = {el.name: el for el in elements}
    if "vertex" not in by_name:
        raise fail(path, "PLY file has no 'vertex' element", "export the mesh again as PLY")
    vel = by_name["vertex"]
    vcols = {p.name: parsed["vertex"][i] for i, p in enumerate(vel.props) if not p.is_list}
    for key in ("x", "y", "z"):
        if key not in vcols:
            raise fail(path, f"PLY vertex element has no '{key}' property",
                       "export the mesh again as PLY with vertex positions")
    xyz = [vcols.pop(k) for k in ("x", "y", "z")]
    dtype = np.float64 if any(c.dtype.itemsize > 4 for c in xyz) else np.float32
    raw = RawMesh(points=np.column_stack(xyz).astype(dtype))
    raw.point_data.update(_vertex_arrays(vcols))
    if TCOORDS in raw.point_data:
        raw.texture = TCOORDS
    skipped_lists = [p.name for p in vel.props if p.is_list]
    if skipped_lists:
        warn(path, f"skipped list properties {skipped_lists} of the vertex element")
    sizes_parts, conn_parts, cell_parts = [], [], []
    for el in elements:
        if el.name == "vertex":
            continue
        if el.name in ("face", "tristrips"):
            lists = [(i, p) for i, p in enumerate(el.props) if p.is_list]
            pick = [i for i, p in lists if p.name in ("vertex_indices", "vertex_index")]
            if not pick and len(lists) == 1:
                pick = [lists[0][0]]
            if not pick:
                warn(path, f"skipped element '{el.name}': it has no vertex_indices list")
                continue
            lengths, items = parsed[el.name][pick[0]]
            if items.dtype.kind == "f" and np.any(items != np.round(items)):
                raise fail(path, f"PLY {el.name} indices are not integers", FIX_CORRUPT)
            items = items.astype(np.int64)
            others = [p.name for i, p in lists if i != pick[0]]
            if others:
                warn(path, f"skipped per-face list properties {others} (e.g. per-corner "
                     "texture coordinates) of element '{el.name}'")
            if el.name == "tristrips":
                tris = strips_to_triangles(lengths, items)
                sizes_parts.append(np.full(len(tris), 3, dtype=np.int64))
                conn_parts.append(tris.ravel())
                cell_parts.append(None)
            else:
                sizes_parts.append(np.asarray(lengths, dtype=np.int64))
                conn_parts.append(items)
                fcols = {p.name: parsed[el.name][i] for i, p in enumerate(el.props)
                         if not p.is_list}
                cell_parts.append(_vertex_arrays(fcols) if fcols else None)
        else:
            warn(path, f"skipped PLY element '{el.name}' ({el.count} records): stelaevis reads "
                 "'vertex', 'face' and 'tristrips'")
    if sizes_parts:
        raw.face_sizes = np.concatenate(sizes_parts)
        raw.face_conn = np.concatenate(conn_parts)
        if len(cell_parts) == 1 and cell_parts[0]:
            raw.cell_data.update(cell_parts[0])
    for c in comments:
        if c.startswith("stelaevis unit "):
            raw.file_unit = c.split()[2]
        elif c.startswith(provenance.HISTORY_KEY + " "):
            raw.field_data[provenance.HISTORY_KEY] = c.split(" ", 1)[1]
    return raw


def _vertex_arrays(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Turn per-property columns into named point arrays (see the module docstring)."""
    cols = dict(cols)
    out: dict[str, np.ndarray] = {}
    if all(k in cols for k in ("nx", "ny", "nz")):
        out[NORMALS] = np.column_stack([cols.pop(k) for k in ("nx", "ny", "nz")]).astype(
            np.float32)
    for trio in COLOUR_NAMES:
        if all(k in cols for k in trio):
            out[names.RGB] = _to_uint8(np.column_stack([cols.pop(k) for k in trio]))
            break
    for pair in UV_NAMES:
        if all(k in cols for k in pair):
            out[TCOORDS] = np.column_stack([cols.pop(k) for k in pair]).astype(np.float32)
            break
    groups: dict[str, dict[int, np.ndarray]] = {}
    for key in list(cols):
        m = re.fullmatch(r"(.+)_(\d+)", key)
        if m:
            groups.setdefault(m.group(1), {})[int(m.group(2))] = cols[key]
    for base, parts in groups.items():
        if len(parts) > 1 and sorted(parts) == list(range(len(parts))) and base not in cols:
            out[base] = np.column_stack([parts[i] for i in range(len(parts))])
            for i in range(len(parts)):
                cols.pop(f"{base}_{i}")
    for key, col in cols.items():
        out[key] = np.ascontiguousarray(col)
    return out


def _to_uint8(c: np.ndarray) -> np.ndarray:
    if c.dtype == np.uint8:
        return np.ascontiguousarray(c)
    c = c.astype(np.float64)
    if c.dtype.kind == "f" and len(c) and np.nanmax(c) <= 1.0:
        c = c * 255.0
    return np.clip(np.round(np.nan_to_num(c)), 0, 255).astype(np.uint8)


def strips_to_triangles(lengths: np.ndarray, items: np.ndarray) -> np.ndarray:
    """Triangles of triangle strips (records may hold several strips separated by -1).

    Triangle i of a strip is (s_i, s_i+1, s_i+2) with every second one reversed, so all keep
    the strip's orientation; triangles with a repeated index (strip stitching) are dropped.
    """
    ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    s = np.insert(np.asarray(items, dtype=np.int64), ends, -1)
    if len(s) < 3:
        return np.empty((0, 3), dtype=np.int64)
    i = np.arange(len(s) - 2)
    ok = (s[i] >= 0) & (s[i + 1] >= 0) & (s[i + 2] >= 0)
    sep = np.where(s < 0, np.arange(len(s)), -1)
    strip_start = np.maximum.accumulate(sep) + 1
    odd = ((i - strip_start[i]) % 2).astype(bool)
    a = np.where(odd, s[i + 1], s[i])
    b = np.where(odd, s[i], s[i + 1])
    tris = np.stack([a, b, s[i + 2]], axis=1)[ok]
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return tris[keep]


# ----------------------------------------------------------------------------------- writer
def _columns(arrays: dict, n: int, skip=()) -> list[tuple[str, str, object]]:
    """(property name, PLY dtype code, column) for every array; columns may be lazy."""
    cols: list[tuple[str, str, object]] = []
    for key, arr in arrays.items():
        if key in skip:
            continue
        arr = np.asarray(arr)
        if len(arr) != n:
            continue
        safe = re.sub(r"\s+", "_", key)
        if key == names.RGB and arr.ndim == 2 and arr.shape[1] in (3, 4):
            rgb = _to_uint8(arr[:, :3]) if arr.dtype != np.uint8 else arr
            for j, c in enumerate(("red", "green", "blue")):
                cols.append((c, "u1", rgb[:, j]))
            if arr.shape[1] == 4:
                cols.append(("alpha", "u1", _to_uint8(arr[:, 3:4])[:, 0]))
            continue
        if key == NORMALS and arr.ndim == 2 and arr.shape[1] == 3:
            for j, c in enumerate(("nx", "ny", "nz")):
                cols.append((c, "f4", arr[:, j]))
            continue
        if key == TCOORDS and arr.ndim == 2 and arr.shape[1] == 2:
            cols.append(("texture_u", "f4", arr[:, 0]))
            cols.append(("texture_v", "f4", arr[:, 1]))
            continue
        code = _ply_code(arr)
        if arr.ndim == 1:
            cols.append((safe, code, arr))
        else:
            flat = arr.reshape(n, -1)
            for j in range(flat.shape[1]):
                cols.append((f"{safe}_{j}", code, flat[:, j]))
    return cols


def _ply_code(arr: np.ndarray) -> str:
    k = arr.dtype.kind
    if k == "b":
        return "u1"
    if k in "iu":
        if arr.dtype.itemsize <= 4:
            return arr.dtype.str[1:]
        if arr.size == 0 or (arr.min() >= -(2**31) and arr.max() < 2**31):
            return "i4"
        return "f8"
    if k == "f":
        return "f8" if arr.dtype.itemsize > 4 else "f4"
    return "f8"  # anything else is written as double if its values convert (checked on write)


def write_ply(mesh, tmp: str, *, binary: bool = True, chunk: int = 1 << 20) -> None:
    """Write ``mesh`` (triangles or polygons) as PLY into ``tmp``."""
    from stelaevis._version import __version__

    V = np.asarray(mesh.points)
    n = len(V)
    pcode = "f8" if V.dtype == np.float64 else "f4"
    tc_name = mesh.point_data.active_texture_coordinates_name
    point_data = {(TCOORDS if k == tc_name else k): mesh.point_data[k]
                  for k in mesh.point_data.keys()}
    vcols = [("x", pcode, V[:, 0]), ("y", pcode, V[:, 1]), ("z", pcode, V[:, 2])]
    vcols += _columns(point_data, n, skip=("x", "y", "z"))
    sizes, conn = polygons(mesh)
    cell_data = {k: mesh.cell_data[k] for k in mesh.cell_data.keys()}
    m = len(sizes)
    fcols = _columns(cell_data, m) if mesh.n_cells == m else []
    comments = [f"generated by stelaevis {__version__}", "stelaevis unit mm"]
    hist = provenance.history(mesh)
    if hist:
        comments.append(provenance.HISTORY_KEY + " " + json.dumps(hist, separators=(",", ":")))
    fmt = "binary_little_endian" if binary else "ascii"
    head = ["ply", f"format {fmt} 1.0"] + [f"comment {c}" for c in comments]
    head.append(f"element vertex {n}")
    head += [f"property {WRITE_NAMES[c]} {name}" for name, c, _ in vcols]
    head.append(f"element face {m}")
    head.append("property list uchar int vertex_indices")
    head += [f"property {WRITE_NAMES[c]} {name}" for name, c, _ in fcols]
    head.append("end_header")
    with open(tmp, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii", "replace"))
        _write_rows(fh, vcols, n, binary, chunk)
        starts = np.cumsum(sizes) - sizes
        # faces grouped by polygon size (all triangles for stelaevis meshes: one group)
        for k in np.unique(sizes):
            idx = np.flatnonzero(sizes == k)
            corners = conn[ranges(starts[idx], sizes[idx])].reshape(len(idx), k)
            cols = [("__n", "u1", np.full(len(idx), k))]
            cols += [(f"__v{j}", "i4", corners[:, j]) for j in range(k)]
            cols += [(name, c, np.asarray(col)[idx]) for name, c, col in fcols]
            _write_rows(fh, cols, len(idx), binary, chunk)


def _write_rows(fh, cols, n: int, binary: bool, chunk: int) -> None:
    if binary:
        dt = np.dtype([(f"f{j}", "<" + c) for j, (_, c, _) in enumerate(cols)])
        for s in range(0, n, chunk):
            e = min(s + chunk, n)
            rec = np.empty(e - s, dtype=dt)
            for j, (_, c, col) in enumerate(cols):
                rec[f"f{j}"] = np.asarray(col[s:e], dtype=np.dtype(c))
            fh.write(rec.tobytes())
        return
    spec = {"f4": "%.9g", "f8": "%.17g"}
    fmt = " ".join(spec.get(c, "%d") for _, c, _ in cols) + "\n"
    for s in range(0, n, chunk // 8):
        e = min(s + chunk // 8, n)
        block = np.column_stack([np.asarray(col[s:e], dtype=np.float64) for _, _, col in cols])
        fh.write(((fmt * (e - s)) % tuple(block.ravel().tolist())).encode("ascii"))


def polygons(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Polygon sizes and flat connectivity of a PolyData's faces (vectorised)."""
    faces = mesh.GetPolys()
    if faces is None or faces.GetNumberOfCells() == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    from vtkmodules.util.numpy_support import vtk_to_numpy

    offsets = vtk_to_numpy(faces.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(faces.GetConnectivityArray()).astype(np.int64)
    return np.diff(offsets), conn
