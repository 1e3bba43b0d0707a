"""The mesh context: what is computed once per surface, held in one explicit object.

A :class:`MeshContext` wraps the arrays of one triangle surface (``points`` (N, 3) float64 mm,
``faces`` (M, 3) int64, validated once) and builds, on first use and once, what several
operations need: the geometry hash, what one sort of the edges gives (the mean edge length,
the open edges, whether the surface is closed), its signed volume and vertex normals, the
Embree ray scene, and per analysis radius r the best-fit-plane frames and the open-border
flags. Modules keep their
own per-mesh objects in it too (the occlusion tracers, the geodesic solvers) through
:meth:`MeshContext.cached`, so nothing per mesh lives in module globals.

Everything is cached per key behind its own lock: two threads asking for the same property
build it once (the other waits), while other properties are built in parallel; the GUI runs
computations on a worker thread while its own thread may read. Per-radius values are kept for
the :data:`RADII_KEPT` most recent radii. :meth:`MeshContext.clear` drops everything; dropping the
last reference to a context frees its memory (it holds no reference cycles).

Who holds contexts
------------------
* The caller: ``ctx = MeshContext(mesh)``, then ``context=ctx`` to the functions that accept it
  (the GUI keeps one per open surface). Only the vertex and face counts are checked against
  the mesh: the caller vouches that the context was built on that geometry.
* Nobody: :func:`context_of` finds the context of a mesh by its geometry hash, among the
  contexts somebody holds and the :data:`SHARED_CONTEXTS` most recent shared ones, and makes a
  shared one if there is none. ``stelaevis.occlusion.clear_cache()`` and
  ``stelaevis.measure.clear_cache()`` call :func:`clear_shared`.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import Counter, OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, NamedTuple

import numpy as np

from stelaevis._core.errors import InvalidMeshError, InvalidParameterError

#: radii whose per-radius values (frames, tracers, border flags) a context keeps, newest first
RADII_KEPT = 2
#: shared contexts :func:`context_of` keeps for meshes nobody holds a context for
SHARED_CONTEXTS = 1

_HASH_ROWS = 1 << 16      # faces per block when hashing (M, 3) faces as a VTK cell array


# ------------------------------------------------------------------------------ hash
def geometry_hash(points, faces) -> str:
    """SHA-256 of a surface's geometry.

    Its points as float64, then its faces as the int64 VTK cell array.

    Parameters
    ----------
    points : (N, 3) array_like
        Vertex coordinates.
    faces : (M, k) int array, flat VTK cell array, or None
        Regular faces (each row gets its size ``k`` in front, as in a VTK cell array, without
        building the whole padded copy), or the cell array itself (``pyvista.PolyData.faces``:
        ``[3, a, b, c, 3, ...]``), or None (points only).

    Returns
    -------
    str
        Hex digest. A triangle mesh has the same digest from ``(mesh.points, mesh.faces)`` as
        from its ``(V, F)`` arrays: this is the one geometry hash of stelaevis (cache keys,
        :func:`stelaevis._core.provenance.geometry_hash`).
    """
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(points, dtype=np.float64).tobytes())
    if faces is None:
        return h.hexdigest()
    f = np.asarray(faces)
    if f.ndim == 2:
        n, k = f.shape
        block = np.empty((min(n, _HASH_ROWS), k + 1), dtype=np.int64)
        block[:, 0] = k
        for i in range(0, n, _HASH_ROWS):
            m = min(_HASH_ROWS, n - i)
            block[:m, 1:] = f[i:i + m]
            h.update(block[:m].tobytes())
    else:
        h.update(np.ascontiguousarray(f, dtype=np.int64).tobytes())
    return h.hexdigest()


# ------------------------------------------------------------------------------ arrays
def _arrays(mesh, faces=None) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(V, F)`` of a PyVista surface, or of ``(points, faces)`` arrays."""
    from stelaevis._core import meshutil

    if faces is None:
        if isinstance(mesh, MeshContext):
            return mesh.points, mesh.faces
        if isinstance(mesh, tuple) and len(mesh) == 2:
            mesh, faces = mesh
        else:
            return meshutil.triangles(mesh)
    V = np.asarray(mesh, dtype=np.float64)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise InvalidMeshError(f"points must be an (N, 3) array, got shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise InvalidMeshError(f"faces must be an (M, 3) triangle array, got shape {F.shape}")
    if F.dtype.kind not in "iu":
        raise InvalidMeshError(f"faces must be integer vertex ids, got dtype {F.dtype}")
    F = F.astype(np.int64, copy=False)
    if not np.isfinite(V).all():
        raise InvalidMeshError("mesh has NaN or infinite coordinates: clean the file first")
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise InvalidMeshError(
            f"mesh has faces that refer to vertices outside 0..{len(V) - 1}: the connectivity "
            "is corrupt; rebuild the mesh or read the file again with stelaevis.read")
    return V, F


def _owned(a: np.ndarray) -> np.ndarray:
    """A contiguous copy of ``a``.

    A context must not change under its hash when the mesh or the arrays it came from are edited in
    place (72 bytes per vertex of a typical mesh).
    """
    return np.array(a, order="C", copy=True)


class AtRadius(NamedTuple):
    """The key of a per-radius value in a context: ``(key, radius)``."""

    key: Hashable
    radius: float


# ------------------------------------------------------------------------------ context
class MeshContext:
    """Cached, thread-safe per-mesh quantities of one triangle surface.

    Parameters
    ----------
    mesh : pyvista.PolyData, or (N, 3) points
        The surface (validated by :func:`stelaevis._core.meshutil.triangles`), or its points
        when ``faces`` is given.
    faces : (M, 3) int array, optional
        Triangles, with ``mesh`` the points.
    center : (3,) float, optional
        The float32 frame of the ray scene and the origin of the best-fit-plane grids (default:
        the vertex centroid). A tile of a bigger mesh passes the whole mesh's centroid
        (:mod:`stelaevis.tiles`), so that its scene and frames are the in-core ones.
    mean_edge : float, optional
        The mean edge length ℓ̄ to use (default: measured on this surface); a tile passes the
        whole mesh's.

    Examples
    --------
    >>> ctx = MeshContext(mesh)
    >>> out = stelaevis.ambient_occlusion(mesh, radius=10.0, context=ctx)
    >>> out = stelaevis.ambient_occlusion(mesh, radius=8.0, context=ctx)   # same ray scene
    """

    def __init__(self, mesh, faces=None, *, center=None, mean_edge: float | None = None):
        V, F = _arrays(mesh, faces)
        self._init(V, F, None)
        if center is not None:          # tiling hooks (stelaevis.tiles): the whole mesh's frame
            self._center = np.asarray(center, dtype=np.float64).reshape(3).copy()
        if mean_edge is not None:
            self._mean_edge = float(mean_edge)
        with _registry_lock:
            _held.add(self)

    @classmethod
    def _shared(cls, V: np.ndarray, F: np.ndarray, digest: str) -> MeshContext:
        ctx = cls.__new__(cls)
        ctx._init(V, F, digest)
        return ctx

    def _init(self, V, F, digest):
        self._V = _owned(V)
        self._F = _owned(F)
        self._lock = threading.Lock()             # guards the dicts below, never held long
        self._values: dict[Hashable, Any] = {}
        self._locks: dict[Hashable, threading.RLock] = {}
        self._radii: OrderedDict[float, None] = OrderedDict()
        self._generation = 0
        self._center = None             # None: the vertex centroid (see __init__)
        self._mean_edge = None          # None: measured
        #: how many times each key was built (diagnostics, tests)
        self.builds: Counter = Counter()
        if digest is not None:
            self._values["geometry_hash"] = digest

    def __repr__(self) -> str:
        return (f"MeshContext({self.n_points} vertices, {self.n_faces} faces, "
                f"{len(self._values)} cached)")

    # ---------------------------------------------------------------- cache machinery
    def cached(self, key: Hashable, build: Callable[[], Any], *,
               radius: float | None = None) -> Any:
        """The value stored under ``key`` (per ``radius`` if given), built by ``build()`` once.

        Thread-safe: each key has its own lock, so a second thread asking for a value being
        built waits for it instead of building it again; different keys build in parallel.
        An exception in ``build`` (e.g. a cancel) stores nothing. Per-radius values are kept
        for the :data:`RADII_KEPT` most recently used radii.
        """
        k = self._key(key, radius)
        with self._lock:
            if k in self._values:
                self._touch(radius)
                return self._values[k]
            lock = self._locks.setdefault(k, threading.RLock())
        with lock:
            with self._lock:
                if k in self._values:        # built by another thread while this one waited
                    self._touch(radius)
                    return self._values[k]
                generation = self._generation
            value = build()
            with self._lock:
                if generation == self._generation:     # not cleared meanwhile
                    self._values[k] = value
                    self.builds[key] += 1
                    self._touch(radius)
            return value

    def get(self, key: Hashable, default: Any = None, *, radius: float | None = None) -> Any:
        """The value under ``key`` if it was built (and kept), else ``default``; builds nothing."""
        with self._lock:
            return self._values.get(self._key(key, radius), default)

    def keys(self) -> list:
        """The keys of what is cached now (:class:`AtRadius` for per-radius values)."""
        with self._lock:
            return list(self._values)

    @property
    def radii(self) -> list[float]:
        """The radii whose values are kept, oldest first."""
        with self._lock:
            return list(self._radii)

    def clear(self) -> None:
        """Drop every cached value (the arrays stay).

        The memory goes back once nobody else holds them. Builds running meanwhile return their
        value but do not store it.
        """
        with self._lock:
            self._values.clear()
            self._locks.clear()
            self._radii.clear()
            self._generation += 1

    @staticmethod
    def _key(key, radius):
        return key if radius is None else AtRadius(key, float(radius))

    def _touch(self, radius) -> None:
        """Mark ``radius`` as just used; forget the values of the radii beyond RADII_KEPT."""
        if radius is None:
            return
        r = float(radius)
        self._radii[r] = None
        self._radii.move_to_end(r)
        while len(self._radii) > max(int(RADII_KEPT), 1):
            old, _ = self._radii.popitem(last=False)
            for k in [k for k in self._values if isinstance(k, AtRadius) and k.radius == old]:
                del self._values[k]
                self._locks.pop(k, None)

    # ---------------------------------------------------------------- arrays
    @property
    def points(self) -> np.ndarray:
        """(N, 3) float64 vertex coordinates, mm (the context's own copy: do not modify)."""
        return self._V

    @property
    def faces(self) -> np.ndarray:
        """(M, 3) int64 triangles (validated once; do not modify)."""
        return self._F

    @property
    def n_points(self) -> int:
        return len(self._V)

    @property
    def n_faces(self) -> int:
        return len(self._F)

    # ---------------------------------------------------------------- per-mesh facts
    @property
    def geometry_hash(self) -> str:
        """SHA-256 of the geometry (:func:`geometry_hash`), computed once."""
        return self.cached("geometry_hash", lambda: geometry_hash(self._V, self._F))

    @property
    def unique_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique undirected edges and how many faces use each one.

        Unique undirected edges (E, 2) and how many faces use each one
        (:func:`stelaevis._core.meshutil.unique_edges`). Not kept (72 bytes per vertex): what
        the edges give (closedness, open edges, mean edge) is, see :meth:`edge_facts`.
        """
        from stelaevis._core import meshutil

        return meshutil.unique_edges(self._F)

    @property
    def edges(self) -> np.ndarray:
        """Unique undirected edges (E, 2), sorted per row (computed on each call)."""
        return self.unique_edges[0]

    @property
    def edge_facts(self) -> dict:
        """What one sort of the edges gives, kept.

        ``closed`` (no edge used by one face only), ``boundary`` (the open edges (E_b, 2)),
        ``mean_edge`` (ℓ̄ of the unique edges, mm).
        """
        def build():
            from stelaevis._core import meshutil

            e, c = meshutil.unique_edges(self._F)
            boundary = e[c == 1]
            return {"closed": len(boundary) == 0, "boundary": boundary,
                    "mean_edge": meshutil.mean_edge_length(self._V, self._F, edges=e)
                    if self._mean_edge is None else self._mean_edge}

        return self.cached("edge_facts", build)

    @property
    def boundary_edges(self) -> np.ndarray:
        """The open edges (used by exactly one face), (E_b, 2)."""
        return self.edge_facts["boundary"]

    @property
    def is_closed(self) -> bool:
        """Whether no edge is open (every edge is used by at least two faces)."""
        return self.edge_facts["closed"]

    @property
    def mean_edge_length(self) -> float:
        """Mean length of the unique edges, mm.

        Mean length of the unique edges ℓ̄, mm (:func:`~stelaevis._core.meshutil.
        mean_edge_length`, the one implementation; computed once with the edges).
        """
        return self.edge_facts["mean_edge"]

    @property
    def signed_volume(self) -> float:
        """Signed enclosed volume, mm³ (negative: faces oriented inwards)."""
        from stelaevis._core import meshutil

        return self.cached("signed_volume", lambda: meshutil.signed_volume(self._V, self._F))

    @property
    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals (:func:`stelaevis._core.meshutil.vertex_normals`)."""
        from stelaevis._core import meshutil

        return self.cached("vertex_normals", lambda: meshutil.vertex_normals(self._V, self._F))

    @property
    def ray_scene(self):
        """The Embree scene of the surface, built once whatever the radius.

        The Embree scene of the surface (:class:`stelaevis._core.rays.RayScene`), built once
        whatever the radius; the occlusion tracers of every radius share it.
        """
        from stelaevis._core.rays import RayScene

        return self.cached("ray_scene", lambda: RayScene(self._V, self._F, center=self._center))

    # ---------------------------------------------------------------- per radius
    def frames(self, radius: float, *, progress_bar: bool = False, progress=None,
               on_kernel=None):
        """Best-fit-plane frames within ``radius`` mm of every vertex, kept per radius.

        Best-fit-plane frames ``(normal, t1, t2)`` ((N, 3) each) within ``radius`` mm of every
        vertex (ALGORITHMS.md §0.3; area-weighted, oriented by the vertex normals), per radius.

        About 0.4 s per million vertices to build (compiled normals, areas and planes), 72 bytes
        per vertex to keep. ``on_kernel``: called just before the build enters its compiled
        call that runs without the GIL (``mesh_best_fit_planes``), and once more on return (at
        once when the frames are kept already): ``threading.Event().set`` fits.
        """
        def build():
            from stelaevis._core.neighbours import mesh_best_fit_planes

            pl = mesh_best_fit_planes(self._V, self._F, float(radius),
                                      progress_bar=progress_bar, progress=progress,
                                      center=self._center, on_kernel=on_kernel)
            return pl.normal, pl.t1, pl.t2

        out = self.cached("frames", build, radius=radius)
        if on_kernel is not None:
            on_kernel()         # kept already (or built by another thread): at once
        return out

    def open_border(self, radius: float) -> np.ndarray:
        """uint8 per vertex.

        1 within ``radius`` mm of an open edge (0 everywhere on a closed surface), per radius.
        Shared: copy it before changing it.
        """
        def build():
            from stelaevis._core import meshutil

            if self.is_closed:
                return np.zeros(self.n_points, dtype=np.uint8)
            d = meshutil.distance_to_boundary(self._V, self._F, max_distance=float(radius),
                                              boundary=(self.boundary_edges,
                                                        self.mean_edge_length))
            return (d < float(radius)).astype(np.uint8)

        return self.cached("open_border", build, radius=radius)

    # ---------------------------------------------------------------- checks
    def check(self, mesh) -> MeshContext:
        """``self`` if its counts match ``mesh``, else an error.

        ``self`` if its counts match ``mesh`` (a PyVista surface or ``(V, F)``), else an
        :class:`~stelaevis._core.errors.InvalidParameterError`.
        """
        if isinstance(mesh, MeshContext):
            n, m = mesh.n_points, mesh.n_faces
        elif isinstance(mesh, tuple) and len(mesh) == 2:
            n, m = len(mesh[0]), len(mesh[1])
        else:
            n = int(mesh.n_points)
            polys = getattr(mesh, "GetNumberOfPolys", None)      # vtkPolyData: its faces
            m = int(polys() if polys is not None else mesh.n_cells)
        if n != self.n_points or m != self.n_faces:
            raise InvalidParameterError(
                f"context= was built on a mesh of {self.n_points} vertices and {self.n_faces} "
                f"faces, not on this one ({n} vertices, {m} faces): pass the context of this "
                "surface (MeshContext(mesh)) or none")
        return self


# ------------------------------------------------------------------------------ registry
_registry_lock = threading.Lock()
#: contexts callers made (MeshContext(...)) and still hold: found by context_of too
_held: weakref.WeakSet[MeshContext] = weakref.WeakSet()
#: the shared contexts of context_of, by geometry hash, most recent last
_shared: OrderedDict[str, MeshContext] = OrderedDict()


def context_of(mesh, faces=None, *, context: MeshContext | None = None) -> MeshContext:
    """The context of a surface.

    ``context`` if given (counts checked), else the context of the same geometry that a caller holds
    or that is shared, else a new shared one.

    Parameters
    ----------
    mesh : pyvista.PolyData, (N, 3) points with ``faces``, or a (V, F) tuple
    faces : (M, 3) int array, optional
    context : MeshContext, optional
        The caller's context for this mesh (returned as is: no hash is computed).

    Notes
    -----
    Costs one hash of the geometry (about 0.2 s per million vertices) when ``context`` is not
    given. Shared contexts are kept for the :data:`SHARED_CONTEXTS` most recent meshes; a new
    one pushes the oldest out (its memory goes unless somebody still holds it).
    """
    if context is not None:
        if not isinstance(context, MeshContext):
            raise InvalidParameterError(
                f"context must be a stelaevis MeshContext, got {type(context).__name__}")
        return context.check(mesh if faces is None else (mesh, faces))
    if isinstance(mesh, MeshContext):
        return mesh
    V, F = _arrays(mesh, faces)
    digest = geometry_hash(V, F)
    with _registry_lock:
        for ctx in list(_held):
            if ctx.n_points == len(V) and ctx.n_faces == len(F) and \
                    ctx.geometry_hash == digest:
                return ctx
        ctx = _shared.get(digest)
        if ctx is not None:
            _shared.move_to_end(digest)
            return ctx
        ctx = MeshContext._shared(V, F, digest)
        _shared[digest] = ctx
        while len(_shared) > max(int(SHARED_CONTEXTS), 0):
            _shared.popitem(last=False)[1].clear()
        return ctx


def shared_contexts() -> list[MeshContext]:
    """The shared contexts kept now, oldest first (diagnostics, tests)."""
    with _registry_lock:
        return list(_shared.values())


def clear_shared() -> None:
    """Forget the shared contexts and empty them (what ``clear_cache()`` does).

    Contexts that callers hold are left alone.
    """
    with _registry_lock:
        ctxs = list(_shared.values())
        _shared.clear()
    for ctx in ctxs:
        ctx.clear()
