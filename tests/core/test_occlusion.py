"""Occlusion family against the analytic values of ALGORITHMS.md §D.

Tolerances come from the Monte Carlo error of each estimator at the sample count used:
binomial sigma = sqrt(p (1 - p) / n) for the point-sample AO methods (4 sigma), the spread over
independent seeds for the line-sample VO (4 standard errors), the bisection step
(pi/2)/(j - 1) / 2^(refine + 1) for the horizon methods, and the Fibonacci-lattice counting error
(a few lights of 4096) for GI. A bias budget of 0.002 covers the chord faceting of curved
fixtures (faces lie at most spacing^2 / (8 R) = 0.0016 mm inside the sphere).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as S
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis.occlusion import ambient as O

BIAS = 0.002


def arrays(mesh):
    return meshutil.triangles(mesh)


def nearest(V, p):
    return int(np.argmin(np.linalg.norm(V - np.asarray(p, float), axis=1)))


def binomial_tol(p, n):
    return 4.0 * np.sqrt(p * (1.0 - p) / n) + BIAS


def horizon_tol(elevations=18, refine=8):
    return (0.5 * np.pi / (elevations - 1)) / 2 ** (refine + 1)


@pytest.fixture(scope="module")
def plane():
    return arrays(S.plane(size=40.0, spacing=0.5))


@pytest.fixture(scope="module")
def dimple():
    V, F = arrays(S.dimple(R=5.0, size=24.0, spacing=0.25))
    return V, F, nearest(V, (0, 0, -5.0))


@pytest.fixture(scope="module")
def box():
    V, F = arrays(S.box(size=(40.0, 40.0, 40.0), spacing=1.0))
    return V, F, nearest(V, (0, 20, 20)), nearest(V, (20, 20, 20))


@pytest.fixture(scope="module")
def slot():
    V, F = arrays(S.slot(w=2.0, d=1.0, size=(24.0, 64.0), spacing=0.25))
    return V, F, nearest(V, (0, 0, -1.0))


def interior(V, margin):
    return np.flatnonzero((np.abs(V[:, 0]) < margin) & (np.abs(V[:, 1]) < margin))


# ---------------------------------------------------------------------------------- plane
def test_plane_values(plane):
    V, F = plane
    sel = interior(V, 8.0)[::7]
    r = 5.0
    vo = O.volumetric_obscurance(V, F, r, 16, vertices=sel)
    # every chord is cut in half exactly by the plane: VO = 1 up to round-off
    np.testing.assert_allclose(vo["vo"], 1.0, atol=1e-4)
    np.testing.assert_allclose(vo["vo_fraction"], 0.5, atol=1e-4)
    np.testing.assert_allclose(vo["vo_positive"], 1.0, atol=1e-4)
    np.testing.assert_allclose(vo["vo_negative"], 1.0, atol=1e-4)
    n = 64
    sph = O.sphere_ao(V, F, r, n, vertices=sel)
    assert abs(sph.mean() - 0.5) < 4 * np.sqrt(0.25 / (n * len(sel)))
    assert sph.min() < 0.5 < sph.max()          # the noise is there, and centred on 0.5
    np.testing.assert_array_equal(O.sphere_ao(V, F, r, n, vertices=sel, hemisphere=True), 1.0)
    np.testing.assert_allclose(O.sky_view_factor(V, F, r, vertices=sel), 1.0, atol=1e-12)
    tol = horizon_tol(refine=4)
    for neg in (False, True):
        po = O.openness(V, F, r, vertices=sel, negative=neg)
        np.testing.assert_allclose(po, np.pi / 2, atol=tol)
    np.testing.assert_allclose(O.global_illumination(V, F, vertices=sel), 0.5, atol=1e-12)
    up = O.global_illumination(V, F, vertices=sel, domain="hemisphere", lights=256)
    np.testing.assert_allclose(up, 1.0, atol=1e-12)


# ---------------------------------------------------------------------------------- dimple
@pytest.mark.parametrize("r", [2.5, 5.0])
def test_dimple_point_sample_ao(dimple, r):
    V, F, b = dimple
    R, n = 5.0, 20000
    p = 0.5 - 3 * r / (16 * R)
    assert abs(O.sphere_ao(V, F, r, n, vertices=[b])[0] - p) < binomial_tol(p, n)
    p = 1 - 3 * r / (8 * R)
    got = O.sphere_ao(V, F, r, n, vertices=[b], hemisphere=True)[0]
    assert abs(got - p) < binomial_tol(p, n)


@pytest.mark.parametrize("r", [2.5, 5.0])
def test_dimple_vo(dimple, r):
    V, F, b = dimple
    R = 5.0
    expected = (8 * R - 3 * r) / (8 * R + 3 * r)
    est = np.array([O.volumetric_obscurance(V, F, r, 2000, seed=s, vertices=[b])["vo"][0]
                    for s in range(8)])
    se = est.std(ddof=1) / np.sqrt(len(est))
    assert 0 < se < 0.01
    assert abs(est.mean() - expected) < 4 * se + BIAS


@pytest.mark.parametrize("r", [2.5, 5.0])
def test_dimple_svf(dimple, r):
    V, F, b = dimple
    got = O.sky_view_factor(V, F, r, vertices=[b], refine=8)[0]
    assert abs(got - (1 - r / (2 * 5.0))) < horizon_tol() + BIAS


def test_dimple_openness_and_gi(dimple):
    V, F, b = dimple
    po = O.openness(V, F, 8.0, vertices=[b], refine=8)[0]       # r >= sqrt(2) R
    assert abs(po - np.pi / 4) < horizon_tol() + BIAS
    gi = O.global_illumination(V, F, vertices=[b], lights=4096)[0]
    assert abs(gi - (1 - np.cos(np.pi / 4)) / 2) < 8 / 4096


# ---------------------------------------------------------------------------------- slot
def test_slot_floor(slot):
    V, F, c = slot
    assert abs(O.sky_view_factor(V, F, 10.0, vertices=[c], refine=8)[0] - 0.5345) \
        < horizon_tol() + BIAS
    po = np.degrees(O.openness(V, F, 10.0, vertices=[c], refine=8)[0])
    assert abs(po - 61.12) < np.degrees(horizon_tol() + BIAS)
    n = 4000
    hemi = O.sphere_ao(V, F, 2.0, n, vertices=[c], hemisphere=True)[0]
    assert hemi < 1 - 4 * np.sqrt(0.25 / n)
    vo = O.volumetric_obscurance(V, F, 2.0, 400, vertices=[c])["vo"][0]
    assert vo < 0.9


# ---------------------------------------------------------------------------------- box
def test_convex_box_edge_and_corner(box):
    V, F, e, c = box
    r, n = 5.0, 20000
    sph = O.sphere_ao(V, F, r, n, vertices=[e, c])
    assert abs(sph[0] - 0.75) < binomial_tol(0.75, n)
    assert abs(sph[1] - 0.875) < binomial_tol(0.875, n)
    est = np.array([O.volumetric_obscurance(V, F, r, 2000, seed=s, vertices=[e, c])["vo"]
                    for s in range(6)])
    se = est.std(axis=0, ddof=1) / np.sqrt(len(est))
    np.testing.assert_array_less(np.abs(est.mean(axis=0) - [3.0, 7.0]), 4 * se + 0.01)
    np.testing.assert_array_equal(O.sphere_ao(V, F, r, 500, vertices=[e, c],
                                              hemisphere=True), 1.0)
    # the analytic horizon values assume the frame bisects the edge exactly
    bis = np.zeros_like(V)
    bis[e] = (0, 1, 1)
    bis[c] = (1, 1, 1)
    bis[bis.sum(axis=1) == 0] = (0, 0, 1)
    svf = O.sky_view_factor(V, F, r, vertices=[e, c], normals=bis)
    np.testing.assert_allclose(svf, 1.0, atol=1e-12)
    po = np.degrees(O.openness(V, F, r, vertices=[e], refine=8, normals=bis)[0])
    assert abs(po - 118.88) < np.degrees(horizon_tol()) + 0.1
    # with the best-fit plane the frame tilts by a fraction of a degree: one azimuth may then
    # graze a face, costing at most sin(tilt)/k
    assert O.sky_view_factor(V, F, r, vertices=[e, c]).min() > 1 - 0.005
    po = np.degrees(O.openness(V, F, r, vertices=[e], refine=8)[0])
    assert abs(po - 118.88) < 0.5
    gi = O.global_illumination(V, F, vertices=[e, c], lights=4096)
    np.testing.assert_allclose(gi, [0.75, 0.875], atol=8 / 4096)


# ---------------------------------------------------------------------------------- open meshes
@pytest.fixture(scope="module")
def open_closed():
    top = S.v_groove(w=4.0, d=1.5, length=24.0, size=40.0, spacing=0.5)
    closed = S.slab(top, thickness=20.0)
    holes = S.punch_holes(top, centers=[(8.5, 0.0), (-8.0, 9.0)], radius=1.5)
    return closed, holes


@pytest.mark.slow
def test_open_mesh_matches_closed(open_closed):
    """Missing base + sides and two holes 5-6 mm from the groove: VO within 2 % away from the
    open edges, every other method the same (identical samples by construction)."""
    closed, holes = open_closed
    r = 4.0
    methods = ["vo", "ao_sphere", "svf", "po", "gi"]
    kw = dict(method=methods, radius=r, samples=16, lights=64, elevations=10,
              frame="vertex")
    a = O.ambient_occlusion(closed, **kw)
    b = O.ambient_occlusion(holes, **kw)
    src = holes.point_data[S.SOURCE_INDEX]
    ok = b.point_data[N.OPEN_BORDER] == 0
    assert ok.sum() > 1500
    # the groove is among the compared vertices, and the holes are near it
    Vb = np.asarray(holes.points)
    assert (np.abs(Vb[ok, 0]) < 2).sum() > 100
    assert (a.point_data[N.OPEN_BORDER] == 0).all()       # closed: nothing flagged
    vo_a, vo_b = a.point_data[N.VO][src[ok]], b.point_data[N.VO][ok]
    assert np.max(np.abs(vo_b - vo_a) / vo_a) < 0.02
    for m in ("ao_sphere", "svf", "po", "gi"):
        np.testing.assert_allclose(b.point_data[m][ok], a.point_data[m][src[ok]], atol=1e-9)
    # the carving is more occluded than the flat
    groove = (np.abs(Vb[ok, 0]) < 1) & (np.abs(Vb[ok, 1]) < 9)
    assert groove.sum() > 50
    assert vo_b[groove].mean() < 0.8 < vo_b[np.abs(Vb[ok, 0]) > 10].mean()


def test_open_mesh_bfrp_frames(open_closed):
    """With best-fit-plane frames (default) the planes of vertices near the open edge tilt
    slightly (their support reaches ~r/2 past r), so compare from 1.5 r."""
    closed, holes = open_closed
    r = 4.0
    a = O.ambient_occlusion(closed, method="vo", radius=r, samples=16)
    b = O.ambient_occlusion(holes, method="vo", radius=r, samples=16)
    src = holes.point_data[S.SOURCE_INDEX]
    Vb, Fb = arrays(holes)
    far = meshutil.distance_to_boundary(Vb, Fb) > 1.5 * r
    rel = np.abs(b.point_data[N.VO][far] - a.point_data[N.VO][src[far]]) / \
        a.point_data[N.VO][src[far]]
    assert rel.max() < 0.02


# ---------------------------------------------------------------------------------- function
def test_function_arrays_grey_and_provenance():
    # a rough surface, as scans are (on an exactly flat one the deciles coincide)
    m = S.v_groove(w=4.0, d=1.0, length=30.0, size=40.0, spacing=0.5, noise=0.03)
    out = O.ambient_occlusion(m, method=["vo", "po"], radius=4.0, samples=8)
    assert out is not m and N.VO not in m.point_data
    for k in (N.VO, N.VO_FRACTION, N.PO, N.OPEN_BORDER, N.GREY, N.RGB):
        assert k in out.point_data
    assert out.point_data[N.GREY].dtype == np.uint8
    assert out.point_data[N.RGB].shape == (m.n_points, 3)
    assert out.point_data[N.OPEN_BORDER].dtype == np.uint8
    assert "stelaevis_provenance" in out.field_data.keys()
    P = np.asarray(out.points)
    ok = out.point_data[N.OPEN_BORDER] == 0
    g = out.point_data[N.GREY]
    groove = ok & (np.abs(P[:, 0]) < 0.5) & (np.abs(P[:, 1]) < 10)
    flat = ok & (np.abs(P[:, 0]) > 8)
    assert g[groove].mean() < 20                              # groove bottom dark
    assert g[flat].mean() > g[groove].mean() + 50             # flat lighter
    # reproducible with a fixed seed, different with another
    again = O.ambient_occlusion(m, method="vo", radius=4.0, samples=8)
    np.testing.assert_array_equal(again.point_data[N.VO], out.point_data[N.VO])
    other = O.ambient_occlusion(m, method="vo", radius=4.0, samples=8, seed=1)
    assert not np.array_equal(other.point_data[N.VO], out.point_data[N.VO])


def test_accessor_and_public_api():
    import stelaevis

    m = S.plane(size=20.0, spacing=1.0)
    a = m.stelaevis.ambient_occlusion(method="svf", radius=3.0)
    b = stelaevis.ambient_occlusion(m, method="svf", radius=3.0)
    np.testing.assert_array_equal(a.point_data[N.SVF], b.point_data[N.SVF])
    assert stelaevis.grey_map is O.grey_map


def test_validation_messages():
    m = S.plane(size=20.0, spacing=1.0)
    with pytest.raises(InvalidParameterError, match="unknown occlusion method"):
        O.ambient_occlusion(m, method="ssao")
    with pytest.raises(InvalidParameterError, match="radius"):
        O.ambient_occlusion(m, radius=-1)
    with pytest.raises(InvalidParameterError, match="mean edge length"):
        O.ambient_occlusion(m, radius=0.5)
    with pytest.raises(InvalidParameterError, match="samples"):
        O.ambient_occlusion(m, samples=0)
    with pytest.raises(InvalidParameterError, match="two calls"):
        O.ambient_occlusion(m, method=["vo", "vo_exact"])
    with pytest.raises(InvalidParameterError, match="light_domain"):
        O.ambient_occlusion(m, method="gi", light_domain="dome")
    with pytest.raises(InvalidMeshError, match="triangulate"):
        O.ambient_occlusion(_quads(), radius=3.0)
    inward = S.box(size=(10, 10, 10), spacing=1.0)
    inward = inward.copy()
    inward.faces = np.hstack([np.full((inward.n_cells, 1), 3),
                              np.asarray(inward.regular_faces)[:, ::-1]]).ravel()
    with pytest.raises(InvalidMeshError, match="inwards"):
        O.ambient_occlusion(inward, radius=3.0)


def _quads():
    import pyvista as pv

    return pv.Plane(i_resolution=10, j_resolution=10)


def test_progress_and_cancel():
    from stelaevis._core.errors import Cancelled

    m = S.plane(size=20.0, spacing=0.5)
    seen = []
    O.ambient_occlusion(m, radius=3.0, progress=lambda f, msg: seen.append(f))
    assert seen and seen[-1] == pytest.approx(1.0) and np.all(np.diff(seen) >= -1e-12)
    with pytest.raises(Cancelled):
        O.ambient_occlusion(m, radius=3.0, progress=lambda f, msg: f < 0.3)


# ---------------------------------------------------------------------------------- grey map
def test_grey_map():
    a = np.arange(1001, dtype=float)
    g = O.grey_map(a)
    assert g.dtype == np.uint8
    assert g[:101].max() == 0 and g[900:].min() == 255     # clipped at the deciles
    assert np.all(np.diff(g.astype(int)) >= 0)
    np.testing.assert_array_equal(O.grey_map(a, invert=True), 255 - g)
    # unreliable vertices do not move the limits
    b = a.copy()
    b[:150] = -1e9
    mask = np.ones(len(b), bool)
    mask[:150] = False
    gm = O.grey_map(b, mask=mask)
    assert gm[150:].max() == 255 and gm[0] == 0 and gm[500] < 200
    assert O.grey_map(b)[500] > 250                        # without the mask they would
    assert np.all(O.grey_map(np.full(10, 3.0)) == 128)
    c = np.array([0, 1, 2, 3, np.nan, np.inf] + list(range(10)), float)
    gc = O.grey_map(c)
    assert gc[4] == 128 and gc[5] == 255
    g2 = O.grey_map(a, lower=0.01, upper=0.99)
    assert g2[50] > 0 and g2[950] < 255
    with pytest.raises(InvalidParameterError):
        O.grey_map(a, lower=0.9, upper=0.1)


def test_sampling_is_chunk_and_order_independent():
    V, F = arrays(S.dimple(R=5.0, size=24.0, spacing=0.5))
    sel = np.arange(0, len(V), 13)
    a = O.volumetric_obscurance(V, F, 3.0, 16, vertices=sel)["vo"]
    b = O.volumetric_obscurance(V, F, 3.0, 16, vertices=sel[::-1])["vo"][::-1]
    np.testing.assert_array_equal(a, b)
    old = O.RAY_BUDGET
    try:
        O.RAY_BUDGET = 1000
        c = O.volumetric_obscurance(V, F, 3.0, 16, vertices=sel)["vo"]
    finally:
        O.RAY_BUDGET = old
    np.testing.assert_array_equal(a, c)


def test_exact_vo_branch(dimple):
    """method='vo' without samples is the exact (voxel) VO of stelaevis.occlusion.exact."""
    import pyvista as pv

    import stelaevis.occlusion.exact  # noqa: F401  (part of the product: fail, not skip)

    V, F, b = dimple
    mesh = pv.PolyData(V, np.hstack([np.full((len(F), 1), 3), F]).ravel())
    out = O.ambient_occlusion(mesh, method="vo", radius=2.5)
    assert out.point_data[N.VO][b] == pytest.approx((40 - 7.5) / (40 + 7.5), rel=0.03)
    np.testing.assert_allclose(out.point_data[N.VO_FRACTION],
                               out.point_data[N.VO] / (1 + out.point_data[N.VO]), rtol=1e-6)


def test_georeferenced_coordinates(plane):
    """UTM-like offsets (5e6 mm) must not cost precision: the scene is centred (§0.1)."""
    V, F = plane
    V = V + np.array([5.0e6, 4.0e6, 1.0e3])
    sel = interior(V - [5.0e6, 4.0e6, 1.0e3], 8.0)[::23]
    np.testing.assert_allclose(O.volumetric_obscurance(V, F, 5.0, 16, vertices=sel)["vo"], 1.0,
                               atol=1e-4)
    np.testing.assert_array_equal(O.sphere_ao(V, F, 5.0, 64, vertices=sel, hemisphere=True), 1)
    np.testing.assert_allclose(O.sky_view_factor(V, F, 5.0, vertices=sel), 1.0, atol=1e-12)
    np.testing.assert_allclose(O.global_illumination(V, F, vertices=sel, lights=256), 0.5,
                               atol=1e-12)


def test_ray_scene_and_planes_are_reused_for_one_mesh_only():
    """Several methods on one mesh share one ray scene (and its certificate cones) and one set
    of best-fit planes; the results equal those of a fresh scene; another mesh replaces both
    caches (one mesh's worth of memory at most) and clear_cache() empties them."""
    from stelaevis._core import context as C

    mesh = S.punch_holes(S.dimple(R=4.0, size=30.0, spacing=0.5), [(9.0, 9.0, 0.0)], 2.0)
    O.clear_cache()
    a = O.ambient_occlusion(mesh, method="vo", radius=3.0, samples=8)
    (ctx,) = C.shared_contexts()
    assert ctx.builds["ray_scene"] == 1 and ctx.builds["frames"] == 1
    tr = ctx.get("tracer", radius=3.0)
    b = O.ambient_occlusion(mesh.copy(deep=True), method=["vo", "svf"], radius=3.0, samples=8)
    assert C.shared_contexts() == [ctx] and ctx.get("tracer", radius=3.0) is tr  # same scene
    assert ctx.builds["ray_scene"] == 1 and ctx.builds["frames"] == 1
    np.testing.assert_array_equal(a.point_data[N.VO], b.point_data[N.VO])
    np.testing.assert_array_equal(a.point_data[N.OPEN_BORDER], b.point_data[N.OPEN_BORDER])
    V, F = meshutil.triangles(mesh)
    near = meshutil.distance_to_boundary(V, F) < 3.0        # the flags of a fresh computation
    np.testing.assert_array_equal(b.point_data[N.OPEN_BORDER], near.astype(np.uint8))
    fresh = C.MeshContext(V, F)                              # a fresh scene and fresh planes
    svf = O.sky_view_factor(V, F, 3.0, normals=O.best_fit_frames(V, F, 3.0, context=fresh)[0],
                            context=fresh)
    np.testing.assert_array_equal(b.point_data[N.SVF], svf)
    assert fresh.get("tracer", radius=3.0) is not tr
    other = S.plane(size=20.0, spacing=0.5)
    O.ambient_occlusion(other, method="vo", radius=3.0, samples=8)
    (octx,) = C.shared_contexts()                   # one mesh's worth of shared caches
    assert octx is not ctx and octx.get("tracer", radius=3.0) is not tr
    assert ctx.keys() == []                         # the first mesh's context was emptied
    assert octx.get("frames", radius=3.0) is not None
    O.clear_cache()
    assert not C.shared_contexts() and octx.keys() == []


def test_vo_cancel_between_chunks_stops_the_worker(monkeypatch):
    """VO generates the next chunk on a worker thread: a cancel between chunks raises
    Cancelled, leaves no thread behind, and results before/after a cancel are unaffected."""
    import threading

    from stelaevis._core.errors import Cancelled

    monkeypatch.setattr(O, "RAY_BUDGET", 1024)        # 64 vertices per chunk: many chunks
    V, F = meshutil.triangles(S.plane(size=20.0, spacing=0.5))
    n = O.best_fit_frames(V, F, 3.0)[0]
    ref = O.volumetric_obscurance(V, F, 3.0, 16, normals=n)
    before = threading.active_count()
    calls = []

    def stop_halfway(fraction, message=""):
        calls.append(fraction)
        return fraction < 0.5

    with pytest.raises(Cancelled):
        O.volumetric_obscurance(V, F, 3.0, 16, normals=n, progress=stop_halfway)
    assert 0.45 < calls[-1] < 0.6 and len(calls) > 5
    assert threading.active_count() == before
    again = O.volumetric_obscurance(V, F, 3.0, 16, normals=n)
    np.testing.assert_array_equal(again["vo"], ref["vo"])
    inner = meshutil.distance_to_boundary(V, F) > 3.0     # farther than r from the open edge
    np.testing.assert_allclose(ref["vo"][inner], 1.0, atol=1e-5)      # a plane: VO = 1


@pytest.mark.parametrize("normal", [None, "bfrp", "vertex"])
def test_dispatch_table_calls_each_kernel_on_its_frame(normal):
    """ambient_occlusion's table sends each method to its kernel with the documented frame
    (best-fit planes or vertex normals, as ``normal`` says) and parameters: the arrays equal
    the kernels called directly."""
    from stelaevis._core.context import MeshContext

    mesh = S.punch_holes(S.dimple(R=4.0, size=16.0, spacing=0.5), [(4.0, 4.0, 0.0)], 1.5)
    V, F = meshutil.triangles(mesh)
    r, kw = 3.0, dict(samples=6, azimuths=4, elevations=5, lights=16, seed=2)
    out = O.ambient_occlusion(mesh, method=list(O.METHODS), radius=r, frame=normal,
                              light_domain="hemisphere", context=MeshContext(mesh), **kw)
    ctx = MeshContext(mesh)
    planes, vn = ctx.frames(r)[0], ctx.vertex_normals
    frame = {m: planes if (normal or default) == "bfrp" else vn for m, default in
             [("ao_hemisphere", "vertex"), ("svf", "bfrp"), ("po", "bfrp"), ("no", "bfrp"),
              ("vo", "bfrp")]}
    hor = dict(azimuths=4, elevations=5, context=ctx)
    expect = {
        N.AO_SPHERE: O.sphere_ao(V, F, r, 6, seed=2, normals=vn, context=ctx),
        N.AO_HEMISPHERE: O.sphere_ao(V, F, r, 6, seed=2, hemisphere=True, context=ctx,
                                     normals=frame["ao_hemisphere"], _tag="ao_hemisphere"),
        N.AO_HEMISPHERE_BFRP: O.sphere_ao(V, F, r, 6, seed=2, hemisphere=True, normals=planes,
                                          _tag="ao_hemisphere_bfrp", context=ctx),
        N.SVF: O.sky_view_factor(V, F, r, normals=frame["svf"], **hor),
        N.PO: O.openness(V, F, r, normals=frame["po"], **hor),
        N.NO: O.openness(V, F, r, negative=True, normals=frame["no"], **hor),
        N.GI: O.global_illumination(V, F, lights=16, domain="hemisphere", normals=vn, radius=r,
                                    tracer=O.shared_tracer(V, F, r, context=ctx), context=ctx),
    }
    vo = O.volumetric_obscurance(V, F, r, 6, seed=2, normals=frame["vo"], context=ctx)
    expect.update({N.VO: vo["vo"], N.VO_FRACTION: vo["vo_fraction"],
                   N.VO_POSITIVE: vo["vo_positive"], N.VO_NEGATIVE: vo["vo_negative"]})
    for name, want in expect.items():
        np.testing.assert_array_equal(out.point_data[name], want, err_msg=name)
    assert list(out.point_data.keys())[-len(expect) - 3:-3] == [
        N.AO_SPHERE, N.AO_HEMISPHERE, N.AO_HEMISPHERE_BFRP, N.SVF, N.PO, N.NO, N.VO,
        N.VO_FRACTION, N.VO_POSITIVE, N.VO_NEGATIVE, N.GI]
