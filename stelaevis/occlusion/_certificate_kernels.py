"""Compiled (numba) kernel of the VO height-field certificate (:mod:`stelaevis.occlusion._inside`).

Imported lazily by :meth:`stelaevis.occlusion._inside.Tracer.single_crossing_balls`, so
``import stelaevis`` never imports numba. ``@njit(cache=True)``, ``nogil``, no ``fastmath``;
each vertex is decided by one thread, so the result does not depend on the thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from stelaevis._core._plane_kernels import lookup


@njit(cache=True, nogil=True, parallel=True)
def certify(P, m, r, s, origin, dims, tab, a, alpha, margin, out):  # pragma: no cover
    """Whether every occupied cell that reaches within ``r`` of each point lies in its cone.

    ``P`` (n, 3) points, ``m`` (n, 3) unit disc normals; cells of size ``s`` at ``origin`` +
    multiples of s (``dims`` cells per axis), cell (i, j, k) keyed
    ``(i dims[1] + j) dims[2] + k`` in the hash table ``tab``
    (:func:`stelaevis._core._plane_kernels.build_table`) to its row of ``a`` (unit mean normal,
    float32) and ``alpha`` (half-angle of the cone of its faces' normals; π: untrusted). A
    cell reaches the ball when its box is within r (squared distance ≤ r² (1 + 1e-6)); it
    passes when alpha + margin < π/2 and m·a > sin(alpha + margin) + 1e-6 (float32 rounding).
    """
    r2 = r * r * (1.0 + 1e-6)
    half_pi = 0.5 * np.pi
    st1 = dims[2]
    st0 = dims[1] * dims[2]
    for p in prange(P.shape[0]):
        lo0 = max(int(np.floor((P[p, 0] - r - origin[0]) / s)), 0)
        lo1 = max(int(np.floor((P[p, 1] - r - origin[1]) / s)), 0)
        lo2 = max(int(np.floor((P[p, 2] - r - origin[2]) / s)), 0)
        hi0 = min(int(np.floor((P[p, 0] + r - origin[0]) / s)), dims[0] - 1)
        hi1 = min(int(np.floor((P[p, 1] + r - origin[1]) / s)), dims[1] - 1)
        hi2 = min(int(np.floor((P[p, 2] + r - origin[2]) / s)), dims[2] - 1)
        ok = True
        for i in range(lo0, hi0 + 1):
            if not ok:
                break
            x0 = origin[0] + i * s
            d0 = max(x0 - P[p, 0], 0.0, P[p, 0] - (x0 + s))
            for j in range(lo1, hi1 + 1):
                if not ok:
                    break
                y0 = origin[1] + j * s
                d1 = max(y0 - P[p, 1], 0.0, P[p, 1] - (y0 + s))
                for k in range(lo2, hi2 + 1):
                    z0 = origin[2] + k * s
                    d2 = max(z0 - P[p, 2], 0.0, P[p, 2] - (z0 + s))
                    if d0 * d0 + d1 * d1 + d2 * d2 > r2:
                        continue
                    c = lookup(tab, i * st0 + j * st1 + k)
                    if c < 0:
                        continue
                    al = alpha[c]
                    if al + margin >= half_pi:
                        ok = False
                        break
                    dot = m[p, 0] * a[c, 0] + m[p, 1] * a[c, 1] + m[p, 2] * a[c, 2]
                    if not dot > np.sin(al + margin) + 1e-6:
                        ok = False
                        break
        out[p] = ok


@njit(cache=True, nogil=True)
def cell_cones(cv, F, fn, dims, max_box_cells):  # pragma: no cover
    """Occupied cells and normal cones of the faces registered in them (dense cell grid).

    ``cv`` (n, 3) int64 cell of each vertex in a grid of ``dims`` cells; every face is
    registered in each cell of the box of its vertices' cells. A face whose box spans more
    than 3 cells on an axis is not worth a cone: its cells are untrusted (half-angle π); if
    those boxes hold more than ``max_box_cells`` cells in all, ``ok`` is False (nothing is
    certified). Returns ``(ok, keys, a, alpha)``: the sorted keys (i dims[1] + j) dims[2] + k
    of the occupied cells, the unit mean normal of each cell's faces (float32, summed in face
    order) and the largest angle between it and one of them (float32 dots, minus 1e-6).
    """
    d1, d2 = dims[1], dims[2]
    ncell = dims[0] * d1 * d2
    m = F.shape[0]
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    box_cells = 0
    for f in range(m):
        big = False
        for ax in range(3):
            a = min(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            b = max(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            if b - a > 3:
                big = True
            lo[ax] = a
            hi[ax] = b
        if big:
            box_cells += (hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1)
    if box_cells > max_box_cells:
        return (False, np.empty(0, np.int64), np.empty((0, 3), np.float32),
                np.empty(0, np.float64))
    ids = np.full(ncell, -1, dtype=np.int64)
    bad = np.zeros(ncell, dtype=np.bool_)
    for f in range(m):
        big = False
        for ax in range(3):
            lo[ax] = min(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            hi[ax] = max(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            if hi[ax] - lo[ax] > 3:
                big = True
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    c = (i * d1 + j) * d2 + k
                    ids[c] = 0
                    if big:
                        bad[c] = True
    nk = 0
    for c in range(ncell):
        if ids[c] == 0:
            nk += 1
    keys = np.empty(nk, np.int64)
    nk = 0
    for c in range(ncell):
        if ids[c] == 0:
            ids[c] = nk
            keys[nk] = c
            nk += 1
    S = np.zeros((nk, 3))
    for f in range(m):
        big = False
        for ax in range(3):
            lo[ax] = min(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            hi[ax] = max(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            if hi[ax] - lo[ax] > 3:
                big = True
        if big:
            continue
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    c = ids[(i * d1 + j) * d2 + k]
                    S[c, 0] += fn[f, 0]
                    S[c, 1] += fn[f, 1]
                    S[c, 2] += fn[f, 2]
    a32 = np.zeros((nk, 3), np.float32)
    for c in range(nk):
        ln = np.sqrt(S[c, 0] ** 2 + S[c, 1] ** 2 + S[c, 2] ** 2)
        if ln > 0:
            a32[c, 0] = S[c, 0] / ln
            a32[c, 1] = S[c, 1] / ln
            a32[c, 2] = S[c, 2] / ln
    cmin = np.full(nk, 2.0)
    for f in range(m):
        big = False
        for ax in range(3):
            lo[ax] = min(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            hi[ax] = max(cv[F[f, 0], ax], cv[F[f, 1], ax], cv[F[f, 2], ax])
            if hi[ax] - lo[ax] > 3:
                big = True
        if big:
            continue
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    c = ids[(i * d1 + j) * d2 + k]
                    dot = fn[f, 0] * a32[c, 0] + fn[f, 1] * a32[c, 1] + fn[f, 2] * a32[c, 2]
                    v = np.float64(dot) - 1e-6
                    if v < cmin[c]:
                        cmin[c] = v
    alpha = np.empty(nk)
    for c in range(nk):
        alpha[c] = np.arccos(min(max(cmin[c], -1.0), 1.0))
        if bad[keys[c]]:
            alpha[c] = np.pi
    return True, keys, a32, alpha
