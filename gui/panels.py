"""Dockable panels: processing, layers, light, measurements, validation report.

Each panel shows a model and turns user input into calls on the controller; none holds state of
its own beyond the widgets.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, Qt, Signal
from PySide6.QtGui import QFontDatabase, QTextOption
from PySide6.QtWidgets import (
    QAbstractItemView,
    QButtonGroup,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QSlider,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from stelaevis.gui import operations, services
from stelaevis.gui.models import ORIGINAL, Document, Measurements

COLORMAPS = ("gray", "bone", "viridis", "cividis", "coolwarm", "RdBu", "copper", "magma")


#: the registry's groups in plain words, with the papers they come from (tooltips)
PLAIN_GROUPS = {
    "Occlusion": ("Shading by enclosure (occlusion)",
                  "How enclosed each point is: carvings are darker. After 'Documenting carved "
                  "stones from 3D models. Part II – Ambient occlusion to reveal carved parts' "
                  "(J. Cultural Heritage 2021)"),
    "D.o.R.": ("Curvature, lines and enhancement",
               "The D.o.R. system of Gilboa, Tal, Shimshoni and Kolomenkin (J. Archaeol. Sci. "
               "40, 2013) and the papers under it: curvature colouring, relief edges, "
               "enhancement"),
    "Relief": ("Relief", "Relief extraction and sherd axes"),
}


def format_seconds(s: float) -> str:
    """``"40 s"``, ``"3 min"``, ``"1 h 5 min"``: a remaining time in words."""
    s = max(float(s), 0.0)
    if s < 90:
        return f"{max(int(round(s)), 1)} s"
    m = int(round(s / 60))
    return f"{m} min" if m < 60 else f"{m // 60} h {m % 60} min"


class ParamField(QWidget):
    """One parameter editor built from a declared :class:`stelaevis.registry.Param`."""

    def __init__(self, param: operations.Param, parent=None):
        super().__init__(parent)
        self.param = param
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.auto: QCheckBox | None = None
        p = param
        if p.type == "bool":
            self.editor = QCheckBox()
        elif p.type == "choice":
            self.editor = QComboBox()
            self.editor.addItems([str(c) for c in p.choices])
        elif p.type in ("str", "vector", "any"):
            self.editor = QLineEdit()
        elif p.type == "int":
            self.editor = QSpinBox()
            self.editor.setRange(int(p.minimum if p.minimum is not None else -2**31 + 1),
                                 int(p.maximum if p.maximum is not None else 2**31 - 1))
        else:
            self.editor = QDoubleSpinBox()
            self.editor.setDecimals(p.decimals)
            self.editor.setRange(p.minimum if p.minimum is not None else -1e12,
                                 p.maximum if p.maximum is not None else 1e12)
            if p.step:
                self.editor.setSingleStep(p.step)
        if p.unit and hasattr(self.editor, "setSuffix"):
            self.editor.setSuffix(f" {p.unit}")
        lay.addWidget(self.editor, 1)
        if p.optional:
            self.auto = QCheckBox(p.none_label or "none")
            self.auto.toggled.connect(self._auto_toggled)
            lay.addWidget(self.auto)
        tip = p.tooltip + (f"  [{p.unit}]" if p.unit else "")
        self.setToolTip(tip)
        self.editor.setToolTip(tip)
        self.set_value(p.default)

    def _auto_toggled(self, on: bool) -> None:
        ed = self.editor
        ed.setEnabled(not on)
        if not hasattr(ed, "setSpecialValueText"):
            return
        if on:              # show the word, not a meaningless number
            ed.setSpecialValueText(self.param.none_label or "auto")
            ed.setValue(ed.minimum())
        else:
            ed.setSpecialValueText("")
            if ed.value() == ed.minimum() and self.param.suggest is not None:
                ed.setValue(self.param.suggest)

    def set_value(self, value) -> None:
        p = self.param
        if self.auto is not None:
            self.auto.setChecked(value is None)
            self._auto_toggled(value is None)
        if value is None:
            return
        if p.type == "bool":
            self.editor.setChecked(bool(value))
        elif p.type == "choice":
            self.editor.setCurrentText(str(value))
        elif isinstance(self.editor, QLineEdit):
            self.editor.setText(",".join(map(str, value)) if isinstance(value, (list, tuple))
                                else str(value))
        else:
            self.editor.setValue(value)

    def value(self):
        p = self.param
        if self.auto is not None and self.auto.isChecked():
            return None
        if p.type == "bool":
            return self.editor.isChecked()
        if p.type == "choice":
            return self.editor.currentText()
        if isinstance(self.editor, QLineEdit):
            text = self.editor.text()
            return text.split(",") if p.type == "vector" else text
        return self.editor.value()


class ProcessingPanel(QWidget):
    """Choose an operation, set its parameters (mm, tooltips, paper defaults), run, cancel."""

    run_requested = Signal(str, dict)
    cancel_requested = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.fields: dict[str, ParamField] = {}
        self._available: dict[str, tuple[bool, str]] = {}
        v = QVBoxLayout(self)
        self.combo = QComboBox()
        for group, ops in operations.groups().items():
            plain, papers = PLAIN_GROUPS.get(group, (group, ""))
            self.combo.addItem(f"— {plain} —")
            idx = self.combo.count() - 1
            self.combo.model().item(idx).setEnabled(False)
            if papers:
                self.combo.setItemData(idx, papers, Qt.ToolTipRole)
            for op in ops:
                ok, why = services.operation_available(op)
                self._available[op.id] = (ok, why)
                self.combo.addItem(op.label if ok else f"{op.label} (unavailable)", op.id)
                self.combo.setItemData(self.combo.count() - 1, op.description if ok else why,
                                       Qt.ToolTipRole)
        v.addWidget(self.combo)
        self.description = QLabel()
        self.description.setWordWrap(True)
        self.description.setStyleSheet("color: #444;")
        v.addWidget(self.description)
        self.form_box = QGroupBox("Parameters")
        self.form = QFormLayout(self.form_box)
        v.addWidget(self.form_box)
        self.target = QLabel()
        self.target.setWordWrap(True)
        self.target.setStyleSheet("color: #555;")
        v.addWidget(self.target)
        row = QHBoxLayout()
        self.defaults_button = QPushButton("Defaults")
        self.defaults_button.setToolTip("Reset the parameters to the defaults of the papers "
                                        "the methods come from")
        self.run_button = QPushButton("Run")
        self.run_button.setDefault(True)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.setToolTip("Stop the computation at its next chunk")
        row.addWidget(self.defaults_button)
        row.addStretch(1)
        row.addWidget(self.run_button)
        row.addWidget(self.cancel_button)
        v.addLayout(row)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setValue(0)
        self.progress.setFormat("idle")
        self.progress.setTextVisible(True)
        v.addWidget(self.progress)
        v.addStretch(1)
        self.combo.currentIndexChanged.connect(self._changed)
        self.run_button.clicked.connect(self._run)
        self.cancel_button.clicked.connect(self.cancel_requested)
        self.defaults_button.clicked.connect(self.reset_defaults)
        self.busy = False
        self.has_mesh = False
        self.select("vo")

    # --- selection and form -----------------------------------------------------------------
    @property
    def operation(self) -> operations.Operation | None:
        """The chosen operation, its length ranges following the open mesh's size."""
        op_id = self.combo.currentData()
        if not op_id:
            return None
        op = operations.get(op_id)
        return op.for_size(*self.mesh_size) if self.mesh_size else op

    mesh_size: tuple[float, float] | None = None

    def set_mesh_size(self, diagonal_mm: float | None, mean_edge_mm: float | None) -> None:
        """Make the length boxes' ranges follow the open mesh (the values typed are kept)."""
        size = (float(diagonal_mm), float(mean_edge_mm)) \
            if diagonal_mm and mean_edge_mm else None
        if size == self.mesh_size:
            return
        kept = self.values()
        self.mesh_size = size
        self._changed()
        for name, value in kept.items():
            if name in self.fields:
                self.fields[name].set_value(value)

    def select(self, op_id: str) -> None:
        idx = self.combo.findData(op_id)
        if idx < 0:
            raise KeyError(op_id)
        self.combo.setCurrentIndex(idx)
        self._changed()

    def _changed(self, *_):
        op = self.operation
        while self.form.rowCount():
            self.form.removeRow(0)
        self.fields.clear()
        if op is None:
            return
        ok, why = self._available.get(op.id, (True, ""))
        self.description.setText(op.description if ok else f"{op.description}\n\n{why}")
        for p in op.params:
            f = ParamField(p)
            label = QLabel(p.label)
            label.setToolTip(f.toolTip())
            self.form.addRow(label, f)
            self.fields[p.name] = f
        for f in self.fields.values():
            self._link_needs(f)
        if not op.params:
            self.form.addRow(QLabel("No parameters."))
        self._update_buttons()

    def _link_needs(self, field: ParamField) -> None:
        # a parameter that matters only while an optional one has a value (Param.needs)
        other = self.fields.get(field.param.needs) if field.param.needs else None
        if other is None or other.auto is None:
            return
        label = self.form.labelForField(field)

        def follow(none: bool) -> None:
            field.setEnabled(not none)
            if label is not None:
                label.setEnabled(not none)

        other.auto.toggled.connect(follow)
        follow(other.auto.isChecked())

    def reset_defaults(self) -> None:
        op = self.operation
        if op is None:
            return
        for name, value in op.defaults().items():
            self.fields[name].set_value(value)

    def set_values(self, values: dict) -> None:
        for name, value in values.items():
            self.fields[name].set_value(value)

    def values(self) -> dict:
        return {name: f.value() for name, f in self.fields.items()}

    def _run(self) -> None:
        op = self.operation
        if op is not None:
            self.run_requested.emit(op.id, self.values())

    def set_target(self, text: str) -> None:
        self.target.setText(text)

    # --- state ------------------------------------------------------------------------------
    def set_busy(self, busy: bool, label: str = "") -> None:
        self.busy = busy
        self.cancel_button.setEnabled(busy)
        if busy:
            self.progress.setValue(0)
            self.progress.setFormat(f"{label}: %p%")
        self._update_buttons()

    def set_has_mesh(self, has: bool) -> None:
        self.has_mesh = has
        self._update_buttons()

    def _update_buttons(self) -> None:
        op = self.operation
        ok, why = self._available.get(op.id, (True, "")) if op else (False, "")
        self.run_button.setEnabled(bool(op) and ok and self.has_mesh and not self.busy)
        if not ok:
            self.run_button.setToolTip(why)
        elif not self.has_mesh:
            self.run_button.setToolTip("Open a mesh first (File ▸ Open)")
        else:
            self.run_button.setToolTip("Run on a worker thread; the window stays responsive")

    def show_progress(self, fraction: float, message: str, eta: float | None = None) -> None:
        """The bar at ``fraction``, with what runs and, past 2 s, about how long is left."""
        self.progress.setValue(int(round(1000 * min(max(fraction, 0.0), 1.0))))
        left = "" if eta is None else f" — about {format_seconds(eta)} left"
        self.progress.setFormat(f"{message}: %p%{left}" if message else f"%p%{left}")

    def show_ended(self, status: str, label: str = "") -> None:
        self.set_busy(False)
        word = {"ok": "done", "cancelled": "cancelled", "failed": "failed"}.get(status, status)
        self.progress.setFormat(f"{label}: {word}" if label else word)
        if status == "ok":
            self.progress.setValue(1000)


