"""``stelaevis relight``: a raking-light stack of one side with its virtual RTI files."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``relight`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "relight",
        help="raking-light stack with cast shadows + virtual RTI (.ptm, .rti, .lp) of a side",
        description="Render one side of the mesh orthographically at the stated pixel size "
                    "under a ring of raking lights (Lambert shading, cast shadows by ray "
                    "casting) and write <stem>.tif (multi-page stack, resolution tags), one PNG "
                    "per light, <stem>.lp (light positions for RTI builders), <stem>.ptm (PTM "
                    "1.2), <stem>.rti (HSH) and <stem>.json (provenance). Nothing is written "
                    "until everything is computed. Example: stelaevis relight stela.ply "
                    "--pixel 0.2 -o relit/",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True, help="output folder (created)")
    add_params(p, "relight_to_folder")
    p.add_argument("--elevations", default="10,25", metavar="E1,E2,...",
                   help="light elevations above the image plane in degrees [default 10,25]")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_progress(p)
    p.set_defaults(func=run)


def _elevations(text: str) -> tuple[float, ...]:
    from stelaevis._core.errors import InvalidParameterError

    try:
        values = tuple(float(s) for s in str(text).split(",") if s.strip())
    except ValueError:
        values = ()
    if not values:
        raise InvalidParameterError(
            f"--elevations must be degrees separated by commas, e.g. 10,25; got {text!r}")
    return values


def run(args) -> int:
    """Run ``stelaevis relight`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis.cli._common import arguments, load
    from stelaevis.relight.files import relight_to_folder

    mesh = load(args)
    files = relight_to_folder(mesh, args.output, **arguments(args, "relight_to_folder"),
                              elevations=_elevations(args.elevations),
                              overwrite=args.overwrite, progress_bar=not args.no_progress)
    print(f"{len(files.images)} images at {files.stack.pixel:g} mm/px -> "
          f"{len(files.paths)} files")
    print(f"wrote {os.path.abspath(args.output)}")
    return 0
