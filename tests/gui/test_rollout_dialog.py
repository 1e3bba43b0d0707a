"""Mesh ▸ Rollout…: the dialog's options, the worker run, the files and the preview."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stelaevis import synthetic

pytestmark = pytest.mark.gui


def test_rollout_menu_dialog_files_and_preview(window, qtbot, idle, no_errors, tmp_path):
    import tifffile

    from stelaevis.gui.rollout_dialog import RolloutDialog, export_rollout

    acts = [a for m in window.menuBar().findChildren(type(window.menuBar().addMenu("x")))
            for a in m.actions() if a.text().replace("&", "").startswith("Rollout")]
    assert acts and acts[0].isEnabled()
    tube = synthetic.cylinder(R=15.0, height=20.0, spacing=0.5, capped=False)
    tube.point_data["zz"] = np.asarray(tube.points[:, 2], dtype=np.float32)
    window.ctrl.open_mesh(tube, path=None)
    idle(window)
    dlg = RolloutDialog([("zz", "zz")], str(tmp_path / "ro"), "zz", window)
    dlg.pixel.setValue(0.25)
    dlg.surface.setCurrentIndex(dlg.surface.findData("cylinder"))
    dlg.stretch_on.setChecked(True)
    opts = dlg.options()
    dlg.close()
    assert opts == {"surface": "cylinder", "pixel": 0.25, "layer": "zz", "seam": None,
                    "max_stretch": 1.05, "folder": str(tmp_path / "ro")}
    folder = opts.pop("folder")
    export_rollout(window.ctrl, folder, preview_parent=window,
                   axis_point=(0.0, 0.0, 0.0), axis_direction=(0.0, 0.0, 1.0), **opts)
    idle(window)
    no_errors(window)
    ro = window.ctrl.last_rollout
    assert ro.reference["radius"] == pytest.approx(15.0, rel=1e-6)
    zz = tifffile.imread(next((tmp_path / "ro").glob("*_rollout_zz.tif")))
    # the layer z runs down the image at 0.25 mm/pixel (image up = +z)
    col = zz[:, zz.shape[1] // 2]
    col = col[np.isfinite(col)]
    assert (col[0] - col[-1]) / (len(col) - 1) == pytest.approx(0.25, rel=0.02)
    # the circumference at 0.25 mm/pixel
    assert np.isfinite(zz).any(axis=0).sum() == pytest.approx(2 * math.pi * 15 / 0.25, abs=2)
    assert window.rollout_preview.isVisible()
    window.rollout_preview.close()
