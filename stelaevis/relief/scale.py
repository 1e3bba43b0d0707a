"""The base scale chosen from the data: a scale-space of the relief height (issue 14).

For a ladder of scales ``sigma_k = sqrt(2)^k`` mm (from three edge lengths up) the one-pass
relief height over a Gaussian-smoothed base,

    ``h_k(x) = <x - mu_k(x), n_k(x)>``,  ``mu_k`` = Gaussian (``sigma_k``) mean position,
    ``n_k`` = normalised Gaussian mean of the area-weighted normals,

is computed on the voxel grid of :func:`~stelaevis.relief.smoothing.smooth_normals` (for big
meshes on an area-reweighted random subset of at most 100 k vertices), crease-aware, and only
over vertices farther than ``sigma_k`` from an open border or a sharp crease. A smooth base
adds ``c sigma^2`` (its curvature); since ``sigma_k^2 = 2 sigma_{k-1}^2`` the extrapolation
``r_k = 2 h_{k-1} - h_k`` removes it. While ``sigma_k`` is below the half-width of the widest
relief element ``r_k`` still changes from one scale to the next (the element's interior is taken
for base); once the relief is resolved it settles. The change ratio

    ``c_k = rms(r_k - r_{k-1}) / rms(r_k - median(r_k))``

(area-weighted, over the vertices of the largest departures, 10 % of the area, so that the
base's roughness does not set it) falls; the base scale is where ``c_k`` first falls below 0.1
(:data:`SETTLED`, interpolated in ``log sigma`` between the two ladder steps), else the scale of
the smallest ``c_k``. The extraction itself does not extrapolate, so its heights carry the
curvature term ``c sigma_k^2 = 2 (h_k - h_{k-1})``. The last ladder step before that term's
robust spread over the base (all but the largest departures, 25 % of the area) exceeds the
spread of ``r_k`` there (the base's own roughness and noise) is returned as
``curvature_cap_mm``: ``extract_relief`` falls back to it when the chosen scale finds no
relief (a strongly curved or bumpy base whose curvature swamps the carvings). The scale is
clipped to ``[3 l, diag / 5]``. The ladder, the ratios, both spreads, the cap and the choice
are returned for ``relief_info``.
"""

from __future__ import annotations

import numpy as np

from stelaevis.relief._mesh import normalise, row_norms
from stelaevis.relief.smoothing import Grid, facing_bucket, smooth_normals

#: vertices used by the scale-space (a random, area-reweighted subset beyond this)
MAX_SAMPLES = 100_000
#: at scale sigma only vertices farther than EDGE_K sigma from a border or crease count
EDGE_K = 1.0
#: the scale is capped where the base's curvature term spreads this many times more than its
#: roughness
CURVATURE_K = 1.0
#: ... over the base: all but the largest departures, this fraction of the area (the relief and
#: the neighbourhood whose heights it moves)
BASE_TOP = 0.25
#: the relief has settled when it changes by less than this fraction over one sqrt(2) step
SETTLED = 0.1


#: the ladder's scales computed in this many threads side by side (each scale's smoothings on
#: numba's one-thread kernels, :func:`~stelaevis.relief.smoothing.serial_kernels`) from
#: :data:`THREAD_SAMPLES` samples on, when numba has that many threads: the scales are
#: independent and each gives the same heights in any thread (so the same scale). The ladder's
#: small scales have the big grids, and there only the Gaussian passes ran on both cores; the
#: splats, masks, read-backs and the numpy steps ran on one (on the 1 M vertex stela the
#: two threads 2.5 s CPU each, 12:48 UTC, load 3.5). 1: one scale after the other,
#: each with the parallel kernels where its grid is big (main before 2026-12-18 13:00).
#: :data:`THREAD_SAMPLES` is :data:`MAX_SAMPLES`: on smaller meshes (the family's 25-90 k
#: vertex members) the smoothings are small and the two threads mostly passed the GIL to and
#: fro; on the loaded machine (load 3.3) the closed coin took 22.0 s wall (16.2 s CPU) with
#: 20 k against main's 13.5 s (13.4 s)
SCALE_THREADS = 2
THREAD_SAMPLES = 100_000


def _scale_height(X, Nn, w, s, bk, allow) -> np.ndarray:
    """The one-pass heights ``h_k = <x - mu_k, n_k>`` of the samples at the scale ``s``."""
    G = Grid(X, s, 12_000_000)
    kw = {"buckets": bk, "allow": allow} if allow is not None else {}
    nS = smooth_normals(X, Nn * w[:, None], s, normals=Nn, grid=G, **kw)
    b = facing_bucket(np.where(row_norms(nS)[:, None] > 0, nS, Nn))
    kw = kw or {"buckets": b}
    mu = smooth_normals(X, X * w[:, None], s, grid=G, **kw)
    den = smooth_normals(X, np.column_stack([w, np.zeros_like(w), np.zeros_like(w)]), s,
                         grid=G, **kw)[:, 0]
    ok = den > 1e-12 * max(float(den.max()), 1e-300)
    mu = np.where(ok[:, None], mu / np.where(ok, den, 1.0)[:, None], X)
    return np.einsum("ij,ij->i", X - mu, normalise(nS))


