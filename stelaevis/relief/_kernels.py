"""Compiled (numba) kernels of the voxel-grid smoothing (:mod:`stelaevis.relief.smoothing`).

The trilinear splat of per-vertex values onto a voxel grid, the trilinear read-back, and the
separable Gaussian of the grid. Imported lazily, inside the :class:`~stelaevis.relief.smoothing.
Grid` methods that use them, so ``import stelaevis`` never imports numba. Every kernel is
``@njit(cache=True, nogil=True)`` (compiled once per install, loaded from the cache in later
processes; ``nogil``: two Python threads run them at once, as the scale-space's ladder does,
:data:`stelaevis.relief.scale.SCALE_THREADS`); no ``fastmath``.

* :func:`splat` adds the vertices' values in vertex order into a float64 grid, with the tent
  weights computed as the numpy code did (``((1 - fx) (1 - fy)) (1 - fz)`` ...): the same sums
  as ``np.bincount`` over the (N, 8) corner lists, without those lists.
* :func:`gather` reads the grids back, one vertex per row (parallel over rows: the result does
  not depend on the number of threads).
* :func:`gauss_axis` is one 1-D pass of ``scipy.ndimage.gaussian_filter`` (``mode="constant"``,
  the same normalised kernel, sums in float64 with the symmetric taps paired as scipy does),
  computed only where it can be non-zero: a line whose input is zero gives zero, and a line's
  output is zero beyond ``radius`` voxels of its first and last non-zero input. On the thin
  shell of a scanned surface in its bounding box most lines of the first passes are empty.
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange

# OpenMP first (see stelaevis.dor._curvature_kernels): Open3D loads a TBB older than numba's
# TBB layer accepts. Set before any parallel kernel runs; a user's setting wins.
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]


@njit(cache=True, nogil=True, inline="always")
def _u(i):
    """``i`` (>= 0) as an unsigned index: numba then leaves out the negative-index wraparound.

    Every voxel and row index the kernels below form is >= 0 (the grids' margins and the
    guards see to it); indexing with the unsigned value reads and writes the same element,
    without the test and select that a signed index costs per access (the splat of the 1 M
    vertex stela at 12.7 mm, one thread: 13.6-17.3 ms CPU against 21.9-22.4 ms, 13:00 UTC,
    load 4.0). The same values.
    """
    return np.uint64(i)


@njit(cache=True, nogil=True)
def locate(V, origin, h, i0, f):
    """Lower corner voxel ``i0 = floor((V - origin) / h)`` and position ``f`` in it, per vertex."""
    for i in range(V.shape[0]):
        for d in range(3):
            p = (V[i, d] - origin[d]) / h
            k = np.floor(p)
            i0[i, d] = np.int64(k)
            f[i, d] = p - k


@njit(cache=True, nogil=True)
def splat(i0, f, x, rows, lo, grid):
    """Add ``x[i] * tent weights`` of the rows ``rows`` into ``grid`` (float64, 3-D).

    ``i0`` (N, 3) lower corner voxel, ``f`` (N, 3) fractional position, ``lo`` (3,) the grid's
    offset in the voxel indices of ``i0``. Zero values are skipped (adding 0 changes no sum).
    """
    for t in range(rows.shape[0]):
        i = _u(rows[t])
        v = x[i]
        if v == 0.0:
            continue
        a = i0[i, 0] - lo[0]
        b = i0[i, 1] - lo[1]
        c = i0[i, 2] - lo[2]
        fx = f[i, 0]
        fy = f[i, 1]
        fz = f[i, 2]
        for da in range(2):
            wa = fx if da else 1.0 - fx
            for db in range(2):
                wb = wa * (fy if db else 1.0 - fy)
                for dc in range(2):
                    w = wb * (fz if dc else 1.0 - fz)
                    grid[_u(a + da), _u(b + db), _u(c + dc)] += v * w


def threads() -> int:
    """The number of threads numba's parallel kernels run on (``NUMBA_NUM_THREADS``...)."""
    return int(numba.get_num_threads())


@njit(cache=True, nogil=True, parallel=True)
def splat_slabs(i0, f, x, rows, lo, grid, nslab):
    """:func:`splat` on ``nslab`` threads, each adding into its own slab of axis 0.

    Every thread walks all the rows in order and adds only the corners that fall in its slab
    (``[t n0 / nslab, (t + 1) n0 / nslab)``): each voxel gets the same terms in the same
    (vertex) order as :func:`splat` gives it, so the same sums, whatever ``nslab``.
    """
    n0 = grid.shape[0]
    for s in prange(nslab):
        s0 = (s * n0) // nslab
        s1 = ((s + 1) * n0) // nslab
        for t in range(rows.shape[0]):
            i = _u(rows[t])
            a = i0[i, 0] - lo[0]
            if a + 1 < s0 or a >= s1:
                continue
            v = x[i]
            if v == 0.0:
                continue
            b = i0[i, 1] - lo[1]
            c = i0[i, 2] - lo[2]
            fx = f[i, 0]
            fy = f[i, 1]
            fz = f[i, 2]
            for da in range(2):
                if a + da < s0 or a + da >= s1:
                    continue
                wa = fx if da else 1.0 - fx
                for db in range(2):
                    wb = wa * (fy if db else 1.0 - fy)
                    for dc in range(2):
                        w = wb * (fz if dc else 1.0 - fz)
                        grid[_u(a + da), _u(b + db), _u(c + dc)] += v * w


