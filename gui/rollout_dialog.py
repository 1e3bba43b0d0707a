"""Mesh ▸ Rollout…: unroll the shown surface around its axis into true-scale rasters.

The dialog collects the options of :func:`stelaevis.measure.rollout.rollout` (surface, pixel
size, layer, seam, stretch limit, folder); the rollout runs on the controller's worker thread
and writes its files with :meth:`Rollout.save`; a preview window then shows the figure and the
linear-distortion map. No maths here: the numbers come from the library.
"""

from __future__ import annotations

import os

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QScrollArea,
    QVBoxLayout,
    QWidget,
)

from stelaevis import registry
from stelaevis.gui.dialogs import folder_field, ok_cancel, rgb_pixmap

__all__ = ["RolloutDialog", "RolloutPreview", "export_rollout", "open_rollout"]


def _param(name: str):
    return registry.get("rollout").param(name)


class RolloutDialog(QDialog):
    """Choose the developable surface, pixel size, layer, seam, stretch limit and folder."""

    def __init__(self, layers: list[tuple[str, str]], folder: str = "",
                 selected: str | None = None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Rollout")
        v = QVBoxLayout(self)
        intro = QLabel("Unroll the surface around its axis (fitted: the sherd-axis fit, or the "
                       "long principal axis for a prism-like stone) into rasters at true scale, "
                       "with the scale error of every pixel.")
        intro.setWordWrap(True)
        v.addWidget(intro)
        form = QFormLayout()
        self.surface = QComboBox()
        for s in _param("surface").choices:
            self.surface.addItem(s, s)
        self.surface.setToolTip(_param("surface").help)
        form.addRow("Surface", self.surface)
        self.pixel = QDoubleSpinBox()
        self.pixel.setRange(0.001, 100.0)
        self.pixel.setDecimals(3)
        self.pixel.setSingleStep(0.1)
        self.pixel.setValue(_param("pixel").default)
        self.pixel.setSuffix(" mm/pixel")
        self.pixel.setToolTip(_param("pixel").help)
        form.addRow("Pixel size", self.pixel)
        self.layer = QComboBox()
        self.layer.addItem("Relief only (height off the reference)", None)
        for label, array in layers:
            self.layer.addItem(label, array)
        if selected is not None and self.layer.findData(selected) >= 0:
            self.layer.setCurrentIndex(self.layer.findData(selected))
        self.layer.setToolTip(_param("layer").help)
        form.addRow("Layer", self.layer)
        seam_row = QWidget()
        sr = QHBoxLayout(seam_row)
        sr.setContentsMargins(0, 0, 0, 0)
        self.seam_auto = QCheckBox("least relief")
        self.seam_auto.setChecked(True)
        self.seam = QDoubleSpinBox()
        self.seam.setRange(0.0, 360.0)
        self.seam.setSuffix(" °")
        self.seam.setEnabled(False)
        self.seam_auto.toggled.connect(lambda on: self.seam.setEnabled(not on))
        self.seam.setToolTip(_param("seam").help)
        sr.addWidget(self.seam_auto)
        sr.addWidget(self.seam, 1)
        form.addRow("Seam", seam_row)
        st_row = QWidget()
        tr = QHBoxLayout(st_row)
        tr.setContentsMargins(0, 0, 0, 0)
        self.stretch_on = QCheckBox("drop beyond")
        self.stretch = QDoubleSpinBox()
        self.stretch.setRange(1.0, 100.0)
        self.stretch.setDecimals(3)
        self.stretch.setSingleStep(0.01)
        self.stretch.setValue(1.05)
        self.stretch.setEnabled(False)
        self.stretch_on.toggled.connect(self.stretch.setEnabled)
        self.stretch.setToolTip(_param("max_stretch").help)
        tr.addWidget(self.stretch_on)
        tr.addWidget(self.stretch, 1)
        form.addRow("Stretched triangles", st_row)
        writes = QLabel("Writes the relief, mask, layer, areal- and linear-distortion TIFFs "
                        "(mm, resolution tags), a PNG at 1:1 with a scale bar and a JSON "
                        "sidecar (axis, seam, reference surface).")
        writes.setWordWrap(True)
        form.addRow("Writes", writes)
        self.folder = folder_field(self, form, folder, "Folder for the rollout")
        v.addLayout(form)
        ok_cancel(self, v, "Roll out")

    def options(self) -> dict:
        """The chosen options, as keyword arguments of :func:`export_rollout`."""
        return {
            "surface": self.surface.currentData(),
            "pixel": float(self.pixel.value()),
            "layer": self.layer.currentData(),
            "seam": None if self.seam_auto.isChecked() else float(self.seam.value()),
            "max_stretch": float(self.stretch.value()) if self.stretch_on.isChecked() else None,
            "folder": self.folder.text(),
        }


class RolloutPreview(QDialog):
    """The rollout's figure and its linear-distortion map, with the numbers that go with them."""

    def __init__(self, ro, files: list[str], parent=None):
        import numpy as np

        super().__init__(parent)
        self.setWindowTitle("Rollout preview")
        self.setAttribute(Qt.WA_DeleteOnClose)
        v = QVBoxLayout(self)
        lin = ro.linear[ro.mask]
        lin = lin[np.isfinite(lin)]
        H, W = ro.shape
        info = QLabel(
            f"{ro.surface}, seam {ro.seam_deg:.1f}°, {W} × {H} px at {ro.pixel:g} mm/pixel = "
            f"{W * ro.pixel:.1f} × {H * ro.pixel:.1f} mm. Linear distortion: median "
            f"{np.median(lin):.4f}, 95th percentile {np.percentile(lin, 95):.4f}. "
            f"{len(files)} files in {os.path.dirname(files[0]) if files else '-'}.")
        info.setWordWrap(True)
        v.addWidget(info)
        layer = next(iter(ro.layers), None)
        self.figure = QLabel()
        self.figure.setPixmap(rgb_pixmap(ro.figure_image(layer)))
        # 255 at true scale down to 0 at 5 % error and more (a fixed ramp, not deciles)
        d = np.clip(np.nan_to_num(ro.linear - 1.0, nan=0.0), 0, 0.05) / 0.05
        g = np.round(255 * (1.0 - d)).astype(np.uint8)
        g[~ro.mask] = 255
        self.distortion = QLabel()
        self.distortion.setPixmap(rgb_pixmap(np.repeat(g[..., None], 3, axis=2)))
        for title, w in (("Rollout", self.figure),
                         ("Linear distortion (white: true scale, black: 5 % or more)",
                          self.distortion)):
            v.addWidget(QLabel(title))
            sc = QScrollArea()
            sc.setWidget(w)
            sc.setMinimumHeight(min(H + 20, 320))
            v.addWidget(sc)
        bb = QDialogButtonBox(QDialogButtonBox.Close)
        bb.rejected.connect(self.close)
        v.addWidget(bb)


def export_rollout(ctrl, folder: str, *, layer: str | None = None, preview_parent=None,
                   **kwargs) -> None:
    """Roll out the shown surface on the worker and write the files into ``folder``.

    ``kwargs`` are :func:`stelaevis.measure.rollout.rollout`'s (surface, pixel, seam,
    max_stretch...). When done, ``ctrl.exported`` carries the paths and, with a
    ``preview_parent``, a :class:`RolloutPreview` opens.
    """
    from pathlib import Path

    from stelaevis.measure.rollout import rollout

    try:
        mesh = ctrl._mesh_with_layer(layer)
    except ValueError as exc:
        ctrl.reporter.report("Cannot roll out", exc)
        return
    stem = Path(ctrl.doc.path).stem if ctrl.doc.path else "mesh"

    def job(progress):
        ro = rollout(mesh, layer=layer, progress=progress, **kwargs)
        os.makedirs(folder, exist_ok=True)
        return ro, ro.save(folder, stem, layer=layer)

    def done(result):
        ro, written = result
        ctrl.last_export = written
        ctrl.last_rollout = ro
        ctrl.exported.emit(written)
        ctrl.status.emit(f"rollout ({ro.surface}): wrote {len(written)} files to {folder}")
        if preview_parent is not None:
            dlg = RolloutPreview(ro, written, preview_parent)
            preview_parent.rollout_preview = dlg
            dlg.show()

    ctrl._start(job, "Rolling out", done)


def open_rollout(window) -> None:
    """The menu action: ask for the options, then :func:`export_rollout`."""
    ctrl = window.ctrl
    if not ctrl.doc.is_open:
        return
    doc = ctrl.doc
    shown = doc.layer(doc.active).array if doc.active else None
    stem = os.path.splitext(os.path.basename(doc.path))[0] if doc.path else "mesh"
    folder = os.path.join(os.path.dirname(doc.path) if doc.path else os.getcwd(),
                          stem + "_rollout")
    dlg = RolloutDialog(ctrl.layer_arrays(), folder, shown, window)
    window.rollout_dialog = dlg
    if dlg.exec() == QDialog.Accepted:
        o = dlg.options()
        folder = o.pop("folder")
        export_rollout(ctrl, folder, preview_parent=window, **o)
