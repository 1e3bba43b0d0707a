"""Metric-radius neighbourhoods and best-fit regression planes (BFRP) for millions of vertices.

ALGORITHMS.md §0.3. :func:`best_fit_planes` runs on compiled kernels
(:mod:`stelaevis._core._plane_kernels`, numba, imported on the first call only);
``_best_fit_planes_numpy`` is the numpy/scipy implementation they replaced, kept as the
reference of the tests and of ``bench/planes.py``.

The plane at P is the total-least-squares plane of the surface within Euclidean distance r
of P. For speed and bounded memory the surface is first aggregated into
small cells (voxel size ``cell``, default r/6): each cell keeps its point count (or area), first
and second moments and mean normal, so one ball query touches ~100 cells instead of thousands of
vertices; the moments are exact sums, so the only approximation is the ball's edge, blurred by
one cell. Cells are split by normal direction, and cells whose mean normal faces away from P's
normal are left out: that keeps the opposite face of a thin object out of the plane (pitfall i).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress, chunked

if TYPE_CHECKING:      # scipy is imported where it is used: not by every first call
    from scipy import sparse


@dataclass
class Planes:
    """Per-vertex best-fit planes.

    Unit normals (oriented like the vertex normals), tangent frame ``t1``, ``t2`` (right-handed with
    ``normal``), centroids ``center``, ``planarity`` λ0 / (λ0 + λ1 + λ2) and the support weight
    (number of vertices or area in the ball).
    """

    normal: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    center: np.ndarray
    planarity: np.ndarray
    support: np.ndarray
    degenerate: np.ndarray


def _aggregate(V, N, w, cell):
    """Sum moments per (voxel, dominant-normal-direction) cell."""
    # grid lines at multiples of ``cell`` from the (rounded) origin, not from V.min: the cells,
    # hence the planes, of a vertex then do not depend on how far the rest of the mesh extends
    # (an open scan and its closed version give the same planes away from the borders)
    key_v = np.floor(V / cell).astype(np.int64)
    key_v -= key_v.min(axis=0)
    ax = np.argmax(np.abs(N), axis=1)
    sgn = (N[np.arange(len(N)), ax] > 0).astype(np.int64)
    bucket = ax * 2 + sgn  # 6 normal buckets
    dims = key_v.max(axis=0) + 1
    key = ((key_v[:, 0] * dims[1] + key_v[:, 1]) * dims[2] + key_v[:, 2]) * 6 + bucket
    uniq, inv = np.unique(key, return_inverse=True)
    nc = len(uniq)
    W = np.bincount(inv, weights=w, minlength=nc)
    S1 = np.stack([np.bincount(inv, weights=w * V[:, k], minlength=nc) for k in range(3)], 1)
    pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    S2 = np.stack([np.bincount(inv, weights=w * V[:, a] * V[:, b], minlength=nc)
                   for a, b in pairs], 1)
    SN = np.stack([np.bincount(inv, weights=w * N[:, k], minlength=nc) for k in range(3)], 1)
    C = S1 / np.maximum(W, 1e-300)[:, None]
    return inv, W, S1, S2, SN, C


def _planes_at(Qc, QN, tree, SNu, W, S1, S2, cnt, radius, chunk, prog):
    nq = len(Qc)
    normal = np.empty((nq, 3))
    center = np.empty((nq, 3))
    planarity = np.empty(nq)
    support = np.empty(nq)
    from scipy import sparse
    from scipy.spatial import cKDTree

    for s in chunked(nq, chunk, prog):
        M = cKDTree(Qc[s]).sparse_distance_matrix(tree, radius, output_type="coo_matrix")
        rows, cols = M.row, M.col
        # sparse_distance_matrix drops exact zeros: add each point's own nearest cell
        d0, i0 = tree.query(Qc[s], k=1)
        zero = d0 == 0
        if zero.any():
            rows = np.concatenate([rows, np.flatnonzero(zero)])
            cols = np.concatenate([cols, i0[zero]])
        facing = np.einsum("ij,ij->i", QN[s][rows], SNu[cols]) > 0
        rows, cols = rows[facing], cols[facing]
        A = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(s.stop - s.start, len(W)))
        A.data[:] = 1.0
        Wd = np.maximum(A @ W, 1e-300)
        m = (A @ S1) / Wd[:, None]
        S2q = A @ S2
        cov = np.empty((len(Wd), 3, 3))
        k = 0
        for a in range(3):
            for b in range(a, 3):
                cov[:, a, b] = S2q[:, k] / Wd - m[:, a] * m[:, b]
                cov[:, b, a] = cov[:, a, b]
                k += 1
        evals, evecs = np.linalg.eigh(cov)
        n = evecs[:, :, 0]
        n[np.einsum("ij,ij->i", n, QN[s]) < 0] *= -1
        normal[s] = n
        center[s] = m
        planarity[s] = np.clip(evals[:, 0] / np.maximum(evals.sum(axis=1), 1e-300), 0, 1)
        support[s] = A @ cnt
    return normal, center, planarity, support


@dataclass
class _Grid:
    """Cells (voxel of ``size`` mm, normal bucket) sorted by (coarse voxel, voxel, bucket).

    The cell of each vertex (``inv``), and the hash table ``tab`` of the coarse voxels of ``m``³
    voxels (keys ``gkey``; group g holds the cells ``gstart[g]:gstart[g+1]``).
    """

    size: float
    m: int
    kmin: np.ndarray
    dims: np.ndarray
    inv: np.ndarray
    n: int
    gkey: np.ndarray
    gstart: np.ndarray
    tab: np.ndarray


def _grid_dims(origin, size, m, lo, hi):
    """The voxel grid's first index, its size and its size in blocks of ``m`` per axis."""
    # floor((x - o) / size) is monotone in x: the extreme voxels are those of the extreme x
    kmin = np.floor((lo - origin) / size).astype(np.int64)
    dims = np.floor((hi - origin) / size).astype(np.int64) - kmin + 1
    dims_c = (dims + m - 1) // m
    if int(np.prod(dims_c.astype(object))) * m ** 3 * 6 >= 2 ** 62:
        raise InvalidParameterError(
            f"best-fit planes: the mesh spans {dims.tolist()} cells of {size:g} mm, too many "
            "for a 64-bit cell key: use a larger radius (or cell) for a mesh this large")
    return kmin, dims, dims_c


