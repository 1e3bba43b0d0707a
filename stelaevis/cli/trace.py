"""``stelaevis trace``: a tracing of the relief regions at a true scale (SVG, PNG, JSON)."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``trace`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "trace",
        help="tracing: the relief regions' outlines in an orthographic view at a true scale",
        description="Draw the outlines of the relief regions (relief_mask, computed with "
                    "extract_relief's defaults when the file has none, or any 0/1 point array "
                    "given with --layer) as closed black lines in the orthographic view that "
                    "faces them, with a scale bar and a caption. Writes STEM.svg (1 user unit "
                    "= 1 paper mm: prints at the scale), STEM.png (at --dpi) and STEM.json. "
                    "Example: stelaevis trace birdbath.vtp -o birds.svg --largest 2 --fill grey",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True,
                   help="output file STEM.svg: the stem of the .svg, .png and .json")
    p.add_argument("--formats", default="svg,png",
                   help="files written besides the JSON record, comma-separated: svg, png "
                        "[default svg,png]")
    add_params(p, "trace")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis trace`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis._core import names
    from stelaevis._core.errors import InvalidParameterError
    from stelaevis._core.fileutil import refuse_existing
    from stelaevis.cli._common import arguments, load
    from stelaevis.documents.tracing import tracing_paths
    from stelaevis.measure.tracing import trace

    formats = [s.strip() for s in args.formats.split(",") if s.strip()]
    try:
        paths = tracing_paths(args.output, formats)     # a bad name or format before any work
    except ValueError as exc:
        raise InvalidParameterError(str(exc)) from None
    for p in paths.values():
        refuse_existing(p, args.overwrite)
    mesh = load(args)
    kwargs = arguments(args, "trace")
    if kwargs.get("layer") == names.RELIEF_MASK and names.RELIEF_MASK not in \
            mesh.point_data.keys():
        from stelaevis.relief.extraction import extract_relief

        print("no relief_mask in the file: extract_relief with its defaults")
        mesh = extract_relief(mesh, progress_bar=not args.no_progress)
    result = trace(mesh, **kwargs, progress_bar=not args.no_progress)
    written = result.save(args.output, formats=formats, overwrite=args.overwrite)
    areas = ", ".join(f"{r.area_mm2:.0f}" for r in result.regions[:6])
    print(f"{result.name}: {len(result.regions)} region(s) of "
          f"{result.parameters['regions_found']} traced (surface areas {areas} mm²), view "
          f"{result.view}, scale {result.scale_label}, {result.dpi:.4g} dpi = "
          f"{result.pixel:.4g} mm per pixel")
    for p in written:
        print(f"wrote {os.path.abspath(p)}")
    return 0
