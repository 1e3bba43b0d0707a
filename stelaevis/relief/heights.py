"""Heights over the base (ALGORITHMS.md §B5 step 2) and their reference levels.

:func:`integrate_heights` turns the base normals into heights by one sparse least-squares problem
over the mesh edges; :func:`rereference` sets the median base height of each connected part to 0
and :func:`local_rereference` subtracts the local base level (slow drift, steps between faces).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import sparse

from stelaevis._core.errors import InvalidParameterError
from stelaevis.relief._mesh import adjacency, normalise
from stelaevis.relief._threads import one_thread
from stelaevis.relief.smoothing import Grid, facing_bucket, smooth_normals
from stelaevis.relief.threshold import base_scatter


def _auto_solver(n: int) -> str:
    """Amg when pyamg is installed, else direct below 600 000 vertices, else cg."""
    try:
        import pyamg  # noqa: F401

        return "amg"
    except ImportError:
        return "direct" if n <= 600_000 else "cg"


#: pyamg's smoothed aggregation as the heights use it: 'local' weighting (a Gershgorin bound
#: instead of an eigenvalue estimate in the prolongation smoother: set-up 10x faster on graph
#: Laplacians, same iterations); the coarsest level (<= 500 unknowns) by sparse LU: the default
#: dense pseudo-inverse (an SVD) takes 1-2 s in a threaded BLAS on a loaded machine, the LU
#: milliseconds
_AMG = {"symmetry": "symmetric", "max_coarse": 500, "smooth": ("jacobi", {"weighting": "local"})}


def _amg_hierarchy(A):
    """The levels of ``pyamg.smoothed_aggregation_solver(A, **_AMG, coarse_solver="splu")``, CSR.

    pyamg makes the coarse operators 1 x 1-block BSR, on which its 'local' prolongation
    smoother calls scipy's pure-Python ``sum_duplicates`` (about 1 s per 1 M fine unknowns) and
    the Gauss-Seidel sweeps run 1.4x slower. The same levels are built here by pyamg's own
    level step, each new coarse operator turned into CSR (the same matrix) before the next
    level is made from it. Should pyamg's internals differ (another version), the public solver
    is used and its levels converted afterwards.
    """
    import pyamg

    ml = None
    try:
        from pyamg.aggregation import aggregation as agg

        A = A.tocsr()
        A.symmetry = "symmetric"
        max_levels, max_coarse, strength = agg.levelize_strength_or_aggregation(
            "symmetric", 10, _AMG["max_coarse"])
        max_levels, max_coarse, aggregate = agg.levelize_strength_or_aggregation(
            "standard", max_levels, max_coarse)
        improve = agg.levelize_smooth_or_improve_candidates(
            (("block_gauss_seidel", {"sweep": "symmetric", "iterations": 4}), None), max_levels)
        smooth = agg.levelize_smooth_or_improve_candidates(_AMG["smooth"], max_levels)
        level = agg.MultilevelSolver.Level()
        level.A, level.B = A, np.ones((A.shape[0], 1))
        levels = [level]
        while len(levels) < max_levels and levels[-1].A.shape[0] > max_coarse:
            k = len(levels) - 1
            if STRENGTH_IN_PLACE and strength[k] == "symmetric":
                # the same strength matrix, made without pyamg's copies
                strength[k] = ("predefined", {"C": _strength(levels[-1].A)})
            agg._extend_hierarchy(levels, strength, aggregate, smooth, improve, False, False)
            strength[k] = None           # (the level's strength matrix is not kept)
            Ac = levels[-1].A.tocsr()
            Ac.symmetry = "symmetric"
            levels[-1].A = Ac
        ml = agg.MultilevelSolver(levels, coarse_solver="splu")
        _symmetric_gs(ml)
    except (AttributeError, ImportError, TypeError, ValueError):
        ml = pyamg.smoothed_aggregation_solver(A, coarse_solver="splu", **_AMG)
    for lvl in ml.levels:
        # CSR operators: the V-cycle's Gauss-Seidel sweeps and transfers about 1.4x faster
        lvl.A = lvl.A.tocsr()
        for op in ("P", "R"):
            if getattr(lvl, op, None) is not None:
                setattr(lvl, op, getattr(lvl, op).tocsr())
    return ml


#: the strength of connection of each level made in place (:func:`_strength`); False: pyamg's
STRENGTH_IN_PLACE = True


def _strength(A):
    """``pyamg.strength.symmetric_strength_of_connection(A, theta=0)`` of a CSR ``A``.

    pyamg's kernel, then the magnitudes scaled by each row's largest in place: pyamg copies
    the matrix twice for these two steps (``abs``, ``scale_rows(copy=True)``), about 1.3 s
    of a 1 M vertex hierarchy's set-up on a cold heap, 0.1-0.2 s warm. The same values
    (the same products, row by row).
    """
    from pyamg import amg_core
    from scipy.sparse._sparsetools import csr_scale_rows

    n = A.shape[0]
    Sp = np.empty_like(A.indptr)
    Sj = np.empty_like(A.indices)
    Sx = np.empty_like(A.data)
    amg_core.symmetric_strength_of_connection(n, 0.0, A.indptr, A.indices, A.data, Sp, Sj, Sx)
    S = sparse.csr_array((Sx, Sj, Sp), shape=A.shape)
    np.abs(S.data, out=S.data)
    top = np.zeros(n, dtype=S.dtype)
    amg_core.maximum_row_value(n, top, S.indptr, S.indices, S.data)
    nz = top != 0
    top[nz] = 1.0 / top[nz]
    csr_scale_rows(n, A.shape[1], S.indptr, S.indices, S.data, top)
    return S


def _rebased(ml, A):
    """The hierarchy ``ml``'s transfers with the Galerkin operators of ``A``, or None.

    ``A`` a matrix of the same size and sparsity as ``ml``'s finest (another diagonal on the
    same graph: the membrane of :func:`base_residual` on the integration's edges). The
    prolongators and restrictions are kept, the coarse operators ``R A P`` made again (0.1-0.3 s
    CPU on 1 M vertices, a new set-up 2.5-3 s), the coarsest by a new sparse LU. None when the
    sizes differ or pyamg lacks the calls.
    """
    A0 = ml.levels[0].A
    if A0.shape != A.shape or A0.nnz != A.nnz:
        return None
    try:
        import copy

        from pyamg.multilevel import MultilevelSolver
        from pyamg.relaxation.smoothing import change_smoothers
    except ImportError:  # pragma: no cover - pyamg's layout of 5.x
        return None
    levels = [copy.copy(lvl) for lvl in ml.levels]
    levels[0].A = A
    for i in range(len(levels) - 1):
        Ac = (levels[i].R @ levels[i].A @ levels[i].P).tocsr()
        Ac.symmetry = "symmetric"
        levels[i + 1].A = Ac
    out = MultilevelSolver(levels, coarse_solver="splu")
    change_smoothers(out, ("block_gauss_seidel", {"sweep": "symmetric"}),
                     ("block_gauss_seidel", {"sweep": "symmetric"}))
    for lvl in out.levels:
        lvl.stelaevis_symmetric_gs = True
    return out


def _vcycle(ml):
    """``ml.aspreconditioner()`` without its residual checks: one V-cycle from zero.

    pyamg's preconditioner runs ``ml.solve(b, maxiter=1, tol=1e-12)``, which computes the
    residual ``b - A x`` and its norm before and after the cycle (two fine-level products and
    three norms per cycle, about a quarter of a V-cycle on the 1 M vertex stela) only to
    return the same ``x`` after one cycle. Here the cycle itself (pyamg's own recursion, or
    with :data:`ZERO_START` :func:`_cycle_from_zero`): the same operator, value for value.
    None when pyamg's internals differ (another version).
    """
    from scipy.sparse.linalg import LinearOperator

    cycle = getattr(ml, "_MultilevelSolver__solve", None)
    if cycle is None or len(ml.levels) < 2:
        return None
    A = ml.levels[0].A
    fast = ZERO_START and _zero_start_ok(ml)

    def matvec(b):
        b = np.ravel(np.asarray(b, dtype=np.float64))
        if fast:
            return _cycle_from_zero(ml, 0, b)
        x = np.zeros_like(b)
        cycle(0, x, b, "V")
        return x

    return LinearOperator(A.shape, matvec, dtype=A.dtype)


#: :func:`_vcycle` runs each level's first Gauss-Seidel sweep knowing that it starts from zero
#: (:func:`_cycle_from_zero`; the same values); False: pyamg's recursion as it is
ZERO_START = True


def _zero_start_ok(ml) -> bool:
    """Whether ``ml``'s levels are those :func:`_cycle_from_zero` knows (CSR, symmetric GS)."""
    for lvl in ml.levels[:-1]:
        if not (sparse.issparse(lvl.A) and lvl.A.format == "csr" and lvl.A.dtype == np.float64
                and getattr(lvl, "R", None) is not None and getattr(lvl, "P", None) is not None
                and getattr(lvl, "stelaevis_symmetric_gs", False)):
            return False
    return getattr(ml, "coarse_solver", None) is not None


