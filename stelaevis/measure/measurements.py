"""Measurements on the 3D model: distances, geodesics, volumes, carving area, volume and depth.

ALGORITHMS.md §C1–C3. Every function returns a :class:`Measurement` record (value, unit, method,
inputs, extra) that :func:`save_measurements` writes to JSON or CSV. All lengths are in mm.

Points may be given as vertex ids (int) or as coordinates (x, y, z); coordinates are snapped to
the closest point of the surface and the record says how far they were moved. Geodesic solvers
(potpourri3d) and ray scenes are kept in the mesh's context (:mod:`stelaevis._core.context`:
``context=`` if given, else the context of this geometry that a caller holds or the shared one),
so repeated queries on the same mesh skip the factorisation.
"""

from __future__ import annotations

import csv
import io
import json
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.deprecation import renamed
from stelaevis._core.errors import IllPosedError, InvalidMeshError, InvalidParameterError
from stelaevis._core.fileutil import atomic_write_text, refuse_existing
from stelaevis._core.progress import Progress

if TYPE_CHECKING:
    import pyvista as pv

    from stelaevis._core.context import MeshContext

__all__ = [
    "Measurement",
    "Reference",
    "save_measurements",
    "euclidean_distance",
    "geodesic_distance",
    "geodesic_field",
    "volume",
    "region_area",
    "carving_volume",
    "carving_depth",
    "depth_map",
    "fit_reference",
    "clear_cache",
]


# =========================================================================== records
def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


@dataclass
class Measurement:
    """One measurement: ``value`` in ``unit`` obtained by ``method`` from ``inputs``.

    ``extra`` holds secondary results (snap distances, the geodesic path, the fitted reference,
    depth statistics...). ``to_dict()`` is JSON-safe.

    Parameters
    ----------
    kind : str
        What was measured (``"volume"``, ``"geodesic_distance"``...).
    value : float
        The result, in ``unit``.
    unit : str
        ``"mm"``, ``"mm^2"`` or ``"mm^3"``.
    method : str
        How it was obtained, in words.
    inputs : dict
        The inputs that define it (points, region, parameters, the mesh's SHA-256).
    extra : dict
        Secondary results (snap distances, the geodesic path, the reference, statistics).
    """

    kind: str
    value: float
    unit: str
    method: str
    inputs: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The record as a plain dict (JSON-ready)."""
        return _jsonable({"kind": self.kind, "value": float(self.value), "unit": self.unit,
                          "method": self.method, "inputs": self.inputs, "extra": self.extra})

    def __str__(self) -> str:
        return f"{self.kind}: {self.value:.6g} {self.unit} ({self.method})"

    @property
    def path(self) -> np.ndarray | None:
        """The geodesic path (K, 3) in mm, when the record has one."""
        p = self.extra.get("path")
        return None if p is None else np.asarray(p, dtype=np.float64)

    @classmethod
    def from_dict(cls, d: dict) -> Measurement:
        """Rebuild a record from :meth:`to_dict` output (e.g. a reopened JSON file)."""
        return cls(kind=str(d["kind"]), value=float(d["value"]), unit=str(d.get("unit", "mm")),
                   method=str(d.get("method", "")), inputs=dict(d.get("inputs") or {}),
                   extra=dict(d.get("extra") or {}))


def save_measurements(records: Measurement | dict | Sequence[Measurement | dict],
                      path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write measurement records to ``path`` (``.json`` or ``.csv``), atomically.

    JSON: ``{"software", "version", "unit", "measurements": [record, ...]}``. CSV: one row per
    record with columns ``kind, value, unit, method, inputs, extra`` (the last two JSON-encoded).
    An existing file is replaced only with ``overwrite`` (:class:`~stelaevis.MeshFileError`
    otherwise).

    Parameters
    ----------
    records : Measurement, dict or sequence of them
        The records (dicts as :meth:`Measurement.to_dict` gives them).
    path : str or os.PathLike
        A ``.json`` or ``.csv`` file.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Another extension.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    from stelaevis._version import __version__

    if isinstance(records, Measurement):
        records = [records]
    dicts = [r.to_dict() if isinstance(r, Measurement) else _jsonable(dict(r)) for r in records]
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".json":
        text = json.dumps({"software": "stelaevis", "version": __version__, "unit": "mm",
                           "measurements": dicts}, indent=2)
    elif ext == ".csv":
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["kind", "value", "unit", "method", "inputs", "extra"])
        for d in dicts:
            w.writerow([d["kind"], repr(d["value"]), d["unit"], d["method"],
                        json.dumps(d.get("inputs", {})), json.dumps(d.get("extra", {}))])
        text = buf.getvalue()
    else:
        raise InvalidParameterError(
            f"cannot save measurements to {os.fspath(path)!r}: use a .json or .csv file name")
    refuse_existing(path, overwrite)
    return atomic_write_text(path, text)


# =========================================================================== caching
_FIELDS_SIZE = 8  # recent single-source heat distance fields per mesh (8 MB each per 1 M vertices)


def clear_cache() -> None:
    """Drop the cached solvers, fields and ray scenes of the shared mesh contexts.

    Drop every cached geodesic solver, distance field and ray scene of the shared mesh
    contexts (:func:`stelaevis._core.context.clear_shared`; a caller's own contexts stay).
    """
    from stelaevis._core.context import clear_shared

    clear_shared()


class _MeshCtx:
    """A mesh, its arrays and its mesh context.

    A mesh, its arrays and its :class:`~stelaevis._core.context.MeshContext` (the caller's,
    or looked up by geometry hash when a cached helper is first needed), with the measurement
    helpers kept in the context (solvers, components, ray scene).
    """

    def __init__(self, mesh, context=None):
        from stelaevis._core.context import context_of

        self.mesh = mesh
        self._ctx = None if context is None else context_of(mesh, context=context)
        if self._ctx is None:
            self.V, self.F = meshutil.triangles(mesh)
        else:
            self.V, self.F = self._ctx.points, self._ctx.faces

    @property
    def ctx(self):
        """The mesh context, found or made on first use.

        The mesh context (found or made by :func:`~stelaevis._core.context.context_of` on
        first use: one geometry hash).
        """
        if self._ctx is None:
            from stelaevis._core.context import context_of

            self._ctx = context_of(self.V, self.F)
        return self._ctx

    def mean_edge_length(self) -> float:
        if self._ctx is None:
            return meshutil.mean_edge_length(self.V, self.F)
        return self._ctx.mean_edge_length

    def input_hash(self) -> str:
        """provenance.input_hash of the mesh.

        Its file's hash, else its geometry hash, taken from the context when there is one (the same
        hash: not computed twice).
        """
        import pyvista as pv

        known = self._ctx.geometry_hash if self._ctx is not None and isinstance(
            self.mesh, pv.PolyData) else None
        return provenance.input_hash(self.mesh, geometry_hash=known)

    def scene(self):
        return self.ctx.ray_scene

    def components(self) -> np.ndarray:
        def build():
            A = meshutil.vertex_adjacency(self.F, len(self.V))
            return connected_components(A, directed=False)[1]

        return self.ctx.cached("components", build)

    def heat(self, t_coef: float = 1.0):
        import potpourri3d as pp3d

        return self.ctx.cached(("heat", float(t_coef)),
                               lambda: pp3d.MeshHeatMethodDistanceSolver(
                                   self.V, self.F, t_coef=t_coef, use_robust=True))

    def heat_fields(self) -> _Fields:
        """The last :data:`_FIELDS_SIZE` heat distance fields computed on this mesh."""
        return self.ctx.cached("heat_fields", _Fields)

    def edgeflip(self):
        import potpourri3d as pp3d

        def build():
            try:
                return pp3d.EdgeFlipGeodesicSolver(self.V, self.F)
            except (RuntimeError, ValueError) as exc:
                # kept, so a rejected mesh is not rebuilt (and rejected) at every query
                return InvalidMeshError(
                    f"the exact geodesic solver rejected the mesh ({exc}): it needs a manifold, "
                    "consistently oriented surface; run stelaevis.clean(mesh) first, or use "
                    "method='heat'")

        solver = self.ctx.cached("edgeflip", build)
        if isinstance(solver, Exception):
            raise solver
        return solver

    def edge_graph(self):
        """The sparse graph of the edges weighted by their lengths (for graph distances)."""
        def build():
            from scipy import sparse

            E = meshutil.edges(self.F)
            E = np.unique(np.sort(E, axis=1), axis=0)
            w = np.linalg.norm(self.V[E[:, 0]] - self.V[E[:, 1]], axis=1)
            w = np.maximum(w, np.finfo(np.float64).tiny)     # a zero weight means no edge
            n = len(self.V)
            return sparse.coo_matrix((w, (E[:, 0], E[:, 1])), shape=(n, n)).tocsr()

        return self.ctx.cached("edge_graph", build)


class _Fields:
    """A small thread-safe LRU of single-source distance fields, keyed by (t_coef, source)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._d: OrderedDict = OrderedDict()

    def get(self, key):
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
            return None

    def put(self, key, value) -> None:
        with self._lock:
            self._d[key] = value
            while len(self._d) > _FIELDS_SIZE:
                self._d.popitem(last=False)

    def keys(self) -> list:
        with self._lock:
            return list(self._d)


