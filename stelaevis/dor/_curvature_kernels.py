"""Compiled (numba) kernels of the curvature pipeline.

The jet fits, the neighbour post-processing, the ring operator and its products, the base-tensor
blend.

Imported lazily, inside the functions of :mod:`stelaevis.dor._jet` and
:mod:`stelaevis.dor.curvatures`
that use them, so ``import stelaevis`` (and the CLI's start) never imports numba. Every kernel is
``@njit(cache=True)``: the machine code is compiled once per install (written next to this file,
or to numba's user cache where that is read-only) and loaded from the cache in later processes.
No ``fastmath``: the arithmetic is IEEE in the order written (no fused multiply-adds, no
reassociation). Row-parallel kernels (``prange``) compute each output row independently, in a
fixed order, so the results do not depend on the number of threads.

Bit-identity with the numpy code they replaced: the neighbour post-processing, the ring operator
and its products, the area-weighted normals and the base blend repeat the numpy arithmetic
operation for operation (identical output, checked by the tests). The jet fit is the one kernel
that does not: its moment sums run in float64 per vertex instead of the previous float32 einsum
blocks (more accurate; the change is quantified in ``docs/curvature.md``, Speed).
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange

from stelaevis._core._mesh_kernels import face_cross

# OpenMP first: Open3D (imported by other stelaevis modules) loads a TBB older than numba's
# TBB layer accepts, and probing it prints a NumbaWarning at the first parallel call; GNU
# OpenMP is also safe for launches from several threads (the GUI's worker). Set before any
# parallel kernel runs; NUMBA_THREADING_LAYER(_PRIORITY) set by the user still win.
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

# ------------------------------------------------------------------------------------------
# neighbourhoods
# ------------------------------------------------------------------------------------------


# ------------------------------------------------------------------------------------------
# jets
# ------------------------------------------------------------------------------------------


@njit(cache=True)
def _cholesky_solve(M, b, L, y):
    """X = M⁻¹ b (in ``y``) by Cholesky, reading M's lower triangle.

    A vanishing pivot is floored at 1e-300 (no support: the caller zeroes non-finite solutions).
    """
    m = M.shape[0]
    for j in range(m):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        ljj = np.sqrt(max(d, 1e-300))
        L[j, j] = ljj
        for i in range(j + 1, m):
            c = M[i, j]
            for k in range(j):
                c -= L[i, k] * L[j, k]
            L[i, j] = c / ljj
    for j in range(m):
        s = b[j]
        for k in range(j):
            s -= L[j, k] * y[k]
        y[j] = s / L[j, j]
    for j in range(m - 1, -1, -1):
        s = y[j]
        for k in range(j + 1, m):
            s -= L[k, j] * y[k]
        y[j] = s / L[j, j]


@njit(cache=True)
def _finish(S, T, zz, pa, pb, pc, radius, M, bv, L, y):
    """Solve the normal equations of one jet from its moments.

    The coefficients go to ``y``, the RMS residual (mm) is returned.

    M_pq = c_p c_q S_{a_p+a_q, b_p+b_q} + 1e-7 Σw δ_pq (a ridge against empty balls; only the
    lower triangle is formed), b_p = c_p T_{a_p, b_p} for the monomials c_p U^{a_p} V^{b_p}
    (``pa``, ``pb``, ``pc``); a non-finite solution (no support) becomes 0; residual
    r √(max(zz − 2 xᵀb + xᵀMx, 0)/Σw).
    """
    m = pa.shape[0]
    sw = S[0, 0]
    ridge = 1e-7 * max(sw, 1e-30)
    for p in range(m):
        bv[p] = pc[p] * T[pa[p], pb[p]]
        for r_ in range(p + 1):
            M[p, r_] = pc[p] * pc[r_] * S[pa[p] + pa[r_], pb[p] + pb[r_]]
        M[p, p] += ridge
    _cholesky_solve(M, bv, L, y)
    xb = 0.0
    xmx = 0.0
    for p in range(m):
        xb += y[p] * bv[p]
        s = M[p, p] * y[p]
        for r_ in range(p):
            s += 2.0 * M[p, r_] * y[r_]
        xmx += y[p] * s
    if not np.isfinite(xb + xmx):
        y[:] = 0.0
        xb = 0.0
        xmx = 0.0
    sse = zz - 2.0 * xb + xmx
    return radius * np.sqrt(max(sse, 0.0) / max(sw, 1e-30))


# The two jet kernels below are the same loop for degree 2 and 3, written out with one scalar
# accumulator per moment (S_ab, T_ab, Σ w Z²) so that the compiler keeps them in registers: the
# per-neighbour work is the weight, the offset in the frame, the powers and one multiply-add
# per moment. For each neighbour k of a row's ball (``idx``/``dist``, inf = none), with the
# offset X = P_k − q, (U, V, Z) = X·(t1, t2, n0)/r and the Gaussian weight
# w = exp(−min(d, 3r)²/(2(r/2)²)) (times ``wts[k]`` if given): S_ab = Σ w U^a V^b
# (a + b ≤ 2 deg), T_ab = Σ w Z U^a V^b (a + b ≤ deg); then :func:`_finish`. Writes the
# coefficients, the RMS residual (mm) and the support (neighbours with w > 1e-3). Float64
# throughout; rows in parallel blocks of 256, each row in neighbour order.


@njit(parallel=True, cache=True)
def jet_rows_quadric(Ppad, Qc, idx, dist, rows, t1, t2, n0, radius, wts, pa, pb, pc, out_x, out_res,
                     out_sup):
    """The jet kernel for the quadric (degree 2): the 15 + 6 moments in scalar accumulators."""
    m = pa.shape[0]
    nr = rows.shape[0]
    kk = idx.shape[1]
    inv_r = 1.0 / radius
    inv2s2 = 1.0 / (2.0 * (0.5 * radius) ** 2)
    cap = 3.0 * radius
    has_w = wts.shape[0] > 0
    nb = (nr + 255) // 256
    for blk in prange(nb):
        S = np.empty((5, 5))
        T = np.empty((3, 3))
        M = np.empty((m, m))
        bv = np.empty(m)
        L = np.empty((m, m))
        y = np.empty(m)
        for q in range(blk * 256, min(nr, blk * 256 + 256)):
            row = rows[q]
            px, py, pz = Qc[row, 0], Qc[row, 1], Qc[row, 2]
            ax, ay, az = t1[q, 0] * inv_r, t1[q, 1] * inv_r, t1[q, 2] * inv_r
            bx, by, bz = t2[q, 0] * inv_r, t2[q, 1] * inv_r, t2[q, 2] * inv_r
            cx, cy, cz = n0[q, 0] * inv_r, n0[q, 1] * inv_r, n0[q, 2] * inv_r
            s00 = s01 = s02 = s03 = s04 = s10 = s11 = s12 = s13 = s20 = s21 = s22 = 0.0
            s30 = s31 = s40 = t00 = t01 = t02 = t10 = t11 = t20 = zz = 0.0
            sup = 0
            for k in range(kk):
                d = np.float64(dist[row, k])
                if not np.isfinite(d):
                    continue
                j = idx[row, k]
                dc = min(d, cap)
                w = np.exp(-(dc * dc) * inv2s2)
                if has_w:
                    w *= wts[j]
                if w > 1e-3:
                    sup += 1
                x0 = Ppad[j, 0] - px
                x1 = Ppad[j, 1] - py
                x2 = Ppad[j, 2] - pz
                U = x0 * ax + x1 * ay + x2 * az
                V = x0 * bx + x1 * by + x2 * bz
                Z = x0 * cx + x1 * cy + x2 * cz
                w1 = w * U
                w2 = w1 * U
                w3 = w2 * U
                w4 = w3 * U
                v2 = V * V
                v3 = v2 * V
                v4 = v3 * V
                s00 += w
                s01 += w * V
                s02 += w * v2
                s03 += w * v3
                s04 += w * v4
                s10 += w1
                s11 += w1 * V
                s12 += w1 * v2
                s13 += w1 * v3
                s20 += w2
                s21 += w2 * V
                s22 += w2 * v2
                s30 += w3
                s31 += w3 * V
                s40 += w4
                z0 = w * Z
                z1 = w1 * Z
                z2 = w2 * Z
                t00 += z0
                t01 += z0 * V
                t02 += z0 * v2
                t10 += z1
                t11 += z1 * V
                t20 += z2
                zz += z0 * Z
            S[0, 0] = s00
            S[0, 1] = s01
            S[0, 2] = s02
            S[0, 3] = s03
            S[0, 4] = s04
            S[1, 0] = s10
            S[1, 1] = s11
            S[1, 2] = s12
            S[1, 3] = s13
            S[2, 0] = s20
            S[2, 1] = s21
            S[2, 2] = s22
            S[3, 0] = s30
            S[3, 1] = s31
            S[4, 0] = s40
            T[0, 0] = t00
            T[0, 1] = t01
            T[0, 2] = t02
            T[1, 0] = t10
            T[1, 1] = t11
            T[2, 0] = t20
            res = _finish(S, T, zz, pa, pb, pc, radius, M, bv, L, y)
            for p in range(m):
                out_x[q, p] = y[p]
            out_res[q] = res
            out_sup[q] = sup


@njit(parallel=True, cache=True)
def jet_rows_cubic(Ppad, Qc, idx, dist, rows, t1, t2, n0, radius, wts, pa, pb, pc, out_x, out_res,
                   out_sup):
    """The jet kernel for the cubic (degree 3): the 28 + 10 moments in scalar accumulators."""
    m = pa.shape[0]
    nr = rows.shape[0]
    kk = idx.shape[1]
    inv_r = 1.0 / radius
    inv2s2 = 1.0 / (2.0 * (0.5 * radius) ** 2)
    cap = 3.0 * radius
    has_w = wts.shape[0] > 0
    nb = (nr + 255) // 256
    for blk in prange(nb):
        S = np.empty((7, 7))
        T = np.empty((4, 4))
        M = np.empty((m, m))
        bv = np.empty(m)
        L = np.empty((m, m))
        y = np.empty(m)
        for q in range(blk * 256, min(nr, blk * 256 + 256)):
            row = rows[q]
            px, py, pz = Qc[row, 0], Qc[row, 1], Qc[row, 2]
            ax, ay, az = t1[q, 0] * inv_r, t1[q, 1] * inv_r, t1[q, 2] * inv_r
            bx, by, bz = t2[q, 0] * inv_r, t2[q, 1] * inv_r, t2[q, 2] * inv_r
            cx, cy, cz = n0[q, 0] * inv_r, n0[q, 1] * inv_r, n0[q, 2] * inv_r
            s00 = s01 = s02 = s03 = s04 = s05 = s06 = s10 = s11 = s12 = s13 = s14 = 0.0
            s15 = s20 = s21 = s22 = s23 = s24 = s30 = s31 = s32 = s33 = s40 = s41 = 0.0
            s42 = s50 = s51 = s60 = t00 = t01 = t02 = t03 = t10 = t11 = t12 = t20 = 0.0
            t21 = t30 = zz = 0.0
            sup = 0
            for k in range(kk):
                d = np.float64(dist[row, k])
                if not np.isfinite(d):
                    continue
                j = idx[row, k]
                dc = min(d, cap)
                w = np.exp(-(dc * dc) * inv2s2)
                if has_w:
                    w *= wts[j]
                if w > 1e-3:
                    sup += 1
                x0 = Ppad[j, 0] - px
                x1 = Ppad[j, 1] - py
                x2 = Ppad[j, 2] - pz
                U = x0 * ax + x1 * ay + x2 * az
                V = x0 * bx + x1 * by + x2 * bz
                Z = x0 * cx + x1 * cy + x2 * cz
                w1 = w * U
                w2 = w1 * U
                w3 = w2 * U
                w4 = w3 * U
                w5 = w4 * U
                w6 = w5 * U
                v2 = V * V
                v3 = v2 * V
                v4 = v3 * V
                v5 = v4 * V
                v6 = v5 * V
                s00 += w
                s01 += w * V
                s02 += w * v2
                s03 += w * v3
                s04 += w * v4
                s05 += w * v5
                s06 += w * v6
                s10 += w1
                s11 += w1 * V
                s12 += w1 * v2
                s13 += w1 * v3
                s14 += w1 * v4
                s15 += w1 * v5
                s20 += w2
                s21 += w2 * V
                s22 += w2 * v2
                s23 += w2 * v3
                s24 += w2 * v4
                s30 += w3
                s31 += w3 * V
                s32 += w3 * v2
                s33 += w3 * v3
                s40 += w4
                s41 += w4 * V
                s42 += w4 * v2
                s50 += w5
                s51 += w5 * V
                s60 += w6
                z0 = w * Z
                z1 = w1 * Z
                z2 = w2 * Z
                z3 = w3 * Z
                t00 += z0
                t01 += z0 * V
                t02 += z0 * v2
                t03 += z0 * v3
                t10 += z1
                t11 += z1 * V
                t12 += z1 * v2
                t20 += z2
                t21 += z2 * V
                t30 += z3
                zz += z0 * Z
            S[0, 0] = s00
            S[0, 1] = s01
            S[0, 2] = s02
            S[0, 3] = s03
            S[0, 4] = s04
            S[0, 5] = s05
            S[0, 6] = s06
            S[1, 0] = s10
            S[1, 1] = s11
            S[1, 2] = s12
            S[1, 3] = s13
            S[1, 4] = s14
            S[1, 5] = s15
            S[2, 0] = s20
            S[2, 1] = s21
            S[2, 2] = s22
            S[2, 3] = s23
            S[2, 4] = s24
            S[3, 0] = s30
            S[3, 1] = s31
            S[3, 2] = s32
            S[3, 3] = s33
            S[4, 0] = s40
            S[4, 1] = s41
            S[4, 2] = s42
            S[5, 0] = s50
            S[5, 1] = s51
            S[6, 0] = s60
            T[0, 0] = t00
            T[0, 1] = t01
            T[0, 2] = t02
            T[0, 3] = t03
            T[1, 0] = t10
            T[1, 1] = t11
            T[1, 2] = t12
            T[2, 0] = t20
            T[2, 1] = t21
            T[3, 0] = t30
            res = _finish(S, T, zz, pa, pb, pc, radius, M, bv, L, y)
            for p in range(m):
                out_x[q, p] = y[p]
            out_res[q] = res
            out_sup[q] = sup



# ------------------------------------------------------------------------------------------
# ring operator, normals
# ------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True)
def csr_matmat(indptr, indices, data, X):
    """Y = A X for a CSR matrix A and a dense (n, c) X, rows in parallel.

    Y = A X for a CSR matrix A and a dense (n, c) X, each row summed in index order from 0
    (the order of scipy's ``csr_matvecs``, hence identical results), rows in parallel.
    """
    n = indptr.shape[0] - 1
    c = X.shape[1]
    Y = np.zeros((n, c), dtype=X.dtype)
    for i in prange(n):
        for p in range(indptr[i], indptr[i + 1]):
            a = data[p]
            j = indices[p]
            for k in range(c):
                Y[i, k] += a * X[j, k]
    return Y


@njit(parallel=True, cache=True)
def normalise_rows(X):
    """Unit rows X/‖X‖ in place (rows of zero norm stay zero); ‖x‖ = √((x0² + x1²) + x2²)."""
    for i in prange(X.shape[0]):
        s = 0.0
        for k in range(X.shape[1]):
            s += X[i, k] * X[i, k]
        ln = np.sqrt(s)
        for k in range(X.shape[1]):
            X[i, k] = X[i, k] / ln if ln > 0 else 0.0
    return X


@njit(cache=True)
def face_normal_sums(V, F):
    """Area-weighted normal directions and cross-product norms summed per vertex.

    Sum over each vertex's faces of the face cross products (area-weighted normal directions,
    accumulated face by face as ``np.bincount`` does) and the faces' cross-product norms.
    """
    out = np.zeros((V.shape[0], 3))
    norms = np.empty(F.shape[0])
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        n0, n1, n2 = face_cross(V, a, b, c)
        for v in (a, b, c):
            out[v, 0] += n0
            out[v, 1] += n1
            out[v, 2] += n2
        norms[f] = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    return out, norms


# ------------------------------------------------------------------------------------------
# base tensor
# ------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True)
def base_blend(dd, ii, Nc, ns, Tb, t1, t2, eps, out):
    """Blend the k nearest cell tensors to the vertices and restrict them to (t1, t2).

    Blend the cell tensors ``Tb`` (upper triangles) of the k nearest cells ``ii`` (distances
    ``dd``) to the vertices with inverse-distance weights 1/(d + eps) over the cells whose
    normal faces the vertex's (dot > 0.3; the nearest cell if none), and restrict the result to
    the tangent frame (t1, t2): ``out`` (m, 3) = (e, f, g). Same arithmetic, in the same order,
    as the numpy blend it replaced.
    """
    m, k = ii.shape
    for r in prange(m):
        w = np.empty(k)
        s = 0.0
        for j in range(k):
            c = ii[r, j]
            dot = Nc[c, 0] * ns[r, 0] + Nc[c, 1] * ns[r, 1] + Nc[c, 2] * ns[r, 2]
            w[j] = 1.0 / (dd[r, j] + eps) if dot > 0.3 else 0.0
            s += w[j]
        if s == 0:
            w[0] = 1.0
            s = 0.0
            for j in range(k):
                s += w[j]
        t = np.zeros(6)
        for j in range(k):
            wj = w[j] / s
            c = ii[r, j]
            for q in range(6):
                t[q] += wj * Tb[c, q]
        a0, a1, a2 = t1[r, 0], t1[r, 1], t1[r, 2]
        b0, b1, b2 = t2[r, 0], t2[r, 1], t2[r, 2]
        # the terms of curvature._project6, upper triangle (xx, xy, xz, yy, yz, zz)
        e = 0.0
        f = 0.0
        g = 0.0
        e += t[0] * a0 * a0
        f += t[0] * a0 * b0
        g += t[0] * b0 * b0
        e += 2.0 * t[1] * a0 * a1
        f += t[1] * (a0 * b1 + a1 * b0)
        g += 2.0 * t[1] * b0 * b1
        e += 2.0 * t[2] * a0 * a2
        f += t[2] * (a0 * b2 + a2 * b0)
        g += 2.0 * t[2] * b0 * b2
        e += t[3] * a1 * a1
        f += t[3] * a1 * b1
        g += t[3] * b1 * b1
        e += 2.0 * t[4] * a1 * a2
        f += t[4] * (a1 * b2 + a2 * b1)
        g += 2.0 * t[4] * b1 * b2
        e += t[5] * a2 * a2
        f += t[5] * a2 * b2
        g += t[5] * b2 * b2
        out[r, 0] = e
        out[r, 1] = f
        out[r, 2] = g


# ------------------------------------------------------------------------------------------
# radius search on a cell grid
# ------------------------------------------------------------------------------------------


@njit(cache=True)
def _cell(x, lo, h):
    return np.int64(np.floor((np.float64(x) - lo) / h)) + 1


@njit(cache=True)
def grid_build(P32, h):
    """Cell grid of cube side ``h`` over float32 points.

    Returns (sorted cell keys (n,), the point order (n,), the points in that order (n, 3), the
    grid's lower corner (3,), its padded dimensions (3,), a bound on the candidates of one query (27
    × the most points in a cell) and, unless the grid has more than 8 cells per point, the first
    sorted position of each cell (empty otherwise)). Cell (i, j, k), counted from 1 so that every
    neighbour of an occupied cell has a valid key, has key (i·D_y + j)·D_z + k.
    """
    n = P32.shape[0]
    lo = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    for a in range(3):
        m = np.inf
        M = -np.inf
        for i in range(n):
            v = np.float64(P32[i, a])
            m = min(m, v)
            M = max(M, v)
        lo[a] = m
        dims[a] = np.int64(np.floor((M - m) / h)) + 3
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        ci = _cell(P32[i, 0], lo[0], h)
        cj = _cell(P32[i, 1], lo[1], h)
        ck_ = _cell(P32[i, 2], lo[2], h)
        keys[i] = (ci * dims[1] + cj) * dims[2] + ck_
    order = np.argsort(keys, kind="mergesort")        # stable: ties keep the point order
    skeys = keys[order]
    most = 0                                          # the most points in one cell
    run = 0
    for i in range(n):
        run = run + 1 if i > 0 and skeys[i] == skeys[i - 1] else 1
        most = max(most, run)
    Ps = np.empty((n, 3), dtype=np.float32)
    for i in range(n):
        for a in range(3):
            Ps[i, a] = P32[order[i], a]
    total = dims[0] * dims[1] * dims[2]
    if total <= 8 * n + 4096:                         # a dense table of the cells' first points
        start = np.zeros(total + 1, dtype=np.int64)
        for i in range(n):
            start[skeys[i] + 1] += 1
        for c in range(total):
            start[c + 1] += start[c]
    else:                                             # sparse grid: binary searches instead
        start = np.zeros(0, dtype=np.int64)
    return skeys, order, Ps, lo, dims, 27 * most, start


@njit(cache=True)
def _lower_bound(a, x):
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _select(bd, bi, cnt, k):
    """Sort the first ``cnt`` candidates by (squared distance, id).

    Sort the first ``cnt`` candidates by (squared distance, id) (insertion sort; only for
    the rare balls holding more than ``k`` points, of which the first ``k`` are then kept).
    """
    for a in range(1, cnt):
        d, i = bd[a], bi[a]
        s = a - 1
        while s >= 0 and (bd[s] > d or (bd[s] == d and bi[s] > i)):
            bd[s + 1] = bd[s]
            bi[s + 1] = bi[s]
            s -= 1
        bd[s + 1] = d
        bi[s + 1] = i
    return min(cnt, k)


@njit(parallel=True, cache=True)
def grid_ball(Q32, skeys, order, Ps, lo, dims, most, start, h, radius, n_points, lookup, ncols,
              qn, facing, idx_out, dist_out):
    """The points within ``radius`` of each query, from the 27 grid cells around it.

    The points within ``radius`` of each query (float32 squared distances
    (Δx² + Δy²) + Δz² ≤ r²), at most K = ``idx_out.shape[1]``, from the 27 cells of side ``h``
    (≥ r) around the query's cell (``most`` bounds their count; ``start``: the cells' first
    positions, or empty for binary searches), with the facing test.

    Order: the grid's (cell by cell, then point id), fixed whatever the thread count; a ball
    holding more than K points keeps its K nearest (ties by id), nearest first. Missing
    entries get (``n_points``, inf); ``lookup`` maps the ids of a sub-sampled grid back to the
    points; with ``ncols`` (3, n + 1) float32 normal columns (empty: no test), neighbours whose
    float32 normal dot product with the query normal ``qn`` is ≤ ``facing`` get distance inf.
    """
    q = Q32.shape[0]
    k = idx_out.shape[1]
    r2 = np.float32(radius) * np.float32(radius)
    use_lookup = lookup.shape[0] > 0
    use_normals = ncols.shape[1] > 0
    dense = start.shape[0] > 0
    f = np.float32(facing)
    inf = np.float32(np.inf)
    nblk = (q + 255) // 256
    for blk in prange(nblk):
        bd = np.empty(max(most, k), dtype=np.float32)
        bi = np.empty(max(most, k), dtype=np.int64)
        run0 = np.empty(9, dtype=np.int64)
        run1 = np.empty(9, dtype=np.int64)
        last = np.int64(-1)
        for r in range(blk * 256, min(q, blk * 256 + 256)):
            qx, qy, qz = Q32[r, 0], Q32[r, 1], Q32[r, 2]
            ci = _cell(qx, lo[0], h)
            cj = _cell(qy, lo[1], h)
            cz = _cell(qz, lo[2], h)
            key = (ci * dims[1] + cj) * dims[2] + cz
            if key != last:                  # the 9 runs of 3 cells (k − 1 … k + 1) in the grid
                last = key
                t = 0
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        i = ci + di
                        j = cj + dj
                        k0 = max(cz - 1, 1)
                        k1 = min(cz + 1, dims[2] - 2)
                        if i < 1 or i > dims[0] - 2 or j < 1 or j > dims[1] - 2 or k0 > k1:
                            run0[t] = 0
                            run1[t] = 0
                        else:
                            base = (i * dims[1] + j) * dims[2]
                            if dense:
                                run0[t] = start[base + k0]
                                run1[t] = start[base + k1 + 1]
                            else:
                                run0[t] = _lower_bound(skeys, base + k0)
                                run1[t] = _lower_bound(skeys, base + k1 + 1)
                        t += 1
            cnt = 0
            for t in range(9):
                for p in range(run0[t], run1[t]):
                    dx = Ps[p, 0] - qx
                    dy = Ps[p, 1] - qy
                    dz = Ps[p, 2] - qz
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 <= r2:
                        bd[cnt] = d2
                        bi[cnt] = order[p]
                        cnt += 1
            if cnt > k:
                cnt = _select(bd, bi, cnt, k)
            for jj in range(k):
                if jj < cnt:
                    i = bi[jj]
                    d = np.sqrt(bd[jj])
                    if use_lookup:
                        i = lookup[i]
                else:
                    i = n_points
                    d = inf
                if use_normals:
                    dot = ncols[0, i] * qn[r, 0] + ncols[1, i] * qn[r, 1] + ncols[2, i] * qn[r, 2]
                    if dot <= f:
                        d = inf
                idx_out[r, jj] = i
                dist_out[r, jj] = d


# ------------------------------------------------------------------------------------------
# prominent direction
# ------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True)
def max_cubic(C, th, B, theta_out, value_out):
    """θ maximising f(θ) = C(w_θ, w_θ, w_θ) per row.

    The best of the sampled angles ``th`` (``B`` (4, S): cos³, 3cos²sin, 3cos sin², sin³ at them), a
    parabolic step (clipped to half a sample), one Newton step on f′ = 0 where f″ < 0 and the step
    is under half a sample; the maximum f at the final θ. See
    :func:`stelaevis.dor._jet.max_cubic_direction`.
    """
    ns = th.shape[0]
    step = 2.0 * np.pi / ns
    for i in prange(C.shape[0]):
        a, b, cc, d = C[i, 0], C[i, 1], C[i, 2], C[i, 3]
        best = 0
        fb = -np.inf
        for j in range(ns):
            v = a * B[0, j] + b * B[1, j] + cc * B[2, j] + d * B[3, j]
            if v > fb or j == 0:
                fb = v
                best = j
        jm = (best - 1) % ns
        jp = (best + 1) % ns
        fm = a * B[0, jm] + b * B[1, jm] + cc * B[2, jm] + d * B[3, jm]
        fp = a * B[0, jp] + b * B[1, jp] + cc * B[2, jp] + d * B[3, jp]
        den = fm - 2.0 * fb + fp
        shift = 0.5 * (fm - fp) / den if den != 0 else 0.0
        theta = th[best] + min(max(shift, -0.5), 0.5) * step
        c, s = np.cos(theta), np.sin(theta)
        c2, s2 = c * c, s * s
        f = c * (a * c2 + 3.0 * cc * s2) + s * (3.0 * b * c2 + d * s2)
        g = -a * c2 * s + b * (c2 * c - 2.0 * c * s2) + cc * (2.0 * c2 * s - s2 * s) + d * s2 * c
        h = a * c * s2 + b * (s2 * s - 2.0 * c2 * s) + cc * (c2 * c - 2.0 * c * s2) + d * s * c2
        fpp = 6.0 * h - 3.0 * f
        if fpp < 0:
            dt = -3.0 * g / fpp
            if abs(dt) < 0.5 * step:
                theta = theta + dt
                c, s = np.cos(theta), np.sin(theta)
                c2, s2 = c * c, s * s
        theta_out[i] = theta
        value_out[i] = c * (a * c2 + (3.0 * cc) * s2) + s * ((3.0 * b) * c2 + d * s2)


# ------------------------------------------------------------------------------------------
# tensors in tangent frames
# ------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True)
def embed6(II, t1, t2, out):
    """Upper triangles (xx, xy, xz, yy, yz, zz) of e t1t1ᵀ + f (t1t2ᵀ + t2t1ᵀ) + g t2t2ᵀ."""
    for r in prange(II.shape[0]):
        e, f, g = II[r, 0], II[r, 1], II[r, 2]
        k = 0
        for i in range(3):
            for j in range(i, 3):
                out[r, k] = (e * t1[r, i] * t1[r, j] + f * (t1[r, i] * t2[r, j]
                                                            + t2[r, i] * t1[r, j])
                             + g * t2[r, i] * t2[r, j])
                k += 1


@njit(parallel=True, cache=True)
def line_tensors(theta, strength, t1, t2, out):
    """float32 upper triangles of s v vᵀ for v = cos θ t1 + sin θ t2 (computed in float64)."""
    for r in prange(theta.shape[0]):
        c, s = np.cos(theta[r]), np.sin(theta[r])
        v0 = c * t1[r, 0] + s * t2[r, 0]
        v1 = c * t1[r, 1] + s * t2[r, 1]
        v2 = c * t1[r, 2] + s * t2[r, 2]
        w = strength[r]
        out[r, 0] = w * (v0 * v0)
        out[r, 1] = w * (v0 * v1)
        out[r, 2] = w * (v0 * v2)
        out[r, 3] = w * (v1 * v1)
        out[r, 4] = w * (v1 * v2)
        out[r, 5] = w * (v2 * v2)


@njit(parallel=True, cache=True)
def line_axis(T, t1, t2, out):
    """Angle from t1 of the principal axis of tensors restricted to (t1, t2).

    Angle from t1 of the principal axis of the float32 tensors ``T`` (upper triangles)
    restricted to (t1, t2): ½ atan2(2f, e − g) of (e, f, g) = (t1ᵀTt1, t1ᵀTt2, t2ᵀTt2), the
    terms summed in the order of ``curvature._project6``.
    """
    for r in prange(T.shape[0]):
        a0, a1, a2 = t1[r, 0], t1[r, 1], t1[r, 2]
        b0, b1, b2 = t2[r, 0], t2[r, 1], t2[r, 2]
        x0, x1, x2 = np.float64(T[r, 0]), np.float64(T[r, 1]), np.float64(T[r, 2])
        x3, x4, x5 = np.float64(T[r, 3]), np.float64(T[r, 4]), np.float64(T[r, 5])
        e = 0.0
        f = 0.0
        g = 0.0
        e += x0 * a0 * a0
        f += x0 * a0 * b0
        g += x0 * b0 * b0
        e += 2.0 * x1 * a0 * a1
        f += x1 * (a0 * b1 + a1 * b0)
        g += 2.0 * x1 * b0 * b1
        e += 2.0 * x2 * a0 * a2
        f += x2 * (a0 * b2 + a2 * b0)
        g += 2.0 * x2 * b0 * b2
        e += x3 * a1 * a1
        f += x3 * a1 * b1
        g += x3 * b1 * b1
        e += 2.0 * x4 * a1 * a2
        f += x4 * (a1 * b2 + a2 * b1)
        g += 2.0 * x4 * b1 * b2
        e += x5 * a2 * a2
        f += x5 * a2 * b2
        g += x5 * b2 * b2
        out[r] = 0.5 * np.arctan2(2.0 * f, e - g)


@njit(parallel=True, cache=True)
def tangent_frame(n):
    """:func:`stelaevis._core.neighbours.tangent_frame` in one pass (the same arithmetic).

    T1 = helper × n normalised, helper = x (|n_x| < 0.9) or y; t2 = n × t1.
    """
    t1 = np.empty_like(n)
    t2 = np.empty_like(n)
    for i in prange(n.shape[0]):
        n0, n1, n2 = n[i, 0], n[i, 1], n[i, 2]
        if abs(n0) < 0.9:
            a0, a1, a2 = 0.0, -n2, n1
        else:
            a0, a1, a2 = n2, 0.0, -n0
        ln = max(np.sqrt(a0 * a0 + a1 * a1 + a2 * a2), 1e-300)
        a0, a1, a2 = a0 / ln, a1 / ln, a2 / ln
        t1[i, 0], t1[i, 1], t1[i, 2] = a0, a1, a2
        t2[i, 0] = n1 * a2 - n2 * a1
        t2[i, 1] = n2 * a0 - n0 * a2
        t2[i, 2] = n0 * a1 - n1 * a0
    return t1, t2


@njit(parallel=True, cache=True)
def grid_count(Q32, skeys, order, Ps, lo, dims, most, start, h, radius):
    """Number of points within ``radius`` of each query.

    Number of points within ``radius`` of each query (the test of :func:`grid_ball`,
    uncapped), to size the ball arrays.
    """
    q = Q32.shape[0]
    out = np.zeros(q, dtype=np.int64)
    r2 = np.float32(radius) * np.float32(radius)
    dense = start.shape[0] > 0
    for r in prange(q):
        qx, qy, qz = Q32[r, 0], Q32[r, 1], Q32[r, 2]
        ci = _cell(qx, lo[0], h)
        cj = _cell(qy, lo[1], h)
        cz = _cell(qz, lo[2], h)
        k0 = max(cz - 1, 1)
        k1 = min(cz + 1, dims[2] - 2)
        cnt = 0
        for di in range(-1, 2):
            for dj in range(-1, 2):
                i = ci + di
                j = cj + dj
                if i < 1 or i > dims[0] - 2 or j < 1 or j > dims[1] - 2 or k0 > k1:
                    continue
                base = (i * dims[1] + j) * dims[2]
                if dense:
                    a, b = start[base + k0], start[base + k1 + 1]
                else:
                    a, b = _lower_bound(skeys, base + k0), _lower_bound(skeys, base + k1 + 1)
                for p in range(a, b):
                    dx = Ps[p, 0] - qx
                    dy = Ps[p, 1] - qy
                    dz = Ps[p, 2] - qz
                    if dx * dx + dy * dy + dz * dz <= r2:
                        cnt += 1
        out[r] = cnt
    return out


@njit(parallel=True, cache=True)
def grid_knn(X, C, skeys, order, lo, dims, start, g, k, dd, ii, ok):
    """The ``k`` nearest of the points ``C`` to each query ``X``, nearest first.

    The ``k`` nearest of the points ``C`` to each query ``X`` (float64), nearest first (ties
    by id), from the 27 cells of side ``g`` around the query's cell of a :func:`grid_build` grid
    of C; ``ok[r]`` is False where that block cannot prove the result (fewer than k points in
    it, or the k-th farther than g: the caller asks a k-d tree there). Distances
    √((Δx² + Δy²) + Δz²), as ``scipy.spatial.cKDTree`` computes them.
    """
    q = X.shape[0]
    dense = start.shape[0] > 0
    for r in prange(q):
        bd = np.full(k, np.inf)
        bi = np.full(k, -1, dtype=np.int64)
        x0, x1, x2 = X[r, 0], X[r, 1], X[r, 2]
        ci = _cell(x0, lo[0], g)
        cj = _cell(x1, lo[1], g)
        cz = _cell(x2, lo[2], g)
        k0 = max(cz - 1, 1)
        k1 = min(cz + 1, dims[2] - 2)
        for di in range(-1, 2):
            for dj in range(-1, 2):
                i = ci + di
                j = cj + dj
                if i < 1 or i > dims[0] - 2 or j < 1 or j > dims[1] - 2 or k0 > k1:
                    continue
                base = (i * dims[1] + j) * dims[2]
                if dense:
                    a, b = start[base + k0], start[base + k1 + 1]
                else:
                    a, b = _lower_bound(skeys, base + k0), _lower_bound(skeys, base + k1 + 1)
                for p in range(a, b):
                    c = order[p]
                    e0 = x0 - C[c, 0]
                    e1 = x1 - C[c, 1]
                    e2 = x2 - C[c, 2]
                    d2 = e0 * e0 + e1 * e1 + e2 * e2
                    if d2 < bd[k - 1] or (d2 == bd[k - 1] and c < bi[k - 1]):
                        s = k - 1
                        while s > 0 and (bd[s - 1] > d2 or (bd[s - 1] == d2 and bi[s - 1] > c)):
                            bd[s] = bd[s - 1]
                            bi[s] = bi[s - 1]
                            s -= 1
                        bd[s] = d2
                        bi[s] = c
        for j in range(k):
            dd[r, j] = np.sqrt(bd[j])
            ii[r, j] = bi[j]
        ok[r] = bi[k - 1] >= 0 and dd[r, k - 1] <= g * (1.0 - 1e-9)
