"""Mesh files in and out: read (with units), validate, clean, write.

Everything inside stelaevis is in millimetres. :func:`read` loads PLY (ASCII and binary, extra
vertex properties, colours, texture coordinates, triangle strips), OBJ (colours on ``v`` lines,
groups, polygons), STL (ASCII and binary), OFF, VTK/VTP/VTU and glTF/GLB, triangulates, scales to
mm and records the source. :func:`validate` reports what is wrong with a mesh; :func:`clean`
repairs it as an explicit step (never done behind your back by ``read``). :func:`write` saves
PLY (MeshLab/CloudCompare-readable scalars and colours), VTP, glTF/GLB and OBJ atomically.

Every problem with a file raises :class:`stelaevis._core.errors.MeshFileError` naming the file, the
problem and the fix.
"""

from __future__ import annotations

import json
import logging
import os
import stat
import warnings
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names, provenance
from stelaevis._core.errors import InvalidParameterError, MeshFileError
from stelaevis.io._common import RawMesh, atomic_output, fail, fan_triangulate
from stelaevis.io.check import ValidationReport, clean, validate

if TYPE_CHECKING:
    import pyvista as pv
    from numpy.typing import ArrayLike

__all__ = ["read", "write", "validate", "clean", "ValidationReport", "READ_FORMATS",
           "WRITE_FORMATS", "UNITS", "guess_units", "parse_units", "rescale",
           "PLAUSIBLE_MM"]

log = logging.getLogger("stelaevis.io.files")

#: unit name -> factor to millimetres
UNITS = {"um": 0.001, "mm": 1.0, "cm": 10.0, "m": 1000.0}
#: other spellings of the named units
UNIT_ALIASES = {"µm": "um", "μm": "um", "micron": "um", "microns": "um", "micrometre": "um",
                "micrometer": "um", "millimetre": "mm", "centimetre": "cm", "metre": "m",
                "meter": "m"}
#: the sizes (bounding-box diagonal, mm) of the objects stelaevis is made for: a 5 mm bead to a
#: 20 m rock face; a file whose stated unit puts it outside is not trusted (glTF says metres)
PLAUSIBLE_MM = (5.0, 20_000.0)
#: auto units: a bounding-box diagonal below this (in file units) is taken as metres
AUTO_METRES_BELOW = 10.0
#: a diagonal above this (100 m in mm) gets a warning: georeferenced, or micrometres?
AUTO_SUSPICIOUS_ABOVE = 1e5

READ_FORMATS = {
    ".ply": "PLY", ".obj": "OBJ", ".stl": "STL", ".off": "OFF", ".vtk": "VTK legacy",
    ".vtp": "VTK XML PolyData", ".vtu": "VTK XML UnstructuredGrid", ".gltf": "glTF",
    ".glb": "glTF binary",
}
#: point-cloud formats: refused with the advice to reconstruct a surface
POINT_CLOUDS = {".xyz", ".pts", ".pcd", ".las", ".laz", ".e57", ".asc", ".csv", ".txt"}
FIX_RECONSTRUCT = ("reconstruct a surface first, e.g. screened Poisson reconstruction in "
                   "MeshLab, CloudCompare or Open3D, and save it as PLY")
WRITE_FORMATS = {".ply": "PLY", ".vtp": "VTK XML PolyData", ".glb": "glTF binary",
                 ".gltf": "glTF (embedded buffer)", ".obj": "OBJ", ".stl": "STL", ".off": "OFF"}


def _supported(table) -> str:
    return ", ".join(sorted({f"{v} ({k})" for k, v in table.items()}))


