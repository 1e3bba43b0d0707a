"""Orthographic rasters of a mesh at a known pixel size: DEMs, masks and projected layers.

ALGORITHMS.md §C5, option A (orthographic ray casting). The principal sides of a stela come from an
area-weighted PCA of the surface (e1 = height/up, e2 = width, e3 = thickness, right-handed); each
view casts one parallel ray per pixel centre with Embree (:class:`~stelaevis._core.rays.RayScene`),
so the
DEM is exact at the pixel centres (float32 mm) and per-vertex layers (VO, curvature colour, relief
mask, RGB) are interpolated with the hit's barycentric coordinates.

Files written by :meth:`Raster.save` (:mod:`stelaevis.documents.rasters`; every write atomic):
``<stem>_<side>_dem.tif`` float32 mm, ``_mask.tif``, one TIFF per layer (resolution tags in pixels
per centimetre), ``<stem>_<side>.png`` figure at 1:1 with a scale bar, ``<stem>_<side>.json``
sidecar (:meth:`Raster.sidecar`: pixel size, axes, origin, input hash, parameters, provenance).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, names
from stelaevis.measure._views import (  # noqa: F401 - re-exported: the module's names
    BEST,
    EXTENT_RTOL,
    FOUR_SIDES,
    FRAME_FACES,
    MAX_PIXELS,
    RAY_CHUNK,
    SIDES,
    Raster,
    _axes_for_direction,
    _check_pixel_margin,
    _interp,
    _layer_arrays,
    _parse_sides,
    _unit,
    cast_views,
    pixel_count,
    principal_frame,
    view_axes,
)

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["Raster", "project", "pixel_count", "principal_frame", "view_axes", "SIDES",
           "best_front"]


def project(mesh: pv.PolyData, *, pixel: float = 0.5, sides: str | Sequence[str] = "four",
            directions: Sequence[ArrayLike] | None = None,
            layer: str | Sequence[str] | None = None, margin_px: int = 2,
            up: ArrayLike | None = None, front: ArrayLike | None = None,
            progress_bar: bool = False,
            progress: Callable[[float, str], bool | None] | None = None) -> list[Raster]:
    """Orthographic rasters (DEM, mask, projected layers) of a mesh at a stated pixel size.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm (faces oriented outward for a meaningful ``incidence``).
    pixel : float
        Pixel size s, mm/pixel (0.5 mm = 20 px/cm).
    sides : "all", "four", "none", a comma-separated string or a list
        Named principal sides (front, back, left, right, top, bottom; "four" = the first four,
        "all" = six), defined from the PCA frame (see :func:`principal_frame`, :func:`view_axes`);
        ``"best"`` is the side that carries the most relief (:func:`best_front`, from the
        automatic orientation; the raster is named after that side and its parameters record
        ``best_front`` with the relief scores).
    directions : sequence of 3-vectors, optional
        Extra viewing directions d (from the viewer toward the object); image up = e1 projected.
    layer : str or list of str, optional
        Point arrays to project (e.g. ``"vo"``, ``"curvature_color"``, ``"relief_mask"``,
        ``"RGB"``): floats and RGB by barycentric interpolation, integer labels by nearest corner.
    margin_px : int
        Empty pixels around the object's bounding box.
    up, front : 3-vectors, optional
        Hints fixing the signs of e1 (up) and e3 (outward normal of the front face). ``up`` is
        also the image up of the ``directions`` views (projected; default e1).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    list of Raster
        One per side, then one per direction.

    Raises
    ------
    InvalidParameterError
        A pixel size that is not positive, a negative margin, nothing to project, an unknown
        side or layer, or a layer not one value per vertex.
    InvalidMeshError
        A mesh of zero area.

    Notes
    -----
    For a view (a_u, a_v, d): W = ⌈(u_max − u_min)/s⌉ + 2·margin, likewise H, where an extent
    that is a whole number of pixels up to a relative 1e-9 (:data:`EXTENT_RTOL`, round-off of
    the frame) counts as that number (:func:`pixel_count`); u0 = u_min − margin·s,
    v0 = v_max + margin·s. One ray per pixel centre from the plane D in front of the object
    along d; DEM = D − t_hit (float32). Cost:
    W·H rays, ~ cast_rays time (see bench/projection.py). Steep flanks are under-sampled:
    ``Raster.incidence`` = −n_f·d at each hit is a validity cue.
    """
    pixel, margin_px = _check_pixel_margin(pixel, margin_px)
    side_list = _parse_sides(sides)
    best = None
    if BEST in side_list:
        chosen, scores = best_front(mesh, up=up, front=front)
        best = {"side": chosen, "relief_scores": scores}
        side_list = list(dict.fromkeys(chosen if s == BEST else s for s in side_list))
    return cast_views(mesh, pixel=pixel, sides=side_list, directions=directions, layer=layer,
                      margin_px=margin_px, up=up, front=front, best=best,
                      progress_bar=progress_bar, progress=progress)


def best_front(mesh: pv.PolyData, *, sides: Sequence[str] = SIDES,
               up: ArrayLike | None = None, front: ArrayLike | None = None,
               progress: Callable[[float, str], bool | None] | None = None
               ) -> tuple[str, dict[str, float]]:
    """The principal side that carries the most relief (the "best front" of an export).

    The carved side is the one :func:`stelaevis.measure.orientation.orientation` chooses as
    the front (its relief scores: the RMS of each side's DEM high-pass); the side returned is
    the principal side (:func:`view_axes`) looking most directly at it. A coin's obverse
    beats its rim, a bird bath seen from above (its carved birds) beats the smooth bowl seen
    from below.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    sides : sequence of str
        The candidate sides (default all six).
    up, front : 3-vectors, optional
        Sign hints of the principal frame (as in :func:`project`); ``front`` also fixes the
        carved side.
    progress : callable, optional
        ``progress(fraction, message)``; returning False cancels.

    Returns
    -------
    side : str
        The best side's name.
    scores : dict
        The orientation's relief score of each horizontal direction it compared.
    """
    from stelaevis._core.progress import Progress
    from stelaevis.measure.orientation import orientation

    V, F = meshutil.triangles(mesh)
    with Progress(1, "best front", progress=progress) as prog:
        o = orientation(mesh, front=front)
        prog.advance()
    _, E = principal_frame(V, F, up=up, front=front)
    toward = np.asarray(o.front, dtype=np.float64)
    side = min(sides, key=lambda s: float(view_axes(s, E)[2] @ toward))   # d · front most < 0
    return side, {k: float(v) for k, v in o.front_scores.items()}


# names used by the CLI/GUI for the figure layer
DEFAULT_FIGURE_LAYERS = (names.VO, names.GREY, names.CURVATURE_COLOR, names.RGB)
