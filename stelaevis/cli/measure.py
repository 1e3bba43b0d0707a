"""``stelaevis measure``: distances, geodesics, volumes, carving area/volume/depth of a scan."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params

KINDS = ("distance", "volume", "area", "carving-volume", "depth")


def parse_point(text: str):
    """``"X,Y,Z"`` (mm) → list of 3 floats, or ``"123"`` → vertex id."""
    from stelaevis._core.errors import InvalidParameterError

    s = str(text).strip()
    try:
        if "," not in s:
            return int(s)
        vals = [float(v) for v in s.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 3:
        raise InvalidParameterError(
            f"expected a point X,Y,Z in mm (e.g. --a=-10,0,5) or a vertex id, got {text!r}")
    return vals


def _outputs(p) -> None:
    p.add_argument("--json", default=None, help="also save the record to this JSON file")
    p.add_argument("--csv", default=None, help="also save the record to this CSV file")
    p.add_argument("--overwrite", action="store_true", help="replace the files if they exist")


def _region(p, capability: str, required: bool = True) -> None:
    p.add_argument("--mask-array", required=required, metavar="NAME",
                   help="point array selecting the region (non-zero = selected), e.g. "
                        "carved_mask or relief_mask")
    add_params(p, capability)


def register(sub) -> None:
    """Add the ``measure`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "measure",
        help="measure distances, geodesics, volume, carving area/volume/depth (mm)",
        description="Measurements on the 3-D model; every result is a record (value, unit, "
                    "method, inputs) that --json/--csv save. Points are X,Y,Z in mm (snapped to "
                    "the surface) or vertex ids; write negative coordinates as --a=-10,0,5. "
                    "Examples: `stelaevis measure s.ply distance --a 0,0,0 --b 10,0,0 "
                    "--geodesic`, `stelaevis measure s.ply volume`, `stelaevis measure s.ply "
                    "depth --mask-array carved_mask --json depth.json`.",
    )
    add_input(p)
    kinds = p.add_subparsers(dest="what", metavar="WHAT", required=True)
    d = kinds.add_parser("distance", help="Euclidean or geodesic distance between two points")
    d.add_argument("--a", required=True, help="first point X,Y,Z (mm) or vertex id")
    d.add_argument("--b", required=True, help="second point X,Y,Z (mm) or vertex id")
    d.add_argument("--geodesic", action="store_true", help="distance along the surface")
    add_params(d, "geodesic_distance", "euclidean_distance")
    d.add_argument("--path", default=None,
                   help="with --geodesic: save the path as CSV (x_mm,y_mm,z_mm) to this file")
    _outputs(d)
    v = kinds.add_parser("volume", help="enclosed volume of a closed mesh (mm^3)")
    add_params(v, "volume")
    v.add_argument("--plane-origin", default=None, metavar="X,Y,Z",
                   help="volume between the surface and a plane through this point ...")
    v.add_argument("--plane-normal", default=None, metavar="NX,NY,NZ",
                   help="... with this normal")
    _outputs(v)
    a = kinds.add_parser("area", help="surface area of a region (mm^2)")
    a.add_argument("--mask-array", required=True, metavar="NAME", help="point array of the region")
    _outputs(a)
    cv = kinds.add_parser("carving-volume",
                          help="material removed by a carving relative to a fitted reference")
    _region(cv, "carving_volume")
    _outputs(cv)
    dp = kinds.add_parser("depth", help="carving depth over a region or at a point")
    _region(dp, "carving_depth", required=False)
    dp.add_argument("--at", default=None, help="depth at this point X,Y,Z (mm) or vertex id")
    dp.add_argument("--radius", type=float, default=10.0,
                    help="with --at: radius of the local reference fit, mm (default 10)")
    _outputs(dp)
    p.set_defaults(func=run)


def _point_list(text):
    return [float(x) for x in parse_point(text)] if "," in str(text) else None


def run(args) -> int:
    """Run ``stelaevis measure`` with the parsed ``args``; returns the exit status."""
    import os

    import numpy as np

    from stelaevis._core.errors import InvalidParameterError
    from stelaevis._core.fileutil import refuse_existing
    from stelaevis.cli._common import arguments, load
    from stelaevis.measure import measurements as M

    for out in (args.json, args.csv, getattr(args, "path", None)):
        if out:                            # before any work
            refuse_existing(out, args.overwrite)
    mesh = load(args)
    what = args.what
    if what == "distance":
        a, b = parse_point(args.a), parse_point(args.b)
        if args.geodesic:
            rec = M.geodesic_distance(mesh, a, b, **arguments(args, "geodesic_distance"),
                                      path=True)
        else:
            rec = M.euclidean_distance(mesh, a, b, **arguments(args, "euclidean_distance"))
    elif what == "volume":
        plane = None
        if args.plane_origin is not None or args.plane_normal is not None:
            plane = (_point_list(args.plane_origin or ""), _point_list(args.plane_normal or ""))
            if None in plane:
                raise InvalidParameterError(
                    "a plane needs --plane-origin X,Y,Z and --plane-normal NX,NY,NZ")
        rec = M.volume(mesh, **arguments(args, "volume"), plane=plane)
    elif what == "area":
        rec = M.region_area(mesh, args.mask_array)
    elif what == "carving-volume":
        rec = M.carving_volume(mesh, args.mask_array, **arguments(args, "carving_volume"))
    else:
        if (args.at is None) == (args.mask_array is None):
            raise InvalidParameterError(
                "depth needs exactly one of --mask-array NAME or --at X,Y,Z")
        kwargs = arguments(args, "carving_depth")
        if args.at is not None:
            kwargs.pop("ring")
            rec = M.carving_depth(mesh, parse_point(args.at), **kwargs, radius=args.radius)
        else:
            rec = M.carving_depth(mesh, args.mask_array, **kwargs)
    print(rec)
    for key in ("a_snap_distance", "b_snap_distance", "path_length", "cap_area", "max_depth",
                "mean_depth", "surface_area", "projected_area"):
        if key in rec.extra and rec.extra[key] is not None:
            print(f"  {key}: {float(rec.extra[key]):.6g}")
    if getattr(args, "path", None) and "path" in rec.extra:
        P = np.asarray(rec.extra["path"])
        text = "x_mm,y_mm,z_mm\n" + "\n".join(f"{x:.6f},{y:.6f},{z:.6f}" for x, y, z in P) + "\n"
        from stelaevis._core.fileutil import atomic_write_text

        atomic_write_text(refuse_existing(args.path, args.overwrite), text)
        print(f"wrote {os.path.abspath(args.path)}")
    for out in (args.json, args.csv):
        if out:
            M.save_measurements([rec], out, overwrite=args.overwrite)
            print(f"wrote {os.path.abspath(out)}")
    return 0
