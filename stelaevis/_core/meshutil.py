"""Triangle-mesh basics as numpy kernels: arrays out of PyVista, normals, areas, edges, borders.

Every kernel of stelaevis works on ``V`` (N, 3) float64 in mm and ``F`` (M, 3) int64.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.errors import InvalidMeshError

if TYPE_CHECKING:      # scipy is imported where it is used: not by every first call
    from scipy import sparse


def triangles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(V, F)`` of a triangulated PyVista PolyData.

    Raises
    ------
    InvalidMeshError
        If the mesh has no faces, or non-triangle faces (the message names the fix).
    """
    import pyvista as pv

    if not isinstance(mesh, pv.PolyData):
        if hasattr(mesh, "extract_surface"):
            mesh = mesh.extract_surface()
        else:
            raise InvalidMeshError(
                f"expected a pyvista.PolyData surface, got {type(mesh).__name__}")
    if mesh.n_points == 0 or mesh.n_cells == 0 or mesh.faces.size == 0:
        raise InvalidMeshError(
            "mesh has no faces: stelaevis needs a triangle surface (points alone are not enough; "
            "reconstruct a surface first, e.g. Poisson reconstruction in Open3D or MeshLab)"
        )
    if not mesh.is_all_triangles:
        raise InvalidMeshError(
            "mesh has non-triangle faces: call mesh.triangulate() first (stelaevis.read does it)"
        )
    V = np.asarray(mesh.points, dtype=np.float64)
    F = np.asarray(mesh.regular_faces, dtype=np.int64)
    if not np.isfinite(V).all():
        raise InvalidMeshError("mesh has NaN or infinite coordinates: clean the file first")
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        # the compiled kernels index without bounds checks: refuse rather than crash
        raise InvalidMeshError(
            f"mesh has faces that refer to vertices outside 0..{len(V) - 1}: the connectivity "
            "is corrupt; rebuild the mesh or read the file again with stelaevis.read")
    return V, F


def face_normals(V: np.ndarray, F: np.ndarray, *, unit: bool = True) -> np.ndarray:
    """Face normals by the right-hand rule; with ``unit=False`` their length is twice the area."""
    n = _cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if unit:
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
    return n


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (n, 3) arrays: np.cross's formula and values, without its overhead."""
    c = np.empty_like(a)
    np.subtract(a[:, 1] * b[:, 2], a[:, 2] * b[:, 1], out=c[:, 0])
    np.subtract(a[:, 2] * b[:, 0], a[:, 0] * b[:, 2], out=c[:, 1])
    np.subtract(a[:, 0] * b[:, 1], a[:, 1] * b[:, 0], out=c[:, 2])
    return c


