"""``stelaevis edges``: relief-edge line drawing as 3-D polylines and a true-scale SVG."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``edges`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "edges",
        help="relief edges / ridges / valleys / demarcating curves as polylines (+ SVG drawing)",
        description="Extract relief edges (zero crossings of the relief normal curvature across "
                    "the prominent direction) as polylines on the surface; write them as VTP or "
                    "OBJ, and optionally as an orthographic SVG at true scale. Example: "
                    "stelaevis edges stela.ply -o stela_edges.vtp --svg stela.svg --view front",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True, help="lines file (.vtp or .obj)")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_params(p, "relief_edges")
    p.add_argument("--svg", default=None, help="also write an orthographic SVG drawing")
    p.add_argument("--view", default="front",
                   help="SVG view: front/back/left/right/top/bottom or a direction 'x,y,z'")
    p.add_argument("--scale", type=float, default=1.0,
                   help="SVG scale in paper mm per object mm (1 = 1:1, 0.2 = 1:5)")
    add_progress(p)
    p.set_defaults(func=run)


def _view(text: str):
    from stelaevis._core.errors import InvalidParameterError

    if "," not in text:
        return text
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3:
        raise InvalidParameterError(f"--view must be a side name or 'x,y,z', got {text!r}")
    return v


def run(args) -> int:
    """Run ``stelaevis edges`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis._core import names as N
    from stelaevis._core.errors import MeshFileError
    from stelaevis.cli._common import call, load
    from stelaevis.dor.edges import lines_to_svg, write_lines

    for path in (args.output, args.svg):
        if path and os.path.exists(path) and not args.overwrite:
            raise MeshFileError(path, "file exists", "pass --overwrite to replace it")
    view = _view(args.view)
    mesh = load(args)
    lines = call(args, "relief_edges", mesh, progress_bar=not args.no_progress)
    write_lines(lines, args.output, overwrite=args.overwrite)
    print(f"{lines.n_lines} polylines, {lines.n_points} points "
          f"(threshold {N.read_number(lines, N.LINES_THRESHOLD):.4g})")
    print(f"wrote {os.path.abspath(args.output)}")
    if args.svg:
        lines_to_svg(lines, args.svg, view=view, scale=args.scale, mesh=mesh,
                     overwrite=args.overwrite)
        print(f"wrote {os.path.abspath(args.svg)}")
    return 0
