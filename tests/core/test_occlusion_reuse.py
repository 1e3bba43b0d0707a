"""What a mesh builds once for every occlusion method and radius (issue 15, deliverable 3).

The Embree scene, the base tracer and the VO certificate's cells and cones belong to the mesh:
a second call with another method or only another r reuses them (asserted on the context's and
the tracer's build counters, never by timing), and reusing them changes no value.
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as S
from stelaevis._core import context as C
from stelaevis._core import meshutil
from stelaevis.occlusion import ambient as O
from stelaevis.occlusion._inside import Tracer


@pytest.fixture(autouse=True)
def _no_shared_contexts():
    C.clear_shared()
    yield
    C.clear_shared()


@pytest.fixture(scope="module")
def block():
    """A closed carved block, 50 × 40 mm front at 1 mm, 20 mm thick."""
    return S.carved_block((50.0, 40.0), 1.0, 20.0, groove_width=3.0, seed=2)


def test_a_new_radius_builds_no_scene_and_no_cones(block):
    ctx = C.MeshContext(block)
    out10 = O.ambient_occlusion(block, method="vo", radius=5.0, samples=8, context=ctx)
    tr10 = O._context_tracer(ctx, 5.0)
    assert tr10.cone_builds == 1
    out8 = O.ambient_occlusion(block, method="vo", radius=4.0, samples=8, context=ctx)
    tr8 = O._context_tracer(ctx, 4.0)
    assert tr8 is not tr10 and tr8.winding_radius == 8.0
    # one Embree scene, one base tracer, one set of certificate cells for both radii
    assert ctx.builds["ray_scene"] == 1
    assert ctx.builds["tracer_base"] == 1
    assert tr8.cone_builds == 1 and tr8.cone_cells(4.0) is tr10.cone_cells(5.0)
    assert tr8.n_certified > 0          # the shared cells still certify at the new r
    # the exact VO and the other methods use the same scene
    O.ambient_occlusion(block, method=["vo", "svf"], radius=4.0, context=ctx)
    assert ctx.builds["ray_scene"] == 1 and tr8.cone_builds == 1
    # reuse changes nothing: a fresh context gives the same values, bit for bit
    for r, out in ((5.0, out10), (4.0, out8)):
        C.clear_shared()
        fresh = O.ambient_occlusion(block, method="vo", radius=r, samples=8,
                                    context=C.MeshContext(block))
        np.testing.assert_array_equal(out.point_data["vo"], fresh.point_data["vo"])


def test_cells_serve_radii_within_a_factor_two():
    """Cells of size s serve r from s/2 to 2s; a radius farther off builds its own cells
    (once), and the certificate stays sound there: every face meeting a certified ball faces
    the disc normal's side."""
    V, F = meshutil.triangles(S.dimple(R=3.0, size=24.0, spacing=0.5))
    tr = Tracer(V, F, winding_radius=4.0)
    m = meshutil.vertex_normals(V, F)
    first = tr.single_crossing_balls(m, 2.0)
    assert tr.cone_builds == 1
    for r in (1.1, 3.9, 2.0):
        tr.with_radius(2 * r).single_crossing_balls(m, r)
    assert tr.cone_builds == 1
    small = tr.single_crossing_balls(m, 0.6)
    assert tr.cone_builds == 2
    np.testing.assert_array_equal(tr.single_crossing_balls(m, 2.0), first)
    fn = meshutil.face_normals(V, F)
    for r, cert in ((2.0, first), (0.6, small)):
        assert 0.3 < cert.mean() < 1.0
        pick = np.flatnonzero(cert)[::37]
        for i, faces in zip(pick, _faces_meeting_balls(V, F, V[pick], r), strict=True):
            assert len(faces) and (fn[faces] @ m[i]).min() > 0, (r, i)


def _faces_meeting_balls(V, F, P, r, per_edge=6):
    """For each point P, the faces with a sample point (a barycentric grid, vertices included)
    within r: a subset of the faces meeting the ball (a weaker check, never a wrong one)."""
    from scipy.spatial import cKDTree

    ij = [(i, j) for i in range(per_edge + 1) for j in range(per_edge + 1 - i)]
    w = np.array([(i, j, per_edge - i - j) for i, j in ij], float) / per_edge
    pts = np.einsum("sk,fkj->fsj", w, V[F]).reshape(-1, 3)
    owner = np.repeat(np.arange(len(F)), len(w))
    return [np.unique(owner[h]) for h in cKDTree(pts).query_ball_point(P, r)]