# -------------------------------------------------------------------------------------- read
def read(path: str | os.PathLike, units: str = "auto", *, verbose: bool = False,
         triangulate: bool = True) -> pv.PolyData:
    """Read a mesh file into a ``pv.PolyData`` in millimetres.

    Parameters
    ----------
    path : str or os.PathLike
        PLY, OBJ, STL, OFF, VTK, VTP, VTU, glTF or GLB file.
    units : {"auto", "um", "mm", "cm", "m"} or float
        Unit of the file's coordinates. ``"auto"`` uses the unit the file states (files written
        by stelaevis say mm; glTF is metres by specification, trusted only when the object is
        then between 5 mm and 20 m across, :data:`PLAUSIBLE_MM`) and otherwise guesses from the
        bounding-box diagonal d in file units: d < 10 → metres, else millimetres (centimetres
        are never guessed). The guess is announced with a ``UserWarning`` (and printed when
        ``verbose``) and recorded (``units_guessed`` in the source record). ``"µm"`` is
        accepted for ``"um"``. A number (or a string holding one, optionally followed by
        ``mm``) is a free scale factor: the millimetres per file unit (e.g. 0.0102 for a scan
        stored in units of 10.2 µm).
    verbose : bool
        Print what was read and the unit decision.
    triangulate : bool
        Fan-triangulate polygons (default). Cell arrays follow their polygon.

    Returns
    -------
    pyvista.PolyData
        Points scaled to mm; point arrays for every extra vertex property (``RGB`` uint8 (N, 3)
        for colours, ``Normals``, texture coordinates, ``confidence``...); field data
        ``stelaevis_source`` with path, SHA-256, file unit and scale.

    Raises
    ------
    MeshFileError
        Missing, unreadable, empty, truncated or corrupted file, unknown format, NaN/inf
        coordinates, face indices out of range, points without faces.

    Notes
    -----
    Scale to mm: ``x_mm = s · x_file`` with s = 0.001 (µm), 1 (mm), 10 (cm), 1000 (m), or the
    factor given.
    """
    path = os.fspath(path)
    units = _check_units(units)
    ext = _check_path_readable(path)
    raw = _read_raw(path, ext)
    try:
        mesh, stats = _finish(path, raw, triangulate=triangulate)
    except MemoryError:
        raise fail(path, "not enough memory for this mesh",
                   "close other programs or decimate the mesh") from None
    except (ValueError, IndexError, TypeError, OverflowError) as exc:
        raise fail(path, f"is corrupted ({type(exc).__name__}: {exc})",
                   "export the mesh again") from None
    file_unit, scale, guessed, diag, why = _decide_units(path, raw, mesh, units)
    if scale != 1.0:
        mesh.points = np.asarray(mesh.points) * np.asarray(scale, dtype=mesh.points.dtype)
    provenance.set_source(mesh, path=path, sha256=provenance.sha256_file(path),
                          file_unit=file_unit, scale_to_mm=scale)
    src = provenance.source(mesh)
    src["units_guessed"] = bool(guessed)
    src["diagonal_file_units"] = diag
    if guessed:
        src["units_reason"] = why
    src["format"] = READ_FORMATS[ext]
    mesh.field_data[provenance.SOURCE_KEY] = np.array([json.dumps(src)])
    msg = (f"read {path}: {mesh.n_points:,} vertices, {mesh.n_cells:,} faces"
           f"{stats}; unit {file_unit}{' (guessed)' if guessed else ''}, ×{scale:g} to mm")
    log.info(msg)
    if verbose:
        print(msg)
    return mesh


def _check_units(units) -> str:
    unit, _ = parse_units(units)
    return unit


def parse_units(units: str | float) -> tuple[str, float | None]:
    """A ``units`` argument as ``(name, factor to mm)``.

    Parameters
    ----------
    units : str or float
        ``"auto"``, a unit name (``"um"``/``"µm"``, ``"mm"``, ``"cm"``, ``"m"``), or a free scale
        factor in mm per file unit: a positive number, or a string holding one (``"0.0102"``,
        ``"0.0102 mm"``).

    Returns
    -------
    name : str
        ``"auto"``, the unit name, or the factor written as ``"<factor> mm"``.
    factor : float or None
        Millimetres per file unit (None for ``"auto"``).

    Raises
    ------
    InvalidParameterError
        Anything else, with the accepted forms.
    """
    if isinstance(units, (int, float, np.integer, np.floating)) and not isinstance(units, bool):
        factor = float(units)
    else:
        u = str(units).strip().lower()
        u = UNIT_ALIASES.get(u, u)
        if u == "auto":
            return "auto", None
        if u in UNITS:
            return u, UNITS[u]
        num = u[:-2].strip() if u.endswith("mm") else u
        num = num.lstrip("×x* ").strip()
        try:
            factor = float(num)
        except ValueError:
            raise InvalidParameterError(
                f"units={units!r}: use 'auto', 'um' (µm), 'mm', 'cm', 'm', or a scale factor "
                "in mm per file unit (e.g. 0.0102)") from None
    if not np.isfinite(factor) or factor <= 0:
        raise InvalidParameterError(
            f"units={units!r}: a scale factor must be a positive number of mm per file unit")
    named = next((k for k, v in UNITS.items() if v == factor), None)
    return (named or f"{factor:.6g} mm"), factor


