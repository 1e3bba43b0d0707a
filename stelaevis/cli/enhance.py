"""``stelaevis enhance``: denoise along the prominent field and sharpen eroded carvings."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_output, add_params, add_progress


def register(sub) -> None:
    """Add the ``enhance`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "enhance",
        help="bilateral filter along the prominent field + inverse curvature flow (new mesh)",
        description="Remove scan noise along carving edges and sharpen eroded carvings (D.o.R. "
                    "enhancement); writes the moved mesh with 'enhance_displacement' in mm. "
                    "Example: stelaevis enhance stela.ply -o stela_enh.ply --sigma 1.5",
    )
    add_input(p)
    add_output(p)
    add_params(p, "enhance")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis enhance`` with the parsed ``args``; returns the exit status."""
    from stelaevis._core import names as N
    from stelaevis.cli._common import call, load, save

    mesh = load(args)
    out = call(args, "enhance", mesh, progress_bar=not args.no_progress)
    d = out.point_data[N.ENHANCE_DISPLACEMENT]
    print(f"{int(N.read_number(out, N.ENHANCE_ITERATIONS))} iterations "
          f"(stop: {N.read_text(out, N.ENHANCE_STOP)}), max |displacement| "
          f"{float(abs(d).max()):.4g} mm")
    save(out, args)
    return 0
