"""Scale benchmark: in-core vs tiled on a big synthetic stela, and a bigger one tiled only.

Usage::

    .venv/bin/python bench/scale.py            # quick: 1 M in-core vs tiled, 5 M tiled
    .venv/bin/python bench/scale.py --full     # the figures of docs/scale.md: 10 M and 50 M
    .venv/bin/python bench/scale.py --n 10e6 --n-big 50e6 --dir /tmp/scale --keep

A carved stela (:func:`stelaevis.tiles.write_stela_ply`, 0.2 mm grid, written block by block)
is processed with VO (16 chords, r = 10 mm) and the curvature colouring (cubic, automatic
radius and λ):

* ``n`` vertices: in-core (``stelaevis.read`` + the function, each in a fresh subprocess: wall
  time, peak RSS) and tiled (:func:`stelaevis.tiles.run_tiled` on a local Dask cluster of
  ``--workers`` processes with ``--memory`` each); the seam error is the largest relative
  difference per vertex between the two, over all vertices and over the reliable ones
  (``open_border == 0``), with the count of vertices beyond 1e-6;
* ``n_big`` vertices: tiled only, VO then the colouring.

Peak memory: every process of the run (coordinator with the scheduler, nannies, workers) is
sampled with psutil every 0.5 s (when installed), and each tile reports its worker's
``ru_maxrss``; the table gives the largest. Throughput: vertices per minute of wall time, the
statistics pass, the global pass and the output PLY included. Everything is written under
``--dir`` and deleted at the end (``--keep`` keeps it); results go to ``results.json`` there
and to stdout as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import threading
import time

import numpy as np

VO = {"method": "vo", "radius": 10.0, "samples": 16}
CC: dict = {}


def machine() -> str:
    la = os.getloadavg()
    return (f"{platform.platform()} | {os.cpu_count()} CPUs | load avg {la[0]:.1f} {la[1]:.1f} "
            f"{la[2]:.1f}")


class RssSampler:
    """Largest RSS of this process and its descendants, sampled every ``period`` s."""

    def __init__(self, period: float = 0.5):
        self.period = period
        self.peak: dict[int, tuple[int, str]] = {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()

    def _run(self):
        try:
            import psutil
        except ImportError:
            return
        me = psutil.Process()
        while not self._stop.is_set():
            try:
                procs = [me, *me.children(recursive=True)]
            except psutil.Error:
                procs = [me]
            for p in procs:
                try:
                    rss = p.memory_info().rss
                    name = " ".join(p.cmdline()[-2:])[:60]
                except psutil.Error:
                    continue
                if rss > self.peak.get(p.pid, (0, ""))[0]:
                    self.peak[p.pid] = (rss, name)
            self._stop.wait(self.period)

    @property
    def max(self) -> int:
        return max((v[0] for v in self.peak.values()), default=0)


_INCORE = r"""
import json, resource, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
import stelaevis
path, cap, params, out = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]
t0 = time.perf_counter()
mesh = stelaevis.read(path, units="mm")
t1 = time.perf_counter()
res = getattr(stelaevis, cap)(mesh, **params)
t2 = time.perf_counter()
for k in res.point_data.keys():
    if k in ("vo", "vo_fraction", "open_border", "grey", "prominent_curvature",
             "prominent_dir", "curvature_color"):
        np.save(f"{out}_{k}.npy", np.asarray(res.point_data[k]))
extra = {}
if "curvature_lambda" in res.field_data.keys():
    extra["lambda"] = float(res.field_data["curvature_lambda"][0])
hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
for line in open("/proc/self/status"):          # VmHWM: this program's own high-water mark
    if line.startswith("VmHWM:"):
        hwm = int(line.split()[1]) * 1024
print(json.dumps({"read_s": t1 - t0, "compute_s": t2 - t1, "total_s": t2 - t0,
                  "peak_rss": hwm, **extra}))
