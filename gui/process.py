"""Heavy operations in a worker process, so the window's thread never waits on the GIL.

The library's kernels hold the GIL between (and in parts of) their chunks; run on a thread
of the GUI process they steal time from the event loop (a 20 ms timer then lost about half
its ticks on a loaded machine). :class:`ProcessWorker` keeps one spawned process that runs an
operation on plain arrays (points, faces, point and field data: numpy arrays travel by a
memory copy, no VTK serialisation) and sends progress back through a queue; the Task thread
of :mod:`stelaevis.gui.worker` waits on that queue (which releases the GIL) and forwards it.
Cancel sets an event the process's progress callback reads: the library raises ``Cancelled``
at its next chunk there, exactly as on a thread. The process runs at a lower priority
(``nice`` 10, and the ``SCHED_IDLE`` class where the OS has it) and its thread pools leave
one core to the window, so on a busy machine the window's thread is scheduled first.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
from concurrent.futures import ProcessPoolExecutor

import numpy as np

_QUEUE = None
_CANCEL = None


def _init(q, cancel) -> None:
    global _QUEUE, _CANCEL
    _QUEUE, _CANCEL = q, cancel
    import os

    # one core left to the window (and the X server): the compiled kernels' thread pools
    # (numba, OpenMP) and Embree's ray casts (STELAEVIS_THREADS) are set up later in this
    # process and read these (a user's setting wins)
    threads = str(max(1, (os.cpu_count() or 2) - 1))
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "STELAEVIS_THREADS"):
        os.environ.setdefault(var, threads)

    try:
        os.nice(10)          # below the window: on a busy machine the event loop goes first
    except (AttributeError, OSError):
        pass
    try:
        # and in the idle class (Linux): the process's threads (numba's, Embree's, all made
        # after this and inheriting it) run only on CPU time nothing else wants, so the
        # window's thread is never queued behind them when it wakes (with nice 10 alone a
        # 20 ms timer drifted to 44.5 ticks/s during VO on the 2-core CI machine)
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def mesh_arrays(mesh) -> dict:
    """A triangle mesh as plain arrays (what travels to the process)."""
    from stelaevis._core import meshutil

    V, F = meshutil.triangles(mesh)
    return {"points": np.asarray(mesh.points), "faces": np.asarray(F),
            "point_data": {k: np.asarray(mesh.point_data[k]) for k in mesh.point_data.keys()},
            "field_data": {k: np.asarray(mesh.field_data[k]) for k in mesh.field_data.keys()}}


def _mesh(d: dict):
    import pyvista as pv

    m = pv.PolyData.from_regular_faces(d["points"], d["faces"])
    for k, a in d["point_data"].items():
        m.point_data[k] = a
    for k, a in d["field_data"].items():
        m.field_data[k] = a
    return m


def _run(op_id: str, values: dict, size, mesh: dict) -> dict:
    """In the process: run the operation, return the result's point and field data."""
    from stelaevis._core.errors import Cancelled
    from stelaevis.gui import operations, services

    op = operations.get(op_id)
    if size is not None:
        op = op.for_size(*size)
    _CANCEL.clear()

    def progress(fraction, message=""):
        if _CANCEL.is_set():
            return False
        _QUEUE.put(("progress", float(fraction), str(message)))
        return True

    out = services.run_operation(op, values, _mesh(mesh), progress)
    if _CANCEL.is_set():
        raise Cancelled(f"{op.label} cancelled by the user")
    return {"n_points": int(out.n_points),
            "point_data": {k: np.asarray(out.point_data[k]) for k in out.point_data.keys()},
            "field_data": {k: np.asarray(out.field_data[k]) for k in out.field_data.keys()}}


class ProcessWorker:
    """One spawned process for heavy operations (started on first use, closed by :meth:`close`)."""

    def __init__(self):
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        ctx = mp.get_context("spawn")
        self._ctx = ctx
        self.queue = ctx.Queue()
        self.cancel_event = ctx.Event()

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(max_workers=1, mp_context=self._ctx,
                                                 initializer=_init,
                                                 initargs=(self.queue, self.cancel_event))
            return self._pool

    def run(self, op, values: dict, mesh, progress, size=None):
        """Run ``op`` on ``mesh`` in the process; ``progress`` as on a thread (False cancels).

        Returns a PolyData with the mesh's geometry (shared, not copied) and the result's
        point and field data.
        """
        import pyvista as pv

        from stelaevis._core.errors import Cancelled

        self.cancel_event.clear()
        while True:                          # progress left over from a cancelled run
            try:
                self.queue.get_nowait()
            except queue.Empty:
                break
        fut = self._executor().submit(_run, op.id, dict(values), size, mesh_arrays(mesh))
        while True:
            try:
                kind, fraction, message = self.queue.get(timeout=0.05)
            except queue.Empty:
                if fut.done():
                    break
                continue
            if progress(fraction, message) is False:
                self.cancel_event.set()
        while True:                          # the last messages
            try:
                _, fraction, message = self.queue.get_nowait()
                progress(fraction, message)
            except queue.Empty:
                break
        res = fut.result()                   # re-raises the process's error (Cancelled...)
        if self.cancel_event.is_set():
            raise Cancelled(f"{op.label} cancelled by the user")
        out = pv.PolyData()
        out.shallow_copy(mesh)
        for k in list(out.point_data.keys()):
            out.point_data.remove(k)
        for k, a in res["point_data"].items():
            out.point_data[k] = a
        for k, a in res["field_data"].items():
            out.field_data[k] = a
        return out

    def close(self) -> None:
        """Stop the process (a running operation is cancelled first)."""
        self.cancel_event.set()
        with self._lock:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
