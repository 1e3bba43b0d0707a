"""Tile plans: spatial tiles with halos, sized from each capability's declared parameters.

Every vertex belongs to exactly one tile's *core* (a box of a k-d partition of the bounding
box); the tile also loads every face that has a vertex within the *halo* of its core (the core
box grown by ``halo`` mm on every side), and the vertices of those faces. The halo is the reach
of the capability (:func:`halo`): how far from a vertex the in-core computation looks. With it,
every core vertex sees exactly its in-core neighbourhood, so the stitched result equals the
in-core one (see ``docs/scale.md`` for what is and is not bit-identical).

The partition splits the longest side of a box at the median of the vertex-density histogram of
:func:`~stelaevis.tiles.stats.mesh_stats` until the vertices of every tile *with its halo*
fit the per-tile budget (derived from the worker memory and the capability's bytes per vertex).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stelaevis._core.errors import InvalidParameterError


@dataclass
class Tile:
    """One tile of a plan.

    Its index, core box ``[lo, hi)`` (mm; ±inf on the outer sides), estimated vertex counts of
    the core and of the core plus halo.
    """

    index: int
    lo: np.ndarray
    hi: np.ndarray
    n_core: int
    n_load: int

    def to_json(self) -> dict:
        """A JSON-able dict."""
        return {"index": self.index, "lo": [float(x) for x in self.lo],
                "hi": [float(x) for x in self.hi], "n_core": int(self.n_core),
                "n_load": int(self.n_load)}

    @classmethod
    def from_json(cls, d: dict) -> Tile:
        """The tile of :meth:`to_json`'s dict."""
        return cls(int(d["index"]), np.asarray(d["lo"], float), np.asarray(d["hi"], float),
                   int(d["n_core"]), int(d["n_load"]))


@dataclass
class TilePlan:
    """The tiles of one run, the halo (mm) and the per-tile vertex budget they were made for."""

    tiles: list[Tile]
    halo: float
    budget: int

    def __len__(self) -> int:
        return len(self.tiles)

    def to_json(self) -> dict:
        """A JSON-able dict."""
        return {"halo": float(self.halo), "budget": int(self.budget),
                "tiles": [t.to_json() for t in self.tiles]}

    @classmethod
    def from_json(cls, d: dict) -> TilePlan:
        """The plan of :meth:`to_json`'s dict."""
        return cls([Tile.from_json(t) for t in d["tiles"]], float(d["halo"]), int(d["budget"]))

    @property
    def overhead(self) -> float:
        """Loaded vertices / core vertices (estimated): the cost of the halos."""
        core = sum(t.n_core for t in self.tiles)
        return sum(t.n_load for t in self.tiles) / max(core, 1)


def _cell_range(lo, hi, origin, cell, dims):
    """Histogram cell index ranges [a, b) overlapping the box [lo, hi]."""
    a = np.floor((np.maximum(lo, origin) - origin) / cell).astype(np.int64)
    b = np.floor((np.minimum(hi, origin + dims * cell) - origin) / cell).astype(np.int64) + 1
    return np.clip(a, 0, dims), np.clip(b, 0, dims)


class _Counter:
    """Vertex counts of boxes from the density histogram (summed-volume table)."""

    def __init__(self, stats):
        H = np.asarray(stats.hist, dtype=np.int64)
        self.dims = np.array(H.shape)
        S = np.zeros(tuple(self.dims + 1), dtype=np.int64)
        S[1:, 1:, 1:] = H.cumsum(0).cumsum(1).cumsum(2)
        self.S = S
        self.origin = np.asarray(stats.hist_origin, float)
        self.cell = float(stats.hist_cell)

    def cells(self, a, b) -> int:
        S = self.S
        return int(S[b[0], b[1], b[2]] - S[a[0], b[1], b[2]] - S[b[0], a[1], b[2]]
                   - S[b[0], b[1], a[2]] + S[a[0], a[1], b[2]] + S[a[0], b[1], a[2]]
                   + S[b[0], a[1], a[2]] - S[a[0], a[1], a[2]])

    def box(self, lo, hi) -> int:
        a, b = _cell_range(lo, hi, self.origin, self.cell, self.dims)
        if np.any(b <= a):
            return 0
        return self.cells(a, b)


