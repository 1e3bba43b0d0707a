"""``stelaevis project``: orthographic rasters (DEM, mask, layers) of the principal sides."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress, vec3


def register(sub) -> None:
    """Add the ``project`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "project",
        help="orthographic DEM/layer rasters of the sides at a known mm/pixel (TIFF, PNG, JSON)",
        description="Project the mesh orthographically on its principal sides (PCA: e1 up, e2 "
                    "width, e3 thickness) or given directions, by parallel ray casting at the "
                    "stated pixel size. Writes per view <stem>_<side>_dem.tif (float32 mm), "
                    "_mask.tif, one TIFF per layer (resolution tags in pixels/cm), a PNG figure "
                    "with a scale bar and a JSON sidecar. Example: stelaevis project s_vo.ply "
                    "--pixel 0.5 --sides all --layer vo -o views/",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True, help="output folder")
    add_params(p, "project")
    p.add_argument("--direction", action="append", default=[], metavar="DX,DY,DZ",
                   help="extra viewing direction (repeat for several)")
    p.add_argument("--layer", action="append", default=[],
                   help="point array to project (vo, curvature_color, relief_mask, RGB...); "
                        "repeat or comma-separate")
    p.add_argument("--stem", default=None, help="file name stem (default: the input's name)")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis project`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis._core.errors import StelaevisError
    from stelaevis.cli._common import arguments, load
    from stelaevis.measure.projection import project

    layers = [s.strip() for item in args.layer for s in item.split(",") if s.strip()]
    sides = [] if args.sides.strip().lower() == "none" else args.sides
    dirs = [vec3(d, "--direction") for d in args.direction] or None
    stem = args.stem or os.path.splitext(os.path.basename(args.input))[0]
    mesh = load(args)
    kwargs = arguments(args, "project")
    kwargs["sides"] = sides
    rasters = project(mesh, directions=dirs, layer=layers or None, **kwargs,
                      progress_bar=not args.no_progress)
    if not args.overwrite:
        for r in rasters:
            side_json = os.path.join(args.output, f"{stem}_{r.side}.json")
            if os.path.exists(side_json):
                raise StelaevisError(f"{side_json} exists: pass --overwrite to replace the views")
    os.makedirs(args.output, exist_ok=True)
    for r in rasters:
        paths = r.save(args.output, stem, overwrite=args.overwrite)
        H, W = r.shape
        print(f"{r.side}: {W} x {H} px at {r.pixel:g} mm/px, {int(r.mask.sum())} px on the "
              f"object -> {len(paths)} files")
    print(f"wrote {os.path.abspath(args.output)}")
    return 0
