"""Files of a publication plate (:class:`stelaevis.measure.plate.Plate`): PDF, SVG, TIFF, JSON.

Every sheet is one matplotlib figure of the paper's size. Each view's image is placed at its
true paper size (raster extent × scale) with ``interpolation="none"`` and
``image.composite_image`` off, so the vector files embed every raster **unresampled**: its
pixels print at ``25.4 / (pixel × scale)`` = the stated DPI. Text stays text
(``pdf.fonttype = 42``, ``svg.fonttype = "none"``). On each sheet: the object's name, the
layer and the scale ("1:2") at the top; the views with their labels; at the bottom a scale
bar of alternating black and white segments (a 1, 2 or 5 × 10^k mm length of the object
near a quarter of the printable width, labelled in object mm), an up arrow where the sheet
shows a view whose image up is the object's up, and the provenance (source, SHA-256,
software version, frame, pixel size). In the SVG the bar's segments are the ``<g>`` elements
``scalebar-0`` …, the views ``view-<name>``.

Files (atomic writes; nothing written when one exists, unless ``overwrite``): ``<stem>.pdf``
(every sheet), ``<stem>.svg`` (one sheet) or ``<stem>_<k>.svg`` (sheet k of several),
``<stem>.tif`` (the sheets rendered at the DPI, multi-page, deflate, resolution tags in
pixels per centimetre), ``<stem>.json`` (the plate's record).
"""

from __future__ import annotations

import json
import os
import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.fileutil import atomic_write, refuse_existing
from stelaevis.documents._common import nice_length, write_text
from stelaevis.documents.colour import colour_values, grey_image, hillshade

if TYPE_CHECKING:
    from stelaevis.measure.plate import Plate

__all__ = ["FORMATS", "layer_image", "layer_limits", "plate_paths", "render_sheet",
           "sheet_figure", "write_plate"]

FORMATS = ("pdf", "svg", "tif")
#: the pseudo-layer drawn as a hillshade of each view's DEM
SHADE = "shade"
#: the layers shown in colour-value form (radians in (−π/2, π/2), grey concave dark)
COLOUR_VALUE_LAYERS = ("curvature_color",)
PT = 72.0 / 25.4   # points per mm
# sheet furniture, paper mm (the layout of stelaevis.measure.plate uses the same numbers)
MARGIN = 10.0        # around the printable area
HEADER = 12.0        # title band
FOOTER = 22.0        # scale bar, up arrow and provenance band
GAP = 6.0            # between views
LABEL = 5.0          # the label band under a view
#: labels printed under the views
LABELS = {"front": "front", "left": "left side", "right": "right side", "back": "back",
          "top": "top (front edge down)", "bottom": "bottom (front edge up)",
          "front_left": "front left, 45°", "front_right": "front right, 45°"}
RC = {"pdf.fonttype": 42, "svg.fonttype": "none", "image.composite_image": False,
      "font.family": "DejaVu Sans", "svg.hashsalt": "stelaevis"}


def layer_limits(values: np.ndarray) -> tuple[float, float] | None:
    """The grey range of a scalar layer: its 1st and 9th deciles over the mesh's vertices.

    The minimum and maximum where the deciles coincide (a mostly constant layer, a mask);
    None for colour arrays and layers without finite values. One range per layer keeps the
    greys of every view of a plate comparable (Part II's mapping, :func:`grey_map`).
    """
    a = np.asarray(values)
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.number):
        return None
    a = a[np.isfinite(a)].astype(np.float64)
    if len(a) == 0:
        return None
    lo, hi = np.quantile(a, [0.1, 0.9])
    if not hi > lo:
        lo, hi = float(a.min()), float(a.max())
    return float(lo), float(hi)


def layer_image(raster, layer: str, limits: tuple[float, float] | None = None) -> np.ndarray:
    """The 8-bit RGB image of a layer of a view; white off the object.

    ``shade``: a hillshade of the view's DEM (no point array needed); RGB layers as they are;
    ``curvature_color`` through its grey colour values (concave dark); any other scalar grey
    between ``limits`` (:func:`layer_limits`: the layer's deciles over the whole mesh, the
    same for every view), or the view's own 1st and 9th deciles without them (VO: carvings
    dark).
    """
    mask = raster.mask
    if layer == SHADE:
        g = hillshade(raster.dem, raster.pixel, mask)
        img = np.repeat(g[..., None], 3, axis=2)
        img[~mask] = 255
        return img
    arr = raster.layers[layer]
    if arr.ndim == 3 and arr.dtype == np.uint8:
        img = arr[..., :3].copy()
    elif layer in COLOUR_VALUE_LAYERS:
        a = np.nan_to_num(np.asarray(arr, dtype=np.float64))
        img = colour_values(a.reshape(-1), "grey").reshape(a.shape + (3,))
    else:
        a = np.asarray(arr if arr.ndim == 2 else np.linalg.norm(arr.astype(float), axis=2),
                       dtype=np.float64)
        if limits is not None and limits[1] > limits[0]:
            lo, hi = limits
            t = (np.clip(np.nan_to_num(a, nan=lo), lo, hi) - lo) / (hi - lo)
            g = np.rint(255.0 * t).astype(np.uint8)
        else:
            g = grey_image(a, mask)
        img = np.repeat(g[..., None], 3, axis=2)
    img[~mask] = 255
    return img