class LayersPanel(QWidget):
    """The layers of the document: switch, show line overlays, restyle, remove."""

    def __init__(self, document: Document, parent=None):
        super().__init__(parent)
        self.doc = document
        v = QVBoxLayout(self)
        v.addWidget(QLabel("Surface"))
        self.surface = QComboBox()
        self.surface.setToolTip("The surface that is shown and that new operations run on "
                                "(the original mesh or an enhanced one)")
        v.addWidget(self.surface)
        v.addWidget(QLabel("Layers (click a scalar layer to show it; tick lines to overlay)"))
        self.list = QListWidget()
        self.list.setSelectionMode(QAbstractItemView.SingleSelection)
        v.addWidget(self.list, 1)
        box = QGroupBox("Style of the shown layer")
        form = QFormLayout(box)
        self.cmap = QComboBox()
        self.cmap.addItems(COLORMAPS)
        self.low = QDoubleSpinBox()
        self.high = QDoubleSpinBox()
        for w, val in ((self.low, 10.0), (self.high, 90.0)):
            w.setRange(0.0, 100.0)
            w.setDecimals(1)
            w.setSuffix(" %")
            w.setValue(val)
            w.setSingleStep(5.0)
        self.low.setToolTip("Values below this percentile are drawn black (10 %, as in "
                            "'Documenting carved stones from 3D models. Part II', J. Cult. "
                            "Heritage 2021)")
        self.high.setToolTip("Values above this percentile are drawn white (90 %, as in "
                             "'Documenting carved stones from 3D models. Part II')")
        self.invert = QCheckBox("Invert (carvings light)")
        self.opacity = QDoubleSpinBox()
        self.opacity.setRange(0.05, 1.0)
        self.opacity.setSingleStep(0.1)
        self.opacity.setDecimals(2)
        self.opacity.setValue(1.0)
        self.opacity.setToolTip("1 = opaque; lower values show what lies behind")
        self.array = QComboBox()
        self.array.setToolTip("What the layer shows: its main result, or another of its "
                              "arrays (e.g. the relief mask or the regions of a relief "
                              "extraction)")
        form.addRow("Shows", self.array)
        form.addRow("Colour map", self.cmap)
        form.addRow("Clip low", self.low)
        form.addRow("Clip high", self.high)
        form.addRow("Opacity", self.opacity)
        form.addRow(self.invert)
        v.addWidget(box)
        self.style_box = box
        self.details = QPlainTextEdit()
        self.details.setReadOnly(True)
        self.details.setMaximumHeight(130)
        self.details.setPlaceholderText("Parameters and figures of the selected layer")
        v.addWidget(self.details)
        row = QHBoxLayout()
        self.up_button = QPushButton("Move up")
        self.up_button.setToolTip("Move the selected layer up the list (line layers are "
                                  "drawn in the list's order; projects keep it)")
        self.down_button = QPushButton("Move down")
        self.down_button.setToolTip("Move the selected layer down the list")
        self.remove_button = QPushButton("Remove layer")
        for b in (self.up_button, self.down_button, self.remove_button):
            row.addWidget(b)
        v.addLayout(row)
        self.up_button.clicked.connect(lambda: self.move_selected(-1))
        self.down_button.clicked.connect(lambda: self.move_selected(1))
        self._updating = False
        self.list.itemClicked.connect(self._clicked)
        self.list.itemChanged.connect(self._item_changed)
        self.surface.currentIndexChanged.connect(self._surface_changed)
        self.cmap.currentTextChanged.connect(self._style_changed)
        self.low.valueChanged.connect(self._style_changed)
        self.high.valueChanged.connect(self._style_changed)
        self.invert.toggled.connect(self._style_changed)
        self.opacity.valueChanged.connect(self._style_changed)
        self.array.currentTextChanged.connect(self._array_changed)
        self.remove_button.clicked.connect(self._remove)
        self.rename_hint = "Double-click a layer to rename it"
        document.subscribe(lambda e, p: self.refresh())
        self.refresh()

    def refresh(self) -> None:
        self._updating = True
        try:
            doc = self.doc
            self.surface.clear()
            self.surface.addItem("Original mesh", ORIGINAL)
            for lay in doc.layers:
                if lay.kind == "surface":
                    self.surface.addItem(lay.name, lay.id)
            self.surface.setCurrentIndex(max(self.surface.findData(doc.active_surface), 0))
            self.list.clear()
            plain = QListWidgetItem("Plain surface (no layer)")
            plain.setData(Qt.UserRole, None)
            self.list.addItem(plain)
            if doc.active is None:
                plain.setSelected(True)
            names = {ORIGINAL: "original mesh"}
            names.update({x.id: x.name for x in doc.layers if x.kind == "surface"})
            for lay in doc.layers:
                if lay.kind == "surface":
                    continue
                where = "" if lay.surface == doc.active_surface else \
                    f"  (on {names.get(lay.surface, lay.surface)})"
                it = QListWidgetItem(f"{lay.name}  [{lay.array or lay.kind}]{where}")
                it.setData(Qt.UserRole, lay.id)
                it.setFlags(it.flags() | Qt.ItemIsEditable)
                it.setToolTip(services.to_json({"operation": lay.operation,
                                                "parameters": lay.params})
                              + "\n(double-click to rename)")
                if lay.kind == "lines":
                    it.setFlags(it.flags() | Qt.ItemIsUserCheckable)
                    it.setCheckState(Qt.Checked if lay.visible else Qt.Unchecked)
                self.list.addItem(it)
                if lay.id == doc.active:
                    it.setSelected(True)
            self._load_style()
        finally:
            self._updating = False

    def show_details(self, lay) -> None:
        if lay is None:
            self.details.setPlainText("")
            return
        lines = [lay.name, f"operation: {lay.operation}"]
        lines += [f"  {k} = {'auto' if v is None else v}" for k, v in lay.params.items()]
        for k, v in lay.info.get("summary", {}).items():
            if isinstance(v, float):
                v = f"{v:.4g}"
            elif isinstance(v, list):
                v = "(" + ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x)
                                    for x in v) + ")"
            lines.append(f"{k}: {v}")
        self.details.setPlainText("\n".join(lines))

    def _load_style(self) -> None:
        lay = self.doc.layer(self.doc.active) if self.doc.active else None
        if lay is None and self.doc.active_surface != ORIGINAL:
            self.show_details(self.doc.layer(self.doc.active_surface))
        else:
            self.show_details(lay)
        self.style_box.setEnabled(lay is not None)
        self.remove_button.setEnabled(bool(self.doc.layers))
        if lay is None:
            return
        self.cmap.setCurrentText(lay.style.cmap)
        self.opacity.setValue(lay.style.opacity)
        self.array.clear()
        if lay.data is not None:
            n = lay.data.n_points
            for name in lay.data.point_data.keys():
                a = lay.data.point_data[name]
                if len(a) == n and (a.ndim == 1 or name == lay.array):
                    self.array.addItem(name)
        self.array.setCurrentText(lay.array or "")
        self.low.setValue(100 * lay.style.clip[0])
        self.high.setValue(100 * lay.style.clip[1])
        self.invert.setChecked(lay.style.invert)

    def _clicked(self, item: QListWidgetItem) -> None:
        layer_id = item.data(Qt.UserRole)
        if layer_id is None:
            self.doc.set_active(None)
            return
        lay = self.doc.layer(layer_id)
        if lay.kind == "scalar":
            self.doc.set_active(layer_id)
        else:
            self.show_details(lay)

    def _item_changed(self, item: QListWidgetItem) -> None:
        if self._updating:
            return
        layer_id = item.data(Qt.UserRole)
        if layer_id is None:
            return
        lay = self.doc.layer(layer_id)
        name = item.text().split("  [")[0].strip()
        if name and name != lay.name:         # renamed in place (double-click)
            self.doc.rename_layer(layer_id, name)
            return
        if lay.kind == "lines":
            self.doc.set_visible(layer_id, item.checkState() == Qt.Checked)

    def _array_changed(self, name: str) -> None:
        if self._updating or self.doc.active is None or not name:
            return
        if name != self.doc.layer(self.doc.active).array:
            self.doc.show_array(self.doc.active, name)

    def _surface_changed(self, *_):
        if self._updating:
            return
        sid = self.surface.currentData()
        if sid is not None and sid != self.doc.active_surface:
            self.doc.set_active_surface(sid)

    def _style_changed(self, *_):
        if self._updating or self.doc.active is None:
            return
        low, high = self.low.value() / 100, self.high.value() / 100
        if high <= low:
            return
        self.doc.set_style(self.doc.active, cmap=self.cmap.currentText(), clip=(low, high),
                           invert=self.invert.isChecked(), opacity=self.opacity.value())

    def move_selected(self, step: int) -> None:
        """Move the selected layer ``step`` places (the Move up / Move down buttons)."""
        items = self.list.selectedItems()
        layer_id = items[0].data(Qt.UserRole) if items else None
        if layer_id is None or not self.doc.move_layer(layer_id, step):
            return
        for i in range(self.list.count()):       # keep it selected after the refresh
            it = self.list.item(i)
            it.setSelected(it.data(Qt.UserRole) == layer_id)

    def _remove(self) -> None:
        items = self.list.selectedItems()
        layer_id = items[0].data(Qt.UserRole) if items else None
        if layer_id is None and self.doc.active_surface != ORIGINAL:
            layer_id = self.doc.active_surface
        if layer_id is not None:
            self.doc.remove_layer(layer_id)