def _cycle_from_zero(ml, lvl, b):
    """The V-cycle of pyamg (``MultilevelSolver.__solve``) from ``x = 0`` at level ``lvl``.

    The same steps: presmoothing (one symmetric Gauss-Seidel sweep), residual, restriction,
    the coarser level (from zero, as pyamg starts it), prolongation, postsmoothing. The
    presmoothing's forward sweep starts from zero, so the terms ``A_ij x_j`` of the columns
    ``j > i`` not yet reached are ``A_ij * 0``: :func:`~stelaevis.relief._kernels.
    gauss_seidel_from_zero` leaves them out (adding a signed zero to a sum that never is
    ``-0`` changes nothing: the same values as pyamg's sweep), and runs the backward sweep.
    """
    from stelaevis.relief import _kernels

    level = ml.levels[lvl]
    A = level.A
    x = np.zeros_like(b)
    Ap, Aj = _unsigned(A.indptr), _unsigned(A.indices)
    blocks = _gs_blocks(level)
    if blocks is not None:
        _kernels.gauss_seidel_blocks(Ap, Aj, A.data, x, b, blocks[0], blocks[1], blocks[2],
                                     True)
    else:
        _kernels.gauss_seidel_from_zero(Ap, Aj, A.data, x, b)
    par = _parallel_level(level)
    if par:
        # the residual and its restriction on numba's threads (the same sums, row by row)
        residual = np.empty_like(b)
        _kernels.csr_residual(Ap, Aj, A.data, x, b, residual)
        R = level.R
        coarse_b = np.empty(R.shape[0])
        _kernels.csr_matvec(_unsigned(R.indptr), _unsigned(R.indices), R.data, residual,
                            coarse_b)
    else:
        residual = b - A @ x
        coarse_b = level.R @ residual
    if lvl == len(ml.levels) - 2:
        coarse_x = np.zeros_like(coarse_b)
        coarse_x[:] = ml.coarse_solver(ml.levels[-1].A, coarse_b)
    else:
        coarse_x = _cycle_from_zero(ml, lvl + 1, coarse_b)
    if par:
        P = level.P
        _kernels.csr_matvec_add(_unsigned(P.indptr), _unsigned(P.indices), P.data, coarse_x, x)
    else:
        x += level.P @ coarse_x
    if blocks is not None:
        _kernels.gauss_seidel_blocks(Ap, Aj, A.data, x, b, blocks[0], blocks[1], blocks[2],
                                     False)
    else:
        level.postsmoother(A, x, b)
    return x


