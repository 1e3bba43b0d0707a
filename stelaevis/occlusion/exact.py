"""Exact volumetric obscurance: the noise-free limit of line-sampled VO (ALGORITHMS.md §A5).

Line-sampled VO (Loos & Sloan 2010; Part II) estimates, with n random segments, the ratio of the
free to the solid volume of the ball B(P, r) centred on each vertex. This module computes that
ratio directly, with no samples and no noise:

1. **Occupancy.** A voxel grid of size h (default r/10) is swept along each of the three axes by
   one all-hits ray per column (Embree, :func:`stelaevis._core.rays.crossings`; on a closed mesh
   the same crossings rasterised on the column lattice, :class:`LatticeColumns`). Along a column the
   solid is a union of intervals between crossings, so each voxel gets the *exact* solid length
   of its column segment divided by h (fractional occupancy: a cumulative sum of ±1 events
   split at the crossing). In voxels the surface crosses, the three sweeps are blended with
   weights n_axis² of the crossed faces, so every surface piece is measured by the columns most
   nearly normal to it (a wall parallel to one axis is resolved by the other two).
   Closed meshes use column parity; open meshes (no base, holes) use oriented crossings (§0.6 a):
   the state next to each crossing follows from its orientation, and where two consecutive
   crossings disagree (a hole or an overlap) each half of the gap takes the state of its nearer
   crossing. No global inside/outside test is needed, so a missing base is harmless. Past the
   open edges (voxels whose nearest surface point lies on an open edge: under a hole, beside
   the outline, below a cut side) and where the z column crosses nothing, the columns know
   nothing reliable; there the occupancy is that of the surface continued in the plane of its
   nearest face (§0.6 e, :func:`extension_distance`), as the sampled methods continue it,
   which closes holes.
2. **Ball convolution.** The occupancy is convolved with the discretised ball (voxel fractions
   inside the ball) by FFT, brick by brick: only bricks that contain vertices are built, each
   padded by the kernel radius, so memory is bounded by one brick whatever the object size.
3. **Sampling.** The convolved solid volume is sampled at the vertices by local tricubic
   (Lagrange) interpolation.

    V_in(P) = ∫_{B(P,r)} O(x) dx,   VO(P) = (V_ball − V_in) / V_in,   f_solid = V_in / V_ball

with V_ball the discretised ball's own volume (the sum of the kernel), so a plane gives 1 up to
the discretisation of the surface only. Accuracy and speed figures: ``docs/exact_vo.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.progress import Progress

if TYPE_CHECKING:
    from stelaevis._core.context import MeshContext
    from stelaevis._core.rays import RayScene

# sub-voxel offsets of the grid origin (fractions of h): keeps column rays off the vertices and
# edges of meshes generated on regular grids, where Embree may report a hit twice or not at all
_JITTER = np.array([0.3183098861837907, 0.2718281828459045, 0.1414213562373095])

DEFAULT_TILE = 96  # FFT length per brick axis (padded brick); 96 = 2^5 * 3 is a fast length
#: the FFT lengths ``tile=None`` chooses from (products of 2, 3 and 5: fast lengths), by the
#: estimated volume work of the bricks that hold vertices; 128 keeps a brick near 160 MB
TILES = (64, 72, 80, 96, 100, 108, 120, 128)


@dataclass
class _Grid:
    """Voxel grid: voxel (i, j, k) has its centre at g0 + (i, j, k) h."""

    g0: np.ndarray     # (3,) centre of voxel (0, 0, 0)
    h: float
    rk: int            # kernel half-width in voxels
    B: int             # brick core size (output voxels per brick axis, minus one)
    S: int             # padded brick size = B + 3 + 2 rk (FFT length)
    start: np.ndarray  # (3,) column ray origins along each axis (before everything)
    length: np.ndarray  # (3,) column ray lengths along each axis


def ball_kernel(R: float, rk: int | None = None, *, subsamples: int = 8) -> np.ndarray:
    """Fraction of each voxel inside a ball of radius ``R`` voxels centred on the middle voxel.

    The fraction is integrated exactly along one axis and by ``subsamples``² midpoints across the
    other two, then averaged over the three axis choices (so the kernel has the cube's symmetry).
    Returns a (2 rk + 1)³ float64 array, rk = ceil(R + 1/2) by default.

    Examples
    --------
    >>> K = ball_kernel(10.0)
    >>> bool(abs(K.sum() - 4 / 3 * np.pi * 1000) < 0.5)
    True
    """
    if rk is None:
        rk = int(np.ceil(R + 0.5))
    n = 2 * rk + 1
    c = np.arange(n) - rk
    s = (np.arange(subsamples) + 0.5) / subsamples - 0.5
    x = (c[:, None] + s[None, :]).ravel()          # (n * subsamples,)
    rho2 = x[:, None] ** 2 + x[None, :] ** 2       # (n s, n s)
    half = np.sqrt(np.maximum(R * R - rho2, 0.0))  # half chord along z
    lo = c - 0.5
    hi = c + 0.5
    ov = np.clip(np.minimum(hi, half[..., None]) - np.maximum(lo, -half[..., None]), 0.0, 1.0)
    ov = ov.reshape(n, subsamples, n, subsamples, n).mean(axis=(1, 3))
    # z was integrated exactly, x and y by midpoints: symmetrise over the axes
    return (ov + ov.transpose(1, 2, 0) + ov.transpose(2, 0, 1)) / 3.0


#: closed meshes: the column crossings from the compiled lattice rasteriser
#: (:class:`LatticeColumns`, no BVH and no Open3D) instead of Embree's all-hits rays
COMPILED_COLUMNS = True
#: open meshes too (with :data:`COMPILED_COLUMNS`): the lattice crossings, and the closest
#: points of the surface extension from the compiled query of
#: :class:`stelaevis.occlusion._closest_kernels.ClosestPoints` instead of Embree's
COMPILED_CLOSEST = True


class LatticeColumns:
    """The column crossings of a closed mesh on the grid's lattice, without a ray tracer.

    Stands in for the ray scene in :func:`_column_events` (``face_normals`` and
    :meth:`crossings`): the triangles are binned once per axis on the lattice of the grid's
    columns (:func:`stelaevis.occlusion._column_kernels.bin_triangles`, at the first brick
    that sweeps that axis), then each brick's S × S columns are rasterised in float64
    (:func:`~stelaevis.occlusion._column_kernels.brick_crossings`) and their hits merged by
    the rules of :func:`stelaevis._core.rays.crossings`.

    On an open mesh it also answers the closest-point queries of the surface extension
    (:meth:`closest`, from ``closest``: a
    :class:`~stelaevis.occlusion._closest_kernels.ClosestPoints` of the same mesh, or one
    built at the first query).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, grid: _Grid, closest=None):
        from stelaevis._core.rays import face_normals

        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        self.grid = grid
        self.face_normals = (closest.face_normals if closest is not None
                             else face_normals(self.V, self.F))
        self._closest = closest
        self._bins: dict[int, tuple] = {}

    def closest(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """Closest surface point, its face and distance (as ``RayScene.closest``), in float64."""
        if self._closest is None:
            from stelaevis.occlusion._closest_kernels import ClosestPoints

            self._closest = ClosestPoints(self.V, self.F, self.face_normals)
        return self._closest.closest(points)

    def crossings(self, axis: int, k1: int, k2: int, S: int, merge_eps: float = 1e-6):
        """Crossings of the S × S columns from lattice node (k1, k2) along ``axis``.

        Column i1 S + i2 passes through the lattice node (k1 + i1, k2 + i2) of the axes
        ((axis + 1) % 3, (axis + 2) % 3) and runs from ``grid.start`` over ``grid.length``
        along ``axis`` (t in [0, 1]), as the ray columns of :func:`brick_occupancy`.
        """
        from stelaevis._core.rays import Crossings
        from stelaevis.occlusion import _column_kernels as ck

        g = self.grid
        o1, o2 = (axis + 1) % 3, (axis + 2) % 3
        b = self._bins.get(axis)
        if b is None:
            b = ck.bin_triangles(self.V, self.F, o1, o2, float(g.g0[o1]), float(g.g0[o2]),
                                 float(g.h), ck.CELL)
            self._bins[axis] = b
        lo, hi, nc1, nc2, cstart, tri = b
        splits, ray, t, faces, sign = ck.brick_crossings(
            self.V, self.F, self.face_normals, axis, o1, o2, float(g.g0[o1]),
            float(g.g0[o2]), float(g.h), float(g.start[axis]), float(g.length[axis]),
            int(k1), int(k2), int(S), lo, hi, nc1, nc2, cstart, tri, ck.CELL, ck.EDGE_EPS,
            float(merge_eps))
        return Crossings(splits, ray, t, faces, sign)


def _column_events(scene, o: np.ndarray, axis: int, grid: _Grid, *, closed: bool, flip: float,
                   nodes: tuple[int, int] | None = None):
    """Occupancy events along columns parallel to ``axis`` starting at ``o`` (n, 3).

    Returns ``(cstart, u, e, w, s0, known)``: the events grouped by column (column c holds
    events ``cstart[c] .. cstart[c + 1]``), for each event its position ``u`` in voxel units
    along the axis (voxel k centred at u = k), ``e`` = +1 where the solid starts and -1 where
    it ends (going along +axis), ``w`` = n_axis² of the crossed face (0 for the virtual
    events); per column the state ``s0`` before every crossing (1 = solid) and whether the
    column's states are known at all (an open mesh says nothing along a column it never crosses).
    """
    n = len(o)
    if isinstance(scene, LatticeColumns):
        cr = scene.crossings(axis, nodes[0], nodes[1], grid.S)
    else:
        from stelaevis._core.rays import crossings

        d = np.zeros((n, 3))
        d[:, axis] = grid.length[axis]
        cr = crossings(scene, o, d, tmax=1.0)
    sig = cr.sign.astype(np.int64) * int(flip)
    keep = sig != 0
    ray = cr.ray_ids[keep]
    u = (o[ray, axis] + cr.t[keep] * grid.length[axis] - grid.g0[axis]) / grid.h
    w = scene.face_normals[cr.faces[keep], axis] ** 2
    sig = sig[keep]
    cnt = np.bincount(ray, minlength=n)
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(cnt, out=start[1:])
    rank = np.arange(len(ray)) - start[ray]
    s0 = np.zeros(n)

    # oriented crossings (§0.6 a): e = -sign at each crossing, plus a midpoint event where two
    # consecutive crossings of the same column have the same orientation (each half of the gap
    # takes the state of its nearer crossing)
    e = -sig.astype(np.float64)
    use_orient = np.ones(n, dtype=bool)
    if closed:
        use_orient = cnt % 2 == 1           # parity holds on even columns: they start outside
        par = np.where(rank % 2 == 0, 1.0, -1.0)
        e = np.where(use_orient[ray], e, par)
    has = cnt > 0
    first = start[:-1][has]
    s0[has] = (sig[first] == 1) & use_orient[has]
    same = (ray[1:] == ray[:-1]) & (sig[1:] == sig[:-1]) & use_orient[ray[1:]]
    j = np.flatnonzero(same)
    col = np.concatenate([ray, ray[j]])
    uu = np.concatenate([u, 0.5 * (u[j] + u[j + 1])])
    ee = np.concatenate([e, sig[j].astype(np.float64)])
    ww = np.concatenate([w, np.zeros(len(j))])
    known = np.ones(n, dtype=bool) if closed else has
    # grouped by column (CSR), for the compiled sweep: the crossings come sorted by column,
    # the midpoint events after them
    order = np.argsort(col, kind="stable")
    cstart = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(col, minlength=n), out=cstart[1:])
    return cstart, uu[order], ee[order], ww[order], s0, known


