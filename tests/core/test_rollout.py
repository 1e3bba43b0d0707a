"""Rollouts (stelaevis.measure.rollout) of cylinders, cones and a rounded prism with inscriptions.

Each synthetic surface carries marks (0.6 mm deep round pits, radius 2.5 mm) at known positions
along and around the axis, and a per-vertex ``mark`` weight that is rolled out with it; the
marks' centroids in the raster give the developed lengths, compared with the true lengths
within 0.5 % (the issue's bound). The centroid of a pit sampled at p = 0.2 mm is located to
about p/10 (symmetric weights), so a 40 mm length is measured to ~0.05 %: the bound is ~10 x
the measuring error, and far below what a wrong development gives (a cone developed as a
cylinder is off by 1 - cos(alpha) = 5 % at alpha = 18°; a prism developed by its angle, not its
arc length, by 10 % and more).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import pyvista as pv
from scipy import ndimage

from stelaevis import synthetic as S
from stelaevis._core.errors import InvalidParameterError
from stelaevis.measure.rollout import Rollout, rollout

PIXEL = 0.2
MARK_R, MARK_D = 2.5, 0.6
REL = 0.005                      # the bound on lengths along and around the axis


def _tube(point_at, n_around: int, heights: np.ndarray, marks, arc_at):
    """A tube from ``point_at(t, h) -> (x, y)`` (t in [0, 1), counter-clockwise), open ends.

    ``marks`` are (arc mm, height mm) on the design surface; ``arc_at(t, h)`` the arc length at
    (t, h). Vertices inside a mark move inward along the section normal by MARK_D·w,
    w = cos²(π d / 2R_m).
    """
    t = np.arange(n_around) / n_around
    T, H = np.meshgrid(t, heights, indexing="ij")
    XY = point_at(T, H)
    P = np.stack([XY[0], XY[1], H], axis=-1).reshape(-1, 3)
    arc = arc_at(T, H).reshape(-1)
    per = arc_at(np.ones(1), H.reshape(-1)[:1])[0]
    w = np.zeros(len(P))
    for (sa, ha) in marks:
        da = np.abs(arc - sa)
        da = np.minimum(da, per - da)
        d = np.hypot(da, P[:, 2] - ha)
        w = np.maximum(w, np.where(d < MARK_R, np.cos(np.pi * d / (2 * MARK_R)) ** 2, 0.0))
    # cut along the section's normal (in the plane across the axis), as a carver cuts
    ring = XY[0], XY[1]
    tx = (np.roll(ring[0], -1, axis=0) - np.roll(ring[0], 1, axis=0)).reshape(-1)
    ty = (np.roll(ring[1], -1, axis=0) - np.roll(ring[1], 1, axis=0)).reshape(-1)
    nrm = np.column_stack([ty, -tx]) / np.hypot(tx, ty)[:, None]   # outward of a ccw ring
    P[:, :2] -= (MARK_D * w)[:, None] * nrm
    nh = len(heights)
    i, j = np.meshgrid(np.arange(n_around), np.arange(nh - 1), indexing="ij")
    a = (i * nh + j).ravel()
    b = (((i + 1) % n_around) * nh + j).ravel()
    c, d_ = b + 1, a + 1
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d_])])
    mesh = pv.PolyData(P, np.column_stack([np.full(len(F), 3), F]).ravel())
    mesh.point_data["mark"] = w
    return mesh


def _centroids(ro: Rollout, count: int) -> np.ndarray:
    """(u, v) mm of the marks' weighted centroids."""
    m = np.nan_to_num(ro.layers["mark"], nan=0.0)
    lab, k = ndimage.label(m > 0.05)
    assert k == count, f"{k} marks in the rollout, {count} expected (a seam through one?)"
    out = []
    for i in range(1, k + 1):
        wgt = np.where(lab == i, m, 0.0)
        r, c = ndimage.center_of_mass(wgt)
        out.append((ro.u0 + (c + 0.5) * ro.pixel, ro.v0 - (r + 0.5) * ro.pixel))
    return np.array(out)


