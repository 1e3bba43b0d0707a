"""Fixtures of the GUI tests: a real main window under Xvfb (pytest-xvfb), closed after use."""

from __future__ import annotations

import os

os.environ.setdefault("QT_API", "pyside6")

import pytest  # noqa: E402


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or \
        os.environ.get("QT_QPA_PLATFORM", "").startswith(("offscreen", "minimal"))


def pytest_collection_modifyitems(config, items):
    """Tests marked ``gui`` open real windows: they need an X server (pytest-xvfb has started
    Xvfb by now, which ``make setup`` installs). Without one the run stops in CI (``CI`` set)
    and they skip, with the reason, on a developer machine (Qt would abort the whole run)."""
    if _has_display():
        return
    gui = [item for item in items if item.get_closest_marker("gui") is not None]
    if not gui:
        return
    why = "no X server (DISPLAY unset and Xvfb not found: `make setup` installs xvfb)"
    if os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no"):
        raise pytest.UsageError(f"{why}: CI must run the {len(gui)} GUI tests")
    for item in gui:
        item.add_marker(pytest.mark.skip(reason=why))


@pytest.fixture
def make_window(qtbot, tmp_path, monkeypatch):
    """Factory of main windows with their own settings and recovery folder; all are closed."""
    from PySide6.QtCore import QSettings

    from stelaevis.gui.app import StelaevisWindow

    monkeypatch.setenv("STELAEVIS_GUI_HOME", str(tmp_path / "home"))
    made = []

    def make(name: str = "settings.ini"):
        settings = QSettings(str(tmp_path / name), QSettings.IniFormat)
        win = StelaevisWindow(settings=settings)      # the product default: no render timer
        win.reporter.quiet = True       # errors are recorded in reporter.history
        win.resize(1100, 750)
        qtbot.addWidget(win)
        win.show()
        qtbot.waitExposed(win)
        made.append(win)
        return win

    yield make
    for win in made:
        win.ctrl.cancel()
        win.ctrl.runner.wait(30000)
        win.close()


@pytest.fixture
def window(make_window):
    return make_window()


@pytest.fixture
def idle(qtbot):
    """``idle(win, timeout_ms)`` waits until the worker has finished everything queued."""
    def wait(win, timeout: int = 60000) -> None:
        qtbot.waitUntil(lambda: not win.ctrl.runner.busy and not win.ctrl._queue,
                        timeout=timeout)

    return wait


@pytest.fixture
def no_errors():
    """``no_errors(win)`` fails with the recorded error dialogs, if any."""
    def check(win) -> None:
        assert not win.reporter.history, [f"{t}: {e!r}" for t, e in win.reporter.history]

    return check
