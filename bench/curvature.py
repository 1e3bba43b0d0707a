"""Benchmark: curvature tensors and prominent-direction colouring vs vtkCurvatures.

Run: ``.venv/bin/python bench/curvature.py [--n 1000]`` (grid side; 1000 -> ~1 M vertices).
Prints the machine, the sizes, the wall times and the ratios against vtkCurvatures (mean
curvature, 1-ring, via ``pyvista.PolyData.curvature``) measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def _mesh(n: int, seed: int = 0):
    from stelaevis import synthetic

    size = 0.5 * (n - 1)                       # 0.5 mm grid
    def fn(x, y):
        return -1.0 * np.exp(-x * x / 8.0) + 0.5 * np.exp(-((x - 60) ** 2 + y * y) / 50.0)

    return synthetic.height_field(fn, size=size, spacing=0.5, noise=0.02, seed=seed)


def _time(fn, repeat=1):
    best = np.inf
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000, help="grid side (n² vertices)")
    ap.add_argument("--n-small", type=int, default=388, help="grid side of the ~300 k-face model")
    args = ap.parse_args()
    from stelaevis.curvature import curvature, curvature_coloring

    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start")
    big = _mesh(args.n)
    print(f"large model: {big.n_points} vertices, {big.n_cells} triangles")
    t_vtk, _ = _time(lambda: big.curvature("mean"))
    print(f"vtkCurvatures (mean, 1-ring)                 {t_vtk:7.2f} s   1.00 x")
    t_q, _ = _time(lambda: curvature(big))
    print(f"curvature(), quadric, r = 3 l                {t_q:7.2f} s  {t_q / t_vtk:5.1f} x")
    t_qr, _ = _time(lambda: curvature(big, method="rusinkiewicz"))
    print(f"curvature(), rusinkiewicz O(F)               {t_qr:7.2f} s  {t_qr / t_vtk:5.1f} x")
    t_c, col = _time(lambda: curvature_coloring(big))
    print(f"curvature_coloring() (cubic + base + field)  {t_c:7.2f} s  {t_c / t_vtk:5.1f} x")
    t_cr, _ = _time(lambda: curvature_coloring(big, method="rusinkiewicz"))
    print(f"curvature_coloring(method='rusinkiewicz')    {t_cr:7.2f} s  {t_cr / t_vtk:5.1f} x")
    t_r, _ = _time(lambda: curvature_coloring(col, lam=10.0, reuse=True), repeat=3)
    print(f"recolour with a new lambda (reuse=True)      {t_r:7.3f} s")
    small = _mesh(args.n_small, seed=1)
    print(f"interactive model: {small.n_points} vertices, {small.n_cells} triangles")
    t_vs, _ = _time(lambda: small.curvature("mean"))
    t_s, cs = _time(lambda: curvature_coloring(small))
    t_s2, _ = _time(lambda: curvature_coloring(small, method="rusinkiewicz"))
    t_sr, _ = _time(lambda: curvature_coloring(cs, lam=10.0, reuse=True), repeat=3)
    print(f"vtkCurvatures                                {t_vs:7.2f} s   1.00 x")
    print(f"curvature_coloring()                         {t_s:7.2f} s  {t_s / t_vs:5.1f} x")
    print(f"curvature_coloring(method='rusinkiewicz')    {t_s2:7.2f} s  {t_s2 / t_vs:5.1f} x")
    print(f"recolour (reuse=True)                        {t_sr:7.3f} s")
    print(f"load average at end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
