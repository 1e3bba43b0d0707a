"""The compiled per-mesh passes of meshutil equal the numpy code (issue 15: first-call speed)."""

from __future__ import annotations

import numpy as np

from stelaevis import synthetic as S
from stelaevis._core import _mesh_kernels as K
from stelaevis._core import meshutil


def _numpy_unique_edges(F):
    e = np.sort(meshutil.edges(F), axis=1)
    n = int(e.max()) + 1
    keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return np.stack([keys // n, keys % n], axis=1), counts


def test_unique_edges_equal_numpy_on_open_nonmanifold_meshes():
    """Holes (open edges), a fin (an edge of three faces), a degenerate face, a vertex of high
    degree and shuffled faces: the same edges in the same order, the same counts."""
    V, F = meshutil.triangles(S.punch_holes(S.dimple(R=3.0, size=12.0, spacing=0.5),
                                            [(2.0, 2.0, 0.0)], 1.5))
    fan = np.c_[np.zeros(60, np.int64), np.arange(1, 61), np.arange(2, 62)]   # degree 61
    fin = np.array([[F[0, 0], F[0, 1], len(V) - 1]])      # a third face on an edge
    F = np.vstack([F, fan, fin, [[5, 5, 7]]])              # and a degenerate face
    F = F[np.random.default_rng(0).permutation(len(F))]
    got = K.unique_edges(F.astype(np.int64), int(F.max()) + 1)
    ref = _numpy_unique_edges(F)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    assert got[1].max() >= 3 and (got[1] == 1).any()


def test_signed_volume_equals_numpy_and_the_box():
    """Closed box 7.3 × 5.1 × 3.7 mm: the compiled sum equals the numpy one to rounding
    (relative 1e-12: two float64 sums of ~10⁴ terms of one sign pattern) and the volume."""
    V, F = meshutil.triangles(S.box(size=(7.3, 5.1, 3.7), spacing=0.4))
    c = V.mean(axis=0)
    got = K.signed_volume(V, F.astype(np.int64), c)
    a, b, d = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    ref = np.einsum("ij,ij->i", a, np.cross(b, d)).sum() / 6.0
    assert abs(got - ref) <= 1e-12 * abs(ref)
    assert abs(got - 7.3 * 5.1 * 3.7) <= 1e-9 * 7.3 * 5.1 * 3.7