#: the V-cycle's smoother on levels of at least :data:`BLOCK_GS_ROWS` rows is a block
#: Gauss-Seidel sweep on numba's threads (:func:`~stelaevis.relief._kernels.
#: gauss_seidel_blocks`): the rows cut into :data:`GS_BLOCKS` contiguous blocks, each swept in
#: row order (forward, then backward, as pyamg's symmetric sweep), the other blocks' columns at
#: their values before the half-sweep. The values depend on the blocks only (not on the number
#: of threads); they differ from the sequential sweep's at the rows next to a block's border,
#: so the preconditioner differs (still symmetric: each half-sweep is the other's transpose)
#: and the heights change within the solver's tolerance. One sweep of the 1 M vertex stela's
#: integration matrix: from zero 15.2 ms wall (31.2 ms CPU) against 29.1 ms sequential, the
#: postsmoothing 16.0 ms against pyamg's 31.7 ms (2026-12-18 15:29 UTC, load 2.4); the CG
#: iterations of its three integrations 6 / 9 / 7 -> 6 / 9 / 8. It needs the second core: in
#: cProfiles of the whole run at load 3.7-4 the sweeps took 7.3 s of the main thread's wall,
#: main's sequential ones 6.6 s (2.2 s at load 1.7). Levels below
#: :data:`BLOCK_GS_ROWS` (the family's 25-90 k vertex members) keep pyamg's sweep. False:
#: pyamg's sequential sweep (main before 2026-12-18 16:00)
BLOCK_GS = True
GS_BLOCKS = 4
BLOCK_GS_ROWS = 100_000


def _gs_blocks(level):
    """``(starts, halo, work)`` of the level's block sweep (:data:`BLOCK_GS`), or None."""
    A = level.A
    n = A.shape[0]
    if not BLOCK_GS or n < BLOCK_GS_ROWS or not _csr64(A):
        return None
    from stelaevis.relief import _kernels

    # (on one thread too: the same values whatever the number of threads)
    known = getattr(level, "stelaevis_gs_blocks", None)
    if known is not None and known[0] is A.indices and known[1] is A.indptr:
        return known[2]
    starts = (np.arange(GS_BLOCKS + 1, dtype=np.int64) * n) // GS_BLOCKS
    halo = _kernels.block_halo(_unsigned(A.indptr), _unsigned(A.indices), starts)
    blocks = (starts, halo, np.zeros(n))
    level.stelaevis_gs_blocks = (A.indices, A.indptr, blocks)
    return blocks


#: the conjugate gradients' products with the fine operator and the V-cycle's residual,
#: restriction and prolongation on levels of at least :data:`PARALLEL_CG_ROWS` rows run on
#: numba's threads (:func:`~stelaevis.relief._kernels.csr_matvec`, ``csr_residual``,
#: ``csr_matvec_add``: scipy's row sums in stored order, one row per thread, so the same
#: values). The Gauss-Seidel sweeps stay sequential (their order is the method). False:
#: scipy's one-thread products (main before 2026-12-18 13:00). :data:`PARALLEL_CG_ROWS` as
#: :data:`~stelaevis.relief.smoothing.PARALLEL_ROWS`: a product of 50 k rows takes about
#: 0.5 ms, less than a parallel region costs on a loaded machine
PARALLEL_CG = True
PARALLEL_CG_ROWS = 200_000


