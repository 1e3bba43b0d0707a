"""Virtual RTI: PTM / HSH fits, the .ptm / .rti / .lp / TIFF files, relight_to_folder.

The .ptm and .rti files are read back by the small parsers below, written from the format
descriptions (HP Labs "Polynomial Texture Map (.ptm) File Format" 1.2; the #HSH1.2 layout read
by RTIViewer and relight), not from stelaevis' writers.
"""

from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
import pytest

from stelaevis import samples, synthetic
from stelaevis._core.errors import Cancelled, MeshFileError
from stelaevis.relight import (
    fit_hsh,
    fit_ptm,
    hsh_basis,
    psnr,
    ptm_basis,
    relight_to_folder,
    render,
    write_lp,
    write_ptm,
    write_rti,
    write_stack,
)

VIEW = dict(direction=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0))


# ------------------------------------------------------------------ independent parsers
def _lines(data: bytes, pos: int, n: int):
    out = []
    for _ in range(n):
        end = data.index(b"\n", pos)
        out.append(data[pos:end].decode("ascii").strip())
        pos = end + 1
    return out, pos


def read_ptm(path):
    """PTM 1.2 reader: header lines, then bytes; coefficient = (raw - bias) * scale; rows bottom
    to top. Returns the coefficients (H, W, [3,] 6) top row first, and RGB for LRGB."""
    data = open(path, "rb").read()
    (version, fmt), pos = _lines(data, 0, 2)
    assert version == "PTM_1.2"
    size = []
    while len(size) < 2:                     # width and height, one or two lines
        (line,), pos = _lines(data, pos, 1)
        size += [int(t) for t in line.split()]
    W, H = size
    (sc, bi), pos = _lines(data, pos, 2)
    scale = np.array([float(t) for t in sc.split()])
    bias = np.array([int(t) for t in bi.split()])
    assert scale.size == 6 and bias.size == 6
    body = np.frombuffer(data, np.uint8, offset=pos)
    if fmt == "PTM_FORMAT_LRGB":
        assert body.size == W * H * 9
        raw = body[:W * H * 6].reshape(H, W, 6)[::-1]
        rgb = body[W * H * 6:].reshape(H, W, 3)[::-1]
        return {"format": fmt, "W": W, "H": H, "scale": scale, "bias": bias,
                "coef": (raw.astype(float) - bias) * scale, "rgb": rgb}
    assert fmt == "PTM_FORMAT_RGB" and body.size == W * H * 18
    blocks = body.reshape(3, H, W, 6)[:, ::-1]
    coef = (blocks.astype(float) - bias) * scale
    return {"format": fmt, "W": W, "H": H, "scale": scale, "bias": bias,
            "coef": np.moveaxis(coef, 0, 2)}


def read_rti(path):
    """#HSH1.2 reader: 4 header lines, float32 scale[T], bias[T], then per pixel (rows top to
    bottom) T bytes for R, G, B; coefficient = raw / 255 * scale + bias."""
    data = open(path, "rb").read()
    (magic, kind, dims, basis), pos = _lines(data, 0, 4)
    assert magic == "#HSH1.2" and int(kind) == 3
    W, H, bands = (int(t) for t in dims.split())
    T, basis_type, elem = (int(t) for t in basis.split())
    assert bands == 3 and elem == 1
    scale = np.array(struct.unpack(f"<{T}f", data[pos:pos + 4 * T]))
    bias = np.array(struct.unpack(f"<{T}f", data[pos + 4 * T:pos + 8 * T]))
    raw = np.frombuffer(data, np.uint8, offset=pos + 8 * T)
    assert raw.size == W * H * 3 * T
    raw = raw.reshape(H, W, 3, T)
    return {"W": W, "H": H, "T": T, "basis_type": basis_type, "scale": scale, "bias": bias,
            "coef": raw / 255.0 * scale + bias}


def read_lp(path):
    lines = open(path, encoding="ascii").read().splitlines()
    n = int(lines[0])
    rows = [ln.split() for ln in lines[1:]]
    assert len(rows) == n and all(len(r) == 4 for r in rows)
    return [r[0] for r in rows], np.array([[float(x) for x in r[1:]] for r in rows])


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def plane_stack():
    m = synthetic.height_field(lambda x, y: 0.06 * x + 0.03 * y, size=20.0, spacing=1.0)
    return render(m, pixel=0.5, azimuths=16, elevations=(10, 25), **VIEW)


@pytest.fixture(scope="module")
def stela():
    return samples.load("stela_open")


@pytest.fixture(scope="module")
def stela_stack(stela):
    return render(stela, pixel=3.0)


