"""Long work on a QThread: progress flows library → worker signal → QProgressBar; Cancel stops it.

A task is a plain callable ``fn(progress) -> result`` where ``progress(fraction, message)``
returns False once the user pressed Cancel. The library's chunk loops (and the VTK filters'
``AbortExecute``) turn that into :class:`stelaevis._core.errors.Cancelled` at the next chunk, so the
thread really stops computing.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable

from PySide6.QtCore import QObject, QThread, Signal

from stelaevis._core.errors import Cancelled


class Task(QThread):
    """Run ``fn(progress)`` on its own thread.

    Signals (delivered on the GUI thread): ``progressed(fraction, message)``,
    ``succeeded(result)``, ``failed(exception, traceback_text)``, ``cancelled()``, and
    ``ended(status)`` last, with status ``"ok"``, ``"failed"`` or ``"cancelled"``.
    """

    progressed = Signal(float, str)
    succeeded = Signal(object)
    failed = Signal(object, str)
    cancelled = Signal()
    ended = Signal(str)

    def __init__(self, fn: Callable, label: str = "", parent: QObject | None = None):
        super().__init__(parent)
        self.fn = fn
        self.label = label
        self.status: str | None = None
        self.result = None
        self.error: BaseException | None = None
        self.elapsed: float = 0.0
        self._cancel = threading.Event()
        self._last_emit = 0.0
        self.progress_seen = 0.0      # the largest fraction reported so far
        self.started_at: float | None = None

    def eta(self) -> float | None:
        """Seconds left, from the elapsed time and the fraction done (None while unknown).

        Linear extrapolation, given once the task has run 2 s and done at least 2 %: the
        remaining time of work whose chunks cost alike.
        """
        if self.started_at is None:
            return None
        elapsed = time.monotonic() - self.started_at
        f = self.progress_seen
        if elapsed < 2.0 or not 0.02 <= f < 1.0:
            return None
        return elapsed * (1.0 - f) / f

    def cancel(self) -> None:
        """Ask the computation to stop at its next chunk."""
        self._cancel.set()

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def progress(self, fraction: float, message: str = "") -> bool:
        """The library-side callback: forward (at most ~20 Hz) and say whether to go on."""
        if self._cancel.is_set():
            return False
        self.progress_seen = max(self.progress_seen, float(fraction))
        now = time.monotonic()
        if now - self._last_emit > 0.05 or fraction >= 1.0:
            self._last_emit = now
            self.progressed.emit(float(fraction), str(message or self.label))
        return not self._cancel.is_set()

    def run(self) -> None:  # noqa: D102 - QThread API
        t0 = time.perf_counter()
        self.started_at = time.monotonic()
        try:
            result = self.fn(self.progress)
            if self._cancel.is_set():
                # finished before it noticed; the user asked to cancel, so the result is dropped
                raise Cancelled(f"{self.label or 'computation'} cancelled by the user")
        except Cancelled as exc:
            self.error = exc
            self.status = "cancelled"
            self.elapsed = time.perf_counter() - t0
            self.cancelled.emit()
        except BaseException as exc:  # noqa: BLE001 - every failure becomes a dialog
            self.error = exc
            self.status = "failed"
            self.elapsed = time.perf_counter() - t0
            self.failed.emit(exc, traceback.format_exc())
        else:
            self.result = result
            self.status = "ok"
            self.elapsed = time.perf_counter() - t0
            self.succeeded.emit(result)
        self.ended.emit(self.status)


class TaskRunner(QObject):
    """Runs one task at a time and tells the status bar what is happening.

    Signals: ``started(label)``, ``progressed(fraction, message)``, ``ended(status)``.
    """

    started = Signal(str)
    progressed = Signal(float, str)
    ended = Signal(str)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.current: Task | None = None
        self.last: Task | None = None

    @property
    def busy(self) -> bool:
        return self.current is not None

    def start(self, fn: Callable, label: str, *, on_success: Callable | None = None,
              on_failure: Callable | None = None,
              on_cancel: Callable | None = None) -> Task:
        if self.current is not None:
            raise RuntimeError(f"'{self.current.label}' is still running: wait or cancel it")
        task = Task(fn, label, self)
        task.progressed.connect(self.progressed)
        if on_success is not None:
            task.succeeded.connect(on_success)
        if on_failure is not None:
            task.failed.connect(on_failure)
        if on_cancel is not None:
            task.cancelled.connect(on_cancel)
        task.ended.connect(self._ended)
        self.current = task
        self.started.emit(label)
        task.start()
        return task

    def cancel(self) -> None:
        if self.current is not None:
            self.current.cancel()

    def wait(self, ms: int = 60000) -> bool:
        if self.current is None:
            return True
        return self.current.wait(ms)

    def _ended(self, status: str) -> None:
        task = self.sender()
        if task is self.current or self.current is not None:
            self.last = self.current
            self.current = None
        self.ended.emit(status)
