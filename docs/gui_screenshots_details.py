"""Screenshots of the first hour's smaller items for docs/gui.md (run under Xvfb).

``xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python docs/gui_screenshots_details.py
OUTDIR``: the flask of ``../shared/data`` after Sherd axis (side-on, rim up), its mesh report
after Clean (wrapped, no endless advice), and a raised boss measured with the region brush
(raised height) under the scale bar. Each PNG is the whole window.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("QT_API", "pyside6")

import numpy as np  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gui_screenshots import DATA, shot, wait  # noqa: E402


def main(out: str) -> int:
    """Make the screenshots in ``out``."""
    import tempfile

    from PySide6.QtCore import QSettings

    from stelaevis import synthetic
    from stelaevis.gui.app import StelaevisWindow

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp())
    os.environ["STELAEVIS_GUI_HOME"] = str(tmp / "home")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    win = StelaevisWindow(settings=QSettings(str(tmp / "s.ini"), QSettings.IniFormat))
    win.reporter.quiet = True
    win.resize(1500, 950)
    win.show()
    app.processEvents()

    flask = DATA / "flask_0976_geomagic_holes_vcolor.obj"
    if flask.exists():
        win.open_file(str(flask), "mm")
        wait(app, win)
        win.ctrl.clean_mesh()
        wait(app, win)
        win.left_tabs.setCurrentWidget(win.report)
        shot(app, win, out / "gui_report_after_clean.png")
        win.processing.select("sherd_axis")
        win.processing.run_button.click()
        wait(app, win)
        win.left_tabs.setCurrentWidget(win.layers)
        shot(app, win, out / "gui_flask_sherd_axis.png")
        win.ctrl.export_sherd_profile(str(tmp / "flask_profile.svg"))

    m = synthetic.plane(size=60, spacing=0.4)
    P = np.asarray(m.points).copy()
    P[:, 2] += 2.0 * np.exp(-(P[:, 0] ** 2 + P[:, 1] ** 2) / (2 * 3.0 ** 2))
    m.points = P
    win.ctrl.open_mesh(m, path=None)
    wait(app, win)
    win.ctrl.brush((0.0, 0.0, 2.0), 9.0)
    win.ctrl.measure_region()
    wait(app, win)
    win.plotter.view_xz()
    win.plotter.camera.elevation = 25.0
    win.plotter.reset_camera()
    shot(app, win, out / "gui_raised_height.png")
    print(*(" | ".join(win.measure.table.item(r, c).text() for c in range(4))
            for r in range(win.measure.table.rowCount())), sep="\n")
    win.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/img"))
