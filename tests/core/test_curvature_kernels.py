"""The compiled curvature kernels (stelaevis.dor._curvature_kernels) against independent references.

The kernels that replaced numpy code operation for operation (ring operator and its products,
area normals, base blend, tensor embedding, line-field tensors) must give *identical* results to
that numpy code, written out here; the radius search must return exactly the points a k-d tree
finds within the radius; the jet kernel must agree with a plain weighted least-squares solve
built from the design matrix to 1e-9 relative (two float64 solves of the same system whose
condition number is ~1e4 or less: ~1e-12 expected, so 1e-9 leaves a wide margin); and the
parallel kernels must not depend on the thread count.

Why *identical* holds on every x86-64 CPU, not only on this one: both sides use only correctly
rounded IEEE operations (+, −, ×, ÷, √; numba without ``fastmath``, so no fused multiply-adds and
no reassociation; numpy's elementwise ufuncs; scipy's sparse product and k-d tree, compiled
scalar code without CPU dispatch), in the same order, and no transcendental function and no
BLAS: every result is determined to the last bit by IEEE 754. (Checked: the same tests pass with
NumPy limited to AVX2 or SSE4.2 kernels, numba compiling for Haswell and OpenBLAS's Haswell
kernels.) Where a reference does use BLAS or numpy's SIMD sin/cos, the test states a tolerance.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import sparse
from scipy.spatial import cKDTree

from stelaevis import synthetic as syn
from stelaevis._core.meshutil import triangles
from stelaevis._core.neighbours import tangent_frame
from stelaevis.dor import _jet
from stelaevis.dor.curvatures import (
    _embed6,
    _project6,
    area_normals,
    ring_apply,
    ring_matrix,
    smoothed_normals,
)


@pytest.fixture(scope="module")
def holed():
    """An open, bumpy patch with two holes: irregular valences, open borders."""
    m = syn.height_field(lambda x, y: 0.5 * np.sin(x / 3.0) * np.cos(y / 4.0), size=20.0,
                         spacing=0.4, noise=0.01, seed=3)
    m = syn.punch_holes(m, [(2.0, 1.0, 0.0), (-5.0, -4.0, 0.0)], 1.5)
    return triangles(m)


def _ring_reference(F, n):
    rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0], np.arange(n)])
    cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2], np.arange(n)])
    deg = np.bincount(rows, minlength=n).astype(np.float64)
    return sparse.csr_matrix(((1.0 / deg)[rows], (rows, cols)), shape=(n, n))


def test_ring_operator_and_products_identical_to_scipy(holed):
    V, F = holed
    A = ring_matrix(F, len(V))
    R = _ring_reference(F, len(V))
    assert np.array_equal(A.indptr, R.indptr)
    assert np.array_equal(A.indices, R.indices)
    assert np.array_equal(A.data, R.data)
    X = np.random.default_rng(0).normal(size=(len(V), 6))
    assert np.array_equal(ring_apply(A, X), R @ X)
    A32, X32 = A.astype(np.float32), X.astype(np.float32)
    assert np.array_equal(ring_apply(A32, X32), R.astype(np.float32) @ X32)


def test_area_normals_identical_to_bincount(holed):
    V, F = holed
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n = np.stack([np.bincount(F.ravel(), weights=np.repeat(fn[:, k], 3), minlength=len(V))
                  for k in range(3)], 1)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    ref = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
    out, area = area_normals(V, F, return_area=True)
    assert np.array_equal(out, ref)
    # the same ~5 000 face areas summed in another order (kernel: serial; numpy: pairwise):
    # <= n * eps = 5e3 * 1.1e-16 = 5.5e-13 relative (all terms positive); 1e-12 covers it
    assert area == pytest.approx(0.5 * np.linalg.norm(fn, axis=1).sum(), rel=1e-12)
    # two ring passes, each normalised
    A = _ring_reference(F, len(V))
    for _ in range(2):
        ref = A @ ref
        ln = np.linalg.norm(ref, axis=1, keepdims=True)
        ref = np.divide(ref, ln, out=np.zeros_like(ref), where=ln > 0)
    assert np.array_equal(smoothed_normals(V, F), ref)


@pytest.mark.parametrize("radius", [0.9, 2.0])
def test_radius_search_finds_exactly_the_kdtree_ball(holed, radius):
    V, _ = holed
    nb = _jet.ball(V, radius, area_per_point=0.16, k_max=200)
    assert nb.idx.shape[1] < 200                     # not capped: every ball is complete
    tree = cKDTree(V)
    # the search works in float32: compare away from the rim (|d − r| > 1e-5 mm)
    for i in np.random.default_rng(1).choice(len(V), 300, replace=False):
        got = nb.idx[i][np.isfinite(nb.dist[i])]
        assert len(np.unique(got)) == len(got)
        d = np.linalg.norm(V[got] - V[i], axis=1)
        assert np.allclose(nb.dist[i][np.isfinite(nb.dist[i])], d, atol=1e-5)
        inner = set(tree.query_ball_point(V[i], radius - 1e-5))
        outer = set(tree.query_ball_point(V[i], radius + 1e-5))
        assert inner <= set(got.tolist()) <= outer
        assert i in got


def test_radius_search_cap_keeps_the_nearest_and_facing_test(holed):
    V, _ = holed
    full = _jet.ball(V, 2.0, area_per_point=0.16, k_max=200)
    # a density claimed 6x too low: K = 19 columns for balls of ~80 points, which keep their
    # 19 nearest
    capped = _jet.ball(V, 2.0, area_per_point=1.0, k_max=64)
    k = capped.idx.shape[1]
    assert k == 19 and capped.truncated > 0.9
    assert np.array_equal(capped.dist, np.sort(full.dist, axis=1)[:, :k])
    # the far side of a thin plate (two sheets 0.2 mm apart, normals opposite) is dropped
    top = V + np.array([0.0, 0.0, 0.1])
    bottom = V - np.array([0.0, 0.0, 0.1])
    P = np.vstack([top, bottom])
    N = np.vstack([np.tile([0.0, 0.0, 1.0], (len(V), 1)), np.tile([0.0, 0.0, -1.0], (len(V), 1))])
    nb = _jet.ball(P, 1.0, area_per_point=0.08, k_max=200, normals=N)
    ok = np.isfinite(nb.dist)
    side = np.where(ok, nb.idx, 0) >= len(V)
    assert (side[ok] == (np.arange(len(P)) >= len(V))[:, None].repeat(nb.idx.shape[1], 1)[ok]).all()
    without = _jet.ball(P, 1.0, area_per_point=0.08, k_max=200)
    assert np.isfinite(without.dist).sum() > 1.5 * ok.sum()


def _lstsq_jet(V, n, nb, i, cubic):
    """Weighted least squares of the jet at vertex i in the frame of n[i], from the design
    matrix (with the kernel's 1e-7 Σw ridge against empty balls)."""
    t1, t2 = tangent_frame(n[i:i + 1])
    ok = np.isfinite(nb.dist[i])
    X = (V[nb.idx[i][ok]] - V[i]) / nb.radius
    U, W, Z = X @ t1[0], X @ t2[0], X @ n[i]
    w = np.exp(-np.minimum(nb.dist[i][ok].astype(np.float64), 3 * nb.radius) ** 2
               / (2 * (0.5 * nb.radius) ** 2))
    cols = [U * U / 2, U * W, W * W / 2]
    if cubic:
        cols += [U ** 3 / 6, U * U * W / 2, U * W * W / 2, W ** 3 / 6]
    A = np.stack(cols + [U, W, np.ones_like(U)], 1)
    M = A.T @ (A * w[:, None])
    M[np.diag_indices_from(M)] += 1e-7 * w.sum()          # the kernel's ridge
    return np.linalg.solve(M, A.T @ (w * Z))


@pytest.mark.parametrize("cubic", [False, True])
def test_jet_kernel_matches_weighted_least_squares(holed, cubic):
    V, F = holed
    n = smoothed_normals(V, F)
    nb = _jet.ball(V, 1.6, area_per_point=0.16, normals=n)
    origin = V.mean(axis=0)
    Pc = V - origin
    Ppad = np.vstack([Pc, np.zeros((1, 3))])
    rows = np.random.default_rng(2).choice(len(V), 200, replace=False)
    x, res, sup, _, _ = _jet._fit_rows(Pc, Ppad, nb, rows, n[rows], cubic, None, 64, None)
    for j, i in enumerate(rows):
        ref = _lstsq_jet(V, n, nb, i, cubic)
        assert np.allclose(x[j], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()), i
        assert sup[j] == np.isfinite(nb.dist[i]).sum()
    assert (res >= 0).all() and np.isfinite(res).all()


def test_parallel_kernels_do_not_depend_on_the_thread_count(holed):
    import numba

    V, F = holed
    n = smoothed_normals(V, F)
    before = numba.get_num_threads()
    try:
        out = []
        for threads in (1, before):
            numba.set_num_threads(threads)
            nb = _jet.ball(V, 1.6, area_per_point=0.16, normals=n)
            jet = _jet.jet_fit(V, n, nb, cubic=True)
            out.append((nb.idx, nb.dist, jet.II, jet.C, jet.residual,
                        _jet.max_cubic_direction(jet.C)[0]))
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


def _max_cubic_numpy(C, samples=32):
    """The numpy search the kernel replaced: samples, a parabolic step, one Newton step."""
    th = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    vals = C @ _jet._cubic_basis(th)
    k = np.argmax(vals, axis=1)
    rows = np.arange(len(k))
    f0, fm, fp = vals[rows, k], vals[rows, (k - 1) % samples], vals[rows, (k + 1) % samples]
    den = fm - 2.0 * f0 + fp
    shift = np.where(den != 0, 0.5 * (fm - fp) / np.where(den != 0, den, 1.0), 0.0)
    step = 2.0 * np.pi / samples
    theta = th[k] + np.clip(shift, -0.5, 0.5) * step
    a, b, cc, d = C.T
    c, s = np.cos(theta), np.sin(theta)
    c2, s2 = c * c, s * s
    f = c * (a * c2 + 3.0 * cc * s2) + s * (3.0 * b * c2 + d * s2)
    g = -a * c2 * s + b * (c2 * c - 2.0 * c * s2) + cc * (2.0 * c2 * s - s2 * s) + d * s2 * c
    h = a * c * s2 + b * (s2 * s - 2.0 * c2 * s) + cc * (c2 * c - 2.0 * c * s2) + d * s * c2
    fpp = 6.0 * h - 3.0 * f
    dt = -3.0 * g / np.where(fpp < 0, fpp, -1.0)
    return np.where((fpp < 0) & (np.abs(dt) < 0.5 * step), theta + dt, theta)


@pytest.mark.slow
def test_max_cubic_direction_matches_the_numpy_search():
    C = np.random.default_rng(4).normal(size=(2000, 4))
    theta, value = _jet.max_cubic_direction(C)
    # the same algorithm, rounded differently: the numpy search evaluates the samples with BLAS
    # (C @ basis) and numpy's SIMD cos/sin, the kernel with serial sums and libm (each <= 1 ulp).
    # theta in [0, 2π) is a few tens of operations on O(1) values from there: ~30 eps |θ|
    # = 30 * 1.1e-16 * 6.3 = 2e-14, times 1/|f''| for flat maxima; 1e-12 leaves 50x (measured:
    # <= 8.9e-16 = 1 ulp of 2π, AVX-512 and AVX2 kernels alike)
    assert np.allclose(theta, _max_cubic_numpy(C), rtol=0, atol=1e-12)
    # the kernel's maximum value vs cubic_form at its theta: ~10 ops on |C| ~ 1 -> ~1e-15
    assert np.allclose(value, _jet.cubic_form(C, theta), rtol=1e-12, atol=1e-12)
    # and at the true maximum (sampled at 20 000 angles: 3e-7 rad apart) for 99 % of random
    # tensors; measured: 0.2 % of them end on the lower of two near-equal lobes (up to 1.6 %
    # below the top), a property of the 32-sample search, not of the kernel
    dense = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    best = _jet.cubic_form(C, dense[None, :]).max(axis=1)
    gap = (best - value) / np.abs(C).sum(1)
    assert np.percentile(gap, 99) < 1e-6 and (gap > 1e-4).mean() < 0.01


def test_tensor_kernels_identical_to_numpy():
    rng = np.random.default_rng(5)
    n = rng.normal(size=(1000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_frame(n)
    from stelaevis.dor import _curvature_kernels as ck
    k1, k2 = ck.tangent_frame(n)
    assert np.array_equal(k1, t1) and np.array_equal(k2, t2)
    II = rng.normal(size=(1000, 3))
    ref = np.empty((1000, 6))
    for k, (i, j) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        ref[:, k] = (II[:, 0] * t1[:, i] * t1[:, j]
                     + II[:, 1] * (t1[:, i] * t2[:, j] + t2[:, i] * t1[:, j])
                     + II[:, 2] * t2[:, i] * t2[:, j])
    assert np.array_equal(_embed6(II, t1, t2), ref)
    # restriction undoes it up to rounding: ~20 operations on |II| <= 5 (normal samples), unit
    # frames: 20 * 1.1e-16 * 5 = 1.1e-14; 1e-12 leaves ~100x
    assert np.allclose(_project6(ref, t1, t2), II, atol=1e-12)


def test_base_blend_identical_to_numpy():
    from stelaevis.dor import _curvature_kernels as ck
    rng = np.random.default_rng(6)
    m, k, nc = 2000, 4, 50
    dd = rng.random((m, k))
    ii = rng.integers(0, nc, (m, k))
    Nc = rng.normal(size=(nc, 3))
    Nc /= np.linalg.norm(Nc, axis=1, keepdims=True)
    ns = rng.normal(size=(m, 3))
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    t1, t2 = tangent_frame(ns)
    Tb = rng.normal(size=(nc, 6))
    eps = 1e-3 * 0.7
    facing = np.stack([Nc[ii[:, j], 0] * ns[:, 0] + Nc[ii[:, j], 1] * ns[:, 1]
                       + Nc[ii[:, j], 2] * ns[:, 2] > 0.3 for j in range(k)], 1)
    assert (~facing).all(axis=1).any()                 # the "nearest cell if none" branch
    w = np.where(facing, 1.0 / (dd + eps), 0.0)
    w[w.sum(axis=1) == 0, 0] = 1.0
    w /= w.sum(axis=1, keepdims=True)
    t = np.zeros((m, 6))
    for j in range(k):
        t += w[:, j, None] * Tb[ii[:, j]]
    out = np.empty((m, 3))
    ck.base_blend(dd, ii, Nc, ns, Tb, t1, t2, eps, out)
    assert np.array_equal(out, _project6(t, t1, t2))


def test_import_stelaevis_does_not_import_numba():
    code = ("import sys, stelaevis, stelaevis.dor.curvatures, stelaevis.cli; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_grid_knn_identical_to_kdtree_or_flags_the_row():
    from stelaevis.dor import _curvature_kernels as ck
    rng = np.random.default_rng(7)
    C = rng.random((3000, 3)) * [40.0, 40.0, 2.0]        # cell centres on a thick sheet
    X = np.vstack([rng.random((5000, 3)) * [40.0, 40.0, 2.0],
                   [[20.0, 20.0, 30.0], [-50.0, 0.0, 0.0]]])   # two far queries
    g = 2.0
    skeys, order, _, lo, dims, _, start = ck.grid_build(C, g)
    dd = np.empty((len(X), 4))
    ii = np.empty((len(X), 4), dtype=np.int64)
    ok = np.empty(len(X), dtype=np.bool_)
    ck.grid_knn(X, C, skeys, order, lo, dims, start, g, 4, dd, ii, ok)
    d_ref, i_ref = cKDTree(C).query(X, k=4)
    assert ok[:5000].mean() > 0.95 and not ok[5000:].any()
    assert np.array_equal(ii[ok], i_ref[ok])
    assert np.array_equal(dd[ok], d_ref[ok])


def test_radius_search_sparse_grid_equals_dense_grid(holed):
    V, _ = holed
    from stelaevis.dor import _curvature_kernels as ck
    far = np.vstack([V, V + [5000.0, 5000.0, 5000.0]])     # 10⁹ cells: binary searches
    assert len(ck.grid_build(far.astype(np.float32), 1.0)[6]) == 0
    assert len(ck.grid_build(V.astype(np.float32), 1.0)[6]) > 0
    a = _jet.ball(V, 1.0, area_per_point=0.16)
    b = _jet.ball(far, 1.0, area_per_point=0.16)
    # the copies do not see each other; the first copy's balls are the same sets, same order
    assert np.array_equal(b.idx[:len(V)], np.where(a.idx == len(V), len(far), a.idx))
    # distances from float32 coordinates centred 4300 mm away: one float32 step there is 5e-4
    assert np.allclose(b.dist[:len(V)], a.dist, rtol=0, atol=2e-3)


@pytest.mark.slow
def test_no_numba_warning_after_open3d_is_loaded():
    code = ("import warnings; from numba.core.errors import NumbaWarning; "
            "warnings.simplefilter('error', NumbaWarning); import open3d.core; "
            "from stelaevis import synthetic as syn; from stelaevis import curvature; "
            "curvature(syn.plane(8.0, spacing=0.5)); import numba; "
            "print(numba.threading_layer())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "NumbaWarning" not in out.stderr
