"""Compiled (numba) kernels of :func:`stelaevis._core.neighbours.best_fit_planes`.

Imported lazily, inside :mod:`stelaevis._core.neighbours`, so ``import stelaevis`` never
imports numba. Every kernel is ``@njit(cache=True)`` (compiled once per install, loaded from
numba's cache in later processes), releases the GIL (``nogil``: a GUI thread keeps running) and
uses no ``fastmath``: the arithmetic is IEEE in the order written. They compute the same
quantities as the numpy/scipy implementation they replaced
(``neighbours._best_fit_planes_numpy``), operation for operation where that is possible:

* the cell and site keys, the per-cell moment sums (accumulated in vertex order, as
  ``np.bincount`` does: identical sums), the centroids and unit mean normals are identical;
* the ball of a site is the same set of cells (squared centroid distance ≤ r², as the k-d tree
  tests it, and a facing mean normal); its moments are summed in another order than the k-d
  tree's traversal, so the covariances differ by a few ulps of the uncentred second moments;
* the 3×3 eigenproblem is solved by cyclic Jacobi rotations instead of LAPACK's ``dsyevd``
  (both backward stable: the smallest eigenvector agrees to ~ε‖C‖ / (λ1 − λ0));
* the 4 nearest sites of each point are found in a grid of the sites (exact: a point whose 4th
  nearest site might lie outside the searched block is reported back and answered by the k-d
  tree); the blend repeats the numpy arithmetic, except that it only takes sites within r of
  the point (the numpy code blended sites from any distance into isolated vertices).

Row-parallel kernels (``prange``: the ball planes, the candidate lists, the blend, the frames)
compute each output row by one thread in a fixed order, and the scatter sums run serially: the
results do not depend on the number of threads. The cheap passes are serial on purpose: on a
busy machine each parallel launch can wait milliseconds for a core. The
kernels index without bounds checks: faces must refer to existing vertices
(:func:`stelaevis._core.meshutil.triangles` checks it).
"""

from __future__ import annotations

import os

import numba
import numpy as np
from numba import njit, prange

from stelaevis._core._mesh_kernels import face_cross

# the same threading-layer preference as the curvature kernels (stelaevis.dor._curvature_kernels:
# Open3D's old TBB makes numba warn; GNU OpenMP is safe from several threads)
if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

_MIX = np.int64(-7046029254386353131)    # 0x9E3779B97F4A7C15 as a signed 64-bit integer

# ------------------------------------------------------------------------------------------
# open-addressing hash table of non-negative int64 keys (empty slot: -1)
# ------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _slot(key, mask):
    h = key * _MIX
    h ^= h >> 29
    return h & mask


@njit(cache=True, inline="always")
def lookup(tab, key):
    """Value stored for ``key`` in the interleaved (key, value) table ``tab``, or -1."""
    mask = tab.shape[0] // 2 - 1
    h = _slot(key, mask)
    while True:
        k = tab[2 * h]
        if k == key:
            return tab[2 * h + 1]
        if k == -1:
            return -1
        h = (h + 1) & mask


@njit(cache=True, nogil=True)
def build_table(keys):
    """Interleaved hash table mapping ``keys[i]`` (distinct, ≥ 0) to ``i``; load ≤ 1/2."""
    size = 16
    while size < 2 * keys.shape[0]:
        size *= 2
    tab = np.full(2 * size, -1, dtype=np.int64)
    for i in range(keys.shape[0]):
        _insert(tab, keys[i], i, size - 1)
    return tab


# ------------------------------------------------------------------------------------------
# mesh quantities
# ------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def normals_and_areas(V, F):
    """Area-weighted vertex normals and vertex areas in one serial pass.

    :func:`stelaevis._core.meshutil.vertex_normals_and_areas` in one serial pass, with the same
    arithmetic (face cross products summed face by face, as ``np.bincount`` does; unit vertex
    normals, zero where the sum vanishes; a third of half of each face's cross-product norm).
    """
    n = V.shape[0]
    vn = np.zeros((n, 3))
    va = np.zeros(n)
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        n0, n1, n2 = face_cross(V, a, b, c)
        ar = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / 6.0
        for v in (a, b, c):
            vn[v, 0] += n0
            vn[v, 1] += n1
            vn[v, 2] += n2
            va[v] += ar
    for i in range(n):
        ln = np.sqrt(vn[i, 0] * vn[i, 0] + vn[i, 1] * vn[i, 1] + vn[i, 2] * vn[i, 2])
        for k in range(3):
            vn[i, k] = vn[i, k] / ln if ln > 0 else 0.0
    return vn, va


