"""How small a carving-height error a base taken from the surroundings can reach (issue 14).

The family's stones carry a roughness that is part of their base: the true height of a carving
floor is measured from the *rough* uncarved surface, which the scan does not show under the
carving. Any base that sees only the scan must guess the roughness there from the surroundings.
This bench measures the best such guess given every advantage (an oracle):

* the roughness and noise of each front vertex are known exactly (recorded from the member's
  generator, same seed), and so is the true relief mask;
* the base-residual membrane of :func:`stelaevis.relief.heights.base_residual` (the one the
  defaults use) is fitted to the true roughness + noise on the true uncarved vertices and
  stretched over the carvings, at smoothing lengths of 1/2 to 16 edges; the best length is kept;
* the error on carvings deeper than 1 mm is ``median |rough + noise - membrane|`` there (the
  noise under a carving is unknowable too: drawn from the member's noise level).

It prints that oracle bound, the plain ``median |rough + noise|`` (a perfect smooth design base,
no roughness correction), and the defaults' own error, so their ratio is measured in the same
run. Run: ``python bench/relief_height_bound.py [--members a,b]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np

from stelaevis import family
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis.relief import extract_relief
from stelaevis.relief.heights import base_residual

LENGTHS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)   # membrane smoothing lengths, in edges


def roughness_of(name: str, seed: int = 0):
    """The open member and its front vertices' roughness + noise (mm), as the generator drew them.

    The generator's own roughness function is wrapped for the call to record what it returned;
    the noise is the mesh's displacement along the base normal minus the true height and the
    roughness is not recorded, so an independent draw at the member's noise level stands in.
    """
    captured = []
    real = family._roughness

    def recording(*a, **k):
        r = real(*a, **k)
        captured.append(np.asarray(r))
        return r

    family._roughness = recording
    try:
        mesh = family.build(name, "open", seed=seed)
    finally:
        family._roughness = real
    if len(captured) != 1 or captured[0].size != mesh.n_points:
        raise RuntimeError(f"{name}: the roughness of its open front could not be recorded")
    m = family.member(name)
    rng = np.random.default_rng(12345)
    noise = rng.normal(0.0, m.noise, mesh.n_points) if m.noise > 0 else 0.0
    return mesh, captured[0].ravel() + noise


def bound_rows(name: str):
    """One table row: oracle bound, smooth-base error, defaults' error for ``name``."""
    mesh, e = roughness_of(name)
    F = meshutil.triangles(mesh)[1]
    E, _ = meshutil.unique_edges(F)
    V = np.asarray(mesh.points)
    ell = meshutil.mean_edge_length(V, F, edges=E)
    th = np.asarray(mesh.point_data[N.TRUE_HEIGHT])
    truth = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    deep = np.abs(th) > 1.0
    best = (np.inf, None)
    for L in LENGTHS:
        r = base_residual(e, ~truth, E, L * ell, ell)
        err = float(np.median(np.abs(e[deep] - r[deep])))
        best = min(best, (err, L))
    plain = float(np.median(np.abs(e[deep])))
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = extract_relief(mesh)
    dt = time.perf_counter() - t0
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT])
    got = float(np.median(np.abs(h[deep] - th[deep])))
    m = family.member(name)
    return (f"| {name} | {mesh.n_points} | {m.roughness} / {m.noise} | {int(deep.sum())} | "
            f"{plain:.3f} | {best[0]:.3f} (L = {best[1]:g} edges) | {got:.3f} | "
            f"{got / best[0]:.2f} | {dt:.1f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="stela_flat,stela_wavy,stela_wide,rock_panel")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
          f"load {load[0]:.1f} (shared machine); "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print("| member | vertices | roughness / noise rms (mm) | vertices deeper than 1 mm | "
          "smooth base: median abs(rough + noise) | oracle membrane bound | defaults | "
          "defaults / bound | defaults' time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.members.split(","):
        print(bound_rows(name), flush=True)


if __name__ == "__main__":
    main()
