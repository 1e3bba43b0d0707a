"""Inside/outside on segments and points (ALGORITHMS.md §0.6): fast path, general path with
alternation check, beyond-the-ends look-up and the winding-number fallback."""

from __future__ import annotations

import numpy as np
import pytest
import pyvista as pv

from stelaevis import synthetic as S
from stelaevis._core import meshutil
from stelaevis.occlusion._inside import Tracer


def _tri(mesh):
    return meshutil.triangles(mesh.triangulate())


def _disc_sheet(R, z, res=40):
    """Flat disc facing +z at height z (an open sheet)."""
    d = pv.Disc(center=(0, 0, z), inner=0.0, outer=R, normal=(0, 0, 1), r_res=res // 4,
                c_res=res).triangulate()
    V, F = meshutil.triangles(d)
    if meshutil.face_normals(V, F)[:, 2].mean() < 0:
        F = F[:, ::-1]
    return V, F


def _merge(*parts):
    Vs, Fs, off = [], [], 0
    for V, F in parts:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Fs)


@pytest.fixture(scope="module")
def sphere():
    V, F = _tri(S.sphere(R=10.0, spacing=1.0))
    return Tracer(V, F, winding_radius=50.0)


def _chords(tr, n, seed=0, reach=14.0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-reach, reach, (n, 3))
    d = rng.normal(size=(n, 3)) * 6.0
    return a - tr.center, d


def test_fast_path_agrees_with_general_and_analytic(sphere):
    tr = sphere
    a, d = _chords(tr, 3000)
    fast = tr.segments(a, d, delta=np.full(len(a), 1e-6))
    gen = tr.general_segments(a, d)
    np.testing.assert_allclose(fast, gen, atol=1e-5)
    # analytic inside length of a chord of the sphere |x| <= 10 (faceted: within ~spacing²/8R)
    p = a + tr.center
    A = (d * d).sum(1)
    B = 2 * (p * d).sum(1)
    C = (p * p).sum(1) - 100.0
    disc = B * B - 4 * A * C
    t0 = np.where(disc > 0, (-B - np.sqrt(np.clip(disc, 0, None))) / (2 * A), 0)
    t1 = np.where(disc > 0, (-B + np.sqrt(np.clip(disc, 0, None))) / (2 * A), 0)
    ins = np.clip(np.minimum(t1, 1) - np.maximum(t0, 0), 0, None)
    L = np.sqrt(A)
    err = np.abs(fast.sum(1) - ins) * L           # mm; facets sag 1/80 mm, more when oblique
    assert np.median(err[ins > 0]) < 0.02 and np.quantile(err, 0.99) < 0.15
    assert (ins > 0).sum() > 500 and (ins == 0).sum() > 500


def test_points_outside_from_anchor(sphere):
    tr = sphere
    rng = np.random.default_rng(3)
    s = rng.uniform(-13, 13, (4000, 3))
    anchor = np.tile([0.0, 0.0, 10.01], (len(s), 1)) - tr.center
    out = tr.points_outside(anchor, s - tr.center)
    r = np.linalg.norm(s, axis=1)
    clear = np.abs(r - 10) > 0.05
    np.testing.assert_array_equal(out[clear], r[clear] > 10)


def test_winding_number_closed_and_truncated(sphere):
    tr = sphere
    q = np.array([[0, 0, 0], [3, 2, 1], [0, 0, 12], [15, 0, 0]], float) - tr.center
    w = tr.winding(q)
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=0.01)
    # truncated to nearby faces: about +1/2 just inside, -1/2 just outside; decide w > 0
    near = Tracer(tr.Vc + tr.center, tr.F, winding_radius=3.0)
    q = np.array([[0, 0, 9.5], [0, 0, 10.5]]) - near.center
    w = near.winding(q)
    assert 0.2 < w[0] < 0.8 and -0.8 < w[1] < -0.2


