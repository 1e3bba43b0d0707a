"""Streaming readers and writers for meshes too big to hold: binary PLY and binary STL.

:func:`read` (``stelaevis.io.files``) loads a whole file; a 50 M-vertex scan then needs several
GB before any computation starts. The classes here never hold the whole file:

* :class:`PlyFile` opens a binary PLY (little or big endian), parses its header with the same
  parser as the in-core reader (:mod:`stelaevis.io._ply`) and checks the layout and the file
  size at once. Vertices and faces then come in chunks (:meth:`PlyFile.vertex_chunks`,
  :meth:`PlyFile.face_chunks`: plain reads into fresh arrays, so the process's memory stays
  one chunk), or through read-only memory maps for random access (:meth:`PlyFile.points`,
  :meth:`PlyFile.vertex_records`, :meth:`PlyFile.face_records`).
* :class:`PlyWriter` writes a binary little-endian PLY row block by row block (vertices, then
  triangles) into a temporary file that replaces the target only when every declared row was
  written (the same atomic rule as every stelaevis writer).
* :class:`StlFile` / :class:`StlWriter`: binary STL triangles in chunks, and
  :func:`stl_to_ply`, which merges the STL corners into shared vertices out of core (spatial
  buckets on disk) in the order the in-core reader gives them (first occurrence).

Every problem raises :class:`~stelaevis._core.errors.MeshFileError` with the file, the problem
and the fix, in the words of the in-core readers (truncated file, header counts that the file
cannot hold, face corners referring to vertices that do not exist, NaN coordinates, ...).
Streaming needs fixed-size records: ASCII files, and faces that are not all triangles, are
refused with the fix (convert once with the in-core reader).
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import tempfile
import warnings
from collections.abc import Iterator, Sequence

import numpy as np

from stelaevis._core.errors import MeshFileError
from stelaevis.io._common import fail

#: rows per chunk of the iterators (vertices: 24 MB of float64 xyz; faces: 24 MB of int64)
CHUNK = 1 << 20
FIX_CORRUPT = "the file is truncated or corrupted: export it again from the scanning software"
FIX_BINARY = ("convert it once to binary PLY: stelaevis.write(stelaevis.read(path), "
              "'mesh.ply') (or save as binary PLY in MeshLab / CloudCompare)")
FIX_TRIANGLES = ("triangulate it first: stelaevis.read triangulates polygons, write the result "
                 "back as PLY")
STL_DTYPE = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def _count(n: int, one: str, many: str) -> str:
    return f"{n:,} {one if n == 1 else many}"


def _check_readable(path: str) -> None:
    if not os.path.lexists(path):
        raise fail(path, "file not found", "check the path and the spelling")
    if os.path.isdir(path):
        raise fail(path, "is a directory, not a mesh file", "give the path of a mesh file inside")
    if not os.path.isfile(path):
        raise fail(path, "is not a regular file (a pipe, socket or device)",
                   "save the mesh to a file first")
    try:
        with open(path, "rb") as fh:
            first = fh.read(1)
    except PermissionError:
        raise fail(path, "permission denied: the file cannot be read",
                   "ask the file's owner for read access, or copy it somewhere readable") from None
    except OSError as exc:
        raise fail(path, f"cannot be opened ({exc.strerror or exc})") from None
    if not first:
        raise fail(path, "file is empty (0 bytes)", "export the mesh again")


# ------------------------------------------------------------------------------------ PLY in
class PlyFile:
    """A binary PLY opened for streaming: header parsed and layout checked, nothing loaded.

    Parameters
    ----------
    path : str or os.PathLike
        A binary (little- or big-endian) PLY whose ``vertex`` element has fixed-size records
        with ``x y z`` and whose ``face`` element holds triangles only (a
        ``vertex_indices``/``vertex_index`` list of length 3 in every record, plus optional
        scalar properties).

    Attributes
    ----------
    n_vertices, n_faces : int
    vertex_dtype, face_dtype : numpy.dtype
        The records as they are on disk (structured, file byte order).
    vertex_properties : list of str
        The vertex property names in file order.
    unit : str or None
        The unit the file states (``comment stelaevis unit mm``), else None.
    comments : list of str

    Raises
    ------
    MeshFileError
        Not a PLY, ASCII PLY, truncated file (checked against the header's counts), no
        ``vertex`` element or no ``x y z``, faces that are not triangles, list properties that
        make records of varying size.

    Examples
    --------
    >>> ply = PlyFile("big.ply")
    >>> for start, P in ply.vertex_chunks():      # (k, 3) float64, rows start..start+k
    ...     lo = np.minimum(lo, P.min(axis=0))
    >>> for start, F in ply.face_chunks():        # (k, 3) int64, checked against n_vertices
    ...     ...
    """

    def __init__(self, path: str | os.PathLike):
        from stelaevis.io import _ply

        self.path = path = os.fspath(path)
        _check_readable(path)
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            fmt, elements, comments, data_start = _ply._read_header(path, fh)
        if fmt == "ascii":
            raise fail(path, "is an ASCII PLY: streaming needs binary records of fixed size",
                       FIX_BINARY)
        self.endian = "<" if fmt == "binary_little_endian" else ">"
        self.comments = comments
        self.unit = None
        for c in comments:
            if c.startswith("stelaevis unit "):
                self.unit = c.split()[2]
        by_name = {el.name: el for el in elements}
        if "vertex" not in by_name:
            raise fail(path, "PLY file has no 'vertex' element", "export the mesh again as PLY")
        offset = data_start
        self.vertex_offset = self.face_offset = None
        self.vertex_dtype = self.face_dtype = None
        self.n_faces = 0
        for el in elements:
            if el.name == "vertex":
                if el.has_lists:
                    raise fail(path, "PLY vertex element has list properties: its records "
                               "vary in size and cannot be streamed", FIX_BINARY)
                dt = _ply._scalar_dtype(el, self.endian)
                self.vertex_dtype = np.dtype({"names": [p.name for p in el.props],
                                              "formats": [dt.fields[n][0] for n in dt.names],
                                              "offsets": [dt.fields[n][1] for n in dt.names],
                                              "itemsize": dt.itemsize})
                self.vertex_offset = offset
                self.n_vertices = el.count
                offset += el.count * dt.itemsize
            elif el.name == "face" and self.face_dtype is None:
                lists = [p for p in el.props if p.is_list]
                pick = [p for p in lists if p.name in ("vertex_indices", "vertex_index")]
                if not pick and len(lists) == 1:
                    pick = lists
                if len(lists) != 1 or not pick:
                    raise fail(path, "PLY face element must have exactly one list property "
                               f"(vertex_indices) to be streamed, it has {len(lists)}",
                               FIX_BINARY)
                fields, formats = [], []
                for p in el.props:
                    if p.is_list:
                        fields += ["__count", "__corners"]
                        formats += [self.endian + p.count_dtype, (self.endian + p.dtype, (3,))]
                    else:
                        fields.append(p.name)
                        formats.append(self.endian + p.dtype)
                self.face_dtype = np.dtype({"names": fields, "formats": formats})
                self.face_offset = offset
                self.n_faces = el.count
                offset += el.count * self.face_dtype.itemsize
                if el.count:
                    self._check_first_face(fh_size=size)
            else:
                if self.face_dtype is not None and self.vertex_dtype is not None:
                    # trailing elements (materials, edges...): never read
                    warnings.warn(f"{path}: skipped PLY element '{el.name}' ({el.count} "
                                  "records) after the faces", UserWarning, stacklevel=2)
                    break
                if el.has_lists:
                    raise fail(path, f"PLY element '{el.name}' before the mesh data has list "
                               "properties: the records vary in size and cannot be streamed",
                               FIX_BINARY)
                offset += el.count * _ply._scalar_dtype(el, self.endian).itemsize
        if offset > size:
            el = max((e for e in elements if e.name in ("vertex", "face")),
                     key=lambda e: e.count)
            raise fail(path, f"PLY header declares {el.count:,} '{el.name}' records, which "
                       f"need {offset - data_start:,} bytes as triangles, but only "
                       f"{size - data_start:,} bytes follow the header",
                       "the file is truncated or its header is wrong: export it again")
        names = self.vertex_dtype.names
        for key in ("x", "y", "z"):
            if key not in names:
                raise fail(path, f"PLY vertex element has no '{key}' property",
                           "export the mesh again as PLY with vertex positions")
        self.vertex_properties = list(names)
        self.coordinate_dtype = np.result_type(*(self.vertex_dtype.fields[k][0]
                                                 for k in ("x", "y", "z")))
        self._vmap = self._fmap = None

    def _check_first_face(self, fh_size: int) -> None:
        """The first face's list length, read before anything else: polygons are refused."""
        cdt = self.face_dtype.fields["__count"][0]
        pos = self.face_offset + self.face_dtype.fields["__count"][1]
        if pos + cdt.itemsize > fh_size:
            return          # the size check that follows reports the truncation
        with open(self.path, "rb") as fh:
            fh.seek(pos)
            k = int(np.frombuffer(fh.read(cdt.itemsize), cdt)[0])
        if k != 3:
            raise fail(self.path, f"PLY face 0 has {k} corners: streaming reads triangle "
                       "meshes only", FIX_TRIANGLES)

    # ------------------------------------------------------------------ sizes
    @property
    def nbytes(self) -> int:
        """Size of the file in bytes."""
        return os.path.getsize(self.path)

    def __repr__(self) -> str:
        return (f"PlyFile({self.path!r}: {self.n_vertices:,} vertices "
                f"{self.vertex_properties}, {self.n_faces:,} triangles)")

    # ------------------------------------------------------------------ chunked reads
    def _read(self, offset: int, dtype: np.dtype, start: int, count: int) -> np.ndarray:
        with open(self.path, "rb") as fh:
            fh.seek(offset + start * dtype.itemsize)
            a = np.fromfile(fh, dtype=dtype, count=count)
        if len(a) != count:
            raise fail(self.path, "PLY file is truncated: it ends inside the mesh data",
                       FIX_CORRUPT)
        return a

    def vertex_block(self, start: int, stop: int) -> np.ndarray:
        """The vertex records ``start:stop`` (structured, file byte order), one read."""
        start, stop = max(int(start), 0), min(int(stop), self.n_vertices)
        return self._read(self.vertex_offset, self.vertex_dtype, start, max(stop - start, 0))

    def xyz(self, records: np.ndarray, start: int = 0, *, check: bool = True) -> np.ndarray:
        """(k, 3) float64 positions of vertex records; NaN/inf refused like the in-core reader."""
        P = np.empty((len(records), 3))
        for j, k in enumerate(("x", "y", "z")):
            P[:, j] = records[k]
        if check:
            finite = np.isfinite(P).all(axis=1)
            if not finite.all():
                bad = np.flatnonzero(~finite)
                raise fail(self.path, f"{_count(len(bad), 'vertex', 'vertices')} with NaN or "
                           f"infinite coordinates in this block (first: vertex "
                           f"{start + int(bad[0])})",
                           "repair or re-export the mesh, e.g. remove those vertices in MeshLab")
        return P

    def vertex_chunks(self, chunk: int = CHUNK, *, start: int = 0, stop: int | None = None,
                      fields: Sequence[str] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """``(first row, (k, 3) float64 positions)`` for consecutive blocks of ``chunk`` vertices.

        With ``fields`` (property names) the structured records themselves are yielded
        (native byte order), e.g. to copy colours or confidences through.
        """
        stop = self.n_vertices if stop is None else min(int(stop), self.n_vertices)
        for s in range(int(start), stop, int(chunk)):
            e = min(s + int(chunk), stop)
            rec = self.vertex_block(s, e)
            if fields is None:
                yield s, self.xyz(rec, s)
            else:
                yield s, _native_fields(rec, fields)

    def face_block(self, start: int, stop: int, *, check: bool = True) -> np.ndarray:
        """(k, 3) int64 corners of faces ``start:stop``, checked (triangles, indices in range)."""
        start, stop = max(int(start), 0), min(int(stop), self.n_faces)
        rec = self._read(self.face_offset, self.face_dtype, start, max(stop - start, 0))
        return self._corners(rec, start, check)

    def _corners(self, rec: np.ndarray, start: int, check: bool) -> np.ndarray:
        F = rec["__corners"].astype(np.int64)
        if check and len(F):
            cnt = rec["__count"]
            if not (cnt == 3).all():
                i = int(np.argmax(cnt != 3))
                raise fail(self.path, f"PLY face {start + i} has {int(cnt[i])} corners: "
                           "streaming reads triangle meshes only", FIX_TRIANGLES)
            lo, hi = int(F.min()), int(F.max())
            if lo < 0 or hi >= self.n_vertices:
                bad = np.flatnonzero((F < 0) | (F >= self.n_vertices))
                raise fail(self.path, f"{_count(len(bad), 'face corner', 'face corners')} "
                           "referring to vertices that do not exist in this block "
                           f"(index {int(F.ravel()[bad[0]])}, but the file has "
                           f"{self.n_vertices:,} vertices)",
                           "the file is corrupted: export it again")
        return F

    def face_chunks(self, chunk: int = CHUNK, *, start: int = 0, stop: int | None = None,
                    check: bool = True) -> Iterator[tuple[int, np.ndarray]]:
        """``(first face, (k, 3) int64 corners)`` for consecutive blocks of ``chunk`` faces."""
        stop = self.n_faces if stop is None else min(int(stop), self.n_faces)
        for s in range(int(start), stop, int(chunk)):
            e = min(s + int(chunk), stop)
            yield s, self.face_block(s, e, check=check)

    # ------------------------------------------------------------------ memory maps
    def vertex_records(self) -> np.memmap:
        """Read-only memory map of the vertex records (structured, file byte order)."""
        if self._vmap is None:
            self._vmap = np.memmap(self.path, dtype=self.vertex_dtype, mode="r",
                                   offset=self.vertex_offset, shape=(self.n_vertices,))
        return self._vmap

    def face_records(self) -> np.memmap:
        """Read-only memory map of the face records (``__count``, ``__corners`` (3,), ...)."""
        if self._fmap is None:
            self._fmap = np.memmap(self.path, dtype=self.face_dtype, mode="r",
                                   offset=self.face_offset, shape=(self.n_faces,))
        return self._fmap

    def points(self, ids: np.ndarray) -> np.ndarray:
        """(k, 3) float64 positions of the vertices ``ids``.

        A memory-mapped gather: sorted ids touch the fewest pages.
        """
        ids = np.asarray(ids, dtype=np.int64)
        return self.xyz(self.vertex_records()[ids], check=False)

    def faces(self, ids: np.ndarray, *, check: bool = True) -> np.ndarray:
        """(k, 3) int64 corners of the faces ``ids`` (memory-mapped gather)."""
        ids = np.asarray(ids, dtype=np.int64)
        return self._corners(self.face_records()[ids], 0, check)

    def close(self) -> None:
        """Drop the memory maps (the chunked reads hold no file open)."""
        self._vmap = self._fmap = None


def _native_fields(rec: np.ndarray, fields: Sequence[str]) -> dict[str, np.ndarray]:
    return {f: np.ascontiguousarray(rec[f], dtype=rec.dtype.fields[f][0].newbyteorder("="))
            for f in fields}


# ----------------------------------------------------------------------------------- PLY out
#: numpy dtype -> PLY type name
_PLY_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int",
              "u4": "uint", "f4": "float", "f8": "double"}


def ply_columns(name: str, dtype, width: int = 1) -> list[tuple[str, str]]:
    """The PLY properties ``(name, numpy code)`` that an array becomes.

    The in-core writer's conventions: ``RGB`` → ``red green blue`` (uchar), ``Normals`` →
    ``nx ny nz``, other (n, k) arrays → ``name_0 .. name_k-1``, booleans → uchar, 64-bit
    integers → int.

    Parameters
    ----------
    name : str
        The array's name.
    dtype : numpy dtype
        Its type.
    width : int
        Its number of components.

    Returns
    -------
    list of (str, str)
        The PLY property names with their numpy type codes.
    """
    from stelaevis._core import names

    dt = np.dtype(dtype)
    if name == names.RGB and width in (3, 4):
        cols = [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        return cols + ([("alpha", "u1")] if width == 4 else [])
    if name == "Normals" and width == 3:
        return [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
    code = {"b": "u1"}.get(dt.kind)
    if code is None:
        if dt.kind in "iu":
            code = dt.str[1:] if dt.itemsize <= 4 else "i4"
        else:
            code = "f8" if dt.itemsize > 4 else "f4"
    safe = re.sub(r"\s+", "_", name)
    if width == 1:
        return [(safe, code)]
    return [(f"{safe}_{j}", code) for j in range(width)]


class PlyWriter:
    """Write a binary little-endian triangle PLY in blocks, atomically.

    The header is written first from the declared counts and vertex properties; vertex rows
    are then appended in order (:meth:`write_vertices`), then triangles (:meth:`write_faces`).
    The file appears under ``path`` only when :meth:`close` finds every declared row written;
    on an error, or when the ``with`` block raises, the temporary file is removed.

    Parameters
    ----------
    path : str or os.PathLike
    n_vertices, n_faces : int
    vertex_properties : sequence of (name, numpy code)
        E.g. ``[("x", "f4"), ("y", "f4"), ("z", "f4"), ("vo", "f8")]`` (see
        :func:`ply_columns` for arrays).
    comments : sequence of str
        Header comments (``stelaevis unit mm`` is added).
    overwrite : bool
        Replace an existing file (default: refuse, as :func:`stelaevis.write` does).

    Examples
    --------
    >>> with PlyWriter("out.ply", nv, nf, [("x", "f4"), ("y", "f4"), ("z", "f4")]) as w:
    ...     for s, P in ply.vertex_chunks():
    ...         w.write_vertices({"x": P[:, 0], "y": P[:, 1], "z": P[:, 2]})
    ...     for s, F in ply.face_chunks():
    ...         w.write_faces(F)
    """

    def __init__(self, path: str | os.PathLike, n_vertices: int, n_faces: int,
                 vertex_properties: Sequence[tuple[str, str]], *,
                 comments: Sequence[str] = (), overwrite: bool = False):
        from stelaevis._version import __version__

        self.path = path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        if os.path.exists(path) and not overwrite:
            raise fail(path, "already exists; refusing to overwrite it",
                       "choose another name, or pass overwrite=True (--overwrite)")
        if not os.path.isdir(folder):
            raise fail(path, f"folder {folder} does not exist", "create it first")
        self.n_vertices, self.n_faces = int(n_vertices), int(n_faces)
        props = [(str(n), str(c)) for n, c in vertex_properties]
        bad = [c for _, c in props if c not in _PLY_NAMES]
        if bad:
            raise fail(path, f"cannot write PLY property type {bad[0]!r}",
                       f"use one of {', '.join(_PLY_NAMES)}")
        self.vertex_dtype = np.dtype([(n, "<" + c) for n, c in props])
        self.face_dtype = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
        all_comments = [f"generated by stelaevis {__version__}", "stelaevis unit mm",
                        *comments]
        head = ["ply", "format binary_little_endian 1.0"]
        head += [f"comment {c}" for c in all_comments]
        head.append(f"element vertex {self.n_vertices}")
        head += [f"property {_PLY_NAMES[c]} {n}" for n, c in props]
        head.append(f"element face {self.n_faces}")
        head.append("property list uchar int vertex_indices")
        head.append("end_header")
        self._stack = contextlib.ExitStack()
        from stelaevis._core.fileutil import atomic_output

        try:
            self._tmp = self._stack.enter_context(atomic_output(path, suffix=".ply"))
            self._fh = open(self._tmp, "wb")      # noqa: SIM115 - closed in close()/abort()
            self._fh.write(("\n".join(head) + "\n").encode("ascii", "replace"))
        except OSError as exc:
            self._stack.close()
            raise fail(path, f"could not be written ({exc.strerror or exc})",
                       "check free disk space and permissions") from None
        self.vertices_written = 0
        self.faces_written = 0
        self._closed = False

    def __enter__(self) -> PlyWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write_vertices(self, columns: dict[str, np.ndarray]) -> None:
        """Append vertex rows: one array per declared property (all the same length)."""
        if self.faces_written:
            raise fail(self.path, "vertices written after faces", "write every vertex first")
        names = self.vertex_dtype.names
        missing = [n for n in names if n not in columns]
        if missing:
            raise fail(self.path, f"vertex block lacks the properties {missing}",
                       "pass one column per declared property")
        k = len(columns[names[0]])
        if self.vertices_written + k > self.n_vertices:
            raise fail(self.path, f"more vertices than the {self.n_vertices:,} declared",
                       "declare the right count")
        rec = np.empty(k, dtype=self.vertex_dtype)
        for n in names:
            col = np.asarray(columns[n])
            if len(col) != k:
                raise fail(self.path, f"vertex column {n!r} has {len(col)} rows, not {k}",
                           "pass columns of equal length")
            rec[n] = col
        self._write(rec)
        self.vertices_written += k

    def write_faces(self, F: np.ndarray) -> None:
        """Append triangles ((k, 3) vertex indices < n_vertices)."""
        F = np.asarray(F)
        if self.vertices_written != self.n_vertices:
            raise fail(self.path, f"faces written after {self.vertices_written:,} of "
                       f"{self.n_vertices:,} vertices", "write every vertex first")
        if self.faces_written + len(F) > self.n_faces:
            raise fail(self.path, f"more faces than the {self.n_faces:,} declared",
                       "declare the right count")
        if len(F) and (F.min() < 0 or F.max() >= self.n_vertices):
            raise fail(self.path, "face indices out of range", "check the connectivity")
        rec = np.empty(len(F), dtype=self.face_dtype)
        rec["n"] = 3
        rec["v"] = F
        self._write(rec)
        self.faces_written += len(F)

    def _write(self, rec: np.ndarray) -> None:
        try:
            self._fh.write(rec.tobytes())
        except OSError as exc:
            self.abort()
            raise fail(self.path, f"could not be written ({exc.strerror or exc})",
                       "check free disk space and permissions") from None

    def close(self) -> str:
        """Finish the file (checks the counts) and move it into place; returns the path."""
        if self._closed:
            return self.path
        if self.vertices_written != self.n_vertices or self.faces_written != self.n_faces:
            msg = (f"only {self.vertices_written:,} of {self.n_vertices:,} vertices and "
                   f"{self.faces_written:,} of {self.n_faces:,} faces were written")
            self.abort()
            raise fail(self.path, msg, "write every declared row before closing")
        self._fh.close()
        self._closed = True
        self._stack.close()          # atomic rename
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; ``path`` is left as it was."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self._fh.close()
        with contextlib.suppress(BaseException):
            self._stack.__exit__(MeshFileError, MeshFileError(self.path, "aborted"), None)


def copy_with_arrays(src: str | os.PathLike | PlyFile, dst: str | os.PathLike,
                     arrays: dict[str, np.ndarray], *, keep: Sequence[str] | None = None,
                     comments: Sequence[str] = (), overwrite: bool = False,
                     chunk: int = CHUNK) -> str:
    """Write ``src``'s mesh with extra per-vertex ``arrays`` as a binary PLY, block by block.

    ``arrays`` maps names to per-vertex arrays of ``n_vertices`` rows (numpy arrays or memory
    maps, e.g. ``np.load(..., mmap_mode="r")``: only one block of each is read at a time).
    ``keep``: the source vertex properties to copy (default all). Faces are copied as they are.
    """
    ply = src if isinstance(src, PlyFile) else PlyFile(src)
    keep = ply.vertex_properties if keep is None else list(keep)
    for k in ("x", "y", "z"):
        if k not in keep:
            keep.insert(("x", "y", "z").index(k), k)
    props = [(k, ply.vertex_dtype.fields[k][0].str[1:]) for k in keep]
    props = [(k, c if c in _PLY_NAMES else "f8") for k, c in props]
    spec = []       # (array name, component, property)
    for name, arr in arrays.items():
        if len(arr) != ply.n_vertices:
            raise fail(dst, f"array {name!r} has {len(arr):,} rows for {ply.n_vertices:,} "
                       "vertices", "pass one row per vertex")
        width = 1 if np.ndim(arr) == 1 else int(np.prod(arr.shape[1:]))
        for j, (pname, code) in enumerate(ply_columns(name, arr.dtype, width)):
            if pname in keep:
                keep.remove(pname)
                props = [p for p in props if p[0] != pname]
            props.append((pname, code))
            spec.append((name, j, pname))
    with PlyWriter(dst, ply.n_vertices, ply.n_faces, props, comments=comments,
                   overwrite=overwrite) as w:
        for s, rec in ply.vertex_chunks(chunk, fields=keep):
            e = s + len(rec[keep[0]])
            cols = dict(rec)
            for name, j, pname in spec:
                block = np.asarray(arrays[name][s:e])
                cols[pname] = block if block.ndim == 1 else block.reshape(e - s, -1)[:, j]
            w.write_vertices(cols)
        for _, F in ply.face_chunks(chunk, check=False):
            w.write_faces(F)
    return os.fspath(dst)


# ----------------------------------------------------------------------------------- STL
class StlFile:
    """A binary STL opened for streaming: triangles come in chunks of (k, 3, 3) float32.

    Raises
    ------
    MeshFileError
        ASCII STL (convert once), a file shorter than its declared triangle count, a file
        too short to be an STL. Bytes after the declared triangles are ignored with a warning,
        as the in-core reader does.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = path = os.fspath(path)
        _check_readable(path)
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            head = fh.read(1024)
        n = struct.unpack("<I", head[80:84])[0] if size >= 84 else None
        expect = None if n is None else 84 + 50 * n
        looks_ascii = head.lstrip().startswith(b"solid") and b"\x00" not in head
        if expect is not None and size == expect:
            pass
        elif looks_ascii:
            raise fail(path, "is an ASCII STL: streaming needs binary records", FIX_BINARY)
        elif expect is not None and size > expect:
            warnings.warn(f"{path}: binary STL has {size - expect} bytes after its {n} "
                          "triangles; ignored", UserWarning, stacklevel=2)
        elif expect is not None:
            raise fail(path, f"binary STL is truncated: its header declares {n:,} triangles "
                       f"({expect:,} bytes) but the file has {size:,} bytes",
                       "the file is truncated or corrupted: export it again")
        else:
            raise fail(path, f"is too short to be an STL file ({size} bytes)",
                       "the file is truncated or corrupted: export it again")
        self.n_faces = int(n)

    def __repr__(self) -> str:
        return f"StlFile({self.path!r}: {self.n_faces:,} triangles)"

    def triangle_block(self, start: int, stop: int) -> np.ndarray:
        """(k, 3, 3) float32 corners of triangles ``start:stop``; NaN refused."""
        start, stop = max(int(start), 0), min(int(stop), self.n_faces)
        with open(self.path, "rb") as fh:
            fh.seek(84 + 50 * start)
            rec = np.fromfile(fh, dtype=STL_DTYPE, count=max(stop - start, 0))
        T = np.ascontiguousarray(rec["v"])
        if not np.isfinite(T).all():
            bad = np.flatnonzero(~np.isfinite(T.reshape(len(T), -1)).all(axis=1))
            raise fail(self.path, f"{_count(len(bad), 'triangle', 'triangles')} with NaN or "
                       f"infinite coordinates in this block (first: triangle "
                       f"{start + int(bad[0])})", "repair or re-export the mesh")
        return T

    def triangle_chunks(self, chunk: int = CHUNK) -> Iterator[tuple[int, np.ndarray]]:
        """``(first triangle, (k, 3, 3) float32 corners)`` for consecutive blocks."""
        for s in range(0, self.n_faces, int(chunk)):
            yield s, self.triangle_block(s, min(s + int(chunk), self.n_faces))


class StlWriter:
    """Write a binary STL in blocks of triangles, atomically (see :class:`PlyWriter`)."""

    def __init__(self, path: str | os.PathLike, n_faces: int, *, overwrite: bool = False):
        from stelaevis._core.fileutil import atomic_output

        self.path = path = os.fspath(path)
        if os.path.exists(path) and not overwrite:
            raise fail(path, "already exists; refusing to overwrite it",
                       "choose another name, or pass overwrite=True (--overwrite)")
        self.n_faces = int(n_faces)
        self._stack = contextlib.ExitStack()
        self._tmp = self._stack.enter_context(atomic_output(path, suffix=".stl"))
        self._fh = open(self._tmp, "wb")          # noqa: SIM115 - closed in close()/abort()
        self._fh.write(b"stelaevis binary STL, unit mm".ljust(80, b" "))
        self._fh.write(struct.pack("<I", self.n_faces))
        self.faces_written = 0
        self._closed = False

    def __enter__(self) -> StlWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, T: np.ndarray) -> None:
        """Append triangles given by their corners ((k, 3, 3), mm)."""
        T = np.asarray(T, dtype=np.float64).reshape(-1, 3, 3)
        if self.faces_written + len(T) > self.n_faces:
            raise fail(self.path, f"more triangles than the {self.n_faces:,} declared",
                       "declare the right count")
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        rec = np.zeros(len(T), dtype=STL_DTYPE)
        rec["n"] = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
        rec["v"] = T
        self._fh.write(rec.tobytes())
        self.faces_written += len(T)

    def close(self) -> str:
        """Finish the file: rename it over the target once every declared triangle is written.

        Returns
        -------
        str
            The path written.
        """
        if self._closed:
            return self.path
        if self.faces_written != self.n_faces:
            msg = f"only {self.faces_written:,} of {self.n_faces:,} triangles were written"
            self.abort()
            raise fail(self.path, msg, "write every declared triangle before closing")
        self._fh.close()
        self._closed = True
        self._stack.close()
        return self.path

    def abort(self) -> None:
        """Drop the partial file; the target is left as it was."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self._fh.close()
        with contextlib.suppress(BaseException):
            self._stack.__exit__(MeshFileError, MeshFileError(self.path, "aborted"), None)


def ply_to_stl(src: str | os.PathLike, dst: str | os.PathLike, *, overwrite: bool = False,
               chunk: int = CHUNK) -> str:
    """Stream a triangle PLY into a binary STL (corners gathered through a memory map)."""
    ply = PlyFile(src)
    with StlWriter(dst, ply.n_faces, overwrite=overwrite) as w:
        for _, F in ply.face_chunks(chunk):
            u, inv = np.unique(F, return_inverse=True)
            P = ply.points(u)
            w.write(P[inv.reshape(-1, 3)])
    return os.fspath(dst)


def stl_to_ply(src: str | os.PathLike, dst: str | os.PathLike, *, overwrite: bool = False,
               buckets: int | None = None, chunk: int = CHUNK,
               workdir: str | os.PathLike | None = None) -> str:
    """Merge a binary STL's corners into shared vertices and write a triangle PLY, out of core.

    Equal corners (exact float32 positions, as the in-core reader merges them) always fall in
    the same spatial bucket (slabs along the longest axis), so each bucket is merged on its
    own; the vertices are numbered in the order of their first corner, which is the in-core
    reader's order, so per-vertex results compare row by row with ``stelaevis.read(src)``.
    Memory: one bucket (``buckets`` default: about 8 M corners each) plus 8 bytes per vertex.
    """
    stl = StlFile(src)
    nf = stl.n_faces
    if nf == 0:
        raise fail(src, "binary STL has no triangles", "export the mesh again")
    nc = 3 * nf
    lo = np.full(3, np.inf, np.float32)
    hi = np.full(3, -np.inf, np.float32)
    for _, T in stl.triangle_chunks(chunk):
        P = T.reshape(-1, 3)
        lo = np.minimum(lo, P.min(axis=0))
        hi = np.maximum(hi, P.max(axis=0))
    axis = int(np.argmax(hi - lo))
    nb = int(buckets or max(1, -(-nc // (8 << 20))))
    edges = np.linspace(float(lo[axis]), float(hi[axis]), nb + 1)[1:-1].astype(np.float32)
    rec_dt = np.dtype([("p", "<f4", (3,)), ("c", "<i8")])
    with tempfile.TemporaryDirectory(dir=workdir, prefix=".stl2ply.") as tmp:
        files = [open(os.path.join(tmp, f"b{k}.bin"), "wb") for k in range(nb)]  # noqa: SIM115
        try:
            for s, T in stl.triangle_chunks(chunk):
                P = T.reshape(-1, 3)
                b = np.searchsorted(edges, P[:, axis], side="right")
                rec = np.empty(len(P), dtype=rec_dt)
                rec["p"] = P
                rec["c"] = np.arange(3 * s, 3 * s + len(P))
                order = np.argsort(b, kind="stable")
                bs = np.bincount(b, minlength=nb)
                pos = np.concatenate([[0], np.cumsum(bs)])
                rs = rec[order]
                for k in np.flatnonzero(bs):
                    files[k].write(rs[pos[k]:pos[k + 1]].tobytes())
        finally:
            for fh in files:
                fh.close()
        # per bucket: groups of equal corners, their first corner and their members
        corner_vertex = np.lib.format.open_memmap(os.path.join(tmp, "cv.npy"), mode="w+",
                                                  dtype=np.int64, shape=(nc,))
        firsts = []
        for k in range(nb):
            rec = np.fromfile(os.path.join(tmp, f"b{k}.bin"), dtype=rec_dt)
            if len(rec) == 0:
                continue
            from stelaevis.io._common import unique_rows

            order = np.argsort(rec["c"], kind="stable")
            rec = rec[order]
            rep, inv = unique_rows(rec["p"])
            first = rec["c"][rep]                  # ascending (groups ordered by first index)
            firsts.append(first)
            # provisional labels: position of the group's first corner in the bucket
            corner_vertex[rec["c"]] = first[inv]
            os.remove(os.path.join(tmp, f"b{k}.bin"))
        first_all = np.sort(np.concatenate(firsts))    # vertex v = the v-th first corner
        nv = len(first_all)
        with PlyWriter(dst, nv, nf, [("x", "f4"), ("y", "f4"), ("z", "f4")],
                       overwrite=overwrite) as w:
            for s in range(0, nv, chunk):
                c = first_all[s:s + chunk]
                tri, corner = np.divmod(c, 3)
                P = np.empty((len(c), 3), np.float32)
                order = np.argsort(tri)
                T = _stl_gather(stl, tri[order])
                P[order] = T[np.arange(len(c)), corner[order]]
                w.write_vertices({"x": P[:, 0], "y": P[:, 1], "z": P[:, 2]})
            for s in range(0, nc, 3 * chunk):
                e = min(s + 3 * chunk, nc)
                lab = np.asarray(corner_vertex[s:e])
                w.write_faces(np.searchsorted(first_all, lab).reshape(-1, 3))
        del corner_vertex
    return os.fspath(dst)


def _stl_gather(stl: StlFile, tri: np.ndarray) -> np.ndarray:
    """(k, 3, 3) corners of the (sorted) triangles ``tri`` through a memory map."""
    mm = np.memmap(stl.path, dtype=STL_DTYPE, mode="r", offset=84, shape=(stl.n_faces,))
    return np.asarray(mm["v"][tri], dtype=np.float32)
