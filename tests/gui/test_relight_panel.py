"""The "Best raking light" button and the light control, driven through the real window.

A real main window under Xvfb (the product's plotter, no render timer), the committed sample
stela, the real worker thread; the light is read back from the pyvista ``Light`` in the
pyvistaqt view.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from PySide6.QtCore import Qt

from stelaevis import synthetic

pytestmark = pytest.mark.gui

# Angle between the viewer's light and the best light's world direction. Both are the same
# double-precision vector passed through screen_angles (atan2/asin) and back through VTK's
# camera-light transform (4 × 4 doubles): the error is ~1e-12 rad; 0.01° leaves room for any
# platform's libm and is still 100 × finer than the slider's 1° step (which the light must not
# be rounded to).
TOL_DEG = 0.01


def _angle_deg(a, b) -> float:
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    return math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0))))


def _viewer_light(win) -> np.ndarray:
    """World direction toward the main light of the pyvista view (after a render)."""
    win.plotter.render()
    main = win.plotter.renderer.lights[0]
    d = np.asarray(main.world_position) - np.asarray(main.world_focal_point)
    return d / np.linalg.norm(d)


def _open_stela(win, idle):
    win.ctrl.open_sample("stela_open")
    idle(win, 120000)
    assert win.ctrl.doc.is_open


def test_best_light_button_sets_the_viewer_light(window, qtbot, idle, no_errors):
    from stelaevis.gui.relight_panel import RAKING_ELEVATIONS, RAKING_RANGE
    from stelaevis.relight import best_light, search_pixel

    win = window
    _open_stela(win, idle)
    panel = win.relight
    panel.view.setCurrentIndex(panel.view.findData("front"))
    panel.measure.setCurrentIndex(panel.measure.findData("contrast"))
    panel.pixels.setValue(64)
    assert panel.button.isEnabled()
    qtbot.mouseClick(panel.button, Qt.LeftButton)
    # the click returns at once: the search runs on the worker while the window stays live
    assert win.ctrl.runner.busy and panel.cancel.isEnabled() and not panel.button.isEnabled()
    idle(win, 120000)
    no_errors(win)
    best = panel.result
    assert best is not None and best.measure == "contrast"

    # the library's search with the same settings gives the same light (deterministic)
    mesh = win.ctrl.doc.surface_mesh()
    ref = best_light(mesh, pixel=search_pixel(mesh, 64), side="front", measure="contrast",
                     elevations=RAKING_ELEVATIONS, elevation_range=RAKING_RANGE)
    assert abs(ref.elevation - best.elevation) < 1e-6
    assert abs((ref.azimuth - best.azimuth + 180) % 360 - 180) < 1e-6
    assert best.score == pytest.approx(ref.score, rel=1e-9)
    assert RAKING_RANGE[0] <= best.elevation <= RAKING_RANGE[1]
    assert best.score >= best.tried[:, 2].max() - 1e-12      # the best of what it tried

    # the camera turned to the searched side, the viewer's light is the best light
    assert _angle_deg(win.viewer.view_direction(), best.surface.axes[2]) < 1e-6
    assert _angle_deg(_viewer_light(win), best.world_light) < TOL_DEG
    assert _angle_deg(win.viewer.light_direction(), best.world_light) < TOL_DEG
    # the light control jumped to it (whole degrees on the sliders, exact angles shown)
    az, el = panel.screen_light
    assert win.light.azimuth.value() == int(round(az)) % 360
    assert win.light.elevation.value() == int(round(el))
    assert win.light.raking.isChecked()
    assert (win.viewer.azimuth, win.viewer.elevation) == (az, el)
    assert win.ctrl.light["azimuth"] == az and win.ctrl.light["elevation"] == el
    assert f"{best.score:.4g}" in panel.score.text()
    assert f"{az:.1f}°" in win.light.az_label.text()

    # moving the light control afterwards lights the view from the new angles
    win.light.azimuth.setValue((int(round(az)) + 90) % 360)
    assert win.viewer.azimuth == float((int(round(az)) + 90) % 360)
    assert _angle_deg(_viewer_light(win), best.world_light) > 10.0


def test_best_light_search_can_be_cancelled(window, qtbot, idle, no_errors):
    win = window
    _open_stela(win, idle)
    panel = win.relight
    before = (win.viewer.azimuth, win.viewer.elevation)
    light_before = _viewer_light(win)
    panel.pixels.setValue(400)          # a search of several seconds
    panel.find()
    assert win.ctrl.runner.busy
    qtbot.mouseClick(panel.cancel, Qt.LeftButton)
    idle(win, 120000)
    no_errors(win)
    assert win.ctrl.runner.last.status == "cancelled"
    assert panel.result is None
    assert (win.viewer.azimuth, win.viewer.elevation) == before
    assert _angle_deg(_viewer_light(win), light_before) < TOL_DEG
    assert "cancelled" in panel.score.text()
    assert panel.button.isEnabled() and not panel.cancel.isEnabled()


def test_current_view_search_keeps_the_camera(window, idle, no_errors, tmp_path):
    import stelaevis

    win = window
    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=0.5)
    path = tmp_path / "dimple.ply"
    stelaevis.write(mesh, str(path), overwrite=True)
    win.open_file(str(path), "mm")
    idle(win)
    win.plotter.view_vector((0.3, -0.2, 1.0), viewup=(0.0, 1.0, 0.0))
    direction = win.viewer.view_direction()
    panel = win.relight
    assert panel.view.currentData() is None          # "Current view" is the default
    panel.pixels.setValue(48)
    panel.raking.setChecked(False)
    panel.find()
    idle(win, 120000)
    no_errors(win)
    best = panel.result
    assert best.measure == "contrast"                 # no carved_mask on this mesh
    assert _angle_deg(win.viewer.view_direction(), direction) < 1e-9
    assert _angle_deg(best.surface.axes[2], direction) < 1e-6   # the camera's view searched
    assert _angle_deg(_viewer_light(win), best.world_light) < TOL_DEG
    # the screen elevation is the raster elevation of the same view
    assert panel.screen_light[1] == pytest.approx(best.elevation, abs=1e-6)


def test_shading_layer_follows_the_light(window, idle, no_errors, tmp_path):
    import stelaevis
    from stelaevis.relight import exaggerated_shading_layer

    win = window
    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=0.5)
    path = tmp_path / "dimple.ply"
    stelaevis.write(mesh, str(path), overwrite=True)
    win.open_file(str(path), "mm")
    idle(win)
    ok, why = win.processing._available["exaggerated_shading_layer"]
    assert ok, why
    win.ctrl.run_operation("exaggerated_shading_layer", {"light": None})
    idle(win)
    no_errors(win)
    lay = win.ctrl.doc.layer(win.ctrl.doc.active)
    assert lay.operation == "exaggerated_shading_layer"
    win.light.azimuth.setValue(200)
    win.light.elevation.setValue(15)
    assert win.light_follower.follow()
    idle(win)
    no_errors(win)
    lay = win.ctrl.doc.layer(win.ctrl.doc.active)
    L = win.viewer.light_direction()
    assert _angle_deg(lay.params["light"], L) < 1e-9
    surface = win.ctrl.doc.surface_mesh()
    ref = exaggerated_shading_layer(surface, light=L)
    np.testing.assert_allclose(np.asarray(lay.data.point_data["exaggerated_shading"]),
                               np.asarray(ref.point_data["exaggerated_shading"]), atol=1e-6)
    # another light gives another shading: the layer really follows
    other = exaggerated_shading_layer(surface, light=-L * np.array([1, 1, -1]))
    assert np.abs(np.asarray(other.point_data["exaggerated_shading"])
                  - np.asarray(ref.point_data["exaggerated_shading"])).max() > 0.1
