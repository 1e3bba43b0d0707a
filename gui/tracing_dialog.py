"""File ▸ Tracing…: the outlines of the relief regions at a true scale, with a preview.

The dialog collects the options of :func:`stelaevis.trace` (mask layer, view, regions kept,
fill, inner lines, scale, dpi or pixel size, folder and base name); the preview is the tracing
computed at a low dpi off the GUI thread and rendered by the library
(:func:`stelaevis.documents.tracing.render_image`), redone when an option changes. Without a
mask layer on the shown surface it offers the relief extraction with its defaults, as
``stelaevis trace`` does. Export runs :func:`stelaevis.trace` on the controller's worker
(progress, cancel; errors become the app's error dialog) and writes SVG, PNG and JSON. No
maths here: the library finds the masks, traces, lays out and writes.
"""

from __future__ import annotations

import os

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QPixmap
from PySide6.QtWidgets import (
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPushButton,
    QRadioButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from stelaevis import registry
from stelaevis.gui import services
from stelaevis.gui.dialogs import PreviewJob, folder_field, ok_cancel, rgb_pixmap

__all__ = ["CURRENT_VIEW", "TracingDialog", "export_tracing", "mask_choices",
           "open_tracing_dialog"]

#: resolution of the preview (the export uses the dialog's dpi)
PREVIEW_DPI = 40.0
#: the side entry that views along the 3-D window's camera
CURRENT_VIEW = "current view"
#: the relief extraction the dialog offers when the surface has no mask
RELIEF_OP = "extract_relief"
EXTRACT_TEXT = "Extract relief (defaults)"


def _param(name: str):
    return registry.get("trace").param(name)


def mask_choices(ctrl) -> list[tuple[str, tuple[str | None, str]]]:
    """The mask layers of the shown surface: ``(label, (layer id or None, array))``.

    The surface's own 0/1 or boolean point arrays (layer id None), then those of its scalar
    layers, newest first (a relief extraction's ``relief_mask`` first of all); the library
    decides what is a mask (:func:`stelaevis.measure.tracing.mask_layers`).
    """
    from stelaevis.measure.tracing import mask_layers

    doc = ctrl.doc
    out: list[tuple[str, tuple[str | None, str]]] = []
    lays = [x for x in doc.layers if x.kind == "scalar" and x.surface == doc.active_surface
            and x.data is not None]
    for lay in reversed(lays):
        for arr in mask_layers(lay.data):
            out.append((f"{arr} — {lay.name}", (lay.id, arr)))
    out.sort(key=lambda c: c[1][1] != "relief_mask")          # stable: relief masks first
    for arr in mask_layers(doc.surface_mesh()):
        out.append((f"{arr} (the surface's own)", (None, arr)))
    return out


def mask_mesh(ctrl, key: tuple[str | None, str]):
    """The mesh traced for a mask choice: the layer's mesh (arrays and records), or the surface."""
    lay_id, _array = key
    if lay_id is None:
        return ctrl.doc.surface_mesh()
    return ctrl.doc.layer(lay_id).data


class TracingDialog(QDialog):
    """Options and preview of a tracing; Export writes ``<base>.svg``, ``.png`` and ``.json``.

    Parameters
    ----------
    ctrl : Controller
        The app's controller: the document whose shown surface is traced, its worker.
    folder : str
        Default output folder.
    base : str
        Default base name of the files (and the object name in the caption).
    view : tuple of (direction, up), optional
        The 3-D window's camera, offered as the side "current view".
    """

    preview_ready = Signal()
    extraction_requested = Signal()

    def __init__(self, ctrl, folder: str = "", base: str = "tracing", view=None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Tracing")
        self.ctrl = ctrl
        self.view = view
        self.tracing = None              # the preview's tracing
        self.error: Exception | None = None
        self.overwrite = False
        self._jobs: list[PreviewJob] = []
        self._running = False
        self._pending = False
        self._generation = 0
        self._extracting = False

        outer = QHBoxLayout(self)
        left = QVBoxLayout()
        outer.addLayout(left)
        intro = QLabel("The outlines of the relief regions (or of any 0/1 mask layer) as "
                       "closed lines in an orthographic view, at a true scale, with a scale bar "
                       "and the provenance.")
        intro.setWordWrap(True)
        left.addWidget(intro)
        form = QFormLayout()

        # the mask
        self.layer = QComboBox()
        self.layer.setToolTip(_param("layer").help)
        form.addRow("Mask layer", self.layer)
        self.no_mask = QLabel("No mask layer on the shown surface: run the relief extraction "
                              "(its defaults) first.")
        self.no_mask.setWordWrap(True)
        self.no_mask.setStyleSheet("color: #a04000;")
        self.extract_button = QPushButton(EXTRACT_TEXT)
        self.extract_button.setToolTip("Processing ▸ Relief extraction with its defaults on the "
                                       "shown surface; its relief_mask is then traced")
        self.extract_button.clicked.connect(self.extract_relief)
        form.addRow("", self.no_mask)
        form.addRow("", self.extract_button)

        # the view
        self.side = QComboBox()
        for s in _param("side").choices:
            self.side.addItem(s, s)
        if view is not None:
            self.side.addItem(CURRENT_VIEW, CURRENT_VIEW)
        self.side.setToolTip(_param("side").help + (f"; {CURRENT_VIEW}: along the 3-D view's "
                                                    "camera, its up as image up"
                                                    if view is not None else ""))
        form.addRow("View", self.side)

        # the regions
        reg = QWidget()
        rl = QHBoxLayout(reg)
        rl.setContentsMargins(0, 0, 0, 0)
        self.regions_group = QButtonGroup(self)
        self.all_regions = QRadioButton("all")
        self.largest_on = QRadioButton("largest")
        self.largest = QSpinBox()
        self.largest.setRange(1, 100000)
        self.largest.setValue(2)
        self.largest.setToolTip(_param("largest").help)
        self.min_area_on = QRadioButton("at least")
        self.min_area = QDoubleSpinBox()
        self.min_area.setRange(0.0, 1e9)
        self.min_area.setDecimals(1)
        self.min_area.setValue(100.0)
        self.min_area.setSuffix(" mm²")
        self.min_area.setToolTip(_param("min_area").help)
        for b in (self.all_regions, self.largest_on, self.min_area_on):
            self.regions_group.addButton(b)
        self.all_regions.setChecked(True)
        for w in (self.all_regions, self.largest_on, self.largest, self.min_area_on,
                  self.min_area):
            rl.addWidget(w)
        form.addRow("Regions", reg)

        # drawing
        self.fill = QComboBox()
        for f in _param("fill").choices:
            self.fill.addItem(f, f)
        self.fill.setToolTip(_param("fill").help)
        form.addRow("Fill", self.fill)
        self.lines = QComboBox()
        for f in _param("lines").choices:
            self.lines.addItem(f, f)
        self.lines.setToolTip(_param("lines").help)
        form.addRow("Inner lines", self.lines)
        self.outline = QCheckBox("draw the object's silhouette")
        self.outline.setChecked(bool(_param("outline").default))
        self.outline.setToolTip(_param("outline").help)
        form.addRow("Object outline", self.outline)

        # scale and resolution
        from stelaevis.measure.plate import scale_label
        from stelaevis.measure.tracing import SCALES

        self.scale = QComboBox()
        self.scale.addItem("auto (fits A4)", None)
        for s in SCALES:
            self.scale.addItem(scale_label(s), s)
        self.scale.setToolTip(_param("scale").help)
        form.addRow("Scale", self.scale)
        res = QWidget()
        rr = QHBoxLayout(res)
        rr.setContentsMargins(0, 0, 0, 0)
        self.dpi = QDoubleSpinBox()
        p = _param("dpi")
        self.dpi.setRange(p.minimum, p.maximum)
        self.dpi.setDecimals(0)
        self.dpi.setValue(p.default)
        self.dpi.setSuffix(" dpi")
        self.dpi.setToolTip(p.help)
        self.pixel_on = QCheckBox("or")
        self.pixel = QDoubleSpinBox()
        p = _param("mm_per_pixel")
        self.pixel.setRange(p.minimum, p.maximum)
        self.pixel.setDecimals(4)
        self.pixel.setValue(0.1)
        self.pixel.setSuffix(" mm/pixel")
        self.pixel.setToolTip(p.help)
        self.pixel.setEnabled(False)
        self.pixel_on.toggled.connect(self.pixel.setEnabled)
        self.pixel_on.toggled.connect(lambda on: self.dpi.setEnabled(not on))
        rr.addWidget(self.dpi, 1)
        rr.addWidget(self.pixel_on)
        rr.addWidget(self.pixel, 1)
        form.addRow("Resolution", res)
        self.name = QLineEdit(base)
        self.name.setToolTip(_param("name").help)
        form.addRow("Object name", self.name)

        # files
        self.folder = folder_field(self, form, folder, "Folder for the tracing")
        self.base = QLineEdit(base)
        self.base.setToolTip("The files' stem: <base>.svg (1 user unit = 1 paper mm), "
                             "<base>.png (at the dpi) and <base>.json (the record)")
        form.addRow("Base name", self.base)
        writes = QLabel("Writes <base>.svg (prints at the scale), <base>.png and <base>.json "
                        "(view, scale, each region's areas and centroid, provenance).")
        writes.setWordWrap(True)
        form.addRow("Writes", writes)
        left.addLayout(form)
        self.info = QLabel("")
        self.info.setWordWrap(True)
        self.info.setMinimumHeight(64)
        self.info.setTextInteractionFlags(Qt.TextSelectableByMouse)
        left.addWidget(self.info)
        left.addStretch(1)
        self.buttons = ok_cancel(self, left, "Export")

        self.preview = QLabel("preview")
        self.preview.setMinimumSize(420, 540)
        self.preview.setAlignment(Qt.AlignCenter)
        self.preview.setStyleSheet("background: #888;")
        outer.addWidget(self.preview, 1)

        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(300)
        self._timer.timeout.connect(self.update_preview)
        for sig in (self.layer.currentIndexChanged, self.side.currentIndexChanged,
                    self.fill.currentIndexChanged, self.lines.currentIndexChanged,
                    self.scale.currentIndexChanged, self.outline.toggled,
                    self.regions_group.buttonToggled, self.largest.valueChanged,
                    self.min_area.valueChanged):
            sig.connect(self._schedule)
        for sig in (self.dpi.valueChanged, self.pixel.valueChanged, self.pixel_on.toggled):
            sig.connect(self._describe)
        ctrl.operation_done.connect(self._operation_done)
        ctrl.task_ended.connect(self._task_ended)
        self.finished.connect(lambda _: self._cleanup())
        self.resize(1000, 660)
        self.refresh_layers()

    # --- masks ------------------------------------------------------------------------------
    def refresh_layers(self, select: tuple | None = None) -> None:
        """Fill the mask list from the shown surface; offer the extraction when it is empty."""
        old = select or self.layer.currentData()
        self.layer.blockSignals(True)
        self.layer.clear()
        for label, key in mask_choices(self.ctrl):
            self.layer.addItem(label, key)
        if old is not None and self.layer.findData(old) >= 0:
            self.layer.setCurrentIndex(self.layer.findData(old))
        self.layer.blockSignals(False)
        have = self.layer.count() > 0
        self.no_mask.setVisible(not have)
        self.layer.setEnabled(have)
        self.buttons.button(QDialogButtonBox.Ok).setEnabled(have)
        if have:
            self._schedule()
        else:
            self.preview.setText("no mask layer to trace")

    def extract_relief(self) -> None:
        """Run the relief extraction with its defaults on the shown surface (the worker).

        While it runs the button cancels it (the window's own Cancel is behind this dialog).
        """
        if self._extracting:
            self.ctrl.cancel()
            return
        self._extracting = True
        self.extract_button.setText("Cancel the extraction")
        self.info.setText("extracting the relief (defaults)… the mask appears here when done")
        self.extraction_requested.emit()
        self.ctrl.run_operation(RELIEF_OP, {})

    def _task_ended(self, label: str, status: str) -> None:
        if self._extracting and label == self.ctrl.operation(RELIEF_OP).label:
            self._extracting = False
            self.extract_button.setText(EXTRACT_TEXT)
            if status != "ok":
                self.info.setText(f"relief extraction {status}")

    def _operation_done(self, layer_id: str) -> None:
        lay = self.ctrl.doc.layer(layer_id)
        if lay.operation == RELIEF_OP:
            self.refresh_layers(select=(layer_id, "relief_mask"))
        else:
            self.refresh_layers()

    # --- options and preview -------------------------------------------------------------
    def options(self) -> dict:
        """The keyword arguments of :func:`stelaevis.trace` chosen (``layer`` is the choice)."""
        side = self.side.currentData()
        o = {"key": self.layer.currentData(), "side": "best" if side == CURRENT_VIEW else side,
             "direction": None, "up": None,
             "scale": self.scale.currentData(), "fill": self.fill.currentData(),
             "lines": self.lines.currentData(), "outline": self.outline.isChecked(),
             "largest": int(self.largest.value()) if self.largest_on.isChecked() else None,
             "min_area": float(self.min_area.value()) if self.min_area_on.isChecked()
             else None,
             "dpi": float(self.dpi.value()),
             "mm_per_pixel": float(self.pixel.value()) if self.pixel_on.isChecked() else None,
             "name": self.name.text() or None}
        if side == CURRENT_VIEW and self.view is not None:
            o["direction"], o["up"] = (tuple(map(float, v)) for v in self.view)
        return o

    def path(self) -> str:
        """``<folder>/<base>.svg``, the stem of the files written."""
        base = self.base.text().strip() or "tracing"
        if base.lower().endswith((".svg", ".png", ".json")):
            base = os.path.splitext(base)[0]
        return os.path.join(self.folder.text(), base + ".svg")

    def _schedule(self, *_) -> None:
        self._timer.start()

    def update_preview(self) -> None:
        """Trace at :data:`PREVIEW_DPI` off the GUI thread, then show the rendered sheet."""
        key = self.layer.currentData()
        if key is None:
            return
        if self._running:                  # one at a time: redo when this one is back
            self._pending = True
            return
        o = self.options()
        key = o.pop("key")
        o.update(dpi=PREVIEW_DPI, mm_per_pixel=None)
        try:
            mesh = mask_mesh(self.ctrl, key)
        except KeyError:                   # the layer was removed meanwhile
            self.refresh_layers()
            return
        trace = services._fn("trace")
        from stelaevis.documents.tracing import render_image

        def job():
            t = trace(mesh, layer=key[1], **o)
            return t, render_image(t, PREVIEW_DPI)

        self._running = True
        self._generation += 1
        self.info.setText("tracing the preview…")
        self._run(job, self._got_preview)

    def _got_preview(self, ok: bool, value) -> None:
        self._running = False
        if self._pending:
            self._pending = False
            self.update_preview()
            return
        if not ok:
            self.error = value
            self.tracing = None
            self.preview.setPixmap(QPixmap())
            self.preview.setText("no preview")
            self.info.setText(f"<span style='color:#a00000'>{_escape(str(value))}</span>")
            self.preview_ready.emit()
            return
        self.error = None
        self.tracing, img = value
        self.preview.setPixmap(rgb_pixmap(img).scaled(
            self.preview.size(), Qt.KeepAspectRatio, Qt.SmoothTransformation))
        self._describe()
        self.preview_ready.emit()

    def _describe(self, *_) -> None:
        """The preview's figures and the export's resolution (dpi and mm per pixel)."""
        t = self.tracing
        if t is None:
            return
        areas = ", ".join(f"{r.area_mm2:,.0f}" for r in t.regions[:4]) + (
            ", …" if len(t.regions) > 4 else "")
        best = (t.parameters.get("best") or {}).get("chosen")
        view = t.view + (f" ({best})" if best else "")
        if self.pixel_on.isChecked():     # the relation the library states (trace's docs)
            px = self.pixel.value()
            dpi = 25.4 / (px * t.scale)
        else:
            dpi = self.dpi.value()
            px = 25.4 / (dpi * t.scale)
        self.info.setText(
            f"{len(t.regions)} of {t.parameters['regions_found']} region(s), surface areas "
            f"{areas} mm²; view {view}; scale {t.scale_label}; export at {dpi:.4g} dpi = "
            f"{px:.3g} mm per pixel (preview at {PREVIEW_DPI:g} dpi)")

    # --- export -----------------------------------------------------------------------------
    def accept(self) -> None:
        """Export: ask before replacing existing files, then close."""
        from stelaevis.documents.tracing import tracing_paths

        try:
            paths = tracing_paths(self.path())
        except ValueError as exc:
            self.ctrl.reporter.report("Cannot write the tracing", exc)
            return
        existing = [p for p in paths.values() if os.path.exists(p)]
        self.overwrite = False
        if existing:
            box = QMessageBox(QMessageBox.Question, "Replace the files?",
                              "These files exist:\n" + "\n".join(existing)
                              + "\n\nReplace them?", QMessageBox.Yes | QMessageBox.No, self)
            box.setDefaultButton(QMessageBox.No)
            self.replace_box = box           # tests answer it as a user does
            if box.exec() != QMessageBox.Yes:
                return
            self.overwrite = True
        super().accept()

    # --- plumbing --------------------------------------------------------------------------
    def _run(self, fn, slot) -> None:
        job = PreviewJob(fn, self)
        job.result.connect(slot)
        self._jobs.append(job)
        job.start()

    def wait(self, ms: int = 60000) -> None:
        """Wait for the dialog's background jobs (tests, closing)."""
        self._timer.stop()
        for job in list(self._jobs):
            job.wait(ms)

    def _cleanup(self) -> None:
        self.wait()
        for sig, slot in ((self.ctrl.operation_done, self._operation_done),
                          (self.ctrl.task_ended, self._task_ended)):
            try:
                sig.disconnect(slot)
            except (RuntimeError, TypeError):
                pass


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def export_tracing(ctrl, key: tuple[str | None, str], path: str, options: dict, *,
                   overwrite: bool = False) -> None:
    """Trace and write ``path`` (``.svg``: the stem of the SVG, PNG and JSON) on the worker.

    ``options`` are :func:`stelaevis.trace`'s (side, scale, fill, dpi...). Progress and cancel
    go through the status bar; a library error (no such layer, an empty mask) becomes the
    app's error dialog; when done, the status bar says where the files went and
    ``ctrl.exported`` carries their paths.
    """
    try:
        mesh = mask_mesh(ctrl, key)
    except KeyError as exc:
        ctrl.reporter.report("Cannot trace", exc)
        return
    trace = services._fn("trace")
    folder = os.path.dirname(os.path.abspath(path))

    def job(progress):
        os.makedirs(folder, exist_ok=True)
        t = trace(mesh, layer=key[1], progress=progress, **options)
        return t, t.save(path, overwrite=overwrite)

    def done(result):
        t, written = result
        ctrl.last_export = written
        ctrl.last_tracing = t
        ctrl.exported.emit(written)
        ctrl.status.emit(f"tracing ({len(t.regions)} region(s), {t.scale_label}): wrote "
                         + ", ".join(os.path.basename(p) for p in written) + f" to {folder}")

    ctrl._start(job, "Tracing", done)


def open_tracing_dialog(win) -> TracingDialog | None:
    """The main window's File ▸ Tracing… action: the dialog (window-modal), then the export."""
    ctrl = win.ctrl
    if not ctrl.doc.is_open:
        return None
    doc = ctrl.doc
    ctrl.doc.context()            # the surface's context (ray scene) made on the GUI thread
    stem = os.path.splitext(os.path.basename(doc.path))[0] if doc.path else "object"
    folder = os.path.dirname(doc.path) if doc.path else os.getcwd()
    view = None
    if getattr(win, "viewer", None) is not None:
        view = (win.viewer.view_direction(), win.viewer.view_up())
    dlg = TracingDialog(ctrl, folder, stem + "_tracing", view=view, parent=win)
    dlg.name.setText(stem)
    win.tracing_box = dlg            # reachable by tests while it is open

    def accepted():
        o = dlg.options()
        key = o.pop("key")
        export_tracing(ctrl, key, dlg.path(), o, overwrite=dlg.overwrite)

    dlg.accepted.connect(accepted)
    dlg.open()
    return dlg
