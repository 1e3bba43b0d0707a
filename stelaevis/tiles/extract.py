"""Cut one tile (core + halo) out of a big binary PLY without loading the rest.

The tile holds every face with at least one vertex in the halo box (the core box grown by the
halo) and the vertices of those faces; vertices keep the file's order and faces too (sorted
global ids), so every per-vertex sum of the in-core kernels (normals, areas, ring averages)
adds the same terms in the same order. Only the blocks of the file whose bounding box (for
vertices) or vertex-id range (for faces) can touch the tile are read (the block index comes
from :func:`~stelaevis.tiles.stats.mesh_stats`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stelaevis.tiles.plan import core_mask


@dataclass
class TileMesh:
    """A tile's mesh (core and halo) cut out of a file.

    ``V`` (n, 3) float64 mm, ``F`` (m, 3) int64 local ids, ``gid`` (n,)
    global vertex ids (ascending), ``core`` (n,) bool, ``fid`` (m,) global face ids, and
    ``exact_edges``: per vertex, whether it lies in the halo box, where its edges are whole
    (every face of an edge with such an end is in the tile, so the tile knows whether the edge
    is open); ``box`` the core box, ``index`` the tile's number in its plan.
    """

    V: np.ndarray
    F: np.ndarray
    gid: np.ndarray
    core: np.ndarray
    fid: np.ndarray
    exact_edges: np.ndarray
    box: tuple = ()             # (lo, hi) of the core
    index: int = -1             # the tile's index in its plan

    @property
    def n_core(self) -> int:
        """Number of core vertices."""
        return int(self.core.sum())


def load_tile(ply, stats, lo, hi, halo: float) -> TileMesh:
    """Read the tile with core box ``[lo, hi)`` and halo ``halo`` (mm) from ``ply``."""
    from stelaevis.tiles import _kernels as K

    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    e_lo, e_hi = lo - halo, hi + halo                     # the halo box E
    m = 1.01 * float(stats.max_edge) + 1e-9
    x_lo, x_hi = e_lo - m, e_hi + m                       # E grown by an edge: whole faces
    block = int(stats.block)
    vb = np.asarray(stats.vertex_blocks).reshape(-1, 6)
    ids_parts, pos_parts, inE_parts = [], [], []
    n = int(stats.n_vertices)
    inE_all = np.zeros(n, dtype=bool)
    for k in range(len(vb)):
        if np.any(vb[k, 3:] < x_lo) or np.any(vb[k, :3] > x_hi):
            continue
        s = k * block
        P = ply.xyz(ply.vertex_block(s, s + block), s)
        idx = np.flatnonzero(K.in_box(P, x_lo, x_hi))
        inE = K.in_box(P[idx], e_lo, e_hi)
        ids_parts.append(idx + s)
        pos_parts.append(P[idx])
        inE_parts.append(inE)
        inE_all[idx[inE] + s] = True
    gidX = np.concatenate(ids_parts) if ids_parts else np.empty(0, np.int64)
    PX = np.concatenate(pos_parts) if pos_parts else np.empty((0, 3))
    inEX = np.concatenate(inE_parts) if inE_parts else np.empty(0, bool)
    if len(gidX):
        gmin, gmax = int(gidX[inEX].min(initial=n)), int(gidX[inEX].max(initial=-1))
    else:
        gmin, gmax = n, -1
    fb = np.asarray(stats.face_blocks).reshape(-1, 2)
    f_parts, fid_parts = [], []
    for k in range(len(fb)):
        if fb[k, 1] < gmin or fb[k, 0] > gmax:
            continue
        s = k * block
        F = ply.face_block(s, s + block)
        sel = np.flatnonzero(K.faces_touching(F, inE_all))
        f_parts.append(F[sel])
        fid_parts.append(sel + s)
    Fg = np.concatenate(f_parts) if f_parts else np.empty((0, 3), np.int64)
    fid = np.concatenate(fid_parts) if fid_parts else np.empty(0, np.int64)
    # global ids -> rows of the candidates (all the faces' corners are candidates): a lookup
    # table over the candidates' id range when it is compact (file order follows space, as
    # scans and grids do), else a binary search
    pos = _rows_of(gidX, Fg)
    if len(Fg) and (pos.min() < 0 or not np.array_equal(gidX[pos], Fg)):
        raise RuntimeError("a face of the tile reaches farther than the longest edge: the "
                           "mesh statistics do not belong to this file")
    used = np.zeros(len(gidX), dtype=bool)
    used[pos.ravel()] = True
    rows = np.flatnonzero(used)
    remap = np.cumsum(used) - 1
    V = PX[rows]
    F = remap[pos]
    return TileMesh(V=V, F=F, gid=gidX[rows], core=core_mask(V, lo, hi), fid=fid,
                    exact_edges=inEX[rows], box=(lo, hi))


def _rows_of(sorted_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Positions of ``ids`` in the ascending ``sorted_ids``.

    -1 or a wrong row where absent: the caller checks.
    """
    if len(sorted_ids) == 0:
        return np.full(ids.shape, -1, dtype=np.int64)
    base = int(sorted_ids[0])
    span = int(sorted_ids[-1]) - base + 1
    if span <= 8 * len(sorted_ids) + 4096:
        from stelaevis.tiles import _kernels as K

        lut = np.full(span, -1, dtype=np.int64)
        lut[sorted_ids - base] = np.arange(len(sorted_ids))
        return K.lookup_rows(np.ascontiguousarray(ids), lut, base)
    return np.minimum(np.searchsorted(sorted_ids, ids), len(sorted_ids) - 1)


def open_edges(tm: TileMesh) -> np.ndarray:
    """Local (k, 2) open edges of the tile that are open in the whole mesh too.

    An edge with an end in the halo box has all its faces in the tile, so its face count is the
    in-core one; other edges (at the rim of the tile) are left out.
    """
    from stelaevis._core.meshutil import unique_edges

    e, c = unique_edges(tm.F)
    b = e[c == 1]
    ok = tm.exact_edges[b[:, 0]] | tm.exact_edges[b[:, 1]]
    return b[ok]
