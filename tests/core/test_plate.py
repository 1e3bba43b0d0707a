"""stelaevis.measure.plate: views at a true scale on paper, measured on the written PDF and SVG.

The files are read back with independent readers: the SVG as XML (its images decoded with
Pillow), the PDF with pypdf (content-stream operators: the current transformation matrix of
each image and the filled rectangles of the scale bar, the text extracted; the image streams
decoded by Pillow as PNG).
"""

from __future__ import annotations

import base64
import io
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from stelaevis import synthetic
from stelaevis._core.errors import InvalidParameterError
from stelaevis.measure.plate import layout, plate, scale_label

PT = 72.0 / 25.4        # points per mm
SVG = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}href"
GROOVE = 25.0           # the carving runs over |x| <= 25 mm
SPACING = 1.0           # grid step of the carved face, mm


def _carved_slab():
    """A 80 x 120 mm slab, 15 mm thick; a 2 mm deep groove along x over |x| <= 25 at y = 20.

    Layer ``RGB``: red on the groove's vertices, grey elsewhere. Shown as it is on the plate,
    red and grey meet half way between the last red and the first grey vertex (barycentric
    interpolation), so the red run measures 2 × 25 + 1 spacing = 51 mm on the object.
    """
    def fn(x, y):
        return -2.0 * np.clip(1.0 - np.abs(y - 20.0) / 3.0, 0, None) * (np.abs(x) <= GROOVE)

    top = synthetic.height_field(fn, size=(80.0, 120.0), spacing=SPACING)
    P = np.asarray(top.points)
    red = (np.abs(P[:, 0]) <= GROOVE + 1e-9) & (np.abs(P[:, 1] - 20.0) < 3.0)
    m = synthetic.slab(top, 15.0, back_spacing=3.0)
    rgb = np.full((m.n_points, 3), 200, np.uint8)
    rgb[np.flatnonzero(red)] = (255, 0, 0)
    m.point_data["RGB"] = rgb
    return m


def _red_run(img: np.ndarray) -> float:
    """Width in pixels of the red run (R > 127, G < 128) along its row, sub-pixel free."""
    red = (img[..., 0] > 127) & (img[..., 1] < 128)
    cols = np.flatnonzero(red.any(axis=0))
    return float(cols.max() - cols.min() + 1)


# ------------------------------------------------------------------ SVG reader
def _svg_numbers(d: str) -> np.ndarray:
    return np.array([float(t) for t in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)])


def _svg_measure(path):
    root = ET.parse(path).getroot()
    groups = {g.get("id"): g for g in root.iter(f"{SVG}g") if g.get("id")}
    bars = []
    for k in range(10):
        g = groups.get(f"scalebar-{k}")
        if g is None:
            break
        xy = _svg_numbers(next(g.iter(f"{SVG}path")).get("d")).reshape(-1, 2)
        bars.append((xy[:, 0].min(), xy[:, 0].max()))
    bar_pt = max(b[1] for b in bars) - min(b[0] for b in bars)
    label = "".join(groups["scalebar-label"].itertext()).strip()
    scale_text = "".join(groups["scale-text"].itertext()).strip()
    img_el = next(groups["view-front"].iter(f"{SVG}image"))
    data = img_el.get(XLINK).split(",", 1)[1]
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))
    width_pt = float(img_el.get("width"))
    tr = img_el.get("transform")
    if tr:   # matrix(a b c d e f): the width is scaled by a
        width_pt *= _svg_numbers(tr)[0]
    return {"bar_mm": bar_pt / PT, "label": label, "scale_text": scale_text, "image": img,
            "image_width_mm": width_pt / PT, "n_bars": len(bars)}


