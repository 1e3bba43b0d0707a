"""The "Plate…" dialog under Xvfb: the proposed frame, flip and rotate, the preview, the export."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PySide6.QtCore import Qt
from scipy.spatial.transform import Rotation

from stelaevis import synthetic

pytestmark = pytest.mark.gui


def _carved_slab():
    """60 x 90 mm slab, 15 mm thick, a 2 mm V-groove on +z; rotated so nothing is axis-aligned."""
    def fn(x, y):
        return -2.0 * np.clip(1.0 - np.abs(y) / 3.0, 0, None) * (np.abs(x) < 20)

    m = synthetic.slab(synthetic.height_field(fn, size=(60.0, 90.0), spacing=1.0), 15.0,
                       back_spacing=3.0)
    P = np.asarray(m.points)
    m.point_data["depth"] = np.where(P[:, 2] > -5.0, np.abs(fn(P[:, 0], P[:, 1])), 0.0)
    R = Rotation.from_euler("xyz", [30, -20, 50], degrees=True).as_matrix()
    m.points = P @ R.T
    return m, R


def test_plate_dialog_frame_flip_rotate_preview_export(window, qtbot, idle, no_errors,
                                                      tmp_path):
    from stelaevis.gui.plate_dialog import FRAME_ACTOR, PlateDialog, export_plate

    mesh, R = _carved_slab()
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    dlg = PlateDialog(mesh, [("depth", "depth")], str(tmp_path / "slab.pdf"), "slab",
                      plotter=window.plotter, parent=window)
    qtbot.addWidget(dlg)
    dlg.show()
    with qtbot.waitSignal(dlg.preview_ready, timeout=60000):
        pass
    dlg.wait()
    carved, long_axis = R @ [0, 0, 1.0], R @ [0, 1.0, 0]
    f = dlg.frame
    assert f["front_source"] == "relief" and np.dot(f["front"], carved) > 0.999
    assert abs(np.dot(f["up"], long_axis)) > 0.999
    assert all(f"{FRAME_ACTOR}_{k}" in window.plotter.actors for k in range(3))
    assert dlg.error is None and dlg.plate is not None
    assert not dlg.preview.pixmap().isNull()
    # the preview is the first sheet of the plate at the stated scale: the front at 1:2
    assert dlg.plate.scale_label == "1:2"
    front = dlg.plate.views["front"]
    assert front.extent_mm[0] == pytest.approx(60.0 + 4 * front.pixel, abs=front.pixel + 0.1)
    window.grab().save(str(tmp_path / "window.png"))
    dlg.grab().save(str(tmp_path / "dialog.png"))
    if os.environ.get("STELAEVIS_SCREENSHOTS"):
        dlg.grab().save(os.path.join(os.environ["STELAEVIS_SCREENSHOTS"], "plate_dialog.png"))
        window.plotter.render()
        window.plotter.screenshot(os.path.join(os.environ["STELAEVIS_SCREENSHOTS"],
                                               "plate_frame.png"))

    up0, front0, right0 = (np.asarray(f[k]) for k in ("up", "front", "right"))
    with qtbot.waitSignal(dlg.preview_ready, timeout=60000):
        dlg.flip_button.click()
    dlg.wait()
    np.testing.assert_allclose(dlg.frame["up"], -up0, atol=1e-12)
    np.testing.assert_allclose(dlg.frame["front"], front0, atol=1e-12)
    assert dlg.frame["up_source"] == "given"
    with qtbot.waitSignal(dlg.preview_ready, timeout=60000):
        dlg.rotate_button.click()
    dlg.wait()
    np.testing.assert_allclose(dlg.frame["front"], -right0, atol=1e-12)  # right of the flip
    with qtbot.waitSignal(dlg.preview_ready, timeout=60000):
        dlg.reset_button.click()
    dlg.wait()
    np.testing.assert_allclose(dlg.frame["front"], front0, atol=1e-12)

    # export: the chosen options, written on the worker
    for i in range(dlg.layers.count()):          # only the mesh's own layer
        it = dlg.layers.item(i)
        it.setCheckState(Qt.Checked if it.data(Qt.UserRole) == "depth" else Qt.Unchecked)
    dlg.views.setCurrentText("front")
    dlg.dpi.setValue(100)
    opts = dlg.options()
    assert opts["layers"] == ["depth"] and opts["scale"] == 0.5 and opts["views"] == "front"
    dlg.accept()
    dlg.wait()
    assert "orient_frame_0" not in window.plotter.actors      # the frame goes with the dialog
    export_plate(window.ctrl, mesh, opts)
    idle(window)
    no_errors(window)
    rec = json.loads((tmp_path / "slab.json").read_text())
    assert rec["scale_label"] == "1:2" and rec["layers"] == ["depth"] and rec["dpi"] == 100
    assert (tmp_path / "slab.pdf").stat().st_size > 0 and (tmp_path / "slab.svg").exists()
    assert (tmp_path / "slab.tif").exists()


def test_orient_operation_gives_an_oriented_surface_layer(window, qtbot, idle, no_errors):
    mesh, R = _carved_slab()
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    n = len(window.ctrl.doc.layers)
    window.ctrl.run_operation("orient", {})
    idle(window)
    no_errors(window)
    assert len(window.ctrl.doc.layers) == n + 1
    lay = window.ctrl.doc.layers[-1]
    P = np.asarray(lay.data.points)
    # in the frame: 90 mm up (y), 60 mm across (x), the carved face toward +z
    assert np.ptp(P[:, 1]) == pytest.approx(90.0, abs=0.5)
    assert np.ptp(P[:, 0]) == pytest.approx(60.0, abs=0.5)
    rec = json.loads(lay.data.field_data["orientation"][0])
    assert np.dot(rec["front"], R @ [0, 0, 1.0]) > 0.999
