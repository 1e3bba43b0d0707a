"""The profile drawing of an axially symmetric sherd (:func:`stelaevis.relief.write_profile`).

The profile is a list of polylines (radius r from the axis, height z, mm) in the standard
drawing position (ALGORITHMS.md §B7): SVG at true scale (1 user unit = 1 mm, ``width``/
``height`` in mm so it prints at 1:1) with the section on the right of the dash-dotted axis, or
CSV with columns ``polyline, r_mm, z_mm``. :data:`WRITERS` maps the extension to the writer.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence

import numpy as np

from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.fileutil import refuse_existing

__all__ = ["WRITERS", "sherd_profile_csv", "sherd_profile_svg", "write_sherd_profile"]


def sherd_profile_csv(polylines, path: str, *, margin: float = 5.0) -> str:
    """CSV ``polyline, r_mm, z_mm`` (4 decimals) of (K, 2) polylines; ``margin`` unused."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(["polyline", "r_mm", "z_mm"])
        for k, pl in enumerate(polylines):
            for rr, zz in pl:
                wr.writerow([k, f"{rr:.4f}", f"{zz:.4f}"])
    return path


def sherd_profile_svg(polylines, path: str, *, margin: float = 5.0) -> str:
    """SVG at true scale of (K, 2) polylines (r, z).

    X = margin + r, up = +z (the rim), the axis dash-dotted at r = 0; ``margin`` in mm.
    """
    if polylines:
        allp = np.vstack(polylines)
        rmax, zmin, zmax = float(allp[:, 0].max()), float(allp[:, 1].min()), float(
            allp[:, 1].max())
    else:
        rmax, zmin, zmax = 1.0, 0.0, 1.0
    W = rmax + 2 * margin
    H = (zmax - zmin) + 2 * margin

    def X(rr):
        return margin + rr

    def Y(zz):
        return margin + (zmax - zz)

    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.3f}mm" height="{H:.3f}mm" '
        f'viewBox="0 0 {W:.3f} {H:.3f}">',
        "<!-- stelaevis sherd profile: 1 unit = 1 mm; x = radius from the axis, up = rim -->",
        f'<line x1="{X(0):.3f}" y1="{Y(zmax) - margin / 2:.3f}" x2="{X(0):.3f}" '
        f'y2="{Y(zmin) + margin / 2:.3f}" stroke="black" stroke-width="0.18" '
        'stroke-dasharray="4 1 1 1"/>',
    ]
    for pl in polylines:
        pts = " ".join(f"{X(rr):.3f},{Y(zz):.3f}" for rr, zz in pl)
        parts.append(f'<polyline points="{pts}" fill="none" stroke="black" '
                     'stroke-width="0.35"/>')
    parts.append("</svg>")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(parts) + "\n")
    return path


#: the writer of each file extension (:func:`write_sherd_profile`)
WRITERS = {".csv": sherd_profile_csv, ".svg": sherd_profile_svg}


def write_sherd_profile(polylines: Sequence[np.ndarray], path: str | os.PathLike, *,
                        margin: float = 5.0, overwrite: bool = False) -> str:
    """Write profile polylines (a list of (K, 2) arrays r, z in mm) as .svg or .csv.

    An existing file is replaced only with ``overwrite``.

    Parameters
    ----------
    polylines : list of (K, 2) arrays
        Profile polylines (r, z) in mm.
    path : str or os.PathLike
        ``.svg`` (true scale) or ``.csv``.
    margin : float
        SVG paper margin, mm.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Another extension.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    writer = WRITERS.get(ext)
    if writer is None:
        raise InvalidParameterError(f"{path}: the profile is written as .svg or .csv, not "
                                    f"{ext or 'no extension'!r}")
    refuse_existing(path, overwrite)
    return writer(polylines, path, margin=margin)
