"""Tracings (stelaevis.measure.tracing, stelaevis.documents.tracing) against designed outlines.

The stela: a flat 100 x 70 mm patch (0.5 mm grid) with a raised 20 mm square and a ring
(radius 12 mm, 4 mm wide), walls linear over 2 mm, so that the half-height contour is exactly the
design (the signed distance to it is 0 there). Tolerances follow from the grid: a 0/1 mask
places the outline within half an edge of the design; the linear interpolation of a layer that
is linear across the walls is exact but for chords of the curved ring (sagitta l²/8r) and the
square's corners.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from stelaevis import synthetic
from stelaevis._core import meshutil
from stelaevis._core.errors import InvalidParameterError, MeshFileError
from stelaevis.measure.tracing import auto_scale, chain, contour_loops, simplify, trace
from stelaevis.relief.table import contour_fraction

SIDE, CX, CY = 20.0, -20.0, 5.0          # the square: side and centre, mm
R, RW, RX, RY = 12.0, 4.0, 22.0, -5.0    # the ring: radius, width, centre, mm
H, WALL = 1.0, 2.0                       # relief height and wall width, mm
SPACING = 0.5
DIAG = SPACING * math.sqrt(2)            # the longest edge of the grid
SQ_AREA = SIDE ** 2
RING_AREA = 2 * math.pi * R * RW
SQ_PERIM = 4 * SIDE
RING_PERIM = 2 * math.pi * ((R + RW / 2) + (R - RW / 2))
SVG = "{http://www.w3.org/2000/svg}"


def _sd_square(x, y):
    qx, qy = np.abs(x - CX) - SIDE / 2, np.abs(y - CY) - SIDE / 2
    return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)


def _sd_ring(x, y):
    return np.abs(np.hypot(x - RX, y - RY) - R) - RW / 2


def _height(x, y):
    return H * np.clip(0.5 - np.minimum(_sd_square(x, y), _sd_ring(x, y)) / WALL, 0.0, 1.0)


def _stela(noise=0.0, holes=None):
    m = synthetic.height_field(_height, (100.0, 70.0), SPACING, noise=noise, seed=3)
    if holes is not None:
        m = synthetic.punch_holes(m, holes, 1.6)
    P = np.asarray(m.points)
    h = _height(P[:, 0], P[:, 1])
    m.point_data["true_height"] = h
    m.point_data["design_level"] = (h / H).astype(np.float64)          # 0.5 on the design
    m.point_data["design_mask"] = (h > H / 2).astype(np.uint8)
    return m


@pytest.fixture(scope="module")
def stela():
    return _stela()


def _by_centre(tr):
    """The traced square and ring, told apart by their centroids (mm, absolute)."""
    sq = min(tr.regions, key=lambda r: np.hypot(*(r.centroid_3d[:2] - (CX, CY))))
    ring = min(tr.regions, key=lambda r: np.hypot(*(r.centroid_3d[:2] - (RX, RY))))
    assert sq is not ring
    return sq, ring


def _shoelace(L):
    x, y = L[:, 0], L[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_linear_layer_traces_the_design(stela):
    tr = trace(stela, layer="design_level")
    assert len(tr.regions) == 2 and tr.view == "best"
    # looking at the face: the principal frame's e3, tilted by the relief by at most its height
    # over the extent (a cosine error of 5e-5 on the areas)
    np.testing.assert_allclose(tr.axes[2], [0, 0, -1], atol=H / 100.0)
    sq, ring = _by_centre(tr)
    # chords of the ring (sagitta DIAG²/8r per unit length) and a corner error of DIAG² each
    tol_ring = RING_PERIM * DIAG ** 2 / (8 * (R - RW / 2))
    tol_sq = 4 * DIAG ** 2
    assert abs(sq.projected_area_mm2 - SQ_AREA) < tol_sq
    assert abs(ring.projected_area_mm2 - RING_AREA) < tol_ring
    # centroids: shifted by at most the area error over the area, times the half-extent
    assert np.hypot(*(sq.centroid_3d[:2] - (CX, CY))) < tol_sq / SQ_AREA * SIDE
    assert np.hypot(*(ring.centroid_3d[:2] - (RX, RY))) < tol_ring / RING_AREA * (R + RW)
    # the surface area exceeds the projected one by the walls' slope: 1/cos on the wall band
    slope = math.sqrt(1 + (H / WALL) ** 2)
    assert sq.area_mm2 > sq.projected_area_mm2
    wall_band = SQ_PERIM * WALL / 2           # the part of the wall inside the outline
    assert sq.area_mm2 - sq.projected_area_mm2 == pytest.approx(wall_band * (slope - 1),
                                                                rel=0.05)
    # the chained, simplified loops enclose the projected area (Stokes): the simplification
    # moves each point by at most tol, so the area by at most perimeter x tol
    for r, perim in ((sq, SQ_PERIM), (ring, RING_PERIM)):
        enclosed = sum(_shoelace(L) for L in r.loops)
        assert enclosed == pytest.approx(r.projected_area_mm2, abs=perim * tr.tolerance)
        assert r.visible_fraction == 1.0 and not r.border and not r.occluding
    assert len(ring.loops) == 2                    # outer outline and the hole
    assert sorted(np.sign([_shoelace(L) for L in ring.loops])) == [-1, 1]


def test_mask_layer_is_within_half_an_edge(stela):
    tr = trace(stela, layer="design_mask")
    sq, ring = _by_centre(tr)
    # a 0/1 mask puts the outline at edge midpoints: within DIAG / 2 of the design
    assert abs(sq.projected_area_mm2 - SQ_AREA) < SQ_PERIM * DIAG / 2
    assert abs(ring.projected_area_mm2 - RING_AREA) < RING_PERIM * DIAG / 2
    assert np.hypot(*(sq.centroid_3d[:2] - (CX, CY))) < SPACING / 2
    assert np.hypot(*(ring.centroid_3d[:2] - (RX, RY))) < SPACING / 2


def test_extracted_relief_follows_the_threshold():
    import stelaevis
    from stelaevis.relief.table import relief_info, relief_table

    out = stelaevis.extract_relief(_stela(noise=0.03))
    info = relief_info(out)
    assert info["kind"] == "raised"
    tr = trace(out)
    assert tr.parameters["contour"].startswith("relief height")
    sq, ring = _by_centre(tr)
    # the surface areas are the region table's (same contour); where the corners' labels
    # disagree with the threshold the table counts 1/3 or 2/3 of the face, the tracing the
    # midpoint cut (1/4 or 3/4): at most 1/12 of such a face
    V, F = meshutil.triangles(out)
    fa = meshutil.face_areas(V, F)
    m = np.asarray(out.point_data["relief_mask"]).astype(bool)[F].sum(axis=1)
    mixed_area = fa[(m > 0) & (m < 3)].sum()
    table = {row["region"]: row["area_mm2"] for row in relief_table(out)}
    for r in (sq, ring):
        assert r.relief_region is not None
        assert r.area_mm2 == pytest.approx(table[r.relief_region], abs=mixed_area / 12)
    # the outline is the design offset by where the walls cross the threshold tau
    tau = info["threshold_mm"]
    delta = WALL * (0.5 - tau / H)
    want_sq = SQ_AREA + SQ_PERIM * delta + math.pi * delta ** 2
    want_ring = 2 * math.pi * R * (RW + 2 * delta)
    # each point within half an edge (midpoint cuts) plus the noise's shift of the crossing
    # (3 sigma of height over the wall slope H / WALL)
    shift = DIAG / 2 + 3 * 0.03 * WALL / H
    assert abs(sq.projected_area_mm2 - want_sq) < (SQ_PERIM + 8 * delta) * shift
    assert abs(ring.projected_area_mm2 - want_ring) < RING_PERIM * shift
    for r, c in ((sq, (CX, CY)), (ring, (RX, RY))):
        assert np.hypot(*(r.centroid_3d[:2] - c)) < SPACING / 2


def test_open_mesh_with_holes_closes_along_the_border():
    # holes inside the square, across its outline and across the ring
    holes = [(CX, CY), (CX + SIDE / 2, CY + 3.0), (RX + R, RY)]
    m = _stela(holes=holes)
    V, F = meshutil.triangles(m)
    assert len(meshutil.boundary_edges(F)) > 0
    tr = trace(m, layer="design_level")
    sq, ring = _by_centre(tr)
    assert sq.border and ring.border          # dashed runs along the holes' borders
    # every outline closes (through the border pieces): the loops cover the outline's length
    lev = np.asarray(m.point_data["design_level"])
    con = contour_loops(V, F, lev)
    chains = chain(con.seg, len(con.P))
    assert all(closed for _, _, closed in chains)
    # independent check: the area enclosed equals Σ face area × the share of the face where
    # the linear layer exceeds 0.5 (contour_fraction of the region table), facing +z
    frac = contour_fraction(lev[F] - 0.5)
    n = 0.5 * np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    want = float((n[:, 2] * frac).sum())
    got = sum(_shoelace(con.P[nodes, :2]) for nodes, _, _ in chains)
    assert got == pytest.approx(want, rel=1e-9)
    # and the tracing's projected areas, on its view direction (the principal frame's e3)
    seen = float((n @ -tr.axes[2] * frac).sum())
    assert sum(r.projected_area_mm2 for r in tr.regions) == pytest.approx(seen, rel=1e-9)
    # the holes took area off the design
    assert sq.projected_area_mm2 < SQ_AREA - math.pi * 1.0 ** 2


def test_hidden_outlines_are_left_out():
    # a closed slab: the design on its top, and a disc marked on its back
    top = synthetic.height_field(_height, (100.0, 70.0), SPACING)
    slab = synthetic.slab(top, 10.0, back_spacing=2.0)
    P = np.asarray(slab.points)
    z0 = P[:, 2].min()
    back = (np.abs(P[:, 2] - z0) < 1e-9) & (np.hypot(P[:, 0] - 20, P[:, 1]) < 10)
    on_top = np.asarray(slab.point_data["slab_top"]).astype(bool)
    mask = (on_top & (_height(P[:, 0], P[:, 1]) > H / 2)) | back
    slab.point_data["mask"] = mask.astype(np.uint8)
    tr = trace(slab, layer="mask", direction=(0, 0, -1), outline=False)
    assert len(tr.regions) == 3
    hidden = [r for r in tr.regions if r.centroid_3d[2] < z0 + 1]
    assert len(hidden) == 1
    h = hidden[0]
    assert h.visible_fraction == 0.0 and not h.visible and not h.seen and not h.occluding
    assert h.projected_area_mm2 < 0               # it faces away
    for r in tr.regions:
        if r is not h:
            assert r.visible_fraction == 1.0 and r.seen
    # seen from below, only the disc is drawn
    below = trace(slab, layer="mask", direction=(0, 0, 1), outline=False)
    drawn = [r for r in below.regions if r.visible]
    assert len(drawn) == 1 and drawn[0].centroid_3d[2] < z0 + 1
    assert drawn[0].projected_area_mm2 == pytest.approx(math.pi * 10 ** 2, rel=0.05)


def test_best_side_faces_the_regions(stela):
    tilted = stela.rotate_x(30.0, inplace=False)
    tr = trace(tilted, layer="design_level", outline=False)
    n = np.array([0.0, -math.sin(math.radians(30)), math.cos(math.radians(30))])
    # the regions' own direction or the principal side: both look down the face's normal
    assert tr.axes[2] @ n == pytest.approx(-1.0, abs=1e-6)
    assert tr.parameters["best"]["chosen"] in ("front", "back", "regions")


def test_keep_largest_and_min_area(stela):
    one = trace(stela, layer="design_level", largest=1)
    assert len(one.regions) == 1 and one.parameters["regions_found"] == 2
    assert one.regions[0].area_mm2 == max(r.area_mm2 for r in trace(
        stela, layer="design_level").regions)
    big = trace(stela, layer="design_level", min_area=0.5 * (SQ_AREA + RING_AREA))
    assert len(big.regions) == 1


def test_files_svg_png_json(stela, tmp_path):
    from PIL import Image

    tr = trace(stela, layer="design_level", scale=2.0, dpi=200.0, fill="hatch")
    paths = tr.save(tmp_path / "t.svg")
    assert sorted(p.rsplit(".", 1)[1] for p in paths) == ["json", "png", "svg"]
    root = ET.parse(tmp_path / "t.svg").getroot()
    W = float(root.get("width").removesuffix("mm"))
    Hh = float(root.get("height").removesuffix("mm"))
    assert root.get("viewBox") == f"0 0 {W:.3f} {Hh:.3f}"    # 1 user unit = 1 paper mm
    # the drawing: the object's 100 x 70 mm at 2:1 plus the margins
    from stelaevis.documents.tracing import MARGIN

    assert W == pytest.approx(100.0 * 2 + 2 * MARGIN, abs=SPACING * 2)
    # the square's outline is 20 mm of object = 40 paper mm wide
    g = root.find(f".//{SVG}g[@id='regions']")
    sq, _ = _by_centre(tr)
    pts = np.array([[float(v) for v in xy.split(",")]
                    for pl in g.find(f"{SVG}g[@id='region-{sq.number}']")
                    for xy in pl.get("points").split()])
    assert np.ptp(pts[:, 0]) == pytest.approx(SIDE * 2.0, abs=4 * DIAG ** 2 * 2.0)
    assert np.ptp(pts[:, 1]) == pytest.approx(SIDE * 2.0, abs=4 * DIAG ** 2 * 2.0)
    bar = [r for r in root.iter(f"{SVG}rect") if (r.get("id") or "").startswith("scalebar-")]
    label = root.find(f".//{SVG}text[@id='scalebar-label']").text
    total = sum(float(r.get("width")) for r in bar)
    assert total == pytest.approx(float(label.split()[0]) * 2.0)
    assert root.find(f".//{SVG}pattern[@id='hatch']") is not None
    with Image.open(tmp_path / "t.png") as im:
        assert im.size[0] == pytest.approx(W / 25.4 * 200, abs=2)
        assert im.info["dpi"][0] == pytest.approx(200, abs=0.5)
    rec = json.loads((tmp_path / "t.json").read_text())
    assert rec["scale"] == 2.0 and rec["unit"] == "mm" and len(rec["regions"]) == 2
    assert rec["provenance"]["input_sha256"]
    # overwrite=False: nothing replaced, the existing files stay as they are
    before = (tmp_path / "t.svg").read_bytes()
    with pytest.raises(MeshFileError, match="already exists"):
        tr.save(tmp_path / "t.svg")
    assert (tmp_path / "t.svg").read_bytes() == before
    assert tr.save(tmp_path / "t.svg", overwrite=True)
    with pytest.raises(MeshFileError, match="already exists"):
        trace(stela, tmp_path / "t.svg", layer="design_level")


def test_scale_and_pixel(stela):
    tr = trace(stela, layer="design_mask", mm_per_pixel=0.1, scale=1.0)
    assert tr.pixel == 0.1 and tr.dpi == pytest.approx(254.0) and tr.tolerance == 0.05
    auto = trace(stela, layer="design_mask")
    assert auto.scale == auto_scale(100.0, 70.0) == 2.0       # 200 x 140 mm fits A4
    assert auto_scale(3000.0, 1000.0) == 0.05


def test_bad_input_is_named(stela):
    bare = synthetic.plane(20.0, 1.0)
    with pytest.raises(InvalidParameterError, match="no point array 'relief_mask'.*extract_"):
        trace(bare)
    m = stela.copy()
    m.point_data["empty"] = np.zeros(m.n_points, np.uint8)
    with pytest.raises(InvalidParameterError, match="marks no vertex"):
        trace(m, layer="empty")
    m.point_data["heights"] = np.asarray(m.point_data["true_height"]) * 5
    with pytest.raises(InvalidParameterError, match="not a mask"):
        trace(m, layer="heights")
    with pytest.raises(InvalidParameterError, match="no region.*min_area"):
        trace(m, layer="design_mask", min_area=1e6)
    with pytest.raises(InvalidParameterError, match="unknown side"):
        trace(m, layer="design_mask", side="diagonal")
    with pytest.raises(InvalidParameterError, match="fill"):
        trace(m, layer="design_mask", fill="red")
    with pytest.raises(InvalidParameterError, match=r"end the name with \.svg"):
        trace(m, "t.pdf", layer="design_mask")


def test_simplify_keeps_within_tolerance():
    t = np.linspace(0, 2 * np.pi, 2001)
    P = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    Q = simplify(P, 0.05)
    assert 10 < len(Q) < 200
    # every original point lies within the tolerance of the simplified polyline
    a, b = Q[:-1], Q[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", P[:, None, :] - a[None], ab)
                / np.einsum("kd,kd->k", ab, ab), 0, 1)
    dist = np.linalg.norm(P[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2)
    assert dist.min(axis=1).max() <= 0.05 + 1e-12


def test_a_hidden_foot_is_closed_by_the_occluding_contour():
    # a ball, the region everything above z = -5 mm: seen from above, its outline (a circle
    # of radius sqrt(10² - 5²) under the bulge) is hidden, and the ball's own edge (radius 10)
    # closes the figure
    ball = synthetic.sphere(10.0, 0.5)
    P = np.asarray(ball.points)
    ball.point_data["cap"] = (P[:, 2] > -5.0).astype(np.uint8)
    tr = trace(ball, layer="cap", direction=(0, 0, -1), outline=False, dpi=300.0, scale=2.0)
    (r,) = tr.regions
    assert r.visible_fraction == 0.0 and not r.visible
    assert r.occluding
    px = max(0.5 * tr.pixel, 20.0 / 1500)         # the raster's pixel
    c = np.asarray(ball.center)
    for L in r.occluding:
        rad = np.hypot(*(L - [(c - tr.center) @ tr.axes[0], (c - tr.center) @ tr.axes[1]]).T)
        # on the ball's silhouette: within a raster pixel (plus the mesh's chords, 0.5²/8/10)
        assert np.abs(rad - 10.0).max() < 2 * px + 0.5 ** 2 / 80
    seen = sum(_shoelace(L) for L in r.seen)
    assert seen == pytest.approx(math.pi * 10.0 ** 2, abs=2 * math.pi * 10.0 * 2 * px)


def test_inner_lines_stay_inside_the_regions(stela):
    tr = trace(stela, layer="design_mask", lines="relief", outline=False)
    assert tr.lines and tr.parameters["lines_made"]["kind"] == "relief"
    uv = np.vstack(tr.lines)
    xy = tr.center[:2] + uv[:, :1] * tr.axes[0][:2] + uv[:, 1:] * tr.axes[1][:2]
    # kept where the nearest vertex is in the mask: within an edge of the design's outline
    sd = np.minimum(_sd_square(xy[:, 0], xy[:, 1]), _sd_ring(xy[:, 0], xy[:, 1]))
    assert sd.max() < DIAG
    ring_only = trace(stela, layer="design_mask", lines="relief", outline=False, largest=1)
    uv = np.vstack(ring_only.lines)
    xy = tr.center[:2] + uv[:, :1] * tr.axes[0][:2] + uv[:, 1:] * tr.axes[1][:2]
    kept = ring_only.regions[0]
    far_sq = _sd_square(xy[:, 0], xy[:, 1]) > DIAG
    far_ring = _sd_ring(xy[:, 0], xy[:, 1]) > DIAG
    # the largest region's lines only
    assert (far_sq if np.hypot(*(kept.centroid_3d[:2] - (RX, RY))) < 1 else far_ring).all()


def test_progress_and_cancel(stela):
    from stelaevis._core.errors import Cancelled

    seen = []
    trace(stela, layer="design_mask", outline=False, progress=lambda f, m: seen.append(f))
    assert seen[0] == 0.0 and seen[-1] == 1.0 and seen == sorted(seen)
    with pytest.raises(Cancelled):
        trace(stela, layer="design_mask", progress=lambda f, m: f < 0.3)


def test_mask_layers_lists_the_0_1_and_boolean_arrays(stela):
    from stelaevis.measure.tracing import mask_layers

    m = stela.copy()
    m.point_data["flags"] = np.asarray(m.point_data["design_mask"]).astype(bool)
    m.point_data["empty"] = np.zeros(m.n_points, np.float32)
    m.point_data["normals3"] = np.zeros((m.n_points, 3))
    # design_level lies in [0, 1] (trace takes it) but is not a 0/1 mask; heights are not either
    assert sorted(mask_layers(m)) == ["design_mask", "empty", "flags"]
    for name in mask_layers(m):
        if name != "empty":
            assert len(trace(m, layer=name).regions) == 2


def test_render_image_is_the_png_at_its_dpi(stela, tmp_path):
    from PIL import Image

    from stelaevis.documents.tracing import render_image

    tr = trace(stela, layer="design_mask", scale=1.0, dpi=50.0, fill="grey")
    tr.save(tmp_path / "r.svg")
    img = render_image(tr)
    with Image.open(tmp_path / "r.png") as im:
        png = np.asarray(im.convert("RGB"))
    assert img.dtype == np.uint8 and img.shape == png.shape
    # the same drawing (matplotlib, same figure): equal but for antialiasing of a few pixels
    assert np.mean(np.abs(img.astype(int) - png.astype(int)) > 8) < 0.01
    # at another dpi, the sheet's size in pixels follows: W mm / 25.4 x dpi
    small = render_image(tr, 25.0)
    assert small.shape[1] == pytest.approx(img.shape[1] / 2, abs=1)