def _grid(pk, V, origin, N, size, m, lo, hi):
    kmin, dims, dims_c = _grid_dims(origin, size, m, lo, hi)
    key = pk.cell_keys(V, origin, N, size, kmin, dims_c, m)
    ids, ukeys, _ = pk.first_ids(key)
    order = np.argsort(ukeys)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    gkey = ukeys[order] // (m ** 3 * 6)
    first = np.flatnonzero(np.r_[True, gkey[1:] != gkey[:-1]])
    gstart = np.r_[first, len(gkey)].astype(np.int64)
    return _Grid(size, m, kmin, dims, pk.remap(ids, rank), len(order), gkey[first], gstart,
                 pk.build_table(gkey[first]))


def _blend_sparse(pk, rows, Q, origin, QN, Cs, k, radius, cells, cell, normal, center,
                  planarity, support):
    """Blend the rows the grid left unresolved (sparse parts) from their exact k nearest cells."""
    if not len(rows):
        return
    from scipy.spatial import cKDTree

    d, idx = cKDTree(Cs).query(Q[rows] - origin, k=k, workers=-1)
    pk.blend_rows(rows, Q, origin, QN,
                  np.ascontiguousarray(idx.reshape(len(rows), k), dtype=np.int64),
                  np.ascontiguousarray(d.reshape(len(rows), k)), radius, *cells,
                  1e-3 * cell, normal, center, planarity, support)


