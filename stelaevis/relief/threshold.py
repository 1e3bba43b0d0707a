"""The relief threshold: a two-component Gaussian mixture on the heights (ALGORITHMS.md §B5 step 3).

:func:`gmm_threshold` fits the mixture (area-weighted) and finds the crossing of the weighted
components; :func:`split_at_threshold` turns it into a relief mask and a kind (raised / sunken);
:func:`mixture_split` does both over the whole surface or patch by patch (faces of a block).
"""

from __future__ import annotations

import numpy as np

from stelaevis.relief._threads import one_thread

MODES = ("auto", "raised", "sunken")
# covariance="auto": the full mixture when the heights the tied split calls relief spread widely,
# (P90 - P10) / P50 of |h| over them. Measured: raised squares 0.28-0.64, raised letters 0.55,
# a V-groove 0.67 (one level each: tied is right); the sample stela's carvings of 1-4 mm 0.83.
SPREAD_FULL = 0.75


def depth_spread(h: np.ndarray, mask: np.ndarray) -> float:
    """(P90 - P10) / P50 of |h| over the relief vertices: ~0.3-0.67 for one relief level."""
    a = np.abs(h[mask])
    if a.size < 10:
        return 0.0
    p10, p50, p90 = np.percentile(a, [10, 50, 90])
    return float((p90 - p10) / max(p50, 1e-300))


def gmm_threshold(
    h: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    max_samples: int = 100_000,
    covariance: str = "tied",
    trim: str | None = None,
    seed: int = 0,
) -> dict:
    """Two-component Gaussian mixture on ``h`` and the crossing of the weighted components.

    The sample is drawn with probability proportional to ``weights`` (vertex areas), so the
    mixture describes surface area rather than vertex counts. The threshold ``tau`` solves
    ``pi_1 N(tau; mu_1, s_1) = pi_2 N(tau; mu_2, s_2)``, i.e.
    ``ln(pi_1/s_1) - (tau-mu_1)^2/(2 s_1^2) = ln(pi_2/s_2) - (tau-mu_2)^2/(2 s_2^2)``, a quadratic
    whose root between the means is taken.

    ``trim="raised"`` / ``"sunken"`` leaves out of the fit the sample beyond 3 MAD on the other
    side of the median (the wanted kind is then the lighter component).

    Returns
    -------
    dict with ``means``, ``sigmas``, ``weights`` (base = index 0, the heavier component),
    ``tau`` (None when the densities do not cross between the means, or when the sample has one
    value only), ``separation``
    ``|mu_r - mu_b| / s_b``, ``bic_gain`` (BIC of one component minus BIC of two; > 0 favours two).
    """
    from sklearn.mixture import GaussianMixture

    rng = np.random.default_rng(seed)
    h = np.asarray(h, dtype=np.float64)
    p = None
    if weights is not None:
        w = np.clip(np.asarray(weights, dtype=np.float64), 0, None)
        p = w / w.sum()
    m = min(max_samples, len(h))
    sample = h[_draw(rng, len(h), m, p)]
    if trim in ("raised", "sunken"):
        # a chosen kind: leave the other side's outliers (e.g. the rounded edges of a block when
        # looking for carvings) out of the fit, so the lighter component is the wanted relief
        med = float(np.median(sample))
        mad = 1.4826 * float(np.median(np.abs(sample - med))) + 1e-12
        keep = sample < med + 3 * mad if trim == "sunken" else sample > med - 3 * mad
        sample = sample[keep]
        m = len(sample)
    if m < 2 or not np.ptp(sample) > 0.0:
        # one level only (a clean, modelled face whose heights are all equal): nothing to
        # split, and a mixture of two components would be degenerate (k-means finds one cluster)
        v = float(sample[0]) if m else 0.0
        return {"means": [v, v], "sigmas": [0.0, 0.0], "weights": [1.0, 0.0], "tau": None,
                "separation": 0.0, "bic_gain": 0.0, "samples": int(m)}
    x = sample.reshape(-1, 1)
    with one_thread(None):   # k-means start and EM on one thread (see relief._threads)
        g2 = GaussianMixture(2, covariance_type=covariance, random_state=seed, n_init=1,
                             tol=1e-4).fit(x)
    # BIC of one Gaussian in closed form: -2 log L + 2 log m
    var1 = max(float(sample.var()), 1e-300)
    bic1 = m * (np.log(2 * np.pi * var1) + 1.0) + 2 * np.log(m)
    mu = g2.means_.ravel()
    sd = np.sqrt(np.broadcast_to(g2.covariances_.reshape(-1), (2,)))
    pi = g2.weights_.ravel()
    order = np.argsort(-pi)            # base = heavier component first
    mu, sd, pi = mu[order], sd[order], pi[order]
    a2 = 1.0 / (2 * sd[1] ** 2) - 1.0 / (2 * sd[0] ** 2)
    a1 = mu[0] / sd[0] ** 2 - mu[1] / sd[1] ** 2
    a0 = (mu[1] ** 2 / (2 * sd[1] ** 2) - mu[0] ** 2 / (2 * sd[0] ** 2)
          + np.log(pi[0] * sd[1] / (pi[1] * sd[0])))
    if abs(a2) > 1e-300:
        roots = np.roots([a2, a1, a0])
    else:                              # equal sigmas: one root, none when the means coincide
        roots = np.array([-a0 / a1]) if abs(a1) > 1e-300 else np.empty(0)
    lo, hi = min(mu), max(mu)
    real = roots[np.abs(np.imag(roots)) < 1e-9].real
    inside = real[(real > lo) & (real < hi)]
    tau = float(inside[np.argmin(np.abs(inside - mu[1]))]) if len(inside) else None
    return {
        "means": mu.tolist(), "sigmas": sd.tolist(), "weights": pi.tolist(), "tau": tau,
        "separation": float(abs(mu[1] - mu[0]) / max(sd[0], 1e-300)),
        "bic_gain": float(bic1 - g2.bic(x)),
        "samples": int(m),
    }


