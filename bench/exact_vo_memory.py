"""Peak memory of the default VO (exact) through the public face, on a big carved block.

Usage: ``.venv/bin/python bench/exact_vo_memory.py [--vertices 3000000] [--open]``

Builds ``synthetic.carved_block`` (0.5 mm grid, 60 mm thick, closed; ``--open``: its open scan
with five holes, as in ``bench/occlusion.py``) of about ``--vertices`` vertices, then calls
``ambient_occlusion(mesh, method="vo", radius=10)`` (the exact VO, the default since 0.2) once
in this fresh process. Prints the machine, the load, the mesh size, the wall time, and the peak
resident set (VmHWM) before and after the call, with the bytes per vertex the call added; the
baseline is the same process before the call (Python, libraries and the mesh).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def _hwm_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None) -> None:
    """Run the measurement and print it."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=3_000_000)
    ap.add_argument("--open", action="store_true", help="the open scan with holes")
    ap.add_argument("--radius", type=float, default=10.0)
    args = ap.parse_args(argv)

    import stelaevis
    from stelaevis import synthetic
    from stelaevis._core.provenance import history

    now = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"machine: {platform.machine()} {platform.system()}, {os.cpu_count()} CPUs "
          f"(shared), load {os.getloadavg()[0]:.1f}; {now}")
    t0 = time.perf_counter()
    closed, op = synthetic.carved_block_pair(args.vertices)
    mesh = op if args.open else closed
    lo, hi = np.asarray(closed.points).min(axis=0), np.asarray(closed.points).max(axis=0)
    kind = "open scan" if args.open else "closed block"
    print(f"{kind}: {mesh.n_points:,} vertices, {mesh.n_cells:,} triangles, "
          f"{hi[0] - lo[0]:.0f} x {hi[1] - lo[1]:.0f} mm, "
          f"built in {time.perf_counter() - t0:.1f} s")
    base = _hwm_mb()
    t0 = time.perf_counter()
    out = stelaevis.ambient_occlusion(mesh, method="vo", radius=args.radius, grey=False)
    wall = time.perf_counter() - t0
    peak = _hwm_mb()
    rec = history(out)[-1]["parameters"]
    vo = np.asarray(out.point_data["vo"])
    print(f"exact VO (vo_algorithm={rec.get('vo_algorithm', '?')}): {wall:.1f} s, load "
          f"{os.getloadavg()[0]:.1f}; peak RSS before the call {base:.0f} MB, after {peak:.0f} MB "
          f"(+{peak - base:.0f} MB = {(peak - base) * 2**20 / mesh.n_points:.0f} bytes/vertex; "
          f"{peak * 2**20 / mesh.n_points:.0f} bytes/vertex in all); VO median "
          f"{np.median(vo):.4f}")


if __name__ == "__main__":
    main()
