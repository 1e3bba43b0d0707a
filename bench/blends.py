"""Carved-vs-uncarved W1 of blends against each of their input layers (docs/blends.md).

Usage::

    .venv/bin/python bench/blends.py [--radius 10] [--seeds 0 1 2] [--figures]

For the sample stela (``stela_open``: front face, 3 holes; seed 0 is the committed file, other
seeds regenerate the stela with other roughness and pits) and two generated carved patches
(open, with holes), prints (markdown) the standardised W1 between carved and uncarved vertices
(:func:`stelaevis.evaluate.wasserstein`, reliable vertices: ``open_border == 0``) of:

* the single layers: svf, po, slope, hillshade (the VAT inputs), vo (16 samples),
  curvature_color (defaults);
* the blends: RVT's VAT recipe and three user stacks;

then the same for the rasters of the front view (0.5 mm/pixel; the VAT blended on the raster
with slope and hillshade from the DEM). The times are wall clock on a shared machine.
``--figures`` writes docs/img/blend_*.png (the front view of the committed stela).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

USER = {
    "po over svf": "po:overlay:50,svf:normal:100",
    "curv x svf": "curvature_color:multiply:50,svf:normal:100",
    "vo x curv (GUI default)": "vo:multiply:50,curvature_color:normal:100",
}
SINGLE = ("svf", "po", "slope", "hillshade", "vo", "curvature_color")


def _patch(seed: int):
    """A rough open patch with V-grooves and a cup, two holes (as tests/core/test_blend.py)."""
    from stelaevis import synthetic as S
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(6, 2))

    def rough(x, y):
        return 0.3 * sum(np.sin(k[i, 0] * x / 6 + k[i, 1] * y / 6 + i) for i in range(6)) / 3

    def depth(x, y):
        d1 = np.clip(1.0 - np.abs(x + 20) / 2.5, 0, 1) * (np.abs(y) < 30)
        d2 = np.clip(1.0 - np.abs(y - 20) / 2.0, 0, 1) * (np.abs(x - 10) < 25)
        cup = np.clip(1.0 - np.hypot(x - 15, y + 20) / 6.0, 0, 1) ** 0.5
        return 2.0 * np.maximum(np.maximum(d1, d2), cup)

    mesh = S.height_field(lambda x, y: rough(x, y) - depth(x, y), 100.0, 0.5, noise=0.03,
                          seed=seed)
    P = np.asarray(mesh.points)
    mesh.point_data["carved_mask"] = (depth(P[:, 0], P[:, 1]) > 0.2).astype(np.uint8)
    return S.punch_holes(mesh, [(35.0, 35.0, 0.0), (-35.0, -35.0, 0.0)], 5.0)


def _layers(mesh, r):
    import stelaevis
    t = time.perf_counter()
    out = stelaevis.blend(mesh, layers="vat", radius=r)
    t_vat = time.perf_counter() - t
    vo = stelaevis.ambient_occlusion(mesh, method="vo", radius=r, samples=16, grey=False)
    out.point_data["vo"] = vo.point_data["vo"]
    cc = stelaevis.curvature_coloring(mesh)
    out.point_data["curvature_color"] = cc.point_data["curvature_color"]
    return out, t_vat


def _row(name, vals, carved, reliable):
    from stelaevis.evaluate import wasserstein
    return name, wasserstein(vals, carved, reliable=reliable)


def main() -> None:
    from stelaevis import samples
    from stelaevis.evaluate import wasserstein
    from stelaevis.measure.projection import project
    from stelaevis.occlusion.blend import blend_arrays, blend_raster

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--figures", action="store_true")
    args = ap.parse_args()
    la = os.getloadavg()
    print(f"machine: {platform.platform()} | {os.cpu_count()} CPUs | load {la[0]:.1f} "
          "(shared with other jobs)")
    print("date:", time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    members = [(f"stela_open seed {s}", (lambda s=s: samples.load("stela_open") if s == 0
                                         else samples.stela("open", seed=s)), args.radius)
               for s in args.seeds]
    members += [(f"patch seed {s}", (lambda s=s: _patch(s)), 4.0) for s in (0, 1)]
    names = list(SINGLE) + ["VAT"] + list(USER)
    print()
    print("| member | vertices (reliable, carved) | r mm | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---:|" * len(names))
    first = None
    for label, make, r in members:
        mesh = make()
        out, t_vat = _layers(mesh, r)
        carved = np.asarray(out.point_data["carved_mask"]).astype(bool)
        rel = np.asarray(out.point_data["open_border"]) == 0
        w = {k: wasserstein(out.point_data[k], carved, reliable=rel) for k in SINGLE}
        w["VAT"] = wasserstein(out.point_data["blend"], carved, reliable=rel)
        for k, spec in USER.items():
            arrays = {a: np.asarray(out.point_data[a]) for a in
                      ("svf", "po", "vo", "curvature_color")}
            b, _ = blend_arrays(arrays, spec, reliable=rel)
            w[k] = wasserstein(b, carved, reliable=rel)
        best_single = max(w[k] for k in SINGLE)
        cells = []
        for k in names:
            s = f"{w[k]:.3f}"
            if k not in SINGLE and w[k] > best_single:
                s = f"**{s}**"
            cells.append(s)
        print(f"| {label} | {out.n_points:,} ({int(rel.sum()):,}, {int((carved & rel).sum()):,})"
              f" | {r:g} | " + " | ".join(cells) + f" |  <!-- VAT {t_vat:.1f} s -->")
        if first is None:
            first = out

    # rasters: the front view of the committed stela, VAT on the raster
    out = first
    (ras,) = project(out, pixel=0.5, sides="front", front=(0, 0, 1), up=(0, 1, 0),
                     layer=["svf", "po", "vo", "curvature_color", "carved_mask",
                            "open_border", "blend"])
    res, _ = blend_raster(ras, "vat", name="blend_raster")
    carved = ras.layers["carved_mask"].astype(bool)
    rel = ras.mask & (ras.layers["open_border"] == 0)
    print()
    print("| raster (front, 0.5 mm/px) | pixels (reliable, carved) | svf | po | slope (DEM) "
          "| hillshade (DEM) | VAT on the raster | VAT per vertex, projected |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    from stelaevis.occlusion.blend import raster_slope_hillshade
    slope, shade = raster_slope_hillshade(ras.dem, ras.pixel)
    vals = [ras.layers["svf"], ras.layers["po"], slope, shade, res, ras.layers["blend"]]
    ws = [wasserstein(np.where(rel, v, np.nan).ravel(), carved.ravel(), reliable=rel.ravel())
          for v in vals]
    print(f"| stela_open seed 0 | {int(ras.mask.sum()):,} ({int(rel.sum()):,}, "
          f"{int((carved & rel).sum()):,}) | " + " | ".join(f"{x:.3f}" for x in ws) + " |")
    if args.figures:
        _figures(ras, slope, shade)


def _figures(ras, slope, shade):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stelaevis.documents.colour import grey_image
    os.makedirs("docs/img", exist_ok=True)
    panels = [("svf (deciles)", ras.layers["svf"]), ("po (deciles)", ras.layers["po"]),
              ("slope, inverted (deciles)", -slope), ("hillshade (deciles)", shade),
              ("VAT on the raster", ras.layers["blend_raster"]),
              ("VAT per vertex", ras.layers["blend"])]
    fig, axes = plt.subplots(1, 6, figsize=(18, 4.6))
    for ax, (t, a) in zip(axes, panels):
        if t.startswith("VAT"):           # a blend is a display value already: 0-1 as is
            g = np.clip(np.nan_to_num(np.asarray(a, float)) * 255, 0, 255).astype(np.uint8)
        else:
            g = grey_image(np.asarray(a, float), ras.mask)
        g[~ras.mask] = 255
        ax.imshow(g, cmap="gray", vmin=0, vmax=255)
        ax.set_title(t)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig("docs/img/blend_front_layers.png", dpi=80)
    from PIL import Image  # grey panels: an 8-bit grey PNG is a third the size
    Image.open("docs/img/blend_front_layers.png").convert("L").save(
        "docs/img/blend_front_layers.png", optimize=True)
    print("wrote docs/img/blend_front_layers.png")


if __name__ == "__main__":
    main()
