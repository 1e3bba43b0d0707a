"""The sampled VO's compiled chords and its one-query chords far from open edges."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as S
from stelaevis._core import meshutil
from stelaevis._core.context import context_of
from stelaevis._core.neighbours import tangent_frame
from stelaevis.occlusion import ambient as O

R = 5.0


@pytest.mark.parametrize("nv, ns, r, seed", [(2000, 16, 10.0, 0), (3000, 7, 2.5, 3),
                                             (500, 200, 0.73, 11), (1, 1, 1.0, 0)])
def test_compiled_chords_are_the_numpy_chords(nv, ns, r, seed):
    """vo_chords (compiled) against its numpy reference, chord by chord.

    Both round each float32 operation once, in the same order, and share numpy's cosine and
    sine, so they agree to the last bit on any x86-64; the test allows 2 ulps of the
    coordinates (the project never asserts bit identity of floats).
    """
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(nv, 3)) * 300.0
    P[0] = (-0.0, 0.0, 1e-300)               # signed zero and a denormal-ish coordinate
    Pc = (P - P.mean(axis=0)).astype(np.float32)
    n = rng.normal(size=(nv, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_frame(n)
    Ra, ha = O._vo_chords_numpy(P, Pc, n, t1, t2, r, ns, seed)
    out = np.empty((nv * ns, 6), np.float32)
    Rb, hb = O.vo_chords(P, Pc, n, t1, t2, r, ns, seed, out=out)
    assert Rb.base is out or Rb is out
    assert Rb.dtype == np.float32 and Rb.shape == (nv * ns, 6) and hb.shape == (nv, ns)
    ulp = np.spacing(np.float32(np.abs(Pc).max() + 2 * r))
    np.testing.assert_allclose(Rb, Ra, rtol=0, atol=2 * ulp)
    np.testing.assert_allclose(hb, ha, rtol=0, atol=2 * np.spacing(np.float32(r)))
    # the samples: on the disc of radius r (|q - P| <= r), the chord's ends on the sphere
    a = Rb[:, :3].astype(np.float64) - np.repeat(Pc, ns, axis=0)
    mid = a + 0.5 * Rb[:, 3:]
    assert np.all(np.linalg.norm(mid, axis=1) <= r * (1 + 1e-5) + 4 * ulp)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), r, atol=1e-4 * r + 8 * ulp)


def _exact_distance(V, F, idx):
    """Exact distance from V[idx] to the open edges (point to segment), numpy."""
    e, c = meshutil.unique_edges(F)
    b = e[c == 1]
    A, B = V[b[:, 0]], V[b[:, 1]]
    AB = B - A
    L2 = np.einsum("ij,ij->i", AB, AB)
    out = np.empty(len(idx))
    for k in range(0, len(idx), 256):
        P = V[idx[k:k + 256]]
        t = np.clip(np.einsum("pij,ij->pi", P[:, None] - A[None], AB) / L2, 0, 1)
        Q = A[None] + t[..., None] * AB[None]
        out[k:k + 256] = np.linalg.norm(P[:, None] - Q, axis=2).min(axis=1)
    return out


@pytest.fixture(scope="module")
def open_block():
    closed = S.carved_block((60.0, 44.0), 1.0, 30.0, seed=1)
    op = S.open_scan(closed, holes=[(-12.0, 6.0), (14.0, -8.0)], hole_radius=[5.0, 3.5],
                     cut=15.0)
    V, F = meshutil.triangles(op)
    return V, F


def test_zone_far_is_more_than_2r_from_every_open_edge(open_block):
    V, F = open_block
    ctx = context_of(V, F)
    zone = O._beyond_zone(ctx, R)
    far = O._zone_far(ctx, R)
    idx = np.flatnonzero(zone)
    d = _exact_distance(V, F, idx)
    f = far[idx]
    assert f.sum() > 100 and (~f).sum() > 100
    # never flagged within 2r (the sampled distance's margin, ℓ̄/8); all flagged beyond
    # 2r + ℓ̄/8 + ℓ̄/8 (the margin plus the sampled distance's own excess)
    assert d[f].min() > 2 * R
    ell = ctx.mean_edge_length
    assert np.all(f[d > 2 * R + ell / 4])
    closed = context_of(*meshutil.triangles(S.carved_block((40.0, 30.0), 1.0, 20.0)))
    assert closed.is_closed and O._zone_far(closed, R).all()


def test_chords_far_from_open_edges_have_both_ends_on_one_side(open_block):
    """The claim that saves the queries: a missed chord of a far vertex does not flip side.

    Its ends, its middle and the fractions of the one-query path agree with the two-query
    path (bisection included) on every such chord of an open block with holes.
    """
    V, F = open_block
    ctx = context_of(V, F)
    tr = O._context_tracer(ctx, R)
    n, t1, t2 = ctx.frames(R)
    sel = np.flatnonzero(O._beyond_zone(ctx, R) & O._zone_far(ctx, R))
    Rc, _ = O.vo_chords(V[sel], tr.Vc[sel].astype(np.float32), n[sel], t1[sel], t2[sel], R, 64)
    t, _ = tr.cast_rays(Rc)
    Rm = Rc[t > 1.0]
    assert len(Rm) > 200          # convex crease and cut side: chords that cross nothing
    a = Rm[:, :3].astype(np.float64)
    d = Rm[:, 3:].astype(np.float64)
    sa = tr.side_planes(a)[0]
    sb = tr.side_planes(a + d)[0]
    sm = tr.side_planes(a + 0.5 * d)[0]
    np.testing.assert_array_equal(sa, sb)
    np.testing.assert_array_equal(sa, sm)
    two = O._virtual_chords(tr, Rm)
    one = O._virtual_chords(tr, Rm, same=np.ones(len(Rm), bool))
    np.testing.assert_allclose(one, two, rtol=0, atol=1e-6)
    # mixed: the flags pick per chord, the others still bisect
    mix = np.arange(len(Rm)) % 2 == 0
    np.testing.assert_allclose(O._virtual_chords(tr, Rm, same=mix), two, rtol=0, atol=1e-6)


def test_vo_on_an_open_block_as_with_two_queries_per_chord(open_block, monkeypatch):
    """The whole sampled VO with the one-query chords against the two-query path."""
    V, F = open_block
    ctx = context_of(V, F)
    assert O._zone_far(ctx, R)[O._beyond_zone(ctx, R)].any()
    a = O.volumetric_obscurance(V, F, R, 32)
    monkeypatch.setattr(O, "_zone_far", lambda ctx, r: np.zeros(ctx.n_points, bool))
    b = O.volumetric_obscurance(V, F, R, 32)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=1e-12)


def test_vo_with_the_chords_near_open_edges_batched_as_chunk_by_chunk(open_block, monkeypatch):
    """The missed chords near open edges decided in batches across chunks (VIRTUAL_BATCH)
    give the VO of deciding them chunk by chunk (each chord is decided alone, the held
    vertices' sums are formed again in the same order: 1e-12 allows for nothing but the
    last bits), on an open block with holes split into many chunks; and the plane-like top
    far from every edge keeps VO ≈ 1 (a flat face: within the 16 chords' noise)."""
    V, F = open_block
    ctx = context_of(V, F)
    zone = O._beyond_zone(ctx, R)
    monkeypatch.setattr(O, "RAY_BUDGET", 1 << 12)           # 256 vertices a chunk
    monkeypatch.setattr(O, "VIRTUAL_BATCH", 1)               # flushed after every chunk
    a = O.volumetric_obscurance(V, F, R, 16)
    monkeypatch.setattr(O, "VIRTUAL_BATCH", 3000)            # a few chunks together
    b = O.volumetric_obscurance(V, F, R, 16)
    monkeypatch.setattr(O, "VIRTUAL_BATCH", 1 << 30)         # all at the end
    c = O.volumetric_obscurance(V, F, R, 16)
    assert zone.sum() > 500
    for k in a:
        np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c[k], a[k], rtol=1e-12, atol=1e-12)
    # the held vertices get the decided fractions, not the provisional ones (0 for those
    # chords): with the virtual chords forced to 0 some zone vertices change
    real = O._virtual_chords
    monkeypatch.setattr(O, "_virtual_chords",
                        lambda tr, Rn, same=None: np.zeros_like(real(tr, Rn, same=same)))
    d = O.volumetric_obscurance(V, F, R, 16)
    moved = np.abs(d["vo_fraction"] - a["vo_fraction"]) > 1e-3
    assert moved.sum() > 20 and not moved[~zone].any()
    top = (V[:, 2] > V[:, 2].max() - 0.5) & ~zone
    assert top.sum() > 50 and abs(np.median(a["vo"][top]) - 1.0) < 0.15
