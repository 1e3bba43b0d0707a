"""Repeat the Part II comparison on the sample stela: every method at r = 10 mm.

Usage::

    .venv/bin/python bench/paper_comparison.py [--variant open] [--samples 200]
                                               [--lights 1024] [--study-every 10]

Prints (markdown):

1. W1 between carved and uncarved vertices of the standardised values (Part II §2.3 (i)) and
   of their spatial variability (inverse-distance-weighted variance within r, §2.3 (ii)), for
   each method, on the reliable vertices (``open_border == 0``).
2. The sampling study of VO: mean absolute error of 10 and 100 chords against 1000 (the paper
   found 0.027 and 0.011), on every ``--study-every``-th reliable vertex.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def main() -> None:
    from stelaevis import samples
    from stelaevis._core import meshutil
    from stelaevis._core import names as N
    from stelaevis.evaluate import spatial_variability, wasserstein
    from stelaevis.occlusion import ambient as O

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="open", choices=["open", "closed"])
    ap.add_argument("--radius", type=float, default=10.0)
    ap.add_argument("--samples", type=int, default=200, help="paper's comparison preset")
    ap.add_argument("--lights", type=int, default=1024)
    ap.add_argument("--study-every", type=int, default=10)
    ap.add_argument("--exact", action="store_true", help="also exact VO (stelaevis.occlusion)")
    args = ap.parse_args()
    la = os.getloadavg()
    print(f"machine: {platform.platform()} | {os.cpu_count()} CPUs | load {la[0]:.1f} "
          f"(shared with other jobs)")
    print("date:", time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    mesh = samples.load(f"stela_{args.variant}")
    V, F = meshutil.triangles(mesh)
    carved = mesh.point_data[N.CARVED_MASK].astype(bool)
    r = args.radius
    print(f"stela_{args.variant}: {len(V):,} vertices, r = {r} mm, {args.samples} samples, "
          f"{args.lights} lights, mean edge {meshutil.mean_edge_length(V, F):.2f} mm")
    methods = list(O.METHODS)
    rows = []
    reliable = None
    for m in methods:
        t = time.perf_counter()
        out = O.ambient_occlusion(mesh, method=m, radius=r, samples=args.samples,
                                  lights=args.lights, grey=False)
        dt = time.perf_counter() - t
        vals = np.asarray(out.point_data[O.ARRAY_NAMES[m]], dtype=float)
        if reliable is None:
            reliable = np.asarray(out.point_data[N.OPEN_BORDER]) == 0
            if args.variant == "closed" and "front_face" in mesh.point_data:
                # the paper evaluates the carved face, not the back of the block
                reliable &= mesh.point_data["front_face"].astype(bool)
            print(f"evaluated vertices: {int(reliable.sum()):,} "
                  f"({int((reliable & carved).sum()):,} carved)")
        w_ao = wasserstein(vals, carved, reliable=reliable)
        var = spatial_variability(V, vals, r)
        w_var = wasserstein(var, carved, reliable=reliable)
        rows.append((m, w_ao, w_var, dt))
        print(f"  {m:20s} W1(AO) {w_ao:.3f}  W1(variability) {w_var:.3f}  ({dt:.1f} s)",
              flush=True)
        if m == "vo":
            # the same chords as the free fraction f = VO / (1 + VO) in [0, 1]: W1 of
            # standardised values is not invariant under this monotone map, and the ratio's
            # long convex tail widens its standard deviation
            f = np.asarray(out.point_data[N.VO_FRACTION], dtype=float)
            rows.append(("vo_fraction", wasserstein(f, carved, reliable=reliable),
                         wasserstein(spatial_variability(V, f, r), carved, reliable=reliable),
                         dt))
            print(f"  {'vo_fraction':20s} W1(AO) {rows[-1][1]:.3f}  "
                  f"W1(variability) {rows[-1][2]:.3f}", flush=True)
    if args.exact:
        try:
            t = time.perf_counter()
            out = O.ambient_occlusion(mesh, method="vo_exact", radius=r, grey=False)
            dt = time.perf_counter() - t
            vals = np.asarray(out.point_data[N.VO], float)
            rows.append(("vo (exact)", wasserstein(vals, carved, reliable=reliable),
                         wasserstein(spatial_variability(V, vals, r), carved,
                                     reliable=reliable), dt))
        except Exception as exc:  # noqa: BLE001 - optional row
            print("exact VO unavailable:", exc)
    print("\n| method | W1 (AO) | W1 (AO variability) | time (s) |")
    print("|---|---:|---:|---:|")
    for m, a, b, dt in sorted(rows, key=lambda x: -x[1]):
        print(f"| {m} | {a:.3f} | {b:.3f} | {dt:.1f} |")
    best = max(rows, key=lambda x: x[1])[0]
    print(f"\nbest separation (W1 of AO): {best}")

    # sampling study -------------------------------------------------------------------------
    sel = np.flatnonzero(reliable)[:: args.study_every]
    normals = O.best_fit_frames(V, F, r)[0]
    ref = O.volumetric_obscurance(V, F, r, 1000, normals=normals, vertices=sel, seed=1)
    print(f"\nsampling study on {len(sel):,} vertices (reference: 1000 chords, another seed)")
    print("| chords | MAE of VO vs 1000 | MAE of free fraction | paper (VO) |")
    print("|---:|---:|---:|---:|")
    for n, paper in ((10, 0.027), (100, 0.011), (16, None), (200, None)):
        est = O.volumetric_obscurance(V, F, r, n, normals=normals, vertices=sel)
        fin = np.isfinite(est["vo"]) & np.isfinite(ref["vo"])
        mae = np.mean(np.abs(est["vo"][fin] - ref["vo"][fin]))
        maef = np.mean(np.abs(est["vo_fraction"] - ref["vo_fraction"]))
        print(f"| {n} | {mae:.4f} | {maef:.4f} | {paper if paper else '-'} |")


if __name__ == "__main__":
    main()
