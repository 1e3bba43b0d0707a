"""Rotation axis of axially symmetric sherds, drawing position and profile (ALGORITHMS.md §B7).

Every normal line of a surface of revolution meets its axis (Pottmann & Randrup 1998). With the
Plücker coordinates ``(n_i, m_i = p_i x n_i)`` of the normal lines and ``(c, c_bar)`` of the axis,
"meets" reads ``c . m_i + c_bar . n_i = 0``; the least-squares axis is an eigenvector problem
(the linear-complex fit). Fracture facets are not rotational: their normal lines pass by the
axis and are down-weighted by iteratively reweighted least squares. The axis is then refined by
circular sections (Karasik & Smilansky 2008): in the axis frame the points of the inner and of
the outer surface at the same height lie at the same distance from the axis.

Public API: :func:`fit_axis` (an :class:`AxisResult`), :func:`position_sherd` (the mesh in the
standard drawing position: axis = +z, rim up, sherd on the +x side), :func:`sherd_axis` (both at
once, the accessor method), :func:`axis_result` (read a result back from a positioned mesh) and
:func:`write_profile` (SVG at true scale, or CSV; written by
:mod:`stelaevis.documents.sherd_profile`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.errors import IllPosedError, InvalidMeshError, InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.documents.sherd_profile import write_sherd_profile

if TYPE_CHECKING:
    import pyvista as pv

AXIS_KEY = N.AXIS_RESULT   # field data: JSON of the AxisResult (input frame)


@dataclass
class AxisResult:
    """A fitted rotation axis (in the coordinates of the mesh it was fitted on).

    Attributes
    ----------
    point : (3,) array
        Point of the axis closest to the centroid of the sherd, mm.
    direction : (3,) array
        Unit direction, oriented towards the rim (see :func:`fit_axis` ``up``).
    angle_error_estimate : float
        1-sigma angular uncertainty of the direction, degrees (from the refinement's Jacobian;
        from the line-geometry fit when not refined). A lower bound: residuals are correlated.
    offset_error_estimate : float
        1-sigma uncertainty of the axis position perpendicular to it, mm.
    condition : float
        ``lambda_1 / lambda_0`` of the line-geometry fit (large: the direction is well determined;
        near 1: near-spherical piece).
    position_condition : float
        Smallest / largest spread of the normals across the axis (0: flat piece, position free).
    residual_rms : float
        RMS of the radial residuals of the circular sections, mm.
    profile_r, profile_z : (K,) arrays
        Section through the axis (radius, height in the drawing position; NaN separates
        polylines), mm.
    transform : (4, 4) array
        Rigid transform from the input frame to the drawing position.
    used : (N,) bool array, optional
        The vertices treated as rotational surface (not fracture facets).
    initial_point, initial_direction : (3,) arrays, optional
        The line-geometry estimate before the refinement.
    refined : bool
        Whether the circular-section refinement ran.
    """

    point: np.ndarray
    direction: np.ndarray
    angle_error_estimate: float
    offset_error_estimate: float
    condition: float
    position_condition: float
    residual_rms: float
    profile_r: np.ndarray = field(default_factory=lambda: np.zeros(0))
    profile_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))
    used: np.ndarray | None = None
    initial_point: np.ndarray | None = None
    initial_direction: np.ndarray | None = None
    refined: bool = False

    def to_dict(self) -> dict:
        """The result as a plain dict (JSON-ready; field data and sidecars)."""
        d = {
            "point": np.asarray(self.point).tolist(),
            "direction": np.asarray(self.direction).tolist(),
            "angle_error_estimate_deg": float(self.angle_error_estimate),
            "offset_error_estimate_mm": float(self.offset_error_estimate),
            "condition": float(self.condition),
            "position_condition": float(self.position_condition),
            "residual_rms_mm": float(self.residual_rms),
            "transform": np.asarray(self.transform).tolist(),
            "refined": bool(self.refined),
            "profile_r": [None if not np.isfinite(v) else float(v) for v in self.profile_r],
            "profile_z": [None if not np.isfinite(v) else float(v) for v in self.profile_z],
        }
        if self.initial_direction is not None:
            d["initial_point"] = np.asarray(self.initial_point).tolist()
            d["initial_direction"] = np.asarray(self.initial_direction).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> AxisResult:
        """Rebuild a result from :meth:`to_dict` output."""
        def arr(key):
            return np.array([np.nan if v is None else v for v in d.get(key, [])], dtype=float)

        return cls(
            point=np.array(d["point"], float), direction=np.array(d["direction"], float),
            angle_error_estimate=d["angle_error_estimate_deg"],
            offset_error_estimate=d["offset_error_estimate_mm"], condition=d["condition"],
            position_condition=d["position_condition"], residual_rms=d["residual_rms_mm"],
            profile_r=arr("profile_r"), profile_z=arr("profile_z"),
            transform=np.array(d["transform"], float), refined=d.get("refined", False),
            initial_point=np.array(d["initial_point"]) if "initial_point" in d else None,
            initial_direction=(np.array(d["initial_direction"]) if "initial_direction" in d
                               else None),
        )


# ----------------------------------------------------------------------------- kernels
def _unit(v):
    return v / max(np.linalg.norm(v), 1e-300)


def _perp_frame(d):
    h = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    u1 = _unit(np.cross(d, h))
    return u1, np.cross(d, u1)


def line_geometry_axis(P: np.ndarray, N: np.ndarray, w: np.ndarray):
    """Least-squares axis meeting all normal lines (linear complex; Pottmann & Randrup 1998).

    Minimises ``sum_i w_i (c . m_i + c_bar . n_i)^2`` subject to ``|c| = 1``, ``m_i = p_i x n_i``.
    With the 6x6 moment matrix blocks ``M_nn, M_nm, M_mm``, the optimal ``c_bar`` for a given
    ``c`` is ``-M_nn^+ M_nm c``, so ``c`` is the eigenvector of the smallest eigenvalue of the
    Schur complement ``S = M_mm - M_mn M_nn^+ M_nm``. The pitch ``c . c_bar`` is removed and the
    axis point is ``a = c x c_bar``.

    Parameters
    ----------
    P : (N, 3) points (centred and scaled by the caller for conditioning).
    N : (N, 3) unit normals. w : (N,) weights.

    Returns
    -------
    point (3,), direction (3,), eigenvalues of S (ascending, (3,)), per-line residuals (N,),
    and ``(eigenvectors, M_nn^+, M_nm)`` for other candidate directions.
    """
    m = np.cross(P, N)
    ws = w / max(w.sum(), 1e-300)
    Mnn = (N * ws[:, None]).T @ N
    Mnm = (N * ws[:, None]).T @ m
    Mmm = (m * ws[:, None]).T @ m
    Mnn_p = np.linalg.pinv(Mnn, rcond=1e-10)
    S = Mmm - Mnm.T @ Mnn_p @ Mnm
    S = 0.5 * (S + S.T)
    lam, vec = np.linalg.eigh(S)
    c = vec[:, 0]
    cbar = -Mnn_p @ Mnm @ c
    cbar = cbar - (c @ cbar) * c
    a = np.cross(c, cbar)
    res = m @ c + N @ cbar
    return a, c, np.clip(lam, 0, None), res, (vec, Mnn_p, Mnm)


def _point_for(c, aux):
    """Axis point ``c x c_bar`` for direction ``c`` with the optimal, pitch-free ``c_bar``."""
    _, Mnn_p, Mnm = aux
    cbar = -Mnn_p @ Mnm @ c
    cbar = cbar - (c @ cbar) * c
    return np.cross(c, cbar)


def smooth_parts(V: np.ndarray, F: np.ndarray, *, crease_deg: float = 40.0,
                 keep: float = 0.25) -> np.ndarray:
    """Vertices of the large smooth parts of the surface (inner and outer surfaces).

    Faces are grouped across edges whose dihedral angle is below ``crease_deg``; groups with at
    least ``keep`` x the area of the largest are kept (fracture facets are cut off from the
    inner and outer surfaces by sharp creases and are smaller). Vertices that touch a dropped
    group, or two groups (the creases themselves), are left out. Returns a bool mask (N,).
    """
    from scipy import sparse
    from scipy.sparse import csgraph

    n, m = len(V), len(F)
    fn = meshutil.face_normals(V, F)
    fa = meshutil.face_areas(V, F)
    e = meshutil.edges(F)
    key = np.minimum(e[:, 0], e[:, 1]) * np.int64(n) + np.maximum(e[:, 0], e[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    f1, f2 = order[same] // 3, order[same + 1] // 3
    smooth = np.einsum("ij,ij->i", fn[f1], fn[f2]) > np.cos(np.radians(crease_deg))
    G = sparse.coo_matrix((np.ones(int(smooth.sum())), (f1[smooth], f2[smooth])),
                          shape=(m, m))
    ncomp, lab = csgraph.connected_components(G, directed=False)
    area = np.bincount(lab, weights=fa, minlength=ncomp)
    big = area >= keep * area.max()
    fl = lab[:, None].repeat(3, axis=1)
    good_face = big[lab]
    # a vertex is kept when all its faces belong to one kept group
    vmin = np.full(n, np.iinfo(np.int64).max)
    vmax = np.full(n, -1)
    np.minimum.at(vmin, F.ravel(), fl.ravel())
    np.maximum.at(vmax, F.ravel(), fl.ravel())
    bad = np.zeros(n, dtype=bool)
    bad[F[~good_face].ravel()] = True
    return (vmin == vmax) & ~bad & (vmax >= 0)


def _sphere_rms(P: np.ndarray, sides: np.ndarray) -> float:
    """RMS distance to the best pair of concentric spheres (one radius per side).

    Algebraic fit ``|x|^2 = 2 c . x + k_side`` (linear least squares), then geometric residuals
    ``|x - c| - R_side``. Points are centred first.
    """
    P = P - P.mean(axis=0)
    A = np.column_stack([2 * P, sides == 1, sides == 0]).astype(float)
    keep = A[:, 3:].sum(axis=0) > 0
    A = np.column_stack([A[:, :3], A[:, 3:][:, keep]])
    sol, *_ = np.linalg.lstsq(A, (P ** 2).sum(1), rcond=None)
    c = sol[:3]
    ks = np.zeros(2)
    ks[keep] = sol[3:]
    R = np.sqrt(np.maximum(ks + c @ c, 0.0))
    d = np.linalg.norm(P - c, axis=1) - np.where(sides == 1, R[0], R[1])
    return float(np.sqrt(np.mean(d ** 2)))


def _radial_selection(V, Nrm, ok, point, direction):
    """Vertices whose normals are radial about the axis (inner/outer surface) and n . r_hat."""
    q = V - point
    z = q @ direction
    radial = q - z[:, None] * direction
    rho = np.linalg.norm(radial, axis=1)
    rhat = radial / np.maximum(rho, 1e-12)[:, None]
    nr = np.einsum("ij,ij->i", Nrm, rhat)
    return (np.abs(nr) >= 0.5) & ok, nr


def _tukey(r, c=4.685):
    s = 1.4826 * np.median(np.abs(r)) + 1e-12
    u = r / (c * s)
    return np.where(np.abs(u) < 1, (1 - u ** 2) ** 2, 0.0)


def _profile_design(z, sides, knots):
    """Sparse design matrix of a cubic B-spline profile per side (outer / inner)."""
    from scipy import sparse
    from scipy.interpolate import BSpline

    zc = np.clip(z, knots[3] + 1e-9, knots[-4] - 1e-9)
    B = BSpline.design_matrix(zc, knots, 3).tocoo()
    nb = B.shape[1]
    col = B.col + np.where(sides[B.row] == 1, 0, nb)
    return sparse.csr_matrix((B.data, (B.row, col)), shape=(len(z), 2 * nb))


def _section_residuals(params, P, d0, a0, u1, u2, sides, knots):
    """Radial residuals about the candidate axis after the best smooth profile per side.

    For the axis ``d = normalise(d0 + al u1 + be u2)`` through ``a0 + ga u1 + de u2``, the
    distances ``rho_i`` are fitted by a cubic B-spline ``rho_side(z)`` per side by linear least
    squares (variable projection): the residual is smooth in the four parameters, so
    Levenberg-Marquardt converges (hard height bins make the cost piecewise constant).
    """
    al, be, ga, de = params
    d = _unit(d0 + al * u1 + be * u2)
    a = a0 + ga * u1 + de * u2
    q = P - a
    z = q @ d
    rho = np.linalg.norm(q - z[:, None] * d[None, :], axis=1)
    A = _profile_design(z, sides, knots)
    G = (A.T @ A).toarray()
    G[np.diag_indices_from(G)] += 1e-9 * max(np.trace(G) / len(G), 1e-300)
    coef = np.linalg.solve(G, A.T @ rho)
    return rho - A @ coef


def _refine(P, sides, d0, a0, dz):
    """One round of refinement of (a0, d0) by circular sections (Huber loss)."""
    from scipy.optimize import least_squares

    u1, u2 = _perp_frame(d0)
    z = (P - a0) @ d0
    lo, hi = float(z.min()), float(z.max())
    pad = 0.1 * (hi - lo) + dz
    step = max(3.0 * dz, (hi - lo) / 25.0)
    inner = np.arange(lo - pad, hi + pad + step, step)
    knots = np.r_[[inner[0]] * 3, inner, [inner[-1]] * 3]

    def fun(x):
        return _section_residuals(x, P, d0, a0, u1, u2, sides, knots)

    r0 = fun(np.zeros(4))
    f_scale = max(2.5 * 1.4826 * float(np.median(np.abs(r0))), 1e-6)
    sol = least_squares(fun, np.zeros(4), method="trf", loss="huber", f_scale=f_scale,
                        x_scale=[1e-2, 1e-2, 1.0, 1.0], diff_step=1e-7, xtol=1e-12,
                        ftol=1e-12, max_nfev=200)
    al, be, ga, de = sol.x
    d = _unit(d0 + al * u1 + be * u2)
    a = a0 + ga * u1 + de * u2
    r = sol.fun
    r = r[np.abs(r) < 3.0 * f_scale]          # the Huber loss ignores the rest; so do the figures
    dof = max(len(r) - 4 - 2 * (len(knots) - 4), 1)
    s2 = float(r @ r) / dof
    try:
        J = sol.jac[np.abs(sol.fun) < 3.0 * f_scale]
        cov = np.linalg.inv(J.T @ J) * s2
        ang = float(np.degrees(np.sqrt(max(cov[0, 0] + cov[1, 1], 0.0))))
        off = float(np.sqrt(max(cov[2, 2] + cov[3, 3], 0.0)))
    except np.linalg.LinAlgError:
        ang = off = float("inf")
    return a, d, ang, off, float(np.sqrt(np.mean(r ** 2)))


# ----------------------------------------------------------------------------- public API
def fit_axis(
    mesh: pv.PolyData,
    *,
    method: str = "normals",
    refine: bool = True,
    normal_radius: float | None = None,
    up: str | Sequence[float] | None = None,
    min_condition: float = 3.0,
    min_position_condition: float = 2e-3,
    max_angle_error: float = 2.0,
    section_step: float | None = None,
    progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
) -> AxisResult:
    """Rotation axis of an axially symmetric fragment (sherd or vessel).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm with outward normals (inner and outer surfaces, fracture facets,
        holes are fine).
    method : {"normals"}
        Initial estimate from the normal lines (the only method; refinement by sections).
    refine : bool
        Refine by circular sections (4-parameter least squares on the radial residuals of
        height bins, inner and outer surfaces separately).
    normal_radius : float, optional
        Radius (mm) of the best-fit planes used as normals (robust to scan noise); default 3x the
        mean edge length; 0 uses the area-weighted vertex normals.
    up : None, "wider" or (3,) vector
        Orientation of the direction: towards ``up`` (a rough vector in the input frame), or, by
        default ("wider"), towards the rim: away from the base when the surface closes across
        the axis at one end only (a whole vessel: a flask's base, not its wider belly, goes
        down), otherwise towards the end where the outer surface is wider (the rim of open
        forms: bowls, plates, cups; give ``up`` for closed forms).
    min_condition, min_position_condition, max_angle_error : float
        Ill-posedness limits (see Raises); ``max_angle_error`` in degrees.
    section_step : float, optional
        Height of the section bins, mm (default max(2 x mean edge, height / 60)).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    AxisResult
        The axis, its error estimates and the profile.

    Raises
    ------
    IllPosedError
        Instead of a wrong axis: when the normal lines do not single out one axis (a
        near-spherical piece: all normal lines through one point, ``condition = lambda_1 /
        lambda_0 < min_condition``; a flat piece: all normals parallel, the position is free,
        ``position_condition < min_position_condition``); when the refined direction's
        uncertainty exceeds ``max_angle_error``; or when no surface of revolution fits (radial
        residual above 6x the surface roughness measured on the best-fit planes).
    InvalidParameterError
        An unknown method or a bad ``up``.

    Notes
    -----
    Plücker fit (§B7 step 1) with Tukey reweighting of the residuals ``c . m_i + c_bar . n_i``
    (a normal line's distance to the axis times the sine of their angle), 6 iterations; points
    are centred and scaled to unit RMS radius first. Refinement (step 2): minimise
    ``sum_i (rho_i - rho_fit(z_i))^2`` where ``rho_fit`` is a straight line per (height bin, side);
    vertices whose normals are not radial (``|n . r_hat| < 0.5``: rims, fracture facets) are left
    out. Tests: synthetic sherds of 20-30 % of the circumference, random rigid motions, 0.05 mm
    noise: axis within 0.5 degree and 0.5 mm.

    References
    ----------
    Karasik & Smilansky, J. Archaeol. Sci. 35 (2008) 1148-1168. Pottmann & Randrup, "Rotational
    and helical surface approximation for reverse engineering", Computing 60 (1998).
    """
    if method != "normals":
        raise InvalidParameterError(f"method must be 'normals', not {method!r}")
    V, F = meshutil.triangles(mesh)
    if len(V) < 20:
        raise InvalidMeshError(f"mesh has only {len(V)} vertices: too few to fit an axis")
    with Progress(4, "sherd axis", progress_bar=progress_bar, progress=progress) as prog:
        areas = meshutil.vertex_areas(V, F)
        ell = meshutil.mean_edge_length(V, F)
        vn = meshutil.vertex_normals(V, F)
        r = 3.0 * ell if normal_radius is None else float(normal_radius)
        if r > 0:
            from stelaevis._core.neighbours import best_fit_planes

            planes = best_fit_planes(V, r, vn, weights=areas)
            Nrm, centers = planes.normal, planes.center
        else:
            Nrm, centers = vn, V
        ok = np.linalg.norm(Nrm, axis=1) > 0.5
        parts = smooth_parts(V, F)
        if areas[parts].sum() >= 0.3 * areas.sum():
            # best-fit planes within r of a crease or an open edge lean over it: leave them out
            from scipy.spatial import cKDTree

            far = np.ones(len(V), dtype=bool)
            if (~parts).any():
                dist, _ = cKDTree(V[~parts]).query(V, distance_upper_bound=r + ell)
                far &= dist > r + ell
            far &= meshutil.distance_to_boundary(V, F, max_distance=r + ell) > r + ell
            ok &= parts & far if areas[parts & far].sum() >= 0.2 * areas.sum() else parts
        c0 = (V * areas[:, None]).sum(0) / areas.sum()
        scale = float(np.sqrt(np.average(((V - c0) ** 2).sum(1), weights=areas)))
        Pn = (V - c0) / scale
        prog.advance()

        w = areas * ok
        for _ in range(6):
            a, c, lam, res, _ = line_geometry_axis(Pn, Nrm, w)
            w = areas * ok * _tukey(res)
        a, c, lam, res, aux = line_geometry_axis(Pn, Nrm, w)
        condition = float(lam[1] / max(lam[0], 1e-30 * max(lam[2], 1e-300)))
        cp = c
        Pm = np.eye(3) - np.outer(cp, cp)
        Nperp = Nrm @ Pm
        ws = w / max(w.sum(), 1e-300)
        C = (Nperp * ws[:, None]).T @ Nperp
        ev = np.linalg.eigvalsh(C)
        # spread of the unit normals across the axis (ev[0] ~ 0 along c; sum of weights = 1)
        position_condition = float(ev[1])
        if not np.isfinite(condition) or condition < min_condition:
            raise IllPosedError(
                f"the normal lines do not single out one axis (condition {condition:.3g} < "
                f"{min_condition:g}): the piece is near-spherical or too small/noisy; no "
                "reliable rotation axis (place it by hand, or use a larger fragment)")
        if position_condition < min_position_condition:
            raise IllPosedError(
                f"the normals are nearly parallel (spread {position_condition:.3g} < "
                f"{min_position_condition:g}): the piece is flat, so the axis position is not "
                "determined (place it by hand, or use a fragment with visible curvature)")
        point0 = c0 + scale * a
        dir0 = _unit(c)
        prog.advance()

        # candidates: the best direction, and the second one when the gap is small (a short
        # band's normal lines nearly lie in one plane, which every line of that plane meets)
        cands = [(point0, dir0)]
        if condition < 100.0:
            c1 = aux[0][:, 1]
            cands.append((c0 + scale * _point_for(c1, aux), _unit(c1)))
        best = None
        fits = []
        for p_start, d_start in cands:
            used, nr = _radial_selection(V, Nrm, ok, p_start, d_start)
            fit = (p_start, d_start, float(np.degrees(np.sqrt(lam[0] / max(lam[1], 1e-300)))),
                   float("nan"), float("inf"), used, False)
            # rounds: the point selection, sides and height range follow the refined axis
            pc, dc = p_start, d_start
            for _ in range(5) if refine else ():
                used, nr = _radial_selection(V, Nrm, ok, pc, dc)
                if used.sum() < 50:
                    break
                sel = np.flatnonzero(used)
                if len(sel) > 60_000:
                    sel = np.random.default_rng(0).choice(sel, 60_000, replace=False)
                z = (V[sel] - pc) @ dc
                dz = float(section_step) if section_step else max(2.0 * ell, np.ptp(z) / 60.0)
                sides = (nr[sel] > 0).astype(np.int64)
                a_r, d_r, ang_e, off_e, rms_r = _refine(V[sel] - c0, sides, dc, pc - c0, dz)
                if np.degrees(np.arccos(min(abs(d_r @ d_start), 1.0))) >= 20.0:
                    break               # ran away from a well-posed start: keep the last one
                moved = np.degrees(np.arccos(min(abs(d_r @ dc), 1.0)))
                pc, dc = a_r + c0, d_r
                fit = (pc, dc, ang_e, off_e, rms_r, used, True)
                if moved < 0.01:
                    break
            fits.append(fit)
            if best is None or fit[4] < best[4]:
                best = fit
        point, direction, ang_err, off_err, rms, used, refined = best
        if len(fits) == 2 and all(f[6] for f in fits):
            worst = max(fits[0][4], fits[1][4])
            apart = abs(float(fits[0][1] @ fits[1][1])) < np.cos(np.radians(5.0))
            if apart and worst < 1.15 * rms:
                raise IllPosedError(
                    "two axes far apart fit this piece equally well (radial residuals "
                    f"{fits[0][4]:.3g} and {fits[1][4]:.3g} mm): it is near-spherical, so its "
                    "rotation axis is not determined; place it by hand")
        if used.sum() >= 20:
            q = V[used] - point
            zz = q @ direction
            rr = q - zz[:, None] * direction
            sides_u = (np.einsum("ij,ij->i", Nrm[used], rr) > 0).astype(np.int64)
            rms_sph = _sphere_rms(V[used], sides_u)
            if not np.isfinite(rms) or rms_sph < 1.3 * rms:
                raise IllPosedError(
                    f"the piece is near-spherical (concentric spheres fit it to {rms_sph:.3g} mm, "
                    "as well as any surface of revolution): every axis through the centre fits, "
                    "so the rotation axis is not determined; place it by hand")
        if refined:
            rough = float(np.sqrt(np.average(
                np.einsum("ij,ij->i", V - centers, Nrm)[ok] ** 2, weights=areas[ok])))
            if ang_err > max_angle_error:
                raise IllPosedError(
                    f"the axis direction is not determined (uncertainty {ang_err:.2g} degrees > "
                    f"{max_angle_error:g}): the piece is near-spherical or too small; place it "
                    "by hand, or use a larger fragment")
            if r > 0 and rms > max(6.0 * rough, 0.05 * ell):
                raise IllPosedError(
                    f"no surface of revolution fits this piece (radial residual {rms:.3g} mm, "
                    f"surface roughness {rough:.3g} mm): it is not axially symmetric, or too "
                    "flat/narrow to show its axis; place it by hand")
        prog.advance()

        # orientation and the point closest to the centroid
        q = V - point
        z = q @ direction
        radial = q - z[:, None] * direction
        rho = np.linalg.norm(radial, axis=1)
        if up is not None and not isinstance(up, str):
            upv = np.asarray(up, dtype=float)
            if upv @ direction < 0:
                direction = -direction
        elif up in (None, "wider"):
            base = _closed_end(z, rho)
            if base is not None:
                # a whole vessel: its base closes across the axis, its mouth does not (a
                # flask or a jar is wider at the belly than at the rim): the rim goes up
                if base > 0:
                    direction = -direction
            else:
                outer = used & (np.einsum("ij,ij->i", Nrm, radial) > 0)
                sel = outer if outer.sum() >= 10 else np.ones(len(V), bool)
                zs, rs = z[sel], rho[sel]
                lo, hi = np.quantile(zs, [0.15, 0.85])
                if rs[zs <= lo].mean() > rs[zs >= hi].mean():
                    direction = -direction
        else:
            raise InvalidParameterError(f"up must be None, 'wider' or a vector, not {up!r}")
        zc = (c0 - point) @ direction
        point = point + zc * direction
        result = AxisResult(
            point=point, direction=direction, angle_error_estimate=ang_err,
            offset_error_estimate=off_err, condition=condition,
            position_condition=position_condition, residual_rms=rms, used=used,
            initial_point=point0, initial_direction=dir0, refined=refined,
        )
        result.transform = _drawing_transform(V, result)
        result.profile_r, result.profile_z = _profile(mesh, result.transform)
        prog.advance()
    return result


def _closed_end(z, rho, band: float = 0.04, near: float = 0.15, count: int = 3) -> int | None:
    """The end of the axis where the surface closes across it (a vessel's base), if only one.

    An end is closed when at least ``count`` vertices within ``band`` x the height of it lie
    within ``near`` x the largest radius of the axis. Returns -1 (the low end, z small), +1
    (the high end) or None (neither, e.g. a wall sherd, or both: a closed form).
    """
    if len(z) == 0:
        return None
    h = float(z.max() - z.min())
    lim = near * float(rho.max())
    closed = [int(np.count_nonzero(rho[sel] < lim)) >= count
              for sel in (z <= z.min() + band * h, z >= z.max() - band * h)]
    if closed[0] == closed[1]:
        return None
    return 1 if closed[1] else -1


def _drawing_transform(V, res: AxisResult) -> np.ndarray:
    """Rigid transform: axis -> +z through the origin, sherd centroid at azimuth 0, min z = 0."""
    d = _unit(res.direction)
    ez = np.array([0.0, 0, 1])
    v = np.cross(d, ez)
    s, cth = np.linalg.norm(v), float(d @ ez)
    if s < 1e-12:
        R = np.eye(3) if cth > 0 else np.diag([1.0, -1, -1])
    else:
        K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R = np.eye(3) + K + K @ K * ((1 - cth) / s ** 2)
    Q = (V - res.point) @ R.T
    cen = Q.mean(axis=0)
    phi = np.arctan2(cen[1], cen[0])
    cz, sz = np.cos(-phi), np.sin(-phi)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    R2 = Rz @ R
    t = -R2 @ res.point
    zmin = ((V @ R2.T) + t)[:, 2].min()
    t = t - np.array([0, 0, zmin])
    T = np.eye(4)
    T[:3, :3] = R2
    T[:3, 3] = t
    return T


def _profile(mesh, T):
    """Section of the positioned mesh by the half-plane y = 0, x > 0: (r, z) polylines."""
    import pyvista as pv

    m = pv.PolyData(np.asarray(mesh.points, float), mesh.faces).transform(T, inplace=False)
    try:
        sl = m.slice(normal=(0, 1, 0), origin=(0, 0, 0)).strip(join=True)
    except Exception:  # noqa: BLE001 - an empty cut has no lines
        return np.zeros(0), np.zeros(0)
    if sl.n_points == 0 or sl.n_lines == 0:
        return np.zeros(0), np.zeros(0)
    pts = np.asarray(sl.points)
    lines = np.asarray(sl.lines)
    rs, zs = [], []
    i = 0
    while i < len(lines):
        k = lines[i]
        ids = lines[i + 1:i + 1 + k]
        i += k + 1
        p = pts[ids]
        if (p[:, 0] <= 0).all():
            continue
        if rs:
            rs.append([np.nan])
            zs.append([np.nan])
        rs.append(np.hypot(p[:, 0], p[:, 1]))
        zs.append(p[:, 2])
    if not rs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(rs), np.concatenate(zs)


def position_sherd(mesh: pv.PolyData, axis: AxisResult) -> pv.PolyData:
    """The mesh in the standard drawing position of ``axis``: axis = +z, rim up, sherd at +x.

    Parameters
    ----------
    mesh : pyvista.PolyData
        The sherd, in the frame ``axis`` was fitted in.
    axis : AxisResult
        Its axis (:func:`fit_axis`).

    Returns
    -------
    pyvista.PolyData
        A new mesh (vectors such as normals rotated too) with field data ``axis_point``
        (0, 0, 0) and ``axis_direction`` (0, 0, 1) in its own frame, ``axis_transform`` (4x4, input
        to output), ``axis_source_point`` / ``axis_source_direction`` (the axis in the input frame)
        and ``axis_result`` (JSON of the whole result; :func:`axis_result` reads it back).
    """
    from stelaevis._core import provenance
    T = np.asarray(axis.transform, float)
    out = mesh.transform(T, inplace=False)
    out.field_data[N.AXIS_POINT] = np.zeros(3)
    out.field_data[N.AXIS_DIRECTION] = np.array([0.0, 0, 1])
    out.field_data[N.AXIS_TRANSFORM] = T.ravel()
    out.field_data[N.AXIS_SOURCE_POINT] = np.asarray(axis.point, float)
    out.field_data[N.AXIS_SOURCE_DIRECTION] = np.asarray(axis.direction, float)
    N.write_json(out, AXIS_KEY, axis.to_dict())
    provenance.stamp(out, "position_sherd", {"transform": T.tolist()}, source_mesh=mesh)
    return out


def sherd_axis(
    mesh: pv.PolyData,
    *,
    method: str = "normals",
    refine: bool = True,
    normal_radius: float | None = None,
    up: str | Sequence[float] | None = None,
    progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
) -> pv.PolyData:
    """Fit the rotation axis and return the sherd in the standard drawing position.

    The fitted axis, its error estimates and the profile are in the field data; read them with
    :func:`axis_result`.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm with outward normals.
    method : {"normals"}
        Initial estimate from the normal lines.
    refine : bool
        Refine by circular sections.
    normal_radius : float, optional
        Radius of the best-fit planes used as normals, mm (see :func:`fit_axis`).
    up : None, "wider" or (3,) vector
        Orientation of the direction (see :func:`fit_axis`).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    pyvista.PolyData
        :func:`position_sherd` of the result.

    Raises
    ------
    IllPosedError
        Flat or near-spherical pieces (see :func:`fit_axis`).
    """
    res = fit_axis(mesh, method=method, refine=refine, normal_radius=normal_radius, up=up,
                   progress_bar=progress_bar, progress=progress)
    out = position_sherd(mesh, res)
    from stelaevis._core import provenance
    provenance.stamp(out, "sherd_axis", {"method": method, "refine": refine,
                                         "normal_radius": normal_radius,
                                         "up": None if up is None else np.asarray(up).tolist()},
                     source_mesh=mesh)
    return out


def axis_result(mesh: pv.PolyData) -> AxisResult:
    """The :class:`AxisResult` recorded on a mesh positioned by :func:`sherd_axis`.

    Parameters
    ----------
    mesh : pyvista.PolyData
        A mesh positioned by :func:`sherd_axis` (or :func:`position_sherd`).

    Returns
    -------
    AxisResult
        The fitted axis, in the input frame.

    Raises
    ------
    InvalidParameterError
        The mesh has no fitted axis.
    """
    data = N.read_json(mesh, AXIS_KEY)
    if data is None:
        raise InvalidParameterError("mesh has no fitted axis: run sherd_axis(mesh) first")
    return AxisResult.from_dict(data)


def _polylines(res: AxisResult):
    r, z = np.asarray(res.profile_r, float), np.asarray(res.profile_z, float)
    cut = np.flatnonzero(~np.isfinite(r))
    out = []
    start = 0
    for c in list(cut) + [len(r)]:
        if c - start >= 2:
            out.append(np.stack([r[start:c], z[start:c]], axis=1))
        start = c + 1
    return out


def write_profile(result_or_mesh: AxisResult | pv.PolyData, path: str | os.PathLike, *,
                  margin: float = 5.0, overwrite: bool = False) -> str:
    """Write the profile (radius against height) as SVG at true scale (1 user unit = 1 mm) or CSV.

    The SVG shows the section polylines on the right of the dash-dotted axis (drawing
    convention), with ``width``/``height`` in mm so that it prints at 1:1. The CSV has columns
    ``polyline, r_mm, z_mm``. Written by :func:`stelaevis.documents.write_sherd_profile`; an
    existing file only with ``overwrite``.

    Parameters
    ----------
    result_or_mesh : AxisResult or pyvista.PolyData
        The axis, or a mesh positioned by :func:`sherd_axis`.
    path : str or os.PathLike
        ``.svg`` or ``.csv``.
    margin : float
        SVG paper margin, mm.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Another extension, or a mesh without a fitted axis.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    res = result_or_mesh if isinstance(result_or_mesh, AxisResult) else axis_result(
        result_or_mesh)
    return write_sherd_profile(_polylines(res), path, margin=margin, overwrite=overwrite)
