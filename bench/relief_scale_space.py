"""Can smoothed heights seed wide shallow carvings? A scale-space of the base scatter (issue 14).

A per-vertex test at ``3 s_b`` (the hysteresis outline, ``s_b`` the robust scatter of the
base's heights) cannot see a wide carving whose heights stand at ``2-2.5 s_b``; an area test
can, unless the stone's roughness is correlated over the carving's size. This bench measures
which holds on the family's rough members. For each member and variant it runs
``extract_relief`` with the defaults, records the heights that enter the growth (pass 2's, the
input of ``_grow``) and the final mask, and for a ladder of scales ``t = 2 l sqrt(2)^j`` (``l``
the mean edge) up to half the base scale smooths the heights on the mesh (a normalised
Gaussian of scale ``t`` over the base vertices: the relief found, dilated by 2 rings, left out;
crease-aware, the voxel grid of :func:`~stelaevis.relief.smoothing.smooth_normals`). On the
largest face it prints

* ``s_b(t) / s_b``: the smoothed heights' robust scatter over the base (1.4826 MAD), against
  the raw heights' (white roughness of correlation length ``c``: about ``c / t``);
* ``false z``: the largest ``z = (smoothed height on the relief's side) / s_b(t)`` over the
  uncarved base vertices farther than ``t + 2 l`` from the true relief, and ``near z`` over the
  uncarved base vertices nearer than that (roughness beside a carving);
* ``missed z``: the largest ``z`` of each carved element (true relief component of more than 50
  vertices) that the defaults do not find (recall < 0.5).

A seed level ``k`` at scale ``t`` separates the missed elements from the roughness only where
``missed z > k > max(false z, near z)``. ``--base-scales 80,110`` also prints the IoU of the
given base scales (the members' other defaults unchanged).

Run: ``python bench/relief_scale_space.py [--members stela_wide,rock_panel,stela_wavy]
[--variants open,holes,closed] [--base-scales 80,110]``.
"""

from __future__ import annotations

import argparse
import inspect
import os
import platform
import subprocess
import time
import warnings

import numpy as np
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from stelaevis import family
from stelaevis._core import names as N
from stelaevis.relief import extraction as X
from stelaevis.relief._mesh import adjacency
from stelaevis.relief.regions import dilate
from stelaevis.relief.smoothing import Grid, facing_bucket, smooth_normals
from stelaevis.relief.threshold import base_scatter


def _recorded_run(mesh):
    """``extract_relief(mesh)`` with the inputs of its last growth recorded."""
    rec = {}
    grow = X._grow
    sig = inspect.signature(grow)

    def recording(*args, **kw):
        bound = sig.bind(*args, **kw)
        s, b, fit = bound.arguments["s"], bound.arguments["b"], bound.arguments["fit"]
        rec.update(h=fit.h.copy(), nB=fit.nB.copy(), Vc=s.Vc.copy(), areas=s.areas.copy(),
                   ell=s.ell, Ei=b.Ei.copy(), patches=b.patches, buckets=b.buckets,
                   allow=b.allow, side=bound.arguments["side"])
        return grow(*args, **kw)

    X._grow = recording
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = X.extract_relief(mesh)
    finally:
        X._grow = grow
    return out, rec


def scale_space_rows(name, variant):
    """A summary line and the table rows of one member and variant."""
    mesh = family.build(name, variant)
    out, r = _recorded_run(mesh)
    info = X.relief_info(out)
    if not r:
        return f"{name} {variant}: no growth (no relief found)", []
    h, Vc, ell, areas = r["h"], r["Vc"], r["ell"], r["areas"]
    sgn = 1.0 if r["side"] == "raised" else -1.0
    n = len(h)
    W = adjacency(r["Ei"], n).tocsr()
    truth = np.asarray(mesh.point_data[N.RELIEF_MASK_TRUE]).astype(bool)
    found = np.asarray(out.point_data[N.RELIEF_MASK]).astype(bool)
    base = ~dilate(found, W, 2)
    face = np.zeros(n, dtype=bool)
    face[max(r["patches"], key=len) if r["patches"] is not None else slice(None)] = True
    dist = cKDTree(Vc[truth]).query(Vc)[0] if truth.any() else np.full(n, np.inf)
    nl, lab = csgraph.connected_components(W[truth][:, truth], directed=False)
    ti = np.flatnonzero(truth)
    missed = [ti[lab == k] for k in range(nl)
              if (lab == k).sum() > 50 and found[ti[lab == k]].mean() < 0.5]
    buckets = r["buckets"] if r["allow"] is not None else facing_bucket(r["nB"])
    sb = base_scatter(h[face], base[face])
    rows = []
    summary = (f"{name} {variant}: σ_B {info['base_scale_mm']:.1f} mm, s_b {sb:.3f} mm, missed "
            f"elements (vertices, median pass-2 height / s_b): "
            + (", ".join(f"{len(m)} ({np.median(sgn * h[m]) / sb:.1f})" for m in missed)
               or "none"))
    w = areas * base
    t = 2.0 * ell
    while t <= info["base_scale_mm"] / 2.0 + 1e-9:
        S = smooth_normals(Vc, np.stack([h * w, w, np.zeros_like(w)], axis=1), t,
                           normals=r["nB"], grid=Grid(Vc, t, 12_000_000), buckets=buckets,
                           allow=r["allow"])
        hs = S[:, 0] / np.maximum(S[:, 1], 1e-300)
        sbt = base_scatter(hs[face], base[face])
        z = sgn * hs / max(sbt, 1e-300)
        unc = base & face & ~truth
        far, near = unc & (dist > t + 2 * ell), unc & (dist <= t + 2 * ell)
        zf = float(z[far].max()) if far.any() else float("nan")
        zn = float(z[near].max()) if near.any() else float("nan")
        zm = " ".join(f"{z[m].max():.1f}" for m in missed) or "-"
        rows.append(f"| {name} | {variant} | {t:.1f} | {sbt / sb:.2f} | {zf:.1f} | {zn:.1f} | "
                    f"{zm} |")
        t *= np.sqrt(2.0)
    return summary, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="stela_wide,rock_panel,stela_wavy")
    ap.add_argument("--variants", default="open,holes,closed")
    ap.add_argument("--base-scales", default="")
    args = ap.parse_args(argv)
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.1f} (shared machine)")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
          f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    members, variants = args.members.split(","), args.variants.split(",")
    print("| member | variant | t (mm) | s_b(t)/s_b | false z (far) | near z | missed z |")
    print("|---|---|---|---|---|---|---|")
    summaries = []
    for name in members:
        for var in variants:
            summary, rows = scale_space_rows(name, var)
            summaries.append(summary)
            for row in rows:
                print(row, flush=True)
    print("\n".join(summaries))
    if args.base_scales:
        import sys

        sys.path.insert(0, os.path.dirname(__file__))
        from relief_family import score

        for name in members:
            for var in variants:
                mesh = family.build(name, var)
                for bs in (float(x) for x in args.base_scales.split(",")):
                    t0 = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        out = X.extract_relief(mesh, base_scale=bs)
                    sc = score(mesh, out)
                    print(f"{name} {var} base_scale {bs:g} mm: IoU {sc['iou']:.3f}, P "
                          f"{sc['precision']:.3f}, R {sc['recall']:.3f}, R by band "
                          + "/".join("-" if np.isnan(b) else f"{b:.2f}" for b in sc["bands"])
                          + f", height err {sc['height_err']:.3f} "
                            f"({time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
