"""The compiled Rusinkiewicz kernels (stelaevis.dor._rusinkiewicz_kernels) against the numpy code
they replaced (stelaevis.dor._rusinkiewicz.second_form / derivative and the ring products).

Everything except the per-face solves repeats the numpy arithmetic operation for operation, so
with the same solve (a tridiagonal LDLᵀ, written here in numpy) the results must be *identical*.
With numpy's own solve (LAPACK LU with partial pivoting) they differ by the rounding of two
backward-stable solves of the same 3 × 3 / 4 × 4 systems: a few ulps times the systems'
condition number, carried linearly through the averaging — measured ≤ 4e-16 (II) and
≤ 8e-15 (C; the sphere's C is itself near 0) of the largest value here, 4e-16 / 1e-15 on the
1 M-vertex bench model;
1e-12 leaves a wide margin and still catches any real change (a wrong term is ≳ 1e-3).

*Identical* is not a same-machine accident: both paths use only correctly rounded IEEE
operations (numba without ``fastmath``: no fused multiply-adds, no reassociation; numpy's
elementwise ufuncs and short fixed-order sums; scipy's scalar sparse product) in the same order,
no transcendental function and no BLAS, so IEEE 754 fixes every bit on any x86-64 CPU (checked
with NumPy limited to AVX2 / SSE4.2 kernels, numba compiling for Haswell, OpenBLAS Haswell).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as syn
from stelaevis._core.meshutil import triangles
from stelaevis.dor import _rusinkiewicz as R
from stelaevis.dor.curvatures import (
    _rusinkiewicz_jet,
    area_normals,
    curvature,
    mean_edge_length,
    ring_matrix,
    ring_passes,
)


@pytest.fixture(scope="module")
def holed():
    """An open, bumpy patch with two holes (open borders, irregular valences), one vertex in
    no face and one degenerate face (a repeated vertex: zero area, two corners at one vertex)."""
    m = syn.height_field(lambda x, y: 0.5 * np.sin(x / 3.0) * np.cos(y / 4.0), size=20.0,
                         spacing=0.4, noise=0.01, seed=3)
    m = syn.punch_holes(m, [(2.0, 1.0, 0.0), (-5.0, -4.0, 0.0)], 1.5)
    V, F = triangles(m)
    V = np.vstack([V, [[30.0, 30.0, 0.0]]])
    return V, np.vstack([F, [[F[10, 0], F[10, 0], F[10, 1]]]])


@pytest.fixture(scope="module")
def sphere():
    return triangles(syn.sphere(5.0, spacing=0.25, noise=0.005, seed=2))


def _ldl(M, r):
    """Batched tridiagonal LDLᵀ solve (the kernels' order of operations), numpy."""
    m = M.shape[1]
    d = [M[:, 0, 0]]
    ll = [None]
    z = [r[:, 0, 0]]
    for i in range(1, m):
        ll.append(M[:, i, i - 1] / d[i - 1])
        d.append(M[:, i, i] - ll[i] * M[:, i, i - 1])
        z.append(r[:, i, 0] - ll[i] * z[i - 1])
    x = [None] * m
    x[m - 1] = z[m - 1] / d[m - 1]
    for i in range(m - 2, -1, -1):
        x[i] = z[i] / d[i] - ll[i + 1] * x[i + 1]
    return np.stack(x, 1)[..., None]


def _numpy_path(V, F, radius, solve):
    """The numpy Rusinkiewicz path the kernels replaced (curvature._rusinkiewicz_jet before)."""
    k = ring_passes(radius, mean_edge_length(V, F))
    return R.reference_tensors(V, F, area_normals(V, F), ring_matrix(F, len(V)), k, solve=solve)


@pytest.mark.parametrize("mesh", ["holed", "sphere"])
def test_kernels_identical_to_numpy_with_the_same_solve(mesh, request):
    V, F = request.getfixturevalue(mesh)
    r = 3.0 * mean_edge_length(V, F)
    jet, _, k = _rusinkiewicz_jet(V, F, r)
    assert k == 5
    ref = _numpy_path(V, F, r, _ldl)
    for name, a, b in zip(("n", "t1", "t2", "II", "C"), (jet.n, jet.t1, jet.t2, jet.II, jet.C),
                          ref, strict=True):
        assert np.array_equal(a, b), name
    assert np.abs(jet.C).max() > 1e-3                 # not a trivially zero field


@pytest.mark.parametrize("mesh", ["holed", "sphere"])
def test_kernels_match_numpy_with_lapack_solve(mesh, request):
    V, F = request.getfixturevalue(mesh)
    r = 3.0 * mean_edge_length(V, F)
    jet, _, _ = _rusinkiewicz_jet(V, F, r)
    _, _, _, II, C = _numpy_path(V, F, r, np.linalg.solve)
    assert np.abs(jet.II - II).max() <= 1e-12 * np.abs(II).max()
    assert np.abs(jet.C - C).max() <= 1e-12 * np.abs(C).max()


def test_corner_lists_are_in_bincount_order(holed):
    from stelaevis.dor import _rusinkiewicz_kernels as rk
    V, F = holed
    ptr, ent = rk.corner_lists(F, len(V))
    assert ptr[-1] == 3 * len(F)
    f, k = ent // 3, ent % 3
    assert np.array_equal(F[f, k], np.repeat(np.arange(len(V)), np.diff(ptr)))
    key = k * len(F) + f                              # corner first, then face
    for i in np.random.default_rng(0).choice(len(V), 200, replace=False):
        seg = key[ptr[i]:ptr[i + 1]]
        assert (np.diff(seg) > 0).all()
    bad = len(F) - 1                                  # the degenerate face: two corners at v
    v = F[bad, 0]
    assert np.count_nonzero(f[ptr[v]:ptr[v + 1]] == bad) == 2


def test_ring_operator_from_the_corner_lists_identical_to_scipy(holed, sphere):
    from scipy import sparse

    for V, F in (holed, sphere):
        n = len(V)
        A, _ = R.ring_and_corners(F, n)
        rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0], np.arange(n)])
        cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2], np.arange(n)])
        deg = np.bincount(rows, minlength=n).astype(np.float64)
        B = sparse.csr_matrix(((1.0 / deg)[rows], (rows, cols)), shape=(n, n))
        for name in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(A, name), getattr(B, name)), name
        assert A.indices.dtype == np.int32 and A.indptr.dtype == np.int32