# ------------------------------------------------------------------ PDF reader
def _mul(m, n):
    a, b, c, d, e, f = m
    A, B, C, D, E, F = n
    return (a * A + b * C, a * B + b * D, c * A + d * C, c * B + d * D,
            e * A + f * C + E, e * B + f * D + F)


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(data)) + kind + data + struct.pack(
        ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def _pdf_image(obj) -> np.ndarray:
    """RGB pixels of a PDF image XObject (Flate, with or without PNG predictors).

    Decoded by Pillow from a PNG rebuilt around the stream: a Flate stream with predictor
    >= 10 is a PNG IDAT as it is (pypdf's own decoder mis-reads 1-bit predicted rows).
    """
    import struct
    import zlib

    W, H = int(obj["/Width"]), int(obj["/Height"])
    bpc = int(obj["/BitsPerComponent"])
    cs = obj["/ColorSpace"]
    palette = None
    if isinstance(cs, list) or hasattr(cs, "__getitem__") and not isinstance(cs, str):
        cs = [c.get_object() if hasattr(c, "get_object") else c for c in cs]
    if isinstance(cs, list) and str(cs[0]) == "/Indexed":
        lookup = cs[3]
        if hasattr(lookup, "get_data"):                      # a stream
            palette = lookup.get_data()
        else:                                                # a (text or byte) string
            palette = bytes(getattr(lookup, "original_bytes", lookup))
        colour_type, channels = 3, 1
    elif str(cs) == "/DeviceGray":
        colour_type, channels = 0, 1
    else:
        colour_type, channels = 2, 3
    assert str(obj["/Filter"]) == "/FlateDecode", obj["/Filter"]
    parms = obj.get("/DecodeParms") or {}
    data = obj._data
    if int(parms.get("/Predictor", 1)) < 10:      # plain rows: add PNG's filter byte 0
        raw = zlib.decompress(data)
        stride = (W * channels * bpc + 7) // 8
        data = zlib.compress(b"".join(b"\0" + raw[i:i + stride]
                                      for i in range(0, H * stride, stride)))
    png = b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", struct.pack(
        ">IIBBBBB", W, H, bpc, colour_type, 0, 0, 0))
    if palette is not None:
        png += _png_chunk(b"PLTE", palette)
    png += _png_chunk(b"IDAT", data) + _png_chunk(b"IEND", b"")
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _pdf_measure(path, page_no=0):
    from pypdf import PdfReader
    from pypdf.generic import ContentStream

    reader = PdfReader(path)
    page = reader.pages[page_no]
    ops = ContentStream(page.get_contents(), reader).operations
    ctm, stack = (1, 0, 0, 1, 0, 0), []
    placed, rects, sub, fill = {}, [], [], None
    for operands, op in ops:
        op = op.decode() if isinstance(op, bytes) else op
        if op == "q":
            stack.append(ctm)
        elif op == "Q":
            ctm = stack.pop()
        elif op == "cm":
            ctm = _mul(tuple(float(v) for v in operands), ctm)
        elif op == "Do":
            placed[str(operands[0])] = ctm
        elif op in ("rg", "g"):
            fill = tuple(float(v) for v in operands)
        elif op == "m":
            sub = [tuple(float(v) for v in operands)]
        elif op == "l":
            sub.append(tuple(float(v) for v in operands))
        elif op == "re":
            x, y, w, h = (float(v) for v in operands)
            sub = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]
        elif op in ("f", "B", "f*", "B*", "b"):
            pts = np.array([(ctm[0] * x + ctm[2] * y + ctm[4], ctm[1] * x + ctm[3] * y + ctm[5])
                            for x, y in sub]) if sub else np.zeros((0, 2))
            uniq = np.unique(np.round(pts, 3), axis=0)
            if len(uniq) == 4 and len(np.unique(uniq[:, 0])) == 2 \
                    and len(np.unique(uniq[:, 1])) == 2:
                rects.append((uniq[:, 0].min(), uniq[:, 0].max(), uniq[:, 1].min(),
                              uniq[:, 1].max(), fill))
            sub = []
        elif op == "n":
            sub = []
    # the scale bar: filled rectangles 2 mm high on one baseline
    bar = [r for r in rects if abs((r[3] - r[2]) / PT - 2.0) < 0.05]
    base = min(r[2] for r in bar)
    bar = [r for r in bar if abs(r[2] - base) < 0.01]
    bar_mm = (max(r[1] for r in bar) - min(r[0] for r in bar)) / PT
    xobjects = page["/Resources"]["/XObject"]
    images, pil = [], {}
    for name, m in placed.items():
        obj = xobjects[name].get_object()
        if obj.get("/Subtype") != "/Image":
            continue
        img = _pdf_image(obj)
        # the placement matrix [a 0 0 d e f] maps the unit square to the page: a negative d
        # (matplotlib's) puts the image's first row at the bottom
        if m[3] < 0:
            img = img[::-1]
        if m[0] < 0:
            img = img[:, ::-1]
        key = name.lstrip("/")
        pil[key] = img
        images.append({"name": key, "width_px": int(obj["/Width"]),
                       "height_px": int(obj["/Height"]), "width_mm": abs(m[0]) / PT,
                       "height_mm": abs(m[3]) / PT})
    return {"bar_mm": bar_mm, "n_bars": len(bar), "images": images, "pil": pil,
            "text": page.extract_text()}


