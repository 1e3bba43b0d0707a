"""Compiled loops of the streaming statistics pass (numba; cached on disk after the first run)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def face_pass(x, y, z, F, esum):
    """Half-edge sum, longest edge, area and vertex-id range of the faces ``F`` (k, 3).

    Coordinates from the float32 columns ``x, y, z`` (any stride); the half-edge sum is
    continued from ``esum`` one edge at a time in face order.
    """
    emax = 0.0
    area = 0.0
    lo = np.int64(1) << 62
    hi = np.int64(-1)
    for f in range(F.shape[0]):
        for j in range(3):
            a = F[f, j]
            b = F[f, (j + 1) % 3]
            lo = min(lo, a)
            hi = max(hi, a)
            d0 = np.float64(x[b]) - np.float64(x[a])
            d1 = np.float64(y[b]) - np.float64(y[a])
            d2 = np.float64(z[b]) - np.float64(z[a])
            ln = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            esum += ln
            emax = max(emax, ln)
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        e0 = np.float64(x[b]) - np.float64(x[a])
        e1 = np.float64(y[b]) - np.float64(y[a])
        e2 = np.float64(z[b]) - np.float64(z[a])
        g0 = np.float64(x[c]) - np.float64(x[a])
        g1 = np.float64(y[c]) - np.float64(y[a])
        g2 = np.float64(z[c]) - np.float64(z[a])
        n0 = e1 * g2 - e2 * g1
        n1 = e2 * g0 - e0 * g2
        n2 = e0 * g1 - e1 * g0
        area += 0.5 * np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    return esum, emax, area, lo, hi


@njit(cache=True)
def in_box(P, lo, hi):
    """Rows of ``P`` (k, 3) with lo <= p <= hi on every axis (bool (k,))."""
    out = np.empty(P.shape[0], dtype=np.bool_)
    for i in range(P.shape[0]):
        out[i] = (lo[0] <= P[i, 0] <= hi[0]) and (lo[1] <= P[i, 1] <= hi[1]) \
            and (lo[2] <= P[i, 2] <= hi[2])
    return out


@njit(cache=True)
def faces_touching(F, mask):
    """Faces (k, 3) with at least one corner where ``mask`` (bool per vertex) is set."""
    out = np.empty(F.shape[0], dtype=np.bool_)
    for f in range(F.shape[0]):
        out[f] = mask[F[f, 0]] or mask[F[f, 1]] or mask[F[f, 2]]
    return out


@njit(cache=True)
def lookup_rows(ids, lut, base):
    """``lut[ids - base]`` with -1 outside the table (ids: any shape, flattened)."""
    flat = ids.ravel()
    out = np.empty(flat.shape[0], dtype=np.int64)
    span = lut.shape[0]
    for i in range(flat.shape[0]):
        o = flat[i] - base
        out[i] = lut[o] if 0 <= o < span else -1
    return out.reshape(ids.shape)


@njit(cache=True)
def min_id_hist(F, nv, hist):
    """Add to ``hist`` the half-edges of ``F`` binned by their smaller vertex id.

    ``len(hist)`` equal bins over the ids 0..nv-1 (the sizes of the unique-edge buckets).
    """
    nb = hist.shape[0]
    for f in range(F.shape[0]):
        for j in range(3):
            a = F[f, j]
            b = F[f, (j + 1) % 3]
            lo = min(a, b)
            hist[lo * nb // nv] += 1


@njit(cache=True)
def edge_keys(F, v0, v1, span, out, n):
    """Append the half-edges of ``F`` whose smaller id is in [v0, v1) to ``out`` from row ``n``.

    Key: (smaller id − v0) × span + larger id (one int64 per undirected edge). Returns the new
    row count.
    """
    for f in range(F.shape[0]):
        for j in range(3):
            a = F[f, j]
            b = F[f, (j + 1) % 3]
            lo = min(a, b)
            if v0 <= lo < v1:
                out[n] = (lo - v0) * span + max(a, b)
                n += 1
    return n


@njit(cache=True)
def unique_edge_sum(keys, v0, span, x, y, z):
    """Sum and count of the lengths of the distinct keys of the sorted ``keys`` (see edge_keys).

    Coordinates from the float32 columns ``x, y, z`` (any stride), in float64.
    """
    s = 0.0
    count = 0
    prev = np.int64(-1)
    for i in range(keys.shape[0]):
        k = keys[i]
        if k == prev:
            continue
        prev = k
        a = k // span + v0
        b = k % span
        d0 = np.float64(x[b]) - np.float64(x[a])
        d1 = np.float64(y[b]) - np.float64(y[a])
        d2 = np.float64(z[b]) - np.float64(z[a])
        s += np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        count += 1
    return s, count


@njit(cache=True)
def unique_edge_lengths(keys, v0, span, x, y, z, out):
    """Lengths of the distinct keys of the sorted ``keys`` into ``out``; returns their count.

    As :func:`unique_edge_sum`, each length sqrt(dx² + dy² + dz²) summed left to right, the
    arithmetic of ``np.linalg.norm(..., axis=1)``.
    """
    count = 0
    prev = np.int64(-1)
    for i in range(keys.shape[0]):
        k = keys[i]
        if k == prev:
            continue
        prev = k
        a = k // span + v0
        b = k % span
        d0 = np.float64(x[b]) - np.float64(x[a])
        d1 = np.float64(y[b]) - np.float64(y[a])
        d2 = np.float64(z[b]) - np.float64(z[a])
        out[count] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        count += 1
    return count


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """Σ a[lo:lo+n] with numpy's pairwise summation (``np.add.reduce`` of a float64 array).

    Blocks of at most 128 with 8 accumulators, halves split at a multiple of 8: the same
    additions in the same order, hence the same value bit for bit.
    """
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            j = lo + i
            r0 += a[j]
            r1 += a[j + 1]
            r2 += a[j + 2]
            r3 += a[j + 3]
            r4 += a[j + 4]
            r5 += a[j + 5]
            r6 += a[j + 6]
            r7 += a[j + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return pairwise_sum(a, lo, n2) + pairwise_sum(a, lo + n2, n - n2)