@njit(cache=True, nogil=True)
def bounds(V):
    """Per-axis sum, minimum and maximum of the rows of V (sums over 64 blocks, then added)."""
    n = V.shape[0]
    nb = 64
    part = np.zeros((nb, 9))
    for b in range(nb):
        lo = b * n // nb
        hi = (b + 1) * n // nb
        s0 = s1 = s2 = 0.0
        a0 = a1 = a2 = np.inf
        z0 = z1 = z2 = -np.inf
        for i in range(lo, hi):
            x, y, z = V[i, 0], V[i, 1], V[i, 2]
            s0 += x
            s1 += y
            s2 += z
            a0, a1, a2 = min(a0, x), min(a1, y), min(a2, z)
            z0, z1, z2 = max(z0, x), max(z1, y), max(z2, z)
        part[b, 0], part[b, 1], part[b, 2] = s0, s1, s2
        part[b, 3], part[b, 4], part[b, 5] = a0, a1, a2
        part[b, 6], part[b, 7], part[b, 8] = z0, z1, z2
    tot = np.zeros(3)
    mn = np.full(3, np.inf)
    mx = np.full(3, -np.inf)
    for b in range(nb):
        for k in range(3):
            tot[k] += part[b, k]
            mn[k] = min(mn[k], part[b, 3 + k])
            mx[k] = max(mx[k], part[b, 6 + k])
    return tot, mn, mx


# ------------------------------------------------------------------------------------------
# aggregation into (voxel, dominant normal direction) cells
# ------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def cell_keys(V, origin, N, cell, kmin, dims_c, m):
    """One int64 key per vertex whose order is (coarse voxel, voxel inside it, normal bucket).

    The voxel is floor((V − origin) / cell), counted from ``kmin``; the bucket 2·argmax|N| +
    (N_ax > 0) (argmax: the first maximum, as ``np.argmax``; ``N`` may have zero rows: bucket
    ignored, pass ``N`` of shape (0, 3)). Coarse voxels group ``m``³ voxels; with ``m = 1`` the
    key is the one of the numpy code, ``((x·d_y + y)·d_z + z)·6 + bucket``.
    """
    n = V.shape[0]
    key = np.empty(n, dtype=np.int64)
    inner = m * m * m * 6
    use_n = N.shape[0] > 0
    for i in range(n):
        x = np.int64(np.floor((V[i, 0] - origin[0]) / cell)) - kmin[0]
        y = np.int64(np.floor((V[i, 1] - origin[1]) / cell)) - kmin[1]
        z = np.int64(np.floor((V[i, 2] - origin[2]) / cell)) - kmin[2]
        b = 0
        if use_n:
            ax = 0
            best = abs(N[i, 0])
            if abs(N[i, 1]) > best:
                ax = 1
                best = abs(N[i, 1])
            if abs(N[i, 2]) > best:
                ax = 2
            b = 2 * ax + (1 if N[i, ax] > 0 else 0)
        cx, cy, cz = x // m, y // m, z // m
        rx, ry, rz = x - cx * m, y - cy * m, z - cz * m
        key[i] = ((cx * dims_c[1] + cy) * dims_c[2] + cz) * inner \
            + ((rx * m + ry) * m + rz) * 6 + b
    return key


@njit(cache=True, inline="always")
def _insert(tab, key, val, mask):
    """Insert (or find) ``key`` in the interleaved table ``tab`` (key, value pairs).

    Returns the stored value and whether it was new.
    """
    h = _slot(key, mask)
    while True:
        t = tab[2 * h]
        if t == key:
            return tab[2 * h + 1], False
        if t == -1:
            tab[2 * h] = key
            tab[2 * h + 1] = val
            return val, True
        h = (h + 1) & mask


