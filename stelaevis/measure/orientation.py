"""Automatic orientation of a carved object: long axis up, the carved side to the front.

:func:`orientation` proposes an object frame and records why; :func:`orient` returns the mesh
moved into it. The frame has ``x`` = *right* (as seen from the front), ``y`` = *up* and
``z`` = *front* (the outward normal of the front side, toward the viewer), right-handed — the
convention of the sample stela and of a VTK camera looking down −z.

The choices, in order, each overridable and recorded in :class:`Orientation`:

1. **Long axis.** The area-weighted principal axes of the surface
   (:func:`stelaevis.measure.projection.principal_frame`): ``e1`` (largest second moment) is
   the up axis unless ``up`` is given.
2. **Flat base.** At each end along the up axis the faces within :data:`BASE_ANGLE` degrees of
   the outward direction that lie on the mesh's supporting plane (within a tolerance of
   ``max(2 x mean edge, 0.5 % of the height)``) are a *flat base* when their area is at least
   :data:`BASE_FRACTION` of the object's footprint on that plane (its convex hull). A single
   flat end, or one with 1.5 x the other's fraction, becomes the bottom and its normal the
   exact up axis (the object stands level on it).
3. **Up sign** without a decisive base: toward the input's +z when the long axis is within 60°
   of z, else toward +y when within 60° of y (scanner conventions), else toward the positive
   third moment (the heavier end down).
4. **Front.** Of the four horizontal principal directions (±width, ±thickness) the side that
   carries most relief: each side is ray cast orthographically (pixel = detail / 4) and its
   *relief score* is the RMS of the DEM minus its Gaussian low-pass (σ = ``detail``, default
   2 % of the longest extent) over the front-facing pixels (incidence > 0.3) away from the
   silhouette; with ``layer=`` (e.g. ``"vo"``, ``"curvature_color"``) it is the standard
   deviation of that projected layer there instead.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["Orientation", "orientation", "orient", "frame_of", "BASE_ANGLE", "BASE_FRACTION",
           "ORIENTATION"]

#: field data of an oriented mesh: the :class:`Orientation` record (JSON)
ORIENTATION = names.ORIENTATION
#: a base face's normal is within this angle (degrees) of the base normal
BASE_ANGLE = 5.0
#: a flat end covers at least this fraction of the object's footprint on its plane
BASE_FRACTION = 0.25
#: the detail scale (σ of the relief score's low-pass) as a fraction of the longest extent
DETAIL_FRACTION = 0.02
#: pixels of the relief score per detail scale
DETAIL_PIXELS = 4.0
#: pixels whose face is seen at a cosine below this do not count (back faces, grazing flanks)
MIN_INCIDENCE = 0.3
#: the candidate sides of the front, in the order of the record
CANDIDATES = ("+thickness", "-thickness", "+width", "-width")


@dataclass
class Orientation:
    """An object frame and the reasons for it.

    Parameters
    ----------
    center : (3,) list of float
        Origin of the frame (the area-weighted centroid), mm, input coordinates.
    right, up, front : (3,) lists of float
        Unit axes x, y, z of the frame in input coordinates (right = up × front).
    up_source : str
        ``"given"``, ``"base"`` (the normal of a flat base), ``"input_z"``, ``"input_y"`` or
        ``"third_moment"``.
    front_source : str
        ``"given"`` or ``"relief"`` (the side of largest relief score).
    front_scores : dict of str to float
        Relief score of each candidate side (``+thickness`` …): mm (RMS of the high-passed
        DEM) or the layer's unit.
    front_margin : float
        Best score over the second best (1: a tie).
    bases : list of dict
        Per end (``bottom``, ``top``): outward normal, flat area mm², footprint mm²,
        fraction, and whether it is flat.
    extent : (3,) list of float
        Size along right, up, front, mm.
    parameters : dict
        The parameters (given and decided: detail, pixel, layer...).
    provenance : dict
        Provenance entry (input hash, version).
    """

    center: list
    right: list
    up: list
    front: list
    up_source: str
    front_source: str
    front_scores: dict = field(default_factory=dict)
    front_margin: float = 1.0
    bases: list = field(default_factory=list)
    extent: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rows right, up, front: ``x_frame = R (x − center)``."""
        return np.array([self.right, self.up, self.front], dtype=np.float64)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous transform from input coordinates to the frame."""
        M = np.eye(4)
        R = self.rotation
        M[:3, :3] = R
        M[:3, 3] = -R @ np.asarray(self.center, dtype=np.float64)
        return M

    @property
    def base(self) -> dict | None:
        """The flat end the object stands on (None when none was detected)."""
        flat = [b for b in self.bases if b.get("used")]
        return flat[0] if flat else None

    def to_dict(self) -> dict:
        """A JSON-ready dict of the record."""
        return json.loads(json.dumps(asdict(self), default=provenance._json_default))

    @classmethod
    def from_dict(cls, d: dict) -> Orientation:
        """The record from :meth:`to_dict`'s output."""
        return cls(**d)

    def __str__(self) -> str:  # noqa: D105 - printed by the CLI
        f = ", ".join(f"{k} {v:.4g}" for k, v in self.front_scores.items())
        return (f"up {np.round(self.up, 4).tolist()} ({self.up_source}), front "
                f"{np.round(self.front, 4).tolist()} ({self.front_source}; scores {f}), "
                f"extent {np.round(self.extent, 1).tolist()} mm")


