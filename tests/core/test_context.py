"""The mesh context: one hash, one mean edge, per-radius caches, one ray scene, thread safety."""

from __future__ import annotations

import gc
import hashlib
import threading
import weakref

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic as S
from stelaevis._core import context as C
from stelaevis._core import meshutil, provenance
from stelaevis._core.errors import InvalidParameterError


def grid(n: int, h: float, hole: tuple[int, int] | None = None):
    """An n × n grid of h-squares in z = 0, each split by the same diagonal; ``hole=(i0, k)``
    removes the k × k squares from (i0, i0)."""
    x, y = np.meshgrid(np.arange(n + 1) * h, np.arange(n + 1) * h)
    V = np.c_[x.ravel(), y.ravel(), np.zeros((n + 1) ** 2)]
    F = []
    for j in range(n):
        for i in range(n):
            if hole and hole[0] <= i < hole[0] + hole[1] and hole[0] <= j < hole[0] + hole[1]:
                continue
            a = j * (n + 1) + i
            F += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return V, np.array(F)


def grid_mean_edge(n: int, h: float, k: int = 0) -> float:
    """ℓ̄ of :func:`grid`: n(n+1) horizontal and as many vertical h-edges, n² diagonals h√2;
    a k × k hole away from the border removes k(k−1) of each axis kind and k² diagonals."""
    legs = 2 * (n * (n + 1) - k * (k - 1))
    diagonals = n * n - k * k
    return h * (legs + np.sqrt(2.0) * diagonals) / (legs + diagonals)


@pytest.fixture(autouse=True)
def _no_shared_contexts():
    C.clear_shared()
    yield
    C.clear_shared()


