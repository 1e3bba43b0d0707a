"""File ▸ Tracing… under Xvfb: the offered extraction, the preview, the export, the errors."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QDialogButtonBox, QMenu, QMessageBox

from stelaevis import synthetic

pytestmark = pytest.mark.gui

SIDE, H, WALL = 20.0, 1.0, 2.0          # the raised square: side, height, wall width (mm)
SVG = "{http://www.w3.org/2000/svg}"


def _square_stela():
    """A 60 x 50 mm patch (0.5 mm grid, 0.03 mm noise) with a raised 20 mm square, 1 mm high."""
    def height(x, y):
        qx, qy = np.abs(x + 5.0) - SIDE / 2, np.abs(y - 3.0) - SIDE / 2
        sd = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
        return H * np.clip(0.5 - sd / WALL, 0.0, 1.0)

    return synthetic.height_field(height, (60.0, 50.0), 0.5, noise=0.03, seed=5)


def _tracing_action(window):
    acts = [a for m in window.menuBar().findChildren(QMenu) for a in m.actions()
            if a.text().replace("&", "").startswith("Tracing")]
    assert len(acts) == 1
    return acts[0]


def _settle(qtbot, dlg):
    """Wait until the preview has caught up with the options."""
    qtbot.waitUntil(lambda: not dlg._timer.isActive() and not dlg._running, timeout=60000)
    dlg.wait()


def _shoelace(xy):
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _printed(xy):
    """Coordinates as the SVG prints them (``f"{x:.3f}"``)."""
    return np.array([[float(f"{v:.3f}") for v in p] for p in xy])


def _svg_fill_area(root, number):
    """Even-odd area (paper mm²) of the fill path of region ``number``: Σ |loop areas| signed
    by nesting is not needed for one square, so the sum of the loops' absolute areas."""
    d = root.find(f".//{SVG}path[@id='fill-{number}']").get("d")
    total = 0.0
    for part in d.split("M")[1:]:
        pts = [p for p in part.replace("Z", "").split("L")]
        xy = np.array([[float(v) for v in p.split(",")] for p in (q.strip() for q in pts) if p])
        total += abs(_shoelace(xy))
    return total


def test_tracing_menu_extracts_previews_and_exports(window, qtbot, idle, no_errors, tmp_path):
    import stelaevis
    from stelaevis.documents.tracing import Sheet

    mesh = _square_stela()
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    act = _tracing_action(window)
    assert act.isEnabled()
    act.trigger()
    dlg = window.tracing_box
    qtbot.waitExposed(dlg)
    # no mask on the surface: the dialog says so and offers the extraction; Export is off
    assert dlg.layer.count() == 0 and dlg.no_mask.isVisible()
    ok = dlg.buttons.button(QDialogButtonBox.Ok)
    assert not ok.isEnabled()
    dlg.extract_button.click()
    assert dlg.extract_button.text() == "Cancel the extraction"
    idle(window, 120000)
    no_errors(window)
    assert dlg.extract_button.text() == "Extract relief (defaults)"
    relief = [x for x in window.ctrl.doc.layers if x.operation == "extract_relief"]
    assert len(relief) == 1
    assert dlg.layer.currentData() == (relief[0].id, "relief_mask") and ok.isEnabled()
    assert not dlg.no_mask.isVisible()
    qtbot.waitUntil(lambda: dlg.tracing is not None, timeout=60000)
    _settle(qtbot, dlg)
    assert dlg.error is None and not dlg.preview.pixmap().isNull()
    assert len(dlg.tracing.regions) == 1 and dlg.tracing.dpi == pytest.approx(40.0)
    assert "1 of 1 region" in dlg.info.text()
    window.grab().save(str(tmp_path / "window.png"))

    # the preview follows the options
    first = dlg.tracing
    dlg.fill.setCurrentIndex(dlg.fill.findData("grey"))
    dlg.scale.setCurrentIndex(dlg.scale.findData(1.0))
    _settle(qtbot, dlg)
    assert dlg.tracing is not first
    assert dlg.tracing.fill == "grey" and dlg.tracing.scale_label == "1:1"
    dlg.dpi.setValue(100)
    assert "export at 100 dpi = 0.254 mm per pixel" in dlg.info.text()     # 25.4 / 100 at 1:1
    dlg.folder.setText(str(tmp_path / "out"))
    dlg.base.setText("square")
    opts = dlg.options()
    key = opts.pop("key")
    assert key == (relief[0].id, "relief_mask")
    assert opts["fill"] == "grey" and opts["scale"] == 1.0 and opts["dpi"] == 100.0
    ok.click()                                     # Export: no file yet, nothing asked
    assert not dlg.isVisible()
    idle(window, 120000)
    no_errors(window)
    out = tmp_path / "out"
    written = sorted(os.path.basename(p) for p in window.ctrl.last_export)
    assert written == ["square.json", "square.png", "square.svg"]
    assert str(out) in window.status_label.text() and "square.svg" in window.status_label.text()

    # the files are the library's tracing of the same mesh with the same options
    ref = stelaevis.trace(stelaevis.extract_relief(mesh), layer="relief_mask", **opts)
    rec = json.loads((out / "square.json").read_text())
    assert rec["scale_label"] == "1:1" and rec["fill"] == "grey" and rec["dpi"] == 100.0
    assert len(rec["regions"]) == len(ref.regions) == 1
    r0, g0 = ref.regions[0], rec["regions"][0]
    assert g0["area_mm2"] == pytest.approx(r0.area_mm2, rel=1e-6)
    assert g0["projected_area_mm2"] == pytest.approx(r0.projected_area_mm2, rel=1e-6)
    # the square's outline: the design offset outward by where the wall crosses the threshold
    tau = rec["relief"]["threshold_mm"]
    delta = WALL * (0.5 - tau / H)
    want = SIDE ** 2 + 4 * SIDE * delta + np.pi * delta ** 2
    shift = 0.5 * np.sqrt(2) / 2 + 3 * 0.03 * WALL / H    # half an edge + 3 σ over the slope
    assert abs(g0["projected_area_mm2"] - want) < (4 * SIDE + 8 * delta) * shift
    root = ET.parse(out / "square.svg").getroot()
    assert root.get("width").endswith("mm")
    # the drawing in the SVG: the library's tracing of the mesh the app traced (the relief
    # layer's), printed at 3 decimals of paper mm. (An extraction of its own, above, has the
    # same areas to 1e-6 but may move a raster pixel of the fill: its heights are not the same
    # floats as the app's filter pipeline gives.)
    ref = stelaevis.trace(relief[0].data, layer="relief_mask", **opts)
    r0 = ref.regions[0]
    assert g0["area_mm2"] == pytest.approx(r0.area_mm2, rel=1e-12)
    sh = Sheet(ref)
    want_fill = sum(abs(_shoelace(_printed(sh.xy(L)))) for L in r0.seen if len(L) >= 3)
    assert _svg_fill_area(root, r0.number) == pytest.approx(want_fill, rel=1e-6)
    # and it is the projected area within the printing's rounding and the raster's pixel
    assert want_fill == pytest.approx(r0.projected_area_mm2, abs=4 * (SIDE + 2) * ref.pixel)
    # the region's outline in the SVG closes around the same area as the library's loop
    pl = root.find(f".//{SVG}g[@id='region-{r0.number}']").findall(f"{SVG}polyline")
    pts = np.array([[float(v) for v in xy.split(",")] for xy in pl[0].get("points").split()])
    want_line = sum(abs(_shoelace(_printed(sh.xy(L)))) for L in r0.visible)
    assert abs(_shoelace(pts)) == pytest.approx(want_line, rel=1e-6)
    assert want_line == pytest.approx(r0.projected_area_mm2, rel=0.02)

    # again into the same files: asked first; No keeps the dialog open, Yes replaces them
    before = (out / "square.svg").stat().st_mtime_ns
    act.trigger()
    dlg = window.tracing_box
    qtbot.waitExposed(dlg)
    _settle(qtbot, dlg)
    dlg.folder.setText(str(out))
    dlg.base.setText("square")
    QTimer.singleShot(300, lambda: dlg.replace_box.button(QMessageBox.No).click())
    dlg.buttons.button(QDialogButtonBox.Ok).click()
    assert dlg.isVisible() and not dlg.overwrite
    QTimer.singleShot(300, lambda: dlg.replace_box.button(QMessageBox.Yes).click())
    dlg.buttons.button(QDialogButtonBox.Ok).click()
    assert not dlg.isVisible() and dlg.overwrite
    idle(window, 120000)
    no_errors(window)
    assert (out / "square.svg").stat().st_mtime_ns > before


