"""Tables of figures (one row per region, e.g. :func:`stelaevis.relief.write_relief_table`).

CSV or JSON, chosen by the file name's extension (:data:`WRITERS`).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable, Sequence

from stelaevis._core import provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.fileutil import refuse_existing

__all__ = ["WRITERS", "write_table"]


def _csv(rows, path, columns, key, meta):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        wr = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        wr.writeheader()
        for row in rows:
            wr.writerow(row)


def _json(rows, path, columns, key, meta):
    doc = {"unit": "mm", key: rows}
    doc.update(meta() if callable(meta) else (meta or {}))
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, default=provenance._json_default)


#: the writer of each file extension (:func:`write_table`)
WRITERS = {".csv": _csv, ".json": _json}


def write_table(rows: list[dict], path: str | os.PathLike, *, columns: Sequence[str],
                key: str = "regions", meta: dict | Callable[[], dict] | None = None,
                overwrite: bool = False) -> str:
    """Write rows of figures as CSV (``.csv``) or JSON (``.json``).

    Parameters
    ----------
    rows : list of dict
        One dict per row.
    path : str or os.PathLike
    columns : sequence of str
        CSV columns, in order (other keys of the rows are left out of the CSV).
    key : str
        JSON: the rows go under this key, after ``"unit": "mm"``.
    meta : dict, or a callable returning one, optional
        JSON only: more top-level entries (e.g. provenance); a callable is called only when a
        JSON file is written.
    overwrite : bool
        Replace an existing file (default: refuse, :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str : the path written.

    Raises
    ------
    InvalidParameterError
        Another extension.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    writer = WRITERS.get(ext)
    if writer is None:
        raise InvalidParameterError(f"{path}: the table is written as .csv or .json, not "
                                    f"{ext or 'no extension'!r}")
    refuse_existing(path, overwrite)
    writer(rows, path, list(columns), key, meta)
    return path
