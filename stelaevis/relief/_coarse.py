"""A coarse graph of a surface on which band-limited bases are computed (issue 14).

The plateau test of :func:`~stelaevis.relief.extraction._plateau_regions` asks how a
candidate's median height changes when the base's scale grows from ``sigma_B`` to 2 and 4
``sigma_B``. Such a base is band-limited: its normals are Gaussian sums of width at least the
vertex's own scale ``s_i`` (``sigma_B``, or less near a border or where the base bends), whose
spectrum at the wavelength ``s_i`` is ``exp(-2 pi^2) ~ 3e-9``. The *change* of the heights
between two such bases, ``dh = integral <dx, n_B' - n_B>``, is as smooth: the rough surface
enters it only through its tangential steps, the roughness along the normal multiplies a
difference of normals (second order). So the change is computed on a graph of clusters of
the vertices, a fraction of each vertex's own scale wide, and carried back to the vertices
(:meth:`CoarseGraph.to_fine`); the fine heights are those already known (pass 2's) plus it.

A cluster holds the vertices of one voxel of one ladder level, one facing (or crease) bucket,
one connected part of the integration's edges and one exclusion label, so that every
exclusion made of labels is exact on the clusters, thin objects' two sides stay apart and a
block's faces are not mixed. Its position is the area-weighted mean of its vertices', its
smoothing vector the sum of theirs (``vn vw``), its area the sum of theirs and its scale their
area-weighted geometric mean; its edges join the clusters that a mesh edge joins.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csgraph

from stelaevis.relief._mesh import adjacency, row_norms
from stelaevis.relief.base import _edge_metric, _vertex_gradient, base_normals
from stelaevis.relief.heights import integrate_heights, local_rereference, rereference


def _combined_key(cols: list[np.ndarray]) -> np.ndarray:
    """One int64 key per row of the non-negative integer columns (lexicographic order)."""
    spans = [int(c.max()) + 1 if len(c) else 1 for c in cols]
    if float(np.prod([float(x) for x in spans])) < 2.0 ** 62:
        key = np.zeros(len(cols[0]), dtype=np.int64)
        for c, sp in zip(cols, spans, strict=True):
            key = key * sp + c.astype(np.int64)
        return key
    # too many combinations for one int64: rank the rows instead
    order = np.lexsort(cols[::-1])
    srt = np.stack([c[order] for c in cols], axis=1)
    new = np.ones(len(order), dtype=bool)
    new[1:] = (srt[1:] != srt[:-1]).any(axis=1)
    key = np.empty(len(order), dtype=np.int64)
    key[order] = np.cumsum(new) - 1
    return key


class CoarseGraph:
    """Clusters of a surface's vertices, each ``share`` of its vertices' base scale wide.

    Parameters
    ----------
    V : (N, 3) vertices (mm, centred).
    vn : (N, 3) unit vertex normals.
    vw : (N,) smoothing weights of the base normals (vertex areas, 0 on creases).
    areas : (N,) vertex areas (mm²).
    scales : (N,) each vertex's base scale (mm).
    ladder : the base's scale ladder (mm, descending).
    E : (M, 2) the integration's edges.
    comp : (N,) their connected part of each vertex.
    buckets : (N,) int, the crease buckets (None: facing buckets of ``facing``).
    facing : (N, 3) smooth normals whose facing bucket separates the two sides of a thin
        object (the base normals of pass 2).
    label : (N,) int, exclusion labels (an exclusion is a union of labels).
    share : float
        Cluster width as a share of the ladder scale at or below each vertex's own.
    x0 : (N,) heights whose cluster means start the integration (pass 2's).
    """

    def __init__(self, V, vn, vw, areas, scales, ladder, E, comp, buckets, facing, label,
                 share, x0=None):
        from stelaevis.relief.smoothing import facing_bucket

        L = np.asarray(ladder, dtype=np.float64)
        s = np.clip(scales, L.min(), L.max())
        # the ladder level at or below the vertex's scale (its clusters resolve that scale)
        level = np.clip(np.ceil(np.log2(L[0] / s) - 1e-9), 0, max(len(L) - 1, 0)).astype(
            np.int64) if len(L) > 1 else np.zeros(len(V), dtype=np.int64)
        width = share * L[0] / 2.0 ** level
        lo = V.min(axis=0)
        ijk = np.floor((V - lo) / width[:, None]).astype(np.int64)
        bk = (np.asarray(buckets, dtype=np.int64) if buckets is not None
              else facing_bucket(np.ascontiguousarray(facing, dtype=np.float64)))
        cols = [level, ijk[:, 0], ijk[:, 1], ijk[:, 2], bk, np.asarray(comp, dtype=np.int64),
                np.asarray(label, dtype=np.int64)]
        _, cl = np.unique(_combined_key(cols), return_inverse=True)
        cl = cl.ravel()
        nc = int(cl.max()) + 1
        self.cl, self.n, self.nfine = cl, nc, len(V)
        A = np.bincount(cl, weights=areas, minlength=nc)
        w = np.maximum(A, 1e-300)
        self.areas = A
        self.V = np.stack([np.bincount(cl, weights=areas * V[:, d], minlength=nc) / w
                           for d in range(3)], axis=1)
        vec = np.stack([np.bincount(cl, weights=vw * vn[:, d], minlength=nc)
                        for d in range(3)], axis=1)
        avn = np.stack([np.bincount(cl, weights=areas * vn[:, d], minlength=nc)
                        for d in range(3)], axis=1)
        ln = row_norms(vec)
        la = np.maximum(row_norms(avn), 1e-300)
        self.vw = ln
        self.vn = np.where(ln[:, None] > 0, vec / np.maximum(ln, 1e-300)[:, None],
                           avn / la[:, None])
        self.scales = np.exp(np.bincount(cl, weights=areas * np.log(s),
                                         minlength=nc) / w)
        first = np.full(nc, -1, dtype=np.int64)
        first[cl[::-1]] = np.arange(len(cl))[::-1]
        self.label = np.asarray(label)[first]
        self.buckets = None if buckets is None else np.asarray(buckets)[first]
        Ec = cl[E]
        Ec = Ec[Ec[:, 0] != Ec[:, 1]]
        Ec = np.sort(Ec, axis=1)
        Ec = np.unique(Ec[:, 0] * nc + Ec[:, 1]) if len(Ec) else np.zeros(0, dtype=np.int64)
        self.E = np.stack([Ec // nc, Ec % nc], axis=1)
        self.ncomp, self.comp = csgraph.connected_components(adjacency(self.E, nc),
                                                              directed=False)
        self.x0 = (None if x0 is None
                   else np.bincount(cl, weights=areas * x0, minlength=nc) / w)
        self._ncache: dict = {}
        self._rcache: dict = {}
        self._scache: dict = {}
        self._metric = None

    def normals(self, exclude, k: float, ladder, *, allow=None, recentre=True, check=None):
        """The base normals of the clusters at ``k`` times every scale without ``exclude``."""
        L = [float(sc) * k for sc in ladder]
        cache = self._ncache.setdefault(round(float(k), 9), {})
        kw = {"buckets": self.buckets, "allow": allow} if allow is not None else {}
        return base_normals(self.V, self.vn, self.vw, self.scales * k, L, exclude=exclude,
                            cache=cache, check=check, recentre=self.E if recentre else None,
                            **kw)

    def heights(self, exclude, k: float, ladder, sigma_b: float, *, allow=None, solver="auto",
                local_reference=True, recentre=True, check=None):
        """The heights over a base of ``k`` times every scale with ``exclude`` left out.

        Pass 2's steps on the clusters: base normals (recentred), integration (to 1e-6,
        from the cluster means of ``x0``), the reference to the base outside ``exclude`` and
        its local level at ``k sigma_b``. ``exclude`` (bool, per cluster).
        """
        L = [float(sc) * k for sc in ladder]
        cache = self._ncache.setdefault(round(float(k), 9), {})
        kw = {"buckets": self.buckets, "allow": allow} if allow is not None else {}
        nB = base_normals(self.V, self.vn, self.vw, self.scales * k, L, exclude=exclude,
                          cache=cache, check=check, recentre=self.E if recentre else None, **kw)
        h, _ = integrate_heights(self.V, self.E, nB, self.areas, x0=self.x0, solver=solver,
                                 cache=self._scache, tol=1e-6, check=check)
        h = rereference(h, self.comp, self.ncomp, ~exclude)
        if local_reference:
            h = local_rereference(self.V, nB, h, self.areas, ~exclude, k * sigma_b,
                                  self._rcache, **kw)
        return h

    def to_fine(self, f, V, rows=None) -> np.ndarray:
        """A smooth per-cluster field ``f`` at the vertices ``V`` (``rows``, bool: only those).

        Linear from the cluster's value and its least-squares gradient over the coarse edges:
        ``f_J + grad f_J . (x_i - X_J)``. Returns (N,), zero outside ``rows``.
        """
        f = np.asarray(f, dtype=np.float64)
        if f.ndim == 2:
            return np.stack([self.to_fine(f[:, d], V, rows) for d in range(f.shape[1])],
                            axis=1)
        if self._metric is None:
            self._metric = _edge_metric(self.V, self.E)
        g = _vertex_gradient(self.E, self._metric, f)
        out = np.zeros(self.nfine)
        idx = np.arange(self.nfine) if rows is None else np.flatnonzero(rows)
        c = self.cl[idx]
        out[idx] = f[c] + np.einsum("ij,ij->i", g[c], V[idx] - self.V[c])
        return out
