"""Blends of visualisation layers, per vertex and in rasters (RVT's blender and its VAT recipe).

The Relief Visualization Toolbox (RVT; Kokalj & Somrak 2019) renders a stack of normalised
layers from the bottom up: each layer is cut to a range [min, max] and stretched to [0, 1]
(optionally inverted), combined with what lies below it by a blend mode, and mixed with it by
an opacity. Its "Visualisation for Archaeological Topography" (VAT) is, from the top:

===========================  ==========  ========  =================  ==========
layer                        mode        opacity   range              stretch
===========================  ==========  ========  =================  ==========
sky-view factor              multiply    25 %      0.7 – 1.0          linear
positive openness            overlay     50 %      68° – 93°          linear
slope                        luminosity  50 %      0° – 50°           inverted
hillshade (az 315°, el 35°)  normal      100 %     0 – 1              linear
===========================  ==========  ========  =================  ==========

(RVT_py ``settings/blender_VAT.json``, "VAT - Archaeological"; the blend equations of
``rvt/blend_func.py``.) Here the same stack runs on the 3D layers of a mesh: the 3D sky-view
factor and positive openness of :mod:`stelaevis.occlusion.ambient` (radians: 68°–93° is
1.187–1.623 rad), the slope of each vertex normal against the best-fit plane within r, and a
hillshade lit in each vertex's best-fit-plane frame with "north" the object's up.

Blend modes (a = the active, upper layer, b = the background below, both in [0, 1])::

    normal      a
    multiply    a b
    screen      1 − (1 − a)(1 − b)
    overlay     2 a b                  where b ≤ ½
                1 − 2 (1 − a)(1 − b)   where b > ½
    soft_light  2 a b + b² (1 − 2a)    where a < ½
                2 b (1 − a) + √b (2a − 1)   where a ≥ ½
    luminosity  a                      (grey layers: the luminance of a; RVT does the same)

then the render is ``top · o + b · (1 − o)`` with o the opacity (0–1). The result stays in
[0, 1].

References
----------
Kokalj, Ž., Somrak, M. (2019). Why not a single image? Combining visualizations to facilitate
fieldwork and on-screen mapping. *Remote Sensing* 11(7), 747.
Zakšek, K., Oštir, K., Kokalj, Ž. (2011). Sky-view factor as a relief visualization
technique. *Remote Sensing* 3(2), 398–415.
RVT_py, Research Centre of the Slovenian Academy of Sciences and Arts (github.com/EarthObservation/
RVT_py): ``rvt/blend.py``, ``rvt/blend_func.py``, ``settings/default_blender_combinations.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv

from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress

if TYPE_CHECKING:
    from stelaevis._core.context import MeshContext
    from stelaevis.measure.projection import Raster

__all__ = ["BLEND_MODES", "VAT", "BlendLayer", "blend", "blend_arrays", "blend_modes",
           "blend_raster", "normalise", "parse_layers", "raster_slope_hillshade", "recipe",
           "slope_hillshade"]

#: the blend modes (RVT's, plus soft light)
BLEND_MODES = ("normal", "multiply", "screen", "overlay", "soft_light", "luminosity")

#: quantiles of the automatic range of a layer without min/max (the decile grey map's)
AUTO_RANGE = (0.1, 0.9)


@dataclass(frozen=True)
class BlendLayer:
    """One layer of a blend stack.

    Parameters
    ----------
    array : str
        The point array (mesh) or raster layer it reads.
    mode : str
        Blend mode with the layers below (:data:`BLEND_MODES`); the bottom layer's is unused.
    opacity : float
        Opacity in percent (RVT's unit), 0–100.
    minimum, maximum : float, optional
        The range cut and stretched to [0, 1], in the array's unit; None: its lower / upper
        decile over the reliable values (:data:`AUTO_RANGE`).
    invert : bool
        Stretch the range to [1, 0] instead (RVT does for slope: steep = dark).
    """

    array: str
    mode: str = "normal"
    opacity: float = 100.0
    minimum: float | None = None
    maximum: float | None = None
    invert: bool = False

    def spec(self) -> str:
        """The layer as a ``--layers`` item, ``array:mode:opacity:min:max[:invert]``."""
        lo = "auto" if self.minimum is None else f"{self.minimum:g}"
        hi = "auto" if self.maximum is None else f"{self.maximum:g}"
        s = f"{self.array}:{self.mode}:{self.opacity:g}:{lo}:{hi}"
        return s + (":invert" if self.invert else "")


#: RVT's VAT ("VAT - Archaeological"), top layer first; openness in radians
VAT: tuple[BlendLayer, ...] = (
    BlendLayer(N.SVF, "multiply", 25.0, 0.7, 1.0),
    BlendLayer(N.PO, "overlay", 50.0, math.radians(68.0), math.radians(93.0)),
    BlendLayer(N.SLOPE, "luminosity", 50.0, 0.0, 50.0, invert=True),
    BlendLayer(N.HILLSHADE, "normal", 100.0, 0.0, 1.0),
)

#: named recipes of :func:`recipe`
RECIPES = {"vat": VAT}

#: the arrays :func:`blend` computes itself when a stack needs them and the mesh lacks them
COMPUTED = (N.SVF, N.PO, N.NO, N.SLOPE, N.HILLSHADE)


def recipe(name: str) -> tuple[BlendLayer, ...]:
    """The named stack (``"vat"``), top layer first."""
    try:
        return RECIPES[name.lower()]
    except KeyError:
        raise InvalidParameterError(
            f"unknown blend recipe {name!r}: use one of {sorted(RECIPES)} or a layer list "
            "'array:mode:opacity[:min:max][:invert],...'") from None


def _number(tok: str, what: str, item: str):
    if tok.lower() in ("", "auto"):
        return None
    try:
        return float(tok)
    except ValueError:
        raise InvalidParameterError(
            f"blend layer {item!r}: {what} {tok!r} is not a number or 'auto'") from None


def parse_layers(layers: str | Sequence[BlendLayer | str]) -> tuple[BlendLayer, ...]:
    """A blend stack from a recipe name, a spec string or a list; top layer first.

    A spec is comma-separated items ``array[:mode[:opacity[:min:max]]][:invert]``, e.g.
    ``"vo:multiply:50,curvature_color:normal:100"``; missing fields: mode ``normal``,
    opacity 100, range ``auto`` (deciles).

    Raises
    ------
    InvalidParameterError
        An empty stack, an unknown mode, an opacity outside 0–100 or an empty range.
    """
    if isinstance(layers, str):
        if layers.strip().lower() in RECIPES:
            return recipe(layers.strip())
        items: list = [s.strip() for s in layers.split(",") if s.strip()]
    else:
        items = list(layers)
    out = []
    for item in items:
        if isinstance(item, BlendLayer):
            lay = item
        else:
            toks = [t.strip() for t in str(item).split(":")]
            invert = False
            if toks and toks[-1].lower() in ("invert", "inv", "inverted"):
                invert = True
                toks = toks[:-1]
            if not toks or not toks[0]:
                raise InvalidParameterError(f"blend layer {item!r} names no array")
            mode = toks[1].lower() if len(toks) > 1 and toks[1] else "normal"
            opacity = _number(toks[2], "opacity", item) if len(toks) > 2 else None
            lo = _number(toks[3], "min", item) if len(toks) > 3 else None
            hi = _number(toks[4], "max", item) if len(toks) > 4 else None
            if len(toks) > 5:
                raise InvalidParameterError(
                    f"blend layer {item!r} has {len(toks)} fields: use "
                    "array:mode:opacity:min:max[:invert]")
            lay = BlendLayer(toks[0], mode, 100.0 if opacity is None else opacity, lo, hi,
                             invert)
        if lay.mode not in BLEND_MODES:
            raise InvalidParameterError(
                f"blend layer {lay.array!r}: unknown mode {lay.mode!r}; use one of "
                f"{', '.join(BLEND_MODES)}")
        if not 0.0 <= lay.opacity <= 100.0:
            raise InvalidParameterError(
                f"blend layer {lay.array!r}: opacity {lay.opacity:g} is not a percentage 0-100")
        if lay.minimum is not None and lay.maximum is not None and \
                not lay.maximum > lay.minimum:
            raise InvalidParameterError(
                f"blend layer {lay.array!r}: max {lay.maximum:g} must exceed min "
                f"{lay.minimum:g}")
        out.append(lay)
    if not out:
        raise InvalidParameterError("the blend stack is empty: give 'vat' or a layer list")
    return tuple(out)


# ----------------------------------------------------------------------------- kernels
def normalise(values: np.ndarray, minimum: float, maximum: float, *,
              invert: bool = False) -> np.ndarray:
    """Cut ``values`` to [minimum, maximum] and stretch to [0, 1] (RVT ``normalize_lin``).

    t = clip((v − min) / (max − min), 0, 1), 1 − t if ``invert``; NaN stays NaN.
    """
    if not maximum > minimum:
        raise InvalidParameterError(f"the range [{minimum:g}, {maximum:g}] is empty")
    t = np.clip((np.asarray(values, dtype=np.float64) - minimum) / (maximum - minimum), 0, 1)
    return 1.0 - t if invert else t


def blend_modes(mode: str, active: np.ndarray, background: np.ndarray) -> np.ndarray:
    """The blend of ``active`` (the upper layer) over ``background``, both in [0, 1].

    See the module docstring for the equations (RVT ``blend_func``); the result is in [0, 1].
    """
    a = np.asarray(active, dtype=np.float64)
    b = np.asarray(background, dtype=np.float64)
    if mode in ("normal", "luminosity"):
        # a grey layer's luminance is itself: RVT's luminosity returns it for one band
        return np.broadcast_to(a, np.broadcast(a, b).shape).copy()
    if mode == "multiply":
        return a * b
    if mode == "screen":
        return 1.0 - (1.0 - a) * (1.0 - b)
    if mode == "overlay":
        return np.where(b > 0.5, 1.0 - 2.0 * (1.0 - a) * (1.0 - b), 2.0 * a * b)
    if mode == "soft_light":
        with np.errstate(invalid="ignore"):
            return np.where(a < 0.5, 2.0 * a * b + b * b * (1.0 - 2.0 * a),
                            2.0 * b * (1.0 - a) + np.sqrt(np.clip(b, 0, None)) * (2.0 * a - 1.0))
    raise InvalidParameterError(f"unknown blend mode {mode!r}; use one of {BLEND_MODES}")


def _auto_range(v: np.ndarray, reliable: np.ndarray | None) -> tuple[float, float]:
    use = np.isfinite(v) if reliable is None else (np.isfinite(v) & reliable)
    if not use.any():
        raise InvalidParameterError("a blend layer has no finite value to take its range from")
    lo, hi = np.quantile(v[use], AUTO_RANGE)
    if not hi > lo:
        lo, hi = float(v[use].min()), float(v[use].max())
    if not hi > lo:
        hi = lo + 1.0
    return float(lo), float(hi)


def blend_arrays(arrays: Mapping[str, np.ndarray], layers: str | Sequence[BlendLayer | str],
                 *, reliable: np.ndarray | None = None
                 ) -> tuple[np.ndarray, tuple[BlendLayer, ...]]:
    """Render a blend stack over per-vertex arrays or raster images of the same shape.

    Parameters
    ----------
    arrays : mapping of str to array
        The layers by name; all of one shape ((n,) per vertex, (H, W) per pixel). An (n, 3)
        or (H, W, 3) colour layer enters by its luminance 0.3 R + 0.59 G + 0.11 B (RVT's).
    layers : str or sequence
        A recipe name, a spec string or :class:`BlendLayer` items, top layer first
        (:func:`parse_layers`).
    reliable : bool array, optional
        Where the automatic ranges are taken (e.g. ``open_border == 0``).

    Returns
    -------
    result : array in [0, 1]
        The render (NaN where an input is NaN).
    used : tuple of BlendLayer
        The stack with every automatic range replaced by the values used (recorded).

    Notes
    -----
    Bottom-up: R = t_bottom; for each layer above, R ← o·blend(t, R) + (1 − o)·R
    (RVT ``render_all_images``), with t the layer's normalised values.
    """
    stack = parse_layers(layers)
    missing = [lay.array for lay in stack if lay.array not in arrays]
    if missing:
        raise InvalidParameterError(
            f"the blend needs the layer(s) {', '.join(missing)}, which are not there (present: "
            f"{', '.join(sorted(arrays)) or 'none'}): compute them first")
    used: list[BlendLayer] = []
    result = None
    for lay in reversed(stack):
        v = np.asarray(arrays[lay.array], dtype=np.float64)
        if v.ndim >= 2 and v.shape[-1] in (3, 4) and (result is None or v.ndim > result.ndim):
            v = 0.3 * v[..., 0] + 0.59 * v[..., 1] + 0.11 * v[..., 2]
        if result is not None and v.shape != result.shape:
            raise InvalidParameterError(
                f"blend layer {lay.array!r} has shape {v.shape}, the others {result.shape}")
        lo, hi = lay.minimum, lay.maximum
        if lo is None or hi is None:
            alo, ahi = _auto_range(v, reliable)
            lo = alo if lo is None else lo
            hi = ahi if hi is None else hi
            if not hi > lo:
                raise InvalidParameterError(
                    f"blend layer {lay.array!r}: the range [{lo:g}, {hi:g}] is empty")
        used.append(replace(lay, minimum=float(lo), maximum=float(hi)))
        t = normalise(v, lo, hi, invert=lay.invert)
        if result is None:
            result = t
            continue
        o = lay.opacity / 100.0
        result = o * blend_modes(lay.mode, t, result) + (1.0 - o) * result
    return np.clip(result, 0.0, 1.0), tuple(reversed(used))


def _light(sun_azimuth: float, sun_elevation: float) -> tuple[float, float, float]:
    az, el = math.radians(sun_azimuth), math.radians(sun_elevation)
    return math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)


def slope_hillshade(normals: np.ndarray, base_normals: np.ndarray, up: np.ndarray, *,
                    sun_azimuth: float = 315.0, sun_elevation: float = 35.0,
                    fallback: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Slope (degrees) and hillshade of vertex normals in their base frames.

    Each vertex's frame is a DEM's: zenith the base normal b (best-fit plane within r),
    north the object's ``up`` projected on the base plane (``fallback`` where up ∥ b), east =
    north × b. slope = ∠(n, b); hillshade = n · l with l = (cos e sin a, cos e cos a, sin e) in
    (east, north, zenith), a the azimuth clockwise from north, e the elevation — RVT's
    cos z cos s + sin z sin s cos(a − aspect). Hillshade is in [−1, 1] (VAT cuts it at 0).

    Parameters
    ----------
    normals, base_normals : (n, 3) arrays
        Unit vertex normals and the unit normals of the base surface.
    up : (3,) array
        The object's up.
    sun_azimuth, sun_elevation : float
        Light direction, degrees (RVT default 315°, 35°).
    fallback : (3,) array, optional
        North where up is along the base normal (default: any perpendicular).

    Returns
    -------
    slope : (n,) array, degrees in [0, 180]
    hillshade : (n,) array in [−1, 1]
    """
    n = np.asarray(normals, dtype=np.float64)
    b = np.asarray(base_normals, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    north = up[None, :] - (b @ up)[:, None] * b
    ln = np.linalg.norm(north, axis=1)
    weak = ln < 1e-3
    if weak.any():
        fb = np.asarray(fallback if fallback is not None else np.roll(up, 1), dtype=np.float64)
        alt = fb[None, :] - (b[weak] @ fb)[:, None] * b[weak]
        north[weak] = alt
        ln[weak] = np.linalg.norm(alt, axis=1)
    north /= np.maximum(ln, 1e-300)[:, None]
    east = np.cross(north, b)
    le, ln_, lz = _light(sun_azimuth, sun_elevation)
    cosb = np.clip(np.einsum("ij,ij->i", n, b), -1.0, 1.0)
    slope = np.degrees(np.arccos(cosb))
    light = le * east + ln_ * north + lz * b
    shade = np.clip(np.einsum("ij,ij->i", n, light), -1.0, 1.0)
    return slope, shade


def raster_slope_hillshade(dem: np.ndarray, pixel: float, *, sun_azimuth: float = 315.0,
                           sun_elevation: float = 35.0) -> tuple[np.ndarray, np.ndarray]:
    """Slope (degrees) and hillshade of a DEM raster (image up = north, rows downward).

    Normals (−∂z/∂x, ∂z/∂y, 1)/|·| of the heights toward the viewer (x right, y up, so the row
    derivative changes sign), then as :func:`slope_hillshade` with base normal (0, 0, 1).
    NaN where the DEM is NaN or a neighbour is.
    """
    z = np.asarray(dem, dtype=np.float64)
    gy_rows, gx = np.gradient(z, float(pixel))
    nrm = np.stack([-gx, gy_rows, np.ones_like(z)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    slope = np.degrees(np.arccos(np.clip(nrm[..., 2], -1, 1)))
    le, ln_, lz = _light(sun_azimuth, sun_elevation)
    shade = np.clip(nrm[..., 0] * le + nrm[..., 1] * ln_ + nrm[..., 2] * lz, -1, 1)
    return slope, shade


# ----------------------------------------------------------------------------- PyVista-facing
def _check_sun(sun_azimuth, sun_elevation):
    if not np.isfinite(sun_azimuth):
        raise InvalidParameterError(f"sun_azimuth must be a finite angle, got {sun_azimuth!r}")
    if not 0.0 < float(sun_elevation) <= 90.0:
        raise InvalidParameterError(
            f"sun_elevation must be in (0, 90] degrees, got {sun_elevation!r}")


def blend(mesh: pv.PolyData, *, layers: str = "vat", radius: float = 10.0,
          azimuths: int = 8, elevations: int = 18, sun_azimuth: float = 315.0,
          sun_elevation: float = 35.0, up: Sequence[float] | None = None,
          progress_bar: bool = False,
          progress: Callable[[float, str], bool | None] | None = None,
          context: MeshContext | None = None) -> pv.PolyData:
    """Blend visualisation layers per vertex: RVT's VAT recipe, or any stack of point arrays.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm, faces oriented outward; open meshes are fine.
    layers : str or sequence of BlendLayer
        ``"vat"`` (RVT's archaeological recipe: sky-view factor multiply 25 % 0.7–1, positive
        openness overlay 50 % 68°–93°, slope luminosity 50 % 0°–50° inverted, hillshade normal
        100 % 0–1), or a stack top layer first, ``"array:mode:opacity[:min:max][:invert],..."``
        of any point arrays (modes normal, multiply, screen, overlay, soft_light, luminosity;
        opacity in %; min/max in the array's unit, ``auto`` = deciles).
    radius : float
        Analysis radius r, mm: the ray length of svf/po/no and the best-fit planes that are
        slope's and hillshade's base surface (as :func:`stelaevis.ambient_occlusion`).
    azimuths, elevations : int
        k azimuths and j samples per meridian of svf/po/no when they are computed.
    sun_azimuth, sun_elevation : float
        Hillshade light, degrees: azimuth clockwise from up, elevation above the base plane
        (RVT: 315°, 35°).
    up : (3,) vector, optional
        The object's up ("north" of the hillshade); default the long principal axis e1
        (:func:`stelaevis.measure.projection.principal_frame`).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh's context (ray scene, planes), as :func:`stelaevis.ambient_occlusion`.

    Returns
    -------
    pyvista.PolyData
        A copy with ``blend`` (float in [0, 1], carvings dark) and the layers it computed
        (``svf``, ``po``, ``no`` in radians, ``slope`` in degrees, ``hillshade`` in [−1, 1])
        when the mesh lacked them; the stack with the ranges used, r and the sun recorded in
        the provenance. Arrays already on the mesh are used as they are.

    Raises
    ------
    InvalidParameterError
        A bad stack (unknown mode, opacity, range), a layer that is neither on the mesh nor
        computable, a bad sun or radius.

    Examples
    --------
    >>> out = stelaevis.blend(mesh, layers="vat", radius=10.0)
    >>> out = mesh.stelaevis.blend(layers="vo:multiply:60,curvature_color:normal:100")
    """
    from stelaevis._core import provenance
    from stelaevis._core.context import context_of
    from stelaevis.measure.projection import principal_frame
    from stelaevis.occlusion.ambient import ambient_occlusion

    stack = parse_layers(layers)
    _check_sun(sun_azimuth, sun_elevation)
    r = float(radius)
    if not (np.isfinite(r) and r > 0):
        raise InvalidParameterError(f"radius must be a positive length in mm, got {radius!r}")
    need = {lay.array for lay in stack}
    have = set(mesh.point_data.keys())
    unknown = sorted(need - have - set(COMPUTED))
    if unknown:
        raise InvalidParameterError(
            f"the blend needs point array(s) {', '.join(unknown)}, which the mesh does not carry "
            f"(it has: {', '.join(sorted(have)) or 'none'}; computed here: "
            f"{', '.join(COMPUTED)}): compute them first, e.g. stelaevis.ambient_occlusion or "
            "stelaevis.curvature_coloring")
    todo = [m for m in (N.SVF, N.PO, N.NO) if m in need and m not in have]
    shading = [m for m in (N.SLOPE, N.HILLSHADE) if m in need and m not in have]
    ctx = context_of(mesh, context=context)
    steps = len(todo) + bool(shading) + 1
    prog = Progress(steps, "blend", progress=progress)
    arrays: dict[str, np.ndarray] = {k: np.asarray(mesh.point_data[k]) for k in need & have}
    out = mesh.copy(deep=True)
    if todo:
        occ = ambient_occlusion(mesh, method=todo, radius=r, azimuths=azimuths,
                                elevations=elevations, grey=False, progress_bar=progress_bar,
                                progress=progress, context=ctx)
        for m in todo:
            arrays[m] = np.asarray(occ.point_data[m])
            out.point_data[m] = arrays[m]
        prog.advance(len(todo))
    border = ctx.open_border(r)
    if shading:
        base = ctx.frames(r, progress_bar=progress_bar)[0]
        if up is None:
            _, E = principal_frame(ctx.points, ctx.faces)
            up_v, fb = E[0], E[2]
        else:
            up_v = np.asarray(up, dtype=np.float64)
            if up_v.shape != (3,) or not np.linalg.norm(up_v) > 0:
                raise InvalidParameterError(f"up must be a non-zero 3-vector, got {up!r}")
            fb = None
        slope, shade = slope_hillshade(ctx.vertex_normals, base, up_v,
                                       sun_azimuth=sun_azimuth, sun_elevation=sun_elevation,
                                       fallback=fb)
        for m, v in ((N.SLOPE, slope), (N.HILLSHADE, shade)):
            if m in shading:
                arrays[m] = v
                out.point_data[m] = v
        prog.advance(1)
    result, used = blend_arrays(arrays, stack, reliable=border == 0)
    out.point_data[N.BLEND] = result.astype(np.float32)
    if N.OPEN_BORDER not in out.point_data:
        out.point_data[N.OPEN_BORDER] = border.copy()
    prog.advance(1)
    prog.close()
    params = dict(layers=[lay.spec() for lay in used], radius=r, azimuths=int(azimuths),
                  elevations=int(elevations), sun_azimuth=float(sun_azimuth),
                  sun_elevation=float(sun_elevation),
                  up=None if up is None else [float(x) for x in up],
                  computed=todo + shading)
    provenance.stamp(out, "blend", params, source_mesh=mesh)
    return out


def blend_raster(raster: Raster, layers: str | Sequence[BlendLayer | str] = "vat", *,
                 sun_azimuth: float = 315.0, sun_elevation: float = 35.0,
                 name: str = N.BLEND) -> tuple[np.ndarray, tuple[BlendLayer, ...]]:
    """Blend the layers of an orthographic raster (:class:`stelaevis.measure.projection.Raster`).

    The stack reads the raster's projected layers; ``slope`` and ``hillshade`` missing from
    them are computed from its DEM as RVT does on a terrain model
    (:func:`raster_slope_hillshade`, image up = north). Project the 3D layers first, e.g.
    ``project(mesh_with_svf_po, layer=["svf", "po"])``. The render is stored as
    ``raster.layers[name]`` (float32, NaN off the object) and returned with the stack used.
    """
    _check_sun(sun_azimuth, sun_elevation)
    stack = parse_layers(layers)
    arrays = dict(raster.layers)
    need = {lay.array for lay in stack}
    if need & {N.SLOPE, N.HILLSHADE} - set(arrays):
        slope, shade = raster_slope_hillshade(raster.dem, raster.pixel,
                                              sun_azimuth=sun_azimuth,
                                              sun_elevation=sun_elevation)
        arrays.setdefault(N.SLOPE, slope)
        arrays.setdefault(N.HILLSHADE, shade)
    result, used = blend_arrays(arrays, stack, reliable=np.asarray(raster.mask, bool))
    result = np.where(raster.mask, result, np.nan).astype(np.float32)
    raster.layers[name] = result
    raster.parameters = {**raster.parameters, f"{name}_layers": [lay.spec() for lay in used],
                         f"{name}_sun": [float(sun_azimuth), float(sun_elevation)]}
    return result, used