#: :func:`_draw`: a weighted draw of many samples from a big population by one search of the
#: sorted uniforms (``Generator.choice``'s own steps otherwise: the same indices); False:
#: ``rng.choice`` itself. On 1 M weights 79-138 ms -> 30-35 ms per draw, five mixtures per
#: run of the 1 M vertex stela (2026-12-18 15:40 UTC, load 2.0)
SORTED_DRAW = True
#: :func:`_draw` from this many samples on
SORTED_DRAW_SAMPLES = 20_000


def _draw(rng, n: int, m: int, p) -> np.ndarray:
    """``rng.choice(n, size=m, replace=n < m or p is not None, p=p)``, the same indices.

    With weights ``p`` numpy's ``Generator.choice`` takes the normalised cumulative sum of
    ``p`` and searches it for ``m`` uniforms drawn by ``rng.random(m)``, in their order:
    random look-ups in an array of ``n`` (the 1 M vertex stela: 57 of its 72 ms). Here the
    same uniforms are searched in sorted order (each one's index is its own search: the same
    values), after the same checks of ``p``.
    """
    if not SORTED_DRAW or p is None or m < SORTED_DRAW_SAMPLES:
        return rng.choice(n, size=m, replace=n < m or p is not None, p=p)
    p = np.asarray(p, dtype=np.float64)
    if (p.ndim != 1 or p.size != n or not np.isfinite(p).all() or (p < 0).any()
            or abs(float(np.sum(p)) - 1.0) > np.sqrt(np.finfo(np.float64).eps)):
        # (the cases numpy rejects or treats otherwise: its own call and its own error)
        return rng.choice(n, size=m, replace=True, p=p)
    cdf = p.cumsum()
    cdf /= cdf[-1]
    u = rng.random(m)
    order = np.argsort(u, kind="stable")
    idx = np.empty(m, dtype=np.int64)
    idx[order] = cdf.searchsorted(u[order], side="right")
    return idx


def split_at_threshold(h, gm, mode):
    """Relief mask from the mixture (None when no relief can be separated)."""
    mu_b, mu_r = gm["means"]
    tau = gm["tau"]
    if mode == "auto":
        if tau is None or gm["separation"] < 2.0 or gm["bic_gain"] <= 10.0:
            return None, "none"
        kind = "raised" if mu_r > mu_b else "sunken"
    else:
        kind = mode
        if tau is None or (mu_r > mu_b) != (kind == "raised"):
            return None, kind
    return (h > tau) if kind == "raised" else (h < tau), kind