# ------------------------------------------------------------------ fits
def test_ptm_fit_of_a_lambertian_plane_is_exact(plane_stack):
    st = plane_stack
    # no clamping and no shadow: n·l > 0 for every light on this gentle tilt
    assert st.images[:, st.mask].min() > 0.05
    for fmt in ("LRGB", "RGB"):
        p = fit_ptm(st, fmt)
        assert p.fit_psnr > 120, fmt                      # exact up to float32 round-off
        for k in (0, 7, 31):
            assert np.abs(p.evaluate(st.lights[k]) - st.images[k])[st.mask].max() < 1e-5
    # on two elevation rings sin e is affine in lu² + lv²: the PTM coefficients are analytic
    n = np.array([-0.06, -0.03, 1.0]) / np.linalg.norm([-0.06, -0.03, 1.0])
    c = fit_ptm(st).coefficients[st.mask][:, 0, :].mean(axis=0)
    r1, r2 = np.cos(np.radians([10, 25])) ** 2
    beta = (np.sin(np.radians(25)) - np.sin(np.radians(10))) / (r2 - r1)
    alpha = np.sin(np.radians(10)) - beta * r1
    assert np.allclose(c, [n[2] * beta, n[2] * beta, 0, n[0], n[1], n[2] * alpha], atol=1e-5)


def test_hsh_fit_and_basis(plane_stack):
    B = hsh_basis(plane_stack.lights, 3)
    assert B.shape == (32, 9)
    assert np.allclose(B[:, 0], 1 / math.sqrt(2 * math.pi))
    # the 9-term basis on two rings is rank 8: the weighted minimum-norm fit still reproduces
    # Lambert's n_z·l_z, which is linear in cos θ
    h3 = fit_hsh(plane_stack, 3)
    assert h3.parameters["rank"] == 8 and h3.fit_psnr > 100
    held = render(_plane_mesh(), pixel=0.5, azimuth=33.0,
                  elevation=17.0, **VIEW)
    assert psnr(h3.relight(33.0, 17.0), held.image, held.mask) > 45
    h2 = fit_hsh(plane_stack, 2)
    assert h2.terms == 4 and h2.fit_psnr > 35
    with pytest.raises(Exception, match="order"):
        fit_hsh(plane_stack, 4)


def _plane_mesh():
    return synthetic.height_field(lambda x, y: 0.06 * x + 0.03 * y, size=20.0, spacing=1.0)


# ------------------------------------------------------------------ files
def test_ptm_files_read_back_within_the_quantisation_step(plane_stack, stela_stack, tmp_path):
    for st in (plane_stack, stela_stack):
        for fmt in ("LRGB", "RGB"):
            model = fit_ptm(st, fmt)
            path = write_ptm(model, tmp_path / f"m_{fmt}.ptm", overwrite=True)  # 2 stacks
            got = read_ptm(path)
            H, W = st.shape
            assert (got["W"], got["H"]) == (W, H) and got["format"] == f"PTM_FORMAT_{fmt}"
            assert ((got["bias"] >= 0) & (got["bias"] <= 255)).all()
            want = model.coefficients.astype(float) * 255.0            # polynomial 0–255 units
            if fmt == "LRGB":
                err = np.abs(got["coef"] - want[:, :, 0, :])
                assert np.array_equal(got["rgb"], np.clip(np.rint(model.chroma * 255), 0, 255))
            else:
                err = np.abs(got["coef"] - want)
            assert (err <= got["scale"] / 2 + 1e-6).all()
            # the file's model relights like the fitted one, within the coefficients' steps
            L = st.lights[5]
            b = ptm_basis(L[None])[0]
            c = got["coef"] if fmt == "LRGB" else got["coef"][:, :, 0, :]
            img = c @ b / 255.0
            if fmt == "LRGB":
                img = img * got["rgb"][..., 0] / 255.0
            bound = (got["scale"] / 2) @ np.abs(b) / 255.0 + 1e-6
            assert np.abs(img - model.evaluate(L))[st.mask].max() <= bound


def test_rti_file_reads_back_within_the_quantisation_step(stela_stack, tmp_path):
    for order in (2, 3):
        model = fit_hsh(stela_stack, order)
        got = read_rti(write_rti(model, tmp_path / f"h{order}.rti"))
        H, W = stela_stack.shape
        assert (got["W"], got["H"], got["T"]) == (W, H, order * order)
        want = np.repeat(model.coefficients, 3, axis=2).astype(float)   # grey: 3 equal bands
        err = np.abs(got["coef"] - want)
        assert (err <= got["scale"] / 510 + 1e-6).all()
        # row order: the stela is not symmetric top to bottom, so a flipped file fails above
        assert not np.allclose(want, want[::-1], atol=1e-3)