@njit(cache=True, nogil=True)
def _gather_row(i0, f, grids, used, i, lo, out, t):
    a = i0[i, 0] - lo[0]
    b = i0[i, 1] - lo[1]
    c = i0[i, 2] - lo[2]
    fx = f[i, 0]
    fy = f[i, 1]
    fz = f[i, 2]
    for k in range(grids.shape[0]):
        if not used[k]:
            continue
        s = 0.0
        for da in range(2):
            wa = fx if da else 1.0 - fx
            for db in range(2):
                wb = wa * (fy if db else 1.0 - fy)
                for dc in range(2):
                    w = wb * (fz if dc else 1.0 - fz)
                    s += np.float64(grids[_u(k), _u(a + da), _u(b + db), _u(c + dc)]) * w
        out[_u(t), _u(k)] = s


@njit(cache=True, nogil=True, parallel=True)
def gather(i0, f, grids, used, rows, lo, out):
    """``out[t, k]`` = trilinear read of ``grids[k]`` at vertex ``rows[t]`` (``used[k]``).

    ``grids`` (C, nx, ny, nz) float32; channels with ``used[k] == 0`` are left as they are
    (zero grids). Parallel over the rows (:func:`gather_serial`: the same, one thread).
    """
    for t in prange(rows.shape[0]):
        _gather_row(i0, f, grids, used, _u(rows[t]), lo, out, t)


@njit(cache=True, nogil=True)
def gather_serial(i0, f, grids, used, rows, lo, out):
    """:func:`gather` on one thread (small work: a parallel region costs more than it saves)."""
    for t in range(rows.shape[0]):
        _gather_row(i0, f, grids, used, _u(rows[t]), lo, out, t)


@njit(cache=True, nogil=True)
def _gauss_line(src, dst, weights, axis, q, line, need, masked):
    n0, n1, n2 = src.shape
    r = (weights.shape[0] - 1) // 2
    if axis == 0:
        nl, nb = n0, n2
    elif axis == 1:
        nl, nb = n1, n2
    else:
        nl, nb = n2, n1
    a = q // nb
    b = q - a * nb
    first = -1
    last = -1
    for j in range(nl):
        if axis == 0:
            v = np.float32(src[_u(j), _u(a), _u(b)])
        elif axis == 1:
            v = np.float32(src[_u(a), _u(j), _u(b)])
        else:
            v = np.float32(src[_u(a), _u(b), _u(j)])
        line[_u(j)] = v
        if v != 0.0:
            if first < 0:
                first = j
            last = j
    if first < 0:
        lo = nl
        hi = nl
    else:
        lo = max(first - r, 0)
        hi = min(last + r + 1, nl)
    for j in range(lo, hi):
        if masked:
            if axis == 0:
                ok = need[_u(j), _u(a), _u(b)]
            elif axis == 1:
                ok = need[_u(a), _u(j), _u(b)]
            else:
                ok = need[_u(a), _u(b), _u(j)]
            if not ok:
                continue
        val = line[_u(j)] * weights[_u(r)]
        for m in range(r, 0, -1):
            left = line[_u(j - m)] if j - m >= 0 else 0.0
            right = line[_u(j + m)] if j + m < nl else 0.0
            val += (left + right) * weights[_u(r - m)]
        if axis == 0:
            dst[_u(j), _u(a), _u(b)] = val
        elif axis == 1:
            dst[_u(a), _u(j), _u(b)] = val
        else:
            dst[_u(a), _u(b), _u(j)] = val


@njit(cache=True, nogil=True)
def _gauss_plane(src, dst, weights, axis, p, need, masked, first, last):
    """Pass along axis 0 or 1 over the plane ``p`` of the other one, axis 2 innermost.

    The lines of the plane (one per axis-2 index) are walked together, so that the reads are
    contiguous; each output is the same sum as :func:`_gauss_line`'s.
    """
    n0, n1, n2 = src.shape
    r = (weights.shape[0] - 1) // 2
    nl = n0 if axis == 0 else n1
    for b in range(n2):
        first[_u(b)] = nl
        last[_u(b)] = -1
    for j in range(nl):
        for b in range(n2):
            v = src[_u(j), _u(p), _u(b)] if axis == 0 else src[_u(p), _u(j), _u(b)]
            if v != 0:
                if j < first[_u(b)]:
                    first[_u(b)] = j
                last[_u(b)] = j
    for j in range(nl):
        for b in range(n2):
            if not (first[_u(b)] - r <= j <= last[_u(b)] + r):
                continue
            if masked:
                if not (need[_u(j), _u(p), _u(b)] if axis == 0
                        else need[_u(p), _u(j), _u(b)]):
                    continue
            if axis == 0:
                val = np.float64(np.float32(src[_u(j), _u(p), _u(b)])) * weights[_u(r)]
                for m in range(r, 0, -1):
                    left = (np.float64(np.float32(src[_u(j - m), _u(p), _u(b)]))
                            if j - m >= 0 else 0.0)
                    right = (np.float64(np.float32(src[_u(j + m), _u(p), _u(b)]))
                             if j + m < nl else 0.0)
                    val += (left + right) * weights[_u(r - m)]
                dst[_u(j), _u(p), _u(b)] = val
            else:
                val = np.float64(np.float32(src[_u(p), _u(j), _u(b)])) * weights[_u(r)]
                for m in range(r, 0, -1):
                    left = (np.float64(np.float32(src[_u(p), _u(j - m), _u(b)]))
                            if j - m >= 0 else 0.0)
                    right = (np.float64(np.float32(src[_u(p), _u(j + m), _u(b)]))
                             if j + m < nl else 0.0)
                    val += (left + right) * weights[_u(r - m)]
                dst[_u(p), _u(j), _u(b)] = val