def test_one_border_search_gives_the_zone_and_the_open_border_flags(monkeypatch):
    """On an open scan with holes, a sampled VO searches the open edges once (to 3r): the
    vertices within 3r (the zone of the continued surface) and the open-border flags of r
    both come from it, and the flags equal those of their own search bounded at r."""
    closed = S.carved_block((50.0, 40.0), 1.0, 20.0, groove_width=3.0, seed=2)
    op = S.open_scan(closed, holes=[(20.0, 15.0)], hole_radius=[5.0], cut=8.0)
    V, F = meshutil.triangles(op)
    calls = []
    search = meshutil.distance_to_boundary

    def counted(*args, **kwargs):
        calls.append(kwargs.get("max_distance"))
        return search(*args, **kwargs)

    monkeypatch.setattr(meshutil, "distance_to_boundary", counted)
    ctx = C.MeshContext(op)
    r = 4.0
    out = O.ambient_occlusion(op, method="vo", radius=r, samples=8, context=ctx)
    assert calls == [3 * r]
    assert ctx.builds["open_border"] == 1 and ctx.builds["beyond_zone"] == 1
    monkeypatch.setattr(meshutil, "distance_to_boundary", search)
    d = search(V, F)
    flags = np.asarray(out.point_data["open_border"])
    np.testing.assert_array_equal(flags, (d < r).astype(np.uint8))
    np.testing.assert_array_equal(flags, C.MeshContext(op).open_border(r))
    np.testing.assert_array_equal(O._beyond_zone(ctx, r), d < 3 * r)
    assert 0 < flags.mean() < (d < 3 * r).mean() < 1


def test_a_first_call_imports_open3d_on_the_callers_thread_only():
    """A first call's worker thread builds the scene but imports no Open3D: Open3D's import
    (dash, pydantic) beside the caller's numba import failed about one first call in three
    with an ImportError once PySide6 was loaded (shiboken's import hook). A fresh process
    records which thread imports open3d, and the sampled and the exact VO each run once."""
    import subprocess
    import sys

    code = """if True:
        import builtins, sys, threading
        seen = []
        _import = builtins.__import__
        def spy(name, *args, **kwargs):
            if name.split(".")[0] == "open3d" and "open3d" not in sys.modules:
                seen.append(threading.current_thread() is threading.main_thread())
            return _import(name, *args, **kwargs)
        builtins.__import__ = spy
        import PySide6.QtCore
        from stelaevis import synthetic
        from stelaevis.occlusion import ambient
        block = synthetic.carved_block((30.0, 20.0), 1.0, 10.0, groove_width=3.0, seed=2)
        out = ambient.ambient_occlusion(block, method="vo", radius=4.0, samples=8)
        assert out.point_data["vo"].size == block.n_points
        print("SEEN", seen)
    """
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    line = [x for x in p.stdout.splitlines() if x.startswith("SEEN")][-1]
    assert line == "SEEN [True]", line


def _open_block():
    block = S.carved_block((40.0, 30.0), 0.5, 10.0, groove_width=2.0, seed=1)
    return S.open_scan(block, holes=np.array([[5.0, 4.0], [-8.0, -6.0]]),
                       hole_radius=np.array([3.0, 4.0]), cut=5.0)