# =========================================================================== inputs
def _is_vertex_id(a) -> bool:
    return isinstance(a, (int, np.integer)) and not isinstance(a, bool)


def _locate(ctx: _MeshCtx, a, name: str) -> dict:
    """Resolve a vertex id or a point: surface point, face, nearest vertex, snap distance."""
    V = ctx.V
    if _is_vertex_id(a):
        i = int(a)
        if not 0 <= i < len(V):
            raise InvalidParameterError(f"{name}: vertex id {i} out of range [0, {len(V) - 1}]")
        return {"given": i, "point": V[i].copy(), "vertex": i, "snap_distance": 0.0,
                "snapped": False}
    p = np.asarray(a, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise InvalidParameterError(
            f"{name}: expected a vertex id or a point (x, y, z) in mm, got {a!r}")
    cl = ctx.scene().closest(p[None, :])
    q = cl["points"][0]
    f = int(cl["face"][0])
    tri = ctx.F[f]
    vi = int(tri[np.argmin(np.linalg.norm(V[tri] - q, axis=1))])
    return {"given": p.tolist(), "point": q, "face": f, "vertex": vi,
            "snap_distance": float(np.linalg.norm(q - p)), "snapped": True}


def _mask_of(mesh, mask, n: int, what: str = "mask") -> np.ndarray:
    if isinstance(mask, str):
        if mask not in mesh.point_data.keys():
            raise InvalidParameterError(
                f"{what}: the mesh has no point array {mask!r} (available: "
                f"{', '.join(mesh.point_data.keys()) or 'none'}); compute or load it first")
        arr = np.asarray(mesh.point_data[mask])
    else:
        arr = np.asarray(mask)
    if arr.ndim != 1 or len(arr) != n:
        raise InvalidParameterError(
            f"{what}: expected one value per vertex ({n}), got shape {arr.shape}")
    m = arr.astype(bool) if arr.dtype != bool else arr
    if not m.any():
        raise InvalidParameterError(f"{what}: selects no vertex; select the carved region first")
    return m


def _check_positive(name: str, value, allow_none=True):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a positive number (mm), got {value!r}") \
            from None
    if not np.isfinite(v) or v <= 0:
        raise InvalidParameterError(f"{name} must be a positive number (mm), got {value!r}")
    return v


# =========================================================================== distances
def euclidean_distance(mesh: pv.PolyData, a: int | ArrayLike, b: int | ArrayLike, *,
                       snap: bool = True, context: MeshContext | None = None) -> Measurement:
    """Straight-line distance between two surface points, mm.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    a, b : int or (3,) array_like
        Vertex ids, or points in mm.
    snap : bool
        Move points to the closest point on the surface first (``extra`` gives how far); False
        uses them as given.
    context : MeshContext, optional
        The mesh's context (:mod:`stelaevis._core.context`; it keeps the ray scene): default the
        one of this geometry that a caller holds, else the shared one.

    Returns
    -------
    Measurement
        ``kind="euclidean_distance"``, ``value = |b - a|`` in mm.

    Raises
    ------
    InvalidParameterError
        A vertex id out of range or a point that is not three finite numbers.
    """
    ctx = _MeshCtx(mesh, context)
    if snap:
        la, lb = _locate(ctx, a, "a"), _locate(ctx, b, "b")
    else:
        la = {"point": ctx.V[int(a)] if _is_vertex_id(a) else np.asarray(a, float),
              "snap_distance": 0.0, "snapped": False, "given": a}
        lb = {"point": ctx.V[int(b)] if _is_vertex_id(b) else np.asarray(b, float),
              "snap_distance": 0.0, "snapped": False, "given": b}
    d = float(np.linalg.norm(lb["point"] - la["point"]))
    snapped = la["snapped"] or lb["snapped"]
    method = "straight line" + (" between points snapped to the closest surface point"
                                if snapped else "")
    return Measurement(
        "euclidean_distance", d, "mm", method,
        inputs={"a": la["given"], "b": lb["given"], "snap": snap,
                "input_sha256": ctx.input_hash()},
        extra={"a_surface": la["point"], "b_surface": lb["point"],
               "a_snap_distance": la["snap_distance"], "b_snap_distance": lb["snap_distance"]},
    )


def _polyline_length(P: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(P) > 1 else 0.0


def geodesic_distance(mesh: pv.PolyData, a: int | ArrayLike, b: int | ArrayLike, *,
                      method: str = "exact", path: bool = True, t_coef: float = 1.0,
                      fallback: bool = True,
                      context: MeshContext | None = None) -> Measurement:
    """Geodesic distance between two surface points, with its path on the surface.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Connected triangle surface in mm.
    a, b : int or (3,) array_like
        Vertex ids or points (mm); a point is snapped to the closest surface point and then to the
        nearest vertex of that face (the geodesic runs between vertices; ``extra`` gives the snap
        distances, at most about one edge length).
    method : {"exact", "heat"}
        ``"exact"`` (default): length of the edge-flip geodesic (Sharp & Crane 2020,
        potpourri3d ``EdgeFlipGeodesicSolver``): an exact polyhedral geodesic, locally shortest,
        obtained by straightening the Dijkstra path (globally shortest unless a shorter path
        of another homotopy class exists, e.g. around a hole). ``"heat"``: heat method (Crane
        et al. 2013) with the robust intrinsic-Delaunay Laplacian (potpourri3d
        ``MeshHeatMethodDistanceSolver``), time step ``t = t_coef·h²``: about 1 % error up to a
        few hundred edges from the source, but the heat decays like exp(−d/√t) and is lost in
        round-off far away (measured +4.5 % at 280 edges, +13 % at 460 edges on a fine scan:
        raise ``t_coef`` there); its factorisation is also ~10× slower to build than the
        edge-flip solver on 1 M vertices (docs/measurement.md).
    path : bool
        Also return the path (``extra["path"]``, (K, 3) mm) from the edge-flip solver.
    t_coef : float
        Heat-method time coefficient (m in t = m·h²).
    fallback : bool
        When the exact solver rejects the mesh (non-manifold edges, a vertex on several
        boundary loops: geometry-central's half-edge mesh refuses them), answer with the heat
        method, whose robust Laplacian accepts non-manifold meshes (Sharp & Crane 2020), and
        draw the shortest path along the edges; should the heat method fail too, the graph
        distance along the edges (Dijkstra, an upper bound). The record says so: ``method``
        names the method used and the reason, ``inputs["method_used"]`` is ``"exact"``,
        ``"heat"`` or ``"graph"``, ``extra["fallback_reason"]`` the solver's message. False
        raises instead.
    context : MeshContext, optional
        The mesh's context, which keeps the solvers (see :func:`euclidean_distance`).

    Returns
    -------
    Measurement
        ``kind="geodesic_distance"``, value in mm; ``extra`` has ``path``, ``path_length``,
        ``path_kind``, the snap distances and the vertex ids used.

    Raises
    ------
    InvalidParameterError
        An unknown method, a vertex id out of range or a point that is not three finite numbers.
    IllPosedError
        The two points lie on different connected pieces.
    InvalidMeshError
        With ``fallback=False``, a mesh the edge-flip solver cannot handle (non-manifold).

    Notes
    -----
    The solvers are built once per mesh (a sparse factorisation: the slow first query, see
    docs/measurement.md) and kept in its context; later queries on the same mesh cost two
    back-substitutions (heat) or a Dijkstra search plus edge flips (exact). The last few heat
    distance fields are kept too, so a query from (or to) a recent end point is immediate
    (d(a, b) is read from b's field when only that one is cached; the heat method is symmetric
    to its ~1 % accuracy).
    """
    if method not in ("heat", "exact"):
        raise InvalidParameterError(f"method must be 'heat' or 'exact', got {method!r}")
    ctx = _MeshCtx(mesh, context)
    la, lb = _locate(ctx, a, "a"), _locate(ctx, b, "b")
    ia, ib = la["vertex"], lb["vertex"]
    comp = ctx.components()
    if comp[ia] != comp[ib]:
        raise IllPosedError(
            "the two points lie on different connected pieces of the mesh: no path joins them on "
            "the surface (remove floating pieces with stelaevis.clean, or measure the Euclidean "
            "distance)")
    extra: dict[str, Any] = {"a_vertex": ia, "b_vertex": ib,
                             "a_snap_distance": la["snap_distance"],
                             "b_snap_distance": lb["snap_distance"]}
    heat_desc = "heat method (potpourri3d, robust Laplacian, t = %g h^2)" % t_coef
    used = method
    reason = None
    if path or method == "exact":
        try:
            P = np.asarray(ctx.edgeflip().find_geodesic_path(ia, ib), dtype=np.float64) \
                if ia != ib else ctx.V[[ia]]
            extra["path_kind"] = "exact geodesic (edge flips)"
        except (InvalidMeshError, RuntimeError, ValueError) as exc:
            if not fallback:
                if isinstance(exc, InvalidMeshError):
                    raise
                raise InvalidMeshError(
                    f"the exact geodesic solver failed on this mesh ({exc}): run "
                    "stelaevis.clean(mesh) first, or use method='heat'") from exc
            reason = str(exc)
            P = _graph_path(ctx, ia, ib)
            extra["path_kind"] = "shortest path along the edges (Dijkstra)"
            if method == "exact":
                used = "heat"
        extra["path"] = P
        extra["path_length"] = _polyline_length(P)
    if used == "heat":
        try:
            value = max(_heat_distance(ctx, ia, ib, t_coef), 0.0)
            desc = heat_desc
        except (RuntimeError, ValueError) as exc:   # the robust Laplacian failed too
            if not fallback:
                raise
            reason = f"{reason}; heat method: {exc}" if reason else f"heat method: {exc}"
            used = "graph"
            if "path" not in extra:
                extra["path"] = P = _graph_path(ctx, ia, ib)
                extra["path_length"] = _polyline_length(P)
                extra["path_kind"] = "shortest path along the edges (Dijkstra)"
            value = float(extra["path_length"])
            desc = ("graph distance along the mesh edges (Dijkstra; an upper bound of the "
                    "geodesic, typically a few % longer)")
    else:
        value = float(extra["path_length"])
        desc = "edge-flip exact polyhedral geodesic (potpourri3d)"
    if reason is not None:
        extra["fallback"] = used
        extra["fallback_reason"] = reason
        desc += f" — fallback: the {method} method failed on this mesh ({reason})"
        if used == "heat" and method == "exact":
            desc = (f"{heat_desc} — fallback: the exact solver rejected this mesh "
                    f"(non-manifold or several boundary loops at a vertex: {reason}); "
                    "Mesh ▸ Clean repairs it")
    if la["snapped"] or lb["snapped"]:
        desc += "; points snapped to the nearest vertex of the closest face"
    return Measurement(
        "geodesic_distance", value, "mm", desc,
        inputs={"a": la["given"], "b": lb["given"], "method": method, "method_used": used,
                "t_coef": t_coef, "fallback": fallback, "input_sha256": ctx.input_hash()},
        extra=extra,
    )


def _graph_path(ctx: _MeshCtx, ia: int, ib: int) -> np.ndarray:
    """The shortest path from vertex ia to ib along the edges (Dijkstra), (K, 3) mm."""
    from scipy.sparse.csgraph import dijkstra

    if ia == ib:
        return ctx.V[[ia]]
    _, pred = dijkstra(ctx.edge_graph(), directed=False, indices=ia, return_predecessors=True)
    chain = [ib]
    while chain[-1] != ia:
        p = int(pred[chain[-1]])
        if p < 0:
            raise IllPosedError("no path along the edges joins the two points")
        chain.append(p)
    return ctx.V[np.asarray(chain[::-1])]


def _heat_distance(ctx: _MeshCtx, ia: int, ib: int, t_coef: float) -> float:
    """Heat distance a→b from a cached field if there is one.

    Heat distance a→b from a cached field of a, else of b (d(a, b) = d(b, a)), else a new
    field from a (two back-substitutions of the cached factorisation).
    """
    fields = ctx.heat_fields()
    for src, dst in ((ia, ib), (ib, ia)):
        f = fields.get((t_coef, src))
        if f is not None:
            return float(f[dst])
    f = np.asarray(ctx.heat(t_coef).compute_distance(ia), dtype=np.float64)
    fields.put((t_coef, ia), f)
    return float(f[ib])


def geodesic_field(mesh: pv.PolyData, source: int | ArrayLike, *, t_coef: float = 1.0,
                   progress_bar: bool = False,
                   progress: Callable[[float, str], bool | None] | None = None,
                   context: MeshContext | None = None) -> pv.PolyData:
    """Heat-method geodesic distance (mm) from ``source`` to every vertex.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    source : int, (3,) point, or a sequence of them
        Source vertex ids or points (snapped to the nearest vertex of the closest face).
    t_coef : float
        Heat-method time coefficient.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh's context, which keeps the solver (see :func:`euclidean_distance`).

    Returns
    -------
    pyvista.PolyData
        A copy with point array ``geodesic_distance`` (mm; ``inf`` on pieces not connected to a
        source).

    Raises
    ------
    InvalidParameterError
        A vertex id out of range or a point that is not three finite numbers.
    """
    ctx = _MeshCtx(mesh, context)
    with Progress(2, "geodesic field", progress_bar=progress_bar, progress=progress) as prog:
        if _is_vertex_id(source) or (np.ndim(source) == 1 and len(source) == 3
                                     and not all(_is_vertex_id(s) for s in source)):
            srcs = [source]
        else:
            srcs = list(source)
        ids = sorted({_locate(ctx, s, "source")["vertex"] for s in srcs})
        solver = ctx.heat(t_coef)
        prog.advance(1)
        d = np.asarray(solver.compute_distance(ids[0]) if len(ids) == 1
                       else solver.compute_distance_multisource(ids), dtype=np.float64)
        d = np.maximum(d, 0.0)
        comp = ctx.components()
        d[~np.isin(comp, comp[ids])] = np.inf
        prog.advance(1)
    out = mesh.copy()
    out.point_data[names.GEODESIC_DISTANCE] = d
    return provenance.stamp(out, "geodesic_field", {"source_vertices": ids, "t_coef": t_coef,
                                                    "method": "heat"}, source_mesh=mesh)


# =========================================================================== volume
def _edge_table(F: np.ndarray):
    he = meshutil.edges(F)
    n = int(F.max()) + 1 if len(F) else 1
    lo, hi = np.minimum(he[:, 0], he[:, 1]), np.maximum(he[:, 0], he[:, 1])
    # int64 keys instead of np.unique(axis=0): same result, much faster
    _, inv, counts = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    _, dcounts = np.unique(he[:, 0] * n + he[:, 1], return_counts=True)
    return he, inv.reshape(-1), counts, dcounts


def _boundary_loops(he, inv, counts, n_vertices):
    """Boundary half-edges (as they run in their face) and a loop label per boundary vertex."""
    bhe = he[counts[inv] == 1]
    if len(bhe) == 0:
        return bhe, np.empty(0, np.int64), 0
    A = sparse.coo_matrix((np.ones(len(bhe)), (bhe[:, 0], bhe[:, 1])),
                          shape=(n_vertices, n_vertices))
    ncomp, lab = connected_components(A, directed=False)
    used = np.unique(bhe)
    # relabel to the loops actually present
    _, loop_of = np.unique(lab[used], return_inverse=True)
    label = np.full(n_vertices, -1, np.int64)
    label[used] = loop_of
    return bhe, label, int(loop_of.max() + 1)


def volume(mesh: pv.PolyData, *, allow_open: bool = False,
           plane: tuple[ArrayLike, ArrayLike] | None = None,
           context: MeshContext | None = None) -> Measurement:
    """Enclosed volume of a closed mesh (mm³), with a watertightness check.

    Parameters
    ----------
    mesh : pyvista.PolyData
    allow_open : bool
        If the mesh has holes: False (default) refuses with an error naming the fix; True caps
        every boundary loop with a fan to the loop's centroid and reports the capped volume (the
        cap area is in ``extra``; exact for planar holes).
    plane : (origin, normal), optional
        Instead, the signed volume between the surface and this plane (ALGORITHMS.md §C2 "open
        patch vs a plane"): V = Σ_f A'_f (z_a + z_b + z_c)/3 with z = ν·(x − p0) and A'_f the
        signed area of f projected on the plane. Works on open patches.
    context : MeshContext, optional
        The mesh's context (its arrays and geometry hash are reused).

    Returns
    -------
    Measurement
        ``kind="volume"``, mm³.

    Raises
    ------
    InvalidMeshError
        Open (without ``allow_open``), non-manifold or inconsistently oriented meshes.

    Notes
    -----
    Closed mesh: divergence theorem V = (1/6) Σ_f x_a·(x_b × x_c), after centring. A negative
    result means the faces point inwards: the absolute value is returned and the record says so.
    """
    mc = _MeshCtx(mesh, context)
    V, F = mc.V, mc.F
    inputs = {"allow_open": allow_open, "plane": None if plane is None else
              [np.asarray(p, float).tolist() for p in plane],
              "input_sha256": mc.input_hash()}
    if plane is not None:
        p0, nu = _plane_arg(plane)
        z = (V - p0) @ nu
        cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        Ap = 0.5 * cr @ nu
        vol = float(np.sum(Ap * z[F].mean(axis=1)))
        return Measurement("volume", vol, "mm^3",
                           "prism volume between the surface and a plane (signed: positive where "
                           "the surface lies on the normal's side with outward faces)",
                           inputs=inputs, extra={"projected_area": float(Ap.sum())})
    he, inv, counts, dcounts = _edge_table(F)
    n_nonmanifold = int((counts > 2).sum())
    if n_nonmanifold:
        raise InvalidMeshError(
            f"mesh has {n_nonmanifold} non-manifold edges (shared by more than two faces): the "
            "enclosed volume is undefined; repair them first (stelaevis.clean(mesh))")
    if (dcounts > 1).any():
        raise InvalidMeshError(
            f"faces are not consistently oriented ({int((dcounts > 1).sum())} edges run the same "
            "way in both faces): reorient them first, e.g. "
            "mesh.compute_normals(consistent_normals=True, auto_orient_normals=True)")
    bhe, label, n_loops = _boundary_loops(he, inv, counts, len(V))
    extra: dict[str, Any] = {"boundary_edges": len(bhe), "holes": n_loops}
    method = "divergence theorem on the closed surface"
    if len(bhe):
        if not allow_open:
            raise InvalidMeshError(
                f"mesh is open ({len(bhe)} boundary edges in {n_loops} holes): a volume needs a "
                "closed surface. Close the holes first (stelaevis.clean, or pyvista "
                "mesh.fill_holes(size)), or call volume(mesh, allow_open=True) to cap each hole "
                "with a fan to its centroid, or volume(mesh, plane=(origin, normal)) for the "
                "volume against a plane")
        w = np.ones(len(V))
        lab = label[bhe[:, 0]]
        cnt = np.bincount(lab, minlength=n_loops)
        # loop centroid from boundary vertices (each appears once as an edge start)
        cent = np.stack([np.bincount(lab, weights=V[bhe[:, 0], k] * w[bhe[:, 0]],
                                     minlength=n_loops) for k in range(3)], 1) / cnt[:, None]
        Vc = np.vstack([V, cent])
        caps = np.stack([bhe[:, 1], bhe[:, 0], len(V) + lab], 1)
        Fc = np.vstack([F, caps])
        cap_area = float(meshutil.face_areas(Vc, caps).sum())
        vol = meshutil.signed_volume(Vc, Fc)
        method = (f"divergence theorem after capping {n_loops} hole(s) with a fan to each "
                  "boundary loop's centroid")
        extra["cap_area"] = cap_area
    else:
        vol = meshutil.signed_volume(V, F)
    if vol < 0:
        vol = -vol
        method += "; faces point inwards (sign flipped)"
        extra["inward_orientation"] = True
    return Measurement("volume", float(vol), "mm^3", method, inputs=inputs, extra=extra)


def _plane_arg(plane):
    try:
        p0, nu = plane
        p0 = np.asarray(p0, dtype=np.float64).reshape(3)
        nu = np.asarray(nu, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InvalidParameterError("plane must be (origin (x, y, z), normal (nx, ny, nz))") \
            from None
    ln = np.linalg.norm(nu)
    if not ln > 0:
        raise InvalidParameterError("plane normal must be a non-zero vector")
    return p0, nu / ln


# =========================================================================== references
@dataclass
class Reference:
    """A robustly fitted reference surface: a plane, or a quadric height field over it.

    Height of a point above the reference, along the plane normal ``normal`` (which points out
    of the material): ``h = (x − c)·n − q(u, v)`` with ``(u, v) = ((x − c)·t1, (x − c)·t2)`` and
    ``q(u, v) = a0 + a1 u + a2 v + a3 u² + a4 uv + a5 v²`` (all zero for a plane). Depth = −h.

    Parameters
    ----------
    kind : {"plane", "quadric"}
        The reference surface.
    center : (3,) array
        Its origin c, mm.
    normal : (3,) array
        Unit normal n, out of the material.
    t1, t2 : (3,) arrays
        Tangent axes of (u, v).
    coeffs : (6,) array
        a0..a5 of q(u, v) (zeros for a plane).
    sigma : float
        Robust scale of the residuals, mm.
    n_support : int
        Points fitted.
    iterations : int
        IRLS iterations run.
    """

    kind: str
    center: np.ndarray
    normal: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    coeffs: np.ndarray
    sigma: float
    n_support: int
    iterations: int

    def height(self, X: np.ndarray) -> np.ndarray:
        """Height of the points ``X`` over the reference along its normal, mm."""
        D = np.asarray(X, dtype=np.float64) - self.center
        u, v, z = D @ self.t1, D @ self.t2, D @ self.normal
        return z - _quad_design(u, v) @ self.coeffs

    def depth(self, X: np.ndarray) -> np.ndarray:
        """Depth of the points ``X`` below the reference (positive = carved), mm."""
        return -self.height(X)

    def to_dict(self) -> dict:
        """The reference as a plain dict (JSON-ready)."""
        return _jsonable({"kind": self.kind, "center": self.center, "normal": self.normal,
                          "t1": self.t1, "t2": self.t2, "coeffs": self.coeffs,
                          "sigma": self.sigma, "n_support": self.n_support,
                          "iterations": self.iterations})


def _quad_design(u, v):
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)


def _weighted_plane(X, w):
    sw = w.sum()
    c = (w[:, None] * X).sum(0) / sw
    D = X - c
    C = (w[:, None] * D).T @ D / sw
    evals, evecs = np.linalg.eigh(C)
    return c, evecs[:, 0], evals


def _robust_weights(r, sigma, loss):
    z = np.abs(r) / sigma
    if loss == "huber":
        k = 1.345
        return np.where(z <= k, 1.0, k / np.maximum(z, 1e-300))
    c = 4.685
    return np.where(z < c, (1 - (z / c) ** 2) ** 2, 0.0)


def fit_reference(X: np.ndarray, *, kind: str = "plane", normal_hint: ArrayLike | None = None,
                  weights: np.ndarray | None = None, loss: str = "huber", iterations: int = 30,
                  tol: float = 1e-7) -> Reference:
    """Robust reference plane or quadric through points ``X`` (ALGORITHMS.md §C3).

    Total-least-squares plane (weighted PCA), refined by iteratively reweighted least squares
    with the Huber (k = 1.345) or Tukey bisquare (c = 4.685) weights on residuals scaled by
    σ = 1.4826·MAD; for ``kind="quadric"`` the height field q(u, v) (6 coefficients) is then
    fitted by IRLS in the robust plane's frame. The normal is oriented along ``normal_hint``.

    Parameters
    ----------
    X : (n, 3) array
        Points, mm.
    kind : {"plane", "quadric"}
        The reference surface.
    normal_hint : (3,) array_like, optional
        Orientation of the normal (out of the material).
    weights : (n,) array, optional
        Point weights (e.g. vertex areas).
    loss : {"huber", "tukey"}
        IRLS weights.
    iterations : int
        Largest number of IRLS iterations.
    tol : float
        Stop when the parameters change by less than this.

    Returns
    -------
    Reference
        The fitted reference.

    Raises
    ------
    InvalidParameterError
        An unknown kind or loss.
    IllPosedError
        Too few or collinear points.
    """
    from stelaevis._core.neighbours import tangent_frame

    X = np.asarray(X, dtype=np.float64)
    if kind not in ("plane", "quadric"):
        raise InvalidParameterError(f"reference must be 'plane' or 'quadric', got {kind!r}")
    if loss not in ("huber", "tukey"):
        raise InvalidParameterError(f"loss must be 'huber' or 'tukey', got {loss!r}")
    need = 3 if kind == "plane" else 6
    if len(X) < need + 2:
        raise IllPosedError(
            f"only {len(X)} support vertices for a {kind} reference (need at least {need + 2}): "
            "widen the ring/radius")
    w0 = np.ones(len(X)) if weights is None else np.asarray(weights, dtype=np.float64)
    scale = float(np.linalg.norm(X.max(0) - X.min(0))) or 1.0
    c, n, evals = _weighted_plane(X, w0)
    if evals[1] <= 1e-12 * max(evals[2], 1e-300):
        raise IllPosedError("support vertices are collinear: no reference plane; widen the ring")
    w = w0.copy()
    it = 0
    sigma = 0.0
    for it in range(1, iterations + 1):  # noqa: B007 - `it` reported below
        r = (X - c) @ n
        # move the plane to the median offset first: the mean is dragged by the carving
        r0 = float(np.median(r[w > 0])) if (w > 0).any() else float(np.median(r))
        c = c + r0 * n
        r = r - r0
        sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-9 * scale)
        w = w0 * _robust_weights(r, sigma, loss)
        if (w > 0).sum() < need + 2:
            w = w0 * _robust_weights(r, sigma, "huber")
        c2, n2, _ = _weighted_plane(X, w)
        if n2 @ n < 0:
            n2 = -n2
        done = np.linalg.norm(n2 - n) < tol and np.linalg.norm(c2 - c) < tol * scale
        c, n = c2, n2
        if done:
            break
    if normal_hint is not None and n @ np.asarray(normal_hint, float) < 0:
        n = -n
    t1, t2 = tangent_frame(n[None, :])
    t1, t2 = t1[0], t2[0]
    coeffs = np.zeros(6)
    if kind == "quadric":
        D = X - c
        u, v, z = D @ t1, D @ t2, D @ n
        A = _quad_design(u, v)
        ww = w.copy()  # start from the robust plane's weights (carving already out)
        for it2 in range(1, iterations + 1):  # noqa: B007 - counted below
            sq = np.sqrt(ww)
            coeffs2, *_ = np.linalg.lstsq(A * sq[:, None], z * sq, rcond=None)
            r = z - A @ coeffs2
            r0 = float(np.median(r))
            coeffs2[0] += r0
            r = r - r0
            sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-9 * scale)
            ww = w0 * _robust_weights(r, sigma, loss)
            if (ww > 0).sum() < need + 2:
                ww = w0 * _robust_weights(r, sigma, "huber")
            done = np.linalg.norm(coeffs2 - coeffs) < tol * (1 + np.linalg.norm(coeffs))
            coeffs = coeffs2
            if done:
                break
        it += it2
    return Reference(kind, c, n, t1, t2, coeffs, float(sigma), int(len(X)), int(it))


