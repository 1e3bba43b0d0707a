"""The compiled passes of ``Tracer.segment_rays`` (the sampled VO's chords) against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import synthetic as S
from stelaevis._core import meshutil
from stelaevis._core.context import context_of
from stelaevis.occlusion import _inside as I
from stelaevis.occlusion import ambient as O


def _both(tr, R, monkeypatch, **kw):
    """segment_rays with the compiled passes and with the numpy reference."""
    monkeypatch.setattr(I, "COMPILED_SEGMENTS", True)
    n0 = tr.n_occluded
    a = tr.segment_rays(R, missed=True, **kw)
    na = tr.n_occluded - n0
    monkeypatch.setattr(I, "COMPILED_SEGMENTS", False)
    n0 = tr.n_occluded
    b = tr.segment_rays(R, missed=True, **kw)
    return a, b, na, tr.n_occluded - n0


@pytest.mark.parametrize("scalar_delta", [False, True])
def test_compiled_segment_passes_are_numpy_on_an_open_block(monkeypatch, scalar_delta):
    """Chords of an open block with holes (hits once, twice, grazing, none; some certified
    single): the same fractions (float32: 0 ulp expected, 1e-7 allowed), the same missed
    rays and the same number of any-hit tests."""
    closed = S.carved_block((40.0, 30.0), 1.0, 20.0, seed=2)
    op = S.open_scan(closed, holes=[(-8.0, 4.0)], hole_radius=[4.0], cut=10.0)
    V, F = meshutil.triangles(op)
    ctx = context_of(V, F)
    tr = O._context_tracer(ctx, 5.0)
    n, t1, t2 = ctx.frames(5.0)
    Rc, h = O.vo_chords(V, tr.Vc.astype(np.float32), n, t1, t2, 5.0, 16)
    rng = np.random.default_rng(5)
    # and a few grazing chords: along the faces of the top (d ⟂ n)
    g = Rc[:200].copy()
    g[:, 3:] = np.cross(n[:200], [0.0, 0.0, 1.0]).astype(np.float32) * 4.0 + 1e-6
    R = np.vstack([Rc, g])
    single = rng.random(len(R)) < 0.3
    delta = np.float32(1e-4) if scalar_delta else (rng.random(len(R)) * 1e-3).astype(np.float32)
    (fa, ma), (fb, mb), na, nb = _both(tr, R, monkeypatch, delta=delta, single=single)
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(ma, mb)
    assert na == nb > 1000
    t, _ = tr.cast_rays(R)
    assert len(ma) > 100 and ((t <= 1) & ~single).sum() > 1000     # all cases present
    (fa, ma), (fb, mb), _, _ = _both(tr, R, monkeypatch, delta=delta, single=None)
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(ma, mb)


def test_compiled_segment_passes_on_a_box_give_the_analytic_fractions(monkeypatch):
    """Vertical chords from inside a closed box through its top (z = 2.5) at known t*:
    leaving once, inside on [0, t*], so the halves hold min(t*, ½) and max(t* − ½, 0)."""
    V, F = meshutil.triangles(S.box(size=(8.0, 6.0, 5.0), spacing=0.5))
    tr = O._context_tracer(context_of(V, F), 2.0)
    k = 200
    rng = np.random.default_rng(1)
    z0 = rng.uniform(-2.0, 2.3, k)
    L = rng.uniform(1.0, 4.0, k) + (2.5 - z0)          # ends above the top
    a = np.c_[rng.uniform(-3.0, 3.0, k), rng.uniform(-2.0, 2.0, k), z0] - tr.center
    R = np.c_[a, np.zeros(k), np.zeros(k), L].astype(np.float32)
    ts = (2.5 - z0) / L
    monkeypatch.setattr(I, "COMPILED_SEGMENTS", True)
    f = tr.segment_rays(R, delta=np.float32(1e-5))
    np.testing.assert_allclose(f[:, 0], np.minimum(ts, 0.5), atol=2e-6)
    np.testing.assert_allclose(f[:, 1], np.maximum(ts - 0.5, 0.0), atol=2e-6)


def test_compiled_vo_sums_are_numpy_on_an_open_block(monkeypatch):
    """The sampled VO with the compiled per-vertex sums against the numpy reduction, on an
    open block with holes in many chunks (float64 sums in the same order: 1e-14 allows
    nothing but the last bits)."""
    closed = S.carved_block((40.0, 30.0), 1.0, 20.0, seed=2)
    V, F = meshutil.triangles(S.open_scan(closed, holes=[(-8.0, 4.0)], hole_radius=[4.0],
                                          cut=10.0))
    monkeypatch.setattr(O, "RAY_BUDGET", 1 << 13)
    monkeypatch.setattr(O, "COMPILED_SUMS", True)
    a = O.volumetric_obscurance(V, F, 5.0, 16)
    monkeypatch.setattr(O, "COMPILED_SUMS", False)
    b = O.volumetric_obscurance(V, F, 5.0, 16)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-14, atol=1e-14)
    assert np.isfinite(a["vo"]).all() and (a["vo_fraction"] > 0).all()


def test_vo_sums_of_chords_all_inside_all_outside_and_half():
    """Analytic sums: every chord inside (VO 0, free 0, upper half solid, lower solid), none
    inside (VO inf, free 1), and each chord inside on its lower half only (a plane through P:
    VO 1, free ½, both half balls 1)."""
    from stelaevis.occlusion import _segment_kernels as sk

    ns, k = 16, 3
    h = np.full((k, ns), 2.0, np.float32)
    frac = np.zeros((k, ns, 2), np.float32)
    frac[0] = 0.5                      # both halves full: |d| = 2h, each half h
    frac[2, :, 0] = 0.5                # the lower half only
    out = [np.full(k + 1, -1.0) for _ in range(4)]
    sk.vo_sums(frac, h, np.array([0, 1, 3]), *out)
    vo, free, pos, neg = out
    assert vo[0] == 0.0 and free[0] == 0.0 and pos[0] == 0.0 and neg[0] == 1.0
    assert vo[1] == np.inf and free[1] == 1.0 and pos[1] == 1.0 and neg[1] == 0.0
    assert vo[3] == 1.0 and free[3] == 0.5 and pos[3] == 1.0 and neg[3] == 1.0
    assert vo[2] == -1.0                          # row 2 not written
