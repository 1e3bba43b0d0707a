"""``stelaevis curvature``: curvature tensors as point arrays, or the D.o.R. colouring."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_output, add_params, add_progress, add_tiles


def register(sub) -> None:
    """Add the ``curvature`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "curvature",
        help="per-vertex curvature (k1, k2, directions, H, K, shape index) or D.o.R. colouring",
        description="Fit a quadric (or cubic) at every vertex within a radius in mm and write "
                    "the principal curvatures and directions, mean/Gaussian curvature, shape "
                    "index and curvedness as point arrays; with --color, the prominent-"
                    "direction colouring atan(lambda * kappa_p) (concave dark). Example: "
                    "stelaevis curvature stela.ply -o stela_curv.ply --radius 3 --color",
    )
    add_input(p)
    add_output(p)
    p.add_argument("--color", "--colour", action="store_true", dest="color",
                   help="prominent-direction colouring (curvature_coloring) instead of the "
                        "tensor arrays (curvature)")
    add_params(p, "curvature", "curvature_coloring")
    add_progress(p)
    add_tiles(p, "curvature_coloring")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis curvature`` with the parsed ``args``; returns the exit status."""
    from stelaevis._core import names as N
    from stelaevis.cli._common import call, load, save

    if args.tiles:                       # out of core: the colouring only
        from stelaevis._core.errors import InvalidParameterError
        from stelaevis.cli._common import run_tiles

        if not args.color:
            raise InvalidParameterError("--tiles runs the colouring (--color); the tensor "
                                        "arrays are in-core only")
        res = run_tiles(args, "curvature_coloring")
        print(f"lambda = {res.finish['curvature_lambda']:.4g} mm")
        return 0
    mesh = load(args)
    if args.color:
        out = call(args, "curvature_coloring", mesh, progress_bar=not args.no_progress)
        print(f"lambda = {N.read_number(out, N.CURVATURE_LAMBDA):.4g} mm")
    else:
        out = call(args, "curvature", mesh, progress_bar=not args.no_progress)
    save(out, args)
    return 0