class LightPanel(QWidget):
    """Raking light: azimuth and elevation sliders (degrees)."""

    changed = Signal(float, float, bool)

    def __init__(self, azimuth: float = 45.0, elevation: float = 20.0, parent=None):
        super().__init__(parent)
        form = QFormLayout(self)
        self.raking = QCheckBox("Raking light (off: headlight)")
        self.raking.setChecked(True)
        self.azimuth = QSlider(Qt.Horizontal)
        self.azimuth.setRange(0, 359)
        self.azimuth.setValue(int(azimuth))
        self.azimuth.setToolTip("Direction the light comes from, around the view axis "
                                "(0° = right, 90° = top of the screen)")
        self.elevation = QSlider(Qt.Horizontal)
        self.elevation.setRange(1, 90)
        self.elevation.setValue(int(elevation))
        self.elevation.setToolTip("Height of the light above the viewed surface "
                                  "(5-20° rakes across carvings, 90° = head-on)")
        self.az_label = QLabel()
        self.el_label = QLabel()
        form.addRow(self.raking)
        form.addRow("Azimuth", self.azimuth)
        form.addRow("", self.az_label)
        form.addRow("Elevation", self.elevation)
        form.addRow("", self.el_label)
        self.azimuth.valueChanged.connect(self._emit)
        self.elevation.valueChanged.connect(self._emit)
        self.raking.toggled.connect(self._emit)
        self._labels()

    def set_angles(self, azimuth: float, elevation: float, *, raking: bool = True) -> None:
        """Move the sliders to a light without emitting ``changed`` (the caller sets the light).

        The sliders hold whole degrees; the labels show the exact angles.
        """
        for w in (self.azimuth, self.elevation, self.raking):
            w.blockSignals(True)
        self.azimuth.setValue(int(round(azimuth)) % 360)
        self.elevation.setValue(int(round(elevation)))
        self.raking.setChecked(bool(raking))
        for w in (self.azimuth, self.elevation, self.raking):
            w.blockSignals(False)
        self.azimuth.setEnabled(bool(raking))
        self.elevation.setEnabled(bool(raking))
        self.az_label.setText(f"{azimuth:.1f}°")
        self.el_label.setText(f"{elevation:.1f}°")

    def _labels(self) -> None:
        self.az_label.setText(f"{self.azimuth.value()}°")
        self.el_label.setText(f"{self.elevation.value()}°")

    def _emit(self, *_):
        self._labels()
        on = self.raking.isChecked()
        self.azimuth.setEnabled(on)
        self.elevation.setEnabled(on)
        self.changed.emit(float(self.azimuth.value()), float(self.elevation.value()), on)


