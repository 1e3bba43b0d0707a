"""Each relief region's height uncertainty (stelaevis.relief.uncertainty), against ground truth.

The uncertainty is the median absolute height that filling a disc of the region's half-width
from its surroundings leaves on the uncarved surface (docs/relief.md). Analytic cases: on a
noise-free plane the fill is exact (0); on a plane with i.i.d. Gaussian noise of sd s the
filled vertices' heights are their own noise, median |N(0, s)| = 0.6745 s, plus the fill's
own error (a short membrane averages a few noisy vertices at the disc's rim: a few per cent
more). On the family the regions' actual median errors on carvings deeper than 1 mm are
compared with it (bench/relief_family.py prints both).
"""

from __future__ import annotations

import numpy as np
import pytest

from stelaevis import family, synthetic
from stelaevis._core import names as N
from stelaevis.relief import extract_relief, relief_info, relief_table
from stelaevis.relief._mesh import adjacency, edge_list
from stelaevis.relief.uncertainty import half_widths, height_uncertainty

#: median |N(0, 1)|
MAD_NORMAL = 0.6744897501960817


def _out(mesh, **kw):
    out = extract_relief(mesh, **kw)
    return out, relief_table(out), relief_info(out)["hysteresis"]["height_uncertainty"]


def test_half_width_of_a_strip_is_half_its_width():
    """A 6 mm wide strip across a 0.5 mm grid: the largest path from its sides is 3 mm."""
    m = synthetic.plane(size=(40.0, 40.0), spacing=0.5)
    V = np.asarray(m.points)
    F = np.asarray(m.faces).reshape(-1, 4)[:, 1:]
    E = edge_list(F, len(V))
    mask = np.abs(V[:, 0]) < 3.0 - 1e-9
    region = np.where(mask, 0, -1)
    R = half_widths(V, E, mask, region)
    # the strip's middle row is 2.5 mm from its outermost rows and 3 mm from the base
    # (grid vertices at x = 0, +-0.5, ..., +-2.5: base at +-3.0)
    assert R.shape == (1,)
    assert R[0] == pytest.approx(3.0, abs=1e-9)


def _grid_case(noise: float, seed: int = 4):
    """A 160 mm plane (0.5 mm grid), a 20 mm square of height 1 mm as the relief, heights
    = that + i.i.d. N(0, noise) at every vertex: the inputs of :func:`height_uncertainty`."""
    m = synthetic.plane(size=(160.0, 160.0), spacing=0.5)
    V = np.asarray(m.points)
    F = np.asarray(m.faces).reshape(-1, 4)[:, 1:]
    E, ecount = edge_list(F, len(V), counts=True)
    W = adjacency(E, len(V))
    mask = (np.abs(V[:, 0]) <= 10.0) & (np.abs(V[:, 1]) <= 10.0)
    h = mask.astype(float) + np.random.default_rng(seed).normal(0.0, noise, len(V))
    border = np.zeros(len(V), dtype=bool)
    border[E[ecount == 1].ravel()] = True
    region = np.where(mask, 0, -1)
    return V, W, E, h, mask, region, border


def _call(V, W, E, h, mask, region, border, seed=0):
    return height_uncertainty(V, W, E, h, mask, region, 0.5, grow_rings=2, grow_length=1.0,
                              final_rings=1, final_length=0.25, border=border, seed=seed)


def test_a_noise_free_base_has_no_height_uncertainty():
    per, rec = _call(*_grid_case(0.0))
    assert per[0] is not None and abs(per[0]) < 1e-9, per
    # one radius: the half-width 10.5 mm rounded up the ladder 0.5 x 1.4^k (14.46 mm)
    assert rec["radii_mm"] == [pytest.approx(0.5 * 1.4 ** 10, rel=1e-9)]
    assert rec["discs"] == [12]             # a 160 mm plane has room for them all


@pytest.mark.parametrize("noise", [0.01, 0.05])
def test_on_white_noise_the_uncertainty_is_the_noise(noise):
    """Median |noise| = 0.6745 s; the fill adds a few per cent (bounds: 0.95-1.3 of it).

    The figure is the median over 12 discs of each disc's median over its inner vertices
    (about 300 at the 10 mm half-width): its sampling scatter is a few per cent.
    """
    per, rec = _call(*_grid_case(noise))
    expect = MAD_NORMAL * noise
    assert 0.95 * expect <= per[0] <= 1.3 * expect, (per, expect)
    assert rec["half_width_mm"][0] == pytest.approx(10.5, abs=0.01)   # base at |x| = 10.5


