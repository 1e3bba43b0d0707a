"""Relief regions (ALGORITHMS.md §B5 step 5).

Small regions removed, small base holes filled, connected regions numbered by decreasing size.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph


def clean_regions(mask, W, areas, min_area):
    """Remove relief regions smaller than ``min_area``; fill base islands smaller than it."""
    def small_components(sel):
        sub = W[sel][:, sel]
        ncomp, lab = csgraph.connected_components(sub, directed=False)
        a = np.bincount(lab, weights=areas[sel], minlength=ncomp)
        out = np.zeros(len(sel), dtype=bool)
        idx = np.flatnonzero(sel)
        out[idx[a[lab] < min_area]] = True
        return out

    mask = mask & ~small_components(mask)
    if (~mask).any() and mask.any():
        mask = mask | small_components(~mask)
    return mask


def dilate(mask, W, rings):
    """``mask`` grown by ``rings`` rings of the vertex graph ``W`` (adjacency)."""
    m = mask.astype(np.float64)
    for _ in range(rings):
        m = np.maximum(m, (W @ m > 0).astype(np.float64))
    return m > 0


def label_regions(mask, W):
    """Connected regions of ``mask`` in the vertex graph ``W``.

    (N,) int64, 0 the largest, then by decreasing size; -1 off the mask.
    """
    region = np.full(len(mask), -1, dtype=np.int64)
    if not mask.any():
        return region
    idx = np.flatnonzero(mask)
    _, lab = csgraph.connected_components(W[idx][:, idx], directed=False)
    # number regions by decreasing size
    counts = np.bincount(lab)
    order = np.argsort(-counts, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    region[idx] = rank[lab]
    return region
