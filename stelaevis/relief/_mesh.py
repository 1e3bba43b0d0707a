"""Mesh pieces of the relief extraction: unique edges, the vertex graph, distance to the border."""

from __future__ import annotations

import numpy as np
from scipy import sparse

from stelaevis._core import meshutil

#: from this many rows on, :func:`normalise` and :func:`row_norms` run compiled one-pass kernels
#: (:mod:`stelaevis.relief._kernels`; numba is imported only then)
COMPILED_ROWS = 50_000


def _compiled(S) -> bool:
    return (isinstance(S, np.ndarray) and S.ndim == 2 and S.shape[1] == 3
            and S.dtype == np.float64 and len(S) >= COMPILED_ROWS)


def normalise(S: np.ndarray) -> np.ndarray:
    """Rows of ``S`` (N, 3) divided by their length; zero rows stay zero."""
    if _compiled(S):
        from stelaevis.relief import _kernels

        return _kernels.normalised(np.ascontiguousarray(S))
    ln = np.linalg.norm(S, axis=1, keepdims=True)
    return np.divide(S, ln, out=np.zeros_like(S), where=ln > 0)


def row_norms(S: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(S, axis=1)`` of an (N, 3) array (compiled on big float64 arrays)."""
    if _compiled(S):
        from stelaevis.relief import _kernels

        return _kernels.row_norms(np.ascontiguousarray(S))
    return np.linalg.norm(S, axis=1)


def edge_list(F: np.ndarray, n: int, *, counts: bool = False):
    """Unique undirected edges (E, 2), fast (sorted 1-D keys instead of ``np.unique(axis=0)``).

    With ``counts=True`` also how many faces use each edge (1 = open border).
    """
    if F.ndim == 2 and F.shape[1] == 3 and 3 * len(F) >= COMPILED_EDGES:
        from stelaevis.relief import _kernels

        key = _kernels.half_edge_keys(np.ascontiguousarray(F, dtype=np.int64), np.int64(n))
    else:
        e = meshutil.edges(F)
        key = np.minimum(e[:, 0], e[:, 1]) * np.int64(n) + np.maximum(e[:, 0], e[:, 1])
    key.sort()
    first = np.r_[True, key[1:] != key[:-1]]
    uk = key[first]
    E = np.stack([uk // n, uk % n], axis=1)
    if not counts:
        return E
    starts = np.flatnonzero(first)
    return E, np.diff(np.r_[starts, len(key)])


#: from this many edges on, :func:`adjacency` builds its CSR arrays in a compiled kernel
COMPILED_EDGES = 100_000

#: from this many vertices on, a bounded :func:`distance_to_border` runs the compiled search
COMPILED_VERTICES = 100_000


def distance_to_border(V: np.ndarray, E: np.ndarray, cnt: np.ndarray, step: float,
                        upto: float = np.inf, extra: np.ndarray | None = None):
    """Distance from each vertex to the open border.

    Distance from each vertex to the open border, sampled every ``step`` mm (inf if closed,
    or farther than ``upto``).

    Same method as :func:`stelaevis._core.meshutil.distance_to_boundary`, fed with the edge list
    already built here (the generic one sorts the 3M half-edges twice more). ``extra`` edges
    (creases) count as border too.
    """
    from scipy.spatial import cKDTree

    be = E[cnt == 1]
    if extra is not None and len(extra):
        be = np.vstack([be, extra])
    if len(be) == 0:
        return np.full(len(V), np.inf)
    a, b = V[be[:, 0]], V[be[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    k = np.maximum(np.ceil(L / max(step, 1e-12)).astype(int), 1)
    if np.isfinite(upto) and len(V) >= COMPILED_VERTICES:
        # the same samples searched by the compiled grid of meshutil's bounded distance
        # (1.6 s -> 0.2 s on a 1 M vertex open scan; the same distances)
        from stelaevis._core.meshutil import _bounded_distance

        return _bounded_distance(np.asarray(V, dtype=np.float64), a, b, k, float(upto))
    idx = np.repeat(np.arange(len(be)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
    pts = np.vstack([a[idx] + t[:, None] * (b - a)[idx], b])
    # a bounded search is ~50x faster on big meshes (most vertices are far from the border)
    d, _ = cKDTree(pts).query(V, distance_upper_bound=upto)
    return d


def adjacency(E: np.ndarray, n: int) -> sparse.csr_matrix:
    """The (n × n) symmetric 0/1 vertex adjacency of the edges ``E`` (E, 2).

    From :data:`COMPILED_EDGES` edges on, the CSR arrays are built by a compiled kernel
    (:func:`~stelaevis.relief._kernels.adjacency_csr`: the same matrix, its rows' indices
    sorted, as scipy's COO conversion gives it, without the (2E,) COO lists and their sort).
    """
    if len(E) >= COMPILED_EDGES and n < 2 ** 31 - 1 and 2 * len(E) < 2 ** 31 - 1:
        from stelaevis.relief import _kernels

        indptr, indices, ok = _kernels.adjacency_csr(np.ascontiguousarray(E, dtype=np.int64),
                                                     int(n))
        if ok:
            return sparse.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
    data = np.ones(2 * len(E))
    return sparse.csr_matrix((data, (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                             shape=(n, n))
