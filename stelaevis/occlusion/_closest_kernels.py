"""Compiled closest surface points of a triangle mesh, without a ray tracer (no Open3D).

The exact VO's surface extension of an open mesh (:func:`stelaevis.occlusion.exact.
extension_distance`) needs, for lattice points near the open edges, the closest point of the
surface and its face: what Embree's ``compute_closest_points`` gives through Open3D. Here:

* the triangles are sorted along a Morton curve of their centroids (:data:`BITS` bits per
  axis over the mesh's box, a radix sort), and a tree of boxes is built top down on that
  order, each range of faces split where its Morton cell halves (:func:`build_tree`, the
  highest bit in which its first and last codes differ; leaves of at most :data:`LEAF`
  faces). No split search: O(M) after the sort;
* each query walks the tree nearer child first, skipping every node whose box is no nearer
  than the best distance so far (:func:`closest_points`); the first bound is the distance to
  the previous query's face (the queries come in lattice order, so it is usually the answer or
  close to it);
* the point-triangle distance is exact in float64, by Voronoi regions (Ericson, *Real-Time
  Collision Detection*, 2005, §5.1.5), with the barycentric weights of the closest point.

Ties keep the face found first. Above a shared edge or vertex every incident face has the
same closest point (the edge's or the vertex's), and the pseudo-normal of
:func:`~stelaevis.occlusion.exact.extension_distance` there does not depend on which of them is
named (the sum of the edge's two face normals, the vertex's angle-weighted normal), so such a
tie gives the same ψ whichever face Embree or this query names. Two separate pieces of surface
equally near (a point halfway between a slab's faces) are a tie of measure zero, decided
either way by Embree too.

Imported lazily; every kernel is ``@njit(cache=True, nogil=True)`` and serial (the queries
are split over threads by :class:`ClosestPoints`).
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

from stelaevis._core._mesh_kernels import corner_angle

LEAF = 8            # triangles per leaf of the tree (at most)
BITS = 11           # Morton bits per axis (2048 cells along the mesh's longest side)
_THREAD_MIN = 16_384  # queries per thread, at least


@njit(cache=True, nogil=True)
def _spread(x):  # pragma: no cover
    """The 11 low bits of ``x`` spread to every third bit (Morton order)."""
    x &= 0x7FF
    x = (x | (x << 32)) & 0x1F00000000FFFF
    x = (x | (x << 16)) & 0x1F0000FF0000FF
    x = (x | (x << 8)) & 0x100F00F00F00F00F
    x = (x | (x << 4)) & 0x10C30C30C30C30C3
    x = (x | (x << 2)) & 0x1249249249249249
    return x


@njit(cache=True, nogil=True)
def morton_order(V, F):  # pragma: no cover
    """The faces in Morton order of their centroids (:data:`BITS` bits per axis).

    The centroids are quantised over the vertices' box; a stable least-significant-digit
    radix sort (three passes of ``BITS`` bits) orders them. Returns ``(order, codes, Fs)``:
    the order (M,), the sorted codes and the faces in that order.
    """
    M = F.shape[0]
    lo = np.full(3, np.inf)     # the vertices' box (holds the centroids), times 3
    hi = np.full(3, -np.inf)
    for v in range(V.shape[0]):
        for k in range(3):
            lo[k] = min(lo[k], 3.0 * V[v, k])
            hi[k] = max(hi[k], 3.0 * V[v, k])
    top = (1 << BITS) - 1
    scale = np.empty(3)
    for k in range(3):
        ext = hi[k] - lo[k]
        scale[k] = top / ext if ext > 0 else 0.0
    code = np.empty(M, dtype=np.int64)
    for f in range(M):
        c = 0
        for k in range(3):
            s = V[F[f, 0], k] + V[F[f, 1], k] + V[F[f, 2], k]
            q = min(max(int((s - lo[k]) * scale[k]), 0), top)
            c |= _spread(q) << k
        code[f] = c
    order = np.arange(M)
    o2 = np.empty(M, dtype=np.int64)
    c2 = np.empty(M, dtype=np.int64)
    nb = 1 << BITS
    cnt = np.empty(nb, dtype=np.int64)
    for p in range(3):
        shift = p * BITS
        cnt[:] = 0
        for i in range(M):
            cnt[(code[i] >> shift) & top] += 1
        if cnt.max() == M:
            continue                                # one digit everywhere: nothing to do
        run = 0
        for b in range(nb):
            n = cnt[b]
            cnt[b] = run
            run += n
        for i in range(M):
            d = (code[i] >> shift) & top
            j = cnt[d]
            o2[j] = order[i]
            c2[j] = code[i]
            cnt[d] = j + 1
        order, o2 = o2, order
        code, c2 = c2, code
    Fs = np.empty((M, 3), dtype=np.int64)
    for i in range(M):
        for k in range(3):
            Fs[i, k] = F[order[i], k]
    return order, code, Fs


@njit(cache=True, nogil=True)
def build_tree(V, Fs, codes, leaf):  # pragma: no cover
    """A bounding-box tree over the Morton-sorted faces ``Fs`` (M, 3) with their ``codes``.

    Top down: a range of faces is split where the highest bit in which its first and last
    codes differ changes (the Morton cell's halves, so that siblings do not overlap more than
    their faces do), in the middle where all its codes are equal, and kept as a leaf from
    ``leaf`` faces down. Returns ``(node, box)``: per node (left, right, first face, end face),
    left = −1 for a leaf, and its box (lo xyz, hi xyz); node 0 is the root, children come
    after their parent.
    """
    M = Fs.shape[0]
    cap = 2 * ((M + leaf - 1) // leaf) + 16
    node = np.empty((cap, 4), dtype=np.int64)
    stack = np.empty((128, 3), dtype=np.int64)
    nn = 1
    top = 0
    stack[0, 0] = 0
    stack[0, 1] = 0
    stack[0, 2] = M
    while top >= 0:
        i = stack[top, 0]
        a = stack[top, 1]
        b = stack[top, 2]
        top -= 1
        node[i, 2] = a
        node[i, 3] = b
        if b - a <= leaf:
            node[i, 0] = -1
            node[i, 1] = -1
            continue
        x = codes[a] ^ codes[b - 1]
        if x == 0:
            m = (a + b) // 2
        else:
            hb = 63
            while (x >> hb) & 1 == 0:
                hb -= 1
            lo_, hi_ = a, b - 1        # the first code with bit hb set: in (a, b - 1]
            while hi_ - lo_ > 1:
                mid = (lo_ + hi_) // 2
                if (codes[mid] >> hb) & 1:
                    hi_ = mid
                else:
                    lo_ = mid
            m = hi_
        if nn + 2 > cap:
            cap2 = 2 * cap
            grown = np.empty((cap2, 4), dtype=np.int64)
            grown[:nn] = node[:nn]
            node = grown
            cap = cap2
        node[i, 0] = nn
        node[i, 1] = nn + 1
        for j, lo2, hi2 in ((nn + 1, m, b), (nn, a, m)):
            top += 1
            stack[top, 0] = j
            stack[top, 1] = lo2
            stack[top, 2] = hi2
        nn += 2
    node = node[:nn].copy()
    box = np.empty((nn, 6))
    for i in range(nn - 1, -1, -1):
        if node[i, 0] < 0:
            for k in range(3):
                box[i, k] = np.inf
                box[i, 3 + k] = -np.inf
            for f in range(node[i, 2], node[i, 3]):
                for c in range(3):
                    v = Fs[f, c]
                    for k in range(3):
                        xk = V[v, k]
                        if xk < box[i, k]:
                            box[i, k] = xk
                        if xk > box[i, 3 + k]:
                            box[i, 3 + k] = xk
        else:
            l_ = node[i, 0]
            r_ = node[i, 1]
            for k in range(3):
                box[i, k] = min(box[l_, k], box[r_, k])
                box[i, 3 + k] = max(box[l_, 3 + k], box[r_, 3 + k])
    return node, box


@njit(cache=True, nogil=True)
def _box_d2(box, i, px, py, pz):  # pragma: no cover
    """Squared distance of the point to the box of node i (inf for an empty box)."""
    if box[i, 0] > box[i, 3]:
        return np.inf
    d = 0.0
    if px < box[i, 0]:
        d += (box[i, 0] - px) ** 2
    elif px > box[i, 3]:
        d += (px - box[i, 3]) ** 2
    if py < box[i, 1]:
        d += (box[i, 1] - py) ** 2
    elif py > box[i, 4]:
        d += (py - box[i, 4]) ** 2
    if pz < box[i, 2]:
        d += (box[i, 2] - pz) ** 2
    elif pz > box[i, 5]:
        d += (pz - box[i, 5]) ** 2
    return d


@njit(cache=True, nogil=True)
def _seg(px, py, pz, ax, ay, az, bx, by, bz):  # pragma: no cover
    """Parameter t in [0, 1] of the point of segment ab closest to p."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    ee = ex * ex + ey * ey + ez * ez
    if ee <= 0.0:
        return 0.0
    t = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) / ee
    return min(max(t, 0.0), 1.0)