# =========================================================================== regions
def select_sphere(mesh, center, radius: float) -> np.ndarray:
    """Boolean mask of the vertices within ``radius`` mm of ``center`` (a sphere brush).

    Euclidean, like a brush stroke on the view; combine masks with ``|`` to grow a region.
    """
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise InvalidParameterError(f"brush radius must be a positive length in mm, got {radius!r}")
    V = np.asarray(mesh.points, dtype=np.float64)
    d = V - np.asarray(center, dtype=np.float64).reshape(1, 3)
    return np.einsum("ij,ij->i", d, d) <= r * r


@renamed({"mask": "region"}, since="0.2")
def region_area(mesh: pv.PolyData, region: str | ArrayLike, *,
                context: MeshContext | None = None) -> Measurement:
    """Surface area of a selected region, mm².

    Parameters
    ----------
    mesh : pyvista.PolyData
    region : str or (N,) array
        Point-array name or per-vertex mask (non-zero = selected). (Keyword ``mask=`` before
        0.2.)
    context : MeshContext, optional
        The mesh's context (its arrays and geometry hash are reused).

    Returns
    -------
    Measurement
        ``kind="region_area"``, mm²; ``extra["full_faces_area"]``.

    Raises
    ------
    InvalidParameterError
        A region that is not one flag per vertex (or a point array), or that selects no
        vertex.

    Notes
    -----
    Area = Σ_i m_i A_i with A_i the barycentric vertex area (a third of each incident face), so a
    face counts for the fraction of its selected vertices; ``extra`` also has the area of the faces
    with all three vertices selected (a lower bound).
    """
    mc = _MeshCtx(mesh, context)
    V, F = mc.V, mc.F
    m = _mask_of(mesh, region, len(V), "region")
    fa = meshutil.face_areas(V, F)
    frac = m[F].sum(1) / 3.0
    return Measurement(
        "region_area", float(fa @ frac), "mm^2",
        "barycentric vertex areas of the selected vertices",
        inputs={"region": region if isinstance(region, str) else "array",
                "selected_vertices": int(m.sum()), "input_sha256": mc.input_hash()},
        extra={"full_faces_area": float(fa[m[F].all(1)].sum())},
    )