#: the compiled CSR kernels read the index arrays as unsigned views (int32 -> uint32, int64 ->
#: uint64; CSR indices are never negative): numba then drops the negative-index wraparound
#: test of every ``x[Aj[jj]]``. On the 1 M vertex stela's integration matrix, one thread: a
#: product 9.7-10.0 ms CPU against 18.6-23.9 ms with the signed arrays (scipy's 9.9-12.5 ms),
#: the Gauss-Seidel sweep from zero 31.2-31.5 ms against 39.7-42.5 ms (12:55 UTC, load 3.4).
#: The same values. False: the signed arrays
UNSIGNED_INDICES = True


def _unsigned(a: np.ndarray) -> np.ndarray:
    """``a`` (an index array, >= 0) viewed as unsigned (:data:`UNSIGNED_INDICES`)."""
    if not UNSIGNED_INDICES:
        return a
    if a.dtype == np.int32:
        return a.view(np.uint32)
    if a.dtype == np.int64:
        return a.view(np.uint64)
    return a


def _csr64(M) -> bool:
    return (sparse.issparse(M) and M.format == "csr" and M.dtype == np.float64
            and M.indptr.dtype == M.indices.dtype)


def _parallel_level(level) -> bool:
    """Whether the level's products run on numba's threads (:data:`PARALLEL_CG`)."""
    if not PARALLEL_CG or level.A.shape[0] < PARALLEL_CG_ROWS:
        return False
    from stelaevis.relief import _kernels

    return (_kernels.threads() > 1 and _csr64(level.A) and _csr64(getattr(level, "R", None))
            and _csr64(getattr(level, "P", None)))


def _threaded_operator(A):
    """``A`` as a LinearOperator whose products run on numba's threads (:data:`PARALLEL_CG`).

    ``A`` itself where that does not apply (small, not float64 CSR, one thread).
    """
    if not (PARALLEL_CG and A.shape[0] >= PARALLEL_CG_ROWS and _csr64(A)):
        return A
    from scipy.sparse.linalg import LinearOperator

    from stelaevis.relief import _kernels

    if _kernels.threads() <= 1:
        return A

    def matvec(v):
        v = np.ascontiguousarray(np.ravel(v), dtype=np.float64)
        out = np.empty(A.shape[0])
        _kernels.csr_matvec(Ap, Aj, A.data, v, out)
        return out

    Ap, Aj = _unsigned(A.indptr), _unsigned(A.indices)

    return LinearOperator(A.shape, matvec, dtype=A.dtype)


def _symmetric_gs(ml):
    """Set every level's smoothers to one symmetric Gauss-Seidel sweep, and mark them so."""
    from pyamg.relaxation.smoothing import change_smoothers

    change_smoothers(ml, ("block_gauss_seidel", {"sweep": "symmetric"}),
                     ("block_gauss_seidel", {"sweep": "symmetric"}))
    for lvl in ml.levels:
        lvl.stelaevis_symmetric_gs = True


def _amg_cg(ml, b, *, x0, tol, maxiter=500, callback=None, residuals=None):
    """``ml.solve(b, x0=x0, tol=tol, accel="cg", ...)`` with the V-cycle of :func:`_vcycle`.

    pyamg's conjugate gradients preconditioned by one V-cycle, as ``ml.solve`` runs them (the
    same iterates); falls back to ``ml.solve`` where :func:`_vcycle` cannot be built.
    """
    M = _vcycle(ml)
    if M is None:
        return ml.solve(b, x0=x0, tol=tol, accel="cg", maxiter=maxiter, residuals=residuals,
                        callback=callback)
    from pyamg import krylov

    x, _ = krylov.cg(_threaded_operator(ml.levels[0].A), b, x0=x0, tol=tol, maxiter=maxiter,
                     M=M, callback=callback, residuals=residuals)
    return x


def _solve_amg(A, b, *, x0, tol, cache, check, info):
    ml = cache.get("amg")
    if ml is None:
        ml = cache["amg"] = _amg_hierarchy(A)
    res: list[float] = []
    if check is not None:
        check()
    h = _amg_cg(ml, b, x0=x0, tol=tol, maxiter=500, residuals=res,
                callback=None if check is None else (lambda _x: check()))
    info["iterations"] = len(res) - 1
    return h


def _solve_direct(A, b, *, x0, tol, cache, check, info):
    from scipy.sparse.linalg import factorized

    solve = cache.get("lu")
    if solve is None:
        solve = cache["lu"] = factorized(A.tocsc())
    return solve(b)


def _solve_cg(A, b, *, x0, tol, cache, check, info):
    from scipy.sparse.linalg import LinearOperator, cg

    dinv = 1.0 / A.diagonal()
    M = LinearOperator(A.shape, matvec=lambda x: dinv * x)
    count = [0]

    def cb(_):
        count[0] += 1
        if check is not None:
            check()

    h, _ = cg(A, b, x0=x0, rtol=tol, maxiter=20_000, M=M, callback=cb)
    info["iterations"] = count[0]
    return h


