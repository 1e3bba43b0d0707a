"""The 1-ring averaging operator of a triangle mesh, shared by the curvature estimators.

Both :mod:`stelaevis.dor.curvatures` (Gaussian smoothing of per-vertex fields by repeated ring
averaging) and :mod:`stelaevis.dor._rusinkiewicz` (the O(F) estimate's normal and tensor
smoothing) need the same CSR operator and the same row-parallel product; they live here, below
both, so that neither imports the other for them. The compiled kernels are imported inside the
functions (``import stelaevis`` never imports numba).
"""

from __future__ import annotations

import numpy as np


def ring_and_corners(F: np.ndarray, n: int):
    """The 1-ring operator and the vertex → corner lists, from one pass.

    The 1-ring operator of :func:`ring_matrix` (the same CSR arrays, built row-parallel) and
    the vertex → corner lists of the kernels, from one pass.
    """
    from scipy import sparse

    from stelaevis.dor import _rusinkiewicz_kernels as rk
    F = np.ascontiguousarray(F)
    ptr, ent = rk.corner_lists(F, int(n))
    like = np.empty(0, dtype=np.int32 if n < 2 ** 31 - 1 else np.int64)
    indptr, indices, data = rk.ring_from_corners(F, ptr, ent, like)
    return sparse.csr_matrix((data, indices, indptr), shape=(n, n)), (ptr, ent)


def ring_matrix(F: np.ndarray, n: int):
    """Sparse (n × n) 1-ring averaging operator including the vertex itself (rows sum to 1).

    Each half-edge contributes once (an interior edge twice), the diagonal once: the matrix
    ``csr_matrix(((1/deg)[rows], (rows, cols)))`` of the half-edge lists, with sorted indices and
    summed duplicates, built directly as CSR arrays, row-parallel, by a compiled pass from the
    vertex → corner lists (:func:`ring_and_corners`; no COO sort).
    """
    return ring_and_corners(F, int(n))[0]


def ring_apply(A, X: np.ndarray) -> np.ndarray:
    """A @ X for a CSR matrix and a dense (n, c) array, rows in parallel.

    A @ X for a CSR matrix and a dense (n, c) array, rows in parallel (the same sums in the
    same order as scipy's single-threaded product: identical results).
    """
    from stelaevis.dor import _curvature_kernels as ck
    X = np.asarray(X)
    if X.ndim != 2 or A.dtype != X.dtype or X.dtype not in (np.float32, np.float64):
        return A @ X
    return ck.csr_matmat(A.indptr, A.indices, A.data, X)
