"""Curvature as data and prominent-direction colouring (D.o.R., ALGORITHMS.md §B0, §B1, §B4).

Per vertex, a weighted least-squares quadric (or cubic) is fitted to the vertices within a metric
radius r in the vertex's tangent frame (§B0.5): Gaussian weights exp(−ρ²/2σ²) with σ = r/2,
neighbours whose normal faces away are left out (thin parts), and vertices whose fitted slope is
more than 3° re-centred once (refitted in the frame of the fitted normal). The fit gives the
second fundamental form II (principal curvatures k1 ≥ k2, their directions, H, K, shape index,
curvedness) and, for the cubic, the curvature-derivative tensor C = (a, b, c, d) of §B1.

The colouring (§B4) removes the curvature of a smooth base (the same quadric fitted at a larger
scale ``base_scale`` on a voxel-aggregated copy of the surface and interpolated back), giving the
relief tensor II_R = II − II_B; the prominent direction v_p is the unit tangent of strongest
inflection, argmax_θ |C(w_θ, w_θ, w_θ)| (the edge normal of the rank-one step-edge model of §B3),
smoothed as a strength-weighted line field; the colour is atan(λ κ_p) with κ_p = v_pᵀ II_R v_p.

Sign convention: outward normals, convex > 0 (a sphere of radius R has k1 = k2 = +1/R).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names as N
from stelaevis._core.deprecation import renamed
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.meshutil import face_areas, triangles
from stelaevis._core.progress import Progress
from stelaevis.documents.colour import colour_values
from stelaevis.dor import _jet
from stelaevis.dor._rings import ring_and_corners, ring_apply, ring_matrix

if TYPE_CHECKING:
    import pyvista as pv

#: curvature estimators: jets in a metric ball, or O(F) per-face differences
METHODS = ("quadric", "cubic", "rusinkiewicz")
#: default fit radius in mean edge lengths
RADIUS_EDGES = 3.0
#: default base-smoothing radius in fit radii
BASE_FACTOR = 10.0
#: automatic contrast: λ = LAMBDA_C / P99 |κ_p|
LAMBDA_C = 1.5

CURVATURE_DERIVATIVE = N.CURVATURE_DERIVATIVE


# --------------------------------------------------------------------------------------------
# validation and shared helpers
# --------------------------------------------------------------------------------------------

def _positive(name: str, value, allow_none: bool = True) -> float | None:
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a number in mm, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InvalidParameterError(f"{name} must be > 0 mm, got {value!r}")
    return v


def area_normals(V: np.ndarray, F: np.ndarray, *, return_area: bool = False):
    """Area-weighted unit vertex normals (compiled version of meshutil.vertex_normals).

    With ``return_area`` also the total area (mm², from the same cross products).
    """
    from stelaevis.dor import _curvature_kernels as ck
    n, norms = ck.face_normal_sums(np.ascontiguousarray(V, dtype=np.float64),
                                   np.ascontiguousarray(F))
    n = ck.normalise_rows(n)
    if return_area:
        return n, 0.5 * float(norms.sum())
    return n


def smoothed_normals(V: np.ndarray, F: np.ndarray, rings: int = 2, *, A=None,
                     return_area: bool = False):
    """Area-weighted vertex normals averaged ``rings`` times over the 1-ring.

    Area-weighted vertex normals averaged ``rings`` times over the 1-ring (frames for the
    fits; a noisy vertex normal would tilt the local frame). ``A``: a prebuilt
    :func:`ring_matrix`; ``return_area``: also return the total area (mm²).
    """
    from stelaevis.dor import _curvature_kernels as ck
    n, area = area_normals(V, F, return_area=True)
    if rings > 0:
        A = ring_matrix(F, len(V)) if A is None else A
        for _ in range(rings):
            n = ck.normalise_rows(ring_apply(A, n))
    return (n, area) if return_area else n


def mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    """Mean edge length ℓ̄ (mm).

    The one of :func:`stelaevis._core.meshutil.mean_edge_length` (unique edges), kept in the mesh
    context of (V, F) with its edges, so it is computed once per mesh
    (:func:`stelaevis._core.context.context_of`).
    """
    from stelaevis._core.context import context_of

    return context_of(V, F).mean_edge_length


def default_radius(V: np.ndarray, F: np.ndarray) -> float:
    """RADIUS_EDGES (3) mean edge lengths."""
    return RADIUS_EDGES * mean_edge_length(V, F)


@dataclass
class Field:
    """Everything the D.o.R. methods need at each vertex (numpy, frames (t1, t2, n))."""

    V: np.ndarray
    F: np.ndarray
    radius: float
    jet: _jet.Jet
    ball: _jet.Ball | None
    II_R: np.ndarray | None = None
    theta: np.ndarray | None = None         # prominent direction angle from t1
    strength: np.ndarray | None = None      # |C(v_p, v_p, v_p)|
    kappa_p: np.ndarray | None = None
    _ring: tuple | None = None

    def smooth(self, X: np.ndarray) -> np.ndarray:
        """One Gaussian smoothing pass of per-vertex values by 1-ring averaging.

        One Gaussian smoothing pass (σ ≈ r/2) of per-vertex values by repeated 1-ring
        averaging (:func:`ring_passes`; O(F) per pass, far cheaper than averaging over the
        fit balls).
        """
        if self._ring is None:
            self._ring = (ring_matrix(self.F, len(self.V)),
                          ring_passes(self.radius, mean_edge_length(self.V, self.F)))
        A, k = self._ring[:2]
        if X.dtype == np.float32:
            if len(self._ring) < 3:
                self._ring = (A, k, A.astype(np.float32))
            A = self._ring[2]
        for _ in range(k):
            X = ring_apply(A, X)
        return X

    @property
    def prominent_dir(self) -> np.ndarray:
        """Unit prominent direction per vertex, (N, 3)."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        return c[:, None] * self.jet.t1 + s[:, None] * self.jet.t2


