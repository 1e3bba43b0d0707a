"""The first hour in the app on real-world scans (issue 16), driven through the window.

Synthetic equivalents of the hard cases: a 19 mm coin in a GLB whose coordinates are in units
of 1/98 mm but labelled metres (1.9 km across if believed), and meshes with non-manifold edges
and vertices; the real scans of ``../shared/data`` where they are present.
"""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication

from stelaevis import synthetic

pytestmark = pytest.mark.gui

COIN_D = 19.0            # mm
TO_FILE = 98.0           # file units per mm of the bad coin GLB


def coin():
    """A 19 mm coin, 1.8 mm thick, closed (mm)."""
    return synthetic.cylinder(R=COIN_D / 2, height=1.8, spacing=0.4, capped=True)


@pytest.fixture
def coin_glb(tmp_path):
    """The coin in a GLB whose stated metres are really 1/98 mm (as a photogrammetry app did)."""
    import stelaevis

    m = coin()
    big = m.copy()
    big.points = np.asarray(m.points) * TO_FILE * 1000.0    # write() divides mm by 1000
    path = tmp_path / "coin.glb"
    stelaevis.write(big, str(path))
    return str(path), m


def _when(qtbot, ready, act, timeout=20000):
    """Do ``act()`` once ``ready()`` is true, from the event loop (for modal dialogs)."""
    state = {"done": False}

    def poll():
        if state["done"]:
            return
        if ready():
            state["done"] = True
            act()
        else:
            QTimer.singleShot(50, poll)

    QTimer.singleShot(50, poll)
    return lambda: qtbot.waitUntil(lambda: state["done"], timeout=timeout)


def _rim_points(mesh):
    """Two opposite points of the coin's rim (a diameter): the known distance."""
    P = np.asarray(mesh.points)
    z = P[:, 2].max()
    top = P[np.isclose(P[:, 2], z)]
    a = top[np.argmin(top[:, 0])]
    return a, np.array([-a[0], -a[1], a[2]])


# ------------------------------------------------------------------------ units and scale
def test_coin_glb_asks_its_unit_and_a_factor_gives_its_true_size(window, qtbot, idle,
                                                                 no_errors, coin_glb):
    path, m = coin_glb
    answered = {}

    def answer():
        dlg = window.units_dialog
        answered["text"] = [b.text() for b in dlg.buttons.values()]
        answered["why"] = dlg.findChildren(type(dlg.factor_size))[0].text()
        dlg.factor.setValue(1.0 / TO_FILE)          # the user types the factor...
        assert dlg.buttons["factor"].isChecked()    # ...which selects "other"
        dlg.accept()

    wait = _when(qtbot, lambda: getattr(window, "units_dialog", None) is not None
                 and window.units_dialog.isVisible(), answer)
    window.open_file(path)                       # File ▸ Open, no unit given
    wait()
    idle(window)
    no_errors(window)
    # the dialog offered µm and showed what each unit would make of the object
    assert any("µm" in t for t in answered["text"])
    assert any("km" in t or "m across" in t for t in answered["text"])
    assert "would then be" in answered["why"]
    doc = window.ctrl.doc
    assert doc.is_open
    assert doc.mesh.length == pytest.approx(m.length, rel=1e-4)
    assert doc.report.diagonal_mm == pytest.approx(m.length, rel=1e-4)


def test_rescale_from_a_known_distance_picked_on_the_coin(window, qtbot, idle, no_errors,
                                                          coin_glb, tmp_path):
    path, m = coin_glb
    window.open_file(path, "mm")                  # the wrong unit: 98x too large
    idle(window)
    doc = window.ctrl.doc
    assert doc.mesh.length == pytest.approx(m.length * TO_FILE, rel=1e-4)
    act = next(a for a in window.menuBar().actions() if a.text() == "&Mesh")
    rescale = next(a for a in act.menu().actions() if a.text().startswith("&Rescale"))
    assert rescale.isEnabled()
    rescale.trigger()                             # Mesh ▸ Rescale…
    dlg = window.rescale_box
    assert dlg is not None and dlg.isVisible()
    qtbot.mouseClick(dlg.pick_button, Qt.LeftButton)
    assert not dlg.isVisible() and window.viewer.pick_mode == "rescale"
    a, b = _rim_points(doc.mesh)
    window.viewer._picked(a)                      # what a left click on the surface calls
    window.viewer._picked(b)
    assert dlg.isVisible() and window.viewer.pick_mode == "navigate"
    picked = np.linalg.norm(b - a)
    assert f"{picked:.4g}" in dlg.picked.text()
    dlg.length.setValue(COIN_D)                   # the coin's true diameter
    assert dlg.scale() == pytest.approx(COIN_D / picked, rel=1e-6)
    dlg.bb.button(dlg.bb.StandardButton.Ok).click()
    idle(window)
    no_errors(window)
    P = np.asarray(doc.mesh.points)
    assert np.ptp(P[:, 0]) == pytest.approx(COIN_D, rel=2e-3)   # the snapped rim points
    assert doc.report.diagonal_mm == pytest.approx(m.length, rel=2e-3)
    # a project remembers the scale: reopened, the coin is 19 mm again
    proj = tmp_path / "coin.stelaevis.json"
    window.ctrl.save_project(str(proj))
    no_errors(window)
    window.ctrl.open_project(str(proj))
    idle(window)
    no_errors(window)
    assert np.ptp(np.asarray(window.ctrl.doc.mesh.points)[:, 0]) == pytest.approx(
        COIN_D, rel=2e-3)


def test_length_boxes_follow_the_mesh_and_the_error_offers_its_value(window, qtbot, idle,
                                                                     coin_glb):
    path, m = coin_glb
    window.open_file(path, "m")                   # believed: 1.9 km across, edges of metres
    idle(window)
    doc = window.ctrl.doc
    diag = doc.report.diagonal_mm
    assert diag > 1e6
    panel = window.processing
    panel.select("vo")
    radius = panel.fields["radius"].editor
    assert radius.maximum() >= 2 * diag * 0.99   # not stuck at the declared 1000 mm
    panel.set_values({"radius": 10.0, "samples": 10})
    window.reporter.quiet = False                 # the user sees the dialog
    qtbot.mouseClick(panel.run_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: bool(window.reporter.boxes()), timeout=30000)
    box = window.reporter.boxes()[-1]
    assert "mean edge length" in box.text()
    fix = box.fix_button
    assert fix.text().startswith("Use radius = ") and fix.text().endswith(" mm")
    suggested = window.reporter.fixes[-1]
    assert suggested is not None
    n = len(doc.layers)
    value = float(fix.text().split("= ")[1].split()[0])
    fix.click()                                   # run again with the suggested radius
    qtbot.waitUntil(lambda: len(doc.layers) == n + 1, timeout=60000)
    idle(window)
    assert not window.reporter.boxes()            # the button closed the dialog
    assert value > doc.report.mean_edge_length_mm
    assert doc.layers[-1].params["radius"] == pytest.approx(value)
    assert radius.value() == pytest.approx(value)   # the form shows the value taken
    # a coin in mm gets boxes fine enough for its edges
    window.open_file(path, 1.0 / TO_FILE)
    idle(window)
    mel = window.ctrl.doc.report.mean_edge_length_mm
    radius = panel.fields["radius"].editor
    assert radius.minimum() <= mel / 5
    assert 10 ** -radius.decimals() <= mel / 10
    assert radius.maximum() >= 1000.0             # never narrower than declared
    QApplication.processEvents()