# ------------------------------------------------------------------------------ hash
def test_geometry_hash_is_stable_and_follows_the_geometry():
    mesh = S.dimple(R=4.0, size=10.0, spacing=0.5)
    V, F = meshutil.triangles(mesh)
    h = C.MeshContext(mesh).geometry_hash
    assert h == C.MeshContext(mesh.copy(deep=True)).geometry_hash == C.geometry_hash(V, F)
    assert h == C.geometry_hash(mesh.points, mesh.faces) == provenance.geometry_hash(mesh)
    # the bytes hashed: float64 points, then the int64 VTK cell array [3, a, b, c, ...]
    cells = np.c_[np.full(len(F), 3), F].astype(np.int64)
    assert h == hashlib.sha256(V.tobytes() + cells.tobytes()).hexdigest()
    moved = V.copy()
    moved[7, 2] += 1e-9
    assert C.geometry_hash(moved, F) != h
    assert C.geometry_hash(V, F[:, ::-1]) != h                  # faces flipped
    assert C.geometry_hash(V, F.astype(np.int32)) == h          # ids, not their dtype
    blocks = np.tile(F, (C._HASH_ROWS // len(F) + 2, 1))        # more than one block
    assert C.geometry_hash(V, blocks) == C.geometry_hash(
        V, np.c_[np.full(len(blocks), 3), blocks].ravel())


def test_a_context_does_not_follow_edits_of_its_mesh():
    mesh = S.plane(size=6.0, spacing=1.0)
    ctx = C.MeshContext(mesh)
    h = ctx.geometry_hash
    mesh.points[0] += 1.0                     # in place, in the VTK array
    assert ctx.geometry_hash == h and not np.shares_memory(ctx.points, mesh.points)
    assert C.context_of(mesh) is not ctx


# ------------------------------------------------------------------------------ mean edge
@pytest.mark.parametrize("n,k", [(5, 0), (12, 0), (12, 3)])
def test_mean_edge_of_open_and_holed_grids(n, k):
    V, F = grid(n, 0.7, hole=(4, k) if k else None)
    ell = grid_mean_edge(n, 0.7, k)
    ctx = C.MeshContext(V, F)
    assert ctx.mean_edge_length == pytest.approx(ell, rel=1e-12)
    assert meshutil.mean_edge_length(V, F) == ctx.mean_edge_length
    assert not ctx.is_closed
    assert len(ctx.boundary_edges) == 4 * n + 4 * k


def test_mean_edge_of_a_closed_mesh():
    # regular octahedron with vertices at distance a on the axes: all 12 edges a√2
    a = 2.5
    V = a * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    ctx = C.MeshContext(V, F)
    assert ctx.is_closed and ctx.signed_volume > 0
    assert ctx.mean_edge_length == pytest.approx(a * np.sqrt(2), rel=1e-14)
    assert len(ctx.edges) == 12 and len(ctx.boundary_edges) == 0
    assert "edge_facts" in ctx.keys() and "unique_edges" not in ctx.keys()   # not kept


def test_one_mean_edge_everywhere():
    from stelaevis.dor.curvatures import mean_edge_length as dor_mean_edge
    from stelaevis.occlusion import ambient as O

    V, F = meshutil.triangles(S.punch_holes(S.dimple(R=4.0, size=20.0, spacing=0.5),
                                            [(5.0, 5.0, 0.0)], 2.0))
    ctx = C.MeshContext(V, F)
    assert dor_mean_edge(V, F) == meshutil.mean_edge_length(V, F) == ctx.mean_edge_length
    assert O._ell(ctx) == ctx.mean_edge_length


# ------------------------------------------------------------------------------ per radius
def test_ray_scene_is_built_once_when_only_the_radius_changes(monkeypatch):
    from stelaevis._core import names as N
    from stelaevis._core import rays
    from stelaevis.occlusion import ambient as O

    built = []
    init = rays.RayScene.__init__

    def counting(self, *a, **kw):
        built.append(1)
        init(self, *a, **kw)

    monkeypatch.setattr(rays.RayScene, "__init__", counting)
    mesh = S.punch_holes(S.dimple(R=4.0, size=20.0, spacing=0.5), [(6.0, 6.0, 0.0)], 2.0)
    ctx = C.MeshContext(mesh)
    a3 = O.ambient_occlusion(mesh, method="vo", radius=3.0, samples=8, context=ctx)
    a4 = O.ambient_occlusion(mesh, method=["vo", "svf"], radius=4.0, samples=8, context=ctx)
    assert len(built) == 1 and ctx.builds["ray_scene"] == 1
    assert ctx.builds["tracer_base"] == 1 and ctx.builds["tracer"] == 2   # a view per radius
    assert ctx.builds["frames"] == 2 and ctx.builds["open_border"] == 2
    assert ctx.get("tracer", radius=3.0).rs is ctx.get("tracer", radius=4.0).rs
    assert ctx.get("tracer", radius=4.0).winding_radius == 8.0
    # the same values as on fresh contexts, one per radius
    for r, got in ((3.0, a3), (4.0, a4)):
        ref = O.ambient_occlusion(mesh, method="vo", radius=r, samples=8,
                                  context=C.MeshContext(mesh))
        np.testing.assert_array_equal(got.point_data[N.VO], ref.point_data[N.VO])
        np.testing.assert_array_equal(got.point_data[N.OPEN_BORDER],
                                      ref.point_data[N.OPEN_BORDER])
    assert len(built) == 3


def test_frames_are_cached_per_radius_for_the_last_radii():
    ctx = C.MeshContext(S.dimple(R=4.0, size=16.0, spacing=0.5))
    f3 = ctx.frames(3.0)
    assert ctx.frames(3.0) is f3 and ctx.frames(3) is f3
    f4 = ctx.frames(4.0)
    assert f4 is not f3 and not np.array_equal(f4[0], f3[0])
    assert ctx.builds["frames"] == 2 and ctx.radii == [3.0, 4.0]
    ctx.frames(3.0)                              # used again: now the most recent
    ctx.frames(5.0)                              # RADII_KEPT = 2: radius 4 goes
    assert ctx.radii == [3.0, 5.0] and ctx.get("frames", radius=4.0) is None
    assert ctx.frames(3.0) is f3 and ctx.builds["frames"] == 3


def test_a_failed_build_stores_nothing():
    from stelaevis._core.errors import Cancelled

    ctx = C.MeshContext(S.plane(size=10.0, spacing=0.5))
    with pytest.raises(Cancelled):
        ctx.frames(2.0, progress=lambda f, m="": False)
    assert ctx.get("frames", radius=2.0) is None
    assert len(ctx.frames(2.0)[0]) == ctx.n_points


# ------------------------------------------------------------------------------ threads
def test_two_threads_build_a_property_once():
    ctx = C.MeshContext(S.dimple(R=4.0, size=16.0, spacing=0.5))
    calls = []
    gate = threading.Barrier(2)

    def slow():
        calls.append(1)
        threading.Event().wait(0.2)
        return object()

    got = []

    def ask():
        gate.wait()
        got.append((ctx.cached("slow", slow), ctx.frames(3.0)))

    threads = [threading.Thread(target=ask) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(calls) == 1 and got[0][0] is got[1][0]
    assert got[0][1] is got[1][1] and ctx.builds["frames"] == 1


def test_different_keys_build_in_parallel():
    ctx = C.MeshContext(S.plane(size=4.0, spacing=1.0))
    b_started = threading.Event()

    def build_a():                 # needs b to have started: deadlocks if keys are serialised
        assert b_started.wait(10)
        return "a"

    def build_b():
        b_started.set()
        return "b"

    t = threading.Thread(target=lambda: ctx.cached("a", build_a))
    t.start()
    assert ctx.cached("b", build_b) == "b"
    t.join(10)
    assert ctx.get("a") == "a"


# ------------------------------------------------------------------------------ registry
def test_context_of_finds_held_and_shared_contexts_and_never_mixes_meshes():
    a = S.dimple(R=4.0, size=12.0, spacing=0.5)
    b = S.plane(size=12.0, spacing=0.5)
    ca = C.context_of(a)
    assert C.context_of(a.copy(deep=True)) is ca and C.shared_contexts() == [ca]
    cb = C.context_of(b)
    assert cb is not ca and C.shared_contexts() == [cb]     # SHARED_CONTEXTS = 1
    assert ca.keys() == []                                  # emptied when pushed out
    held = C.MeshContext(a)                                 # a caller's context is found
    assert C.context_of(a) is held and C.context_of(*meshutil.triangles(a)) is held
    assert C.context_of(b) is cb
    with pytest.raises(InvalidParameterError, match="context= was built on a mesh"):
        C.context_of(b, context=held)
    with pytest.raises(InvalidParameterError, match="MeshContext"):
        C.context_of(b, context="ctx")
    assert C.context_of(a, context=held) is held


def test_results_on_two_meshes_do_not_mix():
    from stelaevis._core import names as N
    from stelaevis.occlusion import ambient as O

    a = S.dimple(R=4.0, size=16.0, spacing=0.5)
    b = S.punch_holes(S.dimple(R=3.0, size=16.0, spacing=0.5), [(4.0, 4.0, 0.0)], 1.5)
    kw = dict(method=["vo", "ao_sphere"], radius=3.0, samples=8)
    ref = {k: O.ambient_occlusion(m, context=C.MeshContext(m), **kw) for k, m in
           (("a", a), ("b", b))}
    for k, m in (("a", a), ("b", b), ("a", a), ("b", b)):
        out = O.ambient_occlusion(m, **kw)
        for name in (N.VO, N.AO_SPHERE, N.OPEN_BORDER):
            np.testing.assert_array_equal(out.point_data[name], ref[k].point_data[name])


def test_clear_cache_empties_the_shared_contexts():
    from stelaevis import measure
    from stelaevis.occlusion import ambient as O

    mesh = S.dimple(R=4.0, size=12.0, spacing=0.5)
    O.ambient_occlusion(mesh, method="vo", radius=3.0, samples=4)
    (ctx,) = C.shared_contexts()
    assert {"ray_scene", "tracer_base", "geometry_hash"} <= set(ctx.keys())
    scene = weakref.ref(ctx.ray_scene)
    held = C.MeshContext(mesh)
    assert held.ray_scene is not None
    O.clear_cache()
    assert C.shared_contexts() == [] and ctx.keys() == []
    gc.collect()
    assert scene() is None                        # the Embree scene is gone
    assert "ray_scene" in held.keys()             # a caller's context is left alone
    C.context_of(mesh)
    measure.clear_cache()                         # the same for stelaevis.measure
    assert C.shared_contexts() == []


def test_memory_goes_with_the_context():
    from stelaevis.occlusion import ambient as O

    mesh = S.dimple(R=4.0, size=12.0, spacing=0.5)
    ctx = C.MeshContext(mesh)
    O.ambient_occlusion(mesh, method=["vo", "svf"], radius=3.0, samples=4, azimuths=4,
                        elevations=4, context=ctx)
    refs = [weakref.ref(x) for x in (ctx, ctx.ray_scene, ctx.get("tracer", radius=3.0))]
    frames = ctx.frames(3.0)[0]
    frames_ref = weakref.finalize(frames.base if frames.base is not None else frames,
                                  lambda: None)
    del ctx, frames
    gc.collect()
    assert all(r() is None for r in refs) and not frames_ref.alive


def test_arrays_are_checked_once():
    from stelaevis._core.errors import InvalidMeshError

    V, F = grid(3, 1.0)
    with pytest.raises(InvalidMeshError, match="outside"):
        C.MeshContext(V, F + len(V))
    with pytest.raises(InvalidMeshError, match=r"\(M, 3\)"):
        C.MeshContext(V, F[:, :2])
    with pytest.raises(InvalidMeshError, match="no faces"):
        C.MeshContext(pv.PolyData(V))
    ctx = C.MeshContext(V, F.astype(np.int32))
    assert ctx.faces.dtype == np.int64 and ctx.points.flags.c_contiguous