#: the linear solvers of :func:`integrate_heights`: ``solve(A, b, *, x0, tol, cache, check,
#: info) -> h`` (``cache`` keeps the factorisation / AMG hierarchy between passes, ``info`` gets
#: the iteration count)
SOLVERS = {"amg": _solve_amg, "direct": _solve_direct, "cg": _solve_cg}


#: from this many edges on, :func:`_rhs` runs the compiled one-pass kernel
COMPILED_EDGES = 100_000


def _rhs(V, E, nB):
    """The right-hand side ``b_i = sum_j <x_i - x_j, n_ij>`` of :func:`integrate_heights`.

    ``b = bincount(E0, -g) + bincount(E1, g)``, ``g = <x_j - x_i, normalise(n_B,i + n_B,j)>``;
    from :data:`COMPILED_EDGES` edges on in one pass over the edges
    (:func:`~stelaevis.relief._kernels.edge_rhs`: the same terms in the same order, no (E, 3)
    temporaries).
    """
    n = len(V)
    if len(E) >= COMPILED_EDGES:
        from stelaevis.relief import _kernels

        return _kernels.edge_rhs(np.ascontiguousarray(E, dtype=np.int64),
                                 np.ascontiguousarray(V, dtype=np.float64),
                                 np.ascontiguousarray(nB, dtype=np.float64), n)
    nij = normalise(nB[E[:, 0]] + nB[E[:, 1]])
    g = np.einsum("ij,ij->i", V[E[:, 1]] - V[E[:, 0]], nij)  # h_j - h_i
    return np.bincount(E[:, 0], weights=-g, minlength=n) + np.bincount(E[:, 1], weights=g,
                                                                        minlength=n)


def _integration_matrix(E, n, areas, eps):
    """``L + eps' M`` of :func:`integrate_heights` (CSR)."""
    W = adjacency(E, n)
    deg = np.asarray(W.sum(axis=1)).ravel()
    epsp = eps * deg.mean() / max(areas.mean(), 1e-300)
    return (sparse.diags(deg + epsp * areas) - W).tocsr()


#: :func:`prepare_solver` builds the integration's matrix and AMG hierarchy in a thread of its
#: own from :data:`PREPARE_VERTICES` vertices on, while the caller computes the base normals
#: (pass 1's smoothings run numba's ``nogil`` kernels): the same matrix and levels, ready
#: when :func:`integrate_heights` needs them. On the 1 M vertex stela the set-up took 1.2 s
#: of one core, pass 1's normals 1.6 s. False: the set-up in the first integration (main
#: before 2026-12-18 13:00)
PREPARE_AMG = True
PREPARE_VERTICES = 200_000


def prepare_solver(E: np.ndarray, n: int, areas: np.ndarray, cache: dict, *,
                   eps: float = 1e-8, solver: str = "auto") -> bool:
    """Start the set-up of :func:`integrate_heights` (``E``, ``areas``, ``eps``) in a thread.

    With the amg solver, from :data:`PREPARE_VERTICES` vertices on (:data:`PREPARE_AMG`):
    the matrix ``cache["A"]`` and the hierarchy ``cache["amg"]`` are made in a worker
    thread (BLAS on one thread there, as in the solve); ``cache["pending"]`` holds its
    future, which :func:`integrate_heights` waits for (an error of the set-up is raised
    there). Returns whether it started.
    """
    if (not PREPARE_AMG or n < PREPARE_VERTICES or "A" in cache or "amg" in cache
            or "pending" in cache):
        return False
    if (solver if solver != "auto" else _auto_solver(n)) != "amg":
        return False
    from concurrent.futures import ThreadPoolExecutor

    def build():
        with one_thread():
            A = _integration_matrix(E, n, areas, eps)
            ml = _amg_hierarchy(A)
        cache["A"], cache["amg"] = A, ml

    pool = ThreadPoolExecutor(1)
    cache["pending"] = pool.submit(build)
    pool.shutdown(wait=False)
    return True