"""


def incore(path: str, cap: str, params: dict, out: str) -> dict:
    r = subprocess.run([sys.executable, "-c", _INCORE, path, cap, json.dumps(params), out],
                       capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"in-core {cap} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def tiled(path: str, cap: str, params: dict, out: str, args) -> dict:
    from stelaevis.tiles import run_tiled

    with RssSampler() as rs:
        t0 = time.perf_counter()
        res = run_tiled(path, cap, params, out, workers=args.workers,
                        memory_limit=args.memory, overwrite=True, resume=False,
                        keep_tiles=False)
        wall = time.perf_counter() - t0
    man = json.load(open(res.manifest))
    tiles = man["tiles"].values()
    return {"wall_s": wall, "timings": res.timings, "n_tiles": res.n_tiles,
            "halo_mm": res.halo, "params": res.params, "finish": res.finish,
            "coordinator_peak_rss": res.peak_rss,
            "worker_peak_rss": max(res.worker_peak_rss.values(), default=0),
            "sampled_peak_rss": rs.max,
            "sampled": {str(k): v for k, v in rs.peak.items()},
            "loaded_vertices": sum(t.get("n_loaded", 0) for t in tiles),
            "tile_seconds": sum(t.get("seconds", 0) for t in tiles),
            "tile_read_seconds": sum(t.get("read_seconds", 0) for t in tiles),
            "arrays": res.arrays, "work_dir": res.work_dir,
            "mvert_per_min": res.n_vertices / 1e6 / (wall / 60)}


def seam(res: dict, ref_prefix: str, names, border=None) -> dict:
    out = {}
    mask = None
    if border is not None:
        mask = np.load(border) == 0
    for n in names:
        a = np.load(res["arrays"][n]).astype(np.float64)
        b = np.load(f"{ref_prefix}_{n}.npy").astype(np.float64)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(same, 0.0, np.abs(a - b) / np.maximum(np.abs(b), 1e-12))
        rel = rel.reshape(len(rel), -1).max(axis=1)
        d = {"max_rel": float(rel.max()), "n_over_1e-6": int((rel > 1e-6).sum()),
             "n_differ": int((rel > 0).sum()), "n": int(len(rel))}
        if mask is not None:
            d["max_rel_reliable"] = float(rel[mask].max())
            d["n_over_1e-6_reliable"] = int((rel[mask] > 1e-6).sum())
        out[n] = d
    return out


def gb(x) -> str:
    return f"{x / 1e9:.2f} GB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", action="store_true", help="10 M in-core vs tiled, 50 M tiled")
    ap.add_argument("--n", type=float, default=None, help="vertices, in-core vs tiled")
    ap.add_argument("--n-big", type=float, default=None, help="vertices, tiled only (0: skip)")
    ap.add_argument("--spacing", type=float, default=0.2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--memory", default="4GB", help="memory limit per worker")
    ap.add_argument("--dir", default="/tmp/stelaevis_scale")
    ap.add_argument("--keep", action="store_true", help="keep the meshes and outputs")
    ap.add_argument("--skip-incore", action="store_true")
    ap.add_argument("--only", choices=("vo", "cc"), default=None)
    args = ap.parse_args()
    n = int(args.n or (10e6 if args.full else 1e6))
    n_big = int(args.n_big if args.n_big is not None else (50e6 if args.full else 5e6))
    os.makedirs(args.dir, exist_ok=True)
    from stelaevis.tiles import write_stela_ply

    results = {"machine": machine(), "started": time.strftime("%Y-%m-%d %H:%M:%S"),
               "workers": args.workers, "memory": args.memory, "runs": []}
    caps = [("ambient_occlusion", VO, ["vo", "vo_fraction", "open_border", "grey"]),
            ("curvature_coloring", CC, ["prominent_curvature", "prominent_dir",
                                        "curvature_color"])]
    if args.only:
        caps = [c for c in caps if c[0].startswith({"vo": "amb", "cc": "curv"}[args.only])]
    rpath = os.path.join(args.dir, "results.json")

    def save():
        with open(rpath, "w") as fh:
            json.dump(results, fh, indent=1)

    try:
        for size, compare in ((n, not args.skip_incore), (n_big, False)):
            if size <= 0:
                continue
            path = os.path.join(args.dir, f"stela_{size // 1_000_000}M.ply")
            t0 = time.perf_counter()
            info = write_stela_ply(path, size, spacing=args.spacing, overwrite=True)
            gen = time.perf_counter() - t0
            print(f"generated {path}: {info['n_vertices']:,} vertices, "
                  f"{info['bytes'] / 1e9:.2f} GB in {gen:.0f} s", flush=True)
            for cap, params, names in caps:
                run = {"n_vertices": info["n_vertices"], "capability": cap,
                       "file_GB": info["bytes"] / 1e9, "generate_s": gen,
                       "load_at_start": os.getloadavg()[0]}
                out = os.path.join(args.dir, f"{cap}_{size // 1_000_000}M.ply")
                results["runs"].append(run)          # saved after every step
                run["tiled"] = tiled(path, cap, params, out, args)
                save()
                print(f"tiled {cap}: {run['tiled']['wall_s']:.0f} s, "
                      f"{run['tiled']['n_tiles']} tiles, "
                      f"max RSS {gb(run['tiled']['sampled_peak_rss'])}", flush=True)
                if compare:
                    ref = os.path.join(args.dir, f"ref_{cap}")
                    p = CC if cap == "curvature_coloring" else VO
                    run["incore"] = incore(path, cap, p, ref)
                    print(f"in-core {cap}: {run['incore']['total_s']:.0f} s, "
                          f"RSS {gb(run['incore']['peak_rss'])}", flush=True)
                    save()
                    border = run["tiled"]["arrays"].get("open_border")
                    run["seam"] = seam(run["tiled"], ref, names, border)
                    print("seam", json.dumps(run["seam"]), flush=True)
                    for k in names:
                        try:
                            os.remove(f"{ref}_{k}.npy")
                        except OSError:
                            pass
                run["load_at_end"] = os.getloadavg()[0]
                save()
                if not args.keep:
                    for f in (out,):
                        if os.path.exists(f):
                            os.remove(f)
                    shutil.rmtree(run["tiled"]["work_dir"], ignore_errors=True)
            if not args.keep:
                os.remove(path)
    finally:
        save()
        if not args.keep:
            for f in os.listdir(args.dir):
                if f != "results.json":
                    p = os.path.join(args.dir, f)
                    shutil.rmtree(p, ignore_errors=True) if os.path.isdir(p) else os.remove(p)
    print(table(results))


def table(results: dict) -> str:
    rows = ["| mesh | capability | mode | wall | tiles (halo) | peak RSS, largest process | "
            "throughput | seam error (max rel; > 1e-6) |", "|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        nv = f"{r['n_vertices'] / 1e6:.1f} M"
        t = r["tiled"]
        sm = r.get("seam", {})
        err = "; ".join(f"{k} {v['max_rel']:.1e} ({v['n_over_1e-6']})" for k, v in sm.items())
        if "incore" in r:
            i = r["incore"]
            rows.append(f"| {nv} | {r['capability']} | in-core | {i['total_s']:.0f} s | — | "
                        f"{gb(i['peak_rss'])} | "
                        f"{r['n_vertices'] / 1e6 / (i['total_s'] / 60):.2f} M/min | — |")
        peak = max(t["sampled_peak_rss"], t["worker_peak_rss"], t["coordinator_peak_rss"])
        rows.append(f"| {nv} | {r['capability']} | tiled, {results['workers']} workers | "
                    f"{t['wall_s']:.0f} s | {t['n_tiles']} ({t['halo_mm']:.1f} mm) | "
                    f"{gb(peak)} | {t['mvert_per_min']:.2f} M/min | {err or '—'} |")
    return "\n".join(rows)


if __name__ == "__main__":
    main()
