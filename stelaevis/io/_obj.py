"""Wavefront OBJ reader and writer, numpy-vectorised over the file's bytes.

Read: ``v x y z [w]`` and ``v x y z r g b [a]`` (colours as floats 0..1, or as integers 0..255
when any value exceeds 1: the GigaMesh/Geomagic convention) → points and uint8 ``RGB``;
``f`` with ``i``, ``i/t``, ``i//n``, ``i/t/n`` corners and negative (relative) indices → polygons;
``g`` groups → an int32 cell array ``group`` (names in field data ``group_names``); ``vt`` →
per-vertex texture coordinates when every vertex uses one texture coordinate. ``vn``, ``l``,
``o``, ``s``, ``usemtl``, ``mtllib`` are ignored.

Lines are classified by their first bytes with numpy; numbers are parsed in one
``np.fromstring`` call per kind, so there is no Python loop per vertex.
"""

from __future__ import annotations

import json

import numpy as np

from stelaevis._core import names, provenance
from stelaevis._core.errors import MeshFileError
from stelaevis.io._common import (
    WS,
    RawMesh,
    blank_comments,
    check_text,
    fail,
    interval_mask,
    line_prefix,
    line_token_counts,
    parse_numbers,
    ranges,
    select_lines,
    text_lines,
    warn,
)

GROUP = names.GROUP
GROUP_NAMES = names.GROUP_NAMES
FIX = "the file is corrupted or not an OBJ file: export it again"


def _table(path, data: bytes, what: str, first_line: np.ndarray):
    """Numbers of selected lines; ``first_line`` maps block lines to file line numbers."""
    buf = np.frombuffer(data, dtype=np.uint8)
    counts, _ = line_token_counts(buf)
    vals = parse_numbers(path, data, int(counts.sum()), f"OBJ {what}", line_map=first_line)
    return vals, counts


def read_obj(path) -> RawMesh:
    with open(path, "rb") as fh:
        data = fh.read()
    check_text(path, data, "OBJ")
    buf = blank_comments(np.frombuffer(data, dtype=np.uint8))
    s, ends = text_lines(buf)
    is_v = line_prefix(buf, s, ends, b"v")
    is_vt = line_prefix(buf, s, ends, b"vt")
    is_f = line_prefix(buf, s, ends, b"f")
    is_g = line_prefix(buf, s, ends, b"g")
    lineno = np.searchsorted(np.flatnonzero(buf == 10), s) + 1   # 1-based file line numbers
    if not is_v.any():
        raise fail(path, "contains no vertices ('v' lines): not an OBJ mesh", FIX)
    # ---- vertices
    vdata = select_lines(buf, s[is_v], ends[is_v], 1)
    vals, counts = _table(path, vdata, "vertex", lineno[is_v])
    n = int(is_v.sum())
    k = counts
    if np.any(k < 3):
        bad = np.flatnonzero(k < 3)[0]
        raise fail(path, f"OBJ line {lineno[is_v][bad]}: a vertex needs x y z", FIX)
    off = np.cumsum(k) - k
    P = np.stack([vals[off], vals[off + 1], vals[off + 2]], axis=1)
    raw = RawMesh(points=P)
    has_rgb = k >= 6
    if has_rgb.any():
        if not has_rgb.all():
            warn(path, f"{int((~has_rgb).sum()):,} vertices have no colour; they get black")
        rgb = np.zeros((n, 3))
        ii = np.flatnonzero(has_rgb)
        rgb[ii] = np.stack([vals[off[ii] + 3], vals[off[ii] + 4], vals[off[ii] + 5]], axis=1)
        if rgb.max() <= 1.0:
            rgb = rgb * 255.0
        raw.point_data[names.RGB] = np.clip(np.round(rgb), 0, 255).astype(np.uint8)
    # ---- faces: drop everything from a '/' to the next blank, leaving vertex indices only
    nv_before = np.cumsum(is_v) - is_v  # vertices defined before each line (relative indices)
    if is_f.any():
        fdata = np.frombuffer(select_lines(buf, s[is_f], ends[is_f], 1), dtype=np.uint8)
        tcorner = _corner_texcoords(path, fdata) if is_vt.any() else None
        fclean = fdata[~_after_slash(fdata, 0)].tobytes()
        fvals, fcounts = _table(path, fclean, "face", lineno[is_f])
        if np.any(fvals != np.round(fvals)):
            raise fail(path, "OBJ face indices are not integers", FIX)
        conn = fvals.astype(np.int64)
        rel = np.repeat(nv_before[is_f], fcounts)
        conn = np.where(conn < 0, rel + conn, conn - 1)
        bad0 = fvals == 0
        if bad0.any():
            raise fail(path, "OBJ face index 0 (OBJ indices start at 1)", FIX)
        raw.face_sizes = fcounts.astype(np.int64)
        raw.face_conn = conn
        if tcorner is not None and len(tcorner) == len(conn):
            _texcoords(path, raw, buf, s, ends, is_vt, tcorner, lineno)
        if is_g.any():
            gid = np.cumsum(is_g)[is_f] - 1  # -1 = before any g line
            gnames = [bytes(buf[a + 1:b]).decode("utf-8", "replace").strip() or "(unnamed)"
                      for a, b in zip(s[is_g], ends[is_g], strict=True)]
            used = np.unique(gid)
            if len(used) > 1 or used[0] >= 0:
                raw.cell_data[GROUP] = gid.astype(np.int32)
                raw.field_data[GROUP_NAMES] = json.dumps(gnames)
    _header_comments(data, raw)
    return raw


