"""Documents of a cross section (:class:`stelaevis.measure.Section`): CSV, SVG, DXF, figures.

Every file is at true scale in the section plane's own 2-D coordinates (u, v) in mm
(ALGORITHMS.md §C4) and written atomically:

* CSV — one row per point: polyline, closed, index, u, v, x, y, z and, on the relief polyline,
  the relief profile (s, h);
* SVG — one user unit = 1 mm (``width``/``height`` in mm, so it prints at 1:1), v upward, the
  plane and the provenance as JSON in ``<metadata>``, a scale bar;
* DXF (R2010, $INSUNITS = mm) — the profile on layer PROFILE, the 3-D polylines on SECTION_3D;
* figures (PNG, PDF, ...) — :func:`plot_profile` (matplotlib, no pyplot).

:func:`save_profile` picks the writer from the file name's extension (:data:`WRITERS`).
The functions read the section's attributes only (``uv``, ``closed``, ``polylines``, the frame,
``relief``, ``length``, ``provenance``), so this module does not import the measure package.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.fileutil import atomic_write, refuse_existing
from stelaevis.documents._common import length_label, nice_length, write_text, xml_escape

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from stelaevis.measure.section import Section

__all__ = ["WRITERS", "plot_profile", "save_profile", "section_csv", "section_dxf",
           "section_svg"]


def section_csv(section: Section, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write a section as CSV.

    Columns polyline, closed, index, u_mm, v_mm, x_mm, y_mm, z_mm, relief_s_mm, relief_h_mm (the
    relief columns filled on the relief polyline only).

    Parameters
    ----------
    section : Section
        The cut (:func:`stelaevis.cross_section`, :func:`~stelaevis.measure.section_from_line`).
    path : str or os.PathLike
        The file to write.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written (atomically).

    Raises
    ------
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    rel = section.relief
    lines = ["polyline,closed,index,u_mm,v_mm,x_mm,y_mm,z_mm,relief_s_mm,relief_h_mm"]
    for k, (P, uv) in enumerate(zip(section.polylines, section.uv)):
        for i in range(len(P)):
            rs = rh = ""
            if rel is not None and rel.polyline == k:
                rs, rh = f"{rel.s[i]:.6f}", f"{rel.h[i]:.6f}"
            lines.append(f"{k},{int(section.closed[k])},{i},{uv[i, 0]:.6f},{uv[i, 1]:.6f},"
                         f"{P[i, 0]:.6f},{P[i, 1]:.6f},{P[i, 2]:.6f},{rs},{rh}")
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda p: write_text(p, text))


def section_svg(section: Section, path: str | os.PathLike, *, margin: float = 5.0,
                stroke: float = 0.25, scale_bar: bool = True, overwrite: bool = False) -> str:
    """SVG at true scale: one user unit = 1 mm (width/height given in mm), v upward.

    Parameters
    ----------
    section : Section
        The cut (:func:`stelaevis.cross_section`, :func:`~stelaevis.measure.section_from_line`).
    path : str or os.PathLike
        The file to write.
    margin : float
        Paper margin, mm.
    stroke : float
        Line width, mm (the scale bar is twice as wide).
    scale_bar : bool
        Draw a labelled scale bar (1, 2 or 5 × 10^k mm, about a quarter of the width).
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written (atomically).

    Raises
    ------
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    uvs = section.uv
    if uvs:
        allp = np.vstack(uvs)
        umin, vmin = allp.min(0)
        umax, vmax = allp.max(0)
    else:
        umin = vmin = 0.0
        umax = vmax = 1.0
    bar = nice_length(0.25 * (umax - umin)) if scale_bar else 0.0
    extra = 8.0 if scale_bar else 0.0
    W = (umax - umin) + 2 * margin
    H = (vmax - vmin) + 2 * margin + extra
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.4f}mm" height="{H:.4f}mm" '
           f'viewBox="0 0 {W:.4f} {H:.4f}">']
    meta = json.dumps({"unit": "mm", "origin": section.origin.tolist(),
                       "normal": section.normal.tolist(), "e_u": section.e_u.tolist(),
                       "e_v": section.e_v.tolist(), "provenance": section.provenance},
                      default=provenance._json_default)
    out.append("<metadata>" + xml_escape(meta) + "</metadata>")
    for k, uv in enumerate(uvs):
        x = uv[:, 0] - umin + margin
        y = vmax - uv[:, 1] + margin
        pts = " ".join(f"{a:.4f},{b:.4f}" for a, b in zip(x, y))
        tag = "polygon" if section.closed[k] else "polyline"
        out.append(f'<{tag} id="section{k}" points="{pts}" fill="none" stroke="black" '
                   f'stroke-width="{stroke}"/>')
    if scale_bar and bar > 0:
        y0 = H - extra / 2 - margin / 2
        out.append(f'<line x1="{margin}" y1="{y0:.4f}" x2="{margin + bar:.4f}" '
                   f'y2="{y0:.4f}" stroke="black" stroke-width="{2 * stroke}"/>')
        out.append(f'<text x="{margin + bar + 1:.4f}" y="{y0 + 1.2:.4f}" '
                   f'font-size="3.5" font-family="sans-serif">{length_label(bar)}</text>')
    out.append("</svg>")
    text = "\n".join(out) + "\n"
    return atomic_write(path, lambda p: write_text(p, text))