def mixture_split(h, areas, patches, mode, *, trim=None, seed=0, covariance="tied",
                   fallback=None):
    """Mixture fit and relief mask, over the whole mesh or patch by patch.

    ``patches`` (list of vertex index arrays, or None): the faces of a block separated by
    creases. Each one gets its own mixture (a clean side must not set the base scatter of a
    rough carved front); a patch counts only when its mixture separates (the ``auto`` tests of
    :func:`split_at_threshold`, whatever the mode), and the kind is that of the patch with the
    largest relief; patches of the other kind are left out. ``fallback`` (bool mask) is kept on the
    patches where no threshold is found. Returns ``(gm, mask or None, kind)``, ``gm`` the
    mixture of the dominant patch.
    """
    if patches is None:
        gm = gmm_threshold(h, areas, covariance=covariance, trim=trim, seed=seed)
        mask, kind = split_at_threshold(h, gm, mode)
        if mask is None and fallback is not None:
            return gm, fallback, kind
        return gm, mask, kind
    res = []
    for idx in patches:
        gm = gmm_threshold(h[idx], areas[idx], covariance=covariance, trim=trim, seed=seed)
        mk, kind = split_at_threshold(h[idx], gm, "auto")
        if mk is not None and mode != "auto" and kind != mode:
            mk = None
        res.append((idx, gm, mk, kind, float(areas[idx][mk].sum()) if mk is not None else 0.0))
    best = max(res, key=lambda r: (r[4], len(r[0])))
    if best[2] is None:
        if fallback is not None:
            return best[1], fallback, mode
        return best[1], None, ("none" if mode == "auto" else mode)
    kind = best[3]
    mask = np.zeros(len(h), dtype=bool)
    for idx, _, mk, k, _ in res:
        if mk is not None and k == kind:
            mask[idx] = mk
        elif fallback is not None:
            mask[idx] = fallback[idx]
    return best[1], mask, kind


#: hysteresis: the loose level is this many base scatters (robust SD of the base's heights)
HYSTERESIS_K = 3.0
#: hysteresis: vertices beyond this many base scatters are seeds too (besides the mixture's)
SEED_K = 6.0
#: the split methods of :func:`~stelaevis.relief.extraction.extract_relief`
METHODS = ("hysteresis", "mixture")
#: the membrane of the base's residual undulation (:func:`~stelaevis.relief.heights.
#: base_residual`) is fitted at this many mean edges (0: off)
RESIDUAL_EDGES = 2.0
#: each relief region is cut at this fraction of its own height (:func:`trim_to_fraction`)
REGION_FRACTION = 0.125
#: the reported heights (``method="hysteresis"``): the base's residual once more, fitted outside
#: the final relief grown by this many rings, at this many mean edges (0: off). Closer than
#: the growth's membrane (2 rings, 2 edges: it must not take in a wall the mask has not
#: reached yet), as the mask is final; on the family's rough members it brings the median
#: height error on carvings > 1 mm from 0.192 / 0.339 / 0.386 to 0.157 / 0.292 / 0.339 mm
#: (stela_wavy / stela_wide / rock_panel; the membrane fitted with the true roughness and mask:
#: 0.120 / 0.189 / 0.226, and the Bayes bound of any base from the surroundings: 0.115 / 0.173 /
#: 0.191, bench/relief_height_bound.py)
FINAL_RESIDUAL_RINGS = 1
FINAL_RESIDUAL_EDGES = 0.5


def base_scatter(h: np.ndarray, base: np.ndarray) -> float:
    """Robust SD of the heights of base vertices: 1.4826 MAD about their median (mm)."""
    hb = h[base]
    if hb.size < 10:
        return 0.0
    med = float(np.median(hb))
    return float(1.4826 * np.median(np.abs(hb - med)))