@njit(cache=True, nogil=True, parallel=True)
def gauss_axis(src, dst, weights, axis, need, masked):
    """One 1-D Gaussian pass along ``axis`` (0, 1 or 2) of the 3-D ``src`` into ``dst``.

    ``src`` float32, or float64 read as float32 (the splat's sums, rounded as
    ``astype(float32)`` would); ``dst`` float32 and zero on entry. ``weights`` (2 r + 1,) the
    normalised symmetric kernel; zero outside the grid (``mode="constant"``). Only the output
    within ``r`` of a line's non-zero input is computed, and with ``masked`` only where ``need``
    (bool, the grid's shape) is set (the voxels that a later pass or the read-back uses); the
    rest of ``dst`` is left zero (a fresh ``np.zeros`` grid: untouched pages cost nothing).
    Parallel over the planes (axes 0, 1) or lines (axis 2) (:func:`gauss_axis_serial`: the
    same, one thread).
    """
    n0, n1, n2 = src.shape
    if axis == 2:
        for q in prange(n0 * n1):
            line = np.empty(n2, dtype=np.float64)
            _gauss_line(src, dst, weights, axis, q, line, need, masked)
    else:
        for p in prange(n1 if axis == 0 else n0):
            first = np.empty(n2, dtype=np.int64)
            last = np.empty(n2, dtype=np.int64)
            _gauss_plane(src, dst, weights, axis, p, need, masked, first, last)


@njit(cache=True, nogil=True)
def gauss_axis_serial(src, dst, weights, axis, need, masked):
    """:func:`gauss_axis` on one thread."""
    n0, n1, n2 = src.shape
    if axis == 2:
        line = np.empty(n2, dtype=np.float64)
        for q in range(n0 * n1):
            _gauss_line(src, dst, weights, axis, q, line, need, masked)
    else:
        first = np.empty(n2, dtype=np.int64)
        last = np.empty(n2, dtype=np.int64)
        for p in range(n1 if axis == 0 else n0):
            _gauss_plane(src, dst, weights, axis, p, need, masked, first, last)


@njit(cache=True, nogil=True)
def need_ranges(need):
    """Per line along axis 2 of the bool grid ``need``: ``[first, last + 1)`` of its set voxels.

    Returns an int64 array ``(n0, n1, 2)``; an empty line gives ``[0, 0)``.
    """
    n0, n1, n2 = need.shape
    out = np.zeros((n0, n1, 2), dtype=np.int64)
    for a in range(n0):
        for b in range(n1):
            lo = -1
            hi = -1
            for j in range(n2):
                if need[a, b, j]:
                    if lo < 0:
                        lo = j
                    hi = j
            if lo >= 0:
                out[a, b, 0] = lo
                out[a, b, 1] = hi + 1
    return out


@njit(cache=True, nogil=True)
def _gauss_line_masked(src, dst, weights, a, b, line, acc, need, rng):
    """:func:`_gauss_line` along axis 2 at the needed voxels of line ``(a, b)``.

    Only the input within ``r`` of the line's needed range ``rng[a, b]`` is read, into
    ``line`` between zeros (the voxels beyond the grid), and the taps are added for all the
    range's voxels at once, tap by tap: each voxel's sum has the same terms in the same order
    as :func:`_gauss_line`'s (the centre, then the pairs from the outermost in), so the same
    value; a needed voxel with no non-zero input within ``r`` gets 0.0, as the full pass leaves
    it. Only the needed voxels are written.
    """
    n2 = src.shape[2]
    r = (weights.shape[0] - 1) // 2
    nlo = rng[_u(a), _u(b), _u(0)]
    nhi = rng[_u(a), _u(b), _u(1)]
    if nlo >= nhi:
        return
    nz = False
    # line[k] holds voxel k + nlo - r (zero beyond the grid)
    for k in range(nhi - nlo + 2 * r):
        j = k + nlo - r
        v = np.float32(src[_u(a), _u(b), _u(j)]) if 0 <= j < n2 else np.float32(0.0)
        line[_u(k)] = v
        if v != 0.0:
            nz = True
    if not nz:
        return
    n = nhi - nlo
    wc = weights[_u(r)]
    for t in range(n):
        acc[_u(t)] = line[_u(t + r)] * wc
    for m in range(r, 0, -1):
        wm = weights[_u(r - m)]
        for t in range(n):
            acc[_u(t)] += (line[_u(t + r - m)] + line[_u(t + r + m)]) * wm
    for t in range(n):
        if need[_u(a), _u(b), _u(t + nlo)]:
            dst[_u(a), _u(b), _u(t + nlo)] = acc[_u(t)]


