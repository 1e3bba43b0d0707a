"""Compiled (numba) kernels of the O(F) Rusinkiewicz path (:mod:`stelaevis.dor._rusinkiewicz`).

Same conventions as :mod:`stelaevis.dor._curvature_kernels` (imported lazily, ``@njit(cache=True)``,
no ``fastmath``: IEEE arithmetic in the order written, no fused multiply-adds). The kernels repeat
the numpy code of :mod:`stelaevis.dor._rusinkiewicz` operation for operation, with one exception:
the small normal equations of each face (3 × 3 for II, 4 × 4 for C, both symmetric positive
definite and tridiagonal) are solved by a tridiagonal LDLᵀ instead of LAPACK's LU with partial
pivoting (``np.linalg.solve``), which changes the face tensors in the last bits only (quantified
in ``docs/curvature.md``, Speed; checked by the tests).

Layout: per-face kernels run in parallel over faces and write one row per face; the push to the
vertices is a *gather* over a vertex → corner list (:func:`corner_lists`) ordered as
``np.bincount`` sums (corner 0 of every face in face order, then corner 1, then corner 2, the
three partial sums added in that order), so every output row is computed by one thread in a fixed
order: results do not depend on the number of threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from stelaevis.dor import _curvature_kernels as _ck  # noqa: F401  (sets the threading layer first)


@njit(cache=True)
def corner_lists(F, n):
    """Vertex → corner lists.

    ``ptr`` (n + 1,) and ``ent`` (3F,) with entries 3 f + k (face f, corner k), each vertex's
    entries ordered by k, then by f.
    """
    m = F.shape[0]
    cnt = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            cnt[F[f, k] + 1] += 1
    for i in range(n):
        cnt[i + 1] += cnt[i]
    cur = cnt[:-1].copy()
    ent = np.empty(3 * m, dtype=np.int64)
    for k in range(3):
        for f in range(m):
            v = F[f, k]
            ent[cur[v]] = 3 * f + k
            cur[v] += 1
    return cnt, ent


@njit(parallel=True, cache=True)
def ring_smooth(indptr, indices, data, X, passes, normalise):
    """Apply the 1-ring average ``passes`` times, optionally normalising the rows.

    ``passes`` times X ← A X (the ring average of :func:`stelaevis.dor.curvatures.ring_apply`:
    each row summed in index order from 0, as scipy's CSR product), with ``normalise`` each row
    then divided by max(√((x0² + x1²) + x2²), 1e-300) as ``np.linalg.norm(axis=1)`` computes it
    (3 columns). Two buffers for all passes.
    """
    n = indptr.shape[0] - 1
    c = X.shape[1]
    cur = X.copy()
    nxt = np.empty_like(X)
    nb = (n + 255) // 256
    for _ in range(passes):
        for blk in prange(nb):
            s = np.empty(c)
            for i in range(blk * 256, min(n, blk * 256 + 256)):
                s[:] = 0.0
                for p in range(indptr[i], indptr[i + 1]):
                    a = data[p]
                    j = indices[p]
                    for q in range(c):
                        s[q] += a * cur[j, q]
                if normalise:
                    ln = max(np.sqrt((s[0] * s[0] + s[1] * s[1]) + s[2] * s[2]), 1e-300)
                    for q in range(c):
                        nxt[i, q] = s[q] / ln
                else:
                    for q in range(c):
                        nxt[i, q] = s[q]
        cur, nxt = nxt, cur
    return cur


@njit(cache=True)
def _frame(V, F, f, e, tb):
    """Face frame of ``_rusinkiewicz._face_frames``.

    Edges e (3, 3) (edge j opposite vertex j), tb (2, 3) = (t, b); returns the area.
    """
    i0, i1, i2 = F[f, 0], F[f, 1], F[f, 2]
    for a in range(3):
        e[0, a] = V[i2, a] - V[i1, a]
        e[1, a] = V[i0, a] - V[i2, a]
        e[2, a] = V[i1, a] - V[i0, a]
    # nf = cross(e2, −e1), numpy's order: (a1 b2 − a2 b1, a2 b0 − a0 b2, a0 b1 − a1 b0)
    b0, b1, b2 = -e[1, 0], -e[1, 1], -e[1, 2]
    n0 = e[2, 1] * b2 - e[2, 2] * b1
    n1 = e[2, 2] * b0 - e[2, 0] * b2
    n2 = e[2, 0] * b1 - e[2, 1] * b0
    area2 = np.sqrt((n0 * n0 + n1 * n1) + n2 * n2)
    d = max(area2, 1e-300)
    n0, n1, n2 = n0 / d, n1 / d, n2 / d
    le = max(np.sqrt((e[0, 0] * e[0, 0] + e[0, 1] * e[0, 1]) + e[0, 2] * e[0, 2]), 1e-300)
    t0, t1, t2 = e[0, 0] / le, e[0, 1] / le, e[0, 2] / le
    tb[0, 0], tb[0, 1], tb[0, 2] = t0, t1, t2
    tb[1, 0] = n1 * t2 - n2 * t1
    tb[1, 1] = n2 * t0 - n0 * t2
    tb[1, 2] = n0 * t1 - n1 * t0
    return 0.5 * area2


@njit(cache=True)
def _dot3(x, i, y, j):
    return (x[i, 0] * y[j, 0] + x[i, 1] * y[j, 1]) + x[i, 2] * y[j, 2]


@njit(cache=True)
def _qf(T, r, x, y):
    """xᵀ T y for an upper-triangle tensor T[r] and 3-vectors x, y.

    xᵀ T y of ``_rusinkiewicz._qf`` for the upper triangle T[r] (00, 01, 02, 11, 12, 22) and
    3-vectors x, y.
    """
    return (T[r, 0] * x[0] * y[0] + T[r, 3] * x[1] * y[1] + T[r, 5] * x[2] * y[2]
            + T[r, 1] * (x[0] * y[1] + x[1] * y[0])
            + T[r, 2] * (x[0] * y[2] + x[2] * y[0])
            + T[r, 4] * (x[1] * y[2] + x[2] * y[1]))


@njit(parallel=True, cache=True)
def face_second_form(V, F, nrm, out):
    """Per face.

    The least-squares II_f = (e, f, g) in the face frame (t, b) from the three edges and the normal
    differences along them, embedded in 3-D; ``out`` (F, 7) = area × the upper triangle (00, 01, 02,
    11, 12, 22) of e ttᵀ + f (tbᵀ + btᵀ) + g bbᵀ, and the area.
    """
    m = F.shape[0]
    nb = (m + 1023) // 1024
    for blk in prange(nb):
        e = np.empty((3, 3))
        tb = np.empty((2, 3))
        dn = np.empty((3, 3))
        for f in range(blk * 1024, min(m, blk * 1024 + 1024)):
            area = _frame(V, F, f, e, tb)
            i0, i1, i2 = F[f, 0], F[f, 1], F[f, 2]
            for a in range(3):
                dn[0, a] = nrm[i2, a] - nrm[i1, a]
                dn[1, a] = nrm[i0, a] - nrm[i2, a]
                dn[2, a] = nrm[i1, a] - nrm[i0, a]
            suu = 0.0
            suv = 0.0
            svv = 0.0
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            for j in range(3):
                u = _dot3(e, j, tb, 0)
                v = _dot3(e, j, tb, 1)
                suu += u * u
                suv += u * v
                svv += v * v
                dt = _dot3(dn, j, tb, 0)
                db = _dot3(dn, j, tb, 1)
                r0 += u * dt
                r1 += v * dt + u * db
                r2 += v * db
            eps = 1e-12 * (suu + svv) + 1e-300
            # tridiagonal LDLᵀ of [[suu, suv, 0], [suv, suu + svv, suv], [0, suv, svv]] + eps I
            d0 = suu + eps
            l1 = suv / d0
            d1 = ((suu + svv) + eps) - l1 * suv
            l2 = suv / d1
            d2 = (svv + eps) - l2 * suv
            z1 = r1 - l1 * r0
            z2 = r2 - l2 * z1
            gg = z2 / d2
            ff = z1 / d1 - l2 * gg
            ee = r0 / d0 - l1 * ff
            q = 0
            for i in range(3):
                for j in range(i, 3):
                    c = (ee * tb[0, i] * tb[0, j]
                         + ff * (tb[0, i] * tb[1, j] + tb[1, i] * tb[0, j])
                         + gg * tb[1, i] * tb[1, j])
                    out[f, q] = area * c
                    q += 1
            out[f, 6] = area


@njit(parallel=True, cache=True)
def vertex_second_form(ptr, ent, fdata, t1, t2, out):
    """Gather the face second forms to the vertices as tangent-plane tensors.

    Gather the :func:`face_second_form` rows to the vertices (area-weighted mean, summed as
    ``np.bincount`` per corner), restrict to (t1, t2) as ``_project6`` and embed again as
    ``embed6``: ``out`` (n, 6) = the tangent-plane tensor e t1t1ᵀ + f (t1t2ᵀ + t2t1ᵀ) + g t2t2ᵀ.
    """
    n = ptr.shape[0] - 1
    nb = (n + 255) // 256
    for blk in prange(nb):
        acc = np.empty(7)
        part = np.empty(7)
        T = np.empty((1, 6))
        x = np.empty(3)
        y = np.empty(3)
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            acc[:] = 0.0
            part[:] = 0.0
            kprev = 0
            for p in range(ptr[i], ptr[i + 1]):
                f = ent[p] // 3
                k = ent[p] - 3 * f
                while kprev < k:
                    for q in range(7):
                        acc[q] += part[q]
                        part[q] = 0.0
                    kprev += 1
                for q in range(7):
                    part[q] += fdata[f, q]
            while kprev < 3:
                for q in range(7):
                    acc[q] += part[q]
                    part[q] = 0.0
                kprev += 1
            den = max(acc[6], 1e-300)
            for q in range(6):
                T[0, q] = acc[q] / den
            for a in range(3):
                x[a] = t1[i, a]
                y[a] = t2[i, a]
            ee = _qf(T, 0, x, x)
            ff = _qf(T, 0, x, y)
            gg = _qf(T, 0, y, y)
            q = 0
            for a in range(3):
                for b in range(a, 3):
                    out[i, q] = (ee * x[a] * x[b] + ff * (x[a] * y[b] + y[a] * x[b])
                                 + gg * y[a] * y[b])
                    q += 1


@njit(parallel=True, cache=True)
def project_embed(T6, t1, t2, II, out):
    """The tangent-plane part of the tensors T6.

    II = ``_project6``(T6) in (t1, t2), and ``out`` = ``embed6``(II) (the tangent-plane part
    of T6, upper triangles).
    """
    n = T6.shape[0]
    for i in prange(n):
        x0, x1, x2 = t1[i, 0], t1[i, 1], t1[i, 2]
        y0, y1, y2 = t2[i, 0], t2[i, 1], t2[i, 2]
        a0, a1, a2, a3, a4, a5 = T6[i, 0], T6[i, 1], T6[i, 2], T6[i, 3], T6[i, 4], T6[i, 5]
        ee = (a0 * x0 * x0 + a3 * x1 * x1 + a5 * x2 * x2 + a1 * (x0 * x1 + x1 * x0)
              + a2 * (x0 * x2 + x2 * x0) + a4 * (x1 * x2 + x2 * x1))
        ff = (a0 * x0 * y0 + a3 * x1 * y1 + a5 * x2 * y2 + a1 * (x0 * y1 + x1 * y0)
              + a2 * (x0 * y2 + x2 * y0) + a4 * (x1 * y2 + x2 * y1))
        gg = (a0 * y0 * y0 + a3 * y1 * y1 + a5 * y2 * y2 + a1 * (y0 * y1 + y1 * y0)
              + a2 * (y0 * y2 + y2 * y0) + a4 * (y1 * y2 + y2 * y1))
        II[i, 0] = ee
        II[i, 1] = ff
        II[i, 2] = gg
        q = 0
        for a in range(3):
            xa = t1[i, a]
            ya = t2[i, a]
            for b in range(a, 3):
                out[i, q] = (ee * xa * t1[i, b] + ff * (xa * t2[i, b] + ya * t1[i, b])
                             + gg * ya * t2[i, b])
                q += 1


@njit(parallel=True, cache=True)
def face_derivative(V, F, T6, out):
    """Per face.

    The least-squares C_f = (a, b, c, d) in the face frame (t, b) from the edges and the differences
    of the vertex tensors ``T6`` (upper triangles) restricted to the face plane; ``out`` (F, 11) =
    (a, b, c, d, t, b, area).
    """
    m = F.shape[0]
    nb = (m + 1023) // 1024
    for blk in prange(nb):
        e = np.empty((3, 3))
        tb = np.empty((2, 3))
        fv = np.empty((3, 3))
        dII = np.empty((3, 3))
        tt = np.empty(3)
        bb = np.empty(3)
        for f in range(blk * 1024, min(m, blk * 1024 + 1024)):
            area = _frame(V, F, f, e, tb)
            for a in range(3):
                tt[a] = tb[0, a]
                bb[a] = tb[1, a]
            for k in range(3):
                v = F[f, k]
                fv[k, 0] = _qf(T6, v, tt, tt)
                fv[k, 1] = _qf(T6, v, tt, bb)
                fv[k, 2] = _qf(T6, v, bb, bb)
            for a in range(3):
                dII[0, a] = fv[2, a] - fv[1, a]
                dII[1, a] = fv[0, a] - fv[2, a]
                dII[2, a] = fv[1, a] - fv[0, a]
            suu = 0.0
            suv = 0.0
            svv = 0.0
            r0 = 0.0
            r1 = 0.0
            r2 = 0.0
            r3 = 0.0
            for j in range(3):
                u = _dot3(e, j, tb, 0)
                v = _dot3(e, j, tb, 1)
                suu += u * u
                suv += u * v
                svv += v * v
                r0 += u * dII[j, 0]
                r1 += v * dII[j, 0] + u * dII[j, 1]
                r2 += v * dII[j, 1] + u * dII[j, 2]
                r3 += v * dII[j, 2]
            eps = 1e-12 * (suu + svv) + 1e-300
            # tridiagonal LDLᵀ of diag (suu, suu + svv, suu + svv, svv) + eps I, off-diagonal suv
            d0 = suu + eps
            l1 = suv / d0
            d1 = ((suu + svv) + eps) - l1 * suv
            l2 = suv / d1
            d2 = ((suu + svv) + eps) - l2 * suv
            l3 = suv / d2
            d3 = (svv + eps) - l3 * suv
            z1 = r1 - l1 * r0
            z2 = r2 - l2 * z1
            z3 = r3 - l3 * z2
            c3 = z3 / d3
            c2 = z2 / d2 - l3 * c3
            c1 = z1 / d1 - l2 * c2
            c0 = r0 / d0 - l1 * c1
            out[f, 0] = c0
            out[f, 1] = c1
            out[f, 2] = c2
            out[f, 3] = c3
            for a in range(3):
                out[f, 4 + a] = tt[a]
                out[f, 7 + a] = bb[a]
            out[f, 10] = area


@njit(cache=True)
def _form3(a, b, c, d, x0, x1, y0, y1, z0, z1):
    return (a * x0 * y0 * z0
            + b * (x0 * y0 * z1 + x0 * y1 * z0 + x1 * y0 * z0)
            + c * (x0 * y1 * z1 + x1 * y0 * z1 + x1 * y1 * z0)
            + d * x1 * y1 * z1)


@njit(parallel=True, cache=True)
def vertex_derivative(ptr, ent, fdata, t1, t2, out):
    """Area-weighted mean of the face derivative tensors in each vertex's frame.

    Restrict the :func:`face_derivative` tensors to each corner vertex's frame (t1, t2) and
    take the area-weighted mean (summed as ``np.bincount`` per corner): ``out`` (n, 4).
    """
    n = ptr.shape[0] - 1
    nb = (n + 255) // 256
    for blk in prange(nb):
        acc = np.empty(5)
        part = np.empty(5)
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            acc[:] = 0.0
            part[:] = 0.0
            p0, p1, p2 = t1[i, 0], t1[i, 1], t1[i, 2]
            q0, q1, q2 = t2[i, 0], t2[i, 1], t2[i, 2]
            kprev = 0
            for p in range(ptr[i], ptr[i + 1]):
                f = ent[p] // 3
                k = ent[p] - 3 * f
                while kprev < k:
                    for q in range(5):
                        acc[q] += part[q]
                        part[q] = 0.0
                    kprev += 1
                a, b, c, d = fdata[f, 0], fdata[f, 1], fdata[f, 2], fdata[f, 3]
                ta0, ta1, ta2 = fdata[f, 4], fdata[f, 5], fdata[f, 6]
                ba0, ba1, ba2 = fdata[f, 7], fdata[f, 8], fdata[f, 9]
                area = fdata[f, 10]
                x0 = (ta0 * p0 + ta1 * p1) + ta2 * p2
                x1 = (ba0 * p0 + ba1 * p1) + ba2 * p2
                y0 = (ta0 * q0 + ta1 * q1) + ta2 * q2
                y1 = (ba0 * q0 + ba1 * q1) + ba2 * q2
                part[0] += area * _form3(a, b, c, d, x0, x1, x0, x1, x0, x1)
                part[1] += area * _form3(a, b, c, d, x0, x1, x0, x1, y0, y1)
                part[2] += area * _form3(a, b, c, d, x0, x1, y0, y1, y0, y1)
                part[3] += area * _form3(a, b, c, d, y0, y1, y0, y1, y0, y1)
                part[4] += area
            while kprev < 3:
                for q in range(5):
                    acc[q] += part[q]
                    part[q] = 0.0
                kprev += 1
            den = max(acc[4], 1e-300)
            for q in range(4):
                out[i, q] = acc[q] / den


@njit(cache=True)
def _ring_row(F, ptr, ent, i, buf):
    """Sorted columns of row i of the 1-ring operator.

    Sorted columns of row i of the 1-ring operator (self, then the two other vertices of
    each incident face) in ``buf``; returns their count and the number of distinct ones.
    """
    cnt = 1
    buf[0] = i
    for p in range(ptr[i], ptr[i + 1]):
        f = ent[p] // 3
        k = ent[p] - 3 * f
        buf[cnt] = F[f, (k + 1) % 3]
        buf[cnt + 1] = F[f, (k + 2) % 3]
        cnt += 2
    for p in range(1, cnt):                     # insertion sort (short rows)
        c = buf[p]
        s = p - 1
        while s >= 0 and buf[s] > c:
            buf[s + 1] = buf[s]
            s -= 1
        buf[s + 1] = c
    u = 0
    for p in range(cnt):
        if p == 0 or buf[p] != buf[p - 1]:
            u += 1
    return cnt, u


@njit(parallel=True, cache=True)
def ring_from_corners(F, ptr, ent, like):
    """CSR arrays of the 1-ring averaging operator, built row by row in parallel.

    CSR arrays (indptr, indices, data; integer type of ``like``) of the 1-ring averaging
    operator, row by row in parallel from the :func:`corner_lists`: the matrix of
    ``scipy.sparse.csr_matrix(((1/deg)[rows], (rows, cols)))`` of the half-edge lists (sorted
    columns, 1/deg summed over each column's repetitions; equal terms, so the same sums in any
    order).
    """
    n = ptr.shape[0] - 1
    most = 1
    for i in range(n):
        most = max(most, 2 * (ptr[i + 1] - ptr[i]) + 1)
    uniq = np.zeros(n + 1, dtype=np.int64)
    nb = (n + 255) // 256
    for blk in prange(nb):
        buf = np.empty(most, dtype=np.int64)
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            uniq[i + 1] = _ring_row(F, ptr, ent, i, buf)[1]
    for i in range(n):
        uniq[i + 1] += uniq[i]
    indices = np.empty(uniq[n], dtype=like.dtype)
    data = np.empty(uniq[n])
    for blk in prange(nb):
        buf = np.empty(most, dtype=np.int64)
        for i in range(blk * 256, min(n, blk * 256 + 256)):
            cnt, _ = _ring_row(F, ptr, ent, i, buf)
            inv = 1.0 / np.float64(cnt)
            o = uniq[i] - 1
            for p in range(cnt):
                if p == 0 or buf[p] != buf[p - 1]:
                    o += 1
                    indices[o] = buf[p]
                    data[o] = inv
                else:
                    data[o] += inv
    return uniq.astype(like.dtype), indices, data