def _header_comments(data: bytes, raw: RawMesh) -> None:
    """Stelaevis metadata from the leading comment lines (unit, provenance history)."""
    pos = 0
    for _ in range(100):
        if not data.startswith(b"#", pos):
            break
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        line = data[pos:end].rstrip(b"\r")
        if line.startswith(b"# stelaevis unit "):
            raw.file_unit = line.split()[3].decode("ascii", "replace")
        elif line.startswith(b"# " + provenance.HISTORY_KEY.encode() + b" "):
            raw.field_data[provenance.HISTORY_KEY] = line.decode("utf-8", "replace").split(
                " ", 2)[2].strip()
        pos = end + 1


def _after_slash(fdata: np.ndarray, which: int) -> np.ndarray:
    """Byte mask over face text.

    Which=0 marks every byte from a token's first '/' to its end; which=1 marks the bytes strictly
    between its first and second '/' (the texture index).

    Works on the positions of the special bytes (blanks and slashes) only.
    """
    ws = WS[fdata]
    slash = fdata == ord("/")
    sp = np.flatnonzero(ws | slash)
    n = len(fdata)
    if len(sp) == 0:
        return np.zeros(n, dtype=bool)
    is_sl = slash[sp]
    prev_ws = np.concatenate([[True], ~is_sl[:-1]])   # previous special is a blank (or none)
    first = np.flatnonzero(is_sl & prev_ws)           # index into sp of each token's first '/'
    nxt = np.append(sp, n)
    if which == 0:
        ws_pos = np.flatnonzero(ws)
        stop = ws_pos[np.minimum(np.searchsorted(ws_pos, sp[first]), len(ws_pos) - 1)] \
            if len(ws_pos) else np.full(len(first), n)
        stop = np.where(stop > sp[first], stop, n)
        return interval_mask(n, sp[first], stop)
    a = sp[first] + 1
    b = nxt[first + 1]
    return interval_mask(n, a, b)


def _corner_texcoords(path, fdata: np.ndarray) -> np.ndarray | None:
    """The texture-coordinate index of each face corner (``i/t`` or ``i/t/n``), or None.

    Keeps the bytes between the first and second '/' of every corner token (vectorised); None
    when not every corner names a texture coordinate.
    """
    if not np.any(fdata == ord("/")):
        return None
    ws = WS[fdata]
    keep = _after_slash(fdata, 1) | ws
    text = np.where(keep, fdata, 32).astype(np.uint8).tobytes()
    n_corners = int((~ws & np.concatenate([[True], ws[:-1]])).sum())
    try:
        t = parse_numbers(path, text, n_corners, "OBJ texture index")
    except MeshFileError:
        return None
    return t.astype(np.int64)


