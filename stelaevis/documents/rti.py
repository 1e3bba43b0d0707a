"""The relighting files: TIFF stack, PNG images, ``.lp``, ``.ptm``, ``.rti`` and the JSON sidecar.

Writers only: they read the :class:`~stelaevis.relight.Stack` and
:class:`~stelaevis.relight.ReflectanceModel` they are given by their attributes (this module
imports no science, see docs/architecture.md). Every file is written to a temporary name in
its folder and renamed over the target (:mod:`stelaevis._core.fileutil`).

Every file is written to a temporary name in its folder and renamed over the target
(:mod:`stelaevis._core.fileutil`); :func:`relight_to_folder` renames the whole set only once every
file is complete, and refuses to replace existing files unless ``overwrite=True``.

Formats (what each writer emits; ``docs/relighting.md`` says where each detail was checked)
------------------------------------------------------------------------------------------
``.lp`` (light positions, RTIBuilder / relight): first line the number of images; then one line
per image: file name (no spaces), then the unit light vector ``x y z`` (x image right, y image up,
z toward the camera).

``.ptm`` (HP Labs PTM 1.2, Malzbender & Gelb 2001): ASCII lines ``PTM_1.2``, the format
(``PTM_FORMAT_LRGB`` or ``PTM_FORMAT_RGB``), the width, the height (each on its own line), six
scales (floats), six biases (integers); then bytes ``raw`` with coefficient
``a = (raw − bias)·scale`` in units where the polynomial gives 0–255; rows bottom to top.
LRGB: 6 bytes per pixel for all pixels, then 3 bytes R, G, B per pixel for all pixels (colour =
RGB · L / 255). RGB: three blocks (R, G, B), each 6 bytes per pixel.

``.rti`` (CHI / ISTI-CNR "universal" RTI, HSH): ASCII lines ``#HSH1.2``, ``3`` (type HSH),
``width height 3`` (bands), ``terms 2 1`` (basis terms, basis type, bytes per element); then
``terms`` little-endian float32 scales and ``terms`` float32 biases; then bytes, rows top to
bottom, per pixel all red terms, all green terms, all blue terms; coefficient = raw / 255 · scale
+ bias, in units where the sum gives intensities 0–1.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core import provenance
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.fileutil import atomic_write, atomic_write_text, refuse_existing

if TYPE_CHECKING:
    from stelaevis.relight.models import ReflectanceModel
    from stelaevis.relight.render import Stack

__all__ = ["quantize_ptm", "quantize_hsh", "write_ptm", "write_rti", "write_lp", "write_stack",
           "write_images", "stack_sidecar"]


# =========================================================================== quantisation
def quantize_ptm(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PTM bytes of coefficients ``values`` (..., 6) (in polynomial units 0–255).

    Per term j over all pixels: the range [lo, hi] is widened to contain 0, ``scale = (hi − lo)
    / 254``, integer ``bias = ⌈−lo / scale⌉`` (in 0–255), ``raw = round(a / scale + bias)``.
    Decoding ``(raw − bias)·scale`` is within ``scale / 2`` of ``a``; 0 decodes exactly.

    Parameters
    ----------
    values : (..., 6) float array
        PTM coefficients, in polynomial units 0–255.

    Returns
    -------
    raw : uint8 array
        Like ``values``.
    scale : (6,) float64 array
        Per-term scales.
    bias : (6,) int64 array
        Per-term biases.
    """
    a = np.asarray(values, dtype=np.float64)
    flat = a.reshape(-1, a.shape[-1])
    lo = np.minimum(flat.min(axis=0), 0.0)
    hi = np.maximum(flat.max(axis=0), 0.0)
    scale = np.where(hi > lo, (hi - lo) / 254.0, 1.0)
    # a 9-digit decimal (round-trips through the ASCII header exactly), rounded up so that the
    # 254 steps still cover [lo, hi]
    scale = np.array([float(f"{s * (1 + 1e-8):.9g}") for s in scale])
    bias = np.ceil(-lo / scale - 1e-9).astype(np.int64)
    bias = np.clip(bias, 0, 255)
    raw = np.clip(np.rint(a / scale + bias), 0, 255).astype(np.uint8)
    return raw, scale, bias


