"""Private kernels of the curvature module.

Padded ball neighbourhoods, weighted quadric/cubic ("jet") fits in a metric radius, and the small
algebra of 2-tensors and 3-tensors in tangent frames.

ALGORITHMS.md §B0.5 and §B1. Everything works on numpy arrays in mm, in chunks sized so the
per-chunk work arrays stay in the allocator's cache (a few MB), which matters more for speed here
than the arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stelaevis._core.progress import chunked

# monomials of the fit, in the scaled coordinates U = u/r, V = v/r
QUADRIC_TERMS = 6    # U²/2, UV, V²/2, U, V, 1
CUBIC_TERMS = 10     # U²/2, UV, V²/2, U³/6, U²V/2, UV²/2, V³/6, U, V, 1


@dataclass
class Ball:
    """Padded neighbourhoods.

    ``idx`` (N, K) int32 vertex ids (``N``: none), ``dist`` (N, K) distances (inf where missing),
    the ball ``radius`` and the fraction of balls the K cap truncated (those hold the K nearest
    vertices, a slightly smaller radius).
    """

    idx: np.ndarray
    dist: np.ndarray
    radius: float
    truncated: float


def expected_count(area_per_point: float, radius: float) -> float:
    """Points of a surface sampled at ``area_per_point`` mm² inside a ball of ``radius`` mm."""
    return np.pi * radius * radius / max(area_per_point, 1e-300)


def ball(points: np.ndarray, radius: float, *, area_per_point: float, k_max: int = 64,
         query: np.ndarray | None = None, normals: np.ndarray | None = None,
         query_normals: np.ndarray | None = None, facing: float = 0.0,
         chunk: int = 65536, prog=None, center: np.ndarray | None = None) -> Ball:
    """Neighbours of each query point within ``radius`` (self included), padded to K columns.

    K = min(k_max, 1.15 × the expected count of a flat disc + 4), less where even the fullest
    ball holds fewer points (the columns would all be empty). When the expected count exceeds
    the cap (a large radius on a dense mesh) the neighbours are drawn from a fixed random subset
    of the points (seed 0) of density k_max / count, so the ball keeps its radius; on patches
    denser than average the cap keeps the K nearest (their Gaussian weights at the rim are
    already below 0.14). With ``normals``, neighbours whose normal has a dot product
    ≤ ``facing`` with the query's are dropped (keeps the far side of thin parts out, §0.3 i).

    The search is a compiled cell-grid search (cells of side r, float32 coordinates centred on
    the points' mean, as Open3D's hybrid search that it replaced: the same neighbour sets);
    each ball lists its points in the grid's order (a capped ball: its K nearest, nearest
    first), the same whatever the thread count. ``center``: the centre of the float32
    coordinates (default: the points' mean); a tile of a bigger mesh passes the whole mesh's,
    so that its balls hold the in-core neighbours.
    """
    P = np.asarray(points, dtype=np.float64)
    Q = P if query is None else np.asarray(query, dtype=np.float64)
    expect = 1.15 * expected_count(area_per_point, radius)
    k = int(np.clip(np.ceil(expect) + 4, 8, k_max))
    k = min(k, len(P))
    ids = None
    if expect + 4 > k_max and len(P) > k_max:
        # a large ball on a dense mesh: draw a fixed random subset of the points so that the
        # K neighbours still cover the whole radius (a stratified sample of the ball, not its
        # K nearest points)
        keep = (k_max - 4) / expect
        ids = np.flatnonzero(np.random.default_rng(0).random(len(P)) < keep)
        base_pts = P[ids]
        lookup = np.append(ids, len(P))
    else:
        base_pts = P
        lookup = None
    from stelaevis.dor import _curvature_kernels as ck

    # float32 coordinates centred on the points' mean for the search (the fits use float64)
    origin = base_pts.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
    h = float(radius) * (1.0 + 1e-6)                      # cells of side ≥ r: 27 cover a ball
    grid = ck.grid_build(np.ascontiguousarray((base_pts - origin).astype(np.float32)), h)
    Q32 = np.ascontiguousarray((Q - origin).astype(np.float32))
    # count first: the arrays get min(K, the fullest ball) columns (K pads the expected count
    # by 15 % + 4, which on regular meshes is never reached)
    count = ck.grid_count(Q32, *grid, h, float(radius))
    truncated = float(np.mean(count > k)) if len(count) else 0.0
    k = max(1, min(k, int(count.max()) if len(count) else 1))
    idx = np.empty((len(Q), k), dtype=np.int32 if len(P) < 2 ** 31 - 1 else np.int64)
    dist = np.empty((len(Q), k), dtype=np.float32)
    lookup = np.empty(0, np.int64) if lookup is None else lookup.astype(np.int64)
    if normals is not None:
        Np = np.vstack([np.asarray(normals, dtype=np.float32), np.zeros((1, 3), np.float32)])
        QN = Np[:-1] if query_normals is None else np.asarray(query_normals, dtype=np.float32)
        ncols = np.ascontiguousarray(Np.T)                 # (3, n + 1): 1-D gathers
    else:
        QN = np.zeros((len(Q), 3), np.float32)
        ncols = np.zeros((3, 0), np.float32)
    for s in chunked(len(Q), chunk, prog):
        # search, missing -> (len(P), inf), sub-sample ids -> point ids, facing test: one pass
        ck.grid_ball(Q32[s], *grid, h, float(radius), len(P), lookup, ncols,
                     np.ascontiguousarray(QN[s]), float(facing), idx[s], dist[s])
    return Ball(idx, dist, float(radius), truncated)


@dataclass
class Jet:
    """Per-point local fit.

    Frame (t1, t2, n), second fundamental form ``II`` (n, 3) as (e, f, g) of [[e, f], [f, g]] in
    (t1, t2), derivative tensor ``C`` (n, 4) = (a, b, c, d) (zeros for the quadric), fitted slope
    ``g`` (n, 2), RMS residual (mm), support (points with weight), degenerate flag. Sign: outward
    normals, convex > 0.
    """

    t1: np.ndarray
    t2: np.ndarray
    n: np.ndarray
    II: np.ndarray
    C: np.ndarray
    slope: np.ndarray
    residual: np.ndarray
    support: np.ndarray
    degenerate: np.ndarray


# exponents (a, b) and coefficient of each monomial U^a V^b of the fit, in column order
_MONOMIALS = {
    False: ((2, 0, 0.5), (1, 1, 1.0), (0, 2, 0.5), (1, 0, 1.0), (0, 1, 1.0), (0, 0, 1.0)),
    True: ((2, 0, 0.5), (1, 1, 1.0), (0, 2, 0.5), (3, 0, 1 / 6), (2, 1, 0.5), (1, 2, 0.5),
           (0, 3, 1 / 6), (1, 0, 1.0), (0, 1, 1.0), (0, 0, 1.0)),
}


def _moment_maps(cubic: bool):
    """Index maps from the weighted moments to the normal equations of the fit.

    Index maps from the weighted moments S_ab = Σ w U^a V^b to the normal matrix M_pq and
    from T_ab = Σ w Z U^a V^b to the right-hand side b_p (M_pq = c_p c_q S_{a_p+a_q, b_p+b_q}).
    """
    mono = _MONOMIALS[cubic]
    a = np.array([t[0] for t in mono])
    b = np.array([t[1] for t in mono])
    c = np.array([t[2] for t in mono])
    return a[:, None] + a[None, :], b[:, None] + b[None, :], np.outer(c, c), a, b, c


def _fit_rows(Pc, Ppad, nb: Ball, rows, n0, cubic, weights, chunk, prog):
    """Fit at ``rows`` (indices into the query set) with frames built on normals ``n0``.

    The normal equations are assembled from weighted moments: S_ab = Σ_k w_k U_k^a V_k^b
    (a + b ≤ 2·degree) and T_ab = Σ_k w_k Z_k U_k^a V_k^b (a + b ≤ degree), since every entry
    of AᵀWA and AᵀWz is one of them times the monomials' constants (28 + 10 sums over the
    neighbours for the cubic instead of 55 + 10 products of the design matrix), and solved by a
    Cholesky factorisation, per vertex in one compiled pass (``_curvature_kernels.jet_rows_cubic``
    / ``jet_rows_quadric``: float64 throughout, rows in parallel, each row in a fixed order, so
    repeated runs are bit-identical whatever the thread count).
    """
    from stelaevis.dor import _curvature_kernels as ck
    kernel = ck.jet_rows_cubic if cubic else ck.jet_rows_quadric
    _, _, _, pa, pb, pc = _moment_maps(cubic)
    m = len(pa)
    nr = len(rows)
    out_x = np.zeros((nr, m))
    out_res = np.zeros(nr)
    out_sup = np.zeros(nr)
    n0 = np.ascontiguousarray(n0, dtype=np.float64)
    t1a, t2a = ck.tangent_frame(n0)                  # = neighbours.tangent_frame, one pass
    rows = np.asarray(rows, dtype=np.int64)
    wts = np.zeros(0, np.float32) if weights is None else weights
    pa, pb = pa.astype(np.int64), pb.astype(np.int64)
    for s in chunked(nr, chunk, prog):
        kernel(Ppad, Pc, nb.idx, nb.dist, rows[s], t1a[s], t2a[s], n0[s], float(nb.radius),
               wts, pa, pb, pc, out_x[s], out_res[s], out_sup[s])
    return out_x, out_res, out_sup, t1a, t2a


def solve_spd(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """X = M⁻¹ b for a stack of symmetric positive-definite systems M (c, m, m), b (c, m).

    Cholesky M = L Lᵀ, forward and back substitution, vectorised over the systems with the stack
    axis last (m² numpy operations on length-c vectors; 1.5× faster than ``np.linalg.solve``'s
    per-matrix LAPACK calls for m = 10, measured here). Rows whose pivots vanish (no support)
    give 0 instead of raising.
    """
    A = np.ascontiguousarray(M.transpose(1, 2, 0))          # (m, m, c)
    y = np.array(b.T, order="C", copy=True)                # (m, c); b is left unchanged
    m = A.shape[0]
    L = np.empty_like(A)                                   # only the lower triangle is used
    for j in range(m):
        Lj = L[j, :j]
        d = A[j, j] - np.einsum("kc,kc->c", Lj, Lj) if j else A[j, j]
        ljj = np.sqrt(np.maximum(d, 1e-300))
        L[j, j] = ljj
        if j + 1 < m:
            col = A[j + 1:, j] - np.einsum("ikc,kc->ic", L[j + 1:, :j], Lj) if j else A[j + 1:, j]
            L[j + 1:, j] = col / ljj
    for j in range(m):
        if j:
            y[j] -= np.einsum("kc,kc->c", L[j, :j], y[:j])
        y[j] /= L[j, j]
    for j in range(m - 1, -1, -1):
        if j + 1 < m:
            y[j] -= np.einsum("kc,kc->c", L[j + 1:, j], y[j + 1:])
        y[j] /= L[j, j]
    x = y.T
    x[~np.isfinite(x).all(axis=1)] = 0.0
    return x


def jet_fit(points: np.ndarray, normals: np.ndarray, nb: Ball, *, cubic: bool,
            query: np.ndarray | None = None, query_normals: np.ndarray | None = None,
            weights: np.ndarray | None = None, recentre_slope: float = 0.05,
            chunk: int = 16384, prog=None) -> Jet:
    """Weighted least-squares quadric or cubic fit in the tangent frame of each query.

    Weighted least-squares fit of z = ½(a u² + 2b uv + c v²) [+ ⅙(p u³ + 3q u²v + 3s uv² + t v³)]
    + d u + e v + f in the tangent frame of each query point (Gaussian weights, σ = r/2).

    Points whose fitted slope |(d, e)| exceeds ``recentre_slope`` are refitted once in the frame of
    the fitted normal (the re-centring of §B0.5); below it, neglecting the slope changes κ by less
    than |g|² (0.25 % at the default). Back-facing neighbours are removed by :func:`ball`.
    """
    P = np.asarray(points, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    Q = P if query is None else np.asarray(query, dtype=np.float64)
    QN = N if query_normals is None else np.asarray(query_normals, dtype=np.float64)
    origin = P.mean(axis=0)
    Ppad = np.empty((len(P) + 1, 3))                 # the centred points and a zero pad row
    np.subtract(P, origin, out=Ppad[:-1])
    Ppad[-1] = 0.0
    Pc = Ppad[:-1]
    Qc = Pc if query is None else Q - origin
    wpad = None
    if weights is not None:
        wpad = np.append(np.asarray(weights, dtype=np.float32), np.float32(0.0))
    r = nb.radius
    nq = len(Q)
    rows = np.arange(nq)
    x, res, sup, t1, t2 = _fit_rows(Qc, Ppad, nb, rows, QN, cubic, wpad, chunk, prog)
    n = QN.copy()
    m = x.shape[1]
    g = x[:, m - 3:m - 1]
    redo = np.flatnonzero(np.hypot(g[:, 0], g[:, 1]) > recentre_slope)
    if len(redo):
        nn = n[redo] - g[redo, 0:1] * t1[redo] - g[redo, 1:2] * t2[redo]
        nn /= np.linalg.norm(nn, axis=1, keepdims=True)
        x2, res2, sup2, t1b, t2b = _fit_rows(Qc, Ppad, nb, redo, nn, cubic, wpad, chunk, None)
        x[redo], res[redo], sup[redo] = x2, res2, sup2
        t1[redo], t2[redo], n[redo] = t1b, t2b, nn
    g = x[:, m - 3:m - 1]
    scale = 1.0 / np.sqrt(1.0 + (g * g).sum(axis=1))
    # II = -Hessian / sqrt(1 + |g|²): the minus makes convex (surface bending away from the
    # outward normal) positive
    II = -np.stack([x[:, 0], x[:, 1], x[:, 2]], axis=1) * (scale / r)[:, None]
    if cubic:
        C = -x[:, 3:7] / (r * r)
    else:
        C = np.zeros((nq, 4))
    degenerate = sup < (m + 3)
    II[degenerate] = 0.0
    C[degenerate] = 0.0
    return Jet(t1, t2, n, II, C, g, res, sup, degenerate)


# --- tensor algebra in tangent frames ------------------------------------------------------

def eig2(II: np.ndarray):
    """Principal curvatures k1 ≥ k2 and the angle φ of k1's direction from t1, for (e, f, g)."""
    e, f, g = II[:, 0], II[:, 1], II[:, 2]
    mean = 0.5 * (e + g)
    rad = np.hypot(0.5 * (e - g), f)
    phi = 0.5 * np.arctan2(2.0 * f, e - g)
    return mean + rad, mean - rad, phi


