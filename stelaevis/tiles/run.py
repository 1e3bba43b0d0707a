"""Run a capability tile by tile on a local or remote Dask cluster, resumably.

:func:`run_tiled` is the one entry point: statistics pass → parameters resolved once →
tile plan → one task per tile (each worker reads its tile from the file, runs the in-core
kernels, writes its core vertices' results to ``tiles/tile_NNNNN.npz``) → the results are
stitched into per-vertex ``.npy`` arrays as they arrive → the capability's global pass → the
output (a PLY with the scalars, or a folder of ``.npy`` arrays).

Resume: the work folder (``<out_path>.tiles/``) holds ``manifest.json`` keyed by the input's
SHA-256 and the resolved parameters. A tile whose result file carries the same key is never
computed again, whether the previous run crashed, was cancelled, or lost a worker: a task
checks for its result before computing, so even a task that Dask reschedules after a worker
died does not redo finished work. ``events.log`` records every start and end of a tile
computation (``start``/``done``, tile, process id), which is what the tests count.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stelaevis._core.errors import Cancelled, InvalidParameterError, MeshFileError

#: bump when a change makes earlier tile results unusable (part of the resume key)
FORMAT = 1
MANIFEST = "manifest.json"


# ------------------------------------------------------------------------------ helpers
def parse_bytes(value) -> int:
    """Bytes of ``4GB``, ``4 GiB``, ``3.5e9``, ``800MB`` or an int."""
    if isinstance(value, (int, float)):
        return int(value)
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([kKmMgGtT]?)(i?)[bB]?\s*", str(value))
    if not m:
        raise InvalidParameterError(f"memory_limit {value!r}: use e.g. '4GB' or a byte count")
    base = 1024 if m.group(3) else 1000
    power = " kmgt".index(m.group(2).lower() or " ")
    return int(float(m.group(1)) * base ** power)


def peak_rss() -> int:
    """Peak resident memory of this process so far, bytes.

    Linux: ``VmHWM`` of ``/proc/self/status`` (the high-water mark of this program's own
    memory). ``ru_maxrss`` is the fallback; on Linux it also counts the parent's memory at
    the fork of a spawned worker (it survives ``execve``), so it overstates workers.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _json_dump(path: str, obj) -> None:
    from stelaevis._core.fileutil import atomic_write_text

    atomic_write_text(path, json.dumps(obj, indent=1, default=_json_default))


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    raise TypeError(f"not JSON-able: {type(o).__name__}")


@dataclass
class Frame:
    """The whole mesh's frame, handed to every tile (see :mod:`stelaevis.tiles.stats`)."""

    center: np.ndarray
    lo: np.ndarray
    extent: float
    mean_edge: float
    area_per_vertex: float

    @classmethod
    def of(cls, stats) -> Frame:
        """The frame of a mesh from its statistics (:class:`~stelaevis.tiles.stats.MeshStats`)."""
        return cls(np.asarray(stats.center, float), np.asarray(stats.lo, float),
                   float(stats.extent), float(stats.mean_edge), float(stats.area_per_vertex))


@dataclass
class _StatsView:
    """The few statistics a tile reader needs (small to send to a worker)."""

    n_vertices: int
    max_edge: float
    block: int
    vertex_blocks: np.ndarray
    face_blocks: np.ndarray


@dataclass
class TiledResult:
    """What :func:`run_tiled` did.

    Attributes
    ----------
    out_path : the output (PLY, or folder of ``.npy`` arrays).
    arrays : array name -> ``.npy`` path (the stitched per-vertex arrays).
    work_dir, manifest : the resume folder and its manifest.
    n_tiles, computed, reused : the tiles; those computed by this run; those found done.
    params : the resolved parameters (automatic values fixed); halo (mm).
    finish : what the global pass decided (λ, grey limits, open edges...).
    seconds : wall time; timings: per phase.
    peak_rss : peak resident memory of this (coordinating) process, bytes.
    worker_peak_rss : process id -> peak resident memory of that worker process, bytes.
    """

    out_path: str
    arrays: dict
    work_dir: str
    manifest: str
    n_tiles: int
    computed: list = field(default_factory=list)
    reused: list = field(default_factory=list)
    params: dict = field(default_factory=dict)
    halo: float = 0.0
    finish: dict = field(default_factory=dict)
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    peak_rss: int = 0
    worker_peak_rss: dict = field(default_factory=dict)
    n_vertices: int = 0