def integrate_heights(
    V: np.ndarray,
    E: np.ndarray,
    nB: np.ndarray,
    areas: np.ndarray,
    *,
    x0: np.ndarray | None = None,
    eps: float = 1e-8,
    tol: float = 1e-6,
    solver: str = "auto",
    cache: dict | None = None,
    check=None,
) -> tuple[np.ndarray, dict]:
    """Heights by global least squares over the edges (§B5 step 2).

    Minimises ``E(h) = sum_edges (h_j - h_i - g_ij)^2 + eps' sum_i A_i h_i^2`` with
    ``g_ij = <x_j - x_i, normalise(n_B,i + n_B,j)>``; normal equations ``(L + eps' M) h = b``,
    ``L = D - W`` the graph Laplacian (unit weights), ``M = diag(A_i)``,
    ``b_i = sum_j <x_i - x_j, n_ij>``, and ``eps' = eps * mean(diag L) / mean(A)`` (so ``eps`` is
    relative; it only fixes the additive constant of each connected part).

    Solvers: ``"amg"`` (pyamg smoothed aggregation as CG preconditioner; O(N) per digit),
    ``"direct"`` (SuperLU, fine up to a few 1e5 vertices), ``"cg"`` (Jacobi-preconditioned CG,
    slow on big meshes); ``"auto"`` takes amg when pyamg is installed, else direct below
    600 000 vertices, else cg.

    ``check()``, if given, is called once per iteration of the iterative solvers (progress /
    cancel: it may raise :class:`~stelaevis._core.errors.Cancelled`).

    Returns
    -------
    h : (N,) heights (mm, arbitrary constant per connected part), and a dict of solver figures.
    """
    n = len(V)
    b = _rhs(V, E, nB)
    cache = {} if cache is None else cache
    pending = cache.pop("pending", None)
    if pending is not None:
        # the matrix and hierarchy that :func:`prepare_solver` is building (in cache then)
        pending.result()
    A = cache.get("A")
    if A is None:
        A = cache["A"] = _integration_matrix(E, n, areas, eps)
    info: dict[str, Any] = {"n": n, "edges": len(E)}
    if solver == "auto":
        solver = _auto_solver(n)
    info["solver"] = solver
    solve = SOLVERS.get(solver)
    if solve is None:
        raise InvalidParameterError(f"solver must be auto, amg, direct or cg, not {solver!r}")
    with one_thread():
        h = solve(A, b, x0=x0, tol=tol, cache=cache, check=check, info=info)
    info["residual"] = float(np.linalg.norm(A @ h - b) / max(np.linalg.norm(b), 1e-300))
    return np.asarray(h, dtype=np.float64), info


def local_rereference(V, normals, h, areas, base, scale, cache, buckets=None, allow=None,
                      recentre=None):
    """Subtract the local base level: Gaussian (scale ``scale``) mean of h over base vertices.

    ``h - sum_j g(x_i - x_j) A_j b_j h_j / sum_j g(x_i - x_j) A_j b_j`` (normalised convolution
    on the voxel grid of :func:`smooth_normals`). It removes what the integration leaves at
    scales above the relief: slow drift on curved or rough bases, and level steps between faces
    joined by sharp edges. Where no base lies within reach (inside a very wide relief) the
    global level (0) is kept.

    ``recentre`` (mesh edges; those of the integration, so no gradient is taken across a
    crease): next to the left-out relief (and an open border or a crease) the mean comes from
    one side and is the level of the support's centre ``x_bar``, not of ``x``; where the heights
    slope across the support (the step ``(sigma^2 / 2) div n`` that smoothed normals leave
    where a flat meets a rounded corner, :func:`~stelaevis.relief.base.base_normals`) it is off
    by the slope times ``|x_bar - x|``. As for the base normals, the level is taken back from
    the centre to the vertex along its own gradient, ``L - grad L . (x_bar - x)``, the shift
    from the summed weights (:func:`~stelaevis.relief.base._support_shift`, with the same
    rate at which the centre follows the vertex). A whole support (shift 0) is left as it
    was, a constant level up to the fade of the regularisation ``eps``. Where the base levels
    on the two sides of a wide relief differ, the mean's blend of them is a ramp that is no
    slope of the base: the correction is therefore kept between 0 and the step that the base's
    own curvature change across the support explains (:func:`_curvature_step`,
    :data:`LEVEL_GATE`), none on a flat or a cylinder. The pipeline passes ``recentre`` with
    :data:`~stelaevis.relief.extraction.RECENTRE_LEVEL` (on): it takes out the closed deer
    stone's strip of false relief between a carving and a flat-to-round transition 4 mm away
    (-0.2 to -0.5 mm over a truth of 0; issue 14).
    """
    key = ("grid-ref", float(scale))
    G = cache.get(key)
    if G is None:
        # the base normals' grid of this scale (base.base_normals' cache), if it is the same
        same = [g for g in cache.values() if isinstance(g, Grid)
                and g.made_for(V, scale, 12_000_000)]
        G = cache[key] = same[0] if same else Grid(V, scale, 12_000_000)
    w = areas * base
    rec = recentre is not None and len(recentre) > 0
    chans = [h * w, w]
    if rec:
        from stelaevis.relief.base import _edge_metric, _support_shift, _vertex_gradient

        known = cache.get("metric")
        if known is not None and known[0] is recentre:
            metric = known[1]
        else:
            metric = _edge_metric(V, recentre)
            cache["metric"] = (recentre, metric)
        nrm = normalise(normals)
        # the third channel: all vertices' weights (the full support, for the recentring);
        # the fourth: the base normals' divergence over the base (:func:`_curvature_step`)
        div = _divergence(recentre, metric, nrm) if LEVEL_GATE else np.zeros_like(w)
        chans += [areas, div * w]
    S = smooth_normals(V, np.stack(chans, axis=1), scale,
                       normals=normals, grid=G,
                       buckets=facing_bucket(normals) if allow is None else buckets, allow=allow)
    den = S[:, 1]
    full = float(np.max(den)) if len(den) else 1.0
    eps = 1e-3 * full
    level = S[:, 0] / (den + eps) * (den / (den + eps))
    if rec and not LEVEL_GATE:
        shift = _support_shift(recentre, metric, nrm * den[:, None], nrm * S[:, 2:3], scale)
        grad = _vertex_gradient(recentre, metric, level)
        level = level - np.einsum("ij,ij->i", grad, shift)
    elif rec:
        lo, hi = _curvature_step(V, G, div, h - level, kb_w=S[:, 3], den=den, full=S[:, 2],
                                 areas=areas, base=base, scale=scale, normals=normals,
                                 buckets=buckets, allow=allow)
        m = hi > lo
        if m.any():
            # the shift and the level's gradient only where the step allows a correction:
            # over the edges at those vertices (their sums there are complete)
            sel = m[recentre[:, 0]] | m[recentre[:, 1]]
            Es, ms = recentre[sel], (metric[0], metric[1][sel])
            shift = _support_shift(Es, ms, nrm * den[:, None], nrm * S[:, 2:3], scale)
            grad = _vertex_gradient(Es, ms, level)
            c = np.einsum("ij,ij->i", grad[m], shift[m])
            level = level.copy()
            level[m] -= np.clip(c, lo[m], hi[m])
    return h - level