def normal_curvature(II: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """κ(w_θ) = wᵀ II w for w = (cos θ, sin θ)."""
    c, s = np.cos(theta), np.sin(theta)
    return II[:, 0] * c * c + 2.0 * II[:, 1] * c * s + II[:, 2] * s * s


def cubic_form(C: np.ndarray, theta) -> np.ndarray:
    """C(w, w, w) = a cos³θ + 3b cos²θ sinθ + 3c cosθ sin²θ + d sin³θ (θ broadcast over rows)."""
    c, s = np.cos(theta), np.sin(theta)
    a, b, cc, d = (C[:, k].reshape(-1, *([1] * (np.ndim(theta) - 1))) for k in range(4))
    c2, s2 = c * c, s * s
    return c * (a * c2 + (3.0 * cc) * s2) + s * ((3.0 * b) * c2 + d * s2)


def rotate_cubic(C: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(a, b, c, d) in the frame rotated by φ: e1' = (cos φ, sin φ), e2' = (−sin φ, cos φ)."""
    c, s = np.cos(phi), np.sin(phi)
    a, b, cc, d = C.T
    # multilinear C(x, y, z) evaluated on the new basis vectors
    x1, x2 = c, s            # e1'
    y1, y2 = -s, c           # e2'

    def form(p, q, r_):
        return (a * p[0] * q[0] * r_[0]
                + b * (p[0] * q[0] * r_[1] + p[0] * q[1] * r_[0] + p[1] * q[0] * r_[0])
                + cc * (p[0] * q[1] * r_[1] + p[1] * q[0] * r_[1] + p[1] * q[1] * r_[0])
                + d * p[1] * q[1] * r_[1])

    e1, e2 = (x1, x2), (y1, y2)
    return np.stack([form(e1, e1, e1), form(e1, e1, e2), form(e1, e2, e2), form(e2, e2, e2)], 1)


def embed(II: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """The 3×3 symmetric tensor e t1t1ᵀ + f (t1t2ᵀ + t2t1ᵀ) + g t2t2ᵀ, as (n, 3, 3)."""
    a, b = t1[:, :, None], t2[:, :, None]
    T = (II[:, 0, None, None] * a * t1[:, None, :]
         + II[:, 1, None, None] * (a * t2[:, None, :] + b * t1[:, None, :])
         + II[:, 2, None, None] * b * t2[:, None, :])
    return T


def project(T: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """(e, f, g) of a 3×3 tensor restricted to the frame (t1, t2)."""
    Tt1 = np.einsum("nij,nj->ni", T, t1)
    Tt2 = np.einsum("nij,nj->ni", T, t2)
    return np.stack([(t1 * Tt1).sum(1), (t2 * Tt1).sum(1), (t2 * Tt2).sum(1)], axis=1)


def principal_axis(T2: np.ndarray) -> np.ndarray:
    """Angle of the eigenvector of the largest eigenvalue of a symmetric 2×2 (e, f, g)."""
    return 0.5 * np.arctan2(2.0 * T2[:, 1], T2[:, 0] - T2[:, 2])


def _cubic_basis(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c ** 3, 3.0 * c * c * s, 3.0 * c * s * s, s ** 3])    # (4, n_theta)


def max_cubic_direction(C: np.ndarray, samples: int = 32, chunk: int = 65536):
    """The direction θ maximising C(w_θ, w_θ, w_θ), and the maximum.

    θ maximising C(w_θ, w_θ, w_θ) over [0, 2π) (C is odd, so this also maximises |C| over
    line directions), and the maximum.

    f(θ) = C(w_θ, w_θ, w_θ) is a trigonometric polynomial of harmonics 1 and 3: dense sampling
    picks the lobe, a parabolic step and one Newton step on
    f'(θ) = 3 C(w, w, w⊥) = 0 (f'' = 6 C(w, w⊥, w⊥) − 3 f, taken only where f'' < 0 and the step
    is under half a sample) polish it; equivalent to taking the best root of the cubic in sin²θ
    of §B2 without its spurious roots. One compiled pass per row
    (:func:`stelaevis.dor._curvature_kernels.max_cubic`); ``chunk`` is no longer used.
    """
    from stelaevis.dor import _curvature_kernels as ck
    th = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    B = np.ascontiguousarray(_cubic_basis(th))
    C = np.ascontiguousarray(C, dtype=np.float64)
    theta = np.empty(len(C))
    value = np.empty(len(C))
    ck.max_cubic(C, th, B, theta, value)          # one compiled pass per row (no (n, 32) array)
    return theta, value