def _texcoords(path, raw, buf, s, ends, is_vt, tcorner, lineno) -> None:
    if np.any(tcorner == 0):
        return
    vt = select_lines(buf, s[is_vt], ends[is_vt], 2)
    vals, counts = _table(path, vt, "texture coordinate", lineno[is_vt])
    off = np.cumsum(counts) - counts
    if np.any(counts < 2):
        return
    uv = np.stack([vals[off], vals[off + 1]], axis=1)
    t = np.where(tcorner < 0, len(uv) + tcorner, tcorner - 1)
    if t.min() < 0 or t.max() >= len(uv):
        return
    n = len(raw.points)
    per_vertex = np.full(n, -1, dtype=np.int64)
    per_vertex[raw.face_conn] = t
    if np.any(per_vertex[raw.face_conn] != t):
        warn(path, "texture coordinates differ between faces at the same vertex (texture "
             "seams); they are not kept: stelaevis keeps one (u, v) per vertex")
        return
    tc = np.zeros((n, 2), dtype=np.float32)
    ok = per_vertex >= 0
    tc[ok] = uv[per_vertex[ok]]
    raw.point_data["TextureCoordinates"] = tc
    raw.texture = "TextureCoordinates"


def write_obj(mesh, tmp: str, chunk: int = 1 << 17) -> None:
    """OBJ with ``v x y z r g b`` (colours 0..1) when the mesh has ``RGB``, groups as ``g``."""
    from stelaevis._version import __version__
    from stelaevis.io._ply import polygons

    V = np.asarray(mesh.points, dtype=np.float64)
    rgb = mesh.point_data[names.RGB] if names.RGB in mesh.point_data.keys() else None
    tc = mesh.active_texture_coordinates
    sizes, conn = polygons(mesh)
    gid = None
    gnames = None
    if GROUP in mesh.cell_data.keys() and len(mesh.cell_data[GROUP]) == len(sizes):
        gid = np.asarray(mesh.cell_data[GROUP]).astype(np.int64)
        gnames = names.read_json(mesh, GROUP_NAMES)
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"# written by stelaevis {__version__}\n# stelaevis unit mm\n")
        hist = provenance.history(mesh)
        if hist:
            fh.write(f"# {provenance.HISTORY_KEY} {json.dumps(hist, separators=(',', ':'))}\n")
        for a in range(0, len(V), chunk):
            b = min(a + chunk, len(V))
            if rgb is not None:
                c = np.asarray(rgb[a:b])[:, :3].astype(np.float64) / 255.0
                block = np.column_stack([V[a:b], c])
                fmt = "v %.9g %.9g %.9g %.6f %.6f %.6f\n"
            else:
                block = V[a:b]
                fmt = "v %.9g %.9g %.9g\n"
            fh.write((fmt * (b - a)) % tuple(block.ravel().tolist()))
        if tc is not None:
            tca = np.asarray(tc, dtype=np.float64)
            for a in range(0, len(tca), chunk):
                b = min(a + chunk, len(tca))
                fh.write(("vt %.9g %.9g\n" * (b - a)) % tuple(tca[a:b].ravel().tolist()))
        starts = np.cumsum(sizes) - sizes
        if gid is None:
            change = np.zeros(len(sizes), dtype=bool)
        else:
            change = np.concatenate([[True], gid[1:] != gid[:-1]]) & (gid >= 0)
        cuts = np.concatenate([np.flatnonzero(change), [len(sizes)]])
        if len(cuts) == 0 or cuts[0] != 0:
            cuts = np.concatenate([[0], cuts])
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if gid is not None and change[a]:
                g = int(gid[a])
                name = gnames[g] if gnames and 0 <= g < len(gnames) else f"group{g}"
                fh.write(f"g {name}\n")
            _write_faces(fh, sizes[a:b], starts[a:b], conn, tc is not None, chunk)


def _write_faces(fh, sizes, starts, conn, with_tc: bool, chunk: int) -> None:
    for k in np.unique(sizes):
        sel = np.flatnonzero(sizes == k)
        for a in range(0, len(sel), chunk):
            part = sel[a:a + chunk]
            c = conn[ranges(starts[part], sizes[part])].reshape(len(part), k) + 1
            if with_tc:
                fmt = "f " + " ".join(["%d/%d"] * k) + "\n"
                vals = np.repeat(c, 2, axis=1)
            else:
                fmt = "f " + " ".join(["%d"] * k) + "\n"
                vals = c
            fh.write((fmt * len(part)) % tuple(vals.ravel().tolist()))