class MeasurePanel(QWidget):
    """Pick modes, region brush, measurement table and its export."""

    mode_changed = Signal(str)
    measure_region = Signal()
    measure_volume = Signal()
    clear_requested = Signal()
    export_requested = Signal()

    MODES = (("navigate", "Navigate"), ("distance", "Distance"), ("brush", "Region brush"),
             ("section", "Section line"))

    def __init__(self, measurements: Measurements, parent=None):
        super().__init__(parent)
        self.meas = measurements
        v = QVBoxLayout(self)
        row = QHBoxLayout()
        self.mode_group = QButtonGroup(self)
        self.mode_buttons: dict[str, QPushButton] = {}
        tips = {
            "navigate": "Rotate, pan and zoom; clicks pick nothing",
            "distance": "Click two points: Euclidean and geodesic distance, path drawn",
            "brush": "Click to paint a region with a sphere brush (radius below)",
            "section": "Click two points: section through them along the view direction",
        }
        for mode, label in self.MODES:
            b = QPushButton(label)
            b.setCheckable(True)
            b.setToolTip(tips[mode])
            self.mode_group.addButton(b)
            self.mode_buttons[mode] = b
            row.addWidget(b)
            b.clicked.connect(lambda _=False, m=mode: self.mode_changed.emit(m))
        self.mode_buttons["navigate"].setChecked(True)
        v.addLayout(row)
        form = QFormLayout()
        self.brush = QDoubleSpinBox()
        self.brush.setRange(0.05, 1000.0)
        self.brush.setValue(5.0)
        self.brush.setSuffix(" mm")
        self.brush.setToolTip("Radius of the sphere brush in mm")
        form.addRow("Brush radius", self.brush)
        v.addLayout(form)
        self.region_label = QLabel("No region selected.")
        v.addWidget(self.region_label)
        row2 = QHBoxLayout()
        self.region_button = QPushButton("Measure region")
        self.region_button.setToolTip("Area, carving volume and depth of the painted region")
        self.volume_button = QPushButton("Volume (closed mesh)")
        self.volume_button.setToolTip("Volume enclosed by the mesh; refused if it is open")
        self.clear_button = QPushButton("Clear")
        row2.addWidget(self.region_button)
        row2.addWidget(self.volume_button)
        row2.addWidget(self.clear_button)
        v.addLayout(row2)
        self.table = QTableWidget(0, 4)
        self.table.setHorizontalHeaderLabels(["Quantity", "Value", "Unit", "Method"])
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeToContents)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setEditTriggers(QAbstractItemView.NoEditTriggers)
        v.addWidget(self.table, 1)
        self.export_button = QPushButton("Export table (CSV / JSON)…")
        v.addWidget(self.export_button)
        self.region_button.clicked.connect(self.measure_region)
        self.volume_button.clicked.connect(self.measure_volume)
        self.clear_button.clicked.connect(self.clear_requested)
        self.export_button.clicked.connect(self.export_requested)
        measurements.subscribe(self._on_model)

    def set_mode(self, mode: str) -> None:
        btn = self.mode_buttons.get(mode)
        if btn is not None:
            btn.setChecked(True)
        else:                       # a mode of another tool (Rescale's two points)
            group = self.mode_buttons["navigate"].group()
            if group is not None:
                group.setExclusive(False)
                for b in self.mode_buttons.values():
                    b.setChecked(False)
                group.setExclusive(True)

    def _on_model(self, event, payload) -> None:
        if event == "region_changed":
            info = self.meas.region_info
            n = info.get("vertices", 0)
            self.region_label.setText(f"Region: {n} vertices selected." if n else
                                      "No region selected.")
            return
        if event in ("added", "removed", "cleared"):
            self.refresh()

    def refresh(self) -> None:
        self.table.setRowCount(0)
        for rec in self.meas.records:
            d = services.record_dict(rec)
            row = self.table.rowCount()
            self.table.insertRow(row)
            cells = services.record_row(rec)
            for col, c in enumerate(cells):
                item = QTableWidgetItem(c)
                item.setToolTip(cells[3] + "\n" + services.to_json(d.get("inputs", {})))
                self.table.setItem(row, col, item)


