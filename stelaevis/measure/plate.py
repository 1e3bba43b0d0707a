"""Publication plates: the standard views of an object at a true scale on a sheet of paper.

:func:`plate` orients the object (:func:`stelaevis.measure.orientation.orientation`, or the
frame an earlier :func:`~stelaevis.measure.orientation.orient` recorded), ray casts each view
orthographically (:func:`stelaevis.measure.projection.project`) at the object pixel size that
prints at the stated DPI, ``pixel = 25.4 / dpi / scale`` mm, and lays the views out on sheets;
:meth:`Plate.save` writes them (:mod:`stelaevis.documents.plate`: vector PDF and SVG with the
rasters embedded unresampled, a TIFF of the sheets, a JSON record).

Views, in the frame x = right, y = up, z = front (d: viewing direction; image right, image up):

=============  ==============  ================  =============================================
view           d               image up          placed (the "unfolded box" arrangement)
=============  ==============  ================  =============================================
front          −front          up                centre
left           +right          up                left of the front (the object's left flank)
right          −right          up                right of the front
back           +front          up                right of the right flank
top            −up             −front            above the front (its front edge down)
bottom         +up             +front            below the front (its front edge up)
front_left     −front rotated 45° about up       row under the bottom, left
front_right    the same, −45°                    row under the bottom, right
=============  ==============  ================  =============================================

Each view adjoins the front along the edge they share, as when the sides of a box are unfolded
around its front (the arrangement of archaeological stone drawings); ``views="eight"`` adds the
two obliques. When the arrangement does not fit the printable area of one sheet (portrait or
landscape) the views flow in that order onto as many sheets as needed, at the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.documents.plate import FOOTER, GAP, HEADER, LABEL, MARGIN, SHADE

if TYPE_CHECKING:
    import pyvista as pv

    from stelaevis.measure.projection import Raster

__all__ = ["PAPERS", "VIEW_SETS", "Plate", "PlacedView", "plate", "plate_views", "layout",
           "scale_label"]

#: paper sizes, (width, height) mm, portrait
PAPERS = {"A5": (148.0, 210.0), "A4": (210.0, 297.0), "A3": (297.0, 420.0),
          "A2": (420.0, 594.0), "A1": (594.0, 841.0), "A0": (841.0, 1189.0),
          "letter": (215.9, 279.4), "legal": (215.9, 355.6), "tabloid": (279.4, 431.8)}
#: named sets of views
VIEW_SETS = {
    "six": ("front", "left", "right", "back", "top", "bottom"),
    "eight": ("front", "left", "right", "back", "top", "bottom", "front_left", "front_right"),
    "front": ("front",),
    "four": ("front", "left", "right", "back"),
}
ALL_VIEWS = VIEW_SETS["eight"]
#: grid cell (column, row) of each view in the unfolded arrangement
GRID = {"top": (1, 0), "left": (0, 1), "front": (1, 1), "right": (2, 1), "back": (3, 1),
        "bottom": (1, 2), "front_left": (0, 3), "front_right": (2, 3)}
#: layers computed when missing: name -> (capability, keywords)
COMPUTED_LAYERS = {names.VO: ("ambient_occlusion", {"method": "vo"}),
                   names.CURVATURE_COLOR: ("curvature_coloring", {})}

MARGIN_PX = 2        # empty pixels around each view


@dataclass
class PlacedView:
    """A view on a sheet.

    Parameters
    ----------
    name : str
        The view (front, left, ...).
    x, y : float
        Top-left corner of the image on the sheet, paper mm from the sheet's top-left corner.
    width, height : float
        Size of the image on paper, mm (= raster extent × scale).
    """

    name: str
    x: float
    y: float
    width: float
    height: float


@dataclass
class Plate:
    """The views of an object at a true scale, laid out on sheets (:func:`plate`).

    Parameters
    ----------
    name : str
        Object name printed on the sheets.
    scale : float
        Paper mm per object mm (0.5 = 1:2).
    paper : str
        Paper name (:data:`PAPERS`).
    paper_size : (float, float)
        Sheet width and height, mm, in the orientation used.
    orientation : str
        ``"portrait"`` or ``"landscape"``.
    dpi : float
        Resolution of the embedded rasters on paper.
    pixel : float
        Object pixel size, mm (25.4 / dpi / scale).
    layers : list of str
        One sheet set per layer.
    views : dict of str to Raster
        The rasters of the views.
    pages : list of list of PlacedView
        The placement of the views on each sheet (the same for every layer).
    arrangement : str
        ``"unfolded"`` (all views on one sheet in the conventional arrangement) or ``"flow"``.
    lines : dict of str to (k, 2, 2) array, optional
        Visible relief-edge segments per view, in paper mm relative to the view's image
        top-left corner (x right, y down).
    frame : dict
        The :class:`~stelaevis.measure.orientation.Orientation` record used.
    layer_params : dict
        How each computed layer was made.
    provenance : dict
        Input hash, version, history.
    limits : dict of str to (float, float)
        Grey range of each scalar layer (its deciles over the mesh, the same for every view).
    """

    name: str
    scale: float
    paper: str
    paper_size: tuple
    orientation: str
    dpi: float
    pixel: float
    layers: list
    views: dict
    pages: list
    arrangement: str
    lines: dict | None = None
    frame: dict = field(default_factory=dict)
    layer_params: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)

    @property
    def scale_label(self) -> str:
        """The scale as printed: ``"1:2"``, ``"1:1"``, ``"2:1"``."""
        return scale_label(self.scale)

    @property
    def sheets(self) -> list[tuple[str, list[PlacedView]]]:
        """(layer, placed views) of every sheet, in order."""
        return [(layer, page) for layer in self.layers for page in self.pages]

    def record(self) -> dict:
        """A JSON-ready description (scale, paper, placements, frame, provenance)."""
        import json

        return json.loads(json.dumps({
            "software": "stelaevis", "unit": "mm", "name": self.name,
            "scale": self.scale, "scale_label": self.scale_label, "paper": self.paper,
            "paper_size_mm": list(self.paper_size), "orientation": self.orientation,
            "dpi": self.dpi, "pixel_mm": self.pixel, "layers": self.layers,
            "arrangement": self.arrangement,
            "pages": [[vars(v) for v in page] for page in self.pages],
            "views": {k: {"shape_rows_cols": list(r.shape), "image_right": r.axes[0].tolist(),
                          "image_up": r.axes[1].tolist(), "view_direction": r.axes[2].tolist(),
                          "origin_top_left": r.origin.tolist()}
                      for k, r in self.views.items()},
            "frame": self.frame, "layer_params": self.layer_params,
            "grey_limits": self.limits,
            "provenance": self.provenance,
        }, default=provenance._json_default))

    def save(self, path, *, formats: Sequence[str] | None = None,
             overwrite: bool = False) -> list[str]:
        """Write the plate (:func:`stelaevis.documents.plate.write_plate`); return the paths."""
        from stelaevis.documents.plate import write_plate

        return write_plate(self, path, formats=formats, overwrite=overwrite)


def scale_label(scale: float) -> str:
    """``1:n`` for a reduction, ``n:1`` for an enlargement (n to 3 significant digits)."""
    if not scale > 0:
        raise InvalidParameterError(f"scale must be positive, got {scale!r}")
    if scale <= 1:
        return f"1:{1.0 / scale:.3g}"
    return f"{scale:.3g}:1"


def _view_table(right, up, front):
    """(viewing direction d, image up a_v) of every view in :data:`ALL_VIEWS`."""
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    return {"front": (-front, up), "back": (front, up), "left": (right, up),
            "right": (-right, up), "top": (-up, -front), "bottom": (up, front),
            "front_left": (-(c * front - s * right), up),
            "front_right": (-(c * front + s * right), up)}


def _parse_views(views) -> list[str]:
    if isinstance(views, str):
        key = views.strip().lower()
        if key in VIEW_SETS:
            return list(VIEW_SETS[key])
        views = [v.strip() for v in key.split(",") if v.strip()]
    out = []
    for v in views:
        if v not in ALL_VIEWS:
            raise InvalidParameterError(
                f"unknown view {v!r}: use 'six', 'eight', 'four', 'front' or a list of "
                f"{', '.join(ALL_VIEWS)}")
        if v not in out:
            out.append(v)
    if not out:
        raise InvalidParameterError("no view to draw: give views='six' or a list of views")
    return out


def _frame(mesh, up, front):
    """The orientation record used: given hints, an earlier orient(), or a new proposal."""
    from stelaevis.measure.orientation import frame_of, orientation

    rec = frame_of(mesh)
    if rec is not None and up is None and front is None:
        # the mesh was moved into its frame by orient(): the frame axes are the coordinates
        V, F = meshutil.triangles(mesh)
        d = rec.to_dict()
        d.update(right=[1.0, 0.0, 0.0], up=[0.0, 1.0, 0.0], front=[0.0, 0.0, 1.0],
                 center=V.mean(axis=0).tolist(), up_source=f"recorded ({rec.up_source})",
                 front_source=f"recorded ({rec.front_source})")
        return d
    return orientation(mesh, up=up, front=front).to_dict()


def _ensure_layers(mesh, layers, progress_bar):
    """The mesh with every layer present (missing VO / curvature colour computed)."""
    from stelaevis import registry

    made = {}
    for name in layers:
        if name == SHADE or name in mesh.point_data.keys():
            continue
        if name not in COMPUTED_LAYERS:
            raise InvalidParameterError(
                f"layer {name!r} is not a point array of the mesh and is not one plate() can "
                f"compute ({', '.join(COMPUTED_LAYERS)}): compute it first or choose another "
                f"layer (the mesh has {', '.join(mesh.point_data.keys()) or 'no arrays'})")
        cap, kw = COMPUTED_LAYERS[name]
        fn = registry.resolve(cap)
        out = fn(mesh, **kw, progress_bar=progress_bar)
        mesh = mesh.copy(deep=False)
        mesh.point_data[name] = np.asarray(out.point_data[name])
        made[name] = {"operation": cap, **kw, "defaults": "declared defaults of " + cap}
    return mesh, made


def plate_views(mesh: pv.PolyData, *, views: str | Sequence[str] = "six",
                pixel: float, layers: Sequence[str] = (), frame: dict,
                progress_bar: bool = False,
                progress: Callable[[float, str], bool | None] | None = None
                ) -> dict[str, Raster]:
    """The rasters of the named views in a frame (:func:`_view_table`) at ``pixel`` mm.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm, carrying the ``layers``.
    views : str or list of str
        A name of :data:`VIEW_SETS` or views of :data:`ALL_VIEWS`.
    pixel : float
        Object pixel size, mm.
    layers : list of str
        Point arrays to project.
    frame : dict
        ``right``, ``up``, ``front`` unit vectors (an orientation record).
    progress_bar, progress
        As :func:`stelaevis.measure.projection.project`.

    Returns
    -------
    dict of str to Raster
        By view name, in the order asked for.
    """
    from stelaevis.measure.projection import project

    names_ = _parse_views(views)
    right, up, front = (np.asarray(frame[k], dtype=np.float64) for k in ("right", "up", "front"))
    table = _view_table(right, up, front)
    groups: dict[tuple, list[str]] = {}
    for v in names_:
        groups.setdefault(tuple(np.round(table[v][1], 12)), []).append(v)
    out: dict[str, Raster] = {}
    with Progress(len(groups), "plate views", progress_bar=progress_bar,
                  progress=progress) as prog:
        for key, group in groups.items():
            arrays = [x for x in layers if x != SHADE]
            rasters = project(mesh, sides=[], directions=[table[v][0] for v in group],
                              up=np.asarray(key), pixel=pixel, layer=arrays or None,
                              margin_px=MARGIN_PX)
            for v, r in zip(group, rasters):
                r.side = v
                r.parameters["side"] = v
                out[v] = r
            prog.advance(1)
    return {v: out[v] for v in names_}


def _fits(sizes, area):
    return all(w <= area[0] + 1e-9 and h + LABEL <= area[1] + 1e-9 for w, h in sizes.values())


def _unfolded(sizes, area):
    """Placement of the grid arrangement inside ``area`` (w, h), or None if it does not fit."""
    cols = sorted({GRID[v][0] for v in sizes})
    rows = sorted({GRID[v][1] for v in sizes})
    cw = {c: max(w for v, (w, h) in sizes.items() if GRID[v][0] == c) for c in cols}
    rh = {r: max(h for v, (w, h) in sizes.items() if GRID[v][1] == r) + LABEL for r in rows}
    W = sum(cw.values()) + GAP * (len(cols) - 1)
    H = sum(rh.values()) + GAP * (len(rows) - 1)
    if W > area[0] + 1e-9 or H > area[1] + 1e-9:
        return None
    x0 = {c: sum(cw[k] + GAP for k in cols if k < c) for c in cols}
    y0 = {r: sum(rh[k] + GAP for k in rows if k < r) for r in rows}
    ox, oy = (area[0] - W) / 2, (area[1] - H) / 2
    placed = []
    for v, (w, h) in sizes.items():
        c, r = GRID[v]
        # centred in its cell across, and against the front's edge along the shared axis
        x = x0[c] + (cw[c] - w) / 2
        y = y0[r] + (rh[r] - LABEL - h) / 2
        if r == 0:
            y = y0[r] + rh[r] - LABEL - h      # the top view sits on the front
        if c == 0 and r == 1:
            x = x0[c] + cw[c] - w              # the left flank touches the front's left edge
        placed.append(PlacedView(v, ox + x, oy + y, w, h))
    return [placed]


def _flow(sizes, area):
    """Shelf layout of the views in order onto as many pages as needed."""
    pages, page, x, y, row_h = [], [], 0.0, 0.0, 0.0
    for v, (w, h) in sizes.items():
        hh = h + LABEL
        if page and x + w > area[0] + 1e-9:          # next row
            x, y, row_h = 0.0, y + row_h + GAP, 0.0
        if page and y + hh > area[1] + 1e-9:         # next page
            pages.append(page)
            page, x, y, row_h = [], 0.0, 0.0, 0.0
        page.append(PlacedView(v, x, y, w, h))
        x += w + GAP
        row_h = max(row_h, hh)
    if page:
        pages.append(page)
    # centre each page's block of views in the printable area
    for pg in pages:
        W = max(p.x + p.width for p in pg)
        H = max(p.y + p.height + LABEL for p in pg)
        for p in pg:
            p.x += (area[0] - W) / 2
            p.y += (area[1] - H) / 2
    return pages


def layout(sizes: dict[str, tuple[float, float]], paper: str | tuple = "A4",
           orientation: str = "auto") -> tuple[list[list[PlacedView]], tuple, str, str]:
    """Place views of given paper sizes on sheets.

    Parameters
    ----------
    sizes : dict of str to (float, float)
        Paper width and height of each view's image, mm, in order.
    paper : str or (float, float)
        A name of :data:`PAPERS` or (width, height) mm.
    orientation : {"auto", "portrait", "landscape"}
        ``auto``: the unfolded arrangement on one sheet, portrait first, else landscape; else
        the orientation that needs fewer sheets (portrait on a tie).

    Returns
    -------
    pages : list of list of PlacedView
        Image positions in sheet coordinates (mm from the top-left corner).
    paper_size : (float, float)
        Sheet width and height in the orientation used.
    orientation : str
        The orientation used.
    arrangement : str
        ``"unfolded"`` or ``"flow"``.

    Raises
    ------
    InvalidParameterError
        An unknown paper or orientation, or a view larger than the printable area.
    """
    if isinstance(paper, str):
        key = next((k for k in PAPERS if k.lower() == paper.strip().lower()), None)
        if key is None:
            raise InvalidParameterError(f"unknown paper {paper!r}: use one of "
                                        f"{', '.join(PAPERS)} or (width, height) in mm")
        pw, ph = PAPERS[key]
    else:
        pw, ph = (float(x) for x in paper)
    if orientation not in ("auto", "portrait", "landscape"):
        raise InvalidParameterError("orientation must be 'auto', 'portrait' or 'landscape'")
    portrait = (min(pw, ph), max(pw, ph))
    options = {"portrait": portrait, "landscape": portrait[::-1]}
    tried = [orientation] if orientation != "auto" else ["portrait", "landscape"]

    def area_of(size):
        return size[0] - 2 * MARGIN, size[1] - 2 * MARGIN - HEADER - FOOTER

    for o in tried:
        pages = _unfolded(sizes, area_of(options[o]))
        if pages is not None:
            return _shift(pages), options[o], o, "unfolded"
    best = None
    for o in tried:
        area = area_of(options[o])
        if not _fits(sizes, area):
            continue
        pages = _flow(sizes, area)
        if best is None or len(pages) < len(best[0]):
            best = (pages, options[o], o)
    if best is None:
        big = max(sizes, key=lambda v: sizes[v][0] * sizes[v][1])
        w, h = sizes[big]
        raise InvalidParameterError(
            f"the {big} view is {w:.0f} x {h:.0f} mm on paper: it does not fit the printable "
            f"area of {pw:g} x {ph:g} mm paper; use a smaller scale or a larger paper")
    return _shift(best[0]), best[1], best[2], "flow"


def _shift(pages):
    for pg in pages:
        for p in pg:
            p.x += MARGIN
            p.y += MARGIN + HEADER
    return pages


def _visible_segments(lines, r: Raster, scale: float) -> np.ndarray:
    """Segments of a polyline set visible in a view, paper mm from the image's top-left corner.

    A segment is kept when both ends are within 1.5 pixels + 0.5 % of the depth range of the
    view's DEM at their pixels (not hidden by nearer surface).
    """
    from stelaevis.documents.line_drawing import line_cells

    P = np.asarray(lines.points, dtype=np.float64)
    a_u, a_v, d = r.axes
    Q = P - r.center
    u, v, w = Q @ a_u, Q @ a_v, Q @ (-d)
    col = np.floor((u - r.u0) / r.pixel).astype(int)
    row = np.floor((r.v0 - v) / r.pixel).astype(int)
    H, W = r.shape
    inside = (row >= 0) & (row < H) & (col >= 0) & (col < W)
    dem = np.full(len(P), np.nan)
    dem[inside] = r.dem[row[inside], col[inside]]
    fin = np.isfinite(r.dem)
    span = float(np.nanmax(r.dem) - np.nanmin(r.dem)) if fin.any() else 0.0
    tol = 1.5 * r.pixel + 0.005 * span
    vis = np.isfinite(dem) & (np.abs(w - dem) <= tol)
    x = (u - r.u0) * scale
    y = (r.v0 - v) * scale
    segs = []
    for cell in line_cells(lines):
        a, b = cell[:-1], cell[1:]
        keep = vis[a] & vis[b]
        if keep.any():
            segs.append(np.stack([np.column_stack([x[a[keep]], y[a[keep]]]),
                                  np.column_stack([x[b[keep]], y[b[keep]]])], axis=1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 2))


def plate(mesh: pv.PolyData, path: str | None = None, *,
          layers: str | Sequence[str] = ("vo", "curvature_color"),
          views: str | Sequence[str] = "six", scale: float = 0.5, paper: str = "A4",
          orientation: str = "auto", dpi: float = 300.0, lines: bool = False,
          up: ArrayLike | None = None, front: ArrayLike | None = None,
          name: str | None = None, overwrite: bool = False, progress_bar: bool = False,
          progress: Callable[[float, str], bool | None] | None = None) -> Plate:
    """A publication plate: the standard views at a true scale, with scale bar and provenance.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    path : str, optional
        Write the plate there (``.pdf``, ``.svg`` or ``.tif``; see :meth:`Plate.save`).
    layers : str or list of str
        Point arrays shown, one set of sheets each (comma-separated in a string); ``vo`` and
        ``curvature_color`` are computed with their declared defaults when missing;
        ``shade`` is a hillshade of each view's DEM.
    views : str or list of str
        ``"six"`` (front, left, right, back, top, bottom), ``"eight"`` (and the two front
        obliques), ``"four"``, ``"front"``, or a list.
    scale : float
        Paper mm per object mm: 1 = 1:1, 0.5 = 1:2, 0.2 = 1:5.
    paper : str
        ``A4``, ``A3``, ... (:data:`PAPERS`).
    orientation : {"auto", "portrait", "landscape"}
        Sheet orientation (auto: see :func:`layout`).
    dpi : float
        Resolution of the embedded rasters on paper; the object pixel is
        ``25.4 / dpi / scale`` mm.
    lines : bool
        Overlay the relief edges (:func:`stelaevis.relief_edges`), visible parts only.
    up, front : (3,) array_like, optional
        Override the orientation (:func:`stelaevis.measure.orientation.orientation`).
    name : str, optional
        Object name printed on the sheets (default: the source file's stem, or "object").
    overwrite : bool
        Replace existing files when ``path`` is given.
    progress_bar, progress
        Progress as elsewhere (``progress`` returning False cancels).

    Returns
    -------
    Plate
        The views, their placement on the sheets and the record.

    Raises
    ------
    InvalidParameterError
        A bad scale, dpi, paper, view or layer, or a view too large for the paper at that
        scale (the message names the fix).
    """
    import os

    try:
        scale = float(scale)
        dpi = float(dpi)
    except (TypeError, ValueError):
        raise InvalidParameterError("scale and dpi must be numbers (scale 0.5 = 1:2)") from None
    if not (np.isfinite(scale) and scale > 0):
        raise InvalidParameterError(f"scale must be positive (0.5 = 1:2), got {scale!r}")
    if not (np.isfinite(dpi) and 10 <= dpi <= 2400):
        raise InvalidParameterError(f"dpi must be between 10 and 2400, got {dpi!r}")
    layer_list = ([s.strip() for s in layers.split(",") if s.strip()]
                  if isinstance(layers, str) else list(layers))
    if not layer_list:
        raise InvalidParameterError("give at least one layer (e.g. layers=['vo'])")
    view_list = _parse_views(views)
    pixel = 25.4 / dpi / scale
    src = provenance.source(mesh)
    if name is None:
        name = (os.path.splitext(os.path.basename(src["path"]))[0]
                if src and src.get("path") else names.read_text(mesh, names.SAMPLE) or "object")
    frame = _frame(mesh, up, front)
    # check the layout before the expensive steps: the view sizes follow from the extents
    V, _ = meshutil.triangles(mesh)
    table = _view_table(*(np.asarray(frame[k]) for k in ("right", "up", "front")))
    sizes = {}
    for v in view_list:
        d, a_v = table[v]
        a_u = np.cross(a_v, -d)
        ext_u, ext_v = np.ptp(V @ a_u), np.ptp(V @ a_v)
        sizes[v] = ((ext_u + (2 * MARGIN_PX + 1) * pixel) * scale,
                    (ext_v + (2 * MARGIN_PX + 1) * pixel) * scale)
    layout(sizes, paper, orientation)
    work, made = _ensure_layers(mesh, layer_list, progress_bar)
    rasters = plate_views(work, views=view_list, pixel=pixel, layers=layer_list, frame=frame,
                          progress_bar=progress_bar, progress=progress)
    true_sizes = {v: (r.extent_mm[0] * scale, r.extent_mm[1] * scale) for v, r in rasters.items()}
    pages, size, orient_used, arrangement = layout(true_sizes, paper, orientation)
    segs = None
    if lines:
        from stelaevis import registry

        edges = registry.resolve("relief_edges")(work, progress_bar=progress_bar)
        segs = {v: _visible_segments(edges, r, scale) for v, r in rasters.items()}
    from stelaevis.documents.plate import layer_limits

    limits = {x: layer_limits(work.point_data[x]) for x in layer_list if x != SHADE}
    prov = provenance.record(mesh)
    prov["operation"] = "plate"
    prov["parameters"] = {"layers": layer_list, "views": view_list, "scale": scale,
                          "paper": paper, "orientation": orientation, "dpi": dpi,
                          "lines": bool(lines),
                          "up": None if up is None else list(map(float, up)),
                          "front": None if front is None else list(map(float, front))}
    out = Plate(name=name, scale=scale, paper=paper if isinstance(paper, str) else "custom",
                paper_size=size, orientation=orient_used, dpi=dpi, pixel=pixel,
                layers=layer_list, views=rasters, pages=pages, arrangement=arrangement,
                lines=segs, frame=frame, layer_params=made, provenance=prov,
                limits={k: v for k, v in limits.items() if v is not None})
    if path is not None:
        out.save(path, overwrite=overwrite)
    return out
