"""Display mappings: scalar values to grey levels and colours (Part II; §A7.3, §B4).

The science modules compute values (occlusion, curvature, heights); how they are shown is
decided here, once, for the point arrays (``grey``, ``RGB``), the raster figures and the GUI:

* :func:`grey_map` — grey levels clipped at two quantiles (the 1st and 9th deciles by default,
  Part II's mapping of the occlusion methods);
* :func:`grey_image` — the same on the object's pixels of an image, white off the object;
* :func:`hillshade` — a shaded-relief image of a DEM (the figure of a raster without a layer);
* :func:`colour_values` — the curvature colouring's grey or cool-warm ramp of atan(λ κ).
"""

from __future__ import annotations

import math

import numpy as np

from stelaevis._core.errors import InvalidParameterError

__all__ = ["colour_values", "grey_image", "grey_limits", "grey_map", "hillshade"]


def grey_limits(values: np.ndarray, *, lower: float = 0.1, upper: float = 0.9,
                mask: np.ndarray | None = None) -> tuple[float, float] | None:
    """The values drawn black and white by :func:`grey_map`: its clipping quantiles.

    Parameters
    ----------
    values : (n,) array
        Per-vertex values.
    lower, upper : float
        Clipping quantiles.
    mask : (n,) bool array, optional
        Reliable vertices the quantiles are taken over.

    Returns
    -------
    (float, float) or None
        ``(q_lo, q_hi)`` in the values' unit (a colour bar's range); None without finite values.
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    use = np.isfinite(a)
    if mask is not None:
        use &= np.asarray(mask, dtype=bool).ravel()
    if not use.any():
        return None
    lo, hi = np.quantile(a[use], [lower, upper])
    return float(lo), float(hi)


def grey_map(values: np.ndarray, *, lower: float = 0.1, upper: float = 0.9,
             mask: np.ndarray | None = None, invert: bool = False) -> np.ndarray:
    """Grey levels 0–255 clipped at the ``lower`` and ``upper`` quantiles (Part II; §A7.3).

    q_lo, q_hi = quantiles of the finite values on the ``mask`` (reliable vertices; default
    all); grey = round(255 (clip(a, q_lo, q_hi) − q_lo) / (q_hi − q_lo)); 128 where q_hi = q_lo
    and for NaN. ``invert`` flips dark and light (used for methods where carvings are high).
    With the defaults (1st and 9th deciles) carvings are dark for every method of
    :func:`stelaevis.occlusion.ambient_occlusion` once its documented inversion is applied.

    Parameters
    ----------
    values : (n,) array
        Per-vertex values.
    lower, upper : float
        Clipping quantiles, 0 <= lower < upper <= 1.
    mask : (n,) bool array, optional
        Reliable vertices the quantiles are taken over (default all).
    invert : bool
        Flip dark and light.

    Returns
    -------
    (n,) uint8 array.

    Raises
    ------
    InvalidParameterError
        Quantiles out of order, or a mask of another length.
    """
    a = np.asarray(values, dtype=np.float64).ravel()
    if not 0.0 <= lower < upper <= 1.0:
        raise InvalidParameterError(
            f"grey_map needs 0 <= lower < upper <= 1 (quantiles), got lower={lower}, "
            f"upper={upper}")
    use = np.isfinite(a) | np.isinf(a)
    if mask is not None:
        m = np.asarray(mask, dtype=bool).ravel()
        if len(m) != len(a):
            raise InvalidParameterError(
                f"mask has {len(m)} entries for {len(a)} values: pass one flag per vertex")
        use &= m
    ref = a[use & np.isfinite(a)]
    out = np.full(len(a), 128, dtype=np.uint8)
    if len(ref) == 0:
        return out
    qlo, qhi = np.quantile(ref, [lower, upper])
    ok = ~np.isnan(a)
    if qhi > qlo:
        y = (np.clip(a[ok], qlo, qhi) - qlo) / (qhi - qlo)
        g = np.rint(255.0 * y).astype(np.uint8)
        g = 255 - g if invert else g
        out[ok] = g
    return out


def grey_image(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Grey display of a scalar image.

    Linear between the 1st and 9th deciles of the object's pixels (:func:`grey_map`, Part II's
    mapping), min-max when the deciles coincide, white off the object.

    Parameters
    ----------
    values : (H, W) float array
    mask : (H, W) bool array, True on the object.

    Returns
    -------
    (H, W) uint8 array.
    """
    out = np.full(values.shape, 255, np.uint8)
    ok = mask & np.isfinite(values)
    if ok.any():
        g = grey_map(values[ok])
        if g.min() == g.max():  # the deciles coincide (e.g. a mostly-zero layer): min-max
            lo, hi = float(values[ok].min()), float(values[ok].max())
            g = np.round(255 * (values[ok] - lo) / (hi - lo)).astype(np.uint8) if hi > lo else g
        out[ok] = g
    return out