_CACHE_SIZE = 256  # column sets kept for reuse by neighbouring bricks (~0.1-0.2 MB each)


def _closest_side(scene, grid: _Grid, corner: np.ndarray, unknown: np.ndarray,
                  flip: float, stride: int = 4) -> np.ndarray:
    """Solid fraction, over the whole brick, from the side of the nearest surface point.

    On a lattice of every ``stride``-th voxel, q is solid when (q − c)·n_f < 0 for its closest
    surface point c on face f (the local side test of §0.6 e); only the lattice nodes of cells
    that hold an ``unknown`` voxel are queried, and the 0/1 states are interpolated
    trilinearly. This closes holes (a voxel under a hole sees the rim's faces, which point
    up) and continues an open sheet sideways beyond its outline instead of leaving a void.
    """
    S = grid.S
    n = -(-S // stride)                       # cells per axis
    pad = n * stride - S
    u = np.pad(unknown, ((0, pad),) * 3)
    cells = u.reshape(n, stride, n, stride, n, stride).any(axis=(1, 3, 5))
    need = np.zeros((n + 1,) * 3, dtype=bool)  # the 8 corners of every such cell
    for da in (0, 1):
        for db in (0, 1):
            for dc in (0, 1):
                need[da:da + n, db:db + n, dc:dc + n] |= cells
    ii = np.argwhere(need)
    q = grid.g0 + (corner + ii * stride) * grid.h
    cp = scene.closest(q)
    side = np.einsum("ij,ij->i", q - cp["points"], scene.face_normals[cp["face"]]) * flip
    state = np.zeros(need.shape)
    state[need] = side < 0
    # separable linear interpolation from the lattice to every voxel
    x = np.arange(S) / stride
    i0 = np.floor(x).astype(np.int64)
    M = np.zeros((S, n + 1))
    M[np.arange(S), i0] = 1.0 - (x - i0)
    M[np.arange(S), i0 + 1] += x - i0
    return np.einsum("ia,jb,kc,abc->ijk", M, M, M, state, optimize=True)


@dataclass
class Extension:
    """What the surface extension of an open mesh needs (§0.6 e), built once per call.

    ``fn`` (M, 3) unit face normals (the scene's), ``F`` the faces, ``vn`` (N, 3) unit
    angle-weighted vertex normals and ``opp`` (M, 3) the face across the edge opposite each
    corner (-1 on an open edge), as :func:`stelaevis.occlusion._inside.pseudo_normals` gives
    them (or None, and ``lookup``, a
    :class:`~stelaevis.occlusion._closest_kernels.ClosestPoints`, computes them for the
    vertices and faces asked only: the same numbers); ``border_vertex`` (N,) bool: the
    vertices of the open edges; ``points`` (P, 3): points along the open edges (every
    quarter edge or r/40), ``reach`` (mm): the distance from
    an open edge within which a voxel can matter (r plus the kernel's and the stencil's
    margin); ``flip`` the orientation (-1: faces point inwards).
    """

    fn: np.ndarray
    F: np.ndarray
    V: np.ndarray
    vn: np.ndarray | None
    opp: np.ndarray | None
    border_vertex: np.ndarray
    points: np.ndarray
    reach: float
    flip: float = 1.0
    lookup: object = None       # without vn and opp: who gives them where they are needed

    def vertex_normals(self, vids: np.ndarray) -> np.ndarray:
        """The unit angle-weighted normals of the vertices ``vids``."""
        return self.vn[vids] if self.vn is not None else self.lookup.vertex_normals(vids)

    def opposite(self, f: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The face across the edge opposite corner ``k`` of face ``f`` (-1: none)."""
        return self.opp[f, k] if self.opp is not None else self.lookup.opposite(f, k)


def _open_edge_points(V: np.ndarray, be: np.ndarray, r: float) -> np.ndarray:
    """Points along the open edges ``be`` (E_b, 2), every quarter edge length or r/40."""
    a, b = V[be[:, 0]], V[be[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    ell = float(L.mean()) if len(L) else 0.0
    step = max(ell / 4.0, r / 40.0, 1e-12)
    k = np.maximum(np.ceil(L / step).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(be)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    return np.vstack([a[idx] + t[:, None] * (b - a)[idx], b])


def extension_distance(scene, ext: Extension, q: np.ndarray, tol: float = 1e-4):
    """Signed distance ψ of points ``q`` (n, 3) to the surface continued past its open edges.

    ψ = (q − c)·n̂, c the closest surface point and n̂ the unit pseudo-normal there
    (Bærentzen & Aanæs 2005: the face normal inside a face, the normalised sum of the two
    faces' normals on an edge, the angle-weighted normal at a vertex), negative in the solid:
    the signed distance to the surface where c is an interior point. Where c lies on an open
    edge (one face) or an open vertex, q is past the scanned surface (in the edge's Voronoi
    region) and ψ is its height over the plane of that face (or the vertex's tangent plane):
    the surface continued in the plane of its last face, the extension the sampled methods
    use (:meth:`stelaevis.occlusion._inside.Tracer.side_inside`). Returns ``(psi, beyond)``,
    ``beyond`` (bool) marking the points nearest to an open edge or vertex.
    """
    cp = scene.closest(q)
    c, f = cp["points"], cp["face"]
    tri = ext.V[ext.F[f]]
    # barycentric weights of c on its face
    e0, e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], c - tri[:, 0]
    d00 = np.einsum("ij,ij->i", e0, e0)
    d01 = np.einsum("ij,ij->i", e0, e1)
    d11 = np.einsum("ij,ij->i", e1, e1)
    d20 = np.einsum("ij,ij->i", e2, e0)
    d21 = np.einsum("ij,ij->i", e2, e1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    u = (d11 * d20 - d01 * d21) / den
    v = (d00 * d21 - d01 * d20) / den
    w = np.stack([1.0 - u - v, u, v], axis=1)
    n = ext.fn[f].astype(np.float64, copy=True)
    beyond = np.zeros(len(q), dtype=bool)
    k = np.argmin(w, axis=1)
    on_edge = np.take_along_axis(w, k[:, None], 1)[:, 0] < tol
    g = np.zeros(len(q), dtype=np.int64)
    g[on_edge] = ext.opposite(f[on_edge], k[on_edge])
    inner_edge = on_edge & (g >= 0)
    n[inner_edge] += ext.fn[g[inner_edge]]
    beyond |= on_edge & (g < 0)
    kv = np.argmax(w, axis=1)
    at_vertex = np.take_along_axis(w, kv[:, None], 1)[:, 0] > 1.0 - tol
    vid = ext.F[f, kv]
    n[at_vertex] = ext.vertex_normals(vid[at_vertex])
    beyond[at_vertex] = ext.border_vertex[vid[at_vertex]]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return np.einsum("ij,ij->i", q - c, n) * ext.flip, beyond


def _extension_field(scene, grid: _Grid, corner: np.ndarray, unknown: np.ndarray,
                     ext: Extension, stride: int = 4):
    """ψ and the past-the-edge indicator on a lattice of every ``stride``-th voxel, interpolated.

    The lattice cells queried are those that hold an ``unknown`` voxel (S³ bool) or lie within
    ``ext.reach`` of an open edge; ψ (:func:`extension_distance`) is interpolated trilinearly
    to every voxel of those cells (ψ is linear across a plane, so a plane continued past an
    edge is interpolated exactly). Returns None when no cell is
    queried, else ``(box, psi, beyond, cells)``: ``box`` the slices of the S³ brick that
    hold the queried cells and, over that box, ψ in mm, the indicator of the nearest lattice
    node (bool) and whether the voxel's cell was queried (elsewhere ψ is 0, the indicator
    False).
    """
    S = grid.S
    n = -(-S // stride)                       # cells per axis
    pad = n * stride - S
    u = np.pad(unknown, ((0, pad),) * 3)
    cells = u.reshape(n, stride, n, stride, n, stride).any(axis=(1, 3, 5))
    # cells within reach of an open edge: centre closer than reach + half the cell's diagonal
    half = 0.5 * np.sqrt(3.0) * stride * grid.h
    mid = grid.g0 + (corner + 0.5 * (S - 1)) * grid.h
    P = ext.points
    d2 = np.einsum("ij,ij->i", P - mid, P - mid)
    near = d2 < (ext.reach + 0.5 * np.sqrt(3.0) * (n * stride) * grid.h) ** 2
    if near.any():
        from stelaevis.occlusion._closest_kernels import near_cells

        origin = grid.g0 + (corner + 0.5 * (stride - 1)) * grid.h
        cells |= near_cells(np.ascontiguousarray(P[near]), origin, float(stride * grid.h), n,
                            float(ext.reach + half))
    if not cells.any():
        return None
    # the box of queried cells, and its lattice nodes (the 8 corners of every such cell)
    nz = np.nonzero(cells)
    c0 = np.array([a.min() for a in nz])
    c1 = np.array([a.max() for a in nz]) + 1
    cells = cells[c0[0]:c1[0], c0[1]:c1[1], c0[2]:c1[2]]
    m = c1 - c0
    need = np.zeros(tuple(m + 1), dtype=bool)
    for da in (0, 1):
        for db in (0, 1):
            for dc in (0, 1):
                need[da:da + m[0], db:db + m[1], dc:dc + m[2]] |= cells
    ii = np.argwhere(need)
    q = grid.g0 + (corner + (c0 + ii) * stride) * grid.h
    psi, beyond = extension_distance(scene, ext, q)
    val = np.zeros(need.shape, dtype=np.float32)
    val[need] = psi
    flag = np.zeros(need.shape, dtype=bool)
    flag[need] = beyond
    v0 = c0 * stride
    v1 = np.minimum(c1 * stride, S)
    near = []
    psi_v = val
    for a in range(3):     # separable linear interpolation, one axis at a time
        k = np.arange(v1[a] - v0[a])
        i0 = k // stride
        f = ((k - i0 * stride) / stride).astype(np.float32)
        shape = [1, 1, 1]
        shape[a] = len(k)
        f = f.reshape(shape)
        lo = np.take(psi_v, i0, axis=a)
        psi_v = lo + f * (np.take(psi_v, i0 + 1, axis=a) - lo)
        near.append((k + stride // 2) // stride)
    # the indicator of the nearest lattice node (the Voronoi boundary of an open edge is where
    # the columns and the extension agree, so its exact place matters little)
    beyond_v = flag[np.ix_(*near)]
    inside = np.repeat(np.repeat(np.repeat(cells, stride, 0), stride, 1), stride, 2)
    box = tuple(slice(int(v0[a]), int(v1[a])) for a in range(3))
    return box, psi_v, beyond_v, inside[:v1[0] - v0[0], :v1[1] - v0[1], :v1[2] - v0[2]]


def brick_occupancy(scene, grid: _Grid, corner: np.ndarray, *, closed: bool,
                    flip: float = 1.0, cache: dict | None = None,
                    fill_unknown: bool = True, extension: Extension | None = None,
                    stride: int = 4) -> np.ndarray:
    """Fractional occupancy of the S³ voxels from integer voxel index ``corner`` (3,).

    Three sweeps, one per axis, each exact along its own columns. In voxels that the surface
    crosses, the sweeps are blended with the weights n_axis² of the crossed faces, so each
    surface piece is measured by the columns most nearly normal to it (a wall parallel to one
    axis is resolved by the other two). Elsewhere the sweeps agree (each sees the state of the
    voxel centre) and the z sweep is used, or for an open mesh the first sweep whose column
    crosses the mesh at all. A voxel that no sweep knows (open mesh: a column through a hole,
    or beside the mesh, in all three directions) takes the side of its nearest surface point
    (:func:`_closest_side`), or is free with ``fill_unknown=False``.

    With ``extension`` (an open mesh, :class:`Extension`), the columns decide only what they
    can know: a voxel whose z column crosses no surface, or whose nearest surface point lies
    on an open edge (past the scanned surface: under a hole, beside the outline, below a cut
    side), takes its occupancy from the surface continued past the open edges instead,
    clip(½ − ψ/h, 0, 1) with ψ the signed distance of :func:`extension_distance`
    (interpolated from a lattice of every ``stride``-th voxel). A column through such a place
    crosses no surface there, so its state would come from crossings elsewhere: through a hole
    in a rough front, a column that grazes the front takes the state of whatever bump it met
    last (rows of solid over the hole), and one missed crossing of a grazing column leaves
    the rest of the column solid.

    ``cache`` (a dict) keeps the column events of the last bricks: bricks that share a row of
    columns along an axis reuse them.
    """
    from stelaevis.occlusion import _exact_kernels as ek

    S = grid.S
    ii = np.arange(S)
    work = _scratch(cache, S)
    out = np.empty((S, S, S), dtype=np.float32)
    num, den = work["num"], work["den"]
    occs, knowns, touched = [None, None, None], [None, None, None], []
    extended = not closed and fill_unknown and extension is not None
    for a in (2, 0, 1):
        o1, o2 = (a + 1) % 3, (a + 2) % 3
        key = (a, int(corner[o1]), int(corner[o2]))
        ev = None if cache is None else cache.get(key)
        if ev is None:
            A, Bm = np.meshgrid(grid.g0[o1] + (corner[o1] + ii) * grid.h,
                                grid.g0[o2] + (corner[o2] + ii) * grid.h, indexing="ij")
            o = np.empty((S * S, 3))
            o[:, o1] = A.ravel()
            o[:, o2] = Bm.ravel()
            o[:, a] = grid.start[a]
            ev = _column_events(scene, o, a, grid, closed=closed, flip=flip,
                                nodes=(int(corner[o1]), int(corner[o2])))
            if cache is not None:
                if len(cache) >= _CACHE_SIZE:
                    cache.pop(next(k for k in cache if k != "scratch"))
                cache[key] = ev
        cstart, u, e, w, s0, known = ev
        # the sweep's voxel (i1, i2, k) along (o1, o2, a) is voxel [x, y, z] of the brick
        st = (S * S, S, 1)
        tj = np.empty(len(u), dtype=np.int64)
        args = (cstart, u, e, w, s0, known, int(corner[a]), S, st[o1], st[o2], st[a])
        if a == 2 or (not closed and not extended and not knowns[2].all()):
            occ = out if a == 2 else work.setdefault(f"occ{a}", np.empty((S, S, S), np.float32))
            ek.sweep(*args, occ, num.reshape(-1), den.reshape(-1), tj)
            occs[a] = occ
        else:   # every z column knows its states: only the crossed voxels of this sweep
            ek.sweep_crossed(*args, num.reshape(-1), den.reshape(-1), tj)
        knowns[a] = known.reshape(S, S)
        touched.append(tj)

    field = None
    if extended:
        unknown = np.broadcast_to(~knowns[2][:, :, None], (S, S, S))
        field = _extension_field(scene, grid, corner, unknown, extension, stride)
        if field is not None:
            box, psi, ind, queried = field
            ramp = np.clip(0.5 - psi / np.float32(grid.h), 0.0, 1.0)
            sub = out[box]
            unk = unknown[box]
            sub[unk] = ramp[unk]
            beyond = queried & ind
    elif not closed and not knowns[2].all():
        # z columns that never cross the mesh: take the x or the y sweep there
        cx, cy = np.nonzero(~knowns[2])
        kx = knowns[0][cy]                                  # (m, S): known per (y, z)
        ky = knowns[1][:, cx].T                             # (m, S): known per (z, x)
        zz = np.arange(S)[None, :]
        vx = occs[0][cy[:, None], zz, cx[:, None]]          # (m, S); x sweep axes (y, z, x)
        vy = occs[1][zz, cx[:, None], cy[:, None]]          # y sweep axes (z, x, y)
        out[cx, cy] = np.where(kx, vx, np.where(ky, vy, 0.0))
        lost = ~(kx | ky)
        if fill_unknown and lost.any():
            unknown = np.zeros((S, S, S), dtype=bool)
            unknown[cx, cy] = lost
            side = _closest_side(scene, grid, corner, unknown, flip)
            out[unknown] = side[unknown]

    # voxels the surface crosses: the sweeps blended with the weights n_axis²
    ek.blend(out, num.reshape(-1), den.reshape(-1), np.concatenate(touched))
    if field is not None:      # past the open edges: the continued surface, also at the rims
        sub = out[box]
        sub[beyond] = ramp[beyond]
    return out


def _extension(V, F, scene, be, r, h, rk, flip, pseudo) -> Extension:
    """The :class:`Extension` of an open mesh with open edges ``be``."""
    fn = np.asarray(scene.face_normals, dtype=np.float64)
    lookup = getattr(scene, "_closest", None)
    if pseudo is None and lookup is None:
        from stelaevis.occlusion._inside import pseudo_normals

        pseudo = pseudo_normals(V, F, fn)
    if pseudo is None:      # the compiled closest points give them where they are needed
        vn = opp = None
    else:
        vn, opp = pseudo
        vn = np.asarray(vn)
        lookup = None
    bv = np.zeros(len(V), dtype=bool)
    bv[be.ravel()] = True
    points = _open_edge_points(V, be, r)
    # a voxel matters to a vertex within the kernel's reach (rk + ½ voxels) plus the tricubic
    # stencil (2 voxels); past an open edge its nearest surface point is on that edge, and no
    # farther from it than the vertex is
    return Extension(fn=fn, F=F, V=V, vn=vn, opp=opp, border_vertex=bv, points=points,
                     reach=(rk + 2.5) * h, flip=flip, lookup=lookup)


def _start_one_offs(cp):
    """Start what an open mesh's first exact VO builds once, on a worker thread.

    The tree of the compiled closest points ``cp`` and the corners at each vertex (for the
    pseudo-normals where they are needed), both compiled and GIL-free, so they are built
    beside the caller's set-up and first bricks. Returns the executor (None when both are
    built already; the caller shuts it down).
    """
    if cp.built and cp._corners is not None:
        return None
    from concurrent.futures import ThreadPoolExecutor

    worker = ThreadPoolExecutor(1, thread_name_prefix="stelaevis-exact")
    worker.submit(cp.build)
    worker.submit(cp.corners)
    return worker


def _scratch(cache: dict | None, S: int) -> dict:
    """Work arrays of one brick size, kept in ``cache``.

    The blend's sums; the x and y sweeps' occupancy, when they are needed whole, is added by
    the caller.
    """
    work = None if cache is None else cache.get("scratch")
    if work is None or work["S"] != S:
        work = {"S": S, "num": np.zeros((S, S, S)), "den": np.zeros((S, S, S))}
        if cache is not None:
            cache["scratch"] = work
    return work


def load_kernels() -> None:
    """Load the compiled kernels (from numba's cache) now, on tiny inputs.

    A first call pays this anyway; :func:`stelaevis.ambient_occlusion` does it while its
    worker thread builds the ray scene. Not the closest-point kernels of an open mesh
    (:mod:`stelaevis.occlusion._closest_kernels`): a closed mesh never needs them, and an open
    one loads its tree's on the worker thread that builds the tree (:func:`_start_one_offs`).
    """
    from stelaevis.occlusion import _exact_kernels as ek

    S = 2
    one = np.zeros(S * S + 1, dtype=np.int64)
    e = np.zeros(0)
    known = np.ones(S * S, dtype=bool)
    occ = np.zeros((S, S, S), dtype=np.float32)
    acc = np.zeros(S ** 3)
    t = np.zeros(0, dtype=np.int64)
    ek.sweep(one, e, e, e, np.zeros(S * S), known, 0, S, S * S, S, 1, occ, acc, acc.copy(), t)
    ek.sweep_crossed(one, e, e, e, np.zeros(S * S), known, 0, S, S * S, S, 1, acc, acc.copy(),
                     t)
    ek.blend(occ, acc, acc.copy(), t)
    A = np.zeros((4, 4, 4), dtype=np.float32)
    ek.tricubic(A, np.ones((1, 3)), np.zeros(1))
    ek.tricubic_serial(A, np.ones((1, 3)), np.zeros(1))
    if COMPILED_COLUMNS:
        from stelaevis.occlusion import _column_kernels as ck

        V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        Ft = np.array([[0, 1, 2]])
        b = ck.bin_triangles(V, Ft, 0, 1, 0.0, 0.0, 1.0, ck.CELL)
        ck.brick_crossings(V, Ft, np.array([[0.0, 0.0, 1.0]]), 2, 0, 1, 0.0, 0.0, 1.0, -1.0,
                           2.0, 0, 0, 2, *b, ck.CELL, ck.EDGE_EPS, 1e-6)


def _tiling(ivox: np.ndarray, rk: int, tile: int | None) -> tuple[int, np.ndarray]:
    """The FFT length S and the brick alignment (a voxel shift per axis) for these vertices.

    ``ivox``: the vertices' floor voxel indices. For each candidate length (``tile``, or each
    of :data:`TILES` whose core B = S − 3 − 2 rk holds at least 8 voxels) the shift per axis is
    the one that spreads the vertices' voxel rows over the fewest slabs of B (so an object
    thinner than B takes one layer of bricks, not two); the candidate kept is the one with
    the least estimated work, bricks × (S³ log S + 64³ · 6): the volume work, counted on a
    4-voxel lattice, plus a fixed cost per brick (its column casts and kernel launches, taken
    as the FFT work of a 64³ brick). Returns ``(S, shift)``; the bricks themselves are exact (the
    caller's).
    """
    cands = [int(tile)] if tile is not None else [t for t in TILES if t - 3 - 2 * rk >= 8]
    if not cands:                               # r/h beyond what TILES allow: the smallest
        cands = [2 * rk + 11]
    lo = ivox.min(axis=0)
    rows = []                                   # the occupied voxel rows along each axis
    for a in range(3):
        occ = np.zeros(int(ivox[:, a].max() - lo[a]) + 1, dtype=bool)
        occ[ivox[:, a] - lo[a]] = True
        rows.append(np.flatnonzero(occ) + lo[a])
    coarse = None
    if len(cands) > 1:                          # the occupied 4-voxel cells
        c = (ivox - lo) // 4
        dims = c.max(axis=0) + 1
        key = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
        if np.prod(dims.astype(float)) <= 64e6:
            cells = np.zeros(int(np.prod(dims)), dtype=bool)
            cells[key] = True
            k = np.flatnonzero(cells)
        else:
            k = np.unique(key)
        coarse = np.stack([k // (dims[1] * dims[2]), (k // dims[2]) % dims[1], k % dims[2]],
                          axis=1) * 4 + lo + 2
    best = None
    for S in cands:
        B = S - 3 - 2 * rk
        shift = np.zeros(3, dtype=np.int64)
        for a in range(3):
            u = rows[a]
            if len(u) < 2:
                continue
            off = np.arange(B)[:, None]
            slab = (u[None, :] + off) // B                      # (B, rows)
            slabs = 1 + np.count_nonzero(np.diff(slab, axis=1), axis=1)
            shift[a] = int(np.argmin(slabs))
        if coarse is None:
            return S, shift
        bk = (coarse + shift) // B
        bk -= bk.min(axis=0)
        bd = bk.max(axis=0) + 1
        nb = len(np.unique((bk[:, 0] * bd[1] + bk[:, 1]) * bd[2] + bk[:, 2]))
        cost = nb * (float(S) ** 3 * np.log2(S) + 64.0 ** 3 * 6.0)
        if best is None or cost < best[0]:
            best = (cost, S, shift)
    return best[1], best[2]


def _near_open_edge(V: np.ndarray, edges: np.ndarray, counts: np.ndarray,
                    r: float) -> np.ndarray:
    """Vertices within ``r`` of an open edge.

    Vertices within ``r`` of an open edge (edges used by one face), as
    :func:`stelaevis._core.meshutil.distance_to_boundary` ``< r`` but with a bounded search.
    """
    from scipy.spatial import cKDTree

    be = edges[counts == 1]
    a, b = V[be[:, 0]], V[be[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    # sample the open edges every quarter edge length, or r/40 if coarser (flag accurate to r/80)
    ell = float(np.linalg.norm(V[be[:, 0]] - V[be[:, 1]], axis=1).mean())
    step = max(ell / 4.0, r / 40.0, 1e-12)
    k = np.maximum(np.ceil(L / step).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(be)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    pts = np.vstack([a[idx] + t[:, None] * (b - a)[idx], b])
    d, _ = cKDTree(pts).query(V, workers=-1, distance_upper_bound=r)
    return d < r


def _tricubic(A: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Local tricubic Lagrange interpolation of ``A`` at ``u`` (n, 3), in voxel units.

    Each point needs floor(u) - 1 .. floor(u) + 2 on every axis inside ``A``. Exact for cubic
    polynomials, O(h⁴): trilinear interpolation would miss the curvature of V_in(P) across the
    surface (≈ 0.8 % of VO at the bottom of a dimple at h = r/10).
    """
    i0 = np.floor(u).astype(np.int64)
    t = u - i0
    tm, t1, t2 = t + 1.0, t - 1.0, t - 2.0
    w = np.stack([-t * t1 * t2 / 6.0, tm * t1 * t2 / 2.0, -tm * t * t2 / 2.0, tm * t * t1 / 6.0])
    n1, n2 = A.shape[1], A.shape[2]
    flat = A.ravel()
    base = (i0[:, 0] - 1) * (n1 * n2) + (i0[:, 1] - 1) * n2 + (i0[:, 2] - 1)
    out = np.zeros(len(u))
    for a in range(4):
        for b in range(4):
            wab = w[a, :, 0] * w[b, :, 1]
            row = base + a * n1 * n2 + b * n2
            acc = np.zeros(len(u))
            for c in range(4):
                acc += w[c, :, 2] * flat[row + c]
            out += wab * acc
    return out


def exact_volumetric_obscurance(
    V: np.ndarray,
    F: np.ndarray,
    radius: float,
    *,
    voxel: float | None = None,
    normals: np.ndarray | None = None,
    open_mesh: bool | None = None,
    close_holes: bool = True,
    tile: int | None = None,
    progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
    scene: RayScene | None = None,
    pseudo: tuple[np.ndarray, np.ndarray] | None = None,
    context: MeshContext | None = None,
) -> dict[str, np.ndarray | float]:
    """Exact volumetric obscurance per vertex: free over solid volume of the ball B(P, r).

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, consistently oriented with outward normals (needed for open meshes; for closed
        meshes a globally inverted orientation is detected from the signed volume).
    radius : float
        Ball radius r, mm.
    voxel : float, optional
        Voxel size h in mm; default r/10 (plane and dimple within 0.5 % / 1 % of the analytic
        values). The cost grows as (r/h)³ per unit of surface area.
    normals : (N, 3) float array, optional
        Outward vertex normals. For an open mesh they fix the global orientation: if the faces
        disagree with them on the majority of vertices, the face orientation is taken as inverted.
    open_mesh : bool, optional
        Force the open-mesh (oriented crossings) or closed-mesh (parity) occupancy. Default:
        open iff the mesh has boundary edges.
    close_holes : bool
        Open meshes: voxels past the open edges (nearest surface point on an open edge: under
        a hole, beside the outline, below a cut side) or in a z column that crosses nothing
        take the occupancy of the surface continued in the plane of its nearest face, which
        closes holes and continues the sheet beyond its outline. False: the columns decide
        what they can and the rest is free (a hole then acts as a well).
    tile : int, optional
        FFT length of one padded brick per axis (memory ≈ 75·tile³ bytes per brick); must leave a
        core of at least 8 voxels: ``tile >= 2 ceil(r/h + 1/2) + 11``. Default: the length of
        :data:`TILES` that needs the least volume work for this mesh (the bricks are also
        aligned on the mesh, so that, e.g., a 60 mm slab fits in one layer of bricks). The
        values do not depend on the tiling beyond float32 rounding of the FFT (and, for open
        meshes, the lattice of the hole closing, which starts at each brick's corner).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    scene : stelaevis._core.rays.RayScene, optional
        An Embree scene already built on (V, F) (a mesh context's ``ray_scene``: shared with
        the ray methods, built once per mesh); default: none (with
        :data:`COMPILED_COLUMNS`, the column crossings are rasterised on the lattice,
        :class:`LatticeColumns`: no BVH; on an open mesh, with :data:`COMPILED_CLOSEST`
        too, the extension's closest points come from
        :class:`~stelaevis.occlusion._closest_kernels.ClosestPoints`), else the context's or
        one built here.
    pseudo : (vertex normals, opposite faces), optional
        Open meshes: the angle-weighted vertex normals and the face across each edge of
        :func:`stelaevis.occlusion._inside.pseudo_normals`; default: with the compiled
        closest points (:data:`COMPILED_CLOSEST`) the same numbers computed where they are
        needed only, else computed here when the mesh has open edges.
    context : stelaevis._core.context.MeshContext, optional
        The mesh context of (V, F): its ray scene, closedness, signed volume, vertex normals
        and open-border flags (``open_border``: the context's, as :func:`ambient_occlusion`
        records them) are used instead of computing them again; the compiled closest
        points (their tree) are kept in it.

    Returns
    -------
    dict
        ``vo`` (N,) float64: (V_ball − V_in)/V_in (plane 1, concave < 1, convex > 1; inf where the
        ball holds no solid); ``solid_fraction`` (N,) V_in/V_ball in [0, 1];
        ``voxel``: h used (mm); ``open_border`` (N,) bool: within r of an open edge (always
        False for a closed mesh); ``open_mesh`` (bool), ``bricks`` (int) and ``tile`` (int).

    Raises
    ------
    InvalidParameterError
        If r or h is not positive, or the tile is too small for r/h.
    InvalidMeshError
        If the arrays are not a triangle mesh.

    Notes
    -----
    With O the occupancy (1 in the solid), K the ball of radius r and ⊛ the convolution,
    V_in = (O ⊛ K)(P). O is exact along each column (crossing positions) and sampled at column
    centres across; K holds the fraction of each voxel inside the ball; V_ball = ΣK·h³. The ratio
    is what line-sampled VO estimates (Σ L_out / Σ L_in with area-uniform segments), taken to
    infinitely many segments.

    Memory: per brick ≈ 50–75·tile³ bytes (the three sweeps, the blend, FFT buffers, the kernel's
    FFT): 43 MB (closed) / 63 MB (open, with hole closing) at tile 96, measured (the default
    chooses tiles up to 128: ≈ 100–160 MB by the same rate, not measured); plus ~110 bytes per
    vertex and the ray-tracing structure. It does not grow with the object's volume.

    References
    ----------
    Loos, B. J., Sloan, P.-P. (2010). Volumetric obscurance. I3D '10.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.linspace(-20, 20, 41)
    >>> X, Y = np.meshgrid(g, g)
    >>> V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    >>> i = np.arange(40)[:, None] * 41 + np.arange(40)[None, :]
    >>> F = np.r_[np.c_[i.ravel(), i.ravel() + 1, i.ravel() + 42],
    ...           np.c_[i.ravel(), i.ravel() + 42, i.ravel() + 41]]
    >>> out = exact_volumetric_obscurance(V, F, 5.0)
    >>> round(float(out["vo"][20 * 41 + 20]), 2)
    1.0
    """
    from stelaevis._core.meshutil import signed_volume, unique_edges

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise InvalidMeshError("exact VO needs vertices (N, 3) and triangles (M, 3): "
                               "call mesh.triangulate() first")
    if not np.isfinite(V).all():
        raise InvalidMeshError("mesh has NaN or infinite coordinates: clean the file first")
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise InvalidParameterError(f"radius must be a positive length in mm, got {radius!r}")
    h = r / 10.0 if voxel is None else float(voxel)
    if not np.isfinite(h) or h <= 0:
        raise InvalidParameterError(f"voxel must be a positive length in mm, got {voxel!r}")
    R = r / h
    if R < 2:
        raise InvalidParameterError(
            f"voxel {h:g} mm is too coarse for radius {r:g} mm: use voxel <= radius / 2 "
            "(radius / 10 is the default)")
    rk = int(np.ceil(R + 0.5))
    if tile is not None and int(tile) - 3 - 2 * rk < 8:
        raise InvalidParameterError(
            f"tile {tile} is too small for radius/voxel = {R:g}: use tile >= {2 * rk + 11}")

    if context is not None:
        has_border = not context.is_closed
        edges = ecount = None
    else:
        edges, ecount = unique_edges(F)
        has_border = bool((ecount == 1).any())
    is_open = has_border if open_mesh is None else bool(open_mesh)

    flip = 1.0
    if not is_open:
        vol = context.signed_volume if context is not None else signed_volume(V, F)
        if vol < 0:
            flip = -1.0
    elif normals is not None:
        from stelaevis._core.meshutil import vertex_normals

        nv = np.asarray(normals, dtype=np.float64)
        if nv.shape != V.shape:
            raise InvalidParameterError(f"normals must have shape {V.shape}, got {nv.shape}")
        vn = context.vertex_normals if context is not None else vertex_normals(V, F)
        agree = np.einsum("ij,ij->i", vn, nv)
        if np.sum(agree < 0) > np.sum(agree > 0):
            flip = -1.0

    # an open mesh without a ray scene: the lattice crossings and the compiled closest points
    # (kept in the mesh context, whatever the radius), their tree and vertex corners built on
    # a worker thread from here on (GIL-free) while the caller goes on
    cp = worker = None
    if scene is None and is_open and COMPILED_COLUMNS and COMPILED_CLOSEST:
        from stelaevis.occlusion._closest_kernels import ClosestPoints

        cp = (context.cached("closest_points", lambda: ClosestPoints(V, F))
              if context is not None else ClosestPoints(V, F))
        if has_border and close_holes:
            worker = _start_one_offs(cp)
    try:
        return _exact_vo(V, F, r, h, R, rk, tile, context, is_open, has_border, edges, ecount,
                         flip, scene, cp, pseudo, close_holes, progress_bar, progress)
    finally:
        if worker is not None:
            worker.shutdown(wait=True)


def _exact_vo(V, F, r, h, R, rk, tile, context, is_open, has_border, edges, ecount, flip,
              scene, cp, pseudo, close_holes, progress_bar, progress):
    """:func:`exact_volumetric_obscurance` once its arguments are checked."""
    from scipy import fft

    lo = V.min(axis=0)
    hi = V.max(axis=0)
    g0 = lo - (rk + 2) * h + _JITTER * h
    uvw = (V - g0) / h
    ivox = np.floor(uvw).astype(np.int64)
    S, shift = _tiling(ivox, rk, tile)
    B = S - 3 - 2 * rk
    margin = (rk + 4) * h
    grid = _Grid(g0=g0, h=h, rk=rk, B=B, S=S, start=lo - margin, length=hi - lo + 2 * margin)

    # bricks that hold vertices: brick b holds the vertices whose floor voxel index i has
    # i + shift in b·B .. b·B + B - 1 and outputs voxels b·B - shift - 1 .. b·B - shift + B + 1
    # (the tricubic stencil)
    bidx = (ivox + shift) // B
    del ivox
    bmin = bidx.min(axis=0)
    nb = bidx.max(axis=0) - bmin + 1
    key = ((bidx[:, 0] - bmin[0]) * nb[1] + (bidx[:, 1] - bmin[1])) * nb[2] + (bidx[:, 2] - bmin[2])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    bstart = np.r_[0, np.flatnonzero(ks[1:] != ks[:-1]) + 1, len(ks)]
    bricks = bidx[order[bstart[:-1]]]
    del bidx, key, ks

    from stelaevis.occlusion import _exact_kernels as ek

    K = ball_kernel(R, rk)
    ksum = float(K.sum())
    Kp = np.zeros((S, S, S), dtype=np.float32)
    Kp[: 2 * rk + 1, : 2 * rk + 1, : 2 * rk + 1] = K
    Kf = fft.rfftn(Kp, workers=-1)
    del Kp

    if scene is None:
        if not is_open and COMPILED_COLUMNS:
            scene = LatticeColumns(V, F, grid)      # no BVH: a closed mesh needs no tracer
        elif cp is not None:
            scene = LatticeColumns(V, F, grid, closest=cp)   # an open mesh, no BVH either
        else:
            from stelaevis._core.rays import RayScene  # noqa: F811 (the run-time import)

            scene = context.ray_scene if context is not None else RayScene(V, F)
    ext = None
    if is_open and has_border and close_holes:
        be = context.boundary_edges if context is not None else edges[ecount == 1]
        ext = _extension(V, F, scene, be, r, h, rk, flip, pseudo)
    cache: dict = {}
    C = np.empty(len(V))
    with Progress(len(bricks), "exact VO", progress_bar=progress_bar, progress=progress) as prog:
        for b in range(len(bricks)):
            first = bricks[b] * B - shift        # the brick's first core voxel
            corner = first - 1 - rk
            occ = brick_occupancy(scene, grid, corner, closed=not is_open, flip=flip,
                                  cache=cache, fill_unknown=close_holes, extension=ext)
            conv = fft.irfftn(fft.rfftn(occ, workers=-1, overwrite_x=True) * Kf,
                              s=(S, S, S), workers=-1, overwrite_x=True)
            # conv[i] is the ball around the brick's voxel i - rk (global corner + i - rk),
            # wrap-free from i = 2 rk on
            vid = order[bstart[b]:bstart[b + 1]]
            cv = np.empty(len(vid))
            interp = ek.tricubic if len(vid) > 50_000 else ek.tricubic_serial
            interp(conv, uvw[vid] - (corner - rk), cv)
            C[vid] = cv
            prog.advance(1)

    C = np.clip(C, 0.0, ksum)
    with np.errstate(divide="ignore", invalid="ignore"):
        vo = np.where(C > 0, (ksum - C) / C, np.inf)
    if is_open and has_border:
        border = (context.open_border(r).astype(bool) if context is not None
                  else _near_open_edge(V, edges, ecount, r))
    else:
        border = np.zeros(len(V), dtype=bool)
    return {
        "vo": vo,
        "solid_fraction": C / ksum,
        "voxel": h,
        "open_border": border,
        "open_mesh": is_open,
        "bricks": int(len(bricks)),
        "tile": S,
    }
