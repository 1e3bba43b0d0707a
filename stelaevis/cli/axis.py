"""``stelaevis axis``: rotation axis of a sherd, drawing position, profile (SVG / CSV)."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_output, add_params, add_progress


def register(sub) -> None:
    """Add the ``axis`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "axis",
        help="rotation axis of an axially symmetric sherd; place it for drawing; profile",
        description="Fit the rotation axis from the normal lines, refine it by circular "
                    "sections, and write the sherd with the axis vertical (+z), rim up. "
                    "Example: stelaevis axis sherd.ply -o positioned.ply --profile profile.svg",
    )
    add_input(p)
    add_output(p)
    p.add_argument("--profile", action="append", default=[],
                   help="write the profile (radius against height) to .svg (true scale) or "
                        ".csv (repeatable)")
    add_params(p, "sherd_axis")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis axis`` with the parsed ``args``; returns the exit status."""
    import numpy as np

    from stelaevis._core.fileutil import refuse_existing
    from stelaevis.cli._common import call, load, save
    from stelaevis.relief.axis import axis_result, write_profile

    for path in args.profile:      # before any work, and before the mesh is written
        refuse_existing(path, args.overwrite)
    mesh = load(args)
    out = call(args, "sherd_axis", mesh, progress_bar=not args.no_progress)
    res = axis_result(out)
    p, d = np.asarray(res.point), np.asarray(res.direction)
    print(f"axis: point ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) mm, direction "
          f"({d[0]:.5f}, {d[1]:.5f}, {d[2]:.5f}); uncertainty ~{res.angle_error_estimate:.2f} "
          f"deg / {res.offset_error_estimate:.2f} mm; radial residual {res.residual_rms:.3f} mm")
    save(out, args)
    for path in args.profile:
        write_profile(res, path, overwrite=args.overwrite)
        print(f"wrote {path}")
    return 0
