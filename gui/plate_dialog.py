"""The "Plate…" dialog: a publication plate of the shown surface, with a preview.

The dialog proposes the object frame (:func:`stelaevis.measure.orientation.orientation`),
draws it in the 3-D view (red = right, green = up, blue = front) and lets the user flip the up
direction or turn the front by 90° about it; the preview is the first sheet of
:func:`stelaevis.plate` at a low DPI (layers that need computing are previewed as a DEM
hillshade and computed for the export). Export runs on the controller's worker. No maths
here: the library orients, lays out and writes.
"""

from __future__ import annotations

import os

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from stelaevis.gui import services
from stelaevis.gui.dialogs import PreviewJob, rgb_pixmap

#: scales offered (paper mm per object mm)
SCALES = ((1.0, "1:1"), (0.5, "1:2"), (0.2, "1:5"), (0.1, "1:10"), (0.05, "1:20"),
          (2.0, "2:1"))
PAPERS = ("A4", "A3", "A2", "A1", "A0", "A5", "letter")
VIEWS = ("six", "eight", "four", "front")
PREVIEW_DPI = 36.0
FRAME_ACTOR = "orient_frame"
#: the layers the library computes when missing
COMPUTED = ("vo", "curvature_color")


def sheet_image(plate, sheet: int = 0, dpi: float = PREVIEW_DPI) -> np.ndarray:
    """(H, W, 3) uint8 rendering of one sheet of a plate (the preview)."""
    from stelaevis.documents.plate import render_sheet

    return render_sheet(plate, sheet, dpi)


def show_frame(plotter, frame: dict | None, size: float) -> None:
    """Draw (or remove, ``frame=None``) the orientation frame as three arrows in the viewer."""
    import pyvista as pv

    for k in range(3):
        plotter.remove_actor(f"{FRAME_ACTOR}_{k}", render=False)
    if frame is None:
        return
    c = np.asarray(frame["center"], dtype=float)
    for k, (key, colour) in enumerate((("right", "red"), ("up", "green"), ("front", "blue"))):
        arrow = pv.Arrow(start=c, direction=np.asarray(frame[key], dtype=float), scale=size,
                         tip_length=0.15, shaft_radius=0.015, tip_radius=0.04)
        plotter.add_mesh(arrow, color=colour, name=f"{FRAME_ACTOR}_{k}", pickable=False,
                         reset_camera=False, render=False)