def hysteresis_split(h, seeds, kind, W, patches=None, *, base=None, k=HYSTERESIS_K,
                     k_seed=SEED_K):
    """Grow the strict mixture mask (``seeds``) into the vertices beyond the base's own noise.

    Per patch (face of a block, or the whole mesh), the base scatter ``s_b`` is the robust SD of
    the heights of ``base`` vertices (default: the non-seed ones); the loose level is
    ``k s_b`` on the relief's side (``h > k s_b`` raised, ``h < -k s_b`` sunken). Seeds are the
    mixture's relief and, on patches where the mixture found relief, the vertices beyond
    ``k_seed s_b`` (a carving shallower than the mixture's crossing, set by the deep ones, is
    still far out of the base's own noise). A vertex is
    relief when it passes the loose level and is connected, through such vertices, to a seed:
    hysteresis as in Canny's edge detector. Faint parts of a carving that the mixture's crossing
    (set by the deep parts) leaves out are taken back, while isolated noise crossings of the
    loose level are not.

    Parameters
    ----------
    h : (N,) array
        Heights over the base (mm), base level 0.
    seeds : (N,) bool array
        Strict relief mask (the mixture's).
    kind : {"raised", "sunken"}
        Side of the relief.
    W : sparse matrix
        Vertex adjacency.
    patches : list of index arrays, optional
        Faces of a block (own scatter each).
    base : (N,) bool array, optional
        Vertices whose scatter sets the loose level (default ``~seeds``).
    k : float
        Loose level in base scatters.
    k_seed : float
        Strict level in base scatters.

    Returns
    -------
    (mask, dict)
        The grown mask and ``{"loose_mm": [per patch], "base_scatter_mm": [per patch],
        "loose_limit_mm": largest loose level among patches with relief (the outline's level),
        "detection_limit_mm": largest seed level ``k_seed s_b`` among them}``: a relief that
        goes beyond it is seeded whatever the mixture (``k_seed=inf``: only ``seeds`` seed).
    """
    from scipy.sparse import csgraph

    sgn = 1.0 if kind == "raised" else -1.0
    base = ~seeds if base is None else base
    groups = [np.arange(len(h))] if patches is None else patches
    loose = np.zeros(len(h), dtype=bool)
    seeds = seeds.copy()
    levels, scatters, limits, seed_levels = [], [], [], []
    for idx in groups:
        sb = base_scatter(h[idx], base[idx])
        lv = k * sb
        loose[idx] = sgn * h[idx] > lv
        levels.append(lv)
        scatters.append(sb)
        if seeds[idx].any():
            limits.append(lv)
            seed_levels.append(k_seed * sb)
            if np.isfinite(k_seed):
                seeds[idx] |= sgn * h[idx] > k_seed * sb
    cand = loose | seeds
    sel = np.flatnonzero(cand)
    if not len(sel):
        return seeds.copy(), {"loose_mm": levels, "base_scatter_mm": scatters,
                              "loose_limit_mm": None, "detection_limit_mm": None}
    _, lab = csgraph.connected_components(W[sel][:, sel], directed=False)
    has_seed = np.zeros(lab.max() + 1, dtype=bool)
    has_seed[lab[seeds[sel]]] = True
    mask = np.zeros(len(h), dtype=bool)
    mask[sel[has_seed[lab]]] = True
    return mask, {"loose_mm": levels, "base_scatter_mm": scatters,
                  "loose_limit_mm": float(max(limits)) if limits else None,
                  "detection_limit_mm": float(max(seed_levels)) if seed_levels else None}


def trim_to_fraction(h, mask, seeds, kind, W, frac):
    """Cut each relief region at ``frac`` of its own height (the analogue of a half-height contour).

    A region of ``mask`` (connected in ``W``) of peak ``p`` (95th percentile of its heights on
    the relief's side) keeps the vertices beyond ``frac * p`` that stay connected, through such
    vertices, to a seed. The hysteresis growth stops at the base's noise level, i.e. at the foot
    of the walls; on a clean surface with blurred walls (raised letters) that foot is wide.
    """
    from scipy.sparse import csgraph

    if frac <= 0 or not mask.any():
        return mask
    sgn = 1.0 if kind == "raised" else -1.0
    idx = np.flatnonzero(mask)
    nl, lab = csgraph.connected_components(W[idx][:, idx], directed=False)
    a = sgn * h[idx]
    order = np.lexsort((a, lab))
    counts = np.bincount(lab, minlength=nl)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    peak = a[order[start + np.floor(0.95 * (counts - 1)).astype(np.int64)]]
    keep_i = a >= frac * peak[lab]
    sel = idx[keep_i]
    if not len(sel):
        return mask
    _, lab2 = csgraph.connected_components(W[sel][:, sel], directed=False)
    core = seeds[sel] | (a[keep_i] >= 0.5 * peak[lab[keep_i]])
    has = np.zeros(lab2.max() + 1, dtype=bool)
    has[lab2[core]] = True
    out = np.zeros(len(h), dtype=bool)
    out[sel[has[lab2]]] = True
    return out


