"""``stelaevis sample``: write a bundled sample mesh, or regenerate/check ``sample_data/``."""

from __future__ import annotations

SAMPLE_NAMES = ["stela_closed", "stela_open", "relief", "sherd"]


def register(sub) -> None:
    """Add the ``sample`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "sample",
        help="write a sample mesh with ground truth (stela, relief, sherd)",
        description="Write one of the generated sample meshes (mm, with ground-truth arrays "
                    "such as true_depth and carved_mask), or regenerate / check the committed "
                    "files in sample_data/. Examples: `stelaevis sample stela_open -o s.ply`, "
                    "`stelaevis sample --regenerate --check`.",
    )
    p.add_argument("name", nargs="?", choices=SAMPLE_NAMES, help="sample to write")
    p.add_argument("-o", "--output", help="output file (.vtp keeps every array; .ply, .glb...)")
    p.add_argument("--overwrite", action="store_true", help="replace OUTPUT if it exists")
    p.add_argument("--seed", type=int, default=0, help="generator seed (committed files: 0)")
    p.add_argument("--list", action="store_true", help="list the samples and their files")
    p.add_argument("--regenerate", action="store_true",
                   help="rewrite the committed files in sample_data/ (with --check: only compare)")
    p.add_argument("--check", action="store_true",
                   help="with --regenerate: regenerate in memory and compare with the files in "
                        "sample_data/ (nothing written): points within 1e-9 mm, float arrays "
                        "within 1e-9 x their largest magnitude (CPUs differ in the last bits), "
                        "integer arrays, strings and faces exactly; exit 1 on any difference")
    p.add_argument("--exact", action="store_true",
                   help="with --check: compare bit for bit (holds only on the machine that "
                        "wrote the files)")
    p.add_argument("--only", action="append", choices=SAMPLE_NAMES, metavar="NAME",
                   help="with --regenerate: only this sample (repeatable)")
    p.add_argument("--dir", default=None, help="sample folder (default: the package's sample_data)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis sample`` with the parsed ``args``; returns the exit status."""
    from stelaevis import samples
    from stelaevis._core.errors import InvalidParameterError

    folder = args.dir
    if args.list:
        for name in samples.names():
            print(f"{name:14s} {samples.path(name)}")
        return 0
    if args.regenerate:
        if args.name or args.output:
            raise InvalidParameterError("--regenerate takes no NAME or -o (use --only NAME)")
        if args.exact and not args.check:
            raise InvalidParameterError("--exact goes with --check")
        if args.check:
            if args.exact:
                print("comparing bit for bit")
            else:
                print(f"tolerance: points {samples.POINT_ATOL:g} mm, float arrays "
                      f"{samples.ARRAY_RTOL:g} x their largest magnitude; integer arrays, "
                      "strings and faces exactly")
            largest: dict = {}
            result = samples.check(folder, which=args.only, exact=args.exact, largest=largest,
                                   progress=lambda n: print(f"checking {n} ..."))
            bad = 0
            for name, diffs in result.items():
                moved = [f"{what} up to {d:.2g}" + (" mm" if what == "points" else "")
                         for what, d in largest.get(name, {}).items() if d > 0]
                if diffs:
                    status = "DIFFERENT: " + "; ".join(diffs)
                elif not moved:
                    status = "identical"
                else:
                    status = "matches within tolerance (" + ", ".join(moved) + ")"
                print(f"{name:14s} {status}")
                bad += bool(diffs)
            return 1 if bad else 0
        written = samples.regenerate(folder, which=args.only,
                                     progress=lambda n: print(f"generating {n} ..."))
        for p in written:
            print(f"wrote {p}")
        return 0
    if args.check or args.exact:
        raise InvalidParameterError("--check (and --exact) go with --regenerate")
    if not args.name or not args.output:
        raise InvalidParameterError(
            "give a sample NAME and -o FILE (or --list, or --regenerate [--check])")
    mesh = samples.build(args.name, seed=args.seed)
    path = samples.write_sample(mesh, args.output, overwrite=args.overwrite)
    print(f"wrote {path}: {mesh.n_points:,} vertices, {mesh.n_cells:,} faces")
    return 0
