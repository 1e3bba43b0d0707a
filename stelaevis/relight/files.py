"""Write a raking-light stack and its RTI files into a folder, atomically.

:func:`relight_to_folder` renders, fits and writes (the writers and the formats are in
:mod:`stelaevis.documents.rti`); it renames the whole set only once every file is complete,
and refuses to replace existing files unless ``overwrite=True``.
"""


from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import provenance
from stelaevis._core.errors import InvalidParameterError, MeshFileError, StelaevisError
from stelaevis._core.fileutil import atomic_output
from stelaevis.documents.rti import (  # the writers' byte and file makers, shared with write_*  # noqa: F401 - re-exported for old imports
    _lp_text,
    _png_writer,
    _ptm_bytes,
    _rti_bytes,
    _tiff_writer,
    _to_dtype,
    _write_bytes,
    quantize_hsh,
    quantize_ptm,
    stack_sidecar,
    write_images,
    write_lp,
    write_ptm,
    write_rti,
    write_stack,
)
from stelaevis.relight.models import ReflectanceModel
from stelaevis.relight.render import Stack

if TYPE_CHECKING:
    import pyvista as pv

__all__ = ["relight_to_folder", "RelightFiles"]


# =========================================================================== folder
@dataclass
class RelightFiles:
    """What :func:`relight_to_folder` wrote: the files by role, the stack and the models.

    Attributes
    ----------
    folder : str
        The output folder.
    stack_tiff : str
        The multi-page TIFF.
    images : list of str
        The PNGs, one per light.
    lp, ptm, rti, sidecar : str
        The light-position file, the PTM, the HSH ``.rti`` and the JSON sidecar.
    stack : Stack
        The renders.
    ptm_model, hsh_model : ReflectanceModel
        The fitted models.
    """

    folder: str
    stack_tiff: str
    images: list
    lp: str
    ptm: str
    rti: str
    sidecar: str
    stack: Stack = field(repr=False, default=None)
    ptm_model: ReflectanceModel = field(repr=False, default=None)
    hsh_model: ReflectanceModel = field(repr=False, default=None)

    @property
    def paths(self) -> list[str]:
        """Every file written, in order."""
        return [self.stack_tiff, *self.images, self.lp, self.ptm, self.rti, self.sidecar]


def _default_stem(mesh, side: str) -> str:
    src = provenance.source(mesh) or {}
    base = os.path.splitext(os.path.basename(src.get("path") or ""))[0] or "relight"
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in base)
    return f"{safe}_{side}"