# ------------------------------------------------------------------ tests
@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("plate")
    p = plate(_carved_slab(), out / "slab.pdf", layers=["RGB"], views="front", scale=0.5,
              dpi=200, name="carved slab")
    return p, out


def test_svg_scale_bar_and_carving_measure_true_on_paper(written):
    p, out = written
    m = _svg_measure(out / "slab.svg")
    assert m["scale_text"] == "Scale 1:2"
    L = float(m["label"].split()[0])
    assert m["label"] == f"{L:g} mm"
    # the bar: L object mm at 1:2. Paths are written with 6 significant digits (< 1e-4 mm)
    assert m["bar_mm"] == pytest.approx(L * 0.5, abs=1e-3)
    # the carving: 51 mm on the object (see _carved_slab) -> 25.5 mm on paper; the red run is
    # counted in whole pixels (25.4 / 200 = 0.127 mm on paper): within one paper pixel
    img = m["image"]
    px_mm = m["image_width_mm"] / img.shape[1]
    assert px_mm == pytest.approx(25.4 / 200, rel=1e-4)          # embedded at 200 dpi
    assert _red_run(img) * px_mm == pytest.approx(
        (2 * GROOVE + SPACING) * 0.5, abs=px_mm + 1e-6)


def test_pdf_scale_bar_and_carving_measure_true_on_paper(written):
    p, out = written
    m = _pdf_measure(out / "slab.pdf")
    assert "Scale 1:2" in m["text"]
    labels = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?) mm", m["text"])]
    # the bar is L object mm long at 1:2, L one of the labels printed (1, 2 or 5 x 10^k)
    assert any(abs(m["bar_mm"] - L * 0.5) < 0.01 for L in labels), (m["bar_mm"], labels)
    assert m["n_bars"] >= 4
    (im,) = m["images"]
    dpi = im["width_px"] / (im["width_mm"] / 25.4)
    assert dpi == pytest.approx(200.0, rel=1e-4)                  # embedded unresampled
    img = m["pil"][im["name"]]
    assert img.shape[1] == im["width_px"]
    px_mm = im["width_mm"] / im["width_px"]
    assert _red_run(img) * px_mm == pytest.approx(
        (2 * GROOVE + SPACING) * 0.5, abs=px_mm + 1e-6)
    # the image is the whole view: the slab's 80 mm width (+ the margins) at 1:2
    r = p.views["front"]
    assert im["width_mm"] == pytest.approx(r.extent_mm[0] * 0.5, abs=1e-3)
    assert r.extent_mm[0] == pytest.approx(80.0 + 2 * 2 * r.pixel, abs=r.pixel + 1e-9)


def test_tiff_and_record(written):
    import json

    import tifffile

    p, out = written
    with tifffile.TiffFile(out / "slab.tif") as t:
        page = t.pages[0]
        res = page.tags["XResolution"].value
        assert res[0] / res[1] == pytest.approx(200 / 2.54, rel=1e-6)   # pixels per cm
        # the sheet at 200 dpi: Agg truncates the pixel count of the 297 x 210 mm figure
        assert page.shape[:2] == (int(297 / 25.4 * 200), int(210 / 25.4 * 200))
    rec = json.loads((out / "slab.json").read_text())
    assert rec["scale_label"] == "1:2" and rec["dpi"] == 200
    assert rec["frame"]["front_source"] == "relief"
    assert rec["provenance"]["input_sha256"]


def test_six_views_unfolded_on_one_a4_else_flow():
    sizes = {"front": (60.0, 80.0), "left": (20.0, 80.0), "right": (20.0, 80.0),
             "back": (60.0, 80.0), "top": (60.0, 20.0), "bottom": (60.0, 20.0)}
    pages, size, orient, arr = layout(sizes, "A4")
    assert arr == "unfolded" and len(pages) == 1 and orient == "portrait"  # 178 mm of 190
    at = {v.name: v for v in pages[0]}
    # the left flank is left of the front, the top above it, the back far right
    assert at["left"].x + at["left"].width < at["front"].x
    assert at["top"].y + at["top"].height < at["front"].y
    assert at["bottom"].y > at["front"].y + at["front"].height
    assert at["back"].x > at["right"].x > at["front"].x
    big = {k: (2.5 * w, 2.5 * h) for k, (w, h) in sizes.items()}
    pages, size, orient, arr = layout(big, "A4")
    assert arr == "flow" and len(pages) > 1
    assert [v.name for pg in pages for v in pg] == list(big)
    with pytest.raises(InvalidParameterError, match="smaller scale or a larger paper"):
        layout({"front": (500.0, 500.0)}, "A4")


