"""Non-photorealistic shadings that show relief: exaggerated shading and radiance scaling.

Both exist as rasters (from the normals of a :class:`~stelaevis.relight.Surface`, smoothed with
masked Gaussian filters in pixels) and as mesh layers (per-vertex values, normals smoothed by
repeated 1-ring averaging matching a Gaussian of the same σ).

Exaggerated shading (Rusinkiewicz, Burns & DeCarlo 2006)
    Normals n_0 (unsmoothed), n_1 … n_k smoothed at σ_1 < … < σ_k. Pass i (0 ≤ i < k) shades
    n_i with the light projected onto the plane perpendicular to the next-coarser normal,
    l_i = normalize(l − (l·n_{i+1}) n_{i+1}) (a locally grazing light), c_i = clamp(a n_i·l_i,
    −1, 1); the base coat is c_b = clamp(n_k·l, −1, 1). The image is
    ½ + ½ [k_b c_b + (1 − k_b) Σ w_i c_i], w_i ∝ σ_{i+1}^(−b) (Σ w_i = 1): ``exaggeration`` a,
    ``detail`` b, ``base`` k_b.

Radiance scaling (Vergne, Pacanowski, Barla, Granier & Schlick 2010)
    The shading δ ∈ [0, 1] (here Lambert, max(0, n·l)) is multiplied by
    σ(k, δ) = (α e + δ (1 − α (1 + e))) / (α + δ (e − α (1 + e))), e = exp(−γ k),
    with k = tanh(κ · s) a dimensionless mean curvature (κ in 1/mm, convex > 0, s =
    ``curvature_scale`` mm). σ = 1 where δ = α; on convex parts bright shading is brightened and
    dark shading darkened (by up to e^{±γ k}), on concave parts the reverse: the shading's
    contrast follows the curvature. ``gamma`` γ ≥ 0 (0 = no effect), ``alpha`` α ∈ (0, 1).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core.errors import InvalidParameterError
from stelaevis.relight.render import Surface, light_vector

if TYPE_CHECKING:
    import pyvista as pv

    from stelaevis._core.context import MeshContext

__all__ = ["exaggerated_shading", "radiance_scaling", "exaggerated_shading_layer",
           "radiance_scaling_layer", "scaling_factor", "normal_curvature"]

DEFAULT_SCALES = (0.5, 1.0, 2.0, 4.0, 8.0)   # mm


def _unit_rows(x: np.ndarray) -> np.ndarray:
    ln = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.divide(x, ln, out=np.zeros_like(x), where=ln > 1e-12)


def _scales(scales) -> np.ndarray:
    s = np.atleast_1d(np.asarray(scales, dtype=np.float64))
    if s.size < 1 or not np.isfinite(s).all() or (s <= 0).any() or (np.diff(s) <= 0).any():
        raise InvalidParameterError(f"scales must be increasing positive sizes in mm, got "
                                    f"{np.ravel(scales).tolist()}")
    return s


def _combine(normals: list, L: np.ndarray, scales: np.ndarray, a: float, b: float,
             base: float) -> np.ndarray:
    """The exaggerated-shading sum over passes (normals: list of (..., 3), n_0 first)."""
    if not (a > 0):
        raise InvalidParameterError(f"exaggeration must be > 0, got {a!r}")
    if not 0 <= base <= 1:
        raise InvalidParameterError(f"base must be in [0, 1], got {base!r}")
    w = scales ** (-float(b))
    w = w / w.sum()
    total = np.zeros(normals[0].shape[:-1])
    for i in range(len(normals) - 1):
        nn = normals[i + 1]
        li = L - (nn @ L)[..., None] * nn
        li = _unit_rows(li)
        flat = np.linalg.norm(li, axis=-1) < 0.5              # light along the smoothed normal
        li[flat] = L
        c = np.clip(a * np.einsum("...k,...k->...", normals[i], li), -1.0, 1.0)
        total += w[i] * c
    cb = np.clip(normals[-1] @ L, -1.0, 1.0)
    return 0.5 + 0.5 * (base * cb + (1.0 - base) * total)


def _smooth_raster(normals: np.ndarray, mask: np.ndarray, sigma_px: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    m = mask.astype(np.float64)
    w = gaussian_filter(m, sigma_px, mode="constant")
    out = np.empty(normals.shape, np.float64)
    for k in range(3):
        out[..., k] = gaussian_filter(np.where(mask, normals[..., k], 0.0), sigma_px,
                                      mode="constant")
    out /= np.maximum(w, 1e-12)[..., None]
    return _unit_rows(out)


def _surface_inputs(surf):
    if not isinstance(surf, Surface):
        raise InvalidParameterError("pass a Surface (stelaevis.relight.surface or Stack.surface)")
    n = np.nan_to_num(surf.normals.astype(np.float64))
    return n, surf.mask, surf.pixel


def _raster_light(azimuth, elevation, light):
    if light is not None:
        return _unit_rows(np.asarray(light, dtype=np.float64).reshape(3))
    return light_vector(float(azimuth), float(elevation))


def exaggerated_shading(surf: Surface, *, azimuth: float = 315.0, elevation: float = 45.0,
                        light: ArrayLike | None = None,
                        scales: Sequence[float] = DEFAULT_SCALES, exaggeration: float = 5.0,
                        detail: float = 0.5, base: float = 0.25) -> np.ndarray:
    """Multi-scale exaggerated shading of a view.

    Parameters
    ----------
    surf : Surface
        The view (its normals, mask and pixel size).
    azimuth, elevation : float
        The global light, degrees in the raster frame (default upper left, 45°).
    light : (3,) array_like, optional
        The light as a raster-frame vector instead.
    scales : sequence of float
        Smoothing σ of n_1 … n_k, mm, increasing.
    exaggeration : float
        a (> 0): 1 = plain cosines, larger = harder, toon-like transitions (5: the best
        carved-vs-uncarved W1 on the sample stela among 2, 5, 10, 20).
    detail : float
        b: pass weights ∝ σ^(−b) (0 = all scales alike, larger = more fine detail).
    base : float
        Weight k_b of the base coat (most-smoothed normals, real light).

    Returns
    -------
    (H, W) float32 array
        In [0, 1], 0 off the object.

    Raises
    ------
    InvalidParameterError
        Not a Surface, scales not increasing, a non-positive exaggeration or a base
        outside [0, 1].
    """
    n0, mask, pixel = _surface_inputs(surf)
    s = _scales(scales)
    L = _raster_light(azimuth, elevation, light)
    normals = [n0] + [_smooth_raster(n0, mask, sg / pixel) for sg in s]
    img = _combine(normals, L, s, float(exaggeration), float(detail), float(base))
    return np.where(mask, img, 0.0).astype(np.float32)


def scaling_factor(k: np.ndarray, delta: np.ndarray, *, gamma: float = 1.0,
                   alpha: float = 0.5) -> np.ndarray:
    """The radiance-scaling factor σ(k, δ) of Vergne et al. 2010 (see the module notes).

    Parameters
    ----------
    k : array
        Curvature term in [-1, 1] (tanh of the scaled curvature).
    delta : array
        Shading term in [0, 1].
    gamma : float
        Strength γ >= 0.
    alpha : float
        Threshold α in (0, 1).

    Returns
    -------
    array
        σ(k, δ), the factor the shading is multiplied by.

    Raises
    ------
    InvalidParameterError
        ``gamma`` < 0 or ``alpha`` outside (0, 1).
    """
    gamma = float(gamma)
    alpha = float(alpha)
    if not gamma >= 0:
        raise InvalidParameterError(f"gamma must be >= 0, got {gamma!r}")
    if not 0 < alpha < 1:
        raise InvalidParameterError(f"alpha must be in (0, 1), got {alpha!r}")
    e = np.exp(-gamma * np.asarray(k, dtype=np.float64))
    d = np.clip(np.asarray(delta, dtype=np.float64), 0.0, 1.0)
    return (alpha * e + d * (1 - alpha * (1 + e))) / (alpha + d * (e - alpha * (1 + e)))


def normal_curvature(surf: Surface, *, sigma: float = 1.0) -> np.ndarray:
    """Mean curvature (1/mm, convex > 0) of a view from its normals smoothed at ``sigma`` mm.

    Κ = ½ div(n_x, n_y) (exact for a height field's H with this sign).

    Parameters
    ----------
    surf : Surface
        The view.
    sigma : float
        Smoothing of the normals, mm.

    Returns
    -------
    (H, W) array
        κ, 1/mm; NaN off the object.
    """
    n0, mask, pixel = _surface_inputs(surf)
    n = _smooth_raster(n0, mask, max(float(sigma), 1e-6) / pixel) if sigma else n0
    dnx = np.gradient(n[..., 0], pixel, axis=1)                # x = image right = +column
    dny = -np.gradient(n[..., 1], pixel, axis=0)               # y = image up = −row
    kappa = 0.5 * (dnx + dny)
    return np.where(mask, kappa, np.nan)


def radiance_scaling(surf: Surface, *, azimuth: float = 315.0, elevation: float = 45.0,
                     light: ArrayLike | None = None, shading: np.ndarray | None = None,
                     gamma: float = 1.0, alpha: float = 0.5, curvature_scale: float = 2.0,
                     sigma: float = 1.0) -> np.ndarray:
    """Curvature-driven radiance scaling of a view (Vergne et al. 2010).

    The curvature is :func:`normal_curvature` at ``sigma`` mm; k = tanh(κ · ``curvature_scale``).

    Parameters
    ----------
    surf : Surface
        The view.
    azimuth, elevation : float
        The light, degrees in the raster frame.
    light : (3,) array_like, optional
        The light as a raster-frame vector instead.
    shading : array, optional
        An image of the view to scale (e.g. ``Stack.images[k]``; grey or colour); default the
        Lambert shading max(0, n·l) of the light.
    gamma, alpha : float
        Strength and threshold of :func:`scaling_factor`.
    curvature_scale : float
        mm: k = tanh(κ · curvature_scale).
    sigma : float
        Smoothing of the normals, mm.

    Returns
    -------
    float32 array
        The scaled shading, 0 off the object.

    Raises
    ------
    InvalidParameterError
        A shading image of another shape, or a bad ``gamma``/``alpha``.
    """
    n0, mask, pixel = _surface_inputs(surf)
    if shading is None:
        L = _raster_light(azimuth, elevation, light)
        shading = np.clip(n0 @ L, 0.0, 1.0) * surf.albedo if not surf.is_colour else \
            np.clip(n0 @ L, 0.0, 1.0)[..., None] * surf.albedo
    img = np.asarray(shading, dtype=np.float64)
    if img.shape[:2] != mask.shape:
        raise InvalidParameterError(f"shading has shape {img.shape}, the view {mask.shape}")
    k = np.tanh(np.nan_to_num(normal_curvature(surf, sigma=sigma)) * float(curvature_scale))
    delta = img.mean(axis=2) if img.ndim == 3 else img
    f = scaling_factor(k, delta, gamma=gamma, alpha=alpha)
    out = img * (f[..., None] if img.ndim == 3 else f)
    m = mask[..., None] if img.ndim == 3 else mask
    return np.where(m, np.clip(out, 0.0, None), 0.0).astype(np.float32)


# =========================================================================== mesh layers
RING_PASSES_MAX = 40          # beyond this many 1-ring passes a scale is smoothed on a grid
GRID_CELLS_MAX = 30_000_000


def _grid_smooth(V: np.ndarray, X: np.ndarray, w: np.ndarray, sigma: float) -> np.ndarray | None:
    """Gaussian smoothing of per-vertex vectors on a regular 3-D grid.

    Gaussian smoothing (σ mm) of per-vertex vectors X weighted by w, on a regular 3-D grid of
    step σ/2: sums deposited in the nearest cell, filtered, read back trilinearly (normalised
    convolution). None if the grid would be too large.
    """
    from scipy.ndimage import gaussian_filter, map_coordinates

    h = 0.5 * sigma
    lo = V.min(axis=0) - 4.0 * sigma
    ijk = np.floor((V - lo) / h).astype(np.int64)
    dims = ijk.max(axis=0) + 9
    if int(np.prod(dims)) > GRID_CELLS_MAX:
        return None
    flat = np.ravel_multi_index(ijk.T, dims)
    size = int(np.prod(dims))
    coords = ((V - lo) / h - 0.5).T
    den = gaussian_filter(np.bincount(flat, weights=w, minlength=size).reshape(dims), 2.0,
                          mode="constant")
    den_v = map_coordinates(den, coords, order=1, mode="constant")
    out = np.empty_like(X)
    for k in range(X.shape[1]):
        g = np.bincount(flat, weights=w * X[:, k], minlength=size).reshape(dims)
        g = gaussian_filter(g, 2.0, mode="constant")
        out[:, k] = map_coordinates(g, coords, order=1, mode="constant") / np.maximum(den_v,
                                                                                     1e-300)
    return out


def _mesh_normals_at_scales(V, F, scales, progress=None):
    """Area-weighted vertex normals and the same smoothed by Gaussians of σ = scales.

    Small σ: repeated 1-ring averaging (each pass adds a variance of ≈ 0.43 ℓ̄², variances add,
    so each scale continues from the previous one); σ needing more than RING_PASSES_MAX further
    passes: normalised convolution on a grid of step σ/2 (:func:`_grid_smooth`).
    """
    from stelaevis._core import meshutil
    from stelaevis.dor.curvatures import (
        area_normals,
        mean_edge_length,
        ring_apply,
        ring_matrix,
    )

    n = area_normals(V, F)
    A = None
    ell = mean_edge_length(V, F)
    out = [n]
    done = 0
    cur = n
    area = None
    for s in scales:
        total = max(1, int(round(s * s / (0.43 * ell * ell))))   # passes for σ = s
        res = None
        if total - done > RING_PASSES_MAX:
            if area is None:
                area = meshutil.vertex_areas(V, F)
            res = _grid_smooth(V, n, area, float(s))
        if res is None:
            A = ring_matrix(F, len(V)) if A is None else A
            for _ in range(total - done):
                cur = ring_apply(A, cur)
            done = max(total, done)
            res = cur
        out.append(_unit_rows(res))
        if progress is not None:
            progress.check()
    return out


def _world_light(mesh, V, F, light, azimuth, elevation, side):
    if light is not None:
        return _unit_rows(np.asarray(light, dtype=np.float64).reshape(3))
    from stelaevis.measure.projection import principal_frame, view_axes

    _, E = principal_frame(V, F)
    a_u, a_v, d = view_axes(side, E)
    L = light_vector(float(azimuth), float(elevation))
    return _unit_rows(L[0] * a_u + L[1] * a_v - L[2] * d)


def exaggerated_shading_layer(mesh: pv.PolyData, *, light: ArrayLike | None = None,
                              azimuth: float = 315.0, elevation: float = 45.0,
                              side: str = "front", scales: Sequence[float] = DEFAULT_SCALES,
                              exaggeration: float = 5.0, detail: float = 0.5,
                              base: float = 0.25, name: str = "exaggerated_shading",
                              progress: Callable[[float, str], bool | None] | None = None,
                              context: MeshContext | None = None) -> pv.PolyData:
    """Exaggerated shading as a per-vertex layer.

    Normals smoothed at ``scales`` (mm) by 1-ring averaging (variance ≈ 0.43 ℓ̄² per pass), or,
    for the scales that would need more than 40 further passes, by a Gaussian on a grid of step
    σ/2 (the two faces of an object thinner than ~3σ then mix).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    light : (3,) array_like, optional
        A world direction toward the light.
    azimuth, elevation : float
        By default the light in the raster frame of ``side``, degrees (the PCA frame of
        :func:`stelaevis.project`).
    side : str
        The view defining that frame.
    scales : sequence of float
        Smoothing σ of the normals, mm, increasing.
    exaggeration, detail, base : float
        As :func:`exaggerated_shading`.
    name : str
        The point array written.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The surface's context: the smoothed normals are kept there per set of scales, so a
        new light (the desktop app's light control) costs only the shading sums.

    Returns
    -------
    pyvista.PolyData
        A copy of ``mesh`` with point array ``name`` (float32 in [0, 1]).

    Raises
    ------
    InvalidParameterError
        As :func:`exaggerated_shading`.
    """
    import pyvista as pv

    from stelaevis._core import meshutil
    from stelaevis._core.context import context_of
    from stelaevis._core.progress import Progress
    from stelaevis._core.provenance import stamp

    V, F = meshutil.triangles(mesh)
    s = _scales(scales)
    L = _world_light(mesh, V, F, light, azimuth, elevation, side)
    ctx = context_of(mesh, context=context)
    with Progress(1, "exaggerated shading", progress=progress) as prog:
        normals = ctx.cached(("relight.exaggerated_normals", tuple(s.tolist())),
                             lambda: _mesh_normals_at_scales(V, F, s, prog))
    val = _combine(normals, L, s, float(exaggeration), float(detail), float(base))
    out = pv.PolyData(mesh, deep=True)
    out.point_data[name] = val.astype(np.float32)
    return stamp(out, "exaggerated_shading",
                 {"light": L.tolist(), "scales": s.tolist(), "exaggeration": exaggeration,
                  "detail": detail, "base": base}, source_mesh=mesh)


def radiance_scaling_layer(mesh: pv.PolyData, *, light: ArrayLike | None = None,
                           azimuth: float = 315.0, elevation: float = 45.0,
                           side: str = "front", gamma: float = 1.0, alpha: float = 0.5,
                           curvature_scale: float = 2.0, radius: float | None = None,
                           name: str = "radiance_scaling",
                           progress: Callable[[float, str], bool | None] | None = None,
                           context: MeshContext | None = None) -> pv.PolyData:
    """Radiance-scaled Lambert shading as a per-vertex layer.

    The curvature is the mean curvature of :func:`stelaevis.curvature` (Rusinkiewicz estimate at
    ``radius`` mm, default 3 mean edge lengths); k = tanh(H · ``curvature_scale``).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    light : (3,) array_like, optional
        A world direction toward the light.
    azimuth, elevation : float
        By default the light in the raster frame of ``side``, degrees.
    side : str
        The view defining that frame.
    gamma, alpha : float
        Strength and threshold of :func:`scaling_factor`.
    curvature_scale : float
        mm: k = tanh(H · curvature_scale).
    radius : float, optional
        Curvature radius, mm.
    name : str
        The point array written.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The surface's context: the mean curvature is kept there per radius, so a new light
        costs only the scaling.

    Returns
    -------
    pyvista.PolyData
        A copy of ``mesh`` with point array ``name``.

    Raises
    ------
    InvalidParameterError
        A bad ``gamma``/``alpha``.
    """
    import pyvista as pv

    from stelaevis._core import meshutil
    from stelaevis._core.context import context_of
    from stelaevis._core.provenance import stamp
    from stelaevis.dor.curvatures import area_normals, curvature

    V, F = meshutil.triangles(mesh)
    L = _world_light(mesh, V, F, light, azimuth, elevation, side)
    ctx = context_of(mesh, context=context)
    H = ctx.cached(("relight.mean_curvature", None if radius is None else float(radius)),
                   lambda: np.asarray(curvature(mesh, radius=radius, method="rusinkiewicz",
                                                progress=progress)
                                      .point_data["mean_curvature"]))
    n = area_normals(V, F)
    delta = np.clip(n @ L, 0.0, 1.0)
    k = np.tanh(H * float(curvature_scale))
    val = delta * scaling_factor(k, delta, gamma=gamma, alpha=alpha)
    out = pv.PolyData(mesh, deep=True)
    out.point_data[name] = val.astype(np.float32)
    return stamp(out, "radiance_scaling",
                 {"light": L.tolist(), "gamma": gamma, "alpha": alpha,
                  "curvature_scale": curvature_scale, "radius": radius}, source_mesh=mesh)