def relight_to_folder(mesh: pv.PolyData, folder: str | os.PathLike, *, pixel: float = 0.2,
                      stem: str | None = None, side: str = "front",
                      azimuths: int | Sequence[float] = 16,
                      elevations: float | Sequence[float] = (10.0, 25.0),
                      shadows: bool = True, ptm_format: str = "LRGB", hsh_order: int = 3,
                      tiff_dtype: str = "uint16", overwrite: bool = False,
                      progress_bar: bool = False,
                      progress: Callable[[float, str], bool | None] | None = None,
                      **render_options: object) -> RelightFiles:
    """Render a raking-light stack and write it with its RTI files into ``folder``.

    Writes ``<stem>.tif`` (multi-page stack), ``<stem>_<k>_az…_el….png`` (one per light),
    ``<stem>.lp`` (naming those PNGs), ``<stem>.ptm``, ``<stem>.rti`` (HSH) and ``<stem>.json``
    (provenance, lights, fit quality). Nothing is written until everything is computed; each file
    goes to a temporary name first and the set is renamed at the end, so an error or a cancel
    leaves the folder as it was.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm.
    folder : str or os.PathLike
        Created if missing.
    pixel, side, azimuths, elevations, shadows
        As :func:`stelaevis.relight.render`.
    stem : str, optional
        File-name stem; default ``<input file stem>_<side>`` (``relight_<side>`` without a
        source file).
    ptm_format : {"LRGB", "RGB"}
        The PTM's format.
    hsh_order : {2, 3}
        The HSH order.
    tiff_dtype : {"uint16", "uint8", "float32"}
        Pixel type of the stack TIFF.
    overwrite : bool
        Replace existing files of the same names; otherwise any existing target raises
        :class:`stelaevis.MeshFileError` before any work is done.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; False cancels with
        :class:`stelaevis.Cancelled`.

    Returns
    -------
    RelightFiles
        The files written, the stack and the models.

    Raises
    ------
    MeshFileError
        ``folder`` is a file, or an output exists and ``overwrite`` is False.
    InvalidParameterError
        Another HSH order, PTM format or TIFF dtype, or a stem with spaces.
    StelaevisError
        Writing the files failed (the folder is left as it was).
    """
    from stelaevis._core.progress import Progress
    from stelaevis.relight.models import fit_hsh, fit_ptm
    from stelaevis.relight.render import light_grid, render

    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise MeshFileError(folder, "is a file, not a folder", "give a folder for the outputs")
    if hsh_order not in (2, 3):
        raise InvalidParameterError(f"hsh_order must be 2 or 3, got {hsh_order!r}")
    if str(ptm_format).upper() not in ("LRGB", "RGB"):
        raise InvalidParameterError(f"ptm_format must be 'LRGB' or 'RGB', got {ptm_format!r}")
    _to_dtype(np.zeros(1, np.float32), tiff_dtype)                  # validates the dtype early
    side_name = "dir" if render_options.get("direction") is not None else side
    stem = stem or _default_stem(mesh, side_name)
    if any(ch.isspace() or ch in "/\\" for ch in stem):
        raise InvalidParameterError(f"stem must be a file-name stem without spaces, got {stem!r}")
    az, el = light_grid(azimuths, elevations)
    names = [f"{stem}_{k:03d}_az{a:05.1f}_el{e:04.1f}.png" for k, (a, e) in
             enumerate(zip(az, el))]
    targets = {"stack_tiff": f"{stem}.tif", "lp": f"{stem}.lp", "ptm": f"{stem}.ptm",
               "rti": f"{stem}.rti", "sidecar": f"{stem}.json"}
    paths = {k: os.path.join(folder, v) for k, v in targets.items()}
    image_paths = [os.path.join(folder, n) for n in names]
    if not overwrite:
        existing = [p for p in [*paths.values(), *image_paths] if os.path.exists(p)]
        if existing:
            raise MeshFileError(existing[0], f"exists ({len(existing)} of the outputs do)",
                                "pass overwrite=True (--overwrite) or choose another folder "
                                "or stem")
    with Progress(100, "relight to folder", progress_bar=progress_bar,
                  progress=progress) as prog:
        stack = render(mesh, pixel=pixel, side=side, lights=np.stack([az, el], axis=1),
                       shadows=shadows, progress=_child(prog, 0.8), **render_options)
        prog.advance(80)
        ptm = fit_ptm(stack, ptm_format)
        prog.advance(5)
        hsh = fit_hsh(stack, hsh_order)
        prog.advance(5)
        files = {"stack": targets["stack_tiff"], "images": names, "lp": targets["lp"],
                 "ptm": targets["ptm"], "rti": targets["rti"]}
        side_meta = stack_sidecar(stack, names=names, models=(ptm, hsh), files=files)
        side_meta["stack_tiff_dtype"] = tiff_dtype
        # everything is computed: write every file to a temporary name, rename them together
        writers = [(paths["stack_tiff"], _tiff_writer(stack, tiff_dtype, side_meta, names))]
        for k, p in enumerate(image_paths):
            writers.append((p, _png_writer(_to_dtype(stack.images[k], "uint8"), stack.pixel)))
        lp_text = _lp_text(names, stack.lights)
        ptm_data, rti_data = _ptm_bytes(ptm), _rti_bytes(hsh)
        writers.append((paths["lp"], lambda p: _write_text(p, lp_text)))
        writers.append((paths["ptm"], lambda p: _write_bytes(p, ptm_data)))
        writers.append((paths["rti"], lambda p: _write_bytes(p, rti_data)))
        side_text = json.dumps(side_meta, indent=2)
        writers.append((paths["sidecar"], lambda p: _write_text(p, side_text)))
        os.makedirs(folder, exist_ok=True)
        try:
            with contextlib.ExitStack() as es:
                done = 0
                for i, (path, write) in enumerate(writers):
                    tmp = es.enter_context(atomic_output(path, os.path.splitext(path)[1]))
                    write(tmp)
                    # the last report comes before the renames: a cancel there still
                    # leaves the folder untouched
                    due = (10 * (i + 1)) // len(writers)
                    if due > done:
                        prog.advance(due - done)
                        done = due
        except OSError as exc:
            raise StelaevisError(f"writing the relighting outputs into {folder} failed: {exc}"
                                 ) from exc
    return RelightFiles(folder=folder, stack_tiff=paths["stack_tiff"], images=image_paths,
                        lp=paths["lp"], ptm=paths["ptm"], rti=paths["rti"],
                        sidecar=paths["sidecar"], stack=stack, ptm_model=ptm, hsh_model=hsh)


def _child(prog, span):
    """A callback forwarding a sub-task's progress to ``prog``.

    A callback forwarding a sub-task's [0, 1] to ``prog``'s next ``span`` (None if no
    callback).
    """
    if prog.callback is None:
        return None
    start = prog.start + prog.span * prog.fraction
    width = prog.span * span

    def cb(f, msg):
        return prog.callback(start + width * f, msg)
    return cb


def _write_text(path, text):
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
