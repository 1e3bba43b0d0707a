"""Provenance: every output records its parameters, unit, software version and input hash.

A mesh read by :func:`stelaevis.read` carries a ``stelaevis_source`` field-data entry (path, file
SHA-256, unit of the file, scale to mm). Each PyVista-facing function calls :func:`stamp` on the
mesh it returns, appending one entry to the ``stelaevis_provenance`` list (JSON in field data,
copied to PLY comments, glTF extras, TIFF descriptions and JSON sidecars by the writers).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from typing import Any

import numpy as np

from stelaevis._core import names
from stelaevis._version import __version__

SOURCE_KEY = names.SOURCE
HISTORY_KEY = names.HISTORY
UNIT = "mm"


def sha256_file(path: str | os.PathLike, block: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            data = fh.read(block)
            if not data:
                break
            h.update(data)
    return h.hexdigest()


def geometry_hash(mesh) -> str:
    """SHA-256 of a mesh's points and connectivity (for meshes not read from a file).

    The one geometry hash (:func:`stelaevis._core.context.geometry_hash`), so a mesh context's
    ``geometry_hash`` is this value for a triangle surface.
    """
    from stelaevis._core.context import geometry_hash as _hash

    return _hash(mesh.points, getattr(mesh, "faces", None))


def _get_json(mesh, key: str):
    return names.read_json(mesh, key)


def _set_json(mesh, key: str, value) -> None:
    names.write_json(mesh, key, value, default=_json_default)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return str(obj)


def set_source(mesh, *, path: str | None, sha256: str | None, file_unit: str, scale_to_mm: float):
    """Record where a mesh came from (called by the reader)."""
    _set_json(
        mesh,
        SOURCE_KEY,
        {
            "path": None if path is None else os.path.abspath(path),
            "sha256": sha256,
            "file_unit": file_unit,
            "scale_to_mm": float(scale_to_mm),
            "unit": UNIT,
        },
    )


def source(mesh) -> dict | None:
    """The ``stelaevis_source`` record of a mesh, or None."""
    return _get_json(mesh, SOURCE_KEY)


def input_hash(mesh, *, geometry_hash: str | None = None) -> str:
    """The input's SHA-256.

    The file hash when the mesh was read from a file, else its geometry (``geometry_hash``: that
    hash if the caller already has it, e.g. from the mesh's context).
    """
    src = source(mesh)
    if src and src.get("sha256"):
        return src["sha256"]
    return _geometry_hash(mesh) if geometry_hash is None else geometry_hash


_geometry_hash = geometry_hash


def history(mesh) -> list[dict]:
    """All provenance entries recorded on a mesh, oldest first."""
    return list(_get_json(mesh, HISTORY_KEY) or [])


def entry(operation: str, params: dict[str, Any], *, source_mesh=None, outputs=None,
          geometry_hash: str | None = None) -> dict:
    """One provenance entry (also used for raster/table sidecars).

    ``geometry_hash``: the source mesh's geometry hash if the caller has it already (its mesh
    context's), so it is not computed again.
    """
    e = {
        "operation": operation,
        "software": "stelaevis",
        "version": __version__,
        "unit": UNIT,
        "parameters": json.loads(json.dumps(params, default=_json_default)),
        "time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if source_mesh is not None:
        e["input_sha256"] = input_hash(source_mesh, geometry_hash=geometry_hash)
        src = source(source_mesh)
        if src:
            e["input_path"] = src.get("path")
    if outputs:
        e["outputs"] = list(outputs)
    return e


def stamp(mesh, operation: str, params: dict[str, Any], *, source_mesh=None, outputs=None,
          geometry_hash: str | None = None):
    """Append a provenance entry to ``mesh`` (in place) and return the mesh.

    ``source_mesh`` is the input the result was computed from; its source record and history are
    carried over so the output stays traceable to the file. ``geometry_hash``: the source's
    geometry hash if already known (see :func:`entry`).
    """
    if source_mesh is not None and source_mesh is not mesh:
        src = source(source_mesh)
        if src is not None and source(mesh) is None:
            _set_json(mesh, SOURCE_KEY, src)
        if not history(mesh):
            prior = history(source_mesh)
            if prior:
                _set_json(mesh, HISTORY_KEY, prior)
    hist = history(mesh)
    hist.append(entry(operation, params, source_mesh=source_mesh or mesh, outputs=outputs,
                      geometry_hash=geometry_hash))
    _set_json(mesh, HISTORY_KEY, hist)
    return mesh


def record(mesh) -> dict:
    """Everything known about how ``mesh`` was made: source and history (for sidecars)."""
    return {
        "software": "stelaevis",
        "version": __version__,
        "unit": UNIT,
        "input_sha256": input_hash(mesh),
        "source": source(mesh),
        "history": history(mesh),
    }