def _serial_worker():
    """Initialiser of the ladder's worker threads: one-thread kernels there."""
    from stelaevis.relief.smoothing import _LOCAL

    _LOCAL.serial = True


def _ladder_heights(X, Nn, w, ladder, bk, allow, check) -> list:
    """:func:`_scale_height` at every scale of ``ladder``, in threads (:data:`SCALE_THREADS`).

    ``check()`` is called before each scale is taken (in this thread: as each result comes
    in, in ladder order).
    """
    nt = SCALE_THREADS
    if nt > 1 and len(X) >= THREAD_SAMPLES and len(ladder) > 1:
        from stelaevis.relief import _kernels

        nt = min(nt, _kernels.threads(), len(ladder))
    if nt <= 1 or len(X) < THREAD_SAMPLES or len(ladder) <= 1:
        hs = []
        for s in ladder:
            if check is not None:
                check()
            hs.append(_scale_height(X, Nn, w, s, bk, allow))
        return hs
    from concurrent.futures import ThreadPoolExecutor

    if check is not None:
        check()
    pool = ThreadPoolExecutor(nt, initializer=_serial_worker)
    try:
        # the largest grids (the smallest scales) first: the threads end together
        futures = [pool.submit(_scale_height, X, Nn, w, s, bk, allow) for s in ladder]
        hs = []
        for f in futures:
            hs.append(f.result())
            if check is not None and len(hs) < len(ladder):
                check()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return hs


def min_area_default(ell: float) -> float:
    """Default ``min_area`` (mm²): a disc of radius 1.5 mean edges, ``pi (1.5 ell)^2``.

    About eight vertices: below that the spacing cannot resolve a region's shape. Isolated
    crossings of the noise are not kept anyway (the hysteresis cut keeps only regions joined to a
    seed beyond six base scatters), so the limit can stay at the spacing's resolution and keeps
    pecked dots of 1-3 mm radius.
    """
    return float(np.pi * (1.5 * ell) ** 2)