def best_fit_planes(
    V: np.ndarray,
    radius: float,
    normals: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    cell: float | None = None,
    exact: bool = False,
    query_points: np.ndarray | None = None,
    query_normals: np.ndarray | None = None,
    chunk: int = 100_000,
    min_support: int = 5,
    progress_bar: bool = False,
    progress=None,
    center: np.ndarray | None = None,
) -> Planes:
    """Best-fit regression plane within ``radius`` (mm) of each vertex (or of ``query_points``).

    The surface is aggregated into cells (voxels of ``cell`` mm split by dominant normal
    direction; exact moment sums); the plane of a point is the total-least-squares plane of the
    cells whose centroid lies within ``radius`` of it and whose mean normal faces its normal
    (ALGORITHMS.md §0.3, pitfall i). Compiled kernels (:mod:`stelaevis._core._plane_kernels`:
    numba, parallel over points; the first call after an install compiles them, once, and they
    are cached on disk). The results do not depend on the thread count or the vertex order
    (beyond rounding) and equal those of the numpy implementation they replaced
    (``_best_fit_planes_numpy``) to rounding: normals within 1e-9 rad (5e-13 rad measured on
    1 M vertices; docs/benchmarks.md). Two intended differences, both in the default blend:
    only sites within ``radius`` of the point are blended (the numpy code also took sites from
    far away when a vertex stood alone, e.g. a speck 90 mm off the surface: it is now
    ``degenerate``), and a tie between the 4th and 5th nearest site, or a site normal exactly
    perpendicular to the point's normal (exact lattices only), may be decided the other way.

    Parameters
    ----------
    V : (N, 3) array
        Vertices, mm.
    radius : float
        Ball radius r in mm.
    normals : (N, 3) array
        Unit vertex normals, used to orient the result and to drop back-facing cells.
    weights : (N,) array, optional
        Per-vertex weights (e.g. vertex areas, to remove density bias). Default 1.
    cell : float, optional
        Aggregation cell size, default ``radius / 6``.
    exact : bool
        False (default): planes are fitted at sites (the centroids of cells of r/3) and blended
        to each point from those of its 4 nearest sites that face it and lie within r (inverse
        distance; if none faces, the nearest within r, turned; if none is within r, no support);
        normals within a fraction of a degree of the exact ones on smooth surfaces. True: one
        ball per point.
    query_points, query_normals : (Q, 3) arrays, optional
        Evaluate the planes at other points than V (default: at V with ``normals``).
    chunk : int
        Points per progress step (and per ball batch with ``exact``).
    min_support : int
        Points with fewer vertices than this in their ball are ``degenerate``.
    progress_bar, progress
        See :class:`~stelaevis._core.progress.Progress`.
    center : (3,) float, optional
        The point whose rounding to a multiple of ``radius`` is the origin of the moments and
        of the aggregation grids (default: the vertex centroid). A tile of a bigger mesh passes
        the whole mesh's centroid, so that its cells and planes are the in-core ones.

    Returns
    -------
    Planes
        Degenerate points keep their own normal.

    Raises
    ------
    InvalidParameterError
        If the mesh spans more cells than a 64-bit key can number (> ~10⁶ cells per axis).
    """
    from stelaevis._core import _plane_kernels as pk

    V = np.ascontiguousarray(V, dtype=np.float64)
    N = np.ascontiguousarray(normals, dtype=np.float64)
    w = (np.ones(len(V)) if weights is None
         else np.ascontiguousarray(weights, dtype=np.float64))
    own = query_points is None
    Q = V if own else np.ascontiguousarray(query_points, dtype=np.float64)
    QN = N if query_normals is None else np.ascontiguousarray(query_normals, dtype=np.float64)
    radius = float(radius)
    cell = radius / 6.0 if cell is None else float(cell)
    if len(V) == 0 or len(Q) == 0 or not radius > 0 or not cell > 0:
        return _best_fit_planes_numpy(V, radius, N, weights=w, cell=cell, exact=exact,
                                      query_points=Q, query_normals=QN, chunk=chunk,
                                      min_support=min_support, progress_bar=progress_bar,
                                      progress=progress, center=center)
    # the origin is rounded to a multiple of the radius so that the aggregation grids (cell,
    # r/3) sit at fixed absolute positions; moments are taken about it (no cancellation)
    total, lo, hi = pk.bounds(V)
    ref = total / len(V) if center is None else np.asarray(center, dtype=np.float64)
    origin = np.round(ref / radius) * radius
    nq = len(Q)
    m = max(1, int(np.ceil(radius / cell)))      # coarse voxels of m cells: ≥ r wide
    with Progress(nq + nq, "best-fit planes", progress_bar=progress_bar,
                  progress=progress) as prog:
        cells = _grid(pk, V, origin, N, cell, m, lo, hi)
        sites = None if exact else _grid(pk, V, origin, N, radius / 3.0, 1, lo, hi)
        W, S1, S2, SN, cnt, Ws, S1s, SNs = pk.accumulate(
            V, origin, N, w, cells.inv, cells.n, True,
            cells.inv if sites is None else sites.inv, 0 if sites is None else sites.n)
        C, U = pk.centroids_and_unit(W, S1, SN)
        normal = np.empty((nq, 3))
        center = np.empty((nq, 3))
        planarity = np.empty(nq)
        support = np.empty(nq)

        def planes_at(P, shift, PN, out):
            pk.ball_planes(P, shift, PN, C, U, W, S1, S2, cnt, cells.gstart, cells.tab,
                           cells.kmin, cells.dims, m, cell, radius, *out)

        if sites is None:
            for s in chunked(nq, chunk, prog, units_per_item=2):
                planes_at(Q[s], origin, QN[s], (normal[s], center[s], planarity[s], support[s]))
        else:
            Cs, Us = pk.centroids_and_unit(Ws, S1s, SNs)
            ns = sites.n
            cn, cc = np.empty((ns, 3)), np.empty((ns, 3))
            cp, cs = np.empty(ns), np.empty(ns)
            planes_at(Cs, np.zeros(3), Us, (cn, cc, cp, cs))
            prog.advance(nq)
            # the points grouped by the site voxel they fall in (one group per voxel)
            if own:
                qgroup = pk.remap(sites.inv, np.repeat(np.arange(len(sites.gkey)),
                                                       np.diff(sites.gstart)))
            else:
                qgroup = pk.query_groups(Q, origin, sites.size, sites.kmin, sites.dims, sites.tab)
            k = min(4, ns)
            # rounding of voxel indices and centroids: far below 1e-7 voxel + 1e-15 extent
            qlo, qhi = (lo, hi) if own else pk.bounds(Q)[1:]
            ext = float(np.abs(np.r_[qlo - origin, qhi - origin, lo - origin, hi - origin]).max())
            slop = 1e-7 * sites.size + 1e-15 * ext
            cstart, cinner, cand = pk.group_candidates(sites.gkey, sites.gstart, sites.tab,
                                                       sites.dims)
            unresolved = np.empty(nq, dtype=bool)
            pk.blend_points(Q, origin, QN, qgroup, cstart, cinner, cand, sites.gkey, sites.kmin,
                            sites.dims, Cs, cn, cc, cp, cs, sites.size, slop, k, radius,
                            1e-3 * cell, normal, center, planarity, support, unresolved)
            rows = np.flatnonzero(unresolved)
            _blend_sparse(pk, rows, Q, origin, QN, Cs, k, radius, (cn, cc, cp, cs), cell,
                          normal, center, planarity, support)
            prog.advance(nq)
    t1, t2 = np.empty((nq, 3)), np.empty((nq, 3))
    degenerate = np.empty(nq, dtype=bool)
    pk.finish(normal, QN, support, float(min_support), center, origin, t1, t2, degenerate)
    return Planes(normal, t1, t2, center, planarity, support, degenerate)