#: :func:`local_rereference`: the recentring's correction of the level kept between 0 and the
#: step that the base's own curvature change across the support explains
#: (:func:`_curvature_step`); False: the plain recentring, which extrapolates the Gaussian
#: mean's blend of two base levels beside a wide relief as a slope (the holed
#: stela_cylinder_r300 0.954 -> 0.877; issue 14)
LEVEL_GATE = True


def _curvature_step(V, G, div, resid, *, kb_w, den, full, areas, base, scale, normals,
                    buckets, allow):
    """The bounds ``(lo, hi)`` of the level's recentring: between 0 and the curvature's step.

    Smoothed normals leave heights of ``(sigma^2 / 2) div n`` plus a constant over the base
    (the step where a flat meets a round: :func:`~stelaevis.relief.base.base_normals`), so the
    mean of a one-sided support is off from that of the whole support by
    ``(sigma^2 / 2) (<div n>_base - <div n>_all)``. ``<div n>_base`` is the Gaussian mean of
    the base normals' divergence ``div`` over the base (``kb_w / den``); under the left-out
    relief, whose base normals are an extrapolation (their one-ring divergence spikes by
    100x at its walls), the base's curvature is taken as that mean, and ``<div n>_all`` is the
    Gaussian mean over all vertices of the base's divergence so filled (a second smoothing).
    Where the base's curvature is the same on the support and around the vertex (a cylinder,
    a flat, a wide relief whose two sides stand at different levels) the step is zero and the
    level is not moved; where less than a hundredth of the full support is base (inside a
    relief wider than the kernel) neither; nor where the step is within the base's robust
    height scatter (of ``resid``, the heights less the plain level, over the base): a rough
    base's curvature leaves steps of the order of its heights, and corrections that small
    moved the threshold rows of the open and closed rock panel and deer stone apart (closed
    vs open 0.990 -> 0.981 and 0.987 -> 0.985 without this rule, 0.990 and 0.987 with it).
    """
    b = np.asarray(base, dtype=bool)
    ok = den > 1e-2 * full
    kb = np.where(ok, kb_w / np.maximum(den, 1e-300), 0.0)
    fill = np.where(b, div, kb)
    wf = np.where(b | ok, areas, 0.0)
    S = smooth_normals(V, np.stack([fill * wf, wf], axis=1), scale, normals=normals, grid=G,
                       buckets=facing_bucket(normals) if allow is None else buckets,
                       allow=allow)
    ka = S[:, 0] / np.maximum(S[:, 1], 1e-300)
    step = np.where(ok, 0.5 * scale ** 2 * (kb - ka), 0.0)
    # a step within the base's own height scatter is not told from the curvature of its
    # roughness (whose steps are of the order of its heights)
    step = np.where(np.abs(step) > base_scatter(resid, b), step, 0.0)
    return np.minimum(step, 0.0), np.maximum(step, 0.0)


def _divergence(E, metric, nrm):
    """Per-vertex ``div n`` (1/mm) of unit normals, the trace of their edge Jacobian."""
    from stelaevis.relief import _kernels

    Minv, d = metric
    return _kernels.edge_divergence(np.ascontiguousarray(E, dtype=np.int64), d,
                                    np.ascontiguousarray(nrm, dtype=np.float64), Minv, len(nrm))


def rereference(h, comp, ncomp, base):
    """Subtract, per connected part, the median height of its base vertices (all if unknown)."""
    h = h.copy()
    for c in range(ncomp) if ncomp < 1000 else []:
        sel = comp == c
        ref = sel & base if base is not None else sel
        if ref.sum() < 3:
            ref = sel
        h[sel] -= np.median(h[ref])
    if ncomp >= 1000:  # many tiny parts: vectorised means instead of medians
        ref = np.ones(len(h), bool) if base is None else base
        s = np.bincount(comp[ref], weights=h[ref], minlength=ncomp)
        c = np.bincount(comp[ref], minlength=ncomp)
        h -= (s / np.maximum(c, 1))[comp]
    return h