def _check_path_readable(path: str) -> str:
    if not os.path.lexists(path):
        raise fail(path, "file not found", "check the path and the spelling")
    if os.path.isdir(path):
        raise fail(path, "is a directory, not a mesh file", "give the path of a mesh file inside")
    try:
        regular = stat.S_ISREG(os.stat(path).st_mode)
    except PermissionError:
        raise fail(path, "permission denied: the file cannot be read",
                   "ask the file's owner for read access, or copy it somewhere readable") from None
    except OSError as exc:
        raise fail(path, f"cannot be opened ({exc.strerror or exc})") from None
    if not regular:  # a FIFO or device would block or never end
        raise fail(path, "is not a regular file (a pipe, socket or device)",
                   "save the mesh to a file first")
    ext = os.path.splitext(path)[1].lower()
    if ext in POINT_CLOUDS:
        raise fail(path, f"'{ext}' is a point-cloud format: points without faces, and "
                   "stelaevis needs a triangle surface", FIX_RECONSTRUCT)
    if ext not in READ_FORMATS:
        raise fail(path, f"unknown file extension {ext or '(none)'!r}",
                   f"supported formats: {_supported(READ_FORMATS)}")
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
    return ext


def _read_raw(path: str, ext: str) -> RawMesh:
    from stelaevis.io import _formats as _io_formats
    from stelaevis.io import _obj as _io_obj
    from stelaevis.io import _ply as _io_ply
    readers = {".ply": _io_ply.read_ply, ".obj": _io_obj.read_obj,
               ".stl": _io_formats.read_stl, ".off": _io_formats.read_off,
               ".vtk": _io_formats.read_vtk, ".vtp": _io_formats.read_vtk,
               ".vtu": _io_formats.read_vtk, ".gltf": _io_formats.read_gltf,
               ".glb": _io_formats.read_gltf}
    try:
        return readers[ext](path)
    except MeshFileError:
        raise
    except MemoryError:
        raise fail(path, "not enough memory to read this file",
                   "close other programs or decimate the mesh") from None
    except PermissionError:
        raise fail(path, "permission denied: the file cannot be read",
                   "ask the file's owner for read access") from None
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, UnicodeDecodeError,
            OSError, EOFError, RecursionError, AttributeError, ZeroDivisionError) as exc:
        raise fail(path, f"is corrupted or not a valid {READ_FORMATS[ext]} file "
                   f"({type(exc).__name__}: {exc})",
                   "export the mesh again from the scanning software") from None


