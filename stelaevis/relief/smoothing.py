"""Gaussian smoothing of per-vertex vectors on a voxel grid, and the crease buckets (§B5 steps 0-1).

:func:`smooth_normals` sums area-weighted normals (or any vectors) with Gaussian weights of a
Euclidean scale in O(N + voxels), keeping the far side of thin objects out; :func:`crease_buckets`
finds the faces of a block joined by sharp edges, which are then never smoothed together.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numpy as np
from scipy import ndimage

from stelaevis.relief._mesh import _compiled, normalise, row_norms

TRUNCATE = 4.0                 # Gaussian truncated at 4 sigma


def facing_bucket(N: np.ndarray) -> np.ndarray:
    """Dominant-axis normal bucket 0..5 (axis*2 + positive)."""
    if _compiled(N):
        from stelaevis.relief import _kernels

        return _kernels.facing_bucket(np.ascontiguousarray(N))
    ax = np.argmax(np.abs(N), axis=1)
    pos = N[np.arange(len(N)), ax] > 0
    return ax * 2 + pos.astype(np.int64)


#: grids of at least this many voxels are smoothed, and reads of at least this many vertices
#: done, by the parallel kernels (below, a parallel region costs more than it saves: on a loaded
#: machine a 2-thread region on a small grid took 30x the serial time)
PARALLEL_VOXELS = 1_000_000
PARALLEL_ROWS = 200_000

# per thread: whether its smoothings run the one-thread kernels only (:func:`serial_kernels`)
_LOCAL = threading.local()


@contextlib.contextmanager
def serial_kernels() -> Iterator[None]:
    """Context manager: this thread's smoothings use the one-thread kernels only.

    For smoothings that run in worker threads side by side (the scale-space's ladder,
    :data:`stelaevis.relief.scale.SCALE_THREADS`): the threads themselves use the cores, and
    numba's parallel kernels started from each would oversubscribe them. The same values
    (each parallel kernel gives its serial twin's sums).
    """
    old = getattr(_LOCAL, "serial", False)
    _LOCAL.serial = True
    try:
        yield
    finally:
        _LOCAL.serial = old


def _parallel_here() -> bool:
    """Whether this thread may start numba's parallel kernels (not in :func:`serial_kernels`)."""
    return not getattr(_LOCAL, "serial", False)

#: voxels kept around the vertices' bounding box: the convolution's zero boundary
#: (``mode="constant"``) equals the infinite grid's empty voxels, so no wider margin is needed
MARGIN = 1


def _grid_spec(V: np.ndarray, sigma: float, max_voxels: int):
    """Voxel size, origin and shape of the grid.

    The voxel is sigma/2, enlarged by steps of 15 % while the grid *with a margin of the
    kernel's reach* (4 sigma + 2 voxels) would exceed ``max_voxels`` (the budget as it was
    first set); the grid itself keeps only :data:`MARGIN` voxels around the vertices.
    """
    lo, hi = V.min(axis=0), V.max(axis=0)
    h = sigma / 2.0
    for _ in range(60):
        pad = int(np.ceil(TRUNCATE * sigma / h)) + 2
        shape = np.floor((hi - lo) / h).astype(np.int64) + 2 + 2 * pad
        if int(np.prod(shape)) <= max_voxels:
            break
        h *= 1.15
    shape = np.floor((hi - lo) / h).astype(np.int64) + 2 + 2 * MARGIN
    origin = lo - MARGIN * h
    return h, origin, tuple(int(s) for s in shape)


def _gaussian_weights(sd: float) -> np.ndarray:
    """The normalised 1-D kernel of ``scipy.ndimage.gaussian_filter1d`` (truncated at 4 sd)."""
    r = int(TRUNCATE * float(sd) + 0.5)
    x = np.arange(-r, r + 1)
    phi = np.exp(-0.5 / (sd * sd) * x ** 2)
    return phi / phi.sum()


def _gaussian(g: np.ndarray, sd: float, need=None, out: np.ndarray | None = None,
              work: tuple | None = None) -> np.ndarray:
    """``ndimage.gaussian_filter(g.astype(float32), sd, truncate=4, mode="constant")``, 3-D.

    The same kernel and sums per pass (compiled kernel
    :func:`~stelaevis.relief._kernels.gauss_axis`), computed only near the non-zero input and,
    with ``need`` (three bool grids, see :meth:`Grid.needs`), only at the voxels each pass must
    give: the read-back's voxels for the last pass, those within reach of them along the last
    pass's axis for the second, and so on (the rest is left zero). The passes run along the
    axes in ``need.order`` (:meth:`Grid.needs` puts the surface's thin axis first, so that the
    dilated masks of the first two passes stay thin); without ``need`` along 0, 1, 2 as scipy
    does. Another order rounds the float32 passes differently (relative 6e-8 per pass), the
    sums are the same. ``g`` float64 or float32; the result (float32) in ``out`` (zero on
    entry; a new grid if None). ``work``: two float32 grids of ``g``'s shape, zero on entry,
    for the first two passes' results (else fresh grids); they are left written.
    """
    from stelaevis.relief import _kernels

    w = _gaussian_weights(sd)
    big = g.size >= PARALLEL_VOXELS and _parallel_here()
    masked = need is not None
    masks = need if masked else (_NO_MASK,) * 3
    order = getattr(need, "order", (0, 1, 2))
    # the needed voxels' ranges along axis 2, if known (:data:`NEED_RANGES`)
    rng = getattr(need, "ranges", None) if masked else None
    run = _kernels.gauss_axis if big else _kernels.gauss_axis_serial
    mrun = _kernels.gauss_axis_masked if big else _kernels.gauss_axis_masked_serial
    src = g
    for i in range(3):
        # fresh zero grids (calloc): the passes write only what they compute
        if i == 2 and out is not None:
            dst = out
        elif work is not None:
            dst = work[i]
        else:
            dst = np.zeros(g.shape, dtype=np.float32)
        if rng is not None and rng[i] is not None:
            mrun(src, dst, w, masks[i], rng[i])
        else:
            run(src, dst, w, order[i], masks[i], masked)
        src = dst
    return src


#: the masks' dilations of a grid of at least :data:`PARALLEL_VOXELS` voxels on numba's threads,
#: one line each (:func:`~stelaevis.relief._kernels.dilate_axis_parallel`: the same voxels;
#: on the 1 M vertex stela 1.0 s of one core in all, cProfile of main at 12:25 UTC);
#: False: one thread (main before 2026-12-18 13:00)
PARALLEL_DILATE = True


def _dilate(src: np.ndarray, dst: np.ndarray, r: int, axis: int) -> None:
    """``dst`` = ``src`` dilated by ``r`` voxels along ``axis`` (:data:`PARALLEL_DILATE`)."""
    from stelaevis.relief import _kernels

    if PARALLEL_DILATE and src.size >= PARALLEL_VOXELS and _parallel_here():
        _kernels.dilate_axis_parallel(src, dst, r, axis)
    else:
        _kernels.dilate_axis(src, dst, r, axis)


class _Need(tuple):
    """The three need masks of :meth:`Grid.needs` ``(n1, n2, n3)`` and their passes' axes.

    ``ranges``: per mask whose pass runs along axis 2, each line's needed range
    (:func:`~stelaevis.relief._kernels.need_ranges`); None for the others (or all).
    """

    order: tuple = (0, 1, 2)
    ranges: tuple | None = None


#: the Gaussian passes in the order that keeps their masks smallest (:meth:`Grid.needs`);
#: False: along axes 0, 1, 2 (scipy's order)
PASS_ORDER = True
#: the masked pass along axis 2 (the contiguous one) reads each line only within reach of its
#: needed voxels and adds the taps along them at once
#: (:func:`~stelaevis.relief._kernels.gauss_axis_masked`; the same values; on the 1 M vertex
#: stela at 8 mm 23 ms against 34 ms, one thread). False: the line-by-line pass
#: (:func:`~stelaevis.relief._kernels.gauss_axis`). Along axes 0 and 1 the same scheme
#: (taps along axis 2 at once) was slower (36 against 22 ms): not used there
NEED_RANGES = True


_NO_MASK = np.zeros((1, 1, 1), dtype=np.bool_)

#: a whole grid of at least :data:`PARALLEL_VOXELS` voxels keeps its splat's and first two
#: Gaussian passes' grids between its columns and calls, zeroed before each column
#: (``fill(0)``), instead of fresh ``np.zeros`` grids each time, whose first writes map and
#: zero their pages anew (on the 1 M vertex stela's 6.4 mm grid, 8.6 M voxels, one column
#: 0.14-0.19 s against 0.18-0.22 s). The same sums. False: fresh grids
REUSE_GRIDS = True


class Grid:
    """Voxel grid of one Gaussian scale: each vertex's lower corner voxel and position in it.

    Splat (trilinear, float64 sums), separable Gaussian (float32) and trilinear read-back run in
    compiled kernels (:mod:`stelaevis.relief._kernels`) that compute the tent weights on the fly.
    """

    def __init__(self, V: np.ndarray, sigma: float, max_voxels: int):
        # what the grid was made for (:meth:`made_for`)
        self._made = (V, float(sigma), int(max_voxels))
        h, origin, shape = _grid_spec(V, float(sigma), max_voxels)
        self.h, self.shape = h, shape
        self.nvox = int(np.prod(shape))
        # Gaussian of the grid: splat + gather add 2 tents of variance h^2/6 per axis
        self.sg = np.sqrt(max(sigma ** 2 - h ** 2 / 3.0, (0.25 * sigma) ** 2)) / h
        from stelaevis.relief import _kernels

        V = np.ascontiguousarray(V, dtype=np.float64)
        self.i0 = np.empty(V.shape, dtype=np.int64)
        self.f = np.empty(V.shape)
        _kernels.locate(V, np.asarray(origin, dtype=np.float64), float(h), self.i0, self.f)
        self._all = np.arange(len(V), dtype=np.int64)
        self._zero = np.zeros(3, dtype=np.int64)
        self._need = None
        # the passes' axes on the whole grid (:meth:`needs`), set by its first read
        self._order = None
        # the splat's and the first two passes' grids of a big whole grid, kept between its
        # columns and calls (:data:`REUSE_GRIDS`), and whether they are zero now
        self._work = None
        self._work_clean = False

    def made_for(self, V: np.ndarray, sigma: float, max_voxels: int) -> bool:
        """Whether this grid is ``Grid(V, sigma, max_voxels)`` (the same array ``V``)."""
        v, s, m = self._made
        return v is V and s == float(sigma) and m == int(max_voxels)

    @property
    def base(self) -> np.ndarray:
        """Flat index of every vertex's lower corner voxel (N,)."""
        i0 = self.i0
        return np.ravel_multi_index((i0[:, 0], i0[:, 1], i0[:, 2]), self.shape)

    def needs(self, rows: np.ndarray, lo: np.ndarray, shape: tuple) -> tuple:
        """The voxels each Gaussian pass must give for a read-back at ``rows``.

        Three bool grids of ``shape`` (offset ``lo``): the 8 corners of the rows' voxels (the
        last pass), those dilated by the kernel's radius along the last pass's axis (the second
        pass), then along the second pass's axis (the first). With :data:`PASS_ORDER` the last
        pass runs along the axis whose dilation of the corners is smallest, the second along
        the next: on a scanned face in its bounding box the first pass then runs along the
        face's thin axis, and the masks of the first two passes stay about as thin as the
        face (on the 1 M vertex stela at 8 mm: 1.8 M voxels computed in all instead of
        4.9 M). On the whole grid that order is chosen once, from all its vertices (a read at
        some rows uses the same order); a cropped sub-grid (a block's side) chooses its own.
        Returned as a tuple ``(n1, n2, n3)`` whose ``order`` gives the passes' axes and
        ``ranges`` each line's needed range (:data:`NEED_RANGES`).
        """
        from stelaevis.relief import _kernels

        r = int(TRUNCATE * float(self.sg) + 0.5)
        n3 = np.zeros(shape, dtype=np.bool_)
        _kernels.corners(self.i0, rows, lo, n3)
        whole = tuple(shape) == tuple(self.shape) and not np.any(lo)
        if PASS_ORDER and whole and self._order is None and rows is not self._all:
            # the whole grid's order: that of all its vertices (then the same for every read)
            self._need = self.needs(self._all, self._zero, self.shape)
            self._order = self._need.order
        if PASS_ORDER and whole and self._order is not None:
            a1, a2, a3 = self._order
            n2 = np.empty_like(n3)
            _dilate(n3, n2, r, a3)
        elif PASS_ORDER:
            grown = []
            for ax in range(3):
                d = np.empty_like(n3)
                _dilate(n3, d, r, ax)
                grown.append((int(np.count_nonzero(d)), ax, d))
            grown.sort(key=lambda t: (t[0], t[1]))
            (_, a3, n2), (_, a2, _), (_, a1, _) = grown
            if whole:
                self._order = (a1, a2, a3)
        else:
            a1, a2, a3 = 0, 1, 2
            n2 = np.empty_like(n3)
            _dilate(n3, n2, r, a3)
        n1 = np.empty_like(n3)
        _dilate(n2, n1, r, a2)
        need = _Need((n1, n2, n3))
        need.order = (a1, a2, a3)
        if NEED_RANGES:
            need.ranges = tuple(_kernels.need_ranges(m) if ax == 2 else None
                                for m, ax in zip(need, need.order, strict=True))
        return need

    def _convolve(self, X: np.ndarray, rows: np.ndarray, lo: np.ndarray, shape: tuple,
                  need=None):
        """Splat the columns of ``X`` (rows ``rows``) on a grid of ``shape`` at ``lo``; smooth.

        Returns ``(grids (C, *shape) float32, used (C,) bool)``; an all-zero column gives a zero
        grid (not smoothed). ``need``: the voxels to give (:meth:`needs`), else all.
        """
        from stelaevis.relief import _kernels

        nc = X.shape[1]
        grids = np.zeros((nc, *shape), dtype=np.float32)
        used = np.zeros(nc, dtype=np.bool_)
        whole = tuple(shape) == tuple(self.shape) and not np.any(lo)
        reuse = REUSE_GRIDS and whole and self.nvox >= PARALLEL_VOXELS
        for k in range(nc):
            x = np.ascontiguousarray(X[:, k], dtype=np.float64)
            if not (x.any() if rows is self._all else x[rows].any()):
                continue
            work = None
            if reuse:
                work = self._workspace()
                acc = work[0]
            else:
                acc = np.zeros(shape, dtype=np.float64)    # calloc: only touched pages are used
            nt = _kernels.threads() if len(rows) >= PARALLEL_ROWS and _parallel_here() else 1
            if nt > 1 and acc.size >= PARALLEL_VOXELS:
                # one slab of the grid per thread (the same sums, :func:`splat_slabs`)
                _kernels.splat_slabs(self.i0, self.f, x, rows, lo, acc, nt)
            else:
                _kernels.splat(self.i0, self.f, x, rows, lo, acc)
            _gaussian(acc, self.sg, need, out=grids[k], work=None if work is None else work[1:])
            self._work_clean = False
            used[k] = True
        return grids, used

    def _workspace(self) -> tuple:
        """The whole grid's splat (float64) and two pass grids (float32), all zero."""
        if self._work is None:
            self._work = (np.zeros(self.shape, dtype=np.float64),
                          np.zeros(self.shape, dtype=np.float32),
                          np.zeros(self.shape, dtype=np.float32))
        elif not self._work_clean:
            for a in self._work:
                a.fill(0)
        self._work_clean = True
        return self._work

    def _gather(self, grids, used, rows: np.ndarray, lo: np.ndarray) -> np.ndarray:
        from stelaevis.relief import _kernels

        out = np.zeros((len(rows), grids.shape[0]))
        if len(rows) and used.any():
            run = (_kernels.gather if len(rows) >= PARALLEL_ROWS and _parallel_here()
                   else _kernels.gather_serial)
            run(self.i0, self.f, grids, used, rows, lo, out)
        return out

    def convolve(self, X: np.ndarray):
        """Separable Gaussian convolution of the splatted vectors ``X`` on the grid.

        Only the voxels that a read-back at the grid's vertices uses are computed (the others
        are zero): read the result with :meth:`gather`.
        """
        if self._need is None:
            self._need = self.needs(self._all, self._zero, self.shape)
        return self._convolve(X, self._all, self._zero, self.shape, self._need)

    def convolve_gather_cropped(self, X: np.ndarray, src: np.ndarray,
                                dst: np.ndarray) -> np.ndarray:
        """Sums of the vectors of rows ``src``, read at rows ``dst``.

        Sums of the vectors of rows ``src`` only, read at rows ``dst``, on the sub-grid
        around ``src`` (a side of a block is a thin slab of the block's bounding box).
        """
        out = np.zeros((len(dst), X.shape[1]))
        if len(src) == 0 or len(dst) == 0:
            return out
        reach = int(np.ceil(TRUNCATE * self.sg)) + 1
        shape = np.array(self.shape)
        src = np.asarray(src, dtype=np.int64)
        lo = np.maximum(self.i0[src].min(axis=0) - reach, 0)
        hi = np.minimum(self.i0[src].max(axis=0) + 2 + reach, shape)
        sub = tuple(int(v) for v in hi - lo)
        ins = np.all((self.i0[dst] >= lo) & (self.i0[dst] + 1 < hi), axis=1)
        d = np.asarray(dst, dtype=np.int64)[ins]
        lo = lo.astype(np.int64)
        grids, used = self._convolve(X, src, lo, sub, self.needs(d, lo, sub))
        out[ins] = self._gather(grids, used, d, lo)
        return out

    def within_reach(self, src: np.ndarray) -> np.ndarray:
        """The vertices whose sums a change of the vectors of ``src`` (bool, N) can change.

        A vertex ``j`` is splatted to the 8 corners of its voxel ``i0_j``, the grid convolved
        with a kernel of ``r = int(4 sg + 0.5)`` voxels per axis (:data:`TRUNCATE`) and read
        back at the 8 corners of ``i0_i``: ``j`` reaches ``i`` only when ``|i0_i - i0_j| <= r + 1``
        on every axis. Returns that set (bool, N): beyond it the sums are those without the
        change, term by term.
        """
        r = int(TRUNCATE * float(self.sg) + 0.5) + 1
        idx = np.flatnonzero(src)
        out = np.zeros(len(self.i0), dtype=bool)
        if not len(idx):
            return out
        lo = np.maximum(self.i0[idx].min(axis=0) - r, 0).astype(np.int64)
        hi = np.minimum(self.i0[idx].max(axis=0) + r + 1, np.array(self.shape))
        sub = tuple(int(v) for v in hi - lo)
        a = np.zeros(sub, dtype=np.bool_)
        k = self.i0[idx] - lo
        a[k[:, 0], k[:, 1], k[:, 2]] = True
        bgrid = np.empty_like(a)
        for ax in range(3):
            _dilate(a, bgrid, r, ax)
            a, bgrid = bgrid, a
        k = self.i0 - lo
        ins = np.all((k >= 0) & (k < np.array(sub)), axis=1)
        out[ins] = a[k[ins, 0], k[ins, 1], k[ins, 2]]
        return out

    def gather(self, grids, rows: np.ndarray | None = None) -> np.ndarray:
        """Read the convolved ``grids`` (from :meth:`convolve`) back at the vertices."""
        g, used = grids
        rows = self._all if rows is None else np.asarray(rows, dtype=np.int64)
        return self._gather(g, used, rows, self._zero)


def smooth_normals(
    V: np.ndarray,
    vectors: np.ndarray,
    sigma: float,
    *,
    normals: np.ndarray | None = None,
    max_voxels: int = 12_000_000,
    grid: Grid | None = None,
    buckets: np.ndarray | None = None,
    allow: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """Gaussian-weighted sums ``S(x_i) = sum_j g_sigma(|x_i - x_j|) v_j`` for every vertex.

    Parameters
    ----------
    V : (N, 3) vertices, mm.
    vectors : (N, 3) per-vertex vectors, typically area x unit normal (zero to leave a vertex
        out of the smoothing).
    sigma : float
        Gaussian scale in mm (Euclidean, in 3-D).
    normals : (N, 3), optional
        Unit vertex normals (fallback where the smoothed sum vanishes). Vertices are put in six
        buckets by the dominant axis of their *smoothed* normal; where two opposite buckets come
        within ``4 sigma`` of each other, each one's contribution is subtracted from the other's
        sums, which keeps the far side of a thin object out (the facing walls of a groove share
        their face's bucket and are kept). Default: ``vectors`` themselves.
    max_voxels : int
        Grid budget; the voxel is enlarged beyond ``sigma / 2`` when the bounding box needs more.
    grid : optional
        A grid built for these vertices and this sigma (reused between passes).
    buckets : (N,) int, optional
        Facing buckets 0..5 to use instead of those of the smoothed ``vectors`` (needed when
        the vectors are not normals, e.g. heights and weights).
    allow : (6, 6) bool, optional
        Crease-aware smoothing (with ``buckets``): a vertex of bucket ``p`` sums only the
        vertices of the buckets ``q`` with ``allow[p, q]`` (one grid convolution per bucket
        present). :func:`crease_buckets` builds it so that the faces of a block joined by a
        sharp edge never mix, while a smooth surface that turns across buckets (a cylinder)
        still does.
    rows : (M,) int, optional
        Read the sums back at these vertices only (the sums of all vertices, the same terms as
        the full call; the grid computed only where the read-back needs it). Without ``allow``
        the far-side subtraction (below) is not made: the caller checks that no two opposite
        buckets are present (:func:`~stelaevis.relief.base.base_normals`).

    Returns
    -------
    (N, 3) unnormalised sums (normalise them to get the base normals); (M, 3) with ``rows``.

    Notes
    -----
    The vectors are splatted trilinearly onto a voxel grid of size ``h = sigma / 2``, the grid is
    convolved with a separable Gaussian of ``sigma_g^2 = sigma^2 - h^2 / 3`` (the kernel and
    sums of ``scipy.ndimage.gaussian_filter``, float32, in the compiled kernels of
    :mod:`stelaevis.relief._kernels`, computed only at the voxels read back) and read back
    trilinearly at the vertices. Splat and read-back are each a tent kernel
    of variance ``h^2 / 6`` per axis, so the effective kernel has variance ``sigma^2`` per axis and
    is Gaussian to second order; the cost is O(N + voxels) whatever ``sigma`` is (a direct sum
    over a 10 mm ball at 0.5 mm spacing would touch ~5000 neighbours per vertex). Measured
    against the exact sum on the 20 mm raised square (sigma = 8 mm): normals within 0.1 degree
    (mean 0.01 degree), plateau heights equal to 1e-3 mm.
    """
    V = np.asarray(V, dtype=np.float64)
    X = np.asarray(vectors, dtype=np.float64)
    Nn = X if normals is None else np.asarray(normals, dtype=np.float64)
    G = grid if grid is not None else Grid(V, sigma, max_voxels)
    if rows is not None:
        return _sums_at(G, X, np.asarray(rows, dtype=np.int64), buckets, allow)
    if allow is not None and buckets is not None and not np.all(allow):
        b = np.asarray(buckets, dtype=np.int64)
        S = np.zeros_like(X)
        for q in np.flatnonzero(np.bincount(b, minlength=6) > 0):
            dst = np.flatnonzero(allow[b, q])
            if len(dst) == 0:
                continue
            S[dst] += G.convolve_gather_cropped(X, np.flatnonzero(b == q), dst)
        return S
    S = G.gather(G.convolve(X))
    # far side of thin objects: subtract the opposite-facing bucket where it comes close. The
    # buckets follow the smoothed normals (not the raw ones), so the facing walls of a groove
    # stay in their face's bucket; only sheets facing away from each other are separated.
    if buckets is None:
        b = facing_bucket(np.where(row_norms(S)[:, None] > 0, S, Nn))
    else:
        b = np.asarray(buckets, dtype=np.int64)
    present = np.bincount(b, minlength=6) > 0
    reach = int(np.ceil(TRUNCATE * G.sg))
    for bb in (0, 2, 4):
        opp = bb + 1
        if not (present[bb] and present[opp]):
            continue
        base = G.base
        occ_b = np.zeros(G.nvox, dtype=bool)
        occ_b[base[b == bb]] = True
        occ_o = np.zeros(G.nvox, dtype=bool)
        occ_o[base[b == opp]] = True
        near = ndimage.binary_dilation(occ_b.reshape(G.shape), iterations=reach)
        if not (near.ravel() & occ_o).any():
            continue
        for src, dst in ((bb, opp), (opp, bb)):
            rows = np.flatnonzero(b == dst)
            S[rows] -= G.gather(G.convolve(X * (b == src)[:, None]), rows)
    return S


def _sums_at(G: Grid, X: np.ndarray, rows: np.ndarray, buckets, allow) -> np.ndarray:
    """The sums of :func:`smooth_normals` read at ``rows`` only (see its ``rows``)."""
    if allow is not None and buckets is not None and not np.all(allow):
        b = np.asarray(buckets, dtype=np.int64)
        S = np.zeros((len(rows), X.shape[1]))
        br = b[rows]
        for q in np.flatnonzero(np.bincount(b, minlength=6) > 0):
            dst = np.flatnonzero(allow[br, q])
            if len(dst):
                S[dst] += G.convolve_gather_cropped(X, np.flatnonzero(b == q), rows[dst])
        return S
    grids = G._convolve(X, G._all, G._zero, G.shape, G.needs(rows, G._zero, G.shape))
    return G._gather(*grids, rows, G._zero)


def crease_buckets(
    V: np.ndarray,
    E: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    sigma: float,
    *,
    angle: float = 30.0,
    grid: Grid | None = None,
    full: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Normal buckets and which of them may be smoothed together (sharp edges of a block).

    Every vertex goes to one of six buckets by the dominant axis of its normal smoothed at
    ``sigma`` (so relief walls stay with their face). The band along a sharp edge, whose
    smoothed normals lean over to the side (a face tilted 30 degrees towards a perpendicular
    side), then goes to the bucket whose one-bucket normal matches its own normals
    (:func:`_band_to_face`), so that the buckets meet at the edge itself. Each bucket is then
    smoothed on its own; across the mesh edges that join two buckets ``p`` and ``q`` the angle
    between the two one-bucket normals is measured, and when its median exceeds ``angle``
    degrees the edge between the buckets is a crease: ``allow[p, q] = False``. On a block with
    90 degree edges the front, sides and back are then separate patches; on a smooth surface
    that turns across buckets (a cylinder) the one-bucket normals agree across the bucket
    border and the buckets keep mixing (and the buckets of the first step are returned).
    Opposite buckets never mix (the far side of a thin object).

    Returns
    -------
    buckets : (N,) int 0..5, and ``allow`` (6, 6) bool, or None when no crease was found (the
    plain smoothing applies).
    """
    vec = normals * areas[:, None]
    G = grid if grid is not None else Grid(V, sigma, 12_000_000)
    S = full if full is not None else smooth_normals(V, vec, sigma, normals=normals, grid=G)
    b = facing_bucket(np.where(row_norms(S)[:, None] > 0, S, normals))
    cross = b[E[:, 0]] != b[E[:, 1]]
    if not cross.any():
        return b, None
    # the band along a sharp edge goes to the face it belongs to before the buckets are
    # compared: at ``sigma`` the smoothed normals of a face tilted towards the edge lean over
    # to the side, so its edge band takes the side's bucket and the angle measured across the
    # bucket border is then that between "band + side" and the face's interior, not the edge's
    b0 = b
    b = _band_to_face(V, E, vec, normals, b, G, np.ones((6, 6), dtype=bool))
    own = normalise(smooth_normals(V, vec, sigma, grid=G, buckets=b,
                                    allow=np.eye(6, dtype=bool)))
    cross = b[E[:, 0]] != b[E[:, 1]]
    Ec = E[cross]
    cosang = np.einsum("ij,ij->i", own[Ec[:, 0]], own[Ec[:, 1]])
    p, q = b[Ec[:, 0]], b[Ec[:, 1]]
    key = np.minimum(p, q) * 6 + np.maximum(p, q)
    allow = np.ones((6, 6), dtype=bool)
    for k in range(6):
        allow[2 * (k // 2) + (1 - k % 2), k] = False   # opposite buckets
    found = False
    lim = np.cos(np.radians(angle))
    for kk in np.unique(key):
        med = float(np.median(cosang[key == kk]))
        if med < lim:
            allow[kk // 6, kk % 6] = allow[kk % 6, kk // 6] = False
            found = True
    if not found:
        return b0, None
    # vertices of the crease band: the bucket whose one-bucket normal (with support there)
    # agrees best with the vertex's own normal (a side vertex next to the top edge whose
    # smoothed normal leaned to the top would otherwise be integrated with the top)
    b = _band_to_face(V, E, vec, normals, b, G, ~allow)
    return b, allow


def _band_to_face(V, E, vec, normals, b, G, across):
    """Move the vertices of a band to the bucket whose one-bucket normal matches their own.

    For each vertex, each bucket ``q`` with ``across[b, q]`` (and its own) that has support
    there (a smoothed area at least a tenth of the largest) is scored by the cosine between its
    one-bucket smoothed normal and the vertex's own normal; the best wins, kept only where it
    joins that bucket's vertices (:func:`connected_to_bucket`: carving walls stay with their
    face).
    """
    present = np.flatnonzero(np.bincount(b, minlength=6) > 0)
    Sq = np.zeros((len(present), len(V), 3))
    for k, q in enumerate(present):
        Sq[k] = G.convolve_gather_cropped(vec, np.flatnonzero(b == q), np.arange(len(V)))
    mag = np.linalg.norm(Sq, axis=2)
    score = np.einsum("kij,ij->ki", Sq, normals) / np.maximum(mag, 1e-300)
    ok = (mag >= 0.1 * mag.max(axis=0)) & across[b][:, present].T
    ok[np.searchsorted(present, b), np.arange(len(V))] = True
    score[~ok] = -np.inf
    return connected_to_bucket(b, present[np.argmax(score, axis=0)], E)


def connected_to_bucket(old: np.ndarray, new: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Keep a vertex's new bucket only where it joins that bucket's own vertices.

    ``new`` moves the vertices of a crease band to the face whose normal they match. A vertex
    keeps its move only when a mesh path through vertices moved to (or already in) the same
    bucket joins it to a vertex that was in that bucket before: the band along a block's edge.
    The steep walls of a carving or a raised letter on the face, whose own normals also match a
    nearby side, are surrounded by the face's base and stay with the face (else they are cut
    out of the face's integration and come out as false relief).
    """
    from scipy.sparse import coo_matrix, csgraph

    moved = new != old
    if not moved.any():
        return new
    n = len(old)
    same = new[E[:, 0]] == new[E[:, 1]]
    Es = E[same]
    W = coo_matrix((np.ones(len(Es)), (Es[:, 0], Es[:, 1])), shape=(n, n))
    _, lab = csgraph.connected_components(W, directed=False)
    anchored = np.zeros(lab.max() + 1, dtype=bool)
    anchored[lab[new == old]] = True
    return np.where(anchored[lab], new, old)