def section_dxf(section: Section, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write a section as DXF (R2010, $INSUNITS = mm).

    LWPOLYLINEs in the plane's (u, v) on layer PROFILE and the 3-D polylines in world
    coordinates on layer SECTION_3D.

    Parameters
    ----------
    section : Section
        The cut (:func:`stelaevis.cross_section`, :func:`~stelaevis.measure.section_from_line`).
    path : str or os.PathLike
        The file to write.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written (atomically).

    Raises
    ------
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    import ezdxf

    refuse_existing(path, overwrite)

    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 4  # millimetres
    doc.header["$MEASUREMENT"] = 1  # metric
    msp = doc.modelspace()
    doc.layers.add("PROFILE")
    doc.layers.add("SECTION_3D")
    for k, uv in enumerate(section.uv):
        msp.add_lwpolyline([tuple(p) for p in uv], close=bool(section.closed[k]),
                           dxfattribs={"layer": "PROFILE"})
        msp.add_polyline3d([tuple(p) for p in section.polylines[k]],
                           close=bool(section.closed[k]), dxfattribs={"layer": "SECTION_3D"})
    return atomic_write(path, lambda p: doc.saveas(p))


def plot_profile(section: Section, path: str | os.PathLike | None = None, *,
                 ax: Axes | Sequence[Axes] | None = None, relief: bool | None = None,
                 title: str | None = None, overwrite: bool = False
                 ) -> str | Axes | list[Axes]:
    """Plot a profile at true scale (equal axes, mm); optionally its relief profile below.

    Parameters
    ----------
    section : Section
        The cut (:func:`stelaevis.cross_section`, :func:`~stelaevis.measure.section_from_line`).
    path : str or os.PathLike, optional
        Save the figure there (PNG, PDF, SVG...; atomic write) and close it.
    ax : matplotlib Axes or a sequence of two, optional
        Draw into these axes instead (the second one, if given, gets the relief profile).
    relief : bool, optional
        Draw the relief profile (default: when the section has one and a second axes or a new
        figure is used).
    title : str, optional
        Title of the profile's axes (default: "cross section at true scale" and the length).
    overwrite : bool
        Replace an existing ``path`` (default: refuse).

    Returns
    -------
    str, Axes or list of Axes
        The path written, or the axes drawn into.

    Raises
    ------
    MeshFileError
        ``path`` exists and ``overwrite`` is False.
    """
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    if path is not None:
        refuse_existing(path, overwrite)
    rel = section.relief if relief is not False else None
    fig = None
    if ax is None:
        nrows = 2 if rel is not None else 1
        fig = Figure(figsize=(8, 3 * nrows + 1))
        axes = fig.subplots(nrows, 1, squeeze=False)
        axes = list(axes[:, 0])
    else:
        axes = list(np.atleast_1d(ax).ravel()) if not hasattr(ax, "plot") else [ax]
        if len(axes) < 2:
            rel = None if relief is not True else rel
    a0 = axes[0]
    for k, uv in enumerate(section.uv):
        pts = np.vstack([uv, uv[:1]]) if section.closed[k] else uv
        lw = 1.6 if (rel is not None and rel.polyline == k) else 1.0
        a0.plot(pts[:, 0], pts[:, 1], "-", color="k", lw=lw)
    a0.set_aspect("equal", adjustable="datalim")
    a0.set_xlabel("u (mm)")
    a0.set_ylabel("v (mm)")
    a0.grid(True, lw=0.3)
    a0.set_title(title or f"cross section at true scale, length {section.length:.1f} mm")
    if rel is not None and len(axes) >= 2:
        a1 = axes[1]
        a1.plot(rel.s, rel.h, "-", color="tab:red", lw=1.0)
        a1.axhline(0.0, color="0.5", lw=0.6)
        a1.set_xlabel("distance along the base line (mm)")
        a1.set_ylabel("relief (mm)")
        a1.grid(True, lw=0.3)
        a1.set_title(f"relief profile (vertical scale exaggerated), depth {rel.depth:.2f} mm")
    if fig is not None:
        fig.tight_layout()
        if path is not None:
            ext = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
            return atomic_write(os.fspath(path), lambda p: fig.savefig(p, format=ext, dpi=150))
        return axes
    return axes if len(axes) > 1 else a0


#: the writer of each file extension (:func:`save_profile`)
WRITERS = {
    ".csv": section_csv,
    ".svg": section_svg,
    ".dxf": section_dxf,
    **dict.fromkeys((".png", ".pdf", ".jpg", ".jpeg", ".tif", ".tiff"), plot_profile),
}


def save_profile(section: Section, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Export a section by its file name's extension.

    .csv, .svg, .dxf, or a figure (.png, .pdf, .jpg, .tif) via :func:`plot_profile`.

    Parameters
    ----------
    section : Section
        The cut (:func:`stelaevis.cross_section`, :func:`~stelaevis.measure.section_from_line`).
    path : str or os.PathLike
        The file to write.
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
    ext = os.path.splitext(os.fspath(path))[1].lower()
    writer = WRITERS.get(ext)
    if writer is None:
        raise InvalidParameterError(
            f"cannot export a profile to {os.fspath(path)!r}: use .csv, .svg, .dxf or .png/.pdf")
    return writer(section, path, overwrite=overwrite)