def auto_base_scale(V: np.ndarray, normals: np.ndarray, areas: np.ndarray, ell: float, *,
                    edge_distance: np.ndarray | None = None, buckets=None, allow=None,
                    seed: int = 0, check=None) -> tuple[float, dict]:
    """Choose ``base_scale`` (mm) from the scale-space of the relief height.

    Parameters
    ----------
    V : (N, 3) array
        Vertices (mm), centred.
    normals : (N, 3) array
        Unit vertex normals.
    areas : (N,) array
        Vertex areas (mm²).
    ell : float
        Mean edge length (mm).
    edge_distance : (N,) array or callable, optional
        Distance (mm) of every vertex to the nearest open border or sharp crease, or a function
        ``(rows, upto) -> distances`` of the vertices ``rows`` (``inf`` beyond ``upto`` mm; only
        the vertices of the scale-space are then measured). At scale
        ``sigma`` only vertices farther than ``sigma`` count (a one-sided kernel and a
        rounded edge change the heights at every scale); the ladder stops where they cover
        less than a tenth of the area.
    buckets, allow : optional
        Crease-aware smoothing (:func:`~stelaevis.relief.base.crease_split`).
    seed : int
        Seed of the subset drawn for big meshes.
    check : callable, optional
        Called between scales (cancellation).

    Returns
    -------
    (float, dict)
        The scale, and ``{"ladder_mm", "change_ratio", "chosen_mm", "samples"}``.
    """
    V = np.asarray(V, dtype=np.float64)
    n = len(V)
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    # a fixed ladder (powers of sqrt 2 in mm) from three edges up: the open scan of a face and
    # the closed object with that face then see the same scales
    s_min = 3.0 * ell
    s_max = max(s_min, diag / 5.0)
    ladder = [float(2.0 ** (k / 2.0)) for k in range(int(np.ceil(2 * np.log2(s_min))),
                                                       int(np.floor(2 * np.log2(s_max))) + 1)]
    if len(ladder) < 3:
        return float(s_max), {"ladder_mm": ladder, "change_ratio": [], "chosen_mm": s_max,
                              "samples": n}
    if n > MAX_SAMPLES:
        idx = np.random.default_rng(seed).choice(n, size=MAX_SAMPLES, replace=False)
        w = areas[idx] * (n / MAX_SAMPLES)
    else:
        idx = np.arange(n)
        w = areas
    X, Nn = V[idx], normals[idx]
    if callable(edge_distance):
        # distances beyond the largest scale only compare as "far"
        dE = np.asarray(edge_distance(idx, 1.01 * EDGE_K * s_max), dtype=np.float64)
    elif edge_distance is not None:
        dE = np.asarray(edge_distance, dtype=np.float64)[idx]
    else:
        dE = None
    bk = None if buckets is None else np.asarray(buckets)[idx]
    total = float(w.sum())
    if dE is not None:
        ladder = ([x for x in ladder if float(w[dE > EDGE_K * x].sum()) >= 0.1 * total]
                  or ladder[:1])
    if len(ladder) < 3:
        chosen = float(ladder[-1])
        return chosen, {"ladder_mm": [float(x) for x in ladder], "change_ratio": [],
                        "chosen_mm": chosen, "samples": int(len(idx))}
    keep = w > 0
    hs = _ladder_heights(X, Nn, w, ladder, bk, allow, check)
    # a smooth base adds c sigma^2 to the heights (its curvature); since sigma_k^2 = 2
    # sigma_{k-1}^2, r_k = 2 h_{k-1} - h_k removes that term (Richardson extrapolation)
    rs = [2.0 * hs[k - 1] - hs[k] for k in range(1, len(hs))]
    rl = ladder[1:]
    ratios = []
    for k in range(1, len(rl)):
        use = keep if dE is None else keep & (dE > EDGE_K * rl[k])
        h, hp, ww = rs[k][use], rs[k - 1][use], w[use]
        dev = np.abs(h - np.median(h))
        # the relief: the vertices of the largest departures (top 10 % of the area), where the
        # base's roughness does not dominate the statistic
        order = np.argsort(-dev)
        cum = np.cumsum(ww[order])
        top = order[: max(10, int(np.searchsorted(cum, 0.1 * cum[-1])) + 1)]
        spread = np.sqrt(np.average(dev[top] ** 2, weights=ww[top]))
        change = np.sqrt(np.average((h[top] - hp[top]) ** 2, weights=ww[top]))
        ratios.append(float(change / max(spread, 1e-300)))
    r = np.asarray(ratios)
    below = np.flatnonzero(r < SETTLED)
    if len(below):
        k = int(below[0])
        chosen = rl[k + 1]
        if k > 0:
            # where the ratio crosses SETTLED, interpolated in log sigma: a continuous choice
            # (the open scan and the closed object of a face then agree closely)
            t = (r[k - 1] - SETTLED) / (r[k - 1] - r[k])
            chosen = float(np.exp(np.log(rl[k]) + t * (np.log(rl[k + 1]) - np.log(rl[k]))))
    else:
        chosen = rl[int(np.argmin(r)) + 1]
    # the extraction does not extrapolate: its heights carry the base's curvature term
    # c sigma^2 = 2 (h_k - h_{k-1}). Cap the scale where that term spreads more than the relief
    # itself (robust SDs over the vertices away from the edges)
    curv, rmad = [], []
    for k in range(1, len(hs)):
        use = keep if dE is None else keep & (dE > EDGE_K * ladder[k])
        q, rr, ww = 2.0 * (hs[k] - hs[k - 1])[use], rs[k - 1][use], w[use]
        if rr.size < 10:
            curv.append(0.0)
            rmad.append(0.0)
            continue
        # the base: all but the largest departures (BASE_TOP of the area)
        dev = np.abs(rr - np.median(rr))
        order = np.argsort(-dev)
        cum = np.cumsum(ww[order])
        base = np.ones(len(rr), dtype=bool)
        base[order[: int(np.searchsorted(cum, BASE_TOP * cum[-1])) + 1]] = False
        qb, rb = q[base], rr[base]
        curv.append(float(1.4826 * np.median(np.abs(qb - np.median(qb)))))
        rmad.append(float(1.4826 * np.median(np.abs(rb - np.median(rb)))))
    over = np.flatnonzero(np.asarray(curv) > CURVATURE_K * np.asarray(rmad))
    cap = float(rl[max(int(over[0]) - 1, 0)]) if len(over) else float(rl[-1])
    chosen = float(np.clip(chosen, s_min, s_max))
    cap = float(np.clip(cap, s_min, s_max))
    return chosen, {"ladder_mm": [float(x) for x in rl], "change_ratio": ratios,
                    "curvature_mad_mm": curv, "relief_mad_mm": rmad, "curvature_cap_mm": cap,
                    "chosen_mm": chosen, "samples": int(len(idx))}