def test_tracing_current_view_is_the_camera(window, qtbot, idle, no_errors):
    mesh = _square_stela()
    mesh.point_data["square"] = (np.asarray(mesh.points)[:, 2] > 0.5 * H).astype(np.uint8)
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    window.plotter.view_xy()
    _tracing_action(window).trigger()
    dlg = window.tracing_box
    qtbot.waitExposed(dlg)
    assert dlg.layer.currentData() == (None, "square")
    dlg.side.setCurrentIndex(dlg.side.findData("current view"))
    _settle(qtbot, dlg)
    assert dlg.error is None
    d = np.asarray(window.viewer.view_direction())
    np.testing.assert_allclose(dlg.tracing.axes[2], d, atol=1e-9)
    assert dlg.tracing.view == "direction"
    # the extraction started from the dialog is cancelled from it (the window is behind it)
    dlg.extract_button.click()
    dlg.extract_button.click()
    idle(window, 120000)
    assert not [x for x in window.ctrl.doc.layers if x.operation == "extract_relief"]
    assert dlg.extract_button.text() == "Extract relief (defaults)"
    assert "cancelled" in dlg.info.text()
    dlg.reject()
    no_errors(window)


def test_empty_or_missing_mask_is_the_error_dialog(window, qtbot, idle, tmp_path):
    from stelaevis.gui.tracing_dialog import export_tracing

    mesh = _square_stela()
    mesh.point_data["nothing"] = np.zeros(mesh.n_points, dtype=np.uint8)
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    _tracing_action(window).trigger()
    dlg = window.tracing_box
    qtbot.waitExposed(dlg)
    assert dlg.layer.currentData() == (None, "nothing")
    qtbot.waitUntil(lambda: dlg.error is not None, timeout=60000)
    _settle(qtbot, dlg)
    assert "marks no vertex" in str(dlg.error) and "marks no vertex" in dlg.info.text()
    dlg.folder.setText(str(tmp_path))
    dlg.base.setText("empty")
    dlg.buttons.button(QDialogButtonBox.Ok).click()
    idle(window)
    assert [t for t, _ in window.reporter.history] == ["Tracing failed"]
    assert "marks no vertex" in str(window.reporter.history[0][1])
    assert not list(tmp_path.glob("empty.*"))
    # a mask the surface does not have: the library's message, in the same dialog
    export_tracing(window.ctrl, (None, "relief_mask"), str(tmp_path / "none.svg"), {})
    idle(window)
    assert len(window.reporter.history) == 2
    title, exc = window.reporter.history[1]
    assert title == "Tracing failed" and "has no point array 'relief_mask'" in str(exc)
    assert window.isVisible()
