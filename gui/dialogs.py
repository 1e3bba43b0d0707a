"""Dialogs: units of a file, orthographic projection export, errors that say what to do."""

from __future__ import annotations

import os
import traceback

from PySide6.QtCore import QObject, Qt, QThread, Signal
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import (
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMessageBox,
    QPushButton,
    QRadioButton,
    QVBoxLayout,
    QWidget,
)

from stelaevis._core.errors import (
    Cancelled,
    IllPosedError,
    InvalidMeshError,
    InvalidParameterError,
    MeshFileError,
    StelaevisError,
)


def rgb_pixmap(rgb) -> QPixmap:
    """An (h, w, 3 or 4) uint8 image as a QPixmap (the pixels copied: the array may go)."""
    import numpy as np

    a = np.ascontiguousarray(rgb[..., :3], dtype=np.uint8)
    h, w = a.shape[:2]
    img = QImage(a.data, w, h, 3 * w, QImage.Format_RGB888)
    return QPixmap.fromImage(img.copy())


class PreviewJob(QThread):
    """Run ``fn()`` off the GUI thread; ``result`` carries (ok, value).

    The previews of the document dialogs (plate, tracing): a short computation whose result
    or exception the dialog shows.
    """

    result = Signal(bool, object)

    def __init__(self, fn, parent=None):
        super().__init__(parent)
        self._fn = fn

    def run(self) -> None:  # noqa: D102 - QThread API
        try:
            self.result.emit(True, self._fn())
        except Exception as exc:  # noqa: BLE001 - shown in the dialog
            self.result.emit(False, exc)


class UnitsDialog(QDialog):
    """Ask the unit of a file's coordinates when the size-based guess is unsure.

    Offers µm, mm, cm, m and a free scale factor (mm per file unit), with the size the object
    would have in each, so an implausible choice shows at once.
    """

    UNITS = (("um", "micrometres (µm)", 0.001), ("mm", "millimetres (mm)", 1.0),
             ("cm", "centimetres (cm)", 10.0), ("m", "metres (m)", 1000.0))

    def __init__(self, path: str, guess: str = "mm", parent=None, *, diagonal: float | None = None,
                 why: str = ""):
        super().__init__(parent)
        self.setWindowTitle("Units of the mesh")
        self.diagonal = diagonal          # bounding-box diagonal in file units
        v = QVBoxLayout(self)
        text = (f"The unit of <b>{os.path.basename(path)}</b> cannot be told reliably from its "
                "size.")
        if why:
            text += f"<br><i>{_escape(why)}</i>"
        text += "<br>In which unit are its coordinates? Everything is converted to mm."
        intro = QLabel(text)
        intro.setWordWrap(True)
        v.addWidget(intro)
        self.group = QButtonGroup(self)
        self.buttons: dict[str, QRadioButton] = {}
        for unit, label, factor in self.UNITS:
            b = QRadioButton(label + self._size(factor))
            self.group.addButton(b)
            self.buttons[unit] = b
            v.addWidget(b)
        row = QHBoxLayout()
        self.buttons["factor"] = b = QRadioButton("other: scale factor")
        self.group.addButton(b)
        self.factor = QDoubleSpinBox()
        self.factor.setDecimals(6)
        self.factor.setRange(1e-6, 1e6)
        self.factor.setValue(1.0)
        self.factor.setSuffix(" mm per file unit")
        self.factor.setToolTip("Millimetres per unit of the file, e.g. 0.0102 for a scan stored "
                               "in units of 10.2 µm (Mesh ▸ Rescale can also scale from a known "
                               "distance later)")
        self.factor_size = QLabel()
        self.factor.valueChanged.connect(self._factor_changed)
        self.factor.valueChanged.connect(lambda *_: b.setChecked(True))
        row.addWidget(b)
        row.addWidget(self.factor, 1)
        v.addLayout(row)
        v.addWidget(self.factor_size)
        self._factor_changed()
        self.buttons.get(guess, self.buttons["mm"]).setChecked(True)
        bb = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        bb.accepted.connect(self.accept)
        bb.rejected.connect(self.reject)
        v.addWidget(bb)

    def _size(self, factor: float) -> str:
        if self.diagonal is None:
            return ""
        mm = self.diagonal * factor
        return f" — {mm / 1000:.3g} m across" if mm >= 1000 else f" — {mm:.3g} mm across"

    def _factor_changed(self, *_):
        self.factor_size.setText(self._size(self.factor.value()).lstrip(" —"))

    def unit(self) -> str:
        """The answer: a unit name, or the scale factor as a string (``"0.0102 mm"``)."""
        if self.buttons["factor"].isChecked():
            return f"{self.factor.value():.6g} mm"
        for unit, b in self.buttons.items():
            if b.isChecked():
                return unit
        return "mm"


