"""Mesh validation (:func:`validate`) and explicit cleaning (:func:`clean`), vectorised.

Edges are handled as int64 keys ``min(i, j) · N + max(i, j)`` with one sort (``np.argsort``);
components and orientation propagation use ``scipy.sparse.csgraph``. Cost: about 3 s of CPU per
million vertices for :func:`validate`, linear in size (figures in docs/io.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from stelaevis._core import meshutil, provenance
from stelaevis._core.errors import InvalidMeshError
from stelaevis.io._common import unique_rows

if TYPE_CHECKING:
    import pyvista as pv

#: a face is degenerate when twice its area is below this fraction of its longest edge squared
#: (height < 1e-10 × longest edge: collinear within float precision), or repeats a vertex
DEGENERATE_REL = 1e-10


@dataclass
class ValidationReport:
    """What :func:`validate` found. Lengths in mm, volume in mm³.

    ``is_clean`` is True when there are no degenerate faces, no duplicate or unreferenced
    vertices, no non-manifold edges and the orientation is consistent. Holes (boundary edges)
    do not make a mesh unclean: open scans are normal.

    Attributes
    ----------
    path : str or None
        The file the mesh was read from.
    n_vertices, n_faces : int
        Vertices and faces (after fan triangulation).
    n_non_triangles : int
        Polygons with more than three vertices in the input.
    extent_mm : (float, float, float)
        Bounding-box size, mm.
    diagonal_mm : float
        Bounding-box diagonal, mm.
    mean_edge_length_mm : float
        Mean length of the unique edges, mm.
    n_edges, n_boundary_edges, n_non_manifold_edges : int
        Unique edges; used by one face; used by three or more.
    n_non_manifold_vertices : int
        Vertices whose faces form more than one fan (joined across their manifold edges):
        two sheets touching at a point, or a vertex on two boundary loops. The exact geodesic
        solver and other half-edge structures refuse them; :func:`clean` splits them.
    n_holes : int
        Connected loops of boundary edges.
    n_components, n_vertex_components : int
        Surface patches joined across manifold edges; face sets joined by any shared vertex.
    n_degenerate_faces, n_duplicate_vertices, n_unreferenced_vertices : int
        The defects :func:`clean` repairs.
    watertight : bool
        No boundary and no non-manifold edge.
    orientation_consistent : bool
        Every shared edge traversed in opposite directions by its two faces.
    n_inconsistent_edges : int
        Edges where both faces go the same way.
    signed_volume_mm3 : float or None
        Signed volume of a watertight mesh (> 0: outward normals), mm³.
    file_unit : str, optional
        Unit of the file's coordinates, from the reader's source record.
    scale_to_mm : float, optional
        Factor applied to reach mm.
    units_guessed : bool
        The unit was guessed from the size.
    point_arrays, cell_arrays : list of str
        Names of the arrays on the mesh.
    """

    path: str | None
    n_vertices: int
    n_faces: int
    n_non_triangles: int
    extent_mm: tuple[float, float, float]
    diagonal_mm: float
    mean_edge_length_mm: float
    n_edges: int
    n_boundary_edges: int
    n_holes: int
    n_non_manifold_edges: int
    n_components: int
    n_vertex_components: int
    n_degenerate_faces: int
    n_duplicate_vertices: int
    n_unreferenced_vertices: int
    watertight: bool
    orientation_consistent: bool
    n_inconsistent_edges: int
    signed_volume_mm3: float | None
    file_unit: str | None = None
    scale_to_mm: float | None = None
    units_guessed: bool = False
    point_arrays: list[str] = field(default_factory=list)
    cell_arrays: list[str] = field(default_factory=list)
    n_non_manifold_vertices: int = 0

    @property
    def is_clean(self) -> bool:
        """True when the mesh has no defect :func:`clean` or the user must fix."""
        return (self.n_degenerate_faces == 0 and self.n_duplicate_vertices == 0
                and self.n_unreferenced_vertices == 0 and self.n_non_manifold_edges == 0
                and self.n_non_manifold_vertices == 0
                and self.orientation_consistent and self.n_non_triangles == 0)

    @property
    def needs_cleaning(self) -> bool:
        """True when :func:`clean` would fix something.

        True when :func:`clean` would fix something (degenerate faces, duplicate or
        unreferenced vertices, non-manifold edges and vertices, inconsistent orientation).
        """
        return bool(self.n_degenerate_faces or self.n_duplicate_vertices
                    or self.n_unreferenced_vertices or not self.orientation_consistent
                    or self.n_non_manifold_edges or self.n_non_manifold_vertices)

    def _clean_line(self) -> str:
        if self.is_clean:
            return "yes"
        parts = []
        if self.needs_cleaning:
            parts.append("stelaevis clean fixes the degenerate/duplicate/unreferenced/"
                         "non-manifold/orientation defects")
        if self.n_non_triangles:
            parts.append("triangulate the polygons (stelaevis.read does by default)")
        return "no: " + "; ".join(parts)

    def to_dict(self) -> dict:
        """The report as a plain dict (JSON-ready)."""
        d = asdict(self)
        d["extent_mm"] = list(self.extent_mm)
        d["is_clean"] = self.is_clean
        d["needs_cleaning"] = self.needs_cleaning
        return d

    def __str__(self) -> str:
        def yes(b):
            return "yes" if b else "no"

        ex = " × ".join(f"{x:.4g}" for x in self.extent_mm)
        unit = "unknown (not read from a file)" if self.file_unit is None else \
            f"{self.file_unit}{' (guessed from the size)' if self.units_guessed else ''}, " \
            f"×{self.scale_to_mm:g} to mm"
        vol = "n/a (not watertight)" if self.signed_volume_mm3 is None else \
            f"{self.signed_volume_mm3:.6g} mm³"
        rows = [
            ("file", self.path or "(in memory)"),
            ("file unit", unit),
            ("vertices", f"{self.n_vertices:,}"),
            ("faces", f"{self.n_faces:,}" + (f" ({self.n_non_triangles:,} not triangles)"
                                             if self.n_non_triangles else "")),
            ("size", f"{ex} mm (diagonal {self.diagonal_mm:.4g} mm)"),
            ("mean edge length", f"{self.mean_edge_length_mm:.4g} mm"),
            ("edges", f"{self.n_edges:,}"),
            ("boundary edges", f"{self.n_boundary_edges:,} in {self.n_holes:,} holes "
                               "(boundary loops)"),
            ("non-manifold edges", f"{self.n_non_manifold_edges:,}"),
            ("non-manifold vertices", f"{self.n_non_manifold_vertices:,}"),
            ("components", f"{self.n_components:,} (faces joined by manifold edges; "
                           f"{self.n_vertex_components:,} joined by any shared vertex)"),
            ("degenerate faces", f"{self.n_degenerate_faces:,}"),
            ("duplicate vertices", f"{self.n_duplicate_vertices:,}"),
            ("unreferenced vertices", f"{self.n_unreferenced_vertices:,}"),
            ("watertight", yes(self.watertight)),
            ("orientation consistent", yes(self.orientation_consistent)
             + (f" ({self.n_inconsistent_edges:,} edges disagree)"
                if self.n_inconsistent_edges else "")),
            ("signed volume", vol),
            ("point arrays", ", ".join(self.point_arrays) or "none"),
            ("cell arrays", ", ".join(self.cell_arrays) or "none"),
            ("clean", self._clean_line()),
        ]
        w = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


# ------------------------------------------------------------------------------ edge tables
class _Edges:
    """Half-edge table of the faces without a repeated index."""

    def __init__(self, F: np.ndarray, n_vertices: int):
        a = F.reshape(-1)
        b = np.roll(F, -1, axis=1).reshape(-1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        self.sign = np.where(a < b, 1, -1).astype(np.int8)
        n = np.int64(max(n_vertices, 1))
        key = lo.astype(np.int64) * n + hi
        # one sort serves the unique edges, their counts and the face pairs of links()
        order = np.argsort(key)
        ks = key[order]
        new = np.ones(len(ks), dtype=bool)
        new[1:] = ks[1:] != ks[:-1]
        gid = np.cumsum(new) - 1
        self.inv = np.empty(len(ks), dtype=np.int64)
        self.inv[order] = gid
        self.uniq = ks[new]
        self.starts = np.flatnonzero(new)
        self.counts = np.diff(np.append(self.starts, len(ks)))
        self.order = order
        self.lo, self.hi = self.uniq // n, self.uniq % n
        self.sign_sum = np.bincount(self.inv, weights=self.sign, minlength=len(self.uniq))

    def links(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Face pairs joined by a manifold edge, and 1 where both traverse it the same way."""
        first = self.starts[self.counts == 2]
        h1, h2 = self.order[first], self.order[first + 1]
        f1, f2 = h1 // 3, h2 // 3   # half-edge h belongs to face h // 3
        same = (self.sign[h1] == self.sign[h2]).astype(np.int8)
        ok = f1 != f2
        return f1[ok], f2[ok], same[ok]

    def patches(self, n_faces: int) -> tuple[int, np.ndarray]:
        """Components of faces connected across manifold edges: (count, label per face)."""
        f1, f2, _ = self.links()
        G = sparse.coo_matrix((np.ones(len(f1)), (f1, f2)), shape=(n_faces, n_faces))
        return csgraph.connected_components(G, directed=False)

    @property
    def boundary(self) -> np.ndarray:
        return self.counts == 1

    @property
    def non_manifold(self) -> np.ndarray:
        return self.counts > 2

    @property
    def inconsistent(self) -> np.ndarray:
        return (self.counts == 2) & (np.abs(self.sign_sum) == 2)


