"""Line drawings on surfaces: relief edges, demarcating curves, ridges and valleys (§B2, §B3).

Each kind is the zero set of a per-vertex scalar along a per-vertex tangent direction, extracted
face by face (the three vertex directions must agree within 45°), placed on the mesh edges by
linear interpolation, chained into polylines (``vtkStripper``), filtered by a strength threshold
with hysteresis and by length:

=============== =========================================== ================================
kind            zero set of                                  strength
=============== =========================================== ================================
``relief``      κ_R(v_p) = v_pᵀ (II − II_B) v_p              |C(v_p, v_p, v_p)|
``demarcating`` κ(v_p) = v_pᵀ II v_p (base kept)             |C(v_p, v_p, v_p)|
``ridges``      ∂k1/∂dir1 = C(d1, d1, d1), k1 > |k2|, max    k1
``valleys``     ∂k2/∂dir2 = C(d2, d2, d2), k2 < −|k1|, min   −k2
=============== =========================================== ================================

v_p is the prominent direction (:mod:`stelaevis.dor.curvatures`),
oriented so that C(v_p,v_p,v_p) ≥ 0:
along it the normal curvature increases, so a true relief-edge crossing also has the interpolated
κ_R increasing along v_p (faces where it decreases are noise and are dropped).

The drawings are exported as 3-D polylines (:func:`write_lines`: VTP, OBJ ``l`` records) and as a
true-scale orthographic SVG (:func:`lines_to_svg`: the view is chosen here, the files are written
by :mod:`stelaevis.documents.line_drawing`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names as N
from stelaevis._core.deprecation import renamed
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.documents import line_drawing
from stelaevis.documents.line_drawing import line_cells as _line_cells  # noqa: F401 (old name)
from stelaevis.documents.line_drawing import write_lines  # noqa: F401 (public here)
from stelaevis.dor import _jet
from stelaevis.dor.curvatures import (
    BASE_FACTOR,
    _advance,
    _check_support,
    _positive,
    _prepare,
    curvature_field,
    principal,
    prominent,
)

if TYPE_CHECKING:
    import pyvista as pv

KINDS = ("relief", "ridges", "valleys", "demarcating")
#: default fit radius in typical vertex spacings h (:func:`typical_spacing`): r = 3 h, the
#: tensor default of :func:`stelaevis.dor.curvatures`. h is the median over the vertices of the mean
#: edge length around each one, not the mean edge length ℓ̄: a decimated or photogrammetric mesh
#: keeps small triangles where the carving is and large ones on the smooth parts, which inflate
#: ℓ̄ (birdbath SfM scan: ℓ̄ = 3.46 mm, h = 2.89 mm); on a regular grid h ≈ ℓ̄. Measured on the
#: sample stela (recall/precision of the carving borders within 1 mm, docs/curvature.md): r = 3 h
#: 0.67/0.89, 5 ℓ̄ (the previous default) with chains ≥ 4 r 0.43/0.78
RADIUS_EDGES = 3.0
#: automatic threshold: T = max(THRESH_MEDIAN · median strength of the fitted vertices,
#: THRESH_ABS / r²)
THRESH_MEDIAN = 4.0
THRESH_ABS = 6e-3
#: default minimum chain length in fit radii: noise gives zero-crossing loops of about the
#: size of the fit ball; 4 r (the previous default, 69 mm on the birdbath) dropped every bird
#: outline and all the stela's cup pits
MIN_LENGTH_RADII = 1.0
#: chains shorter than SHORT_RADII · r need a peak of up to 2 T (:func:`filter_segments`)
SHORT_RADII = 2.0
COS45 = np.cos(np.pi / 4)
SURFACE_NORMAL = N.SURFACE_NORMAL


# --------------------------------------------------------------------------------------------
# numpy kernels
# --------------------------------------------------------------------------------------------

def typical_spacing(V: np.ndarray, F: np.ndarray) -> float:
    """Median over the vertices of the mean length of the edges of their faces (mm).

    h = median_i mean_{f ∋ i} (|e_f,0| + |e_f,1| + |e_f,2|)/3. Unlike the mean edge length ℓ̄
    it follows the spacing where most vertices are: a decimated or SfM mesh has small triangles
    on the detail and large ones on smooth parts (which inflate ℓ̄). Vertices of no face are
    ignored.
    """
    if len(F) == 0:
        return 0.0
    fe = np.empty(len(F))
    for i in range(0, len(F), 1 << 18):
        T = V[F[i:i + (1 << 18)]]
        fe[i:i + (1 << 18)] = np.linalg.norm(T[:, [1, 2, 0]] - T, axis=2).mean(axis=1)
    count = np.bincount(F.ravel(), minlength=len(V))
    total = np.bincount(F.ravel(), weights=np.repeat(fe, 3), minlength=len(V))
    used = count > 0
    return float(np.median(total[used] / count[used]))


def zero_crossings(V: np.ndarray, F: np.ndarray, value: np.ndarray, direction: np.ndarray,
                   strength: np.ndarray, *, odd: bool, slope_sign: int,
                   normals: np.ndarray | None = None):
    """Segments of the zero set of ``value`` on the faces where the vertex line directions agree.

    Parameters
    ----------
    V, F : mesh arrays.
    value : (N,) scalar whose zero set is wanted.
    direction : (N, 3) unit tangent directions the scalar is measured along.
    strength : (N,) per-vertex strength (interpolated to the crossing points).
    odd : bool
        True if ``value`` changes sign with ``direction`` (a derivative along it): directions are
        sign-aligned to the face's first vertex and the values flipped with them. False: the
        directions carry a meaningful orientation and must agree as vectors.
    slope_sign : {+1, −1, 0}
        Keep a face's segment only if the face gradient of ``value`` along the mean direction has
        this sign (0 keeps all).
    normals : (N, 3), optional
        Vertex normals, interpolated to the crossing points.

    Returns
    -------
    points (P, 3), point strength (P,), point normals (P, 3) or None, segments (S, 2) indices
    into points. A crossing point is shared by the two faces of its mesh edge.
    """
    i0, i1, i2 = F[:, 0], F[:, 1], F[:, 2]
    g0, g1, g2 = direction[i0], direction[i1], direction[i2]
    d01 = (g0 * g1).sum(1)
    d02 = (g0 * g2).sum(1)
    d12 = (g1 * g2).sum(1)
    f = np.stack([value[i0], value[i1], value[i2]], 1)
    if odd:
        ok = (np.abs(d01) > COS45) & (np.abs(d02) > COS45) & (np.abs(d12) > COS45)
        s1 = np.where(d01 < 0, -1.0, 1.0)
        s2 = np.where(d02 < 0, -1.0, 1.0)
        f[:, 1] *= s1
        f[:, 2] *= s2
        gm = g0 + s1[:, None] * g1 + s2[:, None] * g2
    else:
        ok = (d01 > COS45) & (d02 > COS45) & (d12 > COS45)
        gm = g0 + g1 + g2
    pos = f >= 0
    cross = np.stack([pos[:, 0] != pos[:, 1], pos[:, 1] != pos[:, 2], pos[:, 2] != pos[:, 0]], 1)
    ok &= cross.sum(1) == 2
    if slope_sign != 0:
        # gradient of the linear interpolant on the face: grad = Σ f_k ∇λ_k
        P0, P1, P2 = V[i0], V[i1], V[i2]
        e1, e2 = P1 - P0, P2 - P0
        nrm = np.cross(e1, e2)
        a2 = (nrm * nrm).sum(1)
        a2 = np.where(a2 > 0, a2, 1.0)
        gl1 = np.cross(e2, nrm) / a2[:, None]
        gl2 = np.cross(nrm, e1) / a2[:, None]
        grad = (f[:, 1] - f[:, 0])[:, None] * gl1 + (f[:, 2] - f[:, 0])[:, None] * gl2
        ok &= slope_sign * (grad * gm).sum(1) > 0
    faces = np.flatnonzero(ok)
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros(0), None, np.zeros((0, 2), dtype=np.int64)
    fc = F[faces]
    ff = f[faces]
    cr = cross[faces]
    # the two crossing edges of each face, as (local a, local b)
    loc = np.array([[0, 1], [1, 2], [2, 0]])
    which = np.argsort(~cr, axis=1, kind="stable")[:, :2]            # indices of True edges
    ea = loc[which][..., 0]
    eb = loc[which][..., 1]
    rows = np.arange(len(faces))[:, None]
    va, vb = fc[rows, ea], fc[rows, eb]                                # (S, 2) vertex ids
    fa, fb = ff[rows, ea], ff[rows, eb]
    t = fa / np.where(fa - fb == 0, 1.0, fa - fb)
    # one point per undirected mesh edge; store t from the smaller vertex id (value sign-aligned
    # per face, but the zero's position on the edge is the same from both faces)
    lo = np.minimum(va, vb)
    hi = np.maximum(va, vb)
    t_lo = np.where(va == lo, t, 1.0 - t)
    key = lo.astype(np.int64) * (len(V) + 1) + hi
    uniq, first, inv = np.unique(key.ravel(), return_index=True, return_inverse=True)
    lo_u, hi_u, t_u = lo.ravel()[first], hi.ravel()[first], np.clip(t_lo.ravel()[first], 0, 1)
    pts = (1 - t_u)[:, None] * V[lo_u] + t_u[:, None] * V[hi_u]
    ps = (1 - t_u) * strength[lo_u] + t_u * strength[hi_u]
    pn = None
    if normals is not None:
        pn = (1 - t_u)[:, None] * normals[lo_u] + t_u[:, None] * normals[hi_u]
        pn /= np.maximum(np.linalg.norm(pn, axis=1, keepdims=True), 1e-300)
    segs = inv.reshape(-1, 2).astype(np.int64)
    return pts, ps, pn, segs


def filter_segments(points: np.ndarray, strength: np.ndarray, segs: np.ndarray, *,
                    low: float, high: float, min_length: float,
                    short: float | None = None) -> np.ndarray:
    """Hysteresis and length filter; returns the kept rows of ``segs``.

    Segments of strength ≥ ``low`` are chained (connected components); a chain of length L is
    kept when L ≥ ``min_length`` (mm) and its peak strength reaches ``high`` — or, with
    ``short`` = ℓ_s (mm), high · max(1, 2 − L/ℓ_s): a chain shorter than ℓ_s must be up to twice
    as strong. Noise makes short chains just over the threshold (zero-crossing loops of about
    the fit ball's size, peaks 1.0-1.2 T measured on a noisy cylinder) while a short carving
    such as a cup pit is a clear peak (median 3 T on the sample stela).
    """
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    if len(segs) == 0:
        return np.zeros(0, dtype=np.int64)
    ss = 0.5 * (strength[segs[:, 0]] + strength[segs[:, 1]])
    keep = np.flatnonzero(ss >= low)
    if len(keep) == 0:
        return keep
    s = segs[keep]
    n = len(points)
    G = sparse.coo_matrix((np.ones(len(s)), (s[:, 0], s[:, 1])), shape=(n, n))
    _, lab = connected_components(G, directed=False)
    comp = lab[s[:, 0]]
    L = np.linalg.norm(points[s[:, 0]] - points[s[:, 1]], axis=1)
    nc = int(lab.max()) + 1
    length = np.bincount(comp, weights=L, minlength=nc)
    peak = np.zeros(nc)
    np.maximum.at(peak, comp, ss[keep])
    need = high if not short else high * np.maximum(1.0, 2.0 - length / short)
    good = (length >= min_length) & (peak >= need)
    return keep[good[comp]]


def _polylines(points, strength, normals, segs):
    """Chain 2-point segments into polylines (vtkStripper through PyVista)."""
    import pyvista as pv

    if len(segs) == 0:
        out = pv.PolyData()
        out.points = np.zeros((0, 3))
        out.point_data[N.EDGE_STRENGTH] = np.zeros(0)
        return out
    used = np.zeros(len(points), dtype=bool)
    used[segs.ravel()] = True
    new = np.cumsum(used) - 1
    s = new[segs]
    cells = np.hstack([np.full((len(s), 1), 2), s]).ravel()
    pd = pv.PolyData(points[used], lines=cells)
    pd.point_data[N.EDGE_STRENGTH] = strength[used]
    if normals is not None:
        pd.point_data[SURFACE_NORMAL] = normals[used]
    out = pd.strip(join=True, max_length=1 << 30)
    return out


# --------------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------------

def _prominent_lines(field, base, prog):
    """Relief (base removed) and demarcating (base kept) lines: zero set of κ(v_p) along v_p."""
    prominent(field, base, prog=prog)
    return (field.prominent_dir, field.kappa_p, field.strength, False, +1,
            THRESH_ABS / field.radius ** 2)


def _ridge_lines(field, base, prog):
    """Ridges: zero set of ∂k1/∂dir1 = C(d1, d1, d1) where k1 > |k2| (a maximum)."""
    jet = field.jet
    k1, k2, d1, d2, phi = principal(jet)
    strength = np.where((k1 > 0) & (k1 > np.abs(k2)), k1, 0.0)
    return d1, _jet.cubic_form(jet.C, phi), strength, True, -1, 0.02 / field.radius


def _valley_lines(field, base, prog):
    """Valleys: zero set of ∂k2/∂dir2 = C(d2, d2, d2) where k2 < −|k1| (a minimum)."""
    jet = field.jet
    k1, k2, d1, d2, phi = principal(jet)
    strength = np.where((k2 < 0) & (-k2 > np.abs(k1)), -k2, 0.0)
    return d2, _jet.cubic_form(jet.C, phi + 0.5 * np.pi), strength, True, +1, 0.02 / field.radius


#: per kind: ``f(field, base_scale, prog) -> (direction, value, strength, odd, slope, floor)``,
#: the per-vertex direction and scalar whose zero set is drawn, the strength thresholded, whether
#: the scalar is odd in the direction (principal directions have no sign), the sign of the
#: wanted slope along the direction and the floor of the automatic threshold
_LINE_FIELDS = {"relief": _prominent_lines, "demarcating": _prominent_lines,
                "ridges": _ridge_lines, "valleys": _valley_lines}


@renamed({"base_radius": "base_scale"}, since="0.2")
def relief_edges(mesh: pv.PolyData, *, radius: float | None = None,
                 base_scale: float | None = None, threshold: float | None = None,
                 hysteresis: tuple[float, float] = (0.5, 1.0), min_length: float | None = None,
                 kind: str = "relief", method: str = "cubic", progress_bar: bool = False,
                 progress: Callable[[float, str], bool | None] | None = None) -> pv.PolyData:
    """Relief edges (or demarcating curves, ridges, valleys) as polylines on the surface.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh in mm, outward faces.
    radius : float, optional
        Scale of the cubic fit (mm), default 3 typical vertex spacings (:func:`typical_spacing`,
        the median spacing; the mean edge length ℓ̄ of a decimated scan is inflated by its large
        smooth triangles), at least 2.5 ℓ̄.
    base_scale : float, optional
        Scale of the base surface removed for ``kind="relief"`` (mm), default 10 × radius; set it
        above the half-width of the widest carving.
    threshold : float, optional
        Strength threshold T (1/mm² for relief/demarcating, 1/mm for ridges/valleys). Default
        ``max(4 × median strength of the fitted vertices, 6e-3 / r²)``: four times the scan's
        typical strength (its noise floor on a mostly smooth stone; vertices without a fit, at
        strength 0, do not count), and never below a cubic term that bends the cross-section by
        0.1 % of the fit radius (so a noise-free smooth surface has no lines).
        For ridges/valleys the absolute floor is 0.02 / r (curvature radius below 50 r).
    hysteresis : (low, high)
        Fractions of T: segments of strength ≥ low·T are kept when their chain reaches high·T;
        a chain of length L < 2 r must reach high·T·(2 − L/2r) (noise makes short chains just
        over T, see :func:`filter_segments`).
    min_length : float, optional
        Chains shorter than this (mm) are dropped; default 1 × radius.
    kind : {"relief", "ridges", "valleys", "demarcating"}
    method : {"cubic", "rusinkiewicz"}
        Estimator of II and C (see :func:`stelaevis.dor.curvatures`).
    progress_bar, progress
        tqdm bar / cancel-able callback.

    Returns
    -------
    pyvista.PolyData
        Polylines (LINES cells) with point arrays ``strength`` and ``surface_normal`` (unit,
        interpolated vertex normal, used to cull the back side in :func:`lines_to_svg`); field
        data ``threshold`` (T used) and ``kind``.

    Raises
    ------
    InvalidParameterError
        An unknown kind or method, hysteresis fractions out of order, a negative threshold or
        length, or a base scale not above the fit radius.

    Notes
    -----
    A relief-edge point satisfies κ_R(v_p) = 0 with |C(v_p, v_p, v_p)| > T (Kolomenkin, Shimshoni
    & Tal, CVPR 2009; ALGORITHMS.md §B3); demarcating curves use II instead of II_R (§B2).
    """
    from stelaevis._core.provenance import stamp

    if kind not in KINDS:
        raise InvalidParameterError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    try:
        low, high = (float(h) for h in hysteresis)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"hysteresis must be two fractions (low, high), got {hysteresis!r}") from None
    if not (0 < low <= high):
        raise InvalidParameterError(f"hysteresis needs 0 < low <= high, got {hysteresis!r}")
    threshold = _positive("threshold", threshold)
    min_length = None if min_length is None else float(min_length)
    if min_length is not None and min_length < 0:
        raise InvalidParameterError(f"min_length must be >= 0 mm, got {min_length}")
    if method not in ("cubic", "rusinkiewicz"):
        raise InvalidParameterError(f"method must be 'cubic' or 'rusinkiewicz', got {method!r}")
    auto_radius = radius is None
    V, F, radius, ell = _prepare(mesh, radius,
                                 cubic="rusinkiewicz" if method == "rusinkiewicz" else True,
                                 default_edges=RADIUS_EDGES)
    if auto_radius:
        # 3 typical spacings, never below the fit's minimum of 2.5 mean edge lengths
        radius = max(RADIUS_EDGES * typical_spacing(V, F), 2.5 * ell)
    base = None
    if kind == "relief":
        base = _positive("base_scale", base_scale)
        base = BASE_FACTOR * radius if base is None else base
        if base <= radius:
            raise InvalidParameterError(
                f"base_scale ({base:g} mm) must exceed radius ({radius:g} mm)")
    with Progress(100, f"{kind} lines", progress_bar=progress_bar, progress=progress) as prog:
        field = curvature_field(V, F, radius=radius, cubic=True, prog=prog, span=0.8,
                                method=method, ell=ell)
        _check_support(field.jet, radius)
        jet = field.jet
        direction, value, strength, odd, slope, floor = _LINE_FIELDS[kind](field, base, prog)
        _advance(prog, 10)
        T = threshold
        if T is None:
            # the noise floor of the vertices that have a fit (an SfM mesh's large smooth
            # triangles leave some without neighbours, at strength 0)
            fitted = ~jet.degenerate & np.isfinite(strength)
            T = max(THRESH_MEDIAN * float(np.median(strength[fitted] if fitted.any()
                                                     else strength)), floor)
        pts, ps, pn, segs = zero_crossings(V, F, value, direction, strength, odd=odd,
                                           slope_sign=slope, normals=jet.n)
        ml = MIN_LENGTH_RADII * radius if min_length is None else min_length
        keep = filter_segments(pts, ps, segs, low=low * T, high=high * T, min_length=ml,
                               short=SHORT_RADII * radius)
        out = _polylines(pts, ps, pn, segs[keep])
        _advance(prog, 100 - prog.done)
    out.field_data[N.LINES_THRESHOLD] = [float(T)]
    out.field_data[N.LINES_KIND] = np.array([kind])
    return stamp(out, "relief_edges", {"kind": kind, "method": method, "radius": radius,
                                       "base_scale": base,
                                       "threshold": T, "threshold_auto": threshold is None,
                                       "hysteresis": [low, high], "min_length": ml},
                 source_mesh=mesh)


# --------------------------------------------------------------------------------------------
# export
# --------------------------------------------------------------------------------------------

def _frame_from_lines(P, normals):
    """Principal frame (e1 up, e2, e3 toward the mean surface normal) of the line points."""
    c = P.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((P - c).T) if len(P) > 2 else np.eye(3))
    e1, e3 = evecs[:, 2], evecs[:, 0]
    if abs(e1[2]) > 0.5 and e1[2] < 0:
        e1 = -e1
    if normals is not None and len(normals) and normals.mean(axis=0) @ e3 < 0:
        e3 = -e3
    return np.stack([e1, np.cross(e3, e1), e3])


def view_basis(view, *, up=None, frame=None, lines=None, mesh=None):
    """Image right, image up and viewing direction for a named side or a viewing direction.

    Named sides follow :func:`stelaevis.measure.view_axes` in the principal frame of ``mesh``
    (if given, so drawings overlay the rasters of :func:`stelaevis.project`; for an open scan
    the mean normal fixes the front), else of the line points (e3 toward the mean surface
    normal, so "front" looks at the carved face).
    A 3-vector is the viewing direction (the camera looks along it).
    """
    from stelaevis.measure import projection
    if frame is None:
        if mesh is not None:
            from stelaevis._core.meshutil import face_normals, triangles

            V, F = triangles(mesh)
            # an open scan faces its mean normal: make that the front (the third-moment rule of
            # principal_frame is a coin toss on a flat patch); closed meshes keep the rule
            mean_n = face_normals(V, F, unit=False).sum(axis=0)
            area2 = np.linalg.norm(face_normals(V, F, unit=False), axis=1).sum()
            front = mean_n if np.linalg.norm(mean_n) > 0.3 * area2 else None
            _, frame = projection.principal_frame(V, F, up=up, front=front)
        else:
            P = np.asarray(lines.points, dtype=np.float64)
            nrm = (np.asarray(lines.point_data[SURFACE_NORMAL])
                   if SURFACE_NORMAL in lines.point_data.keys() else None)
            frame = _frame_from_lines(P, nrm)
    if isinstance(view, str):
        return projection.view_axes(view, frame)
    return projection._axes_for_direction(view, frame, up)


def lines_to_svg(lines: pv.PolyData, path: str | os.PathLike, *,
                 view: str | Sequence[float] = "front", up: Sequence[float] | None = None,
                 scale: float = 1.0, mesh: pv.PolyData | None = None, cull_back: bool = True,
                 stroke: tuple[float, float] = (0.1, 0.5), margin: float = 5.0,
                 scale_bar: bool = True, overwrite: bool = False) -> str:
    """Orthographic, true-scale SVG line drawing of 3-D polylines.

    Parameters
    ----------
    lines : pyvista.PolyData
        Output of :func:`relief_edges` (or any polylines, mm).
    path : str
        The ``.svg`` file.
    view : str or 3-vector
        "front", "back", "left", "right", "top", "bottom" (principal sides, see
        :func:`view_basis`) or a viewing direction.
    up : 3-vector, optional
        Image up hint.
    scale : float
        Paper mm per object mm (1.0 = 1:1, 0.2 = 1:5). The SVG's width/height are in mm and its
        user unit is 1 mm on paper, so a 50 mm line at scale 1 measures 50 mm in the file.
    mesh : pyvista.PolyData, optional
        The surface the lines lie on: its principal frame fixes the named views.
    cull_back : bool
        Drop segments whose surface normal faces away from the viewer (the far side of the
        object); needs the ``surface_normal`` array.
    stroke : (min, max)
        Stroke widths in paper mm, scaled linearly with each polyline's mean strength.
    margin : float
        Paper margin, mm.
    scale_bar : bool
        Draw a labelled scale bar (object mm) at the bottom left.
    overwrite : bool
        Replace an existing file; by default an existing file is refused
        (:class:`~stelaevis.MeshFileError` naming it and the fix). Before 0.2 the default
        was True.

    Returns
    -------
    str : the path written (by :func:`stelaevis.documents.line_drawing.drawing_svg`).

    Raises
    ------
    MeshFileError
        Not an ``.svg`` name, or the file exists and ``overwrite`` is False.
    InvalidParameterError
        A scale that is not positive, or an unknown side.
    """
    path = line_drawing.svg_target(path, overwrite=overwrite)
    scale = _positive("scale", scale)
    axes = view_basis(view, up=up, lines=lines, mesh=mesh) if lines.n_points else None
    return line_drawing.drawing_svg(lines, path, axes=axes, view=view, scale=scale,
                                    cull_back=cull_back, stroke=stroke, margin=margin,
                                    scale_bar=scale_bar, overwrite=overwrite)
