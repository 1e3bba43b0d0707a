"""How well the base under each relief region is known: its height uncertainty from the data.

Under a carving the uncarved surface is gone; its level there is filled in from the
surroundings (the membranes of :func:`~stelaevis.relief.heights.base_residual`). On a rough
stone the roughness under a wide carving cannot be known from its surroundings, so no method
can measure its depth better than that roughness allows (docs/relief.md, *The information
bound*: on ``stela_wide`` and ``rock_panel`` any estimator's median error is at least 0.17 and
0.19 mm). :func:`height_uncertainty` measures what the fill costs on the scan itself:
discs of each region's half-width are cut out of the uncarved surface, where the true height
is known to be zero, and filled in by the same two membranes (the growth's and the final
one, at their lengths, from the same heights); the median absolute height left inside them
(over the inner half of each disc, where a carving's deep part lies) is the region's
``height_uncertainty_mm`` in the relief table. It includes the scan noise of the filled
vertices and the roughness the surroundings do not predict; it leaves out the errors of the
base normals and of the mask. Measured on the family (``bench/relief_family.py``,
2026-12-18): the actual median error on carvings deeper than 1 mm is 0.85-1.28 times the
reported figure on 21 of its 24 member variants (``stela_wide`` 0.248 against 0.248,
``rock_panel`` 0.322 against 0.252), 1.37-1.63 times on ``letters``, whose 0.026 mm are the
base normals' bias on a smooth slab (docs/relief.md, *The regions' height uncertainty*).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from stelaevis.relief.regions import dilate

#: discs per radius (fewer where the uncarved surface has no room for more)
DISCS = 12
#: the radii are rounded up to this geometric ladder (factor per step) from one mean edge
RADIUS_STEP = 1.4
#: each disc's local membrane problem reaches this many membrane lengths beyond it (the fit
#: to the base decays over about one length: on the 1 M vertex bench stela 3 instead of 5
#: changed the figures by at most 0.002 mm and took 1.55 s instead of 1.83)
REACH_LENGTHS = 3.0
#: a disc this many mean edges clear of the relief, of open borders and of the other discs
#: of its radius (discs of other radii are other problems: they may overlap)
CLEARANCE_EDGES = 3.0
#: at most this many vertices in one disc's local problem (larger regions get None)
MAX_LOCAL = 60_000
#: candidate centres tried per disc wanted (random, clear of the relief)
TRIES = 40
#: the centres are drawn from a random sample of this many uncarved vertices
CANDIDATES = 20_000


def half_widths(V: np.ndarray, E: np.ndarray, mask: np.ndarray, region: np.ndarray
                ) -> np.ndarray:
    """Each region's half-width (mm): the largest path length from the base into it."""
    from scipy.sparse import csgraph

    k = int(region.max()) + 1 if len(region) else 0
    out = np.zeros(max(k, 0))
    if k <= 0:
        return out
    n = len(V)
    Ei = E[mask[E[:, 0]] | mask[E[:, 1]]]
    wi = np.linalg.norm(V[Ei[:, 0]] - V[Ei[:, 1]], axis=1)
    # the sub-graph of the relief and its first base ring; sources: that ring
    keep = np.zeros(n, dtype=bool)
    keep[Ei.ravel()] = True
    idx = np.flatnonzero(keep)
    loc = np.full(n, -1, dtype=np.int64)
    loc[idx] = np.arange(len(idx))
    a, b = loc[Ei[:, 0]], loc[Ei[:, 1]]
    G = sparse.coo_matrix((np.r_[wi, wi], (np.r_[a, b], np.r_[b, a])),
                          shape=(len(idx), len(idx))).tocsr()
    src = np.flatnonzero(~mask[idx])
    if not len(src):
        return out
    d = csgraph.dijkstra(G, indices=src, min_only=True)
    on = mask[idx] & (region[idx] >= 0)
    np.maximum.at(out, region[idx][on], np.where(np.isfinite(d[on]), d[on], 0.0))
    return out