class RescaleDialog(QDialog):
    """Mesh ▸ Rescale: a factor, or two picked points and their true distance."""

    def __init__(self, diagonal_mm: float, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Rescale the mesh")
        self.diagonal = float(diagonal_mm)
        self.points: list = []
        v = QVBoxLayout(self)
        self.by_factor = QRadioButton("Multiply every coordinate by")
        self.by_distance = QRadioButton("Scale from a known distance")
        self.factor = QDoubleSpinBox()
        self.factor.setDecimals(6)
        self.factor.setRange(1e-6, 1e6)
        self.factor.setValue(1.0)
        self.factor.setToolTip("0.001: the file was in µm but read as mm; 10: it was in cm")
        self.size = QLabel()
        row = QHBoxLayout()
        row.addWidget(self.by_factor)
        row.addWidget(self.factor, 1)
        v.addLayout(row)
        v.addWidget(self.size)
        v.addWidget(self.by_distance)
        form = QFormLayout()
        self.picked = QLabel("no points picked")
        self.pick_button = QPushButton("Pick two points on the surface…")
        self.pick_button.setToolTip("Close this box, click two points on the mesh; the box "
                                    "comes back with their distance")
        self.length = QDoubleSpinBox()
        self.length.setDecimals(4)
        self.length.setRange(1e-6, 1e9)
        self.length.setValue(10.0)
        self.length.setSuffix(" mm")
        self.length.setToolTip("The true distance between the two points (e.g. a coin's "
                               "diameter, a ruler in the scan)")
        form.addRow("Points", self.picked)
        form.addRow("", self.pick_button)
        form.addRow("True length", self.length)
        v.addLayout(form)
        self.bb = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        self.bb.button(QDialogButtonBox.Ok).setText("Rescale")
        self.bb.accepted.connect(self.accept)
        self.bb.rejected.connect(self.reject)
        v.addWidget(self.bb)
        self.by_factor.setChecked(True)
        for w in (self.factor, self.length):
            w.valueChanged.connect(self._update)
        self.by_factor.toggled.connect(self._update)
        self.factor.valueChanged.connect(lambda *_: self.by_factor.setChecked(True))
        self.length.valueChanged.connect(lambda *_: self.by_distance.setChecked(True))
        self._update()

    def set_points(self, a, b) -> None:
        """The two points picked on the surface (mm, as the mesh is now)."""
        import numpy as np

        self.points = [tuple(map(float, a)), tuple(map(float, b))]
        d = float(np.linalg.norm(np.subtract(b, a)))
        self.picked.setText(f"{d:.4g} mm apart now")
        self.by_distance.setChecked(True)
        self._update()

    def _measured(self) -> float | None:
        if len(self.points) != 2:
            return None
        import numpy as np

        d = float(np.linalg.norm(np.subtract(self.points[1], self.points[0])))
        return d if d > 0 else None

    def scale(self) -> float | None:
        """The factor the dialog will apply (None when the distance is not picked yet)."""
        if self.by_factor.isChecked():
            return float(self.factor.value())
        d = self._measured()
        return None if d is None else float(self.length.value()) / d

    def _update(self, *_):
        s = self.scale()
        ok = self.bb.button(QDialogButtonBox.Ok)
        ok.setEnabled(s is not None)
        if s is None:
            self.size.setText("Pick two points first.")
            return
        mm = self.diagonal * s
        self.size.setText(f"×{s:.6g}: the mesh becomes {mm:.4g} mm across "
                          f"(now {self.diagonal:.4g} mm)")

    def options(self) -> dict:
        """The keywords of :func:`stelaevis.rescale`."""
        if self.by_factor.isChecked():
            return {"factor": float(self.factor.value())}
        return {"a": self.points[0], "b": self.points[1], "length": float(self.length.value())}


SIDES = ("front", "back", "left", "right", "top", "bottom")


class ProjectionDialog(QDialog):
    """Choose sides, pixel size (mm), layer, formats and folder for orthographic rasters."""

    def __init__(self, layers: list[tuple[str, str]], folder: str = "",
                 selected: str | None = None, parent=None):
        """``layers``: (label, layer id) of the layers that can be projected."""
        super().__init__(parent)
        self.setWindowTitle("Export orthographic rasters")
        v = QVBoxLayout(self)
        sides_box = QGroupBox("Sides (principal axes of the object)")
        grid = QGridLayout(sides_box)
        self.sides: dict[str, QCheckBox] = {}
        for i, side in enumerate(SIDES):
            cb = QCheckBox(side)
            cb.setChecked(side in ("front", "back", "left", "right"))
            grid.addWidget(cb, i // 3, i % 3)
            self.sides[side] = cb
        for i, (side, label, tip) in enumerate((
                ("best", "best front",
                 "The principal side that carries the most relief (scored on coarse views)"),
                ("view", "current view",
                 "The view of the 3-D window now: its direction and its up"))):
            cb = QCheckBox(label)
            cb.setToolTip(tip)
            grid.addWidget(cb, 2, i)
            self.sides[side] = cb
        v.addWidget(sides_box)
        form = QFormLayout()
        self.pixel = QDoubleSpinBox()
        self.pixel.setRange(0.01, 100.0)
        self.pixel.setDecimals(3)
        self.pixel.setValue(0.5)
        self.pixel.setSingleStep(0.1)
        self.pixel.setSuffix(" mm/pixel")
        self.pixel.setToolTip("Ground size of one pixel in mm (0.5 mm/pixel is a good start)")
        form.addRow("Pixel size", self.pixel)
        self.layer = QComboBox()
        self.layer.addItem("DEM only (height)", None)
        for label, array in layers:
            self.layer.addItem(label, array)
        self.layer.setToolTip("Per-vertex layer projected beside the DEM")
        if selected is not None and self.layer.findData(selected) >= 0:
            self.layer.setCurrentIndex(self.layer.findData(selected))
        form.addRow("Layer", self.layer)
        writes = QLabel("Per side: DEM, mask and layer TIFFs (mm, with resolution tags), a PNG "
                        "figure with a scale bar, and a JSON sidecar (pixel size, axes, origin).")
        writes.setWordWrap(True)
        form.addRow("Writes", writes)
        self.folder = folder_field(self, form, folder, "Folder for the rasters")
        v.addLayout(form)
        ok_cancel(self, v, "Export")

    def options(self) -> dict:
        return {
            "sides": [s for s, cb in self.sides.items() if cb.isChecked()],
            "pixel": float(self.pixel.value()),
            "layer": self.layer.currentData(),
            "folder": self.folder.text(),
        }


def advice(exc: BaseException) -> str:
    """What the user can do about ``exc`` (one sentence)."""
    if isinstance(exc, MeshFileError):
        return exc.fix or "Check that the file exists, is a mesh (PLY, OBJ, STL, VTP, glTF) " \
                          "and is not being written by another program."
    if isinstance(exc, InvalidMeshError):
        return "Use Mesh ▸ Clean (or fix the mesh in your scanning software) and try again."
    if isinstance(exc, InvalidParameterError):
        return "Change the parameter named above (hover it for its range) and run again."
    if isinstance(exc, IllPosedError):
        return "This input has no reliable answer for this method: try another method or " \
               "a larger part of the object."
    if isinstance(exc, MemoryError):
        return "The computation needs more memory: decimate the mesh or lower the samples."
    if isinstance(exc, StelaevisError):
        return "Check the inputs named above and try again."
    return "This looks like a bug. Your work is autosaved; please report the details below."


class ErrorReporter(QObject):
    """Shows errors in non-blocking message boxes and keeps a history (for tests and logs)."""

    def __init__(self, parent_widget=None):
        super().__init__(parent_widget)
        self.parent_widget = parent_widget
        self.history: list[tuple[str, BaseException]] = []
        self._boxes: list[QMessageBox] = []
        self.fixes: list = []     # the fix offered with each history entry (or None)
        self.quiet = False      # tests set this to avoid stacking windows

    def report(self, title: str, exc: BaseException, tb: str | None = None, *,
               fix: tuple[str, object] | None = None) -> QMessageBox | None:
        """Show ``exc``; ``fix = (button text, callable)`` adds a button that applies the fix.

        The fix is usually the library's suggested value of the parameter at fault
        (:class:`~stelaevis._core.errors.InvalidParameterError` ``.suggested``): the button
        reruns the operation with it.
        """
        if isinstance(exc, Cancelled):
            return None
        self.history.append((title, exc))
        self.fixes.append(fix)
        if self.quiet:
            return None
        box = QMessageBox(self.parent_widget)
        box.setIcon(QMessageBox.Warning if isinstance(exc, StelaevisError)
                    else QMessageBox.Critical)
        box.setWindowTitle(title)
        box.setText(f"<b>{title}</b><br><br>{_escape(str(exc) or type(exc).__name__)}")
        box.setInformativeText(advice(exc))
        details = tb or "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        box.setDetailedText(details)
        if fix is not None:
            text, apply = fix
            btn = box.addButton(text, QMessageBox.AcceptRole)
            btn.setToolTip("Run again with the value the library suggests for this mesh")
            btn.clicked.connect(lambda *_: apply())
            box.addButton(QMessageBox.Close)
            box.fix_button = btn
        box.setWindowModality(Qt.WindowModal)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.finished.connect(lambda *_: self._boxes.remove(box) if box in self._boxes else None)
        self._boxes.append(box)
        box.open()
        return box

    def boxes(self) -> list[QMessageBox]:
        """The message boxes shown now (oldest first)."""
        return list(self._boxes)

    def close_all(self) -> None:
        for box in list(self._boxes):
            box.close()
        self._boxes.clear()


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def folder_field(dialog: QDialog, form: QFormLayout, folder: str, title: str) -> QLineEdit:
    """Add a "Folder" row (a line edit and a browse button) to ``form``; return the line edit."""
    row = QWidget()
    lay = QHBoxLayout(row)
    lay.setContentsMargins(0, 0, 0, 0)
    edit = QLineEdit(folder)
    browse = QPushButton("…")

    def pick() -> None:
        d = QFileDialog.getExistingDirectory(dialog, title, edit.text())
        if d:
            edit.setText(d)

    browse.clicked.connect(pick)
    lay.addWidget(edit, 1)
    lay.addWidget(browse)
    form.addRow("Folder", row)
    return edit


def ok_cancel(dialog: QDialog, layout, ok_text: str) -> QDialogButtonBox:
    """Add OK (labelled ``ok_text``) and Cancel buttons wired to accept/reject."""
    bb = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
    bb.button(QDialogButtonBox.Ok).setText(ok_text)
    bb.accepted.connect(dialog.accept)
    bb.rejected.connect(dialog.reject)
    layout.addWidget(bb)
    return bb
