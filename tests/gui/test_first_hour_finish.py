"""The first hour's smaller items (issue 16), driven through the window: the sherd seen side-on
with its rim up, a raised carving's height, the mesh report without horizontal scrolling, Clean
advice that goes once Clean has done what it can, a scale bar of round lengths, named
viewpoints in projects and reordering the layers."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import pyvista as pv
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication

from stelaevis import synthetic
from stelaevis.gui.viewer import length_label, nice_length

pytestmark = pytest.mark.gui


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


def _jar():
    """A whole jar, open at the mouth: base r 0..30 at z = 0, belly r = 50, rim r = 15 at
    z = 90 (wider at the belly than at the rim), tilted and moved."""
    from scipy.spatial.transform import Rotation

    zs = np.linspace(0, 90, 61)
    rs = np.interp(zs, [0, 35, 75, 90], [30, 50, 18, 15])
    prof = np.vstack([np.column_stack([np.linspace(0, 30, 11)[:-1], np.zeros(10)]),
                      np.column_stack([rs, zs])])
    line = pv.lines_from_points(np.column_stack([prof[:, 0], np.zeros(len(prof)), prof[:, 1]]))
    surf = line.extrude_rotate(resolution=60, capping=False).triangulate().clean()
    Rm = Rotation.from_euler("xyz", [70, 20, 10], degrees=True).as_matrix()
    return pv.PolyData(np.asarray(surf.points) @ Rm.T + 5.0, surf.faces), Rm @ [0, 0, 1.0]


def test_sherd_axis_turns_the_view_side_on_and_the_profile_has_the_rim_up(
        window, qtbot, idle, no_errors, tmp_path):
    jar, _ = _jar()
    window.ctrl.open_mesh(jar, path=None)
    idle(window)
    panel = window.processing
    panel.select("sherd_axis")
    n = len(window.ctrl.doc.layers)
    qtbot.mouseClick(panel.run_button, Qt.LeftButton)
    qtbot.waitUntil(lambda: len(window.ctrl.doc.layers) == n + 1 or bool(window.reporter.history),
                    timeout=120000)
    idle(window)
    no_errors(window)
    # the positioned jar: axis +z; the camera looks across it (not down it), the axis is up
    view = np.asarray(window.viewer.view_direction())
    up = np.asarray(window.viewer.view_up())
    assert abs(float(view @ [0, 0, 1])) < 1e-6
    assert float(up @ [0, 0, 1]) > 1 - 1e-9
    # the sherd (at +x in the drawing position) is on the right of the axis
    right = np.cross(view, up)
    assert float(right @ [1, 0, 0]) > 1 - 1e-9
    # the profile drawing has the rim (r = 15 mm) at the top, the base at the bottom
    out = tmp_path / "jar.svg"
    window.ctrl.export_sherd_profile(str(out))
    no_errors(window)
    pts = np.array([[float(a), float(b)] for a, b in
                    re.findall(r"([\d.]+),([\d.]+)", out.read_text())])
    top, bottom = pts[np.argmin(pts[:, 1])], pts[np.argmax(pts[:, 1])]
    assert top[0] - 5.0 == pytest.approx(15.0, abs=1.0)          # 5 mm paper margin
    assert bottom[1] - top[1] == pytest.approx(90.0, abs=1.0)


def _bump_plane(height):
    """A 40 mm square plane (0.5 mm grid) with a Gaussian bump of ``height`` (< 0: a dimple)
    at its centre, sigma 2 mm."""
    m = synthetic.plane(size=40, spacing=0.5)
    P = np.asarray(m.points).copy()
    P[:, 2] += height * np.exp(-(P[:, 0] ** 2 + P[:, 1] ** 2) / (2 * 2.0 ** 2))
    m.points = P
    return m


@pytest.mark.parametrize("height", [2.0, -2.0])
def test_carving_depth_says_sunken_or_raised(window, qtbot, idle, no_errors, height):
    window.ctrl.open_mesh(_bump_plane(height), path=None)
    idle(window)
    window.ctrl.brush((0.0, 0.0, height), 6.0)
    window.ctrl.measure_region()
    idle(window)
    no_errors(window)
    t = window.measure.table
    rows = [[t.item(r, c).text() for c in range(4)] for r in range(t.rowCount())]
    row = next(r for r in rows if "height" in r[0] or "depth" in r[0])
    if height > 0:      # a raised bird: its height, positive, and the Method column says so
        assert row[0] == "raised height"
        assert row[3].startswith("raised carving (relief): height above the reference")
    else:
        assert row[0] == "carving depth (sunken)"
        assert row[3].startswith("sunken carving: depth below the reference")
    # the peak of the bump, 99th percentile over the painted vertices: close to |height|
    assert float(row[1]) == pytest.approx(abs(height), abs=0.15)


def test_mesh_report_wraps_long_values_without_horizontal_scrolling(window, qtbot, idle,
                                                                    tmp_path):
    import stelaevis

    deep = tmp_path / ("a_very_long_folder_name_of_a_fieldwork_campaign_" * 3) / "scans"
    deep.mkdir(parents=True)
    path = deep / "stela_fragment_with_a_long_file_name_from_the_scanner_software.ply"
    stelaevis.write(synthetic.plane(size=10, spacing=1.0), str(path))
    window.open_file(str(path), "mm")
    idle(window)
    window.left_tabs.setCurrentWidget(window.report)
    qtbot.wait(50)
    text = window.report.text
    shown = text.toPlainText()
    assert str(path) in re.sub(r"\n *", "", shown)
    # a long value continues under its column (hanging indent), not at the left edge
    lines = shown.splitlines()
    first = next(i for i, x in enumerate(lines) if x.startswith("file "))
    col = len(lines[first]) - len(lines[first][4:].lstrip())
    assert lines[first + 1].startswith(" " * col) and not lines[first + 1][col].isspace()
    # the panel's own wrapping never has to break a line (each block is one laid-out line)
    doc = text.document()
    assert all(doc.findBlockByNumber(i).layout().lineCount() == 1
               for i in range(doc.blockCount()))
    bar = text.horizontalScrollBar()
    assert bar.maximum() == 0 and not bar.isVisible()
    assert text.document().size().width() <= text.viewport().width() + 1


def _mobius(n=60, m=5, R=20.0, w=5.0):
    """A Möbius strip (mm): not orientable, which Clean cannot repair."""
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.linspace(-w, w, m)
    U, W = np.meshgrid(u, v, indexing="ij")
    P = np.column_stack([((R + W * np.cos(U / 2)) * np.cos(U)).ravel(),
                         ((R + W * np.cos(U / 2)) * np.sin(U)).ravel(),
                         (W * np.sin(U / 2)).ravel()])
    F = []
    for i in range(n):
        for j in range(m - 1):
            if i < n - 1:
                a, b, c, d = i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1
            else:           # the twist: u = 2 pi is u = 0 with v -> -v
                a, b, c, d = i * m + j, m - 1 - j, m - 2 - j, i * m + j + 1
            F += [[3, a, b, c], [3, a, c, d]]
    return pv.PolyData(P, np.array(F).ravel())


def test_clean_advice_goes_once_clean_has_done_what_it_can(window, qtbot, idle, no_errors):
    window.ctrl.open_mesh(_mobius(), path=None)
    idle(window)
    assert "Cleaning is recommended" in " ".join(window.report.text.toPlainText().split())
    qtbot.mouseClick(window.report.clean_button, Qt.LeftButton)
    idle(window)
    no_errors(window)
    rep = window.ctrl.doc.report
    assert window.ctrl.doc.cleaned and not rep.orientation_consistent   # not repairable
    text = " ".join(window.report.text.toPlainText().split())     # unwrapped
    assert "Cleaning is recommended" not in text
    assert "Clean has repaired all it can; left:" in text
    assert f"{rep.n_inconsistent_edges} edges of inconsistent orientation" in text
    # a mesh that Clean makes clean: the advice goes, nothing replaces it
    plane = synthetic.plane(size=10, spacing=1.0)
    dirty = pv.PolyData(np.vstack([plane.points, [[50.0, 50.0, 0.0]]]), plane.faces)
    window.ctrl.open_mesh(dirty, path=None)
    idle(window)
    assert "Cleaning is recommended" in " ".join(window.report.text.toPlainText().split())
    qtbot.mouseClick(window.report.clean_button, Qt.LeftButton)
    idle(window)
    text = " ".join(window.report.text.toPlainText().split())
    assert window.ctrl.doc.report.is_clean
    assert "Cleaning is recommended" not in text and "Clean has" not in text


def test_nice_lengths():
    assert [nice_length(x) for x in (67.5, 9.99, 1.0, 0.3, 1234.0, 0.0123)] == \
        [50.0, 5.0, 1.0, 0.2, 1000.0, 0.01]
    assert [length_label(x) for x in (50.0, 0.2, 1000.0, 2000.0, 0.01)] == \
        ["50 mm", "0.2 mm", "1 m", "2 m", "10 µm"]
    assert nice_length(0.0) == 0.0


def test_scale_bar_reads_a_round_length_that_follows_the_zoom(window, qtbot, idle):
    window.ctrl.open_mesh(synthetic.plane(size=270, spacing=5.0), path=None)
    idle(window)
    v = window.viewer
    v.render()
    label, length = v.scale_bar_label, v.scale_bar_length
    assert re.fullmatch(r"[125]0* (mm|m|µm)|0\.0*[125] mm", label), label
    assert not label.split()[0].endswith(".")
    # the bar's drawn length in pixels is its length at the view's scale: 10-25 % of the width
    bar, _, poly = v.scale_bar
    P = np.array([poly.GetPoint(i) for i in range(2)])
    px = P[1, 0] - P[0, 0]
    ren = window.plotter.renderer
    w, h = ren.GetSize()
    cam = ren.GetActiveCamera()
    world_h = 2 * cam.GetDistance() * math.tan(math.radians(cam.GetViewAngle()) / 2)
    assert px == pytest.approx(length / (world_h / h), rel=1e-6)
    assert 0.1 * w <= px <= 0.25 * w + 1e-6
    window.plotter.camera.zoom(4.0)
    v.render()
    assert v.scale_bar_length < length                    # zoomed in: a shorter round length
    assert re.fullmatch(r"[125]0* (mm|m|µm)|0\.0*[125] mm", v.scale_bar_label)


def test_named_viewpoints_round_trip_through_a_project(make_window, qtbot, idle, no_errors,
                                                       tmp_path):
    import stelaevis

    win = make_window()
    path = tmp_path / "plane.ply"
    stelaevis.write(_bump_plane(2.0), str(path))
    win.open_file(str(path), "mm")
    idle(win)
    win.plotter.view_xz()
    win.plotter.camera.azimuth = 30.0
    win.viewer.render()

    def name_it():
        dlg = QApplication.activeModalWidget()
        dlg.setTextValue("from the south")
        dlg.accept()

    wait = _when(qtbot, lambda: QApplication.activeModalWidget() is not None, name_it)
    QTimer.singleShot(0, win.save_viewpoint_dialog)
    wait()
    qtbot.waitUntil(lambda: "from the south" in win.ctrl.viewpoints, timeout=5000)
    saved = win.viewer.camera_state()
    win.plotter.view_xy()
    win.viewer.render()
    acts = {a.text(): a for a in win.viewpoints_menu.actions()}
    acts["from the south"].trigger()                          # View ▸ Viewpoints ▸ ...
    np.testing.assert_allclose(win.viewer.camera_state()["position"], saved["position"],
                               atol=1e-9)
    project = tmp_path / "work.stelaevis.json"
    win.ctrl.save_project(str(project))
    no_errors(win)
    other = make_window("other.ini")
    other.ctrl.open_project(str(project))
    idle(other)
    no_errors(other)
    assert list(other.ctrl.viewpoints) == ["from the south"]
    other.plotter.view_yz()
    other.viewer.render()
    acts = {a.text(): a for a in other.viewpoints_menu.actions()}
    acts["from the south"].trigger()
    state = other.viewer.camera_state()
    for k in ("position", "focal_point", "view_up"):
        np.testing.assert_allclose(state[k], saved[k], atol=1e-9)


def test_layers_reorder_and_the_order_is_kept_in_the_project(make_window, qtbot, idle,
                                                             no_errors, tmp_path):
    import stelaevis

    win = make_window()
    path = tmp_path / "plane.ply"
    stelaevis.write(_bump_plane(2.0), str(path))
    win.open_file(str(path), "mm")
    idle(win)
    panel = win.processing
    for op in ("curvature_coloring", "relief_edges"):
        panel.select(op)
        n = len(win.ctrl.doc.layers)
        qtbot.mouseClick(panel.run_button, Qt.LeftButton)
        qtbot.waitUntil(lambda n=n: len(win.ctrl.doc.layers) == n + 1, timeout=120000)
        idle(win)
    no_errors(win)
    doc = win.ctrl.doc
    before = [x.id for x in doc.layers if x.kind != "surface"]
    assert len(before) >= 2
    lst = win.layers.list

    def listed():
        return [lst.item(i).data(Qt.UserRole) for i in range(1, lst.count())]

    assert listed() == before
    last = before[-1]
    item = next(lst.item(i) for i in range(lst.count()) if lst.item(i).data(Qt.UserRole) == last)
    item.setSelected(True)
    qtbot.mouseClick(win.layers.up_button, Qt.LeftButton)     # Move up
    after = before[:-2] + [last, before[-2]]
    assert [x.id for x in doc.layers if x.kind != "surface"] == after
    assert listed() == after
    assert [it.data(Qt.UserRole) for it in lst.selectedItems()] == [last]  # still selected
    if len(before) == 2:
        qtbot.mouseClick(win.layers.up_button, Qt.LeftButton)    # already first: stays
        assert listed() == after
    qtbot.mouseClick(win.layers.down_button, Qt.LeftButton)
    assert listed() == before
    qtbot.mouseClick(win.layers.up_button, Qt.LeftButton)
    assert listed() == after
    project = tmp_path / "work.stelaevis.json"
    win.ctrl.save_project(str(project))
    other = make_window("other.ini")
    other.ctrl.open_project(str(project))
    idle(other)
    no_errors(other)
    assert [x.id for x in other.ctrl.doc.layers if x.kind != "surface"] == after