# =========================================================================== pieces
def _unit(v, name) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
        raise InvalidParameterError(f"{name} must be a non-zero 3-vector X,Y,Z, got {v!r}")
    return v / np.linalg.norm(v)


def _horizontal_axes(V, F, up, center):
    """Principal axes of the surface's second moments in the plane perpendicular to ``up``.

    Returns (width, thickness): the larger and the smaller in-plane axis.
    """
    X0, X1, X2 = (V[F[:, k]] - center for k in range(3))
    A = 0.5 * np.linalg.norm(np.cross(X1 - X0, X2 - X0), axis=1)
    g = (X0 + X1 + X2) / 3.0
    C = (A[:, None] * g).T @ g
    for X in (X0, X1, X2):  # exact second moment of each triangle (A/12 Σ (x_k − g)(x_k − g)ᵀ)
        D = X - g
        C += ((A / 12.0)[:, None] * D).T @ D
    P = np.eye(3) - np.outer(up, up)
    w, vecs = np.linalg.eigh(P @ C @ P)
    # the eigenvector of the up direction has eigenvalue 0; the in-plane ones are the others
    order = [k for k in np.argsort(w)[::-1] if abs(vecs[:, k] @ up) < 0.5][:2]
    width, thick = vecs[:, order[0]], vecs[:, order[1]]
    width = width - (width @ up) * up
    width /= np.linalg.norm(width)
    thick = np.cross(up, width)
    return width, thick