def test_lp_and_tiff_stack(stela_stack, tmp_path):
    import tifffile

    st = stela_stack
    names = st.image_names("stela")
    write_lp(tmp_path / "s.lp", names, st.lights)
    got_names, L = read_lp(tmp_path / "s.lp")
    assert got_names == names and len(got_names) == len(st) == 32
    assert np.allclose(L, st.lights, atol=1e-8) and np.allclose(np.linalg.norm(L, axis=1), 1)
    write_stack(st, tmp_path / "s.tif", names=names)
    with tifffile.TiffFile(tmp_path / "s.tif") as tf:
        assert len(tf.pages) == len(st)                               # one page per .lp line
        for k, page in enumerate(tf.pages):
            x = page.tags["XResolution"].value
            y = page.tags["YResolution"].value
            assert page.tags["ResolutionUnit"].value == 3                 # centimetre
            assert x[0] / x[1] / 10 == pytest.approx(1 / st.pixel)        # px per mm = 1/pixel
            assert y[0] / y[1] / 10 == pytest.approx(1 / st.pixel)
            meta = json.loads(page.description)
            assert meta["image"] == names[k] and np.allclose(meta["light_xyz"], L[k])
            img = page.asarray()
            assert img.dtype == np.uint16 and img.shape == st.shape
            assert np.abs(img / 65535.0 - st.images[k]).max() <= 0.5 / 65535 + 1e-7
        assert json.loads(tf.pages[0].description)["sidecar"]["pixel_size_mm"] == st.pixel


# ------------------------------------------------------------------ held-out lights
HELD_OUT = [(11.25 + 45.0 * k, e) for k in range(8) for e in (12.0, 18.0, 22.0)]
PSNR_MIN = {"PTM": 26.0, "HSH": 28.0}       # dB, mean over the 24 held-out lights (see docs)


def test_relit_held_out_lights_match_the_ray_traced_render(stela, stela_stack, tmp_path):
    held = render(stela, pixel=3.0, lights=HELD_OUT)
    for model in (fit_ptm(stela_stack), fit_hsh(stela_stack, 3)):
        ps = [psnr(model.relight(a, e), held.images[k], held.mask)
              for k, (a, e) in enumerate(HELD_OUT)]
        assert np.mean(ps) > PSNR_MIN[model.kind], (model.kind, ps)
        assert min(ps) > PSNR_MIN[model.kind] - 3
    # the same from the .rti file's (quantised) coefficients, by the independent reader
    got = read_rti(write_rti(fit_hsh(stela_stack, 3), tmp_path / "h.rti"))
    B = hsh_basis(np.array([held.lights[k] for k in range(len(HELD_OUT))]), 3)
    ps = [psnr(got["coef"][:, :, 0, :] @ B[k], held.images[k], held.mask)
          for k in range(len(HELD_OUT))]
    assert np.mean(ps) > PSNR_MIN["HSH"]


# ------------------------------------------------------------------ the folder
def test_relight_to_folder_writes_exactly_the_files(stela, tmp_path):
    out = tmp_path / "out"
    res = relight_to_folder(stela, out, pixel=6.0, azimuths=8, elevations=(10, 25))
    files = sorted(os.listdir(out))
    stem = "stela_open_front"
    expected = sorted([f"{stem}.tif", f"{stem}.lp", f"{stem}.ptm", f"{stem}.rti",
                       f"{stem}.json"] + [os.path.basename(p) for p in res.images])
    assert files == expected and len(res.images) == 16
    names, L = read_lp(out / f"{stem}.lp")
    assert names == [os.path.basename(p) for p in res.images]        # the .lp names the PNGs
    from PIL import Image

    im = Image.open(out / names[3])
    # PNG stores whole pixels per metre: 1000 / 6 rounds to 167
    assert im.size == res.stack.shape[::-1]
    assert im.info["dpi"][0] == pytest.approx(25.4 / 6.0, rel=5e-3)
    side = json.load(open(out / f"{stem}.json"))
    assert side["pixel_size_mm"] == 6.0 and len(side["lights"]) == 16
    assert side["provenance"]["input_sha256"] and side["files"]["ptm"] == f"{stem}.ptm"
    assert read_ptm(out / f"{stem}.ptm")["format"] == "PTM_FORMAT_LRGB"
    assert read_rti(out / f"{stem}.rti")["T"] == 9
    before = {f: os.path.getmtime(out / f) for f in files}
    with pytest.raises(MeshFileError, match="overwrite"):
        relight_to_folder(stela, out, pixel=6.0, azimuths=8, elevations=(10, 25))
    assert {f: os.path.getmtime(out / f) for f in files} == before   # untouched

    # a cancel (also during the writes) leaves the folder exactly as it was
    def late_cancel(f, msg):
        return f < 0.95

    with pytest.raises(Cancelled):
        relight_to_folder(stela, out, pixel=6.0, azimuths=8, elevations=(10, 25),
                          overwrite=True, progress=late_cancel)
    assert sorted(os.listdir(out)) == files
    assert {f: os.path.getmtime(out / f) for f in files} == before
    res2 = relight_to_folder(stela, out, pixel=6.0, azimuths=8, elevations=(10, 25),
                             overwrite=True, stem="again", ptm_format="RGB", hsh_order=2)
    assert read_ptm(res2.ptm)["format"] == "PTM_FORMAT_RGB" and read_rti(res2.rti)["T"] == 4
    assert not [f for f in os.listdir(out) if f.startswith(".")]     # no temporary files left