def ring_passes(radius: float, ell: float) -> int:
    """1-ring averaging passes whose diffusion matches a Gaussian of σ = r/2.

    1-ring averaging passes whose diffusion matches a Gaussian of σ = r/2 (each pass adds a
    variance of ≈ 0.43 ℓ̄² per axis on a regular triangulation).
    """
    return max(1, int(round((0.5 * radius / max(ell, 1e-300)) ** 2 / 0.43)))


def _rusinkiewicz_jet(V, F, radius, normals=None, ell=None, prog=None):
    from stelaevis.dor import _rusinkiewicz as R
    ell = mean_edge_length(V, F) if ell is None else ell
    k = ring_passes(radius, ell)
    A, corners = ring_and_corners(F, len(V))            # = ring_matrix(F, len(V)), tested
    n = area_normals(V, F) if normals is None else normals
    # compiled kernels; the numpy reference is R.reference_tensors (tests compare them)
    n, t1, t2, II, C = R.tensors(V, F, n, A, k, corners=corners, prog=prog)
    z = np.zeros(len(V))
    return _jet.Jet(t1, t2, n, II, C, np.zeros((len(V), 2)), z, z + k,
                    np.zeros(len(V), dtype=bool)), A, k


def curvature_field(V: np.ndarray, F: np.ndarray, *, radius: float, cubic: bool,
                    normals: np.ndarray | None = None, prog: Progress | None = None,
                    span: float = 1.0, method: str | None = None,
                    ell: float | None = None) -> Field:
    """Fit the local jets of every vertex (numpy kernel behind :func:`curvature`).

    ``method="rusinkiewicz"`` uses the O(F) per-face estimate on normals and tensors smoothed
    over :func:`ring_passes` rings instead of the jets (``cubic`` is then implied).
    ``ell``: the mean edge length if already known.
    ``prog`` is a parent :class:`Progress` of total 100; this step covers ``span`` of it.
    """
    if method == "rusinkiewicz":
        jet, A, k = _rusinkiewicz_jet(V, F, radius, normals, ell=ell, prog=prog)
        _advance(prog, 100 * span)
        return Field(V, F, radius, jet, None, _ring=(A, k))
    if ell is None:
        ell = mean_edge_length(V, F)
    A = ring_matrix(F, len(V))
    if normals is None:
        normals, area = smoothed_normals(V, F, A=A, return_area=True)
    else:
        area = float(face_areas(V, F).sum())
    a = area / max(len(V), 1)
    nb = _jet.ball(V, radius, area_per_point=a, normals=normals,
                   prog=_sub(prog, 0.35 * span, "neighbourhoods", len(V)))
    _advance(prog, 35 * span)
    jet = _jet.jet_fit(V, normals, nb, cubic=cubic,
                       prog=_sub(prog, 0.65 * span, "curvature fit", len(V)))
    _advance(prog, 65 * span)
    return Field(V, F, radius, jet, nb, _ring=(A, ring_passes(radius, ell)))


