"""The plateau test on the coarse graph against the test on the mesh (issue 14).

Run: ``python bench/relief_plateau_coarse.py [--members stela_wide] [--variants open,holes,closed]
[--big]``. Each extraction runs with ``plateaus=True``; at the plateau test the same pipeline
state is tested twice, on the mesh (``PLATEAU_COARSE = 0``, the baseline) and on the coarse graph
(the default), in one process, each timed (CPU, ``time.process_time``); the rest of the
extraction goes on with the coarse test's result. Printed per candidate: its median heights per
scale in base scatters both ways and their difference, and which are kept either way.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from stelaevis import family
from stelaevis.relief import extract_relief, relief_info
from stelaevis.relief import extraction as X


def _iou(a, b):
    return float((a & b).sum() / max((a | b).sum(), 1))


def run(mesh, label):
    """One extraction with both tests; prints the comparison, returns the IoU."""
    orig = X._plateau_regions
    got = {}

    def both(*args, **kw):
        share = X.PLATEAU_COARSE
        try:
            X.PLATEAU_COARSE = 0.0
            c0 = time.process_time()
            full = orig(*args, **kw)
            got["full_cpu"] = time.process_time() - c0
        finally:
            X.PLATEAU_COARSE = share
        c0 = time.process_time()
        coarse = orig(*args, **kw)
        got["coarse_cpu"] = time.process_time() - c0
        got["full"], got["coarse"] = full[2], coarse[2]
        return coarse

    X._plateau_regions = both
    try:
        c0 = time.process_time()
        out = extract_relief(mesh, plateaus=True)
        cpu = time.process_time() - c0
    finally:
        X._plateau_regions = orig
    truth = np.asarray(mesh.point_data["true_relief_mask"]).astype(bool)
    mask = np.asarray(out.point_data["relief_mask"]).astype(bool)
    info = relief_info(out)
    rf, rc = got.get("full"), got.get("coarse")
    print(f"{label}: {mesh.n_points} vertices, sigma_B {info['base_scale_mm']:.1f} mm, IoU "
          f"{_iou(mask, truth):.3f} (coarse test), extraction {cpu:.1f} s CPU (both tests in it)")
    if rf is None:
        print("  plateau test not run")
        return mask
    print(f"  test on the mesh {got['full_cpu']:.2f} s CPU, on the coarse graph "
          f"{got['coarse_cpu']:.2f} s CPU (clusters {rc.get('coarse_clusters')}); candidates "
          f"{rf.get('candidates')} / {rc.get('candidates')}, testable {rf.get('testable')} / "
          f"{rc.get('testable')}, kept {rf.get('kept')} / {rc.get('kept')}")
    Hf = np.array(rf.get("heights_in_scatters") or [], dtype=float)
    Hc = np.array(rc.get("heights_in_scatters") or [], dtype=float)
    if Hf.shape == Hc.shape and Hf.size:
        d = np.abs(Hc - Hf)
        top = [float(np.nanmax(c)) if np.isfinite(c).any() else None for c in d.T]
        print(f"  max |coarse - mesh| per scale (scatters): {top}"
              f"; kept the same: {rf.get('kept_candidates') == rc.get('kept_candidates')}")
        for i in range(len(Hf)):
            print(f"   cand {i}: area {rf['area_mm2'][i]:.0f} mm², mesh {np.round(Hf[i], 3)}, "
                  f"coarse {np.round(Hc[i], 3)}, kept {rf['kept_candidates'][i]} / "
                  f"{rc['kept_candidates'][i]}")
    else:
        print(f"  different candidates: mesh {Hf.shape}, coarse {Hc.shape}; areas "
              f"{rf.get('area_mm2')} / {rc.get('area_mm2')}")
    return mask


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="stela_wide")
    ap.add_argument("--variants", default="open,holes,closed")
    ap.add_argument("--big", action="store_true")
    ap.add_argument("--share", type=float, default=None,
                    help="PLATEAU_COARSE (the clusters' width in vertex scales)")
    args = ap.parse_args(argv)
    if args.share is not None:
        X.PLATEAU_COARSE = args.share
    print(f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, PLATEAU_COARSE "
          f"{X.PLATEAU_COARSE}, load "
          f"{os.getloadavg()[0]:.1f}, {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}")
    for name in [m for m in args.members.split(",") if m and m != "none"]:
        for v in args.variants.split(","):
            run(family.build(name, v), f"{name} {v}")
    if args.big:
        run(family.build("stela_wavy", "open", scale=4.0, spacing=1.4), "big stela_wavy x4")
    print(f"load {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
