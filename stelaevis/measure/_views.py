"""The ray-casting core of orthographic rasters: the principal frame, the views, :class:`Raster`.

Private module under :mod:`stelaevis.measure.projection` (which re-exports its public names and
adds the ``"best"`` side): it casts the views of named principal sides and directions, so that
:mod:`stelaevis.measure.orientation`, which scores the sides by their rasters, does not import the
module that asks it for the best side.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, provenance
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.progress import Progress, chunked
from stelaevis.documents import rasters as documents

if TYPE_CHECKING:
    import pyvista as pv


SIDES = ("front", "back", "left", "right", "top", "bottom")
FOUR_SIDES = ("front", "back", "left", "right")
MAX_PIXELS = 400_000_000  # all views together: ~5 GB of float32 rasters and ray buffers
RAY_CHUNK = 1 << 20
FRAME_FACES = 400_000  # faces used for the PCA frame (every k-th face beyond)
#: an extent within this relative tolerance of a whole number n of pixels gets exactly n pixels.
#: The extent u_max − u_min is a difference of dot products with the PCA axes (LAPACK ``eigh``,
#: whose last bits depend on the CPU's BLAS kernels): a few ulp, ~1e-15 relative (measured:
#: 20.000000000000004 mm for a 20 mm box side on an AVX2 machine, 20.0 on AVX-512); 1e-9 is
#: ~1e6 × that and leaves the object outside the raster by at most 1e-9 of its extent.
EXTENT_RTOL = 1e-9


# =========================================================================== frame
def principal_frame(V: np.ndarray, F: np.ndarray, *, up: ArrayLike | None = None,
                    front: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted principal axes of a surface (ALGORITHMS.md §C5).

    Signs: ``e1`` along ``up`` if given, else toward +z when the mesh is roughly upright
    (|e1·z| > 0.5), else toward the positive third moment; ``e3`` along ``front`` if given, else
    toward the positive third moment; ``e2 = e3 × e1``.

    Parameters
    ----------
    V : (N, 3) array
        Vertices, mm.
    F : (M, 3) int array
        Triangles.
    up : (3,) array_like, optional
        Hint for the sign of e1.
    front : (3,) array_like, optional
        Hint for the sign of e3 (outward normal of the front face).

    Returns
    -------
    center : (3,) array
        Area-weighted centroid, mm.
    E : (3, 3) array
        Rows e1, e2, e3 (largest to smallest extent), right-handed.

    Raises
    ------
    InvalidMeshError
        Zero area.
    InvalidParameterError
        ``front`` parallel to the up axis, or a zero hint.

    Notes
    -----
    Second moments are exact for the piecewise-linear surface: a triangle of area A and centroid
    g contributes A·(g−c)(g−c)ᵀ + (A/12) Σ_k (x_k − g)(x_k − g)ᵀ. Meshes with more than
    400 000 faces use every k-th face (k = ⌈M / 400 000⌉), enough to orient the views.
    """
    if len(F) > FRAME_FACES:
        # the frame orients the views, it is not a measurement: every k-th face is plenty and
        # keeps this step well under the ray casting (deterministic, no random sample)
        F = F[:: int(math.ceil(len(F) / FRAME_FACES))]
    # one gather per corner, reused; centred on the vertex mean first (round-off)
    c0 = V.mean(axis=0)
    X0, X1, X2 = (V[F[:, k]] - c0 for k in range(3))
    A = 0.5 * np.linalg.norm(np.cross(X1 - X0, X2 - X0), axis=1)
    tot = A.sum()
    if not tot > 0:
        raise InvalidMeshError("mesh has zero area: nothing to project")
    g = (X0 + X1 + X2) / 3.0
    m = (A @ g) / tot  # area-weighted centroid, relative to c0
    c = c0 + m
    D = g - m
    # Σ_k (x_k − g)(x_k − g)ᵀ = Σ_k (x_k − c)(x_k − c)ᵀ − 3 (g − c)(g − c)ᵀ: BLAS products only
    w = A / 12.0
    C = 0.75 * (A[:, None] * D).T @ D
    for X in (X0, X1, X2):
        X -= m
        C += (w[:, None] * X).T @ X
    C /= tot
    evals, evecs = np.linalg.eigh(C)
    e1, e2, e3 = evecs[:, 2], evecs[:, 1], evecs[:, 0]

    def third(e):
        return float(A @ (D @ e) ** 3)

    if up is not None:
        if e1 @ _unit(up, "up") < 0:
            e1 = -e1
    elif abs(e1[2]) > 0.5:
        e1 = e1 if e1[2] > 0 else -e1
    elif third(e1) < 0:
        e1 = -e1
    if front is not None:
        f = _unit(front, "front")
        f = f - (f @ e1) * e1
        if np.linalg.norm(f) < 1e-6:
            raise InvalidParameterError("front must not be parallel to the up axis")
        # choose the principal axis closest to the hint as the thickness axis
        if abs(f @ e2) > abs(f @ e3):
            e2, e3 = e3, e2
        if e3 @ f < 0:
            e3 = -e3
    elif third(e3) < 0:
        e3 = -e3
    e2 = np.cross(e3, e1)
    return c, np.stack([e1, e2, e3])