def _sub(prog, fraction, desc, total):
    return None if prog is None else prog.sub(fraction, desc, total=total)


def _advance(prog, units):
    if prog is not None:
        prog.advance(int(round(units)))


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _embed6(II: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """Upper triangle (xx, xy, xz, yy, yz, zz) of e t1t1ᵀ + f (t1t2ᵀ + t2t1ᵀ) + g t2t2ᵀ."""
    from stelaevis.dor import _curvature_kernels as ck
    out = np.empty((len(II), 6))
    ck.embed6(np.ascontiguousarray(II, dtype=np.float64), np.ascontiguousarray(t1),
              np.ascontiguousarray(t2), out)
    return out


def base_tensor(field: Field, base_scale: float, *, passes: int = 3,
                origin: np.ndarray | None = None,
                center: np.ndarray | None = None) -> np.ndarray:
    """II of the base surface at each vertex, (e, f, g) in the vertex frame (§B3 step 1).

    The base curvature is a robust average of the curvature tensor field at the scale
    ``base_scale``: the vertex tensors II (embedded in 3-D as e t1t1ᵀ + f(t1t2ᵀ + t2t1ᵀ) +
    g t2t2ᵀ) are summed into voxel cells of base_scale/4 (split by dominant normal direction);
    each cell averages the cells within ``base_scale`` (Gaussian weights, σ = base_scale/2,
    times vertex counts), then ``passes`` Cauchy reweightings of the tensor deviations from that
    average (scale 1.4826 × their median) leave out the carvings, whose curvature stands out
    from the surrounding surface. The result is blended to the vertices from the 4 nearest
    same-facing cells and restricted to each vertex's tangent plane.

    Why an average and not a quadric fitted at the large scale: relief curvature integrates to
    ~0 across a carving (the slope is the same on both sides), a quadric over a ball comparable
    to the object's radius of curvature is biased by the quartic terms (measured on a cylinder:
    +8 % with R = 1.5 × the ball radius, +24 % with R = 0.8 ×), and the robust weights keep a
    step or a band from bending the base.

    ``origin`` (default: the vertices' lower corner) anchors the cell grid and ``center``
    (default: the vertex centroid) centres the float32 search among the cells; a tile of a
    bigger mesh passes the whole mesh's, so that its cells and their balls are the in-core
    ones (:mod:`stelaevis.tiles`).
    """
    from scipy.spatial import cKDTree

    from stelaevis.dor import _curvature_kernels as ck
    V, jet = field.V, field.jet
    h = base_scale / 4.0
    origin = V.min(axis=0) if origin is None else np.asarray(origin, dtype=np.float64)
    # the cell search is centred on the vertex centroid (not on the cells' own mean, which a
    # tile of the mesh cannot know): the same neighbour cells in-core and tiled
    center = V.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
    key = np.floor((V - origin) / h).astype(np.int64)
    ax = np.argmax(np.abs(jet.n), axis=1)
    sgn = (jet.n[np.arange(len(V)), ax] > 0).astype(np.int64)
    dims = key.max(axis=0) + 1
    lin = ((key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]) * 6 + ax * 2 + sgn
    _, inv = np.unique(lin, return_inverse=True)
    nc = int(inv.max()) + 1
    cnt = np.bincount(inv, minlength=nc).astype(np.float64)

    def csum(x):
        return np.stack([np.bincount(inv, weights=x[:, k], minlength=nc)
                         for k in range(x.shape[1])], 1)

    C = csum(V) / cnt[:, None]
    Nc = csum(jet.n)
    Nc /= np.maximum(np.linalg.norm(Nc, axis=1, keepdims=True), 1e-300)
    T6 = _embed6(jet.II, jet.t1, jet.t2)
    Tc = csum(T6) / cnt[:, None]
    off = np.array([1.0, 2.0, 2.0, 1.0, 2.0, 1.0])   # Frobenius norm of the 6-vector
    nb = _jet.ball(C, base_scale, area_per_point=h * h, k_max=128, normals=Nc, facing=0.3,
                   center=center)
    sig2 = 2.0 * (0.5 * base_scale) ** 2
    Tb = np.empty_like(Tc)
    for i in range(0, nc, 8192):
        idx = nb.idx[i:i + 8192]
        d = nb.dist[i:i + 8192].astype(np.float64)
        valid = np.isfinite(d)
        idc = np.where(valid, idx, 0)
        w0 = np.where(valid, np.exp(-np.minimum(d, 3 * base_scale) ** 2 / sig2), 0.0)
        w0 = w0 * cnt[idc]
        Tj = Tc[idc]                                          # (c, K, 6)
        w = w0
        avg = np.einsum("ck,ckj->cj", w, Tj) / np.maximum(w.sum(1), 1e-300)[:, None]
        for _ in range(passes):
            dev = np.sqrt(np.einsum("ckj,j->ck", (Tj - avg[:, None, :]) ** 2, off))
            with warnings.catch_warnings():  # a cell alone in its ball: all-NaN row, fine
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(np.where(valid, dev, np.nan), axis=1)
            scale = np.maximum(1.4826 * np.nan_to_num(med), 1e-12)
            w = w0 / (1.0 + (dev / (2.385 * scale[:, None])) ** 2)
            avg = np.einsum("ck,ckj->cj", w, Tj) / np.maximum(w.sum(1), 1e-300)[:, None]
        Tb[i:i + 8192] = avg
    k = min(4, nc)
    # the 4 nearest cells of each vertex from a grid over the cell centres (side 2h: a vertex is
    # within √3 h of its own cell's centre, so the 27 grid cells around it almost always prove
    # the result); the rare unproven rows, and only those, ask a k-d tree
    g = 2.0 * h
    skeys, order, _, glo, gdims, _, gstart = ck.grid_build(C, g)
    tree = None
    n = jet.n
    out = np.empty((len(V), 3))
    eps = 1e-3 * h
    # in row chunks (the work arrays stay in cache); the facing test, the weights, the blend
    # and the projection in one compiled pass
    for i in range(0, len(V), 65536):
        sl = slice(i, min(i + 65536, len(V)))
        m = sl.stop - sl.start
        dd = np.empty((m, k))
        ii = np.empty((m, k), dtype=np.int64)
        ok = np.empty(m, dtype=np.bool_)
        ck.grid_knn(V[sl], C, skeys, order, glo, gdims, gstart, g, k, dd, ii, ok)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            tree = cKDTree(C) if tree is None else tree
            d2, i2 = tree.query(V[sl][bad], k=k, workers=-1)
            dd[bad], ii[bad] = d2.reshape(-1, k), i2.reshape(-1, k)
        ck.base_blend(dd, ii, Nc, n[sl], Tb, jet.t1[sl], jet.t2[sl], eps, out[sl])
    return out


def _project6(T: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """(e, f, g) of symmetric 3×3 tensors in the frames (t1, t2).

    (e, f, g) = (t1ᵀ T t1, t1ᵀ T t2, t2ᵀ T t2) of symmetric 3×3 tensors given by their upper
    triangles (xx, xy, xz, yy, yz, zz) (n, 6).
    """
    out = np.zeros((len(T), 3))
    for k, (i, j) in enumerate(_UPPER):
        s = 1.0 if i == j else 2.0
        if i == j:
            out[:, 0] += T[:, k] * t1[:, i] * t1[:, i]
            out[:, 1] += T[:, k] * t1[:, i] * t2[:, i]
            out[:, 2] += T[:, k] * t2[:, i] * t2[:, i]
        else:
            out[:, 0] += s * T[:, k] * t1[:, i] * t1[:, j]
            out[:, 1] += T[:, k] * (t1[:, i] * t2[:, j] + t1[:, j] * t2[:, i])
            out[:, 2] += s * T[:, k] * t2[:, i] * t2[:, j]
    return out


def _smooth_lines(field: Field, theta: np.ndarray, strength: np.ndarray,
                  passes: int = 2) -> np.ndarray:
    """Smooth a line field.

    Average the strength-weighted tensors s v vᵀ over the fit balls (Gaussian σ = r/2), ``passes``
    times, and take each vertex's principal tangent axis.
    """
    from stelaevis.dor import _curvature_kernels as ck
    jet = field.jet
    t1, t2 = np.ascontiguousarray(jet.t1), np.ascontiguousarray(jet.t2)
    T = np.empty((len(theta), 6), dtype=np.float32)  # a direction field: float32 halves the traffic
    ck.line_tensors(np.ascontiguousarray(theta, dtype=np.float64),
                    np.ascontiguousarray(strength, dtype=np.float64), t1, t2, T)
    for _ in range(passes):
        T = field.smooth(T)
    out = np.empty(len(theta))
    ck.line_axis(np.ascontiguousarray(T), t1, t2, out)
    return out


def prominent(field: Field, base_scale: float | None, *, smooth: int = 2,
              prog: Progress | None = None, origin: np.ndarray | None = None,
              center: np.ndarray | None = None) -> Field:
    """Add the relief tensor, the prominent field and κ_p to a cubic ``field`` (in place).

    ``origin``, ``center``: the base's frame (see :func:`base_tensor`), given by a tile.
    """
    jet = field.jet
    if base_scale is None:
        II_B = np.zeros_like(jet.II)
    else:
        II_B = base_tensor(field, base_scale, origin=origin, center=center)
    field.II_R = jet.II - II_B
    theta, s0 = _jet.max_cubic_direction(jet.C)
    s0 = np.abs(s0)
    if smooth > 0:
        theta = _smooth_lines(field, theta, s0, passes=smooth)
    # orient each direction so that the curvature increases along it: C(v, v, v) >= 0
    cv = _jet.cubic_form(jet.C, theta)
    theta = np.where(cv < 0, theta + np.pi, theta)
    field.theta = theta
    field.strength = np.abs(cv)
    field.kappa_p = _jet.normal_curvature(field.II_R, theta)
    if prog is not None:
        prog.check()
    return field


def principal(jet: _jet.Jet):
    """k1, k2, dir1, dir2 (3-D) and φ (angle of dir1 from t1)."""
    k1, k2, phi = _jet.eig2(jet.II)
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    d1 = c * jet.t1 + s * jet.t2
    d2 = -s * jet.t1 + c * jet.t2
    return k1, k2, d1, d2, phi


def shape_index(k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """Koenderink's shape index (2/π) atan((k1 + k2)/(k1 − k2)) in [−1, 1]: +1 cap, −1 cup."""
    return (2.0 / np.pi) * np.arctan2(k1 + k2, k1 - k2)


def curvedness(k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """√((k1² + k2²)/2), 1/mm."""
    return np.sqrt(0.5 * (k1 * k1 + k2 * k2))


def _prepare(mesh, radius, name="radius", *, cubic=True, default_edges: float = RADIUS_EDGES):
    V, F = triangles(mesh)
    if len(V) < 10:
        raise InvalidMeshError(f"mesh has {len(V)} vertices: curvature needs at least 10")
    radius = _positive(name, radius)
    ell = mean_edge_length(V, F)
    need = {True: 2.5, False: 2.0, "rusinkiewicz": 1.0}[cubic]
    kind = {True: "cubic", False: "quadric", "rusinkiewicz": "smoothing"}[cubic]
    if radius is None:
        radius = default_edges * ell
    elif radius < need * ell:
        raise InvalidParameterError(
            f"radius {radius:g} mm is below {need:g} mean edge lengths ({need * ell:.3g} mm): the "
            f"ball holds too few vertices for a {kind} fit; use at "
            f"least {need * ell:.3g} mm (default {default_edges:g} edges = "
            f"{default_edges * ell:.3g} mm)")
    return V, F, float(radius), ell


def _check_support(jet: _jet.Jet, radius: float) -> None:
    bad = float(np.mean(jet.degenerate)) if len(jet.degenerate) else 0.0
    if bad > 0.5:
        raise InvalidParameterError(
            f"{100 * bad:.0f} % of the vertices have too few neighbours within radius "
            f"{radius:g} mm for the fit: increase the radius (the mesh may be sparser than its "
            "mean edge length suggests)")


# --------------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------------

def curvature(mesh: pv.PolyData, *, radius: float | None = None, method: str = "quadric",
              progress_bar: bool = False,
              progress: Callable[[float, str], bool | None] | None = None) -> pv.PolyData:
    """Per-vertex curvature tensor at a metric scale, as exportable point arrays.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh in mm with outward-oriented faces.
    radius : float, optional
        Fit radius r in mm (Gaussian weights, σ = r/2). Default 3 mean edge lengths. Larger r
        averages out scan noise and small features.
    method : {"quadric", "cubic", "rusinkiewicz"}
        "quadric": z = ½(a u² + 2b uv + c v²) + d u + e v + f. "cubic" adds the third-order
        terms ⅙(p u³ + 3q u²v + 3s uv² + t v³), which also gives the derivative tensor C.
        "rusinkiewicz": O(F) per-face estimate (Rusinkiewicz 2004) on vertex normals and
        tensors smoothed over rings matching a Gaussian of σ = r/2, also with C; less accurate
        at irregular vertices (5 % at the valence-5 vertices of a geodesic sphere, medians
        within 0.3 %).
    progress_bar, progress
        tqdm bar / callback ``(fraction, message) -> bool | None`` (False cancels).

    Returns
    -------
    pyvista.PolyData
        A copy of ``mesh`` with point arrays ``k1`` ≥ ``k2`` (1/mm, convex > 0), ``dir1``,
        ``dir2`` (unit (N, 3) principal directions), ``mean_curvature`` H, ``gauss_curvature`` K,
        ``shape_index``, ``curvedness``; with "cubic" also ``curvature_derivative`` (N, 4) =
        (a, b, c, d) of C in the frame (dir1, dir2): C(w, w, w) = a cos³θ + 3b cos²θ sinθ +
        3c cosθ sin²θ + d sin³θ for w = cosθ dir1 + sinθ dir2.

    Raises
    ------
    InvalidMeshError
        Not a triangle mesh, or too few vertices for the fits.
    InvalidParameterError
        An unknown method or a radius that is not positive; the message names the valid range.

    Notes
    -----
    II = −Hess(z)/√(1 + |∇z|²) in the fitted frame (the sign makes convex positive);
    k1,2 = H ± √(((e − g)/2)² + f²), H = (e + g)/2, K = k1 k2;
    shape index = (2/π) atan((k1 + k2)/(k1 − k2)); curvedness = √((k1² + k2²)/2).
    Vertices near open borders get one-sided fits (biased); vertices with fewer than 9 (13 for
    the cubic) weighted neighbours get 0.

    References
    ----------
    Cazals & Pouget 2003 (jet fitting); Goldfeather & Interrante 2004; ALGORITHMS.md §B0.5, §B1.
    """
    import pyvista as pv

    from stelaevis._core.provenance import stamp

    if method not in METHODS:
        raise InvalidParameterError(
            f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    rus = method == "rusinkiewicz"
    V, F, radius, ell = _prepare(mesh, radius,
                                 cubic="rusinkiewicz" if rus else method == "cubic")
    with Progress(100, "curvature", progress_bar=progress_bar, progress=progress) as prog:
        field = curvature_field(V, F, radius=radius, cubic=method != "quadric", prog=prog,
                                method=method, ell=ell)
    jet = field.jet
    field = None                        # frees the neighbour arrays before the outputs
    _check_support(jet, radius)
    k1, k2, d1, d2, phi = principal(jet)
    out = pv.PolyData(mesh, deep=True) if isinstance(mesh, pv.PolyData) else pv.wrap(mesh).copy()
    out.point_data[N.K1] = k1
    out.point_data[N.K2] = k2
    out.point_data[N.DIR1] = d1
    out.point_data[N.DIR2] = d2
    out.point_data[N.MEAN_CURVATURE] = 0.5 * (k1 + k2)
    out.point_data[N.GAUSS_CURVATURE] = k1 * k2
    out.point_data[N.SHAPE_INDEX] = shape_index(k1, k2)
    out.point_data[N.CURVEDNESS] = curvedness(k1, k2)
    if method != "quadric":
        out.point_data[CURVATURE_DERIVATIVE] = _jet.rotate_cubic(jet.C, phi)
    return stamp(out, "curvature", {"radius": radius, "method": method,
                                    "sigma": 0.5 * radius}, source_mesh=mesh)


def auto_lambda(kappa_p: np.ndarray) -> float:
    """λ = 1.5 / P99(|κ_p|) (mm).

    The 99th percentile of the relief curvature maps to atan(1.5) ≈ 63 % of the half-range, so
    the colour stays graded over 99 % of the surface and only the strongest carvings saturate.
    ALGORITHMS.md §B4 suggests c / median |κ_p|; on a mostly smooth stone the median is the noise
    floor and that choice saturates every carving alike (measured on the sample stela: W1
    carved/uncarved 0.95 with 2/median against 2.25 with 1.5/P99; mean curvature gives 2.05).
    """
    a = np.abs(kappa_p[np.isfinite(kappa_p)])
    if len(a) == 0:
        return 1.0
    ref = float(np.percentile(a, 99))
    return LAMBDA_C / ref if ref > 0 else 1.0


@renamed({"base_radius": "base_scale"}, since="0.2")
def curvature_coloring(mesh: pv.PolyData, *, radius: float | None = None,
                       base_scale: float | None = None, lam: float | None = None,
                       colormap: str = "grey", reuse: bool = False, method: str = "cubic",
                       progress_bar: bool = False,
                       progress: Callable[[float, str], bool | None] | None = None
                       ) -> pv.PolyData:
    """Prominent-direction curvature colouring of the D.o.R. system: colour = atan(λ κ_p).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh in mm, outward faces.
    radius : float, optional
        Scale of the cubic fit in mm (default 3 mean edge lengths).
    base_scale : float, optional
        Scale of the base surface whose curvature is removed (mm, default 10 × radius); choose it
        above the half-width of the widest carving. ``0`` keeps the base (κ_p from II itself).
    lam : float, optional
        Contrast λ in mm. Default 1.5 / P99(|κ_p|) (see :func:`auto_lambda`).
    colormap : {"grey", "diverging"}
        Grey: concave dark, convex light. Diverging: concave blue, flat grey, convex red.
    reuse : bool
        If the mesh already carries ``prominent_curvature`` (a previous colouring), only
        recompute the colour with the new ``lam``/``colormap`` (milliseconds); the geometry
        parameters are then ignored.
    method : {"cubic", "rusinkiewicz"}
        Estimator of II and C (see :func:`curvature`).
    progress_bar, progress
        tqdm bar / cancel-able callback.

    Returns
    -------
    pyvista.PolyData
        Copy of ``mesh`` with ``prominent_dir`` (unit (N, 3) tangent, oriented so that the
        curvature increases along it), ``prominent_curvature`` κ_p (1/mm), ``curvature_color``
        (radians in (−π/2, π/2)) and ``RGB`` (uint8 (N, 3)). Field data ``curvature_lambda``.

    Raises
    ------
    InvalidParameterError
        An unknown colormap or method, a contrast that is not positive, or a base scale not
        above the fit radius.

    Notes
    -----
    II_R = II − II_B (relief = surface − base, §B3 step 1); v_p = argmax_θ |C(w_θ, w_θ, w_θ)|
    smoothed as a line field (two Gaussian passes of Σ |C| v vᵀ over the fit ball);
    κ_p = v_pᵀ II_R v_p; colour = atan(λ κ_p) (Kolomenkin, Shimshoni & Tal 2011; Gilboa et al.
    2013, §3.2.3).
    """
    import pyvista as pv

    from stelaevis._core.provenance import stamp

    if colormap not in ("grey", "diverging"):
        raise InvalidParameterError(f"colormap must be 'grey' or 'diverging', got {colormap!r}")
    if lam is not None:
        lam = _positive("lam", lam)
    if method not in ("cubic", "rusinkiewicz"):
        raise InvalidParameterError(
            f"method must be 'cubic' or 'rusinkiewicz' (C is needed), got {method!r}")
    out = pv.PolyData(mesh, deep=True) if isinstance(mesh, pv.PolyData) else pv.wrap(mesh).copy()
    if reuse and N.PROMINENT_CURVATURE in mesh.point_data.keys():
        kp = np.asarray(mesh.point_data[N.PROMINENT_CURVATURE], dtype=np.float64)
        params = {"reuse": True}
    else:
        V, F, radius, ell = _prepare(mesh, radius,
                                     cubic="rusinkiewicz" if method == "rusinkiewicz" else True)
        if base_scale is not None and float(base_scale) == 0.0:
            base = None
        else:
            base = _positive("base_scale", base_scale)
            base = BASE_FACTOR * radius if base is None else base
            if base <= radius:
                raise InvalidParameterError(
                    f"base_scale ({base:g} mm) must exceed radius ({radius:g} mm): the base is "
                    "the surface smoothed at a larger scale (use 0 to keep the base curvature)")
        with Progress(100, "curvature colouring", progress_bar=progress_bar,
                      progress=progress) as prog:
            field = curvature_field(V, F, radius=radius, cubic=True, prog=prog, span=0.85,
                                    method=method, ell=ell)
            _check_support(field.jet, radius)
            # the neighbour arrays (≈ 300 MB on 1 M vertices) are not needed any more: freed
            # before the base and the line field allocate theirs (fresh pages are what makes a
            # first call in a new process slow)
            field.ball = None
            prominent(field, base, prog=prog)
            _advance(prog, 100 - prog.done)
        kp = field.kappa_p
        out.point_data[N.PROMINENT_DIR] = field.prominent_dir
        out.point_data[N.PROMINENT_CURVATURE] = kp
        params = {"radius": radius, "base_scale": base, "method": method}
    lam_used = auto_lambda(kp) if lam is None else lam
    value = np.arctan(lam_used * kp)
    out.point_data[N.CURVATURE_COLOR] = value
    out.point_data[N.RGB] = colour_values(value, colormap)
    out.field_data[N.CURVATURE_LAMBDA] = [lam_used]
    params.update({"lam": lam_used, "lam_auto": lam is None, "colormap": colormap})
    return stamp(out, "curvature_coloring", params, source_mesh=mesh)


