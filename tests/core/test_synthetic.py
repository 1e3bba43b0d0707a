"""Analytic fixtures: exact geometry, outward orientation, manifoldness, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as syn
from stelaevis._core import meshutil as mu
from stelaevis._core import names
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError


def _topology(mesh):
    V, F = mu.triangles(mesh)
    _, counts = mu.unique_edges(F)
    return V, F, int((counts == 1).sum()), int((counts > 2).sum())


def _check_clean(V, F):
    assert len(np.unique(F)) == len(V), "unreferenced vertices"
    assert len(np.unique(V, axis=0)) == len(V), "duplicate vertices"
    assert mu.face_areas(V, F).min() > 1e-6, "degenerate faces"


def _check_consistent(F):
    # every interior edge is used once in each direction: consistent orientation
    he = mu.edges(F)
    key = he[:, 0] * (F.max() + 1) + he[:, 1]
    assert len(np.unique(key)) == len(key), "a directed edge appears twice: orientation flips"


def _check_closed(mesh):
    V, F, nb, nn = _topology(mesh)
    assert nb == 0 and nn == 0
    _check_clean(V, F)
    _check_consistent(F)
    return V, F


def test_plane_grid_normals_and_diagonals():
    m = syn.plane(size=10, spacing=0.5)
    V, F, nb, nn = _topology(m)
    assert len(V) == 21 * 21 and len(F) == 2 * 20 * 20
    assert np.all(V[:, 2] == 0)
    assert V[:, 0].min() == -5 and V[:, 0].max() == 5
    n = mu.face_normals(V, F)
    np.testing.assert_array_equal(n[:, 2], 1.0)
    assert nb == 80 and nn == 0
    _check_clean(V, F)
    _check_consistent(F)
    # alternating diagonals: both diagonal directions are equally frequent
    e, _ = mu.unique_edges(F)
    d = V[e[:, 1]] - V[e[:, 0]]
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    slope = np.sign(d[diag, 0] * d[diag, 1])
    assert abs((slope > 0).sum() - (slope < 0).sum()) <= 1


def test_plane_noise_is_seeded_and_has_the_requested_sigma():
    a = syn.plane(size=50, spacing=0.5, noise=0.05, seed=3)
    b = syn.plane(size=50, spacing=0.5, noise=0.05, seed=3)
    c = syn.plane(size=50, spacing=0.5, noise=0.05, seed=4)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    z = np.asarray(a.points)[:, 2]
    # 10201 samples: the sd estimate has relative error ~1/sqrt(2N) = 0.7 %
    assert abs(z.std() - 0.05) < 0.05 * 0.03


def test_height_field_evaluates_fn_and_breaks_are_grid_lines():
    m = syn.height_field(lambda x, y: 0.01 * x * y, size=(20, 10), spacing=0.7,
                         breaks_x=(1.234,))
    V = np.asarray(m.points)
    np.testing.assert_allclose(V[:, 2], 0.01 * V[:, 0] * V[:, 1], atol=1e-15)
    assert np.any(V[:, 0] == 1.234)
    assert V[:, 1].min() == -5 and V[:, 1].max() == 5


def test_dimple_exact_sphere_rim_and_bottom():
    R = 5.0
    m = syn.dimple(R=R, size=30, spacing=0.25)
    V, F, nb, nn = _topology(m)
    assert nn == 0 and nb == 4 * 120  # only the outer square is open
    _check_clean(V, F)
    _check_consistent(F)
    r = np.hypot(V[:, 0], V[:, 1])
    cav = V[:, 2] < 0
    np.testing.assert_allclose(np.linalg.norm(V[cav], axis=1), R, rtol=0, atol=1e-12)
    assert np.all(V[~cav, 2] == 0) and np.all(r[~cav] >= R - 1e-12)
    assert np.any(np.all(V == [0.0, 0.0, -R], axis=1)), "bottom vertex exactly at (0,0,-R)"
    rim = (V[:, 2] == 0) & (np.abs(r - R) < 1e-12)
    assert rim.sum() == int(round(2 * np.pi * R / 0.25))
    # outward = into the air: every face normal has n_z >= 0 (the cavity is seen from above)
    assert mu.face_normals(V, F)[:, 2].min() > 0
    assert m.field_data["R"][0] == R
    # chord error bound of the docstring: face centroids lie inside the sphere by <= h²/(8R)
    c = V[F].mean(axis=1)
    inc = np.all(V[F][:, :, 2] < 0, axis=1)
    gap = R - np.linalg.norm(c[inc], axis=1)
    assert gap.min() >= 0 and gap.max() < 0.3**2 / (8 * R) * 2


def test_dimple_cavity_volume_via_slab():
    R = 5.0
    m = syn.slab(syn.dimple(R=R, size=30, spacing=0.25), 10.0, back_spacing=2.0)
    V, F = _check_closed(m)
    full = 30 * 30 * (10 + R)
    cavity = full - mu.signed_volume(V, F)
    # the chords cut off slightly: inscribed polyhedron, within 1 % of (2/3)πR³
    assert cavity == pytest.approx(2 / 3 * np.pi * R**3, rel=0.01)
    assert cavity < 2 / 3 * np.pi * R**3


def test_slot_has_vertical_walls_and_exact_volume():
    m = syn.slot(w=2.0, d=1.0, length=60, size=80, spacing=0.5)
    V, F, nb, nn = _topology(m)
    assert nn == 0 and nb == 4 * 160
    _check_clean(V, F)
    _check_consistent(F)
    n = mu.face_normals(V, F)
    walls = np.abs(n[:, 2]) < 1e-12
    c = V[F].mean(axis=1)
    # wall normals point into the slot (to the air)
    left = walls & np.isclose(c[:, 0], -1.0)
    right = walls & np.isclose(c[:, 0], 1.0)
    assert left.any() and right.any()
    np.testing.assert_allclose(n[left], [[1, 0, 0]] * left.sum(), atol=1e-12)
    np.testing.assert_allclose(n[right], [[-1, 0, 0]] * right.sum(), atol=1e-12)
    assert np.all(n[~walls, 2] == 1)
    # the same x, y at the rim and at the floor edge
    assert np.any(np.all(V == [-1.0, 0.0, 0.0], axis=1))
    assert np.any(np.all(V == [-1.0, 0.0, -1.0], axis=1))
    closed = syn.slab(m, 5.0, back_spacing=2.0)
    Vc, Fc = _check_closed(closed)
    assert mu.signed_volume(Vc, Fc) == pytest.approx(80 * 80 * 6 - 2 * 1 * 60, abs=1e-6)


def test_v_groove_profile_and_volume():
    m = syn.v_groove(w=4, d=1, length=60, size=80, spacing=0.5)
    V = np.asarray(m.points)
    mid = np.abs(V[:, 1]) <= 28
    expect = -np.clip(1 - 2 * np.abs(V[mid, 0]) / 4, 0, 1)
    np.testing.assert_allclose(V[mid, 2], expect, atol=1e-12)
    assert V[:, 2].min() == -1.0
    closed = syn.slab(m, 5.0, back_spacing=4.0)
    Vc, Fc = _check_closed(closed)
    carved = 80 * 80 * 6 - mu.signed_volume(Vc, Fc)
    assert carved == pytest.approx(m.field_data["volume"][0], rel=1e-9)
    assert m.field_data["volume"][0] == pytest.approx(1 * 4 * 56 / 2 + 16 / 3)


def test_gaussian_groove_and_step():
    g = syn.gaussian_groove(depth=1.0, sigma=2.0, size=40, spacing=0.5)
    V = np.asarray(g.points)
    np.testing.assert_allclose(V[:, 2], -np.exp(-V[:, 0] ** 2 / 8), atol=1e-15)
    assert np.any(V[:, 0] == 2.0) and np.any(V[:, 0] == -2.0)
    s = syn.smoothed_step(h=1.0, s=1.5, size=40, spacing=0.5)
    V = np.asarray(s.points)
    np.testing.assert_allclose(V[:, 2], 1 / (1 + np.exp(-V[:, 0] / 1.5)), atol=1e-15)
    assert mu.face_normals(*mu.triangles(s))[:, 2].min() > 0


def test_raised_square_truth_arrays():
    m = syn.raised_square(side=20, h=1.0, wall=0.5, size=60, spacing=0.5)
    V = np.asarray(m.points)
    th = np.asarray(m.point_data[names.TRUE_HEIGHT])
    np.testing.assert_array_equal(th, V[:, 2])
    mask = np.asarray(m.point_data[names.RELIEF_MASK_TRUE])
    assert mask.dtype == np.uint8
    # 41 x 41 grid vertices in the closed 20 x 20 mm square
    assert mask.sum() == 41 * 41
    assert th[(V[:, 0] == 0) & (V[:, 1] == 0)][0] == pytest.approx(1.0, abs=1e-8)
    assert th[(V[:, 0] == 10) & (V[:, 1] == 0)][0] == pytest.approx(0.5, abs=1e-8)
    noisy = syn.raised_square(size=60, noise=0.05)
    np.testing.assert_array_equal(noisy.point_data[names.TRUE_HEIGHT], th)


def test_box_closed_outward_exact_volume():
    m = syn.box(size=(40, 30, 20), spacing=1.0)
    V, F = _check_closed(m)
    # Σ of 10 400 positive tetra volumes (centred box) by numpy's pairwise sum, whatever the
    # CPU: <= (log2 n + 4) eps Σ|t| = 18 * 1.1e-16 * 24000 = 5e-11 mm³; 1e-9 leaves 20x
    assert mu.signed_volume(V, F) == pytest.approx(24000, abs=1e-9)
    n = mu.face_normals(V, F)
    c = V[F].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, c) > 0)  # convex: normals away from the centre


def test_sphere_exact_radius_near_uniform_closed():
    m = syn.sphere(R=10.0, spacing=1.0)
    V, F = _check_closed(m)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 10.0, atol=1e-12)
    vol = mu.signed_volume(V, F)
    assert 0.97 * 4 / 3 * np.pi * 1000 < vol < 4 / 3 * np.pi * 1000
    e, _ = mu.unique_edges(F)
    L = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
    assert 0.85 < L.mean() < 1.15 and L.max() / L.min() < 1.6
    assert len(V) - len(e) + len(F) == 2  # Euler characteristic of a sphere


def test_cylinder_capped_and_open():
    m = syn.cylinder(R=10, height=30, spacing=1.0)
    V, F = _check_closed(m)
    side = (V[:, 2] > 0) & (V[:, 2] < 30)
    np.testing.assert_allclose(np.hypot(V[side, 0], V[side, 1]), 10, atol=1e-12)
    vol = mu.signed_volume(V, F)
    assert 0.99 * np.pi * 100 * 30 < vol < np.pi * 100 * 30
    t = syn.cylinder(R=10, height=30, spacing=1.0, capped=False)
    Vt, Ft, nb, nn = _topology(t)
    assert nn == 0 and nb == 2 * 63
    n = mu.face_normals(Vt, Ft)
    c = Vt[Ft].mean(axis=1)
    assert np.all(n[:, 0] * c[:, 0] + n[:, 1] * c[:, 1] > 0)


def test_punch_holes_removes_faces_and_maps_indices():
    src = syn.raised_square(size=40, spacing=0.5)
    m = syn.punch_holes(src, [[15, 15], [-15, 0]], [3.0, 2.0])
    V, F, nb, nn = _topology(m)
    assert nn == 0 and nb > 160
    _check_clean(V, F)
    idx = np.asarray(m.point_data[syn.SOURCE_INDEX])
    np.testing.assert_array_equal(V, np.asarray(src.points)[idx])
    np.testing.assert_array_equal(m.point_data[names.TRUE_HEIGHT],
                                  np.asarray(src.point_data[names.TRUE_HEIGHT])[idx])
    c = V[F].mean(axis=1)
    assert np.hypot(c[:, 0] - 15, c[:, 1] - 15).min() > 3.0
    assert np.hypot(c[:, 0] + 15, c[:, 1]).min() > 2.0
    # two new boundary loops: Euler characteristic of a disc with two holes = -1
    e, _ = mu.unique_edges(F)
    assert len(V) - len(e) + len(F) == -1


def test_slab_keeps_the_patch_first_and_is_watertight():
    top = syn.gaussian_groove(size=30, spacing=0.5, noise=0.02)
    m = syn.slab(top, 8.0, back_spacing=3.0)
    V, F = _check_closed(m)
    n_top = top.n_points
    np.testing.assert_array_equal(V[:n_top], np.asarray(top.points))
    assert np.asarray(m.point_data[syn.SLAB_TOP]).sum() == n_top
    assert mu.signed_volume(V, F) > 0
    assert V[:, 2].min() == pytest.approx(np.asarray(top.points)[:, 2].min() - 8.0)


def test_slab_refuses_holes_and_closed_input():
    holed = syn.punch_holes(syn.plane(size=20), [[0, 0]], 3)
    with pytest.raises(InvalidMeshError, match="holes"):
        syn.slab(holed, 5.0)
    with pytest.raises(InvalidMeshError, match="closed"):
        syn.slab(syn.box(), 5.0)


def test_bad_parameters_are_refused():
    with pytest.raises(InvalidParameterError):
        syn.plane(spacing=0)
    with pytest.raises(InvalidParameterError):
        syn.dimple(R=5, size=8)
    with pytest.raises(InvalidParameterError):
        syn.v_groove(w=4, length=2)


def test_remove_base_opens_a_box_and_recovers_a_slab_top():
    b = syn.box(size=(20, 20, 10), spacing=1.0)
    m = syn.remove_base(b)
    V, F, nb, nn = _topology(m)
    assert nn == 0 and nb == 4 * 20  # the bottom square's outline is now open
    assert mu.face_normals(V, F)[:, 2].min() > -0.5
    np.testing.assert_array_equal(V, np.asarray(b.points)[m.point_data[syn.SOURCE_INDEX]])
    top = syn.gaussian_groove(size=20, spacing=0.5)
    s = syn.slab(top, 5.0, back_spacing=2.0)
    back = syn.remove_base(s, angle=95)  # the sides (90 deg from -z) and the back go
    np.testing.assert_array_equal(back.points, top.points)
    np.testing.assert_array_equal(back.regular_faces, top.regular_faces)
    with pytest.raises(InvalidParameterError, match="every face"):
        syn.remove_base(syn.plane(size=4), direction=(0, 0, 1))
    cut = syn.remove_base(b, angle=0.0, below=0.0)  # the lower half of the box
    assert np.asarray(cut.points)[:, 2].max() == 5.0
    assert np.asarray(cut.points)[:, 2].min() >= -1.0