@njit(cache=True, nogil=True, parallel=True)
def gauss_axis_masked(src, dst, weights, need, rng):
    """:func:`gauss_axis` along axis 2 with ``masked``, the needed voxels' ranges ``rng`` given.

    ``rng`` from :func:`need_ranges` (``need``). The same values as :func:`gauss_axis`
    (``axis=2``, ``masked=True``) at the needed voxels, the rest left zero; each line read only
    within reach of its needed voxels, and the taps added along the line's needed range at
    once (:func:`_gauss_line_masked`). Parallel over the planes of axis 0
    (:func:`gauss_axis_masked_serial`: the same, one thread).
    """
    n0, n1, n2 = src.shape
    r = (weights.shape[0] - 1) // 2
    for a in prange(n0):
        line = np.empty(n2 + 2 * r, dtype=np.float64)
        acc = np.empty(n2, dtype=np.float64)
        for b in range(n1):
            _gauss_line_masked(src, dst, weights, a, b, line, acc, need, rng)


@njit(cache=True, nogil=True)
def gauss_axis_masked_serial(src, dst, weights, need, rng):
    """:func:`gauss_axis_masked` on one thread."""
    n0, n1, n2 = src.shape
    r = (weights.shape[0] - 1) // 2
    line = np.empty(n2 + 2 * r, dtype=np.float64)
    acc = np.empty(n2, dtype=np.float64)
    for a in range(n0):
        for b in range(n1):
            _gauss_line_masked(src, dst, weights, a, b, line, acc, need, rng)


@njit(cache=True, nogil=True)
def corners(i0, rows, lo, need):
    """Set the 8 corner voxels of every vertex of ``rows`` in the bool grid ``need``."""
    for t in range(rows.shape[0]):
        i = rows[t]
        a = i0[i, 0] - lo[0]
        b = i0[i, 1] - lo[1]
        c = i0[i, 2] - lo[2]
        for da in range(2):
            for db in range(2):
                for dc in range(2):
                    need[_u(a + da), _u(b + db), _u(c + dc)] = True


@njit(cache=True, nogil=True)
def _dilate_line(src, dst, r, axis, q, nl, nb):
    a = q // nb
    b = q - a * nb
    # distance to the last set voxel on the left, then on the right
    run = r + 1
    for j in range(nl):
        if axis == 0:
            v = src[_u(j), _u(a), _u(b)]
        elif axis == 1:
            v = src[_u(a), _u(j), _u(b)]
        else:
            v = src[_u(a), _u(b), _u(j)]
        run = 0 if v else run + 1
        val = run <= r
        if axis == 0:
            dst[_u(j), _u(a), _u(b)] = val
        elif axis == 1:
            dst[_u(a), _u(j), _u(b)] = val
        else:
            dst[_u(a), _u(b), _u(j)] = val
    run = r + 1
    for j in range(nl - 1, -1, -1):
        if axis == 0:
            v = src[_u(j), _u(a), _u(b)]
        elif axis == 1:
            v = src[_u(a), _u(j), _u(b)]
        else:
            v = src[_u(a), _u(b), _u(j)]
        run = 0 if v else run + 1
        if run <= r:
            if axis == 0:
                dst[_u(j), _u(a), _u(b)] = True
            elif axis == 1:
                dst[_u(a), _u(j), _u(b)] = True
            else:
                dst[_u(a), _u(b), _u(j)] = True


@njit(cache=True, nogil=True)
def dilate_axis(src, dst, r, axis):
    """``dst`` = ``src`` (bool, 3-D) dilated by ``r`` voxels along ``axis`` (a 1-D segment)."""
    n0, n1, n2 = src.shape
    nl = (n0, n1, n2)[axis]
    nb = n1 if axis == 2 else n2
    nlines = n0 * n1 * n2 // nl
    for q in range(nlines):
        _dilate_line(src, dst, r, axis, q, nl, nb)


@njit(cache=True, nogil=True, parallel=True)
def dilate_axis_parallel(src, dst, r, axis):
    """:func:`dilate_axis` on numba's threads, one line each (the same voxels)."""
    n0, n1, n2 = src.shape
    nl = (n0, n1, n2)[axis]
    nb = n1 if axis == 2 else n2
    nlines = n0 * n1 * n2 // nl
    for q in prange(nlines):
        _dilate_line(src, dst, r, axis, q, nl, nb)


# ------------------------------------------------------------------ per-vertex sums over edges
# (stelaevis.relief.base: the support's shift and the normals' derivative). Each sum is that of
# ``np.bincount(E[:, 0], w) + np.bincount(E[:, 1], w)``: the terms of each end added in edge
# order into their own sum, the two sums added last (the same float64 results), in one pass
# over the edges instead of one bincount per component and end.


