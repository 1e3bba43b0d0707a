"""The compiled per-mesh passes of meshutil equal the numpy code (issue 15: first-call speed)."""

from __future__ import annotations

import numpy as np

from stelaevis import synthetic as S
from stelaevis._core import _mesh_kernels as K
from stelaevis._core import meshutil


def _numpy_unique_edges(F):
    e = np.sort(meshutil.edges(F), axis=1)
    n = int(e.max()) + 1
    keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return np.stack([keys // n, keys % n], axis=1), counts


def test_unique_edges_equal_numpy_on_open_nonmanifold_meshes():
    """Holes (open edges), a fin (an edge of three faces), a degenerate face, a vertex of high
    degree and shuffled faces: the same edges in the same order, the same counts."""
    V, F = meshutil.triangles(S.punch_holes(S.dimple(R=3.0, size=12.0, spacing=0.5),
                                            [(2.0, 2.0, 0.0)], 1.5))
    fan = np.c_[np.zeros(60, np.int64), np.arange(1, 61), np.arange(2, 62)]   # degree 61
    fin = np.array([[F[0, 0], F[0, 1], len(V) - 1]])      # a third face on an edge
    F = np.vstack([F, fan, fin, [[5, 5, 7]]])              # and a degenerate face
    F = F[np.random.default_rng(0).permutation(len(F))]
    got = K.unique_edges(F.astype(np.int64), int(F.max()) + 1)
    ref = _numpy_unique_edges(F)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    assert got[1].max() >= 3 and (got[1] == 1).any()


def test_signed_volume_equals_numpy_and_the_box():
    """Closed box 7.3 × 5.1 × 3.7 mm: the compiled sum equals the numpy one to rounding
    (relative 1e-12: two float64 sums of ~10⁴ terms of one sign pattern) and the volume."""
    V, F = meshutil.triangles(S.box(size=(7.3, 5.1, 3.7), spacing=0.4))
    c = V.mean(axis=0)
    got = K.signed_volume(V, F.astype(np.int64), c)
    a, b, d = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    ref = np.einsum("ij,ij->i", a, np.cross(b, d)).sum() / 6.0
    assert abs(got - ref) <= 1e-12 * abs(ref)
    assert abs(got - 7.3 * 5.1 * 3.7) <= 1e-9 * 7.3 * 5.1 * 3.7


def _open_nonmanifold():
    """A dimple with a hole, a fan of degree 61, a fin (an edge of three faces), a degenerate
    face, shuffled: open, non-manifold and degenerate cases in one mesh."""
    V, F = meshutil.triangles(S.punch_holes(S.dimple(R=3.0, size=12.0, spacing=0.5),
                                            [(2.0, 2.0, 0.0)], 1.5))
    fan = np.c_[np.zeros(60, np.int64), np.arange(1, 61), np.arange(2, 62)]
    fin = np.array([[F[0, 0], F[0, 1], len(V) - 1]])
    F = np.vstack([F, fan, fin, [[5, 5, 7]]])
    return V, F[np.random.default_rng(0).permutation(len(F))].astype(np.int64)


def test_face_normals_and_edge_lengths_equal_numpy(monkeypatch):
    """The compiled face normals and mean edge length are numpy's numbers (degenerate faces,
    here the fan along the grid's first row and the face (5, 5, 7): zero normals)."""
    from stelaevis._core import rays

    V, F = _open_nonmanifold()
    e = meshutil.unique_edges(F)[0]
    got_n = K.face_normals(V, F)
    got_l = K.edge_lengths(V, e).mean()
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 10 ** 12)     # the numpy code
    ref_n = rays.face_normals(V, F)
    np.testing.assert_allclose(got_n, ref_n, rtol=0, atol=1e-15)
    assert (np.abs(got_n).sum(axis=1) == 0).any()       # degenerate faces: zero normals
    assert abs(got_l - meshutil.mean_edge_length(V, F, edges=e)) <= 1e-14 * got_l
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 0)             # the compiled path
    assert abs(meshutil.mean_edge_length(V, F, edges=e) - got_l) <= 1e-14 * got_l
    np.testing.assert_allclose(rays.face_normals(V, F), ref_n, rtol=0, atol=1e-15)