def _positive_part_integral(d: np.ndarray) -> np.ndarray:
    """∫ max(0, d) dA / A over triangles with linear d given at the corners (rows of d)."""
    d = np.asarray(d, dtype=np.float64)
    npos = (d > 0).sum(1)
    out = np.zeros(len(d))
    allp = npos == 3
    out[allp] = d[allp].mean(1)
    s = np.sort(d, axis=1)  # s0 <= s1 <= s2
    one = npos == 1  # s2 > 0 >= s1 >= s0
    if one.any():
        p, n1, n2 = s[one, 2], s[one, 1], s[one, 0]
        out[one] = p ** 3 / (3.0 * (p - n1) * (p - n2))
    two = npos == 2  # s2 >= s1 > 0 >= s0
    if two.any():
        q, p1, p2 = -s[two, 0], s[two, 1], s[two, 2]
        neg = np.where(q > 0, q ** 3 / (3.0 * (q + p1) * (q + p2)), 0.0)
        out[two] = (p1 + p2 - q) / 3.0 + neg
    return out


def _mean_normal(V, F, m):
    fn = meshutil.face_normals(V, F, unit=False)
    sel = m[F].any(1)
    n = fn[sel].sum(0)
    ln = np.linalg.norm(n)
    return n / ln if ln > 0 else np.array([0.0, 0.0, 1.0])


