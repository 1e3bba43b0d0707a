"""Rollouts: length errors on marked cylinders, cones and a rounded prism; time against project.

Usage::

    .venv/bin/python bench/rollout.py [--pixel 0.2] [--figures]

Builds the three inscribed surfaces of tests/core/test_rollout.py (0.6 mm deep pits of radius
2.5 mm at known positions), rolls each out (given axis) with the ``mark`` weight as layer, and
prints the largest relative error of the lengths between the marks' centroids along and around
the axis, the linear distortion off the marks, and the time of the rollout against
:func:`stelaevis.project` of the same mesh at the same pixel size (the baseline, same run).
Then the sample stela (``stela_closed``, prism-like, axis fitted) with its VAT blend.
``--figures`` writes docs/img/rollout_*.png.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np
import pyvista as pv
from scipy import ndimage

from stelaevis import synthetic

MARK_R, MARK_D = 2.5, 0.6


def tube(point_at, n_around, heights, marks, arc_at):
    """A tube through ``point_at(t, h)`` with round pits at the (arc, height) ``marks``."""
    t = np.arange(n_around) / n_around
    T, H = np.meshgrid(t, heights, indexing="ij")
    XY = point_at(T, H)
    P = np.stack([XY[0], XY[1], H], axis=-1).reshape(-1, 3)
    arc = arc_at(T, H).reshape(-1)
    per = float(arc_at(np.ones(1), H.reshape(-1)[:1])[0])
    w = np.zeros(len(P))
    for sa, ha in marks:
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
    F = np.concatenate([np.column_stack([a, b, b + 1]), np.column_stack([a, b + 1, a + 1])])
    mesh = pv.PolyData(P, np.column_stack([np.full(len(F), 3), F]).ravel())
    mesh.point_data["mark"] = w
    return mesh


def centroids(ro):
    m = np.nan_to_num(ro.layers["mark"], nan=0.0)
    lab, k = ndimage.label(m > 0.05)
    out = []
    for i in range(1, k + 1):
        r, c = ndimage.center_of_mass(np.where(lab == i, m, 0.0))
        out.append((ro.u0 + (c + 0.5) * ro.pixel, ro.v0 - (r + 0.5) * ro.pixel))
    return np.array(out)


def match(measured, predicted):
    d = np.linalg.norm(measured[None] - predicted[:, None], axis=2)
    return measured[np.argmin(d, axis=1)]


def pair_errors(c, pred, min_len=5.0):
    """Largest relative error of the pairwise differences along u (around) and v (along)."""
    worst = [0.0, 0.0]
    for i in range(len(pred)):
        for j in range(i + 1, len(pred)):
            for ax in (0, 1):
                true = pred[j, ax] - pred[i, ax]
                if abs(true) > min_len:
                    worst[ax] = max(worst[ax], abs((c[j, ax] - c[i, ax]) / true - 1))
    return worst


def main() -> None:
    import stelaevis
    from stelaevis import samples
    from stelaevis.measure.rollout import rollout

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pixel", type=float, default=0.2)
    ap.add_argument("--figures", action="store_true")
    args = ap.parse_args()
    p = args.pixel
    la = os.getloadavg()
    print(f"machine: {platform.platform()} | {os.cpu_count()} CPUs | load {la[0]:.1f} "
          "(shared with other jobs)")
    print("date:", time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    cases = []
    R = 30.0
    marks = ((20.0, -10.0), (60.0, -10.0), (60.0, 15.0), (130.0, 5.0))
    cyl = tube(lambda T, H: (R * np.cos(2 * np.pi * T), R * np.sin(2 * np.pi * T)),
               int(round(2 * math.pi * R / 0.4)), np.linspace(-30, 30, 151), marks,
               lambda T, H: 2 * np.pi * R * T)

    def pred_cyl(ro):
        t = np.array(marks)
        return np.column_stack([np.mod(t[:, 0] - R * math.radians(ro.seam_deg),
                                       2 * math.pi * R), t[:, 1]])
    cases.append(("cylinder R 30 mm", cyl, "cylinder", pred_cyl))

    a, b = 40.0, -0.32
    cm = ((15.0, -20.0), (15.0, 10.0), (90.0, 0.0), (160.0, -5.0))
    cone = tube(lambda T, H: ((a + b * H) * np.cos(2 * np.pi * T),
                              (a + b * H) * np.sin(2 * np.pi * T)), 628,
                np.linspace(-30, 30, 151),
                [(2 * np.pi * (a + b * h) * (s / (2 * np.pi * a)), h) for s, h in cm],
                lambda T, H: 2 * np.pi * (a + b * H) * T)

    def pred_cone(ro):
        k = math.sqrt(1 + b * b)
        sa = abs(b) / k
        th = np.array([s / a for s, _ in cm])
        h = np.array([hh for _, hh in cm])
        s_true = (a + b * h) * k / abs(b)
        psi = np.mod(th - math.radians(ro.seam_deg), 2 * math.pi) * sa - math.pi * sa
        # in (generator distance, arc at the mark's radius) coordinates
        return np.column_stack([s_true * np.sin(psi), np.sign(b) * s_true * np.cos(psi)])
    cases.append(("cone, half-angle 17.7°", cone, "cone", pred_cone))

    at, per, cum = synthetic.rounded_rectangle()
    pm = ((cum[2] + 10.0, -20.0), (cum[2] + 50.0, -20.0), (cum[3] + 4.0, 10.0),
          (cum[4] + 14.0, 25.0), (cum[6] + 30.0, 0.0))
    prism = tube(lambda T, H: at(T * per), int(round(per / 0.4)), np.linspace(-40, 40, 201),
                 pm, lambda T, H: T * per + 0 * H)

    def pred_prism(ro):
        dense = np.linspace(0.0, per, 200_001)
        x, y = at(dense)
        ang = np.mod(np.arctan2(y, x) - math.radians(ro.seam_deg), 2 * math.pi)
        s0 = dense[np.argmin(np.minimum(ang, 2 * math.pi - ang))]
        t = np.array(pm)
        return np.column_stack([np.mod(t[:, 0] - s0, per), t[:, 1]])
    cases.append(("rounded prism 80 x 40 mm, edges r 6 mm", prism, "prism", pred_prism))

    print()
    print("| surface | vertices | raster px | max error around | max error along | linear "
          "distortion off the marks: median / max | rollout s | project s | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    figs = []
    for label, mesh, kind, pred in cases:
        t0 = time.perf_counter()
        ro = rollout(mesh, surface=kind, pixel=p, layer="mark", axis_point=(0, 0, 0),
                     axis_direction=(0, 0, 1))
        t_ro = time.perf_counter() - t0
        t0 = time.perf_counter()
        stelaevis.project(mesh, pixel=p, sides="front", layer="mark")
        t_pr = time.perf_counter() - t0
        P = pred(ro)
        c = match(centroids(ro), P)
        if kind == "cone":
            # on the fan: along a generator (marks 0, 1 at one angle) and around (the arc at
            # the outer mark's radius, marks 0-2 and 2-3), from polar coordinates at the apex
            def polar(q):
                return np.hypot(q[:, 0], q[:, 1]), np.arctan2(q[:, 0], -q[:, 1])
            (sm, pm_), (st_, pt_) = polar(c), polar(P)
            along = abs(abs(sm[1] - sm[0]) / abs(st_[1] - st_[0]) - 1)
            around = max(abs(sm[j] * abs(pm_[j] - pm_[i]) / (st_[j] * abs(pt_[j] - pt_[i])) - 1)
                         for i, j in ((0, 2), (2, 3)))
            err = [around, along]
        else:
            err = pair_errors(c, P)
        flat = ro.mask & (np.nan_to_num(ro.layers["mark"]) == 0)
        lin = ro.linear[flat]
        print(f"| {label} | {mesh.n_points:,} | {ro.shape[1]} x {ro.shape[0]} | "
              f"{100 * err[0]:.3f} % | {100 * err[1]:.3f} % | {np.nanmedian(lin):.5f} / "
              f"{np.nanmax(lin):.5f} | {t_ro:.2f} | {t_pr:.2f} | {t_ro / t_pr:.2f} |")
        figs.append((label, ro))

    # the sample stela, prism-like, its VAT blend rolled out
    st = samples.load("stela_closed")
    t0 = time.perf_counter()
    stb = stelaevis.blend(st, layers="vat", radius=10.0)
    t_b = time.perf_counter() - t0
    t0 = time.perf_counter()
    ro = rollout(stb, pixel=1.0, layer=["blend", "carved_mask"])
    t_ro = time.perf_counter() - t0
    t0 = time.perf_counter()
    stelaevis.project(stb, pixel=1.0, sides="four", layer="blend")
    t_pr = time.perf_counter() - t0
    lin = ro.linear[ro.mask]
    print()
    print(f"stela_closed ({st.n_points:,} vertices): surface {ro.surface}, axis "
          f"{ro.parameters['axis'].split(' (')[0]}, seam {ro.seam_deg:.1f}°, perimeter "
          f"{ro.reference['perimeter']:.1f} mm, raster {ro.shape[1]} x {ro.shape[0]} at 1 mm; "
          f"linear distortion median {np.nanmedian(lin):.4f}, P95 {np.nanpercentile(lin, 95):.4f}; "
          f"rollout {t_ro:.2f} s, 4 projected sides {t_pr:.2f} s (ratio {t_ro / t_pr:.2f}); "
          f"VAT blend {t_b:.1f} s")
    # the front face's width on the rollout: the columns that see the front (+z normal)
    V = np.asarray(stb.points)
    fc = ro.face[ro.mask]
    Fa = stb.faces.reshape(-1, 4)[:, 1:]
    n = np.cross(V[Fa[:, 1]] - V[Fa[:, 0]], V[Fa[:, 2]] - V[Fa[:, 0]])
    front = n[:, 2] / np.linalg.norm(n, axis=1) > 0.9
    cols = np.nonzero((np.isin(ro.face, np.nonzero(front)[0])).mean(axis=0) > 0.5)[0]
    print(f"front face on the rollout: {len(cols) * ro.pixel:.1f} mm wide (the design: 300 mm; "
          f"{len(fc):,} pixels on the rollout)")
    figs.append(("stela_closed, VAT blend", ro))
    if args.figures:
        _figures(figs)


def _figures(figs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs("docs/img", exist_ok=True)
    for label, ro in figs:
        name = label.split(",")[0].split(" ")[0].replace("_", "-")
        lay = "blend" if "blend" in ro.layers else "mark"
        fig, axes = plt.subplots(2, 1, figsize=(12, 7 if ro.shape[1] > 2 * ro.shape[0] else 10))
        ext = (ro.u0, ro.u0 + ro.shape[1] * ro.pixel, ro.v0 - ro.shape[0] * ro.pixel, ro.v0)
        img = np.where(ro.mask, ro.layers[lay], np.nan)
        if lay == "mark":
            from stelaevis.documents.colour import hillshade
            img = np.where(ro.mask, hillshade(np.nan_to_num(ro.dem), ro.pixel, ro.mask) / 255.0,
                           np.nan)
        axes[0].imshow(img, cmap="gray", extent=ext, vmin=0, vmax=1)
        axes[0].set_title(f"{label}: rollout ({ro.surface}, seam {ro.seam_deg:.0f}°), "
                          f"{'VAT blend' if lay == 'blend' else 'relief (hillshade)'}; mm")
        im = axes[1].imshow(np.where(ro.mask, (ro.linear - 1) * 100, np.nan), cmap="magma_r",
                            extent=ext, vmin=0, vmax=5)
        axes[1].set_title("linear distortion, % (max(σ1, 1/σ2) − 1 per triangle)")
        fig.colorbar(im, ax=axes[1], shrink=0.8)
        fig.tight_layout()
        path = f"docs/img/rollout_{name}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        print("wrote", path)


if __name__ == "__main__":
    main()
