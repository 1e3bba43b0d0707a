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


# ------------------------------------------------------------------ measurements answer
def _menu_action(win, menu_text, prefix):
    menu = next(a for a in win.menuBar().actions() if a.text() == menu_text).menu()
    return next(a for a in menu.actions() if a.text().startswith(prefix))


def _finned_plane():
    """A plane with a fin on a line of its edges (3 faces per edge), in mm."""
    import pyvista as pv

    from stelaevis._core import meshutil

    p = synthetic.plane(size=20.0, spacing=0.5)
    V, F = meshutil.triangles(p)
    V = np.asarray(V, float)
    line = np.flatnonzero(np.isclose(V[:, 0], 0.0))
    line = line[np.argsort(V[line, 1])]
    n = len(V)
    quads = [[line[k], line[k + 1], n + k + 1, n + k] for k in range(len(line) - 1)]
    Ff = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
    return pv.PolyData.from_regular_faces(np.vstack([V, V[line] + [0, 0, 3.0]]),
                                          np.vstack([F, Ff]))


def _pick_distance(win, qtbot, idle, a, b):
    win.set_mode("distance")                       # Measure ▸ Distance
    n = len(win.ctrl.meas.records)
    win.viewer._picked(a)                          # two clicks on the surface
    win.viewer._picked(b)
    idle(win)
    return win.ctrl.meas.records[n:]


def test_distance_answers_on_a_non_manifold_mesh_and_clean_makes_it_exact(
        window, qtbot, idle, no_errors, tmp_path):
    import stelaevis

    path = tmp_path / "fin.ply"
    stelaevis.write(_finned_plane(), str(path))
    window.open_file(str(path), "mm")
    idle(window)
    assert "non-manifold edges      40" in window.report.text.toPlainText()
    a, b = (-8.0, -7.0, 0.0), (8.0, 4.0, 0.0)        # grid vertices across the fin's foot
    truth = float(np.hypot(16.0, 11.0))
    recs = _pick_distance(window, qtbot, idle, a, b)
    no_errors(window)
    kinds = [r.kind for r in recs]
    assert kinds == ["euclidean_distance", "geodesic_distance"]
    assert recs[0].value == pytest.approx(truth, rel=1e-9)
    g = recs[1]
    assert g.inputs["method_used"] == "heat" and "fallback" in g.method
    assert g.value == pytest.approx(truth, rel=0.05)     # heat method on an open grid
    assert "heat method" in window.status_label.text()
    table = window.measure.table                       # the table says which method answered
    methods = [table.item(r, 3).text() for r in range(table.rowCount())]
    assert len(methods) == 2 and "fallback" in methods[1]
    # Mesh ▸ Clean: its report says clean, and it is true for the exact solver
    _menu_action(window, "&Mesh", "&Clean").trigger()
    idle(window)
    no_errors(window)
    text = window.report.text.toPlainText()
    assert "non-manifold edges      0" in text and text.rstrip().endswith("yes")
    recs = _pick_distance(window, qtbot, idle, a, b)
    no_errors(window)
    g = recs[1]
    assert g.inputs["method_used"] == "exact" and "fallback" not in g.extra
    assert g.value == pytest.approx(truth, rel=1e-9)      # exact geodesic on a plane


def test_straight_line_is_kept_when_no_surface_path_exists(window, qtbot, idle):
    import pyvista as pv

    two = synthetic.plane(size=10, spacing=1.0).merge(
        synthetic.plane(size=10, spacing=1.0).translate((20.0, 0, 0)))
    window.ctrl.open_mesh(pv.PolyData(two), path=None)
    idle(window)
    recs = _pick_distance(window, qtbot, idle, (0.0, 0.0, 0.0), (20.0, 0.0, 0.0))
    assert [r.kind for r in recs] == ["euclidean_distance"]
    assert recs[0].value == pytest.approx(20.0, rel=1e-12)
    title, exc = window.reporter.history[-1]
    assert "straight line is kept" in title and "different connected pieces" in str(exc)


