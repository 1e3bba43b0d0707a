"""``stelaevis rollout``: unroll the surface around an axis into true-scale rasters."""

from __future__ import annotations

from stelaevis.cli._common import add_input, add_params, add_progress


def register(sub) -> None:
    """Add the ``rollout`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "rollout",
        help="unroll a vessel, seal, column or prism-like stone around its axis into rasters "
             "at a known mm/pixel, with its scale error (TIFF, PNG, JSON)",
        description="Unroll the surface around an axis (fitted, or --axis-point and "
                    "--axis-direction) onto a cylinder, a cone or the developed section of a "
                    "prism-like stone. Writes <stem>_rollout_dem.tif (relief off the reference "
                    "surface, mm), _mask.tif, one TIFF per layer, _areal_distortion.tif and "
                    "_linear_distortion.tif, a PNG figure at 1:1 with a scale bar and a JSON "
                    "sidecar (axis, seam, reference surface). Example: stelaevis rollout "
                    "vessel.ply --pixel 0.2 --layer vo -o rollout/",
    )
    add_input(p)
    p.add_argument("-o", "--output", required=True, help="output folder")
    add_params(p, "rollout")
    p.add_argument("--layer", action="append", default=[],
                   help="point array to roll out (vo, blend, curvature_color, RGB...); repeat "
                        "or comma-separate; the first is the PNG figure")
    p.add_argument("--blend", default=None, metavar="LAYERS",
                   help="blend first (stelaevis blend --layers LAYERS, e.g. vat) and roll out "
                        "the blend; --blend-radius sets its radius")
    p.add_argument("--blend-radius", type=float, default=10.0, metavar="MM",
                   help="analysis radius of --blend, mm (default 10)")
    p.add_argument("--stem", default=None, help="file name stem (default: the input's name)")
    p.add_argument("--overwrite", action="store_true", help="replace existing files")
    add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``stelaevis rollout`` with the parsed ``args``; returns the exit status."""
    import os

    import numpy as np

    from stelaevis._core import names as N
    from stelaevis.cli._common import arguments, load
    from stelaevis.measure.rollout import rollout

    layers = [s.strip() for item in args.layer for s in item.split(",") if s.strip()]
    stem = args.stem or os.path.splitext(os.path.basename(args.input))[0]
    mesh = load(args)
    if args.blend:
        from stelaevis.occlusion.blend import blend
        mesh = blend(mesh, layers=args.blend, radius=args.blend_radius,
                     progress_bar=not args.no_progress)
        if N.BLEND not in layers:
            layers.insert(0, N.BLEND)
    kwargs = arguments(args, "rollout")
    ro = rollout(mesh, layer=layers or None, **kwargs, progress_bar=not args.no_progress)
    os.makedirs(args.output, exist_ok=True)
    paths = ro.save(args.output, stem, layer=layers[0] if layers else None,
                    overwrite=args.overwrite)
    H, W = ro.shape
    lin = ro.linear[ro.mask]
    lin = lin[np.isfinite(lin)]
    med = float(np.median(lin)) if len(lin) else float("nan")
    p95 = float(np.percentile(lin, 95)) if len(lin) else float("nan")
    print(f"rollout ({ro.surface}, axis: {ro.parameters['axis'].split(' (')[0]}, seam "
          f"{ro.seam_deg:.1f}°): {W} x {H} px at {ro.pixel:g} mm/px = "
          f"{W * ro.pixel:.1f} x {H * ro.pixel:.1f} mm; linear distortion median "
          f"{med:.4f}, P95 {p95:.4f}")
    print(f"wrote {len(paths)} files to {os.path.abspath(args.output)}")
    return 0