def _membrane(W: sparse.csr_matrix, deg_mean: float, h: np.ndarray, base: np.ndarray,
              length: float, ell: float) -> np.ndarray:
    """:func:`~stelaevis.relief.heights.base_residual`'s membrane on a small graph, solved directly.

    Not that function itself: its ``lam`` comes from the mean degree of the graph it is given
    (here a disc's neighbourhood, whose rim has fewer neighbours: the whole mesh's
    ``deg_mean`` keeps the pipeline's length), and it limits BLAS to one thread for the
    process (threadpoolctl), which this worker thread must not do beside the main thread.
    """
    deg = np.asarray(W.sum(axis=1)).ravel()
    lam = deg_mean * ell ** 2 / (4.0 * length ** 2)
    wb = lam * base.astype(np.float64) + 1e-9 * lam
    A = (sparse.diags(deg + wb) - W).tocsc()
    return np.asarray(spsolve(A, wb * h), dtype=np.float64)


def _disc_error(V, W, h_grow, mask, sub, ball, c, r, pos, deg_mean, ell, grow_rings,
                grow_length, final_rings, final_length) -> float:
    """One disc's figure: its median |height| over its inner half, once filled.

    The disc ``ball`` (around vertex ``c``, radius ``r``) is cut from its neighbourhood
    ``sub`` and filled by both membranes; the heights are re-referenced as reported.
    """
    Ws = W[sub][:, sub].tocsr()
    pos[sub] = np.arange(len(sub))
    hole = np.zeros(len(sub), dtype=bool)
    hole[pos[ball]] = True
    relief = mask[sub] | hole
    bg = ~dilate(relief, Ws, grow_rings)
    hs = h_grow[sub]
    h1 = hs - _membrane(Ws, deg_mean, hs, bg, grow_length, ell)
    bf = ~dilate(relief, Ws, final_rings)
    # (no final membrane where the pipeline has none: FINAL_RESIDUAL_EDGES = 0)
    h2 = h1 - _membrane(Ws, deg_mean, h1, bf, final_length, ell) if final_length > 0 else h1
    # the heights as reported: re-referenced to the median of the base around
    h2 = h2 - (np.median(h2[bf]) if bf.any() else 0.0)
    inner = r - np.linalg.norm(V[ball] - V[c], axis=1) >= 0.5 * r
    if not inner.any():
        inner = np.ones(len(ball), dtype=bool)
    return float(np.median(np.abs(h2[pos[ball]][inner])))


