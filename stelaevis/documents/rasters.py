"""Files of an orthographic raster (:class:`stelaevis.measure.Raster`): TIFF, PNG, JSON.

ALGORITHMS.md §C5. Every write is atomic (temporary file + ``os.replace``):

* ``<stem>_<side>_dem.tif`` float32 mm (NaN off the object), ``<stem>_<side>_mask.tif`` uint8,
  ``<stem>_<side>_<layer>.tif``; TIFF resolution tags in **pixels per centimetre**
  (``ResolutionUnit = CENTIMETER``, X/YResolution = 10 / pixel_mm), the JSON sidecar also in the
  ``ImageDescription`` tag;
* ``<stem>_<side>.png`` figure with a scale bar (DPI tag = 25.4 / pixel_mm, so it prints at 1:1):
  the first layer in grey between its 1st and 9th deciles (:func:`~stelaevis.documents.colour.
  grey_image`), or its colours for RGB, else a hillshade of the DEM;
* ``<stem>_<side>.json`` sidecar (:meth:`Raster.sidecar`): pixel size, axes, origin, input hash,
  parameters, provenance.

The functions read the raster's attributes only (``dem``, ``mask``, ``layers``, ``pixel``,
``side``, ``sidecar()``), so this module does not import the measure package.
"""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core.fileutil import atomic_write, refuse_existing
from stelaevis.documents._common import length_label, nice_length, write_text
from stelaevis.documents.colour import grey_image, hillshade

if TYPE_CHECKING:
    from stelaevis.measure.projection import Raster

__all__ = ["figure_image", "save_raster", "write_png", "write_tiff"]


def figure_image(raster: Raster, layer: str | None = None) -> np.ndarray:
    """The 8-bit RGB figure of a raster: a layer, else a DEM hillshade.

    A layer is shown grey by deciles (or in its own colours); pixels off the object are white.

    Parameters
    ----------
    raster : Raster
        The view (:func:`stelaevis.project`).
    layer : str, optional
        The layer shown (default: the raster's first layer; none: the hillshade).

    Returns
    -------
    (H, W, 3) uint8 array
        The figure.
    """
    if layer is None:
        layer = next(iter(raster.layers), None)
    if layer is not None:
        arr = raster.layers[layer]
        if arr.ndim == 3 and arr.dtype == np.uint8:
            img = arr[..., :3].copy()
        else:
            a = arr if arr.ndim == 2 else np.linalg.norm(arr.astype(float), axis=2)
            g = grey_image(a.astype(np.float64), raster.mask)
            img = np.repeat(g[..., None], 3, axis=2)
    else:
        g = hillshade(raster.dem, raster.pixel, raster.mask)
        img = np.repeat(g[..., None], 3, axis=2)
    img[~raster.mask] = 255
    return img