def _provenance_text(plate: Plate) -> str:
    prov = plate.provenance
    src = prov.get("source") or {}
    source = os.path.basename(src["path"]) if src.get("path") else "(mesh not read from a file)"
    sha = (prov.get("input_sha256") or "")[:16]
    f = plate.frame
    up = ", ".join(f"{x:.3f}" for x in f["up"])
    fr = ", ".join(f"{x:.3f}" for x in f["front"])
    made = "; ".join(f"{k}: {v['operation']}" + "".join(
        f" {a}={b}" for a, b in v.items() if a not in ("operation", "defaults"))
        for k, v in plate.layer_params.items())
    import datetime

    day = datetime.date.today().isoformat()
    return (f"{source}  sha256 {sha}…  stelaevis {prov.get('version', '')}  {day}\n"
            f"views orthographic, pixel {plate.pixel:.4g} mm ({plate.dpi:g} dpi at "
            f"{plate.scale_label}); frame up ({up}) {f['up_source']}, front ({fr}) "
            f"{f['front_source']}" + (f"; computed {made}" if made else ""))


def _bar_segments(length: float) -> int:
    m = round(length / 10 ** np.floor(np.log10(length)))
    return 4 if m == 2 else 5


def sheet_figure(plate: Plate, layer: str, page: Sequence, number: int = 1,
                 total: int = 1):
    """The matplotlib Figure of one sheet (paper size, mm coordinates on an overlay axes)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyArrow, Rectangle

    W, H = plate.paper_size
    fig = Figure(figsize=(W / 25.4, H / 25.4))
    for pv_ in page:
        r = plate.views[pv_.name]
        ax = fig.add_axes((pv_.x / W, 1 - (pv_.y + pv_.height) / H, pv_.width / W,
                           pv_.height / H))
        ax.set_gid(f"view-{pv_.name}")
        ax.imshow(layer_image(r, layer, plate.limits.get(layer)), interpolation="none",
                  aspect="auto", extent=(0, pv_.width, pv_.height, 0), origin="upper")
        if plate.lines is not None and len(plate.lines.get(pv_.name, ())):
            from matplotlib.collections import LineCollection

            ax.add_collection(LineCollection(plate.lines[pv_.name], colors="#c00000",
                                             linewidths=0.4))
        ax.set_xlim(0, pv_.width)
        ax.set_ylim(pv_.height, 0)
        ax.set_axis_off()
    sheet = fig.add_axes((0, 0, 1, 1), zorder=10)
    sheet.set_xlim(0, W)
    sheet.set_ylim(H, 0)
    sheet.set_axis_off()
    sheet.patch.set_alpha(0)
    fs = 9.0
    sheet.text(MARGIN, MARGIN + 4, plate.name, fontsize=12, fontweight="bold", va="center")
    where = f"  ·  sheet {number} / {total}" if total > 1 else ""
    sheet.text(W / 2, MARGIN + 4, f"layer: {layer}{where}", fontsize=fs, va="center",
               ha="center")
    sheet.text(W - MARGIN, MARGIN + 4, f"Scale {plate.scale_label}", fontsize=12,
               va="center", ha="right", gid="scale-text")
    for pv_ in page:
        sheet.text(pv_.x + pv_.width / 2, pv_.y + pv_.height + LABEL * 0.6,
                   LABELS.get(pv_.name, pv_.name), fontsize=7, ha="center", va="center")
    # scale bar: a nice length of the object near a quarter of the printable width
    usable = W - 2 * MARGIN
    L = nice_length(0.25 * usable / plate.scale)
    n = _bar_segments(L)
    seg = L * plate.scale / n
    x0, y0, bh = MARGIN, H - MARGIN - FOOTER + 6.0, 2.0
    for k in range(n):
        rect = Rectangle((x0 + k * seg, y0), seg, bh, facecolor="black" if k % 2 == 0 else
                         "white", edgecolor="black", linewidth=0.3)
        rect.set_gid(f"scalebar-{k}")
        sheet.add_patch(rect)
    sheet.text(x0, y0 - 1.2, "0", fontsize=7, ha="center", va="bottom")
    sheet.text(x0 + n * seg, y0 - 1.2, f"{L:g} mm", fontsize=7, ha="center", va="bottom",
               gid="scalebar-label")
    # up arrow where a view's image up is the object's up
    upright = [p for p in page if p.name not in ("top", "bottom")]
    if upright:
        ax_x = x0 + n * seg + 18.0
        sheet.add_patch(FancyArrow(ax_x, y0 + bh, 0, -9.0, width=0.8, head_width=3.0,
                                   head_length=3.0, length_includes_head=True,
                                   color="black", gid="up-arrow"))
        sheet.text(ax_x + 2.5, y0 - 4.0, "up", fontsize=7, va="center")
    # DejaVu Sans at 5.2 pt: ~1 mm a character on average, wrapped to the printable width
    width_chars = max(int((W - 2 * MARGIN) / 1.05), 40)
    text = "\n".join(textwrap.fill(line, width_chars) for line in
                     _provenance_text(plate).splitlines())
    sheet.text(MARGIN, H - MARGIN - 5.0, text, fontsize=5.2, va="center", linespacing=1.4)
    return fig


def render_sheet(plate: Plate, sheet: int = 0, dpi: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 rendering of sheet ``sheet`` of a plate at ``dpi`` (default the plate's).

    The TIFF's pages and the desktop app's preview.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    layer, page = plate.sheets[sheet]
    with matplotlib.rc_context(RC):
        fig = sheet_figure(plate, layer, page, sheet + 1, len(plate.sheets))
        return _rasterise(fig, plate.dpi if dpi is None else dpi, FigureCanvasAgg)


def _rasterise(fig, dpi, canvas_class) -> np.ndarray:
    canvas = canvas_class(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def plate_paths(path: str | os.PathLike, n_sheets: int,
                formats: Sequence[str] | None = None) -> dict[str, list[str]]:
    """The files :func:`write_plate` writes for ``path`` (by format, and ``json``)."""
    path = os.fspath(path)
    base, ext = os.path.splitext(path)
    if formats is None:
        formats = FORMATS
    fmts = [f.lower().lstrip(".").replace("tiff", "tif") for f in formats]
    bad = [f for f in fmts if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown plate format(s) {bad}: use {', '.join(FORMATS)}")
    if ext.lower() not in (".pdf", ".svg", ".tif", ".tiff", ""):
        raise ValueError(f"{path}: a plate is written as .pdf, .svg or .tif")
    out: dict[str, list[str]] = {}
    if "pdf" in fmts:
        out["pdf"] = [base + ".pdf"]
    if "svg" in fmts:
        out["svg"] = ([base + ".svg"] if n_sheets == 1 else
                      [f"{base}_{k + 1}.svg" for k in range(n_sheets)])
    if "tif" in fmts:
        out["tif"] = [base + ".tif"]
    out["json"] = [base + ".json"]
    return out


def write_plate(plate: Plate, path: str | os.PathLike, *,
                formats: Sequence[str] | None = None, overwrite: bool = False) -> list[str]:
    """Write a plate's sheets as PDF, SVG and TIFF, and its JSON record.

    Parameters
    ----------
    plate : Plate
        The plate (:func:`stelaevis.plate`).
    path : str or os.PathLike
        ``<stem>.pdf`` (or ``.svg``, ``.tif``): the stem of every file.
    formats : list of str, optional
        Some of ``pdf``, ``svg``, ``tif`` (default: all three).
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
    import matplotlib

    sheets = plate.sheets
    paths = plate_paths(path, len(sheets), formats)
    for group in paths.values():
        for p in group:
            refuse_existing(p, overwrite)
    written: list[str] = []
    with matplotlib.rc_context(RC):
        figs = [sheet_figure(plate, layer, page, k + 1, len(sheets))
                for k, (layer, page) in enumerate(sheets)]
        meta = {"Title": f"{plate.name} — plate {plate.scale_label}", "Creator": "stelaevis"}
        if "pdf" in paths:
            from matplotlib.backends.backend_pdf import PdfPages

            def write_pdf(p):
                with PdfPages(p, metadata=meta) as pdf:
                    for fig in figs:
                        pdf.savefig(fig)

            written.append(atomic_write(paths["pdf"][0], write_pdf))
        for fig, p in zip(figs, paths.get("svg", [])):
            written.append(atomic_write(p, lambda t, fig=fig: fig.savefig(t, format="svg",
                                                                          metadata=None)))
        if "tif" in paths:
            import tifffile
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            res = plate.dpi / 2.54   # pixels per centimetre

            def write_tif(p):
                with tifffile.TiffWriter(p) as tw:
                    for fig in figs:
                        img = _rasterise(fig, plate.dpi, FigureCanvasAgg)
                        tw.write(img, photometric="rgb", compression="zlib",
                                 resolution=(res, res), resolutionunit="CENTIMETER",
                                 description=json.dumps({"plate": plate.name,
                                                         "scale": plate.scale_label,
                                                         "dpi": plate.dpi}),
                                 metadata=None, software="stelaevis")

            written.append(atomic_write(paths["tif"][0], write_tif))
    written.append(atomic_write(paths["json"][0], lambda p: write_text(
        p, json.dumps(plate.record(), indent=2))))
    return written