def _annulus(V, F, m, ring, normal):
    """Uncarved vertices within ``ring`` of the region, on the region's side of the object."""
    tree = cKDTree(V[m])
    out_idx = np.flatnonzero(~m)
    d, _ = tree.query(V[out_idx], k=1, distance_upper_bound=ring, workers=-1)
    keep = np.isfinite(d) & (d > 0)
    sup = out_idx[keep]
    vn = meshutil.vertex_normals(V, F)
    sup = sup[vn[sup] @ normal > 0.2]
    return sup


def _region_width(V, m, ell):
    """Twice the largest distance from a selected vertex to the unselected set (≈ the width)."""
    if m.all():
        return float(np.linalg.norm(V.max(0) - V.min(0)))
    d, _ = cKDTree(V[~m]).query(V[m], k=1, workers=-1)
    return float(max(2.0 * d.max(), ell))


def _default_ring(V, m, ring, ell):
    if ring is not None:
        return _check_positive("ring", ring), ell
    return max(1.5 * _region_width(V, m, ell), 4.0 * ell), ell


def _region_reference(mc: _MeshCtx, m, reference, ring, loss="huber"):
    V, F = mc.V, mc.F
    ring, ell = _default_ring(V, m, ring, mc.mean_edge_length())
    nrm = _mean_normal(V, F, m)
    sup = _annulus(V, F, m, ring, nrm)
    w = meshutil.vertex_areas(V, F)[sup]
    ref = fit_reference(V[sup], kind=reference, normal_hint=nrm, weights=w, loss=loss)
    return ref, ring, sup


