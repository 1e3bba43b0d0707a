"""Rollouts: a surface unrolled around an axis into true-scale rasters, with its scale error.

A rollout maps every vertex x to developed coordinates (u, v) in mm, then rasterises the
developed mesh at a stated mm/pixel (one orthographic ray per pixel centre, as
:func:`stelaevis.project`; the outermost surface wins). With the axis point p and unit
direction d, a frame (e1, e2, d), h = (x − p)·d, ρ the distance from the axis and θ the angle
about d from e1 (counter-clockwise seen from the tip of d), θ' = (θ − θ_seam) mod 2π:

``cylinder``   u = R θ', v = h; R the median radius of the side (the reference cylinder).
``cone``       ρ ≈ a + b h fitted (robust); the cone of half-angle α (tan α = |b|) develops into
               a fan: generator distance s from the apex, developed angle ψ = θ' sin α,
               u = s sin(ψ − ψ_c), v = sgn(b) s cos(ψ − ψ_c) (ψ_c the fan's middle).
``prism``      a prism-like stone (rounded edges, any star-shaped section): the reference
               section (per angle, the interquartile mean over 256 heights of the outermost
               surface, found by rays toward the axis) is developed by its arc length: each
               vertex goes to the closest point of the section (orthogonal projection, so a
               point's place along a flat face does not depend on its depth), u = the arc
               length S of that point from the seam, v = h. The flat faces come out as flat
               strips of their true widths, the rounded edges at their arc lengths.

So lengths along the axis are true, and lengths around it are true on the reference surface
(the cylinder, the cone, the reference section). The image's up is +d; the surface is seen
from outside (not mirrored).

The seam θ_seam is where the surface carries least relief: the angle bin whose vertices (in a
window of about 2 % of the circumference) have the smallest mean |relief|, relief being the
signed distance of the vertex from the reference surface. The scale error is measured per
triangle: J the 2 × 2 Jacobian of the map from the triangle (its own plane, in mm) to the
developed plane, σ₁ ≥ σ₂ its singular values; ``areal_distortion`` = det J = σ₁σ₂ (developed
area / true area), ``linear_distortion`` = max(σ₁, 1/σ₂) ≥ 1 (the largest length ratio, in or
out, in any direction: 1.005 = 0.5 % scale error). ``max_stretch`` drops the triangles beyond
a linear distortion (caps and flanks facing along the axis); triangles whose developed image
is flipped (seen from inside: the inner wall of a vessel) are always dropped.

References
----------
GigaMesh's unrolling of cylinders and cones (Mara et al., "Unrolling of cylinders and cones in
GigaMesh", 2016) and CloudCompare's "Unroll" tool are the practice this follows; the prism
development by the section's arc length is ours.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyvista as pv

from stelaevis._core import meshutil, provenance
from stelaevis._core.errors import InvalidParameterError, StelaevisError
from stelaevis._core.progress import Progress, chunked
from stelaevis.measure.projection import MAX_PIXELS, RAY_CHUNK, Raster, _interp, _layer_arrays

__all__ = ["SURFACES", "Rollout", "rollout"]

SURFACES = ("auto", "cylinder", "cone", "prism")
AREAL = "areal_distortion"
LINEAR = "linear_distortion"
#: a vertex whose normal is within acos(0.7) = 45.6° of the axis is a cap, left out of the fits
CAP_COSINE = 0.7
#: auto: a section whose radius varies by more than this fraction (P90 − P10 over the median)
#: is a prism; a taper above CONE_DEGREES is a cone
PRISM_SPREAD = 0.04
CONE_DEGREES = 1.0
#: the seam window, as a fraction of the full turn
SEAM_WINDOW = 0.02


@dataclass
class Rollout(Raster):
    """The developed surface as a raster (a :class:`~stelaevis.measure.projection.Raster`).

    ``dem`` is the relief: the signed distance (mm, outward +) of the surface from the
    reference surface, NaN off the development; ``layers`` the rolled-out point arrays;
    ``areal`` and ``linear`` the per-pixel scale errors (see the module docstring). Pixel (row
    j, column i) has its centre at u = u0 + (i + ½)·pixel, v = v0 − (j + ½)·pixel in the
    developed plane.
    """

    surface: str = "cylinder"
    areal: np.ndarray = field(repr=False, default=None)
    linear: np.ndarray = field(repr=False, default=None)
    axis_point: np.ndarray = field(default=None)
    axis_direction: np.ndarray = field(default=None)
    seam_deg: float = 0.0
    reference: dict = field(default_factory=dict)

    def develop(self, points) -> np.ndarray:
        """Developed coordinates (u, v), mm, of 3-D points (n, 3) (or one point)."""
        P = np.atleast_2d(np.asarray(points, dtype=np.float64))
        dev = _Development.from_reference(self.surface, self.reference)
        theta, h, rho = _cylindrical(P, self.axis_point, self.axes)
        t = np.mod(theta - math.radians(self.seam_deg), 2 * math.pi)
        if self.surface == "prism":
            return np.column_stack([dev.closest(_xy(t, rho))[0], h])
        u, v = dev.uv(t, h, rho)
        return np.column_stack([u, v])

    def pixel_of(self, point) -> tuple[int, int]:
        """(row, column) of the pixel showing the developed image of a 3-D ``point``."""
        u, v = self.develop(point)[0]
        return int(math.floor((self.v0 - v) / self.pixel)), \
            int(math.floor((u - self.u0) / self.pixel))

    def point_of(self, row: int, col: int) -> np.ndarray:
        """Not defined for a rollout (use :attr:`face` and the mesh): raises."""
        raise NotImplementedError("a rollout pixel has no single 3-D point formula; use the "
                                  "face raster (Rollout.face) and the mesh")

    def sidecar(self) -> dict:
        """The JSON sidecar: the raster's, with the development (axis, seam, reference)."""
        meta = super().sidecar()
        meta.update(json.loads(json.dumps({
            "rollout": {
                "surface": self.surface,
                "axis_point": np.asarray(self.axis_point).tolist(),
                "axis_direction": np.asarray(self.axis_direction).tolist(),
                "frame_e1_e2_d": np.asarray(self.axes).tolist(),
                "seam_deg": self.seam_deg,
                "reference": {k: v for k, v in self.reference.items()
                              if k not in ("section_r", "section_theta")},
                "dem": "relief: signed distance from the reference surface, mm (outward +)",
                "areal_distortion": "developed area / true area per triangle (1 = true)",
                "linear_distortion": "max(sigma1, 1/sigma2) of the triangle's Jacobian "
                                     "(1 = true scale in every direction)",
                "linear_distortion_max": _nanmax(self.linear),
                "linear_distortion_median": _nanmedian(self.linear),
            }
        }, default=provenance._json_default)))
        return meta

    def save(self, target, stem: str | None = None, *, layer: str | None = None,
             scale_bar: bool = True, overwrite: bool = False) -> list[str]:
        """Write the rollout's files; return their paths.

        As :meth:`Raster.save` (``<stem>_rollout_dem.tif``, ``_mask.tif``, one TIFF per layer,
        a PNG figure at 1:1 with a scale bar, the JSON sidecar) plus
        ``<stem>_rollout_areal_distortion.tif`` and ``_linear_distortion.tif`` (float32) in a
        folder ``target``.
        """
        import os

        from stelaevis.documents import rasters as documents

        written = documents.save_raster(self, target, stem or "rollout", layer=layer,
                                        scale_bar=scale_bar, overwrite=overwrite)
        target = os.fspath(target)
        if os.path.splitext(target)[1].lower() in documents.SINGLE_FILE:
            return written
        desc = json.dumps(self.sidecar())
        base = os.path.join(target, f"{stem or 'rollout'}_{self.side}")
        from stelaevis._core.fileutil import refuse_existing
        for name, arr in ((AREAL, self.areal), (LINEAR, self.linear)):
            path = f"{base}_{name}.tif"
            refuse_existing(path, overwrite)
            written.append(documents.write_tiff(path, arr.astype(np.float32), self.pixel, desc))
        return written