def vertex_normals_and_areas(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted unit vertex normals and barycentric vertex areas (mm²) in one pass.

    The same quantities as :func:`vertex_normals` and :func:`vertex_areas` up to the order of
    the floating-point sums (a few ulps), at about a third of their joint cost.
    """
    fn = face_normals(V, F, unit=False)
    n = len(V)
    vn = np.empty_like(V)
    for c in range(3):
        vn[:, c] = np.bincount(F.ravel(), weights=np.repeat(fn[:, c], 3), minlength=n)
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    vn = np.divide(vn, ln, out=np.zeros_like(vn), where=ln > 0)
    a = np.linalg.norm(fn, axis=1) / 6.0
    return vn, np.bincount(F.ravel(), weights=np.repeat(a, 3), minlength=n)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(face_normals(V, F, unit=False), axis=1)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit; zero for unreferenced vertices).

    From 200,000 faces the sums are formed by a compiled pass
    (:func:`stelaevis._core._mesh_kernels.vertex_normal_sums`: the same numbers, in the same
    order; 1 M vertices: about 1 s -> 0.05 s, a one-off of every first exact VO).
    """
    F = np.asarray(F)
    if (len(F) >= _COMPILED_FACES and np.asarray(V).dtype == np.float64 and F.ndim == 2
            and F.shape[1] == 3 and F.min() >= 0 and F.max() < len(V)):
        # (float64 only: float32 points keep numpy's float32 sums; the kernel indexes without
        # bounds checks)
        from stelaevis._core import _mesh_kernels

        vn = _mesh_kernels.vertex_normal_sums(np.ascontiguousarray(V, dtype=np.float64),
                                              np.ascontiguousarray(F, dtype=np.int64), len(V))
    else:
        fn = face_normals(V, F, unit=False)
        vn = np.zeros_like(V)
        for k in range(3):
            np.add.at(vn, F[:, k], fn)
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    return np.divide(vn, ln, out=np.zeros_like(vn), where=ln > 0)


def vertex_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Barycentric vertex areas (one third of each incident face), mm²."""
    a = face_areas(V, F) / 3.0
    return np.bincount(F.ravel(), weights=np.repeat(a, 3), minlength=len(V))


def edges(F: np.ndarray) -> np.ndarray:
    """All half-edges (3M, 2), in face order (edge k of face f is row 3f + k)."""
    return np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)


#: from this many faces on, :func:`unique_edges` and :func:`signed_volume` run compiled kernels
#: (:mod:`stelaevis._core._mesh_kernels`, 5x faster on 1 M vertices); below, numpy (no numba
#: import for small meshes). The edges are the same either way, the volume the same up to the
#: order of the float64 sum.
_COMPILED_FACES = 200_000


def unique_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) sorted per row, and how many faces use each one."""
    F = np.asarray(F)
    if F.size == 0:
        return np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.int64)
    if F.ndim == 2 and F.shape[1] == 3 and len(F) >= _COMPILED_FACES and F.min() >= 0:
        # compiled: a counting sort by the smaller vertex (the order of np.unique below)
        from stelaevis._core import _mesh_kernels

        F64 = np.ascontiguousarray(F, dtype=np.int64)
        return _mesh_kernels.unique_edges(F64, int(F64.max()) + 1)
    e = np.sort(edges(F), axis=1)
    # one int64 key per edge: same lexicographic order as np.unique(axis=0), ~10x faster
    n = int(e.max()) + 1
    keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    uniq = np.stack([keys // n, keys % n], axis=1)
    return uniq, counts


def mean_edge_length(V: np.ndarray, F: np.ndarray, *, edges: np.ndarray | None = None) -> float:
    """Mean length ℓ̄ of the unique edges, mm: every edge counts once, interior or open.

    The one mean edge length of stelaevis (the mesh context caches it). ``edges``: the unique
    edges (E, 2) if already known (:func:`unique_edges` costs a sort of all edges, ~1 s per
    million faces). On a closed mesh it equals the mean over the half-edges (each edge twice);
    on an open one the half-edge mean weighs the open edges half as much as the others, which
    on scans (open edges shorter than the diagonals) makes it larger than ℓ̄: by 0.03 % on
    ``stela_open``, 0.06 % on ``relief``, 1.8 % on a 5 × 5 vertex grid.
    """
    e = unique_edges(F)[0] if edges is None else edges
    if len(e) == 0:
        return 0.0
    if len(e) >= _COMPILED_FACES:       # compiled: no (E, 3) temporaries, the same lengths
        from stelaevis._core import _mesh_kernels

        return float(_mesh_kernels.edge_lengths(np.ascontiguousarray(V, dtype=np.float64),
                                                np.ascontiguousarray(e, dtype=np.int64)).mean())
    return float(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1).mean())


def boundary_edges(F: np.ndarray) -> np.ndarray:
    """Edges used by exactly one face (E_b, 2)."""
    e, c = unique_edges(F)
    return e[c == 1]


def boundary_vertices(F: np.ndarray, n_vertices: int) -> np.ndarray:
    """Boolean mask of vertices on an open edge."""
    mask = np.zeros(n_vertices, dtype=bool)
    be = boundary_edges(F)
    mask[be.ravel()] = True
    return mask


def distance_to_boundary(V: np.ndarray, F: np.ndarray, *,
                         max_distance: float | None = None,
                         unique: tuple[np.ndarray, np.ndarray] | None = None,
                         boundary: tuple[np.ndarray, float] | None = None) -> np.ndarray:
    """Euclidean distance from each vertex to the nearest point on an open edge (inf if closed).

    Open edges are sampled densely (every quarter of the mean edge length), so the result is
    within ~ℓ/8 of the exact point-to-segment distance. With ``max_distance`` (mm), distances
    beyond it are returned as inf: the search is bounded, which is far faster on big meshes
    when only "within r of an open edge" is needed (``distance_to_boundary(V, F,
    max_distance=r) < r``). ``unique``: the result of :func:`unique_edges` if the caller
    already has it (it costs a sort of all edges); or ``boundary``: the open edges and
    :func:`mean_edge_length`, all that is used of it.
    """
    if boundary is None:
        e, c = unique_edges(F) if unique is None else unique
        be = e[c == 1]
    else:
        be, mean_edge = boundary
    if len(be) == 0:
        return np.full(len(V), np.inf)
    if boundary is None:
        mean_edge = mean_edge_length(V, F, edges=e)
    a, b = V[be[:, 0]], V[be[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    step = max(mean_edge / 4.0, 1e-12)
    k = np.maximum(np.ceil(L / step).astype(int), 1)
    if max_distance is not None and len(V) >= _COMPILED_FACES // 2:
        return _bounded_distance(np.asarray(V, dtype=np.float64), a, b, k, float(max_distance))
    idx = np.repeat(np.arange(len(be)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    pts = a[idx] + t[:, None] * (b - a)[idx]
    pts = np.vstack([pts, b])
    ub = np.inf if max_distance is None else float(max_distance)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(pts).query(V, workers=-1, distance_upper_bound=ub)
    return d


def _bounded_distance(V: np.ndarray, a: np.ndarray, b: np.ndarray, k: np.ndarray,
                      ub: float) -> np.ndarray:
    """:func:`distance_to_boundary`'s bounded search, compiled.

    The segments (a, b) with k + 1 samples each in a grid of cells; each vertex visits those
    within ``ub`` (the k-d tree's query took 1-3 s per million vertices, most of it near the
    edges; this 0.2-0.4 s).
    """
    from stelaevis._core import _mesh_kernels

    ends = np.vstack([a, b])
    origin = ends.min(axis=0)
    ext = ends.max(axis=0) - origin
    # cells of ub / 2 (a vertex visits 5^3, most skipped by their distance), at most 2^22
    c = max(ub / 2, float(np.prod(ext + ub)) ** (1 / 3) / 2 ** (22 / 3), 1e-12)
    dims = (np.floor(ext / c).astype(np.int64) + 1)
    return _mesh_kernels.edge_sample_distance(
        np.ascontiguousarray(V), np.ascontiguousarray(a), np.ascontiguousarray(b),
        np.ascontiguousarray(k, dtype=np.int64), ub, origin, c, dims)


def vertex_adjacency(F: np.ndarray, n_vertices: int) -> sparse.csr_matrix:
    """Symmetric 0/1 vertex adjacency matrix (CSR) of the mesh edges."""
    from scipy import sparse

    e, _ = unique_edges(F)
    data = np.ones(2 * len(e), dtype=np.float64)
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    A = sparse.coo_matrix((data, (rows, cols)), shape=(n_vertices, n_vertices)).tocsr()
    A.data[:] = 1.0
    return A


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Signed enclosed volume by the divergence theorem (after centring, for round-off)."""
    c = V.mean(axis=0)
    if len(F) >= _COMPILED_FACES:
        from stelaevis._core import _mesh_kernels  # compiled: one pass, no (M, 3) temporaries

        return float(_mesh_kernels.signed_volume(np.ascontiguousarray(V, dtype=np.float64),
                                                 np.ascontiguousarray(F, dtype=np.int64), c))
    a, b, cc = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    return float(np.einsum("ij,ij->i", a, np.cross(b, cc)).sum() / 6.0)
