"""The relighting panel: the "Best raking light" button, beside the interactive light control.

:class:`RelightPanel` runs :func:`stelaevis.relight.best_light` on the worker thread (the window
never freezes, Cancel stops the search at its next light), then jumps the light control
(:class:`~stelaevis.gui.panels.LightPanel`) and the viewer's camera light to the direction found
and shows its score. The conversion of the found world direction into the viewer's screen
angles is the library's (:func:`stelaevis.relight.screen_angles`); no maths here.

:class:`LightFollower` keeps light-dependent layers (exaggerated shading, radiance scaling) lit
like the viewer: when the light control moves and the shown layer is one of them, it recomputes
that layer for the new world light on the worker.

:func:`light_tab` composes the light control and this panel into the window's "Light" tab.
"""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

#: The views the search can use: the camera's, or a principal side of the PCA frame.
VIEWS = (("Current view", None), ("Front", "front"), ("Back", "back"), ("Left", "left"),
         ("Right", "right"), ("Top", "top"), ("Bottom", "bottom"))
#: Score choices: None lets the library decide (W1 against ``carved_mask`` when the mesh has it).
MEASURES = (("Auto (W1 with carved_mask, else contrast)", None),
            ("Local contrast", "contrast"),
            ("Carved / uncarved W1 (needs carved_mask)", "separation"))
TRUTH_ARRAY = "carved_mask"
#: Raking search: these elevations on the grid, the refinement kept below 30°.
RAKING_ELEVATIONS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
RAKING_RANGE = (0.5, 30.0)
LABEL = "Best raking light"


class RelightPanel(QWidget):
    """Find the light that shows the carvings best and set the viewer's light to it.

    Parameters
    ----------
    ctrl : Controller
        Runs the search (its worker) and holds the document and the light state.
    viewer : Viewer
        The 3-D view whose camera light is set.
    light_panel : LightPanel
        The interactive light control that the button jumps.

    Signals: ``found(result)`` with the :class:`~stelaevis.relight.BestLight`, once the viewer's
    light is set.
    """

    found = Signal(object)

    def __init__(self, ctrl, viewer, light_panel, parent=None):
        super().__init__(parent)
        self.ctrl = ctrl
        self.viewer = viewer
        self.light_panel = light_panel
        self.result = None               # the last BestLight
        self.screen_light: tuple[float, float] | None = None   # its viewer azimuth, elevation
        self._running = False
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        box = QGroupBox(LABEL)
        outer.addWidget(box)
        column = QVBoxLayout(box)
        form = QFormLayout()
        column.addLayout(form)
        self.view = QComboBox()
        for text, side in VIEWS:
            self.view.addItem(text, side)
        self.view.setToolTip("The view searched: the camera's current direction, or a principal "
                             "side (the camera then turns to it)")
        self.measure = QComboBox()
        for text, m in MEASURES:
            self.measure.addItem(text, m)
        self.measure.setToolTip("Local contrast: mean local standard deviation of the image "
                                "(σ = 2 mm). W1: separation of carved and uncarved pixels, "
                                f"needs a point array '{TRUTH_ARRAY}'.")
        self.pixels = QSpinBox()
        self.pixels.setRange(32, 2000)
        self.pixels.setValue(300)
        self.pixels.setSuffix(" px")
        self.pixels.setToolTip("Resolution of the search renders: pixels across the object's "
                               "longest extent (the pixel size in mm follows the object's size)")
        self.raking = QCheckBox("Raking lights only (elevation ≤ 30°)")
        self.raking.setChecked(True)
        self.button = QPushButton(LABEL)
        self.button.setToolTip("Search light directions (ray-traced cast shadows) for the one "
                               "that shows the carvings best, and light the view with it")
        self.cancel = QPushButton("Cancel")
        self.cancel.setEnabled(False)
        row = QHBoxLayout()
        row.addWidget(self.button, 1)
        row.addWidget(self.cancel)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setVisible(False)
        self.score = QLabel("No search yet.")
        self.score.setWordWrap(True)
        form.addRow("View", self.view)
        form.addRow("Score", self.measure)
        form.addRow("Resolution", self.pixels)
        form.addRow(self.raking)
        column.addLayout(row)
        column.addWidget(self.progress)
        column.addWidget(self.score)
        self.button.clicked.connect(self.find)
        self.cancel.clicked.connect(self.ctrl.cancel)
        self.ctrl.runner.progressed.connect(self._progressed)
        self.ctrl.runner.ended.connect(self._ended)
        self.ctrl.doc.subscribe(lambda e, p: self._update_button())
        self._update_button()

    # --- state -----------------------------------------------------------------------------
    def _update_button(self) -> None:
        self.button.setEnabled(self.ctrl.doc.is_open and not self._running)

    def _progressed(self, fraction: float, message: str) -> None:
        if self._running:
            self.progress.setValue(int(1000 * min(max(fraction, 0.0), 1.0)))

    def _ended(self, status: str) -> None:
        if not self._running:
            return
        last = self.ctrl.runner.last
        mine = last is not None and last.label == LABEL
        # a cancel also drops queued jobs: a search that never started ends with the other one
        if not mine and not (status == "cancelled" and not self.ctrl.runner.busy):
            return
        self._running = False
        self.progress.setVisible(False)
        self.cancel.setEnabled(False)
        self._update_button()
        if status == "cancelled":
            self.score.setText("Search cancelled; the light is unchanged.")
        elif status == "failed":
            self.score.setText("Search failed (see the message); the light is unchanged.")

    def options(self) -> dict:
        """The keyword arguments of :func:`stelaevis.relight.best_light` the form stands for.

        The current camera's direction and up when the view is "Current view".
        """
        opts: dict = {"measure": self.measure.currentData()}
        side = self.view.currentData()
        if side is None:
            opts["direction"] = self.viewer.view_direction()
            opts["up"] = self.viewer.view_up()
        else:
            opts["side"] = side
        if self.raking.isChecked():
            opts["elevations"] = RAKING_ELEVATIONS
            opts["elevation_range"] = RAKING_RANGE
        return opts

    # --- actions ---------------------------------------------------------------------------
    def find(self) -> None:
        """Start the search on the worker (the button's action)."""
        if not self.ctrl.doc.is_open or self._running:
            return
        from stelaevis.relight import search_pixel

        mesh = self.ctrl.doc.surface_mesh()
        opts = self.options()
        pixel = self.ctrl.guard(LABEL, search_pixel, mesh, self.pixels.value())
        if pixel is None:
            return
        truth = TRUTH_ARRAY if TRUTH_ARRAY in mesh.point_data else None
        if opts["measure"] == "contrast":
            truth = None

        def job(progress: Callable):
            from stelaevis.relight import best_light

            return best_light(mesh, pixel=pixel, truth=truth, progress=progress, **opts)

        self._running = True
        self.progress.setValue(0)
        self.progress.setVisible(True)
        self.cancel.setEnabled(True)
        self._update_button()
        self.score.setText("Searching…")
        self.ctrl.start_task(job, LABEL, self.apply)

    def apply(self, best) -> None:
        """Turn the camera to the searched side (if one), set the light control and the light."""
        from stelaevis.relight import screen_angles

        self.result = best
        if best.surface.side in {side for _, side in VIEWS if side}:
            self._look_along(best.surface.axes[2], best.surface.axes[1])
        az, el = screen_angles(best.world_light, direction=self.viewer.view_direction(),
                               up=self.viewer.view_up())
        self.screen_light = (az, el)
        self.light_panel.set_angles(az, el, raking=True)
        self.ctrl.light.update(azimuth=az, elevation=el, raking=True)
        self.viewer.set_light(az, el, raking=True)
        name = "W1 carved/uncarved" if best.measure == "separation" else "local contrast"
        ratio = best.score / best.zenith_score if best.zenith_score > 0 else float("nan")
        self.score.setText(
            f"Best light: azimuth {az:.1f}°, elevation {el:.1f}° on screen "
            f"(raster {best.azimuth:.1f}°, {best.elevation:.1f}°).\n"
            f"{name} {best.score:.4g} (zenith {best.zenith_score:.4g}, × {ratio:.2f}); "
            f"{len(best.tried)} lights at {best.surface.pixel:.3g} mm/px.")
        self.found.emit(best)

    def _look_along(self, direction, up) -> None:
        """Point the camera along ``direction`` (toward the object) with ``up``, fitting it."""
        cam = self.viewer.plotter.camera
        focal = tuple(self.ctrl.doc.surface_mesh().center)
        dist = max(float(cam.distance), 1e-6)
        cam.focal_point = focal
        cam.position = tuple(f - dist * float(d) for f, d in zip(focal, direction))
        cam.up = tuple(float(x) for x in up)
        self.viewer.plotter.reset_camera(render=False)
        self.viewer.render()