def _finish(path: str, raw: RawMesh, *, triangulate: bool):
    """Check a RawMesh and make the PolyData (file units)."""
    import pyvista as pv

    P = np.asarray(raw.points)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise fail(path, "contains no vertices", "the file is empty or not a mesh")
    if P.dtype not in (np.float32, np.float64):
        P = P.astype(np.float64)
    finite = np.isfinite(P).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise fail(path, f"{_count(len(bad), 'vertex', 'vertices')} with NaN or infinite "
                   f"coordinates (first: vertex {bad[0]})",
                   "repair or re-export the mesh, e.g. remove those vertices in MeshLab")
    if raw.n_faces == 0:
        raise fail(path, f"has {len(P):,} points but no faces: it is a point cloud, and "
                   "stelaevis needs a triangle surface", FIX_RECONSTRUCT)
    sizes = np.asarray(raw.face_sizes, dtype=np.int64)
    conn = np.asarray(raw.face_conn, dtype=np.int64)
    if np.any(sizes < 0) or int(sizes.sum()) != len(conn):
        raise fail(path, "its face list is inconsistent (polygon sizes do not match the "
                   "number of indices)", "the file is corrupted: export it again")
    if len(conn) and (conn.min() < 0 or conn.max() >= len(P)):
        bad = np.flatnonzero((conn < 0) | (conn >= len(P)))
        raise fail(path, f"{_count(len(bad), 'face corner', 'face corners')} referring to "
                   "vertices that do not exist "
                   f"(index {conn[bad[0]]}, but the file has {len(P):,} vertices)",
                   "the file is corrupted: export it again")
    stats = ""
    small = sizes < 3
    if small.any():
        warnings.warn(f"{path}: dropped {int(small.sum()):,} faces with fewer than 3 vertices",
                      UserWarning, stacklevel=3)
    if triangulate:
        tris, src = fan_triangulate(sizes, conn)
        n_poly = int((sizes > 3).sum())
        if n_poly:
            stats = f" ({n_poly:,} polygons triangulated)"
        if len(tris) == 0:
            raise fail(path, "has no faces with 3 or more vertices",
                       "stelaevis needs a triangle surface: reconstruct or re-export it")
        mesh = pv.PolyData.from_regular_faces(P, tris)
    else:
        keep = ~small
        src = np.flatnonzero(keep)
        starts = (np.cumsum(sizes) - sizes)[keep]
        from stelaevis.io._common import ranges

        flat = np.insert(conn[ranges(starts, sizes[keep])],
                         np.cumsum(sizes[keep]) - sizes[keep], sizes[keep])
        mesh = pv.PolyData(P, faces=flat)
    for key, arr in raw.point_data.items():
        mesh.point_data[key] = arr
    if raw.texture and raw.texture in mesh.point_data.keys():
        mesh.point_data.active_texture_coordinates_name = raw.texture
    for key, arr in raw.cell_data.items():
        arr = np.asarray(arr)
        if len(arr) == len(sizes):
            mesh.cell_data[key] = arr[src]
    for key, val in raw.field_data.items():
        mesh.field_data[key] = np.atleast_1d(np.asarray(val))
    return mesh, stats


def _count(n: int, one: str, many: str) -> str:
    return f"{n:,} {one if n == 1 else many}"


def _decide_units(path, raw: RawMesh, mesh, units: str):
    pts = np.asarray(mesh.points)
    with np.errstate(over="ignore", invalid="ignore"):  # absurd coordinates give inf: fine
        ext = (pts.max(axis=0) - pts.min(axis=0)).astype(np.float64) if len(pts) else np.zeros(3)
        diag = float(np.sqrt(np.sum(ext * ext)))
    if units != "auto":
        return units, parse_units(units)[1], False, diag, ""
    why_not = ""
    if raw.file_unit in UNITS:
        size = diag * UNITS[raw.file_unit]
        if raw.file_unit == "mm" or PLAUSIBLE_MM[0] <= size <= PLAUSIBLE_MM[1]:
            return raw.file_unit, UNITS[raw.file_unit], False, diag, ""
        why_not = (f"the file says '{raw.file_unit}', but the object would then be "
                   f"{size / 1000:.4g} m across; ")
    unit, why = guess_units(diag)
    why = why_not + why
    msg = (f"{path}: units not given, guessed '{unit}' ({why}); everything is converted to mm "
           f"(×{UNITS[unit]:g}). Pass units='um'|'mm'|'cm'|'m' or a factor in mm per file unit "
           "(--units on the command line) if wrong")
    warnings.warn(msg, UserWarning, stacklevel=3)
    if diag > AUTO_SUSPICIOUS_ABOVE:
        warnings.warn(f"{path}: the mesh is {diag:.3g} units across: georeferenced "
                      "coordinates or micrometres? stelaevis centres before ray casting, but "
                      "check the unit", UserWarning, stacklevel=3)
    return unit, UNITS[unit], True, diag, why