def _degenerate(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    rep = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    e0 = V[F[:, 1]] - V[F[:, 0]]
    e1 = V[F[:, 2]] - V[F[:, 0]]
    e2 = V[F[:, 2]] - V[F[:, 1]]
    cross2 = np.einsum("ij,ij->i", *(2 * [np.cross(e0, e1)]))
    l0, l1, l2 = (np.einsum("ij,ij->i", e, e) for e in (e0, e1, e2))
    longest2 = np.maximum(np.maximum(l0, l1), l2)
    return rep | (cross2 <= (DEGENERATE_REL ** 2) * longest2 ** 2)


def _corner_graph(F: np.ndarray, h1: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """Fan labels of the corners when the faces of the half-edge pairs (h1, h2) are joined."""
    nxt1 = 3 * (h1 // 3) + (h1 % 3 + 1) % 3
    nxt2 = 3 * (h2 // 3) + (h2 % 3 + 1) % 3
    flat = F.reshape(-1)
    same = flat[h1] == flat[h2]          # both faces traverse the edge the same way
    rows = np.concatenate([h1, nxt1])
    cols = np.concatenate([np.where(same, h2, nxt2), np.where(same, nxt2, h2)])
    n = 3 * len(F)
    G = sparse.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    return csgraph.connected_components(G, directed=False)[1]


def _fans(V: np.ndarray, F: np.ndarray, E: _Edges) -> np.ndarray:
    """The fan of every corner: corners of a vertex joined across its sheets' edges.

    Corner ``3 f + k`` is vertex ``F[f, k]`` in face f. Two corners of the same vertex are in
    one fan when their faces share an edge through that vertex that joins them into one sheet,
    directly or through other faces of the vertex. A manifold edge joins its two faces; at an
    edge of three or more faces one pair is joined, the one that continues the surface best:
    faces already in one fan around both ends (or one), then consistently oriented, then with
    the most aligned normals (a plane stays whole, a fin standing on it comes off). Returns a
    label per corner (length 3·len(F)); a vertex with corners of several labels is
    non-manifold.
    """
    first = E.starts[E.counts == 2]
    h1, h2 = E.order[first], E.order[first + 1]
    ok = (h1 // 3) != (h2 // 3)
    h1, h2 = h1[ok], h2[ok]
    bad = np.flatnonzero(E.counts > 2)
    if not len(bad):
        return _corner_graph(F, h1, h2)
    lab = _corner_graph(F, h1, h2)
    flat = F.reshape(-1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    extra1, extra2 = [], []
    for g in bad:
        hs = np.sort(E.order[E.starts[g]:E.starts[g] + E.counts[g]])
        nx = 3 * (hs // 3) + (hs % 3 + 1) % 3
        best, key = None, None
        for i in range(len(hs)):
            for j in range(i + 1, len(hs)):
                fi, fj = hs[i] // 3, hs[j] // 3
                if fi == fj:
                    continue
                opposite = flat[hs[i]] != flat[hs[j]]
                if opposite:
                    ends = int(lab[hs[i]] == lab[nx[j]]) + int(lab[nx[i]] == lab[hs[j]])
                else:
                    ends = int(lab[hs[i]] == lab[hs[j]]) + int(lab[nx[i]] == lab[nx[j]])
                k = (ends, opposite, float(nrm[fi] @ nrm[fj]) * (1.0 if opposite else -1.0))
                if key is None or k > key:
                    best, key = (hs[i], hs[j]), k
        if best is not None:
            extra1.append(best[0])
            extra2.append(best[1])
    h1 = np.concatenate([h1, np.asarray(extra1, dtype=h1.dtype)])
    h2 = np.concatenate([h2, np.asarray(extra2, dtype=h2.dtype)])
    return _corner_graph(F, h1, h2)


def _fan_vertices(F: np.ndarray, labels: np.ndarray, n_vertices: int):
    """Per fan label: its vertex, and whether it is the vertex's first fan (keeps the id)."""
    flat = F.reshape(-1)
    n_lab = int(labels.max()) + 1 if len(labels) else 0
    vert = np.full(n_lab, -1, dtype=np.int64)
    vert[labels] = flat
    order = np.lexsort((np.arange(n_lab), vert))
    vs = vert[order]
    first = np.ones(n_lab, dtype=bool)
    first[1:] = vs[1:] != vs[:-1]
    is_first = np.empty(n_lab, dtype=bool)
    is_first[order] = first
    return vert, is_first


def _non_manifold_vertices(V: np.ndarray, F: np.ndarray, E: _Edges) -> tuple[int, int]:
    """(vertices with more than one fan, fans beyond the first summed over the vertices)."""
    n_vertices = len(V)
    if not len(F):
        return 0, 0
    vert, is_first = _fan_vertices(F, _fans(V, F, E), n_vertices)
    extra = np.zeros(n_vertices, dtype=bool)
    extra[vert[~is_first]] = True
    return int(extra.sum()), int((~is_first).sum())


def _mergeable_duplicates(V: np.ndarray, F: np.ndarray, extra_fans: int) -> int:
    """Duplicate vertices that :func:`clean` merges and does not split again.

    Copies at one position that belong to different sheets (a vertex split by the
    non-manifold repair) are not a defect: merging them would make the vertex non-manifold
    again. Counted: N − distinct positions − the fans the merge would add.
    """
    rep, inv = unique_rows(V)
    n_dup = len(V) - len(rep)
    if n_dup == 0 or not len(F):
        return n_dup
    Fm = inv[F]
    ok = (Fm[:, 0] != Fm[:, 1]) & (Fm[:, 1] != Fm[:, 2]) & (Fm[:, 0] != Fm[:, 2])
    Fm = Fm[ok]
    _, key = np.unique(np.sort(Fm, axis=1), axis=0, return_index=True)
    Fm = Fm[np.sort(key)]
    added = _non_manifold_vertices(V[rep], Fm, _Edges(Fm, len(rep)))[1] - extra_fans
    return max(n_dup - max(added, 0), 0)


def make_manifold(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        dict]:
    """Make every edge and vertex manifold: split vertices into their fans, drop extra faces.

    Parameters
    ----------
    V : (N, 3) float array
        Vertices (the normals choose which faces of a non-manifold edge stay joined).
    F : (M, 3) int array
        Triangles without a repeated index.

    Returns
    -------
    F : (M', 3) int array
        The faces, re-indexed to the split vertices.
    source : (N',) int array
        For every vertex of the result, the input vertex it copies (the first N are the
        input's own; split copies are appended).
    kept : (M',) int array
        For every face of the result, the input face it is.
    stats : dict
        ``split_vertices`` (copies added), ``dropped_non_manifold_faces`` and
        ``dropped_duplicate_faces``.

    Notes
    -----
    1. Faces with the same three vertices (either orientation) are kept once.
    2. At an edge of three or more faces, the two faces that continue each other best
       (consistently oriented, most aligned normals) stay joined; every vertex whose faces
       then form several fans gets one copy per extra fan. This separates sheets that touch
       at a point or along an edge (a fin standing on a plane comes off, the plane stays
       whole): each sheet keeps its faces.
    3. An edge still used by three or more faces (its faces joined around both ends) keeps
       its first two faces; the others are removed. Steps 2-3 repeat until nothing changes.
    """
    F = np.asarray(F, dtype=np.int64)
    kept = np.arange(len(F))
    stats = {"split_vertices": 0, "dropped_non_manifold_faces": 0,
             "dropped_duplicate_faces": 0}
    key = np.sort(F, axis=1)
    _, keep = np.unique(key, axis=0, return_index=True)
    if len(keep) < len(F):
        stats["dropped_duplicate_faces"] = len(F) - len(keep)
        kept = np.sort(keep)
        F = F[kept]
    source = np.arange(len(V), dtype=np.int64)
    for _ in range(8):
        E = _Edges(F, len(source))
        labels = _fans(V[source], F, E)
        vert, is_first = _fan_vertices(F, labels, len(source))
        if not is_first.all():
            new_id = np.where(is_first, vert, 0)
            extra = np.flatnonzero(~is_first)
            new_id[extra] = len(source) + np.arange(len(extra))
            source = np.concatenate([source, source[vert[extra]]])
            F = new_id[labels].reshape(-1, 3)
            stats["split_vertices"] += len(extra)
            E = _Edges(F, len(source))
        hs = np.flatnonzero(E.counts[E.inv] > 2)
        if not len(hs):
            break
        # the faces of each non-manifold edge beyond its first two (by face index)
        g, fs = E.inv[hs], hs // 3
        o = np.lexsort((fs, g))
        g, fs = g[o], fs[o]
        rank = np.arange(len(g)) - np.searchsorted(g, g, side="left")
        drop = np.zeros(len(F), dtype=bool)
        drop[fs[rank >= 2]] = True
        stats["dropped_non_manifold_faces"] += int(drop.sum())
        F, kept = F[~drop], kept[~drop]
    return F, source, kept, stats


def _arrays(mesh):
    V = np.asarray(mesh.points, dtype=np.float64)
    if mesh.n_cells == 0 or mesh.n_faces == 0:
        return V, np.empty((0, 3), dtype=np.int64), 0
    from stelaevis.io._common import fan_triangulate
    from stelaevis.io._ply import polygons

    sizes, conn = polygons(mesh)
    F, _ = fan_triangulate(sizes, conn)
    return V, F, int((sizes != 3).sum())


def validate(mesh: pv.PolyData) -> ValidationReport:
    """Check a surface mesh and report its defects (nothing is changed).

    Parameters
    ----------
    mesh : pyvista.PolyData
        In mm (as :func:`stelaevis.read` returns it). Polygons are fan-triangulated for the
        checks.

    Returns
    -------
    ValidationReport
        ``to_dict()`` for JSON, ``str()`` for a readable report, ``is_clean``.

    Raises
    ------
    InvalidMeshError
        Not a PyVista PolyData.

    Notes
    -----
    * boundary edge: used by exactly 1 face; non-manifold edge: by 3 or more.
    * holes: connected components of the graph of boundary edges (two loops that touch at a
      vertex count once).
    * components: connected sets of faces joined across manifold edges (edges of exactly two
      faces), i.e. surface patches that can be oriented and walked across;
      ``n_vertex_components`` counts faces joined by any shared vertex instead.
    * degenerate face: a repeated vertex index, or twice the area ≤ 1e-10 · (longest edge)².
    * duplicate vertices: N − number of distinct positions (exact equality), less the copies
      that belong to different sheets (merging them would make a non-manifold vertex: the
      copies :func:`clean` makes when it splits one).
    * non-manifold vertex: its faces form more than one fan across its manifold edges.
    * orientation consistent: every edge shared by two faces is traversed in opposite
      directions by them; the count of edges where both go the same way is reported.
    * watertight: faces exist, no boundary and no non-manifold edges; then the signed volume
      V = Σ_f (a·(b×c))/6 (> 0 when the normals point outward).
    """
    import pyvista as pv

    if not isinstance(mesh, pv.PolyData):
        if hasattr(mesh, "extract_surface"):
            mesh = mesh.extract_surface()
        else:
            raise InvalidMeshError(f"validate needs a pyvista.PolyData, got "
                                   f"{type(mesh).__name__}")
    V, F, n_poly = _arrays(mesh)
    n = len(V)
    src = provenance.source(mesh) or {}
    if n:
        ext = V.max(axis=0) - V.min(axis=0)
    else:
        ext = np.zeros(3)
    deg = _degenerate(V, F) if len(F) else np.zeros(0, dtype=bool)
    rep_idx = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2]) \
        if len(F) else np.zeros(0, dtype=bool)
    Ft = F[~rep_idx]
    E = _Edges(Ft, n)
    referenced = np.zeros(n, dtype=bool)
    referenced[F.ravel()] = True
    n_boundary = int(E.boundary.sum())
    n_nm = int(E.non_manifold.sum())
    n_nmv, n_extra_fans = _non_manifold_vertices(V, Ft, E)
    n_holes = 0
    if n_boundary:
        lo, hi = E.lo[E.boundary], E.hi[E.boundary]
        G = sparse.coo_matrix((np.ones(len(lo)), (lo, hi)), shape=(n, n))
        _, lab = csgraph.connected_components(G, directed=False)
        n_holes = int(np.count_nonzero(np.bincount(lab[np.concatenate([lo, hi])])))
    n_comp = n_vcomp = 0
    if len(F):
        Fr = F[rep_idx]   # faces with a repeated index still join their vertices
        rows = np.concatenate([E.lo, Fr.ravel()])
        cols = np.concatenate([E.hi, np.roll(Fr, -1, axis=1).ravel()])
        G = sparse.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
        _, lab = csgraph.connected_components(G, directed=False)
        n_vcomp = int(np.count_nonzero(np.bincount(lab[referenced], minlength=1)))
        n_comp = E.patches(len(Ft))[0] if len(Ft) else 0
    dup = _mergeable_duplicates(V, Ft, n_extra_fans) if n else 0
    mel = meshutil.mean_edge_length(V, Ft, edges=np.column_stack([E.lo, E.hi]))
    n_incons = int(E.inconsistent.sum())
    watertight = len(Ft) > 0 and n_boundary == 0 and n_nm == 0
    vol = None
    if watertight:
        from stelaevis._core.meshutil import signed_volume

        vol = signed_volume(V, Ft)
    return ValidationReport(
        path=src.get("path"), n_vertices=n, n_faces=mesh.n_faces,
        n_non_triangles=n_poly, extent_mm=tuple(float(x) for x in ext),
        diagonal_mm=float(np.linalg.norm(ext)), mean_edge_length_mm=mel,
        n_edges=len(E.uniq), n_boundary_edges=n_boundary, n_holes=n_holes,
        n_non_manifold_edges=n_nm, n_components=n_comp, n_vertex_components=n_vcomp,
        n_degenerate_faces=int(deg.sum()),
        n_duplicate_vertices=int(dup), n_unreferenced_vertices=int((~referenced).sum()),
        watertight=bool(watertight), orientation_consistent=n_incons == 0,
        n_inconsistent_edges=n_incons, signed_volume_mm3=vol,
        file_unit=src.get("file_unit"), scale_to_mm=src.get("scale_to_mm"),
        units_guessed=bool(src.get("units_guessed", False)),
        point_arrays=list(mesh.point_data.keys()), cell_arrays=list(mesh.cell_data.keys()),
        n_non_manifold_vertices=n_nmv,
    )


# ------------------------------------------------------------------------------ orientation
def orient_faces(V: np.ndarray, F: np.ndarray, *, rays_per_side: int = 8,
                 sample_faces: int = 8000, min_margin: float = 0.05,
                 seed: int = 0) -> np.ndarray:
    """Which faces to flip so that orientation is consistent and outward.

    1. Consistency: faces are nodes of a graph whose links are manifold edges (used by exactly
       two faces), labelled 1 when both faces traverse the edge in the same direction. One
       breadth-first spanning tree (a virtual root joins every component) gives each face the
       parity of the labels on its path to the root, by pointer jumping (log depth steps):
       flip(f) = ⊕ labels on the path.
    2. Outward, per component: a closed component (no boundary or non-manifold edge) is flipped
       when its signed volume Σ a·(b×c)/6 < 0. An open one is decided by rays: from sampled face
       centroids, ``rays_per_side`` cosine-distributed rays on the front and on the back side;
       the outside sees more sky, so the component is flipped when its back rays escape more
       often than its front rays. When the vote is inconclusive (|front − back escapes| below
       ``min_margin`` of the rays cast per side, e.g. a nearly flat open sheet with carvings),
       the orientation most input faces of the component had is kept.

    Parameters
    ----------
    V : (N, 3) array
        Vertex positions, mm.
    F : (M, 3) int array
        Triangles.
    rays_per_side : int
        Rays cast on each side of a sampled face of an open component.
    sample_faces : int
        Faces sampled per open component.
    min_margin : float
        Smallest difference of the escape fractions that decides an open component.
    seed : int
        Seed of the ray directions.

    Returns
    -------
    (M,) bool
        True for faces to reverse.
    """
    M = len(F)
    flip = np.zeros(M, dtype=bool)
    if M == 0:
        return flip
    E = _Edges(F, len(V))
    he_count = E.counts[E.inv]
    f1, f2, same = E.links()
    n_comp, label = E.patches(M)
    _, roots = np.unique(label, return_index=True)
    rows = np.concatenate([f1, f2, np.full(len(roots), M)])
    cols = np.concatenate([f2, f1, roots])
    w = np.concatenate([same + 1, same + 1, np.ones(len(roots), np.int8)]).astype(np.float64)
    T = sparse.coo_matrix((w, (rows, cols)), shape=(M + 1, M + 1)).tocsr()
    _, pred = csgraph.breadth_first_order(T, M, directed=True, return_predecessors=True)
    parent = pred.astype(np.int64)
    parent[M] = M
    parent[parent < 0] = M
    # label of the link face -> parent: look the pair up among the (sorted) links
    kl = np.concatenate([f1 * (M + 1) + f2, f2 * (M + 1) + f1])
    vl = np.concatenate([same, same])
    o = np.argsort(kl)
    kl, vl = kl[o], vl[o]
    child = np.flatnonzero(parent[:M] != M)
    q = child * (M + 1) + parent[child]
    pos = np.clip(np.searchsorted(kl, q), 0, max(len(kl) - 1, 0))
    acc = np.zeros(M + 1, dtype=np.int8)
    if len(kl):
        acc[child] = vl[pos]
    anc = parent.copy()
    while np.any(anc != M):
        acc = acc ^ acc[anc]
        anc = anc[anc]
    flip = acc[:M].astype(bool)
    Fo = F.copy()
    Fo[flip] = Fo[flip][:, [0, 2, 1]]
    # ---- outward, per component
    open_he = (he_count != 2).astype(np.float64)
    comp_open = np.bincount(np.repeat(label, 3), weights=open_he, minlength=n_comp) > 0
    c = V.mean(axis=0)
    a, b, cc = V[Fo[:, 0]] - c, V[Fo[:, 1]] - c, V[Fo[:, 2]] - c
    vol = np.bincount(label, weights=np.einsum("ij,ij->i", a, np.cross(b, cc)) / 6.0,
                      minlength=n_comp)
    flip_comp = np.zeros(n_comp, dtype=bool)
    flip_comp[~comp_open] = vol[~comp_open] < 0
    if comp_open.any():
        score, n_rays = _ray_scores(V, Fo, label, comp_open, rays_per_side, sample_faces, seed)
        decided = np.abs(score) >= min_margin * np.maximum(n_rays, 1)
        # inconclusive vote (e.g. a flat open sheet): change as few input faces as possible
        flipped_share = np.bincount(label, weights=flip, minlength=n_comp) / np.maximum(
            np.bincount(label, minlength=n_comp), 1)
        by_vote = decided & comp_open
        by_input = ~decided & comp_open
        flip_comp[by_vote] = score[by_vote] < 0
        flip_comp[by_input] = flipped_share[by_input] > 0.5
    return flip ^ flip_comp[label]


def _ray_scores(V, F, label, comp_open, k, sample_faces, seed) -> np.ndarray:
    """Per component: Σ over sampled faces of (front escapes − back escapes)."""
    from stelaevis._core.rays import RayScene

    rng = np.random.default_rng(seed)
    n_comp = len(comp_open)
    cand = np.flatnonzero(comp_open[label])
    size = np.bincount(label[cand], minlength=n_comp)
    quota = np.minimum(size, np.maximum(16, np.ceil(sample_faces * size / max(len(cand), 1))))
    lab = label[cand]
    o = np.lexsort((rng.random(len(cand)), lab))
    cand, lab = cand[o], lab[o]
    start = np.cumsum(size) - size
    rank = np.arange(len(cand)) - start[lab]
    pick = cand[rank < quota[lab]]
    fn = np.cross(V[F[pick, 1]] - V[F[pick, 0]], V[F[pick, 2]] - V[F[pick, 0]])
    ln = np.linalg.norm(fn, axis=1)
    good = ln > 0
    pick, fn = pick[good], fn[good] / ln[good, None]
    if len(pick) == 0:
        return np.zeros(n_comp), np.zeros(n_comp)
    cen = V[F[pick]].mean(axis=1)
    edge = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean()
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    eps = max(1e-3 * edge, 1e-6 * diag)
    # cosine-weighted directions about +n in a local frame: (sqrt(u) cos φ, sqrt(u) sin φ, √(1-u))
    t1 = np.cross(fn, np.where(np.abs(fn[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(fn, t1)
    u = rng.random((len(pick), k))
    phi = 2 * math.pi * rng.random((len(pick), k))
    r = np.sqrt(u)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u)], axis=-1)
    d = (local[..., 0:1] * t1[:, None] + local[..., 1:2] * t2[:, None]
         + local[..., 2:3] * fn[:, None]).reshape(-1, 3)
    nrm = np.repeat(fn, k, axis=0)
    o_front = np.repeat(cen, k, axis=0) + eps * nrm
    o_back = np.repeat(cen, k, axis=0) - eps * nrm
    scene = RayScene(V, F)
    t_front, _ = scene.cast(o_front, d)
    d_back = d - 2 * np.einsum("ij,ij->i", d, nrm)[:, None] * nrm   # mirrored to the back
    t_back, _ = scene.cast(o_back, d_back)
    esc = np.isinf(t_front).astype(np.float64) - np.isinf(t_back).astype(np.float64)
    per_face = esc.reshape(-1, k).sum(axis=1)
    return (np.bincount(label[pick], weights=per_face, minlength=n_comp),
            np.bincount(label[pick], minlength=n_comp) * k)


# ------------------------------------------------------------------------------------ clean
def clean(mesh: pv.PolyData, *, merge_duplicates: bool = True,
          drop_degenerate: bool = True, repair_non_manifold: bool = True,
          drop_unreferenced: bool = True, orient: bool = True,
          seed: int = 0, progress_bar: bool = False,
          progress: Callable[[float, str], bool | None] | None = None) -> pv.PolyData:
    """Repair a triangle mesh.

    Merge duplicates, drop degenerate and duplicate faces, split non-manifold vertices and edges
    (removing the faces an edge has beyond two where splitting cannot separate them), drop
    unreferenced vertices, orient faces consistently and outward. Afterwards
    :func:`validate` reports ``clean yes`` and the half-edge solvers (the exact geodesic)
    accept the mesh. An explicit step: :func:`stelaevis.read` never does it.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh in mm.
    merge_duplicates : bool
        Merge vertices at exactly the same position (point arrays keep the values of the
        lowest-index vertex of each group).
    drop_degenerate : bool
        Remove faces with a repeated vertex or zero area (see :func:`validate`).
    repair_non_manifold : bool
        Make every edge and vertex manifold: faces repeated
        with the same vertices are kept once, a vertex where sheets touch is split into one
        copy per sheet (point arrays copied), an edge still shared by three or more faces
        keeps two (:func:`make_manifold`). The counts are recorded (``split_vertices``,
        ``dropped_non_manifold_faces``, ``dropped_duplicate_faces`` in the provenance).
    drop_unreferenced : bool
        Remove vertices no face uses.
    orient : bool
        Make orientation consistent across manifold edges and outward (signed volume > 0 for
        closed components, a ray visibility vote for open ones; see :func:`orient_faces`).
    seed : int
        Seed of the ray directions of the orientation vote.
    progress_bar, progress
        tqdm bar / ``progress(fraction, message)`` callback (returning False cancels).

    Returns
    -------
    pyvista.PolyData
        A new mesh; point and cell arrays follow their vertices and faces; ``Normals`` is
        recomputed when present; provenance stamped ``clean``.
    """
    import pyvista as pv

    from stelaevis._core.meshutil import triangles, vertex_normals
    from stelaevis._core.progress import Progress

    V, F = triangles(mesh)
    pd = {k: np.asarray(mesh.point_data[k]) for k in mesh.point_data.keys()}
    cd = {k: np.asarray(mesh.cell_data[k]) for k in mesh.cell_data.keys()}
    tc_name = mesh.point_data.active_texture_coordinates_name
    stats = {}
    with Progress(4, "clean", progress_bar=progress_bar, progress=progress) as prog:
        if merge_duplicates:
            rep, inv = unique_rows(V)
            stats["merged_vertices"] = len(V) - len(rep)
            if len(rep) < len(V):
                V, F = V[rep], inv[F]
                pd = {k: a[rep] for k, a in pd.items()}
        prog.advance()
        if drop_degenerate:
            deg = _degenerate(V, F)
            stats["dropped_faces"] = int(deg.sum())
            if deg.any():
                F = F[~deg]
                cd = {k: a[~deg] for k, a in cd.items()}
        if repair_non_manifold and len(F):
            F, src, kept, rstats = make_manifold(V, F)
            stats.update(rstats)
            if len(src) > len(V):
                V = V[src]
                pd = {k: a[src] for k, a in pd.items()}
            cd = {k: a[kept] for k, a in cd.items()}
        prog.advance()
        if drop_unreferenced:
            used = np.zeros(len(V), dtype=bool)
            used[F.ravel()] = True
            stats["dropped_vertices"] = int((~used).sum())
            if not used.all():
                new = np.cumsum(used) - 1
                V, F = V[used], new[F]
                pd = {k: a[used] for k, a in pd.items()}
        prog.advance()
        if orient and len(F):
            flip = orient_faces(V, F, seed=seed)
            stats["flipped_faces"] = int(flip.sum())
            F = F.copy()
            F[flip] = F[flip][:, [0, 2, 1]]
        prog.advance()
    out = pv.PolyData.from_regular_faces(V.astype(mesh.points.dtype, copy=False), F)
    for k, a in pd.items():
        out.point_data[k] = a
    if "Normals" in pd and len(F):
        out.point_data["Normals"] = vertex_normals(V, F).astype(np.float32)
    if tc_name is not None and tc_name in pd:
        out.point_data.active_texture_coordinates_name = tc_name
    for k, a in cd.items():
        if len(a) == len(F):
            out.cell_data[k] = a
    for k in mesh.field_data.keys():
        try:
            out.field_data[k] = mesh.field_data[k]
        except (TypeError, ValueError):
            continue
    params = {"merge_duplicates": merge_duplicates, "drop_degenerate": drop_degenerate,
              "repair_non_manifold": repair_non_manifold, "drop_unreferenced": drop_unreferenced,
              "orient": orient, "seed": seed, **stats}
    return provenance.stamp(out, "clean", params, source_mesh=mesh)
