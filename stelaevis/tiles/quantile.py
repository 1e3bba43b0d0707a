"""Exact quantiles of values that come in blocks, in bounded memory.

``np.quantile`` needs every value in memory (and a copy to partition): 16 bytes per vertex, too
much for a 200 M-vertex mesh in a 4 GB process. :func:`blocked_quantiles` finds the same order
statistics in three passes over the blocks — count and range, a histogram, then only the values
of the histogram bins that hold the wanted ranks — and interpolates them as numpy's default
("linear") method does, so the result is ``np.quantile``'s, bit for bit (tested).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def _lerp(a: float, b: float, t: float) -> float:
    """Numpy's linear interpolation of quantiles (``numpy.lib._function_base_impl._lerp``)."""
    d = b - a
    return float(b - d * (1.0 - t)) if t >= 0.5 else float(a + d * t)


def blocked_quantiles(blocks: Callable[[], object], qs: Sequence[float], *,
                      bins: int = 1 << 16) -> list[float | None]:
    """``np.quantile(all values, qs)`` of the 1-D float arrays that ``blocks()`` yields.

    ``blocks`` is called once per pass and must yield the same values each time (NaN and inf
    already removed). Memory: one block, the histogram, and the values of at most two
    histogram bins per quantile. Returns None per quantile when there are no values.
    """
    n = 0
    lo, hi = np.inf, -np.inf
    for b in blocks():
        if len(b):
            n += len(b)
            lo, hi = min(lo, float(b.min())), max(hi, float(b.max()))
    if n == 0:
        return [None for _ in qs]
    ranks = []
    plan = []
    for q in qs:
        vi = (n - 1) * float(q)
        prev = int(np.floor(vi))
        if vi >= n - 1:
            prev = nxt = n - 1
            gamma = vi - (-1)           # numpy's index -1 (the last value): lerp gives it
        elif vi < 0:
            prev = nxt = 0
            gamma = vi
        else:
            nxt = prev + 1
            gamma = vi - prev
        plan.append((prev, nxt, gamma))
        ranks += [prev, nxt]
    if hi == lo:
        return [float(lo) for _ in qs]
    edges = np.linspace(lo, hi, bins + 1)
    hist = np.zeros(bins, dtype=np.int64)
    for b in blocks():
        if len(b):
            k = np.clip(np.searchsorted(edges, b, side="right") - 1, 0, bins - 1)
            hist += np.bincount(k, minlength=bins)
    cum = np.concatenate([[0], np.cumsum(hist)])            # values before bin j: cum[j]
    need = sorted({int(np.searchsorted(cum, r, side="right") - 1) for r in ranks})
    want = np.zeros(bins, dtype=bool)
    want[need] = True
    parts = {j: [] for j in need}
    for b in blocks():
        if len(b):
            k = np.clip(np.searchsorted(edges, b, side="right") - 1, 0, bins - 1)
            sel = want[k]
            for j in np.unique(k[sel]):
                parts[int(j)].append(b[sel][k[sel] == j])
    sorted_bins = {j: np.sort(np.concatenate(v)) if v else np.empty(0) for j, v in parts.items()}

    def value(r: int) -> float:
        j = int(np.searchsorted(cum, r, side="right") - 1)
        return float(sorted_bins[j][r - cum[j]])

    return [_lerp(value(p), value(x), g) for p, x, g in plan]
