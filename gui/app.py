"""``stelaevis-gui [FILE]``: the main window composes the viewer, the panels and the menus.

The window holds no state and no maths: the models live in :class:`Controller`, the drawing in
:class:`Viewer`, each panel observes a model.
"""

from __future__ import annotations

import os

os.environ["QT_API"] = "pyside6"  # before pyvistaqt is imported (also in __init__)

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402

from PySide6.QtCore import QSettings, Qt, QTimer  # noqa: E402
from PySide6.QtGui import QAction, QKeySequence  # noqa: E402
from PySide6.QtWidgets import (  # noqa: E402
    QApplication,
    QDialog,
    QDockWidget,
    QFileDialog,
    QInputDialog,
    QLabel,
    QMessageBox,
    QProgressBar,
    QPushButton,
    QTabWidget,
)
from pyvistaqt import MainWindow, QtInteractor  # noqa: E402

from stelaevis.gui import rollout_dialog, services  # noqa: E402
from stelaevis.gui.controller import Controller  # noqa: E402
from stelaevis.gui.dialogs import (  # noqa: E402
    ErrorReporter,
    ProjectionDialog,
    RescaleDialog,
    UnitsDialog,
)
from stelaevis.gui.panels import (  # noqa: E402
    LayersPanel,
    LightPanel,
    MeasurePanel,
    ProcessingPanel,
    ReportPanel,
)
from stelaevis.gui.relight_panel import LightFollower, RelightPanel, light_tab  # noqa: E402
from stelaevis.gui.section_panel import SectionPanel  # noqa: E402
from stelaevis.gui.viewer import Viewer  # noqa: E402

MESH_FILTER = "Meshes (*.ply *.obj *.stl *.off *.vtp *.vtk *.vtu *.glb *.gltf);;All files (*)"
PROJECT_FILTER = "stelaevis projects (*.stelaevis.json);;JSON (*.json)"
MAX_RECENT = 8