@renamed({"region_mask": "region"}, since="0.2")
def carving_volume(mesh: pv.PolyData, region: str | ArrayLike, *, reference: str = "plane",
                   ring: float | None = None, loss: str = "huber",
                   context: MeshContext | None = None) -> Measurement:
    """Volume of material removed by a carving (mm³), relative to a fitted reference surface.

    Parameters
    ----------
    mesh : pyvista.PolyData
    region : str or (N,) array
        The carved region Ω (point-array name, e.g. ``"carved_mask"``, or a per-vertex mask).
        (Keyword ``region_mask=`` before 0.2.)
    reference : {"plane", "quadric"}
        Reference surface fitted to the annulus of uncarved vertices around Ω (§C3): a plane, or a
        quadric height field for curved stones.
    ring : float, optional
        Annulus width w_ring, mm. Default 1.5× the region's width (twice its largest inscribed
        distance), at least 4 mean edge lengths.
    loss : {"huber", "tukey"}
        IRLS weights of the robust fit.
    context : MeshContext, optional
        The mesh's context (its arrays, mean edge and geometry hash are reused).

    Returns
    -------
    Measurement
        ``kind="carving_volume"``, mm³. ``extra``: surface and projected areas, depth statistics,
        the reference (normal, σ of the residuals, support size) and the ring used.

    Raises
    ------
    InvalidParameterError
        A region that is not one flag per vertex (or a point array of the mesh), or that
        selects no vertex; an unknown reference or loss.
    IllPosedError
        Too few, or collinear, uncarved vertices around the region for the reference fit.

    Notes
    -----
    V = ∫_Ω max(0, z_ref − z) dA' (ALGORITHMS.md §C2): per face touching Ω, the depths d_k at
    its corners are interpolated linearly, the positive part is integrated exactly, and the result
    is multiplied by the face's area projected on the reference plane.
    """
    mc = _MeshCtx(mesh, context)
    V, F = mc.V, mc.F
    m = _mask_of(mesh, region, len(V), "region")
    ref, ring, sup = _region_reference(mc, m, reference, ring, loss)
    fsel = m[F].any(1)
    Fs = F[fsel]
    depth = ref.depth(V)
    cr = np.cross(V[Fs[:, 1]] - V[Fs[:, 0]], V[Fs[:, 2]] - V[Fs[:, 0]])
    Ap = 0.5 * np.abs(cr @ ref.normal)
    vol = float(np.sum(Ap * _positive_part_integral(depth[Fs])))
    dm = depth[m]
    area = region_area(mesh, m, context=mc._ctx).value
    return Measurement(
        "carving_volume", vol, "mm^3",
        f"material removed below a robust {reference} reference fitted on the annulus of uncarved "
        "vertices around the region (IRLS, %s)" % loss,
        inputs={"region": region if isinstance(region, str) else "array",
                "reference": reference, "ring": ring, "loss": loss,
                "input_sha256": mc.input_hash()},
        extra={"surface_area": area, "projected_area": float(Ap[(m[Fs]).all(1)].sum()),
               "max_depth_p99": float(np.percentile(dm, 99)), "max_depth": float(dm.max()),
               "mean_depth": float(dm.mean()), "reference": ref.to_dict(),
               "support_vertices": int(len(sup))},
    )