def test_ends_disagree_go_to_the_winding_number():
    """Two sheets, both facing +z (the upper one a small stray patch, as near a hole): a
    segment between them sees 'leaving' above and 'leaving' below -- contradictory -- and the
    winding number decides: above a big outward sheet is air."""
    V, F = _merge(_disc_sheet(30.0, 0.0), _disc_sheet(3.0, 10.0))
    tr = Tracer(V, F, winding_radius=40.0)
    a = np.array([[0.0, 0.0, 4.0]]) - tr.center
    d = np.array([[0.0, 0.0, 2.0]])
    res = tr.segments(a, d, delta=np.array([1e-6]))
    assert tr.n_winding >= 1
    np.testing.assert_allclose(res, 0.0)
    # the same line through both sheets: the alternation check flags the middle interval
    a = np.array([[0.0, 0.0, -1.0]]) - tr.center
    d = np.array([[0.0, 0.0, 12.0]])
    before = tr.n_general
    res = tr.segments(a, d, delta=np.array([1e-7]))
    assert tr.n_general > before
    np.testing.assert_allclose(res.sum(), 1.0 / 12.0, atol=1e-5)   # only z in [-1, 0] solid


def test_missing_base_beyond_the_ends():
    """An open sheet (no base): a segment wholly below it is solid (the crossing above says
    'leaving'); wholly above, air; far outside the sheet's extent, air."""
    V, F = _disc_sheet(30.0, 0.0)
    tr = Tracer(V, F, winding_radius=20.0)
    a = np.array([[1.0, 2.0, -6.0], [1.0, 2.0, 2.0], [80.0, 0.0, -3.0]]) - tr.center
    d = np.array([[0, 0, 4.0], [0, 0, 4.0], [0, 0, 2.0]])
    res = tr.segments(a, d, delta=np.full(3, 1e-6))
    np.testing.assert_allclose(res.sum(1), [1.0, 0.0, 0.0])


# ------------------------------------------------------------------ height-field certificate
def _faces_meeting_balls(V, F, P, r, per_edge=6):
    """For each point P, the faces that have a sample point (a barycentric grid, vertices
    included) within r: a subset of the faces meeting the ball, which only makes the soundness
    check below weaker, never wrong."""
    from scipy.spatial import cKDTree

    ij = [(i, j) for i in range(per_edge + 1) for j in range(per_edge + 1 - i)]
    w = np.array([(i, j, per_edge - i - j) for i, j in ij], float) / per_edge
    S_ = np.einsum("sk,fkj->fsj", w, V[F]).reshape(-1, 3)
    owner = np.repeat(np.arange(len(F)), len(w))
    hits = cKDTree(S_).query_ball_point(P, r)
    return [np.unique(owner[h]) for h in hits]


@pytest.mark.parametrize("shape", ["box", "dimple",
                                   pytest.param("open_stela", marks=pytest.mark.slow)])
def test_certified_balls_are_height_fields(shape):
    """Soundness: every face meeting a certified ball faces the disc normal's side (n·m > 0),
    so a chord along m crosses at most once; and the certificate is not vacuous."""
    from stelaevis import samples
    from stelaevis.occlusion import ambient as O

    r = 4.0
    if shape == "box":
        mesh = S.box(size=(40.0, 40.0, 24.0), spacing=1.0)
    elif shape == "dimple":
        mesh = S.punch_holes(S.dimple(R=3.0, size=30.0, spacing=0.5), [(8.0, 8.0, 0.0)], 2.0)
        r = 2.0
    else:
        mesh = samples.load("stela_open")
        r = 10.0
    V, F = meshutil.triangles(mesh)
    tr = Tracer(V, F, winding_radius=2 * r)
    m = O.best_fit_frames(V, F, r)[0]
    cert = tr.single_crossing_balls(m, r)
    assert 0.2 < cert.mean() < 1.0
    rng = np.random.default_rng(0)
    pick = rng.choice(np.flatnonzero(cert), min(400, int(cert.sum())), replace=False)
    fn = meshutil.face_normals(V, F)
    for i, faces in zip(pick, _faces_meeting_balls(V, F, V[pick], r), strict=True):
        assert len(faces) > 0
        assert (fn[faces] @ m[i]).min() > 0, (shape, i)
    if shape == "box":
        # the middle of a face, 18 mm from the edges and 24 mm above the far face, is a
        # height field at r = 4
        top = np.flatnonzero((np.abs(V[:, 2] - V[:, 2].max()) < 1e-9)
                             & (np.abs(V[:, 0] - V[:, 0].mean()) < 2)
                             & (np.abs(V[:, 1] - V[:, 1].mean()) < 2))
        assert len(top) and cert[top].all()
    if shape == "dimple":
        # the dimple's wall is vertical at its rim (n·m -> 0): balls reaching it are not
        # height fields with margin, but every ball farther than R + 3r from the axis is
        # certified (the cells of size r seen from a ball reach at most r + √3 r past it),
        # the hole notwithstanding (a missing face adds no crossing)
        far = np.hypot(V[:, 0], V[:, 1]) > 3.0 + 3 * r
        assert far.sum() > 1000 and cert[far].all()