class StelaevisWindow(MainWindow):
    """Viewer in the centre; processing, layers, light, measurements, report and section docks.

    ``auto_update``: pyvistaqt's timer that renders the scene every second whether anything
    changed or not (False: the default since 0.3.9). The viewer renders on every change it
    makes, and the GUI tests run without the timer. Measured 2026-12-18 (AMD EPYC 2-core
    machine, Xvfb and Mesa llvmpipe, 1100 x 750 window, a 1 M triangle plane shown, idle for
    5 s): with the timer 5 renders and 2.79 s of the GUI process's CPU, without it 0 and 0.00 s.
    """

    def __init__(self, settings: QSettings | None = None, *, auto_update: bool = False,
                 parent=None):
        super().__init__(parent)
        self.setWindowTitle("stelaevis")
        self.setAcceptDrops(True)
        self.settings = settings or QSettings("stelaevis", "stelaevis-gui")
        self.reporter = ErrorReporter(self)
        self.ctrl = Controller(self.reporter, self)
        self.ctrl.ask_units = self._ask_units
        self.plotter = QtInteractor(self, auto_update=auto_update)
        self.signal_close.connect(self.plotter.close)
        self.setCentralWidget(self.plotter.interactor)
        self.viewer = Viewer(self.plotter, self.ctrl.doc, self.ctrl.meas, self.ctrl.sections)
        self.viewer.on_pick = self.ctrl.pick
        self.ctrl.viewer = self.viewer
        self._build_panels()
        self._build_menus()
        self._build_toolbar()
        self._build_status()
        self._connect()
        self.resize(1400, 900)

    # --- composition -----------------------------------------------------------------------
    def _dock(self, widget, title: str, area, name: str) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(name)
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        return dock

    def _build_panels(self) -> None:
        self.processing = ProcessingPanel()
        self.layers = LayersPanel(self.ctrl.doc)
        self.light = LightPanel(self.viewer.azimuth, self.viewer.elevation)
        self.measure = MeasurePanel(self.ctrl.meas)
        self.report = ReportPanel()
        self.section = SectionPanel(self.ctrl.sections)
        left = QTabWidget()
        left.addTab(self.processing, "Processing")
        left.addTab(self.layers, "Layers")
        self.relight = RelightPanel(self.ctrl, self.viewer, self.light)
        self.light_follower = LightFollower(self.ctrl, self.viewer, self.light, parent=self)
        self.light_tab = light_tab(self.light, self.relight)
        left.addTab(self.light_tab, "Light")
        left.addTab(self.report, "Mesh report")
        self.left_tabs = left
        self.left_dock = self._dock(left, "Tools", Qt.LeftDockWidgetArea, "tools")
        self.measure_dock = self._dock(self.measure, "Measurements", Qt.RightDockWidgetArea,
                                       "measurements")
        self.section_dock = self._dock(self.section, "Cross-section profile",
                                       Qt.BottomDockWidgetArea, "section")
        # the 3-D view gets most of the width (docks at their contents' width)
        self.resizeDocks([self.left_dock, self.measure_dock], [330, 300], Qt.Horizontal)
        self.resizeDocks([self.section_dock], [300], Qt.Vertical)
        self.section_dock.hide()          # shown with the first section
        self.ctrl.sections.subscribe(
            lambda e, p: self.section_dock.show() if e == "added" else None)

    def _action(self, menu, text, slot, shortcut=None, tip="", feature=None) -> QAction:
        act = QAction(text, self)
        if shortcut:
            act.setShortcut(QKeySequence(shortcut))
        if tip:
            act.setStatusTip(tip)
            act.setToolTip(tip)
        act.triggered.connect(slot)
        if feature is not None:
            ok, why = services.feature(feature)
            if not ok:
                act.setEnabled(False)
                act.setToolTip(why)
                act.setStatusTip(why)
                act.setText(f"{text} (unavailable)")
        menu.addAction(act)
        return act

    def _build_menus(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        self._action(f, "&Open mesh…", self.open_dialog, QKeySequence.Open, feature="read")
        self.recent_menu = f.addMenu("Open &recent")
        self.samples_menu = f.addMenu("Open &sample")
        for name in ("stela_closed", "stela_open", "relief", "sherd"):
            self._action(self.samples_menu, name, lambda _=False, n=name:
                         self.ctrl.open_sample(n), feature="load_sample")
        f.addSeparator()
        self._action(f, "Open &project…", self.open_project_dialog)
        self._action(f, "Save project &as…", self.save_project_dialog, QKeySequence.Save)
        f.addSeparator()
        self._action(f, "Save &mesh (PLY/glTF/VTP)…", self.save_mesh_dialog, feature="write")
        self._action(f, "Save s&creenshot…", self.screenshot_dialog)
        self._action(f, "Save &line drawing (SVG)…", self.line_drawing_dialog,
                     feature="lines_to_svg")
        self._action(f, "Export ortho&graphic rasters…", self.projection_dialog,
                     feature="project")
        self._action(f, "&Plate… (views at a true scale: PDF/SVG/TIFF)", self.plate_dialog,
                     feature="plate")
        self._action(f, "&Tracing… (relief outlines at a true scale: SVG/PNG)",
                     self.tracing_dialog, feature="trace",
                     tip="Draw the outlines of the relief regions (or of a 0/1 mask layer) "
                         "in an orthographic view, with a scale bar and the provenance")
        self._action(f, "Export relief &table (CSV/JSON)…", self.relief_table_dialog)
        self._action(f, "Export sherd pro&file (SVG/CSV)…", self.sherd_profile_dialog)
        f.addSeparator()
        self._action(f, "&Quit", self.close, QKeySequence.Quit)
        e = mb.addMenu("&Edit")
        self.undo_action = self._action(e, "&Undo", self.ctrl.undo, QKeySequence.Undo,
                                        tip="Undo the last Clean, Rescale, Enhance or Remove")
        self.redo_action = self._action(e, "&Redo", self.ctrl.redo, QKeySequence.Redo,
                                        tip="Redo what was undone")
        self.ctrl.doc.subscribe(lambda ev, _p: self._history_changed())
        self._history_changed()
        m = mb.addMenu("&Mesh")
        self.clean_action = self._action(
            m, "&Clean", self.ctrl.clean_mesh, feature="clean",
            tip="Repair the mesh: merge duplicate vertices, remove degenerate and repeated "
                "faces, split non-manifold edges and vertices, orient the faces outward")
        self.rescale_action = self._action(m, "&Rescale…", self.rescale_dialog, feature="rescale",
                     tip="Fix a wrong unit: multiply by a factor, or scale from a known "
                         "distance (pick two points, type their true length)")
        self._action(m, "Show &report", lambda: self.left_tabs.setCurrentWidget(self.report))
        self._action(m, "R&ollout…", lambda: rollout_dialog.open_rollout(self), feature="rollout",
                     tip="Unroll the surface around its axis into true-scale rasters")
        meas = mb.addMenu("Mea&sure")
        for mode, label in MeasurePanel.MODES:
            self._action(meas, label, lambda _=False, md=mode: self.set_mode(md))
        meas.addSeparator()
        self._action(meas, "Measure &region", self.ctrl.measure_region,
                     feature="carving_volume")
        self._action(meas, "&Volume of the closed mesh", self.ctrl.measure_volume,
                     feature="volume")
        self._action(meas, "Section through a &plane…", self.section_plane_dialog,
                     feature="cross_section")
        self._action(meas, "&Export measurements…", self.export_measurements_dialog,
                     feature="save_measurements")
        v = mb.addMenu("&View")
        self._action(v, "Reset camera", lambda: (self.plotter.reset_camera(),
                                                 self.viewer.render()))
        for label, fn in (("Front (−Z)", self.plotter.view_xy), ("Top", self.plotter.view_xz),
                          ("Side", self.plotter.view_yz)):
            self._action(v, label, lambda _=False, fn=fn: (fn(), self.viewer.render()))
        v.addSeparator()
        self._action(v, "Save &viewpoint…", self.save_viewpoint_dialog,
                     tip="Name the current view; projects keep the named viewpoints")
        self.viewpoints_menu = v.addMenu("View&points")
        self.ctrl.viewpoints_changed.connect(self._refresh_viewpoints)
        self._refresh_viewpoints()
        v.addSeparator()
        for dock in (self.left_dock, self.measure_dock, self.section_dock):
            v.addAction(dock.toggleViewAction())
        self._refresh_recent()

    def save_viewpoint_dialog(self) -> None:
        """View ▸ Save viewpoint…: ask a name, keep the camera under it."""
        n = len(self.ctrl.viewpoints) + 1
        name, ok = QInputDialog.getText(self, "Save viewpoint", "Name of this view:",
                                        text=f"View {n}")
        if ok and name.strip():
            self.ctrl.save_viewpoint(name)

    def _refresh_viewpoints(self) -> None:
        m = self.viewpoints_menu
        m.clear()
        for name in self.ctrl.viewpoints:
            act = m.addAction(name)
            act.setToolTip(f"Go to the viewpoint {name!r}")
            act.triggered.connect(lambda _=False, n=name: self.ctrl.restore_viewpoint(n))
        if not self.ctrl.viewpoints:
            act = m.addAction("(none saved: View ▸ Save viewpoint…)")
            act.setEnabled(False)
        m.setEnabled(True)

    def _history_changed(self) -> None:
        doc = self.ctrl.doc
        for act, stack, word in ((self.undo_action, doc.undo_stack, "Undo"),
                                 (self.redo_action, doc.redo_stack, "Redo")):
            act.setEnabled(bool(stack))
            act.setText(f"&{word} {stack[-1][0]}" if stack else f"&{word}")

    def _build_toolbar(self) -> None:
        """The common actions, one click away."""
        from PySide6.QtWidgets import QStyle, QToolBar

        tb = QToolBar("Main", self)
        tb.setObjectName("main_toolbar")
        tb.setToolButtonStyle(Qt.ToolButtonTextBesideIcon)
        st = self.style()
        self.toolbar = tb
        self.toolbar_actions: dict[str, QAction] = {}

        def add(key, text, slot, icon=None, tip=""):
            act = QAction(text, self)
            if icon is not None:
                act.setIcon(st.standardIcon(icon))
            act.setToolTip(tip or text)
            act.triggered.connect(slot)
            tb.addAction(act)
            self.toolbar_actions[key] = act
            return act

        add("open", "Open", self.open_dialog, QStyle.SP_DialogOpenButton, "Open a mesh file")
        add("save", "Save project", self.save_project_dialog, QStyle.SP_DialogSaveButton,
            "Save the project (mesh, layers, measurements, camera)")
        tb.addSeparator()
        add("undo", "Undo", self.ctrl.undo, QStyle.SP_ArrowBack, "Undo the last change")
        add("redo", "Redo", self.ctrl.redo, QStyle.SP_ArrowForward, "Redo")
        tb.addSeparator()
        add("clean", "Clean", self.ctrl.clean_mesh, None, self.clean_action.toolTip())
        add("rescale", "Rescale", self.rescale_dialog, None, self.rescale_action.toolTip())
        tb.addSeparator()
        add("distance", "Distance", lambda: self.set_mode("distance"), None,
            "Measure a distance: click two points (straight line and along the surface)")
        add("navigate", "Navigate", lambda: self.set_mode("navigate"), None,
            "Rotate and zoom the view")
        add("reset", "Reset view", lambda: (self.plotter.reset_camera(), self.viewer.render()),
            QStyle.SP_BrowserReload, "Show the whole object")
        add("shot", "Screenshot", self.screenshot_dialog, None, "Save the view as PNG")
        self.addToolBar(Qt.TopToolBarArea, tb)

    def _build_status(self) -> None:
        sb = self.statusBar()
        self.status_label = QLabel("Ready. Open a mesh (File ▸ Open) or drop one here.")
        self.status_progress = QProgressBar()
        self.status_progress.setRange(0, 1000)
        self.status_progress.setMaximumWidth(220)
        self.status_progress.setVisible(False)
        self.status_cancel = QPushButton("Cancel")
        self.status_cancel.setToolTip("Stop the running computation or measurement")
        self.status_cancel.setVisible(False)
        self.status_cancel.clicked.connect(self.ctrl.cancel)
        self._progress_timer = QTimer(self)
        self._progress_timer.setSingleShot(True)
        self._progress_timer.timeout.connect(self._show_pending_progress)
        self._progress_pending: tuple[float, str] | None = None
        self._progress_shown_at = float("-inf")
        sb.addWidget(self.status_label, 1)
        sb.addPermanentWidget(self.status_progress)
        sb.addPermanentWidget(self.status_cancel)

    def _connect(self) -> None:
        c = self.ctrl
        self.processing.run_requested.connect(c.run_operation)
        self.processing.cancel_requested.connect(c.cancel)
        c.runner.started.connect(self._task_started)
        c.runner.progressed.connect(self._task_progress)
        c.runner.ended.connect(self._task_ended)
        c.status.connect(self.status_label.setText)
        c.opened.connect(self._opened)
        c.doc.subscribe(self._on_document)
        c.parameter_suggested.connect(self._take_suggestion)
        c.rescale_points.connect(self._rescale_points)
        self.light.changed.connect(self._light_changed)
        self.measure.mode_changed.connect(self.set_mode)
        self.measure.measure_region.connect(c.measure_region)
        self.measure.measure_volume.connect(c.measure_volume)
        self.measure.clear_requested.connect(self._clear_measurements)
        self.measure.export_requested.connect(self.export_measurements_dialog)
        self.measure.brush.valueChanged.connect(lambda r: setattr(c, "brush_radius", r))
        self.report.clean_requested.connect(c.clean_mesh)
        self.section.export_requested.connect(self.export_section_dialog)
        for btn, feat in ((self.measure.region_button, "carving_volume"),
                          (self.measure.volume_button, "volume"),
                          (self.measure.export_button, "save_measurements"),
                          (self.measure.mode_buttons["distance"], "geodesic_distance"),
                          (self.measure.mode_buttons["section"], "section_from_line")):
            ok, why = services.feature(feat)
            if not ok:
                btn.setEnabled(False)
                btn.setToolTip(why)

    # --- reactions -------------------------------------------------------------------------
    def _task_started(self, label: str) -> None:
        self._progress_timer.stop()
        self._progress_pending = None
        self._progress_shown_at = float("-inf")
        self.processing.set_busy(True, label)
        self.status_progress.setVisible(True)
        self.status_progress.setValue(0)
        self.status_cancel.setVisible(True)

    #: the progress bars are redrawn at most this often (ms). The viewer is a QOpenGLWidget:
    #: every repaint of any widget of the window composes the whole window through OpenGL,
    #: which on a software renderer (Mesa llvmpipe under Xvfb, a remote desktop) costs CPU
    #: beside the computation. Measured 2026-12-18 on the AMD EPYC 2-core machine, 1100 x 750
    #: window, 500 k vertex plane shown: the task's 20 Hz progress drawn as it came took the
    #: GUI process 0.39-0.45 s CPU per 2 s (llvmpipe's threads most of it), 0.15 s at 5 Hz;
    #: during a VO in the worker process a 20 ms timer kept 87 % of its idle ticks with its
    #: longest gap 95 ms (no VTK render in that time: the composition alone)
    PROGRESS_INTERVAL_MS = 250

    def _task_progress(self, fraction: float, message: str) -> None:
        """Show the task's progress, at most every :attr:`PROGRESS_INTERVAL_MS`.

        The latest value wins; one that comes sooner than that after the last shown is shown
        by a single-shot timer when the interval is over (the end, 1.0, at once).
        """
        self._progress_pending = (fraction, message)
        now = time.monotonic()
        wait = self.PROGRESS_INTERVAL_MS / 1000.0 - (now - self._progress_shown_at)
        if wait <= 0.0 or fraction >= 1.0:
            self._show_pending_progress()
        elif not self._progress_timer.isActive():
            self._progress_timer.start(max(1, int(1000.0 * wait)))

    def _show_pending_progress(self) -> None:
        self._progress_timer.stop()
        if self._progress_pending is None or not self.ctrl.runner.busy:
            self._progress_pending = None
            return
        fraction, message = self._progress_pending
        self._progress_pending = None
        self._progress_shown_at = time.monotonic()
        task = self.ctrl.runner.current
        eta = task.eta() if task is not None else None
        self.processing.show_progress(fraction, message, eta)
        if eta is not None:
            from stelaevis.gui.panels import format_seconds

            self.status_progress.setFormat(f"%p% — {format_seconds(eta)} left")
        else:
            self.status_progress.setFormat("%p%")
        self.status_progress.setValue(int(1000 * min(max(fraction, 0.0), 1.0)))

    def _task_ended(self, status: str) -> None:
        self._progress_timer.stop()
        self._progress_pending = None
        last = self.ctrl.runner.last
        self.processing.show_ended(status, last.label if last is not None else "")
        self.status_progress.setVisible(self.ctrl.runner.busy)
        self.status_cancel.setVisible(self.ctrl.runner.busy)
        if self.ctrl.runner.busy:
            self.processing.set_busy(True, self.ctrl.runner.current.label)

    def _on_document(self, event, payload) -> None:
        doc = self.ctrl.doc
        self.processing.set_has_mesh(doc.is_open)
        if event in ("opened",):
            rep = doc.report
            self.processing.set_mesh_size(getattr(rep, "diagonal_mm", None),
                                          getattr(rep, "mean_edge_length_mm", None))
            self.report.show_report(services.report_text(rep), services.clean_advice(
                rep, doc.cleaned), services.feature("clean")[0])
        sname = "original mesh" if doc.active_surface == "original" else \
            doc.layer(doc.active_surface).name if doc.is_open else ""
        self.processing.set_target(f"Runs on: {sname}" if doc.is_open else "")

    def rescale_dialog(self) -> RescaleDialog | None:
        """Mesh ▸ Rescale (kept as ``self.rescale_box`` while it is open)."""
        if not self.ctrl.doc.is_open:
            return None
        dlg = RescaleDialog(float(self.ctrl.doc.mesh.length), self)
        dlg.setAttribute(Qt.WA_DeleteOnClose)
        dlg.pick_button.clicked.connect(self._rescale_pick)
        dlg.accepted.connect(lambda: self.ctrl.rescale_mesh(**dlg.options()))
        dlg.finished.connect(lambda *_: setattr(self, "rescale_box", None))
        self.rescale_box = dlg
        dlg.open()
        return dlg

    rescale_box: RescaleDialog | None = None

    def _rescale_pick(self) -> None:
        self.rescale_box.hide()
        self.set_mode("rescale")

    def _rescale_points(self, a, b) -> None:
        self.set_mode("navigate")
        if self.rescale_box is not None:
            self.rescale_box.set_points(a, b)
            self.rescale_box.show()

    def _take_suggestion(self, op_id: str, name: str, value) -> None:
        """The error dialog's suggested value, taken: the form shows it too."""
        if self.processing.operation is not None and self.processing.operation.id == op_id \
                and name in self.processing.fields:
            self.processing.fields[name].set_value(value)

    def _opened(self, path: str) -> None:
        name = os.path.basename(path) if path else "untitled"
        self.setWindowTitle(f"stelaevis — {name}")
        if path and os.path.exists(path):
            self._add_recent(path)
        rep = self.ctrl.doc.report
        if services.report_needs_cleaning(rep):
            self.left_tabs.setCurrentWidget(self.report)

    def _light_changed(self, az: float, el: float, raking: bool) -> None:
        self.ctrl.light.update(azimuth=az, elevation=el, raking=raking)
        self.viewer.set_light(az, el, raking=raking)

    def set_mode(self, mode: str) -> None:
        self.measure.set_mode(mode)
        self.ctrl.meas.clear_picks()
        self.viewer.set_pick_mode(mode)
        hints = {"navigate": "Navigate: drag to rotate, scroll to zoom.",
                 "distance": "Distance: click two points on the surface.",
                 "brush": "Region brush: click on the surface to paint; then Measure region.",
                 "section": "Section: click two points; the cut follows the view direction.",
                 "rescale": "Rescale: click the two ends of the known distance."}
        self.status_label.setText(hints[mode])

    def _clear_measurements(self) -> None:
        self.ctrl.meas.clear()
        self.ctrl.clear_region()

    def _ask_units(self, path: str, guess: str) -> str | None:
        info = self.ctrl.units_question or {}
        dlg = UnitsDialog(path, guess, self, diagonal=info.get("diagonal"),
                          why=info.get("why", ""))
        self.units_dialog = dlg           # tests answer it as a user does
        return dlg.unit() if dlg.exec() == QDialog.Accepted else None

    # --- recent files, drag and drop ---------------------------------------------------------
    def recent_files(self) -> list[str]:
        val = self.settings.value("recent", [])
        if isinstance(val, str):
            val = [val]
        return [v for v in (val or []) if v]

    def _add_recent(self, path: str) -> None:
        path = os.path.abspath(path)
        files = [path] + [p for p in self.recent_files() if p != path]
        self.settings.setValue("recent", files[:MAX_RECENT])
        self._refresh_recent()

    def _refresh_recent(self) -> None:
        self.recent_menu.clear()
        files = self.recent_files()
        for p in files:
            act = self.recent_menu.addAction(os.path.basename(p))
            act.setToolTip(p)
            act.triggered.connect(lambda _=False, p=p: self.open_file(p))
        self.recent_menu.setEnabled(bool(files))

    def dragEnterEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:  # noqa: N802 - Qt API
        for url in event.mimeData().urls():
            if url.isLocalFile():
                self.open_file(url.toLocalFile())
                break

    # --- file actions ----------------------------------------------------------------------
    def open_file(self, path: str, units: str | None = None) -> None:
        if path.endswith(".json"):
            self.ctrl.open_project(path)
        else:
            self.ctrl.open_path(path, units)

    def _dir(self) -> str:
        return os.path.dirname(self.ctrl.doc.path) if self.ctrl.doc.path else os.getcwd()

    def _stem(self) -> str:
        return os.path.splitext(os.path.basename(self.ctrl.doc.path or "mesh"))[0]

    def open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open a mesh", self._dir(), MESH_FILTER)
        if path:
            self.open_file(path)

    def open_project_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open a project", self._dir(),
                                              PROJECT_FILTER)
        if path:
            self.ctrl.open_project(path)

    def save_project_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save the project", os.path.join(self._dir(), self._stem() + ".stelaevis.json"),
            PROJECT_FILTER)
        if path:
            self.ctrl.save_project(path)

    def save_mesh_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save the mesh with its layers",
            os.path.join(self._dir(), self._stem() + "_stelaevis.ply"),
            "PLY with colours and scalars (*.ply);;glTF binary (*.glb);;VTK (*.vtp);;OBJ (*.obj)")
        if path:
            self.ctrl.save_mesh(path)

    def screenshot_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save a screenshot", os.path.join(self._dir(), self._stem() + ".png"),
            "PNG (*.png)")
        if path:
            self.ctrl.guard("Cannot save the screenshot", self.viewer.screenshot, path, 2)

    def line_drawing_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save the line drawing", os.path.join(self._dir(), self._stem() + "_lines.svg"),
            "SVG (*.svg)")
        if path:
            self.ctrl.save_line_drawing(path)

    def relief_table_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export the relief regions",
            os.path.join(self._dir(), self._stem() + "_relief.csv"), "CSV (*.csv);;JSON (*.json)")
        if path:
            self.ctrl.export_relief_table(path)

    def sherd_profile_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export the sherd profile",
            os.path.join(self._dir(), self._stem() + "_profile.svg"), "SVG (*.svg);;CSV (*.csv)")
        if path:
            self.ctrl.export_sherd_profile(path)

    def export_measurements_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export the measurements",
            os.path.join(self._dir(), self._stem() + "_measurements.csv"),
            "CSV (*.csv);;JSON (*.json)")
        if path:
            self.ctrl.export_measurements(path)

    def export_section_dialog(self, kind: str) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export the profile",
            os.path.join(self._dir(), self._stem() + f"_section.{kind}"),
            "SVG (*.svg)" if kind == "svg" else "CSV (*.csv)")
        if path:
            self.ctrl.export_section(path)

    def section_plane_dialog(self) -> None:
        """Place a plane widget; Enter (or releasing it) cuts the section."""
        if not self.ctrl.doc.is_open:
            return

        def cut(normal, origin):
            self.ctrl.add_section_plane(tuple(origin), tuple(normal))

        widgets = getattr(self.plotter, "widgets", self.plotter)   # pyvista >= 0.47
        widgets.clear_plane_widgets()
        widgets.add_plane_widget(cut, normal="x", interaction_event="end",
                                      implicit=True, outline_translation=False)
        self.status_label.setText("Move the plane; the section updates when you release it.")

    def projection_dialog(self) -> None:
        if not self.ctrl.doc.is_open:
            return
        doc = self.ctrl.doc
        shown = doc.active if doc.active else None
        dlg = ProjectionDialog(self.ctrl.layer_choices(),
                               os.path.join(self._dir(), self._stem() + "_rasters"), shown, self)
        self.projection_box = dlg        # tests answer it as a user does
        if dlg.exec() == QDialog.Accepted:
            o = dlg.options()
            self.ctrl.export_projection(o["folder"], sides=o["sides"], pixel=o["pixel"],
                                        layer=o["layer"])

    def plate_dialog(self) -> None:
        from stelaevis.gui.plate_dialog import open_plate_dialog

        open_plate_dialog(self)

    def tracing_dialog(self) -> None:
        from stelaevis.gui.tracing_dialog import open_tracing_dialog

        open_tracing_dialog(self)

    # --- closing ---------------------------------------------------------------------------
    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        self.ctrl.shutdown(clean_exit=True)
        self.reporter.close_all()
        super().closeEvent(event)


