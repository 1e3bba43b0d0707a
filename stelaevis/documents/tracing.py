"""Files of a tracing (:class:`stelaevis.measure.tracing.Tracing`): SVG, PNG, JSON.

One sheet: the drawing at its scale inside a margin, a scale bar of alternating black and white
segments labelled in object mm, and a caption (name, scale, view, layer and how the regions were
chosen, the extraction's figures, source file, SHA-256, software version, date).

* ``<stem>.svg`` — ``width``/``height`` in mm and ``viewBox`` in mm, so one user unit is one
  paper mm and the file prints at the stated scale. Groups: ``silhouette`` (thin grey object
  outline), ``fill`` (one ``<path>`` per region, ``fill-rule="evenodd"`` so holes stay open;
  grey or a 45° hatch pattern), ``lines`` (inner lines), ``regions`` (one ``<g>`` per region,
  ``region-<n>``: visible outlines black 0.35 mm, the parts along an open border of the mesh
  dashed), ``scalebar`` (``scalebar-<k>`` rectangles) and ``caption``.
* ``<stem>.png`` — the same drawing rendered with matplotlib at the tracing's dpi (resolution
  stored in the file).
* ``<stem>.json`` — the tracing's record (view, scale, regions' areas and centroids, parameters,
  provenance).

Every write is atomic; nothing is written when a file exists, unless ``overwrite``.
"""

from __future__ import annotations

import datetime
import json
import os
import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.fileutil import atomic_write, atomic_write_text, refuse_existing
from stelaevis.documents._common import length_label, nice_length, write_text, xml_escape

if TYPE_CHECKING:
    from stelaevis.measure.tracing import Tracing

__all__ = ["FORMATS", "Sheet", "render_image", "sheet", "svg_text", "tracing_paths",
           "write_tracing"]

FORMATS = ("svg", "png")
MARGIN = 8.0          # paper mm around the drawing
BAR_BAND = 10.0       # the scale bar's band
FONT = 2.6            # caption font size, paper mm
LINE = 3.6            # caption line height, paper mm
MIN_WIDTH = 120.0     # narrowest sheet (room for the caption)
OUTLINE_MM = 0.35     # region outlines (a 0.35 mm technical pen)
INNER_MM = 0.18       # inner lines
SILHOUETTE_MM = 0.25  # the object's outline
GREY = "#c8c8c8"
SILHOUETTE_GREY = "#808080"
HATCH_MM = 1.0        # spacing of the hatch lines on paper