def mesh_best_fit_planes(
    V: np.ndarray,
    F: np.ndarray,
    radius: float,
    *,
    cell: float | None = None,
    exact: bool = False,
    min_support: int = 5,
    progress_bar: bool = False,
    progress=None,
    center: np.ndarray | None = None,
    on_kernel=None,
) -> Planes:
    """Best-fit planes at the vertices of a triangle mesh, area-weighted (ALGORITHMS.md §0.3).

    :func:`best_fit_planes` with ``weights`` the barycentric vertex areas and ``normals`` the
    area-weighted vertex normals, both from one compiled pass over the faces with the arithmetic
    of :func:`stelaevis._core.meshutil.vertex_normals_and_areas` (identical values, an order of
    magnitude faster): the same result as ``vn, va = vertex_normals_and_areas(V, F)`` followed
    by ``best_fit_planes(V, radius, vn, weights=va)``, which is what
    ``stelaevis.occlusion.ambient.best_fit_frames`` does.

    Parameters
    ----------
    V : (N, 3) array
        Vertices, mm.
    F : (M, 3) int array
        Triangles (indices into V, all valid: :func:`~stelaevis._core.meshutil.triangles`
        checks them; the kernel does not).
    radius : float
        Ball radius r in mm.
    cell, exact, min_support, progress_bar, progress, center
        As in :func:`best_fit_planes`.
    on_kernel : callable, optional
        Called with no argument just before the default path enters its one compiled call
        (loaded from numba's cache first), which releases the GIL until the blend is done and
        then runs its parallel passes on one thread less; or at once on the other paths. A
        first occlusion call starts Open3D's BVH build (which holds the GIL, on one core)
        from it.

    Returns
    -------
    Planes
    """
    from stelaevis._core import _plane_kernels as pk

    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    radius = float(radius)
    c = radius / 6.0 if cell is None else float(cell)
    if not exact and len(V) and len(F) and radius > 0 and c > 0:
        return _mesh_planes_compiled(pk, V, F, radius, c, min_support, progress_bar,
                                     progress, center, on_kernel)
    if on_kernel is not None:
        on_kernel()
    vn, va = pk.normals_and_areas(V, F)
    return best_fit_planes(V, radius, vn, weights=va, cell=cell, exact=exact,
                           min_support=min_support, progress_bar=progress_bar,
                           progress=progress, center=center)