def _event(work_dir: str, text: str) -> None:
    """One line appended to ``events.log`` (O_APPEND: whole lines from concurrent writers)."""
    line = f"{time.time():.3f} {text}\n".encode()
    fd = os.open(os.path.join(work_dir, "events.log"), os.O_WRONLY | os.O_APPEND | os.O_CREAT,
                 0o644)
    try:
        os.write(fd, line)
    finally:
        os.close(fd)


def read_events(work_dir: str) -> list[tuple[str, int, int]]:
    """(kind, tile, pid) for every line of ``events.log`` (kind ``start`` or ``done``)."""
    path = os.path.join(os.fspath(work_dir), "events.log")
    out = []
    if not os.path.exists(path):
        return out
    with open(path, encoding="ascii") as fh:
        for line in fh:
            parts = line.split()
            if len(parts) >= 4:
                out.append((parts[1], int(parts[2]), int(parts[3])))
    return out


def _tile_file(work_dir: str, index: int) -> str:
    return os.path.join(work_dir, "tiles", f"tile_{index:05d}.npz")


def _tile_done(path: str, key: str) -> bool:
    """A finished result for this run's key (unreadable or foreign files count as not done)."""
    if not os.path.exists(path):
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            return str(z["key"]) == key
    except Exception:  # noqa: BLE001 - a torn or foreign file is simply recomputed
        return False


# ------------------------------------------------------------------------------ the task
def tile_task(spec: dict) -> dict:
    """Compute one tile (runs on a worker; a plain function of a JSON-able dict).

    Skips the work when the tile's result file already carries the run's key.
    """
    import platform

    t0 = time.perf_counter()
    work, index, key = spec["work_dir"], int(spec["index"]), spec["key"]
    out = _tile_file(work, index)
    base = {"index": index, "pid": os.getpid(), "host": platform.node()}
    if _tile_done(out, key):
        return {**base, "status": "reused", "seconds": 0.0, "peak_rss": peak_rss()}
    threads = int(spec.get("threads", 1))
    if threads > 0:             # 0: leave the process's settings alone (serial runs)
        os.environ["STELAEVIS_THREADS"] = str(threads)
        try:
            import numba

            numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
        except Exception:  # noqa: BLE001 - numba absent or fixed: the kernels still run
            pass
    _event(work, f"start {index} {os.getpid()}")
    from stelaevis.io.stream import PlyFile
    from stelaevis.tiles import capabilities
    from stelaevis.tiles.extract import load_tile

    cap = capabilities.get(spec["capability"])
    sv = _StatsView(**spec["stats"])
    sv.vertex_blocks = np.asarray(sv.vertex_blocks, float).reshape(-1, 6)
    sv.face_blocks = np.asarray(sv.face_blocks, np.int64).reshape(-1, 2)
    fr = spec["frame"]
    frame = Frame(np.asarray(fr["center"], float), np.asarray(fr["lo"], float),
                  float(fr["extent"]), float(fr["mean_edge"]), float(fr["area_per_vertex"]))
    ply = PlyFile(spec["path"])
    t_read = time.perf_counter()
    tm = load_tile(ply, sv, spec["lo"], spec["hi"], float(spec["halo"]))
    tm.index = index
    t_read = time.perf_counter() - t_read
    ply.close()
    params = dict(spec["params"])
    res = cap.run(tm, params, frame)
    payload = {"key": np.array(key), "gid": tm.gid[tm.core]}
    for name, arr in res["arrays"].items():
        payload[f"a:{name}"] = np.asarray(arr)
    for name, val in res.get("extra", {}).items():
        payload[f"x:{name}"] = np.asarray(val)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    tmp = f"{out}.{os.getpid()}.tmp.npz"
    np.savez(tmp, **payload)
    os.replace(tmp, out)
    seconds = time.perf_counter() - t0
    _event(work, f"done {index} {os.getpid()} {seconds:.2f}")
    return {**base, "status": "computed", "seconds": seconds, "read_seconds": t_read,
            "n_core": int(tm.n_core), "n_loaded": int(len(tm.V)), "n_faces": int(len(tm.F)),
            "peak_rss": peak_rss()}


