"""Screenshots of the first-hour workflows for docs/gui.md (run under Xvfb).

``xvfb-run -a .venv/bin/python docs/gui_screenshots.py OUTDIR`` drives the real window as the
GUI tests do: the coin (a GLB whose metres are wrong: the unit dialog, then VO), the bird bath
scan of ``../shared/data`` (Clean, then a distance on the cleaned surface, VO) and the sample
stela (VO, relief edges, the best-front raster export). Each PNG is the whole window.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_API", "pyside6")

import numpy as np  # noqa: E402
from PySide6.QtCore import QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("STELAEVIS_SHARED_DATA") or REPO.parent / "shared" / "data")


def wait(app, win, timeout=600.0):
    """Let the worker finish everything queued (events keep flowing)."""
    t0 = time.time()
    while (win.ctrl.runner.busy or win.ctrl._queue) and time.time() - t0 < timeout:
        app.processEvents()
        time.sleep(0.02)
    for _ in range(20):
        app.processEvents()
        time.sleep(0.01)


def shot(app, win, path):
    """The whole window (docks, toolbar, the 3-D view) as PNG."""
    win.plotter.render()
    for _ in range(10):
        app.processEvents()
    win.grab().save(str(path))
    print("wrote", path)


def coin_mesh():
    """A 19 mm coin with a raised ring and a bust-like bump on its obverse (mm)."""
    from stelaevis import synthetic

    m = synthetic.cylinder(R=9.5, height=1.8, spacing=0.15, capped=True)
    P = np.asarray(m.points).copy()
    top = np.isclose(P[:, 2], P[:, 2].max())
    r = np.hypot(P[:, 0], P[:, 1])
    lift = 0.12 * ((r > 7.2) & (r < 7.9)) + 0.25 * np.exp(-((P[:, 0] + 1) ** 2 / 6 +
                                                             (P[:, 1] - 0.5) ** 2 / 14))
    P[top, 2] += lift[top] * (r[top] < 9.2)
    m.points = P
    return m


def main(out: str) -> int:
    """Make the screenshots in ``out``."""
    import tempfile

    import stelaevis
    from stelaevis.gui.app import StelaevisWindow

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp())
    os.environ["STELAEVIS_GUI_HOME"] = str(tmp / "home")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    from PySide6.QtCore import QSettings

    win = StelaevisWindow(settings=QSettings(str(tmp / "s.ini"), QSettings.IniFormat))
    win.reporter.quiet = True
    win.resize(1500, 950)
    win.show()
    app.processEvents()

    # 1. the coin: a GLB "in metres" that is 2.6 km across if believed
    big = coin_mesh()
    big.points = np.asarray(big.points) * 98.0 * 1000.0
    glb = tmp / "coin.glb"
    stelaevis.write(big, str(glb))
    seen = {}

    def answer():
        dlg = getattr(win, "units_dialog", None)
        if dlg is None or not dlg.isVisible():
            QTimer.singleShot(100, answer)
            return
        dlg.factor.setValue(1 / 98.0)
        app.processEvents()
        dlg.grab().save(str(out / "gui_coin_units.png"))
        seen["units"] = True
        dlg.accept()

    QTimer.singleShot(100, answer)
    win.open_file(str(glb))
    wait(app, win)
    win.processing.select("vo")
    win.processing.set_values({"radius": 1.0, "samples": 32})
    win.processing.run_button.click()
    wait(app, win)
    win.light.setEnabled(True)
    win.plotter.view_xy()
    win.plotter.reset_camera()
    shot(app, win, out / "gui_coin_vo.png")

    # 2. the bird bath: Clean, a distance on the cleaned scan, VO
    bath = DATA / "birdbath_carved_birds_nikolov_sfm.vtp"
    if bath.exists():
        win.open_file(str(bath), "mm")
        wait(app, win)
        win.clean_action.trigger()
        wait(app, win)
        win.processing.select("vo")
        win.processing.set_values({"radius": 20.0, "samples": 32})
        win.processing.run_button.click()
        wait(app, win)
        import pyvista as pv

        big = pv.PolyData(win.ctrl.doc.mesh).connectivity("largest")
        P = np.asarray(big.points)
        win.set_mode("distance")
        win.viewer._picked(tuple(P[np.argmin(P[:, 0])]))
        win.viewer._picked(tuple(P[np.argmax(P[:, 0])]))
        wait(app, win)
        win.set_mode("navigate")
        win.left_tabs.setCurrentWidget(win.report)
        win.plotter.view_xy()
        win.plotter.reset_camera()
        shot(app, win, out / "gui_birdbath.png")

    # 3. the sample stela: VO, relief edges on top
    win.ctrl.open_sample("stela_closed")
    wait(app, win)
    win.processing.select("vo")
    win.processing.set_values({"radius": 10.0, "samples": 32})
    win.processing.run_button.click()
    wait(app, win)
    win.left_tabs.setCurrentWidget(win.layers)
    win.plotter.view_xy()
    win.plotter.reset_camera()
    shot(app, win, out / "gui_stela_vo.png")
    win.close()
    return 0 if seen.get("units") else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/img"))