def _unit(v, name):
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
        raise InvalidParameterError(f"{name} must be a non-zero 3-vector, got {v!r}")
    return v / np.linalg.norm(v)


def view_axes(side: str, E: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image right ``a_u``, image up ``a_v`` and viewing direction ``d`` for a named side.

    front: looking along −e3, up e1; back: +e3; left: −e2 (the +e2 face, on the viewer's left in
    the front view); right: +e2; top: −e1 with up −e3 (front face at the bottom of the image);
    bottom: +e1 with up −e3. Always ``a_u = a_v × (−d)``, so every face is seen from outside.

    Parameters
    ----------
    side : str
        One of :data:`SIDES`.
    E : (3, 3) array
        Principal axes (rows e1, e2, e3, :func:`principal_frame`).

    Returns
    -------
    a_u, a_v, d : (3,) arrays
        Unit vectors.

    Raises
    ------
    InvalidParameterError
        Unknown side.
    """
    e1, e2, e3 = E
    table = {"front": (-e3, e1), "back": (e3, e1), "left": (-e2, e1), "right": (e2, e1),
             "top": (-e1, -e3), "bottom": (e1, -e3)}
    if side not in table:
        raise InvalidParameterError(f"unknown side {side!r}: use one of {', '.join(SIDES)}")
    d, a_v = table[side]
    return np.cross(a_v, -d), a_v, d


def _axes_for_direction(d, E, up=None):
    d = _unit(d, "direction")
    if up is not None and abs(d @ _unit(up, "up")) < 0.999:
        up = _unit(up, "up")
    else:
        up = E[0] if abs(d @ E[0]) < 0.95 else -E[2]
    a_v = up - (up @ d) * d
    a_v /= np.linalg.norm(a_v)
    return np.cross(a_v, -d), a_v, d


# =========================================================================== raster
def pixel_count(extent: float, pixel: float) -> int:
    """Pixels needed to cover ``extent`` mm at ``pixel`` mm/pixel (at least 1).

    ``⌈extent / pixel⌉``, except that an extent which is a whole number n of pixels up to the
    relative tolerance :data:`EXTENT_RTOL` gets exactly n (so a 20 mm side at 1 mm/pixel is 20
    pixels whatever the last bits of its computed extent).
    """
    k = float(extent) / float(pixel)
    n = round(k)
    if abs(k - n) <= EXTENT_RTOL * max(n, 1):
        return max(int(n), 1)
    return max(int(math.ceil(k)), 1)


@dataclass
class Raster:
    """One orthographic view of a mesh.

    Pixel (row j, column i) has its centre at image coordinates
    ``u = u0 + (i + ½)·pixel``, ``v = v0 − (j + ½)·pixel`` with ``(u, v) = ((x − center)·a_u,
    (x − center)·a_v)``; ``dem`` is the height toward the viewer, mm, above the plane through
    ``center`` perpendicular to ``d`` (``(x − center)·(−d)``), NaN where the ray missed.
    ``origin`` is the 3-D point of the image's top-left corner on that plane.

    Parameters
    ----------
    side : str
        The view: a side name (front, back, ...) or ``dir<k>``.
    dem : (H, W) float32 array
        Height toward the viewer, mm (NaN off the object).
    mask : (H, W) bool array
        Pixels on the object.
    layers : dict of str to array
        Projected point arrays, (H, W) or (H, W, C).
    pixel : float
        Pixel size, mm.
    axes : (3, 3) array
        Rows a_u (image right), a_v (image up), d (viewing direction).
    center : (3,) array
        Origin of the image plane, mm.
    u0, v0 : float
        Image coordinates of the top-left corner, mm.
    face : (H, W) int array, optional
        Face hit per pixel (-1 off the object).
    incidence : (H, W) float array, optional
        −n_f·d at each hit (a validity cue for steep flanks).
    parameters : dict
        The parameters of the projection.
    provenance : dict
        Its provenance entry.
    """

    side: str
    dem: np.ndarray
    mask: np.ndarray
    layers: dict
    pixel: float
    axes: np.ndarray          # rows: a_u (image right), a_v (image up), d (viewing direction)
    center: np.ndarray
    u0: float
    v0: float
    face: np.ndarray = field(repr=False, default=None)
    incidence: np.ndarray = field(repr=False, default=None)
    parameters: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the raster."""
        return self.dem.shape

    @property
    def origin(self) -> np.ndarray:
        """The 3-D point of the image's top-left corner on the plane through center, mm."""
        return self.center + self.u0 * self.axes[0] + self.v0 * self.axes[1]

    @property
    def extent_mm(self) -> tuple[float, float]:
        """(width, height) of the image in mm."""
        return self.shape[1] * self.pixel, self.shape[0] * self.pixel

    def pixel_of(self, point) -> tuple[int, int]:
        """(row, column) of the pixel containing the orthographic projection of ``point``."""
        p = np.asarray(point, dtype=np.float64) - self.center
        u, v = p @ self.axes[0], p @ self.axes[1]
        return int(math.floor((self.v0 - v) / self.pixel)), \
            int(math.floor((u - self.u0) / self.pixel))

    def point_of(self, row: int, col: int) -> np.ndarray:
        """3-D surface point seen at the centre of pixel (row, col) (NaN where nothing is hit)."""
        u = self.u0 + (col + 0.5) * self.pixel
        v = self.v0 - (row + 0.5) * self.pixel
        h = float(self.dem[row, col])
        return self.center + u * self.axes[0] + v * self.axes[1] - h * self.axes[2]

    def sidecar(self) -> dict:
        """The JSON sidecar content (pixel size, axes, origin, input hash, parameters...)."""
        a_u, a_v, d = self.axes
        return json.loads(json.dumps({
            "software": "stelaevis",
            "side": self.side,
            "unit": "mm",
            "pixel_size_mm": self.pixel,
            "resolution_px_per_cm": 10.0 / self.pixel,
            "shape_rows_cols": list(self.shape),
            "image_right": a_u.tolist(), "image_up": a_v.tolist(), "view_direction": d.tolist(),
            "center": self.center.tolist(), "origin_top_left": self.origin.tolist(),
            "u0_mm": self.u0, "v0_mm": self.v0,
            "pixel_centre": "u = u0 + (col + 0.5)*pixel, v = v0 - (row + 0.5)*pixel; "
                            "x = center + u*image_right + v*image_up - dem*view_direction",
            "dem": "height toward the viewer (mm) above the plane through center "
                   "perpendicular to view_direction; NaN off the object",
            "layers": sorted(self.layers),
            "parameters": self.parameters,
            "provenance": self.provenance,
        }, default=provenance._json_default))

    def figure_image(self, layer: str | None = None) -> np.ndarray:
        """The 8-bit figure.

        The layer (grey by deciles, or colours), else a DEM hillshade
        (:func:`stelaevis.documents.figure_image`).
        """
        return documents.figure_image(self, layer)

    def save(self, target, stem: str | None = None, *, layer: str | None = None,
             scale_bar: bool = True, overwrite: bool = False) -> list[str]:
        """Write the raster's files; return their paths (:func:`stelaevis.documents.save_raster`).

        ``target`` is a folder (then ``<stem>_<side>_*.tif``, ``.png`` and ``.json`` are written
        into it, ``stem`` default "projection"), or one file name ending in ``.tif``/``.tiff``
        (the DEM), ``.png`` (the figure) or ``.json`` (the sidecar); a sidecar is always written
        next to a TIFF or PNG. Nothing is written if one of the files exists, unless
        ``overwrite``.
        """
        return documents.save_raster(self, target, stem, layer=layer, scale_bar=scale_bar,
                                     overwrite=overwrite)


# =========================================================================== projection
#: names of sets of sides
#: the side name that stands for the principal side carrying the most relief (best_front)
BEST = "best"
_SIDE_SETS = {"all": SIDES, "four": FOUR_SIDES, "sides4": FOUR_SIDES, "4": FOUR_SIDES}


def _parse_sides(sides):
    if sides is None:
        return []
    if isinstance(sides, str):
        key = sides.strip().lower()
        if key in _SIDE_SETS:
            return list(_SIDE_SETS[key])
        sides = [s.strip() for s in key.split(",") if s.strip()]
    out = []
    for s in sides:
        if s not in SIDES and s != BEST:
            raise InvalidParameterError(
                f"unknown side {s!r}: use 'all', 'four' or a list of {', '.join(SIDES)} "
                f"or '{BEST}' (the side with the most relief)")
        out.append(s)
    return out


def _layer_arrays(mesh, layer, n):
    if layer is None:
        return {}
    layers = [layer] if isinstance(layer, str) else list(layer)
    out = {}
    for name in layers:
        if name not in mesh.point_data.keys():
            raise InvalidParameterError(
                f"layer {name!r} is not a point array of the mesh (available: "
                f"{', '.join(mesh.point_data.keys()) or 'none'}); compute it first (e.g. "
                "stelaevis ao INPUT --method vo -o out.ply) or choose another layer")
        arr = np.asarray(mesh.point_data[name])
        if len(arr) != n:
            raise InvalidParameterError(f"layer {name!r} has {len(arr)} values for {n} vertices")
        out[name] = arr
    return out


def _interp(arr, F, face, uv, hit):
    """Layer values at the hit points.

    Barycentric for floats and colours, nearest corner for integer labels/masks. Returns the
    full-size flat array for the chunk.
    """
    n = len(face)
    b = np.zeros((n, 3))
    b[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
    b[:, 1], b[:, 2] = uv[:, 0], uv[:, 1]
    tri = F[np.where(hit, face, 0)]
    is_colour = arr.ndim == 2 and arr.dtype == np.uint8 and arr.shape[1] in (3, 4)
    if np.issubdtype(arr.dtype, np.floating) or is_colour:
        vals = np.einsum("nk,nk...->n...", b, arr[tri].astype(np.float64))
        if is_colour:
            out = np.clip(np.round(vals), 0, 255).astype(np.uint8)
            out[~hit] = 0
        else:
            out = vals.astype(np.float32)
            out[~hit | ~np.isfinite(out)] = np.nan     # no data is NaN, never inf
        return out
    corner = np.argmax(b, axis=1)
    out = arr[tri[np.arange(n), corner]].copy()
    out[~hit] = 0
    return out

def _check_pixel_margin(pixel, margin_px) -> tuple[float, int]:
    """The pixel size (mm, positive and finite) and the margin (pixels, >= 0), checked."""
    try:
        pixel = float(pixel)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"pixel must be a size in mm, got {pixel!r}") from None
    if not (np.isfinite(pixel) and pixel > 0):
        raise InvalidParameterError(f"pixel must be a positive size in mm, got {pixel!r}")
    margin_px = int(margin_px)
    if margin_px < 0:
        raise InvalidParameterError("margin_px must be >= 0")
    return pixel, margin_px


def pixel_origins(s: slice, W: int, u0: float, v0: float, pixel: float, a_u, a_v,
                  start) -> np.ndarray:
    """Origins (k, 3) of the orthographic rays through the centres of pixels ``s`` (row-major).

    The raster is ``W`` pixels wide, its top-left corner at (u0, v0) in the view plane spanned
    by the unit axes ``a_u`` (right) and ``a_v`` (up); ``start`` is the point of the view plane
    at (u, v) = (0, 0), moved back along the view direction (``center - D d``).
    """
    row, col = np.divmod(np.arange(s.start, s.stop), W)
    orig = np.outer(u0 + (col + 0.5) * pixel, a_u)
    orig += np.outer(v0 - (row + 0.5) * pixel, a_v)
    orig += start
    return orig


def cast_views(mesh: pv.PolyData, *, pixel: float, sides: str | Sequence[str] = (),
               directions: Sequence[ArrayLike] | None = None,
               layer: str | Sequence[str] | None = None, margin_px: int = 2,
               up: ArrayLike | None = None, front: ArrayLike | None = None,
               best: dict | None = None, progress_bar: bool = False,
               progress: Callable[[float, str], bool | None] | None = None) -> list[Raster]:
    """Cast the orthographic views of named principal sides and of directions.

    The parameters are those of :func:`stelaevis.measure.projection.project`, which resolves
    the ``"best"`` side first (here it is an error) and passes its record as ``best`` (stored
    in the rasters' parameters as ``best_front``).

    Returns
    -------
    list of Raster
        One per side, then one per direction.
    """
    from stelaevis._core.rays import RayScene

    V, F = meshutil.triangles(mesh)
    pixel, margin_px = _check_pixel_margin(pixel, margin_px)
    side_list = _parse_sides(sides)
    if BEST in side_list:
        raise InvalidParameterError(
            f"the {BEST!r} side is resolved by stelaevis.measure.projection.project; "
            "call that function, or name a principal side")
    dir_list = [] if directions is None else [np.asarray(d, float) for d in
                                              np.atleast_2d(np.asarray(directions, float))]
    if not side_list and not dir_list:
        raise InvalidParameterError("nothing to project: give sides and/or directions")
    layers_in = _layer_arrays(mesh, layer, len(V))
    center, E = principal_frame(V, F, up=up, front=front)

    views = [(s, *view_axes(s, E)) for s in side_list]
    views += [(f"dir{k}", *_axes_for_direction(d, E, up)) for k, d in enumerate(dir_list)]
    plans = []
    total = 0
    Vc = V - center
    for name, a_u, a_v, d in views:
        u, v, w = Vc @ a_u, Vc @ a_v, Vc @ (-d)
        W = pixel_count(u.max() - u.min(), pixel) + 2 * margin_px
        H = pixel_count(v.max() - v.min(), pixel) + 2 * margin_px
        u0 = float(u.min()) - margin_px * pixel
        v0 = float(v.max()) + margin_px * pixel
        D = float(w.max()) + max(1.0, 0.01 * float(w.max() - w.min()))
        plans.append((name, a_u, a_v, d, W, H, u0, v0, D))
        total += W * H
    if total > MAX_PIXELS:
        raise InvalidParameterError(
            f"the requested views need {total:,} pixels (limit {MAX_PIXELS:,}): use a larger "
            f"pixel size than {pixel:g} mm or fewer sides")

    params = {"pixel": pixel, "sides": side_list, "directions": [d.tolist() for d in dir_list],
              "layer": sorted(layers_in), "margin_px": margin_px,
              "up": None if up is None else list(map(float, up)),
              "front": None if front is None else list(map(float, front)),
              "frame_e1_e2_e3": E.tolist(), "frame_center": center.tolist()}
    if best is not None:
        params["best_front"] = best
    prov = provenance.record(mesh)
    prov["operation"] = "project"
    scene = RayScene(V, F)
    fn = scene.face_normals
    out: list[Raster] = []
    with Progress(total, "orthographic projection", progress_bar=progress_bar,
                  progress=progress) as prog:
        for name, a_u, a_v, d, W, H, u0, v0, D in plans:
            n = W * H
            dem = np.full(n, np.nan, np.float32)
            face = np.full(n, -1, np.int32)
            inc = np.full(n, np.nan, np.float32)
            lay = {}
            for k, arr in layers_in.items():
                shape = (n,) + arr.shape[1:]
                if np.issubdtype(arr.dtype, np.floating):
                    lay[k] = np.full(shape, np.nan, np.float32)
                else:
                    lay[k] = np.zeros(shape, arr.dtype)
            for s in chunked(n, RAY_CHUNK, prog):
                orig = pixel_origins(s, W, u0, v0, pixel, a_u, a_v, center - D * d)
                hit = scene.cast_full(orig, np.broadcast_to(d, orig.shape))
                ok = np.isfinite(hit["t"]) & (hit["face"] >= 0)
                dem[s][ok] = (D - hit["t"][ok]).astype(np.float32)
                face[s][ok] = hit["face"][ok]
                inc[s][ok] = (-(fn[hit["face"][ok]] @ d)).astype(np.float32)
                for k, arr in layers_in.items():
                    lay[k][s] = _interp(arr, F, hit["face"], hit["uv"], ok)
            r = Raster(
                side=name, dem=dem.reshape(H, W), mask=(face >= 0).reshape(H, W),
                layers={k: a.reshape((H, W) + a.shape[1:]) for k, a in lay.items()},
                pixel=pixel, axes=np.stack([a_u, a_v, d]), center=center.copy(), u0=u0, v0=v0,
                face=face.reshape(H, W), incidence=inc.reshape(H, W),
                parameters=dict(params, side=name), provenance=prov,
            )
            out.append(r)
    return out

