"""Compiled (numba) kernels of the exact VO's volume work (:mod:`stelaevis.occlusion.exact`).

Imported lazily, inside :mod:`stelaevis.occlusion.exact`, so ``import stelaevis`` never imports
numba. Every kernel is ``@njit(cache=True)`` (compiled once per install, loaded from numba's
cache in later processes), releases the GIL (``nogil``) and uses no ``fastmath``. They compute
what the numpy code they replaced computed (``np.bincount`` of the ±f events, a cumulative sum
along each column, the blend of the sweeps in the voxels the surface crosses, the local
tricubic interpolation), in float64 where that code summed in float32; each output element is
written by one thread in a fixed order, so the results do not depend on the thread count.
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange

# the same threading-layer preference as the other kernels (Open3D's old TBB makes numba warn)
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]


@njit(cache=True, nogil=True, parallel=True)
def sweep(cstart, u, e, w, s0, known, z0, S, s1, s2, sa, occ, num, den,
          touched):  # pragma: no cover
    """Fractional occupancy of the S x S columns of one sweep, written into ``occ`` (S, S, S).

    Column c = i1 S + i2 holds the events ``cstart[c] .. cstart[c + 1]`` (position ``u`` in
    voxel units along the sweep's axis, ``e`` = +1 solid starts / -1 ends, ``w`` = n_axis² of
    the crossed face, 0 for virtual events); ``s0[c]`` its state before every crossing,
    ``known[c]`` whether its states are known (0 otherwise). Voxel k of the column (global
    index ``z0 + k``) is ``occ[i1, i2, k]`` (the sweep's own layout, contiguous along the
    column). An event at u (voxel k = floor(u + ½)) adds e·f to voxel k, f = k + ½ − u, and
    e·(1 − f) to voxel k + 1; events before the window go to its first voxel, those after are
    dropped; the cumulative sum, plus s0, clipped to [0, 1], is the solid fraction of each
    voxel. Every crossing inside the window adds w·occ to ``num`` and w to ``den`` at its
    voxel, index ``i1 s1 + i2 s2 + k sa`` of the brick's (x, y, z) layout (the blend of the
    sweeps), and records that index in ``touched[j]`` (-1 for the other events).
    """
    for i1 in prange(S):
        buf = np.zeros(S + 1)
        for i2 in range(S):
            c = i1 * S + i2
            col = occ[i1, i2]
            for j in range(cstart[c], cstart[c + 1]):
                touched[j] = -1
            if not known[c]:
                for k in range(S):
                    col[k] = 0.0
                continue
            for k in range(S + 1):
                buf[k] = 0.0
            for j in range(cstart[c], cstart[c + 1]):
                kk = np.floor(u[j] + 0.5)
                f = kk + 0.5 - u[j]
                loc = int(kk) - z0
                a = min(max(loc, 0), S)
                b = min(max(loc + 1, 0), S)
                buf[a] += e[j] * f
                buf[b] += e[j] * (1.0 - f)
            acc = s0[c]
            for k in range(S):
                acc += buf[k]
                v = acc
                if v < 0.0:
                    v = 0.0
                elif v > 1.0:
                    v = 1.0
                col[k] = v
            base = i1 * s1 + i2 * s2
            for j in range(cstart[c], cstart[c + 1]):
                if w[j] > 0.0:
                    loc = int(np.floor(u[j] + 0.5)) - z0
                    if loc >= 0 and loc < S:
                        p = base + loc * sa
                        num[p] += w[j] * col[loc]
                        den[p] += w[j]
                        touched[j] = p


@njit(cache=True, nogil=True)
def sweep_crossed(cstart, u, e, w, s0, known, z0, S, s1, s2, sa, num, den,
                  touched):  # pragma: no cover
    """:func:`sweep` at the crossed voxels only: their blend terms, without the S³ occupancy.

    The occupancy at a crossing's voxel is s0 plus the ±f parts of the column's events at or
    before it (the cumulative sum of :func:`sweep` at that voxel, the same terms summed in
    event order), clipped to [0, 1]: what the blend needs from a sweep whose full occupancy
    is not used (the x and y sweeps, where every z column knows its states).
    """
    for i1 in range(S):    # a few events per column: serial
        for i2 in range(S):
            c = i1 * S + i2
            j0, j1 = cstart[c], cstart[c + 1]
            for j in range(j0, j1):
                touched[j] = -1
            if not known[c]:
                continue
            base = i1 * s1 + i2 * s2
            for j in range(j0, j1):
                if w[j] <= 0.0:
                    continue
                loc = int(np.floor(u[j] + 0.5)) - z0
                if loc < 0 or loc >= S:
                    continue
                # the parts of buf[0 .. loc] of sweep() (summed in event order: the same
                # value up to float64 rounding)
                acc = 0.0
                for i in range(j0, j1):
                    kk = np.floor(u[i] + 0.5)
                    f = kk + 0.5 - u[i]
                    li = int(kk) - z0
                    if min(max(li, 0), S) <= loc:
                        acc += e[i] * f
                    if min(max(li + 1, 0), S) <= loc:
                        acc += e[i] * (1.0 - f)
                acc += s0[c]
                v = acc
                if v < 0.0:
                    v = 0.0
                elif v > 1.0:
                    v = 1.0
                p = base + loc * sa
                num[p] += w[j] * v
                den[p] += w[j]
                touched[j] = p


@njit(cache=True, nogil=True)
def blend(out, num, den, touched):  # pragma: no cover
    """``out = num / den`` at the ``touched`` voxels (-1: none); num and den reset to 0 there."""
    o = out.reshape(-1)
    for j in range(touched.shape[0]):
        p = touched[j]
        if p >= 0 and den[p] > 0.0:
            o[p] = num[p] / den[p]
            num[p] = 0.0
            den[p] = 0.0


@njit(cache=True, nogil=True, inline="always")
def _lagrange(x):  # pragma: no cover
    """Floor of ``x`` and the four cubic Lagrange weights of nodes floor(x) - 1 .. + 2."""
    i0 = np.floor(x)
    t = x - i0
    tm, t1, t2 = t + 1.0, t - 1.0, t - 2.0
    return (int(i0), -t * t1 * t2 / 6.0, tm * t1 * t2 / 2.0, -tm * t * t2 / 2.0,
            tm * t * t1 / 6.0)


@njit(cache=True, nogil=True, inline="always")
def _tricubic_at(flat, n1, n2, u, p):  # pragma: no cover
    """The tricubic interpolation of :func:`tricubic` at point ``p`` of ``u``."""
    ix, x0, x1, x2, x3 = _lagrange(u[p, 0])
    iy, y0, y1, y2, y3 = _lagrange(u[p, 1])
    iz, z0, z1, z2, z3 = _lagrange(u[p, 2])
    wx = (x0, x1, x2, x3)
    wy = (y0, y1, y2, y3)
    base = (ix - 1) * (n1 * n2) + (iy - 1) * n2 + (iz - 1)
    total = 0.0
    for a in range(4):
        for b in range(4):
            row = base + a * n1 * n2 + b * n2
            acc = z0 * flat[row]
            acc += z1 * flat[row + 1]
            acc += z2 * flat[row + 2]
            acc += z3 * flat[row + 3]
            total += (wx[a] * wy[b]) * acc
    return total


@njit(cache=True, nogil=True, parallel=True)
def tricubic(A, u, out):  # pragma: no cover
    """Local tricubic Lagrange interpolation of ``A`` at the points ``u`` (n, 3), voxel units.

    Each point needs floor(u) - 1 .. floor(u) + 2 on every axis inside ``A``; the weights and
    the order of the sums are those of the numpy code it replaced. Parallel over the points
    (:func:`tricubic_serial`: the same, on one thread, for a few thousand points).
    """
    n1, n2 = A.shape[1], A.shape[2]
    flat = A.reshape(-1)
    for p in prange(u.shape[0]):
        out[p] = _tricubic_at(flat, n1, n2, u, p)


@njit(cache=True, nogil=True)
def tricubic_serial(A, u, out):  # pragma: no cover
    """:func:`tricubic` on one thread (no thread start-up: cheaper for few points)."""
    n1, n2 = A.shape[1], A.shape[2]
    flat = A.reshape(-1)
    for p in range(u.shape[0]):
        out[p] = _tricubic_at(flat, n1, n2, u, p)