def height_uncertainty(V: np.ndarray, W: sparse.csr_matrix, E: np.ndarray, h_grow: np.ndarray,
                       mask: np.ndarray, region: np.ndarray, ell: float, *,
                       grow_rings: int, grow_length: float, final_rings: int,
                       final_length: float, border: np.ndarray | None = None,
                       patches: list | None = None, seed: int = 0) -> tuple[list, dict]:
    """Per region, the median absolute height error that filling its base from around costs.

    ``h_grow``: the heights the growth's membrane was fitted to (before it), ``W`` the graph
    it was solved on (a block's growth graph stops at the creases), ``E`` its edges;
    ``grow_rings`` / ``grow_length`` and ``final_rings`` / ``final_length`` (mm): the two
    membranes' exclusion rings and lengths (:func:`~stelaevis.relief.extraction._grow`,
    :func:`~stelaevis.relief.extraction._final_mask`). ``border``: open-border vertices
    (no disc touches them). ``patches``: a block's faces (index arrays): each region's discs
    lie on its own face. Returns ``(per region: mm or None, record)``; the record lists
    the radii, the discs placed and each radius's figure, each disc's centre vertex and radius
    (``centres``) and each region's half-width.
    """
    k = int(region.max()) + 1 if len(region) else 0
    rec: dict = {"method": "discs of each region's half-width cut from the uncarved surface "
                           "and filled by the same membranes; median |h| over their inner half",
                 "faces": [], "radii_mm": [], "discs": [], "median_abs_mm": [],
                 "centres": []}
    if k <= 0 or not (~mask).any():
        return [], rec
    R = half_widths(V, E, mask, region)
    step = np.log(RADIUS_STEP)
    bins = np.ceil(np.log(np.maximum(R, ell) / ell) / step - 1e-9)
    radius = ell * RADIUS_STEP ** bins
    deg_mean = float(np.asarray(W.sum(axis=1)).ravel().mean())
    base_grow = ~dilate(mask, W, grow_rings)
    clear = CLEARANCE_EDGES * ell
    free = base_grow.copy()
    if border is not None and border.any():
        free &= ~dilate(border, W, int(np.ceil(CLEARANCE_EDGES)))
    n = len(V)
    face = np.zeros(n, dtype=np.int64)
    if patches is not None:
        for i, idx in enumerate(patches):
            face[idx] = i
    # each region's face: where most of its vertices are (a block's faces have their own
    # roughness, or none: the discs for a carving on the front stay on the front)
    on = region >= 0
    counts = np.zeros((k, int(face.max()) + 1), dtype=np.int64)
    np.add.at(counts, (region[on], face[on]), 1)
    rface = counts.argmax(axis=1)
    rng = np.random.default_rng(seed)
    # unbalanced trees: built in about half the time, queried as fast here
    tree = cKDTree(V, balanced_tree=False, compact_nodes=False)
    relief_tree = cKDTree(V[mask], balanced_tree=False, compact_nodes=False)
    pos = np.full(n, -1, dtype=np.int64)
    figure: dict = {}
    for g in np.unique(rface):
        cand_all = np.flatnonzero(free & (face == g))
        if len(cand_all) > CANDIDATES:
            # a random sample of the possible centres is plenty for DISCS per radius
            cand_all = np.sort(rng.choice(cand_all, CANDIDATES, replace=False))
        radii = np.unique(radius[rface == g])
        # each candidate centre's distance to the relief, once (up to the widest disc's need)
        d_relief, _ = relief_tree.query(V[cand_all], distance_upper_bound=float(radii.max())
                                        + clear)
        for r in radii[::-1]:                               # the widest discs first
            taken = np.zeros(n, dtype=bool)
            reach = float(r) + REACH_LENGTHS * grow_length
            cand = cand_all[d_relief > r + clear]
            cand = cand[rng.permutation(len(cand))][:TRIES * DISCS]
            errs = []
            for c in cand:
                if len(errs) >= DISCS:
                    break
                if taken[c]:
                    continue
                ball = np.asarray(tree.query_ball_point(V[c], float(r)), dtype=np.int64)
                if not (free[ball].all() and (face[ball] == g).all()):
                    continue
                near = np.asarray(tree.query_ball_point(V[c], float(r) + clear),
                                  dtype=np.int64)
                if taken[near].any():
                    continue
                sub = np.asarray(tree.query_ball_point(V[c], reach), dtype=np.int64)
                if len(sub) > MAX_LOCAL:
                    break
                taken[near] = True
                errs.append(_disc_error(V, W, h_grow, mask, sub, ball, c, float(r), pos,
                                        deg_mean, ell, grow_rings, grow_length, final_rings,
                                        final_length))
                rec["centres"].append([int(c), float(r)])
            med = float(np.median(errs)) if errs else None
            rec["faces"].append(int(g))
            rec["radii_mm"].append(float(r))
            rec["discs"].append(len(errs))
            rec["median_abs_mm"].append(med)
            figure[(int(g), float(r))] = med
    per = [figure.get((int(rface[i]), float(radius[i]))) for i in range(k)]
    order = np.lexsort((rec["radii_mm"], rec["faces"]))
    for key in ("faces", "radii_mm", "discs", "median_abs_mm"):
        rec[key] = [rec[key][i] for i in order]
    rec["half_width_mm"] = [float(x) for x in R]
    return per, rec