def plan_tiles(stats, halo_mm: float, *, budget: int | None = None,
               n_tiles: int | None = None, min_side: float | None = None) -> TilePlan:
    """A k-d partition of the mesh into tiles whose core + halo hold at most ``budget`` vertices.

    Parameters
    ----------
    stats : MeshStats
    halo_mm : float
        The halo of the capability (:func:`halo`).
    budget : int, optional
        Most vertices a tile may load (core + halo), estimated from the histogram (its cells
        make the estimate an upper bound). Default: no limit (then ``n_tiles`` decides).
    n_tiles : int, optional
        Split at least until there are this many tiles (e.g. one per worker).
    min_side : float, optional
        Do not split boxes narrower than this (default: 2 histogram cells, at least the halo).

    Raises
    ------
    InvalidParameterError
        When a tile cannot be made small enough: its halo alone holds more than ``budget``
        vertices (the fix: more memory per worker, or a smaller radius).
    """
    C = _Counter(stats)
    h = float(halo_mm)
    lo0 = np.asarray(stats.lo, float)
    hi0 = np.asarray(stats.hi, float)
    side_min = max(2.0 * C.cell, 0.5 * h) if min_side is None else float(min_side)
    budget = int(budget) if budget else None
    want = max(int(n_tiles or 1), 1)

    def load(lo, hi):
        return C.box(lo - h, hi + h)

    # boxes: (lo, hi) in mm over the bounding box; outer sides are widened to ±inf at the end
    boxes = [(lo0.copy(), hi0.copy())]
    for _ in range(100_000):
        sizes = [load(lo, hi) for lo, hi in boxes]
        over = [i for i, s in enumerate(sizes) if budget is not None and s > budget]
        if over:
            i = max(over, key=lambda k: sizes[k])
        elif len(boxes) < want:
            i = int(np.argmax([C.box(lo, hi) for lo, hi in boxes]))
        else:
            break
        lo, hi = boxes[i]
        split = _split(C, lo, hi, side_min)
        if split is None:
            if budget is not None and sizes[i] > budget:
                raise InvalidParameterError(
                    f"a tile of {np.round(hi - lo, 1).tolist()} mm with its halo of {h:.3g} mm "
                    f"holds ~{sizes[i]:,} vertices, more than the budget of {budget:,} per tile:"
                    " give the workers more memory (memory_limit), or use a smaller radius")
            break
        axis, x = split
        a_hi = hi.copy()
        a_hi[axis] = x
        b_lo = lo.copy()
        b_lo[axis] = x
        boxes[i] = (lo, a_hi)
        boxes.insert(i + 1, (b_lo, hi))
    tiles = []
    for k, (lo, hi) in enumerate(boxes):
        clo, chi = lo.copy(), hi.copy()
        clo[lo <= lo0] = -np.inf
        chi[hi >= hi0] = np.inf
        tiles.append(Tile(k, clo, chi, C.box(lo, hi), load(lo, hi)))
    return TilePlan(tiles, h, budget or 0)


def _split(C: _Counter, lo, hi, side_min):
    """The (axis, coordinate) that splits the box at its median vertex, or None.

    Along its longest side, on a histogram cell boundary; None when the box is too narrow or
    cannot be split.
    """
    order = np.argsort(-(hi - lo))
    for axis in order:
        if hi[axis] - lo[axis] < 2 * side_min:
            continue
        a, b = _cell_range(lo, hi, C.origin, C.cell, C.dims)
        counts = []
        for j in range(a[axis], b[axis]):
            aa, bb = a.copy(), b.copy()
            aa[axis], bb[axis] = j, j + 1
            counts.append(C.cells(aa, bb))
        counts = np.asarray(counts)
        if counts.sum() == 0:
            continue
        cum = np.cumsum(counts)
        j = int(np.searchsorted(cum, cum[-1] / 2.0))
        x = C.origin[axis] + (a[axis] + j + 1) * C.cell
        x = min(max(x, lo[axis] + side_min), hi[axis] - side_min)
        return int(axis), float(x)
    return None


def core_mask(P: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vertices in the core box [lo, hi) (half-open: every point in exactly one tile)."""
    return np.all((P >= lo) & (P < hi), axis=1)


def tiles_for_budget(tiles, n_vertices: int) -> int | None:
    """The per-tile budget for ``tiles=int`` (an approximate tile count) or None."""
    if tiles in (None, "auto"):
        return None
    try:
        k = int(tiles)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"tiles must be 'auto' or a number of tiles, got {tiles!r}") from None
    if k < 1:
        raise InvalidParameterError(f"tiles must be >= 1, got {tiles!r}")
    return k
