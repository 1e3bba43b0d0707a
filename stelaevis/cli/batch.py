"""``stelaevis batch``: one pipeline over many files, locally or on a Dask cluster."""

from __future__ import annotations

import json

from stelaevis.cli._common import add_params


def register(sub) -> None:
    """Add the ``batch`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "batch",
        help="run a pipeline over many scans (local processes or a Dask cluster)",
        description="Run a processing pipeline over many mesh files. Outputs go to "
                    "OUTDIR/<stem>/ with a manifest.json each; finished jobs are skipped on "
                    "rerun (resume). Example pipeline file: "
                    '[{"op": "ambient_occlusion", "method": "vo", "radius": 10, "samples": 16}]',
    )
    p.add_argument("inputs", nargs="+", help="mesh files")
    p.add_argument("-o", "--outdir", required=True, help="output folder")
    p.add_argument("--pipeline", help="pipeline JSON file or JSON string")
    p.add_argument("--method", default=None,
                   help="shortcut for a one-step occlusion pipeline (e.g. vo)")
    add_params(p, "ambient_occlusion", only=("radius", "samples"))
    add_params(p, "read", only=("units",))
    p.add_argument("--engine", default="local", choices=["local", "dask"])
    p.add_argument("--workers", type=int, default=None, help="processes (default: CPU count)")
    p.add_argument("--scheduler", default=None,
                   help="address of an existing dask.distributed scheduler (tcp://host:8786)")
    p.add_argument("--overwrite", action="store_true", help="redo finished jobs")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis batch`` with the parsed ``args``; returns the exit status."""
    from stelaevis._core.errors import InvalidParameterError
    from stelaevis.batch import run_batch
    from stelaevis.cli._common import arguments

    if args.pipeline:
        pipeline = args.pipeline
    elif args.method:
        pipeline = [{"op": "ambient_occlusion", "method": args.method,
                     **arguments(args, "ambient_occlusion", only=("radius", "samples"))}]
    else:
        raise InvalidParameterError("give --pipeline FILE|JSON or --method (e.g. --method vo)")
    results = run_batch(args.inputs, pipeline, args.outdir, units=args.units,
                        engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                        overwrite=args.overwrite, progress_bar=not args.no_progress)
    failed = 0
    for r in results:
        line = f"{r.status:8s} {r.input}  ({r.seconds:.1f} s)"
        if r.error:
            failed += 1
            line += "\n         " + r.error.splitlines()[0]
        print(line)
    print(json.dumps({"done": sum(r.status == "done" for r in results),
                      "skipped": sum(r.status == "skipped" for r in results),
                      "failed": failed}))
    return 2 if failed else 0