class LightFollower(QObject):
    """Recomputes the shown light-dependent layer when the light control moves.

    The layers of the operations in :data:`FOLLOW` take the world light (``light=``): a move of
    the light control (debounced by ``delay_ms``) re-runs the shown one's operation on the worker
    with the viewer's new light direction, so the per-vertex shading is lit like the view.
    Off when ``enabled`` is False.
    """

    #: Operation ids whose layer is lit by a world light (their ``light`` parameter).
    FOLLOW = ("exaggerated_shading_layer", "radiance_scaling_layer")

    def __init__(self, ctrl, viewer, light_panel, delay_ms: int = 400, parent=None):
        super().__init__(parent)
        self.ctrl = ctrl
        self.viewer = viewer
        self.enabled = True
        self.timer = QTimer(self)
        self.timer.setSingleShot(True)
        self.timer.setInterval(delay_ms)
        self.timer.timeout.connect(self.follow)
        light_panel.changed.connect(lambda *a: self.timer.start() if self.enabled else None)

    def follow(self) -> bool:
        """Relight the shown layer now; True when a recomputation was started."""
        doc = self.ctrl.doc
        if not (self.enabled and doc.is_open and doc.active is not None):
            return False
        lay = doc.layer(doc.active)
        if lay.operation not in self.FOLLOW:
            return False
        values = dict(lay.params)
        values["light"] = tuple(float(x) for x in self.viewer.light_direction())
        self.ctrl.run_operation(lay.operation, values, layer_id=lay.id)
        return True


def light_tab(light_panel: QWidget, relight_panel: QWidget) -> QWidget:
    """The "Light" tab: the light control above the best-light panel."""
    tab = QWidget()
    box = QVBoxLayout(tab)
    box.addWidget(light_panel)
    box.addWidget(relight_panel)
    box.addStretch(1)
    return tab
