"""``stelaevis ao``: ambient occlusion / volumetric obscurance of a scan, mesh + optional PNG."""

from __future__ import annotations

import sys

from stelaevis.cli._common import add_input, add_output, add_params, add_progress, add_tiles


def register(sub) -> None:
    """Add the ``ao`` subcommand to the subparsers ``sub``."""
    p = sub.add_parser(
        "ao",
        help="ambient occlusion / volumetric obscurance per vertex (reveals carvings)",
        description="Compute an ambient-occlusion-family method at every vertex and write the "
                    "mesh with the values and a decile-clipped grey colour (carvings dark). "
                    "The default --method vo is the exact VO; --samples N gives the sampled VO "
                    "of Part II (16 fast, 200 the paper's comparison). Example: stelaevis ao "
                    "stela.ply -o stela_vo.ply --radius 10 --png stela_vo.png",
    )
    add_input(p)
    add_output(p)
    add_params(p, "ambient_occlusion")
    p.add_argument("--png", default=None, help="also render the grey mesh to this PNG file")
    p.add_argument("--png-size", type=int, nargs=2, default=(1600, 1200), metavar=("W", "H"))
    add_progress(p)
    add_tiles(p, "ambient_occlusion")
    p.set_defaults(func=run)


def render_png(mesh, path: str, *, size=(1600, 1200)) -> str:
    """Off-screen render of the grey-mapped mesh (flat light, grey = the method's value)."""
    import numpy as np
    import pyvista as pv

    from stelaevis._core import names as N
    from stelaevis._core.errors import StelaevisError
    from stelaevis.io._common import quiet_vtk

    pl = None
    try:
        # VTK tries an X display first and warns before it falls back to EGL: keep that quiet
        with quiet_vtk():
            pl = pv.Plotter(off_screen=True, window_size=list(size))
            m = mesh.copy(deep=False)
            g = np.asarray(m.point_data[N.GREY]) if N.GREY in m.point_data else None
            if g is not None:
                m.point_data["_grey_f"] = g.astype(np.float32)
                pl.add_mesh(m, scalars="_grey_f", cmap="gray", clim=(0, 255), lighting=False,
                            show_scalar_bar=False)
            else:
                pl.add_mesh(m, color="lightgrey")
            pl.set_background("white")
            # look along the thinnest axis of the bounding box: the stela's broad face
            b = np.asarray(m.bounds).reshape(3, 2)
            ext = b[:, 1] - b[:, 0]
            vec = np.zeros(3)
            vec[int(np.argmin(ext))] = 1.0
            upv = np.zeros(3)
            upv[int(np.argmax(ext))] = 1.0
            pl.view_vector(vec, viewup=upv)
            pl.enable_parallel_projection()
            pl.reset_camera()
            pl.screenshot(path)
    except Exception as exc:  # noqa: BLE001 - no usable OpenGL context on this machine
        raise StelaevisError(
            f"cannot render {path}: off-screen OpenGL failed ({type(exc).__name__}: {exc}). "
            "The mesh itself was written: open it in any viewer (grey = the method), or run "
            "under xvfb-run, or install a VTK build with OSMesa/EGL") from exc
    finally:
        if pl is not None:
            pl.close()
    return path


def run(args) -> int:
    """Run ``stelaevis ao`` with the parsed ``args``; returns the exit status."""
    import os

    from stelaevis.cli._common import call, load, save

    if args.png and os.path.exists(args.png) and not args.overwrite:
        from stelaevis._core.errors import StelaevisError

        raise StelaevisError(f"{args.png} exists: pass --overwrite to replace it")
    if args.tiles:                       # out of core: the results are written tile by tile
        from stelaevis.cli._common import run_tiles
        from stelaevis.tiles import capabilities as tiles_capabilities

        if args.png:
            from stelaevis._core.errors import InvalidParameterError

            raise InvalidParameterError("--png renders the whole mesh in memory: leave it out "
                                        "with --tiles (render a decimated copy instead)")
        if args.samples is None and args.method in ("vo", "vo_positive", "vo_negative",
                                                    "ao_sphere", "ao_hemisphere",
                                                    "ao_hemisphere_bfrp"):
            print(f"tiled {args.method}: the sampled method with "
                  f"{tiles_capabilities.TILED_SAMPLES} samples (the exact VO runs in-core "
                  "only; give --samples to choose the count)", file=sys.stderr)
        res = run_tiles(args, "ambient_occlusion")
        n = res.finish.get("border_vertices")
        if n:
            print(f"{n} of {res.n_vertices} vertices are within r of an open edge "
                  "(open_border = 1; left out of the grey-scale limits)", file=sys.stderr)
        return 0
    mesh = load(args)
    out = call(args, "ambient_occlusion", mesh, progress_bar=not args.no_progress)
    save(out, args)
    if args.png:
        render_png(out, args.png, size=tuple(args.png_size))
        print(f"wrote {os.path.abspath(args.png)}")
    border = out.point_data["open_border"]
    if border.any():
        print(f"{int(border.sum())} of {len(border)} vertices are within r of an open edge "
              "(open_border = 1; left out of the grey-scale limits)", file=sys.stderr)
    return 0