@njit(cache=True, nogil=True)
def point_triangle(px, py, pz, V, a, b, c):  # pragma: no cover
    """Closest point of triangle (a, b, c) (vertex ids into V) to p, by Voronoi regions.

    Ericson (2005) §5.1.5, in float64. Returns ``(d2, u, v)``: the squared distance and the
    barycentric weights of b and c (the point is a + u (b − a) + v (c − a)). A degenerate
    triangle (collinear corners) takes the nearest point of its three edges.
    """
    ax, ay, az = V[a, 0], V[a, 1], V[a, 2]
    bx, by, bz = V[b, 0], V[b, 1], V[b, 2]
    cx, cy, cz = V[c, 0], V[c, 1], V[c, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    u = 0.0
    v = 0.0
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    done = False
    if d1 <= 0.0 and d2 <= 0.0:                     # vertex region a
        done = True
    if not done:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        if d3 >= 0.0 and d4 <= d3:                  # vertex region b
            u = 1.0
            done = True
        if not done:
            vc = d1 * d4 - d3 * d2
            if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0 and d1 - d3 > 0.0:   # edge ab
                u = d1 / (d1 - d3)
                done = True
        if not done:
            cpx, cpy, cpz = px - cx, py - cy, pz - cz
            d5 = abx * cpx + aby * cpy + abz * cpz
            d6 = acx * cpx + acy * cpy + acz * cpz
            if d6 >= 0.0 and d5 <= d6:              # vertex region c
                v = 1.0
                done = True
            if not done:
                vb = d5 * d2 - d1 * d6
                if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0 and d2 - d6 > 0.0:   # edge ac
                    v = d2 / (d2 - d6)
                    done = True
            if not done:
                va = d3 * d6 - d5 * d4
                e43 = d4 - d3
                e56 = d5 - d6
                if va <= 0.0 and e43 >= 0.0 and e56 >= 0.0 and e43 + e56 > 0.0:  # edge bc
                    w = e43 / (e43 + e56)
                    u = 1.0 - w
                    v = w
                    done = True
                if not done:
                    den = va + vb + vc
                    if den > 0.0:                   # the face's interior
                        u = vb / den
                        v = vc / den
                        done = True
    if not done:        # degenerate: the nearest point of the three edges
        best = np.inf
        t = _seg(px, py, pz, ax, ay, az, bx, by, bz)
        qx, qy, qz = ax + t * abx - px, ay + t * aby - py, az + t * abz - pz
        dd = qx * qx + qy * qy + qz * qz
        if dd < best:
            best, u, v = dd, t, 0.0
        t = _seg(px, py, pz, ax, ay, az, cx, cy, cz)
        qx, qy, qz = ax + t * acx - px, ay + t * acy - py, az + t * acz - pz
        dd = qx * qx + qy * qy + qz * qz
        if dd < best:
            best, u, v = dd, 0.0, t
        t = _seg(px, py, pz, bx, by, bz, cx, cy, cz)
        qx, qy, qz = bx + t * (cx - bx) - px, by + t * (cy - by) - py, bz + t * (cz - bz) - pz
        dd = qx * qx + qy * qy + qz * qz
        if dd < best:
            best, u, v = dd, 1.0 - t, t
    qx = ax + u * abx + v * acx - px
    qy = ay + u * aby + v * acy - py
    qz = az + u * abz + v * acz - pz
    return qx * qx + qy * qy + qz * qz, u, v


@njit(cache=True, nogil=True)
def closest_points(V, Fs, node, box, Q, out_p, out_f, out_uv):  # pragma: no cover
    """Closest surface point of each query point ``Q`` (n, 3), by the tree of :func:`build_tree`.

    Writes the point (``out_p``, (n, 3)), the sorted face's index (``out_f``) and its
    barycentric weights of corners 1 and 2 (``out_uv``, (n, 2)). Nodes are visited nearer
    child first and skipped when their box is no nearer than the best face so far; the first
    bound is the distance to the previous query's face.
    """
    n = Q.shape[0]
    stack = np.empty(256, dtype=np.int64)
    sd = np.empty(256)
    hint = 0
    for i in range(n):
        px, py, pz = Q[i, 0], Q[i, 1], Q[i, 2]
        best, bu, bv = point_triangle(px, py, pz, V, Fs[hint, 0], Fs[hint, 1], Fs[hint, 2])
        bf = hint
        top = 0
        stack[0] = 0
        sd[0] = _box_d2(box, 0, px, py, pz)
        while top >= 0:
            nd = stack[top]
            d = sd[top]
            top -= 1
            if d >= best:
                continue
            a = node[nd, 0]
            if a < 0:                               # a leaf: its faces
                for f in range(node[nd, 2], node[nd, 3]):
                    dd, u, v = point_triangle(px, py, pz, V, Fs[f, 0], Fs[f, 1], Fs[f, 2])
                    if dd < best:
                        best, bu, bv, bf = dd, u, v, f
                continue
            b = node[nd, 1]
            da = _box_d2(box, a, px, py, pz)
            db = _box_d2(box, b, px, py, pz)
            if da > db:                             # push the farther first
                a, b = b, a
                da, db = db, da
            if db < best:
                top += 1
                stack[top] = b
                sd[top] = db
            if da < best:
                top += 1
                stack[top] = a
                sd[top] = da
        hint = bf
        f0, f1, f2 = Fs[bf, 0], Fs[bf, 1], Fs[bf, 2]
        for k in range(3):
            out_p[i, k] = V[f0, k] + bu * (V[f1, k] - V[f0, k]) + bv * (V[f2, k] - V[f0, k])
        out_f[i] = bf
        out_uv[i, 0] = bu
        out_uv[i, 1] = bv


@njit(cache=True, nogil=True)
def near_cells(P, origin, step, n, bound):  # pragma: no cover
    """Which cells of an n³ lattice have their centre within ``bound`` of a point of ``P``.

    Cell (i, j, k) is centred at ``origin + (i, j, k) · step``; ``P`` (m, 3) are the points
    (the samples of the open edges). Returns an (n, n, n) bool array: what a k-d tree query
    of every centre with ``distance_upper_bound=bound`` finds finite, by visiting the cells
    around each point instead.
    """
    out = np.zeros((n, n, n), dtype=np.bool_)
    b2 = bound * bound
    for p in range(P.shape[0]):
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        empty = False
        for k in range(3):
            lo[k] = max(int(np.ceil((P[p, k] - bound - origin[k]) / step)), 0)
            hi[k] = min(int(np.floor((P[p, k] + bound - origin[k]) / step)), n - 1)
            if lo[k] > hi[k]:
                empty = True
        if empty:
            continue
        for i in range(lo[0], hi[0] + 1):
            dx = origin[0] + i * step - P[p, 0]
            for j in range(lo[1], hi[1] + 1):
                dy = origin[1] + j * step - P[p, 1]
                dxy = dx * dx + dy * dy
                if dxy >= b2:
                    continue
                for k in range(lo[2], hi[2] + 1):
                    dz = origin[2] + k * step - P[p, 2]
                    if dxy + dz * dz < b2:
                        out[i, j, k] = True
    return out


@njit(cache=True, nogil=True)
def vertex_corners(F, n):  # pragma: no cover
    """The corners at each vertex: ``(start, corner)``, corner 3 f + k in face order (CSR).

    The corners of vertex v are ``corner[start[v]:start[v + 1]]``, by increasing face and
    corner, the order in which :func:`stelaevis._core._mesh_kernels.angle_weighted_normals`
    sums them.
    """
    m = F.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            start[F[f, k] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    pos = start[:-1].copy()
    corner = np.empty(3 * m, dtype=np.int64)
    for f in range(m):
        for k in range(3):
            v = F[f, k]
            corner[pos[v]] = 3 * f + k
            pos[v] += 1
    return start, corner


@njit(cache=True, nogil=True)
def angle_normals_at(V, F, fn, start, corner, vids):  # pragma: no cover
    """The unit angle-weighted normals (float32) of the vertices ``vids`` only.

    The same sums in the same order as :func:`stelaevis._core._mesh_kernels.
    angle_weighted_normals` (its corners by increasing face and corner), so the same numbers.
    """
    out = np.empty((vids.shape[0], 3), dtype=np.float32)
    for i in range(vids.shape[0]):
        p = vids[i]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for j in range(start[p], start[p + 1]):
            f = corner[j] // 3
            w = corner_angle(V, F, f, corner[j] % 3)
            s0 += w * fn[f, 0]
            s1 += w * fn[f, 1]
            s2 += w * fn[f, 2]
        ln = max(np.sqrt(s0 ** 2 + s1 ** 2 + s2 ** 2), 1e-300)
        out[i, 0] = s0 / ln
        out[i, 1] = s1 / ln
        out[i, 2] = s2 / ln
    return out


@njit(cache=True, nogil=True)
def opposite_at(F, start, corner, fs, ks):  # pragma: no cover
    """The face across the edge opposite corner ``ks[i]`` of face ``fs[i]``, −1 if none.

    As :func:`stelaevis._core._mesh_kernels.opposite_faces`: −1 on an open or non-manifold
    edge (only an edge of exactly two half-edges pairs them). The half-edges of edge {a, b}
    all lie in the faces at a, so only those are looked at.
    """
    out = np.empty(fs.shape[0], dtype=np.int64)
    for i in range(fs.shape[0]):
        f = fs[i]
        a = F[f, (ks[i] + 1) % 3]
        b = F[f, (ks[i] + 2) % 3]
        count = 0
        other = -1
        last = -1
        for j in range(start[a], start[a + 1]):
            g = corner[j] // 3
            if g == last:                           # a face at a by two corners: once
                continue
            last = g
            for t in range(3):
                x = F[g, t]
                y = F[g, (t + 1) % 3]
                if (x == a and y == b) or (x == b and y == a):
                    count += 1
                    if not (g == f and t == (ks[i] + 1) % 3):
                        other = g
        out[i] = other if count == 2 else -1
    return out


class ClosestPoints:
    """Closest points on a triangle mesh (V, F in mm), in float64, without Embree.

    Offers what the exact VO asks of a ray scene's closest-point query: :meth:`closest` (the
    same dictionary as :meth:`stelaevis._core.rays.RayScene.closest`) and ``face_normals``.
    The tree is built at the first query, or by :meth:`build` (a Morton radix sort and a
    top-down pass: about 0.15 s per million faces).

    Parameters
    ----------
    V : (N, 3) float array
    F : (M, 3) int array
    face_normals : (M, 3) float array, optional
        Unit face normals (computed if not given).
    threads : int, optional
        Threads for large queries (default: ``STELAEVIS_THREADS`` if set, else the CPU
        count).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, face_normals: np.ndarray | None = None,
                 threads: int | None = None):
        from stelaevis._core.rays import face_normals as _fn

        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        if len(self.F) == 0:
            raise ValueError("closest points need at least one triangle")
        self.face_normals = _fn(self.V, self.F) if face_normals is None else face_normals
        if threads is None:         # STELAEVIS_THREADS if set, else the CPU count
            import os

            from stelaevis._core.rays import default_threads

            threads = default_threads() or os.cpu_count() or 1
        self.threads = max(int(threads), 1)
        self._tree = None
        self._corners = None
        self._lock = threading.Lock()
        self._corners_lock = threading.Lock()

    @property
    def built(self) -> bool:
        """Whether the tree is built."""
        return self._tree is not None

    def corners(self):
        """The corners at each vertex (:func:`vertex_corners`), built once."""
        with self._corners_lock:
            if self._corners is None:
                self._corners = vertex_corners(self.F, len(self.V))
        return self._corners

    def vertex_normals(self, vids: np.ndarray) -> np.ndarray:
        """Unit angle-weighted normals (float32) of the vertices ``vids``.

        As :func:`stelaevis.occlusion._inside.pseudo_normals` gives them (compiled path).
        """
        start, corner = self.corners()
        return angle_normals_at(self.V, self.F, np.ascontiguousarray(self.face_normals,
                                                                      dtype=np.float64),
                                start, corner, np.ascontiguousarray(vids, dtype=np.int64))

    def opposite(self, f: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The face across the edge opposite corner ``k`` of face ``f`` (−1: none).

        As :func:`stelaevis.occlusion._inside.pseudo_normals` gives it.
        """
        start, corner = self.corners()
        return opposite_at(self.F, start, corner, np.ascontiguousarray(f, dtype=np.int64),
                           np.ascontiguousarray(k, dtype=np.int64))

    def build(self):
        """Build the tree now (once; a second thread asking meanwhile waits for it)."""
        with self._lock:
            if self._tree is None:
                order, codes, Fs = morton_order(self.V, self.F)
                node, box = build_tree(self.V, Fs, codes, LEAF)
                self._tree = (order, Fs, node, box)
        return self._tree

    def closest(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """Closest surface point, its face and distance, for each query point (n, 3).

        Returns ``{"points": (n, 3), "face": (n,) int64, "distance": (n,), "uv": (n, 2)}``,
        ``uv`` the barycentric weights of the face's corners 1 and 2 at the point.
        """
        order, Fs, node, box = self.build()
        Q = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        n = len(Q)
        out_p = np.empty((n, 3))
        out_f = np.empty(n, dtype=np.int64)
        out_uv = np.empty((n, 2))
        k = min(self.threads, max(n // _THREAD_MIN, 1))
        if k <= 1:
            closest_points(self.V, Fs, node, box, Q, out_p, out_f, out_uv)
        else:       # nogil kernels on contiguous chunks (neighbouring queries stay together)
            from concurrent.futures import ThreadPoolExecutor

            cuts = np.linspace(0, n, k + 1).astype(np.int64)
            with ThreadPoolExecutor(k) as ex:
                jobs = [ex.submit(closest_points, self.V, Fs, node, box, Q[a:b], out_p[a:b],
                                  out_f[a:b], out_uv[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
                for j in jobs:
                    j.result()
        out_f = order[out_f]
        d = np.linalg.norm(out_p - Q, axis=1)
        return {"points": out_p, "face": out_f, "distance": d, "uv": out_uv}