def write_png(raster: Raster, path: str, layer: str | None = None,
              scale_bar: bool = True) -> str:
    """Write the figure of a raster as a true-scale PNG with a scale bar.

    The figure (:func:`figure_image`) as PNG with a DPI tag of 25.4 / pixel (prints at 1:1)
    and, below it, a labelled scale bar of about a quarter of the width. Returns the path.
    """
    from PIL import Image, ImageDraw, ImageFont

    img = figure_image(raster, layer)
    H, W = img.shape[:2]
    if scale_bar:
        band = max(16, H // 20)
        canvas = np.full((H + band, W, 3), 255, np.uint8)
        canvas[:H] = img
        im = Image.fromarray(canvas)
        draw = ImageDraw.Draw(im)
        L = nice_length(0.25 * W * raster.pixel)
        npx = max(int(round(L / raster.pixel)), 1)
        x0 = max(W // 40, 2)
        y0 = H + band // 3
        bh = max(band // 5, 2)
        draw.rectangle([x0, y0, x0 + npx - 1, y0 + bh - 1], fill=(0, 0, 0))
        try:
            font = ImageFont.load_default(size=max(band // 2, 8))
        except TypeError:  # Pillow < 10.1
            font = ImageFont.load_default()
        draw.text((x0 + npx + 4, H + 1), length_label(L), fill=(0, 0, 0), font=font)
    else:
        im = Image.fromarray(img)
    dpi = 25.4 / raster.pixel
    return atomic_write(path, lambda p: im.save(p, format="PNG", dpi=(dpi, dpi)))


def write_tiff(path: str, data: np.ndarray, pixel: float, description: str) -> str:
    """One image as TIFF.

    Resolution 10 / pixel pixels per centimetre, ``description`` in the ImageDescription tag, RGB
    when ``data`` has 3 or 4 channels. Returns the path.
    """
    import tifffile

    res = 10.0 / pixel  # pixels per centimetre
    if np.issubdtype(np.asarray(data).dtype, np.floating):
        data = np.where(np.isfinite(data), data, np.nan).astype(data.dtype, copy=False)
    photometric = "rgb" if data.ndim == 3 and data.shape[2] in (3, 4) else "minisblack"

    def write(p):
        tifffile.imwrite(p, data, photometric=photometric, resolution=(res, res),
                         resolutionunit="CENTIMETER", description=description, metadata=None,
                         software="stelaevis")

    return atomic_write(path, write)


def _write_json(path: str, meta: dict) -> str:
    return atomic_write(path, lambda p: write_text(p, json.dumps(meta, indent=2)))


def _dem_tiff(raster, path, desc, layer, scale_bar):
    return write_tiff(path, raster.dem, raster.pixel, desc)


def _figure_png(raster, path, desc, layer, scale_bar):
    return write_png(raster, path, layer, scale_bar)


#: a single file name: what is written besides the sidecar, by extension
SINGLE_FILE = {".tif": _dem_tiff, ".tiff": _dem_tiff, ".png": _figure_png, ".json": None}


def save_raster(raster: Raster, target: str | os.PathLike, stem: str | None = None, *,
                layer: str | None = None, scale_bar: bool = True,
                overwrite: bool = False) -> list[str]:
    """Write a raster's files: DEM, mask and layer TIFFs, PNG figure, JSON sidecar.

    Parameters
    ----------
    raster : Raster
        The view (:func:`stelaevis.project`).
    target : str or os.PathLike
        A folder (then ``<stem>_<side>_*.tif``, ``.png`` and ``.json`` are written into it), or
        one file name ending in ``.tif``/``.tiff`` (the DEM), ``.png`` (the figure) or
        ``.json`` (the sidecar); a sidecar is always written next to a TIFF or PNG.
    stem : str, optional
        File-name stem in a folder (default ``"projection"``).
    layer : str, optional
        The layer of the PNG figure.
    scale_bar : bool
        Draw a scale bar under the PNG figure.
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
    target = os.fspath(target)
    ext = os.path.splitext(target)[1].lower()
    meta = raster.sidecar()
    desc = json.dumps(meta)
    if ext in SINGLE_FILE:
        base = os.path.splitext(target)[0]
        sidecar = target if ext == ".json" else base + ".json"
        for path in {target, sidecar}:
            refuse_existing(path, overwrite)
        written: list[str] = []
        if SINGLE_FILE[ext] is not None:
            written.append(SINGLE_FILE[ext](raster, target, desc, layer, scale_bar))
        written.append(_write_json(sidecar, meta))
        return written
    stem = stem or "projection"
    base = os.path.join(target, f"{stem}_{raster.side}")
    tiffs = [(base + "_dem.tif", raster.dem),
             (base + "_mask.tif", raster.mask.astype(np.uint8) * 255)]
    for name, arr in raster.layers.items():
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)
        tiffs.append((f"{base}_{safe}.tif", arr))
    for path in [p for p, _ in tiffs] + [base + ".png", base + ".json"]:
        refuse_existing(path, overwrite)
    written = [write_tiff(path, arr, raster.pixel, desc) for path, arr in tiffs]
    written.append(write_png(raster, base + ".png", layer, scale_bar))
    written.append(_write_json(base + ".json", meta))
    return written
