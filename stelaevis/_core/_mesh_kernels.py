"""Compiled (numba) kernels of :mod:`stelaevis._core.meshutil`'s per-mesh passes.

Imported lazily, inside the meshutil functions, so ``import stelaevis`` never imports numba.
``@njit(cache=True)``, ``nogil``, no ``fastmath``, serial: the results are the numpy code's
(the unique edges and their counts identical; the signed volume summed face by face).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def unique_edges(F, n):  # pragma: no cover
    """Unique undirected edges (E, 2) sorted per row and lexicographically, and their counts.

    The half-edges are grouped by their smaller vertex (a counting sort), each group sorted
    by the other vertex: the order of ``np.unique`` on the keys min · n + max.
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
    for f in range(m):
        for k in range(3):
            a, b = F[f, k], F[f, (k + 1) % 3]
            lo = min(a, b)
            other[pos[lo]] = max(a, b)
            pos[lo] += 1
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