def test_a_long_measurement_can_be_cancelled(window, qtbot, idle):
    mesh = synthetic.plane(size=200, spacing=0.5)          # 160 k vertices: a slow solver build
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    window.set_mode("distance")
    window.viewer._picked((-90.0, -90.0, 0.0))
    window.viewer._picked((90.0, 90.0, 0.0))
    task = window.ctrl.runner.current
    assert task is not None and window.status_cancel.isVisible()
    qtbot.mouseClick(window.status_cancel, Qt.LeftButton)
    with qtbot.waitSignal(task.ended, timeout=120000):
        pass
    idle(window)
    assert task.status == "cancelled"
    assert window.ctrl.meas.records == [] and window.ctrl.meas.picks == []
    assert not window.reporter.history and not window.status_cancel.isVisible()
    assert "cancelled" in window.status_label.text()


def test_bird_bath_cleaned_gives_an_exact_geodesic(window, qtbot, idle, no_errors, shared_scan):
    import pyvista as pv

    path = shared_scan("birdbath_carved_birds_nikolov_sfm.vtp")
    window.open_file(str(path), "mm")
    idle(window)
    _menu_action(window, "&Mesh", "&Clean").trigger()
    idle(window)
    no_errors(window)
    rep = window.ctrl.doc.report
    assert rep.is_clean and rep.n_non_manifold_edges == 0 and rep.n_non_manifold_vertices == 0
    big = pv.PolyData(window.ctrl.doc.mesh).connectivity("largest")
    P = np.asarray(big.points)
    a, b = P[np.argmin(P[:, 0])], P[np.argmax(P[:, 0])]
    recs = _pick_distance(window, qtbot, idle, tuple(a), tuple(b))
    no_errors(window)
    e, g = recs
    assert g.inputs["method_used"] == "exact"
    assert g.value >= e.value * (1 - 1e-9)             # a surface path is never shorter


# --------------------------------------------------------------------- faithful exports
@pytest.fixture(scope="module")
def carved_slab():
    """A 60 × 40 mm slab, 8 mm thick, a Gaussian groove carved in its top (+z) face."""
    top = synthetic.gaussian_groove(depth=1.5, sigma=1.5, size=(60, 40), spacing=0.5)
    return synthetic.slab(top, 8.0)


def _run_vo(win, qtbot, idle, radius):
    panel = win.processing
    panel.select("vo")
    panel.set_values({"radius": radius, "samples": 10})
    n = len(win.ctrl.doc.layers)
    qtbot.mouseClick(panel.run_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: len(win.ctrl.doc.layers) == n + 1, timeout=120000)
    idle(win)
    return win.ctrl.doc.layers[-1]


def _overlay_image(win) -> np.ndarray:
    """The view rendered with the surface hidden: only the 2-D overlays (RGB, rows from top)."""
    surface = win.plotter.actors["surface"]
    surface.SetVisibility(False)
    try:
        win.plotter.render()
        return np.asarray(win.plotter.screenshot(return_img=True))[..., :3]
    finally:
        surface.SetVisibility(True)
        win.plotter.render()