def guess_units(diagonal: float) -> tuple[str, str]:
    """The ``units="auto"`` rule: the unit guessed from a bounding-box diagonal (file units).

    Carved stones and sherds are between ~1 cm and ~10 m across. A diagonal below 10 is
    implausible in mm (under 1 cm) and plausible in metres (under 10 m), so it is taken as
    metres; anything else as millimetres. Centimetres cannot be told apart from millimetres by
    size and are never guessed.

    Parameters
    ----------
    diagonal : float
        Bounding-box diagonal in the file's units.

    Returns
    -------
    unit : str
        ``"m"`` or ``"mm"``.
    reason : str
        Why, in words (for the announcement).
    """
    if diagonal < AUTO_METRES_BELOW:
        return "m", f"bounding-box diagonal {diagonal:.3g} < {AUTO_METRES_BELOW:g}"
    return "mm", f"bounding-box diagonal {diagonal:.3g} >= {AUTO_METRES_BELOW:g}"


# ----------------------------------------------------------------------------------- rescale
def rescale(mesh: pv.PolyData, factor: float | None = None, *, a: ArrayLike | None = None,
            b: ArrayLike | None = None, length: float | None = None) -> pv.PolyData:
    """Scale a mesh whose unit was wrong: by a factor, or from a known distance.

    Parameters
    ----------
    mesh : pyvista.PolyData
        The mesh as read (its coordinates taken as mm).
    factor : float, optional
        Multiply every coordinate by this (e.g. 0.001 for a file read as mm that was in µm).
    a, b : (3,) array_like, optional
        Two points on the mesh (mm, as it is now) whose true distance is known.
    length : float, optional
        The true distance between ``a`` and ``b`` in mm; the factor is then
        ``length / |b - a|``. Give either ``factor`` or ``a``, ``b`` and ``length``.

    Returns
    -------
    pyvista.PolyData
        A scaled copy (about the origin; point arrays kept, ``Normals`` unchanged since a
        uniform scale keeps directions). Its source record's ``scale_to_mm`` and ``file_unit``
        are updated (the file re-read with ``units=file_unit`` gives the same coordinates) and
        the provenance records the factor and, from a known distance, the points and length.

    Raises
    ------
    InvalidParameterError
        Neither or both ways given, a factor that is not a positive number, two equal points.

    Notes
    -----
    ``x' = s · x`` with ``s = factor`` or ``s = L / |b − a|``.
    """
    known = (a is not None, b is not None, length is not None)
    if factor is not None and any(known):
        raise InvalidParameterError("rescale: give either factor, or a, b and length, not both")
    params: dict = {}
    if factor is None:
        if not all(known):
            raise InvalidParameterError(
                "rescale: give factor, or the two points a, b and their true length in mm")
        pa, pb = (np.asarray(x, dtype=np.float64).reshape(-1) for x in (a, b))
        if pa.shape != (3,) or pb.shape != (3,):
            raise InvalidParameterError("rescale: a and b must be points (x, y, z) in mm")
        d = float(np.linalg.norm(pb - pa))
        true = float(length)
        if not np.isfinite(true) or true <= 0:
            raise InvalidParameterError(
                f"rescale: length must be a positive distance in mm, got {length!r}")
        if not d > 0:
            raise InvalidParameterError("rescale: the two points are the same: pick two "
                                        "points apart")
        factor = true / d
        params = {"a": pa.tolist(), "b": pb.tolist(), "measured_length": d, "length": true}
    try:
        factor = float(factor)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"rescale: factor must be a number, got {factor!r}") \
            from None
    if not np.isfinite(factor) or factor <= 0:
        raise InvalidParameterError(f"rescale: factor must be a positive number, got {factor!r}")
    out = mesh.copy()
    out.points = np.asarray(mesh.points) * np.asarray(factor, dtype=mesh.points.dtype)
    src = provenance.source(mesh)
    if src is not None:
        scale = float(src.get("scale_to_mm") or 1.0) * factor
        named = next((k for k, v in UNITS.items() if abs(v - scale) <= 1e-12 * v), None)
        src = {**src, "scale_to_mm": scale, "file_unit": named or f"{scale:.6g} mm",
               "units_guessed": False, "rescaled": True}
        out.field_data[provenance.SOURCE_KEY] = np.array([json.dumps(src)])
    return provenance.stamp(out, "rescale", {"factor": factor, **params}, source_mesh=mesh)