def _mesh_planes_compiled(pk, V, F, radius, cell, min_support, progress_bar, progress,
                          center, on_kernel=None) -> Planes:
    """:func:`mesh_best_fit_planes`'s default path in one compiled call (``pk.mesh_planes``).

    The kernels of :func:`best_fit_planes` with the arguments it gives them (site blend, the
    planes at the vertices, the vertex normals and areas as weights), the glue compiled too:
    the same numbers, and one entry point that runs without the GIL from start to blend (a
    first occlusion call fits the planes beside Open3D's BVH build, which holds the GIL). The
    progress advances (and a cancel is seen) before and after it: about 0.5 s of CPU per
    million vertices. ``on_kernel`` (if given) is called just before the compiled call, once
    that call is loaded (numba's cache read on this thread, with the GIL); the call then runs
    its parallel passes on one thread less (the caller's job beside it takes one core).
    """
    n = len(V)
    total, lo, hi = pk.bounds(V)
    ref = total / n if center is None else np.asarray(center, dtype=np.float64)
    origin = np.round(ref / radius) * radius
    m = max(1, int(np.ceil(radius / cell)))
    with Progress(n + n, "best-fit planes", progress_bar=progress_bar,
                  progress=progress) as prog:
        ssize = radius / 3.0
        kmin, dims, dims_c = _grid_dims(origin, cell, m, lo, hi)
        skmin, sdims, sdims_c = _grid_dims(origin, ssize, 1, lo, hi)
        ext = float(np.abs(np.r_[lo - origin, hi - origin]).max())
        slop = 1e-7 * ssize + 1e-15 * ext
        normal, center_ = np.empty((n, 3)), np.empty((n, 3))
        planarity, support = np.empty(n), np.empty(n)
        unresolved = np.empty(n, dtype=bool)
        args = (V, F, origin, cell, np.int64(m), kmin, dims, dims_c, ssize, skmin, sdims,
                sdims_c, radius, slop, 1e-3 * cell, normal, center_, planarity, support,
                unresolved)
        threads = None
        if on_kernel is not None:
            import numba

            pk.mesh_planes.compile(tuple(numba.typeof(a) for a in args))
            # one core less for the parallel passes: the caller starts a one-core job beside
            # them (a prange over every core waits for its slowest share, the one that shares
            # a core with that job); the numbers do not depend on the thread count
            threads = numba.get_num_threads()
            numba.set_num_threads(max(1, threads - 1))
            on_kernel()
        try:
            QN, Cs, cn, cc, cp, cs = pk.mesh_planes(*args)
        finally:
            if threads is not None:
                numba.set_num_threads(threads)
        prog.advance(n)
        rows = np.flatnonzero(unresolved)
        _blend_sparse(pk, rows, V, origin, QN, Cs, min(4, len(Cs)), radius, (cn, cc, cp, cs),
                      cell, normal, center_, planarity, support)
        prog.advance(n)
    t1, t2 = np.empty((n, 3)), np.empty((n, 3))
    degenerate = np.empty(n, dtype=bool)
    pk.finish(normal, QN, support, float(min_support), center_, origin, t1, t2, degenerate)
    return Planes(normal, t1, t2, center_, planarity, support, degenerate)


