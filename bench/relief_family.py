"""Relief extraction with its defaults on the whole test family (issue 14).

For every member of :mod:`stelaevis.family` and every variant (open, holes, closed) it runs
``extract_relief`` with the defaults (the data-chosen base scale) and, as the baseline measured
in the same run, the former defaults (base scale 8 mm or 1/20 of the diagonal, the D.o.R. mixture
cut, ``method="mixture"``), and prints
IoU, precision, recall by true-depth band, the median height error on carvings deeper than
1 mm (with, in brackets, the median over the same vertices of their regions' reported
``height_uncertainty_mm``), the closed-vs-open figures on the carved face, the chosen scale
and the time per member.

Run: ``python bench/relief_family.py [--members a,b|none] [--variants open,closed] [--big]``
(``--jobs 2`` runs two members at once; ``--big`` adds a 1 M vertex member: ``stela_wavy``
at scale 4, spacing 1.4 mm: 1.2 x 1.6 m, run with the defaults, the baseline and
``third_pass=False``; ``--no-plateaus`` runs every member and the 1 M one with
``plateaus=False``, the defaults before 0.3.9, instead of the defaults).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
import warnings

import numpy as np

from stelaevis import family
from stelaevis._core import names as N
from stelaevis.relief import extract_relief, relief_info, relief_table

BANDS = ((0.0, 0.5), (0.5, 1.5), (1.5, 2.5), (2.5, np.inf))


def score(mesh, out, sel=None):
    """IoU, precision, recall, recall per |true height| band, median height error (> 1 mm)."""
    t = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    p = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    th = np.asarray(mesh.point_data[N.TRUE_HEIGHT])
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    if sel is not None:
        t, p, th, h = t[sel], p[sel], th[sel], h[sel]
    inter, union = int((t & p).sum()), int((t | p).sum())
    a = np.abs(th)
    bands = []
    for lo, hi in BANDS:
        b = t & (a > lo) & (a <= hi)
        bands.append(float((p & b).sum() / b.sum()) if b.any() else float("nan"))
    deep = a > 1.0
    # the reported uncertainty (each region's height_uncertainty_mm) at the same vertices
    reg = np.asarray(out.point_data[N.RELIEF_REGION])
    reg = reg if sel is None else reg[sel]
    unc = np.full(len(reg), np.nan)
    for r, row in enumerate(relief_table(out)):
        if row.get("height_uncertainty_mm") is not None:
            unc[reg == r] = row["height_uncertainty_mm"]
    du = unc[deep & (reg >= 0)]
    du = du[np.isfinite(du)]
    return {"iou": inter / union if union else 1.0,
            "height_unc": float(np.median(du)) if len(du) else float("nan"),
            "precision": inter / p.sum() if p.any() else float("nan"),
            "recall": inter / t.sum() if t.any() else float("nan"),
            "bands": bands,
            "height_err": float(np.median(np.abs(h[deep] - th[deep]))) if deep.any()
            else float("nan")}


def off_face(mesh, out):
    """False relief off a closed member's face: ``(all, apart)`` vertex counts.

    ``all``: the vertices outside the open scan's face (``front_index`` < 0) marked relief
    where the truth has none; on a member carved on more than one face (``deer_stone``) these
    include the outline of the other faces' carvings: vertices of true depth under the truth's
    level that share a mesh edge with a true relief vertex, which on the face itself count
    against precision only. ``apart``: those that share no mesh edge with any true relief
    vertex (relief where nothing is carved within one vertex spacing).
    """
    truth = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    fi = np.asarray(mesh.point_data[family.FRONT_INDEX])
    bad = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool) & (fi < 0) & ~truth
    F = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    near = np.zeros(len(truth), dtype=bool)
    near[E[truth[E[:, 0]], 1]] = True
    near[E[truth[E[:, 1]], 0]] = True
    return int(bad.sum()), int((bad & ~near).sum())


def _run(mesh, **kw):
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = extract_relief(mesh, **kw)
    return out, time.perf_counter() - t0


def _old_scale(mesh):
    d = float(np.linalg.norm(np.ptp(np.asarray(mesh.points), axis=0)))
    return min(8.0, d / 20.0)


def member_rows(name, variants, baseline=True, kw=None):
    """The table rows of one member (each variant, then closed vs open), as printed."""
    rows = []
    opened = {}
    for var in variants:
        mesh = family.build(name, var)
        c0 = time.process_time()
        out, dt = _run(mesh, **(kw or {}))
        cpu = time.process_time() - c0
        sc = score(mesh, out)
        info = relief_info(out)
        row = (f"| {name} | {var} | {mesh.n_points} | {info['base_scale_mm']:.1f} | "
               f"{sc['iou']:.3f} | {sc['precision']:.3f} | {sc['recall']:.3f} | "
               + "/".join("-" if np.isnan(b) else f"{b:.2f}" for b in sc["bands"])
               + f" | {sc['height_err']:.3f} ({sc['height_unc']:.3f}) | {dt:.1f} "
               f"({cpu:.1f} CPU) |")
        if baseline:
            s_old = _old_scale(mesh)
            out_b, dt_b = _run(mesh, base_scale=s_old, method="mixture")
            row += f" {s_old:.1f} | {score(mesh, out_b)['iou']:.3f} | {dt_b:.1f} |"
        else:
            row += " | | |"
        rows.append(row)
        if var == "open":
            opened[name] = (mesh, out)
        if var == "closed" and name in opened:
            fi = np.asarray(mesh.point_data[family.FRONT_INDEX])
            on = fi >= 0
            mo, oo = opened[name]
            po = np.asarray(oo.point_data[N.RELIEF_MASK]).astype(bool)[fi[on]]
            pc = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)[on]
            union = (po | pc).sum()
            agree = (po & pc).sum() / union if union else 1.0
            dh = np.median(np.abs(np.asarray(oo.point_data[N.RELIEF_HEIGHT])[fi[on]]
                                  - np.asarray(out.point_data[N.RELIEF_HEIGHT])[on]))
            false_off, apart = off_face(mesh, out)
            rows.append(f"|   closed vs open ({name}) | mask IoU {agree:.3f} | median |Δh| "
                        f"{dh:.3f} mm | false relief off the face: {false_off} vertices "
                        f"({apart} not next to true relief) |")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default=",".join(family.names()))
    ap.add_argument("--variants", default="open,holes,closed")
    ap.add_argument("--big", action="store_true")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--no-plateaus", action="store_true",
                    help="plateaus=False (without the wide shallow plateaus' test, the "
                         "defaults before 0.3.9) instead of the defaults")
    ap.add_argument("--jobs", type=int, default=1,
                    help="members run in this many processes at once (times then share the "
                         "CPUs: compare the CPU column)")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
          f"load {load[0]:.1f} (shared machine)")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
          f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    print("| member | variant | vertices | σ_B auto (mm) | IoU | P | R | R 0-0.5/0.5-1.5/"
          "1.5-2.5/>2.5 | height err >1 mm (reported uncertainty) | time (s, wall (CPU)) | "
          "baseline σ_B | baseline IoU | baseline time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    members = [] if args.members == "none" else args.members.split(",")
    variants = args.variants.split(",")
    kw = {"plateaus": False} if args.no_plateaus else {}
    if kw:
        print("extract_relief with plateaus=False")
    if args.jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.jobs) as pool:
            for rows in pool.map(member_rows, members, [variants] * len(members),
                                 [not args.no_baseline] * len(members), [kw] * len(members)):
                print("\n".join(rows), flush=True)
    else:
        for name in members:
            for row in member_rows(name, variants, not args.no_baseline, kw):
                print(row, flush=True)
    if args.big:
        mesh = family.build("stela_wavy", "open", scale=4.0, spacing=1.4)
        c0 = time.process_time()
        out, dt = _run(mesh, **kw)
        cpu = time.process_time() - c0
        sc = score(mesh, out)
        s_old = _old_scale(mesh)
        c0 = time.process_time()
        _, dt_b = _run(mesh, base_scale=s_old, two_pass=False, adaptive=False)
        cpu_b = time.process_time() - c0
        print(f"big: stela_wavy x4 at 1.4 mm, {mesh.n_points} vertices: {dt:.1f} s, {cpu:.1f} s "
              f"CPU (IoU {sc['iou']:.3f}, σ_B {relief_info(out)['base_scale_mm']:.1f} mm); "
              f"baseline one pass at a fixed {s_old:.1f} mm: {dt_b:.1f} s, {cpu_b:.1f} s CPU; "
              f"ratio {dt / dt_b:.2f} (CPU {cpu / cpu_b:.2f}); load "
              f"{os.getloadavg()[0]:.1f} after", flush=True)
        # the defaults without their third base pass (third_pass=False), same mesh, same run
        c0 = time.process_time()
        out3, dt3 = _run(mesh, third_pass=False)
        cpu3 = time.process_time() - c0
        sc3 = score(mesh, out3)
        print(f"big, third_pass=False: {dt3:.1f} s, {cpu3:.1f} s CPU (IoU {sc3['iou']:.3f}, "
              f"height err {sc3['height_err']:.3f} mm against {sc['height_err']:.3f} with it); "
              f"ratio to the baseline {dt3 / dt_b:.2f} (CPU {cpu3 / cpu_b:.2f}); load "
              f"{os.getloadavg()[0]:.1f} after", flush=True)


if __name__ == "__main__":
    main()
