"""Private kernels of the curvature module: padded ball neighbourhoods, weighted quadric/cubic
("jet") fits in a metric radius, and the small algebra of 2-tensors and 3-tensors in tangent frames.

ALGORITHMS.md §B0.5 and §B1. Everything works on numpy arrays in mm, in chunks sized so the
per-chunk work arrays stay in the allocator's cache (a few MB), which matters more for speed here
than the arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from stelaevis.neighbours import tangent_frame
from stelaevis.progress import chunked

# monomials of the fit, in the scaled coordinates U = u/r, V = v/r
QUADRIC_TERMS = 6    # U²/2, UV, V²/2, U, V, 1
CUBIC_TERMS = 10     # U²/2, UV, V²/2, U³/6, U²V/2, UV²/2, V³/6, U, V, 1


@dataclass
class Ball:
    """Padded neighbourhoods: ``idx`` (N, K) int32 vertex ids (``N``: none), ``dist`` (N, K)
    distances (inf where missing), the ball ``radius`` and whether the K cap truncated some balls
    (then those balls hold the K nearest vertices, a slightly smaller radius)."""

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
         chunk: int = 65536, prog=None) -> Ball:
    """Neighbours of each query point within ``radius`` (self included), padded to K columns.

    K = min(k_max, 1.15 × the expected count of a flat disc + 4). When the expected count exceeds
    the cap (a large radius on a dense mesh) the neighbours are drawn from a fixed random subset
    of the points (seed 0) of density k_max / count, so the ball keeps its radius; on patches
    denser than average the cap keeps the K nearest (their Gaussian weights at the rim are
    already below 0.14). With ``normals``, neighbours whose normal has a dot product
    ≤ ``facing`` with the query's are dropped (keeps the far side of thin parts out, §0.3 i).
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
    search = _searcher(base_pts, radius, k)
    idx = np.empty((len(Q), k), dtype=np.int32 if len(P) < 2 ** 31 - 1 else np.int64)
    dist = np.empty((len(Q), k), dtype=np.float32)
    if normals is not None:
        Np = np.vstack([np.asarray(normals, dtype=np.float32), np.zeros((1, 3), np.float32)])
        QN = Np[:-1] if query_normals is None else np.asarray(query_normals, dtype=np.float32)
        ncols = [np.ascontiguousarray(Np[:, j]) for j in range(3)]   # 1-D gathers are faster
    for s in chunked(len(Q), chunk, prog):
        d, i = search(Q[s])
        if lookup is not None:
            i = lookup[i]
        if normals is not None:
            qn = QN[s]
            dots = ncols[0][i] * qn[:, 0, None]
            dots += ncols[1][i] * qn[:, 1, None]
            dots += ncols[2][i] * qn[:, 2, None]
            d[dots <= facing] = np.inf
        idx[s] = i
        dist[s] = d
    truncated = float(np.mean(np.isfinite(dist[:, -1]))) if k else 0.0
    return Ball(idx, dist, float(radius), truncated)


def _searcher(P: np.ndarray, radius: float, k: int):
    """``query(Q) -> (dist (q, k) float32, inf where missing; idx (q, k), len(P) where missing)``
    for the k nearest points of ``P`` within ``radius``.

    Open3D's multithreaded hybrid search (2.4× faster than ``cKDTree.query`` on 1 M points,
    measured here) on float32 coordinates centred on the points' mean (search only; the fits
    use float64); cKDTree if Open3D is unavailable.
    """
    n = len(P)
    try:
        import open3d.core as o3c

        origin = P.mean(axis=0)
        nns = o3c.nns.NearestNeighborSearch(o3c.Tensor(np.ascontiguousarray(
            (P - origin).astype(np.float32))))
        if not nns.hybrid_index(float(radius)):
            raise RuntimeError("hybrid index failed")

        def query(Q):
            q = o3c.Tensor(np.ascontiguousarray((Q - origin).astype(np.float32)))
            i, d2, _ = nns.hybrid_search(q, float(radius), int(k))
            i = i.numpy()
            d = np.sqrt(d2.numpy(), dtype=np.float32)
            miss = i < 0
            i[miss] = n
            d[miss] = np.inf
            return d, i

        return query
    except (ImportError, RuntimeError, AttributeError):
        tree = cKDTree(P)

        def query(Q):
            d, i = tree.query(Q, k=k, distance_upper_bound=radius, workers=-1)
            return (np.asarray(d, dtype=np.float32).reshape(len(Q), k),
                    np.asarray(i).reshape(len(Q), k))

        return query