@renamed({"point_or_mask": "region"}, since="0.2")
def carving_depth(mesh: pv.PolyData, region: int | str | ArrayLike, *,
                  reference: str = "plane", radius: float | None = None,
                  ring: float | None = None, loss: str | None = None,
                  context: MeshContext | None = None) -> Measurement:
    """Carving depth at a point, or over a region, relative to a robust local reference (mm).

    Parameters
    ----------
    mesh : pyvista.PolyData
    region : int, (3,) point, str or (N,) array
        The region (point-array name or per-vertex mask): depth statistics over it; or one
        vertex id or point (a region of one point): the depth at that surface point (for a
        point, the surface point on the line through it along the local mean normal, i.e. "at
        (x, y)" in plan view; the closest surface point if that line misses), the reference
        being fitted to the surface within ``radius`` (Tukey weights reject the carving
        itself). For a region the reference is fitted on the annulus of uncarved vertices of
        width ``ring`` around it (§C3).
        (Keyword ``point_or_mask=`` before 0.2.)
    reference : {"plane", "quadric"}
    radius : float, optional
        Point mode: support radius R_ref ≫ groove width, mm (default 10 mm, at least 8 edges).
    ring : float, optional
        Region mode: annulus width (default as :func:`carving_volume`).
    loss : {"huber", "tukey"}, optional
        Default "tukey" in point mode (the carving is inside the support), "huber" for regions.
    context : MeshContext, optional
        The mesh's context (its ray scene, mean edge and geometry hash are reused).

    Returns
    -------
    Measurement
        ``kind="carving_depth"``. Point mode: the depth at the point. Region mode: the maximum
        depth as the 99th percentile (robust to spikes); ``extra`` has the true max, mean and
        median depth over the region and the reference. The depth is signed (below the
        reference > 0): ``extra["sense"]`` says whether the carving is ``"sunken"`` or
        ``"raised"`` (relief: median depth < 0) and ``extra["height"]`` is the raised height
        (99th percentile of the height above the reference; 0 for a sunken carving).

    Raises
    ------
    InvalidParameterError
        A region that is not one flag per vertex (or a point array of the mesh), or that
        selects no vertex; an unknown reference or loss.
    IllPosedError
        Too few, or collinear, uncarved vertices around the region for the reference fit.
    InvalidParameterError
        Point mode: A vertex id out of range or a point that is not three finite numbers.

    Notes
    -----
    depth_i = −[(x_i − c)·ν − q(u_i, v_i)], ν the reference normal pointing out of the material.
    """
    ctx = _MeshCtx(mesh, context)
    V, F = ctx.V, ctx.F
    n = len(V)
    is_point = _is_vertex_id(region) or (
        not isinstance(region, str) and np.size(region) == 3 and n != 3)
    if is_point:
        loc = _locate(ctx, region, "point")
        ell = ctx.mean_edge_length()
        radius = _check_positive("radius", radius) or 10.0
        radius = max(radius, 8.0 * ell)
        p = loc["point"]
        vn = meshutil.vertex_normals(V, F)
        va = meshutil.vertex_areas(V, F)
        idx = np.flatnonzero(np.linalg.norm(V - p, axis=1) <= radius)
        fn = (va[idx, None] * vn[idx]).sum(0)
        fn = fn / np.linalg.norm(fn) if np.linalg.norm(fn) > 0 else vn[loc["vertex"]]
        how = "closest surface point"
        loss = loss or "tukey"
        if loc["snapped"]:
            # the depth "at (x, y)" is read on the line through the given point along the local
            # reference normal (plan view), not at the closest point, which may sit on a
            # groove's wall
            sel = idx[vn[idx] @ fn > 0.2]
            fn = fit_reference(V[sel], kind="plane", normal_hint=fn, weights=va[sel],
                               loss=loss).normal
            q = np.asarray(loc["given"], dtype=np.float64)
            L = radius + loc["snap_distance"]
            hits = ctx.scene().intersections((q + L * fn)[None, :], -fn[None, :],
                                             tmax=2 * L)
            if len(hits.t):
                k = int(np.argmin(np.abs(hits.t - L)))
                p = q + (L - hits.t[k]) * fn
                how = "surface point on the local normal through the given point"
                idx = np.flatnonzero(np.linalg.norm(V - p, axis=1) <= radius)
        idx = idx[vn[idx] @ fn > 0.2]
        ref = fit_reference(V[idx], kind=reference, normal_hint=fn, weights=va[idx], loss=loss)
        dval = float(ref.depth(p[None, :])[0])
        return Measurement(
            "carving_depth", dval, "mm",
            f"depth below a robust local {reference} reference fitted within {radius:g} mm "
            f"(IRLS, {loss})",
            inputs={"point": loc["given"], "reference": reference, "radius": radius,
                    "loss": loss, "input_sha256": ctx.input_hash()},
            extra={"surface_point": p, "surface_point_is": how,
                   "snap_distance": loc["snap_distance"], "reference": ref.to_dict(),
                   "sense": "raised" if dval < 0 else "sunken", "height": max(-dval, 0.0)},
        )
    m = _mask_of(mesh, region, n, "region")
    loss = loss or "huber"
    ref, ring, sup = _region_reference(ctx, m, reference, ring, loss)
    dm = ref.depth(V[m])
    return Measurement(
        "carving_depth", float(np.percentile(dm, 99)), "mm",
        f"99th percentile of the depth below a robust {reference} reference fitted on the annulus "
        f"of uncarved vertices (IRLS, {loss})",
        inputs={"region": region if isinstance(region, str) else "array",
                "reference": reference, "ring": ring, "loss": loss,
                "input_sha256": ctx.input_hash()},
        extra={"max_depth": float(dm.max()), "mean_depth": float(dm.mean()),
               "median_depth": float(np.median(dm)),
               # a raised carving (relief) lies above the reference: its depth is negative;
               # its height is the 99th percentile of the height above the reference
               "sense": "raised" if np.median(dm) < 0 else "sunken",
               "height": float(max(np.percentile(-dm, 99), 0.0)),
               "selected_vertices": int(m.sum()),
               "support_vertices": int(len(sup)), "reference": ref.to_dict()},
    )


