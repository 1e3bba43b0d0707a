"""``stelaevis clean INPUT -o OUTPUT``.

Merge duplicates, drop degenerate faces and unreferenced vertices, orient faces consistently
outward; prints the counts before and after.
"""

from __future__ import annotations

import argparse

from stelaevis.cli._common import add_input, add_output, add_params, add_progress


def register(subparsers) -> None:
    """Add the ``clean`` subcommand to the subparsers ``sub``."""
    p = subparsers.add_parser(
        "clean", help="repair a mesh: merge duplicates, drop degenerate/unreferenced, orient",
        description="Clean a mesh explicitly (stelaevis never does it behind your back) and "
                    "print the defect counts before and after.")
    add_input(p)
    add_output(p)
    add_params(p, "clean")
    add_progress(p)
    p.set_defaults(func=run)


FIELDS = [("n_vertices", "vertices"), ("n_faces", "faces"),
          ("n_duplicate_vertices", "duplicate vertices"),
          ("n_degenerate_faces", "degenerate faces"),
          ("n_unreferenced_vertices", "unreferenced vertices"),
          ("n_non_manifold_edges", "non-manifold edges"),
          ("n_non_manifold_vertices", "non-manifold vertices"),
          ("n_boundary_edges", "boundary edges"), ("n_holes", "holes"),
          ("n_components", "components"), ("n_inconsistent_edges", "inconsistent edges")]


def run(args: argparse.Namespace) -> int:
    """Run ``stelaevis clean`` with the parsed ``args``; returns the exit status."""
    import os
    import sys
    import warnings

    from stelaevis._core.errors import MeshFileError
    from stelaevis.cli._common import call, load, save
    from stelaevis.io.files import validate

    if os.path.exists(args.output) and not args.overwrite:
        raise MeshFileError(args.output, "already exists; refusing to overwrite it",
                            "choose another name, or pass --overwrite")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = load(args)
    for w in caught:
        print(f"stelaevis: note: {' '.join(str(w.message).split())}", file=sys.stderr)
    before = validate(mesh)
    out = call(args, "clean", mesh, progress_bar=not args.no_progress)
    after = validate(out)
    b, a = before.to_dict(), after.to_dict()
    w = max(len(label) for _, label in FIELDS)
    print(f"{'':<{w}}  {'before':>12}  {'after':>12}")
    for key, label in FIELDS:
        print(f"{label:<{w}}  {b[key]:>12,}  {a[key]:>12,}")
    vol = after.signed_volume_mm3
    print(f"{'orientation':<{w}}  {'consistent' if before.orientation_consistent else 'mixed':>12}"
          f"  {'consistent' if after.orientation_consistent else 'mixed':>12}")
    if vol is not None:
        print(f"{'signed volume':<{w}}  {'':>12}  {vol:>12.6g} mm³")
    save(out, args)
    return 0
