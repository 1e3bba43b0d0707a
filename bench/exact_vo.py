"""Benchmark: exact volumetric obscurance next to 16-sample line VO (issue 8).

Times, in the same run and on the same ~1 M-vertex mesh (the sample stela, open variant,
subdivided), with r = 10 mm and h = 1 mm:

- exact VO through the public face ``ambient_occlusion(mesh, method="vo_exact")`` and
  its kernel ``exact_volumetric_obscurance`` alone;
- 16-sample line VO ``ambient_occlusion(mesh, method="vo", samples=16)`` (the baseline; it
  includes the best-fit planes that orient its chords).

Then the paper's separation score W1 (standardised values, carved vs uncarved, open-border
vertices left out; ``stelaevis.evaluate.wasserstein``) of exact, 16- and 200-sample VO on the
sample stela at its own resolution (open and closed variants).

``--big`` adds a memory check: a 4000 x 1000 mm open height-field sheet on a 1 mm grid
(4 M vertices, the front of a 4 m stela) at h = 1 mm, reporting time and peak RSS.

Usage: ``.venv/bin/python bench/exact_vo.py [--big] [--skip-w1]``
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

import numpy as np


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _timed(fn, *args, **kw):
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", action="store_true", help="add the 4 m sheet memory check")
    ap.add_argument("--skip-w1", action="store_true", help="skip the W1 table")
    ap.add_argument("--big-only", action="store_true",
                    help="only the 4 m sheet memory check (fresh process: clean peak RSS)")
    ap.add_argument("--radius", type=float, default=10.0)
    ap.add_argument("--voxel", type=float, default=1.0)
    args = ap.parse_args()

    import stelaevis
    from stelaevis import samples
    from stelaevis._core.meshutil import triangles
    from stelaevis.occlusion.exact import exact_volumetric_obscurance

    r, h = args.radius, args.voxel
    print(f"date        {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"machine     {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"parameters  r = {r:g} mm, h = {h:g} mm")

    if args.big_only:
        _big(r, h)
        return
    base = samples.stela("open")
    mesh = base.subdivide(1, "linear").subdivide_adaptive(max_edge_len=0.7)
    mesh = mesh.clean()
    V, F = triangles(mesh)
    print(f"mesh        sample stela (open) subdivided: {mesh.n_points} vertices, "
          f"{mesh.n_cells} triangles")

    ao = stelaevis.ambient_occlusion
    res, t_kernel = _timed(exact_volumetric_obscurance, V, F, r, voxel=h)
    print(f"exact VO kernel            {t_kernel:7.2f} s   ({res['bricks']} bricks of "
          f"{res['tile']}^3, peak RSS so far {_rss_mb():.0f} MB)")
    ex, t_exact = _timed(ao, mesh, method="vo_exact", radius=r)
    print(f"exact VO  (vo_exact)       {t_exact:7.2f} s")
    s16, t_16 = _timed(ao, mesh, method="vo", radius=r, samples=16)
    print(f"line VO   (samples=16)     {t_16:7.2f} s")
    print(f"ratio exact / 16-sample    {t_exact / t_16:7.2f}   (kernel alone: "
          f"{t_kernel / t_16:.2f}; < 1 = exact is faster)")
    ok = np.asarray(ex.point_data["open_border"]) == 0
    d = np.asarray(s16.point_data["vo"])[ok] - np.asarray(ex.point_data["vo"])[ok]
    print(f"16-sample minus exact      mean {d.mean():+.4f}, MAE {np.abs(d).mean():.4f}, "
          f"RMS {np.sqrt((d * d).mean()):.4f} (over {ok.sum()} non-border vertices)")

    if not args.skip_w1:
        from stelaevis.evaluate import wasserstein

        print("\nW1 (standardised VO, carved vs uncarved, open-border vertices excluded)")
        print(f"{'variant':13s} {'exact':>8s} {'16':>8s} {'200':>8s}   times (s)")
        print("(closed/front: the closed stela on its front face only; closed/open-set: on the "
              "vertices that are reliable in the open variant)")
        from stelaevis._core.meshutil import distance_to_boundary

        mo = samples.stela("open")
        Vo, Fo = triangles(mo)
        reliable_open = distance_to_boundary(Vo, Fo, max_distance=r) >= r
        open_set = np.zeros(samples.stela("closed").n_points, dtype=bool)
        open_set[np.asarray(mo.point_data["closed_index"])[reliable_open]] = True
        for variant in ("open", "closed"):
            m = samples.stela(variant)
            mask = np.asarray(m.point_data["carved_mask"])
            rows = {variant: [], f"{variant}/front": [], f"{variant}/open-set": []}
            times = []
            for smp in (None, 16, 200):
                o, t = _timed(ao, m, method="vo", radius=r, samples=smp)
                rel = np.asarray(o.point_data["open_border"]) == 0
                rows[variant].append(wasserstein(o.point_data["vo"], mask, reliable=rel))
                if variant == "closed":
                    front = rel & (np.asarray(m.point_data["front_face"]) == 1)
                    rows["closed/front"].append(
                        wasserstein(o.point_data["vo"], mask, reliable=front))
                    rows["closed/open-set"].append(
                        wasserstein(o.point_data["vo"], mask, reliable=open_set))
                times.append(t)
            for name, row in rows.items():
                if row:
                    print(f"{name:13s} {row[0]:8.4f} {row[1]:8.4f} {row[2]:8.4f}   "
                          + " / ".join(f"{t:.1f}" for t in times))

    if args.big:
        _big(r, h)


def _big(r: float, h: float) -> None:
    from stelaevis import synthetic
    from stelaevis._core.meshutil import triangles
    from stelaevis.occlusion.exact import exact_volumetric_obscurance

    sheet = synthetic.height_field(
        lambda x, y: 2.0 * np.sin(x / 40.0) * np.cos(y / 55.0), size=(4000.0, 1000.0),
        spacing=1.0)
    Vb, Fb = triangles(sheet)
    del sheet
    rss0 = _rss_mb()
    big, t_big = _timed(exact_volumetric_obscurance, Vb, Fb, r, voxel=h)
    inner = ~big["open_border"]
    print(f"\n4 m sheet   {len(Vb)} vertices: exact VO {t_big:.1f} s, {big['bricks']} "
          f"bricks, peak RSS {_rss_mb():.0f} MB (before the call: {rss0:.0f} MB); VO median "
          f"{np.median(big['vo'][inner]):.4f}")


if __name__ == "__main__":
    main()
