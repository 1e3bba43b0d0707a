"""``stelaevis section``: a plane cut of a scan as a true-scale profile (SVG, CSV, DXF, PNG)."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``section`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "section",
        help="cross-section profile at true scale (SVG/CSV/DXF, plot PNG)",
        description="Cut the mesh with a plane (--origin and --normal) or along a line drawn "
                    "in a view (--line P0 P1 --view D) and export the ordered polylines in the "
                    "plane's 2-D coordinates, mm. The relief profile (deviation from a robust "
                    "base line) is added to CSV and plots for open profiles. Example: "
                    "stelaevis section s.ply --origin 0,0,0 --normal 1,0,0 -o profile.svg "
                    "--plot profile.png. Write negative numbers as --origin=-10,0,5.",
    )
    add_input(p)
    add_params(p, "cross_section", "section_from_line")
    p.add_argument("-o", "--output", action="append", default=[],
                   help="profile file: .svg (true scale), .csv, .dxf; repeat for several")
    p.add_argument("--plot", default=None, help="plot the profile (and relief) to this PNG/PDF")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis section`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis._core.errors import InvalidParameterError, StelaevisError
    from stelaevis.cli._common import call, load

    outs = list(args.output) + ([args.plot] if args.plot else [])
    if not outs:
        raise InvalidParameterError("nothing to write: give -o profile.svg|.csv|.dxf and/or --plot")
    for path in outs:
        if os.path.exists(path) and not args.overwrite:
            raise StelaevisError(f"{path} exists: pass --overwrite to replace it")
    mesh = load(args)
    if args.p0 is not None or args.p1 is not None:
        if args.p0 is None or args.p1 is None or args.view_direction is None:
            raise InvalidParameterError(
                "a section along a line needs --p0, --p1 and --view DX,DY,DZ")
        sec = call(args, "section_from_line", mesh, progress_bar=not args.no_progress)
    else:
        if args.origin is None or args.normal is None:
            raise InvalidParameterError(
                "give --origin X,Y,Z and --normal NX,NY,NZ (or --p0, --p1, --view)")
        sec = call(args, "cross_section", mesh, progress_bar=not args.no_progress)
    if not sec.polylines:
        raise StelaevisError("the plane does not cut the mesh: check --origin and --normal")
    print(f"{len(sec.polylines)} polyline(s), {sec.n_points} points, length {sec.length:.2f} mm")
    if sec.relief is not None:
        print(f"relief profile: depth {sec.relief.depth:.3f} mm, height {sec.relief.height:.3f} "
              f"mm below/above the robust base line")
    for path in args.output:
        sec.save(path, overwrite=args.overwrite)
        print(f"wrote {os.path.abspath(path)}")
    if args.plot:
        from stelaevis.measure.section import plot_profile

        plot_profile(sec, args.plot, overwrite=args.overwrite)
        print(f"wrote {os.path.abspath(args.plot)}")
    return 0
