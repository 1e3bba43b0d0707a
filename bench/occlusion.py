"""Benchmark of the occlusion family against the Embree floor measured in the same run.

Usage::

    .venv/bin/python bench/occlusion.py [--n 1000] [--spacing 0.5] [--gi-vertices 50000]

A synthetic carved surface (an n x n height field at ``spacing`` mm, with grooves and a
roughness) is built; VO (16 samples, r = 10 mm) runs on every vertex. The floor of each method
is the time Open3D's ``cast_rays`` / ``test_occlusions`` take for the same number of rays of
the same kind (rays counted by the tracer, rates measured here on pre-built tensors), so the
ratio says how much our vectorised generation + reduction + robust inside/outside costs on top
of pure ray tracing. Crytek AO, SVF and openness run on a subset of vertices, GI (1024 lights)
on ``--gi-vertices`` vertices; their ratios use the rays they actually traced.

Then (``--objects``, on by default) two objects that are not height fields, each in a fresh
Python process so that the first call pays what a GUI or CLI user pays (imports, numba's
kernel cache, the mesh context, the Embree scene and BVH, the planes): a closed carved block
(``synthetic.carved_block``, about ``--object-vertices`` vertices) and its open scan with holes
(``synthetic.open_scan``: no back, sides cut, five holes). For each: ``ambient_occlusion(
method="vo", samples=16)`` first and second call, the floor of the second (``cast_rays`` on the
very chords it traces, timed in the same process), and the exact VO (``method="vo"``, the
default) first and second call after them, with the ratios exact / sampled (and, with
``--fresh-exact``, on by default, the exact VO as the first call of a fresh process: what a
user of the default pays); for the open one the border
error against the closed block by distance to the open edge (vertex-normal frames on both, so
both draw the same samples). The height field also runs the exact VO (first and second call on
its scene) against its sampled VO.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

import numpy as np


def machine() -> str:
    la = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"{platform.platform()} | {platform.processor() or platform.machine()} | "
            f"{os.cpu_count()} CPUs | load avg {la[0]:.1f} {la[1]:.1f} {la[2]:.1f}")


def surface(n: int, spacing: float):
    from stelaevis import synthetic
    from stelaevis._core import meshutil
    size = (n - 1) * spacing
    rng = np.random.default_rng(0)
    k = rng.normal(size=(6, 4))

    def fn(x, y):
        z = 0.002 * size * np.sin(2 * np.pi * x / size) * np.cos(2 * np.pi * y / size)
        for i in range(6):    # six grooves 3 mm wide, 1.5 mm deep, random directions
            c, s = np.cos(k[i, 0]), np.sin(k[i, 0])
            u = c * x + s * y - k[i, 1] * size / 6
            z = z - 1.5 * np.exp(-u * u / (2 * 1.0 ** 2))
        z = z + 0.05 * np.sin(x * 1.7 + k[0, 2]) * np.sin(y * 2.3 + k[0, 3])
        return z

    m = synthetic.height_field(fn, size=size, spacing=spacing)
    return meshutil.triangles(m)


def rates(scene, o3d, n_rays: int, L: float, V: np.ndarray, reps: int = 1):
    """Rays/s of raw cast_rays and test_occlusions on near-surface rays of length L.

    The rays start at vertices in mesh order (coherent, as the methods' rays are: Embree is
    several times slower on rays in random order)."""
    rng = np.random.default_rng(1)
    idx = np.sort(rng.integers(0, len(V), n_rays))
    o = V[idx] - np.array([0, 0, L / 2]) - scene.center
    d = rng.normal(size=(n_rays, 3)) * 0.3
    d[:, 2] = 1.0
    d *= L / np.linalg.norm(d, axis=1, keepdims=True)
    r = np.hstack([o, d]).astype(np.float32)
    chunk = 1 << 20
    tens = [o3d.core.Tensor.from_numpy(np.ascontiguousarray(r[i:i + chunk]))
            for i in range(0, n_rays, chunk)]
    t = time.perf_counter()
    for _ in range(reps):
        for T in tens:
            scene.scene.cast_rays(T)
    cast = reps * n_rays / (time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(reps):
        for T in tens:
            scene.scene.test_occlusions(T, tnear=0.0, tfar=1.0)
    occl = reps * n_rays / (time.perf_counter() - t)
    return cast, occl


def main() -> None:
    import open3d as o3d

    from stelaevis.occlusion import ambient as O
    from stelaevis.occlusion._inside import Tracer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="grid side (n x n vertices)")
    ap.add_argument("--spacing", type=float, default=0.5, help="grid step, mm")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--radius", type=float, default=10.0)
    ap.add_argument("--subset", type=int, default=200_000,
                    help="vertices for Crytek AO, SVF and openness")
    ap.add_argument("--gi-vertices", type=int, default=50_000)
    ap.add_argument("--objects", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the closed carved block and its open scan (fresh processes)")
    ap.add_argument("--object-vertices", type=int, default=1_000_000)
    ap.add_argument("--only-objects", action="store_true", help="skip the height field")
    ap.add_argument("--warm-cache", action=argparse.BooleanOptionalAction, default=True,
                    help="before the objects' fresh processes, an untimed small run of each so "
                    "that numba's kernel cache is compiled (a user's first call loads it)")
    ap.add_argument("--fresh-exact", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the exact VO (the default) as the first call of a fresh "
                    "process on each object")
    ap.add_argument("--vo-repeats", type=int, default=2,
                    help="VO runs on the height field (the first is the table's; the first VO "
                    "run of a tracer also pays its certificate cells and, near the outline, "
                    "its pseudo-normals; the second is printed as the warm call)")
    args = ap.parse_args()
    r, ns = args.radius, args.samples
    print("machine:", machine())
    print("date:", time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    if args.only_objects:
        objects(args)
        return
    t = time.perf_counter()
    V, F = surface(args.n, args.spacing)
    print(f"surface: {len(V):,} vertices, {len(F):,} faces, spacing {args.spacing} mm "
          f"(built in {time.perf_counter() - t:.1f} s)")
    t = time.perf_counter()
    tr = Tracer(V, F, winding_radius=2 * r)
    print(f"Embree scene build {time.perf_counter() - t:.2f} s")

    probe = min(len(V) * ns, 4 << 20)
    rows = []
    state = {}

    def remeasure():
        # the machine is shared: measure the floor rates again right before each method
        state["cast"], state["occl"] = rates(tr.rs, o3d, probe, 2 * r, V)

    def report(name, nv, seconds, tr0, extra="", nominal=None, cpu=None):
        fl = tr0.n_cast / state["cast"] + tr0.n_occluded / state["occl"]
        nom = None if nominal is None else nominal / state["cast"]
        rows.append((name, nv, tr0.n_cast + tr0.n_occluded, seconds, fl, nom))
        print(f"{name:28s} {nv:>9,} vert  {tr0.n_cast + tr0.n_occluded:>12,} rays  "
              f"{seconds:7.2f} s " + (f"(CPU {cpu:.2f} s) " if cpu is not None else "")
              + f"  floor {fl:6.2f} s   ratio {seconds / fl:5.2f}  "
              + (f"vs {nominal:,} casts {seconds / nom:5.2f}  " if nom else "")
              + f"(cast {state['cast'] / 1e6:.2f}, occl {state['occl'] / 1e6:.2f} M/s; "
              f"general-path rays {tr0.n_general:,} winding {tr0.n_winding:,}) {extra}",
              flush=True)

    t, c = time.perf_counter(), time.process_time()
    frames = O.best_fit_frames(V, F, r)
    t_bfrp, c_bfrp = time.perf_counter() - t, time.process_time() - c
    print(f"best-fit planes (r = {r} mm): {t_bfrp:.2f} s, CPU {c_bfrp:.2f} s "
          f"({t_bfrp / len(V) * 1e6:.2f} s per million vertices); reused by every method below")
    normals = frames[0]

    tr = Tracer(V, F, winding_radius=2 * r)

    def vo_floor():
        """cast_rays on exactly the chords VO traces first (same chunks), Embree time only."""
        from stelaevis._core.neighbours import tangent_frame

        t1, t2 = tangent_frame(normals)
        Vc32 = tr.Vc.astype(np.float32)
        total = cpu = 0.0
        for i0, i1 in O._vertex_chunks(len(V), ns):
            idx = np.arange(i0, i1)
            R, _ = O.vo_chords(V[idx], Vc32[idx], normals[idx], t1[idx], t2[idx], r, ns)
            T = o3d.core.Tensor.from_numpy(R)
            t0, c0 = time.perf_counter(), time.process_time()
            tr.scene.cast_rays(T)
            total += time.perf_counter() - t0
            cpu += time.process_time() - c0
        return total, cpu

    remeasure()
    (f0, c0), dts, cpus = vo_floor(), [], []
    n_rep = max(args.vo_repeats, 1)
    for _ in range(n_rep):
        t, c = time.perf_counter(), time.process_time()
        vo = O.volumetric_obscurance(V, F, r, ns, normals=normals, tracer=tr)
        dts.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        f1, c1 = vo_floor()
    dt, cpu = dts[0], cpus[0]
    state["cast"] = len(V) * ns / (0.5 * (f0 + f1))
    fc = 0.5 * (c0 + c1)
    tr.n_cast //= n_rep
    tr.n_occluded //= n_rep
    report(f"VO ({ns} chords)", len(V), dt, tr,
           f"median VO {np.median(vo['vo']):.3f}; floor = cast_rays on the same chords, "
           f"{f0:.2f} s before, {f1:.2f} s after (CPU {c0:.2f}, {c1:.2f} s); CPU ratio "
           f"{cpu / fc:.2f}; all VO runs (wall / CPU s): "
           + ", ".join(f"{a:.2f}/{b:.2f}" for a, b in zip(dts, cpus, strict=True)),
           nominal=len(V) * ns, cpu=cpu)
    print(f"  chords certified single-crossing (height-field balls, no any-hit test): "
          f"{tr.n_certified // n_rep:,} of {len(V) * ns:,}")
    if n_rep > 1:
        print(f"  VO warm (second call on the tracer): {dts[1]:.2f} s (CPU {cpus[1]:.2f} s), "
              f"{dts[1] / (0.5 * (f0 + f1)):.2f}x the floor wall, {cpus[1] / fc:.2f}x CPU; "
              f"first / second {dts[0] / dts[1]:.2f} wall, {cpus[0] / cpus[1]:.2f} CPU")
    fl16 = len(V) * ns / state["cast"]
    print(f"VO from the raw mesh (best-fit frames {t_bfrp:.2f} s + VO {dt:.2f} s): "
          f"{t_bfrp + dt:.2f} s, ratio {(t_bfrp + dt) / fl16:.2f} vs the {len(V) * ns:,} "
          f"cast_rays floor {fl16:.2f} s")
    rows.append(("VO from the raw mesh (frames + VO)", len(V), None, t_bfrp + dt, None, fl16))

    # the exact VO (the default of method="vo") on the same mesh and scene: its first call
    # loads its compiled kernels and measures the edges, the second is warm
    from stelaevis.occlusion.exact import exact_volumetric_obscurance
    ex = []
    for _ in range(2):
        t, c = time.perf_counter(), time.process_time()
        res = exact_volumetric_obscurance(V, F, r, scene=tr.rs)
        ex.append((time.perf_counter() - t, time.process_time() - c))
    print(f"exact VO (h = r/10, {res['bricks']} bricks of {res['tile']}^3): first "
          f"{ex[0][0]:.2f} s (CPU {ex[0][1]:.2f} s), second {ex[1][0]:.2f} s (CPU "
          f"{ex[1][1]:.2f} s); exact / sampled ({ns} chords, frames given), first calls "
          f"{ex[0][0] / dts[0]:.2f} wall, {ex[0][1] / cpus[0]:.2f} CPU, last calls "
          f"{ex[1][0] / dts[-1]:.2f} wall, {ex[1][1] / cpus[-1]:.2f} CPU; median exact VO "
          f"{np.median(res['vo']):.3f}", flush=True)
    rows.append(("exact VO, second call", len(V), None, ex[1][0], None, fl16))

    rng = np.random.default_rng(2)
    sub = np.sort(rng.choice(len(V), min(args.subset, len(V)), replace=False))
    tr = Tracer(V, F, winding_radius=2 * r)
    remeasure()
    t = time.perf_counter()
    O.sphere_ao(V, F, r, ns, vertices=sub, tracer=tr)
    report(f"Crytek AO sphere ({ns})", len(sub), time.perf_counter() - t, tr,
           nominal=len(sub) * ns)
    tr = Tracer(V, F, winding_radius=2 * r)
    remeasure()
    t = time.perf_counter()
    O.sphere_ao(V, F, r, ns, vertices=sub, tracer=tr, hemisphere=True,
                normals=normals, _tag="ao_hemisphere_bfrp")
    report(f"Crytek AO hemisphere ({ns})", len(sub), time.perf_counter() - t, tr,
           nominal=len(sub) * ns)
    tr = Tracer(V, F, winding_radius=2 * r)
    remeasure()
    t = time.perf_counter()
    O.sky_view_factor(V, F, r, vertices=sub, normals=normals, tracer=tr)
    report("SVF (8 x 18, bisect 4)", len(sub), time.perf_counter() - t, tr)
    tr = Tracer(V, F, winding_radius=2 * r)
    remeasure()
    t = time.perf_counter()
    O.openness(V, F, r, vertices=sub, normals=normals, tracer=tr)
    report("positive openness", len(sub), time.perf_counter() - t, tr)
    gsub = sub[: min(args.gi_vertices, len(sub))]
    tr = Tracer(V, F, winding_radius=2 * r)
    remeasure()
    t = time.perf_counter()
    O.global_illumination(V, F, vertices=gsub, tracer=tr)
    dt = time.perf_counter() - t
    report("GI (1024 lights)", len(gsub), dt, tr,
           f"{tr.n_occluded / dt / 1e6:.2f} M rays/s")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {rss:,.0f} MB for {len(V):,} vertices "
          f"({rss * 1024 * 1024 / len(V):,.0f} bytes per vertex, including the scene)")
    print("\n| method | vertices | rays traced | time (s) | floor of those rays (s) | ratio "
          "| ratio vs N·n cast_rays |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, nv, nr, s, fl, nom in rows:
        if nr is None:     # frames + VO: only the ratio against the nominal cast floor
            print(f"| {name} | {nv:,} | - | {s:.2f} | - | - | {s / nom:.2f} |")
            continue
        print(f"| {name} | {nv:,} | {nr:,} | {s:.2f} | {fl:.2f} | {s / fl:.2f} | "
              + (f"{s / nom:.2f} |" if nom else "- |"))
    if args.objects:
        objects(args)


def objects_pair(vertices: int):
    """The closed carved block of about ``vertices`` vertices and its open scan with holes."""
    from stelaevis import synthetic

    return synthetic.carved_block_pair(vertices)


def first_call(which: str, vertices: int, r: float, ns: int, exact_only: bool = False) -> None:
    """One fresh process: first and second call, their floor, exact VO; prints one JSON line.

    With ``exact_only`` only the exact VO (the default of ``method="vo"``), first and second
    call: the first call a user of the default pays in a fresh process.
    """
    import json

    t = time.perf_counter()
    import pyvista as pv

    import stelaevis
    t_import = time.perf_counter() - t
    from stelaevis._core import meshutil

    closed, op = objects_pair(vertices)
    mesh = closed if which == "closed" else op
    V, F = meshutil.triangles(mesh)
    mesh = pv.PolyData.from_regular_faces(V, F)
    out = {"object": which, "vertices": len(V), "faces": len(F), "import_s": t_import}

    def timed(key, fn):
        t, c = time.perf_counter(), time.process_time()
        res = fn()
        out[key] = (time.perf_counter() - t, time.process_time() - c)
        return res

    if exact_only:
        timed("exact_first", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r))
        timed("exact_second", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r))
        print("RESULT " + json.dumps(out), flush=True)
        return
    timed("vo_first", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r,
                                                          samples=ns))
    res = timed("vo_second", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r,
                                                                 samples=ns))
    import open3d as o3d

    from stelaevis._core.context import context_of
    from stelaevis.occlusion import ambient as O

    ctx = context_of(V, F)
    tr = O._context_tracer(ctx, r)
    n, t1, t2 = ctx.frames(r)
    Vc32 = tr.Vc.astype(np.float32)
    wall = cpu = 0.0
    for i0, i1 in O._vertex_chunks(len(V), ns):
        R, _ = O.vo_chords(V[i0:i1], Vc32[i0:i1], n[i0:i1], t1[i0:i1], t2[i0:i1], r, ns)
        T = o3d.core.Tensor.from_numpy(R)
        t, c = time.perf_counter(), time.process_time()
        tr.scene.cast_rays(T)
        wall += time.perf_counter() - t
        cpu += time.process_time() - c
    out["floor"] = (wall, cpu)
    timed("exact_first", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r))
    timed("exact_second", lambda: stelaevis.ambient_occlusion(mesh, method="vo", radius=r))
    out["median_vo"] = float(np.median(res.point_data["vo"]))
    if which == "open":
        Vk, Fk = meshutil.triangles(closed)
        src = np.asarray(op.point_data["source_index"])
        d = meshutil.distance_to_boundary(V, F, max_distance=2 * r)
        near = np.flatnonzero(d < 2 * r)
        no_ = ctx.vertex_normals
        nk = context_of(Vk, Fk).vertex_normals
        a = O.volumetric_obscurance(V, F, r, ns, vertices=near, normals=no_)["vo"]
        b = O.volumetric_obscurance(Vk, Fk, r, ns, vertices=src[near], normals=nk)["vo"]
        err = np.abs(a - b) / b
        bands = []
        for lo, hi in ((0, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, 2.0)):
            k = (d[near] >= lo * r) & (d[near] < hi * r)
            bands.append((lo, hi, int(k.sum()), float(err[k].mean()), float(err[k].max())))
        out["border"] = bands
        out["border_fraction"] = float(np.mean(d < r))
    print("RESULT " + json.dumps(out), flush=True)


def objects(args) -> None:
    """The two objects, each in a fresh process (see the module docstring)."""
    import json
    import subprocess
    import sys

    print(f"\nobjects (fresh process each; r = {args.radius} mm, {args.samples} chords; "
          "wall / CPU s" + ("; numba's cache warmed by an untimed 150,000-vertex run of each"
                           if args.warm_cache else "") + "):", flush=True)
    print("| object | vertices | first VO | second VO | floor (cast_rays, its chords) | "
          "first / second | second / floor | exact VO first | exact second | exact first / "
          "second | exact / sampled, first | exact / sampled, second |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    border = None
    if args.warm_cache:
        # numba compiles its kernels once per install (and again after a kernel's source file
        # changes): a small run of each object first, untimed, so that the first calls below
        # load them from the cache as a user's do (>= 200,000 faces: the compiled paths)
        for which in ("closed", "open"):
            subprocess.run([sys.executable, __file__, "--first-call", which,
                            "--object-vertices", "150000", "--radius", str(args.radius),
                            "--samples", str(args.samples)], capture_output=True, check=True)
    for which in ("closed", "open"):
        p = subprocess.run([sys.executable, __file__, "--first-call", which,
                            "--object-vertices", str(args.object_vertices),
                            "--radius", str(args.radius), "--samples", str(args.samples)],
                           capture_output=True, text=True, check=True)
        line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
        o = json.loads(line[7:])
        f, s_, fl = o["vo_first"], o["vo_second"], o["floor"]
        ef, es = o["exact_first"], o["exact_second"]
        print(f"| {which} | {o['vertices']:,} | {f[0]:.2f} / {f[1]:.2f} | "
              f"{s_[0]:.2f} / {s_[1]:.2f} | {fl[0]:.2f} / {fl[1]:.2f} | "
              f"{f[0] / s_[0]:.2f} / {f[1] / s_[1]:.2f} | {s_[0] / fl[0]:.2f} / "
              f"{s_[1] / fl[1]:.2f} | {ef[0]:.2f} / {ef[1]:.2f} | {es[0]:.2f} / {es[1]:.2f} | "
              f"{ef[0] / es[0]:.2f} / {ef[1] / es[1]:.2f} | {ef[0] / f[0]:.2f} / "
              f"{ef[1] / f[1]:.2f} | {es[0] / s_[0]:.2f} / {es[1] / s_[1]:.2f} |", flush=True)
        if "border" in o:
            border = o
    if args.fresh_exact:
        print("\nexact VO (the default of method=\"vo\") as the first call of a fresh process "
              "(wall / CPU s):")
        print("| object | first call | second call | first / second |")
        print("|---|---:|---:|---:|")
        for which in ("closed", "open"):
            p = subprocess.run([sys.executable, __file__, "--first-call", which,
                                "--object-vertices", str(args.object_vertices),
                                "--radius", str(args.radius), "--exact-only"],
                               capture_output=True, text=True, check=True)
            line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
            o = json.loads(line[7:])
            ef, es = o["exact_first"], o["exact_second"]
            print(f"| {which} | {ef[0]:.2f} / {ef[1]:.2f} | {es[0]:.2f} / {es[1]:.2f} | "
                  f"{ef[0] / es[0]:.2f} / {ef[1] / es[1]:.2f} |", flush=True)
    if border is not None:
        print(f"\nopen object: {border['border_fraction']:.1%} of the vertices within r of an "
              "open edge; VO relative error against the closed block (vertex-normal frames):")
        for lo, hi, k, mean, mx in border["border"]:
            print(f"  distance {lo:g}-{hi:g} r: {k:,} vertices, mean {mean:.2%}, max {mx:.2%}")


if __name__ == "__main__":
    import sys

    if "--first-call" in sys.argv:
        ap = argparse.ArgumentParser()
        ap.add_argument("--first-call", choices=("closed", "open"))
        ap.add_argument("--object-vertices", type=int, default=1_000_000)
        ap.add_argument("--radius", type=float, default=10.0)
        ap.add_argument("--samples", type=int, default=16)
        ap.add_argument("--exact-only", action="store_true")
        a = ap.parse_args()
        first_call(a.first_call, a.object_vertices, a.radius, a.samples, a.exact_only)
    else:
        main()