# ------------------------------------------------------------------------------ finishing
class _Context:
    """What a capability's global pass gets (see :mod:`stelaevis.tiles.capabilities`)."""

    def __init__(self, params, stats, store, ply, work_dir, n_tiles, block):
        self.params, self.stats, self.store, self.ply = params, stats, store, ply
        self.work_dir, self.n_tiles, self.block = work_dir, n_tiles, block

    def gather_extra(self, name: str) -> list:
        out = []
        for i in range(self.n_tiles):
            with np.load(_tile_file(self.work_dir, i), allow_pickle=False) as z:
                k = f"x:{name}"
                if k in z.files:
                    out.append(z[k])
        return out


def _stitch(store, work_dir: str, index: int, outputs: dict) -> None:
    with np.load(_tile_file(work_dir, index), allow_pickle=False) as z:
        gid = z["gid"]
        for name in outputs:
            store.scatter(name, gid, z[f"a:{name}"])


# ------------------------------------------------------------------------------ execution
def _execute(specs: list[dict], scheduler, workers: int, memory_limit: int, threads: int,
             on_result: Callable[[dict], bool]) -> None:
    """Run ``tile_task`` on every spec.

    ``on_result`` is called in the caller's process as each finishes and returns False to
    cancel the rest (then :class:`Cancelled` is raised).
    """
    if not specs:
        return
    if scheduler in ("serial", "sync", "synchronous"):
        for spec in specs:
            if on_result(tile_task({**spec, "threads": 0})) is False:
                raise Cancelled("tiled run cancelled")
        return
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InvalidParameterError(
            "tiled runs on a cluster need dask.distributed: pip install 'stelaevis[batch]' "
            "(or scheduler='serial' to run the tiles one after the other here)") from None
    cluster = None
    own_client = True
    if scheduler is None:
        env = {"STELAEVIS_THREADS": str(threads), "NUMBA_NUM_THREADS": str(threads),
               "OMP_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads),
               "MKL_NUM_THREADS": str(threads)}
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                               memory_limit=int(memory_limit), dashboard_address=None,
                               env=env)
        client = Client(cluster)
    elif isinstance(scheduler, str):
        client = Client(scheduler)
    else:
        client, own_client = scheduler, False
    try:
        futs = [client.submit(tile_task, s, pure=False,
                              key=f"stelaevis-tile-{s['key'][:12]}-{s['index']:05d}")
                for s in specs]
        pending = set(futs)
        try:
            for fut in as_completed(futs):
                pending.discard(fut)
                try:
                    res = fut.result()
                finally:
                    fut.release()       # nothing to recompute if its worker dies later
                if on_result(res) is False:
                    raise Cancelled("tiled run cancelled")
        except BaseException:
            client.cancel(list(pending), force=True)
            raise
    finally:
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()


