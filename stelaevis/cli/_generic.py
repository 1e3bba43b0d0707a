"""The subcommand of a capability declared with ``cli=`` and no hand-written module.

``stelaevis <command> INPUT -o OUTPUT [--param VALUE ...]``: read the mesh, call the function
with the declared parameters (options from :func:`stelaevis.cli._common.add_params`), and save
the result by the capability's kind: a mesh (``scalar``, ``surface``, ``lines``), rasters in a
folder (``raster``), or the printed record / figures (``measurement``, ``info``; ``--json``).
"""

from __future__ import annotations

import argparse
import functools

from stelaevis import registry
from stelaevis.cli._common import add_input, add_output, add_params, add_progress

MESH_KINDS = ("scalar", "surface", "lines")


def _example_value(p) -> str:
    """A value for the help's example: the parameter's default, else its choices' first."""
    if p.default is not None and not isinstance(p.default, bool):
        d = p.default
        if isinstance(d, (tuple, list)):
            return ",".join(str(x) for x in d)
        return f"{d:g}" if isinstance(d, float) else str(d)
    if getattr(p, "choices", None):
        return str(p.choices[0])
    if p.type == "vector":
        return "X,Y,Z"
    return p.cli_flag.lstrip("-").replace("-", "_").upper()


def register(sub, command: str, caps: list[registry.Capability]) -> None:
    """Add ``command`` for the single capability in ``caps``."""
    if len(caps) != 1 or " " in caps[0].cli:
        names = ", ".join(c.name for c in caps)
        raise ValueError(f"the CLI command {command!r} serves {names}: a command shared by "
                         "several capabilities, or a nested one, needs a hand-written module")
    cap = caps[0]
    flags = " ".join(f"{p.cli_flag} {_example_value(p)}" for p in cap.cli_params[:2]
                     if p.type != "bool")
    p = sub.add_parser(
        command, help=cap.label[:1].lower() + cap.label[1:],
        description=f"{cap.description} Example: stelaevis {command} in.ply -o out.ply {flags}"
        .replace("%", "%%"),
    )
    if cap.inputs:
        add_input(p)
    if cap.kind in MESH_KINDS:
        add_output(p)
    elif cap.kind == "raster":
        p.add_argument("-o", "--output", required=True, help="output folder")
        p.add_argument("--overwrite", action="store_true", help="replace existing files")
    else:
        p.add_argument("--json", default=None, help="also write the result to this JSON file")
        p.add_argument("--overwrite", action="store_true", help="replace JSON if it exists")
    add_params(p, cap)
    add_progress(p)
    p.set_defaults(func=functools.partial(run, cap.name))


def run(name: str, args: argparse.Namespace) -> int:
    import inspect
    import os

    from stelaevis._core.fileutil import refuse_existing
    from stelaevis.cli._common import call, load, save

    cap = registry.get(name)
    if getattr(args, "json", None):
        refuse_existing(args.json, args.overwrite)            # before any work
    inputs = [load(args)] if cap.inputs else []
    extra = {}
    if "progress_bar" in inspect.signature(registry.resolve(cap)).parameters:
        extra["progress_bar"] = not args.no_progress
    result = call(args, cap, *inputs, **extra)
    if cap.kind in MESH_KINDS:
        save(result, args)
    elif cap.kind == "raster":
        stem = os.path.splitext(os.path.basename(args.input))[0] if cap.inputs else name
        os.makedirs(args.output, exist_ok=True)
        for r in result:
            r.save(args.output, stem, overwrite=args.overwrite)
        print(f"wrote {os.path.abspath(args.output)}")
    else:
        print(result)
        if args.json and cap.kind == "measurement":
            registry.resolve("save_measurements")([result], args.json, overwrite=args.overwrite)
            print(f"wrote {os.path.abspath(args.json)}")
        elif args.json:
            import json

            from stelaevis._core.fileutil import atomic_write_text
            from stelaevis._core.provenance import _json_default

            data = result.to_dict() if hasattr(result, "to_dict") else result
            atomic_write_text(refuse_existing(args.json, args.overwrite),
                              json.dumps(data, indent=2, default=_json_default))
            print(f"wrote {os.path.abspath(args.json)}")
    return 0
