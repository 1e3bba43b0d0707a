"""Raking-light renders of a mesh at a stated pixel size: Lambert shading with ray-traced shadows.

The view is the orthographic raster of :func:`stelaevis.measure.projection.project` (same PCA
frame, same sides, same pixel grid: a render and a projection of one side at one pixel size have
identical shape, ``u0`` and ``v0``). One Embree ray per pixel centre finds the visible surface
point; each light then costs one occlusion ray per lit pixel, cast from that point toward the
light (offset along the face normal so that a triangle never shadows itself).

Frames and units
----------------
Raster frame: ``x`` = image right (``a_u``), ``y`` = image up (``a_v``), ``z`` = toward the viewer
(``−d``). A light is given by its **azimuth**, degrees clockwise from image up (0° = light from the
top edge of the image, 90° = from the right, 270° = from the left; the compass convention of
cartographic hillshades, so 315° is the classic upper-left light), and its **elevation**, degrees
above the image plane (90° = from the viewer's direction). Its unit vector, pointing from the
surface toward the light, is ``(sin az cos el, cos az cos el, sin el)``.

Intensity at a pixel: ``I = ρ · (a + (1 − a) · max(0, n·l) · V)`` with ``ρ`` the albedo (1, or
the vertex colours / 255 interpolated at the hit), ``a`` the ambient fraction (default 0: pure
Lambert), ``n`` the interpolated vertex normal (or the face normal) facing the viewer, and
``V`` = 0 where the shadow ray toward ``l`` hits the mesh, else 1.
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
from stelaevis._core.progress import Progress, chunked

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["Surface", "Stack", "surface", "render", "light_vector", "light_grid",
           "light_angles", "screen_angles"]

RAY_CHUNK = 1 << 20
MAX_PIXELS = 100_000_000  # one view: ~3 GB of per-pixel work arrays


# =========================================================================== lights
def light_vector(azimuth: float | ArrayLike, elevation: float | ArrayLike) -> np.ndarray:
    """Unit light vector(s) in the raster frame from azimuth/elevation in degrees.

    ``azimuth`` clockwise from image up, ``elevation`` above the image plane; broadcasts, returns
    shape ``broadcast(azimuth, elevation).shape + (3,)``.

    Parameters
    ----------
    azimuth : float or array_like
        Degrees clockwise from image up.
    elevation : float or array_like
        Degrees above the image plane.

    Returns
    -------
    array
        Shape ``broadcast(azimuth, elevation).shape + (3,)``: unit vectors (x right, y up, z
        toward the viewer).
    """
    az = np.radians(np.asarray(azimuth, dtype=np.float64))
    el = np.radians(np.asarray(elevation, dtype=np.float64))
    az, el = np.broadcast_arrays(az, el)
    ce = np.cos(el)
    return np.stack([np.sin(az) * ce, np.cos(az) * ce, np.sin(el)], axis=-1)


def light_angles(light: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`light_vector`: (azimuth in [0, 360), elevation) in degrees.

    Parameters
    ----------
    light : (..., 3) array_like
        Light vectors in the raster frame.

    Returns
    -------
    azimuth : array
        Degrees in [0, 360).
    elevation : array
        Degrees above the image plane.
    """
    L = np.asarray(light, dtype=np.float64)
    L = L / np.linalg.norm(L, axis=-1, keepdims=True)
    az = np.degrees(np.arctan2(L[..., 0], L[..., 1])) % 360.0
    el = np.degrees(np.arcsin(np.clip(L[..., 2], -1.0, 1.0)))
    return az, el


