"""Gaussian smoothing of per-vertex vectors on a voxel grid, and the crease buckets (§B5 steps 0-1).

:func:`smooth_normals` sums area-weighted normals (or any vectors) with Gaussian weights of a
Euclidean scale in O(N + voxels), keeping the far side of thin objects out; :func:`crease_buckets`
finds the faces of a block joined by sharp edges, which are then never smoothed together.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from stelaevis.relief._mesh import normalise

TRUNCATE = 4.0                 # Gaussian truncated at 4 sigma


def facing_bucket(N: np.ndarray) -> np.ndarray:
    """Dominant-axis normal bucket 0..5 (axis*2 + positive)."""
    ax = np.argmax(np.abs(N), axis=1)
    pos = N[np.arange(len(N)), ax] > 0
    return ax * 2 + pos.astype(np.int64)


def _grid_spec(V: np.ndarray, sigma: float, max_voxels: int):
    """Voxel size (sigma/2, enlarged to fit ``max_voxels``), origin and shape of the grid."""
    lo, hi = V.min(axis=0), V.max(axis=0)
    h = sigma / 2.0
    for _ in range(60):
        pad = int(np.ceil(TRUNCATE * sigma / h)) + 2
        shape = np.floor((hi - lo) / h).astype(np.int64) + 2 + 2 * pad
        if int(np.prod(shape)) <= max_voxels:
            break
        h *= 1.15
    origin = lo - pad * h
    return h, origin, tuple(int(s) for s in shape)


class Grid:
    """Voxel grid of one Gaussian scale: trilinear splat/gather indices of every vertex."""

    def __init__(self, V: np.ndarray, sigma: float, max_voxels: int):
        h, origin, shape = _grid_spec(V, float(sigma), max_voxels)
        self.h, self.shape = h, shape
        self.nvox = int(np.prod(shape))
        # Gaussian of the grid: splat + gather add 2 tents of variance h^2/6 per axis
        self.sg = np.sqrt(max(sigma ** 2 - h ** 2 / 3.0, (0.25 * sigma) ** 2)) / h
        P = (V - origin) / h
        i0 = np.floor(P).astype(np.int64)
        f = P - i0
        base = np.ravel_multi_index((i0[:, 0], i0[:, 1], i0[:, 2]), shape)
        sx, sy, _ = shape[1] * shape[2], shape[2], 1
        offs, ws = [], []
        for a in (0, 1):
            wa = f[:, 0] if a else 1.0 - f[:, 0]
            for b in (0, 1):
                wb = wa * (f[:, 1] if b else 1.0 - f[:, 1])
                for c in (0, 1):
                    offs.append(a * sx + b * sy + c)
                    ws.append(wb * (f[:, 2] if c else 1.0 - f[:, 2]))
        self.i0 = i0
        self.f = f
        self.flat = base[:, None] + np.array(offs, dtype=np.int64)[None, :]   # (N, 8)
        self.w = np.stack(ws, axis=1)                                        # (N, 8)
        self._flat_r = self.flat.ravel()
        self._w_r = self.w.ravel()

    def convolve(self, X: np.ndarray) -> list[np.ndarray]:
        """Separable Gaussian convolution of the splatted vectors ``X`` on the grid."""
        out = []
        for k in range(X.shape[1]):
            vals = np.repeat(X[:, k], 8) * self._w_r
            g = np.bincount(self._flat_r, weights=vals, minlength=self.nvox)
            g = g.reshape(self.shape).astype(np.float32)
            out.append(ndimage.gaussian_filter(g, self.sg, truncate=TRUNCATE, mode="constant"))
        return out

    def convolve_gather_cropped(self, X: np.ndarray, src: np.ndarray,
                                dst: np.ndarray) -> np.ndarray:
        """Sums of the vectors of rows ``src``, read at rows ``dst``.

        Sums of the vectors of rows ``src`` only, read at rows ``dst``, on the sub-grid
        around ``src`` (a side of a block is a thin slab of the block's bounding box).
        """
        out = np.zeros((len(dst), X.shape[1]))
        if len(src) == 0 or len(dst) == 0:
            return out
        reach = int(np.ceil(TRUNCATE * self.sg)) + 1
        shape = np.array(self.shape)
        lo = np.maximum(self.i0[src].min(axis=0) - reach, 0)
        hi = np.minimum(self.i0[src].max(axis=0) + 2 + reach, shape)
        sub = tuple(int(v) for v in hi - lo)
        sx, sy = sub[1] * sub[2], sub[2]
        offs = np.array([a * sx + b * sy + c for a in (0, 1) for b in (0, 1) for c in (0, 1)])
        il = self.i0[src] - lo
        fl = np.ravel_multi_index((il[:, 0], il[:, 1], il[:, 2]), sub)[:, None] + offs
        ins = np.all((self.i0[dst] >= lo) & (self.i0[dst] + 1 < hi), axis=1)
        d = dst[ins]
        dl = self.i0[d] - lo
        fd = np.ravel_multi_index((dl[:, 0], dl[:, 1], dl[:, 2]), sub)[:, None] + offs
        wd = self.w[d]
        nsub = int(np.prod(sub))
        for k in range(X.shape[1]):
            vals = (X[src, k][:, None] * self.w[src]).ravel()
            g = np.bincount(fl.ravel(), weights=vals, minlength=nsub)
            g = ndimage.gaussian_filter(g.reshape(sub).astype(np.float32), self.sg,
                                        truncate=TRUNCATE, mode="constant").ravel()
            out[ins, k] = np.einsum("ij,ij->i", g[fd], wd)
        return out

    def gather(self, grids, rows: np.ndarray | None = None) -> np.ndarray:
        """Read the convolved ``grids`` back at the vertices (all, or ``rows``)."""
        f = self.flat if rows is None else self.flat[rows]
        ww = self.w if rows is None else self.w[rows]
        return np.stack([np.einsum("ij,ij->i", g.ravel()[f], ww) for g in grids], axis=1)


def smooth_normals(
    V: np.ndarray,
    vectors: np.ndarray,
    sigma: float,
    *,
    normals: np.ndarray | None = None,
    max_voxels: int = 12_000_000,
    grid: Grid | None = None,
    buckets: np.ndarray | None = None,
    allow: np.ndarray | None = None,
) -> np.ndarray:
    """Gaussian-weighted sums ``S(x_i) = sum_j g_sigma(|x_i - x_j|) v_j`` for every vertex.

    Parameters
    ----------
    V : (N, 3) vertices, mm.
    vectors : (N, 3) per-vertex vectors, typically area x unit normal (zero to leave a vertex
        out of the smoothing).
    sigma : float
        Gaussian scale in mm (Euclidean, in 3-D).
    normals : (N, 3), optional
        Unit vertex normals (fallback where the smoothed sum vanishes). Vertices are put in six
        buckets by the dominant axis of their *smoothed* normal; where two opposite buckets come
        within ``4 sigma`` of each other, each one's contribution is subtracted from the other's
        sums, which keeps the far side of a thin object out (the facing walls of a groove share
        their face's bucket and are kept). Default: ``vectors`` themselves.
    max_voxels : int
        Grid budget; the voxel is enlarged beyond ``sigma / 2`` when the bounding box needs more.
    grid : optional
        A grid built for these vertices and this sigma (reused between passes).
    buckets : (N,) int, optional
        Facing buckets 0..5 to use instead of those of the smoothed ``vectors`` (needed when
        the vectors are not normals, e.g. heights and weights).
    allow : (6, 6) bool, optional
        Crease-aware smoothing (with ``buckets``): a vertex of bucket ``p`` sums only the
        vertices of the buckets ``q`` with ``allow[p, q]`` (one grid convolution per bucket
        present). :func:`crease_buckets` builds it so that the faces of a block joined by a
        sharp edge never mix, while a smooth surface that turns across buckets (a cylinder)
        still does.

    Returns
    -------
    (N, 3) unnormalised sums (normalise them to get the base normals).

    Notes
    -----
    The vectors are splatted trilinearly onto a voxel grid of size ``h = sigma / 2``, the grid is
    convolved with a separable Gaussian of ``sigma_g^2 = sigma^2 - h^2 / 3`` (``scipy.ndimage``,
    float32) and read back trilinearly at the vertices. Splat and read-back are each a tent kernel
    of variance ``h^2 / 6`` per axis, so the effective kernel has variance ``sigma^2`` per axis and
    is Gaussian to second order; the cost is O(N + voxels) whatever ``sigma`` is (a direct sum
    over a 10 mm ball at 0.5 mm spacing would touch ~5000 neighbours per vertex). Measured
    against the exact sum on the 20 mm raised square (sigma = 8 mm): normals within 0.1 degree
    (mean 0.01 degree), plateau heights equal to 1e-3 mm.
    """
    V = np.asarray(V, dtype=np.float64)
    X = np.asarray(vectors, dtype=np.float64)
    Nn = X if normals is None else np.asarray(normals, dtype=np.float64)
    G = grid if grid is not None else Grid(V, sigma, max_voxels)
    if allow is not None and buckets is not None and not np.all(allow):
        b = np.asarray(buckets, dtype=np.int64)
        S = np.zeros_like(X)
        for q in np.flatnonzero(np.bincount(b, minlength=6) > 0):
            dst = np.flatnonzero(allow[b, q])
            if len(dst) == 0:
                continue
            S[dst] += G.convolve_gather_cropped(X, np.flatnonzero(b == q), dst)
        return S
    S = G.gather(G.convolve(X))
    # far side of thin objects: subtract the opposite-facing bucket where it comes close. The
    # buckets follow the smoothed normals (not the raw ones), so the facing walls of a groove
    # stay in their face's bucket; only sheets facing away from each other are separated.
    if buckets is None:
        b = facing_bucket(np.where(np.linalg.norm(S, axis=1, keepdims=True) > 0, S, Nn))
    else:
        b = np.asarray(buckets, dtype=np.int64)
    present = np.bincount(b, minlength=6) > 0
    reach = int(np.ceil(TRUNCATE * G.sg))
    for bb in (0, 2, 4):
        opp = bb + 1
        if not (present[bb] and present[opp]):
            continue
        occ_b = np.zeros(G.nvox, dtype=bool)
        occ_b[G.flat[b == bb, 0]] = True
        occ_o = np.zeros(G.nvox, dtype=bool)
        occ_o[G.flat[b == opp, 0]] = True
        near = ndimage.binary_dilation(occ_b.reshape(G.shape), iterations=reach)
        if not (near.ravel() & occ_o).any():
            continue
        for src, dst in ((bb, opp), (opp, bb)):
            rows = np.flatnonzero(b == dst)
            S[rows] -= G.gather(G.convolve(X * (b == src)[:, None]), rows)
    return S


def crease_buckets(
    V: np.ndarray,
    E: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    sigma: float,
    *,
    angle: float = 30.0,
    grid: Grid | None = None,
    full: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Normal buckets and which of them may be smoothed together (sharp edges of a block).

    Every vertex goes to one of six buckets by the dominant axis of its normal smoothed at
    ``sigma`` (so relief walls stay with their face). Each bucket is then smoothed on its own;
    across the mesh edges that join two buckets ``p`` and ``q`` the angle between the two
    one-bucket normals is measured, and when its median exceeds ``angle`` degrees the edge
    between the buckets is a crease: ``allow[p, q] = False``. On a block with 90 degree edges
    the front, sides and back are then separate patches; on a smooth surface that turns across
    buckets (a cylinder) the one-bucket normals agree across the bucket border and the
    buckets keep mixing. Opposite buckets never mix (the far side of a thin object).

    Returns
    -------
    buckets : (N,) int 0..5, and ``allow`` (6, 6) bool, or None when no crease was found (the
    plain smoothing applies).
    """
    vec = normals * areas[:, None]
    G = grid if grid is not None else Grid(V, sigma, 12_000_000)
    S = full if full is not None else smooth_normals(V, vec, sigma, normals=normals, grid=G)
    b = facing_bucket(np.where(np.linalg.norm(S, axis=1, keepdims=True) > 0, S, normals))
    cross = b[E[:, 0]] != b[E[:, 1]]
    if not cross.any():
        return b, None
    own = normalise(smooth_normals(V, vec, sigma, grid=G, buckets=b,
                                    allow=np.eye(6, dtype=bool)))
    Ec = E[cross]
    cosang = np.einsum("ij,ij->i", own[Ec[:, 0]], own[Ec[:, 1]])
    p, q = b[Ec[:, 0]], b[Ec[:, 1]]
    key = np.minimum(p, q) * 6 + np.maximum(p, q)
    allow = np.ones((6, 6), dtype=bool)
    for k in range(6):
        allow[2 * (k // 2) + (1 - k % 2), k] = False   # opposite buckets
    found = False
    lim = np.cos(np.radians(angle))
    for kk in np.unique(key):
        med = float(np.median(cosang[key == kk]))
        if med < lim:
            allow[kk // 6, kk % 6] = allow[kk % 6, kk // 6] = False
            found = True
    if not found:
        return b, None
    # vertices of the crease band: the bucket whose one-bucket normal (with support there)
    # agrees best with the vertex's own normal (a side vertex next to the top edge whose
    # smoothed normal leaned to the top would otherwise be integrated with the top)
    present = np.flatnonzero(np.bincount(b, minlength=6) > 0)
    Sq = np.zeros((len(present), len(V), 3))
    for k, q in enumerate(present):
        Sq[k] = G.convolve_gather_cropped(vec, np.flatnonzero(b == q), np.arange(len(V)))
    mag = np.linalg.norm(Sq, axis=2)
    score = np.einsum("kij,ij->ki", Sq, normals) / np.maximum(mag, 1e-300)
    ok = (mag >= 0.1 * mag.max(axis=0)) & ~allow[b][:, present].T
    ok[np.searchsorted(present, b), np.arange(len(V))] = True
    score[~ok] = -np.inf
    b = connected_to_bucket(b, present[np.argmax(score, axis=0)], E)
    return b, allow


def connected_to_bucket(old: np.ndarray, new: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Keep a vertex's new bucket only where it joins that bucket's own vertices.

    ``new`` moves the vertices of a crease band to the face whose normal they match. A vertex
    keeps its move only when a mesh path through vertices moved to (or already in) the same
    bucket joins it to a vertex that was in that bucket before: the band along a block's edge.
    The steep walls of a carving or a raised letter on the face, whose own normals also match a
    nearby side, are surrounded by the face's base and stay with the face (else they are cut
    out of the face's integration and come out as false relief).
    """
    from scipy.sparse import coo_matrix, csgraph

    moved = new != old
    if not moved.any():
        return new
    n = len(old)
    same = new[E[:, 0]] == new[E[:, 1]]
    Es = E[same]
    W = coo_matrix((np.ones(len(Es)), (Es[:, 0], Es[:, 1])), shape=(n, n))
    _, lab = csgraph.connected_components(W, directed=False)
    anchored = np.zeros(lab.max() + 1, dtype=bool)
    anchored[lab[new == old]] = True
    return np.where(anchored[lab], new, old)