@renamed({"mask": "region"}, since="0.2")
def depth_map(mesh: pv.PolyData, region: str | ArrayLike, *, reference: str = "plane",
              ring: float | None = None, loss: str = "huber",
              context: MeshContext | None = None) -> pv.PolyData:
    """Depth of every vertex below the reference fitted around a region.

    A copy of ``mesh`` with point array ``depth`` (mm below the reference fitted around the
    ``region``; positive = below, i.e. carved). See :func:`carving_depth`.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    region : str or (N,) array
        The region (point-array name or per-vertex mask). (Keyword ``mask=`` before 0.2.)
    reference : {"plane", "quadric"}
        Reference surface fitted around the region.
    ring : float, optional
        Annulus width, mm (default as :func:`carving_volume`).
    loss : {"huber", "tukey"}
        IRLS weights of the robust fit.
    context : MeshContext, optional
        The mesh's context (its arrays, mean edge and geometry hash are reused).

    Returns
    -------
    pyvista.PolyData
        A copy of ``mesh`` with point array ``depth`` (mm below the reference; positive =
        carved), provenance stamped.

    Raises
    ------
    InvalidParameterError
        A region that is not one flag per vertex (or a point array of the mesh), or that
        selects no vertex; an unknown reference or loss.
    IllPosedError
        Too few, or collinear, uncarved vertices around the region for the reference fit.
    """
    mc = _MeshCtx(mesh, context)
    V = mc.V
    m = _mask_of(mesh, region, len(V), "region")
    ref, ring, _ = _region_reference(mc, m, reference, ring, loss)
    out = mesh.copy()
    out.point_data[names.DEPTH] = ref.depth(V)
    return provenance.stamp(out, "depth_map", {"reference": reference, "ring": ring,
                                               "loss": loss, "fit": ref.to_dict()},
                            source_mesh=mesh)
