"""Relief extraction's steadiness under added scan noise (issue 14, the noise-seeded cut).

For each variant of a family member (default ``rock_panel``: open, holes, closed) it runs
``extract_relief`` with the defaults on the member as generated (the baseline, measured in the
same run) and on copies with i.i.d. Gaussian noise of the given SDs added along the vertex
normals (two numpy seeds each), and prints the mask IoU against the truth and against the
unperturbed extraction (the ratio asked for: how much of the unperturbed cut survives), the
seed level used (``relief_info["hysteresis"]["seed_level"]``) and the time per run.

Run: ``python bench/relief_noise_robustness.py [--member rock_panel] [--variants open,holes,closed]
[--noise 0,0.005,0.02,0.05] [--seeds 1,2]``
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
from stelaevis.relief import extract_relief, relief_info


def perturbed(mesh, sd, seed):
    """A copy of ``mesh`` with N(0, sd) mm noise added along its vertex normals."""
    out = mesh.copy()
    if sd <= 0:
        return out
    nrm = np.asarray(mesh.compute_normals(point_normals=True, cell_normals=False,
                                          split_vertices=False, auto_orient_normals=False,
                                          consistent_normals=False).point_data["Normals"])
    rng = np.random.default_rng(seed)
    out.points = np.asarray(mesh.points) + rng.normal(0.0, sd, len(nrm))[:, None] * nrm
    return out


def _iou(a, b):
    u = int((a | b).sum())
    return int((a & b).sum()) / u if u else 1.0


def _run(mesh):
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = extract_relief(mesh)
    return out, time.perf_counter() - t0


def main(argv=None):
    """Print the machine and the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--member", default="rock_panel")
    ap.add_argument("--variants", default="open,holes,closed")
    ap.add_argument("--noise", default="0,0.005,0.02,0.05")
    ap.add_argument("--seeds", default="1,2")
    a = ap.parse_args(argv)
    print(f"machine: {platform.machine()} {platform.processor() or ''} "
          f"{os.cpu_count()} CPUs, {platform.python_version()}; "
          f"load {os.getloadavg()[0]:.1f}; "
          + subprocess.run(["date", "-u"], capture_output=True, text=True).stdout.strip())
    sds = [float(x) for x in a.noise.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    print("| variant | vertices | added noise (mm) | seed | IoU vs truth | IoU vs unperturbed | "
          "kind | seeded by | seed level (s_b) | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for var in a.variants.split(","):
        mesh = family.build(a.member, var)
        t = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
        out0, dt0 = _run(mesh)
        p0 = np.asarray(out0.point_data[N.RELIEF_MASK]).astype(bool)
        for sd in sds:
            for sd_seed in (seeds if sd > 0 else [None]):
                if sd > 0:
                    out, dt = _run(perturbed(mesh, sd, sd_seed))
                else:
                    out, dt = out0, dt0
                p = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
                info = relief_info(out)
                hy = info.get("hysteresis") or {}
                lvl = (hy.get("noise_seeds") or {}).get("level_k", "-")
                print(f"| {var} | {mesh.n_points} | {sd:g} | {sd_seed if sd_seed else '-'} | "
                      f"{_iou(p, t):.3f} | {_iou(p, p0):.3f} | {info.get('kind')} | "
                      f"{hy.get('seeded_by', '-')} | {lvl} | {dt:.1f} |",
                      flush=True)


if __name__ == "__main__":
    main()