def test_the_colour_bar_title_stays_inside_a_narrow_view(window, qtbot, idle, no_errors,
                                                         tmp_path, carved_slab):
    """The VO layer's legend "obscurance (VO)" in full at every view width.

    The bar was at 88 % of the view's width: with both docks open on a 1100 px window the
    view is about 330 px wide and the title ran past its right edge ("obscurance (VC").
    Drawn over the background (white to light steel blue, every channel >= 176) the text is
    dark: no pixel darker than 120 may lie in the view's last 3 columns, and the title's
    dark pixels must be there at all (top right, above the bar), else the check is empty.
    """
    import stelaevis

    path = tmp_path / "slab.ply"
    stelaevis.write(carved_slab, str(path))
    window.open_file(str(path), "mm")
    idle(window)
    _run_vo(window, qtbot, idle, 2.0)
    no_errors(window)
    assert window.viewer.colour_bar_title == "obscurance (VO)\n[free/solid]"
    widths = []
    for size in (1100, 1700):
        window.resize(size, 750)
        qtbot.waitUntil(lambda s=size: window.width() == s, timeout=5000)
        QApplication.processEvents()
        img = _overlay_image(window)
        h, w = img.shape[:2]
        widths.append(w)
        dark = img.min(axis=2) < 120
        assert not dark[:, -3:].any(), (w, np.flatnonzero(dark[:, -3:].any(axis=1)))
        # the title: above the bar's top (75 % of the height from the bottom), right half
        title = dark[: int(0.27 * h), w // 2:]
        assert title.sum() > 50, (w, int(title.sum()))
    assert widths[0] < 450 < widths[1]          # a narrow view, then a wide one


def test_exports_follow_the_layer_not_its_array_name(window, qtbot, idle, no_errors, tmp_path,
                                                     carved_slab):
    import json

    import pyvista as pv
    import tifffile

    import stelaevis

    path = tmp_path / "slab.ply"
    stelaevis.write(carved_slab, str(path))
    window.open_file(str(path), "mm")
    idle(window)
    l5 = _run_vo(window, qtbot, idle, 2.0)
    l10 = _run_vo(window, qtbot, idle, 4.0)
    no_errors(window)
    assert l5.array == l10.array == "vo"
    v5 = np.asarray(l5.data.point_data["vo"])
    v10 = np.asarray(l10.data.point_data["vo"])
    assert np.abs(v5 - v10).max() > 0.05                  # two different layers
    window.ctrl.doc.set_active(l10.id)                     # the r = 4 one is shown
    window.plotter.view_xy()                               # the user looks from +z
    folder = tmp_path / "rasters"

    def answer():
        dlg = window.projection_box
        for side, cb in dlg.sides.items():
            cb.setChecked(side in ("best", "view"))
        dlg.layer.setCurrentIndex(dlg.layer.findData(l5.id))   # export the other one
        dlg.pixel.setValue(0.5)
        dlg.folder.setText(str(folder))
        dlg.accept()

    wait = _when(qtbot, lambda: getattr(window, "projection_box", None) is not None
                 and window.projection_box.isVisible(), answer)
    _menu_action(window, "&File", "Export ortho").trigger()
    wait()
    idle(window)
    no_errors(window)
    # the best front is the carved top, seen from above (view direction -z)
    best = next(p for p in folder.glob("*.json") if "_view" not in p.name)
    meta = json.loads(best.read_text())
    assert meta["parameters"]["best_front"]["side"] == meta["side"]
    assert meta["view_direction"][2] == pytest.approx(-1.0, abs=1e-6)
    view = json.loads(next(folder.glob("*_view.json")).read_text())
    d = np.asarray(window.viewer.view_direction())
    np.testing.assert_allclose(view["view_direction"], d / np.linalg.norm(d), atol=1e-9)
    # the exported layer is the r = 2 layer: its values, projected by the library, match
    tif = tifffile.imread(next(folder.glob(f"*_{meta['side']}_vo.tif")))
    assert not np.isinf(tif).any() and np.isnan(tif).any()   # no data is NaN, never inf
    ref = carved_slab.copy()
    ref.point_data["vo"] = v5
    want = stelaevis.project(ref, sides=[meta["side"]], pixel=0.5, layer="vo")[0].layers["vo"]
    np.testing.assert_allclose(tif, want, atol=1e-6, equal_nan=True)
    # Save mesh keeps both layers, under unique names, with the layers' names beside them
    out = tmp_path / "both.vtp"
    window.ctrl.save_mesh(str(out))
    idle(window)
    no_errors(window)
    back = pv.read(str(out))
    assert "vo" in back.point_data and f"vo_{l10.id}" in back.point_data
    np.testing.assert_allclose(back.point_data["vo"], v5, atol=1e-7)
    np.testing.assert_allclose(back.point_data[f"vo_{l10.id}"], v10, atol=1e-7)
    legend = json.loads(str(back.field_data["stelaevis_layers"][0]))
    assert legend["vo"] == l5.name and legend[f"vo_{l10.id}"] == l10.name


# ------------------------------------------------------------------------ recovery at once
CRASH = r"""
import os, sys, time
os.environ["QT_QPA_PLATFORM"] = "offscreen"
from PySide6.QtWidgets import QApplication
app = QApplication([])
from stelaevis.gui.controller import Controller
from stelaevis.gui.dialogs import ErrorReporter
from stelaevis.gui import services
rep = ErrorReporter(None)
rep.quiet = True
ctrl = Controller(rep)
ctrl.open_path(sys.argv[1], "mm")
t0 = time.time()
while not ctrl.doc.is_open and time.time() - t0 < 60:
    app.processEvents()
    time.sleep(0.01)
ctrl.meas.add(services.euclidean_distance(ctrl.doc.mesh, (-10.0, 0, 0), (10.0, 0, 0)), {})
assert ctrl.recovery_path.exists(), rep.history
print(ctrl.recovery_path, flush=True)
os._exit(3)                      # a crash: no clean-up, the heartbeat is fresh
"""


def test_after_a_crash_the_next_start_offers_the_work_at_once(make_window, qtbot, idle,
                                                               no_errors, tmp_path, monkeypatch):
    import os
    import subprocess
    import sys
    import time

    import stelaevis
    from stelaevis.gui.app import offer_recovery

    mesh = synthetic.dimple(R=5.0, size=30.0, spacing=0.5)
    path = tmp_path / "d.ply"
    stelaevis.write(mesh, str(path))
    home = tmp_path / "home"                       # make_window's STELAEVIS_GUI_HOME
    env = dict(os.environ, STELAEVIS_GUI_HOME=str(home))
    run = subprocess.run([sys.executable, "-c", CRASH, str(path)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 3, run.stderr
    crashed = run.stdout.strip().splitlines()[-1]
    t_crash = time.time()
    win = make_window()
    assert win.ctrl.pending_recovery() == crashed  # at once, not after the 2-minute heartbeat
    assert time.time() - t_crash < 60

    def yes():
        box = QApplication.activeModalWidget()
        box.button(box.StandardButton.Yes).click()

    wait = _when(qtbot, lambda: QApplication.activeModalWidget() is not None, yes)
    offer_recovery(win)                            # what the start of the app does
    wait()
    qtbot.waitUntil(lambda: win.ctrl.doc.is_open, timeout=30000)
    idle(win)
    no_errors(win)
    assert win.ctrl.doc.path == str(path)
    recs = win.ctrl.meas.records
    assert [r.kind for r in recs] == ["euclidean_distance"]
    assert recs[0].value == pytest.approx(20.0, abs=0.5)
    assert not os.path.exists(crashed)             # continued in this session's file
    assert win.ctrl.pending_recovery() is None


# ---------------------------------------------------------------- a view that explains itself
def test_view_legends_scan_colours_undo_and_camera_in_projects(window, qtbot, idle, no_errors,
                                                               tmp_path, carved_slab):
    import stelaevis

    m = carved_slab.copy()
    z = np.asarray(m.points[:, 2])
    rgb = np.zeros((m.n_points, 3), np.uint8)
    rgb[:, 0] = np.clip(255 * (z - z.min()) / np.ptp(z), 0, 255).astype(np.uint8)
    m.point_data["RGB"] = rgb
    path = tmp_path / "coloured.ply"
    stelaevis.write(m, str(path))
    window.open_file(str(path), "mm")
    idle(window)
    doc = window.ctrl.doc
    # orientation axes and a live scale bar in mm
    assert window.plotter.renderer.axes_widget is not None
    assert window.viewer.scale_bar is not None
    # the scan's own colours are a layer; shown, they are the file's colours
    scan = next(x for x in doc.layers if x.id == "scan_colours")
    items = [window.layers.list.item(i) for i in range(window.layers.list.count())]
    item = next(it for it in items if it.data(Qt.UserRole) == scan.id)
    window.layers._clicked(item)                      # the user clicks it in the list
    assert doc.active == scan.id
    shown = window.plotter.actors["surface"].GetMapper().GetInput()
    np.testing.assert_array_equal(np.asarray(shown.point_data["_rgb"]), rgb)
    assert window.viewer.colour_bar_title is None     # colours need no colour bar
    # a VO layer gets a colour bar with its quantity and unit, over the grey range shown
    lay = _run_vo(window, qtbot, idle, 2.0)
    no_errors(window)
    title = window.viewer.colour_bar_title
    assert title == "obscurance (VO)\n[free/solid]"
    bar = window.plotter.scalar_bars[title]
    lo, hi = bar.GetLookupTable().GetRange()
    vo = np.asarray(lay.data.point_data["vo"])
    ok = np.asarray(lay.data.point_data["open_border"]) == 0
    assert (lo, hi) == pytest.approx(tuple(np.quantile(vo[ok], [0.1, 0.9])), rel=1e-9)
    # undo / redo of Clean and Remove, from the toolbar and the Edit menu
    before = doc.mesh
    window.toolbar_actions["clean"].trigger()
    idle(window)
    assert doc.mesh is not before and doc.cleaned
    assert window.undo_action.isEnabled() and window.undo_action.text() == "&Undo Clean"
    window.toolbar_actions["undo"].trigger()
    assert doc.mesh is before and not doc.cleaned
    assert any(x.id == lay.id for x in doc.layers)    # the VO layer is back with the mesh
    window.redo_action.trigger()
    assert doc.cleaned and not any(x.id == lay.id for x in doc.layers)
    window.undo_action.trigger()
    window.layers._clicked(next(window.layers.list.item(i) for i in
                                range(window.layers.list.count())
                                if window.layers.list.item(i).data(Qt.UserRole) == lay.id))
    qtbot.mouseClick(window.layers.remove_button, Qt.LeftButton)
    assert not any(x.id == lay.id for x in doc.layers)
    window.undo_action.trigger()
    assert any(x.id == lay.id for x in doc.layers)
    # the camera is saved in the project and comes back with it
    window.plotter.view_yz()
    window.plotter.camera.zoom(1.7)
    cam = window.viewer.camera_state()
    proj = tmp_path / "coloured.stelaevis.json"
    window.ctrl.save_project(str(proj))
    no_errors(window)
    window.plotter.view_xy()
    window.ctrl.open_project(str(proj))
    idle(window)
    no_errors(window)
    got = window.viewer.camera_state()
    for k in ("position", "focal_point", "view_up"):
        np.testing.assert_allclose(got[k], cam[k], rtol=1e-9, atol=1e-9 * carved_slab.length)
    assert any(x.id == "scan_colours" for x in window.ctrl.doc.layers)   # from the file again


# ------------------------------------------------------------------------- progress and ETA
@pytest.mark.slow
def test_long_work_shows_the_time_left(window, qtbot, idle):
    from stelaevis.gui.panels import format_seconds

    mesh = synthetic.plane(size=120, spacing=0.4)            # ~90 k vertices
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    panel = window.processing
    panel.select("ao_sphere")
    panel.set_values({"radius": 5.0, "samples": 2000})
    qtbot.mouseClick(panel.run_button, Qt.LeftButton)
    task = window.ctrl.runner.current
    qtbot.waitUntil(lambda: "left" in panel.progress.format(), timeout=120000)
    eta = task.eta()
    text = panel.progress.format()
    qtbot.mouseClick(window.status_cancel, Qt.LeftButton)
    idle(window, 120000)
    assert eta is not None and eta > 0
    elapsed_needed = task.elapsed                            # it ran at least 2 s before
    assert elapsed_needed >= 2.0
    assert "about" in text and text.endswith("left")
    assert format_seconds(40) == "40 s" and format_seconds(185) == "3 min"
    assert format_seconds(3900) == "1 h 5 min"


def test_layers_rename_opacity_masks_and_every_surface(window, qtbot, idle, no_errors):
    # an open scan of a groove: VO marks the vertices within r of its open edges
    window.ctrl.open_mesh(synthetic.gaussian_groove(depth=1.5, sigma=1.5, size=(60, 40),
                                                    spacing=0.5), path=None)
    idle(window)
    lay = _run_vo(window, qtbot, idle, 2.0)
    panel = window.layers
    doc = window.ctrl.doc

    def item_of(layer_id):
        return next(panel.list.item(i) for i in range(panel.list.count())
                    if panel.list.item(i).data(Qt.UserRole) == layer_id)

    # rename in place (what a double-click and Enter commit)
    it = item_of(lay.id)
    assert it.flags() & Qt.ItemIsEditable
    it.setText("VO fine  [vo]")
    assert doc.layer(lay.id).name == "VO fine" and item_of(lay.id).text().startswith("VO fine")
    # opacity
    panel._clicked(item_of(lay.id))
    panel.opacity.setValue(0.5)
    assert lay.style.opacity == 0.5
    actor = window.plotter.actors["surface"]
    assert actor.GetProperty().GetOpacity() == pytest.approx(0.5)
    # show another array of the layer: the open-border mask
    shows = [panel.array.itemText(i) for i in range(panel.array.count())]
    assert "vo" in shows and "open_border" in shows
    panel.array.setCurrentText("open_border")
    assert lay.array == "open_border"
    mask = np.asarray(lay.data.point_data["open_border"]).astype(bool)
    assert mask.any() and not mask.all()
    shown = window.viewer.last_display
    assert set(np.unique(shown[mask])) == {255} and set(np.unique(shown[~mask])) == {0}
    assert window.viewer.colour_bar_title == "open border"      # a 0/1 mask, named
    panel.array.setCurrentText("vo")
    # an enhanced surface: the VO layer of the original mesh stays in the list, marked
    panel_p = window.processing
    panel_p.select("enhance")
    n = len(doc.layers)
    qtbot.mouseClick(panel_p.run_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: len(doc.layers) == n + 1, timeout=120000)
    idle(window)
    no_errors(window)
    assert doc.active_surface == doc.layers[-1].id
    it = item_of(lay.id)
    assert "(on original mesh)" in it.text()
    panel._clicked(it)                                # showing it goes back to its surface
    assert doc.active == lay.id and doc.active_surface == "original"


def test_plain_words_in_the_panels_and_papers_in_the_tooltips(window):
    combo = window.processing.combo
    groups = [(combo.itemText(i), combo.itemData(i, Qt.ToolTipRole))
              for i in range(combo.count()) if combo.itemText(i).startswith("— ")]
    texts = " ".join(t for t, _ in groups)
    for jargon in ("D.o.R.", "Part II", "BFRP"):
        assert jargon not in texts
    tips = dict(groups)
    assert "Gilboa" in tips["— Curvature, lines and enhancement —"]
    assert "Part II" in tips["— Shading by enclosure (occlusion) —"]
    window.processing.select("vo")
    from PySide6.QtWidgets import QFormLayout

    form = window.processing.form
    labels = [form.itemAt(i, QFormLayout.ItemRole.LabelRole).widget().text()
              for i in range(form.rowCount())]
    assert "Seed" not in labels and "Sampling pattern" in labels
    assert "Part II" in window.layers.low.toolTip()


# ------------------------------------------------------------------------------ no freezes
@pytest.mark.slow
def test_timer_keeps_its_ticks_while_vo_runs_in_the_worker_process(window, qtbot, idle):
    """A 20 ms timer keeps >= 75 % of its idle tick rate (measured in the same run: the machine
    is shared) while VO runs on 1 M triangles (the issue's size), and no tick comes later than
    100 ms (a stall a user would see).

    The rate bound was 90 % until 2026-12-18: on the Intel Xeon CI machines the busy rate was
    within 10 % of idle, on the AMD EPYC 2-core machine of that afternoon 40.2-42.9 against
    50.1-50.4 ticks/s (80-86 %, longest gaps 65-80 ms) with 0.3.7's code as with 0.3.8's.
    There `top -H` showed the window's own software-OpenGL threads (llvmpipe-0/1) at about 45 %
    of a core each during the VO, beside the worker process (niced, SCHED_IDLE, one thread);
    a busy SCHED_IDLE process alone cost a sleeping loop no ticks. What made the window draw
    during the VO (found 2026-12-18 afternoon): not VTK (no render event in that time) but Qt
    composing the whole window through OpenGL at each of the progress bars' repaints (the
    viewer is a QOpenGLWidget), 20 a second; since 0.3.9 they are redrawn at most every
    250 ms (``test_progress_bars_are_redrawn_at_most_four_times_a_second``). The stall bound
    (what a user sees) stays 100 ms.

    The rate is ticks per second of the *measured* time between the first and the last tick:
    ``qtbot.wait(2000)`` itself lasts 1.9-2.1 s here, so counting ticks in it gave +-5 % of
    noise by itself (an idle 105 against a busy 93 failed a CI run whose gaps were all 20 ms).
    """
    import time

    from stelaevis.gui.process import ProcessWorker

    def tick_rate():
        stamps = []
        timer = QTimer()
        timer.setInterval(20)
        timer.timeout.connect(lambda: stamps.append(time.perf_counter()))
        timer.start()
        qtbot.wait(2000)
        timer.stop()
        gaps = np.diff(stamps)
        assert len(stamps) >= 50, f"the event loop got only {len(stamps)} ticks in 2 s"
        return (len(stamps) - 1) / (stamps[-1] - stamps[0]), float(gaps.max())

    window.ctrl.process_worker = ProcessWorker()        # what stelaevis-gui sets up
    try:
        mesh = synthetic.plane(size=(200.0, 200.0), spacing=200.0 / 708)   # 502 681 vertices
        assert mesh.n_cells >= 1_000_000
        window.ctrl.open_mesh(mesh, path=None)
        idle(window, 120000)
        idle_rate, _ = tick_rate()                       # the idle baseline
        panel = window.processing
        panel.select("vo")
        panel.set_values({"radius": 3.0, "samples": 16})
        qtbot.mouseClick(panel.run_button, Qt.LeftButton)
        task = window.ctrl.runner.current
        qtbot.waitUntil(lambda: task.progress_seen > 0.0, timeout=120000)   # computing now
        busy_rate, busy_gap = tick_rate()
        still_running = window.ctrl.runner.busy
        qtbot.waitUntil(lambda: not window.ctrl.runner.busy, timeout=300000)
        idle(window)
        print(f"20 ms timer: {idle_rate:.1f} ticks/s idle, {busy_rate:.1f} during VO, "
              f"longest gap {1000 * busy_gap:.0f} ms")
        assert still_running, "VO ended before the measurement window: use a larger mesh"
        assert busy_rate >= 0.75 * idle_rate, (busy_rate, idle_rate)
        assert busy_gap <= 0.100, f"the event loop stalled {1000 * busy_gap:.0f} ms during VO"
        assert task.status == "ok" and not window.reporter.history
        lay = window.ctrl.doc.layers[-1]
        vo = np.asarray(lay.data.point_data["vo"])
        inner = np.asarray(lay.data.point_data["open_border"]) == 0
        assert np.median(vo[inner]) == pytest.approx(1.0, abs=0.05)   # a plane: VO = 1
    finally:
        window.ctrl.process_worker.close()