#: :func:`extend_walls`: a region's outline counts as stopped by the noise where the loose level
#: at its boundary (median) stands above this fraction of the region's height
WALL_GATE = 0.2
#: ... and the wall visibly goes on: the median height of its outside ring, in base scatters
WALL_RING_K = 0.6
#: a vertex joins when the wall extrapolated to it still stands beyond this fraction of the
#: region's height, and its own height beyond WALL_OWN_K base scatters
WALL_REACH = 1.0 / 3.0
WALL_OWN_K = 1.0


def extend_walls(h, mask, kind, W, points, scatter, *, gate=WALL_GATE, k_ring=WALL_RING_K,
                 reach=WALL_REACH, k_own=WALL_OWN_K):
    """Each noise-limited region's outline carried one ring down its own wall.

    The hysteresis outline stops at the loose level ``k s_b`` (:data:`HYSTERESIS_K`). On a
    rough surface that level can stand high on a carving's wall, short of its foot; a global
    lower level lets roughness dips join (on ``rock_panel``, 2.5 or 2 ``s_b`` gave IoU 0.631 /
    0.522 against 0.688). A carving's wall is continuous, so each region's own wall is
    extrapolated instead, one ring and only from the region's boundary:

    * a region of height ``p`` (95th percentile of ``a``, the height on the relief's side)
      counts when its outline is noise-limited, the median loose level at its boundary above
      ``gate p``, and when its wall visibly goes on, the median ``a / s_b`` of its outside ring
      (the vertices next to its boundary) above ``k_ring`` (a region cut at its foot has a ring
      at about 0);
    * at each boundary vertex ``u`` of such a region, the wall's slope towards the interior
      ``g_u = max(0, (a_in - a_u) / |x_in - x_u|)``, ``a_in`` and ``x_in`` the mean height and
      position of ``u``'s neighbours inside the region and off its boundary;
    * an outside neighbour ``v`` of ``u`` joins when the wall extrapolated to it,
      ``a_u - g_u |x_v - x_u|``, still stands beyond ``reach p`` and its own height beyond
      ``k_own s_b``.

    A roughness dip apart from the region, however deep, is not reached (one ring), and a
    region whose outline already stands at its foot is left as it is (the ring test).

    Parameters
    ----------
    h : (N,) array
        Heights (mm), base level 0.
    mask : (N,) bool array
        The relief, grown and trimmed.
    kind : {"raised", "sunken"}
        Side of the relief.
    W : sparse matrix
        Vertex adjacency (the growth's: it does not cross a block's creases).
    points : (N, 3) array
        Vertex positions (mm).
    scatter : (N,) array
        The base scatter ``s_b`` at each vertex (mm; its face's).
    gate, k_ring, reach, k_own : float
        See above (defaults :data:`WALL_GATE`, :data:`WALL_RING_K`, :data:`WALL_REACH`,
        :data:`WALL_OWN_K`).

    Returns
    -------
    (mask, dict)
        The extended mask and ``{"vertices": vertices added, "regions": regions extended,
        "regions_noise_limited": regions past the gate, "regions_wall_going_on": those past
        the ring test too}``.

    Notes
    -----
    The extrapolation from the steep part of a wall overshoots at its foot (a U, V or bowl
    profile flattens there) and a vertex's own height is one noisy sample, hence ``reach``
    above the outline's usual 1/8 (:data:`REGION_FRACTION`) and ``k_own`` 1. Measured on
    ``rock_panel`` (0.6 mm roughness; truth at 0.25 mm under 1-3 mm carvings; ``s_b`` about
    0.23 mm), open / holes / closed IoU: 0.725 / 0.738 / 0.728 without the extension;
    ``reach`` 1/8, ``k_own`` 0, gate 1/8, no ring test: 0.762 / 0.718 / 0.751; ``reach`` 1/3,
    ``k_own`` 1: 0.773 / 0.751 / 0.764, but -0.016 / -0.018 on the cylinders and -0.010 on
    ``stela_wavy`` (their outline at ``3 s_b`` of 0.06-0.14 mm already stands at the
    carvings' foot); with the ring test and gate 1/5 (the defaults): 0.770 / 0.749 / 0.761,
    the cylinders within 0.002 and ``stela_wavy`` within 0.006 of the code before it.
    """
    info = {"vertices": 0, "regions": 0, "regions_noise_limited": 0,
            "regions_wall_going_on": 0}
    if not mask.any() or mask.all():
        return mask, info
    from scipy.sparse import csgraph

    sgn = 1.0 if kind == "raised" else -1.0
    a = sgn * np.asarray(h, dtype=np.float64)
    sb = np.maximum(np.asarray(scatter, dtype=np.float64), 1e-300)
    idx = np.flatnonzero(mask)
    nl, lab = csgraph.connected_components(W[idx][:, idx], directed=False)
    region = np.full(len(h), -1, dtype=np.int64)
    region[idx] = lab
    peak = _group_quantile(lab, a[idx], nl, 0.95)
    Wc = W.tocsr()
    outside = ~mask
    nb_out = np.asarray(Wc @ outside.astype(np.float64)).ravel() > 0
    bi = np.flatnonzero(mask & nb_out)                 # the boundary
    if not len(bi):
        return mask, info
    limited = _group_quantile(region[bi], HYSTERESIS_K * sb[bi], nl, 0.5) > gate * peak
    # boundary -> outside pairs (u indexes bi, v a vertex)
    C = Wc[bi].multiply(outside[None, :].astype(np.float64)).tocsr()
    C.eliminate_zeros()
    C = C.tocoo()
    u, v = C.row, C.col
    info["regions_noise_limited"] = int(limited.sum())
    rv = _unique_pairs(region[bi[u]], v, len(h))                  # each region's outside ring
    ring = _group_quantile(rv[:, 0], a[rv[:, 1]] / sb[rv[:, 1]], nl, 0.5)
    limited &= ring > k_ring
    info["regions_wall_going_on"] = int(limited.sum())
    if not limited.any():
        return mask, info
    # the wall's slope at each boundary vertex, towards the region's interior
    inner = (mask & ~nb_out).astype(np.float64)
    M = Wc[bi].multiply(inner[None, :]).tocsr()
    M.eliminate_zeros()
    cnt = np.asarray(M.sum(axis=1)).ravel()
    a_in = np.asarray(M @ a).ravel() / np.maximum(cnt, 1)
    x_in = np.asarray(M @ points) / np.maximum(cnt, 1)[:, None]
    run = np.linalg.norm(x_in - points[bi], axis=1)
    ok = (cnt > 0) & (run > 0) & limited[region[bi]]
    slope = np.clip((a_in - a[bi]) / np.where(run > 0, run, 1.0), 0.0, None)
    keep = ok[u] & (a[v] > k_own * sb[v])
    u, v = u[keep], v[keep]
    wall = a[bi[u]] - slope[u] * np.linalg.norm(points[v] - points[bi[u]], axis=1)
    join = wall > reach * peak[region[bi[u]]]
    add = np.zeros(len(h), dtype=bool)
    add[v[join]] = True
    info["vertices"] = int(add.sum())
    info["regions"] = int(len(np.unique(region[bi[u[join]]])))
    return mask | add, info