def _hull_area(P2: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    if len(P2) < 3:
        return 0.0
    try:
        return float(ConvexHull(P2).volume)  # a 2-D hull's "volume" is its area
    except QhullError:
        return 0.0


def _flat_end(V, F, A, n_f, g, outward, tol) -> dict:
    """Flat-base test of the end of the mesh in direction ``outward`` (unit)."""
    cand = n_f @ outward > math.cos(math.radians(20.0))
    out = {"outward": outward.tolist(), "flat_area_mm2": 0.0, "footprint_mm2": 0.0,
           "fraction": 0.0, "flat": False, "used": False}
    if not cand.any():
        return out
    m = (A[cand, None] * n_f[cand]).sum(axis=0)
    m /= np.linalg.norm(m)
    support = float((V @ m).max())
    on = (n_f @ m > math.cos(math.radians(BASE_ANGLE))) & (g @ m > support - tol)
    if not on.any():
        return out
    # refine the normal on the plane's own faces
    m = (A[on, None] * n_f[on]).sum(axis=0)
    m /= np.linalg.norm(m)
    a = np.cross(m, [1.0, 0.0, 0.0] if abs(m[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(m, a)
    foot = _hull_area(np.column_stack([V @ a, V @ b]))
    area = float(A[on].sum())
    frac = area / foot if foot > 0 else 0.0
    out.update(outward=m.tolist(), flat_area_mm2=area, footprint_mm2=foot,
               fraction=min(frac, 1.0), flat=bool(frac >= BASE_FRACTION),
               offset_mm=float(support))
    return out


def _relief_scores(mesh, center, up, axes, detail, layer):
    """Relief score of each candidate side (:data:`CANDIDATES`), and the pixel size."""
    from scipy.ndimage import binary_erosion, gaussian_filter

    from stelaevis.measure._views import cast_views

    pixel = detail / DETAIL_PIXELS
    dirs = [-a for a in axes]  # viewing direction of a side: against its outward normal
    rasters = cast_views(mesh, sides=[], directions=dirs, up=up, pixel=pixel,
                      layer=layer, margin_px=int(math.ceil(3 * DETAIL_PIXELS)))
    scores = {}
    for name, r in zip(CANDIDATES, rasters):
        ok = r.mask & (np.nan_to_num(r.incidence, nan=-1.0) > MIN_INCIDENCE)
        inner = binary_erosion(ok, iterations=int(math.ceil(2 * DETAIL_PIXELS)))
        if inner.sum() < 16:
            scores[name] = 0.0
            continue
        if layer is not None:
            vals = np.asarray(r.layers[layer], dtype=np.float64)
            if vals.ndim == 3:
                vals = vals.mean(axis=2)
            vals = vals[inner]
            scores[name] = float(np.nanstd(vals[np.isfinite(vals)])) if np.isfinite(
                vals).any() else 0.0
            continue
        dem = np.where(ok, np.nan_to_num(r.dem.astype(np.float64)), 0.0)
        wgt = gaussian_filter(ok.astype(np.float64), DETAIL_PIXELS)
        low = gaussian_filter(dem, DETAIL_PIXELS) / np.maximum(wgt, 1e-12)
        hp = (dem - low)[inner]
        scores[name] = float(np.sqrt(np.mean(hp * hp)))
    return scores, pixel


# =========================================================================== public
def orientation(mesh: pv.PolyData, *, up: ArrayLike | None = None,
                front: ArrayLike | None = None, layer: str | None = None,
                detail: float | None = None) -> Orientation:
    """Propose an object frame: long axis up, flat base down, the carved side to the front.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm (closed or open, with or without holes).
    up : (3,) array_like, optional
        The up direction (input coordinates); default: decided (module docstring).
    front : (3,) array_like, optional
        Outward normal of the front side; projected perpendicular to up; default: the
        horizontal principal side with the largest relief score.
    layer : str, optional
        Point array whose spread scores the sides (e.g. ``"vo"``); default: the high-passed
        DEM of each side.
    detail : float, optional
        σ of the relief score's low-pass, mm (default 2 % of the longest extent).

    Returns
    -------
    Orientation
        The frame and the record of each choice.

    Raises
    ------
    InvalidParameterError
        A zero or non-finite hint, ``front`` parallel to ``up``, a non-positive ``detail``,
        or an unknown ``layer``.
    InvalidMeshError
        A mesh of zero area.
    """
    from stelaevis.measure._views import principal_frame

    V, F = meshutil.triangles(mesh)
    if layer is not None and layer not in mesh.point_data.keys():
        raise InvalidParameterError(
            f"layer {layer!r} is not a point array of the mesh (available: "
            f"{', '.join(mesh.point_data.keys()) or 'none'}); compute it first or leave "
            "layer unset to score the sides by their relief")
    center, E = principal_frame(V, F)
    n_f = meshutil.face_normals(V, F, unit=False)
    A = 0.5 * np.linalg.norm(n_f, axis=1)
    if not A.sum() > 0:
        raise InvalidMeshError("mesh has zero area: nothing to orient")
    n_f = n_f / np.maximum(2.0 * A, 1e-300)[:, None]
    g = V[F].mean(axis=1)
    e1 = E[0]
    axis = e1 if up is None else _unit(up, "up")
    h = V @ axis
    height = float(h.max() - h.min())
    tol = max(2.0 * meshutil.mean_edge_length(V, F), 0.005 * height)
    bottom = _flat_end(V, F, A, n_f, g, -axis, tol)
    top = _flat_end(V, F, A, n_f, g, axis, tol)
    bases = [bottom, top]
    base = None
    if up is not None:
        u = axis
        up_source = "given"
    else:
        if bottom["flat"] and (not top["flat"] or bottom["fraction"] > 1.5 * top["fraction"]):
            base = bottom
        elif top["flat"] and (not bottom["flat"] or top["fraction"] > 1.5 * bottom["fraction"]):
            base = top
        if base is not None:
            base["used"] = True
            u = -np.asarray(base["outward"])
            up_source = "base"
        elif abs(e1[2]) > 0.5:
            u, up_source = (e1 if e1[2] > 0 else -e1), "input_z"
        elif abs(e1[1]) > 0.5:
            u, up_source = (e1 if e1[1] > 0 else -e1), "input_y"
        else:
            u = E[0]  # principal_frame's sign without hints: the positive third moment
            up_source = "third_moment"
    for b in bases:  # the names of the ends follow the final up direction
        b["end"] = "bottom" if np.dot(b["outward"], u) < 0 else "top"
    width, thick = _horizontal_axes(V, F, u, center)
    extent_all = np.ptp(V @ np.stack([width, u, thick]).T, axis=0)
    if detail is None:
        detail = DETAIL_FRACTION * float(extent_all.max())
    detail = float(detail)
    if not (np.isfinite(detail) and detail > 0):
        raise InvalidParameterError(f"detail must be a positive length in mm, got {detail!r}")
    scores: dict = {}
    margin = 1.0
    pixel = None
    if front is not None:
        f = _unit(front, "front")
        f = f - (f @ u) * u
        if np.linalg.norm(f) < 1e-6:
            raise InvalidParameterError("front must not be parallel to the up axis: give the "
                                        "outward normal of the front side")
        f /= np.linalg.norm(f)
        front_source = "given"
    else:
        axes = [thick, -thick, width, -width]
        scores, pixel = _relief_scores(mesh, center, u, axes, detail, layer)
        vals = np.array([scores[c] for c in CANDIDATES])
        k = int(np.argmax(vals))
        f = axes[k]
        second = np.sort(vals)[-2]
        margin = float(vals[k] / second) if second > 0 else float("inf")
        front_source = "relief"
    r = np.cross(u, f)
    r /= np.linalg.norm(r)
    R = np.stack([r, u, f])
    ext = np.ptp((V - center) @ R.T, axis=0)
    prov = provenance.record(mesh)
    prov["operation"] = "orient"
    return Orientation(
        center=center.tolist(), right=r.tolist(), up=u.tolist(), front=f.tolist(),
        up_source=up_source, front_source=front_source, front_scores=scores,
        front_margin=margin if np.isfinite(margin) else 1e9, bases=bases,
        extent=ext.tolist(),
        parameters={"up": None if up is None else _unit(up, "up").tolist(),
                    "front": None if front is None else _unit(front, "front").tolist(),
                    "layer": layer, "detail_mm": detail, "pixel_mm": pixel,
                    "base_angle_deg": BASE_ANGLE, "base_fraction": BASE_FRACTION,
                    "min_incidence": MIN_INCIDENCE, "long_axis": e1.tolist()},
        provenance=prov,
    )


def orient(mesh: pv.PolyData, *, up: ArrayLike | None = None, front: ArrayLike | None = None,
           layer: str | None = None, detail: float | None = None) -> pv.PolyData:
    """The mesh moved into its object frame: x right, y up, z toward the front's viewer.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    up, front, layer, detail
        As :func:`orientation`.

    Returns
    -------
    pyvista.PolyData
        A new mesh, ``x' = R (x − center)`` (R rows right, up, front), point normals rotated,
        the :class:`Orientation` record in field data ``orientation`` (JSON) and a provenance
        entry.

    Raises
    ------
    InvalidParameterError, InvalidMeshError
        As :func:`orientation`.

    Examples
    --------
    >>> from stelaevis import samples
    >>> import stelaevis
    >>> o = stelaevis.orient(samples.load("stela_closed"))   # doctest: +SKIP
    >>> names.read_json(o, "orientation")["up_source"]       # doctest: +SKIP
    'input_y'
    """
    rec = orientation(mesh, up=up, front=front, layer=layer, detail=detail)
    out = mesh.copy(deep=True)
    R = rec.rotation
    out.points = (np.asarray(mesh.points, dtype=np.float64) - np.asarray(rec.center)) @ R.T
    for key in list(out.point_data.keys()):
        if key.lower() in ("normals", "normal"):
            arr = np.asarray(mesh.point_data[key], dtype=np.float64)
            if arr.ndim == 2 and arr.shape[1] == 3:
                out.point_data[key] = arr @ R.T
    names.write_json(out, ORIENTATION, rec.to_dict(), default=provenance._json_default)
    provenance.stamp(out, "orient", {"up": rec.parameters["up"],
                                     "front": rec.parameters["front"], "layer": layer,
                                     "detail": rec.parameters["detail_mm"],
                                     "up_source": rec.up_source,
                                     "front_source": rec.front_source},
                     source_mesh=mesh)
    return out


def frame_of(mesh: pv.PolyData) -> Orientation | None:
    """The :class:`Orientation` recorded on a mesh by :func:`orient` (None when absent)."""
    d = names.read_json(mesh, ORIENTATION)
    return None if d is None else Orientation.from_dict(d)
