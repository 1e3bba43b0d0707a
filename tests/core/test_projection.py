"""stelaevis.measure.projection: orthographic DEMs, masks and layers at a known pixel size (§C5)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import pyvista as pv

from stelaevis import samples, synthetic
from stelaevis._core.errors import Cancelled, InvalidParameterError
from stelaevis.measure.projection import EXTENT_RTOL, pixel_count, principal_frame, project

DOWN = (0.0, 0.0, -1.0)  # looking down the z axis
NORTH = (0.0, 1.0, 0.0)


def _square(side=10.0, spacing=0.5):
    m = synthetic.height_field(lambda x, y: np.zeros_like(x), size=side, spacing=spacing,
                               center=False)
    P = np.asarray(m.points)
    m.point_data["f"] = (P[:, 0] + 2 * P[:, 1]).astype(np.float64)
    m.point_data["label"] = (P[:, 0] > 5).astype(np.uint8)
    rgb = np.zeros((m.n_points, 3), np.uint8)
    rgb[:, 0] = np.round(P[:, 0] * 25).astype(np.uint8)
    m.point_data["RGB"] = rgb
    return m


def _hemisphere(R=10.0, spacing=0.5):
    s = synthetic.sphere(R, spacing=spacing)
    V, F = np.asarray(s.points), np.asarray(s.regular_faces)
    keep = (V[F][:, :, 2] >= -1e-9).all(1)
    return pv.PolyData.from_regular_faces(V, F[keep]).clean()


def test_hemisphere_dem_within_one_pixel():
    R, s = 10.0, 0.25
    r = project(_hemisphere(R), pixel=s, sides=[], directions=[DOWN], up=NORTH)[0]
    assert r.side == "dir0" and r.dem.dtype == np.float32
    rows, cols = np.nonzero(r.mask)
    u = r.u0 + (cols + 0.5) * s + r.center[0]
    v = r.v0 - (rows + 0.5) * s + r.center[1]
    inside = np.hypot(u, v) < R - s
    z = r.dem[rows, cols] + r.center[2]  # the DEM's zero is the plane through `center`
    truth = np.sqrt(np.maximum(R * R - u**2 - v**2, 0))
    assert np.abs(z - truth)[inside].max() < s
    # the hit footprint is the disc: area within one pixel ring of πR²
    assert abs(r.mask.sum() * s * s - np.pi * R * R) < 2 * np.pi * R * s


@pytest.mark.parametrize("s", [0.5, 0.25, 0.3])
def test_square_covers_expected_pixels(s):
    r = project(_square(), pixel=s, sides=[], directions=[DOWN], up=NORTH, margin_px=3)[0]
    n = int(r.mask.sum())
    k = 10.0 / s
    if abs(k - round(k)) < 1e-9:
        assert n == round(k) ** 2  # pixel edges on the square's edges: exactly (10/s)²
    else:
        assert int(k) ** 2 <= n <= int(np.ceil(k)) ** 2
    assert r.shape == (int(np.ceil(k - 1e-9)) + 6,) * 2


def test_known_point_lands_on_its_pixel_and_layers_interpolate():
    s = 0.5
    r = project(_square(), pixel=s, sides=[], directions=[DOWN], up=NORTH,
                layer=["f", "label", "RGB"])[0]
    p = np.array([2.3, 7.1, 0.0])
    row, col = r.pixel_of(p)
    # hand computation: the square spans x, y in [0, 10]; margin 2 px; image right = +x, up = +y
    assert (row, col) == (int((10 + 2 * s - 7.1) // s), int((2.3 + 2 * s) // s))
    q = r.point_of(row, col)
    assert np.abs(q - p)[:2].max() <= s / 2 and q[2] == pytest.approx(0.0, abs=1e-5)
    # a linear field is reproduced exactly by barycentric interpolation
    assert r.layers["f"][row, col] == pytest.approx(q[0] + 2 * q[1], abs=1e-4)
    f = r.layers["f"]
    assert np.isnan(f[~r.mask]).all()
    lab = r.layers["label"]
    assert lab.dtype == np.uint8 and set(np.unique(lab[r.mask])) == {0, 1}  # nearest corner
    rgb = r.layers["RGB"]
    assert rgb.shape == r.shape + (3,) and rgb.dtype == np.uint8
    assert abs(int(rgb[row, col, 0]) - q[0] * 25) <= 1.0
    assert r.incidence[r.mask] == pytest.approx(1.0, abs=1e-6)  # facing the viewer


@pytest.mark.parametrize("extent, pixel, n", [
    (20.0, 1.0, 20),
    (20.000000000000004, 1.0, 20),        # 1 ulp above (the box's side on an AVX2 machine)
    (19.999999999999996, 1.0, 20),        # 1 ulp below
    (20.0 * (1 + 1e-10), 1.0, 20),        # within EXTENT_RTOL = 1e-9
    (20.0 * (1 - 1e-10), 1.0, 20),
    (20.0 * (1 + 1e-7), 1.0, 21),         # beyond it: a real overhang needs one more pixel
    (20.0 * (1 - 1e-7), 1.0, 20),
    (20.5, 1.0, 21), (19.5, 1.0, 20),
    (1.1, 0.1, 11),                       # 1.1 / 0.1 = 11.000000000000002: ceil gave 12
    (2.3, 0.1, 23),                       # 22.999999999999996
    (10.0, 0.3, 34),
    (0.0, 1.0, 1), (1e-12, 1.0, 1),       # a flat view still has one pixel
])
def test_pixel_count_is_robust_to_rounding(extent, pixel, n):
    assert EXTENT_RTOL == 1e-9
    assert pixel_count(extent, pixel) == n


@pytest.mark.parametrize("delta", [0.0, 4.5e-16, -4.5e-16, 2e-10, -2e-10, 1e-7, -1e-7])
def test_raster_size_centres_and_sidecar_agree_for_whole_and_near_whole_extents(delta):
    """A 20 × 12 mm rectangle at 1 mm/pixel, scaled by 1 + delta: up to ~2 ulp and within the
    1e-9 tolerance it is exactly 20 × 12 pixels with pixel centres half a pixel inside its
    edges; 1e-7 above it needs one more column and row (left empty), 1e-7 below it does not."""
    rect = synthetic.height_field(lambda x, y: np.zeros_like(x), size=(20.0, 12.0),
                                  spacing=1.0, center=False)
    P = np.asarray(rect.points).copy()
    P[:, :2] *= 1 + delta
    rect.points = P
    r = project(rect, pixel=1.0, sides=[], directions=[DOWN], up=NORTH, margin_px=0)[0]
    W = 21 if delta > EXTENT_RTOL else 20
    H = 13 if delta > EXTENT_RTOL else 12
    assert r.shape == (H, W) and r.extent_mm == (W * 1.0, H * 1.0)
    meta = r.sidecar()
    assert meta["shape_rows_cols"] == [H, W]
    assert (meta["u0_mm"], meta["v0_mm"]) == (r.u0, r.v0)
    # pixel centres by the sidecar's formula: x = center + u*image_right + v*image_up
    right, up, c = (np.array(meta[k]) for k in ("image_right", "image_up", "center"))

    def centre(row, col):
        return c + (meta["u0_mm"] + (col + 0.5)) * right + (meta["v0_mm"] - (row + 0.5)) * up

    xmax, ymax = 20.0 * (1 + delta), 12.0 * (1 + delta)
    # the first column / top row start at the object's edge (x = 0, y = ymax), to round-off of
    # the frame centre (|c| <= 20 mm: a few ulp, 1e-12 is plenty)
    np.testing.assert_allclose(centre(0, 0)[:2], [0.5, ymax - 0.5], atol=1e-12)
    if abs(delta) <= EXTENT_RTOL:
        # the last column and bottom row end at the opposite edges (within 1e-9 of the extent)
        np.testing.assert_allclose(centre(H - 1, W - 1)[:2], [xmax - 0.5, 0.5], atol=20e-9)
        assert r.mask.all()
    elif W == 20:  # 2 µm short of 20 pixels: still 20, every centre on the object
        np.testing.assert_allclose(centre(H - 1, W - 1)[:2], [19.5, ymax - 11.5], atol=1e-12)
        assert r.mask.all()
    else:
        assert r.mask[:-1, :-1].all() and not r.mask[-1].any() and not r.mask[:, -1].any()
    # the DEM's pixel centres are where the rays went: a hit is on the plane z = 0 there
    q = r.point_of(0, 0)
    np.testing.assert_allclose(q, centre(0, 0), atol=1e-5)  # float32 DEM (|dem| ~ 0)


def test_principal_sides_of_a_box():
    box = synthetic.box((40.0, 30.0, 20.0), spacing=2.0)
    V, F = np.asarray(box.points), np.asarray(box.regular_faces)
    c, E = principal_frame(V, F, up=(1, 0, 0), front=(0, 0, 1))
    assert np.allclose(np.abs(E), np.eye(3), atol=1e-9)
    assert E[0] @ [1, 0, 0] > 0 and E[2] @ [0, 0, 1] > 0 and np.linalg.det(E) > 0
    rs = project(box, pixel=1.0, sides="all", margin_px=0, up=(1, 0, 0), front=(0, 0, 1))
    shapes = {r.side: r.shape for r in rs}
    assert shapes == {"front": (40, 30), "back": (40, 30), "left": (40, 20),
                      "right": (40, 20), "top": (20, 30), "bottom": (20, 30)}
    for r in rs:
        assert r.mask.all()  # the box fills every view
        # each side is seen from outside: the DEM is the face's half-thickness toward the viewer
        half = {"front": 10, "back": 10, "left": 15, "right": 15, "top": 20, "bottom": 20}
        assert np.allclose(r.dem, half[r.side], atol=1e-4)
        a_u, a_v, d = r.axes
        assert np.allclose(np.cross(a_v, -d), a_u)


@pytest.mark.slow
def test_open_stela_matches_closed_front():
    """A scan without back, sides or base, with holes: the front view does not change."""
    closed = samples.stela("closed")
    opened = samples.stela("open")
    kw = dict(pixel=2.0, sides=[], directions=[DOWN], up=NORTH, layer="true_depth")
    rc = project(closed, **kw)[0]
    ro = project(opened, **kw)[0]
    from stelaevis._core.rays import RayScene

    front = RayScene(np.asarray(opened.points), np.asarray(opened.regular_faces))
    hc = np.asarray(opened.field_data["hole_centers"])
    hr = np.asarray(opened.field_data["hole_radius"])
    for r in (rc, ro):
        rows, cols = np.nonzero(r.mask)
        pts = np.array([r.point_of(i, j) for i, j in zip(rows[::37], cols[::37])])
        away = (np.linalg.norm(pts[:, None, :2] - hc[None, :, :2], axis=2) > hr + 3).all(1)
        # every hit away from the open scan's holes lies on the shared carved front face
        assert front.closest(pts[away])["distance"].max() < 1e-3
    assert rc.mask.sum() > ro.mask.sum()
    assert 0 < (~ro.mask[2:-2, 2:-2]).sum() < 0.02 * ro.mask.size  # the three holes
    td = ro.layers["true_depth"]
    assert np.nanmax(td) == pytest.approx(4.0, abs=0.05)


def test_save_tiff_png_json(tmp_path):
    import tifffile
    from PIL import Image

    s = 0.5
    r = project(_square(), pixel=s, sides=[], directions=[DOWN], up=NORTH, layer="f")[0]
    paths = r.save(tmp_path, "sq")
    names = sorted(p.split("/")[-1] for p in paths)
    assert names == ["sq_dir0.json", "sq_dir0.png", "sq_dir0_dem.tif", "sq_dir0_f.tif",
                     "sq_dir0_mask.tif"]
    with tifffile.TiffFile(tmp_path / "sq_dir0_dem.tif") as tf:
        page = tf.pages[0]
        xres = page.tags["XResolution"].value
        assert xres[0] / xres[1] == pytest.approx(10.0 / s)  # pixels per centimetre
        assert page.tags["ResolutionUnit"].value == 3  # CENTIMETER
        meta = json.loads(page.description)
        assert meta["pixel_size_mm"] == s
        dem = page.asarray()
    assert dem.dtype == np.float32
    assert np.array_equal(np.isnan(dem), ~r.mask)
    assert np.allclose(dem[r.mask], r.dem[r.mask])
    f = tifffile.imread(tmp_path / "sq_dir0_f.tif")
    assert np.allclose(f[r.mask], r.layers["f"][r.mask])
    side = json.load(open(tmp_path / "sq_dir0.json"))
    assert side["provenance"]["input_sha256"] and side["image_right"] == pytest.approx([1, 0, 0])
    im = Image.open(tmp_path / "sq_dir0.png")
    assert im.info["dpi"][0] == pytest.approx(25.4 / s, rel=1e-3)  # prints at 1:1
    assert im.size[0] == r.shape[1] and im.size[1] > r.shape[0]  # band for the scale bar
    one = r.save(tmp_path / "single.tif")
    assert [p.split("/")[-1] for p in one] == ["single.tif", "single.json"]


def test_errors_and_cancel():
    m = _square()
    with pytest.raises(InvalidParameterError, match="positive"):
        project(m, pixel=0)
    with pytest.raises(InvalidParameterError, match="unknown side"):
        project(m, sides=["front", "inside"])
    with pytest.raises(InvalidParameterError, match="available: .*f"):
        project(m, layer="vo")
    with pytest.raises(InvalidParameterError, match="larger pixel"):
        project(m, pixel=1e-4, sides=[], directions=[DOWN])
    with pytest.raises(Cancelled):
        project(m, pixel=0.5, progress=lambda f, msg: f < 0.5)