def _best_fit_planes_numpy(
    V: np.ndarray,
    radius: float,
    normals: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    cell: float | None = None,
    exact: bool = False,
    query_points: np.ndarray | None = None,
    query_normals: np.ndarray | None = None,
    chunk: int = 100_000,
    min_support: int = 5,
    progress_bar: bool = False,
    progress=None,
    center: np.ndarray | None = None,
) -> Planes:
    """The numpy/scipy implementation of :func:`best_fit_planes`.

    The numpy/scipy implementation of :func:`best_fit_planes` (same parameters and
    results up to rounding): a k-d tree of the cells queried per site with
    ``sparse_distance_matrix``, batched ``np.linalg.eigh`` and a k-d tree 4-NN blend.
    Kept as the reference of the tests and of ``bench/planes.py``.
    """
    V = np.asarray(V, dtype=np.float64)
    N = np.asarray(normals, dtype=np.float64)
    w = np.ones(len(V)) if weights is None else np.asarray(weights, dtype=np.float64)
    Q = V if query_points is None else np.asarray(query_points, dtype=np.float64)
    QN = N if query_normals is None else np.asarray(query_normals, dtype=np.float64)
    cell = float(radius) / 6.0 if cell is None else float(cell)
    # centred moments (no cancellation in the covariance); the origin is rounded to a multiple
    # of the radius so that the aggregation grids (r/6, r/3) sit at fixed absolute positions
    ref = V.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
    origin = np.round(ref / float(radius)) * float(radius)
    Vc, Qc = V - origin, Q - origin  # centred moments: no cancellation in the covariance
    inv, W, S1, S2, SN, C = _aggregate(Vc, N, w, cell)
    cnt = np.bincount(inv, minlength=len(W)).astype(np.float64)
    from scipy.spatial import cKDTree

    tree = cKDTree(C)
    ln = np.linalg.norm(SN, axis=1, keepdims=True)
    SNu = np.divide(SN, ln, out=np.zeros_like(SN), where=ln > 0)
    with Progress(len(Q) if exact else len(Q) + len(Q), "best-fit planes",
                  progress_bar=progress_bar, progress=progress) as prog:
        if exact:
            normal, center, planarity, support = _planes_at(Qc, QN, tree, SNu, W, S1, S2, cnt,
                                                            radius, chunk, prog)
        else:
            # fit at sites on a coarser grid (radius/3), then blend to every point
            _, Ws, S1s, _, SNs, Cs = _aggregate(Vc, N, w, float(radius) / 3.0)
            lns = np.linalg.norm(SNs, axis=1, keepdims=True)
            SNs = np.divide(SNs, lns, out=np.zeros_like(SNs), where=lns > 0)
            cn, cc, cp, cs = _planes_at(Cs, SNs, tree, SNu, W, S1, S2, cnt, radius, chunk, prog)
            site_tree = cKDTree(Cs)
            k = min(4, len(Cs))
            normal = np.empty((len(Q), 3))
            center = np.empty((len(Q), 3))
            planarity = np.empty(len(Q))
            support = np.empty(len(Q))
            for s in chunked(len(Q), chunk * 4, prog):
                d, idx = site_tree.query(Qc[s], k=k, workers=-1)
                d, idx = d.reshape(len(d), -1), idx.reshape(len(idx), -1)
                nb = cn[idx]                                           # (q, k, 3)
                dots = np.einsum("qkj,qj->qk", nb, QN[s])
                wgt = np.where(dots > 0, 1.0 / (d + 1e-3 * cell), 0.0)
                none = wgt.sum(axis=1) == 0
                wgt[none, 0] = 1.0
                wgt /= wgt.sum(axis=1, keepdims=True)
                nb = nb * np.sign(dots + (dots == 0))[..., None]
                normal[s] = np.einsum("qk,qkj->qj", wgt, nb)
                center[s] = np.einsum("qk,qkj->qj", wgt, cc[idx])
                planarity[s] = np.einsum("qk,qk->q", wgt, cp[idx])
                support[s] = np.einsum("qk,qk->q", wgt, cs[idx])
    center = center + origin
    degenerate = support < min_support
    normal[degenerate] = QN[degenerate]
    ln = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, ln, out=np.zeros_like(normal), where=ln > 0)
    t1, t2 = tangent_frame(normal)
    return Planes(normal, t1, t2, center, planarity, support, degenerate)


