"""The best light, found automatically.

A search over light directions for the one that shows the carvings best.

Two scores of an image ``I`` over the object's pixels:

* ``"separation"`` (needs ground truth, e.g. the sample stela's ``carved_mask``): the W1
  distance between the standardised intensities of carved and uncarved pixels
  (:func:`stelaevis.evaluate.wasserstein`, the Part II measure, here on pixels);
* ``"contrast"`` (no ground truth): the mean, over the object, of the local standard deviation
  of ``I`` in a Gaussian window of σ mm (intensity units). On the sample stela it peaks at
  elevations of 10–20°: lower lights put most of the surface in shadow, higher ones flatten it.
  (Dividing by the mean intensity instead rewards the darkest, most shadowed image.)

The search renders the view once (:func:`stelaevis.relight.surface`), scores a grid of lights
(default 24 azimuths × 8 elevations from 5° to 75°, and the zenith; each one image with cast
shadows), then refines the best by
a pattern search (steps in azimuth and elevation halved until below 1°).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.relight.render import Surface, _surface, light_grid, light_vector

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["BestLight", "best_light", "light_score", "search_pixel", "MEASURES"]

MEASURES = ("separation", "contrast")
#: Pixels across the longest side of the bounding box at ``best_light(pixel=None)``.
AUTO_PIXELS = 300


def search_pixel(mesh: pv.PolyData, pixels: int = AUTO_PIXELS) -> float:
    """A search resolution that scales with the object: its longest extent / ``pixels``, mm.

    About ``pixels`` × ``pixels`` renders whatever the object's size (0.07 mm/px for a 20 mm
    coin, 10 mm/px for a 3 m stela at the default 300), so the search takes the same time.

    Parameters
    ----------
    mesh : pyvista.PolyData
        The surface, mm.
    pixels : int
        Pixels across the longest side of the axis-aligned bounding box.

    Returns
    -------
    float
        Pixel size, mm.

    Raises
    ------
    InvalidParameterError
        ``pixels`` < 8, or an empty or flat-to-a-point mesh.
    """
    if int(pixels) < 8:
        raise InvalidParameterError(f"pixels must be at least 8, got {pixels!r}")
    b = np.asarray(mesh.bounds, dtype=np.float64).reshape(3, 2)
    extent = float(np.max(b[:, 1] - b[:, 0])) if mesh.n_points else 0.0
    if not (np.isfinite(extent) and extent > 0):
        raise InvalidParameterError("the mesh has no extent (no points, or all at one place)")
    return extent / int(pixels)


def _truth_raster(surf: Surface, truth) -> np.ndarray | None:
    if truth is None:
        return None
    if isinstance(truth, str):
        if truth not in surf.layers:
            raise InvalidParameterError(
                f"truth {truth!r} is not a projected layer of the view: build the surface with "
                f"layer={truth!r} (best_light(mesh, truth=...) does it)")
        t = np.asarray(surf.layers[truth])
    else:
        t = np.asarray(truth)
    if t.shape != surf.shape:
        raise InvalidParameterError(f"truth raster has shape {t.shape}, the view {surf.shape}")
    t = np.nan_to_num(t.astype(np.float64)) > 0.5
    if not (t & surf.mask).any() or not (~t & surf.mask).any():
        raise InvalidParameterError("the truth raster needs carved and uncarved object pixels")
    return t


def light_score(image: np.ndarray, mask: np.ndarray, *, measure: str = "contrast",
                truth: np.ndarray | None = None, sigma_px: float = 4.0) -> float:
    """Score of one image (see the module notes).

    Parameters
    ----------
    image : (H, W) array
        The render.
    mask : (H, W) bool array
        Pixels on the object.
    measure : {"contrast", "separation"}
        Mean local standard deviation in a Gaussian window, or W1 between carved and uncarved
        pixels.
    truth : (H, W) bool array, optional
        Carved pixels (needed by ``"separation"``).
    sigma_px : float
        Window of the contrast, pixels.

    Returns
    -------
    float
        The score (larger: the carvings show better).

    Raises
    ------
    InvalidParameterError
        An unknown measure, or ``"separation"`` without ``truth``.
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 3:
        img = img.mean(axis=2)
    m = np.asarray(mask, dtype=bool)
    if measure == "separation":
        from stelaevis.evaluate import wasserstein

        if truth is None:
            raise InvalidParameterError("measure 'separation' needs truth (carved pixels)")
        return wasserstein(img[m], np.asarray(truth, dtype=bool)[m])
    if measure != "contrast":
        raise InvalidParameterError(f"measure must be one of {', '.join(MEASURES)}, got "
                                    f"{measure!r}")
    from scipy.ndimage import gaussian_filter

    s = max(float(sigma_px), 0.5)
    I = np.where(m, img, 0.0)
    w = gaussian_filter(m.astype(np.float64), s, mode="constant")
    ok = m & (w > 0.5)
    if not ok.any():
        return 0.0
    mu = gaussian_filter(I, s, mode="constant")
    mu2 = gaussian_filter(I * I, s, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.maximum(mu2[ok] / w[ok] - (mu[ok] / w[ok]) ** 2, 0.0)
    return float(np.sqrt(var).mean())


@dataclass
class BestLight:
    """The light that maximises the score.

    Attributes
    ----------
    azimuth, elevation : float
        The best light, degrees in the raster frame.
    light : (3,) array
        Its raster-frame unit vector.
    world_light : (3,) array
        The same direction in the mesh's frame.
    score : float
        Its score.
    measure : str
        ``"separation"`` or ``"contrast"``.
    zenith_score : float
        The score of the light from the viewer's direction (elevation 90°).
    tried : (k, 3) array
        Azimuth, elevation and score of every light evaluated (grid first).
    image : (H, W) array
        The render at the best light.
    surface : Surface
        The view searched.
    truth : (H, W) bool array, optional
        The carved pixels used by ``"separation"``.
    """

    azimuth: float
    elevation: float
    light: np.ndarray
    world_light: np.ndarray
    score: float
    measure: str
    zenith_score: float
    tried: np.ndarray
    image: np.ndarray = field(repr=False)
    surface: Surface = field(repr=False)
    truth: np.ndarray | None = field(repr=False, default=None)


def best_light(mesh: pv.PolyData | Surface, *, pixel: float | None = 1.0, side: str = "front",
               truth: str | np.ndarray | None = None, measure: str | None = None,
               azimuths: int | Sequence[float] = 24,
               elevations: float | Sequence[float] = (5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0,
                                                      75.0, 90.0),
               refine: bool = True, sigma: float = 2.0, shadows: bool = True,
               min_step: float = 1.0, elevation_range: tuple[float, float] = (0.5, 90.0),
               progress_bar: bool = False,
               progress: Callable[[float, str], bool | None] | None = None,
               **surface_options: object) -> BestLight:
    """Search light directions for the one that shows the carvings best.

    Parameters
    ----------
    mesh : pyvista.PolyData or Surface
        The mesh (a view is built with ``pixel``, ``side`` and ``surface_options``), or a
        :class:`Surface` already built (then those are ignored).
    pixel : float or None
        Pixel size of the search renders, mm (the score is computed at this resolution).
        None: :func:`search_pixel` (the longest extent / 300; the value used is
        ``result.surface.pixel``).
    side : str
        The view (see :func:`surface`).
    truth : str or (H, W) array, optional
        Carved pixels: a point array of the mesh (e.g. ``"carved_mask"``, projected by nearest
        corner) or a boolean raster of the view.
    measure : {"separation", "contrast"}, optional
        Default "separation" when ``truth`` is given, else "contrast".
    azimuths, elevations
        The search grid (see :func:`stelaevis.relight.light_grid`).
    refine : bool
        Pattern search from the best grid light (steps halved down to ``min_step`` degrees),
        elevations kept within ``elevation_range``.
    sigma : float
        Window of the contrast score, mm.
    shadows : bool
        Cast shadows in the renders (a raking light's shadows are part of what it shows).
    min_step : float
        Smallest step of the pattern search, degrees.
    elevation_range : (float, float)
        Elevations the search may reach, degrees.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    BestLight
        The best light, its score and render, and every light tried.

    Raises
    ------
    InvalidParameterError
        An unknown measure, ``"separation"`` without ``truth``, or a truth raster of
        another shape.
    """
    measure = measure or ("separation" if truth is not None else "contrast")
    if measure not in MEASURES:
        raise InvalidParameterError(f"measure must be one of {', '.join(MEASURES)}, got "
                                    f"{measure!r}")
    az_g, el_g = light_grid(azimuths, elevations)
    n_az = len(np.unique(az_g))
    with Progress(1000, "best light", progress_bar=progress_bar, progress=progress) as prog:
        if isinstance(mesh, Surface):
            surf = mesh
        else:
            layer = surface_options.pop("layer", None)
            layers = [] if layer is None else ([layer] if isinstance(layer, str) else
                                               list(layer))
            if isinstance(truth, str) and truth not in layers:
                layers.append(truth)
            if pixel is None:
                pixel = search_pixel(mesh)
            surf = _surface(mesh, pixel=pixel, side=side, layer=layers or None,
                            direction=surface_options.pop("direction", None),
                            up=surface_options.pop("up", None),
                            front=surface_options.pop("front", None),
                            margin_px=surface_options.pop("margin_px", 2),
                            albedo=surface_options.pop("albedo", "auto"),
                            normals=surface_options.pop("normals", "vertex"),
                            prog=prog, span=0.1)
            if surface_options:
                raise InvalidParameterError(
                    f"unknown options: {', '.join(sorted(surface_options))}")
        prog.advance(100)
        t = _truth_raster(surf, truth)
        if measure == "separation" and t is None:
            raise InvalidParameterError("measure 'separation' needs truth (carved pixels)")
        sigma_px = float(sigma) / surf.pixel
        cache: dict = {}
        expected = len(az_g) + (40 if refine else 0) + 1
        sub = prog.sub(0.9, "best light: lights", total=expected)

        def score(a, e):
            if e >= 90.0 - 1e-9:
                a, e = 0.0, 90.0                      # every azimuth is the same light
            key = (round(a % 360.0, 6), round(e, 6))
            if key not in cache:
                img = surf.shade(a, e, shadows=shadows)
                cache[key] = (light_score(img, surf.mask, measure=measure, truth=t,
                                          sigma_px=sigma_px), img)
                sub.advance(1)
            return cache[key][0]

        for a, e in zip(az_g, el_g):
            score(a, e)
        best = max(cache, key=lambda k: cache[k][0])
        if refine:
            els = np.unique(el_g)
            da = 360.0 / max(n_az, 1) / 2
            de = float(np.min(np.diff(els))) / 2 if len(els) > 1 else 5.0
            lo_e, hi_e = (float(x) for x in elevation_range)
            a, e = best
            while max(da, de) >= min_step:
                cand = [(a + da, e), (a - da, e), (a, min(e + de, hi_e)), (a, max(e - de, lo_e))]
                vals = [score(x, y) for x, y in cand]
                k = int(np.argmax(vals))
                if vals[k] > score(a, e):
                    a, e = cand[k]
                    a %= 360.0
                else:
                    da, de = da / 2, de / 2
            best = (round(a % 360.0, 6), round(e, 6))
        zen = score(0.0, 90.0)
        tried = np.array([(k[0], k[1], v[0]) for k, v in cache.items()])
    a, e = best
    s, img = cache[best]
    L = light_vector(a, e)
    return BestLight(azimuth=float(a), elevation=float(e), light=L,
                     world_light=surf.world_light(L), score=float(s), measure=measure,
                     zenith_score=float(zen), tried=tried, image=img, surface=surf, truth=t)