@dataclass
class Jet:
    """Per-point local fit: frame (t1, t2, n), second fundamental form ``II`` (n, 3) as
    (e, f, g) of [[e, f], [f, g]] in (t1, t2), derivative tensor ``C`` (n, 4) = (a, b, c, d)
    (zeros for the quadric), fitted slope ``g`` (n, 2), RMS residual (mm), support (points with
    weight), degenerate flag. Sign: outward normals, convex > 0."""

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
    """Index maps from the weighted moments S_ab = Σ w U^a V^b to the normal matrix M_pq and
    from T_ab = Σ w Z U^a V^b to the right-hand side b_p (M_pq = c_p c_q S_{a_p+a_q, b_p+b_q})."""
    mono = _MONOMIALS[cubic]
    a = np.array([t[0] for t in mono])
    b = np.array([t[1] for t in mono])
    c = np.array([t[2] for t in mono])
    return a[:, None] + a[None, :], b[:, None] + b[None, :], np.outer(c, c), a, b, c


def _fit_rows(Pc, Ppad, nb: Ball, rows, n0, cubic, weights, chunk, prog, sub: int = 1024):
    """Fit at ``rows`` (indices into the query set) with frames built on normals ``n0``.

    The normal equations are assembled from weighted moments: S_ab = Σ_k w_k U_k^a V_k^b
    (a + b ≤ 2·degree) and T_ab = Σ_k w_k Z_k U_k^a V_k^b (a + b ≤ degree), since every entry
    of AᵀWA and AᵀWz is one of them times the monomials' constants (28 + 10 sums over the
    neighbours for the cubic instead of 55 + 10 products of the design matrix). The sums run in
    float32 over ``sub``-row blocks (small enough to stay in cache) in a fixed order (numpy's C
    einsum, no BLAS), so repeated runs are bit-identical; the solve is a float64 Cholesky
    vectorised over the ``chunk`` rows (:func:`solve_spd`).
    """
    deg = 3 if cubic else 2
    ia, ib, cc, pa, pb, pc = _moment_maps(cubic)
    m = len(pa)
    r = nb.radius
    inv2s2 = np.float32(1.0 / (2.0 * (0.5 * r) ** 2))       # Gaussian weights, σ = r/2
    cap = np.float32(3.0 * r)
    nr = len(rows)
    out_x = np.zeros((nr, m))
    out_res = np.zeros(nr)
    out_sup = np.zeros(nr)
    t1a, t2a = tangent_frame(n0)
    Fr_all = np.stack([t1a, t2a, n0], axis=2) * (1.0 / r)      # (n, 3, 3) columns t1 t2 n, /r
    diag = np.arange(m)
    cols = [np.ascontiguousarray(Ppad[:, k]) for k in range(3)]   # gathers of 1-D columns
    pairs = [(a, b) for a in range(2 * deg + 1) for b in range(2 * deg + 1 - a)]
    zpairs = [(a, b) for a in range(deg + 1) for b in range(deg + 1 - a)]
    for s in chunked(nr, chunk, prog):
        c = s.stop - s.start
        S = np.zeros((c, 2 * deg + 1, 2 * deg + 1))
        T = np.zeros((c, deg + 1, deg + 1))
        zz = np.empty(c)
        for j0 in range(0, c, sub):
            q = slice(s.start + j0, min(s.start + j0 + sub, s.stop))
            o = slice(j0, j0 + q.stop - q.start)
            rw = rows[q]
            I = nb.idx[rw]
            X = [col[I] - Pc[rw, k, None] for k, col in enumerate(cols)]   # 3 × (c, K)
            Fq = Fr_all[q]
            U, V, Z = ((X[0] * Fq[:, 0, None, j] + X[1] * Fq[:, 1, None, j]
                        + X[2] * Fq[:, 2, None, j]).astype(np.float32) for j in range(3))
            d = nb.dist[rw]
            w = np.exp(-np.square(np.minimum(d, cap)) * inv2s2)
            w[~np.isfinite(d)] = 0.0
            if weights is not None:
                w *= weights[I]
            Up = [w]                                                # w U^a
            Vp = [None]                                             # V^b
            for a in range(1, 2 * deg + 1):
                Up.append(Up[-1] * U)
                Vp.append(V if a == 1 else Vp[-1] * V)
            for a, b in pairs:
                S[o, a, b] = Up[a].sum(axis=1) if b == 0 else np.einsum("ck,ck->c", Up[a], Vp[b])
            wz = [u * Z for u in Up[:deg + 1]]
            for a, b in zpairs:
                T[o, a, b] = wz[a].sum(axis=1) if b == 0 else np.einsum("ck,ck->c", wz[a], Vp[b])
            zz[o] = np.einsum("ck,ck->c", wz[0], Z)
            out_sup[o.start + s.start:o.stop + s.start] = (w > 1e-3).sum(axis=1)
        M = S[:, ia, ib] * cc
        b = T[:, pa, pb] * pc                                                # (c, m)
        sw = S[:, 0, 0]
        M[:, diag, diag] += (1e-7 * np.maximum(sw, 1e-30))[:, None]
        x = solve_spd(M, b)
        sse = zz - 2.0 * (x * b).sum(1) + np.einsum("cp,cpq,cq->c", x, M, x)
        out_x[s] = x
        out_res[s] = r * np.sqrt(np.maximum(sse, 0.0) / np.maximum(sw, 1e-30))
    return out_x, out_res, out_sup, t1a, t2a