#: :func:`_unique_pairs` by one int64 key per pair (``np.unique`` of a 1-D array) instead of
#: ``np.unique(..., axis=0)`` (a sort of the rows viewed as structured records): the same rows
#: in the same (lexicographic) order. On the 1 M vertex stela (cProfile, load 3, 12:30 and
#: 12:50 UTC) the two calls of :func:`extend_walls` 1.67 s -> 0.63 s, the pairs' unique
#: 0.10 s. False: ``np.unique(axis=0)``
PAIR_KEYS = True


def _unique_pairs(a, b, n):
    """``np.unique(np.column_stack([a, b]), axis=0)`` of non-negative ints, ``b < n``."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    if not PAIR_KEYS or not len(a) or a.min() < 0 or b.min() < 0 or b.max() >= n:
        return np.unique(np.column_stack([a, b]), axis=0)
    key = np.unique(a * np.int64(n) + b)
    return np.column_stack([key // n, key % n])


def _group_quantile(group, values, n, q):
    """The ``q`` quantile (by rank, rounded down) of ``values`` per group (-inf: empty)."""
    order = np.lexsort((values, group))
    counts = np.bincount(group, minlength=n)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pick = start + np.floor(q * np.maximum(counts - 1, 0)).astype(np.int64)
    out = np.full(n, -np.inf)
    has = counts > 0
    out[has] = np.asarray(values)[order][pick[has]]
    return out