def test_extraction_reports_it_per_region():
    """Defaults on a noisy raised square (0.02 mm noise): the table's figure is the noise's.

    It is the fill's share of the error only: the square's plateau (|x|, |y| < 8 mm) errs
    by 0.032 mm in the median, 2.3 times it, the base normals' own bias (a 20 mm square at the
    chosen scale stands 3 % short); the figure is at most that error.
    """
    noise = 0.02
    m = synthetic.raised_square(side=20.0, h=1.0, size=100.0, spacing=0.5, noise=noise,
                                seed=4)
    out, table, rec = _out(m)
    assert len(table) == 1
    u = table[0]["height_uncertainty_mm"]
    expect = MAD_NORMAL * noise
    assert 0.95 * expect <= u <= 1.3 * expect, (u, expect)
    V = np.asarray(out.points)
    inner = (np.abs(V[:, 0]) < 8.0) & (np.abs(V[:, 1]) < 8.0)
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    th = np.asarray(m.point_data[N.TRUE_HEIGHT])
    err = float(np.median(np.abs(h[inner] - th[inner])))
    assert u <= err, (err, u)
    # recorded: the radii, the discs and their figures
    assert rec["radii_mm"] and len(rec["discs"]) == len(rec["radii_mm"])


def test_on_rough_stone_it_predicts_the_height_error():
    """stela_wide (0.4 mm roughness up to 50 mm wavelengths, carvings up to 40 mm wide): the
    regions' actual median errors (carvings deeper than 1 mm) are 0.7-1.4 times their
    figures in the median over regions, the pooled figure within 35 % of the actual error
    (measured 2026-12-18, docs/relief.md)."""
    m = family.build("stela_wide", "open")
    out, table, rec = _out(m)
    figs = [x for x in rec["median_abs_mm"] if x is not None]
    # far above the scan noise (0.1 mm: 0.067 mm median): the roughness under the carvings
    assert len(figs) >= 3 and min(figs) > 0.12, rec
    th = np.asarray(m.point_data[N.TRUE_HEIGHT])
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    reg = np.asarray(out.point_data[N.RELIEF_REGION])
    deep = np.abs(th) > 1.0
    ratios, pred = [], np.full(len(h), np.nan)
    for r, row in enumerate(table):
        u = row["height_uncertainty_mm"]
        if u is None:
            continue
        pred[reg == r] = u
        sel = (reg == r) & deep
        if sel.sum() >= 20:
            ratios.append(float(np.median(np.abs(h[sel] - th[sel]))) / u)
    assert len(ratios) >= 10
    assert 0.7 <= float(np.median(ratios)) <= 1.4, ratios
    actual = float(np.median(np.abs(h[deep] - th[deep])))
    pooled = float(np.nanmedian(pred[deep & (reg >= 0)]))
    assert abs(actual / pooled - 1.0) <= 0.35, (actual, pooled)


def test_discs_stay_off_open_borders_and_holes():
    """On the holed stela every disc lies on the uncarved surface, clear of any open edge."""
    m = family.build("stela_flat", "holes")
    out = extract_relief(m)
    V = np.asarray(out.points)
    F = np.asarray(out.faces).reshape(-1, 4)[:, 1:]
    E, ecount = edge_list(F, len(V), counts=True)
    mask = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    region = np.asarray(out.point_data[N.RELIEF_REGION])
    W = adjacency(E, len(V))
    border = np.zeros(len(V), dtype=bool)
    border[E[ecount == 1].ravel()] = True
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    per, rec = height_uncertainty(V, W, E, h, mask, region, float(np.mean(
        np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1))), grow_rings=2, grow_length=2.0,
        final_rings=1, final_length=0.5, border=border)
    assert len(per) == len(relief_table(out))
    assert all(d >= 8 for d in rec["discs"]), rec
    assert border.any() and len(rec["centres"]) == sum(rec["discs"])
    for c, r in rec["centres"]:
        d = np.linalg.norm(V - V[c], axis=1)
        # the disc itself: no open edge, no relief (and the relief's 2 growth rings) in it
        assert not (border & (d <= r)).any()
        assert not (mask & (d <= r)).any()
    # the same inputs give the same figures (a seeded draw of the centres)
    again, _ = height_uncertainty(V, W, E, h, mask, region, float(np.mean(
        np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1))), grow_rings=2, grow_length=2.0,
        final_rings=1, final_length=0.5, border=border)
    assert per == again
