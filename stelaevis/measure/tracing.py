"""Tracings: the outlines of relief regions drawn in an orthographic view at a true scale.

An archaeologist's tracing of a carved stone: the outlines of the figures (the relief regions of
:func:`stelaevis.extract_relief`, or any 0/1 mask layer) as closed black lines in an orthographic
view of the side that carries them, optionally filled (grey or hatched), optionally with the
relief-edge or valley lines of :func:`stelaevis.relief_edges` inside, the object's silhouette, a
scale bar and a caption with the provenance. :func:`trace` computes the drawing (object mm in the
view plane); :meth:`Tracing.save` writes it (:mod:`stelaevis.documents.tracing`: an SVG whose
user unit is one paper mm, so it prints at the stated scale, a PNG at the stated dpi, a JSON
record).

How the outlines are found
--------------------------
1. **Iso-line of the mask.** The layer m (0/1, or any value in [0, 1]) is linear on each
   triangle; the outline is its 0.5 iso-line (marching triangles: one straight segment per
   triangle whose corners are not all on one side). Where the layer is ``relief_mask`` and the
   mesh carries ``relief_height`` and the extraction's threshold τ (``relief_info``), the
   crossing on an edge is moved to where the linear height crosses τ, when the two corners'
   labels agree with the threshold (the convention of the region table's areas,
   :func:`stelaevis.relief.table.region_areas`); else it is the midpoint. Each segment is
   oriented with the region on its left (seen along the face normal).
2. **Open borders.** Where a region reaches an open border of the mesh (a hole, the edge of a
   scan), the part of the border inside the region closes the outline (drawn dashed), so every
   outline is a closed loop.
3. **Chaining.** Segments are chained into loops through their shared edge crossings.
4. **View.** ``side="best"``: each of the six principal sides
   (:func:`stelaevis.measure.projection.view_axes`) and the regions' own direction (minus the
   vector area ½ ∮ x × dx of the kept outlines, equal to Σ of their triangles' area vectors:
   the direction of the largest projected area) is scored by Σ over the kept regions of
   projected area × visible share of the outline; the best principal side is taken unless the
   regions' direction scores more than :data:`REGIONS_GAIN` times as much (a principal view
   matches the object's plates and other drawings). Else the named principal side, or a given
   direction. Image up: ``up``, else the file's +z, or +y when looking along z (a named side
   keeps the principal frame's up).
5. **Visibility.** One ray per outline point from in front of the object along the viewing
   direction (Embree, :class:`stelaevis._core.rays.RayScene`): a point is hidden when the ray
   meets the surface more than half a mean edge before it; a segment is drawn when both its ends
   are visible.
6. **What is seen.** One ray per pixel (half the PNG's pixel, at most :data:`SILHOUETTE_PX`
   across)
   gives the object's silhouette and, per region, the part of it seen: a hit is inside when its
   face is, or when it lies on the inside of the iso-line's segment across a face it cuts (so
   the raster agrees with the outline). Its outlines (marching squares) are the fill; where a
   region's outline is hidden (a rounded figure hides its own foot), the edge of the part seen
   (its occluding contour) is drawn instead, so every figure is closed in the drawing.
7. **Simplification.** Douglas–Peucker at half the object pixel of the PNG (25.4 / (dpi ·
   scale) mm, or ``mm_per_pixel``).

Areas: a region's surface area and its projected (enclosed) area in the view are summed over
its triangles' parts up to the iso-line (exact for the piecewise-linear outline); the enclosed
area of the chained loops equals the projected area (Stokes), which the tests check.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["FILLS", "LINES", "SCALES", "TracedRegion", "Tracing", "auto_scale", "contour_loops",
           "mask_layers", "trace"]

#: fills of the regions
FILLS = ("none", "grey", "hatch")
#: the lines drawn inside the regions (kinds of :func:`stelaevis.relief_edges`)
LINES = ("none", "relief", "valleys", "ridges")
#: the usual drawing scales (paper mm per object mm), largest first: the automatic scale is
#: the largest that fits the drawing on A4 (:data:`FIT_MM`)
SCALES = (10.0, 5.0, 2.0, 1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)
#: the drawing area of the automatic scale, paper mm (A4 portrait less margins and caption)
FIT_MM = (180.0, 230.0)
#: views: the side facing the regions, or a principal side
VIEWS = ("best", "front", "back", "left", "right", "top", "bottom")
#: ``side="best"`` takes the regions' own direction over the best principal side only when it
#: scores this much more (projected area × visible share of the outline)
REGIONS_GAIN = 1.25
#: a silhouette raster has at most this many pixels across its longest side
SILHOUETTE_PX = 1500


# ------------------------------------------------------------------------------- the results
@dataclass
class TracedRegion:
    """One region of a tracing (object mm in the view plane: u right, v up).

    Parameters
    ----------
    number : int
        Rank in the tracing (1 = the largest surface area).
    loops : list of (k, 2) arrays
        The whole outline, closed loops (first point not repeated), region on the left
        (counter-clockwise outer outlines, clockwise holes, seen from the viewer), simplified;
        hidden parts included (the fill uses them).
    visible : list of (k, 2) arrays
        The visible parts of the outline that are iso-line, open polylines, simplified.
    border : list of (k, 2) arrays
        The visible parts that follow an open border of the mesh (drawn dashed).
    area_mm2 : float
        Surface area of the region up to its outline, mm².
    projected_area_mm2 : float
        Signed area of the region projected on the view plane, mm² (parts facing away count
        negative): the area enclosed by ``loops``.
    centroid : (2,) array
        Centroid of the projected area in the view plane, mm (u, v).
    centroid_3d : (3,) array
        Area-weighted centroid of the region's surface, mm.
    visible_fraction : float
        Share of the outline's length (3-D) that is visible.
    relief_region : int, optional
        The ``relief_region`` id of most of its vertices (the region table's row), if any.
    seen : list of (k, 2) arrays
        Closed outlines of the part of the region seen in the view (ray-cast raster at the
        pixel of the silhouette; even-odd), the fill.
    occluding : list of (k, 2) arrays
        Where the outline is hidden, the region's own visible edge in the view (its occluding
        contour, from the same raster): open polylines.
    """

    number: int
    loops: list
    visible: list
    border: list
    area_mm2: float
    projected_area_mm2: float
    centroid: np.ndarray
    centroid_3d: np.ndarray
    visible_fraction: float
    relief_region: int | None = None
    seen: list = field(default_factory=list)
    occluding: list = field(default_factory=list)

    def row(self) -> dict:
        """The JSON-ready figures of the region (no coordinates)."""
        return {"number": self.number, "area_mm2": self.area_mm2,
                "projected_area_mm2": self.projected_area_mm2,
                "centroid_u_mm": float(self.centroid[0]), "centroid_v_mm": float(self.centroid[1]),
                "centroid_3d_mm": [float(x) for x in self.centroid_3d],
                "visible_fraction": self.visible_fraction, "relief_region": self.relief_region,
                "loops": len(self.loops)}


@dataclass
class Tracing:
    """A tracing of relief regions in one orthographic view (:func:`trace`).

    Coordinates are object mm in the view plane: ``(u, v) = ((x − center)·a_u, (x − center)·a_v)``,
    u right, v up, seen along ``d``.

    Parameters
    ----------
    name : str
        Object name printed in the caption.
    layer : str
        The mask layer traced.
    view : str
        ``best``, a principal side, or ``direction``.
    axes : (3, 3) array
        Rows a_u (image right), a_v (image up), d (viewing direction).
    center : (3,) array
        Origin of the view plane, mm.
    scale : float
        Paper mm per object mm.
    dpi : float
        Resolution of the PNG on paper.
    pixel : float
        Object mm per PNG pixel (25.4 / (dpi · scale)).
    regions : list of TracedRegion
        The regions drawn, largest first.
    extent : (4,) array
        u_min, v_min, u_max, v_max of the drawing, object mm.
    fill : str
        One of :data:`FILLS`.
    lines : list of (k, 2) arrays
        Visible inner lines (relief edges, valleys or ridges), object mm.
    lines_kind : str
        One of :data:`LINES`.
    silhouette : list of (k, 2) arrays
        The object's outline in the view (closed loops), object mm; empty without ``outline``.
    tolerance : float
        Simplification tolerance, object mm.
    parameters : dict
        The call's parameters and the values chosen from the data.
    provenance : dict
        Input hash, version, history.
    relief : dict
        The extraction's figures used (kind, threshold, base scale, number of regions), if any.
    """

    name: str
    layer: str
    view: str
    axes: np.ndarray
    center: np.ndarray
    scale: float
    dpi: float
    pixel: float
    regions: list
    extent: np.ndarray
    fill: str = "none"
    lines: list = field(default_factory=list)
    lines_kind: str = "none"
    silhouette: list = field(default_factory=list)
    tolerance: float = 0.0
    parameters: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    relief: dict = field(default_factory=dict)

    @property
    def scale_label(self) -> str:
        """The scale as printed: ``"1:2"``, ``"1:1"``, ``"2:1"``."""
        from stelaevis.measure.plate import scale_label

        return scale_label(self.scale)

    def record(self) -> dict:
        """A JSON-ready description (view, scale, regions' figures, parameters, provenance)."""
        import json

        a_u, a_v, d = self.axes
        return json.loads(json.dumps({
            "software": "stelaevis", "unit": "mm", "name": self.name, "layer": self.layer,
            "view": self.view, "image_right": a_u.tolist(), "image_up": a_v.tolist(),
            "view_direction": d.tolist(), "center": self.center.tolist(),
            "extent_uv_mm": [float(x) for x in self.extent],
            "scale": self.scale, "scale_label": self.scale_label, "dpi": self.dpi,
            "pixel_mm": self.pixel, "tolerance_mm": self.tolerance, "fill": self.fill,
            "lines": self.lines_kind, "regions": [r.row() for r in self.regions],
            "relief": self.relief, "parameters": self.parameters,
            "provenance": self.provenance,
        }, default=provenance._json_default))

    def save(self, path: str | os.PathLike, *, formats: Sequence[str] | None = None,
             overwrite: bool = False) -> list[str]:
        """Write the tracing (:func:`stelaevis.documents.tracing.write_tracing`); the paths."""
        from stelaevis.documents.tracing import write_tracing

        return write_tracing(self, path, formats=formats, overwrite=overwrite)


# ------------------------------------------------------------------------------- the contour
def _edge_table(F: np.ndarray, n: int):
    """Unique edges (E, 2) sorted per row, face → edge of corner k → k+1 (M, 3), face counts."""
    half = np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)
    e = np.sort(half, axis=1)
    keys, inv, cnt = np.unique(e[:, 0] * np.int64(n) + e[:, 1], return_inverse=True,
                               return_counts=True)
    edges = np.stack([keys // n, keys % n], axis=1)
    return edges, inv.reshape(-1, 3), cnt


@dataclass
class _Contour:
    """The iso-line of a mask on a mesh: nodes, oriented segments, per-face pieces."""

    P: np.ndarray            # (K, 3) node positions
    seg: np.ndarray          # (S, 2) node indices, region on the left
    border: np.ndarray       # (S,) bool: the segment runs along an open border
    label: np.ndarray        # (S,) component label of the segment's region
    comp: np.ndarray         # (N,) component label per vertex (-1 outside)
    n_comp: int
    area: np.ndarray         # (n_comp,) surface area up to the iso-line
    vector_area: np.ndarray  # (n_comp, 3) Σ ½ (b − a) × (c − a) of the parts inside
    moment: np.ndarray       # (n_comp, 3) Σ area · centroid (surface)
    pieces: tuple            # per face part inside: (label, A vec (3,), centroid (3,)) arrays
    face_label: np.ndarray = None   # (M,) label of the face's inside part (-1: none)
    cut: tuple = ()          # mixed faces: (faces, p1, p2, q) barycentric (w1, w2) of the
    #                          iso-line's ends and of an inside corner


def contour_loops(V: np.ndarray, F: np.ndarray, m: np.ndarray, *,
                  height: np.ndarray | None = None, borders: bool = True) -> _Contour:
    """The 0.5 iso-line of a per-vertex layer ``m`` in [0, 1] on a triangle mesh.

    Parameters
    ----------
    V : (N, 3) array
        Vertices, mm.
    F : (M, 3) int array
        Triangles (consistently oriented for areas of the right sign).
    m : (N,) array
        The layer (a 0/1 mask, or values in [0, 1]); inside where m > 0.5.
    height : (N,) array, optional
        A signed level s (inside where s > 0) that places the crossing on an edge whose
        corners' labels agree with its sign (s_a / (s_a − s_b)); else the 0.5 crossing of m.
    borders : bool
        Close the outlines along the open borders of the mesh.

    Returns
    -------
    _Contour
        Nodes, oriented segments (region on the left), their labels, per-region areas.
    """
    from scipy import sparse
    from scipy.sparse import csgraph

    n = len(V)
    inside = m > 0.5
    edges, fe, cnt = _edge_table(F, n)
    a, b = edges[:, 0], edges[:, 1]
    # regions: connected components of the inside vertices over edges inside
    both = inside[a] & inside[b]
    g = sparse.coo_matrix((np.ones(int(both.sum())), (a[both], b[both])), shape=(n, n))
    _, lab = csgraph.connected_components(g, directed=False)
    ids = np.flatnonzero(inside)
    comp = np.full(n, -1, np.int64)
    if len(ids):
        _, comp[ids] = np.unique(lab[ids], return_inverse=True)
    n_comp = int(comp.max()) + 1 if len(ids) else 0

    cross = inside[a] != inside[b]
    ga, gb = m[a] - 0.5, m[b] - 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, ga / (ga - gb), 0.5)
        if height is not None:
            sa, sb = height[a], height[b]
            agree = ((sa > 0) == inside[a]) & ((sb > 0) == inside[b])
            t = np.where(cross & agree, sa / (sa - sb), t)
    t = np.clip(np.nan_to_num(t, nan=0.5), 0.0, 1.0)

    fin = inside[F]
    c = fin.sum(axis=1)
    one = np.flatnonzero(c == 1)
    two = np.flatnonzero(c == 2)
    k1 = np.argmax(fin[one], axis=1)
    k2 = np.argmin(fin[two], axis=1)
    # one inside at corner k: p(e_k) -> p(e_{k-1}); one outside at k: p(e_{k-1}) -> p(e_k)
    s_a = np.concatenate([fe[one, k1], fe[two, (k2 - 1) % 3]])
    s_b = np.concatenate([fe[one, (k1 - 1) % 3], fe[two, k2]])
    s_lab = np.concatenate([comp[F[one, k1]], comp[F[two, (k2 + 1) % 3]]])
    s_border = np.zeros(len(s_a), bool)
    E = len(edges)
    if borders:
        hb = np.flatnonzero(cnt[fe.reshape(-1)] == 1)        # half-edges on an open border
        f, k = np.divmod(hb, 3)
        u, w = F[f, k], F[f, (k + 1) % 3]
        e = fe[f, k]
        iu, iw = inside[u], inside[w]
        sel = iu | iw
        s_a = np.concatenate([s_a, np.where(iu[sel], E + u[sel], e[sel])])
        s_b = np.concatenate([s_b, np.where(iw[sel], E + w[sel], e[sel])])
        s_lab = np.concatenate([s_lab, np.where(iu[sel], comp[u[sel]], comp[w[sel]])])
        s_border = np.concatenate([s_border, np.ones(int(sel.sum()), bool)])
    used, seg = np.unique(np.concatenate([s_a, s_b]), return_inverse=True)
    seg = seg.reshape(2, -1).T
    P = np.empty((len(used), 3))
    isv = used >= E
    P[isv] = V[used[isv] - E]
    ce = used[~isv]
    P[~isv] = V[a[ce]] + t[ce, None] * (V[b[ce]] - V[a[ce]])

    # the parts of the faces inside: whole faces, corner triangles, face minus corner triangle
    def node(ei):
        return V[a[ei]] + t[ei, None] * (V[b[ei]] - V[a[ei]])

    full = np.flatnonzero(c == 3)
    X = V[F]
    tri_full = X[full]
    tri_one = np.stack([X[one, k1], node(fe[one, k1]), node(fe[one, (k1 - 1) % 3])], axis=1)
    tri_two = np.stack([X[two, k2], node(fe[two, k2]), node(fe[two, (k2 - 1) % 3])], axis=1)

    def vec(T):
        return 0.5 * np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])

    A_two_face = vec(X[two])
    A_two_cut = vec(tri_two)
    pieces_lab = np.concatenate([comp[F[full, 0]], comp[F[one, k1]], comp[F[two, (k2 + 1) % 3]]])
    pieces_A = np.concatenate([vec(tri_full), vec(tri_one), A_two_face - A_two_cut])
    # centroid of a quad = (A_face g_face − A_cut g_cut) / (A_face − A_cut), by area magnitude
    af, ac = np.linalg.norm(A_two_face, axis=1), np.linalg.norm(A_two_cut, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g_two = ((af[:, None] * X[two].mean(axis=1) - ac[:, None] * tri_two.mean(axis=1))
                 / (af - ac)[:, None])
    g_two = np.where(np.isfinite(g_two), g_two, X[two].mean(axis=1))
    pieces_g = np.concatenate([tri_full.mean(axis=1), tri_one.mean(axis=1), g_two])
    mag = np.linalg.norm(pieces_A, axis=1)
    area = np.bincount(pieces_lab, weights=mag, minlength=n_comp)
    vector_area = np.stack([np.bincount(pieces_lab, weights=pieces_A[:, j], minlength=n_comp)
                            for j in range(3)], axis=1) if n_comp else np.zeros((0, 3))
    moment = np.stack([np.bincount(pieces_lab, weights=mag * pieces_g[:, j], minlength=n_comp)
                       for j in range(3)], axis=1) if n_comp else np.zeros((0, 3))

    def bary(fi, kk):
        """(w1, w2) barycentrics of the crossing on edge kk (corner kk -> kk+1) of faces fi."""
        ei = fe[fi, kk]
        frac = np.where(F[fi, kk] == a[ei], t[ei], 1.0 - t[ei])
        W = np.zeros((len(fi), 3))
        W[np.arange(len(fi)), kk] = 1.0 - frac
        W[np.arange(len(fi)), (kk + 1) % 3] += frac
        return W[:, 1:]

    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    cut_f = np.concatenate([one, two])
    cut_k = np.concatenate([k1, k2])
    cut = (cut_f, bary(cut_f, cut_k), bary(cut_f, (cut_k - 1) % 3),
           corners[np.concatenate([k1, (k2 + 1) % 3])])
    face_label = np.full(len(F), -1, np.int64)
    face_label[full] = comp[F[full, 0]]
    face_label[one] = comp[F[one, k1]]
    face_label[two] = comp[F[two, (k2 + 1) % 3]]
    return _Contour(P=P, seg=seg, border=s_border, label=s_lab, comp=comp, n_comp=n_comp,
                    area=area, vector_area=vector_area, moment=moment,
                    pieces=(pieces_lab, pieces_A, pieces_g), face_label=face_label, cut=cut)


def chain(seg: np.ndarray, n_nodes: int) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Chain oriented segments into polylines through their shared nodes.

    Parameters
    ----------
    seg : (S, 2) int array
        Segments (start node, end node).
    n_nodes : int
        Number of nodes.

    Returns
    -------
    list of (nodes, segments, closed)
        The node sequence (a closed chain ends where it starts, the start not repeated), the
        segment indices along it (in the chain's direction), whether it closes. A chain is
        walked along the segments' directions where it can, against them where the mesh's
        orientation flips, and turned to the direction most of its segments have.
    """
    S = len(seg)
    if S == 0:
        return []
    order_a = np.argsort(seg[:, 0], kind="stable")
    ptr_a = np.searchsorted(seg[order_a, 0], np.arange(n_nodes + 1))
    order_b = np.argsort(seg[:, 1], kind="stable")
    ptr_b = np.searchsorted(seg[order_b, 1], np.arange(n_nodes + 1))
    used = np.zeros(S, bool)
    sa, sb = seg[:, 0].tolist(), seg[:, 1].tolist()
    oa, ob = order_a.tolist(), order_b.tolist()
    pa, pb = ptr_a.tolist(), ptr_b.tolist()
    used_l = used.tolist()

    def step(node):
        """An unused segment at ``node``: (segment, other node, forward?)."""
        for i in range(pa[node], pa[node + 1]):
            s = oa[i]
            if not used_l[s]:
                return s, sb[s], True
        for i in range(pb[node], pb[node + 1]):
            s = ob[i]
            if not used_l[s]:
                return s, sa[s], False
        return None

    out = []
    for s0 in range(S):
        if used_l[s0]:
            continue
        used_l[s0] = True
        nodes = [sa[s0], sb[s0]]
        segs = [s0]
        fwd = [True]
        closed = False
        while True:
            nxt = step(nodes[-1])
            if nxt is None:
                break
            s, other, f = nxt
            used_l[s] = True
            segs.append(s)
            fwd.append(f)
            if other == nodes[0]:
                closed = True
                break
            nodes.append(other)
        if not closed:          # extend backwards from the start
            back_nodes, back_segs, back_fwd = [], [], []
            cur = nodes[0]
            while True:
                nxt = step(cur)
                if nxt is None:
                    break
                s, other, f = nxt
                used_l[s] = True
                back_segs.append(s)
                back_fwd.append(not f)
                back_nodes.append(other)
                cur = other
            nodes = back_nodes[::-1] + nodes
            segs = back_segs[::-1] + segs
            fwd = back_fwd[::-1] + fwd
        nodes_a = np.asarray(nodes, np.int64)
        segs_a = np.asarray(segs, np.int64)
        if 2 * sum(fwd) < len(fwd):     # most segments run the other way
            segs_a = segs_a[::-1]
            nodes_a = nodes_a[::-1] if not closed else np.roll(nodes_a[::-1], 1)
        out.append((nodes_a, segs_a, closed))
    return out


def simplify(P: np.ndarray, tol: float) -> np.ndarray:
    """Douglas–Peucker simplification of a polyline (k, 2) at ``tol``; the ends are kept."""
    n = len(P)
    if n <= 2 or tol <= 0:
        return P
    keep = np.zeros(n, bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        seg = P[j] - P[i]
        Q = P[i + 1:j] - P[i]
        L = float(np.hypot(*seg))
        if L > 0:
            dist = np.abs(seg[0] * Q[:, 1] - seg[1] * Q[:, 0]) / L
        else:
            dist = np.hypot(Q[:, 0], Q[:, 1])
        k = int(np.argmax(dist))
        if dist[k] > tol:
            keep[i + 1 + k] = True
            stack.append((i, i + 1 + k))
            stack.append((i + 1 + k, j))
    return P[keep]


def simplify_loop(P: np.ndarray, tol: float) -> np.ndarray:
    """Douglas–Peucker of a closed loop (k, 2) (first point not repeated), split at its far end."""
    n = len(P)
    if n <= 3:
        return P
    far = int(np.argmax(np.hypot(*(P - P[0]).T)))
    a = simplify(P[:far + 1], tol)
    b = simplify(np.vstack([P[far:], P[:1]]), tol)
    return np.vstack([a, b[1:-1]])


def _runs(flags: np.ndarray, closed: bool) -> list[tuple[int, int]]:
    """(start, stop) segment ranges of constant ``flags`` (the wrap joined for a closed chain)."""
    n = len(flags)
    change = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [n]])
    runs = list(zip(starts.tolist(), stops.tolist()))
    if closed and len(runs) > 1 and flags[0] == flags[-1]:
        first = runs.pop(0)
        last = runs.pop()
        runs.append((last[0], last[1] + first[1]))     # wraps past the end
    return runs


# ------------------------------------------------------------------------------- helpers
def auto_scale(width: float, height: float, fit: tuple[float, float] = FIT_MM) -> float:
    """The largest of :data:`SCALES` at which ``width`` × ``height`` object mm fit ``fit`` mm.

    Portrait or landscape, whichever fits; the smallest scale if none does.
    """
    for s in SCALES:
        w, h = width * s, height * s
        if (w <= fit[0] and h <= fit[1]) or (w <= fit[1] and h <= fit[0]):
            return s
    return SCALES[-1]


def mask_layers(mesh) -> list[str]:
    """The point arrays of ``mesh`` that are masks a tracing can take: boolean, or only 0 and 1.

    One value per vertex, every value 0 or 1 (an empty mask, all 0, is listed too: tracing it
    says so). Layers of values in [0, 1] that are not only 0 and 1 (a sky-view factor) are
    not listed, although :func:`trace` accepts them.
    """
    n = mesh.n_points
    out = []
    for key in mesh.point_data.keys():
        a = np.asarray(mesh.point_data[key])
        if a.ndim != 1 or len(a) != n or n == 0:
            continue
        if a.dtype == bool:
            out.append(key)
        elif np.issubdtype(a.dtype, np.number) and np.isin(a, (0, 1)).all():
            out.append(key)
    return out


def _mask_values(mesh, layer: str, n: int) -> np.ndarray:
    if layer not in mesh.point_data.keys():
        have = ", ".join(mesh.point_data.keys()) or "none"
        fix = ("run stelaevis relief INPUT -o out.vtp first (or call extract_relief), "
               if layer == names.RELIEF_MASK else "compute it first, ")
        raise InvalidParameterError(
            f"the mesh has no point array {layer!r} to trace (point arrays: {have}): {fix}"
            "or name a 0/1 mask layer with --layer / layer=")
    arr = np.asarray(mesh.point_data[layer])
    if arr.ndim != 1 or len(arr) != n:
        raise InvalidParameterError(f"layer {layer!r} must be one value per vertex (a 0/1 mask), "
                                    f"got shape {arr.shape} for {n} vertices")
    m = arr.astype(np.float64)
    fin = np.isfinite(m)
    if not fin.all() or m.min() < 0 or m.max() > 1:
        lo, hi = (float(np.nanmin(m)), float(np.nanmax(m))) if fin.any() else (np.nan, np.nan)
        raise InvalidParameterError(
            f"layer {layer!r} is not a mask: its values span {lo:g} .. {hi:g} (NaN: "
            f"{int((~fin).sum())}); a tracing needs 0/1 (or values in [0, 1], traced at 0.5), "
            f"e.g. relief_mask from extract_relief, or (values > t) as a uint8 array")
    return m


def _relief_level(mesh, layer):
    """The signed height level s = ±(h − τ) of an extraction, with its figures, or None."""
    if layer != names.RELIEF_MASK or names.RELIEF_HEIGHT not in mesh.point_data.keys():
        return None, {}
    info = names.read_json(mesh, names.RELIEF_INFO)
    if not info or info.get("threshold_mm") is None:
        return None, {}
    tau = float(info["threshold_mm"])
    kind = info.get("kind", "raised")
    sign = -1.0 if kind == "sunken" else 1.0
    h = np.asarray(mesh.point_data[names.RELIEF_HEIGHT], dtype=np.float64)
    rel = {"kind": kind, "threshold_mm": tau, "base_scale_mm": info.get("base_scale_mm"),
           "min_area_mm2": info.get("min_area_mm2"), "regions": info.get("regions"),
           "method": info.get("method")}
    return sign * (h - tau), rel


def _view(V, F, side, direction, up):
    """(a_u, a_v, d), the frame centre, the view's name and how up was chosen."""
    from stelaevis.measure._views import _unit, principal_frame, view_axes

    if direction is not None:
        d = _unit(direction, "direction")
        name = "direction"
    else:
        if side not in VIEWS or side == "best":
            raise InvalidParameterError(f"unknown side {side!r}: use one of {', '.join(VIEWS)}")
        center, E = principal_frame(V, F, up=up)
        a_u, a_v, d = view_axes(side, E)
        return (a_u, a_v, d), center, side, "principal frame"
    center, _ = principal_frame(V, F)
    if up is not None:
        hint, src = _unit(up, "up"), "given"
        if abs(float(hint @ d)) > 0.999:
            raise InvalidParameterError("up must not be parallel to the viewing direction")
    elif abs(d[2]) > 0.9:
        hint, src = np.array([0.0, 1.0, 0.0]), "+y (looking along z)"
    else:
        hint, src = np.array([0.0, 0.0, 1.0]), "+z"
    a_v = hint - (hint @ d) * d
    a_v /= np.linalg.norm(a_v)
    return (np.cross(a_v, -d), a_v, d), center, name, src


def _visible(scene, P, d, D, tol):
    """Whether each point is seen along ``d``: no surface on the ray more than ``tol`` before it.

    The rays start on the plane ``D`` in front of the object (``x·(−d) = D``).
    """
    if len(P) == 0:
        return np.zeros(0, bool)
    t = D - P @ (-d)
    origins = P - t[:, None] * d
    hit_t, _ = scene.cast(origins, np.broadcast_to(d, P.shape))
    return ~(hit_t < t - tol)


def _grid_loops(M: np.ndarray, u0: float, v0: float, px: float, min_area: float) -> list:
    """Closed 0.5 iso-lines of a boolean raster (pixel centres), object mm (u, v).

    Marching triangles on the mixed cells (each split in two triangles); loops enclosing less
    than ``min_area`` mm² are left out; simplified at one pixel (the staircase of a binary
    raster becomes straight lines).
    """
    H, W = M.shape
    c00, c01, c10, c11 = M[:-1, :-1], M[:-1, 1:], M[1:, :-1], M[1:, 1:]
    s = c00.astype(int) + c01 + c10 + c11
    jj, ii = np.nonzero((s > 0) & (s < 4))
    if len(jj) == 0:
        return []
    i00 = jj * W + ii
    quads = np.stack([i00, i00 + 1, i00 + W + 1, i00 + W], axis=1)
    Fq = np.concatenate([quads[:, [0, 3, 2]], quads[:, [0, 2, 1]]])   # counter-clockwise in (u, v)
    used, Fc = np.unique(Fq, return_inverse=True)
    Fc = Fc.reshape(Fq.shape)
    row, col = np.divmod(used, W)
    Vg = np.column_stack([u0 + (col + 0.5) * px, v0 - (row + 0.5) * px, np.zeros(len(used))])
    con = contour_loops(Vg, Fc, M.reshape(-1)[used].astype(float), borders=False)
    loops = []
    for nodes, _segs, closed in chain(con.seg, len(con.P)):
        Q = con.P[nodes, :2]
        if closed and abs(_shoelace(Q)) < min_area:
            continue
        # one pixel: the raster's staircase becomes straight lines
        loops.append(simplify_loop(Q, px) if closed else simplify(Q, px))
    return loops


def _raster_view(scene, con: _Contour, axes, center, ext, pixel, keep):
    """The object's silhouette and each kept region's visible area in the view, from one cast.

    One ray per pixel centre over ``ext`` (u_min, v_min, u_max, v_max, mm) with a margin of two
    pixels; a hit lies in a region when its face is inside, or when it is on the inside of the
    iso-line's segment across a face it cuts (the hit's barycentrics against the segment's), so
    the raster agrees with the traced outline.

    Returns
    -------
    silhouette : list of (k, 2) arrays
        The object's outlines (loops of less than (20 pixels)² left out: small scan holes).
    seen : dict of int to list of (k, 2) arrays
        Per kept region, the outlines of the part seen (holes included; even-odd).
    px : float
        The raster's pixel, mm.
    """
    a_u, a_v, d = axes
    u_min, v_min, u_max, v_max = (float(x) for x in ext)
    px = max(0.5 * pixel, max(u_max - u_min, v_max - v_min) / SILHOUETTE_PX)
    W = int(np.ceil((u_max - u_min) / px)) + 5
    H = int(np.ceil((v_max - v_min) / px)) + 5
    u0, v0 = u_min - 2.5 * px, v_max + 2.5 * px
    jj, ii = np.divmod(np.arange(W * H), W)
    uu = u0 + (ii + 0.5) * px
    vv = v0 - (jj + 0.5) * px
    Vs = scene.V
    w_all = (Vs - center) @ (-d)
    D = float(w_all.max()) + max(1.0, 0.01 * float(np.ptp(w_all)))
    orig = center + np.outer(uu, a_u) + np.outer(vv, a_v) - D * d
    hit = scene.cast_full(orig, np.broadcast_to(d, orig.shape))
    f = hit["face"]
    on = f >= 0
    lab = np.where(on, con.face_label[np.maximum(f, 0)], -1)
    cut_f, p1, p2, q = con.cut
    where = np.full(len(con.face_label), -1, np.int64)
    where[cut_f] = np.arange(len(cut_f))
    ci = np.where(on, where[np.maximum(f, 0)], -1)
    c = ci >= 0
    if c.any():
        k = ci[c]
        x = hit["uv"][c]
        e = p2[k] - p1[k]

        def side(y):
            return e[:, 0] * (y[:, 1] - p1[k][:, 1]) - e[:, 1] * (y[:, 0] - p1[k][:, 0])

        lab_c = lab[c]
        lab_c[side(x) * side(q[k]) < 0] = -1
        lab[c] = lab_c
    M = on.reshape(H, W)
    L = lab.reshape(H, W)
    sil = _grid_loops(M, u0, v0, px, (20 * px) ** 2)
    seen = {k: _grid_loops(L == k, u0, v0, px, (2 * px) ** 2) for k in keep}
    return sil, seen, px


def _densify(L: np.ndarray, step: float) -> np.ndarray:
    """The polyline (k, 2) with points inserted so that no segment exceeds ``step``."""
    n_sub = np.maximum(np.ceil(np.hypot(*np.diff(L, axis=0).T) / step), 1).astype(int)
    parts = [a + np.outer(np.arange(n) / n, b - a) for a, b, n in zip(L[:-1], L[1:], n_sub)]
    return np.vstack(parts + [L[-1:]])


def _shoelace(Q: np.ndarray) -> float:
    """Signed area of a closed polygon (k, 2) (counter-clockwise positive)."""
    x, y = Q[:, 0], Q[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ------------------------------------------------------------------------------- trace
def trace(mesh: pv.PolyData, path: str | None = None, *, layer: str = "relief_mask",
          side: str = "best", direction: ArrayLike | None = None, up: ArrayLike | None = None,
          scale: float | None = None, dpi: float = 300.0, mm_per_pixel: float | None = None,
          fill: str = "none", lines: str = "none", outline: bool = True,
          largest: int | None = None, min_area: float | None = None, name: str | None = None,
          overwrite: bool = False, progress_bar: bool = False,
          progress: Callable[[float, str], bool | None] | None = None) -> Tracing:
    """A tracing of relief regions: their outlines in an orthographic view at a true scale.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm carrying the mask layer (the output of :func:`extract_relief`,
        or any mesh with a 0/1 point array); consistently oriented faces (``stelaevis.clean``).
    path : str, optional
        Write the tracing there (``.svg`` or ``.png``: the stem of every file, see
        :meth:`Tracing.save`).
    layer : str
        The mask traced: ``relief_mask`` (with ``relief_height`` and the extraction's
        threshold the outline follows the height's threshold crossing) or any point array of
        0/1 (values in [0, 1] are traced at 0.5).
    side : str
        ``"best"``: the direction that faces the kept regions (minus their outlines' vector
        area); or a principal side (front, back, left, right, top, bottom).
    direction : (3,) array_like, optional
        A viewing direction (from the viewer into the object); overrides ``side``.
    up : (3,) array_like, optional
        Image up (projected on the view plane). Default: +z, or +y when looking along z; for a
        principal side the principal frame's up.
    scale : float, optional
        Paper mm per object mm (1 = 1:1, 0.5 = 1:2). Default: the largest usual scale
        (:data:`SCALES`) at which the drawing fits A4.
    dpi : float
        Resolution of the PNG on paper.
    mm_per_pixel : float, optional
        Object mm per PNG pixel instead of ``dpi`` (then dpi = 25.4 / (mm_per_pixel · scale)).
    fill : {"none", "grey", "hatch"}
        Fill of the regions.
    lines : {"none", "relief", "valleys", "ridges"}
        Lines of :func:`stelaevis.relief_edges` (that ``kind``, its defaults) drawn inside the
        kept regions, visible parts only.
    outline : bool
        Draw the object's silhouette (thin grey); the drawing then covers the whole object.
    largest : int, optional
        Keep only the ``largest`` regions by surface area.
    min_area : float, optional
        Keep only regions of at least this surface area, mm².
    name : str, optional
        Object name in the caption (default: the file's stem).
    overwrite : bool
        Replace existing files when ``path`` is given.
    progress_bar, progress
        Progress as elsewhere (``progress`` returning False cancels).

    Returns
    -------
    Tracing
        The regions' outlines in the view plane, the view, the scale and the record.

    Raises
    ------
    InvalidParameterError
        No such layer (the message says how to compute it), a layer that is not a mask, an
        empty mask (or no region left after ``largest`` / ``min_area``), a bad side, scale or
        resolution.

    Notes
    -----
    See the module's docstring for the method. The traced areas are the region table's
    convention (up to the threshold contour): for the outputs of :func:`extract_relief` the
    surface areas agree with :func:`relief_table`'s ``area_mm2`` where the corners' labels agree
    with the threshold (hysteresis and region cleaning move a few edges to their midpoints).

    Examples
    --------
    >>> import stelaevis                                               # doctest: +SKIP
    >>> out = stelaevis.extract_relief(stelaevis.read("birdbath.vtp"))  # doctest: +SKIP
    >>> t = stelaevis.trace(out, "birds.svg", largest=2, fill="grey")   # doctest: +SKIP
    """
    from stelaevis._core.context import context_of
    from stelaevis.documents.tracing import FORMATS, tracing_paths

    if fill not in FILLS:
        raise InvalidParameterError(f"fill must be one of {', '.join(FILLS)}, got {fill!r}")
    if lines not in LINES:
        raise InvalidParameterError(f"lines must be one of {', '.join(LINES)}, got {lines!r}")
    if side not in VIEWS:
        raise InvalidParameterError(f"unknown side {side!r}: use one of {', '.join(VIEWS)}")
    try:
        dpi = float(dpi)
        scale = None if scale is None else float(scale)
        mm_per_pixel = None if mm_per_pixel is None else float(mm_per_pixel)
        min_area = None if min_area is None else float(min_area)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            "scale, dpi, mm_per_pixel and min_area must be numbers") from None
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise InvalidParameterError(f"scale must be positive (0.5 = 1:2), got {scale!r}")
    if mm_per_pixel is None and not (np.isfinite(dpi) and 10 <= dpi <= 2400):
        raise InvalidParameterError(f"dpi must be between 10 and 2400, got {dpi!r}")
    if mm_per_pixel is not None and not (np.isfinite(mm_per_pixel) and mm_per_pixel > 0):
        raise InvalidParameterError(f"mm_per_pixel must be a positive length in mm, got "
                                    f"{mm_per_pixel!r}")
    if largest is not None and int(largest) < 1:
        raise InvalidParameterError(f"largest must be at least 1, got {largest!r}")
    if path is not None:
        from stelaevis._core.fileutil import refuse_existing

        try:
            paths = tracing_paths(path, FORMATS)
        except ValueError as exc:
            raise InvalidParameterError(str(exc)) from None
        for p in paths.values():
            refuse_existing(p, overwrite)

    V, F = meshutil.triangles(mesh)
    m = _mask_values(mesh, layer, len(V))
    if not (m > 0.5).any():
        raise InvalidParameterError(
            f"layer {layer!r} marks no vertex (an empty mask): nothing to trace; "
            + ("extract_relief found no relief: see its relief_info, or give it mode= or "
               "base_scale=" if layer == names.RELIEF_MASK else "choose another layer"))
    level, relief = _relief_level(mesh, layer)
    ctx = context_of(mesh)
    ell = ctx.mean_edge_length
    with Progress(5, "tracing", progress_bar=progress_bar, progress=progress) as prog:
        con = contour_loops(V, F, m, height=level)
        prog.advance()
        # the regions kept, largest surface area first
        order = np.argsort(-con.area, kind="stable")
        keep = [int(k) for k in order if min_area is None or con.area[k] >= min_area]
        if largest is not None:
            keep = keep[:int(largest)]
        if not keep:
            raise InvalidParameterError(
                f"no region of {layer!r} is left: the largest is {con.area.max():.4g} mm², "
                f"below min_area={min_area:g} mm²; lower min_area")
        kept = np.zeros(con.n_comp, bool)
        kept[keep] = True
        sel = kept[con.label]
        need = np.zeros(len(con.P), bool)
        need[con.seg[sel].reshape(-1)] = True
        scene = ctx.ray_scene
        tol_vis = 0.5 * ell
        seg_len = np.linalg.norm(con.P[con.seg[:, 1]] - con.P[con.seg[:, 0]], axis=1)

        def visibility(d):
            """Visibility of the kept outlines' nodes along d (the others count visible)."""
            w_all = V @ (-d)
            D = float(w_all.max()) + max(1.0, 0.01 * float(np.ptp(w_all)))
            vis = np.ones(len(con.P), bool)
            vis[need] = _visible(scene, con.P[need], d, D, tol_vis)
            return vis, D

        def score(d, vis):
            """Σ over the kept regions of projected area × visible share of the outline."""
            sv = (vis[con.seg[:, 0]] & vis[con.seg[:, 1]])[sel]
            lab = con.label[sel]
            tot = np.bincount(lab, weights=seg_len[sel], minlength=con.n_comp)[keep]
            seen = np.bincount(lab, weights=seg_len[sel] * sv, minlength=con.n_comp)[keep]
            frac = np.divide(seen, tot, out=np.zeros_like(tot), where=tot > 0)
            proj = np.clip(con.vector_area[keep] @ (-d), 0.0, None)
            return float((proj * frac).sum())

        best = None
        if direction is None and side == "best":
            from stelaevis.measure._views import SIDES as _SIDES
            from stelaevis.measure._views import principal_frame, view_axes

            va = con.vector_area[keep].sum(axis=0)
            cands = {}
            if np.linalg.norm(va) > 0:
                cands["regions"] = -va / np.linalg.norm(va)
            _, E = principal_frame(V, F, up=up)
            cands.update({s_: view_axes(s_, E)[2] for s_ in _SIDES})
            scores = {k_: score(d_, visibility(d_)[0]) for k_, d_ in cands.items()}
            pick = max(_SIDES, key=scores.get)
            # a principal view (the one of plates and of the object's other drawings) unless
            # the regions' own direction sees them markedly better
            if scores.get("regions", 0.0) > REGIONS_GAIN * scores[pick]:
                pick = "regions"
            if not scores[pick] > 0:
                raise InvalidParameterError(
                    "the kept regions are seen from no side (no visible projected area): give "
                    "side='front' (or another principal side) or a direction")
            best = {"chosen": pick, "scores_mm2": scores,
                    "score": "projected area x visible share of the outline, summed over the "
                             "kept regions; the best principal side unless the regions' "
                             f"direction scores > {REGIONS_GAIN:g} x as much"}
            axes, center, view_name, up_src = _view(V, F, "best", cands[pick], up)
            view_name = "best"
        else:
            axes, center, view_name, up_src = _view(V, F, side, direction, up)
        a_u, a_v, d = axes
        vis, D = visibility(d)
        prog.advance()

        # the scale and the pixel: from the regions' (or the object's) extent in the view
        Vc = V - center
        UV = con.P - center
        uv_nodes = np.column_stack([UV @ a_u, UV @ a_v])
        if outline:
            pu, pv_ = Vc @ a_u, Vc @ a_v
            ext = np.array([pu.min(), pv_.min(), pu.max(), pv_.max()])
        else:
            inreg = (con.comp >= 0) & kept[np.maximum(con.comp, 0)]
            q = np.vstack([uv_nodes[need],
                           np.column_stack([Vc[inreg] @ a_u, Vc[inreg] @ a_v])])
            ext = np.array([q[:, 0].min(), q[:, 1].min(), q[:, 0].max(), q[:, 1].max()])
        width, height = float(ext[2] - ext[0]), float(ext[3] - ext[1])
        scale_src = "given"
        if scale is None:
            scale = auto_scale(width, height)
            scale_src = f"auto (largest usual scale fitting {FIT_MM[0]:g} x {FIT_MM[1]:g} mm)"
        if mm_per_pixel is not None:
            pixel = mm_per_pixel
            dpi = 25.4 / (pixel * scale)
        else:
            pixel = 25.4 / (dpi * scale)
        tol = 0.5 * pixel

        # chains → regions' loops and visible runs
        seg_vis = vis[con.seg[:, 0]] & vis[con.seg[:, 1]]
        per = {k: {"loops": [], "visible": [], "border": [], "len": 0.0, "vlen": 0.0}
               for k in keep}
        sub = np.flatnonzero(sel)
        for nodes_l, segs_l, closed in chain(con.seg[sub], len(con.P)):
            segs_g = sub[segs_l]
            lab = int(np.bincount(con.label[segs_g]).argmax())
            r = per[lab]
            r["len"] += float(seg_len[segs_g].sum())
            r["vlen"] += float(seg_len[segs_g][seg_vis[segs_g]].sum())
            Q = uv_nodes[nodes_l]
            if closed:
                r["loops"].append(simplify_loop(Q, tol))
            flags = seg_vis[segs_g].astype(int) * 2 + con.border[segs_g].astype(int)
            for s0, s1 in _runs(flags, closed):
                f = flags[s0 % len(flags)]
                if not f & 2:
                    continue
                # segments s0 .. s1 - 1 join nodes s0 .. s1 (modulo the loop's length)
                run = Q[np.arange(s0, s1 + 1) % len(Q)] if closed else Q[s0:s1 + 1]
                (r["border"] if f & 1 else r["visible"]).append(simplify(run, tol))
        prog.advance()

        # figures of the kept regions
        pl, pA, pg = con.pieces
        proj = pA @ (-d)
        rid = (np.asarray(mesh.point_data[names.RELIEF_REGION])
               if names.RELIEF_REGION in mesh.point_data.keys() else None)
        regions = []
        for num, k in enumerate(keep, start=1):
            mk = pl == k
            pa = float(proj[mk].sum())
            g2 = pg[mk] - center
            cu = float((proj[mk] * (g2 @ a_u)).sum() / pa) if pa != 0 else float("nan")
            cv = float((proj[mk] * (g2 @ a_v)).sum() / pa) if pa != 0 else float("nan")
            rr = None
            if rid is not None:
                ids = rid[con.comp == k]
                ids = ids[ids >= 0]
                rr = int(np.bincount(ids).argmax()) if len(ids) else None
            r = per[k]
            regions.append(TracedRegion(
                number=num, loops=r["loops"], visible=r["visible"], border=r["border"],
                area_mm2=float(con.area[k]), projected_area_mm2=pa,
                centroid=np.array([cu, cv]), centroid_3d=con.moment[k] / con.area[k],
                visible_fraction=r["vlen"] / r["len"] if r["len"] > 0 else 0.0,
                relief_region=rr))

        # lines inside the regions
        inner = []
        lines_params = None
        if lines != "none":
            from scipy.spatial import cKDTree

            from stelaevis import registry
            from stelaevis.documents.line_drawing import line_cells

            edges_pd = registry.resolve("relief_edges")(mesh, kind=lines)
            lines_params = {"operation": "relief_edges", "kind": lines,
                            "defaults": "declared defaults of relief_edges"}
            L = np.asarray(edges_pd.points, dtype=np.float64)
            if len(L):
                _, near = cKDTree(V).query(L)
                ok = kept[np.maximum(con.comp[near], 0)] & (con.comp[near] >= 0)
                ok &= _visible(scene, L, d, D, tol_vis)
                LU = L - center
                luv = np.column_stack([LU @ a_u, LU @ a_v])
                for cell in line_cells(edges_pd):
                    good = ok[cell[:-1]] & ok[cell[1:]]
                    for s0, s1 in _runs(good.astype(int), False):
                        if good[s0]:
                            inner.append(simplify(luv[cell[s0:s1 + 1]], tol))
        prog.advance()

        # the visible part of each region and the object's silhouette, from one ray-cast
        # raster: the fill, and the region's own occluding contours where its outline is hidden
        sil, seen, px_r = _raster_view(scene, con, axes, center, ext, pixel, keep)
        silhouette = sil if outline else []
        from scipy.spatial import cKDTree

        for reg, k in zip(regions, keep):
            reg.seen = seen[k]
            near = [_densify(L, 0.5 * px_r) for L in reg.visible + reg.border if len(L) > 1]
            tree = cKDTree(np.vstack(near)) if near else None
            occ = []
            for L in seen[k]:
                # the edge of the part seen, where it is away from the drawn outline
                pts = _densify(np.vstack([L, L[:1]]), px_r)
                far = (np.ones(len(pts), bool) if tree is None
                       else tree.query(pts)[0] > 2.0 * px_r)
                for s0, s1 in _runs(far[:-1].astype(int), False):
                    if far[s0] and s1 - s0 >= 2:
                        occ.append(simplify(pts[s0:s1 + 1], tol))
            reg.occluding = occ
        prog.advance()

    src = provenance.source(mesh)
    if name is None:
        name = (os.path.splitext(os.path.basename(src["path"]))[0]
                if src and src.get("path") else names.read_text(mesh, names.SAMPLE) or "object")
    prov = provenance.record(mesh)
    prov["operation"] = "trace"
    params = {"layer": layer, "side": side, "direction": None if direction is None else
              [float(x) for x in np.ravel(direction)], "up": None if up is None else
              [float(x) for x in np.ravel(up)], "scale": scale, "scale_source": scale_src,
              "dpi": dpi, "mm_per_pixel": mm_per_pixel, "fill": fill, "lines": lines,
              "outline": bool(outline), "largest": largest, "min_area": min_area,
              "up_source": up_src, "regions_found": con.n_comp, "regions_kept": len(keep),
              "contour": "relief height at the threshold where the labels agree, else the "
                         "mask's 0.5 crossing" if level is not None else
                         "the layer's 0.5 iso-line", "visibility_tolerance_mm": tol_vis,
              "mean_edge_mm": ell, "best": best}
    if lines_params:
        params["lines_made"] = lines_params
    out = Tracing(name=name, layer=layer, view=view_name, axes=np.stack(axes),
                  center=np.asarray(center, float), scale=float(scale), dpi=float(dpi),
                  pixel=float(pixel), regions=regions, extent=ext,
                  fill=fill, lines=inner, lines_kind=lines, silhouette=silhouette,
                  tolerance=tol, parameters=params, provenance=prov, relief=relief)
    if path is not None:
        out.save(path, overwrite=overwrite)
    return out
