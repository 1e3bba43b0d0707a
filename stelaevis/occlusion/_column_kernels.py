"""Compiled column crossings of the exact VO on closed meshes, without a ray tracer.

The exact VO (:mod:`stelaevis.occlusion.exact`) sweeps each brick along each axis by one
column per node of the voxel lattice in the two other axes. On a closed mesh it needs only
every crossing of each column, with the orientation sign of d·n (:func:`stelaevis._core.rays.
crossings`, Embree's all-hits rays). Here the triangles are binned once per axis on the column
lattice (in cells of :data:`CELL` columns per side), and each brick's S × S columns are
rasterised: a column crosses a triangle whose 2-D projection holds the column's point (an
inclusive edge test with a relative tolerance :data:`EDGE_EPS`, so that a column through a
shared edge or vertex hits every incident face), at the t of the barycentric interpolation,
in float64. The hits are then merged as :func:`~stelaevis._core.rays.crossings` merges
Embree's (the same ``merge_eps`` and sign rules). No BVH, and no Open3D.

Imported lazily, like :mod:`stelaevis.occlusion._exact_kernels`; every kernel is
``@njit(cache=True, nogil=True)`` and serial (one brick at a time; a few crossings per column).
"""

from __future__ import annotations

import numpy as np
from numba import njit

CELL = 16          # columns per side of a binning cell
EDGE_EPS = 1e-9    # inclusive edge test: barycentric coordinates >= -EDGE_EPS


