"""``stelaevis info FILE... [--units U] [--json]``: the validation report of each mesh file.

A file that cannot be read gets one error line and does not stop the others; the exit status is
0 when every file was read and 2 otherwise.
"""

from __future__ import annotations

import argparse
import sys

from stelaevis.cli._common import add_params


def register(subparsers) -> None:
    """Add the ``info`` subcommand to the subparsers ``sub``."""
    p = subparsers.add_parser(
        "info", help="validation report of mesh files (size in mm, holes, defects, units guess)",
        description="Read each mesh file and print its validation report: vertices, faces, "
                    "size in mm, mean edge length, holes, non-manifold edges, components, "
                    "degenerate faces, duplicate/unreferenced vertices, watertightness, "
                    "orientation and the unit decision. Exit status 0 if all files were read, "
                    "2 otherwise.")
    p.add_argument("files", nargs="+", metavar="FILE", help="mesh files")
    add_params(p, "read", only=("units",))
    p.add_argument("--json", action="store_true", help="print a JSON list instead of text")
    p.set_defaults(func=run)


def _note(message) -> str:
    return " ".join(str(message).split())


def run(args: argparse.Namespace) -> int:
    """Run ``stelaevis info`` with the parsed ``args``; returns the exit status."""
    import json
    import warnings

    from stelaevis.io.files import read, validate

    results = []
    failed = 0
    for i, path in enumerate(args.files):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                mesh = read(path, units=args.units)
                report = validate(mesh)
            notes = [_note(w.message) for w in caught]
        except Exception as exc:  # noqa: BLE001 - one bad file must not stop the others
            failed += 1
            kind = "error" if _is_ours(exc) else f"internal error ({type(exc).__name__})"
            msg = _note(exc)
            if not msg.startswith(str(path)):
                msg = f"{path}: {msg}"
            print(f"stelaevis: {kind}: {msg}", file=sys.stderr)
            results.append({"path": str(path), "error": msg})
            continue
        for n in notes:
            print(f"stelaevis: note: {n}", file=sys.stderr)
        if args.json:
            d = report.to_dict()
            d["notes"] = notes
            results.append(d)
        else:
            if i:
                print()
            print(report)
    if args.json:
        print(json.dumps(results, indent=2))
    return 2 if failed else 0


def _is_ours(exc: BaseException) -> bool:
    from stelaevis._core.errors import StelaevisError

    return isinstance(exc, (StelaevisError, OSError, ValueError))