def _match(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """The measured centroids in the order of the predicted positions (nearest each)."""
    d = np.linalg.norm(measured[None, :, :] - predicted[:, None, :], axis=2)
    order = np.argmin(d, axis=1)
    assert len(set(order.tolist())) == len(predicted)
    return measured[order]


def _cylinder(R=30.0, height=60.0, marks=((20.0, -10.0), (60.0, -10.0), (60.0, 15.0),
                                          (130.0, 5.0))):
    n = int(round(2 * math.pi * R / 0.4))
    return _tube(lambda T, H: (R * np.cos(2 * np.pi * T), R * np.sin(2 * np.pi * T)), n,
                 np.linspace(-height / 2, height / 2, int(height / 0.4) + 1), marks,
                 lambda T, H: 2 * np.pi * R * T), marks


def test_cylinder_lengths_along_and_around():
    mesh, marks = _cylinder()
    ro = rollout(mesh, surface="cylinder", pixel=PIXEL, layer="mark",
                 axis_point=(0, 0, 0), axis_direction=(0, 0, 1))
    assert ro.reference["radius"] == pytest.approx(30.0, rel=1e-6)
    R = 30.0
    true = np.array(marks)
    pred = np.column_stack([np.mod(true[:, 0] - R * math.radians(ro.seam_deg),
                                   2 * math.pi * R), true[:, 1]])
    c = _match(_centroids(ro, len(marks)), pred)
    assert np.abs(c - pred).max() < 0.1             # mm: the marks where they should be
    # the seam: in the middle of the longest blank stretch (marks end at 132.5, start at 17.5)
    seam_arc = R * math.radians(ro.seam_deg)
    assert seam_arc == pytest.approx((132.5 + 17.5 + 2 * math.pi * R) / 2, abs=3.0)
    for i in range(len(marks)):
        for j in range(i + 1, len(marks)):
            for ax in (0, 1):
                if abs(pred[j, ax] - pred[i, ax]) > 5:
                    assert c[j, ax] - c[i, ax] == pytest.approx(pred[j, ax] - pred[i, ax],
                                                                rel=REL), (i, j, ax)
    # a tube of chords: the linear distortion is 1 + O((edge/R)²) (here 1 + 1.5e-5) off the
    # marks; the pits' walls are steeper than the reference, so they are shortened there
    flat = ro.mask & (np.nan_to_num(ro.layers["mark"]) == 0)
    assert np.nanmax(ro.linear[flat]) < 1.001 and np.nanmin(ro.areal[flat]) > 0.999
    assert np.nanmax(ro.linear[ro.mask & ~flat]) > 1.01
    assert ro.mask.mean() > 0.95


def test_cylinder_fitted_axis_closed_with_holes_and_seam():
    mesh = S.cylinder(R=25.0, height=50.0, spacing=0.5, capped=True, noise=0.01)
    mesh = S.punch_holes(mesh, [(25.0, 0.0, 25.0)], 4.0)
    P = np.asarray(mesh.points)
    mesh.point_data["z"] = P[:, 2].copy()
    ro = rollout(mesh, pixel=0.5, layer="z", max_stretch=1.05)
    assert ro.surface == "cylinder"
    assert ro.reference["radius"] == pytest.approx(25.0, abs=0.02)
    assert abs(abs(ro.axis_direction[2]) - 1) < 1e-4
    # the layer along the axis: z is the image's v (up) up to the axis point's height
    rows = np.nonzero(ro.mask.any(axis=1))[0]
    z = ro.layers["z"]
    zz = np.nanmedian(z[rows[len(rows) // 2]])
    v = ro.v0 - (rows[len(rows) // 2] + 0.5) * ro.pixel
    assert zz == pytest.approx(ro.axis_point[2] + v * ro.axis_direction[2], abs=0.3)
    assert np.nanmax(ro.linear) <= 1.05


def test_cone_lengths_along_and_around():
    a, b = 40.0, -0.32                    # radius 40 at h = 0, half-angle atan(0.32) = 17.7°
    heights = np.linspace(-30.0, 30.0, 151)
    marks = ((15.0, -20.0), (15.0, 10.0), (90.0, 0.0), (160.0, -5.0))

    def arc(T, H):
        return 2 * np.pi * (a + b * H) * T

    def marks_arc():          # the marks are placed at an angle, given here by arc at h = 0
        return [(2 * np.pi * (a + b * h) * (s / (2 * np.pi * a)), h) for s, h in marks]

    mesh = _tube(lambda T, H: ((a + b * H) * np.cos(2 * np.pi * T),
                               (a + b * H) * np.sin(2 * np.pi * T)),
                 628, heights, marks_arc(), arc)
    ro = rollout(mesh, surface="auto", pixel=PIXEL, layer="mark",
                 axis_point=(0, 0, 0), axis_direction=(0, 0, 1))
    assert ro.surface == "cone"
    assert ro.reference["half_angle_deg"] == pytest.approx(math.degrees(math.atan(0.32)),
                                                           abs=0.01)
    k = math.sqrt(1 + b * b)
    sa = abs(b) / k
    th = np.array([sm / a for sm, _ in marks])     # the marks' angles
    h = np.array([hh for _, hh in marks])
    s_true = (a + b * h) * k / abs(b)              # generator distance from the apex
    psi = np.mod(th - math.radians(ro.seam_deg), 2 * math.pi) * sa - math.pi * sa
    pred = np.column_stack([s_true * np.sin(psi), np.sign(b) * s_true * np.cos(psi)])
    c = _match(_centroids(ro, len(marks)), pred)
    assert np.abs(c - pred).max() < 0.1
    s_m = np.hypot(c[:, 0], c[:, 1])               # the apex is the developed origin
    psi_m = np.arctan2(c[:, 0], np.sign(b) * c[:, 1])
    # along a generator: the two marks at the same angle, 30 mm apart in height
    assert abs(s_m[1] - s_m[0]) == pytest.approx(30.0 * k, rel=REL)
    # around: the arc at the radius of the mark, between marks at different angles
    for i, j in ((0, 2), (2, 3)):
        arc_true = (a + b * h[j]) * abs(np.mod(th[j] - math.radians(ro.seam_deg), 2 * math.pi)
                                        - np.mod(th[i] - math.radians(ro.seam_deg),
                                                 2 * math.pi))
        arc_meas = s_m[j] * abs(psi_m[j] - psi_m[i])
        assert arc_meas == pytest.approx(arc_true, rel=REL), (i, j)
    flat = ro.mask & (np.nan_to_num(ro.layers["mark"]) == 0)
    assert np.nanmax(ro.linear[flat]) < 1.002


def test_rounded_prism_lengths_on_its_developed_faces():
    at, per, cum = S.rounded_rectangle()
    heights = np.linspace(-40.0, 40.0, 201)
    n = int(round(per / 0.4))
    # marks: two on the wide face, one on a rounded edge, one on the narrow face, at heights
    marks = ((cum[2] + 10.0, -20.0), (cum[2] + 50.0, -20.0), (cum[3] + 4.0, 10.0),
             (cum[4] + 14.0, 25.0), (cum[6] + 30.0, 0.0))
    mesh = _tube(lambda T, H: at(T * per), n, heights, marks,
                 lambda T, H: T * per + 0 * H)
    ro = rollout(mesh, surface="auto", pixel=PIXEL, layer="mark",
                 axis_point=(0, 0, 0), axis_direction=(0, 0, 1))
    assert ro.surface == "prism"
    assert ro.reference["perimeter"] == pytest.approx(per, rel=1e-3)
    # the arc length of the contour at the seam's angle (the contour is star-shaped)
    dense = np.linspace(0.0, per, 200_001)
    x, y = at(dense)
    ang = np.mod(np.arctan2(y, x) - math.radians(ro.seam_deg), 2 * math.pi)
    s_seam = dense[np.argmin(np.minimum(ang, 2 * math.pi - ang))]
    true = np.array(marks)
    pred = np.column_stack([np.mod(true[:, 0] - s_seam, per), true[:, 1]])
    c = _match(_centroids(ro, len(marks)), pred)
    assert np.abs(c - pred).max() < 0.15
    for i in range(len(marks)):
        for j in range(i + 1, len(marks)):
            for ax in (0, 1):
                if abs(pred[j, ax] - pred[i, ax]) > 5:
                    assert c[j, ax] - c[i, ax] == pytest.approx(pred[j, ax] - pred[i, ax],
                                                                rel=REL), (i, j, ax)
    # the developed faces: flat parts at scale 1, the chords of the rounded edges near it
    assert np.nanpercentile(ro.linear, 50) < 1.001


def test_errors_and_save(tmp_path):
    mesh, _ = _cylinder()
    with pytest.raises(InvalidParameterError, match="surface"):
        rollout(mesh, surface="sphere")
    with pytest.raises(InvalidParameterError, match="positive"):
        rollout(mesh, pixel=0)
    with pytest.raises(InvalidParameterError, match="max_stretch"):
        rollout(mesh, max_stretch=0.5)
    with pytest.raises(InvalidParameterError, match="both axis_point"):
        rollout(mesh, axis_point=(0, 0, 0))
    with pytest.raises(InvalidParameterError, match="not a point array"):
        rollout(mesh, layer="nope")
    ro = mesh.stelaevis.rollout(pixel=1.0, layer="mark", axis_point=(0, 0, 0),
                                axis_direction=(0, 0, 1), seam=45.0)       # the accessor
    assert ro.seam_deg == pytest.approx(45.0)
    files = ro.save(tmp_path, "cyl", layer="mark")
    names = sorted(p.rsplit("/", 1)[-1] for p in files)
    assert "cyl_rollout_linear_distortion.tif" in names and "cyl_rollout.json" in names
    import json
    meta = json.loads((tmp_path / "cyl_rollout.json").read_text())
    assert meta["rollout"]["surface"] == "cylinder" and meta["pixel_size_mm"] == 1.0
    # a point maps to its pixel
    r, col = ro.pixel_of((30.0 * math.cos(math.radians(90)), 30.0 * math.sin(math.radians(90)),
                          0.0))
    u = ro.u0 + (col + 0.5) * ro.pixel
    assert u == pytest.approx(30.0 * math.radians(90 - 45), abs=ro.pixel)