@njit(cache=True, nogil=True)
def first_ids(key):
    """Number the distinct keys by first appearance.

    (id per item, the keys in that order, the first item of each).
    """
    n = key.shape[0]
    size = 1024
    tab = np.full(2 * size, -1, dtype=np.int64)
    mask = size - 1
    ids = np.empty(n, dtype=np.int64)
    uniq = np.empty(max(n, 1), dtype=np.int64)
    rep = np.empty(max(n, 1), dtype=np.int64)
    nu = 0
    last_key = -1
    last_id = -1
    for i in range(n):
        kk = key[i]
        if kk == last_key:                      # neighbours in the vertex order: same cell
            ids[i] = last_id
            continue
        v, new = _insert(tab, kk, nu, mask)
        if new:
            uniq[nu] = kk
            rep[nu] = i
            nu += 1
            if 2 * nu > size:                   # grow: twice the size, re-insert
                old = tab
                size *= 2
                mask = size - 1
                tab = np.full(2 * size, -1, dtype=np.int64)
                for s in range(old.shape[0] // 2):
                    if old[2 * s] != -1:
                        _insert(tab, old[2 * s], old[2 * s + 1], mask)
        ids[i] = v
        last_key = kk
        last_id = v
    return ids, uniq[:nu].copy(), rep[:nu].copy()


@njit(cache=True, nogil=True)
def accumulate(V, origin, N, w, inv, nc, second, site, ns):
    """Per-cell sums, vertex by vertex in vertex order.

    Per-cell sums, vertex by vertex in vertex order (the order of ``np.bincount``, hence the
    same sums): weight, w·x, w·x_a·x_b (``second``; pairs 00 01 02 11 12 22), w·n, count, with
    x = V − origin; vertex i goes to cell ``inv[i]``. With ``ns`` > 0 the same weight, w·x and
    w·n sums also go to the site ``site[i]``.
    """
    W = np.zeros(nc)
    S1 = np.zeros((nc, 3))
    S2 = np.zeros((nc, 6 if second else 0))
    SN = np.zeros((nc, 3))
    cnt = np.zeros(nc)
    Ws = np.zeros(ns)
    S1s = np.zeros((ns, 3))
    SNs = np.zeros((ns, 3))
    for i in range(V.shape[0]):
        c = inv[i]
        wi = w[i]
        x0 = V[i, 0] - origin[0]
        x1 = V[i, 1] - origin[1]
        x2 = V[i, 2] - origin[2]
        u0 = wi * x0
        u1 = wi * x1
        u2 = wi * x2
        v0 = wi * N[i, 0]
        v1 = wi * N[i, 1]
        v2 = wi * N[i, 2]
        W[c] += wi
        S1[c, 0] += u0
        S1[c, 1] += u1
        S1[c, 2] += u2
        if second:
            S2[c, 0] += u0 * x0
            S2[c, 1] += u0 * x1
            S2[c, 2] += u0 * x2
            S2[c, 3] += u1 * x1
            S2[c, 4] += u1 * x2
            S2[c, 5] += u2 * x2
        SN[c, 0] += v0
        SN[c, 1] += v1
        SN[c, 2] += v2
        cnt[c] += 1.0
        if ns > 0:
            s = site[i]
            Ws[s] += wi
            S1s[s, 0] += u0
            S1s[s, 1] += u1
            S1s[s, 2] += u2
            SNs[s, 0] += v0
            SNs[s, 1] += v1
            SNs[s, 2] += v2
    return W, S1, S2, SN, cnt, Ws, S1s, SNs


@njit(cache=True, nogil=True)
def remap(idx, table):
    """idx[i] = table[idx[i]] in place (int64); returns idx."""
    for i in range(idx.shape[0]):
        idx[i] = table[idx[i]]
    return idx


@njit(cache=True, nogil=True)
def centroids_and_unit(W, S1, SN):
    """C = S1 / max(W, 1e-300) and SN / ‖SN‖ (zero where ‖SN‖ = 0), ‖x‖ = √((x0² + x1²) + x2²)."""
    n = W.shape[0]
    C = np.empty((n, 3))
    U = np.empty((n, 3))
    for i in range(n):
        d = max(W[i], 1e-300)
        ln = np.sqrt(SN[i, 0] * SN[i, 0] + SN[i, 1] * SN[i, 1] + SN[i, 2] * SN[i, 2])
        for k in range(3):
            C[i, k] = S1[i, k] / d
            U[i, k] = SN[i, k] / ln if ln > 0 else 0.0
    return C, U


# ------------------------------------------------------------------------------------------
# planes in a ball of cells
# ------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def eigh3(A, E):
    """Eigenvalues (ascending) and eigenvectors of a symmetric 3×3 matrix.

    Eigenvalues of the symmetric 3×3 ``A`` (destroyed) ascending, and in ``E`` (3×3) the unit
    eigenvectors as columns, by cyclic Jacobi rotations (Rutishauser's formulation); returns
    (λ0, λ1, λ2). Ties keep the lower column index first (a zero matrix gives the identity).
    """
    for r in range(3):
        for c in range(3):
            E[r, c] = 1.0 if r == c else 0.0
    for _sweep in range(50):
        off = abs(A[0, 1]) + abs(A[0, 2]) + abs(A[1, 2])
        if off == 0.0:
            break
        for pq in range(3):
            p = 0 if pq < 2 else 1
            q = 1 if pq == 0 else 2
            apq = A[p, q]
            if apq == 0.0:
                continue
            app, aqq = A[p, p], A[q, q]
            if _sweep > 3 and abs(apq) <= 1e-18 * (abs(app) + abs(aqq)):
                A[p, q] = 0.0                   # negligible: the off-diagonal is gone
                A[q, p] = 0.0
                continue
            theta = (aqq - app) / (2.0 * apq)
            if abs(theta) > 1e150:
                t = 0.5 / theta
            else:
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            tau = s / (1.0 + c)
            A[p, p] = app - t * apq
            A[q, q] = aqq + t * apq
            A[p, q] = 0.0
            A[q, p] = 0.0
            r = 3 - p - q
            arp, arq = A[r, p], A[r, q]
            A[r, p] = arp - s * (arq + tau * arp)
            A[p, r] = A[r, p]
            A[r, q] = arq + s * (arp - tau * arq)
            A[q, r] = A[r, q]
            for k in range(3):
                ekp, ekq = E[k, p], E[k, q]
                E[k, p] = ekp - s * (ekq + tau * ekp)
                E[k, q] = ekq + s * (ekp - tau * ekq)
    # sort ascending (stable), columns with them
    l0, l1, l2 = A[0, 0], A[1, 1], A[2, 2]
    i0, i1, i2 = 0, 1, 2
    if l1 < l0:
        l0, l1 = l1, l0
        i0, i1 = i1, i0
    if l2 < l1:
        l1, l2 = l2, l1
        i1, i2 = i2, i1
        if l1 < l0:
            l0, l1 = l1, l0
            i0, i1 = i1, i0
    e0 = (E[0, i0], E[1, i0], E[2, i0])
    e1 = (E[0, i1], E[1, i1], E[2, i1])
    e2 = (E[0, i2], E[1, i2], E[2, i2])
    for k in range(3):
        E[k, 0], E[k, 1], E[k, 2] = e0[k], e1[k], e2[k]
    return l0, l1, l2


@njit(parallel=True, cache=True, nogil=True)
def ball_planes(Q, shift, QN, C, U, W, S1, S2, cnt, gstart, tab, kmin, dims, m, cell, radius,
                normal, center, planarity, support):
    """The plane of the cells within ``radius`` of each point of ``Q − shift`` (centred).

    A cell counts when ‖Q_i − C_j‖² ≤ r² (the squares summed x, y, z, as the k-d tree does) and
    its unit mean normal U_j faces ``QN[i]`` (dot > 0). Cells are sorted by coarse voxel (m³
    voxels of size ``cell``; group g holds cells ``gstart[g]:gstart[g+1]``, found by the hash
    table of its key); every coarse voxel that can hold a centroid within r is visited (a
    centroid lies in its voxel's closed box; one voxel of margin covers the rounding). Outputs:
    the eigenvector of the smallest eigenvalue of the weighted covariance, turned to face
    ``QN``, the weighted centroid, λ0 / Σλ (clipped to [0, 1]) and the summed counts.
    """
    r2 = radius * radius
    dcx = (dims[0] + m - 1) // m
    dcy = (dims[1] + m - 1) // m
    dcz = (dims[2] + m - 1) // m
    for i in prange(Q.shape[0]):
        q0, q1, q2 = Q[i, 0] - shift[0], Q[i, 1] - shift[1], Q[i, 2] - shift[2]
        n0, n1, n2 = QN[i, 0], QN[i, 1], QN[i, 2]
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        empty = False
        for k in range(3):
            qk = Q[i, k] - shift[k]
            # clamped in floating point: a point far outside (or NaN) never reaches int64
            af = np.floor((qk - radius) / cell) - 1.0 - kmin[k]
            bf = np.floor((qk + radius) / cell) + 1.0 - kmin[k]
            if not (af <= dims[k] - 1 and bf >= 0):
                empty = True
                af, bf = 0.0, 0.0
            a = np.int64(max(af, 0.0))
            b = np.int64(min(bf, dims[k] - 1.0))
            lo[k] = a // m
            hi[k] = b // m
        sw = 0.0
        s10 = s11 = s12 = 0.0
        s20 = s21 = s22 = s23 = s24 = s25 = 0.0
        sc = 0.0
        if not empty:
            for cx in range(lo[0], min(hi[0], dcx - 1) + 1):
                for cy in range(lo[1], min(hi[1], dcy - 1) + 1):
                    for cz in range(lo[2], min(hi[2], dcz - 1) + 1):
                        g = lookup(tab, (cx * dcy + cy) * dcz + cz)
                        if g < 0:
                            continue
                        for j in range(gstart[g], gstart[g + 1]):
                            d0 = q0 - C[j, 0]
                            d1 = q1 - C[j, 1]
                            d2 = q2 - C[j, 2]
                            if d0 * d0 + d1 * d1 + d2 * d2 > r2:
                                continue
                            if not (n0 * U[j, 0] + n1 * U[j, 1] + n2 * U[j, 2] > 0):
                                continue
                            sw += W[j]
                            s10 += S1[j, 0]
                            s11 += S1[j, 1]
                            s12 += S1[j, 2]
                            s20 += S2[j, 0]
                            s21 += S2[j, 1]
                            s22 += S2[j, 2]
                            s23 += S2[j, 3]
                            s24 += S2[j, 4]
                            s25 += S2[j, 5]
                            sc += cnt[j]
        wd = max(sw, 1e-300)
        m0, m1, m2 = s10 / wd, s11 / wd, s12 / wd
        A = np.empty((3, 3))
        E = np.empty((3, 3))
        A[0, 0] = s20 / wd - m0 * m0
        A[0, 1] = s21 / wd - m0 * m1
        A[0, 2] = s22 / wd - m0 * m2
        A[1, 1] = s23 / wd - m1 * m1
        A[1, 2] = s24 / wd - m1 * m2
        A[2, 2] = s25 / wd - m2 * m2
        A[1, 0], A[2, 0], A[2, 1] = A[0, 1], A[0, 2], A[1, 2]
        l0, l1, l2 = eigh3(A, E)
        e0, e1, e2 = E[0, 0], E[1, 0], E[2, 0]
        if e0 * n0 + e1 * n1 + e2 * n2 < 0:
            e0, e1, e2 = -e0, -e1, -e2
        normal[i, 0], normal[i, 1], normal[i, 2] = e0, e1, e2
        center[i, 0], center[i, 1], center[i, 2] = m0, m1, m2
        p = l0 / max(l0 + l1 + l2, 1e-300)
        planarity[i] = min(max(p, 0.0), 1.0)
        support[i] = sc


# ------------------------------------------------------------------------------------------
# blend from the nearest sites
# ------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _blend(i, q0, q1, q2, qn0, qn1, qn2, ids, dd, k, reach, cn, cc, cp, cs, eps, wg, sg, normal,
           center, planarity, support):
    """Inverse-distance blend of the k nearest sites.

    Inverse-distance blend of the k sites ``ids`` (distances ``dd``, ascending) that face the
    point's normal and lie within ``reach`` (= r) of it, as the numpy code does (which had no
    reach); if none does, the nearest one within reach, turned to face; if no site is within
    reach, no support (zero normal and support, the point as centre). ``wg``, ``sg``: work
    arrays of k; q: the point, centred.
    """
    tot = 0.0
    for j in range(k):
        s = ids[j]
        dot = cn[s, 0] * qn0 + cn[s, 1] * qn1 + cn[s, 2] * qn2
        wg[j] = 1.0 / (dd[j] + eps) if dot > 0 and dd[j] <= reach else 0.0
        sg[j] = np.sign(dot + (1.0 if dot == 0 else 0.0))
        tot += wg[j]
    if tot == 0:
        if dd[0] > reach:
            normal[i, 0], normal[i, 1], normal[i, 2] = 0.0, 0.0, 0.0
            center[i, 0], center[i, 1], center[i, 2] = q0, q1, q2
            planarity[i] = 0.0
            support[i] = 0.0
            return
        wg[0] = 1.0
        tot = 1.0
    a0 = a1 = a2 = 0.0
    b0 = b1 = b2 = 0.0
    pl = 0.0
    su = 0.0
    for j in range(k):
        s = ids[j]
        wj = wg[j] / tot
        a0 += wj * (cn[s, 0] * sg[j])
        a1 += wj * (cn[s, 1] * sg[j])
        a2 += wj * (cn[s, 2] * sg[j])
        b0 += wj * cc[s, 0]
        b1 += wj * cc[s, 1]
        b2 += wj * cc[s, 2]
        pl += wj * cp[s]
        su += wj * cs[s]
    normal[i, 0], normal[i, 1], normal[i, 2] = a0, a1, a2
    center[i, 0], center[i, 1], center[i, 2] = b0, b1, b2
    planarity[i] = pl
    support[i] = su