def test_kernels_do_not_depend_on_the_thread_count(holed):
    import numba

    V, F = holed
    r = 3.0 * mean_edge_length(V, F)
    before = numba.get_num_threads()
    try:
        out = []
        for threads in (1, before):
            numba.set_num_threads(threads)
            jet, A, _ = _rusinkiewicz_jet(V, F, r)
            out.append((jet.n, jet.II, jet.C, A.indices, A.data))
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


def test_public_curvature_on_the_holed_patch_equals_the_numpy_path(holed):
    """The wiring: curvature(method="rusinkiewicz") on an open mesh with holes gives the numpy
    path's principal curvatures (LAPACK solve) to rounding."""
    import pyvista as pv

    V, F = holed
    F = F[:-1]                                        # a plain mesh for the public function
    faces = np.hstack([np.full((len(F), 1), 3), F]).ravel()
    mesh = pv.PolyData(V, faces)
    out = curvature(mesh, method="rusinkiewicz")
    _, _, _, II, _ = _numpy_path(V, F, 3.0 * mean_edge_length(V, F), np.linalg.solve)
    e, f, g = II.T
    k1 = 0.5 * (e + g) + np.hypot(0.5 * (e - g), f)
    assert np.abs(np.asarray(out["k1"]) - k1).max() <= 1e-12 * np.abs(k1).max()


def test_cancel_between_the_steps(holed):
    """A callback returning False stops the O(F) path between its steps, before the tensors
    are finished (the fraction then still 0), with Cancelled."""
    import pyvista as pv

    from stelaevis._core.errors import Cancelled

    V, F = holed
    F = F[:-1]
    mesh = pv.PolyData(V, np.hstack([np.full((len(F), 1), 3), F]).ravel())
    seen = []

    def cb(fraction, message):
        seen.append(fraction)
        return len(seen) < 3                  # the start, one step, then stop

    with pytest.raises(Cancelled):
        curvature(mesh, method="rusinkiewicz", progress=cb)
    assert len(seen) == 3 and seen[-1] == 0.0
