"""The ``stelaevis`` command line.

Each subcommand lives in its own module under ``stelaevis.cli`` and defines
``register(subparsers)``; the module imports heavy libraries only inside its ``run`` function, so
``stelaevis --help`` stays fast. The options of a capability's parameters come from its
declaration (:func:`stelaevis.cli._common.add_params`); a capability of
:mod:`stelaevis.registry` declared with ``cli="name"`` and no module of that name gets a
generated subcommand (:mod:`stelaevis.cli._generic`: read, call, write by kind). Library errors
become one clear line and exit status 2; no traceback unless ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from stelaevis._version import __version__

# subcommand modules, in the order they appear in --help
COMMANDS = [
    "info",
    "clean",
    "ao",
    "curvature",
    "edges",
    "enhance",
    "relief",
    "axis",
    "measure",
    "section",
    "project",
    "plate",
    "trace",
    "rollout",
    "relight",
    "batch",
    "sample",
]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (hand-written modules, then generated ones)."""
    parser = argparse.ArgumentParser(
        prog="stelaevis",
        description="Reveal carvings on whole 3D scans of carved stones. All lengths in mm.",
    )
    parser.add_argument("--version", action="version", version=f"stelaevis {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    registered = set()
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"stelaevis.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"stelaevis.cli.{name}":
                continue  # command not installed in this build
            raise
        mod.register(sub)
        registered.add(name)
    from stelaevis import registry
    from stelaevis.cli import _generic

    for command, caps in registry.cli_commands().items():
        if command not in registered:
            _generic.register(sub, command, caps)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    from stelaevis._core.errors import Cancelled, StelaevisError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        rc = args.func(args)
        return int(rc or 0)
    except Cancelled as exc:
        print(f"stelaevis: cancelled: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("stelaevis: interrupted", file=sys.stderr)
        return 130
    except StelaevisError as exc:
        if args.debug:
            raise
        print(f"stelaevis: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, MemoryError) as exc:
        if args.debug:
            raise
        print(f"stelaevis: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - last line of defence: no raw traceback for users
        if args.debug:
            raise
        print(f"stelaevis: internal error: {type(exc).__name__}: {exc}\n"
              "  rerun with --debug for the traceback and please report it", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