@njit(parallel=True, cache=True, nogil=True)
def query_groups(Q, origin, g, kmin, dims, tab):
    """Site-grid group (the voxel of size ``g``, if it holds sites) of each point, or -1."""
    out = np.empty(Q.shape[0], dtype=np.int64)
    for i in prange(Q.shape[0]):
        key = 0
        inside = True
        for k in range(3):
            # in floating point first: a point far outside (or NaN) never reaches int64
            xf = np.floor((Q[i, k] - origin[k]) / g) - kmin[k]
            if not (xf >= 0 and xf < dims[k]):
                inside = False
                break
            key = key * dims[k] + np.int64(xf)
        out[i] = lookup(tab, key) if inside else -1
    return out


@njit(parallel=True, cache=True, nogil=True)
def group_candidates(gkey, gstart, tab, dims):
    """For each site voxel G (key ``gkey[G]``, sites ``gstart[G]:gstart[G+1]``).

    The sites of the 3×3×3 voxels around it, then those of the rest of the 5×5×5 block, as one CSR
    list (``cand[cstart[G]:cstart[G+1]]``, the first ``cinner[G]`` from the 3×3×3 block; int32).
    """
    ng = gkey.shape[0]
    dy, dz = dims[1], dims[2]
    count = np.zeros(ng + 1, dtype=np.int64)
    cinner = np.zeros(ng, dtype=np.int64)
    cand = np.empty(0, dtype=np.int32)
    for fill in range(2):
        if fill == 1:
            for G in range(ng):
                count[G + 1] += count[G]
            cand = np.empty(count[ng], dtype=np.int32)
        for G in prange(ng):
            gx = gkey[G] // (dy * dz)
            gy = (gkey[G] // dz) % dy
            gz = gkey[G] % dz
            c = count[G] if fill == 1 else 0
            for ring in range(2):                 # the 3×3×3 block first, then its shell
                for x in range(max(gx - 2, 0), min(gx + 2, dims[0] - 1) + 1):
                    for y in range(max(gy - 2, 0), min(gy + 2, dy - 1) + 1):
                        for z in range(max(gz - 2, 0), min(gz + 2, dz - 1) + 1):
                            inner = abs(x - gx) <= 1 and abs(y - gy) <= 1 and abs(z - gz) <= 1
                            if inner != (ring == 0):
                                continue
                            h = lookup(tab, (x * dy + y) * dz + z)
                            if h < 0:
                                continue
                            for s in range(gstart[h], gstart[h + 1]):
                                if fill == 1:
                                    cand[c] = s
                                c += 1
                if ring == 0 and fill == 0:
                    cinner[G] = c
            if fill == 0:
                count[G + 1] = c
    return count, cinner, cand


@njit(cache=True, inline="always")
def _nearest(q0, q1, q2, cand, c0, c1, Cs, k, found, ids, d2s):
    """Merge candidates into the nearest sites kept so far.

    Merge the candidates ``cand[c0:c1]`` into the ``found`` nearest sites kept (ascending
    squared distance, ties by lower index); returns the new count (≤ k).
    """
    for c in range(c0, c1):
        s = cand[c]
        e0 = q0 - Cs[s, 0]
        e1 = q1 - Cs[s, 1]
        e2 = q2 - Cs[s, 2]
        d2 = e0 * e0 + e1 * e1 + e2 * e2
        if found == k and not (d2 < d2s[k - 1] or (d2 == d2s[k - 1] and s < ids[k - 1])):
            continue
        j = found if found < k else k - 1
        while j > 0 and (d2s[j - 1] > d2 or (d2s[j - 1] == d2 and ids[j - 1] > s)):
            d2s[j] = d2s[j - 1]
            ids[j] = ids[j - 1]
            j -= 1
        d2s[j] = d2
        ids[j] = s
        if found < k:
            found += 1
    return found


@njit(cache=True, inline="always")
def _clearance(q0, q1, q2, lo0, lo1, lo2, g, half):
    """Distance from q to the outside of a block of voxels.

    Distance from q to the outside of the block of voxels lo − half … lo + half (voxel lo
    has its lower corner at lo·g): a site outside the block is at least this far.
    """
    a = min(q0 - (lo0 - half) * g, (lo0 + half + 1) * g - q0)
    a = min(a, min(q1 - (lo1 - half) * g, (lo1 + half + 1) * g - q1))
    return min(a, min(q2 - (lo2 - half) * g, (lo2 + half + 1) * g - q2))


@njit(parallel=True, cache=True, nogil=True)
def blend_points(Q, origin, QN, qgroup, cstart, cinner, cand, gkey, kmin, dims, Cs, cn, cc, cp,
                 cs, g, slop, k, reach, eps, normal, center, planarity, support, unresolved):
    """Blend the planes of the ``k`` nearest sites to every point (in point order).

    Point i lies in the site voxel ``qgroup[i]`` (-1: none; voxels of size ``g``) and searches
    its candidates (:func:`group_candidates`): the 3×3×3 block, then if needed the 5×5×5 one. A
    site outside a block is at least the point's clearance to the block's faces away (less
    ``slop`` mm, which covers the rounding of voxel indices and centroids), so the k nearest are
    exact once the k-th is within the clearance; a point for which even the 5×5×5 block is not
    enough gets ``unresolved[i] = True`` (else False) and is left for the k-d tree. Ties in
    distance keep the lower site index first.
    """
    dy, dz = dims[1], dims[2]
    n = Q.shape[0]
    nb = (n + 4095) // 4096
    for blk in prange(nb):
        ids = np.empty(k, dtype=np.int64)
        d2s = np.empty(k)
        wg = np.empty(k)
        sg = np.empty(k)
        for i in range(blk * 4096, min((blk + 1) * 4096, n)):
            G = qgroup[i]
            unresolved[i] = True
            if G < 0:
                continue
            lo0 = kmin[0] + gkey[G] // (dy * dz)
            lo1 = kmin[1] + (gkey[G] // dz) % dy
            lo2 = kmin[2] + gkey[G] % dz
            q0 = Q[i, 0] - origin[0]
            q1 = Q[i, 1] - origin[1]
            q2 = Q[i, 2] - origin[2]
            c0, c1, c2 = cstart[G], cstart[G] + cinner[G], cstart[G + 1]
            found = _nearest(q0, q1, q2, cand, c0, c1, Cs, k, 0, ids, d2s)
            b = _clearance(q0, q1, q2, lo0, lo1, lo2, g, 1) - slop
            if found < k or b < 0 or d2s[k - 1] > b * b:
                found = _nearest(q0, q1, q2, cand, c1, c2, Cs, k, found, ids, d2s)
                b = _clearance(q0, q1, q2, lo0, lo1, lo2, g, 2) - slop
                if found < k or b < 0 or d2s[k - 1] > b * b:
                    continue
            unresolved[i] = False
            for j in range(k):
                d2s[j] = np.sqrt(d2s[j])
            _blend(i, q0, q1, q2, QN[i, 0], QN[i, 1], QN[i, 2], ids, d2s, k, reach, cn, cc, cp,
                   cs, eps, wg, sg, normal, center, planarity, support)


@njit(parallel=True, cache=True, nogil=True)
def blend_rows(rows, Q, origin, QN, idx, dist, reach, cn, cc, cp, cs, eps, normal, center,
               planarity, support):
    """The blend of :func:`blend_points` for the points ``rows`` with given nearest sites."""
    k = idx.shape[1]
    for r in prange(rows.shape[0]):
        i = rows[r]
        wg = np.empty(k)
        sg = np.empty(k)
        _blend(i, Q[i, 0] - origin[0], Q[i, 1] - origin[1], Q[i, 2] - origin[2], QN[i, 0],
               QN[i, 1], QN[i, 2], idx[r], dist[r], k, reach, cn, cc, cp, cs, eps, wg, sg, normal,
               center, planarity, support)


# ------------------------------------------------------------------------------------------
# final normals and frames
# ------------------------------------------------------------------------------------------


@njit(parallel=True, cache=True, nogil=True)
def finish(normal, QN, support, min_support, center, origin, t1, t2, degenerate):
    """Degenerate points (support < ``min_support``) take their own normal.

    Normals are made unit (zero stays zero) and get the tangent frame of
    ``neighbours.tangent_frame`` (the same arithmetic); ``origin`` is added back to the centres.
    """
    for i in prange(normal.shape[0]):
        for k in range(3):
            center[i, k] += origin[k]
        deg = support[i] < min_support
        degenerate[i] = deg
        if deg:
            normal[i, 0], normal[i, 1], normal[i, 2] = QN[i, 0], QN[i, 1], QN[i, 2]
        ln = np.sqrt(normal[i, 0] * normal[i, 0] + normal[i, 1] * normal[i, 1]
                     + normal[i, 2] * normal[i, 2])
        for k in range(3):
            normal[i, k] = normal[i, k] / ln if ln > 0 else 0.0
        n0, n1, n2 = normal[i, 0], normal[i, 1], normal[i, 2]
        if abs(n0) < 0.9:
            a0, a1, a2 = 0.0, -n2, n1
        else:
            a0, a1, a2 = n2, 0.0, -n0
        la = max(np.sqrt(a0 * a0 + a1 * a1 + a2 * a2), 1e-300)
        a0, a1, a2 = a0 / la, a1 / la, a2 / la
        t1[i, 0], t1[i, 1], t1[i, 2] = a0, a1, a2
        t2[i, 0] = n1 * a2 - n2 * a1
        t2[i, 1] = n2 * a0 - n0 * a2
        t2[i, 2] = n0 * a1 - n1 * a0


# ------------------------------------------------------------------------------------------
# the default mesh planes as one entry point (no Python between the passes)
# ------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def grid_arrays(V, origin, N, size, m, kmin, dims_c):
    """The arrays of ``neighbours._grid``: (inv, number of cells, gkey, gstart, tab).

    The same passes and the same numbers as the numpy glue there: the distinct cell keys in
    first-appearance order, ranked by key (distinct keys: any sort gives the same ranks),
    grouped by coarse voxel of ``m``³ cells, with the hash table of the voxels.
    """
    key = cell_keys(V, origin, N, size, kmin, dims_c, m)
    ids, ukeys, _ = first_ids(key)
    order = np.argsort(ukeys)
    n = order.shape[0]
    rank = np.empty(n, dtype=np.int64)
    for i in range(n):
        rank[order[i]] = i
    div = np.int64(m) * np.int64(m) * np.int64(m) * np.int64(6)
    gk = np.empty(n, dtype=np.int64)
    for i in range(n):
        gk[i] = ukeys[order[i]] // div
    ng = 0
    for i in range(n):
        if i == 0 or gk[i] != gk[i - 1]:
            ng += 1
    gkey = np.empty(ng, dtype=np.int64)
    gstart = np.empty(ng + 1, dtype=np.int64)
    g = 0
    for i in range(n):
        if i == 0 or gk[i] != gk[i - 1]:
            gkey[g] = gk[i]
            gstart[g] = i
            g += 1
    gstart[ng] = n
    return remap(ids, rank), n, gkey, gstart, build_table(gkey)


@njit(cache=True, nogil=True)
def mesh_planes(V, F, origin, cell, m, kmin, dims, dims_c, ssize, skmin, sdims, sdims_c,
                radius, slop, eps, normal, center, planarity, support, unresolved):
    """The default (site-blended) planes of a mesh at its own vertices, in one call.

    What ``neighbours.best_fit_planes`` runs for ``mesh_best_fit_planes(V, F, radius)`` when
    ``exact`` is False and the planes are asked at the vertices (the vertex normals and areas,
    both grids, the sums, the site planes, the candidate lists and the blend), kernel for
    kernel with the same arguments, so the same numbers; only the glue between the kernels is
    compiled too. One entry point that releases the GIL for all of it: a thread that has
    entered it keeps running while another holds the GIL (Open3D's BVH build does, for a
    second per million triangles). Fills ``normal``, ``center``, ``planarity``, ``support``
    and ``unresolved`` (points for the k-d tree) and returns (vertex normals, site centroids,
    site normals, centres, planarities, supports).
    """
    N, w = normals_and_areas(V, F)
    inv, nc, gkey, gstart, tab = grid_arrays(V, origin, N, cell, m, kmin, dims_c)
    sinv, ns, sgkey, sgstart, stab = grid_arrays(V, origin, N, ssize, 1, skmin, sdims_c)
    W, S1, S2, SN, cnt, Ws, S1s, SNs = accumulate(V, origin, N, w, inv, nc, True, sinv, ns)
    C, U = centroids_and_unit(W, S1, SN)
    Cs, Us = centroids_and_unit(Ws, S1s, SNs)
    cn = np.empty((ns, 3))
    cc = np.empty((ns, 3))
    cp = np.empty(ns)
    cs = np.empty(ns)
    ball_planes(Cs, np.zeros(3), Us, C, U, W, S1, S2, cnt, gstart, tab, kmin, dims, m, cell,
                radius, cn, cc, cp, cs)
    group = np.empty(ns, dtype=np.int64)     # the voxel of each site
    for g in range(sgkey.shape[0]):
        for s in range(sgstart[g], sgstart[g + 1]):
            group[s] = g
    qgroup = remap(sinv, group)
    cstart, cinner, cand = group_candidates(sgkey, sgstart, stab, sdims)
    blend_points(V, origin, N, qgroup, cstart, cinner, cand, sgkey, skmin, sdims, Cs, cn, cc,
                 cp, cs, ssize, slop, min(4, ns), radius, eps, normal, center, planarity,
                 support, unresolved)
    return N, Cs, cn, cc, cp, cs
