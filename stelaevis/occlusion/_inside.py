"""Inside/outside along segments and at points, robust to open meshes (ALGORITHMS.md §0.6).

Photogrammetric stelae lack a base and have holes, so global ray parity is meaningless. Every
decision here is *local*: the state of a stretch of line comes from the orientation of the
nearest surface crossing on either side of it (outward face normals: ``d·n > 0`` = leaving the
solid, ``< 0`` = entering), looking beyond the segment ends when the segment itself crosses
nothing. Where the two neighbours disagree (the line passes through a hole or the open base),
or a crossing is ambiguous (grazing, a vertex hit on faces that disagree), the generalised
winding number of the nearby faces decides.

Fast path (the common case, one or two surface crossings per segment) uses Embree first-hit
casts and any-hit occlusion tests, which are 2-5x cheaper than listing every intersection; the
rare segments with more crossings or with inconsistent orientations go through the general path
(all crossings listed, alternation checked, winding number on the ambiguous intervals).

All coordinates here are *centred* (mesh centroid at the origin, see :class:`Tracer`), so rays
go to Embree in float32 without losing precision.
"""

from __future__ import annotations

import copy
import threading

import numpy as np

from stelaevis._core.rays import RayScene, crossings

GRAZING = 1e-4          # |cos| between ray and face below this: orientation unknown
#: segment_rays' passes around the first hit compiled (:mod:`._segment_kernels`); False: numpy
COMPILED_SEGMENTS = True
FOUR_PI = 4.0 * np.pi