# ------------------------------------------------------------------------------ main entry
def run_tiled(path: str | os.PathLike, capability: str, params: dict | None = None,
              out_path: str | os.PathLike | None = None, *, tiles="auto",
              scheduler=None, workers: int = 2, memory_limit="4GB", threads_per_worker: int = 1,
              progress: Callable[[float, str], bool | None] | None = None,
              progress_bar: bool = False, resume: bool = True, overwrite: bool = False,
              keep_tiles: bool = False, work_dir: str | os.PathLike | None = None,
              max_tile_vertices: int | None = None) -> TiledResult:
    """Run ``capability`` on a big binary PLY tile by tile and write per-vertex results.

    Parameters
    ----------
    path : str or os.PathLike
        Binary PLY (little or big endian), triangles, in mm.
    capability : {"ambient_occlusion", "curvature_coloring"}
        Keyword names and defaults as :func:`stelaevis.ambient_occlusion` and
        :func:`stelaevis.curvature_coloring`.
    params : dict, optional
        The capability's keyword arguments. Automatic values (the curvature radius, the base
        radius, λ) are fixed once for the whole mesh and recorded in the manifest.
    out_path : str or os.PathLike, optional
        ``*.ply``: the input mesh with the result scalars (binary PLY); any other path: a
        folder of ``<array>.npy`` files (one row per vertex, ``np.load(..., mmap_mode="r")``).
        Default: ``<input stem>_<capability>.ply`` next to the input.
    tiles : "auto" or int
        "auto": tiles as large as the worker memory allows (at least one per worker); an int:
        at least that many tiles.
    scheduler : None, str, dask.distributed.Client or "serial"
        None: a local cluster of ``workers`` processes (``processes=True``); an address such
        as ``"tcp://10.0.0.5:8786"``: that cluster; a Client: it; ``"serial"``: the tiles one
        after the other in this process (no Dask).
    workers : int
        Processes of the local cluster.
    memory_limit : str or int
        Memory per worker (e.g. ``"4GB"``): the local cluster's limit (a worker above it is
        restarted and its tile rescheduled) and the size of the tiles.
    threads_per_worker : int
        Embree and numba threads in each worker.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels: running
        tiles are dropped, finished ones stay on disk, :class:`~stelaevis.Cancelled` is raised
        and a later call with ``resume=True`` goes on from there.
    progress_bar : bool
        A tqdm bar.
    resume : bool
        Reuse finished tiles (and a finished output) of an earlier run with the same input
        hash and parameters.
    overwrite : bool
        Replace an existing output.
    keep_tiles : bool
        Keep the per-tile results after the output is written (default: removed; the manifest
        and the stitched arrays stay in the work folder).
    work_dir : str, optional
        The resume folder (default ``<out_path>.tiles``).
    max_tile_vertices : int, optional
        Override the per-tile vertex budget derived from ``memory_limit``.

    Returns
    -------
    TiledResult

    Raises
    ------
    MeshFileError, InvalidParameterError, InvalidMeshError, Cancelled

    Examples
    --------
    >>> from stelaevis.tiles import run_tiled
    >>> res = run_tiled("stone.ply", "ambient_occlusion", {"method": "vo", "radius": 10},
    ...                 "stone_vo.ply", workers=2, memory_limit="4GB")
    >>> res.computed, res.worker_peak_rss
    """
    from stelaevis import __version__
    from stelaevis._core.progress import Progress
    from stelaevis.io.stream import PlyFile, copy_with_arrays
    from stelaevis.tiles import capabilities
    from stelaevis.tiles.plan import TilePlan, plan_tiles, tiles_for_budget
    from stelaevis.tiles.stats import MeshStats, mesh_stats, sha256_file
    from stelaevis.tiles.store import ArrayStore

    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    cap = capabilities.get(capability)
    path = os.path.abspath(os.fspath(path))
    ply = PlyFile(path)                                # validates the file before any work
    if out_path is None:
        stem = os.path.splitext(path)[0]
        out_path = f"{stem}_{capability}.ply"
    out_path = os.path.abspath(os.fspath(out_path))
    as_ply = out_path.lower().endswith(".ply")
    if os.path.exists(out_path) and os.path.samefile(out_path, path):
        raise MeshFileError(out_path, "is the input file; refusing to overwrite it",
                            "write to another file")
    work = os.path.abspath(os.fspath(work_dir)) if work_dir else out_path + ".tiles"
    os.makedirs(os.path.join(work, "tiles"), exist_ok=True)
    mpath = os.path.join(work, MANIFEST)
    mem = parse_bytes(memory_limit)
    prog = Progress(1000, "tiled " + capability, progress_bar=progress_bar, progress=progress)

    def report(fraction: float, message: str) -> bool:
        """Forward to the progress callback / bar; False when the user cancelled."""
        prog.desc = message
        try:
            delta = int(1000 * min(max(fraction, 0.0), 1.0)) - prog.done
            if delta > 0:
                prog.advance(delta)
            else:
                prog.check()
        except Cancelled:
            return False
        return True

    old = None
    if resume and os.path.exists(mpath):
        try:
            with open(mpath, encoding="utf-8") as fh:
                old = json.load(fh)
        except (OSError, ValueError):
            old = None
    # ---- statistics (reused when the input hash is the same)
    t0 = time.perf_counter()
    sha = sha256_file(path)
    if old and old.get("sha256") == sha and old.get("stats"):
        stats = MeshStats.from_json(old["stats"])
        stats.path = path
    else:
        stats = mesh_stats(path, sha256=sha,
                           progress=lambda f, m: report(0.05 * f, m))
        if not report(0.05, "mesh statistics"):
            raise Cancelled("tiled run cancelled")
    timings["stats"] = time.perf_counter() - t0
    # ---- parameters, key, plan
    p = cap.resolve(dict(params or {}), stats)
    halo_mm = float(cap.halo(p, stats))
    key_src = json.dumps({"format": FORMAT, "version": __version__, "sha256": sha,
                          "capability": capability, "params": p, "halo": halo_mm},
                         sort_keys=True, default=_json_default)
    key = hashlib.sha256(key_src.encode()).hexdigest()
    # a worker holds ~0.45 GB before its first tile (Python, numpy, Open3D, numba); the
    # tile's estimate (histogram cells) is an upper bound of what it loads
    budget = int(max_tile_vertices) if max_tile_vertices else \
        max(int((0.7 * mem - 0.5e9) / cap.bytes_per_vertex), 10_000)
    want = tiles_for_budget(tiles, stats.n_vertices)
    n_want = want if want is not None else (int(workers) if scheduler != "serial" else 1)
    plan_src = {"budget": budget, "n_tiles": n_want}
    if old and old.get("key") == key and old.get("plan_request") == plan_src:
        plan = TilePlan.from_json(old["plan"])
    else:
        plan = plan_tiles(stats, halo_mm, budget=budget, n_tiles=n_want)
        old = None if (old and old.get("key") != key) else old
    outputs = cap.outputs(p)
    manifest = {
        "format": FORMAT, "stelaevis": __version__, "input": path, "sha256": sha,
        "capability": capability, "params": p, "key": key, "halo_mm": halo_mm,
        "plan_request": plan_src, "plan": plan.to_json(), "stats": stats.to_json(),
        "out_path": out_path, "outputs": {k: list(v) for k, v in outputs.items()},
        "tiles": {}, "complete": False,
    }
    if old and old.get("key") == key:
        manifest["tiles"] = {k: v for k, v in old.get("tiles", {}).items()}
        if old.get("complete") and os.path.exists(out_path) and not overwrite:
            res = TiledResult(out_path, old.get("arrays", {}), work, mpath, len(plan),
                              [], list(range(len(plan))), p, halo_mm, old.get("finish", {}),
                              time.perf_counter() - t_start, timings, peak_rss(), {},
                              stats.n_vertices)
            prog.close()
            return res
    if os.path.exists(out_path) and not overwrite:
        raise MeshFileError(out_path, "already exists; refusing to overwrite it",
                            "choose another name, or pass overwrite=True (--overwrite)")
    _json_dump(mpath, manifest)
    # ---- arrays: created once; tiles already stitched into them are not stitched again
    store = ArrayStore(os.path.join(work, "arrays"), stats.n_vertices)
    fresh = not all(store.exists(n) for n in outputs) or not manifest["tiles"]
    if fresh:
        for t in manifest["tiles"].values():
            t["stitched"] = False
        for name, (code, width) in outputs.items():
            store.create(name, code, width)
    # ---- tiles
    t0 = time.perf_counter()
    frame = Frame.of(stats)
    sview = {"n_vertices": stats.n_vertices, "max_edge": stats.max_edge, "block": stats.block,
             "vertex_blocks": stats.vertex_blocks.tolist(),
             "face_blocks": stats.face_blocks.tolist()}
    fdict = {"center": frame.center.tolist(), "lo": frame.lo.tolist(), "extent": frame.extent,
             "mean_edge": frame.mean_edge, "area_per_vertex": frame.area_per_vertex}
    computed, reused = [], []
    wpeak: dict[int, int] = {}
    n_tiles = len(plan)
    weight = np.array([max(t.n_core, 1) for t in plan.tiles], float)
    weight /= weight.sum()
    done_w = 0.0
    specs = []
    for t in plan.tiles:
        rec = manifest["tiles"].get(str(t.index), {})
        if _tile_done(_tile_file(work, t.index), key):
            if not rec.get("stitched"):
                _stitch(store, work, t.index, outputs)
                rec["stitched"] = True
                manifest["tiles"][str(t.index)] = {**rec, "status": "done"}
            reused.append(t.index)
            done_w += weight[t.index]
            continue
        specs.append({"work_dir": work, "index": t.index, "key": key, "path": path,
                      "capability": capability, "params": p, "halo": halo_mm,
                      "lo": t.lo.tolist(), "hi": t.hi.tolist(), "stats": sview,
                      "frame": fdict, "threads": int(threads_per_worker)})
    _json_dump(mpath, manifest)
    if not report(0.05 + 0.85 * done_w, f"{len(reused)} of {n_tiles} tiles done"):
        raise Cancelled("tiled run cancelled")

    def on_result(res: dict) -> bool:
        nonlocal done_w
        i = int(res["index"])
        _stitch(store, work, i, outputs)
        # "reused" here means a rerun of a task whose first answer was lost with its worker:
        # the tile was still computed by this run (once)
        computed.append(i)
        wpeak[res["pid"]] = max(wpeak.get(res["pid"], 0), int(res.get("peak_rss", 0)))
        manifest["tiles"][str(i)] = {**{k: v for k, v in res.items() if k != "index"},
                                     "status": "done", "stitched": True}
        _json_dump(mpath, manifest)
        done_w += weight[i]
        return report(0.05 + 0.85 * done_w,
                      f"{len(computed) + len(reused)} of {n_tiles} tiles done")

    try:
        _execute(specs, scheduler, workers, mem, threads_per_worker, on_result)
    except Exception as exc:
        if type(exc).__name__ == "KilledWorker":     # dask: a task that kept killing workers
            from stelaevis._core.errors import StelaevisError

            raise StelaevisError(
                f"a tile killed its worker repeatedly ({exc}); usually it needs more memory "
                f"than memory_limit={memory_limit!r}: give the workers more memory, or smaller "
                "tiles (max_tile_vertices=...); finished tiles are kept for resume=True") from exc
        raise
    finally:
        _json_dump(mpath, manifest)
    timings["tiles"] = time.perf_counter() - t0
    # ---- global pass and output
    t0 = time.perf_counter()
    ctx = _Context(p, stats, store, ply, work, n_tiles, stats.block)
    finish = cap.finish(ctx)
    timings["finish"] = time.perf_counter() - t0
    if not report(0.95, "writing the output"):
        raise Cancelled("tiled run cancelled")
    t0 = time.perf_counter()
    # arrays named "_..." are the capability's own bookkeeping (tile of each vertex, ...)
    names = [n for n in list(outputs) + [n for n in store.names() if n not in outputs]
             if not n.startswith("_")]
    arrays = {n: store.path(n) for n in names}
    # provenance: parameters, unit, version, input hash (as stelaevis._core.provenance)
    comment = json.dumps({"tiled": capability, "params": p, "finish": finish, "unit": "mm",
                          "stelaevis": __version__, "input_sha256": sha},
                         separators=(",", ":"), default=_json_default)
    if as_ply:
        copy_with_arrays(ply, out_path, {n: _Rows(store, n) for n in names},
                         comments=[f"stelaevis_tiled {comment}"], overwrite=overwrite)
    else:
        os.makedirs(out_path, exist_ok=True)
        for n in names:
            dst = os.path.join(out_path, f"{n}.npy")
            if os.path.exists(dst) and not overwrite:
                raise MeshFileError(dst, "already exists; refusing to overwrite it",
                                    "choose another folder, or pass overwrite=True")
            os.replace(store.path(n), dst)
            arrays[n] = dst
    timings["write"] = time.perf_counter() - t0
    manifest.update(complete=True, finish=finish, arrays=arrays, timings=timings)
    _json_dump(mpath, manifest)
    if not as_ply:
        _json_dump(os.path.join(out_path, MANIFEST), manifest)
    if not keep_tiles:
        for t in plan.tiles:
            try:
                os.remove(_tile_file(work, t.index))
            except OSError:
                pass
    report(1.0, "done")
    prog.close()
    return TiledResult(out_path, arrays, work, mpath, n_tiles, computed, reused, p, halo_mm,
                       finish, time.perf_counter() - t_start, timings, peak_rss(), wpeak,
                       stats.n_vertices)


class _Rows:
    """A per-vertex array of the store seen as a sliceable sequence.

    One block read per slice, for the streaming PLY writer.
    """

    def __init__(self, store, name):
        self.store, self.name = store, name
        _, self.dtype, self.shape = store.info(name)
        self.ndim = len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, s: slice) -> np.ndarray:
        return self.store.read(self.name, s.start or 0, s.stop)