# ------------------------------------------------------------------------------------- write
def write(mesh: pv.PolyData, path: str | os.PathLike, *, overwrite: bool = False,
          binary: bool = True) -> str:
    """Write a mesh atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Coordinates in mm (written as they are; glTF is written in metres as its specification
        requires).
    path : str or os.PathLike
        ``.ply`` (scalars as float/uchar/int properties, ``RGB`` as ``red green blue`` uchar,
        provenance as comments), ``.vtp`` (keeps everything, field data included), ``.glb`` /
        ``.gltf`` (``RGB`` as ``COLOR_0``, scalars as ``_NAME`` attributes), ``.obj`` (colours
        on ``v`` lines), ``.stl``, ``.off``.
    overwrite : bool
        Replace an existing file. Without it an existing file, and in particular the file the
        mesh was read from, is never touched.
    binary : bool
        Binary PLY/STL (default) or ASCII.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    MeshFileError
        Existing file without ``overwrite``, unknown extension, a folder that does not exist,
        or an array that cannot be written; no partial file is left.
    """
    from stelaevis.io import _formats as _io_formats
    from stelaevis.io import _obj as _io_obj
    from stelaevis.io import _ply as _io_ply
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in WRITE_FORMATS:
        raise fail(path, f"cannot write extension {ext or '(none)'!r}",
                   f"use one of: {_supported(WRITE_FORMATS)}")
    mesh = _as_polydata(path, mesh)
    src = provenance.source(mesh) or {}
    if os.path.exists(path) and not overwrite:
        if src.get("path") and os.path.exists(src["path"]) and \
                os.path.samefile(src["path"], path):
            raise fail(path, "is the file this mesh was read from; refusing to overwrite it",
                       "write to another file, or pass overwrite=True (--overwrite)")
        raise fail(path, "already exists; refusing to overwrite it",
                   "choose another name, or pass overwrite=True (--overwrite)")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise fail(path, f"folder {folder} does not exist", "create it first")
    writers = {".ply": lambda m, t: _io_ply.write_ply(m, t, binary=binary),
               ".vtp": _io_formats.write_vtp,
               ".glb": lambda m, t: _io_formats.write_gltf(m, t, glb=True),
               ".gltf": lambda m, t: _io_formats.write_gltf(m, t, glb=False),
               ".obj": _io_obj.write_obj,
               ".stl": lambda m, t: _io_formats.write_stl(m, t, binary=binary),
               ".off": _io_formats.write_off}
    _warn_dropped(path, mesh, ext)
    try:
        with atomic_output(path, suffix=ext) as tmp:
            writers[ext](mesh, tmp)
    except MeshFileError:
        raise
    except PermissionError:
        raise fail(path, "permission denied: cannot write here",
                   "choose a folder you can write to") from None
    except OSError as exc:
        raise fail(path, f"could not be written ({exc.strerror or exc})",
                   "check free disk space and permissions") from None
    except (ValueError, TypeError, OverflowError) as exc:
        raise fail(path, f"could not be written: an array cannot be stored in "
                   f"{WRITE_FORMATS[ext]} ({type(exc).__name__}: {exc})",
                   "remove or convert that array (numbers only), or write VTP") from None
    return path


#: point arrays each lossy format keeps (everything else is dropped with a warning)
_KEEPS = {".obj": {names.RGB}, ".off": {names.RGB}, ".stl": set()}


def _warn_dropped(path, mesh, ext: str) -> None:
    if ext not in _KEEPS:
        return
    tc = mesh.point_data.active_texture_coordinates_name if ext == ".obj" else None
    lost = [k for k in mesh.point_data.keys()
            if k not in _KEEPS[ext] and k != "Normals" and k != tc]
    lost += [f"{k} (cells)" for k in mesh.cell_data.keys() if not (ext == ".obj" and
                                                                   k == "group")]
    if lost:
        warnings.warn(f"{path}: {WRITE_FORMATS[ext]} cannot store the arrays {lost}; they are "
                      "not written (write PLY or VTP to keep them)", UserWarning, stacklevel=3)


def _as_polydata(path, mesh):
    import pyvista as pv

    if isinstance(mesh, pv.PolyData):
        return mesh
    if hasattr(mesh, "extract_surface"):
        return mesh.extract_surface()
    raise fail(path, f"cannot write a {type(mesh).__name__}", "pass a pyvista.PolyData")

