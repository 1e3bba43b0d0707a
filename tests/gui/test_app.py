"""The desktop app driven through its real widgets under Xvfb (pytest-qt, no mocks).

Each test opens a real window (the product's plotter: no render timer), does what a user
does — open a file, run a method from the panel, pick points, draw a section, export — through
the same controller calls the mouse and menus make, and reads the result back.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer

from stelaevis import synthetic

pytestmark = pytest.mark.gui


def _write(mesh, path) -> str:
    import stelaevis

    stelaevis.write(mesh, str(path), overwrite=True)
    return str(path)


@pytest.fixture(scope="module")
def dimple_mesh():
    # hemispherical dimple R = 5 mm in a 30 mm plane, 0.5 mm spacing (small: fast tests)
    return synthetic.dimple(R=5.0, size=30.0, spacing=0.5)


def _require(win, *ops):
    """The operations are part of the product: one that is unavailable (its filter failed to
    import) fails the test with the reason; it does not skip."""
    for op in ops:
        ok, why = win.processing._available[op]
        assert ok, f"operation {op!r} is unavailable: {why}"


def _require_enabled(button):
    """A tool of the product that the window disabled (its library piece is missing) fails."""
    assert button.isEnabled(), f"{button.text()!r} is disabled: {button.toolTip()}"


def _open(win, qtbot, idle, path, units="mm"):
    win.open_file(str(path), units)
    idle(win)
    assert win.ctrl.doc.is_open


# ------------------------------------------------------------------------------ opening
def test_open_file_shows_report_and_remembers_it(window, qtbot, idle, no_errors, tmp_path,
                                                 dimple_mesh):
    path = _write(dimple_mesh, tmp_path / "dimple.ply")
    _open(window, qtbot, idle, path)
    no_errors(window)
    doc = window.ctrl.doc
    assert doc.mesh.n_points == dimple_mesh.n_points
    np.testing.assert_allclose(doc.mesh.points, dimple_mesh.points, atol=1e-4)
    assert window.report.text.toPlainText().strip() != ""
    assert window.recent_files()[0].endswith("dimple.ply")
    assert window.recent_menu.actions()[0].text() == "dimple.ply"
    # drop another file on the window (a real QDropEvent), then reopen the first from the menu
    from PySide6.QtCore import QMimeData, QPointF, QUrl
    from PySide6.QtGui import QDropEvent

    other = _write(synthetic.plane(size=12, spacing=1.0), tmp_path / "other.ply")
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(other)])
    drop = QDropEvent(QPointF(10, 10), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    window.dropEvent(drop)
    idle(window)
    assert window.ctrl.doc.path == other and window.recent_files()[1].endswith("dimple.ply")
    window.recent_menu.actions()[1].trigger()
    qtbot.waitUntil(lambda: window.ctrl.doc.path.endswith("dimple.ply"), timeout=20000)
    idle(window)
    assert window.processing.run_button.isEnabled() == window.processing._available["vo"][0]


@pytest.mark.filterwarnings("ignore:.*units not given:UserWarning")
def test_units_are_asked_when_guessed(window, qtbot, idle, tmp_path, dimple_mesh):
    # a 30 mm object written in metres (0.03 units across): the reader guesses metres; the
    # user says millimetres instead, and the file is read again in that unit
    small = dimple_mesh.copy()
    small.points = np.asarray(small.points) / 1000.0
    faces = small.faces.reshape(-1, 4)[:, 1:] + 1
    path = tmp_path / "tiny.obj"        # a bare OBJ that states no unit
    path.write_text("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in small.points)
                    + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))
    asked = []

    def ask(p, guess):
        asked.append(guess)
        return "mm"

    window.ctrl.ask_units = ask
    window.open_file(str(path))
    qtbot.waitUntil(lambda: window.ctrl.doc.is_open, timeout=20000)
    assert asked == ["m"]
    diag = window.ctrl.doc.mesh.length
    assert diag == pytest.approx(small.length, rel=1e-3)   # read as mm: not scaled


def test_bad_file_becomes_a_dialog_not_a_crash(window, qtbot, idle, tmp_path):
    bad = tmp_path / "broken.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    window.open_file(str(bad), "mm")
    idle(window)
    assert not window.ctrl.doc.is_open
    title, exc = window.reporter.history[-1]
    assert "failed" in title and "broken.ply" in str(exc)
    # the app still works afterwards
    window.ctrl.reporter.history.clear()
    window.open_file(str(_write(synthetic.plane(size=10, spacing=1.0), tmp_path / "p.ply")),
                     "mm")
    idle(window)
    assert window.ctrl.doc.is_open and not window.reporter.history


# ------------------------------------------------------------------------------ processing
def _run_from_panel(win, qtbot, op_id, values):
    panel = win.processing
    panel.select(op_id)
    panel.set_values(values)
    # a run that has just added its layer may still be finishing (the button comes back when
    # the window has handled the worker's "ended"): wait for that, at most 60 s, then it must
    # be enabled
    try:
        qtbot.waitUntil(panel.run_button.isEnabled, timeout=60000)
    except qtbot.TimeoutError:
        pass
    assert panel.run_button.isEnabled(), panel.run_button.toolTip()
    n = len(win.ctrl.doc.layers)
    qtbot.mouseClick(panel.run_button, Qt.LeftButton)
    return n


@pytest.mark.slow
def test_vo_on_the_sample_stela_from_the_panel(window, qtbot, idle, no_errors):
    _require(window, "vo")
    sample_action = window.samples_menu.actions()[0]
    assert sample_action.text() == "stela_closed"
    sample_action.trigger()                       # File ▸ Open sample ▸ stela_closed
    idle(window)
    qtbot.waitUntil(lambda: window.ctrl.doc.is_open, timeout=30000)
    assert "watertight" in window.report.text.toPlainText()
    # the fast preset (Part II: 10 samples are enough for VO)
    n = _run_from_panel(window, qtbot, "vo", {"radius": 10.0, "samples": 10})
    assert window.processing.cancel_button.isEnabled()
    qtbot.waitUntil(lambda: len(window.ctrl.doc.layers) == n + 1, timeout=90000)
    no_errors(window)
    doc = window.ctrl.doc
    lay = doc.layers[-1]
    assert lay.kind == "scalar" and lay.array == "vo" and doc.active == lay.id
    assert lay.params == {"radius": 10.0, "samples": 10, "seed": 0}
    vo = np.asarray(lay.data.point_data["vo"])
    carved = np.asarray(doc.mesh.point_data["carved_mask"]).astype(bool)
    # VO < 1 in the carvings, about 1 (plane value) on the flat face
    assert np.median(vo[carved]) < 0.9 < np.median(vo[~carved & (vo > 0.95)])
    # the view shows it decile-clipped, carvings dark
    shown = window.viewer.last_display
    assert shown is not None and len(shown) == doc.mesh.n_points
    assert np.median(shown[carved]) < 0.5 * np.median(shown[~carved])
    assert window.processing.progress.value() == 1000
    assert window.layers.list.count() == 2        # "plain surface" + the VO layer
    # restyle: invert flips the grey levels of the shown layer
    before = window.viewer.last_display.copy()
    window.layers.invert.setChecked(True)
    assert lay.style.invert
    np.testing.assert_array_equal(window.viewer.last_display.astype(int), 255 - before)
    # switch back to the plain surface
    window.layers._clicked(window.layers.list.item(0))
    assert doc.active is None and window.viewer.last_display is None


@pytest.mark.slow
def test_the_panel_vo_is_exact_unless_samples_are_given(window, qtbot, idle, no_errors):
    """The VO form starts on "exact" (the exact VO, issue 15): a dimple's bottom gets the
    analytic (8R - 3r) / (8R + 3r) within the exact method's 3 %; a sample count runs the
    sampled VO from the same form."""
    from stelaevis._core.provenance import history

    window.ctrl.open_mesh(synthetic.dimple(R=5.0, size=20.0, spacing=0.5), path=None)
    idle(window)
    panel = window.processing
    panel.select("vo")
    assert panel.values()["samples"] is None                     # "exact" ticked
    seed = panel.fields["seed"]                                  # no pattern to choose
    assert not seed.isEnabled() and not panel.form.labelForField(seed).isEnabled()
    panel.fields["samples"].auto.setChecked(False)
    assert seed.isEnabled() and panel.form.labelForField(seed).isEnabled()
    panel.fields["samples"].auto.setChecked(True)
    assert not seed.isEnabled()
    panel.select("vo_sampled")                                   # always sampled
    assert panel.fields["seed"].isEnabled()
    panel.select("vo")
    runs = {}
    for samples in (None, 16):
        n = _run_from_panel(window, qtbot, "vo", {"radius": 2.5, "samples": samples})
        qtbot.waitUntil(lambda n=n: len(window.ctrl.doc.layers) == n + 1, timeout=90000)
        no_errors(window)
        lay = window.ctrl.doc.layers[-1]
        assert lay.params["samples"] == samples
        runs[samples] = history(lay.data)[-1]["parameters"]["vo_algorithm"], lay
    assert runs[None][0] == "exact" and runs[16][0] == "sampled"
    mesh = window.ctrl.doc.mesh
    bottom = int(np.argmin(np.linalg.norm(np.asarray(mesh.points)[:, :2], axis=1)))
    vo = np.asarray(runs[None][1].data.point_data["vo"])
    assert vo[bottom] == pytest.approx((40 - 7.5) / (40 + 7.5), rel=0.03)


def test_cancel_stops_a_long_run(window, qtbot, idle, tmp_path):
    _require(window, "ao_sphere")
    mesh = synthetic.plane(size=120, spacing=0.4)        # ~90 k vertices
    window.ctrl.open_mesh(mesh, path=None)
    idle(window)
    _run_from_panel(window, qtbot, "ao_sphere", {"radius": 5.0, "samples": 2000})
    task = window.ctrl.runner.current
    assert task is not None
    qtbot.waitUntil(lambda: window.processing.progress.value() > 0, timeout=60000)
    assert window.processing.cancel_button.isEnabled()
    qtbot.mouseClick(window.processing.cancel_button, Qt.LeftButton)
    with qtbot.waitSignal(task.ended, timeout=60000) as blocker:
        pass
    from stelaevis._core.errors import Cancelled

    assert blocker.args == ["cancelled"] or task.status == "cancelled"
    assert isinstance(task.error, Cancelled)
    assert task.progress_seen < 0.5                 # stopped early, not at the end
    idle(window)
    assert window.ctrl.doc.layers == []
    assert window.processing.progress.format().endswith("cancelled")
    assert not window.reporter.history              # a cancel is not an error


@pytest.mark.slow
def test_event_loop_turns_during_a_computation_on_1m_triangles(window, qtbot, idle):
    """VO on 1 M triangles in the worker process (what ``stelaevis-gui`` sets up): the event loop
    keeps turning (a 20 ms timer ticks at least 20 times per measured second, and no gap
    exceeds 250 ms), and Cancel ends the run.

    The GUI tests' windows otherwise run operations on a thread (``--in-thread``). That mode
    is not held to this: Open3D keeps the GIL while it builds the ray scene's BVH, which froze
    the window for 0.5-2.4 s on 1 M triangles (measured 2026-12-17 23:58 UTC; a CI run then saw
    39 ticks in 2 s), so the worker process is the app's default. The tick rate is taken over
    the measured time (first to last tick), not over ``qtbot.wait``'s own, varying length.
    """
    import time

    from stelaevis.gui.process import ProcessWorker

    _require(window, "vo")
    window.ctrl.process_worker = ProcessWorker()        # what stelaevis-gui sets up
    try:
        mesh = synthetic.plane(size=(353.0, 353.0), spacing=0.5)    # 707² · 2 ≈ 1.0 M triangles
        assert mesh.n_cells >= 990_000
        window.ctrl.open_mesh(mesh, path=None)
        idle(window, 120000)
        stamps = []
        timer = QTimer()
        timer.setInterval(20)
        timer.timeout.connect(lambda: stamps.append(time.perf_counter()))
        _run_from_panel(window, qtbot, "vo", {"radius": 3.0, "samples": 16})
        task = window.ctrl.runner.current
        timer.start()
        qtbot.wait(2000)                      # 2 s of computing: a free loop ticks ~100 times
        still_running = window.ctrl.runner.busy
        timer.stop()
        window.ctrl.cancel()
        idle(window, 120000)
    finally:
        window.ctrl.process_worker.close()
    assert still_running, "the computation ended before the measurement window"
    assert len(stamps) >= 20, f"only {len(stamps)} timer ticks in 2 s: the UI froze"
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    gap = float(np.diff(stamps).max())
    assert rate >= 20.0, f"{rate:.1f} timer ticks per second during the computation"
    assert gap <= 0.250, f"the event loop stalled {1000 * gap:.0f} ms"
    assert task.status in ("cancelled", "ok")


def test_an_idle_window_does_not_render_but_a_change_does(window, qtbot, idle, dimple_mesh):
    """The window has no render timer (pyvistaqt's ``auto_update``, which rendered the scene
    every second: 2.79 s of the GUI's CPU per 5 idle seconds with 1 M triangles on llvmpipe,
    measured 2026-12-18): idle it renders nothing, and what changes the view renders it."""
    renders = []
    window.plotter.render_window.AddObserver("StartEvent", lambda *_: renders.append(1))
    assert not window.plotter.render_timer.isActive()
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    qtbot.waitUntil(lambda: len(renders) > 0, timeout=5000)   # opening renders the mesh
    qtbot.wait(300)
    before = len(renders)
    qtbot.wait(2500)                                           # 2.5 s idle: no render
    assert len(renders) == before, len(renders) - before
    window.light.azimuth.setValue(window.light.azimuth.value() + 30)   # the light slider
    qtbot.waitUntil(lambda: len(renders) > before, timeout=5000)


def test_progress_bars_are_redrawn_at_most_four_times_a_second(window, qtbot, idle):
    """A task that reports progress 200 times a second (the task forwards it at ~20 Hz) has its
    two progress bars redrawn at most every ``PROGRESS_INTERVAL_MS`` (250 ms), and a value that
    comes sooner is shown when the interval is over, not dropped.

    Every repaint of a widget composes the whole window through OpenGL (the viewer is a
    QOpenGLWidget): on a software renderer a 20 Hz bar took the GUI process 0.39-0.45 s CPU per
    2 s, 0.15 s at 5 Hz (2026-12-18, AMD EPYC 2-core machine, Xvfb). Bound: t seconds of
    reports (1.2 s asked, longer on a loaded machine: measured) give at most t / 0.25 + 1
    redraws, plus one for the held value (the start's 0 and the end's 1000 not counted); 3 at
    least. Without the throttle a run gave 55.
    """
    import time

    interval = window.PROGRESS_INTERVAL_MS
    assert interval == 250
    seen = {"forwarded": 0, "status": [], "panel": []}
    window.ctrl.runner.progressed.connect(
        lambda f, m: seen.__setitem__("forwarded", seen["forwarded"] + 1))
    window.status_progress.valueChanged.connect(seen["status"].append)
    window.processing.progress.valueChanged.connect(seen["panel"].append)
    held = {}

    def work(progress):
        held["t0"] = time.monotonic()
        for i in range(240):                    # 1.2 s of reports at 200 Hz
            progress(0.5 * i / 240, "counting")
            time.sleep(0.005)
        held["reports_s"] = time.monotonic() - held["t0"]
        time.sleep(0.06)                        # past the task's own 50 ms (it drops)
        progress(0.7, "held")                   # within 250 ms of the window's last redraw
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.8:
            held.setdefault("shown", None)
            if window.status_progress.value() == 700:   # read from this thread: a plain int
                held["shown"] = time.monotonic() - t0
                break
            time.sleep(0.01)
        return True

    window.ctrl.runner.start(work, "counting")
    idle(window, 30000)
    assert seen["forwarded"] >= 15, seen["forwarded"]      # the task forwarded ~20 Hz
    for name in ("status", "panel"):
        changes = [v for v in seen[name] if v not in (0, 1000)]
        most = held["reports_s"] / (interval / 1000.0) + 2
        assert 3 <= len(changes) <= most, (name, held["reports_s"], seen[name])
    assert held.get("shown") is not None, "the held value 0.7 was never shown"
    assert held["shown"] <= interval / 1000.0 + 0.3, held


# ------------------------------------------------------------------------------ measurements
def test_distance_from_programmatic_picks(window, qtbot, idle, no_errors):
    window.ctrl.open_mesh(synthetic.plane(size=60, spacing=1.0), path=None)
    idle(window)
    window.set_mode("distance")
    window.ctrl.pick("distance", (-15.0, 0.0, 0.0))
    window.ctrl.pick("distance", (15.0, 0.0, 0.0))
    idle(window)
    no_errors(window)
    recs = window.ctrl.meas.records
    assert [r.kind for r in recs] == ["euclidean_distance", "geodesic_distance"]
    assert recs[0].value == pytest.approx(30.0, abs=1e-9)
    assert recs[1].value == pytest.approx(30.0, rel=0.01)       # flat: geodesic = straight
    assert window.measure.table.rowCount() == 2
    assert window.measure.table.item(0, 1).text().startswith("30")
    # the geodesic path is drawn
    assert "path:1" in window.viewer.plotter.actors


def test_region_brush_measures_the_dimple(window, qtbot, idle, no_errors, tmp_path,
                                          dimple_mesh):
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    window.set_mode("brush")
    window.ctrl.brush_radius = 5.2
    window.ctrl.pick("brush", (0.0, 0.0, 0.0))
    assert window.ctrl.meas.region_info["vertices"] > 100
    qtbot.mouseClick(window.measure.region_button, Qt.LeftButton)
    idle(window)
    no_errors(window)
    kinds = {r.kind: r for r in window.ctrl.meas.records}
    R = 5.0
    # ALGORITHMS §C2: hemispherical dimple volume (2/3)πR³; depth R
    assert kinds["carving_volume"].value == pytest.approx(2 / 3 * math.pi * R**3, rel=0.05)
    assert kinds["carving_depth"].value == pytest.approx(R, rel=0.05)
    assert kinds["region_area"].value > math.pi * R**2
    # export the table
    out_csv, out_json = tmp_path / "m.csv", tmp_path / "m.json"
    window.ctrl.export_measurements(str(out_csv))
    window.ctrl.export_measurements(str(out_json))
    assert out_csv.read_text().count("\n") == 1 + len(window.ctrl.meas.records)
    data = json.loads(out_json.read_text())
    assert len(data["measurements"]) == len(window.ctrl.meas.records)


def test_volume_of_a_closed_mesh(window, qtbot, idle, no_errors):
    box = synthetic.box(size=(40.0, 30.0, 20.0), spacing=2.0)
    window.ctrl.open_mesh(box, path=None)
    idle(window)
    qtbot.mouseClick(window.measure.volume_button, Qt.LeftButton)
    idle(window)
    no_errors(window)
    assert window.ctrl.meas.records[-1].value == pytest.approx(40 * 30 * 20, rel=1e-6)


# ------------------------------------------------------------------------------ sections
def test_section_line_plots_a_true_scale_profile(window, qtbot, idle, no_errors, tmp_path,
                                                 dimple_mesh):
    _require_enabled(window.measure.mode_buttons["section"])
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    window.viewer.plotter.view_xy()
    window.set_mode("section")
    window.ctrl.pick("section", (-12.0, 0.0, 0.0))
    window.ctrl.pick("section", (12.0, 0.0, 0.0))
    idle(window)
    no_errors(window)
    assert window.ctrl.sections.current is not None
    axes = window.section.data_axes()
    assert axes
    xs = np.concatenate([ln.get_xdata() for ln in axes[0].get_lines()])
    ys = np.concatenate([ln.get_ydata() for ln in axes[0].get_lines()])
    assert len(xs) > 20
    assert np.ptp(xs) == pytest.approx(24.0, rel=0.1)        # true scale, mm
    assert np.nanmin(ys) == pytest.approx(np.nanmax(ys) - 5.0, abs=0.5)   # dimple depth
    for kind in ("svg", "csv"):
        out = tmp_path / f"s.{kind}"
        window.ctrl.export_section(str(out))
        assert out.exists() and out.stat().st_size > 100
    no_errors(window)


# ------------------------------------------------------------------------------ documents
def test_projection_dialog_and_rasters_read_back(window, qtbot, idle, no_errors, tmp_path):
    import tifffile

    from stelaevis.gui.dialogs import ProjectionDialog

    plane = synthetic.plane(size=20, spacing=0.5)
    plane.point_data["ramp"] = np.asarray(plane.points[:, 0], dtype=np.float32)  # a layer = x
    window.ctrl.open_mesh(plane, path=None)
    idle(window)
    dlg = ProjectionDialog([("ramp", "ramp")], str(tmp_path / "rasters"), "ramp", window)
    for side, cb in dlg.sides.items():
        cb.setChecked(side == "front")
    dlg.pixel.setValue(0.5)
    opts = dlg.options()
    dlg.close()
    assert opts == {"sides": ["front"], "pixel": 0.5, "layer": "ramp",
                    "folder": str(tmp_path / "rasters")}
    window.ctrl.export_projection(opts["folder"], sides=opts["sides"], pixel=opts["pixel"],
                                  layer=opts["layer"])
    idle(window)
    no_errors(window)
    folder = tmp_path / "rasters"
    dem = tifffile.imread(next(folder.glob("*_dem.tif")))
    # a 20 mm square at 0.5 mm/pixel covers (20/0.5)² = 1600 pixels (plus an empty margin)
    assert np.isfinite(dem).sum() == pytest.approx(40 * 40, rel=0.1)
    assert np.nanmax(dem) - np.nanmin(dem) < 0.05                # flat
    ramp = tifffile.imread(next(folder.glob("*_ramp.tif")))
    row, col = ramp[ramp.shape[0] // 2], ramp[:, ramp.shape[1] // 2]
    row, col = row[np.isfinite(row)], col[np.isfinite(col)]
    along, across = (row, col) if np.ptp(row) > np.ptp(col) else (col, row)
    # x runs along one image axis (which one depends on the principal frame): 0.5 mm/pixel
    assert np.allclose(np.abs(np.diff(along)), 0.5, atol=0.02)
    assert np.ptp(along) == pytest.approx(19.5, abs=0.6) and np.ptp(across) < 1e-3
    sidecar = json.loads(next(folder.glob("*.json")).read_text())
    assert sidecar["pixel_size_mm"] == 0.5 and "ramp" in sidecar["layers"]
    assert len(list(folder.glob("*.png"))) == 1


def test_clean_is_offered_and_runs(window, qtbot, idle, no_errors):
    import pyvista as pv

    plane = synthetic.plane(size=10, spacing=1.0)
    extra = np.vstack([plane.points, [[50.0, 50.0, 0.0], [51.0, 50.0, 0.0]]])
    dirty = pv.PolyData(extra, plane.faces)          # two unreferenced vertices
    window.ctrl.open_mesh(dirty, path=None)
    idle(window)
    assert window.report.clean_button.isEnabled()
    assert "Cleaning is recommended" in window.report.text.toPlainText()
    qtbot.mouseClick(window.report.clean_button, Qt.LeftButton)
    idle(window)
    no_errors(window)
    assert window.ctrl.doc.cleaned and window.ctrl.doc.report.is_clean
    assert window.ctrl.doc.mesh.n_points == plane.n_points


@pytest.mark.slow
def test_project_save_and_reopen(make_window, qtbot, idle, no_errors, tmp_path, dimple_mesh):
    win = make_window()
    mesh_path = _write(dimple_mesh, tmp_path / "d.ply")
    _open(win, qtbot, idle, mesh_path)
    has_vo = win.processing._available["vo"][0]
    if has_vo:
        _run_from_panel(win, qtbot, "vo", {"radius": 2.5, "samples": 10})
        idle(win)
        win.ctrl.doc.set_style(win.ctrl.doc.active, cmap="bone", clip=(0.05, 0.95))
    win.ctrl.pick("distance", (-10.0, 0.0, 0.0))
    win.ctrl.pick("distance", (10.0, 0.0, 0.0))
    idle(win)
    no_errors(win)
    proj = tmp_path / "work.stelaevis.json"
    win.ctrl.save_project(str(proj))
    assert proj.exists()
    # autosave wrote this session's recovery file too
    assert win.ctrl.recovery_path.exists()

    win2 = make_window("other.ini")
    win2.ctrl.open_project(str(proj))
    idle(win2)
    qtbot.waitUntil(lambda: win2.ctrl.doc.is_open, timeout=30000)
    no_errors(win2)
    a, b = win.ctrl, win2.ctrl
    assert b.doc.path == a.doc.path
    assert [lay.to_dict() for lay in b.doc.layers] == [lay.to_dict() for lay in a.doc.layers]
    assert b.doc.active == a.doc.active
    if has_vo:
        np.testing.assert_array_equal(b.doc.layers[0].data.point_data["vo"],
                                      a.doc.layers[0].data.point_data["vo"])
        assert b.doc.layers[0].style.cmap == "bone"
    assert [r.to_dict() for r in b.meas.records] == [r.to_dict() for r in a.meas.records]
    assert win2.measure.table.rowCount() == 2
    if has_vo:
        # without the layer cache the layer is recomputed from its parameters (fixed seed)
        import shutil

        shutil.rmtree(tmp_path / "work.layers")
        win2.ctrl.open_project(str(proj))
        idle(win2)
        qtbot.waitUntil(lambda: len(b.doc.layers) == 1, timeout=30000)
        idle(win2)
        no_errors(win2)
        assert b.doc.layers[0].params == a.doc.layers[0].params
        np.testing.assert_allclose(b.doc.layers[0].data.point_data["vo"],
                                   a.doc.layers[0].data.point_data["vo"], rtol=1e-12)


def test_save_mesh_with_its_layers_and_a_screenshot(window, qtbot, idle, no_errors, tmp_path,
                                                    dimple_mesh):
    import stelaevis

    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    has_vo = window.processing._available["vo"][0]
    if has_vo:
        _run_from_panel(window, qtbot, "vo", {"radius": 2.5, "samples": 10})
        idle(window)
    out = tmp_path / "out.ply"
    window.ctrl.save_mesh(str(out))
    idle(window)
    no_errors(window)
    back = stelaevis.read(str(out), units="mm")
    assert back.n_points == dimple_mesh.n_points
    if has_vo:
        vo = window.ctrl.doc.layers[0].data.point_data["vo"]
        np.testing.assert_allclose(back.point_data["vo"], vo, rtol=1e-6)
        grey = window.viewer.last_display
        np.testing.assert_array_equal(back.point_data["RGB"][:, 0], grey)   # the shown grey
    glb = tmp_path / "out.glb"
    window.ctrl.save_mesh(str(glb))
    idle(window)
    no_errors(window)
    assert glb.read_bytes()[:4] == b"glTF"
    png = tmp_path / "shot.png"
    window.viewer.screenshot(str(png))
    assert png.stat().st_size > 1000


@pytest.mark.slow
def test_autosave_lets_a_new_session_recover_the_work(make_window, qtbot, idle, no_errors,
                                                      tmp_path, dimple_mesh):
    win = make_window()
    _open(win, qtbot, idle, _write(dimple_mesh, tmp_path / "d.ply"))
    win.ctrl.pick("distance", (-10.0, 0.0, 0.0))
    win.ctrl.pick("distance", (10.0, 0.0, 0.0))
    idle(win)
    no_errors(win)
    assert win.ctrl.recovery_path.exists()           # the measurement triggered an autosave
    win2 = make_window("second.ini")
    assert win2.ctrl.pending_recovery() is None      # the first session is alive: not offered
    # "crash" of the first session: its heartbeat stops (shutdown without a clean exit)
    win.ctrl.shutdown(clean_exit=False)
    rec = win2.ctrl.pending_recovery()
    assert rec == str(win.ctrl.recovery_path)
    win2.ctrl.restore_recovery(rec)
    idle(win2)
    qtbot.waitUntil(lambda: win2.ctrl.doc.is_open, timeout=30000)
    idle(win2)
    assert [r.value for r in win2.ctrl.meas.records] == [r.value for r in win.ctrl.meas.records]
    # the work now lives in the second session's recovery file; the old one is gone
    assert not os.path.exists(rec) and win2.ctrl.recovery_path.exists()
    assert win2.ctrl.pending_recovery() is None
    # a clean exit removes the session's recovery file
    win2.ctrl.shutdown(clean_exit=True)
    assert not win2.ctrl.recovery_path.exists()


@pytest.mark.qt_no_exception_capture       # the app's own hook must see the error
def test_unexpected_errors_become_dialogs(window, qtbot, monkeypatch):
    import sys

    from stelaevis.gui.app import install_excepthook

    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    install_excepthook(window.reporter)

    def slot():
        raise RuntimeError("boom in a slot")

    QTimer.singleShot(0, slot)                   # an exception inside a Qt slot
    qtbot.waitUntil(lambda: bool(window.reporter.history), timeout=5000)
    assert window.isVisible()                    # the app is still there
    title, exc = window.reporter.history[-1]
    assert title == "Unexpected error" and "boom" in str(exc)
    window.reporter.quiet = False                 # a real (non-blocking) message box opens
    window.reporter.report("Failed", ValueError("bad radius"))
    boxes = window.reporter._boxes
    assert boxes and "bad radius" in boxes[-1].text()
    assert "bug" in boxes[-1].informativeText()       # not a library error: says so
    window.reporter.close_all()


@pytest.mark.slow
def test_layers_combine_edges_over_occlusion_and_colour_the_enhanced_mesh(
        window, qtbot, idle, no_errors, tmp_path):
    _require(window, "vo", "relief_edges", "enhance", "curvature_coloring")
    groove = synthetic.v_groove(w=4.0, d=1.0, length=30.0, size=40.0, spacing=0.5)
    window.ctrl.open_mesh(groove, path=None)
    idle(window)
    doc = window.ctrl.doc
    _run_from_panel(window, qtbot, "vo", {"radius": 3.0, "samples": 10})
    idle(window)
    vo_id = doc.active
    _run_from_panel(window, qtbot, "relief_edges", {})
    idle(window)
    no_errors(window)
    edges = doc.layers[-1]
    assert edges.kind == "lines" and edges.data.n_lines >= 2      # both borders of the groove
    assert doc.active == vo_id                                    # VO still shown ...
    assert f"lines:{edges.id}" in window.plotter.actors           # ... with the lines on top
    svg = tmp_path / "lines.svg"
    window.ctrl.save_line_drawing(str(svg))
    no_errors(window)
    text = svg.read_text()
    assert "<svg" in text and ("<polyline" in text or "<path" in text)
    # tick the lines off in the layers panel
    item = next(window.layers.list.item(i) for i in range(window.layers.list.count())
                if window.layers.list.item(i).data(Qt.UserRole) == edges.id)
    item.setCheckState(Qt.Unchecked)
    assert not edges.visible and f"lines:{edges.id}" not in window.plotter.actors
    # enhance, then colour the enhanced surface
    _run_from_panel(window, qtbot, "enhance", {"iterations": 2})
    idle(window)
    enhanced = doc.layers[-1]
    assert enhanced.kind == "surface" and doc.active_surface == enhanced.id
    assert window.processing.target.text().endswith(enhanced.name)
    _run_from_panel(window, qtbot, "curvature_coloring", {})
    idle(window)
    no_errors(window)
    col = doc.layers[-1]
    assert col.surface == enhanced.id and doc.active == col.id
    np.testing.assert_array_equal(window.viewer.plotter.actors["surface"].mapper.dataset.points,
                                  enhanced.data.points)
    # the layers panel offers both surfaces
    assert window.layers.surface.count() == 2


def test_raking_light_follows_the_sliders(window, qtbot, idle, dimple_mesh):
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    window.left_tabs.setCurrentWidget(window.light)
    window.light.azimuth.setValue(90)           # from the top of the screen ...
    window.light.elevation.setValue(10)         # ... grazing at 10°
    lights = window.plotter.renderer.lights
    key = max(lights, key=lambda lt: lt.intensity)
    assert key.light_type == key.CAMERA_LIGHT
    np.testing.assert_allclose(key.position, (0.0, math.cos(math.radians(10)),
                                              math.sin(math.radians(10))), atol=1e-9)
    assert window.ctrl.light == {"azimuth": 90.0, "elevation": 10.0, "raking": True}
    # in world coordinates (front view, +y up on screen): the light comes from +y, low
    window.plotter.view_xy()
    d = window.viewer.light_direction()
    assert d[1] == pytest.approx(math.cos(math.radians(10)), abs=1e-6)
    assert abs(d[2]) == pytest.approx(math.sin(math.radians(10)), abs=1e-6)
    window.light.raking.setChecked(False)
    assert window.plotter.renderer.lights[0].light_type == key.HEADLIGHT


def test_section_through_a_plane(window, qtbot, idle, no_errors, dimple_mesh):
    _require_enabled(window.measure.mode_buttons["section"])
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    window.section_plane_dialog()                  # places the plane widget
    assert window.plotter.widgets.plane_widgets
    window.ctrl.add_section_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    idle(window)
    no_errors(window)
    sec = window.ctrl.sections.current
    assert sec.normal == (0.0, 1.0, 0.0) and sec.profile.length > 29.0
    assert "section" in window.plotter.actors


def test_relief_extraction_layer_and_table(window, qtbot, idle, no_errors, tmp_path):
    _require(window, "extract_relief")
    square = synthetic.raised_square(side=20.0, h=1.0, size=40.0, spacing=0.5)
    window.ctrl.open_mesh(square, path=None)
    idle(window)
    _run_from_panel(window, qtbot, "extract_relief", {"base_scale": 8.0, "mode": "raised"})
    idle(window, 90000)
    no_errors(window)
    lay = window.ctrl.doc.layers[-1]
    assert lay.kind == "scalar" and lay.array == "relief_height"
    assert lay.style.cmap == "coolwarm"
    mask = np.asarray(lay.data.point_data["relief_mask"]).astype(bool)
    V = np.asarray(lay.data.points)
    inside = (np.abs(V[:, 0]) < 9) & (np.abs(V[:, 1]) < 9)
    outside = (np.abs(V[:, 0]) > 12) | (np.abs(V[:, 1]) > 12)
    assert mask[inside].mean() > 0.95 and mask[outside].mean() < 0.05
    assert lay.info["summary"]["regions"] == 1
    out = tmp_path / "relief.csv"
    window.ctrl.export_relief_table(str(out))
    no_errors(window)
    assert out.read_text().count("\n") >= 2               # header + the square


def test_a_mouse_click_on_the_view_picks_a_surface_point(window, qtbot, idle, dimple_mesh):
    window.ctrl.open_mesh(dimple_mesh, path=None)
    idle(window)
    window.plotter.view_xy()
    window.plotter.reset_camera()
    window.plotter.render()
    window.set_mode("distance")
    w, h = window.plotter.window_size
    window.plotter.iren._mouse_left_button_click(w // 2, h // 2)   # a click in the centre
    qtbot.waitUntil(lambda: len(window.ctrl.meas.picks) == 1, timeout=5000)
    x, y, z = window.ctrl.meas.picks[0]
    # the centre of the front view is the bottom of the dimple (0, 0, -5)
    assert math.hypot(x, y) < 1.0 and z == pytest.approx(-5.0, abs=0.3)
    window.set_mode("navigate")
    window.plotter.iren._mouse_left_button_click(w // 2, h // 2)
    qtbot.wait(100)
    assert window.ctrl.meas.picks == []          # navigating picks nothing (mode reset clears)


@pytest.mark.slow
def test_sherd_axis_from_the_panel_and_profile_export(window, qtbot, idle, no_errors, tmp_path):
    from stelaevis import samples

    _require(window, "sherd_axis")
    sherd = samples.load("sherd")
    window.ctrl.open_mesh(sherd, path=None)
    idle(window)
    n = _run_from_panel(window, qtbot, "sherd_axis", {})
    qtbot.waitUntil(lambda: len(window.ctrl.doc.layers) == n + 1, timeout=90000)
    idle(window)
    no_errors(window)
    lay = window.ctrl.doc.layers[-1]
    assert lay.operation == "sherd_axis"
    # the layer's summary reports the fitted axis in the input frame: the generating one
    d_true = np.asarray(sherd.field_data["axis_direction"], float).ravel()
    d_fit = np.asarray(lay.info["summary"]["direction"], float).ravel()
    assert np.degrees(np.arccos(min(1.0, abs(float(d_true @ d_fit))))) < 0.5
    out = tmp_path / "profile.csv"
    window.ctrl.export_sherd_profile(str(out))
    no_errors(window)
    rows = out.read_text().strip().splitlines()
    assert len(rows) > 10