def solve_spd(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = M⁻¹ b for a stack of symmetric positive-definite systems M (c, m, m), b (c, m).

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
    """Weighted least-squares fit of z = ½(a u² + 2b uv + c v²) [+ ⅙(p u³ + 3q u²v + 3s uv² + t v³)]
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
    Pc = P - origin
    Qc = Q - origin
    Ppad = np.vstack([Pc, np.zeros((1, 3))])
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
    """θ maximising C(w_θ, w_θ, w_θ) over [0, 2π) (C is odd, so this also maximises |C| over
    line directions), and the maximum.

    f(θ) = C(w_θ, w_θ, w_θ) is a trigonometric polynomial of harmonics 1 and 3: dense sampling
    (one small matrix product) picks the lobe, a parabolic step and one Newton step on
    f'(θ) = 3 C(w, w, w⊥) = 0 (f'' = 6 C(w, w⊥, w⊥) − 3 f, taken only where f'' < 0 and the step
    is under half a sample) polish it; equivalent to taking the best root of the cubic in sin²θ
    of §B2 without its spurious roots.
    """
    th = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    B = _cubic_basis(th)
    n = len(C)
    theta = np.empty(n)
    step = 2.0 * np.pi / samples
    for i in range(0, n, chunk):
        vals = C[i:i + chunk] @ B                                  # (c, samples)
        k = np.argmax(vals, axis=1)
        rows = np.arange(len(k))
        f0 = vals[rows, k]
        fm = vals[rows, (k - 1) % samples]
        fp = vals[rows, (k + 1) % samples]
        den = fm - 2.0 * f0 + fp
        shift = 0.5 * (fm - fp) / np.where(den != 0, den, 1.0)
        shift[den == 0] = 0.0
        theta[i:i + chunk] = th[k] + np.clip(shift, -0.5, 0.5) * step
    # one Newton step
    a, b, cc, d = C[:, 0], C[:, 1], C[:, 2], C[:, 3]
    c, s = np.cos(theta), np.sin(theta)
    c2, s2 = c * c, s * s
    f = c * (a * c2 + 3.0 * cc * s2) + s * (3.0 * b * c2 + d * s2)
    g = -a * c2 * s + b * (c2 * c - 2.0 * c * s2) + cc * (2.0 * c2 * s - s2 * s) + d * s2 * c
    h = a * c * s2 + b * (s2 * s - 2.0 * c2 * s) + cc * (c2 * c - 2.0 * c * s2) + d * s * c2
    fpp = 6.0 * h - 3.0 * f                                       # f' = 3 g
    dt = -3.0 * g / np.where(fpp < 0, fpp, -1.0)
    ok = (fpp < 0) & (np.abs(dt) < 0.5 * step)
    theta = np.where(ok, theta + dt, theta)
    return theta, cubic_form(C, theta)
