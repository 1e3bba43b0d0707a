"""Ray-casting layer over Open3D's ``RaycastingScene`` (Embree), used by every ray method.

Why a layer: Embree works in float32, so the mesh is centred at its centroid first (georeferenced
coordinates would otherwise lose sub-millimetre precision); batches are chunked so memory stays
bounded; the thread count is set in one place; segment queries use un-normalised directions so
``t`` in [0, 1] means "on the segment".

All inputs and outputs are float64 in the mesh's own (mm) coordinates.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np

DEFAULT_CHUNK = 1 << 20  # rays per Embree call: 24 MB of float32 rays, bounded memory


class _LazyVisualization:
    """A meta-path finder that loads ``open3d.visualization`` lazily (one import only)."""

    NAME = "open3d.visualization"

    def find_spec(self, name, path, target=None):
        if name != self.NAME:
            return None
        import importlib.util

        sys.meta_path.remove(self)      # the ordinary finders find it
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        spec.loader = importlib.util.LazyLoader(spec.loader)
        return spec


def import_open3d():
    """``import open3d``, with its ``open3d.visualization`` loaded at its first use.

    ``open3d/__init__.py`` imports ``open3d.visualization``, which imports plotly and dash
    (``draw_plotly``): 0.22 s of the 0.55 s that ``import open3d`` takes, on every first call
    of a ray method, for a package stelaevis never uses. Here that one submodule is loaded by
    :class:`importlib.util.LazyLoader`: the module object exists (``open3d.visualization``
    and ``from open3d.visualization import ...`` work as before) and is executed at its first
    attribute access. The finder is installed for this import only; once Open3D is imported
    this is a plain ``import open3d``.
    """
    if "open3d" in sys.modules:
        import open3d

        return open3d
    finder = _LazyVisualization()
    sys.meta_path.insert(0, finder)
    try:
        import open3d
    finally:
        sys.meta_path.remove(finder)
    return open3d


def default_threads() -> int:
    """Threads for Embree: ``STELAEVIS_THREADS`` if set, else 0 (= all cores, Open3D's choice)."""
    try:
        return max(int(os.environ.get("STELAEVIS_THREADS", "0")), 0)
    except ValueError:
        return 0


@dataclass
class Hits:
    """All intersections of a batch of rays, CSR-style.

    ``splits`` has length n_rays + 1; the hits of ray i are ``t[splits[i]:splits[i+1]]`` (sorted by
    t), on faces ``faces[...]``. ``ray_ids`` repeats i for each of its hits.
    """

    splits: np.ndarray
    ray_ids: np.ndarray
    t: np.ndarray
    faces: np.ndarray

    @property
    def counts(self) -> np.ndarray:
        return np.diff(self.splits)


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit face normals (b − a) × (c − a), float64 (M, 3); zero on degenerate faces.

    From 200,000 faces a compiled pass (:mod:`stelaevis._core._mesh_kernels`, no (M, 3)
    temporaries: 0.8 s -> 0.1 s on 2 M faces), the same numbers as the numpy below.
    """
    from stelaevis._core import meshutil

    if len(F) >= meshutil._COMPILED_FACES:
        from stelaevis._core import _mesh_kernels

        return _mesh_kernels.face_normals(np.ascontiguousarray(V, dtype=np.float64),
                                          np.ascontiguousarray(F, dtype=np.int64))
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


class RayScene:
    """An Open3D ray-casting scene over a triangle mesh (V, F in mm).

    Parameters
    ----------
    V : (N, 3) float array
    F : (M, 3) int array
    threads : int, optional
        Embree threads (0 = automatic).
    chunk : int
        Rays per Embree call.
    center : (3,) float, optional
        The point subtracted before the float32 conversion (default: the vertex centroid).
        A tile of a bigger mesh passes the whole mesh's centroid, so that its triangles and
        rays are the same float32 numbers as in-core (:mod:`stelaevis.tiles`).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, *, threads: int | None = None,
                 chunk: int = DEFAULT_CHUNK, center: np.ndarray | None = None):
        o3d = import_open3d()
        self._o3d = o3d
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        if center is not None:      # tiling hook: the float32 frame of the whole mesh
            self.center = np.asarray(center, dtype=np.float64).reshape(3).copy()
        else:
            self.center = V.mean(axis=0) if len(V) else np.zeros(3)
        self.threads = default_threads() if threads is None else int(threads)
        self.chunk = int(chunk)
        self.V = V
        self.F = F
        self.face_normals = face_normals(V, F)
        self.scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads) \
            if _scene_takes_threads(o3d) else o3d.t.geometry.RaycastingScene()
        vt = o3d.core.Tensor((V - self.center).astype(np.float32))
        ft = o3d.core.Tensor(F.astype(np.uint32))
        self.scene.add_triangles(vt, ft)

    # ------------------------------------------------------------------ helpers
    def _rays(self, origins: np.ndarray, dirs: np.ndarray) -> object:
        r = np.empty((len(origins), 6), dtype=np.float32)
        r[:, :3] = origins - self.center
        r[:, 3:] = dirs
        return self._o3d.core.Tensor(r)

    def _chunks(self, n: int):
        for i in range(0, n, self.chunk):
            yield slice(i, min(i + self.chunk, n))

    # ------------------------------------------------------------------ queries
    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit along each ray: ``(t, face)``; ``t = inf`` and ``face = -1`` on a miss.

        ``t`` is in units of ``|dirs|`` (unit directions give mm).
        """
        n = len(origins)
        t = np.empty(n, dtype=np.float64)
        f = np.empty(n, dtype=np.int64)
        for s in self._chunks(n):
            ans = self.scene.cast_rays(self._rays(origins[s], dirs[s]), nthreads=self.threads)
            t[s] = ans["t_hit"].numpy()
            pid = ans["primitive_ids"].numpy().astype(np.int64)
            pid[pid == self._o3d.t.geometry.RaycastingScene.INVALID_ID] = -1
            f[s] = pid
        return t, f

    def cast_full(self, origins: np.ndarray, dirs: np.ndarray) -> dict[str, np.ndarray]:
        """First hit with barycentrics: ``t``, ``face`` (-1 on miss), ``uv`` (n, 2)."""
        n = len(origins)
        t = np.empty(n, dtype=np.float64)
        f = np.empty(n, dtype=np.int64)
        uv = np.empty((n, 2), dtype=np.float64)
        for s in self._chunks(n):
            ans = self.scene.cast_rays(self._rays(origins[s], dirs[s]), nthreads=self.threads)
            t[s] = ans["t_hit"].numpy()
            pid = ans["primitive_ids"].numpy().astype(np.int64)
            pid[pid == self._o3d.t.geometry.RaycastingScene.INVALID_ID] = -1
            f[s] = pid
            uv[s] = ans["primitive_uvs"].numpy()
        return {"t": t, "face": f, "uv": uv}

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, *, tnear: float = 0.0,
                 tfar: float = np.inf) -> np.ndarray:
        """Whether anything is hit for ``t`` in [tnear, tfar] (bool per ray)."""
        n = len(origins)
        out = np.empty(n, dtype=bool)
        for s in self._chunks(n):
            ans = self.scene.test_occlusions(self._rays(origins[s], dirs[s]), tnear=float(tnear),
                                             tfar=float(tfar), nthreads=self.threads)
            out[s] = ans.numpy().astype(bool)
        return out

    def count(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Number of crossings along each (infinite, forward) ray."""
        n = len(origins)
        out = np.empty(n, dtype=np.int64)
        for s in self._chunks(n):
            ans = self.scene.count_intersections(self._rays(origins[s], dirs[s]),
                                                 nthreads=self.threads)
            out[s] = ans.numpy()
        return out

    def intersections(self, origins: np.ndarray, dirs: np.ndarray, *,
                      tmax: float | None = None) -> Hits:
        """All hits along each forward ray, sorted by t; optionally only those with t <= tmax."""
        n = len(origins)
        ids_parts, t_parts, f_parts = [], [], []
        for s in self._chunks(n):
            ans = self.scene.list_intersections(self._rays(origins[s], dirs[s]),
                                                nthreads=self.threads)
            ids = ans["ray_ids"].numpy().astype(np.int64) + s.start
            t = ans["t_hit"].numpy().astype(np.float64)
            f = ans["primitive_ids"].numpy().astype(np.int64)
            ids_parts.append(ids)
            t_parts.append(t)
            f_parts.append(f)
        ray_ids = np.concatenate(ids_parts) if ids_parts else np.empty(0, np.int64)
        t = np.concatenate(t_parts) if t_parts else np.empty(0)
        faces = np.concatenate(f_parts) if f_parts else np.empty(0, np.int64)
        if tmax is not None:
            keep = t <= tmax
            ray_ids, t, faces = ray_ids[keep], t[keep], faces[keep]
        # sort by (ray, t): Embree's order within a ray is not guaranteed
        order = np.lexsort((t, ray_ids))
        ray_ids, t, faces = ray_ids[order], t[order], faces[order]
        counts = np.bincount(ray_ids, minlength=n)
        splits = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=splits[1:])
        return Hits(splits=splits, ray_ids=ray_ids, t=t, faces=faces)

    def closest(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """Closest surface point, its face and distance, for each query point."""
        n = len(points)
        out_p = np.empty((n, 3))
        out_f = np.empty(n, dtype=np.int64)
        for s in self._chunks(n):
            q = self._o3d.core.Tensor((points[s] - self.center).astype(np.float32))
            ans = self.scene.compute_closest_points(q, nthreads=self.threads)
            out_p[s] = ans["points"].numpy().astype(np.float64) + self.center
            out_f[s] = ans["primitive_ids"].numpy().astype(np.int64)
        d = np.linalg.norm(out_p - points, axis=1)
        return {"points": out_p, "face": out_f, "distance": d}


def _scene_takes_threads(o3d) -> bool:
    try:
        o3d.t.geometry.RaycastingScene(nthreads=0)
        return True
    except TypeError:
        return False


@dataclass
class Crossings(Hits):
    """Surface crossings along rays, with coincident hits merged.

    ``sign`` is +1 where the ray leaves the solid (d·n > 0 for outward normals) and -1 where it
    enters; 0 where the merged group is ambiguous (grazing, or a vertex/edge hit whose faces
    disagree), which callers treat as "orientation unknown here".
    """

    sign: np.ndarray = None  # type: ignore[assignment]


def crossings(scene: RayScene, origins: np.ndarray, dirs: np.ndarray, *,
              tmax: float | None = None, merge_eps: float = 1e-6) -> Crossings:
    """All crossings along each ray with their orientation, merging hits closer than ``merge_eps``.

    Embree reports a ray through a shared vertex or edge once per incident face; such groups are
    merged into one crossing whose sign is that of the summed ``d·n`` of the group. ``merge_eps``
    is in units of t (a fraction of the ray length for segment rays).
    """
    h = scene.intersections(origins, dirs, tmax=tmax)
    if len(h.t) == 0:
        return Crossings(h.splits, h.ray_ids, h.t, h.faces, np.empty(0, dtype=np.int8))
    dn = np.einsum("ij,ij->i", dirs[h.ray_ids], scene.face_normals[h.faces])
    new_group = np.ones(len(h.t), dtype=bool)
    # float32 t carries ~1e-7 relative error, so the tolerance grows with t
    tol = merge_eps + 2e-6 * np.abs(h.t[1:])
    new_group[1:] = (h.ray_ids[1:] != h.ray_ids[:-1]) | (np.diff(h.t) > tol)
    gid = np.cumsum(new_group) - 1
    ng = gid[-1] + 1
    first = np.flatnonzero(new_group)
    dn_sum = np.bincount(gid, weights=dn, minlength=ng)
    dn_abs = np.bincount(gid, weights=np.abs(dn), minlength=ng)
    ray_ids = h.ray_ids[first]
    t = h.t[first]
    faces = h.faces[first]
    sign = np.sign(dn_sum).astype(np.int8)
    # a group whose faces disagree strongly (|sum| much smaller than sum of |.|) is ambiguous
    sign[np.abs(dn_sum) < 0.25 * dn_abs] = 0
    n = len(origins)
    counts = np.bincount(ray_ids, minlength=n)
    splits = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=splits[1:])
    return Crossings(splits, ray_ids, t, faces, sign)