@njit(cache=True, nogil=True)
def edge_moments(E, d, n):
    """``M[v, a, b]`` = sum over the edges at ``v`` of ``d[e, a] d[e, b]`` (n, 3, 3)."""
    m0 = np.zeros((n, 3, 3))
    m1 = np.zeros((n, 3, 3))
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        for a in range(3):
            for b in range(a, 3):
                w = d[e, a] * d[e, b]
                m0[i, a, b] += w
                m1[j, a, b] += w
    for v in range(n):
        for a in range(3):
            for b in range(a, 3):
                s = m0[v, a, b] + m1[v, a, b]
                m0[v, a, b] = s
                m0[v, b, a] = s
    return m0


@njit(cache=True, nogil=True)
def edge_gradient_sums(E, d, f, n):
    """``r[v, a]`` = sum over the edges at ``v`` of ``d[e, a] (f[E1] - f[E0])`` (n, 3)."""
    r0 = np.zeros((n, 3))
    r1 = np.zeros((n, 3))
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        df = f[j] - f[i]
        for a in range(3):
            w = d[e, a] * df
            r0[i, a] += w
            r1[j, a] += w
    for v in range(n):
        for a in range(3):
            r0[v, a] += r1[v, a]
    return r0


@njit(cache=True, nogil=True)
def edge_jacobian_sums(E, d, nB, n):
    """``B[v, a, b]`` = sum over the edges at ``v`` of ``(nB[E1] - nB[E0])_a d[e, b]``."""
    b0 = np.zeros((n, 3, 3))
    b1 = np.zeros((n, 3, 3))
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        for a in range(3):
            dn = nB[j, a] - nB[i, a]
            for b in range(3):
                w = dn * d[e, b]
                b0[i, a, b] += w
                b1[j, a, b] += w
    for v in range(n):
        for a in range(3):
            for b in range(3):
                b0[v, a, b] += b1[v, a, b]
    return b0


@njit(cache=True, nogil=True)
def apply_metric(Minv, r):
    """``g[v] = Minv[v] @ r[v]`` (``np.einsum("nij,nj->ni")``, the sums in ``j`` order)."""
    n = r.shape[0]
    g = np.empty((n, 3))
    for v in range(n):
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += Minv[v, i, j] * r[v, j]
            g[v, i] = s
    return g


@njit(cache=True, nogil=True)
def recentred(B, Minv, nB, shift):
    """``nB - (B Minv) shift`` per vertex (``J = B Minv``, both products summed in order)."""
    n = nB.shape[0]
    out = np.empty((n, 3))
    J = np.empty((3, 3))
    for v in range(n):
        for i in range(3):
            for k in range(3):
                s = 0.0
                for j in range(3):
                    s += B[v, i, j] * Minv[v, j, k]
                J[i, k] = s
        for i in range(3):
            s = 0.0
            for k in range(3):
                s += J[i, k] * shift[v, k]
            out[v, i] = nB[v, i] - s
    return out


# -------------------------------------------------------------- per-row vector pieces (issue 14)
# One pass over the rows, no temporaries: the numpy expressions they replace made 2-4 (N, 3)
# arrays each (``np.linalg.norm(S, axis=1)`` squares, sums and roots in three passes). The sums
# are taken in the order numpy takes them (``(x0 x0 + x1 x1) + x2 x2``, no fused multiply-add).


@njit(cache=True, nogil=True)
def row_norms(S):
    """``np.linalg.norm(S, axis=1)`` of an (N, 3) array."""
    n = S.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = np.sqrt(S[i, 0] * S[i, 0] + S[i, 1] * S[i, 1] + S[i, 2] * S[i, 2])
    return out


@njit(cache=True, nogil=True)
def normalised(S):
    """Rows of ``S`` (N, 3) divided by their length; zero rows stay zero (``_mesh.normalise``)."""
    n = S.shape[0]
    out = np.zeros((n, 3))
    for i in range(n):
        ln = np.sqrt(S[i, 0] * S[i, 0] + S[i, 1] * S[i, 1] + S[i, 2] * S[i, 2])
        if ln > 0.0:
            out[i, 0] = S[i, 0] / ln
            out[i, 1] = S[i, 1] / ln
            out[i, 2] = S[i, 2] / ln
    return out


@njit(cache=True, nogil=True)
def _bucket_of(N, i):
    """Dominant-axis bucket ``2 axis + (N[i, axis] > 0)`` of row ``i`` (first axis on a tie)."""
    ax = 0
    best = abs(N[i, 0])
    for a in range(1, 3):
        v = abs(N[i, a])
        if v > best:
            best = v
            ax = a
    return 2 * ax + (1 if N[i, ax] > 0 else 0)


@njit(cache=True, nogil=True)
def facing_bucket(N):
    """Dominant-axis bucket ``2 axis + (N[axis] > 0)`` per row (the first axis on a tie)."""
    n = N.shape[0]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = _bucket_of(N, i)
    return out