#: :func:`base_residual` on the integration's hierarchy starts its first solve from zero, not
#: from the heights: ``(L + lam B) h`` is far from ``lam B h`` where the heights have relief
#: (the first residual 19.7 and 1.9 times the right-hand side's norm on the 1 M vertex stela,
#: 1 from zero), 8 -> 7 and 8 -> 6 iterations there, the mask the same, the heights within
#: 2.3e-5 mm (both solves to the same tolerance). False: from the heights
MEMBRANE_FROM_ZERO = True


def base_residual(h, base, E, length, ell, *, solver="auto", check=None, cache=None, W=None,
                  amg=None):
    """The base's own undulation left in the heights, smoothed at ``length`` (mm).

    A membrane fitted to the heights of the ``base`` vertices and stretched over the rest (the
    relief): ``r`` minimises ``sum_edges (r_i - r_j)^2 + lam sum_{i in base} (r_i - h_i)^2``,
    i.e. ``(L + lam B) r = lam B h`` with ``L`` the unit-weight graph Laplacian and
    ``B = diag(base)``. On a regular grid of edge ``ell`` the unit-weight Laplacian is about
    ``-(deg ell^2 / 4) nabla^2``, so ``lam = deg ell^2 / (4 length^2)`` makes the fit a
    screened-Poisson smoothing of length ``length`` on the base (response
    ``1 / (1 + (k length)^2)`` at wavenumber ``k``) and a harmonic interpolation over the relief.
    Subtracting it takes out the roughness of the uncarved surface at wavelengths the base
    scale leaves in the heights, and fills the base level under the relief from its border.

    ``cache`` (a dict, amg solver): the first call keeps its hierarchy and solution there; a
    later call on the same edges and length (other heights, another base) starts from that
    solution and is preconditioned by that hierarchy (conjugate gradients on its own matrix,
    to the same tolerance): the membrane after a third base that moved a few heights.
    ``W``: the adjacency of ``E`` (:func:`~stelaevis.relief._mesh.adjacency`) if known.
    ``amg`` (amg solver): a hierarchy of a matrix on the same edges (the integration's,
    :func:`integrate_heights`' ``cache["amg"]``): its transfers serve with this matrix's own
    coarse operators (:func:`_rebased`), no new set-up; on the 1 M vertex stela 8 iterations
    instead of 7 with its own set-up (1.3 s vs 2.9 s CPU) and, after the third base, 8 instead
    of the 19 preconditioned by the first membrane's hierarchy. The same tolerance (1e-6).
    """
    n = len(h)
    W = adjacency(E, n) if W is None else W
    deg = np.asarray(W.sum(axis=1)).ravel()
    lam = float(deg.mean()) * ell ** 2 / (4.0 * length ** 2)
    wb = lam * base.astype(np.float64) + 1e-9 * lam
    A = (sparse.diags(deg + wb) - W).tocsr()
    rhs = wb * h
    if solver == "auto":
        solver = _auto_solver(n)
    key = (len(E), float(length))
    ml = _rebased(amg, A) if amg is not None and solver == "amg" else None
    if ml is not None:
        x0 = (cache["r"] if cache is not None and cache.get("key") == key
              else np.zeros(n) if MEMBRANE_FROM_ZERO else h)
        with one_thread():
            r = _amg_cg(ml, rhs, x0=np.array(x0, dtype=np.float64), tol=1e-6, maxiter=500,
                        callback=None if check is None else (lambda _x: check()))
        r = np.asarray(r, dtype=np.float64)
        if cache is not None:
            cache.update(key=key, amg=ml, r=r)
        return r
    if cache is not None and solver == "amg" and cache.get("key") == key:
        from scipy.sparse.linalg import cg

        M = _vcycle(cache["amg"])
        M = cache["amg"].aspreconditioner(cycle="V") if M is None else M
        # one BLAS thread, as the integration (relief._threads): 19 iterations on the 1 M
        # vertex stela took 5.3 s CPU with the threaded BLAS, 2.8 s without, at load 3.5
        with one_thread():
            r, _ = cg(A, rhs, x0=cache["r"], rtol=1e-6, maxiter=500, M=M,
                      callback=None if check is None else (lambda _x: check()))
        return np.asarray(r, dtype=np.float64)
    sc: dict = {}
    # warm start: on the base the membrane is close to the heights themselves
    with one_thread():
        r = SOLVERS[solver](A, rhs, x0=np.asarray(h, dtype=np.float64), tol=1e-6, cache=sc,
                            check=check, info={})
    r = np.asarray(r, dtype=np.float64)
    if cache is not None and solver == "amg":
        cache.update(key=key, amg=sc["amg"], r=r)
    return r
