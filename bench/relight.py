"""Benchmark and measurements of the relighting room (stelaevis.relight).

Part ``timing``: a 16 × 2 raking-light stack (shadows on) of a ~1 M-vertex carved face at
0.2 mm/px, against the floor measured in the same run: Open3D ``cast_rays`` on exactly the same
rays (the view rays, then every shadow ray of every light, all prepared beforehand), plus the
ray-scene build; also ``test_occlusions`` on the shadow rays (the call the renderer makes).
Then the PTM / HSH fits and ``relight_to_folder`` of the sample stela at 0.2 mm.

Part ``quality``: on the sample stela (``carved_mask``): the carved-vs-uncarved W1
(:func:`stelaevis.evaluate.wasserstein`, pixels of the front view) of the automatic light, of
the best of the 32 stack images, of the zenith light, of exaggerated shading and radiance
scaling, and of VO (r = 10 mm, 16 chords), per vertex and projected on the same pixels; the
held-out-light PSNR of the PTM and HSH fits. On the bird-bath scan (no ground truth) the
contrast score of the same. ``--figures`` writes the picture grid ``docs/img/relight_grid.png``.

Run: ``.venv/bin/python bench/relight.py [--part timing|quality|all] [--spacing 0.35]
[--pixel 0.2] [--figures]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

BIRDBATH = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data",
                        "birdbath_carved_birds_nikolov_sfm.vtp")


def build_face(spacing: float):
    """An open carved face, 300 x 400 mm, on a grid of ``spacing`` mm (the carving of
    bench/projection.py's stela: a ring and a groove on a gently curved stone)."""
    from stelaevis import synthetic

    def front(x, y):
        base = -(x**2) / 3000.0 - (y**2) / 8000.0 + 1.5 * np.sin(2 * np.pi * (x + 0.3 * y) / 280)
        ring = np.abs(np.hypot(x + 60, y - 120) - 30) / 4.5
        groove = np.abs(y + 40 - 3 * np.sin(x / 40)) / 2.5
        depth = np.maximum(np.where(ring < 1, 4 * (1 - ring**4), 0),
                           np.where(groove < 1, 2 * (1 - groove), 0))
        return base - depth

    return synthetic.height_field(front, size=(300.0, 400.0), spacing=spacing)


def timed(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def cpu_timed(fn, *a, **kw):
    """(result, wall s, CPU s of the whole process, all threads)."""
    c = time.process_time()
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t, time.process_time() - c


def load_avg() -> str:
    try:
        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


# =========================================================================== timing
def part_timing(args) -> None:
    import open3d as o3d

    import stelaevis
    from stelaevis._core import meshutil
    from stelaevis._core.rays import RayScene
    from stelaevis.relight import fit_hsh, fit_ptm, relight_to_folder, render, surface

    small = build_face(5.0)
    render(small, pixel=2.0, azimuths=2, elevations=(20,))            # warm-up (imports)
    mesh, t_build = timed(build_face, args.spacing)
    V, F = meshutil.triangles(mesh)
    print(f"face: {len(V):,} vertices, {len(F):,} faces (built in {t_build:.1f} s); "
          f"load average {load_avg()}")

    stack, t_render, c_render = cpu_timed(render, mesh, pixel=args.pixel, azimuths=16,
                                          elevations=(10, 25))
    s = stack.surface
    H, W = s.shape
    n_shadow = sum(s.count_lit(L) for L in stack.lights)
    n_rays = H * W + n_shadow
    print(f"render 16 x 2 at {args.pixel} mm/px: {W} x {H} px ({s.n_visible:,} on the object), "
          f"{H * W:,} view rays + {n_shadow:,} shadow rays = {n_rays:,}: {t_render:.2f} s "
          f"wall, {c_render:.2f} s CPU ({n_rays / t_render / 1e6:.2f} M rays/s)")

    # ---- the floor: the same rays through cast_rays, prepared beforehand
    _, t_surface = timed(surface, mesh, pixel=args.pixel)
    a_u, a_v, d = s.axes
    Vc = V - s.center
    D = float((Vc @ (-d)).max()) + max(1.0, 0.01 * float(np.ptp(Vc @ (-d))))
    col, row = np.meshgrid(np.arange(W), np.arange(H))
    uu = s.u0 + (col.ravel() + 0.5) * s.pixel
    vv = s.v0 - (row.ravel() + 0.5) * s.pixel
    scene, t_scene = timed(RayScene, V, F)
    view = np.empty((H * W, 6), np.float32)
    view[:, :3] = s.center + uu[:, None] * a_u + vv[:, None] * a_v - D * d - scene.center
    view[:, 3:] = d
    del uu, vv, col, row
    shadow = []
    for L in stack.lights:
        Lw = s.world_light(L).astype(np.float32)
        lit = (s._n @ Lw > 0) & (s._fn @ Lw > 0)
        r = np.empty((int(lit.sum()), 6), np.float32)
        r[:, :3] = s._origins[lit] + (s._scene.center - scene.center).astype(np.float32)
        r[:, 3:] = Lw
        shadow.append(o3d.core.Tensor.from_numpy(r))
    T_view = o3d.core.Tensor.from_numpy(view)
    c0 = time.process_time()
    t0 = time.perf_counter()
    scene.scene.cast_rays(T_view, nthreads=scene.threads)        # builds the BVH
    t_view = time.perf_counter() - t0
    t0 = time.perf_counter()
    for T in shadow:
        scene.scene.cast_rays(T, nthreads=scene.threads)
    t_cast = time.perf_counter() - t0
    c_floor = time.process_time() - c0
    t0 = time.perf_counter()
    for T in shadow:
        scene.scene.test_occlusions(T, nthreads=scene.threads)
    t_occ = time.perf_counter() - t0
    floor = t_scene + t_view + t_cast
    print(f"floor: scene {t_scene:.2f} s + view cast_rays incl. BVH build {t_view:.2f} s + "
          f"shadow rays cast_rays {t_cast:.2f} s = {floor:.2f} s wall (casts {c_floor:.2f} s "
          f"CPU; {n_rays / floor / 1e6:.2f} M rays/s); test_occlusions on the shadow rays "
          f"{t_occ:.2f} s")
    _, t2, c2 = cpu_timed(render, mesh, pixel=args.pixel, azimuths=16, elevations=(10, 25))
    print(f"render again: {t2:.2f} s wall, {c2:.2f} s CPU; best of 2 / floor = "
          f"{min(t_render, t2) / floor:.2f} wall (surface alone: {t_surface:.2f} s); "
          f"load average {load_avg()}")
    del shadow, T_view, view, stack

    # ---- fits and the folder on the sample stela at the same pixel size
    stela = stelaevis.samples.load("stela_open")
    st, t_st = timed(render, stela, pixel=args.pixel)
    _, t_ptm = timed(fit_ptm, st)
    _, t_hsh = timed(fit_hsh, st, 3)
    print(f"sample stela at {args.pixel} mm/px ({st.shape[1]} x {st.shape[0]}): render "
          f"{t_st:.2f} s, fit PTM LRGB {t_ptm:.2f} s, fit HSH order 3 {t_hsh:.2f} s")
    import shutil
    import tempfile

    tmp = tempfile.mkdtemp(prefix="relight_bench_")
    try:
        res, t_folder = timed(relight_to_folder, stela, tmp, pixel=args.pixel)
        size = sum(os.path.getsize(p) for p in res.paths)
        print(f"relight_to_folder (stack TIFF, {len(res.images)} PNG, .lp, .ptm, .rti, .json): "
              f"{t_folder:.2f} s, {size / 1e6:.0f} MB; load average {load_avg()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# =========================================================================== quality
HELD_OUT = [(11.25 + 45.0 * k, e) for k in range(8) for e in (12.0, 18.0, 22.0)]


def part_quality(args) -> dict:
    import warnings

    import stelaevis
    from stelaevis.evaluate import wasserstein
    from stelaevis.measure.projection import project
    from stelaevis.relight import (
        best_light,
        exaggerated_shading,
        fit_hsh,
        fit_ptm,
        light_score,
        psnr,
        radiance_scaling,
        render,
    )

    out = {}
    px = args.quality_pixel
    stela = stelaevis.samples.load("stela_open")
    st, t = timed(render, stela, pixel=px, layer="carved_mask")
    s = st.surface
    truth = s.layers["carved_mask"] > 0
    vo_mesh = stelaevis.ambient_occlusion(stela, method="vo", radius=10.0, samples=16)
    r = project(vo_mesh, pixel=px, sides=["front"], layer=["vo", "open_border"])[0]
    assert r.shape == s.shape and np.array_equal(r.mask, s.mask)
    # the pixels of the vertices farther than r from an open edge (holes, outline): the set on
    # which VO is evaluated per vertex (its values blow up at open edges); every W1 of the
    # table is on these pixels
    m = s.mask & (r.layers["open_border"] == 0)

    def w1(img):
        img = np.asarray(img, dtype=np.float64)
        return wasserstein(img[m], truth[m])

    stack_w1 = [w1(img) for img in st.images]
    k = int(np.argmax(stack_w1))
    b, t_best = timed(best_light, s, truth=truth)
    ex = exaggerated_shading(s)
    rs = radiance_scaling(s, azimuth=b.azimuth if b.elevation < 89 else 315.0,
                          elevation=min(b.elevation, 45.0))
    vo = np.asarray(vo_mesh.point_data["vo"])
    border = np.asarray(vo_mesh.point_data["open_border"])
    w_vo_vertex = wasserstein(vo, stela.point_data["carved_mask"], reliable=border == 0)
    w_vo_pixels = w1(r.layers["vo"])
    cbest, t_cbest = timed(best_light, s)
    out["stela"] = dict(pixel=px, shape=s.shape, auto=(b.azimuth, b.elevation, b.score),
                        t_best=t_best, n_tried=len(b.tried), zenith=b.zenith_score,
                        stack_best=(float(st.azimuth[k]), float(st.elevation[k]), stack_w1[k]),
                        stack_median=float(np.median(stack_w1)), exaggerated=w1(ex),
                        radiance=w1(rs), vo_vertex=w_vo_vertex, vo_pixels=w_vo_pixels,
                        contrast_auto=(cbest.azimuth, cbest.elevation, cbest.score),
                        contrast_auto_w1=w1(cbest.image), t_contrast=t_cbest)
    print(f"sample stela, front, {px} mm/px ({s.shape[1]} x {s.shape[0]}), carved-vs-uncarved "
          f"W1 of the {int(m.sum()):,} pixels farther than 10 mm from an open edge "
          f"({int((m & truth).sum()):,} carved):")
    print(f"  automatic light (W1 search on all object pixels, {len(b.tried)} lights, "
          f"{t_best:.1f} s): az {b.azimuth:.1f} el {b.elevation:.2f}: W1 {b.score:.3f} (on "
          f"the reliable pixels {w1(b.image):.3f})")
    print(f"  zenith light: {b.zenith_score:.3f} (reliable pixels "
          f"{w1(b.surface.shade(0.0, 90.0)):.3f})")
    print(f"  best of the 32 stack images (az {st.azimuth[k]:.1f}, el {st.elevation[k]:.0f}): "
          f"{stack_w1[k]:.3f}; median of the 32: {np.median(stack_w1):.3f}")
    print(f"  automatic light by local contrast (az {cbest.azimuth:.1f} el "
          f"{cbest.elevation:.2f}, {t_cbest:.1f} s): W1 {w1(cbest.image):.3f}")
    print(f"  exaggerated shading (az 315, el 45): {w1(ex):.3f}; radiance scaling: {w1(rs):.3f}")
    print(f"  VO r = 10 mm, 16 chords: per vertex (reliable) {w_vo_vertex:.3f}, on the same "
          f"pixels {w_vo_pixels:.3f}")

    # held-out lights
    held = render(stela, pixel=px, lights=HELD_OUT)
    for name, model in (("PTM LRGB", fit_ptm(st)), ("HSH order 2", fit_hsh(st, 2)),
                        ("HSH order 3", fit_hsh(st, 3))):
        ps = [psnr(model.relight(a, e), held.images[i], held.mask)
              for i, (a, e) in enumerate(HELD_OUT)]
        out[name] = (model.fit_psnr, float(np.mean(ps)), float(np.min(ps)))
        print(f"  {name}: PSNR on the 32 fitted images {model.fit_psnr:.2f} dB; 24 held-out "
              f"lights (az +11.25°, el 12/18/22°): mean {np.mean(ps):.2f} dB, min "
              f"{np.min(ps):.2f} dB")

    # bird bath: no ground truth. The carved mask used: the relief mask of extract_relief
    # (mode "raised", base_scale 30 mm, about half a bird's width), i.e. the two carved birds
    # standing on the rim; W1 then says how well an image separates the birds from the basin.
    # Also the mean local contrast, which needs no mask.
    if os.path.exists(BIRDBATH):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            bb = stelaevis.read(BIRDBATH, units="mm")
            rel, t_rel = timed(stelaevis.extract_relief, bb, mode="raised", base_scale=30.0)
        bb.point_data["carved_mask"] = np.asarray(rel.point_data["relief_mask"]).astype(np.uint8)
        bst = render(bb, pixel=px, side="back", layer="carved_mask")
        bs = bst.surface
        btruth = np.nan_to_num(bs.layers["carved_mask"]) > 0.5
        sig = 2.0 / px
        vo_bb = stelaevis.ambient_occlusion(bb, method="vo", radius=10.0, samples=16)
        rb = project(vo_bb, pixel=px, sides=["back"], layer=["vo", "open_border"])[0]
        assert rb.shape == bs.shape and np.array_equal(rb.mask, bs.mask)
        bm = bs.mask & (rb.layers["open_border"] == 0)

        def bw1(img):
            img = np.asarray(img, dtype=np.float64)
            return wasserstein(img[bm], btruth[bm])

        scores = [light_score(img, bs.mask, sigma_px=sig) for img in bst.images]
        kb = int(np.argmax(scores))
        bb_w1 = [bw1(img) for img in bst.images]
        kw = int(np.argmax(bb_w1))
        bbest, t_bb = timed(best_light, bs)
        wbest, t_wbb = timed(best_light, bs, truth=btruth)
        vo_img = np.nan_to_num(rb.layers["vo"])
        # VO is not an intensity: compare on its [p1, p99] range mapped to [0, 1]
        lo, hi = np.percentile(vo_img[rb.mask], [1, 99])
        vo01 = np.clip((vo_img - lo) / (hi - lo), 0, 1)
        ex_bb = exaggerated_shading(bs)
        vo_v = np.asarray(vo_bb.point_data["vo"])
        w_vo_v = wasserstein(vo_v, bb.point_data["carved_mask"],
                             reliable=np.asarray(vo_bb.point_data["open_border"]) == 0)
        out["birdbath"] = dict(auto=(bbest.azimuth, bbest.elevation, bbest.score),
                               stack_best=(float(bst.azimuth[kb]), float(bst.elevation[kb]),
                                           scores[kb]), zenith=bbest.zenith_score,
                               vo=light_score(vo01, rb.mask, sigma_px=sig),
                               exaggerated=light_score(ex_bb, bs.mask, sigma_px=sig),
                               t=t_bb, shape=bs.shape,
                               w1_auto=(wbest.azimuth, wbest.elevation, wbest.score,
                                        bw1(wbest.image)),
                               w1_zenith=bw1(bs.shade(0.0, 90.0)),
                               w1_stack_best=(float(bst.azimuth[kw]), float(bst.elevation[kw]),
                                              bb_w1[kw]), w1_stack_median=float(np.median(bb_w1)),
                               w1_contrast_auto=bw1(bbest.image), w1_vo_pixels=bw1(vo_img),
                               w1_vo_vertex=w_vo_v, w1_exaggerated=bw1(ex_bb))
        n_c = int(bb.point_data["carved_mask"].sum())
        print(f"bird bath (side 'back' = the basin seen from above), {px} mm/px "
              f"({bs.shape[1]} x {bs.shape[0]}); carved mask = extract_relief(mode='raised', "
              f"base_scale=30) ({t_rel:.1f} s): {n_c:,} of {bb.n_points:,} vertices, "
              f"{int((bm & btruth).sum()):,} of the {int(bm.sum()):,} pixels farther than 10 mm "
              f"from an open edge")
        print(f"  W1 carved vs uncarved on those pixels: automatic light by W1 (az "
              f"{wbest.azimuth:.1f}, el {wbest.elevation:.2f}, {len(wbest.tried)} lights, "
              f"{t_wbb:.1f} s): {wbest.score:.3f} on all object pixels, {bw1(wbest.image):.3f} "
              f"on these; zenith {bw1(bs.shade(0.0, 90.0)):.3f}")
        print(f"  best of the 32 stack images by W1 (az {bst.azimuth[kw]:.1f}, el "
              f"{bst.elevation[kw]:.0f}): {bb_w1[kw]:.3f}; median {np.median(bb_w1):.3f}")
        print(f"  automatic light by contrast: W1 {bw1(bbest.image):.3f}; exaggerated shading "
              f"{bw1(ex_bb):.3f}; VO r = 10 mm: on the pixels {bw1(vo_img):.3f}, per vertex "
              f"(reliable) {w_vo_v:.3f}")
        print(f"  mean local contrast (σ = 2 mm): automatic light (az {bbest.azimuth:.1f}, el "
              f"{bbest.elevation:.2f}, {t_bb:.1f} s): {bbest.score:.4f}; zenith "
              f"{bbest.zenith_score:.4f}")
        print(f"  best of the 32 stack images (az {bst.azimuth[kb]:.1f}, el "
              f"{bst.elevation[kb]:.0f}): {scores[kb]:.4f}")
        print(f"  exaggerated shading {out['birdbath']['exaggerated']:.4f}; VO (p1–p99 → 0–1) "
              f"{out['birdbath']['vo']:.4f}")
        out["_bb"] = (bst, bbest, ex_bb, vo01, wbest, btruth)
    out["_stela"] = (st, b, cbest, ex, rs, r)
    return out


def figures(q: dict, path: str) -> None:
    """A small picture grid: stela (stack image, automatic lights, exaggerated, radiance, VO)
    and bird bath (stack image, automatic light, exaggerated, VO)."""
    from PIL import Image, ImageDraw

    st, b, cbest, ex, rs, r = q["_stela"]

    def to8(img, mask):
        a = np.asarray(img, dtype=np.float64)
        if a.ndim == 3:
            a = a.mean(axis=2)
        g = np.clip(a, 0, 1) * 255
        g[~mask] = 255
        return g.astype(np.uint8)

    def stretch8(img, mask):
        lo, hi = np.percentile(img[mask], [1, 99])
        return to8(np.clip((img - lo) / (hi - lo), 0, 1), mask)

    def vo8(layer, mask):
        v = np.nan_to_num(layer)
        lo, hi = np.percentile(v[mask], [1, 99])
        return to8(np.clip((v - lo) / (hi - lo), 0, 1), mask)

    m = st.surface.mask
    k = 16 + 13                                       # the 25° image from az 292.5
    tiles = [("stack az %.1f el %.0f" % (st.azimuth[k], st.elevation[k]), to8(st.images[k], m)),
             ("auto (contrast) el %.0f" % cbest.elevation, to8(cbest.image, m)),
             ("auto (W1) el %.0f" % b.elevation, to8(b.image, m)),
             ("exaggerated (p1-p99)", stretch8(ex, m)), ("radiance scaling", to8(rs, m)),
             ("VO r=10", vo8(r.layers["vo"], r.mask))]
    rows = [tiles]
    if "_bb" in q:
        bst, bbest, ex_bb, vo01, wbest, btruth = q["_bb"]
        bm = bst.surface.mask
        kb = 13
        rows.append([("carved mask (relief, raised)", to8(np.where(btruth, 0.0, 0.75), bm)),
                     ("stack az %.1f el %.0f" % (bst.azimuth[kb], bst.elevation[kb]),
                      to8(bst.images[kb], bm)),
                     ("auto (contrast) el %.0f" % bbest.elevation, to8(bbest.image, bm)),
                     ("auto (W1) el %.0f" % wbest.elevation, to8(wbest.image, bm)),
                     ("exaggerated (p1-p99)", stretch8(ex_bb, bm)), ("VO r=10", to8(vo01, bm))])
    th = 200
    cells = []
    for row in rows:
        cr = []
        for title, img in row:
            im = Image.fromarray(img)
            w = int(round(im.width * th / im.height))
            im = im.resize((w, th), Image.LANCZOS).convert("L")
            canvas = Image.new("L", (w, th + 14), 255)
            canvas.paste(im, (0, 14))
            ImageDraw.Draw(canvas).text((2, 1), title, fill=0)
            cr.append(canvas)
        cells.append(cr)
    W = max(sum(c.width + 4 for c in row) for row in cells)
    Himg = sum(row[0].height + 4 for row in cells)
    grid = Image.new("L", (W, Himg), 255)
    y = 0
    for row in cells:
        x = 0
        for c in row:
            grid.paste(c, (x, y))
            x += c.width + 4
        y += row[0].height + 4
    grid.save(path, optimize=True)
    print(f"figure: {path} ({grid.width} x {grid.height}, {os.path.getsize(path) / 1e3:.0f} kB)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("timing", "quality", "all"), default="all")
    ap.add_argument("--spacing", type=float, default=0.35, help="face grid step, mm")
    ap.add_argument("--pixel", type=float, default=0.2, help="pixel size of the timing, mm")
    ap.add_argument("--quality-pixel", type=float, default=1.0,
                    help="pixel size of the quality measurements, mm")
    ap.add_argument("--figures", action="store_true", help="write docs/img/relight_grid.png")
    args = ap.parse_args()
    import open3d as o3d

    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs; numpy {np.__version__}, "
          f"open3d {o3d.__version__}; load average {load_avg()}")
    if args.part in ("timing", "all"):
        part_timing(args)
    if args.part in ("quality", "all"):
        q = part_quality(args)
        if args.figures:
            figures(q, os.path.join(os.path.dirname(__file__), "..", "docs", "img",
                                    "relight_grid.png"))


if __name__ == "__main__":
    main()