def _nanmax(a):
    return None if a is None or not np.isfinite(a).any() else float(np.nanmax(a))


def _nanmedian(a):
    return None if a is None or not np.isfinite(a).any() else float(np.nanmedian(a))


# ----------------------------------------------------------------------------- geometry
def _frame(direction) -> np.ndarray:
    """Rows e1, e2, d: e1 ⟂ d nearest the x axis (y when d is near x), e2 = d × e1."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ d) * d
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(d, e1), d])


def _xy(t, rho):
    """Points at angle t and distance rho in the (e1, e2) plane."""
    return np.column_stack([rho * np.cos(t), rho * np.sin(t)])


def _cylindrical(P, point, axes):
    X = P - np.asarray(point, dtype=np.float64)
    x, y, h = X @ axes[0], X @ axes[1], X @ axes[2]
    return np.arctan2(y, x), h, np.hypot(x, y)


@dataclass
class _Development:
    """The map (θ', h, ρ) → (u, v) of one surface kind, and the relief off its reference."""

    surface: str
    R: float = 0.0                  # cylinder
    a: float = 0.0                  # cone: rho = a + b h
    b: float = 0.0
    ang: np.ndarray | None = None   # prism: section points' angles θ' in [0, 2π] (closed)
    pts: np.ndarray | None = None   # their (x, y) in the axis frame, mm
    arc: np.ndarray | None = None   # the arc length S at each, mm (0 at the seam)

    @classmethod
    def from_reference(cls, surface: str, ref: dict) -> _Development:
        if surface == "cylinder":
            return cls("cylinder", R=ref["radius"])
        if surface == "cone":
            return cls("cone", a=ref["a"], b=ref["b"])
        return cls.prism(np.asarray(ref["section_theta"], float),
                         np.asarray(ref["section_r"], float), 0.0)

    @classmethod
    def prism(cls, theta_k: np.ndarray, r_k: np.ndarray, seam: float) -> _Development:
        """The section polygon through (θ_k, r_k), developed by arc length from ``seam``."""
        ang = np.mod(theta_k - seam, 2 * math.pi)
        order = np.argsort(ang, kind="stable")
        ang, r = ang[order], r_k[order]
        P = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
        # the seam point: where the chord from the last point to the first crosses θ' = 0
        p0 = _ray_chord(np.zeros(1), P[-1:], P[:1] + 0.0)[0]
        pts = np.vstack([p0[None, :], P, p0[None, :]])
        ang = np.concatenate([[0.0], ang, [2 * math.pi]])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return cls("prism", ang=ang, pts=pts, arc=arc)

    @property
    def perimeter(self) -> float:
        return float(self.arc[-1])

    def closest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Orthogonal projection of 2-D points (axis frame, from the seam) on the section.

        Returns the arc length S (mm from the seam) of the closest point of the polygon and
        the signed distance to it (outward +): a point off a flat face keeps its position
        along the face, whatever its depth.
        """
        from scipy.spatial import cKDTree

        if getattr(self, "_tree", None) is None:
            self._tree = cKDTree(self.pts[:-1])
        xy = np.asarray(xy, dtype=np.float64)
        nseg = len(self.pts) - 1
        _, i = self._tree.query(xy)
        best_d = np.full(len(xy), np.inf)
        best_s = np.zeros(len(xy))
        best_sign = np.ones(len(xy))
        for j in (np.mod(i - 1, nseg), i):
            a, b = self.pts[j], self.pts[j + 1]
            d = b - a
            dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
            lam = np.clip(np.einsum("ij,ij->i", xy - a, d) / dd, 0.0, 1.0)
            q = a + lam[:, None] * d
            dist = np.linalg.norm(xy - q, axis=1)
            cross = d[:, 0] * (xy - a)[:, 1] - d[:, 1] * (xy - a)[:, 0]
            take = dist < best_d
            best_d[take] = dist[take]
            best_s[take] = (self.arc[j] + lam * np.sqrt(dd))[take]
            best_sign[take] = np.where(cross > 0, -1.0, 1.0)[take]   # left of a ccw polygon
        return best_s, best_sign * best_d

    @property
    def sin_alpha(self) -> float:
        return abs(self.b) / math.sqrt(1.0 + self.b * self.b)

    def uv(self, t, h, rho):
        if self.surface == "cylinder":
            return self.R * t, h
        if self.surface == "prism":          # t is the arc parameter 2π S / perimeter
            return self.perimeter * np.asarray(t) / (2 * math.pi), h
        b, sa = self.b, self.sin_alpha
        s = np.sign(b) * ((h + self.a / b) + b * rho) / math.sqrt(1.0 + b * b)
        psi = t * sa - math.pi * sa
        return s * np.sin(psi), np.sign(b) * s * np.cos(psi)

    def relief(self, t, h, rho):
        if self.surface == "cylinder":
            return rho - self.R
        if self.surface == "prism":
            raise ValueError("a prism's relief comes from _Development.closest")
        return (rho - self.a - self.b * h) / math.sqrt(1.0 + self.b * self.b)

    def reference(self) -> dict:
        if self.surface == "cylinder":
            return {"radius": self.R, "circumference": 2 * math.pi * self.R}
        if self.surface == "cone":
            sa = self.sin_alpha
            return {"a": self.a, "b": self.b, "half_angle_deg": math.degrees(math.asin(sa)),
                    "apex_height": -self.a / self.b, "fan_angle_deg": 360.0 * sa}
        return {"perimeter": float(self.arc[-1]), "section_points": len(self.ang) - 2,
                "section_theta": self.ang[1:-1].tolist(),
                "section_r": np.linalg.norm(self.pts[1:-1], axis=1).tolist()}


def _ray_chord(t, a, b):
    """Where the ray from the origin at angle t meets the line through a and b, (n, 2)."""
    e = np.column_stack([np.cos(t), np.sin(t)])
    d = b - a
    num = e[:, 0] * a[:, 1] - e[:, 1] * a[:, 0]
    den = e[:, 0] * d[:, 1] - e[:, 1] * d[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(np.abs(den) > 1e-300, -num / den, 0.0)
    return a + np.clip(lam, 0.0, 1.0)[:, None] * d


def _robust_line(h, rho):
    """Fit ρ ≈ a + b h by least squares with three passes of Tukey-like trimming (3 × MAD)."""
    keep = np.ones(len(h), bool)
    floor = 1e-6 * max(float(np.median(rho)), 1e-9)    # round-off of a noise-free surface
    for _ in range(3):
        A = np.column_stack([np.ones(keep.sum()), h[keep]])
        (a, b), *_ = np.linalg.lstsq(A, rho[keep], rcond=None)
        res = rho - a - b * h
        mad = float(np.median(np.abs(res[keep] - np.median(res[keep]))))
        nxt = np.abs(res - np.median(res[keep])) <= max(3.0 * 1.4826 * mad, floor)
        if nxt.sum() < 3:
            break
        keep = nxt
    return float(a), float(b)


def _section_rays(V, F, point, axes, h_side, K: int, J: int = 256):
    """Section points (θ_k, r_k): per angle, the interquartile mean of the outermost hits.

    Rays perpendicular to the axis come in from outside toward it at the angles
    θ_k = (k + ½) 2π/K and the heights of the middle 90 % of the side; each θ_k thus sees the
    same heights, so a stone whose section changes along the axis (a taper, relief, an axis a
    little off its generators) gives a smooth, robust section, not a zigzag.
    """
    from stelaevis._core.rays import RayScene

    lo, hi = np.percentile(h_side, [5.0, 95.0])
    hs = np.linspace(lo, hi, J) if hi > lo else np.array([lo])
    th = (np.arange(K) + 0.5) * (2 * math.pi / K)
    e = np.cos(th)[:, None] * axes[0] + np.sin(th)[:, None] * axes[1]        # (K, 3)
    far = float(np.linalg.norm(V - point, axis=1).max()) * 1.5 + 1.0
    O = (point[None, None, :] + hs[None, :, None] * axes[2][None, None, :]
         + far * e[:, None, :]).reshape(-1, 3)
    D = np.repeat(-e, len(hs), axis=0)
    t, f = RayScene(V, F).cast(O, D)
    rad = (far - t).reshape(K, len(hs))
    rad[(f.reshape(K, len(hs)) < 0) | ~np.isfinite(rad)] = np.nan
    ok = np.isfinite(rad).any(axis=1)
    if ok.sum() < 3:
        raise InvalidParameterError(
            "the rays toward the axis hit too little of the surface to take the prism's "
            "section: is the axis inside the stone?")
    # the interquartile mean over the heights: robust to carvings as a median is, and, unlike
    # a median, continuous in its inputs, so that it does not jump from one height to another
    # between neighbouring angles (a wobbly polygon stretches and shrinks the faces on it)
    rad = np.sort(np.where(np.isfinite(rad), rad, np.inf)[ok], axis=1)
    cnt = np.isfinite(rad).sum(axis=1)
    lo_i, hi_i = cnt // 4, np.maximum(cnt - cnt // 4, cnt // 4 + 1)
    col = np.arange(rad.shape[1])[None, :]
    inner = (col >= lo_i[:, None]) & (col < hi_i[:, None])
    r = np.where(inner, np.where(np.isfinite(rad), rad, 0.0), 0.0).sum(1) / inner.sum(1)
    th = th[ok]
    return th, r


def _seam(theta, relief, use, bins: int = 720) -> float:
    """The angle (absolute, radians) of least mean |relief| in a window of SEAM_WINDOW."""
    k = (np.floor(np.mod(theta[use], 2 * math.pi) / (2 * math.pi) * bins).astype(np.int64)
         % bins)
    rel = np.abs(relief[use] - np.median(relief[use]))
    s = np.bincount(k, rel, bins)
    c = np.bincount(k, None, bins)
    w = max(1, int(round(SEAM_WINDOW * bins / 2)))
    kern = np.ones(2 * w + 1)
    ss = np.convolve(np.concatenate([s[-w:], s, s[:w]]), kern, "valid")
    cc = np.convolve(np.concatenate([c[-w:], c, c[:w]]), kern, "valid")
    score = np.where(cc > 0, ss / np.maximum(cc, 1), np.inf)
    # an empty window (a gap in an open surface) is the best seam of all
    score = np.where(cc == 0, -1.0, score)
    # ties (a blank stretch): the middle of the longest run of near-minimal bins
    lo = float(score.min())
    med = float(np.median(score[np.isfinite(score)]))
    cand = score <= lo + 0.05 * max(med - lo, 0.0) + 1e-12 * max(abs(med), 1.0)
    if cand.all():
        return 0.5 * 2 * math.pi / bins
    start = int(np.argmin(cand))            # a bin outside every run: unroll from there
    c = np.roll(cand, -start)
    best, best_len, i = 0, 0, 0
    while i < bins:
        if c[i]:
            j = i
            while j < bins and c[j]:
                j += 1
            if j - i > best_len:
                best, best_len = i, j - i
            i = j
        else:
            i += 1
    mid = (start + best + (best_len - 1) / 2.0) % bins
    return (mid + 0.5) * 2 * math.pi / bins


def _jacobian_svd(P3, Q2):
    """Per triangle: det J and the singular values of the map from 3-D triangle to 2-D."""
    e1, e2 = P3[:, 1] - P3[:, 0], P3[:, 2] - P3[:, 0]
    l1 = np.linalg.norm(e1, axis=1)
    a = e1 / np.maximum(l1, 1e-300)[:, None]
    x2 = np.einsum("ij,ij->i", e2, a)
    y2 = np.linalg.norm(e2 - x2[:, None] * a, axis=1)
    f1, f2 = Q2[:, 1] - Q2[:, 0], Q2[:, 2] - Q2[:, 0]
    # J [l1 x2; 0 y2] = [f1 f2]  ->  J = [f1, (f2 - x2/l1 f1) / y2]
    with np.errstate(divide="ignore", invalid="ignore"):
        c1 = f1 / l1[:, None]
        c2 = (f2 - (x2 / l1)[:, None] * f1) / y2[:, None]
        det = c1[:, 0] * c2[:, 1] - c2[:, 0] * c1[:, 1]
        fro2 = (c1 ** 2).sum(1) + (c2 ** 2).sum(1)
        disc = np.sqrt(np.maximum(fro2 ** 2 - 4 * det ** 2, 0.0))
        s1 = np.sqrt((fro2 + disc) / 2)
        s2 = np.sqrt(np.maximum((fro2 - disc) / 2, 0.0))
    bad = ~(l1 > 0) | ~(y2 > 1e-12 * np.maximum(l1, 1e-300))
    det[bad], s1[bad], s2[bad] = np.nan, np.nan, np.nan
    return det, s1, s2


# ----------------------------------------------------------------------------- the function
def _axis(mesh, surface, axis_point, axis_direction, V, F):
    """(point, direction, how) of the axis: given, fitted (sherd-axis fit) or principal."""
    if (axis_point is None) != (axis_direction is None):
        raise InvalidParameterError(
            "give both axis_point and axis_direction (or neither, to fit the axis)")
    if axis_point is not None:
        p = np.asarray(axis_point, dtype=np.float64)
        d = np.asarray(axis_direction, dtype=np.float64)
        if p.shape != (3,) or d.shape != (3,) or not np.linalg.norm(d) > 0:
            raise InvalidParameterError(
                f"axis_point and axis_direction must be 3-vectors (direction non-zero), got "
                f"{axis_point!r}, {axis_direction!r}")
        return p, d / np.linalg.norm(d), "given"
    from stelaevis.measure.projection import principal_frame
    center, E = principal_frame(V, F)
    if surface == "prism":
        return center, E[0], "principal axis e1"
    from stelaevis.relief.axis import fit_axis
    try:
        res = fit_axis(mesh)
        return np.asarray(res.point, float), np.asarray(res.direction, float), "sherd-axis fit"
    except StelaevisError as exc:
        why = str(exc)
    # the sherd-axis fit refuses what it cannot bound (e.g. a noise-free surface, whose
    # residuals are 0): the axis meeting all normal lines (its own first estimate) instead
    from stelaevis.relief.axis import line_geometry_axis
    areas = meshutil.vertex_areas(V, F)
    nrm = meshutil.vertex_normals(V, F)
    c0 = (V * areas[:, None]).sum(0) / areas.sum()
    scale = float(np.sqrt(np.average(((V - c0) ** 2).sum(1), weights=areas)))
    a, c, lam, _, _ = line_geometry_axis((V - c0) / scale, nrm, areas)
    if not (lam[1] > 3.0 * lam[0]):
        if surface == "auto":
            return center, E[0], f"principal axis e1 (no rotation axis: {why})"
        raise InvalidParameterError(
            f"no rotation axis fits this surface ({why}): give axis_point and axis_direction, "
            "or use surface='prism' (the long principal axis)")
    d = c / np.linalg.norm(c)
    if d @ E[0] < 0:
        d = -d
    return c0 + scale * a, d, "normal-line axis (the sherd-axis fit refused: " + why + ")"


def rollout(mesh: pv.PolyData, *, surface: str = "auto", pixel: float = 0.5,
            layer: str | Sequence[str] | None = None,
            axis_point: Sequence[float] | None = None,
            axis_direction: Sequence[float] | None = None,
            up: Sequence[float] | None = None, seam: float | None = None,
            max_stretch: float | None = None, margin_px: int = 2,
            progress_bar: bool = False,
            progress: Callable[[float, str], bool | None] | None = None) -> Rollout:
    """Unroll a surface around an axis onto a cylinder, a cone or a prism's developed faces.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm, faces oriented outward; open (no caps, holes) or closed.
    surface : {"auto", "cylinder", "cone", "prism"}
        The developable reference (module docstring). ``auto``: a prism when the section's
        radius varies by more than 4 % (P90 − P10 over the median), else a cone when its taper
        exceeds 1°, else a cylinder.
    pixel : float
        Pixel size, mm/pixel, of the developed plane.
    layer : str or list of str, optional
        Point arrays rolled out with it (``vo``, ``blend``, ``curvature_color``, ``RGB``…).
    axis_point, axis_direction : 3-vectors, optional
        The axis; default: fitted with the sherd-axis fit (:func:`stelaevis.relief.axis.
        fit_axis`) for cylinders and cones, the long principal axis e1 through the centroid
        for prisms (and when the fit is ill-posed in ``auto``).
    up : 3-vector, optional
        Which way the fitted axis points (the image's up): the axis is turned toward it.
        Default: the sherd-axis fit's own (the rim up); the principal axis toward +z when it is
        within 60° of z, else toward +y when within 60° of y (the usual scanner up axes).
        Ignored with ``axis_direction``.
    seam : float, optional
        The seam angle, degrees about the axis from e1 (recorded in the result); default:
        where there is least relief.
    max_stretch : float, optional
        Drop the triangles whose linear distortion exceeds this (e.g. 1.05 = 5 %).
    margin_px : int
        Empty pixels around the development.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    Rollout
        The raster (relief ``dem``, ``mask``, ``layers``, ``areal``, ``linear``, ``face``) with
        the axis, the seam and the reference surface; parameters and provenance recorded.

    Raises
    ------
    InvalidParameterError
        A bad pixel size, surface, axis, seam, stretch limit or layer; a raster too large; a
        surface with nothing left to develop.

    Examples
    --------
    >>> ro = stelaevis.rollout(vessel, surface="cylinder", pixel=0.2, layer="vo")
    >>> ro.save("rollout/", "vessel")
    """
    from stelaevis._core.rays import RayScene

    if surface not in SURFACES:
        raise InvalidParameterError(f"surface must be one of {SURFACES}, got {surface!r}")
    try:
        pixel = float(pixel)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"pixel must be a size in mm, got {pixel!r}") from None
    if not (np.isfinite(pixel) and pixel > 0):
        raise InvalidParameterError(f"pixel must be a positive size in mm, got {pixel!r}")
    if max_stretch is not None and not float(max_stretch) >= 1.0:
        raise InvalidParameterError(
            f"max_stretch is a linear distortion >= 1 (1.05 = 5 %), got {max_stretch!r}")
    if seam is not None and not np.isfinite(float(seam)):
        raise InvalidParameterError(f"seam must be an angle in degrees, got {seam!r}")
    margin_px = int(margin_px)
    if margin_px < 0:
        raise InvalidParameterError("margin_px must be >= 0")
    V, F = meshutil.triangles(mesh)
    layers_in = _layer_arrays(mesh, layer, len(V))
    prog = Progress(4, "rollout", progress_bar=progress_bar, progress=progress)

    point, direction, how = _axis(mesh, surface, axis_point, axis_direction, V, F)
    if axis_direction is None:
        if up is not None:
            hint = np.asarray(up, dtype=np.float64)
            if hint.shape != (3,) or not np.linalg.norm(hint) > 0:
                raise InvalidParameterError(f"up must be a non-zero 3-vector, got {up!r}")
            direction = direction if direction @ hint >= 0 else -direction
        elif not how.startswith("sherd"):
            for k in (2, 1):
                if abs(direction[k]) > 0.5:
                    direction = direction if direction[k] > 0 else -direction
                    break
    prog.advance(1)
    axes = _frame(direction)
    theta, h, rho = _cylindrical(V, point, axes)
    nrm = meshutil.vertex_normals(V, F)
    side = np.abs(nrm @ axes[2]) < CAP_COSINE
    side &= rho > 1e-9 * max(float(np.ptp(V, axis=0).max()), 1.0)
    if side.sum() < 3:
        raise InvalidParameterError(
            "no side surface around the axis (every normal is along it): is the axis right?")

    # the reference surface
    a, b = _robust_line(h[side], rho[side])
    # section angles about a quarter of a mean edge apart on the median radius
    bins = int(np.clip(round(8 * math.pi * np.median(rho[side]) /
                             max(meshutil.mean_edge_length(V, F), 1e-9)), 180, 20000))
    spread = None
    if surface in ("auto", "prism"):
        sec_t, sec_r = _section_rays(V, F, point, axes, h[side], bins)
        spread = float((np.percentile(sec_r, 90) - np.percentile(sec_r, 10)) /
                       np.median(sec_r))
    taper = math.degrees(math.atan(abs(b)))
    kind = surface
    if kind == "auto":
        kind = "prism" if spread > PRISM_SPREAD else ("cone" if taper > CONE_DEGREES
                                                       else "cylinder")
    if kind == "cone" and abs(b) < 1e-6:
        raise InvalidParameterError(
            f"the surface has no taper (fitted half-angle {taper:.2g}°): use surface="
            "'cylinder'")
    if kind == "cylinder":
        dev = _Development("cylinder", R=float(np.median(rho[side])))
    elif kind == "cone":
        dev = _Development("cone", a=a, b=b)
    else:
        dev = None
    # the seam: least relief about the reference (absolute angles, before any rotation)
    if kind == "prism":
        relief_abs = _Development.prism(sec_t, sec_r, 0.0).closest(_xy(theta, rho))[1]
    else:
        relief_abs = dev.relief(None, h, rho)
    seam_rad = math.radians(float(seam)) if seam is not None else \
        _seam(theta, relief_abs, side)
    seam_rad = float(np.mod(seam_rad, 2 * math.pi))
    t = np.mod(theta - seam_rad, 2 * math.pi)
    if kind == "prism":
        # the faces are developed orthogonally: each vertex goes to the closest point of the
        # section (its position along a flat face does not depend on its depth), and its
        # "angle" becomes that point's arc parameter 2π S / perimeter
        dev = _Development.prism(sec_t, sec_r, seam_rad)
        S, relief_v = dev.closest(_xy(t, rho))
        t = np.mod(S * (2 * math.pi / dev.perimeter), 2 * math.pi)
    else:
        relief_v = dev.relief(None, h, rho)
    prog.advance(1)

    # seam triangles: two copies, one with its low-angle corners moved by +2π, one with its
    # high-angle corners moved by −2π, so that both image edges are filled
    tf = t[F]
    cross = (tf.max(1) - tf.min(1)) > math.pi
    Fc = F[cross]
    n = len(V)
    T = np.concatenate([t, np.where(t < math.pi, t + 2 * math.pi, t),
                        np.where(t >= math.pi, t - 2 * math.pi, t)])
    idx = np.tile(np.arange(n), 3)
    FF = np.concatenate([F[~cross], Fc + n, Fc + 2 * n])
    orig_face = np.concatenate([np.nonzero(~cross)[0], np.nonzero(cross)[0],
                                np.nonzero(cross)[0]])
    Hh, Rr = h[idx], rho[idx]
    U, W = dev.uv(T, Hh, Rr)
    D = relief_v[idx]

    # per-triangle distortion, from the original (unshifted-equivalent) geometry
    det, s1, s2 = _jacobian_svd(V[F[orig_face]], np.stack([U[FF], W[FF]], axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = np.maximum(s1, 1.0 / s2)
    keep = np.isfinite(det) & (det > 0)
    if max_stretch is not None:
        keep &= lin <= float(max_stretch)
    if not keep.any():
        raise InvalidParameterError(
            "no triangle is left to develop (all flipped or beyond max_stretch): check the "
            "axis, the orientation of the faces (outward) and max_stretch")
    FF, orig_face, det, lin = FF[keep], orig_face[keep], det[keep], lin[keep]

    # the raster
    inside = (T >= 0) & (T < 2 * math.pi)
    u_lo, u_hi = float(U[inside].min()), float(U[inside].max())
    v_lo, v_hi = float(W[inside].min()), float(W[inside].max())
    if kind in ("cylinder", "prism"):
        u_lo, u_hi = 0.0, float(dev.uv(np.array([2 * math.pi]), 0.0, 0.0)[0][0])
    from stelaevis.measure.projection import pixel_count
    Wpx = pixel_count(u_hi - u_lo, pixel) + 2 * margin_px
    Hpx = pixel_count(v_hi - v_lo, pixel) + 2 * margin_px
    if Wpx * Hpx > MAX_PIXELS:
        raise InvalidParameterError(
            f"the rollout needs {Wpx * Hpx:,} pixels (limit {MAX_PIXELS:,}): use a larger pixel "
            f"size than {pixel:g} mm")
    u0 = u_lo - margin_px * pixel
    v0 = v_hi + margin_px * pixel
    top = float(np.nanmax(D)) + 1.0 + 0.01 * float(np.ptp(D))
    P3 = np.column_stack([U, W, D])
    scene = RayScene(P3, FF)
    npx = Wpx * Hpx
    dem = np.full(npx, np.nan, np.float32)
    face = np.full(npx, -1, np.int64)
    areal = np.full(npx, np.nan, np.float32)
    linear = np.full(npx, np.nan, np.float32)
    lay = {}
    for k, arr in layers_in.items():
        shape = (npx,) + arr.shape[1:]
        lay[k] = np.full(shape, np.nan, np.float32) if np.issubdtype(arr.dtype, np.floating) \
            else np.zeros(shape, arr.dtype)
    down = np.array([0.0, 0.0, -1.0])
    Fo = idx[FF]                       # the faces in original vertex ids (for the layers)
    with Progress(npx, "rollout raster", progress_bar=progress_bar,
                  progress=progress) as rprog:
        for s in chunked(npx, RAY_CHUNK, rprog):
            row, col = np.divmod(np.arange(s.start, s.stop), Wpx)
            orig = np.column_stack([u0 + (col + 0.5) * pixel, v0 - (row + 0.5) * pixel,
                                    np.full(len(row), top)])
            hit = scene.cast_full(orig, np.broadcast_to(down, orig.shape))
            ok = np.isfinite(hit["t"]) & (hit["face"] >= 0)
            fh = np.where(ok, hit["face"], 0)
            tb = _interp(T, FF, hit["face"], hit["uv"], ok)
            ok &= (tb >= 0) & (tb < 2 * math.pi)
            dem[s][ok] = (top - hit["t"][ok]).astype(np.float32)
            face[s][ok] = orig_face[fh[ok]]
            areal[s][ok] = det[fh[ok]]
            linear[s][ok] = lin[fh[ok]]
            for k, arr in layers_in.items():
                vals = _interp(arr, Fo, hit["face"], hit["uv"], ok)
                lay[k][s] = vals
    prog.advance(1)
    params = {"surface": kind, "surface_requested": surface, "pixel": pixel,
              "layer": sorted(layers_in), "axis": how, "axis_point": point.tolist(),
              "axis_direction": direction.tolist(),
              "up": None if up is None else [float(x) for x in up],
              "seam_deg": math.degrees(seam_rad), "seam": "given" if seam is not None else
              "least relief", "max_stretch": None if max_stretch is None else float(max_stretch),
              "margin_px": margin_px, "section_spread": spread,
              "taper_deg": float(taper)}
    prov = provenance.record(mesh)
    prov["operation"] = "rollout"
    mask = (face >= 0).reshape(Hpx, Wpx)
    out = Rollout(
        side="rollout", dem=dem.reshape(Hpx, Wpx), mask=mask,
        layers={k: v.reshape((Hpx, Wpx) + v.shape[1:]) for k, v in lay.items()},
        pixel=pixel, axes=axes, center=point.copy(), u0=u0, v0=v0,
        face=face.reshape(Hpx, Wpx), incidence=None, parameters=params, provenance=prov,
        surface=kind, areal=areal.reshape(Hpx, Wpx), linear=linear.reshape(Hpx, Wpx),
        axis_point=point.copy(), axis_direction=axes[2].copy(),
        seam_deg=math.degrees(seam_rad), reference=dev.reference(),
    )
    prog.advance(1)
    prog.close()
    return out
