"""Files of a line drawing (the polylines of :func:`stelaevis.dor.relief_edges`).

* :func:`write_lines` — the 3-D polylines as ``.vtp`` (every point array kept) or ``.obj``
  (``v`` and ``l`` records, mm);
* :func:`drawing_svg` — an orthographic, true-scale SVG of the polylines seen along given image
  axes (:func:`stelaevis.dor.lines_to_svg` chooses the axes from a named side or a direction,
  then calls it): the SVG's ``width``/``height`` are in mm and one user unit is 1 mm on paper,
  back-facing runs are dropped (``surface_normal``), stroke widths follow the strength.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names as N
from stelaevis._core.errors import MeshFileError
from stelaevis._core.fileutil import atomic_write, atomic_write_text, refuse_existing
from stelaevis.documents._common import length_label, nice_length

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["drawing_svg", "line_cells", "svg_target", "write_lines"]


def line_cells(lines) -> list[np.ndarray]:
    """Point-index arrays of every polyline/line cell of a PolyData."""
    arr = np.asarray(lines.lines)
    out = []
    i = 0
    while i < len(arr):  # one step per polyline, not per point
        n = int(arr[i])
        out.append(arr[i + 1:i + 1 + n])
        i += n + 1
    return out


def write_lines(lines: pv.PolyData, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write polylines to ``.vtp`` (all arrays) or ``.obj`` (``v`` and ``l`` records, mm).

    Parameters
    ----------
    lines : pyvista.PolyData
        Polylines, mm (:func:`stelaevis.relief_edges`).
    path : str or os.PathLike
        ``.vtp`` (every point array kept) or ``.obj`` (``v`` and ``l`` records).
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written (atomically).

    Raises
    ------
    MeshFileError
        Unknown extension, or the file exists and ``overwrite`` is False.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".vtp", ".obj"):
        raise MeshFileError(path, f"cannot write lines as {ext or 'no extension'!r}",
                            "use .vtp (keeps the strength array) or .obj")
    refuse_existing(path, overwrite)

    def write(tmp: str) -> None:
        if ext == ".vtp":
            lines.save(tmp)
            return
        P = np.asarray(lines.points)
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write("# stelaevis line drawing, units mm\n")
            np.savetxt(fh, P, fmt="v %.6f %.6f %.6f")
            for c in line_cells(lines):
                fh.write("l " + " ".join(str(int(i) + 1) for i in c) + "\n")

    return atomic_write(path, write)


def svg_target(path, *, overwrite: bool = False) -> str:
    """``path`` as a string once it is a usable ``.svg`` target.

    Raises
    ------
    MeshFileError
        The name does not end with .svg, or the file exists and ``overwrite`` is False.
    """
    path = os.fspath(path)
    if not path.lower().endswith(".svg"):
        raise MeshFileError(path, "not an .svg file name", "end the name with .svg")
    return refuse_existing(path, overwrite)


def drawing_svg(lines: pv.PolyData, path: str | os.PathLike, *,
                axes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                view: str | Sequence[float] = "front", scale: float = 1.0,
                cull_back: bool = True, stroke: tuple[float, float] = (0.1, 0.5),
                margin: float = 5.0, scale_bar: bool = True, overwrite: bool = False) -> str:
    """Orthographic, true-scale SVG of 3-D polylines along given image axes.

    Parameters
    ----------
    lines : pyvista.PolyData
        Polylines, mm; optional point arrays ``strength`` (stroke widths) and
        ``surface_normal`` (back-face culling).
    path : str
        The ``.svg`` file (checked by :func:`svg_target`).
    axes : (a_u, a_v, d), optional
        Image right, image up and viewing direction (unit 3-vectors); default x, y, −z.
    view : str or 3-vector
        How the view was asked for, recorded in the SVG's ``<desc>``.
    scale : float
        Paper mm per object mm (> 0).
    cull_back : bool
        Drop the runs of a polyline whose surface normal faces away from the viewer (n·d ≥ 0).
    stroke : (min, max)
        Stroke widths in paper mm, scaled linearly with each run's mean strength up to the 95th
        percentile.
    margin : float
        Paper margin, mm.
    scale_bar : bool
        Draw a labelled scale bar (object mm) at the bottom left.
    overwrite : bool
        Replace an existing file (default: refuse, :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str : the path written.

    Raises
    ------
    MeshFileError
        Not an ``.svg`` name, or the file exists and ``overwrite`` is False.
    """
    path = svg_target(path, overwrite=overwrite)
    P = np.asarray(lines.points, dtype=np.float64)
    a_u, a_v, d = axes if axes is not None else (
        np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, -1.0]))
    X = P @ a_u * scale
    Y = P @ a_v * scale
    has_s = N.EDGE_STRENGTH in lines.point_data.keys()
    S = np.asarray(lines.point_data[N.EDGE_STRENGTH]) if has_s else np.ones(len(P))
    facing = np.ones(len(P), dtype=bool)
    if cull_back and N.SURFACE_NORMAL in lines.point_data.keys():
        facing = np.asarray(lines.point_data[N.SURFACE_NORMAL]) @ d < 0
    cells = line_cells(lines) if len(P) else []
    x0 = X.min() if len(P) else 0.0
    y1 = Y.max() if len(P) else 0.0
    W = (X.max() - x0 if len(P) else 0.0) + 2 * margin
    H = (y1 - Y.min() if len(P) else 0.0) + 2 * margin + (8.0 if scale_bar else 0.0)
    smax = float(np.percentile(S, 95)) if len(S) else 1.0
    smax = smax if smax > 0 else 1.0
    body = []
    for c in cells:
        # split the polyline where it turns away from the viewer
        runs = np.split(c, np.flatnonzero(~facing[c]) + 0) if cull_back else [c]
        for run in runs:
            run = run[facing[run]]
            if len(run) < 2:
                continue
            frac = min(float(S[run].mean()) / smax, 1.0)
            w = stroke[0] + (stroke[1] - stroke[0]) * frac
            pts = " ".join(f"{X[i] - x0 + margin:.3f},{y1 - Y[i] + margin:.3f}" for i in run)
            body.append(f'<polyline points="{pts}" stroke-width="{w:.3f}"/>')
    if scale_bar:
        obj_len = nice_length(max((W - 2 * margin) / scale * 0.25, 1.0 / scale))
        L = obj_len * scale
        yb = H - 4.0
        body.append(f'<line x1="{margin:.3f}" y1="{yb:.3f}" x2="{margin + L:.3f}" y2="{yb:.3f}" '
                    f'stroke-width="0.5"/>')
        body.append(f'<text x="{margin:.3f}" y="{yb - 1.0:.3f}" font-size="3" '
                    f'font-family="sans-serif" stroke="none" fill="black">'
                    f'{length_label(obj_len)}</text>')
    svg = (f'<?xml version="1.0" encoding="UTF-8"?>\n'
           f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.3f}mm" height="{H:.3f}mm" '
           f'viewBox="0 0 {W:.3f} {H:.3f}">\n'
           f'<desc>stelaevis line drawing; 1 user unit = 1 mm on paper; scale {scale:g} paper mm '
           f'per object mm; view {view if isinstance(view, str) else list(map(float, view))}'
           f'</desc>\n'
           f'<g fill="none" stroke="black" stroke-linecap="round" stroke-linejoin="round">\n'
           + "\n".join(body) + "\n</g>\n</svg>\n")
    return atomic_write_text(path, svg)