def hillshade(dem: np.ndarray, pixel: float, mask: np.ndarray) -> np.ndarray:
    """Shaded relief of a DEM, lit from the upper left.

    Lambertian shading s = max(0, l·n) of the DEM's normals n = (−∂z/∂x, ∂z/∂y, 1)/|…| (image y
    points down) under a light at azimuth 315°, elevation 45°; pixels off ``mask`` take the
    lowest height first.

    Parameters
    ----------
    dem : (H, W) float array
        Heights, mm.
    pixel : float
        Pixel size, mm.
    mask : (H, W) bool array
        Pixels on the object.

    Returns
    -------
    (H, W) uint8 array
        255 s.
    """
    z = np.where(mask, dem, np.nanmin(dem) if mask.any() else 0.0).astype(np.float64)
    gy, gx = np.gradient(z, pixel)
    # light from the upper left (azimuth 315°, elevation 45°), image y axis points down
    n = np.stack([-gx, gy, np.ones_like(z)])
    n /= np.linalg.norm(n, axis=0)
    light = np.array([-1.0, 1.0, math.sqrt(2.0)]) / 2.0
    s = np.clip(np.tensordot(light, n, axes=1), 0, 1)
    return (s * 255).astype(np.uint8)


_DIVERGING = np.array([[59, 76, 192], [141, 176, 254], [221, 221, 221], [244, 154, 123],
                       [180, 4, 38]], dtype=np.float64)  # cool-warm anchors, concave = blue


def _grey_rgb(t: np.ndarray) -> np.ndarray:
    g = np.round(255.0 * t).astype(np.uint8)
    return np.repeat(g[:, None], 3, axis=1)


def _diverging_rgb(t: np.ndarray) -> np.ndarray:
    x = t * (len(_DIVERGING) - 1)
    i = np.minimum(x.astype(int), len(_DIVERGING) - 2)
    f = (x - i)[:, None]
    rgb = (1 - f) * _DIVERGING[i] + f * _DIVERGING[i + 1]
    return np.round(rgb).astype(np.uint8)


#: colour maps of :func:`colour_values`, by name: t in [0, 1] → (n, 3) uint8
COLORMAPS = {"grey": _grey_rgb, "diverging": _diverging_rgb}


def colour_values(value: np.ndarray, colormap: str) -> np.ndarray:
    """uint8 RGB of colour values in (−π/2, π/2).

    Grey (concave dark) or cool-warm diverging (concave blue).

    Parameters
    ----------
    value : (n,) float array
        Colour values, radians (e.g. atan(λ κ_p)); t = clip(½ + value/π, 0, 1).
    colormap : {"grey", "diverging"}
        A name of :data:`COLORMAPS` (other names fall back to "diverging").

    Returns
    -------
    (n, 3) uint8 array.
    """
    t = np.clip(0.5 + value / np.pi, 0.0, 1.0)
    return COLORMAPS.get(colormap, _diverging_rgb)(t)
