"""``stelaevis-gui [FILE]``: the main window composes the viewer, the panels and the menus.

The window holds no state and no maths: the models live in :class:`Controller`, the drawing in
:class:`Viewer`, each panel observes a model.
"""

from __future__ import annotations

import os

os.environ["QT_API"] = "pyside6"  # before pyvistaqt is imported (also in __init__)

import argparse  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402

from PySide6.QtCore import QSettings, Qt  # noqa: E402
from PySide6.QtGui import QAction, QKeySequence  # noqa: E402
from PySide6.QtWidgets import (  # noqa: E402
    QApplication,
    QDialog,
    QDockWidget,
    QFileDialog,
    QLabel,
    QMessageBox,
    QProgressBar,
    QTabWidget,
)
from pyvistaqt import MainWindow, QtInteractor  # noqa: E402

from stelaevis.gui import services  # noqa: E402
from stelaevis.gui.controller import Controller  # noqa: E402
from stelaevis.gui.dialogs import ErrorReporter, ProjectionDialog, UnitsDialog  # noqa: E402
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
    """Viewer in the centre; processing, layers, light, measurements, report and section docks."""

    def __init__(self, settings: QSettings | None = None, *, auto_update: bool = True,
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
        self.resizeDocks([self.left_dock, self.measure_dock], [380, 380], Qt.Horizontal)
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
        self._action(f, "Export relief &table (CSV/JSON)…", self.relief_table_dialog)
        self._action(f, "Export sherd pro&file (SVG/CSV)…", self.sherd_profile_dialog)
        f.addSeparator()
        self._action(f, "&Quit", self.close, QKeySequence.Quit)
        m = mb.addMenu("&Mesh")
        self._action(m, "&Clean", self.ctrl.clean_mesh, feature="clean",
                     tip="Remove duplicates and degenerate faces, fix orientation")
        self._action(m, "Show &report", lambda: self.left_tabs.setCurrentWidget(self.report))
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
        for dock in (self.left_dock, self.measure_dock, self.section_dock):
            v.addAction(dock.toggleViewAction())
        self._refresh_recent()

    def _build_status(self) -> None:
        sb = self.statusBar()
        self.status_label = QLabel("Ready. Open a mesh (File ▸ Open) or drop one here.")
        self.status_progress = QProgressBar()
        self.status_progress.setRange(0, 1000)
        self.status_progress.setMaximumWidth(220)
        self.status_progress.setVisible(False)
        sb.addWidget(self.status_label, 1)
        sb.addPermanentWidget(self.status_progress)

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
        self.processing.set_busy(True, label)
        self.status_progress.setVisible(True)
        self.status_progress.setValue(0)

    def _task_progress(self, fraction: float, message: str) -> None:
        self.processing.show_progress(fraction, message)
        self.status_progress.setValue(int(1000 * min(max(fraction, 0.0), 1.0)))

    def _task_ended(self, status: str) -> None:
        last = self.ctrl.runner.last
        self.processing.show_ended(status, last.label if last is not None else "")
        self.status_progress.setVisible(self.ctrl.runner.busy)
        if self.ctrl.runner.busy:
            self.processing.set_busy(True, self.ctrl.runner.current.label)

    def _on_document(self, event, payload) -> None:
        doc = self.ctrl.doc
        self.processing.set_has_mesh(doc.is_open)
        if event in ("opened",):
            rep = doc.report
            self.report.show_report(services.report_text(rep), services.report_needs_cleaning(
                rep), services.feature("clean")[0])
        sname = "original mesh" if doc.active_surface == "original" else \
            doc.layer(doc.active_surface).name if doc.is_open else ""
        self.processing.set_target(f"Runs on: {sname}" if doc.is_open else "")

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
                 "section": "Section: click two points; the cut follows the view direction."}
        self.status_label.setText(hints[mode])

    def _clear_measurements(self) -> None:
        self.ctrl.meas.clear()
        self.ctrl.clear_region()

    def _ask_units(self, path: str, guess: str) -> str | None:
        dlg = UnitsDialog(path, guess, self)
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
        shown = doc.layer(doc.active).array if doc.active else None
        dlg = ProjectionDialog(self.ctrl.layer_arrays(),
                               os.path.join(self._dir(), self._stem() + "_rasters"), shown, self)
        if dlg.exec() == QDialog.Accepted:
            o = dlg.options()
            self.ctrl.export_projection(o["folder"], sides=o["sides"], pixel=o["pixel"],
                                        layer=o["layer"])

    def plate_dialog(self) -> None:
        from stelaevis.gui.plate_dialog import open_plate_dialog

        open_plate_dialog(self)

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
    parser.add_argument("--units", choices=["auto", "mm", "cm", "m"], default=None,
                        help="unit of the mesh file (default: guess, ask when unsure)")
    args = parser.parse_args(argv)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("stelaevis-gui")
    app.setOrganizationName("stelaevis")
    win = StelaevisWindow()
    install_excepthook(win.reporter)
    win.show()
    if args.file:
        win.open_file(args.file, args.units)
    else:
        offer_recovery(win)
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