class Sheet:
    """The paper layout of a tracing: size, the map object (u, v) → paper (x, y), the caption.

    Parameters
    ----------
    tracing : Tracing
        The tracing laid out.
    """

    def __init__(self, tracing: Tracing):
        t = tracing
        self.tracing = t
        u0, v0, u1, v1 = (float(x) for x in t.extent)
        self.u0, self.v1 = u0, v1
        draw_w, draw_h = (u1 - u0) * t.scale, (v1 - v0) * t.scale
        self.width = max(draw_w + 2 * MARGIN, MIN_WIDTH)
        self.dx = (self.width - draw_w) / 2          # drawing centred across
        chars = max(int((self.width - 2 * MARGIN) / (0.52 * FONT)), 40)
        self.caption = [s for line in caption_lines(t) for s in textwrap.wrap(line, chars)]
        self.bar_y = MARGIN + draw_h + 6.0
        self.height = (MARGIN + draw_h + BAR_BAND + len(self.caption) * LINE + MARGIN)
        self.caption_y = MARGIN + draw_h + BAR_BAND + FONT
        L = nice_length(0.25 * (self.width - 2 * MARGIN) / t.scale)
        self.bar_length = L                          # object mm
        m = round(L / 10 ** np.floor(np.log10(L))) if L > 0 else 1
        self.bar_segments = 4 if m == 2 else 5

    def xy(self, uv: np.ndarray) -> np.ndarray:
        """Paper mm (x right, y down) of object (u, v) points (k, 2)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        s = self.tracing.scale
        return np.column_stack([(uv[:, 0] - self.u0) * s + self.dx,
                                (self.v1 - uv[:, 1]) * s + MARGIN])


def sheet(tracing: Tracing) -> Sheet:
    """The :class:`Sheet` of a tracing."""
    return Sheet(tracing)


def caption_lines(t: Tracing) -> list[str]:
    """The caption: what is drawn, how, at what scale, from which file."""
    prov = t.provenance
    src = prov.get("source") or {}
    source = os.path.basename(src["path"]) if src.get("path") else "(mesh not read from a file)"
    sha = (prov.get("input_sha256") or "")[:16]
    p = t.parameters
    n = len(t.regions)
    chosen = []
    if p.get("largest") is not None:
        chosen.append(f"the {p['largest']} largest")
    if p.get("min_area") is not None:
        chosen.append(f"at least {p['min_area']:g} mm²")
    kept = f"{n} of {p.get('regions_found', n)} region(s)" + (
        f" ({', '.join(chosen)})" if chosen else "")
    areas = ", ".join(f"{r.area_mm2:,.0f}" for r in t.regions[:6]) + (
        ", …" if n > 6 else "")
    a_u, a_v, d = t.axes
    best = (p.get("best") or {}).get("chosen")
    axis = {"front": "e3", "back": "e3", "left": "e2", "right": "e2", "top": "e1",
            "bottom": "e1"}
    how = ("" if not best else " (the regions' own direction)" if best == "regions" else
           f" (principal view {best}, along {axis[best]})")
    view = {"best": "chosen as facing the regions best" + how,
            "direction": "along the given direction"}.get(t.view, f"of the {t.view} side")
    rel = t.relief
    relief = ""
    if rel:
        relief = (f"; extract_relief: {rel.get('kind')}, threshold {rel['threshold_mm']:.3g} mm"
                  + (f", base scale {rel['base_scale_mm']:g} mm" if rel.get("base_scale_mm")
                     else ""))
    lines = [f"{t.name} — tracing, scale {t.scale_label}",
             f"Layer {t.layer}: {kept}; surface areas {areas} mm²{relief}.",
             f"Orthographic view {view}: direction ({', '.join(f'{x:.3f}' for x in d)}), image "
             f"up ({', '.join(f'{x:.3f}' for x in a_v)}); outlines at the mask's threshold, "
             f"hidden parts left out, dashed along the scan's open border; simplified at "
             f"{t.tolerance:.3g} mm." + (f" Lines: {t.lines_kind} (relief_edges)."
                                         if t.lines_kind != "none" else ""),
             f"{source}  sha256 {sha}…  stelaevis {prov.get('version', '')}  "
             f"{datetime.date.today().isoformat()}"]
    return lines


def _pts(xy: np.ndarray) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in xy)


def _path(loops: list, sh: Sheet) -> str:
    parts = []
    for L in loops:
        if len(L) < 3:
            continue
        xy = sh.xy(L)
        parts.append("M " + " L ".join(f"{x:.3f},{y:.3f}" for x, y in xy) + " Z")
    return " ".join(parts)


def svg_text(tracing: Tracing) -> str:
    """The SVG document of a tracing (one user unit = one paper mm)."""
    t = tracing
    sh = Sheet(t)
    W, H = sh.width, sh.height
    body = []
    defs = ""
    if t.fill == "hatch":
        defs = (f'<defs><pattern id="hatch" patternUnits="userSpaceOnUse" width="{HATCH_MM}" '
                f'height="{HATCH_MM}" patternTransform="rotate(45)"><line x1="0" y1="0" x2="0" '
                f'y2="{HATCH_MM}" stroke="black" stroke-width="0.12"/></pattern></defs>\n')
    if t.silhouette:
        body.append(f'<g id="silhouette" fill="none" stroke="{SILHOUETTE_GREY}" '
                    f'stroke-width="{SILHOUETTE_MM}" stroke-linejoin="round">')
        for L in t.silhouette:
            if len(L) >= 2:
                body.append(f'<polygon points="{_pts(sh.xy(L))}"/>')
        body.append("</g>")
    if t.fill != "none":
        paint = GREY if t.fill == "grey" else "url(#hatch)"
        body.append(f'<g id="fill" fill="{paint}" stroke="none" fill-rule="evenodd">')
        for r in t.regions:
            d = _path(r.seen, sh)
            if d:
                body.append(f'<path id="fill-{r.number}" d="{d}"/>')
        body.append("</g>")
    if t.lines:
        body.append(f'<g id="lines" fill="none" stroke="black" stroke-width="{INNER_MM}" '
                    f'stroke-linecap="round" stroke-linejoin="round">')
        for L in t.lines:
            if len(L) >= 2:
                body.append(f'<polyline points="{_pts(sh.xy(L))}"/>')
        body.append("</g>")
    body.append(f'<g id="regions" fill="none" stroke="black" stroke-width="{OUTLINE_MM}" '
                f'stroke-linecap="round" stroke-linejoin="round">')
    for r in t.regions:
        body.append(f'<g id="region-{r.number}">')
        for L in r.visible:
            if len(L) >= 2:
                body.append(f'<polyline points="{_pts(sh.xy(L))}"/>')
        for L in r.occluding:
            if len(L) >= 2:
                body.append(f'<polyline class="occluding" points="{_pts(sh.xy(L))}"/>')
        for L in r.border:
            if len(L) >= 2:
                body.append(f'<polyline class="border" stroke-dasharray="1.2 0.8" '
                            f'points="{_pts(sh.xy(L))}"/>')
        body.append("</g>")
    body.append("</g>")
    # scale bar
    n, L = sh.bar_segments, sh.bar_length
    seg = L * t.scale / n
    x0, y0, bh = MARGIN, sh.bar_y, 1.5
    body.append('<g id="scalebar" stroke="black" stroke-width="0.2">')
    for k in range(n):
        body.append(f'<rect id="scalebar-{k}" x="{x0 + k * seg:.3f}" y="{y0:.3f}" '
                    f'width="{seg:.3f}" height="{bh}" fill="{"black" if k % 2 == 0 else "white"}"'
                    f'/>')
    body.append(f'<text x="{x0:.3f}" y="{y0 - 0.8:.3f}" font-size="{FONT}" stroke="none" '
                f'text-anchor="middle" font-family="DejaVu Sans, sans-serif">0</text>')
    body.append(f'<text id="scalebar-label" x="{x0 + n * seg:.3f}" y="{y0 - 0.8:.3f}" '
                f'font-size="{FONT}" stroke="none" text-anchor="middle" '
                f'font-family="DejaVu Sans, sans-serif">{length_label(L)}</text>')
    body.append("</g>")
    body.append(f'<g id="caption" font-size="{FONT}" font-family="DejaVu Sans, sans-serif">')
    for k, line in enumerate(sh.caption):
        weight = ' font-weight="bold"' if k == 0 else ""
        body.append(f'<text x="{MARGIN:.3f}" y="{sh.caption_y + k * LINE:.3f}"{weight}>'
                    f'{xml_escape(line)}</text>')
    body.append("</g>")
    desc = (f"stelaevis tracing; 1 user unit = 1 mm on paper; scale {t.scale:g} paper mm per "
            f"object mm ({t.scale_label}); view {t.view}")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{W:.3f}mm" height="{H:.3f}mm" '
            f'viewBox="0 0 {W:.3f} {H:.3f}">\n'
            f'<title>{xml_escape(t.name)} — tracing {t.scale_label}</title>\n'
            f'<desc>{xml_escape(desc)}</desc>\n' + defs
            + f'<rect id="paper" x="0" y="0" width="{W:.3f}" height="{H:.3f}" fill="white"/>\n'
            + "\n".join(body) + "\n</svg>\n")


def figure(tracing: Tracing):
    """The matplotlib Figure of a tracing at its paper size (mm coordinates, y down)."""
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import PathPatch, Polygon, Rectangle
    from matplotlib.path import Path

    t = tracing
    sh = Sheet(t)
    W, H = sh.width, sh.height
    pt = 72.0 / 25.4
    fig = Figure(figsize=(W / 25.4, H / 25.4))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_axis_off()
    fig.patch.set_facecolor("white")
    for L in t.silhouette:
        if len(L) >= 2:
            ax.add_patch(Polygon(sh.xy(L), closed=True, fill=False, edgecolor=SILHOUETTE_GREY,
                                 linewidth=SILHOUETTE_MM * pt, joinstyle="round"))
    if t.fill != "none":
        for r in t.regions:
            verts, codes = [], []
            for L in r.seen:
                if len(L) < 3:
                    continue
                xy = sh.xy(L)
                verts += list(xy) + [xy[0]]
                codes += [Path.MOVETO] + [Path.LINETO] * (len(xy) - 1) + [Path.CLOSEPOLY]
            if verts:
                ax.add_patch(PathPatch(
                    Path(np.asarray(verts), codes),
                    facecolor=GREY if t.fill == "grey" else "none",
                    edgecolor="black" if t.fill == "hatch" else "none", linewidth=0,
                    hatch="////" if t.fill == "hatch" else None))
    if t.lines:
        ax.add_collection(LineCollection([sh.xy(L) for L in t.lines if len(L) >= 2],
                                         colors="black", linewidths=INNER_MM * pt,
                                         capstyle="round", joinstyle="round"))
    solid = [sh.xy(L) for r in t.regions for L in r.visible + r.occluding if len(L) >= 2]
    dashed = [sh.xy(L) for r in t.regions for L in r.border if len(L) >= 2]
    if solid:
        ax.add_collection(LineCollection(solid, colors="black", linewidths=OUTLINE_MM * pt,
                                         capstyle="round", joinstyle="round"))
    if dashed:
        ax.add_collection(LineCollection(dashed, colors="black", linewidths=OUTLINE_MM * pt,
                                         linestyles=(0, (1.2 / OUTLINE_MM, 0.8 / OUTLINE_MM))))
    n, L = sh.bar_segments, sh.bar_length
    seg = L * t.scale / n
    x0, y0 = MARGIN, sh.bar_y
    for k in range(n):
        ax.add_patch(Rectangle((x0 + k * seg, y0), seg, 1.5, facecolor="black" if k % 2 == 0
                               else "white", edgecolor="black", linewidth=0.2 * pt))
    fs = FONT * pt
    ax.text(x0, y0 - 0.8, "0", fontsize=fs, ha="center", va="baseline")
    ax.text(x0 + n * seg, y0 - 0.8, length_label(L), fontsize=fs, ha="center", va="baseline")
    for k, line in enumerate(sh.caption):
        ax.text(MARGIN, sh.caption_y + k * LINE, line, fontsize=fs, va="baseline",
                fontweight="bold" if k == 0 else "normal")
    return fig


def render_image(tracing: Tracing, dpi: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 rendering of the tracing's sheet at ``dpi`` (default the tracing's).

    The PNG's drawing, as pixels: the desktop app's preview.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    with matplotlib.rc_context({"font.family": "DejaVu Sans"}):
        fig = figure(tracing)
        canvas = FigureCanvasAgg(fig)
        fig.set_dpi(tracing.dpi if dpi is None else float(dpi))
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def tracing_paths(path: str | os.PathLike,
                  formats: Sequence[str] | None = None) -> dict[str, str]:
    """The files :func:`write_tracing` writes for ``path`` (by format, and ``json``)."""
    path = os.fspath(path)
    base, ext = os.path.splitext(path)
    fmts = [f.lower().lstrip(".") for f in (FORMATS if formats is None else formats)]
    bad = [f for f in fmts if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown tracing format(s) {bad}: use {', '.join(FORMATS)}")
    if ext.lower() not in (".svg", ".png", ""):
        raise ValueError(f"{path}: a tracing is written as .svg (with .png and .json next to "
                         "it); end the name with .svg")
    out = {f: base + "." + f for f in fmts}
    out["json"] = base + ".json"
    return out


def write_tracing(tracing: Tracing, path: str | os.PathLike, *,
                  formats: Sequence[str] | None = None, overwrite: bool = False) -> list[str]:
    """Write a tracing as SVG and PNG, and its JSON record.

    Parameters
    ----------
    tracing : Tracing
        The tracing (:func:`stelaevis.trace`).
    path : str or os.PathLike
        ``<stem>.svg`` (or ``.png``): the stem of every file.
    formats : list of str, optional
        Some of ``svg``, ``png`` (default both).
    overwrite : bool
        Replace existing files; otherwise nothing is written if one exists.

    Returns
    -------
    list of str
        The paths written.

    Raises
    ------
    MeshFileError
        A file exists and ``overwrite`` is False.
    ValueError
        An unknown format or extension.
    """
    paths = tracing_paths(path, formats)
    for p in paths.values():
        refuse_existing(p, overwrite)
    written = []
    if "svg" in paths:
        written.append(atomic_write_text(paths["svg"], svg_text(tracing)))
    if "png" in paths:
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        with matplotlib.rc_context({"font.family": "DejaVu Sans"}):
            fig = figure(tracing)
            FigureCanvasAgg(fig)

            def write_png(p):
                fig.savefig(p, format="png", dpi=tracing.dpi,
                            metadata={"Software": "stelaevis",
                                      "Description": f"tracing {tracing.scale_label}"})

            written.append(atomic_write(paths["png"], write_png))
    written.append(atomic_write(paths["json"], lambda p: write_text(
        p, json.dumps(tracing.record(), indent=2))))
    return written
