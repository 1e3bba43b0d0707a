"""``stelaevis plate``: the standard views at a true scale on paper (PDF, SVG, TIFF, JSON)."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``plate`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "plate",
        help="publication plate: the standard views at a true scale (PDF, SVG, TIFF)",
        description="Orient the object (long axis up, the side of most relief to the front), "
                    "ray cast the standard views at the pixel that prints at --dpi, and lay "
                    "them out on paper at --scale with a scale bar, an up arrow, the name and "
                    "the provenance. Writes STEM.pdf (every sheet), STEM.svg (or STEM_k.svg), "
                    "STEM.tif and STEM.json. Example: stelaevis plate stela.ply --layers "
                    "vo,curvature_color --scale 0.5 -o plate.pdf",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True,
                   help="output file STEM.pdf (or .svg, .tif): the stem of every file")
    p.add_argument("--layers", default="vo,curvature_color",
                   help="point arrays shown, comma-separated, one set of sheets each (vo and "
                        "curvature_color are computed when missing) [default vo,curvature_color]")
    p.add_argument("--formats", default="pdf,svg,tif",
                   help="files written, comma-separated: pdf, svg, tif [default pdf,svg,tif]")
    add_params(p, "plate")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis plate`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis._core.errors import InvalidParameterError
    from stelaevis.cli._common import arguments, load
    from stelaevis.documents.plate import plate_paths
    from stelaevis.measure.plate import plate

    layers = [s.strip() for s in args.layers.split(",") if s.strip()]
    formats = [s.strip() for s in args.formats.split(",") if s.strip()]
    try:
        plate_paths(args.output, 1, formats)   # a bad name or format before any work
    except ValueError as exc:
        raise InvalidParameterError(str(exc)) from None
    mesh = load(args)
    kwargs = arguments(args, "plate")
    result = plate(mesh, layers=layers, **kwargs, progress_bar=not args.no_progress)
    paths = result.save(args.output, formats=formats, overwrite=args.overwrite)
    print(f"{result.name}: {len(result.views)} views at {result.scale_label} on "
          f"{len(result.sheets)} {result.paper} {result.orientation} sheet(s) "
          f"({result.arrangement}), pixel {result.pixel:.4g} mm = {result.dpi:g} dpi; frame "
          f"up {result.frame['up_source']}, front {result.frame['front_source']}")
    for p in paths:
        print(f"wrote {os.path.abspath(p)}")
    return 0