def quantize_hsh(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """HSH bytes of coefficients ``values`` (..., T) (intensity units).

    Per term k: ``bias = min``, ``scale = max − min`` (float32), ``raw = round((c − bias) / scale ·
    255)``; decoding ``raw / 255 · scale + bias`` is within ``scale / 510`` of ``c``.

    Parameters
    ----------
    values : (..., T) float array
        HSH coefficients, intensity units.

    Returns
    -------
    raw : uint8 array
        Like ``values``.
    scale, bias : (T,) float32 arrays
        Per-term scales and biases.
    """
    c = np.asarray(values, dtype=np.float64)
    flat = c.reshape(-1, c.shape[-1])
    bias = flat.min(axis=0).astype(np.float32)
    hi = flat.max(axis=0)
    scale = (hi - bias).astype(np.float32)
    scale = np.where(scale > 0, scale, np.float32(1.0)).astype(np.float32)
    raw = np.clip(np.rint((c - bias.astype(np.float64)) / scale.astype(np.float64) * 255.0),
                  0, 255).astype(np.uint8)
    return raw, scale, bias


# =========================================================================== writers
def _ptm_bytes(model: ReflectanceModel) -> bytes:
    if model.kind != "PTM":
        raise InvalidParameterError(f"write_ptm needs a PTM model, got {model.kind}")
    H, W = model.shape
    coef = model.coefficients.astype(np.float64) * 255.0       # polynomial units 0–255
    if model.format == "LRGB":
        raw, scale, bias = quantize_ptm(coef[:, :, 0, :])
        rgb = np.clip(np.rint(model.chroma * 255.0), 0, 255).astype(np.uint8)
        body = np.flipud(raw).tobytes() + np.flipud(rgb).tobytes()
        fmt = "PTM_FORMAT_LRGB"
    else:
        c3 = coef if coef.shape[2] == 3 else np.repeat(coef, 3, axis=2)
        raw, scale, bias = quantize_ptm(c3)
        body = b"".join(np.flipud(raw[:, :, ch, :]).tobytes() for ch in range(3))
        fmt = "PTM_FORMAT_RGB"
    head = (f"PTM_1.2\n{fmt}\n{W}\n{H}\n" + " ".join(f"{s:.9g}" for s in scale) + "\n"
            + " ".join(str(int(b)) for b in bias) + "\n")
    return head.encode("ascii") + body


def _rti_bytes(model: ReflectanceModel) -> bytes:
    if model.kind != "HSH":
        raise InvalidParameterError(f"write_rti needs an HSH model, got {model.kind}")
    H, W = model.shape
    T = model.terms
    c = model.coefficients
    c3 = c if c.shape[2] == 3 else np.repeat(c, 3, axis=2)      # (H, W, 3, T)
    raw, scale, bias = quantize_hsh(c3)
    head = f"#HSH1.2\n3\n{W} {H} 3\n{T} 2 1\n".encode("ascii")
    return (head + scale.astype("<f4").tobytes() + bias.astype("<f4").tobytes()
            + np.ascontiguousarray(raw).tobytes())


def _write_bytes(path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)


def write_ptm(model: ReflectanceModel, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write a PTM model as a ``.ptm`` file (PTM 1.2, LRGB or RGB, uncompressed), atomically.

    Parameters
    ----------
    model : ReflectanceModel
        A PTM (:func:`stelaevis.relight.fit_ptm`).
    path : str or os.PathLike
        The file to write.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Not a PTM model.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    data = _ptm_bytes(model)
    return atomic_write(path, lambda p: _write_bytes(p, data))


def write_rti(model: ReflectanceModel, path: str | os.PathLike, *, overwrite: bool = False) -> str:
    """Write an HSH model as an ``.rti`` file (``#HSH1.2``, 3 bands, 1 byte a term), atomically.

    Parameters
    ----------
    model : ReflectanceModel
        An HSH model (:func:`stelaevis.relight.fit_hsh`).
    path : str or os.PathLike
        The file to write.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Not an HSH model.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    data = _rti_bytes(model)
    return atomic_write(path, lambda p: _write_bytes(p, data))


def _lp_text(names, lights) -> str:
    L = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    if len(names) != len(L):
        raise InvalidParameterError(f"{len(names)} image names for {len(L)} lights")
    lines = [str(len(L))]
    for name, (x, y, z) in zip(names, L):
        if any(ch.isspace() for ch in name) or not name:
            raise InvalidParameterError(f"an .lp image name must be non-empty without spaces: "
                                        f"{name!r}")
        lines.append(f"{name} {x:.9f} {y:.9f} {z:.9f}")
    return "\n".join(lines) + "\n"


def write_lp(path: str | os.PathLike, names: Sequence[str], lights: ArrayLike, *,
             overwrite: bool = False) -> str:
    """Write a light-position file: the count, then ``name x y z`` per image, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    names : sequence of str
        Image file names, without spaces.
    lights : (L, 3) array_like
        Unit light vectors, one per image.
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Names and lights of different counts, or a name with a space.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    return atomic_write_text(path, _lp_text(list(names), lights))


def _to_dtype(images: np.ndarray, dtype: str) -> np.ndarray:
    if dtype == "float32":
        return images.astype(np.float32)
    if dtype == "uint16":
        return np.clip(np.rint(images * 65535.0), 0, 65535).astype(np.uint16)
    if dtype == "uint8":
        return np.clip(np.rint(images * 255.0), 0, 255).astype(np.uint8)
    raise InvalidParameterError(f"dtype must be 'uint8', 'uint16' or 'float32', got {dtype!r}")


def _tiff_writer(stack: Stack, dtype: str, sidecar: dict, names):
    import tifffile

    data = _to_dtype(stack.images, dtype)
    res = 10.0 / stack.pixel                                        # pixels per centimetre
    photometric = "rgb" if stack.is_colour else "minisblack"
    lights = stack.lights

    def write(p):
        with tifffile.TiffWriter(p) as tif:
            for k in range(len(stack)):
                desc = {"page": k, "image": names[k], "azimuth_deg": float(stack.azimuth[k]),
                        "elevation_deg": float(stack.elevation[k]),
                        "light_xyz": lights[k].tolist(), "pixel_size_mm": stack.pixel,
                        "unit": "mm", "intensity": f"linear, {dtype}"}
                if k == 0:
                    desc["sidecar"] = sidecar
                tif.write(data[k], photometric=photometric, resolution=(res, res),
                          resolutionunit="CENTIMETER", description=json.dumps(desc),
                          metadata=None, software="stelaevis")
    return write


def write_stack(stack: Stack, path: str | os.PathLike, *, dtype: str = "uint16",
                names: list[str] | None = None, overwrite: bool = False) -> str:
    """Write the stack as a multi-page TIFF (one page per light), atomically.

    Pages are linear intensities (``dtype`` uint16 = intensity × 65535, uint8, or float32),
    with X/YResolution = 10 / pixel pixels per centimetre (ResolutionUnit CENTIMETER) on every
    page; each page's ImageDescription is JSON with its light (the first also carries the
    sidecar).

    Parameters
    ----------
    stack : Stack
        The images (:func:`stelaevis.relight.render`).
    path : str or os.PathLike
        The file to write.
    dtype : {"uint16", "uint8", "float32"}
        Pixel type of the pages.
    names : list of str, optional
        Image names recorded per page (default ``image_<k>``).
    overwrite : bool
        Replace an existing file (default: refuse with :class:`~stelaevis.MeshFileError`).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    InvalidParameterError
        Another dtype.
    MeshFileError
        The file exists and ``overwrite`` is False.
    """
    refuse_existing(path, overwrite)
    names = names or stack.image_names("image")
    return atomic_write(path, _tiff_writer(stack, dtype, stack_sidecar(stack), names))


def _png_writer(img8: np.ndarray, pixel: float):
    from PIL import Image

    dpi = 25.4 / pixel

    def write(p):
        Image.fromarray(img8).save(p, format="PNG", dpi=(dpi, dpi), compress_level=3)
    return write


def write_images(stack: Stack, folder: str | os.PathLike, stem: str = "relight", *,
                 overwrite: bool = False) -> list[str]:
    """Write each image of a stack as an 8-bit PNG at true scale.

    Linear, exact raster size, DPI = 25.4 / pixel so it prints at 1:1, no scale bar: these are
    the images an RTI builder reads.

    Parameters
    ----------
    stack : Stack
        The images (:func:`stelaevis.relight.render`).
    folder : str or os.PathLike
        Where to write them.
    stem : str
        File-name stem.
    overwrite : bool
        Replace existing files; otherwise nothing is written if one of them exists.

    Returns
    -------
    list of str
        The paths written.

    Raises
    ------
    MeshFileError
        One of the files exists and ``overwrite`` is False.
    """
    names = stack.image_names(stem)
    for name in names:
        refuse_existing(os.path.join(os.fspath(folder), name), overwrite)
    out = []
    for k, name in enumerate(names):
        img8 = _to_dtype(stack.images[k], "uint8")
        out.append(atomic_write(os.path.join(os.fspath(folder), name),
                                _png_writer(img8, stack.pixel)))
    return out


def stack_sidecar(stack: Stack, *, names: list[str] | None = None,
                  models: Sequence[ReflectanceModel] = (), files: dict | None = None) -> dict:
    """The JSON provenance of a stack (and of the models fitted to it).

    Parameters
    ----------
    stack : Stack
        The images.
    names : list of str, optional
        Image names (default ``image_<k>``).
    models : sequence of ReflectanceModel
        Models fitted to the stack.
    files : dict, optional
        The files written, recorded as they are.

    Returns
    -------
    dict
        The sidecar: frame, pixel size, lights, shading, models, provenance.
    """
    s = stack.surface
    a_u, a_v, d = s.axes
    names = names or stack.image_names("image")
    meta = {
        "software": "stelaevis", "unit": "mm", "operation": "relight",
        "side": s.side, "pixel_size_mm": s.pixel, "resolution_px_per_cm": 10.0 / s.pixel,
        "shape_rows_cols": list(s.shape), "n_images": len(stack),
        "image_right": a_u.tolist(), "image_up": a_v.tolist(), "view_direction": d.tolist(),
        "center": s.center.tolist(), "u0_mm": s.u0, "v0_mm": s.v0,
        "pixel_centre": "u = u0 + (col + 0.5)*pixel, v = v0 - (row + 0.5)*pixel; "
                        "x = center + u*image_right + v*image_up - dem*view_direction",
        "light_frame": "x image right, y image up, z toward the viewer; azimuth clockwise "
                       "from image up, elevation above the image plane",
        "lights": [{"image": n, "azimuth_deg": float(a), "elevation_deg": float(e),
                    "xyz": L.tolist(), "world_xyz": s.world_light(L).tolist()}
                   for n, a, e, L in zip(names, stack.azimuth, stack.elevation, stack.lights)],
        "shading": "Lambert, I = albedo * (ambient + (1 - ambient) * max(0, n.l) * visible); "
                   "cast shadows by Embree occlusion rays from each visible point",
        "shadows": stack.shadows, "ambient": stack.ambient,
        "colour": stack.is_colour, "object_pixels": int(s.mask.sum()),
        "parameters": stack.parameters,
        "models": [{"kind": m.kind, "format": m.format, "order": m.order, "terms": m.terms,
                    "fit_psnr_db": None if not math.isfinite(m.fit_psnr) else m.fit_psnr,
                    "rank": m.parameters.get("rank")} for m in models],
        "provenance": s.provenance,
    }
    if files:
        meta["files"] = files
    return json.loads(json.dumps(meta, default=provenance._json_default))
