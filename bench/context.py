"""What the mesh context saves: repeated VO calls on one mesh where only r changes.

Usage::

    .venv/bin/python bench/context.py [--n 1000] [--spacing 0.5] [--samples 16]

On the synthetic carved surface of ``bench/occlusion.py`` (n x n vertices), runs
``ambient_occlusion(method="vo")`` with r = 10, 8, 10, 10 mm in one process and prints each
call's wall and CPU time (CPU time is steadier on a shared machine), then the memory the shared
context holds (RSS returned by ``clear_cache()``), and how long the Embree scene alone takes to
build. Only the public API is used, so the same script
times an older stelaevis (``PYTHONPATH=<old checkout> python bench/context.py``): before the
context, a new r rebuilt the scene (and forgot the planes of the previous r).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from occlusion import machine, surface  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def trim() -> None:
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except OSError:
        pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--spacing", type=float, default=0.5)
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args()

    import pyvista as pv

    import stelaevis
    from stelaevis._core.rays import RayScene
    from stelaevis.occlusion import ambient as O

    print(machine())
    print(f"stelaevis from {os.path.dirname(stelaevis.__file__)}")
    V, F = surface(args.n, args.spacing)
    mesh = pv.PolyData.from_regular_faces(V, F)
    print(f"mesh: {len(V)} vertices, {len(F)} faces")
    t, c = time.perf_counter(), time.process_time()
    RayScene(V, F)
    print(f"Embree scene alone: {time.perf_counter() - t:.2f} s wall, "
          f"{time.process_time() - c:.2f} s CPU")
    trim()
    base = rss_mb()
    O.clear_cache()
    for r in (10.0, 8.0, 10.0, 10.0):
        t, c = time.perf_counter(), time.process_time()
        O.ambient_occlusion(mesh, method="vo", radius=r, samples=args.samples)
        print(f"VO r = {r:g} mm: {time.perf_counter() - t:.2f} s wall, "
              f"{time.process_time() - c:.2f} s CPU", flush=True)
    trim()
    held = rss_mb()
    O.clear_cache()
    trim()
    after = rss_mb()
    print(f"RSS {base:.0f} MB before, {held:.0f} MB with the caches, {after:.0f} MB after "
          f"clear_cache(): {held - after:.0f} MB held ({(held - after) * 2**20 / len(V):.0f} "
          "bytes per vertex)")


if __name__ == "__main__":
    main()