def tangent_frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A right-handed orthonormal tangent frame (t1, t2) for each unit normal (t1 × t2 = n)."""
    n = np.asarray(n, dtype=np.float64)
    n0, n1, n2 = n[:, 0], n[:, 1], n[:, 2]
    # t1 = helper × n with helper = x (|n_x| < 0.9) or y: (0, -n_z, n_y) or (n_z, 0, -n_x),
    # written out (the same values as np.cross, without its (N, 3) temporaries)
    ux = np.abs(n0) < 0.9
    t1 = np.empty_like(n)
    t1[:, 0] = np.where(ux, 0.0, n2)
    t1[:, 1] = np.where(ux, -n2, 0.0)
    t1[:, 2] = np.where(ux, n1, -n0)
    a0, a1, a2 = t1[:, 0], t1[:, 1], t1[:, 2]
    ln = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    t1 /= np.maximum(ln, 1e-300)[:, None]
    t2 = np.empty_like(n)       # n × t1
    t2[:, 0] = n1 * a2 - n2 * a1
    t2[:, 1] = n2 * a0 - n0 * a2
    t2[:, 2] = n0 * a1 - n1 * a0
    return t1, t2


def radius_neighbours(V: np.ndarray, radius: float, *, query_points: np.ndarray | None = None,
                      chunk: int = 100_000) -> sparse.csr_matrix:
    """Sparse (n_query × N) matrix of distances to the vertices within ``radius`` (mm).

    Self pairs (distance 0) are stored as explicit zeros in the structure, so ``A.indices`` lists
    every neighbour including the point itself. Use it for exact per-vertex neighbourhoods
    (curvature fits, bilateral filters, spatial variability) when the ball holds few vertices.
    """
    V = np.asarray(V, dtype=np.float64)
    Q = V if query_points is None else np.asarray(query_points, dtype=np.float64)
    from scipy import sparse
    from scipy.spatial import cKDTree

    tree = cKDTree(V)
    blocks = []
    for i in range(0, len(Q), chunk):
        q = Q[i:i + chunk]
        M = cKDTree(q).sparse_distance_matrix(tree, radius, output_type="coo_matrix")
        d0, i0 = tree.query(q, k=1)
        z = d0 == 0
        rows = np.concatenate([M.row, np.flatnonzero(z)])
        cols = np.concatenate([M.col, i0[z]])
        data = np.concatenate([M.data, np.zeros(int(z.sum()))])
        B = sparse.csr_matrix((data, (rows, cols)), shape=(len(q), len(V)))
        blocks.append(B)
    return sparse.vstack(blocks, format="csr") if blocks else sparse.csr_matrix((0, len(V)))