class ReportPanel(QWidget):
    """The validation report of the opened mesh, with the Clean action."""

    clean_requested = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        v = QVBoxLayout(self)
        self.text = QPlainTextEdit()
        self.text.setReadOnly(True)
        self.text.setFont(QFontDatabase.systemFont(QFontDatabase.FixedFont))  # a table
        # long values (the file's path, the non-manifold counts' explanations) wrap: no
        # horizontal scrolling at any width
        self.text.setLineWrapMode(QPlainTextEdit.WidgetWidth)
        self.text.setWordWrapMode(QTextOption.WrapAtWordBoundaryOrAnywhere)
        self.text.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self._raw = "Open a mesh (File ▸ Open, drag and drop, or a recent file)."
        self._cols, self._shown = 0, None      # the wrapping last shown (width, text)
        self.text.setPlainText(self._raw)
        self.text.viewport().installEventFilter(self)
        v.addWidget(self.text, 1)
        self.clean_button = QPushButton("Clean mesh")
        self.clean_button.setToolTip("Remove duplicate vertices, degenerate faces and unused "
                                     "points, fix orientation (stelaevis.clean)")
        self.clean_button.setEnabled(False)
        v.addWidget(self.clean_button)
        self.clean_button.clicked.connect(self.clean_requested)

    def show_report(self, text: str, advice: str, can_clean: bool) -> None:
        """The report, and under it ``advice`` about Clean (``""``: none)."""
        if advice:
            text += "\n\n" + advice
        self._raw = text
        self._rewrap()
        self.clean_button.setEnabled(can_clean)

    def eventFilter(self, obj, event) -> bool:
        if event.type() == QEvent.Resize:
            self._rewrap()
        return False

    def _rewrap(self) -> None:
        """Wrap the report's long values under their column (a hanging indent)."""
        import re
        import textwrap

        char = max(self.text.fontMetrics().horizontalAdvance("M" * 10) / 10.0, 1.0)
        margin = 2 * self.text.document().documentMargin() + 4
        # a column to spare: the widget's own wrapping must never be needed
        cols = max(24, int((self.text.viewport().width() - margin) // char) - 1)
        if (cols, self._raw) == (self._cols, self._shown):
            return
        out = []
        for line in self._raw.splitlines():
            m = re.match(r"^(\S.*?\s{2,})\S", line)
            indent = len(m.group(1)) if m and len(m.group(1)) < cols - 12 else 2
            out += textwrap.wrap(line, cols, subsequent_indent=" " * indent,
                                 break_on_hyphens=False) or [""]
        self._cols, self._shown = cols, self._raw
        self.text.setPlainText("\n".join(out))