def test_scale_labels_and_bad_input():
    assert scale_label(0.5) == "1:2" and scale_label(1) == "1:1" and scale_label(0.2) == "1:5"
    assert scale_label(2) == "2:1"
    m = _carved_slab()
    with pytest.raises(InvalidParameterError, match="compute it first"):
        plate(m, layers=["nope"], views="front")
    with pytest.raises(InvalidParameterError, match="unknown view"):
        plate(m, layers=["RGB"], views="sideways")
    with pytest.raises(InvalidParameterError, match="smaller scale"):
        plate(m, layers=["RGB"], views="front", scale=5.0)


# ------------------------------------------------------------------ the command
def _chord(g: np.ndarray, row: int, c0: float, half: float, test) -> float:
    """Width (pixels) of the run of pixels passing ``test`` around column c0 on a row."""
    cols = np.arange(max(int(c0 - half), 0), min(int(c0 + half) + 1, g.shape[1]))
    hit = cols[test(g[row, cols])]
    return float(hit.max() - hit.min() + 1) if len(hit) else 0.0


@pytest.mark.slow
def test_sample_stela_plate_from_the_command_line(tmp_path, capsys):
    """``stelaevis plate sample_data/stela_closed.vtp --layers vo,curvature_color --scale 0.5
    -o plate.pdf`` (with the design's carved mask as a third layer, to find the ring's edge).

    Measured on the PDF: the scale bar of every sheet (L object mm at 1:2), the embedded DPI,
    the stela's 300 mm width on the front VO sheet, and the big ring's outer diameter on the
    carved-mask sheet. The mask is 1 at the vertices where the design depth exceeds 0.2 mm:
    (2u/w)^4 < 0.95 for the profile d(1 − (2u/w)^4), w = 9 mm, so u < 4.5 · 0.95^(1/4) =
    4.443 mm of the 30 mm centre line; on the 1 mm grid through the centre (-60, 120) the last
    carved vertex is 34 mm out and the integer mask is projected by nearest corner, to 34.5 mm:
    a 69 mm chord (34.5 mm on paper).
    """
    import json

    from stelaevis import samples
    from stelaevis.cli import main

    out = tmp_path / "plate.pdf"
    rc = main(["plate", str(samples.path("stela_closed")), "--layers",
               "vo,curvature_color,carved_mask", "--scale", "0.5", "-o", str(out),
               "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "at 1:2" in printed and "wrote" in printed
    rec = json.loads((tmp_path / "plate.json").read_text())
    assert rec["frame"]["front_source"] == "relief"
    assert np.dot(rec["frame"]["front"], [0, 0, 1.0]) > 0.999
    pages_per_layer = len(rec["pages"])
    front_page = [k for k, pg in enumerate(rec["pages"]) if any(v["name"] == "front" for v in pg)]
    from pypdf import PdfReader

    n_sheets = len(PdfReader(out).pages)
    assert n_sheets == 3 * pages_per_layer
    for k in range(n_sheets):
        m = _pdf_measure(out, k)
        assert "Scale 1:2" in m["text"]
        labels = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?) mm", m["text"])]
        assert any(abs(m["bar_mm"] - L * 0.5) < 0.01 for L in labels), (k, m["bar_mm"], labels)
        for im in m["images"]:
            assert im["width_px"] / (im["width_mm"] / 25.4) == pytest.approx(300.0, rel=1e-4)

    view = rec["views"]["front"]
    px = rec["pixel_mm"]                       # object mm per pixel (0.1693 at 300 dpi, 1:2)
    o, right, up = (np.asarray(view[k]) for k in ("origin_top_left", "image_right",
                                                   "image_up"))

    def front_image(sheet):
        m = _pdf_measure(out, sheet)
        im = [i for i in m["images"] if i["width_px"] == view["shape_rows_cols"][1]
              and i["height_px"] == view["shape_rows_cols"][0]][0]
        g = m["pil"][im["name"]].astype(float).mean(axis=2)
        return g, im["width_mm"] / im["width_px"]          # paper mm per pixel

    # the stela's width on the VO sheet: the chord of the object across the middle row. The
    # frame is the PCA's (within 0.1° of the design axes): the 166 mm deep side walls seen
    # 0.0007 rad off add 0.12 mm, the pixels ±1: within 0.3 mm on paper (0.2 %)
    g, paper_px = front_image(front_page[0])
    assert paper_px == pytest.approx(25.4 / 300, rel=1e-4)
    H, W = g.shape
    chord = _chord(g, H // 2, W / 2, W, lambda x: x < 254.5) * paper_px
    assert chord == pytest.approx(300.0 * 0.5, abs=0.3)

    # the big ring (centre (-60, 120) mm) on the carved-mask sheet (two grey levels): the
    # largest chord of the carved level within ±2 mm of the centre row, within ±1 pixel + 0.05 mm
    g, paper_px = front_image(front_page[0] + 2 * pages_per_layer)
    q = np.array([-60.0, 120.0, 0.0]) - o
    r0, c0 = -(q @ up) / px, (q @ right) / px
    rows = range(int(r0 - 2 / px), int(r0 + 2 / px) + 1)
    bg = g[int(r0), int(c0 - 40.0 / px)]                      # uncarved stone
    diameter = max(_chord(g, r, c0, 40.0 / px, lambda x: np.abs(x - bg) > 127.5)
                   for r in rows) * paper_px
    assert 2 * (30.0 + 4.5 * 0.95 ** 0.25) < 69.0               # the last vertex in: 34 mm
    assert diameter == pytest.approx(69.0 * 0.5, abs=paper_px + 0.05)


def test_line_drawing_overlay_keeps_only_the_visible_edges():
    p = plate(_carved_slab(), layers=["RGB"], views=["front", "back"], scale=0.5, dpi=100,
              lines=True)
    assert set(p.lines) == {"front", "back"}

    def in_groove(view):
        r = p.views[view]
        segs = p.lines[view].reshape(-1, 2)
        # the groove (|x| <= 25, y = 20 ± 3 mm on the object) in this view's paper coordinates
        P = np.array([[x, 20.0, -1.0] for x in (-25.0, 25.0)])
        u = (P - r.center) @ r.axes[0]
        v = (P - r.center) @ r.axes[1]
        xs, y = np.sort((u - r.u0) * 0.5), float(((r.v0 - v) * 0.5).mean())
        hit = (segs[:, 0] > xs[0] + 1) & (segs[:, 0] < xs[1] - 1) & \
            (np.abs(segs[:, 1] - y) < 1.5 * 0.5 + 0.5)
        return int(hit.sum())

    n_front = in_groove("front")
    assert n_front > 20, n_front          # the groove's edges are drawn on the front...
    assert in_groove("back") == 0         # ...and hidden behind the slab in the back view
    # every segment end lies on its view's image (paper mm from the image's corner)
    for view, segs in p.lines.items():
        w, h = (e * 0.5 for e in p.views[view].extent_mm)
        assert (segs[..., 0] >= 0).all() and (segs[..., 0] <= w).all()
        assert (segs[..., 1] >= 0).all() and (segs[..., 1] <= h).all()


def test_eight_views_obliques_at_45_degrees():
    """The obliques see the 80 mm face and the 17 mm deep flank at 45°: (80 + 17)/√2 wide."""
    p = plate(_carved_slab(), layers=["shade"], views="eight", scale=0.5, dpi=100)
    assert list(p.views) == ["front", "left", "right", "back", "top", "bottom", "front_left",
                             "front_right"]
    placed = [v.name for pg in p.pages for v in pg]
    assert sorted(placed) == sorted(p.views)
    for name in ("front_left", "front_right"):
        r = p.views[name]
        width = r.extent_mm[0] - 2 * 2 * r.pixel                  # without the margins
        assert width == pytest.approx((80.0 + 17.0) / np.sqrt(2), abs=r.pixel + 0.1)
        d = r.axes[2]
        front = np.asarray(p.frame["front"])
        assert np.dot(-d, front) == pytest.approx(np.sqrt(0.5), abs=1e-9)
