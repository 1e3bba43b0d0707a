"""Batch processing: one pipeline over many scans, on local processes or a Dask cluster.

A pipeline is a list of steps, each ``{"op": NAME, **keyword arguments}`` naming a stelaevis
function: a capability declared ``batch`` in :mod:`stelaevis.registry` (see :func:`operations`),
whose declared parameters the keywords are checked against. Every input file becomes one job:
read (with its unit) → the steps in order → outputs in ``outdir/<stem>/``: the final mesh as PLY
(scalars and colours), line drawings as VTP, rasters as TIFF/PNG/JSON, and ``manifest.json``
with the provenance of everything (input SHA-256, parameters, unit, version, timings). A job
whose manifest already records the same input hash and pipeline is skipped, so an interrupted
batch resumes where it stopped. One failing file is reported and does not stop the others.

Engines: ``"local"`` (a process pool, ``workers`` processes) or ``"dask"`` (an existing
``dask.distributed`` scheduler given by its address, or a local cluster when none is given) —
the same job function runs on either.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from stelaevis import registry
from stelaevis._core.errors import InvalidParameterError

__all__ = [
    "JobResult",
    "load_pipeline",
    "operations",
    "process_one",
    "run_batch",
]


def operations() -> list[str]:
    """The step names a pipeline may use.

    Returns
    -------
    list of str
        Every capability of :mod:`stelaevis.registry` declared ``batch``, in declaration order.
    """
    return [cap.name for cap in registry.capabilities("batch")]


@dataclass
class JobResult:
    """What one job did: its status, its outputs and its timing.

    Parameters
    ----------
    input : str
        The input file.
    status : {"done", "skipped", "failed"}
        ``skipped``: its manifest already recorded the same input hash and pipeline.
    outputs : list of str
        The files written (the final mesh first).
    seconds : float
        Wall time of the job.
    error : str, optional
        The error message of a failed job.
    """

    input: str
    status: str
    outputs: list[str] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None

    def to_dict(self) -> dict:
        """The result as a plain dict (for the manifest)."""
        return dict(self.__dict__)


def load_pipeline(spec: str | os.PathLike | Sequence[dict]) -> list[dict]:
    """A pipeline from a JSON file, a JSON string or a list of steps, validated.

    Parameters
    ----------
    spec : str, os.PathLike or sequence of dict
        A JSON file, a JSON string (a list of steps, or ``{"steps": [...]}``), or the steps:
        each ``{"op": NAME, **keyword arguments}``.

    Returns
    -------
    list of dict
        The steps (copies).

    Raises
    ------
    InvalidParameterError
        Not valid JSON, no steps, a step without ``op``, an unknown op or an unknown keyword
        (the message names the step).
    """
    if isinstance(spec, (str, os.PathLike)):
        text = str(spec)
        if os.path.exists(text):
            with open(text, encoding="utf-8") as fh:
                text = fh.read()
        try:
            steps = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InvalidParameterError(
                f"pipeline is not valid JSON ({exc}); expected a list like "
                '[{"op": "ambient_occlusion", "method": "vo", "radius": 10}]'
            ) from None
    else:
        steps = list(spec)
    if isinstance(steps, dict):
        steps = steps.get("steps", [])
    if not isinstance(steps, list) or not steps:
        raise InvalidParameterError("pipeline must be a non-empty list of steps")
    for i, step in enumerate(steps):
        if not isinstance(step, dict) or "op" not in step:
            raise InvalidParameterError(f"pipeline step {i} must be an object with an 'op' key")
        known = operations()
        if step["op"] not in known:
            raise InvalidParameterError(
                f"pipeline step {i}: unknown op {step['op']!r}; known: {', '.join(known)}"
            )
        try:
            registry.get(step["op"]).check_arguments({k: v for k, v in step.items()
                                                      if k != "op"})
        except ValueError as exc:
            raise InvalidParameterError(f"pipeline step {i}: {exc}") from None
    return [dict(s) for s in steps]


def _resolve(op: str) -> Callable:
    return registry.resolve(registry.get(op))


def _atomic_json(path: Path, data) -> None:
    from stelaevis._core.fileutil import atomic_write_text

    atomic_write_text(path, json.dumps(data, indent=2, default=str))


def process_one(path: str, steps: list[dict], outdir: str, *, units: str = "auto",
                overwrite: bool = False) -> JobResult:
    """Run the pipeline on one file; the job function of both engines.

    Never raises: a failure is reported in the result.

    Parameters
    ----------
    path : str
        The input mesh file.
    steps : list of dict
        The validated pipeline (:func:`load_pipeline`).
    outdir : str
        The batch's output folder; the job writes into ``outdir/<stem>/``.
    units : str
        Unit of the input's coordinates (``"auto"``, ``"mm"``, ``"cm"``, ``"m"``).
    overwrite : bool
        Recompute even when the manifest records the same input and pipeline.

    Returns
    -------
    JobResult
        Status ``"done"``, ``"skipped"`` or ``"failed"`` with its outputs and timing.
    """
    import pyvista as pv

    from stelaevis._core import provenance
    from stelaevis.io.files import read, write

    t0 = time.perf_counter()
    stem = Path(path).stem
    job_dir = Path(outdir) / stem
    manifest_path = job_dir / "manifest.json"
    try:
        sha = provenance.sha256_file(path)
        if manifest_path.exists() and not overwrite:
            try:
                old = json.loads(manifest_path.read_text())
                if old.get("input_sha256") == sha and old.get("pipeline") == steps \
                        and old.get("status") == "done":
                    return JobResult(path, "skipped", old.get("outputs", []),
                                     time.perf_counter() - t0)
            except (OSError, ValueError):
                pass
        job_dir.mkdir(parents=True, exist_ok=True)
        mesh = read(path, units=units)
        outputs: list[str] = []
        timings = []
        for i, step in enumerate(steps):
            kwargs = {k: v for k, v in step.items() if k != "op"}
            ts = time.perf_counter()
            result = _resolve(step["op"])(mesh, **kwargs)
            timings.append({"op": step["op"], "seconds": round(time.perf_counter() - ts, 3)})
            if isinstance(result, pv.PolyData) and result.faces.size == 0 \
                    and result.n_lines > 0:
                p = job_dir / f"{stem}_{i}_{step['op']}.vtp"
                write(result, p, overwrite=True)
                outputs.append(str(p))
            elif isinstance(result, pv.PolyData):
                mesh = result
            elif isinstance(result, (list, tuple)) and result and hasattr(result[0], "save"):
                for r in result:
                    saved = r.save(job_dir, f"{stem}_{getattr(r, 'side', i)}", overwrite=True)
                    outputs.extend(str(s) for s in (saved if isinstance(saved, (list, tuple))
                                                    else [saved]))
            else:
                raise InvalidParameterError(
                    f"op {step['op']!r} returned {type(result).__name__}, which batch cannot save"
                )
        final = job_dir / f"{stem}.ply"
        write(mesh, final, overwrite=True)
        outputs.insert(0, str(final))
        seconds = time.perf_counter() - t0
        _atomic_json(manifest_path, {
            "status": "done",
            "input": os.path.abspath(path),
            "input_sha256": sha,
            "units": units,
            "pipeline": steps,
            "outputs": outputs,
            "timings": timings,
            "seconds": round(seconds, 3),
            "provenance": provenance.record(mesh),
        })
        return JobResult(path, "done", outputs, seconds)
    except BaseException as exc:  # noqa: BLE001 - a job reports, never kills the batch
        if isinstance(exc, KeyboardInterrupt):
            raise
        return JobResult(path, "failed", [], time.perf_counter() - t0,
                         f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")


def run_batch(
    inputs: Iterable[str | os.PathLike],
    pipeline: str | os.PathLike | Sequence[dict],
    outdir: str | os.PathLike,
    *,
    units: str = "auto",
    engine: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
) -> list[JobResult]:
    """Run a pipeline on every input, locally or on a Dask cluster.

    Parameters
    ----------
    inputs : iterable of str or os.PathLike
        The mesh files.
    pipeline : str, os.PathLike or sequence of dict
        The steps (see :func:`load_pipeline`).
    outdir : str or os.PathLike
        Output folder: ``outdir/<stem>/`` per input, and the batch's report.
    units : str
        Unit of the inputs' coordinates (``"auto"``, ``"mm"``, ``"cm"``, ``"m"``).
    engine : {"local", "dask"}
        ``local``: a process pool of ``workers`` processes (default: CPU count; 1 runs in this
        process). ``dask``: submit to the ``dask.distributed`` scheduler at ``scheduler``
        (e.g. ``"tcp://10.0.0.5:8786"``), or to a local cluster of ``workers`` when None.
    workers : int, optional
        Processes of the local pool or of the local Dask cluster.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    overwrite : bool
        Recompute jobs whose manifest records the same input and pipeline.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction_of_jobs_done, message)``; returning False cancels pending jobs.

    Returns
    -------
    list of JobResult
        One per input, in order.

    Raises
    ------
    InvalidParameterError
        No inputs, an input that is not a file, an invalid pipeline or an unknown engine.
    Cancelled
        ``progress`` returned False.
    """
    from stelaevis._core.errors import Cancelled
    from stelaevis._core.progress import Progress

    steps = load_pipeline(pipeline)
    files = [os.fspath(p) for p in inputs]
    if not files:
        raise InvalidParameterError("no input files given")
    for f in files:
        if not os.path.isfile(f):
            raise InvalidParameterError(f"{f}: not a file (check the path or the glob)")
    os.makedirs(outdir, exist_ok=True)
    outdir = os.fspath(outdir)
    results: dict[int, JobResult] = {}
    prog = Progress(len(files), "batch", progress_bar=progress_bar, progress=progress)
    try:
        if engine == "local":
            n = workers or os.cpu_count() or 1
            if n <= 1 or len(files) == 1:
                for i, f in enumerate(files):
                    results[i] = process_one(f, steps, outdir, units=units, overwrite=overwrite)
                    prog.advance(1)
            else:
                import multiprocessing as mp
                from concurrent.futures import ProcessPoolExecutor, as_completed

                ctx = mp.get_context("spawn")  # no forked VTK/Embree state
                with ProcessPoolExecutor(max_workers=min(n, len(files)), mp_context=ctx) as ex:
                    futs = {ex.submit(process_one, f, steps, outdir, units=units,
                                      overwrite=overwrite): i for i, f in enumerate(files)}
                    try:
                        for fut in as_completed(futs):
                            results[futs[fut]] = fut.result()
                            prog.advance(1)
                    except (Cancelled, KeyboardInterrupt):
                        for fut in futs:
                            fut.cancel()
                        raise
        elif engine == "dask":
            try:
                from dask.distributed import Client, LocalCluster, as_completed
            except ImportError:
                raise InvalidParameterError(
                    "engine='dask' needs dask.distributed: pip install 'stelaevis[batch]'"
                ) from None
            cluster = None
            if scheduler:
                client = Client(scheduler)
            else:
                cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=None)
                client = Client(cluster)
            try:
                futs = [client.submit(process_one, f, steps, outdir, units=units,
                                      overwrite=overwrite, pure=False) for f in files]
                index = {f.key: i for i, f in enumerate(futs)}
                try:
                    for fut in as_completed(futs):
                        results[index[fut.key]] = fut.result()
                        prog.advance(1)
                except (Cancelled, KeyboardInterrupt):
                    client.cancel(futs)
                    raise
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        else:
            raise InvalidParameterError(f"unknown engine {engine!r}: use 'local' or 'dask'")
    finally:
        prog.close()
    ordered = [results[i] for i in range(len(files))]
    _atomic_json(Path(outdir) / "batch_summary.json",
                 {"pipeline": steps, "jobs": [r.to_dict() for r in ordered]})
    return ordered