@njit(cache=True, nogil=True)
def edge_rhs(E, V, nB, n):
    """The right-hand side ``b`` of :func:`~stelaevis.relief.heights.integrate_heights`.

    ``g_e = <V[E1] - V[E0], normalise(nB[E0] + nB[E1])>``; ``b = bincount(E0, -g) +
    bincount(E1, g)``: each end's terms added in edge order into its own sum, the two sums
    added last.
    """
    b0 = np.zeros(n)
    b1 = np.zeros(n)
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        s0 = nB[i, 0] + nB[j, 0]
        s1 = nB[i, 1] + nB[j, 1]
        s2 = nB[i, 2] + nB[j, 2]
        ln = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        g = 0.0
        if ln > 0.0:
            g = ((V[j, 0] - V[i, 0]) * (s0 / ln) + (V[j, 1] - V[i, 1]) * (s1 / ln)
                 + (V[j, 2] - V[i, 2]) * (s2 / ln))
        b0[i] += -g
        b1[j] += g
    for v in range(n):
        b0[v] += b1[v]
    return b0


@njit(cache=True, nogil=True)
def adjacency_csr(E, n):
    """CSR arrays ``(indptr, indices, ok)`` of the symmetric 0/1 adjacency of the edges ``E``.

    Each row's column indices sorted ascending (the CSR that scipy builds from the COO pairs
    ``(E0, E1), (E1, E0)``, whose ``tocsr`` sums duplicates and sorts); int32 indices.
    ``ok`` is False where an edge repeats or is a loop (scipy would sum those into entries
    of 2): the caller then builds it with scipy.
    """
    m = E.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int32)
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    pos = indptr[:-1].copy()
    indices = np.empty(2 * m, dtype=np.int32)
    for e in range(m):
        i = E[e, 0]
        j = E[e, 1]
        indices[pos[i]] = j
        pos[i] += 1
        indices[pos[j]] = i
        pos[j] += 1
    ok = True
    for v in range(n):
        a = indptr[v]
        b = indptr[v + 1]
        for k in range(a + 1, b):
            x = indices[k]
            t = k - 1
            while t >= a and indices[t] > x:
                indices[t + 1] = indices[t]
                t -= 1
            indices[t + 1] = x
        for k in range(a, b):
            if indices[k] == v or (k > a and indices[k] == indices[k - 1]):
                ok = False
    return indptr, indices, ok


@njit(cache=True, nogil=True)
def regularised_inverse(M):
    """Per vertex ``inv(M + r I)``, ``r = 1e-3 tr M`` (1 where ``tr M = 0``), in place of ``M``.

    ``base._edge_metric``'s ``np.linalg.inv`` of the regularised edge moments, by the
    adjugate over the determinant (the matrices are symmetric and positive definite after
    the regularisation, their condition under about 1e4: the same inverse to about 1e-12 of
    its size, against LAPACK's LU).
    """
    n = M.shape[0]
    out = np.empty((n, 3, 3))
    for v in range(n):
        tr = M[v, 0, 0] + M[v, 1, 1] + M[v, 2, 2]
        r = 1e-3 * tr if tr > 0 else 1.0
        a = M[v, 0, 0] + r
        b = M[v, 0, 1]
        c = M[v, 0, 2]
        d = M[v, 1, 0]
        e = M[v, 1, 1] + r
        f = M[v, 1, 2]
        g = M[v, 2, 0]
        h = M[v, 2, 1]
        k = M[v, 2, 2] + r
        c00 = e * k - f * h
        c01 = c * h - b * k
        c02 = b * f - c * e
        c10 = f * g - d * k
        c11 = a * k - c * g
        c12 = c * d - a * f
        c20 = d * h - e * g
        c21 = b * g - a * h
        c22 = a * e - b * d
        det = a * c00 + b * c10 + c * c20
        out[v, 0, 0] = c00 / det
        out[v, 0, 1] = c01 / det
        out[v, 0, 2] = c02 / det
        out[v, 1, 0] = c10 / det
        out[v, 1, 1] = c11 / det
        out[v, 1, 2] = c12 / det
        out[v, 2, 0] = c20 / det
        out[v, 2, 1] = c21 / det
        out[v, 2, 2] = c22 / det
    return out


@njit(cache=True, nogil=True)
def edge_curvature(E, V, nB, n):
    """Per vertex the mean over its edges of ``|nB_j - nB_i| / max(|x_j - x_i|, 1e-12)``.

    ``base.base_curvature``'s ``np.bincount(E.ravel(), np.repeat(k, 2)) / counts``: the terms
    added into one sum in the order of ``E.ravel()`` (both ends of an edge, edge by edge).
    """
    s = np.zeros(n)
    c = np.zeros(n)
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        d0 = V[j, 0] - V[i, 0]
        d1 = V[j, 1] - V[i, 1]
        d2 = V[j, 2] - V[i, 2]
        d = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        m0 = nB[j, 0] - nB[i, 0]
        m1 = nB[j, 1] - nB[i, 1]
        m2 = nB[j, 2] - nB[i, 2]
        k = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2) / max(d, 1e-12)
        s[i] += k
        c[i] += 1.0
        s[j] += k
        c[j] += 1.0
    for v in range(n):
        s[v] = s[v] / max(c[v], 1.0)
    return s


