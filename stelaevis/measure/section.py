"""Cross-section profiles: plane cuts as ordered polylines and relief profiles.

ALGORITHMS.md §C4. A plane (origin o, unit normal ν) cuts every triangle whose corners have signed
distances s_k = ν·(x_k − o) of both signs (s = 0 counts as positive, so a vertex on the plane
gives one shared point); the crossing on an edge is x_a + s_a/(s_a − s_b)·(x_b − x_a); each crossed
triangle gives one segment, and segments are chained through their shared edges into polylines
(closed loops, or open where the mesh boundary is reached). The profile is drawn in the plane's
own 2-D coordinates at true scale, (u, v) = ((x − o)·e_u, (x − o)·e_v), mm.

The relief profile (Part II, Fig. 9c) is the deviation of an open profile from a robustly fitted
base line (or low-degree curve): h > 0 toward +v (toward the viewer for a section drawn in a view),
so a carving's depth is max(−h).

The files of a section (CSV, SVG, DXF, figures: :meth:`Section.save`, :func:`plot_profile`) are
written by :mod:`stelaevis.documents.sections`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.deprecation import renamed, warn_deprecated
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.documents import sections as documents
from stelaevis.documents.sections import plot_profile, save_profile

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["Section", "ReliefProfile", "cross_section", "section_from_line", "relief_profile",
           "plot_profile", "save_profile"]

SECTION_U = names.SECTION_U
SECTION_V = names.SECTION_V


# =========================================================================== helpers
def _vec(v, name) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be 3 numbers (mm), got {v!r}") from None
    if a.shape != (3,) or not np.isfinite(a).all():
        raise InvalidParameterError(f"{name} must be 3 finite numbers (mm), got {v!r}")
    return a


def _unit(v, name) -> np.ndarray:
    a = _vec(v, name)
    ln = np.linalg.norm(a)
    if ln == 0:
        raise InvalidParameterError(f"{name} must be a non-zero vector")
    return a / ln


def _robust_line(P: np.ndarray, w: np.ndarray, iterations: int = 30):
    """Robust total-least-squares line through 2-D points.

    Total-least-squares line through 2-D points, IRLS with Tukey weights after a Huber start,
    offset re-centred on the median residual at each step (the carving drags the mean).
    """
    c = (w[:, None] * P).sum(0) / w.sum()
    wk = w.copy()
    n = np.array([0.0, 1.0])
    scale = float(np.linalg.norm(P.max(0) - P.min(0))) or 1.0
    for it in range(iterations):
        cc = (wk[:, None] * P).sum(0) / wk.sum()
        D = P - cc
        C = (wk[:, None] * D).T @ D
        n_new = np.linalg.eigh(C)[1][:, 0]
        if n_new @ n < 0:
            n_new = -n_new
        r = (P - cc) @ n_new
        r0 = float(np.median(r[wk > 0]))
        cc = cc + r0 * n_new
        r = r - r0
        sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-9 * scale)
        z = np.abs(r) / sigma
        if it < 3:
            rw = np.where(z <= 1.345, 1.0, 1.345 / np.maximum(z, 1e-300))
        else:
            rw = np.where(z < 4.685, (1 - (z / 4.685) ** 2) ** 2, 0.0)
        if (rw > 0).sum() < 3:
            break
        done = np.linalg.norm(n_new - n) < 1e-9 and np.linalg.norm(cc - c) < 1e-9 * scale
        c, n = cc, n_new
        wk = w * rw
        if done:
            break
    return c, n, sigma, wk


# =========================================================================== data
@dataclass
class ReliefProfile:
    """Deviation of a profile from its robust base.

    ``h`` (mm, > 0 toward +v) at abscissa ``s`` (mm along the base line). ``depth`` = max(−h), the
    deepest point below the base (a profile has few points at a groove's bottom, so no percentile);
    ``height`` = max(h); ``relief_range`` = max(h) − min(h).

    Parameters
    ----------
    polyline : int
        The section polyline it was taken from.
    s : (K,) array
        Abscissa along the base line, mm.
    h : (K,) array
        Height above the base, mm (> 0 toward +v).
    base_point, base_direction, base_normal : (2,) arrays
        The base line in the plane's (u, v): a point, its direction and its normal toward +v.
    degree : int
        Degree of the base polynomial h₀(s).
    coeffs : array
        Its coefficients.
    sigma : float
        Robust scale of the residuals, mm.
    """

    s: np.ndarray
    h: np.ndarray
    polyline: int
    base_point: np.ndarray
    base_direction: np.ndarray
    base_normal: np.ndarray
    degree: int
    coeffs: np.ndarray
    sigma: float

    @property
    def depth(self) -> float:
        """Largest depth below the base line, mm."""
        return float(max(-self.h.min(), 0.0))

    @property
    def height(self) -> float:
        """Largest height above the base line, mm."""
        return float(max(self.h.max(), 0.0))

    @property
    def relief_range(self) -> float:
        """Height plus depth: the relief's full range, mm."""
        return float(self.h.max() - self.h.min())


@dataclass
class Section:
    """Ordered polylines of a plane cut, with the plane's 2-D frame.

    ``polylines[k]`` is (K, 3) in mm (world), ``closed[k]`` whether it is a loop (first point not
    repeated), ``uv[k]`` its (K, 2) in-plane coordinates. ``e_u × e_v = normal``.

    Parameters
    ----------
    origin : (3,) array
        A point of the plane, mm.
    normal : (3,) array
        Unit plane normal ν.
    e_u, e_v : (3,) arrays
        The plane's axes (e_u × e_v = ν).
    polylines : list of (K, 3) arrays
        The cut, world coordinates in mm.
    closed : list of bool
        Whether each polyline is a loop.
    view_direction : (3,) array, optional
        The viewing direction of a section drawn in a view.
    parameters : dict
        The parameters of the cut.
    provenance : dict
        Its provenance entry.
    """

    origin: np.ndarray
    normal: np.ndarray
    e_u: np.ndarray
    e_v: np.ndarray
    polylines: list
    closed: list
    view_direction: np.ndarray | None = None
    parameters: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    _relief: object = field(default=None, repr=False)

    @property
    def view_dir(self) -> np.ndarray | None:
        """Deprecated since 0.2: :attr:`view_direction`."""
        warn_deprecated("Section.view_dir is deprecated since stelaevis 0.2: use "
                        "Section.view_direction", stacklevel=2)
        return self.view_direction

    # ------------------------------------------------------------------ geometry
    @property
    def uv(self) -> list:
        """(K, 2) in-plane coordinates (u, v) of each polyline, mm."""
        return [np.stack([(P - self.origin) @ self.e_u, (P - self.origin) @ self.e_v], 1)
                for P in self.polylines]

    def polyline_length(self, k: int) -> float:
        """Length of polyline ``k``, mm (a loop includes its closing segment)."""
        P = self.polylines[k]
        if len(P) < 2:
            return 0.0
        L = float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
        if self.closed[k]:
            L += float(np.linalg.norm(P[0] - P[-1]))
        return L

    @property
    def lengths(self) -> list:
        """Length of every polyline, mm."""
        return [self.polyline_length(k) for k in range(len(self.polylines))]

    @property
    def length(self) -> float:
        """Total length of all polylines, mm."""
        return float(sum(self.lengths))

    @property
    def n_points(self) -> int:
        """Number of points of all polylines."""
        return int(sum(len(P) for P in self.polylines))

    # ------------------------------------------------------------------ relief
    def main_polyline(self) -> int | None:
        """The open polyline nearest to the viewer, else the longest open one.

        The open polyline nearest to the viewer (sections drawn in a view), else the longest
        open polyline; None when every polyline is closed.
        """
        open_ids = [k for k, c in enumerate(self.closed) if not c and len(self.polylines[k]) >= 5]
        if not open_ids:
            return None
        if self.view_direction is not None:
            return max(open_ids, key=lambda k: float(np.mean(self.uv[k][:, 1])))
        return max(open_ids, key=self.polyline_length)

    @property
    def relief(self) -> ReliefProfile | None:
        """Relief profile of :meth:`main_polyline` (computed once), or None."""
        if self._relief is None:
            k = self.main_polyline()
            if k is None:
                return None
            self._relief = relief_profile(self, k)
        return self._relief

    @property
    def depth(self) -> float | None:
        """Depth of the relief profile, mm (None without one)."""
        r = self.relief
        return None if r is None else r.depth

    @property
    def relief_range(self) -> float | None:
        """Full range of the relief profile, mm (None without one)."""
        r = self.relief
        return None if r is None else r.relief_range

    # ------------------------------------------------------------------ exports
    def to_polydata(self):
        """The polylines as a PyVista PolyData (lines), point arrays section_u / section_v."""
        import pyvista as pv

        if not self.polylines:
            out = pv.PolyData()
        else:
            pts = np.vstack(self.polylines)
            cells = []
            start = 0
            for P, c in zip(self.polylines, self.closed):
                ids = list(range(start, start + len(P)))
                if c:
                    ids.append(start)
                cells.append([len(ids), *ids])
                start += len(P)
            out = pv.PolyData(pts, lines=np.concatenate(cells).astype(np.int64))
            uv = np.vstack(self.uv)
            out.point_data[SECTION_U] = uv[:, 0]
            out.point_data[SECTION_V] = uv[:, 1]
        out.field_data[provenance.HISTORY_KEY] = np.array([json.dumps(
            [self.provenance] if self.provenance else [], default=provenance._json_default)])
        return out

    def to_csv(self, path, *, overwrite: bool = False) -> str:
        """CSV of the points and the relief profile (:func:`stelaevis.documents.section_csv`)."""
        return documents.section_csv(self, path, overwrite=overwrite)

    def to_svg(self, path, *, margin: float = 5.0, stroke: float = 0.25,
               scale_bar: bool = True, overwrite: bool = False) -> str:
        """SVG at true scale: one user unit = 1 mm (:func:`stelaevis.documents.section_svg`)."""
        return documents.section_svg(self, path, margin=margin, stroke=stroke,
                                     scale_bar=scale_bar, overwrite=overwrite)

    def to_dxf(self, path, *, overwrite: bool = False) -> str:
        """DXF (R2010, mm), profile and 3-D polylines (:func:`stelaevis.documents.section_dxf`)."""
        return documents.section_dxf(self, path, overwrite=overwrite)

    def save(self, path, *, overwrite: bool = False) -> str:
        """Export by extension.

        .csv, .svg, .dxf, or a figure (.png, .pdf) via plot_profile
        (:func:`stelaevis.documents.save_profile`); an existing file only with ``overwrite``.
        """
        return documents.save_profile(self, path, overwrite=overwrite)

    def plot(self, path=None, **kw):
        """Plot the profile (:func:`stelaevis.documents.plot_profile`)."""
        return documents.plot_profile(self, path, **kw)


# =========================================================================== cutting
def _cut(V: np.ndarray, F: np.ndarray, origin: np.ndarray, normal: np.ndarray):
    """Crossing points and segments (pairs of point ids) of the plane with the triangles."""
    s = (V - origin) @ normal
    pos = s >= 0.0
    npos = pos[F].sum(1)
    Fc = F[(npos == 1) | (npos == 2)]
    if len(Fc) == 0:
        return np.empty((0, 3)), np.empty((0, 2), np.int64)
    E = np.stack([Fc[:, [0, 1]], Fc[:, [1, 2]], Fc[:, [2, 0]]], axis=1)  # (m, 3, 2)
    crossed = pos[E[..., 0]] != pos[E[..., 1]]  # exactly two per face
    ce = E[crossed]  # (2m, 2), in face order: rows 2f, 2f+1 belong to face f
    a = np.where(pos[ce[:, 0]], ce[:, 0], ce[:, 1])  # positive end
    b = np.where(pos[ce[:, 0]], ce[:, 1], ce[:, 0])
    n = len(V)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    on_plane = s[a] == 0.0
    key = np.where(on_plane, -(a + 1), key)  # crossings at a vertex on the plane: one point
    uk, first, inv = np.unique(key, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    aa, bb = a[first], b[first]
    t = s[aa] / (s[aa] - s[bb])
    t = np.where(on_plane[first], 0.0, t)
    P = V[aa] + t[:, None] * (V[bb] - V[aa])
    seg = inv.reshape(-1, 2)
    seg = seg[seg[:, 0] != seg[:, 1]]
    seg = np.unique(np.sort(seg, axis=1), axis=0)
    return P, seg


def _chain(seg: np.ndarray, npts: int) -> list[tuple[list[int], bool]]:
    """Chain segments into polylines; break at nodes of degree != 2 (boundary or non-manifold)."""
    if len(seg) == 0:
        return []
    nseg = len(seg)
    # CSR adjacency of points to incident segment ids
    ends = np.concatenate([seg[:, 0], seg[:, 1]])
    sid = np.concatenate([np.arange(nseg), np.arange(nseg)])
    order = np.argsort(ends, kind="stable")
    ends_s, sid_s = ends[order], sid[order]
    start = np.searchsorted(ends_s, np.arange(npts + 1))
    deg = np.diff(start)
    used = np.zeros(nseg, bool)
    seg_l = seg.tolist()
    sid_l = sid_s.tolist()
    start_l = start.tolist()
    deg_l = deg.tolist()
    out = []

    def walk(p0: int, s0: int):
        ids = [p0]
        p, s = p0, s0
        while True:
            used[s] = True
            a, b = seg_l[s]
            q = b if a == p else a
            if q == p0:
                return ids, True
            ids.append(q)
            if deg_l[q] != 2:
                return ids, False
            nxt = None
            for j in range(start_l[q], start_l[q + 1]):
                if not used[sid_l[j]]:
                    nxt = sid_l[j]
                    break
            if nxt is None:
                return ids, False
            p, s = q, nxt

    # open chains first: start at every node of degree != 2
    for p0 in np.flatnonzero((deg > 0) & (deg != 2)).tolist():
        for j in range(start_l[p0], start_l[p0 + 1]):
            s0 = sid_l[j]
            if not used[s0]:
                out.append(walk(p0, s0))
    # then loops
    for s0 in range(nseg):
        if not used[s0]:
            out.append(walk(seg_l[s0][0], s0))
    return out


def _frame(normal: np.ndarray, up) -> tuple[np.ndarray, np.ndarray]:
    if up is None:
        up = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    else:
        up = _unit(up, "up")
    e_v = up - (up @ normal) * normal
    if np.linalg.norm(e_v) < 1e-9:
        raise InvalidParameterError("up must not be parallel to the section normal")
    e_v /= np.linalg.norm(e_v)
    e_u = np.cross(e_v, normal)
    return e_u, e_v


def _build(mesh, origin, normal, e_u, e_v, *, view_direction=None, u_range=None, operation,
           params, progress_bar=False, progress=None) -> Section:
    V, F = meshutil.triangles(mesh)
    with Progress(2, "cross section", progress_bar=progress_bar, progress=progress) as prog:
        P, seg = _cut(V, F, origin, normal)
        prog.advance(1)
        chains = _chain(seg, len(P))
        polylines, closed = [], []
        for ids, is_loop in chains:
            Q = P[ids]
            if len(Q) < 2:
                continue
            uv = np.stack([(Q - origin) @ e_u, (Q - origin) @ e_v], 1)
            if is_loop:
                area = 0.5 * np.sum(uv[:, 0] * np.roll(uv[:, 1], -1)
                                    - np.roll(uv[:, 0], -1) * uv[:, 1])
                if area < 0:  # counter-clockwise in (u, v)
                    Q = Q[::-1]
            elif uv[-1, 0] < uv[0, 0]:  # open: increasing u
                Q = Q[::-1]
            if u_range is not None:
                for piece in _clip_u(Q, origin, e_u, *u_range, is_loop):
                    polylines.append(piece)
                    closed.append(False)
                continue
            polylines.append(Q)
            closed.append(bool(is_loop))
        prog.advance(1)
    entry = provenance.entry(operation, params, source_mesh=mesh)
    return Section(origin=origin, normal=normal, e_u=e_u, e_v=e_v, polylines=polylines,
                   closed=closed, view_direction=view_direction, parameters=params,
                   provenance=entry)


def _clip_u(Q, origin, e_u, umin, umax, is_loop):
    """Pieces of a polyline with u in [umin, umax] (interpolated at the cut)."""
    if is_loop:
        Q = np.vstack([Q, Q[:1]])
    u = (Q - origin) @ e_u
    inside = (u >= umin) & (u <= umax)
    if inside.all():
        return [Q[:-1]] if is_loop and len(Q) > 2 else [Q]
    pieces, cur = [], []
    for i in range(len(Q)):
        if i > 0 and inside[i] != inside[i - 1]:
            lim = umin if (u[i] < umin or u[i - 1] < umin) else umax
            t = (lim - u[i - 1]) / (u[i] - u[i - 1])
            X = Q[i - 1] + t * (Q[i] - Q[i - 1])
            cur.append(X)
            if not inside[i]:
                pieces.append(np.array(cur))
                cur = []
        if inside[i]:
            cur.append(Q[i])
    if cur:
        pieces.append(np.array(cur))
    pieces = [p for p in pieces if len(p) >= 2]
    if is_loop and len(pieces) > 1 and inside[0] and inside[-1]:
        # the loop's start was inside: join the last piece to the first
        pieces[0] = np.vstack([pieces[-1][:-1], pieces[0]])
        pieces.pop()
    out = []
    for p in pieces:
        keep = np.ones(len(p), bool)
        keep[1:] = np.any(np.diff(p, axis=0) != 0, axis=1)  # drop repeated cut points
        p = p[keep]
        if len(p) < 2:
            continue
        pu = (p - origin) @ e_u
        out.append(p[::-1] if pu[-1] < pu[0] else p)
    return out


def cross_section(mesh: pv.PolyData, *, origin: ArrayLike, normal: ArrayLike,
                  up: ArrayLike | None = None, progress_bar: bool = False,
                  progress: Callable[[float, str], bool | None] | None = None) -> Section:
    """Cut a mesh with a plane into ordered polylines (ALGORITHMS.md §C4).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    origin : (3,) array_like
        A point of the plane, mm.
    normal : (3,) array_like
        Plane normal ν (normalised here).
    up : (3,) array_like, optional
        Direction shown upward in the profile: e_v = up projected on the plane (default +z, or +y
        for a horizontal plane); e_u = e_v × ν, so (e_u, e_v, ν) is right-handed.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    Section
        Polylines in mm (loops counter-clockwise in (u, v), open ones with increasing u), their
        (u, v) profile, length, relief profile and CSV/SVG/DXF exports.

    Raises
    ------
    InvalidParameterError
        Vectors that are not three finite numbers, a zero normal, or ``up`` parallel to it.

    Notes
    -----
    Crossing point on edge (a, b): x = x_a + s_a/(s_a − s_b)·(x_b − x_a), s = ν·(x − o), s = 0
    counted as positive. A sphere of radius R cut at distance s from its centre gives a circle of
    radius √(R² − s²).
    """
    o = _vec(origin, "origin")
    n = _unit(normal, "normal")
    e_u, e_v = _frame(n, up)
    params = {"origin": o.tolist(), "normal": n.tolist(),
              "up": None if up is None else list(map(float, up))}
    return _build(mesh, o, n, e_u, e_v, operation="cross_section", params=params,
                  progress_bar=progress_bar, progress=progress)


@renamed({"view_dir": "view_direction"}, since="0.2")
def section_from_line(mesh: pv.PolyData, p0: ArrayLike, p1: ArrayLike,
                      view_direction: ArrayLike | None = None, *, clip: bool = True,
                      progress_bar: bool = False,
                      progress: Callable[[float, str], bool | None] | None = None) -> Section:
    """Section along a line drawn in a view.

    The plane through p0 and p1 that contains the viewing direction.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    p0, p1 : (3,) array_like
        End points of the line (mm), e.g. picked on the surface.
    view_direction : (3,) array_like
        Viewing direction d (from the eye into the scene); positional or keyword (its old
        keyword ``view_dir`` is deprecated).
    clip : bool
        Keep only the part of the cut between p0 and p1 (0 ≤ u ≤ |p1 − p0|).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    Section
        e_u along p1 − p0, e_v = −d made perpendicular to the line (height toward the viewer),
        ν = e_u × e_v; origin p0. ``relief`` uses the polyline nearest to the viewer.

    Raises
    ------
    InvalidParameterError
        No viewing direction, p0 = p1, or a line parallel to the viewing direction.
    """
    if view_direction is None:
        raise InvalidParameterError(
            "section_from_line needs the viewing direction (view_direction)")
    a, b = _vec(p0, "p0"), _vec(p1, "p1")
    d = _unit(view_direction, "view_direction")
    L = b - a
    ln = np.linalg.norm(L)
    if ln == 0:
        raise InvalidParameterError("p0 and p1 must differ: draw a line, not a point")
    e_u = L / ln
    e_v = -d - (-d @ e_u) * e_u
    if np.linalg.norm(e_v) < 1e-9:
        raise InvalidParameterError(
            "the line is parallel to the viewing direction: draw it across the view")
    e_v /= np.linalg.norm(e_v)
    n = np.cross(e_u, e_v)
    params = {"p0": a.tolist(), "p1": b.tolist(), "view_direction": d.tolist(), "clip": clip}
    return _build(mesh, a, n, e_u, e_v, view_direction=d, u_range=(0.0, ln) if clip else None,
                  operation="section_from_line", params=params, progress_bar=progress_bar,
                  progress=progress)


# =========================================================================== relief
def relief_profile(section: Section, polyline: int | None = None, *, degree: int = 1
                   ) -> ReliefProfile:
    """Deviation of one open profile from its robust base (Part II, Fig. 9c).

    A total-least-squares line is fitted to the profile's (u, v) points (weights = arc length
    per point; IRLS, Huber then Tukey, so the carvings are rejected as outliers); with
    ``degree`` ≥ 2 a polynomial h₀(s) is then fitted robustly in the line's frame (curved faces).

    Parameters
    ----------
    section : Section
        The cut.
    polyline : int, optional
        The polyline (default: :meth:`Section.main_polyline`).
    degree : int
        Degree of the base: 1 a line, 2 or more a polynomial in the line's frame.

    Returns
    -------
    ReliefProfile
        s (mm along the base) and h = (p − c)·n_b − h₀(s), n_b the base normal toward +v.

    Raises
    ------
    InvalidParameterError
        No open profile, a polyline index out of range, ``degree`` below 1 or a profile of
        fewer than 5 points.
    """
    if polyline is None:
        polyline = section.main_polyline()
        if polyline is None:
            raise InvalidParameterError(
                "the section has no open profile: draw the section as a line in a view "
                "(section_from_line) or pass polyline=")
    if not 0 <= polyline < len(section.polylines):
        raise InvalidParameterError(f"polyline index {polyline} out of range")
    if int(degree) < 1:
        raise InvalidParameterError("degree must be >= 1")
    uv = section.uv[polyline]
    if len(uv) < max(5, degree + 3):
        raise InvalidParameterError("profile too short for a relief baseline (need >= 5 points)")
    seg = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    w = np.zeros(len(uv))
    w[:-1] += seg / 2
    w[1:] += seg / 2
    w = np.maximum(w, 1e-12)
    c, n, sigma, wk = _robust_line(uv, w)
    if n[1] < 0:
        n = -n
    t = np.array([n[1], -n[0]])  # along the line, toward +u
    if t[0] < 0:
        t = -t
    s = (uv - c) @ t
    h = (uv - c) @ n
    coeffs = np.zeros(int(degree) + 1)
    if degree >= 2:
        ww = wk.copy()
        for _ in range(20):
            sq = np.sqrt(np.maximum(ww, 0))
            A = np.vander(s, int(degree) + 1)
            coeffs, *_ = np.linalg.lstsq(A * sq[:, None], h * sq, rcond=None)
            r = h - A @ coeffs
            r0 = float(np.median(r))
            coeffs[-1] += r0
            r -= r0
            sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-12)
            z = np.abs(r) / sigma
            ww = w * np.where(z < 4.685, (1 - (z / 4.685) ** 2) ** 2, 0.0)
        h = h - np.vander(s, int(degree) + 1) @ coeffs
    return ReliefProfile(s=s, h=h, polyline=int(polyline), base_point=c, base_direction=t,
                         base_normal=n, degree=int(degree), coeffs=coeffs, sigma=float(sigma))