def screen_angles(light: ArrayLike, *, direction: ArrayLike, up: ArrayLike
                  ) -> tuple[float, float]:
    """A world light direction as a 3-D viewer's camera light: angles in its screen frame.

    The screen frame of a camera looking along ``direction`` with ``up``: x = screen right
    (``up × (−direction)``), y = ``up`` made perpendicular to the direction, z = toward the
    viewer (``−direction``). The azimuth is counted **counter-clockwise from screen right**
    (0° = from the right, 90° = from the top: the desktop app's light control), unlike
    :func:`light_angles` (clockwise from image up, the rasters' compass convention); the
    elevation is above the screen plane. For a view of a raster's side, azimuth_screen =
    90° − azimuth_raster (mod 360).

    Parameters
    ----------
    light : (3,) array_like
        World direction toward the light.
    direction : (3,) array_like
        The camera's viewing direction (from the eye toward the focal point).
    up : (3,) array_like
        The camera's up vector (need not be perpendicular to ``direction``).

    Returns
    -------
    azimuth, elevation : float
        Degrees; azimuth in [0, 360).

    Raises
    ------
    InvalidParameterError
        A zero vector, or ``up`` parallel to ``direction``.
    """
    L = np.asarray(light, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    u = np.asarray(up, dtype=np.float64).reshape(3)
    nl, nd = np.linalg.norm(L), np.linalg.norm(d)
    if not (nl > 0 and nd > 0):
        raise InvalidParameterError("light and direction must be non-zero vectors")
    L, z = L / nl, -d / nd
    u = u - z * (u @ z)
    if not np.linalg.norm(u) > 1e-9:
        raise InvalidParameterError("up is parallel to the viewing direction: give another up")
    u /= np.linalg.norm(u)
    x = np.cross(u, z)
    az = float(np.degrees(np.arctan2(L @ u, L @ x))) % 360.0
    el = float(np.degrees(np.arcsin(np.clip(L @ z, -1.0, 1.0))))
    return az, el


def light_grid(azimuths: int | Sequence[float] = 16,
               elevations: float | Sequence[float] = (10.0, 25.0)
               ) -> tuple[np.ndarray, np.ndarray]:
    """The (azimuth, elevation) pairs of a stack, elevation-major.

    Parameters
    ----------
    azimuths : int or sequence of float
        A count (evenly spaced from 0°) or degrees.
    elevations : float or sequence of float
        Degrees in (0, 90].

    Returns
    -------
    azimuth, elevation : (N,) arrays
        Degrees.

    Raises
    ------
    InvalidParameterError
        No azimuth or elevation, a non-finite angle or an elevation outside (0, 90].
    """
    if np.ndim(azimuths) == 0:
        n = int(azimuths)
        if n < 1 or n != azimuths:
            raise InvalidParameterError(f"azimuths must be a count >= 1 or a list of degrees, "
                                        f"got {azimuths!r}")
        az = np.arange(n) * (360.0 / n)
    else:
        az = np.asarray(azimuths, dtype=np.float64).ravel()
    el = np.atleast_1d(np.asarray(elevations, dtype=np.float64)).ravel()
    if az.size == 0 or el.size == 0:
        raise InvalidParameterError("a stack needs at least one azimuth and one elevation")
    if not (np.isfinite(az).all() and np.isfinite(el).all()):
        raise InvalidParameterError("azimuths and elevations must be finite degrees")
    if (el <= 0).any() or (el > 90).any():
        raise InvalidParameterError(f"elevations must be in (0, 90] degrees, got {el.tolist()}")
    A, Ev = np.meshgrid(az % 360.0, el)
    return A.ravel(), Ev.ravel()


# =========================================================================== surface
@dataclass
class Surface:
    """The visible surface of one orthographic view, ready to be lit.

    Pixel (row j, column i) has its centre at ``u = u0 + (i + ½)·pixel``, ``v = v0 − (j + ½)·pixel``
    exactly as :class:`stelaevis.measure.Raster`.

    Attributes
    ----------
    side : str
        The view (a side name, or ``dir``).
    pixel : float
        Pixel size, mm.
    axes : (3, 3) array
        Rows a_u (image right), a_v (image up), d (viewing direction).
    center : (3,) array
        Origin of the image plane, mm.
    u0, v0 : float
        Image coordinates of the top-left corner, mm.
    mask : (H, W) bool array
        Pixels on the object.
    dem : (H, W) array
        Height toward the viewer, mm (NaN off the object).
    face : (H, W) int array
        Face hit per pixel.
    normals : (H, W, 3) array
        Unit shading normals in the raster frame (x right, y up, z toward the viewer; NaN off
        the object).
    albedo : array
        Reflectance in [0, 1], (H, W) grey or (H, W, 3) colour.
    layers : dict of str to array
        Projected point arrays.
    parameters : dict
        The view's parameters.
    provenance : dict
        Its provenance entry.
    """

    side: str
    pixel: float
    axes: np.ndarray            # rows a_u (image right), a_v (image up), d (viewing direction)
    center: np.ndarray
    u0: float
    v0: float
    mask: np.ndarray = field(repr=False)
    dem: np.ndarray = field(repr=False)
    face: np.ndarray = field(repr=False)
    normals: np.ndarray = field(repr=False)
    albedo: np.ndarray = field(repr=False)
    layers: dict = field(default_factory=dict, repr=False)
    parameters: dict = field(default_factory=dict, repr=False)
    provenance: dict = field(default_factory=dict, repr=False)
    # lit-side data of the visible pixels (world frame, float32, origins relative to the scene)
    _idx: np.ndarray = field(default=None, repr=False)
    _origins: np.ndarray = field(default=None, repr=False)
    _fn: np.ndarray = field(default=None, repr=False)
    _n: np.ndarray = field(default=None, repr=False)
    _rho: np.ndarray = field(default=None, repr=False)
    _scene: object = field(default=None, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the view."""
        return self.mask.shape

    @property
    def is_colour(self) -> bool:
        """True when the albedo is colour (RGB per pixel)."""
        return self.albedo.ndim == 3

    @property
    def n_visible(self) -> int:
        """Number of pixels on the object."""
        return int(self._idx.size)

    @property
    def frame(self) -> np.ndarray:
        """Rows: the raster axes x (image right), y (image up), z (toward the viewer), world."""
        return np.stack([self.axes[0], self.axes[1], -self.axes[2]])

    def world_light(self, light) -> np.ndarray:
        """A raster-frame light vector in world coordinates (unit)."""
        L = np.asarray(light, dtype=np.float64).reshape(3)
        w = L @ self.frame
        return w / np.linalg.norm(w)

    def shade(self, azimuth: float | None = None, elevation: float | None = None, *,
              light=None, shadows: bool = True, ambient: float = 0.0,
              progress: Progress | None = None) -> np.ndarray:
        """The image under one directional light (float32 in [0, 1], 0 off the object).

        Give ``azimuth`` and ``elevation`` (degrees, raster frame) or ``light`` (a raster-frame
        vector). ``progress`` is advanced by :attr:`n_visible` units in all (one per shadow ray
        as they are cast, the pixels facing away from the light at the end).
        """
        if light is None:
            if azimuth is None or elevation is None:
                raise InvalidParameterError("give azimuth and elevation, or light")
            light = light_vector(float(azimuth), float(elevation))
        Lw = self.world_light(light).astype(np.float32)
        ndl = self._n @ Lw
        lit = (ndl > 0) & ((self._fn @ Lw) > 0)
        sh = np.where(lit, ndl, np.float32(0)).astype(np.float32)
        cast = 0
        if shadows:
            sel = np.flatnonzero(lit)
            occ = _occluded(self._scene, self._origins, sel, Lw, progress)
            sh[sel[occ]] = 0.0
            cast = len(sel)
        if progress is not None:
            progress.advance(self.n_visible - cast)
        a = float(ambient)
        if a:
            sh = np.float32(a) + np.float32(1.0 - a) * sh
        H, W = self.shape
        if self.is_colour:
            out = np.zeros((H * W, 3), np.float32)
            out[self._idx] = self._rho * sh[:, None]
            return out.reshape(H, W, 3)
        out = np.zeros(H * W, np.float32)
        out[self._idx] = sh if self._rho is None else self._rho * sh
        return out.reshape(H, W)

    def count_lit(self, light) -> int:
        """Number of shadow rays :meth:`shade` casts for ``light`` (raster frame)."""
        Lw = self.world_light(light).astype(np.float32)
        return int(((self._n @ Lw > 0) & (self._fn @ Lw > 0)).sum())


def _occluded(scene, origins_rel: np.ndarray, sel: np.ndarray, Lw: np.ndarray,
              progress: Progress | None) -> np.ndarray:
    """Occlusion of the rays from ``origins_rel[sel]`` (scene-relative, float32) along ``Lw``."""
    import open3d as o3d

    out = np.empty(len(sel), dtype=bool)
    buf = np.empty((min(len(sel), RAY_CHUNK), 6), np.float32)
    buf[:, 3:] = Lw
    for s in chunked(len(sel), RAY_CHUNK, progress):
        n = s.stop - s.start
        r = buf[:n]
        r[:, :3] = origins_rel[sel[s]]
        ans = scene.scene.test_occlusions(o3d.core.Tensor.from_numpy(r), tnear=0.0,
                                          tfar=float("inf"), nthreads=scene.threads)
        out[s] = ans.numpy().astype(bool)
    return out


def _albedo_source(mesh, albedo, n):
    """Per-vertex reflectance: (n,) or (n, 3) float in [0, 1], or None for a uniform 1."""
    if albedo is None or albedo is False:
        return None, 1.0
    if isinstance(albedo, (int, float, np.floating)) and not isinstance(albedo, bool):
        a = float(albedo)
        if not (np.isfinite(a) and 0 <= a <= 1):
            raise InvalidParameterError(f"albedo must be in [0, 1], got {albedo!r}")
        return None, a
    key = albedo
    if albedo == "auto":
        key = names.RGB if names.RGB in mesh.point_data.keys() else None
        if key is None:
            return None, 1.0
    if not isinstance(key, str) or key not in mesh.point_data.keys():
        raise InvalidParameterError(
            f"albedo {albedo!r} is not a point array of the mesh (available: "
            f"{', '.join(mesh.point_data.keys()) or 'none'}); use 'auto', a number or None")
    arr = np.asarray(mesh.point_data[key])
    if len(arr) != n:
        raise InvalidParameterError(f"albedo {key!r} has {len(arr)} values for {n} vertices")
    if arr.ndim == 2 and arr.shape[1] in (3, 4):
        arr = arr[:, :3]
        if arr.dtype == np.uint8:
            return arr, 1.0
        return np.clip(arr.astype(np.float64), 0, 1), 1.0
    if arr.ndim == 1:
        a = arr.astype(np.float64)
        if arr.dtype == np.uint8:
            a = a / 255.0
        return np.clip(a, 0, 1), 1.0
    raise InvalidParameterError(f"albedo {key!r} must be one value or an RGB triple per vertex")


def _check_pixel(pixel) -> float:
    try:
        pixel = float(pixel)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"pixel must be a size in mm, got {pixel!r}") from None
    if not (np.isfinite(pixel) and pixel > 0):
        raise InvalidParameterError(f"pixel must be a positive size in mm, got {pixel!r}")
    return pixel


def surface(mesh: pv.PolyData, *, pixel: float = 0.2, side: str = "front",
            direction: ArrayLike | None = None, up: ArrayLike | None = None,
            front: ArrayLike | None = None, margin_px: int = 2,
            albedo: str | float | None = "auto", normals: str = "vertex",
            layer: str | Sequence[str] | None = None, progress_bar: bool = False,
            progress: Callable[[float, str], bool | None] | None = None) -> Surface:
    """Cast the view rays of one orthographic view and keep what lighting needs.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    pixel : float
        Pixel size, mm/pixel.
    side : str
        A principal side (front, back, left, right, top, bottom) of the PCA frame
        (:func:`stelaevis.measure.principal_frame`, :func:`stelaevis.measure.view_axes`).
    direction : 3-vector, optional
        A viewing direction (from the viewer toward the object) instead of ``side``; image up is
        ``up`` (or e1) projected, as in :func:`stelaevis.measure.project`.
    up, front : 3-vectors, optional
        Hints fixing the signs of the frame (see :func:`stelaevis.measure.principal_frame`).
    margin_px : int
        Empty pixels around the object's bounding box.
    albedo : "auto", str, float or None
        "auto": the vertex colours (point array ``RGB``) when present, else 1; a point array
        name (RGB uint8 / float in [0, 1], or one value per vertex); a constant; None = 1.
    normals : {"vertex", "face"}
        Shading normal: area-weighted vertex normals interpolated at the hit (smooth), or the
        hit face's normal (flat). Either is turned to face the viewer (scans with inconsistent
        orientation shade correctly); where the interpolated normal disagrees with its face the
        face normal is used.
    layer : str or list of str, optional
        Point arrays to project as well (e.g. ``"carved_mask"``), like ``project(layer=...)``.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    Surface
        The view.

    Raises
    ------
    InvalidParameterError
        A pixel size that is not positive, a negative margin, another ``normals``, or a bad
        albedo.
    """
    with Progress(1, "relight: view rays", progress_bar=progress_bar,
                  progress=progress) as prog:
        return _surface(mesh, pixel=pixel, side=side, direction=direction, up=up, front=front,
                        margin_px=margin_px, albedo=albedo, normals=normals, layer=layer,
                        prog=prog, span=1.0)


def _surface(mesh, *, pixel, side, direction, up, front, margin_px, albedo, normals, layer,
             prog: Progress, span: float) -> Surface:
    from stelaevis._core.rays import RayScene
    from stelaevis.measure._views import pixel_origins
    from stelaevis.measure.projection import (
        _axes_for_direction,
        _interp,
        _layer_arrays,
        principal_frame,
        view_axes,
    )

    V, F = meshutil.triangles(mesh)
    pixel = _check_pixel(pixel)
    margin_px = int(margin_px)
    if margin_px < 0:
        raise InvalidParameterError("margin_px must be >= 0")
    if normals not in ("vertex", "face"):
        raise InvalidParameterError(f"normals must be 'vertex' or 'face', got {normals!r}")
    rho_v, rho_c = _albedo_source(mesh, albedo, len(V))
    layers_in = _layer_arrays(mesh, layer, len(V))
    center, E = principal_frame(V, F, up=up, front=front)
    if direction is not None:
        a_u, a_v, d = _axes_for_direction(direction, E, up)
        name = "dir"
    else:
        a_u, a_v, d = view_axes(side, E)
        name = side
    # the pixel grid of stelaevis.measure.project (same formulas: same shape, u0, v0)
    Vc = V - center
    u, v, w = Vc @ a_u, Vc @ a_v, Vc @ (-d)
    W = max(int(math.ceil((u.max() - u.min()) / pixel)) + 2 * margin_px, 1)
    H = max(int(math.ceil((v.max() - v.min()) / pixel)) + 2 * margin_px, 1)
    u0 = float(u.min()) - margin_px * pixel
    v0 = float(v.max()) + margin_px * pixel
    D = float(w.max()) + max(1.0, 0.01 * float(w.max() - w.min()))
    del Vc, u, v, w
    n = W * H
    if n > MAX_PIXELS:
        raise InvalidParameterError(
            f"the view needs {n:,} pixels (limit {MAX_PIXELS:,}): use a larger pixel size than "
            f"{pixel:g} mm")

    scene = RayScene(V, F)
    fn_all = scene.face_normals
    if normals == "vertex":
        from stelaevis.dor.curvatures import area_normals

        vn = area_normals(V, F)                 # area-weighted unit vertex normals (compiled)
    else:
        vn = None
    extent = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    eps = max(0.01 * pixel, 2e-6 * extent)      # shadow-ray offset along the face normal, mm

    dem = np.full(n, np.nan, np.float32)
    face = np.full(n, -1, np.int32)
    nrm = np.full((n, 3), np.nan, np.float32)
    lay = {}
    for k, arr in layers_in.items():
        shape = (n,) + arr.shape[1:]
        lay[k] = np.full(shape, np.nan, np.float32) if np.issubdtype(arr.dtype, np.floating) \
            else np.zeros(shape, arr.dtype)
    colour = rho_v is not None and rho_v.ndim == 2
    rho = None
    if rho_v is not None:
        rho = np.zeros((n, 3) if colour else n, np.float32)
    idx_parts, org_parts, fn_parts, n_parts = [], [], [], []
    frame = np.stack([a_u, a_v, -d])
    sub = prog.sub(span, "relight: view rays", total=n)
    for s in chunked(n, RAY_CHUNK, sub):
        orig = pixel_origins(s, W, u0, v0, pixel, a_u, a_v, center - D * d)
        hit = scene.cast_full(orig, np.broadcast_to(d, orig.shape))
        ok = np.isfinite(hit["t"]) & (hit["face"] >= 0)
        if not ok.any():
            continue
        f = hit["face"][ok]
        t = hit["t"][ok]
        dem[s][ok] = (D - t).astype(np.float32)
        face[s][ok] = f
        P = orig[ok] + t[:, None] * d
        fn = fn_all[f]
        flip = (fn @ d) > 0                       # face seen from its back: turn it to the viewer
        fn[flip] *= -1.0
        if vn is not None:
            uv = hit["uv"][ok]
            tri = F[f]
            b0 = 1.0 - uv[:, 0] - uv[:, 1]
            ns = b0[:, None] * vn[tri[:, 0]] + uv[:, :1] * vn[tri[:, 1]] \
                + uv[:, 1:2] * vn[tri[:, 2]]
            ns[flip] *= -1.0
            ln = np.linalg.norm(ns, axis=1)
            bad = ~(ln > 1e-12)
            ns = np.divide(ns, ln[:, None], out=np.zeros_like(ns), where=~bad[:, None])
            bad |= np.einsum("ij,ij->i", ns, fn) <= 0
            ns[bad] = fn[bad]
        else:
            ns = fn
        nrm[s][ok] = (ns @ frame.T).astype(np.float32)
        for k, arr in layers_in.items():
            lay[k][s] = _interp(arr, F, hit["face"], hit["uv"], ok)
        if rho is not None:
            vals = _interp(rho_v, F, hit["face"], hit["uv"], ok)
            vals = vals.astype(np.float32) / (255.0 if vals.dtype == np.uint8 else 1.0)
            rho[s] = np.where(ok[:, None] if colour else ok, vals, 0)
        gi = np.arange(s.start, s.stop)[ok]
        idx_parts.append(gi)
        org_parts.append((P + eps * fn - scene.center).astype(np.float32))
        fn_parts.append(fn.astype(np.float32))
        n_parts.append(ns.astype(np.float32))
    idx = np.concatenate(idx_parts) if idx_parts else np.empty(0, np.int64)

    def cat(parts):
        return np.concatenate(parts) if parts else np.empty((0, 3), np.float32)

    mask = face >= 0
    if rho is None:
        albedo_img = np.where(mask, np.float32(rho_c), np.float32(0)).reshape(H, W)
        rho_vis = None if rho_c == 1.0 else np.full(idx.size, rho_c, np.float32)
    else:
        albedo_img = (rho * (np.float32(rho_c))).reshape((H, W, 3) if colour else (H, W))
        rho_vis = rho[idx] * np.float32(rho_c)
    params = {"pixel": pixel, "side": name,
              "direction": None if direction is None else [float(x) for x in np.ravel(direction)],
              "up": None if up is None else [float(x) for x in np.ravel(up)],
              "front": None if front is None else [float(x) for x in np.ravel(front)],
              "margin_px": margin_px, "normals": normals,
              "albedo": albedo if isinstance(albedo, (str, float, int, type(None))) else "array",
              "layer": sorted(layers_in), "shadow_offset_mm": eps,
              "frame_e1_e2_e3": E.tolist(), "frame_center": center.tolist()}
    prov = provenance.record(mesh)
    prov["operation"] = "relight"
    return Surface(
        side=name, pixel=pixel, axes=np.stack([a_u, a_v, d]), center=center.copy(), u0=u0,
        v0=v0, mask=mask.reshape(H, W), dem=dem.reshape(H, W), face=face.reshape(H, W),
        normals=nrm.reshape(H, W, 3), albedo=albedo_img,
        layers={k: a.reshape((H, W) + a.shape[1:]) for k, a in lay.items()},
        parameters=params, provenance=prov, _idx=idx, _origins=cat(org_parts),
        _fn=cat(fn_parts), _n=cat(n_parts), _rho=rho_vis, _scene=scene)


# =========================================================================== stack
@dataclass
class Stack:
    """A stack of renders of one view under several lights.

    Attributes
    ----------
    images : float32 array
        (N, H, W) grey or (N, H, W, 3) colour, linear intensities in [0, 1] (0 off the object).
    azimuth, elevation : (N,) arrays
        The lights, degrees in the raster frame (see the module notes); :attr:`lights` gives the
        unit vectors (x right, y up, z toward the viewer).
    surface : Surface
        The view: mask, DEM, normals, pixel size, axes.
    shadows : bool
        Whether cast shadows were traced.
    ambient : float
        The ambient fraction of the albedo.
    parameters : dict
        The render's parameters.
    """

    images: np.ndarray = field(repr=False)
    azimuth: np.ndarray
    elevation: np.ndarray
    surface: Surface
    shadows: bool = True
    ambient: float = 0.0
    parameters: dict = field(default_factory=dict, repr=False)

    @property
    def lights(self) -> np.ndarray:
        """Unit light vectors of the images, (L, 3)."""
        return light_vector(self.azimuth, self.elevation)

    @property
    def mask(self) -> np.ndarray:
        """(rows, columns) bool mask of the pixels on the object."""
        return self.surface.mask

    @property
    def pixel(self) -> float:
        """Pixel size, mm."""
        return self.surface.pixel

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the images."""
        return self.surface.shape

    @property
    def is_colour(self) -> bool:
        """True when the images are colour (RGB)."""
        return self.images.ndim == 4

    def __len__(self) -> int:
        return len(self.images)

    @property
    def image(self) -> np.ndarray:
        """The first (for a single-light render: the only) image."""
        return self.images[0]

    def world_lights(self) -> np.ndarray:
        """The light vectors in world (mesh) coordinates, (N, 3)."""
        return np.stack([self.surface.world_light(L) for L in self.lights])

    def image_names(self, stem: str, ext: str = ".png") -> list[str]:
        """File names of the single images: ``<stem>_<k>_az<az>_el<el><ext>`` (no spaces)."""
        return [f"{stem}_{k:03d}_az{a:05.1f}_el{e:04.1f}{ext}"
                for k, (a, e) in enumerate(zip(self.azimuth, self.elevation))]


def render(mesh: pv.PolyData, *, pixel: float = 0.2, side: str = "front",
           azimuths: int | Sequence[float] = 16,
           elevations: float | Sequence[float] = (10.0, 25.0), azimuth: float | None = None,
           elevation: float | None = None,
           lights: Sequence[tuple[float, float]] | None = None, shadows: bool = True,
           ambient: float = 0.0, albedo: str | float | None = "auto", normals: str = "vertex",
           direction: ArrayLike | None = None, up: ArrayLike | None = None,
           front: ArrayLike | None = None, margin_px: int = 2,
           layer: str | Sequence[str] | None = None, progress_bar: bool = False,
           progress: Callable[[float, str], bool | None] | None = None) -> Stack:
    """Raking-light stack (or a single image) of one side of a mesh at a stated pixel size.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    pixel : float
        Pixel size, mm/pixel (0.2 mm = 50 px/cm).
    side, direction, up, front, margin_px, albedo, normals, layer
        The view and surface options of :func:`surface`.
    azimuths : int or sequence of float
        Light azimuths: a count evenly spaced from 0°, or degrees (clockwise from image up).
    elevations : float or sequence of float
        Light elevations in degrees above the image plane, (0, 90]. The stack is
        elevation-major: all azimuths at the first elevation, then at the next.
    azimuth, elevation : float, optional
        A single light instead of the grid (both must be given).
    lights : sequence of (azimuth, elevation), optional
        Explicit light pairs (degrees) instead of the grid, in this order.
    shadows : bool
        Trace cast shadows (one occlusion ray per lit pixel and light).
    ambient : float
        Fraction of the albedo added uniformly (0 = pure Lambert: shadows are black).
    progress_bar, progress
        tqdm bar / callback ``(fraction, message) -> bool | None``; False cancels
        (:class:`stelaevis.Cancelled`).

    Returns
    -------
    Stack
        The renders, their lights and the view.

    Raises
    ------
    InvalidParameterError
        A single light without both angles, no lights, an ambient outside [0, 1], or a
        bad view (see :func:`surface`).

    Notes
    -----
    Cost: W·H view rays, then for each light one Embree occlusion ray per pixel whose surface
    faces the light (n·l > 0). See ``bench/relight.py`` for the figures against the raw
    ``cast_rays`` floor.
    """
    if (azimuth is None) != (elevation is None):
        raise InvalidParameterError("a single light needs both azimuth= and elevation=")
    if azimuth is not None:
        az, el = light_grid([float(azimuth)], [float(elevation)])
    elif lights is not None:
        pairs = np.asarray(lights, dtype=np.float64).reshape(-1, 2)
        parts = [light_grid([a], [e]) for a, e in pairs]
        if not parts:
            raise InvalidParameterError("lights is empty")
        az = np.concatenate([p[0] for p in parts])
        el = np.concatenate([p[1] for p in parts])
    else:
        az, el = light_grid(azimuths, elevations)
    ambient = float(ambient)
    if not 0 <= ambient <= 1:
        raise InvalidParameterError(f"ambient must be in [0, 1], got {ambient!r}")
    with Progress(1000, "relight", progress_bar=progress_bar, progress=progress) as prog:
        surf = _surface(mesh, pixel=pixel, side=side, direction=direction, up=up, front=front,
                        margin_px=margin_px, albedo=albedo, normals=normals, layer=layer,
                        prog=prog, span=0.1)
        prog.advance(100)
        L = light_vector(az, el)
        sub = prog.sub(0.9, "relight: shadow rays", total=max(surf.n_visible * len(L), 1))
        images = np.stack([surf.shade(light=x, shadows=shadows, ambient=ambient, progress=sub)
                           for x in L])
        if surf.n_visible == 0:
            sub.advance(1)
    params = dict(surf.parameters, azimuth=az.tolist(), elevation=el.tolist(),
                  shadows=bool(shadows), ambient=ambient,
                  convention="azimuth clockwise from image up; elevation above the image "
                             "plane; light (sin az cos el, cos az cos el, sin el) in the raster "
                             "frame x right, y up, z toward the viewer")
    return Stack(images=images, azimuth=az, elevation=el, surface=surf, shadows=bool(shadows),
                 ambient=ambient, parameters=params)