def test_vertex_normals_compiled_equal_numpy_and_a_tilted_plane(monkeypatch):
    """The compiled sums of :func:`meshutil.vertex_normals` (the exact VO's first call) are
    the numpy code's on an open, non-manifold, degenerate mesh with an unreferenced vertex
    (unit normals, atol 1e-14: a few ulps of sums of up to 61 terms formed in the same order),
    and on the plane z = 0.3 x − 0.2 y every normal is (−0.3, 0.2, 1)/|·| to 1e-12."""
    V, F = _open_nonmanifold()
    V = np.vstack([V, [[100.0, 100.0, 100.0]]])          # referenced by no face: zero normal
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 10 ** 12)     # the numpy code
    ref = meshutil.vertex_normals(V, F)
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 0)             # the compiled path
    got = meshutil.vertex_normals(V, F)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    assert np.all(got[-1] == 0.0) and np.all(ref[-1] == 0.0)
    # float32 points keep numpy's float32 sums (the kernel is float64 only)
    g32 = meshutil.vertex_normals(V.astype(np.float32), F)
    assert g32.dtype == np.float32
    np.testing.assert_allclose(g32, ref, rtol=0, atol=1e-4)
    # a bad index falls back to numpy, which raises instead of reading past V
    with np.testing.assert_raises(IndexError):
        meshutil.vertex_normals(V[:10], F)
    g = np.linspace(-5.0, 5.0, 21)
    X, Y = np.meshgrid(g, g)
    P = np.c_[X.ravel(), Y.ravel(), 0.3 * X.ravel() - 0.2 * Y.ravel()]
    i = np.arange(20)[:, None] * 21 + np.arange(20)[None, :]
    T = np.r_[np.c_[i.ravel(), i.ravel() + 1, i.ravel() + 22],
              np.c_[i.ravel(), i.ravel() + 22, i.ravel() + 21]].astype(np.int64)
    n = np.array([-0.3, 0.2, 1.0]) / np.sqrt(1.13)
    np.testing.assert_allclose(meshutil.vertex_normals(P, T), np.tile(n, (len(P), 1)),
                               rtol=0, atol=1e-12)


def test_pseudo_normals_equal_numpy_on_open_nonmanifold_meshes(monkeypatch):
    """Angle-weighted normals (float32, to 1 ulp: arccos of another libm) and the face across
    each edge (-1 on open, fin and degenerate edges): the compiled pass equals the numpy one."""
    from stelaevis._core.rays import face_normals
    from stelaevis.occlusion._inside import pseudo_normals

    V, F = _open_nonmanifold()
    fn = face_normals(V, F)
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 10 ** 12)
    vn0, opp0 = pseudo_normals(V, F, fn)
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 0)
    vn1, opp1 = pseudo_normals(V, F, fn)
    np.testing.assert_array_equal(opp1, opp0)
    assert (opp0 == -1).sum() > 60 and (opp0 >= 0).mean() > 0.9
    np.testing.assert_allclose(vn1, vn0, rtol=0, atol=2e-7)
    assert vn1.dtype == np.float32


def test_bounded_border_distance_equals_the_kd_tree(monkeypatch):
    """On an open scan with holes (cut sides, five holes) the compiled bounded search gives
    the k-d tree's distances below the bound and inf beyond it, for bounds from under one
    edge to past the whole mesh; and the analytic distance on a flat grid."""
    closed = S.carved_block((60.0, 45.0), 0.5, 20.0, groove_width=3.0, seed=3)
    op = S.open_scan(closed, holes=[(15.0, 12.0), (40.0, 30.0)], hole_radius=[4.0, 6.0],
                     cut=8.0)
    V, F = meshutil.triangles(op)
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 10 ** 12)
    ref = meshutil.distance_to_boundary(V, F)
    monkeypatch.setattr(meshutil, "_COMPILED_FACES", 0)
    for ub in (0.3, 3.0, 10.0, 30.0, 500.0):
        got = meshutil.distance_to_boundary(V, F, max_distance=ub)
        near = ref < ub
        assert np.array_equal(np.isfinite(got), near), ub
        np.testing.assert_allclose(got[near], ref[near], rtol=1e-12, atol=1e-12)
    assert 0.05 < (ref < 3.0).mean() < 0.6          # the test sees near and far vertices
    Vg, Fg = meshutil.triangles(S.height_field(lambda x, y: 0 * x, size=20.0, spacing=1.0))
    d = meshutil.distance_to_boundary(Vg, Fg, max_distance=4.0)
    x, y = Vg[:, 0] - Vg[:, 0].min(), Vg[:, 1] - Vg[:, 1].min()
    expect = np.minimum.reduce([x, y, 20 - x, 20 - y])
    inside = expect < 3.8
    assert np.abs(d[inside] - expect[inside]).max() < 0.2 and np.isinf(d[expect > 4.2]).all()
