"""Compiled (numba) kernels of :mod:`stelaevis._core.meshutil`'s per-mesh passes.

Imported lazily, inside the meshutil functions, so ``import stelaevis`` never imports numba.
``@njit(cache=True)``, ``nogil``, no ``fastmath``, serial but for the bounded border distance
(each vertex decided by one thread): the results are the numpy code's (the unique edges and
their counts, the face normals, edge lengths, pseudo-normals' neighbours and the border
distances identical; the signed volume summed face by face, the angle-weighted normals to
arccos' last bit).
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange

# the threading-layer preference of the other parallel kernels (stelaevis._core._plane_kernels:
# Open3D's old TBB makes numba warn; GNU OpenMP is safe from several threads, and the border
# search runs on the first call's worker thread while the planes run on the caller's)
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]


@njit(cache=True, nogil=True)
def _half_edges_by_lower_vertex(F, n):  # pragma: no cover
    """The half-edges grouped by their smaller vertex (a counting sort, in face order).

    Returns ``(start, other, half)``: the half-edges of vertex v (as the smaller end) are
    ``start[v]:start[v + 1]``, ``other`` their larger vertex and ``half`` their index 3 f + k
    (edge k of face f runs from corner k to corner k + 1).
    """
    m = F.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            a, b = F[f, k], F[f, (k + 1) % 3]
            start[min(a, b) + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    pos = start[:-1].copy()
    other = np.empty(3 * m, dtype=np.int64)
    half = np.empty(3 * m, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            a, b = F[f, k], F[f, (k + 1) % 3]
            lo = min(a, b)
            other[pos[lo]] = max(a, b)
            half[pos[lo]] = 3 * f + k
            pos[lo] += 1
    return start, other, half


@njit(cache=True, nogil=True)
def unique_edges(F, n):  # pragma: no cover
    """Unique undirected edges (E, 2) sorted per row and lexicographically, and their counts.

    The half-edges are grouped by their smaller vertex (a counting sort), each group sorted
    by the other vertex: the order of ``np.unique`` on the keys min · n + max.
    """
    m = F.shape[0]
    start, other, _ = _half_edges_by_lower_vertex(F, n)
    uniq = np.empty((3 * m, 2), dtype=np.int64)
    counts = np.empty(3 * m, dtype=np.int64)
    ne = 0
    for v in range(n):
        s, e = start[v], start[v + 1]
        if e - s > 32:
            other[s:e] = np.sort(other[s:e])
        else:                       # insertion sort: a vertex has a handful of edges
            for i in range(s + 1, e):
                x = other[i]
                j = i - 1
                while j >= s and other[j] > x:
                    other[j + 1] = other[j]
                    j -= 1
                other[j + 1] = x
        j = s
        while j < e:
            k = j + 1
            while k < e and other[k] == other[j]:
                k += 1
            uniq[ne, 0] = v
            uniq[ne, 1] = other[j]
            counts[ne] = k - j
            ne += 1
            j = k
    return uniq[:ne].copy(), counts[:ne].copy()


@njit(cache=True, nogil=True)
def signed_volume(V, F, c):  # pragma: no cover
    """Σ (a − c)·((b − c) × (d − c)) / 6 over the faces (a, b, d), summed face by face."""
    total = 0.0
    for f in range(F.shape[0]):
        a0 = V[F[f, 0], 0] - c[0]
        a1 = V[F[f, 0], 1] - c[1]
        a2 = V[F[f, 0], 2] - c[2]
        b0 = V[F[f, 1], 0] - c[0]
        b1 = V[F[f, 1], 1] - c[1]
        b2 = V[F[f, 1], 2] - c[2]
        d0 = V[F[f, 2], 0] - c[0]
        d1 = V[F[f, 2], 1] - c[1]
        d2 = V[F[f, 2], 2] - c[2]
        total += a0 * (b1 * d2 - b2 * d1) + a1 * (b2 * d0 - b0 * d2) + a2 * (b0 * d1 - b1 * d0)
    return total / 6.0


@njit(cache=True, nogil=True)
def corner_angle(V, F, f, k):  # pragma: no cover
    """The angle (rad) at corner ``k`` of face ``f``, between its edges to corners k ± 1.

    The arithmetic of numpy's angle-weighted normals (the previous edge, corner k − 1 → k, as
    its ``e[:, k + 2]``): the one corner angle of the compiled kernels, so their normals agree
    to the bit.
    """
    p = F[f, k]
    q = F[f, (k + 1) % 3]
    s = F[f, (k + 2) % 3]
    e0 = V[q, 0] - V[p, 0]
    e1 = V[q, 1] - V[p, 1]
    e2 = V[q, 2] - V[p, 2]
    g0 = V[p, 0] - V[s, 0]
    g1 = V[p, 1] - V[s, 1]
    g2 = V[p, 2] - V[s, 2]
    la = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    lb = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    c = -(e0 * g0 + e1 * g1 + e2 * g2) / max(la * lb, 1e-300)
    return np.arccos(min(max(c, -1.0), 1.0))


@njit(cache=True, nogil=True)
def angle_weighted_normals(V, F, fn):  # pragma: no cover
    """Σ angle · face normal at each vertex, normalised (the corners summed in face order).

    The angle at corner k of face f lies between its edges to corners k + 1 and k − 1; the
    sums run over f, then k, as ``np.bincount(F.ravel(), weights=...)`` adds them.
    """
    n = V.shape[0]
    vn = np.zeros((n, 3))
    for f in range(F.shape[0]):
        for k in range(3):
            p = F[f, k]
            w = corner_angle(V, F, f, k)
            vn[p, 0] += w * fn[f, 0]
            vn[p, 1] += w * fn[f, 1]
            vn[p, 2] += w * fn[f, 2]
    out = np.empty((n, 3), dtype=np.float32)
    for v in range(n):
        ln = max(np.sqrt(vn[v, 0] ** 2 + vn[v, 1] ** 2 + vn[v, 2] ** 2), 1e-300)
        out[v, 0] = vn[v, 0] / ln
        out[v, 1] = vn[v, 1] / ln
        out[v, 2] = vn[v, 2] / ln
    return out


@njit(cache=True, nogil=True)
def opposite_faces(F, n):  # pragma: no cover
    """Per face and corner k the face across the edge opposite k, -1 if none.

    -1 on an open or non-manifold edge (only an edge used by exactly two faces pairs them).
    The half-edges are grouped by their smaller vertex (a counting sort, as
    :func:`unique_edges`); within a group, the half-edges of one larger vertex are an edge.
    """
    m = F.shape[0]
    start, other, half = _half_edges_by_lower_vertex(F, n)
    opp = np.full((m, 3), -1, dtype=np.int64)
    for v in range(n):
        s, e = start[v], start[v + 1]
        if e - s < 2:
            continue
        if e - s > 32:
            order = np.argsort(other[s:e], kind="mergesort") + s
            other[s:e] = other[order]
            half[s:e] = half[order]
        else:       # a stable insertion sort in place: a vertex has a handful of edges
            for i in range(s + 1, e):
                x, y = other[i], half[i]
                j = i - 1
                while j >= s and other[j] > x:
                    other[j + 1] = other[j]
                    half[j + 1] = half[j]
                    j -= 1
                other[j + 1] = x
                half[j + 1] = y
        i = s
        while i < e:
            k = i + 1
            while k < e and other[k] == other[i]:
                k += 1
            if k - i == 2:
                h1, h2 = half[i], half[i + 1]
                opp[h1 // 3, (h1 % 3 + 2) % 3] = h2 // 3
                opp[h2 // 3, (h2 % 3 + 2) % 3] = h1 // 3
            i = k
    return opp


@njit(cache=True, nogil=True, parallel=True)
def edge_sample_distance(V, A, B, K, ub, origin, c, dims):  # pragma: no cover
    """Distance from each vertex to the nearest sample of the segments (A, B), inf from ``ub``.

    Segment i carries the samples A + (j / K_i)(B − A), j = 0 … K_i (as
    :func:`stelaevis._core.meshutil.distance_to_boundary` places them); the nearest sample of
    a segment is one of the two around the vertex's projection on it. The segments are
    listed in the cells of size ``c`` (``dims`` per axis from ``origin``) that their boxes
    touch; a vertex visits the cells within ⌈ub / c⌉ of its own, skipping those whose box is
    no nearer than the nearest sample found so far.
    """
    ne = A.shape[0]
    d1, d2 = dims[1], dims[2]
    ncell = dims[0] * d1 * d2
    lo = np.empty((ne, 3), dtype=np.int64)
    hi = np.empty((ne, 3), dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(ne):
        for a in range(3):
            lo[i, a] = int(np.floor((min(A[i, a], B[i, a]) - origin[a]) / c))
            hi[i, a] = int(np.floor((max(A[i, a], B[i, a]) - origin[a]) / c))
        for x in range(lo[i, 0], hi[i, 0] + 1):
            for y in range(lo[i, 1], hi[i, 1] + 1):
                for z in range(lo[i, 2], hi[i, 2] + 1):
                    count[(x * d1 + y) * d2 + z + 1] += 1
    for q in range(ncell):
        count[q + 1] += count[q]
    pos = count[:-1].copy()
    items = np.empty(count[ncell], dtype=np.int64)
    for i in range(ne):
        for x in range(lo[i, 0], hi[i, 0] + 1):
            for y in range(lo[i, 1], hi[i, 1] + 1):
                for z in range(lo[i, 2], hi[i, 2] + 1):
                    q = (x * d1 + y) * d2 + z
                    items[pos[q]] = i
                    pos[q] += 1
    ub2 = ub * ub
    w = int(np.ceil(ub / c))            # cells a sample within ub can be away, per axis
    out = np.empty(V.shape[0])
    for p in prange(V.shape[0]):
        v0, v1, v2 = V[p, 0], V[p, 1], V[p, 2]
        cx = int(np.floor((v0 - origin[0]) / c))
        cy = int(np.floor((v1 - origin[1]) / c))
        cz = int(np.floor((v2 - origin[2]) / c))
        best = ub2                      # only samples nearer than ub count
        for x in range(max(cx - w, 0), min(cx + w, dims[0] - 1) + 1):
            bx = max(origin[0] + x * c - v0, v0 - origin[0] - (x + 1) * c, 0.0)
            if bx * bx >= best:
                continue                # no nearer sample in this slab of cells
            for y in range(max(cy - w, 0), min(cy + w, d1 - 1) + 1):
                by = max(origin[1] + y * c - v1, v1 - origin[1] - (y + 1) * c, 0.0)
                if bx * bx + by * by >= best:
                    continue
                for z in range(max(cz - w, 0), min(cz + w, d2 - 1) + 1):
                    bz = max(origin[2] + z * c - v2, v2 - origin[2] - (z + 1) * c, 0.0)
                    q = (x * d1 + y) * d2 + z
                    if count[q] == count[q + 1] or bx * bx + by * by + bz * bz >= best:
                        continue        # empty, or no nearer sample in this cell's box
                    for t in range(count[q], count[q + 1]):
                        i = items[t]
                        w0 = B[i, 0] - A[i, 0]
                        w1 = B[i, 1] - A[i, 1]
                        w2 = B[i, 2] - A[i, 2]
                        L2 = w0 * w0 + w1 * w1 + w2 * w2
                        k = K[i]
                        s = 0.0
                        if L2 > 0.0:
                            s = ((v0 - A[i, 0]) * w0 + (v1 - A[i, 1]) * w1
                                 + (v2 - A[i, 2]) * w2) / L2 * k
                        j0 = min(max(int(np.floor(s)), 0), k)
                        for j in range(j0, min(j0 + 1, k) + 1):
                            if j == k:
                                s0, s1, s2 = B[i, 0], B[i, 1], B[i, 2]
                            else:
                                tj = j / k
                                s0 = A[i, 0] + tj * w0
                                s1 = A[i, 1] + tj * w1
                                s2 = A[i, 2] + tj * w2
                            dd = (v0 - s0) ** 2 + (v1 - s1) ** 2 + (v2 - s2) ** 2
                            if dd < best:
                                best = dd
        out[p] = np.sqrt(best) if best < ub2 else np.inf
    return out


@njit(cache=True, nogil=True)
def edge_lengths(V, E):  # pragma: no cover
    """|V[E[i, 1]] − V[E[i, 0]]| per edge (the row norms numpy computes, in the same order)."""
    out = np.empty(E.shape[0])
    for i in range(E.shape[0]):
        a, b = E[i, 0], E[i, 1]
        d0 = V[a, 0] - V[b, 0]
        d1 = V[a, 1] - V[b, 1]
        d2 = V[a, 2] - V[b, 2]
        out[i] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return out


@njit(cache=True, nogil=True)
def face_cross(V, a, b, c):  # pragma: no cover
    """The cross product (b − a) × (c − a) of the points ``V[a], V[b], V[c]``.

    The components as ``np.cross`` forms them (twice the face's area-weighted normal): the one
    arithmetic of every per-face normal in the compiled kernels, so they agree to the bit.
    """
    u0 = V[b, 0] - V[a, 0]
    u1 = V[b, 1] - V[a, 1]
    u2 = V[b, 2] - V[a, 2]
    w0 = V[c, 0] - V[a, 0]
    w1 = V[c, 1] - V[a, 1]
    w2 = V[c, 2] - V[a, 2]
    return u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0


@njit(cache=True, nogil=True)
def face_normals(V, F):  # pragma: no cover
    """Unit normals (b − a) × (c − a) of the faces (a, b, c), zero on degenerate faces.

    The components as ``np.cross`` forms them, divided by their norm as numpy's row norm.
    """
    out = np.zeros((F.shape[0], 3))
    for f in range(F.shape[0]):
        n0, n1, n2 = face_cross(V, F[f, 0], F[f, 1], F[f, 2])
        ln = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if ln > 0:
            out[f, 0] = n0 / ln
            out[f, 1] = n1 / ln
            out[f, 2] = n2 / ln
    return out


@njit(cache=True, nogil=True)
def vertex_normal_sums(V, F, n):  # pragma: no cover
    """Σ of the area-weighted face normals (b − a) × (c − a) at each of the ``n`` vertices.

    The sums ``np.add.at`` forms in :func:`stelaevis._core.meshutil.vertex_normals`, in its
    order: corner 0 of every face in face order, then corner 1, then corner 2 (each face's
    normal formed again per corner, as ``np.cross`` forms it), so the same numbers; no (M, 3)
    temporaries.
    """
    vn = np.zeros((n, 3))
    for k in range(3):
        for f in range(F.shape[0]):
            n0, n1, n2 = face_cross(V, F[f, 0], F[f, 1], F[f, 2])
            v = F[f, k]
            vn[v, 0] += n0
            vn[v, 1] += n1
            vn[v, 2] += n2
    return vn