@pytest.mark.parametrize("which", ["closed", "open"])
def test_a_gated_first_call_equals_the_one_thread_order(which, block, monkeypatch):
    """A first call fits the planes on the caller's thread inside one compiled call while the
    worker builds the BVH once that call is entered (the gate). Its VO equals that of a call
    whose one-offs were all built beforehand on one thread, one after the other, and of a
    call whose planes were kept already (no gate): the order of the one-offs changes no
    value."""
    import threading

    mesh = block if which == "closed" else _open_block()
    r = 3.0
    ctx = C.MeshContext(mesh)
    order = []
    frames, prime_scene = C.MeshContext.frames, O._prime_scene

    def spied_frames(self, radius, **kw):
        hook = kw.get("on_kernel")
        if hook is not None:
            def opened():
                order.append(("gate", threading.current_thread() is threading.main_thread()))
                hook()
            kw["on_kernel"] = opened
        return frames(self, radius, **kw)

    def spied_scene(c):
        order.append(("bvh", threading.current_thread() is threading.main_thread()))
        prime_scene(c)

    monkeypatch.setattr(C.MeshContext, "frames", spied_frames)
    monkeypatch.setattr(O, "_prime_scene", spied_scene)
    first = O.ambient_occlusion(mesh, method="vo", radius=r, samples=8, context=ctx)
    monkeypatch.undo()
    # the caller opened the gate (before its compiled call), then the worker built the BVH
    assert order[0] == ("gate", True) and ("bvh", False) in order, order
    assert ctx.builds["ray_scene"] == 1
    serial = C.MeshContext(mesh)
    serial.frames(r)
    O._prime(serial, r, ["vo"])             # no gate: the one-offs on this thread, in order
    one = O.ambient_occlusion(mesh, method="vo", radius=r, samples=8, context=serial)
    kept = C.MeshContext(mesh)
    kept.frames(r)                           # planes kept: the worker is not gated
    two = O.ambient_occlusion(mesh, method="vo", radius=r, samples=8, context=kept)
    for other in (one, two):
        np.testing.assert_array_equal(first.point_data["vo"], other.point_data["vo"])
        np.testing.assert_array_equal(first.point_data["open_border"],
                                      other.point_data["open_border"])


def test_an_error_in_the_first_calls_worker_reaches_the_caller(monkeypatch, block):
    """The worker's error (here in the BVH build) is raised by the call, after the caller's
    planes; no thread is left behind, and the next call builds the scene and succeeds."""
    import threading

    def broken(ctx):
        raise RuntimeError("BVH build failed")

    before = threading.active_count()
    ctx = C.MeshContext(block)
    monkeypatch.setattr(O, "_prime_scene", broken)
    with pytest.raises(RuntimeError, match="BVH build failed"):
        O.ambient_occlusion(block, method="vo", radius=3.0, samples=8, context=ctx)
    assert threading.active_count() == before
    monkeypatch.undo()
    out = O.ambient_occlusion(block, method="vo", radius=3.0, samples=8, context=ctx)
    assert np.isfinite(out.point_data["vo"]).all()


def test_a_cancel_or_an_error_on_the_caller_opens_the_gate(monkeypatch, block):
    """A cancel during the planes, or a bad radius found before them, raises at once: the
    caller opens the gate on its way out, so the worker never waits for it (the gate's
    timeout is set far above the time allowed here)."""
    import threading
    import time

    from stelaevis._core.errors import Cancelled, InvalidParameterError

    monkeypatch.setattr(O, "GATE_TIMEOUT", 600.0)
    before = threading.active_count()
    t = time.perf_counter()
    with pytest.raises(Cancelled):
        O.ambient_occlusion(block, method="vo", radius=3.0, samples=8,
                            context=C.MeshContext(block),
                            progress=lambda f, m="": "planes" not in m)
    with pytest.raises(InvalidParameterError, match="mean edge"):
        O.ambient_occlusion(block, method="vo", radius=0.5, samples=8,
                            context=C.MeshContext(block))
    assert time.perf_counter() - t < 60.0
    assert threading.active_count() == before


def test_open3d_is_imported_without_its_visualisation_package():
    """A first call imports Open3D without plotly and dash (open3d.visualization is loaded
    at its first use), and open3d.visualization still works when it is used."""
    import subprocess
    import sys

    code = """if True:
        import sys
        from stelaevis import synthetic
        from stelaevis.occlusion import ambient
        block = synthetic.carved_block((30.0, 20.0), 1.0, 10.0, groove_width=3.0, seed=2)
        ambient.ambient_occlusion(block, method="vo", radius=4.0, samples=8)
        print("BEFORE", "dash" in sys.modules, "plotly" in sys.modules)
        import open3d
        f = open3d.visualization.draw_geometries
        from open3d.visualization import draw_plotly
        print("AFTER", "dash" in sys.modules, callable(f), callable(draw_plotly))
    """
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = [x for x in p.stdout.splitlines() if x.startswith(("BEFORE", "AFTER"))]
    assert lines == ["BEFORE False False", "AFTER True True True"], p.stdout[-2000:]