def pseudo_normals(V: np.ndarray, F: np.ndarray, fn: np.ndarray):
    """Angle-weighted vertex normals and the face across each edge of a triangle mesh.

    Returns (N, 3) float32 unit normals (Σ angle · face normal at each vertex), and per face
    and corner k the face across the edge opposite k ((M, 3) int64, -1 on an open or
    non-manifold edge): what :func:`side_of` needs for the pseudo-normals of edges and corners.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    from stelaevis._core import meshutil

    if len(F) >= meshutil._COMPILED_FACES:
        # compiled: one pass over the corners, a counting sort of the edges (3.7 s -> 0.2 s
        # on 1 M vertices); the same normals up to arccos' last bits, the same neighbours
        from stelaevis._core import _mesh_kernels

        F64 = np.ascontiguousarray(F)
        vn = _mesh_kernels.angle_weighted_normals(np.ascontiguousarray(V), F64,
                                                  np.ascontiguousarray(fn, dtype=np.float64))
        return vn, _mesh_kernels.opposite_faces(F64, len(V))
    tri = V[F]
    # the angle at corner k, between its edges to corners k + 1 and k + 2 (= k - 1)
    e = tri[:, [1, 2, 0]] - tri                  # e[:, k]: corner k -> corner k + 1
    del tri
    L = np.sqrt(np.einsum("ijk,ijk->ij", e, e))
    cosang = -np.einsum("ijk,ijk->ij", e, e[:, [2, 0, 1]]) / np.maximum(
        L * L[:, [2, 0, 1]], 1e-300)
    del e, L
    w = np.arccos(np.clip(cosang, -1.0, 1.0, out=cosang), out=cosang).ravel()
    fr = F.ravel()
    fn64 = np.asarray(fn, dtype=np.float64)
    vn = np.stack([np.bincount(fr, weights=w * np.repeat(fn64[:, c], 3), minlength=len(V))
                   for c in range(3)], axis=1)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    # half-edge f*3 + j is (F[f, j], F[f, j+1]), the edge opposite corner (j + 2) % 3
    m = len(F)
    a = F[:, [0, 1, 2]].ravel()
    b = F[:, [1, 2, 0]].ravel()
    n = int(len(V))
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    nbr = np.full(3 * m, -1, dtype=np.int64)
    pair = np.flatnonzero(ks[1:] == ks[:-1])
    lone = np.ones(len(pair), dtype=bool)      # only clean pairs (manifold edges)
    if len(pair) > 1:
        lone[1:] &= pair[1:] != pair[:-1] + 1
        lone[:-1] &= pair[:-1] + 1 != pair[1:]
    p = pair[lone]
    h1, h2 = order[p], order[p + 1]
    nbr[h1] = h2 // 3
    nbr[h2] = h1 // 3
    opp = np.full((m, 3), -1, dtype=np.int64)
    j = np.arange(3 * m)
    opp[j // 3, (j % 3 + 2) % 3] = nbr
    return vn.astype(np.float32), opp


def side_of(q, c, f, uv, F, fn, vn, opp, tol: float = 1e-4, *, normal: bool = False):
    """(q − c)·n per point, n the pseudo-normal at its closest point c on face f (uv on f).

    The face normal inside a face, the sum of the two faces' normals on an edge (one face on an
    open edge), the angle-weighted vertex normal at a corner (Bærentzen & Aanæs 2005):
    negative inside the solid. With ``normal=True`` also n (float32 (k, 3)).
    """
    w = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    n = np.asarray(fn)[f].astype(np.float32, copy=True)
    k = np.argmin(w, axis=1)
    edge = np.flatnonzero(np.take_along_axis(w, k[:, None], 1)[:, 0] < tol)
    if len(edge):
        g = opp[f[edge], k[edge]]
        n[edge] += np.where(g[:, None] >= 0, np.asarray(fn)[np.maximum(g, 0)], 0)
    kv = np.argmax(w, axis=1)
    vert = np.flatnonzero(np.take_along_axis(w, kv[:, None], 1)[:, 0] > 1 - tol)
    if len(vert):
        n[vert] = vn[F[f[vert], kv[vert]]]
    val = np.einsum("ij,ij->i", np.asarray(q, np.float64) - c, n)
    return (val, n) if normal else val


class Tracer:
    """A ray scene plus what the inside/outside logic needs (face normals, winding data).

    Parameters
    ----------
    V, F : mesh arrays in mm (V float64 (N, 3), F int64 (M, 3)).
    threads : Embree threads (None = automatic).
    winding_radius : float
        Faces whose centroid lies within this distance (mm) of a query point enter its winding
        number; farther faces subtend small solid angles and are ignored (see
        :func:`Tracer.winding`). Also how far (mm) past a segment's ends crossings are looked
        for when the segment itself crosses nothing.
    scene : RayScene, optional
        An Embree scene already built on (V, F) (e.g. a mesh context's), used instead of
        building one (``threads`` is then the scene's).

    Notes
    -----
    Only ``winding_radius`` depends on the analysis radius: :meth:`with_radius` gives a tracer
    for another radius on the same scene, arrays, winding-number tree and VO certificate
    cells (:meth:`cone_cells`), without building anything.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, *, threads: int | None = None,
                 winding_radius: float = 20.0, scene: RayScene | None = None):
        import open3d as o3d

        self._o3d = o3d
        self.rs = RayScene(V, F, threads=threads) if scene is None else scene
        self.scene = self.rs.scene
        self.threads = self.rs.threads
        self.center = self.rs.center
        self.V = np.asarray(V, dtype=np.float64)
        self.Vc = self.V - self.center
        self.F = np.asarray(F, dtype=np.int64)
        self.fn = self.rs.face_normals.astype(np.float32)
        # radius-independent, shared with the tracers of other radii (with_radius): the
        # winding-number tree and the callers' per-mesh quantities (float32 coordinates, extent)
        self._shared = {"tree": None, "max_circum": 0.0, "lock": threading.Lock(),
                        "cones_lock": threading.Lock(), "pseudo_lock": threading.Lock()}
        self.shared_cache: dict = {}
        self._set_radius(winding_radius)

    def _set_radius(self, winding_radius: float) -> None:
        self.winding_radius = float(winding_radius)
        self.beyond = float(winding_radius)   # look this far (mm) past each segment end
        self.n_general = 0      # rays sent to the general path (diagnostics)
        self.n_winding = 0      # winding-number evaluations (diagnostics)
        self.n_cast = 0         # first-hit rays traced (for benchmarks)
        self.n_occluded = 0     # any-hit rays traced
        self.n_certified = 0    # segment rays proven to cross at most once (no any-hit test)
        self.cache: dict = {}   # per-radius quantities

    def with_radius(self, winding_radius: float) -> Tracer:
        """A tracer with another winding radius on the same scene.

        A tracer with another winding radius on the same Embree scene, arrays, winding tree
        and ``shared_cache``; its own counters and per-radius ``cache``. Builds nothing.
        """
        t = copy.copy(self)
        t._set_radius(winding_radius)
        return t

    # ---------------------------------------------------------------- raw Embree calls
    @staticmethod
    def rays(o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(n, 6) float32 ray buffer from centred origins and (un-normalised) directions."""
        r = np.empty((len(o), 6), dtype=np.float32)
        r[:, :3] = o
        r[:, 3:] = d
        return r

    def cast_rays(self, R: np.ndarray, *, normals: bool = False):
        """First hit of a float32 ray buffer: ``(t float32, face int64)``; inf / -1 on a miss.

        With ``normals=True`` also the hit face's unit normal (float32 (n, 3), Embree's
        geometric normal, oriented like our faces), which saves a gather per hit.
        """
        if len(R) == 0:
            e = (np.empty(0, np.float32), np.empty(0, np.int64))
            return (*e, np.empty((0, 3), np.float32)) if normals else e
        self.n_cast += len(R)
        R = np.ascontiguousarray(R, dtype=np.float32)
        ans = self.scene.cast_rays(self._o3d.core.Tensor.from_numpy(R), nthreads=self.threads)
        t = ans["t_hit"].numpy()
        f = ans["primitive_ids"].numpy().astype(np.int64)
        f[~np.isfinite(t)] = -1
        if normals:
            return t, f, ans["primitive_normals"].numpy()
        return t, f

    @staticmethod
    def sign_n(d: np.ndarray, n: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """+1 leaving, -1 entering, 0 grazing or no hit, from hit normals ``n``."""
        dn = np.einsum("ij,ij->i", d, n)
        ln = np.sqrt(np.einsum("ij,ij->i", d, d))
        s = np.sign(dn).astype(np.int8)
        s[(np.abs(dn) <= GRAZING * ln) | ~hit] = 0
        return s

    def occluded_rays(self, R: np.ndarray, tfar: float = 1.0) -> np.ndarray:
        """Any hit with t in [0, tfar] (bool) for a float32 ray buffer."""
        if len(R) == 0:
            return np.empty(0, bool)
        self.n_occluded += len(R)
        R = np.ascontiguousarray(R, dtype=np.float32)
        ans = self.scene.test_occlusions(self._o3d.core.Tensor.from_numpy(R), tnear=0.0,
                                         tfar=float(tfar), nthreads=self.threads)
        return ans.numpy().astype(bool, copy=False)

    def cast(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit ``(t float32, face int64)`` of centred rays (``inf``, -1 on a miss)."""
        return self.cast_rays(self.rays(o, d))

    def occluded(self, o: np.ndarray, d: np.ndarray, tfar: float = 1.0) -> np.ndarray:
        """Any hit with t in [0, tfar] (bool) for centred rays."""
        return self.occluded_rays(self.rays(o, d), tfar)

    def sign(self, d: np.ndarray, f: np.ndarray) -> np.ndarray:
        """+1 leaving, -1 entering, 0 grazing, for hits on faces ``f`` (-1 = no hit -> 0)."""
        ok = f >= 0
        n = self.fn[np.where(ok, f, 0)]
        d = np.asarray(d, dtype=np.float32)
        dn = np.einsum("ij,ij->i", d, n)
        ln = np.sqrt(np.einsum("ij,ij->i", d, d))
        s = np.sign(dn).astype(np.int8)
        s[(np.abs(dn) <= GRAZING * ln) | ~ok] = 0
        return s

    # ---------------------------------------------------------------- open borders
    def side_planes(self, q: np.ndarray):
        """The side test of :meth:`side_inside` with its plane: ``(inside, c, n)``.

        ``c`` (float32) is the closest surface point of each centred point ``q`` and ``n``
        the pseudo-normal there: q is inside when (q − c)·n < 0, and the plane (c, n) is
        the surface (or its continuation past an open edge) that the test sees.
        """
        q = np.asarray(q, dtype=np.float32).reshape(-1, 3)
        inside = np.zeros(len(q), dtype=bool)
        cs = np.empty((len(q), 3), dtype=np.float32)
        ns = np.empty((len(q), 3), dtype=np.float32)
        vn, opp = self._pseudo_normals()
        step = self.rs.chunk
        for i in range(0, len(q), step):
            qi = np.ascontiguousarray(q[i:i + step])
            ans = self.scene.compute_closest_points(self._o3d.core.Tensor.from_numpy(qi),
                                                    nthreads=self.threads)
            f = ans["primitive_ids"].numpy().astype(np.int64)
            c = ans["points"].numpy()
            val, n = side_of(qi, c, f, ans["primitive_uvs"].numpy(), self.F, self.fn, vn, opp,
                             normal=True)
            inside[i:i + step] = val < 0
            cs[i:i + step] = c
            ns[i:i + step] = n
        return inside, cs, ns

    def side_inside(self, q: np.ndarray) -> np.ndarray:
        """Whether each centred point ``q`` is in the solid by its nearest surface point (§0.6 e).

        q is inside when (q − c)·n < 0, c its closest point on the mesh and n the pseudo-normal
        there (Bærentzen & Aanæs 2005): the face normal inside a face, the sum of the two
        faces' normals on an edge, the angle-weighted normal at a vertex — exact for closed
        manifolds, also at convex and concave creases where one face's normal is not. Beyond
        an open edge the nearest point lies on the edge, whose only face gives the normal, so
        the test continues the boundary face's plane past the edge, within the edge's Voronoi
        region: the surface extension that the exact VO uses
        (:mod:`stelaevis.occlusion.exact`), which closes holes and continues a cut side.
        Points on the surface count as outside.
        """
        q = np.asarray(q, dtype=np.float32).reshape(-1, 3)
        out = np.zeros(len(q), dtype=bool)
        vn, opp = self._pseudo_normals()
        step = self.rs.chunk
        for i in range(0, len(q), step):
            qi = np.ascontiguousarray(q[i:i + step])
            ans = self.scene.compute_closest_points(self._o3d.core.Tensor.from_numpy(qi),
                                                    nthreads=self.threads)
            f = ans["primitive_ids"].numpy().astype(np.int64)
            out[i:i + step] = side_of(qi, ans["points"].numpy(), f,
                                      ans["primitive_uvs"].numpy(), self.F, self.fn, vn,
                                      opp) < 0
        return out

    def _pseudo_normals(self):
        """Angle-weighted vertex normals and the face across each edge (:func:`pseudo_normals`).

        Built once, shared by every radius.
        """
        shared = self._shared
        with shared["pseudo_lock"]:     # its own lock: the cones may build meanwhile
            if "pseudo" not in shared:
                shared["pseudo"] = pseudo_normals(self.Vc, self.F, self.fn)
        return shared["pseudo"]

    # ---------------------------------------------------------------- winding number
    def winding(self, q: np.ndarray, *, max_pairs: int = 4_000_000) -> np.ndarray:
        """Generalised winding number of the faces near each centred point ``q``.

        w(q) = (1/4π) Σ_f Ω_f(q), Ω by Van Oosterom & Strackee:
        tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|), a, b, c the
        triangle's corners relative to q. Only faces within ``winding_radius`` count: each
        sheet of surface near q then contributes about ±½ (seen from its inner or outer side),
        so the truncated number is ≈ +½ inside and ≈ -½ outside, whether or not the mesh is
        closed far away; the decision is ``w > 0``.
        """
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        self.n_winding += len(q)
        shared = self._shared
        with shared["lock"]:
            if shared["tree"] is None:
                tri = self.Vc[self.F]
                cen = tri.mean(axis=1)
                shared["max_circum"] = float(
                    np.linalg.norm(tri - cen[:, None], axis=2).max(initial=0))
                from scipy.spatial import cKDTree

                shared["tree"] = cKDTree(cen)
        tree, max_circum = shared["tree"], shared["max_circum"]
        out = np.zeros(len(q))
        if len(q) == 0:
            return out
        lists = tree.query_ball_point(q, self.winding_radius + max_circum,
                                      return_sorted=False)
        counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        start = 0
        while start < len(q):
            # group query points so that at most max_pairs (point, face) pairs are in memory
            cum = np.cumsum(counts[start:])
            stop = start + max(int(np.searchsorted(cum, max_pairs, side="right")), 1)
            stop = min(stop, len(q))
            idx = np.concatenate([np.asarray(lists[i], dtype=np.int64)
                                  for i in range(start, stop)] or [np.empty(0, np.int64)])
            qi = np.repeat(np.arange(start, stop), counts[start:stop])
            if len(idx):
                tri = self.Vc[self.F[idx]] - q[qi][:, None, :]
                a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
                la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
                num = np.einsum("ij,ij->i", a, np.cross(b, c))
                den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
                       + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
                omega = 2.0 * np.arctan2(num, den)
                out += np.bincount(qi, weights=omega, minlength=len(q))
            start = stop
        return out / FOUR_PI

    # ---------------------------------------------------------------- general path
    def _intervals(self, a: np.ndarray, d: np.ndarray):
        """All crossings of the line a + t d, t in [-beyond/|d|, ∞), turned into intervals.

        Returns per interval: ray id, bounds (lo, hi) in t, and state: 1 inside, 0 outside,
        -1 ambiguous (neighbouring crossings disagree, or are unknown).
        """
        n = len(a)
        self.n_general += n
        back = self.beyond / np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        o = a - back[:, None] * d
        cr = crossings(self.rs, o + self.center, d.astype(np.float64), merge_eps=1e-6)
        t = cr.t - back[cr.ray_ids]
        counts = np.diff(cr.splits)
        ni = n + len(t)
        ray = np.repeat(np.arange(n), counts + 1)
        lo = np.full(ni, -np.inf)
        hi = np.full(ni, np.inf)
        left = np.full(ni, 2, dtype=np.int8)    # sign of the crossing at lo (2 = none)
        right = np.full(ni, 2, dtype=np.int8)   # sign of the crossing at hi
        pos = np.arange(len(t)) + cr.ray_ids     # interval ending at crossing p
        hi[pos] = t
        right[pos] = cr.sign
        lo[pos + 1] = t
        left[pos + 1] = cr.sign
        # state from the left crossing: entered (-1) -> inside; left (+1) -> outside
        from_left = np.select([left == -1, left == 1], [1, 0], -1)
        from_right = np.select([right == 1, right == -1], [1, 0], -1)
        has_l, has_r = left != 2, right != 2
        state = np.full(ni, -1, dtype=np.int8)
        both = has_l & has_r
        agree = both & (from_left == from_right) & (from_left >= 0)
        state[agree] = from_left[agree]
        only_l = has_l & ~has_r
        state[only_l] = from_left[only_l]
        only_r = has_r & ~has_l
        state[only_r] = from_right[only_r]
        # one side unknown (sign 0), the other known: use the known one
        lk = both & (from_left >= 0) & (from_right < 0)
        state[lk] = from_left[lk]
        rk = both & (from_right >= 0) & (from_left < 0)
        state[rk] = from_right[rk]
        state[~has_l & ~has_r] = 0               # the line meets nothing: outside
        return ray, lo, hi, state

    def _resolve(self, ray, lo, hi, state, a, d, t0, t1):
        """Decide ambiguous intervals overlapping [t0, t1] by the winding number at their middle."""
        amb = (state < 0) & (np.minimum(hi, t1) > np.maximum(lo, t0))
        if amb.any():
            m = 0.5 * (np.maximum(lo[amb], t0) + np.minimum(hi[amb], t1))
            q = a[ray[amb]] + m[:, None] * d[ray[amb]]
            state = state.copy()
            state[amb] = (self.winding(q) > 0).astype(np.int8)
        return state

    def general_segments(self, a: np.ndarray, d: np.ndarray,
                         cuts: tuple[float, ...] = (0.0, 0.5, 1.0)) -> np.ndarray:
        """Inside length (in units of |d|) on each piece [cuts[k], cuts[k+1]] of each segment."""
        ray, lo, hi, state = self._intervals(a, d)
        state = self._resolve(ray, lo, hi, state, a, d, cuts[0], cuts[-1])
        out = np.zeros((len(a), len(cuts) - 1))
        inside = state == 1
        for k in range(len(cuts) - 1):
            ov = np.clip(np.minimum(hi, cuts[k + 1]) - np.maximum(lo, cuts[k]), 0, None)
            out[:, k] = np.bincount(ray[inside], weights=ov[inside], minlength=len(a))
        return out

    def general_points(self, a: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Whether the point a + d (t = 1) is inside, from all crossings of the line."""
        ray, lo, hi, state = self._intervals(a, d)
        state = self._resolve(ray, lo, hi, state, a, d, 1.0, 1.0)
        sel = (lo < 1.0) & (hi >= 1.0)
        amb = sel & (state < 0)
        if amb.any():   # zero-length overlap at t = 1 skipped by _resolve: decide at the point
            state = state.copy()
            state[amb] = (self.winding(a[ray[amb]] + d[ray[amb]]) > 0).astype(np.int8)
        out = np.zeros(len(a), dtype=bool)
        out[ray[sel]] = state[sel] == 1
        return out

    # ---------------------------------------------------------------- height-field balls
    _MAX_BOX_CELLS = 2_000_000     # cells spanned by the few faces longer than 3 cells

    #: a cell size s serves the radii r with s / CELL_REUSE <= r <= 2 s (the cells within r of
    #: a point are then at most 5 per axis); another r builds cells of size r (1 + 1e-3)
    CELL_REUSE = 2.0

    def cone_cells(self, r: float):
        """The cells and normal cones of the height-field certificate for radius ``r``.

        Built once per mesh and shared by every radius and every tracer of the scene
        (:meth:`with_radius`): the cells of size s = r (1 + 1e-3) of the first radius asked
        serve every later r from s / 2 to 2 s (a new r only changes which cells reach the ball,
        :meth:`single_crossing_balls`); a radius outside that range builds (once) cells of its
        own size. ``self.cone_builds`` counts the builds of this mesh (diagnostics, tests).
        Returns the dict of :meth:`_build_cones`, or None (nothing certified).
        """
        shared = self._shared
        r = float(r)
        with shared["lock"]:
            cells = shared.setdefault("cones", {})
        for s_, c in list(cells.items()):
            if s_ / self.CELL_REUSE <= r * (1.0 + 1e-3) and r <= 2.0 * s_:
                return c
        with shared["cones_lock"]:   # one build when several threads ask at once
            for s_, c in list(cells.items()):
                if s_ / self.CELL_REUSE <= r * (1.0 + 1e-3) and r <= 2.0 * s_:
                    return c
            s_ = r * (1.0 + 1e-3)
            c = self._build_cones(s_)
            with shared["lock"]:
                cells[s_] = c
                shared["cone_builds"] = shared.get("cone_builds", 0) + 1
            return c

    def has_cone_cells(self, r: float) -> bool:
        """Whether :meth:`cone_cells` for ``r`` is built already (builds nothing)."""
        r = float(r)
        return any(s_ / self.CELL_REUSE <= r * (1.0 + 1e-3) and r <= 2.0 * s_
                   for s_ in list(self._shared.get("cones", {})))

    @property
    def cone_builds(self) -> int:
        """How many times the certificate's cells and cones were built for this mesh."""
        return int(self._shared.get("cone_builds", 0))

    def _build_cones(self, s: float):
        """Normal cones per occupied cell of a grid of size ``s`` (mm).

        Every face is registered in each cell its bounding box overlaps, so a ball around a
        point meets only faces registered in the cells that reach within r of the point. Per
        occupied cell (sorted int64 keys ``keys``, hashed in ``tab``), the registered normals
        lie in a cone: unit mean normal ``a``, half-angle ``alpha`` of the farthest one (pi for
        the cells of faces spanning more than 4 cells on an axis: long base or hole-filling
        triangles, not worth a cone). Returns a dict, or None when the long faces span too
        many cells (then nothing is certified).
        """
        # the grid lines sit at multiples of s in the mesh's own coordinates, so a vertex's
        # cells (hence its certificate) do not depend on how far the rest of the mesh extends
        Vc, F = self.V, self.F
        origin = (np.floor(Vc.min(axis=0) / s) - 2) * s
        dims = (np.floor((Vc.max(axis=0) - origin) / s) + 3).astype(np.int64)
        st = (int(dims[1] * dims[2]), int(dims[2]))
        ans = None
        if len(F) and np.prod(dims.astype(float)) <= 16e6:     # compiled, on a dense grid
            from stelaevis._core._plane_kernels import build_table
            from stelaevis.occlusion._certificate_kernels import cell_cones

            cv = np.floor((Vc - origin) / s).astype(np.int64)
            ok, keys, a32, alpha = cell_cones(cv, np.ascontiguousarray(F, dtype=np.int64),
                                              np.ascontiguousarray(self.fn), dims,
                                              self._MAX_BOX_CELLS)
            if not ok:
                return None
            return dict(s=s, origin=origin, dims=dims, keys=keys, tab=build_table(keys),
                        a=a32, alpha=alpha)
        if len(F):
            if np.prod(dims.astype(float)) >= 2.0**62:
                return None
            cv = np.floor((Vc - origin) / s).astype(np.int64)
            c0, c1 = cv[F[:, 0]], cv[F[:, 1]]
            lo = np.minimum(c0, c1)
            hi = np.maximum(c0, c1, out=c0)
            c1 = cv[F[:, 2]]
            np.minimum(lo, c1, out=lo)
            np.maximum(hi, c1, out=hi)
            del c0, c1
            span = hi - lo
            base = lo[:, 0] * st[0] + lo[:, 1] * st[1] + lo[:, 2]
            fn = self.fn                       # float32 unit face normals
            big = np.flatnonzero((span > 3).any(axis=1))
            box_cells = int(np.prod(span[big] + 1, axis=1).sum()) if len(big) else 0
            if box_cells <= self._MAX_BOX_CELLS:
                code = (span[:, 0] * 4 + span[:, 1]) * 4 + span[:, 2]
                code[big] = 0
                fid, cid = [np.arange(len(F))], [base]
                for c in np.unique(code[code > 0]):
                    sel = np.flatnonzero(code == c)
                    sx, sy, sz = int(c) // 16, (int(c) // 4) % 4, int(c) % 4
                    for dx in range(sx + 1):
                        for dy in range(sy + 1):
                            for dz in range(sz + 1):
                                if dx or dy or dz:
                                    fid.append(sel)
                                    cid.append(base[sel] + (dx * st[0] + dy * st[1] + dz))
                bad = [np.empty(0, np.int64)]
                for f in big:
                    g = np.mgrid[lo[f, 0]:hi[f, 0] + 1, lo[f, 1]:hi[f, 1] + 1,
                                 lo[f, 2]:hi[f, 2] + 1].reshape(3, -1)
                    bad.append(g[0] * st[0] + g[1] * st[1] + g[2])
                fid, cid, bad = np.concatenate(fid), np.concatenate(cid), np.concatenate(bad)
                allk = np.concatenate([cid, bad])
                ncell = int(np.prod(dims))
                if ncell <= 16_000_000:      # compact ids by a dense table: no sort
                    occ = np.zeros(ncell, bool)
                    occ[allk] = True
                    keys = np.flatnonzero(occ)
                    del occ
                    table = np.empty(ncell, np.int32)
                    table[keys] = np.arange(len(keys), dtype=np.int32)
                    inv = table[allk].astype(np.int64)
                    del table
                else:
                    keys, inv = np.unique(allk, return_inverse=True)
                ci, bi = inv[:len(cid)], inv[len(cid):]
                n = len(keys)
                fx = np.concatenate([fn, fn[fid[len(F):]]]) if len(fid) > len(F) else fn
                S = np.stack([np.bincount(ci, weights=fx[:, k], minlength=n)
                              for k in range(3)], axis=1)
                ln = np.linalg.norm(S, axis=1)
                a = np.divide(S, ln[:, None], out=np.zeros_like(S), where=ln[:, None] > 0)
                a32 = a.astype(np.float32)
                ac = a32[ci]
                dot = fx[:, 0] * ac[:, 0]
                dot += fx[:, 1] * ac[:, 1]
                dot += fx[:, 2] * ac[:, 2]
                del ac
                cmin = np.full(n, 2.0)
                np.minimum.at(cmin, ci, dot.astype(np.float64) - 1e-6)   # float32 rounding
                alpha = np.arccos(np.clip(cmin, -1.0, 1.0))
                alpha[bi] = np.pi
                from stelaevis._core._plane_kernels import build_table

                ans = dict(s=s, origin=origin, dims=dims, keys=keys, tab=build_table(keys),
                           a=a32, alpha=alpha)
        return ans

    def single_crossing_balls(self, m: np.ndarray, r: float, vertices: np.ndarray | None = None,
                              *, margin: float = 0.02) -> np.ndarray:
        """Whether the ball B(P, r) of each vertex is certainly a height field normal to m.

        True where every face that can meet the ball has ``n_f · m > sin(margin)``: each
        crossing of a chord parallel to m inside the ball then leaves the solid, and since the
        crossings of an oriented surface alternate, such a chord crosses the surface at most
        once, so an any-hit test of the rest of the chord is unnecessary. Conservative: the
        face normals are bounded by cones per cell (:meth:`cone_cells`, cells of about r,
        built once per mesh whatever r), and every occupied cell that reaches within r of
        the vertex must satisfy angle(m, axis) + half-angle < 90° − margin (a compiled test,
        :mod:`stelaevis.occlusion._certificate_kernels`). ``m``: unit normals of the
        ``vertices`` (default all).
        """
        sel = np.arange(len(self.Vc)) if vertices is None else np.asarray(vertices, np.int64)
        cones = self.cone_cells(r)
        if cones is None or len(sel) == 0:
            return np.zeros(len(sel), bool)
        from stelaevis.occlusion._certificate_kernels import certify

        ok = np.empty(len(sel), dtype=np.bool_)
        certify(np.ascontiguousarray(self.V[sel]), np.ascontiguousarray(m, dtype=np.float64),
                float(r), float(cones["s"]), cones["origin"], cones["dims"], cones["tab"],
                cones["a"], cones["alpha"], float(margin), ok)
        return ok

    # ---------------------------------------------------------------- fast paths
    def segments(self, a: np.ndarray, d: np.ndarray, *, delta: np.ndarray,
                 single: np.ndarray | None = None) -> np.ndarray:
        """Inside length (units of |d|) on the lower [0, ½] and upper [½, 1] halves of a + t d."""
        return self.segment_rays(self.rays(a, d), delta=np.asarray(delta, np.float32),
                                 single=single)

    def segment_rays(self, R: np.ndarray, *, delta: np.ndarray,
                     single: np.ndarray | None = None, missed: bool = False,
                     undecided: np.ndarray | None = None):
        """Inside length on the lower/upper halves of each segment ray of the buffer ``R``.

        ``R`` (m, 6) float32: origin a and direction d (t in [0, 1] = the segment). ``delta``
        (per ray, t units) is the step past a crossing before looking for the next one (a
        few float32 ulps of the coordinates). ``single`` (bool per ray, optional) marks rays
        proven to cross the surface at most once (:meth:`single_crossing_balls`): their
        any-hit test of the rest of the segment is skipped. Returns (m, 2) float32 fractions
        of |d|; with ``missed=True`` also the indices of the rays that hit nothing on the
        segment (decided by the crossings beyond its ends). ``undecided`` (bool per ray,
        optional): rays that, if they hit nothing, the caller decides itself (the chords
        near an open edge, :func:`stelaevis.occlusion.ambient._virtual_chords`): no
        crossings beyond their ends are looked for, and their fractions are left at 0.
        """
        m = len(R)
        out = np.zeros((m, 2), dtype=np.float32)
        if m == 0:
            return (out, np.empty(0, np.int64)) if missed else out
        tF, fF, nF = self.cast_rays(R, normals=True)
        if single is not None:
            self.n_certified += int(np.count_nonzero(single))
        if COMPILED_SEGMENTS:
            from stelaevis.occlusion import _segment_kernels as sk

            one = (np.zeros(m, bool) if single is None
                   else np.ascontiguousarray(single, dtype=bool))
            dl = np.ascontiguousarray(np.broadcast_to(np.asarray(delta, np.float32), (m,)))
            dn, ok, ti, B, pos = sk.first_crossing(np.ascontiguousarray(R, np.float32), tF,
                                                   np.ascontiguousarray(nF), dl, one,
                                                   np.float32(GRAZING * GRAZING))
            more = np.zeros(m, bool)
            if len(ti):
                more[ti] = self.occluded_rays(B) & pos
            del B
            hit, none = sk.fractions(tF, dn, ok, more, out)
        else:
            hit, none = self._segment_first_numpy(R, tF, nF, delta, single, out)
        # no crossing on the segment: the crossings beyond both ends decide
        todo = none if undecided is None else none[~np.asarray(undecided, bool)[none]]
        if len(todo):
            Rn = R[todo]
            st = self._beyond(Rn, tF[todo], self.sign_n(Rn[:, 3:], nF[todo], fF[todo] >= 0))
            amb = st < 0
            if amb.any():
                mid = Rn[amb, :3].astype(np.float64) + 0.5 * Rn[amb, 3:].astype(np.float64)
                st[amb] = (self.winding(mid) > 0).astype(np.int8)
            out[todo[st == 1]] = 0.5
        g = hit
        if len(g):
            Rg = R[g].astype(np.float64)
            out[g] = self.general_segments(Rg[:, :3], Rg[:, 3:])
        return (out, none) if missed else out

    def _segment_first_numpy(self, R, tF, nF, delta, single, out):
        """The passes of :meth:`segment_rays` around the first hit, in numpy.

        The reference of :mod:`stelaevis.occlusion._segment_kernels`: fills ``out`` for the
        chords crossed once and returns ``(hit, none)``, the rays for the general path and
        the rays with no hit on the segment.
        """
        m = len(R)
        # full-length column passes, in place (no einsum over strided (m, 3) views, few
        # temporaries): cheaper than gathers when nearly every chord hits
        d0, d1, d2 = R[:, 3], R[:, 4], R[:, 5]
        dn = d0 * nF[:, 0]
        dn += d1 * nF[:, 1]
        dn += d2 * nF[:, 2]
        l2 = d0 * d0
        l2 += d1 * d1
        l2 += d2 * d2
        l2 *= np.float32(GRAZING * GRAZING)
        hitm = tF <= 1.0
        ok = np.square(dn) > l2                  # |d·n| > GRAZING |d|: orientation known
        ok &= hitm
        # hit once on the segment? test the rest of it, [t* + delta, 1], for a second crossing
        # (not needed for rays proven to cross at most once)
        test = ok if single is None else ok & ~np.asarray(single, bool)
        ti = np.flatnonzero(test)
        more = np.zeros(m, bool)
        if len(ti):
            Rt = R[ti]
            tc = tF[ti] + np.broadcast_to(np.asarray(delta, np.float32), (m,))[ti]
            rest = np.maximum(np.float32(1) - tc, np.float32(0))
            B = np.empty_like(Rt)
            for k in range(3):
                np.multiply(Rt[:, 3 + k], tc, out=B[:, k])
                B[:, k] += Rt[:, k]
                np.multiply(Rt[:, 3 + k], rest, out=B[:, 3 + k])
            more[ti] = self.occluded_rays(B) & (rest > 0)
            del B, Rt
        single = ok & ~more
        leaving = dn > 0
        # inside = [0, t*] when leaving, [t*, 1] when entering
        ts = np.where(single, tF, np.float32(0))   # not single: [0, 0] (tF may be inf)
        lo = np.where(leaving, np.float32(0), ts)
        hi = np.where(leaving, ts, single.astype(np.float32))
        np.maximum(np.minimum(hi, np.float32(0.5), out=out[:, 0]) - lo, 0, out=out[:, 0])
        np.maximum(hi - np.maximum(lo, np.float32(0.5)), 0, out=out[:, 1])
        return np.flatnonzero(hitm & ~single), np.flatnonzero(tF > 1.0)

    def _beyond(self, R, tF, sF):
        """State of segments that cross nothing, from the nearest crossings past both ends.

        1 inside, 0 outside, -1 ambiguous (the two ends disagree: the line passes a hole).
        """
        d = R[:, 3:]
        D = self.beyond / np.maximum(np.sqrt(np.einsum("ij,ij->i", d, d)), 1e-12)  # t units
        fwd_known = (tF <= 1.0 + D) & (sF != 0)
        fwd = np.where(sF > 0, 1, 0)           # leaving later -> inside now
        Bk = R.copy()
        Bk[:, 3:] *= -1.0
        uB, fB, nB = self.cast_rays(Bk, normals=True)
        sB = self.sign_n(d, nB, fB >= 0)        # orientation along +d
        bwd_known = (uB <= D) & (sB != 0)
        bwd = np.where(sB < 0, 1, 0)           # entered earlier -> inside now
        st = np.zeros(len(R), dtype=np.int8)
        st[fwd_known] = fwd[fwd_known]
        ob = bwd_known & ~fwd_known
        st[ob] = bwd[ob]
        both = fwd_known & bwd_known
        st[both & (fwd != bwd)] = -1
        # a crossing is there but its orientation is unknown, and nothing else decides
        unk = ~fwd_known & ~bwd_known & (((tF <= 1.0 + D) & (sF == 0))
                                         | ((uB <= D) & (sB == 0)))
        st[unk] = -1
        return st

    def points_outside(self, anchor: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Whether each sample point ``s`` is outside the solid, seen from an outside anchor."""
        return self.point_rays_outside(self.rays(anchor, s - anchor))

    def point_rays_outside(self, R: np.ndarray) -> np.ndarray:
        """Whether the end (t = 1) of each ray anchor → sample of ``R`` is outside the solid.

        The anchor is known to be outside. The first crossing from it must enter the solid and
        the last one before the sample gives the sample's state; a single crossing that leaves
        (inconsistent with an outside anchor), a grazing hit, or first/last orientations that
        contradict each other go to the general path.
        """
        m = len(R)
        out = np.ones(m, dtype=bool)
        tF, fF, nF = self.cast_rays(R, normals=True)
        hit = np.flatnonzero(tF <= 1.0)
        if len(hit) == 0:
            return out
        Rh = R[hit]
        sF = self.sign_n(Rh[:, 3:], nF[hit], np.ones(len(hit), bool))
        B = Rh.copy()
        B[:, :3] += B[:, 3:]
        B[:, 3:] *= -1.0
        uB, fB, nB = self.cast_rays(B, normals=True)
        sB = self.sign_n(Rh[:, 3:], nB, fB >= 0)
        tB = 1.0 - uB
        L = np.sqrt(np.einsum("ij,ij->i", Rh[:, 3:], Rh[:, 3:]))
        single = np.abs(tB - tF[hit]) <= 1e-5 + 1e-6 / np.maximum(L, 1e-12)
        ok = (sF == -1) & (sB != 0) & (uB <= 1.0) & (~single | (sB == -1))
        out[hit[ok]] = sB[ok] > 0
        bad = hit[~ok]
        if len(bad):
            Rb = R[bad].astype(np.float64)
            out[bad] = ~self.general_points(Rb[:, :3], Rb[:, 3:])
        return out


class Skirt:
    """The open edges of a mesh continued by a band of triangles, for occlusion tests only.

    Each open edge a → b of face f (normal n_f) is extruded by ``length`` mm along its
    outward in-plane direction (b − a) × n_f, averaged at each boundary vertex so that the
    quads of neighbouring edges join; with ``normals`` (the best-fit-plane normals) that
    direction is projected into the local best-fit plane, so the band follows the surface at
    the scale r rather than the single rough boundary face. Rays that would leave through a
    hole or a cut side are stopped there, as the closed object's surface would stop them;
    the bands from the two sides of a small hole overlap, which an any-hit test does not
    mind.
    Coordinates are the tracer's centred ones.

    Parameters
    ----------
    V, F : mesh arrays (mm; F int (M, 3), outward oriented).
    boundary : (E_b, 2) int array
        The open edges (sorted or not).
    length : float
        How far the band reaches past the edges, mm.
    center : (3,) array
        The tracer's centre, subtracted from the band's coordinates.
    threads : int
        Embree threads.
    normals : (N, 3) array, optional
        Unit normals of the local plane at each vertex (only the boundary vertices' are used).
    """

    def __init__(self, V, F, boundary, length, center, threads=0, normals=None):
        import open3d as o3d

        self._o3d = o3d
        self.threads = int(threads)
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        b = np.asarray(boundary, dtype=np.int64).reshape(-1, 2)
        n = int(len(V))
        key = np.sort(b, axis=1)
        bkey = np.unique(key[:, 0] * n + key[:, 1])
        he = np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1).reshape(-1, 2)
        hk = np.minimum(he[:, 0], he[:, 1]) * n + np.maximum(he[:, 0], he[:, 1])
        hit = np.flatnonzero(np.isin(hk, bkey))
        a, c = he[hit, 0], he[hit, 1]
        face = hit // 3
        fn = np.cross(V[F[face, 1]] - V[F[face, 0]], V[F[face, 2]] - V[F[face, 0]])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
        e = np.cross(V[c] - V[a], fn)
        e /= np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
        ev = np.zeros((n, 3))
        np.add.at(ev, a, e)
        np.add.at(ev, c, e)
        if normals is not None:   # in the local best-fit plane: smooth, not the rough face
            nv = np.asarray(normals, dtype=np.float64)
            ev -= np.einsum("ij,ij->i", ev, nv)[:, None] * nv
        ev /= np.maximum(np.linalg.norm(ev, axis=1, keepdims=True), 1e-300)
        self.n_edges = len(hit)
        L = self._reach(V, F, np.unique(np.r_[a, c]), ev, float(length), threads,
                        center=center)
        pa, pc = V[a] - center, V[c] - center
        qa, qc = pa + L[a, None] * ev[a], pc + L[c, None] * ev[c]
        P = np.concatenate([pa, pc, qa, qc]).astype(np.float32)
        m = len(hit)
        i = np.arange(m)
        T = np.concatenate([np.stack([i + m, i, i + 2 * m], 1),
                            np.stack([i + m, i + 2 * m, i + 3 * m], 1)]).astype(np.uint32)
        self.scene = None
        if m:
            self.scene = o3d.t.geometry.RaycastingScene()
            self.scene.add_triangles(o3d.core.Tensor(P), o3d.core.Tensor(T))
        self.points = P
        self.triangles = T

    def _reach(self, V, F, bv, ev, length, threads, samples=16, center=None):
        """Per boundary vertex: how far its band goes (array over all vertices, 0 elsewhere).

        The band stops where it comes back towards other surface: at the first sample t
        along it whose distance to the mesh is below t/2 (across a hole of radius a it ends
        at about 4a/3, past the middle, before the far rim; along a cut side or a free outline
        it runs the full ``length``). ``center``: the float32 frame of the distance queries
        (default the vertex centroid; the skirt passes the tracer's, which a tile of a bigger
        mesh sets to the whole mesh's centroid, :mod:`stelaevis.tiles`).
        """
        o3d = self._o3d
        L = np.zeros(len(V))
        if len(bv) == 0:
            return L
        c0 = V.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
        sc = o3d.t.geometry.RaycastingScene()
        sc.add_triangles(o3d.core.Tensor((V - c0).astype(np.float32)),
                         o3d.core.Tensor(F.astype(np.uint32)))
        t = length * (np.arange(1, samples + 1) / samples)
        q = (V[bv, None, :] - c0) + t[None, :, None] * ev[bv, None, :]
        d = sc.compute_distance(o3d.core.Tensor(q.reshape(-1, 3).astype(np.float32)),
                                nthreads=int(threads)).numpy().reshape(len(bv), samples)
        close = d < 0.5 * t[None, :]
        first = np.where(close.any(axis=1), close.argmax(axis=1), samples)
        L[bv] = np.where(first > 0, t[np.maximum(first - 1, 0)], 0.0)
        L[bv] = np.where(first == samples, length, L[bv])
        return L

    def occluded_rays(self, R: np.ndarray, tfar: float = 1.0) -> np.ndarray:
        """Any hit on the band with t in [0, tfar] (bool) for a float32 ray buffer."""
        if self.scene is None or len(R) == 0:
            return np.zeros(len(R), dtype=bool)
        R = np.ascontiguousarray(R, dtype=np.float32)
        ans = self.scene.test_occlusions(self._o3d.core.Tensor.from_numpy(R), tnear=0.0,
                                         tfar=float(tfar), nthreads=self.threads)
        return ans.numpy().astype(bool, copy=False)