def test_thin_plate_is_not_certified():
    """Both faces of a plate thinner than r meet the ball: its faces point both ways along m, a
    chord crosses twice, and no vertex may be certified."""
    from stelaevis.occlusion import ambient as O
    V, F = meshutil.triangles(S.box(size=(30.0, 30.0, 2.0), spacing=1.0))
    tr = Tracer(V, F, winding_radius=10.0)
    m = O.best_fit_frames(V, F, 4.0)[0]
    assert not tr.single_crossing_balls(m, 4.0).any()
    # with r smaller than the thickness, the middle of the top face is a height field again
    cert = tr.single_crossing_balls(m, 0.9)
    mid = (np.abs(V[:, 2] - 1.0) < 1e-9) & (np.abs(V[:, 0]) < 5) & (np.abs(V[:, 1]) < 5)
    assert mid.any() and cert[mid].all()


@pytest.mark.slow
def test_certified_vo_equals_the_any_hit_path():
    """VO with the certificate is bit-identical to VO testing every chord's rest for a second
    crossing, on an open, holed carved stela (and the certificate covers most vertices)."""
    from stelaevis import samples
    from stelaevis.occlusion import ambient as O

    mesh = samples.load("stela_open")
    V, F = meshutil.triangles(mesh)
    sel = np.arange(0, len(V), 7)
    tr = Tracer(V, F, winding_radius=20.0)
    fast = O.volumetric_obscurance(V, F, 10.0, 8, vertices=sel, tracer=tr)
    n_occl = tr.n_occluded
    plain = Tracer(V, F, winding_radius=20.0)
    plain.single_crossing_balls = lambda m, r, vertices=None: np.zeros(len(vertices), bool)
    ref = O.volumetric_obscurance(V, F, 10.0, 8, vertices=sel, tracer=plain)
    for k in ref:
        np.testing.assert_array_equal(fast[k], ref[k])
    assert n_occl < 0.25 * plain.n_occluded


def test_certificate_on_sparse_grids_and_long_faces():
    """A scene far wider than r (two patches 8.7 m apart: the cell grid is stored sparsely)
    certifies the same vertices of a patch as the patch alone (the grid sits at absolute
    positions); long faces (a box of 12 triangles) are never trusted, and VO there still
    equals the any-hit path."""
    from stelaevis.occlusion import ambient as O
    V0, F0 = meshutil.triangles(S.dimple(R=3.0, size=20.0, spacing=0.5))
    far = V0 + 5000.0
    V, F = _merge((V0, F0), (far, F0))
    m0 = O.best_fit_frames(V0, F0, 2.0)[0]
    alone = Tracer(V0, F0, winding_radius=4.0).single_crossing_balls(m0, 2.0)
    both = Tracer(V, F, winding_radius=4.0).single_crossing_balls(np.vstack([m0, m0]), 2.0)
    assert alone.mean() > 0.5
    np.testing.assert_array_equal(both[:len(V0)], alone)

    box = pv.Box(bounds=(-10, 10, -10, 10, -10, 10)).triangulate()
    Vb, Fb = meshutil.triangles(box)
    assert len(Fb) == 12
    tr = Tracer(Vb, Fb, winding_radius=4.0)
    mb = meshutil.vertex_normals(Vb, Fb)
    assert not tr.single_crossing_balls(mb, 2.0).any()
    fast = O.volumetric_obscurance(Vb, Fb, 2.0, 200, normals=mb, tracer=tr)
    plain = Tracer(Vb, Fb, winding_radius=4.0)
    plain.single_crossing_balls = lambda m, r, vertices=None: np.zeros(len(vertices), bool)
    ref = O.volumetric_obscurance(Vb, Fb, 2.0, 200, normals=mb, tracer=plain)
    np.testing.assert_array_equal(fast["vo"], ref["vo"])
    # a box corner: the solid octant fills 1/8 of the ball, free fraction 7/8 (200 chords:
    # standard error of the fraction < 0.02)
    np.testing.assert_allclose(fast["vo_fraction"], 7 / 8, atol=0.05)