@njit(cache=True, nogil=True)
def bin_triangles(V, F, o1, o2, g1, g2, h, cell):  # pragma: no cover
    """Bin the triangles on the column lattice of the axes ``o1``, ``o2``.

    Column (j1, j2) passes through (g1 + j1 h, g2 + j2 h). A triangle goes into every cell
    (``cell`` columns per side) that its lattice bounding box (the columns that can cross it,
    widened by a relative 1e-9 for the inclusive edge test) meets. Returns ``(lo, hi, nc1,
    nc2, cstart, tri)``: per triangle its box (lo, hi: (M, 2) inclusive, lo > hi when it holds
    no column), the cell counts per axis and the triangles of each cell (CSR, cell index
    c1 nc2 + c2).
    """
    M = F.shape[0]
    lo = np.empty((M, 2), dtype=np.int64)
    hi = np.empty((M, 2), dtype=np.int64)
    m1 = 0
    m2 = 0
    for f in range(M):
        a = F[f, 0]
        b = F[f, 1]
        c = F[f, 2]
        for k in range(2):
            ax = o1 if k == 0 else o2
            g = g1 if k == 0 else g2
            x0 = (V[a, ax] - g) / h
            x1 = (V[b, ax] - g) / h
            x2 = (V[c, ax] - g) / h
            mn = min(x0, min(x1, x2))
            mx = max(x0, max(x1, x2))
            pad = 1e-9 * (mx - mn) + 1e-12 * (abs(mx) + 1.0)
            lo[f, k] = max(int(np.ceil(mn - pad)), 0)
            hi[f, k] = int(np.floor(mx + pad))
        if lo[f, 0] <= hi[f, 0] and lo[f, 1] <= hi[f, 1]:
            m1 = max(m1, hi[f, 0])
            m2 = max(m2, hi[f, 1])
    nc1 = m1 // cell + 1
    nc2 = m2 // cell + 1
    cnt = np.zeros(nc1 * nc2 + 1, dtype=np.int64)
    for f in range(M):
        if lo[f, 0] > hi[f, 0] or lo[f, 1] > hi[f, 1]:
            continue
        for c1 in range(lo[f, 0] // cell, hi[f, 0] // cell + 1):
            for c2 in range(lo[f, 1] // cell, hi[f, 1] // cell + 1):
                cnt[c1 * nc2 + c2 + 1] += 1
    cstart = np.cumsum(cnt)
    pos = cstart[:-1].copy()
    tri = np.empty(cstart[-1], dtype=np.int64)
    for f in range(M):
        if lo[f, 0] > hi[f, 0] or lo[f, 1] > hi[f, 1]:
            continue
        for c1 in range(lo[f, 0] // cell, hi[f, 0] // cell + 1):
            for c2 in range(lo[f, 1] // cell, hi[f, 1] // cell + 1):
                q = c1 * nc2 + c2
                tri[pos[q]] = f
                pos[q] += 1
    return lo, hi, nc1, nc2, cstart, tri


@njit(cache=True, nogil=True)
def window_triangles(lo, hi, k1, k2, e1, e2, nc1, nc2, cstart, tri, cell):  # pragma: no cover
    """The triangles whose lattice box meets the window [k1, e1] × [k2, e2], each once.

    The window covers cells of :func:`bin_triangles`; a triangle binned in several of them is
    taken in the first of its cells inside the window (the cell of (max(lo, k1), max(lo, k2))),
    in cell order, then in the order of the cell's list.
    """
    b1 = max(k1, 0) // cell
    b2 = max(k2, 0) // cell
    f1 = min(e1 // cell, nc1 - 1)
    f2 = min(e2 // cell, nc2 - 1)
    room = 0
    for c1 in range(b1, f1 + 1):
        for c2 in range(b2, f2 + 1):
            room += cstart[c1 * nc2 + c2 + 1] - cstart[c1 * nc2 + c2]
    out = np.empty(room, dtype=np.int64)
    m = 0
    for c1 in range(b1, f1 + 1):
        for c2 in range(b2, f2 + 1):
            q = c1 * nc2 + c2
            for j in range(cstart[q], cstart[q + 1]):
                f = tri[j]
                if max(lo[f, 0], k1) // cell != c1 or max(lo[f, 1], k2) // cell != c2:
                    continue
                if (min(hi[f, 0], e1) >= max(lo[f, 0], k1)
                        and min(hi[f, 1], e2) >= max(lo[f, 1], k2)):
                    out[m] = f
                    m += 1
    return out[:m]


@njit(cache=True, nogil=True)
def brick_crossings(V, F, fn, a, o1, o2, g1, g2, h, start, length, k1, k2, S, lo, hi,
                    nc1, nc2, cstart, tri, cell, eps, merge_eps):  # pragma: no cover
    """Merged crossings of the S × S columns (k1 + i1, k2 + i2) along axis ``a``.

    Column i1 S + i2 runs from ``start`` to ``start + length`` along ``a`` (t in [0, 1]).
    Returns ``(splits, ray_ids, t, faces, sign)`` as :func:`stelaevis._core.rays.crossings`:
    per column its crossings sorted by t, hits closer than ``merge_eps + 2e-6 t`` merged into
    the first one, the sign that of the summed d·n (0 where |Σ d·n| < ¼ Σ |d·n|).
    """
    n = S * S
    e1 = k1 + S - 1
    e2 = k2 + S - 1
    cand = window_triangles(lo, hi, k1, k2, e1, e2, nc1, nc2, cstart, tri, cell)
    cap = 0
    for f in cand:
        cap += ((min(hi[f, 0], e1) - max(lo[f, 0], k1) + 1)
                * (min(hi[f, 1], e2) - max(lo[f, 1], k2) + 1))
    col = np.empty(cap, dtype=np.int64)
    tt = np.empty(cap)
    ff = np.empty(cap, dtype=np.int64)
    m = 0
    for f in cand:
        ia = F[f, 0]
        ib = F[f, 1]
        ic = F[f, 2]
        for j1 in range(max(lo[f, 0], k1), min(hi[f, 0], e1) + 1):
            p1 = g1 + j1 * h
            a1 = V[ia, o1] - p1
            b1_ = V[ib, o1] - p1
            c1_ = V[ic, o1] - p1
            for j2 in range(max(lo[f, 1], k2), min(hi[f, 1], e2) + 1):
                p2 = g2 + j2 * h
                a2 = V[ia, o2] - p2
                b2_ = V[ib, o2] - p2
                c2_ = V[ic, o2] - p2
                wa = b1_ * c2_ - b2_ * c1_     # opposite vertex a
                wb = c1_ * a2 - c2_ * a1
                wc = a1 * b2_ - a2 * b1_
                area = wa + wb + wc
                if area == 0.0:
                    continue
                la = wa / area
                lb = wb / area
                lc = wc / area
                if la < -eps or lb < -eps or lc < -eps:
                    continue
                x = la * V[ia, a] + lb * V[ib, a] + lc * V[ic, a]
                t = (x - start) / length
                if t < 0.0 or t > 1.0:
                    continue
                col[m] = (j1 - k1) * S + (j2 - k2)
                tt[m] = t
                ff[m] = f
                m += 1
    # group by column, sort each column by t (insertion sort: a few hits per column)
    cnt = np.zeros(n + 1, dtype=np.int64)
    for i in range(m):
        cnt[col[i] + 1] += 1
    hs = np.cumsum(cnt)
    pos = hs[:-1].copy()
    st = np.empty(m)
    sf = np.empty(m, dtype=np.int64)
    for i in range(m):
        p = pos[col[i]]
        st[p] = tt[i]
        sf[p] = ff[i]
        pos[col[i]] += 1
    for c in range(n):
        for i in range(hs[c] + 1, hs[c + 1]):
            tv = st[i]
            fv = sf[i]
            k = i - 1
            while k >= hs[c] and (st[k] > tv or (st[k] == tv and sf[k] > fv)):
                st[k + 1] = st[k]
                sf[k + 1] = sf[k]
                k -= 1
            st[k + 1] = tv
            sf[k + 1] = fv
    # merge coincident hits (a column through a shared edge or vertex)
    splits = np.zeros(n + 1, dtype=np.int64)
    ray = np.empty(m, dtype=np.int64)
    t_out = np.empty(m)
    f_out = np.empty(m, dtype=np.int64)
    sg = np.empty(m, dtype=np.int8)
    g = 0
    for c in range(n):
        i = hs[c]
        while i < hs[c + 1]:
            dsum = length * fn[sf[i], a]
            dabs = abs(dsum)
            k = i + 1
            while k < hs[c + 1] and st[k] - st[k - 1] <= merge_eps + 2e-6 * abs(st[k]):
                dn = length * fn[sf[k], a]
                dsum += dn
                dabs += abs(dn)
                k += 1
            ray[g] = c
            t_out[g] = st[i]
            f_out[g] = sf[i]
            s = 0
            if dsum > 0.0:
                s = 1
            elif dsum < 0.0:
                s = -1
            if abs(dsum) < 0.25 * dabs:
                s = 0
            sg[g] = s
            g += 1
            i = k
        splits[c + 1] = g
    return splits, ray[:g], t_out[:g], f_out[:g], sg[:g]