class PlateDialog(QDialog):
    """Options, orientation and preview of a plate; Export writes PDF, SVG, TIFF and JSON.

    Parameters
    ----------
    mesh : pyvista.PolyData
        The surface, carrying the layers' arrays.
    layers : list of (label, array)
        The scalar layers of the surface.
    path : str
        Default output file (``.pdf``).
    name : str
        Object name printed on the sheets.
    plotter : pyvista plotter, optional
        The 3-D view, where the frame is drawn.
    """

    frame_changed = Signal(object)
    preview_ready = Signal()

    def __init__(self, mesh, layers, path: str = "plate.pdf", name: str = "object",
                 plotter=None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Plate")
        self.mesh = mesh
        self.plotter = plotter
        self.frame: dict | None = None
        self.plate = None
        self.error: Exception | None = None
        self._jobs: list[PreviewJob] = []
        self._up: np.ndarray | None = None
        self._front: np.ndarray | None = None
        self._pending = False

        outer = QHBoxLayout(self)
        left = QVBoxLayout()
        outer.addLayout(left)
        form = QFormLayout()
        self.layers = QListWidget()
        present = {a for _, a in layers}
        entries = [(lab, arr) for lab, arr in layers]
        for arr in COMPUTED:
            if arr not in present:
                entries.append((f"{arr} (computed on export)", arr))
        entries.append(("shade (DEM hillshade)", "shade"))
        for lab, arr in entries:
            it = QListWidgetItem(lab)
            it.setData(Qt.UserRole, arr)
            it.setFlags(it.flags() | Qt.ItemIsUserCheckable)
            it.setCheckState(Qt.Checked if arr in COMPUTED else Qt.Unchecked)
            self.layers.addItem(it)
        self.layers.setMaximumHeight(110)
        self.layers.setToolTip("One set of sheets per checked layer")
        form.addRow("Layers", self.layers)
        self.views = QComboBox()
        self.views.addItems(VIEWS)
        self.views.setToolTip("six: front, sides, back, top, bottom; eight: and the two "
                              "front obliques")
        form.addRow("Views", self.views)
        self.scale = QComboBox()
        for value, label in SCALES:
            self.scale.addItem(label, value)
        self.scale.setCurrentIndex(1)
        form.addRow("Scale", self.scale)
        self.paper = QComboBox()
        self.paper.addItems(PAPERS)
        form.addRow("Paper", self.paper)
        self.dpi = QDoubleSpinBox()
        self.dpi.setRange(50.0, 1200.0)
        self.dpi.setValue(300.0)
        self.dpi.setDecimals(0)
        self.dpi.setSuffix(" dpi")
        self.dpi.setToolTip("Resolution of the embedded rasters on paper")
        form.addRow("Resolution", self.dpi)
        self.lines = QCheckBox("Overlay the relief edges (line drawing)")
        form.addRow("", self.lines)
        self.name = QLineEdit(name)
        form.addRow("Object name", self.name)
        path_row = QWidget()
        pr = QHBoxLayout(path_row)
        pr.setContentsMargins(0, 0, 0, 0)
        self.path = QLineEdit(path)
        browse = QPushButton("…")
        browse.clicked.connect(self._browse)
        pr.addWidget(self.path, 1)
        pr.addWidget(browse)
        form.addRow("File", path_row)
        left.addLayout(form)

        box = QGroupBox("Orientation (red right, green up, blue front)")
        ob = QVBoxLayout(box)
        self.frame_label = QLabel("proposing…")
        self.frame_label.setWordWrap(True)
        ob.addWidget(self.frame_label)
        row = QHBoxLayout()
        self.flip_button = QPushButton("Flip up")
        self.flip_button.setToolTip("Turn the object upside down (the front stays the front)")
        self.rotate_button = QPushButton("Rotate front 90°")
        self.rotate_button.setToolTip("Make the side on the right of the front the new front")
        self.reset_button = QPushButton("Automatic")
        self.reset_button.setToolTip("The proposed frame (long axis up, most relief front)")
        for b in (self.flip_button, self.rotate_button, self.reset_button):
            row.addWidget(b)
        ob.addLayout(row)
        left.addWidget(box)
        self.flip_button.clicked.connect(self.flip_up)
        self.rotate_button.clicked.connect(self.rotate_front)
        self.reset_button.clicked.connect(self.reset_frame)
        self.preview_button = QPushButton("Update preview")
        self.preview_button.clicked.connect(self.update_preview)
        left.addWidget(self.preview_button)
        self.info = QLabel("")
        self.info.setWordWrap(True)
        self.info.setMinimumHeight(52)
        left.addWidget(self.info)
        left.addStretch(1)
        bb = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        bb.button(QDialogButtonBox.Ok).setText("Export")
        bb.accepted.connect(self.accept)
        bb.rejected.connect(self.reject)
        left.addWidget(bb)

        self.preview = QLabel("preview")
        self.preview.setMinimumSize(420, 594)
        self.preview.setAlignment(Qt.AlignCenter)
        self.preview.setStyleSheet("background: #888;")
        outer.addWidget(self.preview, 1)
        self.finished.connect(lambda _: self._cleanup())
        self.resize(980, 640)
        self._propose()

    # --- orientation ------------------------------------------------------------------------
    def _propose(self) -> None:
        from stelaevis.measure.orientation import orientation

        up, front, mesh = self._up, self._front, self.mesh
        self._run(lambda: orientation(mesh, up=up, front=front).to_dict(), self._got_frame)

    def _got_frame(self, ok: bool, value) -> None:
        if not ok:
            self.error = value
            self.frame_label.setText(f"could not orient: {value}")
            return
        self.frame = value
        f = value
        self.frame_label.setText(
            f"up ({', '.join(f'{x:.3f}' for x in f['up'])}) — {f['up_source']}\n"
            f"front ({', '.join(f'{x:.3f}' for x in f['front'])}) — {f['front_source']}")
        if self.plotter is not None:
            show_frame(self.plotter, f, 0.8 * max(f["extent"]))
            self.plotter.render()
        self.frame_changed.emit(f)
        self.update_preview()

    def flip_up(self) -> None:
        """Turn the object upside down: up reversed, the front kept."""
        if self.frame is None:
            return
        self._up = -np.asarray(self.frame["up"])
        self._front = np.asarray(self.frame["front"])
        self._propose()

    def rotate_front(self) -> None:
        """Turn the front by 90° about up: the side on the front's right becomes the front."""
        if self.frame is None:
            return
        self._up = np.asarray(self.frame["up"])
        self._front = np.asarray(self.frame["right"])
        self._propose()

    def reset_frame(self) -> None:
        """Back to the proposed frame."""
        self._up = self._front = None
        self._propose()

    # --- options and preview -------------------------------------------------------------
    def checked_layers(self) -> list[str]:
        """The checked layers' array names, in list order."""
        return [self.layers.item(i).data(Qt.UserRole) for i in range(self.layers.count())
                if self.layers.item(i).checkState() == Qt.Checked]

    def options(self) -> dict:
        """The keyword arguments of :func:`stelaevis.plate` chosen in the dialog."""
        f = self.frame or {}
        return {"layers": self.checked_layers(), "views": self.views.currentText(),
                "scale": float(self.scale.currentData()), "paper": self.paper.currentText(),
                "dpi": float(self.dpi.value()), "lines": self.lines.isChecked(),
                "up": f.get("up"), "front": f.get("front"), "name": self.name.text() or None,
                "path": self.path.text()}

    def update_preview(self) -> None:
        """Render the first sheet at a low DPI (missing layers previewed as shade)."""
        if self.frame is None:
            return
        o = self.options()
        present = [x for x in o["layers"] if x == "shade" or x in self.mesh.point_data.keys()]
        layers = present[:1] or ["shade"]
        mesh = self.mesh
        plate_fn = services._fn("plate")

        def job():
            p = plate_fn(mesh, layers=layers, views=o["views"], scale=o["scale"],
                         paper=o["paper"], dpi=PREVIEW_DPI, up=o["up"], front=o["front"],
                         name=o["name"])
            return p, sheet_image(p, 0, PREVIEW_DPI)

        self.info.setText("rendering the preview…")
        self._run(job, self._got_preview)

    def _got_preview(self, ok: bool, value) -> None:
        if not ok:
            self.error = value
            self.info.setText(f"no preview: {value}")
            self.preview_ready.emit()
            return
        self.error = None
        self.plate, img = value
        pix = rgb_pixmap(img)
        self.preview.setPixmap(pix.scaled(self.preview.size(), Qt.KeepAspectRatio,
                                          Qt.SmoothTransformation))
        p = self.plate
        self.info.setText(f"{len(p.views)} views at {p.scale_label} on "
                          f"{len(p.pages)} {p.paper} {p.orientation} sheet(s) per layer "
                          f"({p.arrangement}); pixel {25.4 / self.dpi.value() / p.scale:.3g} mm "
                          f"at {self.dpi.value():g} dpi")
        self.preview_ready.emit()

    # --- plumbing --------------------------------------------------------------------------
    def _run(self, fn, slot) -> None:
        job = PreviewJob(fn, self)
        job.result.connect(slot)
        self._jobs.append(job)
        job.start()

    def wait(self, ms: int = 60000) -> None:
        """Wait for the dialog's background jobs (tests, closing)."""
        for job in list(self._jobs):
            job.wait(ms)

    def _cleanup(self) -> None:
        self.wait()
        if self.plotter is not None:
            show_frame(self.plotter, None, 1.0)
            self.plotter.render()

    def _browse(self) -> None:
        p, _ = QFileDialog.getSaveFileName(self, "Plate file", self.path.text(),
                                           "PDF (*.pdf);;SVG (*.svg);;TIFF (*.tif)")
        if p:
            self.path.setText(p)


def export_plate(ctrl, mesh, options: dict) -> None:
    """Write the plate on the controller's worker (progress, cancel, errors as dialogs)."""
    o = dict(options)
    path = o.pop("path")
    plate_fn = services._fn("plate")

    def job(progress):
        p = plate_fn(mesh, **o, progress=progress)
        return p.save(path, overwrite=True)   # the file dialog asked before replacing

    def done(written):
        ctrl.last_export = written
        ctrl.exported.emit(written)
        ctrl.status.emit(f"wrote {len(written)} plate files next to {path}")

    ctrl._start(job, "Plate", done)   # the controller's one worker queue


def open_plate_dialog(win) -> PlateDialog | None:
    """The main window's File ▸ Plate… action: the dialog, then the export."""
    ctrl = win.ctrl
    if not ctrl.doc.is_open:
        return None
    mesh = ctrl.doc.surface_mesh()
    import pyvista as pv

    full = pv.PolyData()
    full.shallow_copy(mesh)
    for _label, array in ctrl.layer_arrays():
        try:
            full.point_data[array] = ctrl._mesh_with_layer(array).point_data[array]
        except (ValueError, KeyError):
            continue
    stem = os.path.splitext(os.path.basename(ctrl.doc.path))[0] if ctrl.doc.path else "object"
    folder = os.path.dirname(ctrl.doc.path) if ctrl.doc.path else os.getcwd()
    dlg = PlateDialog(full, ctrl.layer_arrays(), os.path.join(folder, stem + "_plate.pdf"),
                      stem, plotter=win.plotter, parent=win)
    win._plate_dialog = dlg          # reachable by tests while it is open
    if dlg.exec() == QDialog.Accepted:
        export_plate(ctrl, full, dlg.options())
    return dlg