@njit(cache=True, nogil=True)
def half_edge_keys(F, n):
    """``min(a, b) n + max(a, b)`` of every half-edge ``(F[f, k], F[f, k + 1 mod 3])``.

    In face order (the keys of ``meshutil.edges(F)``, row ``3 f + k``), for ``_mesh.edge_list``.
    """
    m = F.shape[0]
    out = np.empty(3 * m, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            a = np.int64(F[f, k])
            b = np.int64(F[f, (k + 1) % 3])
            out[3 * f + k] = a * n + b if a < b else b * n + a
    return out


@njit(cache=True, nogil=True)
def edge_divergence(E, d, nB, Minv, n):
    """``trace(B[v] Minv[v])`` of :func:`edge_jacobian_sums` without its (n, 3, 3) sums.

    The sum over the edges at ``v`` of ``(nB[E1] - nB[E0]) . (Minv[v]^T d[e])``: the one-ring
    divergence of ``nB`` (:func:`stelaevis.relief.heights._divergence`).
    """
    out = np.zeros(n)
    for e in range(E.shape[0]):
        i = E[e, 0]
        j = E[e, 1]
        for k in range(2):
            v = i if k == 0 else j
            s = 0.0
            for a in range(3):
                t = 0.0
                for c in range(3):
                    t += d[e, c] * Minv[v, c, a]
                s += (nB[j, a] - nB[i, a]) * t
            out[v] += s
    return out


@njit(cache=True, nogil=True)
def gauss_seidel_from_zero(Ap, Aj, Ax, x, b):
    """One symmetric Gauss-Seidel sweep (forward, then backward) of CSR ``A`` from ``x = 0``.

    pyamg's ``amg_core.gauss_seidel`` row by row (``x_i = (b_i - sum_{j != i} A_ij x_j) /
    A_ii``, the sum in stored order, rows without a diagonal left as they are): in the forward
    sweep the columns ``j > i`` still hold the zeros ``x`` starts from, and their terms
    ``A_ij * 0`` (signed zeros, which change no sum that starts at +0) are left out. ``x``
    (zero on entry) is overwritten.
    """
    n = x.shape[0]
    for i in range(n):
        rsum = 0.0
        diag = 0.0
        for jj in range(Ap[i], Ap[i + 1]):
            j = Aj[jj]
            if j == i:
                diag = Ax[jj]
            elif j < i:
                rsum += Ax[jj] * x[j]
        if diag != 0.0:
            x[i] = (b[i] - rsum) / diag
    for i in range(n - 1, -1, -1):
        rsum = 0.0
        diag = 0.0
        for jj in range(Ap[i], Ap[i + 1]):
            j = Aj[jj]
            if j == i:
                diag = Ax[jj]
            else:
                rsum += Ax[jj] * x[j]
        if diag != 0.0:
            x[i] = (b[i] - rsum) / diag


# ------------------------------------------------------- CSR products on numba's threads (CG)
# scipy's ``csr_matvec`` row by row (``s = 0; s += A_ij x_j`` in stored order, then ``y_i = s``):
# the same sums, each row on one thread, so the same values whatever the number of threads
# (:data:`stelaevis.relief.heights.PARALLEL_CG`).


@njit(cache=True, nogil=True, parallel=True)
def csr_matvec(Ap, Aj, Ax, x, out):
    """``out = A @ x`` of the CSR ``A`` (``out`` (n,) float64, overwritten)."""
    for i in prange(out.shape[0]):
        s = 0.0
        for jj in range(Ap[i], Ap[i + 1]):
            s += Ax[jj] * x[Aj[jj]]
        out[i] = s


@njit(cache=True, nogil=True, parallel=True)
def csr_residual(Ap, Aj, Ax, x, b, out):
    """``out = b - A @ x`` (the product's row sum, then the difference, as numpy's two steps)."""
    for i in prange(out.shape[0]):
        s = 0.0
        for jj in range(Ap[i], Ap[i + 1]):
            s += Ax[jj] * x[Aj[jj]]
        out[i] = b[i] - s


@njit(cache=True, nogil=True, parallel=True)
def csr_matvec_add(Ap, Aj, Ax, c, x):
    """``x += A @ c`` in place (the product's row sum, then added, as numpy's two steps)."""
    for i in prange(x.shape[0]):
        s = 0.0
        for jj in range(Ap[i], Ap[i + 1]):
            s += Ax[jj] * c[Aj[jj]]
        x[i] += s


# ------------------------------------------- block Gauss-Seidel on numba's threads (V-cycle)
# The rows cut into a fixed number of contiguous blocks; each block swept by Gauss-Seidel in
# row order with its own new values, the other blocks' columns read at their values before the
# sweep (``xold``, kept only at the ``halo`` columns that another block's rows read): one block
# per thread, and the same values whatever the number of threads (the blocks, not the threads,
# set the arithmetic). :data:`stelaevis.relief.heights.BLOCK_GS`.


@njit(cache=True, nogil=True)
def block_halo(Ap, Aj, starts):
    """The columns that a row of another block reads (sorted, int64): the sweeps' snapshot."""
    n = Ap.shape[0] - 1
    mark = np.zeros(n, dtype=np.bool_)
    nb = starts.shape[0] - 1
    for k in range(nb):
        lo = starts[k]
        hi = starts[k + 1]
        for i in range(lo, hi):
            for jj in range(Ap[i], Ap[i + 1]):
                j = Aj[jj]
                if j < lo or j >= hi:
                    mark[j] = True
    return np.flatnonzero(mark).astype(np.int64)


@njit(cache=True, nogil=True, inline="always")
def _block_row(Ap, Aj, Ax, x, xold, b, i, lo, hi, lower_only):
    rsum = 0.0
    diag = 0.0
    for jj in range(Ap[i], Ap[i + 1]):
        j = Aj[jj]
        if j == i:
            diag = Ax[jj]
        elif j >= lo and j < hi:
            if not lower_only or j < i:
                rsum += Ax[jj] * x[j]
        elif not lower_only:
            rsum += Ax[jj] * xold[j]
    if diag != 0.0:
        x[i] = (b[i] - rsum) / diag


@njit(cache=True, nogil=True, parallel=True)
def gauss_seidel_blocks(Ap, Aj, Ax, x, b, starts, halo, xold, from_zero):
    """One symmetric block Gauss-Seidel sweep (forward, then backward) of CSR ``A``, in place.

    ``starts`` (nb + 1,) the blocks' first rows (``starts[-1] = n``); ``halo`` from
    :func:`block_halo`; ``xold`` (n,) float64 work array (read only at ``halo``). Row ``i`` of
    block ``[lo, hi)``: ``x_i = (b_i - sum_{j != i} A_ij y_j) / A_ii``, ``y_j`` the block's
    current value for ``lo <= j < hi``, else ``xold_j``, the value before this half-sweep; rows
    without a diagonal left as they are. ``from_zero`` (``x = 0`` on entry): the forward half's
    terms of the zeros not yet reached are left out (``A_ij * 0``, as
    :func:`gauss_seidel_from_zero`: the same values).
    """
    nb = starts.shape[0] - 1
    if not from_zero:
        for q in range(halo.shape[0]):
            xold[halo[q]] = x[halo[q]]
    for k in prange(nb):
        lo = starts[k]
        hi = starts[k + 1]
        for i in range(lo, hi):
            _block_row(Ap, Aj, Ax, x, xold, b, i, lo, hi, from_zero)
    for q in range(halo.shape[0]):
        xold[halo[q]] = x[halo[q]]
    for k in prange(nb):
        lo = starts[k]
        hi = starts[k + 1]
        for i in range(hi - 1, lo - 1, -1):
            _block_row(Ap, Aj, Ax, x, xold, b, i, lo, hi, False)


# ------------------------------------------- the third base's row steps (base._normals_at)
# Boolean and index steps of numpy in one pass each, the same results
# (:data:`stelaevis.relief.base.COMPILED_ROWS`).


@njit(cache=True, nogil=True)
def edge_ring(on, E):
    """``on`` and the ends of every edge of ``E`` that has an end in ``on`` (a copy).

    numpy's ``ring = on[E[:, 0]] | on[E[:, 1]]; out[E[ring].ravel()] = True``.
    """
    out = on.copy()
    for e in range(E.shape[0]):
        a = E[e, 0]
        b = E[e, 1]
        if on[a] or on[b]:
            out[a] = True
            out[b] = True
    return out


@njit(cache=True, nogil=True)
def kept_edges(on, E):
    """The edges of ``E`` with both ends in ``on``, numbered among ``on``'s rows, and their rows.

    numpy's ``keep = on[E[:, 0]] & on[E[:, 1]]``, ``(np.cumsum(on) - 1)[E[keep]]`` and
    ``np.flatnonzero(keep)`` (int64).
    """
    n = on.shape[0]
    pos = np.empty(n, dtype=np.int64)
    c = 0
    for i in range(n):
        pos[i] = c
        if on[i]:
            c += 1
    m = 0
    for e in range(E.shape[0]):
        if on[E[e, 0]] and on[E[e, 1]]:
            m += 1
    out = np.empty((m, 2), dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    k = 0
    for e in range(E.shape[0]):
        a = E[e, 0]
        b = E[e, 1]
        if on[a] and on[b]:
            out[k, 0] = pos[a]
            out[k, 1] = pos[b]
            rows[k] = e
            k += 1
    return out, rows


@njit(cache=True, nogil=True)
def buckets_present(S, N, skip):
    """Which facing buckets the rows of ``S`` not in ``skip`` fall in (bool (6,)).

    numpy's ``np.bincount(facing_bucket(np.where(row_norms(S)[:, None] > 0, S, N)),
    minlength=6) > 0`` over the rows ``~skip``: the same norms (:func:`row_norms`) and
    buckets (:func:`facing_bucket`).
    """
    present = np.zeros(6, dtype=np.bool_)
    for i in range(S.shape[0]):
        if skip[i]:
            continue
        ln = np.sqrt(S[i, 0] * S[i, 0] + S[i, 1] * S[i, 1] + S[i, 2] * S[i, 2])
        present[_bucket_of(S if ln > 0.0 else N, i)] = True
    return present
