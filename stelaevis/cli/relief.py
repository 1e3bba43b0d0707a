"""``stelaevis relief``: relief / carving extraction (heights over the base, two-Gaussian mask)."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_output, add_params, add_progress, add_tiles


def register(sub) -> None:
    """Add the ``relief`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "relief",
        help="separate relief (raised or carved) from the base; heights and a region table",
        description="Heights over a smoothed base by global least squares, relief by a "
                    "two-component Gaussian mixture (Zatzarinni et al. 2009). Writes the mesh "
                    "with relief_height (mm), relief_mask and relief_region. Example: "
                    "stelaevis relief seal.ply -o seal_relief.ply --base-scale 8 "
                    "--table regions.csv",
    )
    add_input(p)
    add_output(p)
    add_params(p, "extract_relief")
    p.add_argument("--table", action="append", default=[],
                   help="write the region table to this .csv or .json (repeatable)")
    add_progress(p)
    add_tiles(p, "extract_relief")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis relief`` with the parsed ``args``; returns the exit status."""
    from stelaevis._core.fileutil import refuse_existing
    from stelaevis.cli._common import call, load, save
    from stelaevis.relief.extraction import relief_info, relief_table, write_relief_table

    if args.tiles:                 # out of core: heights and mask, no region table
        from stelaevis._core.errors import InvalidParameterError
        from stelaevis.cli._common import run_tiles

        if args.table:
            raise InvalidParameterError("--table needs the whole mesh's regions: leave it out "
                                        "with --tiles")
        res = run_tiles(args, "extract_relief")
        f = res.finish
        tau = f.get("threshold_mm")
        print(f"relief: {f.get('kind')}, threshold "
              f"{'none' if tau is None else f'{tau:.3f} mm'}, base scale "
              f"{res.params['base_scale']:g} mm, {f.get('pairs', 0)} tile pairs reconciled")
        return 0
    for path in args.table:        # before any work, and before the mesh is written
        refuse_existing(path, args.overwrite)
    mesh = load(args)
    out = call(args, "extract_relief", mesh, progress_bar=not args.no_progress)
    info = relief_info(out)
    tau = info["threshold_mm"]
    print(f"relief: {info['kind']}, {info['regions']} region(s), "
          f"{info['relief_area_mm2']:.1f} mm², threshold "
          f"{'none' if tau is None else f'{tau:.3f} mm'}, base scale {info['base_scale_mm']:g} mm")
    unc = [r["height_uncertainty_mm"] for r in relief_table(out)
           if r.get("height_uncertainty_mm") is not None]
    if unc:
        # what filling the base under the regions from their surroundings costs (the roughness
        # under a wide carving is not known: its depth cannot be better than this)
        print(f"height uncertainty of the regions (median |error| of their base, from the "
              f"uncarved surface): {min(unc):.3g}-{max(unc):.3g} mm")
    save(out, args)
    for path in args.table:
        write_relief_table(out, path, overwrite=args.overwrite)
        print(f"wrote {path}")
    return 0
