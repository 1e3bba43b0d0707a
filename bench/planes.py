"""Benchmark: best-fit planes within r (ALGORITHMS.md §0.3), compiled kernels vs the numpy code.

Usage::

    .venv/bin/python bench/planes.py [--n 1000] [--radius 10] [--repeat 3] [--quick]

Builds the carved surface of ``bench/occlusion.py`` (an n x n height field at 0.5 mm, n = 1000:
1,000,000 vertices) and times, in the same process and interleaved (old, new, old, new, ...),
``--repeat`` times each, reporting min and median wall (and the CPU of the fastest run, all
threads of this process):

* old: ``meshutil.vertex_normals_and_areas`` + ``neighbours._best_fit_planes_numpy`` (the code
  ``best_fit_frames`` ran before), and the two parts alone;
* new: ``neighbours.mesh_best_fit_planes`` (compiled normals and areas + compiled planes), and
  its parts; and ``meshutil.vertex_normals_and_areas`` + the compiled ``best_fit_planes``, what
  ``occlusion.ambient.best_fit_frames`` runs today.

The same comparison on the mesh with its vertices in random order (as decimated or merged
scans come) and on a closed slab of about the same size (``--quick`` skips both) follows, then
the agreement of old and new (angle between normals) and the angle of both to the exact
per-vertex plane (``exact=True``) on a subset of vertices, and on five small meshes (flat,
curved, 2 mm thin plate, open with holes, noisy), each also with its vertices jittered by up to
0.05 mm in the plane (no lattice ties). Last, in fresh Python
processes (mesh built before the clock starts): the first call with the kernels loaded from
numba's cache (what a user sees on every run; import of numba reported apart) and the first
call ever, with an empty cache (``NUMBA_CACHE_DIR`` a new folder): the one-off compilation.

The machine is printed first (CPU model, cores, load average at start and end): on a shared
machine the wall time includes waiting for a core, so compare only figures of the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    la = os.getloadavg()
    return (f"{platform.platform()} | {model} | {os.cpu_count()} CPUs | numpy {np.__version__}"
            f" | load average {la[0]:.1f} {la[1]:.1f} {la[2]:.1f}")


def _surface(n: int):
    sys.path.insert(0, HERE)
    from occlusion import surface

    return surface(n, 0.5)


def _slab(n: int):
    """The carved surface closed into a solid slab 20 mm thick (back and lower sides at 2 mm)."""
    import pyvista as pv

    from stelaevis import synthetic
    from stelaevis._core.meshutil import triangles

    V, F = _surface(n)
    return triangles(synthetic.slab(pv.PolyData.from_regular_faces(V, F), 20.0,
                                    back_spacing=2.0))


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t, time.process_time() - c, out


def _compare(label_fns: dict, repeat: int) -> dict:
    """Run every function ``repeat`` times, interleaved; min and median wall, CPU of the min."""
    walls = {k: [] for k in label_fns}
    cpus = {k: [] for k in label_fns}
    for _ in range(repeat):
        for k, fn in label_fns.items():
            w, c, _ = _timed(fn)
            walls[k].append(w)
            cpus[k].append(c)
    res = {}
    for k in label_fns:
        i = int(np.argmin(walls[k]))
        res[k] = (min(walls[k]), float(np.median(walls[k])), cpus[k][i])
    return res


def _print_rows(res: dict, base: str | None = None) -> None:
    for k, (mn, med, cpu) in res.items():
        ratio = f"  {res[base][0] / mn:5.1f}x faster (min/min)" if base and k != base else ""
        print(f"  {k:58s} min {mn:6.3f} s  median {med:6.3f} s  CPU {cpu:6.3f} s{ratio}",
              flush=True)


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def _speed(V, F, r, repeat, title):
    from stelaevis._core import _plane_kernels as pk
    from stelaevis._core import meshutil
    from stelaevis._core import neighbours as nb

    vn, va = meshutil.vertex_normals_and_areas(V, F)

    def old():        # what best_fit_frames ran before
        n, a = meshutil.vertex_normals_and_areas(V, F)
        return nb._best_fit_planes_numpy(V, r, n, weights=a)

    def today():      # what best_fit_frames runs now (meshutil's normals, compiled planes)
        n, a = meshutil.vertex_normals_and_areas(V, F)
        return nb.best_fit_planes(V, r, n, weights=a)

    fns = {
        "old: meshutil normals+areas + numpy planes": old,
        "new: mesh_best_fit_planes (compiled normals+areas+planes)":
            lambda: nb.mesh_best_fit_planes(V, F, r),
        "best_fit_frames today: meshutil normals + compiled planes": today,
        "  part, old: meshutil.vertex_normals_and_areas":
            lambda: meshutil.vertex_normals_and_areas(V, F),
        "  part, old: numpy planes": lambda: nb._best_fit_planes_numpy(V, r, vn, weights=va),
        "  part, new: compiled normals+areas": lambda: pk.normals_and_areas(V, F),
        "  part, new: compiled planes": lambda: nb.best_fit_planes(V, r, vn, weights=va),
    }
    print(f"{title}: {len(V):,} vertices, {len(F):,} triangles, r = {r:g} mm "
          f"({repeat} runs each, interleaved)", flush=True)
    res = _compare(fns, repeat)
    _print_rows(res, "old: meshutil normals+areas + numpy planes")
    return res


def _accuracy(V, F, r, every, title):
    from stelaevis._core import meshutil
    from stelaevis._core import neighbours as nb

    vn, va = meshutil.vertex_normals_and_areas(V, F)
    old = nb._best_fit_planes_numpy(V, r, vn, weights=va)
    new = nb.mesh_best_fit_planes(V, F, r)
    d = _angle(old.normal, new.normal)
    sel = np.arange(0, len(V), every)
    ex_new = nb.best_fit_planes(V, r, vn, weights=va, exact=True, query_points=V[sel],
                                query_normals=vn[sel])
    ex_old = nb._best_fit_planes_numpy(V, r, vn, weights=va, exact=True, query_points=V[sel],
                                       query_normals=vn[sel])
    dex = _angle(ex_old.normal, ex_new.normal)
    a_old = np.degrees(_angle(old.normal[sel], ex_old.normal))
    a_new = np.degrees(_angle(new.normal[sel], ex_old.normal))
    print(f"  {title:28s} old vs new: max {d.max():.1e} rad, {int((d > 1e-9).sum())} of "
          f"{len(V):,} > 1e-9 rad; exact old vs new max {dex.max():.1e} rad; "
          f"to exact ({len(sel):,} vertices), old | new: median {np.median(a_old):.3f} | "
          f"{np.median(a_new):.3f} deg, p99 {np.quantile(a_old, 0.99):.3f} | "
          f"{np.quantile(a_new, 0.99):.3f}, max {a_old.max():.3f} | {a_new.max():.3f}",
          flush=True)


def _small_meshes():
    from stelaevis import synthetic as syn
    from stelaevis._core.meshutil import triangles

    yield "flat 40 mm", triangles(syn.plane(40.0, spacing=0.5))
    yield "curved", triangles(syn.height_field(lambda x, y: 3 * np.sin(x / 6) * np.cos(y / 9),
                                               size=50.0, spacing=0.5))
    yield "thin plate, 2 mm (closed)", triangles(syn.slab(syn.plane(40.0, spacing=0.5), 2.0))
    yield "open, two holes", triangles(syn.punch_holes(
        syn.height_field(lambda x, y: 0.05 * x * y / 10, size=40.0, spacing=0.5),
        [(3.0, 2.0), (-8.0, -6.0)], 4.0))
    yield "noisy (0.1 mm)", triangles(syn.height_field(lambda x, y: 2 * np.sin(x / 5), size=40.0,
                                                       spacing=0.5, noise=0.1, seed=2))


def _child(n: int, r: float) -> None:
    """Fresh-process measurement (run by :func:`_fresh`)."""
    V, F = _surface(n)
    t = time.perf_counter()
    import numba  # noqa: F401

    t_numba = time.perf_counter() - t
    from stelaevis._core import neighbours as nb

    w1, c1, _ = _timed(lambda: nb.mesh_best_fit_planes(V, F, r))
    w2, c2, _ = _timed(lambda: nb.mesh_best_fit_planes(V, F, r))
    print(json.dumps({"import_numba": t_numba, "first": [w1, c1], "second": [w2, c2]}))


def _fresh(n: int, r: float, empty_cache: bool) -> dict:
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        if empty_cache:
            env["NUMBA_CACHE_DIR"] = tmp
        res = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", str(n),
                              "--radius", str(r)], env=env, check=True, capture_output=True,
                             text=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000, help="grid side (n² vertices)")
    ap.add_argument("--radius", type=float, default=10.0, help="ball radius r, mm")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement")
    ap.add_argument("--quick", action="store_true", help="skip the shuffled mesh")
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args.child, args.radius)
        return
    import numba

    from stelaevis._core import neighbours as nb

    print(f"machine: {machine()} | numba {numba.__version__}, {numba.get_num_threads()} threads",
          flush=True)
    V, F = _surface(args.n)
    r = args.radius
    nb.mesh_best_fit_planes(V[:2000], F[:1000] % 2000, r)      # load the kernels
    _speed(V, F, r, args.repeat, "carved surface (bench/occlusion.py), mesh order")
    if not args.quick:
        perm = np.random.default_rng(0).permutation(len(V))
        inv = np.argsort(perm)
        _speed(V[perm], inv[F], r, args.repeat, "the same surface, vertices in random order")
        Vs, Fs = _slab(round(args.n * 0.95))
        _speed(Vs, Fs, r, args.repeat, "closed slab (the surface of side 0.95 n, 20 mm thick)")
    print("agreement and accuracy (angle of the normals):", flush=True)
    _accuracy(V, F, r, 97, f"carved surface, r = {r:g}")
    print("  (on the exact lattices of the small meshes the 4th and 5th nearest sites can tie, or "
          "a site normal be exactly perpendicular: rounding decides those, the numpy code and the "
          "kernels each their own way; the jittered copies move every vertex by up to 0.05 mm "
          "in the plane, which removes the ties)", flush=True)
    rng = np.random.default_rng(5)
    for title, (v, f) in _small_meshes():
        _accuracy(v, f, 5.0, 7, title + ", r = 5")
        vj = v + np.c_[rng.uniform(-0.05, 0.05, (len(v), 2)), np.zeros(len(v))]
        _accuracy(vj, f, 5.0, 7, "  jittered")
    print("fresh processes (the mesh built before the clock starts):", flush=True)
    for label, n, empty in (("first call, kernels from numba's cache", args.n, False),
                            ("first call ever (empty numba cache: compiles), small mesh", 60,
                             True),
                            ("first call, kernels from numba's cache, small mesh", 60, False)):
        f = _fresh(n, r, empty)
        print(f"  {label} ({n * n:,} vertices): import numba {f['import_numba']:.3f} s, first "
              f"call {f['first'][0]:.3f} s wall ({f['first'][1]:.3f} s CPU), second call "
              f"{f['second'][0]:.3f} s", flush=True)
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