def install_excepthook(reporter: ErrorReporter) -> None:
    """Unexpected errors in Qt callbacks become dialogs instead of killing the app."""
    def hook(exc_type, exc, tb):
        if issubclass(exc_type, KeyboardInterrupt):
            sys.__excepthook__(exc_type, exc, tb)
            return
        text = "".join(traceback.format_exception(exc_type, exc, tb))
        sys.stderr.write(text)
        try:
            reporter.report("Unexpected error", exc, text)
        except Exception:  # noqa: BLE001 - never raise from the hook
            pass

    sys.excepthook = hook


def offer_recovery(win: StelaevisWindow) -> None:
    path = win.ctrl.pending_recovery()
    if path is None:
        return
    ans = QMessageBox.question(
        win, "Recover unsaved work?",
        "stelaevis did not close normally last time. Restore the autosaved work "
        "(mesh, layers, measurements)?", QMessageBox.Yes | QMessageBox.No, QMessageBox.Yes)
    if ans == QMessageBox.Yes:
        win.ctrl.restore_recovery(path)
    else:
        win.ctrl.discard_recovery(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stelaevis-gui",
                                     description="Desktop app for revealing carvings on 3D scans")
    parser.add_argument("file", nargs="?", help="mesh or project file to open")
    parser.add_argument("--units", default=None, metavar="UNIT",
                        help="unit of the mesh file: auto, um, mm, cm, m, or a scale factor "
                             "in mm per file unit (default: guess, ask when unsure)")
    parser.add_argument("--in-thread", action="store_true",
                        help="run the operations on a thread of the app instead of a worker "
                             "process (the window may then stutter during heavy work)")
    args = parser.parse_args(argv)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("stelaevis-gui")
    app.setOrganizationName("stelaevis")
    win = StelaevisWindow()
    if not args.in_thread:
        from stelaevis.gui.process import ProcessWorker

        win.ctrl.process_worker = ProcessWorker()   # heavy operations off the GUI process
    install_excepthook(win.reporter)
    win.show()
    if args.file:
        win.open_file(args.file, args.units)
    else:
        offer_recovery(win)
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
