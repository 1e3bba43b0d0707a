"""The action boundary: every user action becomes one method here.

The controller owns the models and the task runner, calls the library through
:mod:`stelaevis.gui.services` (long work on the worker thread), and turns every failure into an
error dialog. Methods take plain values (paths, points, parameters), so tests drive the app
exactly as the menus and the mouse do, without clicking.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, QStandardPaths, QTimer, Signal

from stelaevis.gui import operations, services
from stelaevis.gui import project as projectfile
from stelaevis.gui.dialogs import ErrorReporter
from stelaevis.gui.models import ORIGINAL, Document, Layer, Measurements, SectionLine, Sections
from stelaevis.gui.worker import TaskRunner

AUTOSAVE_MS = 120_000
HEARTBEAT_MS = 30_000
STALE_S = 120.0        # a session whose heartbeat is older than this has died
SCAN_COLOURS = "scan_colours"   # the id of the layer of the file's own vertex colours


def recovery_dir() -> Path:
    env = os.environ.get("STELAEVIS_GUI_HOME")
    base = Path(env) if env else Path(
        QStandardPaths.writableLocation(QStandardPaths.AppDataLocation) or Path.home()
        / ".stelaevis-gui")
    return base / "recovery"


class Controller(QObject):
    """Owns document, measurements, sections and the runner; see the module docstring.

    Signals: ``status(message)``, ``opened(path)``, ``operation_done(layer_id)``,
    ``units_needed(path, guess)`` (the window answers by calling :meth:`open_path` again with
    units).
    """

    status = Signal(str)
    opened = Signal(str)
    operation_done = Signal(str)
    task_ended = Signal(str, str)         # label, status
    exported = Signal(list)
    parameter_suggested = Signal(str, str, object)   # operation, parameter, value taken
    rescale_points = Signal(tuple, tuple)             # two points picked for Mesh ▸ Rescale
    viewpoints_changed = Signal()

    def __init__(self, reporter: ErrorReporter, parent=None):
        super().__init__(parent)
        self.reporter = reporter
        self.doc = Document()
        self.meas = Measurements()
        self.sections = Sections()
        self.runner = TaskRunner(self)
        self.viewer = None                 # set by the window (view direction, light state)
        #: a :class:`stelaevis.gui.process.ProcessWorker` to run the scalar operations in
        #: another process (the app's default, see ``main``); None runs them on the thread
        self.process_worker = None
        self.ask_units: Callable[[str, str], str | None] | None = None
        #: what the reader said about the last guessed unit (diagonal in file units, reason)
        self.units_question: dict = {}
        self.light = {"azimuth": 135.0, "elevation": 30.0, "raking": True}
        self.viewpoints: dict[str, dict] = {}   # named cameras (View ▸ Save viewpoint…)
        self.project_path: str | None = None
        self._queue: list[tuple] = []
        self.runner.ended.connect(self._next_in_queue)
        # one recovery file per session, so two open windows never overwrite each other's;
        # a heartbeat file tells a live session from a crashed one (portable: no pid checks)
        import uuid

        self.session = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.recovery_path = recovery_dir() / f"recovery-{self.session}.stelaevis.json"
        self.alive_path = self.recovery_path.with_name(f"recovery-{self.session}.alive")
        # a lock file held while this session lives: Qt records the pid and host in it, so
        # the next start knows at once that a session whose lock it can take has crashed
        # (the heartbeat alone needed STALE_S, two minutes, to tell)
        from PySide6.QtCore import QLockFile

        self.lock_path = self.recovery_path.with_name(f"recovery-{self.session}.lock")
        try:
            self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            pass
        self.lock = QLockFile(str(self.lock_path))
        self.lock.setStaleLockTime(0)         # never stale by age: only by a dead owner
        self.lock.tryLock(0)
        self.heartbeat_timer = QTimer(self)
        self.heartbeat_timer.setInterval(HEARTBEAT_MS)
        self.heartbeat_timer.timeout.connect(self._heartbeat)
        self.heartbeat_timer.start()
        self._heartbeat()
        self.autosave_timer = QTimer(self)
        self.autosave_timer.setInterval(AUTOSAVE_MS)
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start()
        self.meas.subscribe(self._on_measurements)
        self.doc.subscribe(self._on_document)
        self.last_autosave: float | None = None

    # --- running tasks ---------------------------------------------------------------------
    def _start(self, fn: Callable, label: str, on_success: Callable,
               on_cancel: Callable | None = None, fix: Callable | None = None) -> None:
        """Run ``fn(progress)`` on the worker; failures become dialogs titled ``label``.

        ``fix(exc)`` may return ``(button text, callable)``: the dialog offers it as a button.
        """
        def failed(exc, tb):
            self.reporter.report(f"{label} failed", exc, tb,
                                 fix=fix(exc) if fix is not None else None)
            self.status.emit(f"{label} failed: {exc}")

        def succeeded(result):
            self.status.emit(f"{label}: done")
            try:
                on_success(result)
            except Exception as exc:  # noqa: BLE001 - the action boundary
                import traceback

                self.reporter.report(f"{label} failed", exc, traceback.format_exc())

        def cancelled():
            self.status.emit(f"{label} cancelled")
            if on_cancel is not None:
                on_cancel()

        if self.runner.busy:
            self._queue.append((fn, label, on_success, on_cancel, fix))
            self.status.emit(f"{label} queued after '{self.runner.current.label}'")
            return
        task = self.runner.start(fn, label, on_success=succeeded, on_failure=failed,
                                 on_cancel=cancelled)
        task.ended.connect(lambda st, lab=label: self.task_ended.emit(lab, st))
        self.status.emit(f"{label}…")

    def start_task(self, fn: Callable, label: str, on_success: Callable,
                   on_cancel: Callable | None = None) -> None:
        """Run ``fn(progress)`` on the worker (queued if busy); for panels with their own jobs."""
        self._start(fn, label, on_success, on_cancel)

    def _next_in_queue(self, status: str) -> None:
        if status == "cancelled":
            self._queue.clear()
        if self._queue and not self.runner.busy:
            self._start(*self._queue.pop(0))

    def cancel(self) -> None:
        """Stop the running computation (at its next chunk) and drop queued ones."""
        self._queue.clear()
        self.runner.cancel()

    def guard(self, title: str, fn: Callable, *args, **kwargs):
        """Call ``fn`` and show a dialog instead of raising (for quick actions)."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - the action boundary
            import traceback

            self.reporter.report(title, exc, traceback.format_exc())
            return None

    # --- opening ---------------------------------------------------------------------------
    def open_path(self, path: str, units: str | None = None) -> None:
        """Read ``path`` on the worker.

        With ``units=None`` the reader decides (the file's stated unit, else a guess from the size);
        a guess is confirmed with the user through ``ask_units``, and the file is re-read if the
        user names another unit.
        """
        path = os.fspath(path)

        def job(progress):
            mesh = services.read(path, units=units or "auto")
            progress(0.6, "validating")
            return mesh, services.validate(mesh)

        def done(result):
            mesh, report = result
            unit, guessed = services.units_were_guessed(mesh)
            src = services.source_info(mesh)
            self.units_question = {"diagonal": src.get("diagonal_file_units"),
                                   "why": src.get("units_reason", "")}
            if units is None and guessed and self.ask_units is not None:
                answer = self.ask_units(path, unit)
                if answer is None:
                    self.status.emit(f"{os.path.basename(path)} not opened")
                    return
                if answer != unit:
                    self.open_path(path, answer)
                    return
            self._opened_mesh(mesh, report, path, unit)

        self._start(job, f"Opening {os.path.basename(path)}", done)

    def _opened_mesh(self, mesh, report, path, unit) -> None:
        self.doc.set_mesh(mesh, path=path, units=unit, report=report)
        self.meas.clear()
        self.sections.clear()
        self.project_path = None
        self.opened.emit(path)
        self.autosave()             # a crash from now on finds the file again
        self.status.emit(f"opened {os.path.basename(path)}: {mesh.n_points:,} vertices, "
                         f"{mesh.n_cells:,} triangles, unit {unit} (converted to mm)")

    def open_mesh(self, mesh, *, path: str | None = None, units: str = "mm") -> None:
        """Show an in-memory mesh (a sample or a generated one), validated on the worker."""
        def done(report):
            self.doc.set_mesh(mesh, path=path, units=units, report=report)
            self.meas.clear()
            self.sections.clear()
            self.opened.emit(path or "")

        self._start(lambda progress: services.validate(mesh), "Validating the mesh", done)

    def open_sample(self, name: str) -> None:
        def job(progress):
            mesh = services.sample(name)
            return mesh, services.validate(mesh)

        def done(result):
            mesh, report = result
            src = services.source_info(mesh)
            self.doc.set_mesh(mesh, path=src.get("path"), units="mm", report=report)
            self.meas.clear()
            self.sections.clear()
            self.opened.emit(src.get("path") or name)

        self._start(job, f"Loading sample {name}", done)

    def clean_mesh(self) -> None:
        if not self.doc.is_open:
            return
        mesh = self.doc.mesh

        def job(progress):
            cleaned = services.clean(mesh)
            return cleaned, services.validate(cleaned)

        def done(result):
            cleaned, report = result
            self.doc.replace_mesh(cleaned, cleaned=True, report=report)
            self.meas.clear()
            self.autosave()

        self._start(job, "Cleaning the mesh", done)

    def rescale_mesh(self, factor: float | None = None, *, a=None, b=None,
                     length: float | None = None) -> None:
        """Mesh ▸ Rescale: by ``factor``, or so that ``|b - a|`` becomes ``length`` mm.

        The layers and measurements made at the old scale are dropped (their values in mm
        would be wrong); the project remembers the new unit, so it reopens at this scale.
        """
        if not self.doc.is_open:
            return
        mesh = self.doc.mesh

        def job(progress):
            out = services.rescale(mesh, factor, a=a, b=b, length=length)
            return out, services.validate(out)

        def done(result):
            out, report = result
            src = services.source_info(out)
            self.doc.replace_mesh(out, cleaned=self.doc.cleaned, report=report,
                                  label="Rescale",
                                  units=str(src.get("file_unit", self.doc.units)))
            self.meas.clear()
            self.sections.clear()
            self.status.emit(f"rescaled ×{src.get('scale_to_mm', 1.0):.6g} to mm: the mesh "
                             f"is {out.length:.4g} mm across")
            self.autosave()

        self._start(job, "Rescaling the mesh", done)

    def undo(self) -> None:
        """Edit ▸ Undo: back to the state before the last Clean, Rescale, Enhance or Remove."""
        label = self.doc.undo()
        if label is not None:
            self.status.emit(f"undone: {label}")
            self.autosave()

    def redo(self) -> None:
        """Edit ▸ Redo."""
        label = self.doc.redo()
        if label is not None:
            self.status.emit(f"redone: {label}")
            self.autosave()

    def _on_document(self, event, payload) -> None:
        """A mesh with vertex colours gets them as a layer ("Scan colours")."""
        if event != "opened" or not self.doc.is_open:
            return
        from stelaevis._core import names

        surface = self.doc.mesh
        if names.RGB not in surface.point_data.keys() or \
                any(x.id == SCAN_COLOURS for x in self.doc.layers):
            return
        rgb = np.asarray(surface.point_data[names.RGB])
        if rgb.ndim != 2 or rgb.shape[1] not in (3, 4):
            return
        self.doc.add_layer(Layer(id=SCAN_COLOURS, name="Scan colours (from the file)",
                                 kind="scalar", operation=SCAN_COLOURS, params={},
                                 surface=ORIGINAL, data=surface, array=names.RGB),
                           activate=False)

    # --- processing ------------------------------------------------------------------------
    def run_operation(self, op_id: str, values: dict | None = None,
                      surface: str | None = None, *, layer_id: str | None = None,
                      activate: bool = True) -> None:
        """Run operation ``op_id`` with ``values`` on a surface (default: the shown one).

        The result becomes a layer.
        """
        if not self.doc.is_open:
            self.reporter.report("Nothing to process",
                                 ValueError("no mesh is open: use File ▸ Open first"))
            return
        op = self.operation(op_id)
        try:
            args = op.arguments(values)       # validates before starting a thread
        except ValueError as exc:
            self.reporter.report(f"{op.label}: invalid parameter", exc)
            return
        user_values = {p.name: args[p.name] for p in op.params}
        sid = surface or self.doc.active_surface
        mesh = self.doc.surface_mesh(sid)
        if op.capability == "blend":
            mesh = self._mesh_with_layers(sid)     # a blend reads the layers computed so far
        # the surface's context, held by the document: the library finds it by the geometry
        # (one hash) and reuses its ray scene, planes and solvers across operations
        self.doc.context(sid)

        in_process = self.process_worker is not None and op.kind == "scalar"
        rep = self.doc.report
        size = (rep.diagonal_mm, rep.mean_edge_length_mm) if getattr(
            rep, "diagonal_mm", None) and getattr(rep, "mean_edge_length_mm", None) else None

        def job(progress):
            if in_process:           # the window's thread never competes for the GIL
                return self.process_worker.run(op, user_values, mesh, progress, size)
            return services.run_operation(op, user_values, mesh, progress)

        def done(result):
            lay = self._make_layer(op, user_values, sid, result, layer_id)
            self.doc.add_layer(lay, activate=activate)
            self.operation_done.emit(lay.id)
            self.status.emit(f"{op.label} done")
            self.autosave()

        def fix(exc):
            name, value = getattr(exc, "param", None), getattr(exc, "suggested", None)
            if name is None or value is None or name not in user_values:
                return None
            p = op.param(name)
            text = f"Use {p.label.lower()} = {value:g}{(' ' + p.unit) if p.unit else ''}" \
                if isinstance(value, (int, float)) else f"Use {p.label.lower()} = {value}"

            def apply():
                self.parameter_suggested.emit(op.id, name, value)
                self.run_operation(op.id, {**user_values, name: value}, sid,
                                   layer_id=layer_id, activate=activate)

            return text, apply

        self._start(job, op.label, done, fix=fix)

    def operation(self, op_id: str) -> operations.Operation:
        """Operation ``op_id`` with its length ranges following the open mesh's size."""
        op = operations.get(op_id)
        rep = self.doc.report if self.doc.is_open else None
        diag = getattr(rep, "diagonal_mm", None)
        mel = getattr(rep, "mean_edge_length_mm", None)
        return op.for_size(diag, mel) if diag and mel else op

    def _make_layer(self, op, values, surface, result, layer_id=None) -> Layer:
        def fmt(p, v):
            if p.type == "bool":
                return p.label.lower() if v else ""
            if v is None:
                return ""           # automatic: the library's default (see the details)
            text = f"{v:g}" if isinstance(v, float) else str(v)
            return f"{p.label.lower()} {text}{(' ' + p.unit) if p.unit else ''}"

        summary = ", ".join(t for t in (fmt(op.param(k), v) for k, v in values.items()
                                        if k not in ("seed", "light_distance")) if t)
        name = op.short_label + (f" ({summary})" if summary else "")
        lay = Layer(id=layer_id or self.doc.new_id(), name=name, kind=op.kind,
                    operation=op.id, params=dict(values), surface=surface, data=result)
        lay.style.cmap = op.colormap
        lay.style.invert = op.invert
        if op.capability == "blend":
            lay.style.clip = (0.0, 1.0)        # a blend is a display value: shown as it is
        try:
            lay.info["summary"] = services.result_summary(op.id, result)
        except Exception as exc:  # noqa: BLE001 - the summary is informative only
            lay.info["summary"] = {"note": f"no summary ({exc})"}
        if op.kind == "scalar":
            lay.data = result = self._arrays_on_surface(surface, result)
            present = [a for a in op.outputs if a in result.point_data]
            if not present:
                raise RuntimeError(f"{op.label} returned none of the arrays {list(op.outputs)}; "
                                   f"it returned {list(result.point_data.keys())}")
            lay.array = op.display_array if op.display_array in present else present[0]
            from stelaevis._core import names
            if names.OPEN_BORDER in result.point_data:
                lay.info["mask_array"] = names.OPEN_BORDER
        elif op.kind == "lines":
            lay.array = op.outputs[0] if op.outputs and op.outputs[0] in result.point_data \
                else None
        return lay

    def _arrays_on_surface(self, surface_id: str, result):
        """The layer mesh of a result: the surface's geometry and the result's new arrays.

        A layer mesh sharing the surface's geometry, holding the result's new arrays only
        (the library returns a full copy of the mesh; keeping that per layer would multiply
        the memory by the number of layers).
        """
        import pyvista as pv

        surface = self.doc.surface_mesh(surface_id)
        if result.n_points != surface.n_points:
            return result
        out = pv.PolyData()
        out.shallow_copy(surface)
        for name in list(out.point_data.keys()):
            out.point_data.remove(name)
        for name in result.point_data.keys():
            out.point_data[name] = result.point_data[name]   # references, not copies
        out.field_data.update(result.field_data)
        return out

    # --- picking and measurements ----------------------------------------------------------
    def pick(self, mode: str, point) -> None:
        """A point picked on the surface in ``mode`` (the mouse, or tests, call this)."""
        if not self.doc.is_open:
            return
        if mode == "distance":
            self.meas.add_pick(point)
            if len(self.meas.picks) == 2:
                self.measure_distance(*self.meas.picks)
        elif mode == "rescale":
            self.meas.add_pick(point)
            if len(self.meas.picks) == 2:
                p0, p1 = self.meas.picks
                self.meas.clear_picks()
                self.rescale_points.emit(tuple(p0), tuple(p1))
        elif mode == "brush":
            self.brush(point)
        elif mode == "section":
            self.meas.add_pick(point)
            if len(self.meas.picks) == 2:
                p0, p1 = self.meas.picks
                self.meas.clear_picks()
                view = self.viewer.view_direction() if self.viewer else (0.0, 0.0, -1.0)
                self.add_section_line(p0, p1, view)

    def measure_distance(self, p, q) -> None:
        """The straight-line and the geodesic distance between two picked points.

        The straight line never depends on the geodesic: it is kept when the geodesic fails
        (points on two pieces, a solver error), and the geodesic falls back to the heat method
        on meshes the exact solver refuses (the record says which method answered).
        """
        from stelaevis._core.errors import Cancelled

        mesh = self.doc.surface_mesh()
        ctx = self.doc.context()

        def job(progress):
            e = services.euclidean_distance(mesh, p, q, context=ctx)
            if progress(0.2, "geodesic distance") is False:
                raise Cancelled("the distance measurement was cancelled")
            try:
                g, err = services.geodesic_distance(mesh, p, q, context=ctx), None
            except Cancelled:
                raise
            except Exception as exc:  # noqa: BLE001 - the straight line still answers
                g, err = None, exc
            if progress(1.0, "geodesic distance") is False:
                raise Cancelled("the distance measurement was cancelled")
            return e, g, err

        def done(result):
            e, g, err = result
            self.meas.add(e, {"segment": [list(p), list(q)]})
            ev = services.record_dict(e).get("value", 0.0)
            if g is not None:
                path = services.record_path(g)
                self.meas.add(g, {"path": path.tolist() if path is not None else None})
                gd = services.record_dict(g)
                used = (gd.get("inputs") or {}).get("method_used", "exact")
                how = "" if used == "exact" else f", {used} method: the exact solver refused " \
                                                 "this mesh (Mesh ▸ Clean repairs it)"
                self.status.emit(f"distance: {ev:.3f} mm (geodesic {gd.get('value', 0):.3f} mm"
                                 f"{how})")
            else:
                self.status.emit(f"distance: {ev:.3f} mm (no geodesic: {err})")
                self.reporter.report("No geodesic distance (the straight line is kept)", err)
            self.meas.clear_picks()

        self._start(job, "Measuring the distance", done,
                    on_cancel=lambda: self.meas.clear_picks())

    def brush(self, center, radius: float | None = None) -> None:
        """Add the vertices within ``radius`` mm of ``center`` to the region (sphere brush)."""
        mesh = self.doc.surface_mesh()
        r = float(radius if radius is not None else self.brush_radius)
        hit = services.select_sphere(mesh, center, r)
        mask = hit if self.meas.region is None or len(self.meas.region) != len(hit) \
            else (np.asarray(self.meas.region, bool) | hit)
        self.meas.set_region(mask, {"vertices": int(mask.sum())})

    brush_radius = 5.0

    def clear_region(self) -> None:
        self.meas.set_region(None, {})

    def measure_region(self) -> None:
        if self.meas.region is None or not np.any(self.meas.region):
            self.reporter.report("No region", ValueError(
                "paint a region first: Measure ▸ Region brush, then click on the surface"))
            return
        mesh = self.doc.surface_mesh()
        ctx = self.doc.context()
        mask = np.asarray(self.meas.region, dtype=bool).copy()

        def job(progress):
            recs = [services.region_area(mesh, mask, context=ctx)]
            progress(0.3, "carving volume")
            recs.append(services.carving_volume(mesh, mask, context=ctx))
            progress(0.6, "carving depth")
            recs.append(services.carving_depth(mesh, mask, context=ctx))
            return recs

        def done(recs):
            for r in recs:
                self.meas.add(r, {})

        self._start(job, "Measuring the region", done)

    def measure_volume(self) -> None:
        if not self.doc.is_open:
            return
        mesh = self.doc.surface_mesh()
        ctx = self.doc.context()
        self._start(lambda progress: services.volume(mesh, context=ctx), "Measuring the volume",
                    lambda rec: self.meas.add(rec, {}))

    def export_measurements(self, path: str) -> None:
        self.guard("Cannot export the measurements", services.save_measurements,
                   self.meas.records, path)

    def _on_measurements(self, event, payload) -> None:
        if event == "added":
            self.autosave()

    # --- sections --------------------------------------------------------------------------
    def add_section_line(self, p0, p1, view_direction) -> None:
        mesh = self.doc.surface_mesh()

        def job(progress):
            return services.section_from_line(mesh, p0, p1, view_direction)

        def done(profile):
            self.sections.add(SectionLine(p0=tuple(p0), p1=tuple(p1),
                                          view_direction=tuple(view_direction),
                                          profile=profile))
            self.autosave()

        self._start(job, "Computing the section", done)

    def add_section_plane(self, origin, normal) -> None:
        mesh = self.doc.surface_mesh()

        def done(profile):
            self.sections.add(SectionLine(origin=tuple(origin), normal=tuple(normal),
                                          profile=profile))
            self.autosave()

        self._start(lambda progress: services.cross_section(mesh, origin, normal),
                    "Computing the section", done)

    def export_section(self, path: str) -> None:
        sec = self.sections.current
        if sec is None or sec.profile is None:
            self.reporter.report("No section", ValueError("draw a section first"))
            return
        self.guard("Cannot export the section", services.save_profile, sec.profile, path)

    # --- documents -------------------------------------------------------------------------
    def export_projection(self, folder: str, *, sides, pixel: float,
                          layer: str | None) -> None:
        """Orthographic rasters of ``sides`` at ``pixel`` mm/pixel, the chosen layer projected.

        ``sides`` are principal sides, ``"best"`` (the side with the most relief) and
        ``"view"`` (the 3-D view's direction and up). ``layer`` is a layer id (or an array of
        the surface): the layer itself is projected, whatever its array is called (two VO
        layers both hold ``vo``; each gets its own name in the files). DEM, mask and layer
        TIFFs, PNG with scale bar and JSON sidecar per side in ``folder``.
        """
        try:
            mesh, array = self._layer_export(layer)
        except ValueError as exc:
            self.reporter.report("Cannot project", exc)
            return
        stem = Path(self.doc.path).stem if self.doc.path else "mesh"
        named = [s for s in sides if s != "view"]
        directions = up = None
        if "view" in sides:
            view = self.viewer.view_direction() if self.viewer else (0.0, 0.0, -1.0)
            directions = [tuple(view)]
            up = self.viewer.view_up() if self.viewer else None

        def job(progress):
            rasters = services.project(mesh, sides=named, pixel=pixel, layer=array,
                                       progress=progress) if named else []
            if directions:              # its own call: the view's up must not turn the sides
                rasters += services.project(mesh, sides=[], pixel=pixel, layer=array,
                                            directions=directions, up=up)
            os.makedirs(folder, exist_ok=True)
            written: list[str] = []
            for r in rasters:
                if r.side.startswith("dir"):
                    r.side = "view"
                written += services.save_raster(r, folder, stem, array)
            return written

        def done(written):
            self.last_export = written
            self.exported.emit(written)
            self.status.emit(f"wrote {len(written)} files to {folder}")

        self._start(job, "Projecting", done)

    def export_array_names(self) -> dict[str, dict[str, str]]:
        """Unique array names of the shown surface's layers: ``{layer id: {array: name}}``.

        A layer's arrays keep their names unless another layer already uses one (two VO
        layers); the later ones then get the layer id appended (``vo_L3``).
        """
        surface = self.doc.surface_mesh()
        taken = set(surface.point_data.keys())
        out: dict[str, dict[str, str]] = {}
        for lay in self.doc.layers:
            if lay.kind != "scalar" or lay.surface != self.doc.active_surface or \
                    lay.data is None or lay.id == SCAN_COLOURS:   # the surface's own arrays
                continue
            names = {}
            for name in lay.data.point_data.keys():
                new = name if name not in taken else f"{name}_{lay.id}"
                taken.add(new)
                names[name] = new
            out[lay.id] = names
        return out

    def _layer_export(self, key: str | None):
        """The shown surface carrying one layer's values, and that array's unique name."""
        mesh = self.doc.surface_mesh()
        if key is None:
            return mesh, None
        lays = [x for x in self.doc.layers if x.kind == "scalar"
                and x.surface == self.doc.active_surface]
        lay = next((x for x in lays if x.id == key), None)
        if lay is None:
            if key in mesh.point_data.keys():
                return mesh, key
            lay = next((x for x in lays if x.array == key), None)   # an array name (scripts)
        if lay is None or lay.array is None:
            raise ValueError(f"no layer {key!r} on the shown surface")
        if lay.id == SCAN_COLOURS:
            return mesh, lay.array
        import pyvista as pv

        name = self.export_array_names()[lay.id][lay.array]
        out = pv.PolyData()
        out.shallow_copy(mesh)
        out.point_data[name] = lay.data.point_data[lay.array]
        return out, name

    def _mesh_with_layer(self, array: str | None):
        """The shown surface carrying the named layer (a layer id or an array name)."""
        return self._layer_export(array)[0]

    def _mesh_with_layers(self, sid: str):
        """The surface ``sid`` carrying the point arrays of all its scalar layers (shallow)."""
        import pyvista as pv

        mesh = self.doc.surface_mesh(sid)
        out = pv.PolyData()
        out.shallow_copy(mesh)
        for lay in self.doc.layers:
            if lay.kind == "scalar" and lay.surface == sid and lay.data is not None:
                for name in lay.data.point_data.keys():
                    if name not in out.point_data:
                        out.point_data[name] = lay.data.point_data[name]
        return out

    def layer_arrays(self) -> list[tuple[str, str]]:
        """(name, array) of the scalar layers of the shown surface."""
        return [(lay.name, lay.array) for lay in self.doc.layers
                if lay.kind == "scalar" and lay.surface == self.doc.active_surface]

    def layer_choices(self) -> list[tuple[str, str]]:
        """(name, layer id) of the scalar layers of the shown surface: the export choices.

        Two layers with the same array are two choices.
        """
        return [(lay.name, lay.id) for lay in self.doc.layers
                if lay.kind == "scalar" and lay.surface == self.doc.active_surface]

    def save_mesh(self, path: str) -> None:
        """Write the shown surface with every layer's arrays on it (PLY, VTP, GLB, OBJ).

        The shown layer's grey levels become ``grey`` and the vertex colours ``RGB``.
        """
        import pyvista as pv

        if not self.doc.is_open:
            return
        # assembled here on the GUI thread (shallow copies), only the writing runs on the worker
        surface = self.doc.surface_mesh()
        out = pv.PolyData()
        out.shallow_copy(surface)
        out.field_data.update(surface.field_data)
        names_of = self.export_array_names()
        legend = {}
        for lay in self.doc.layers:
            if lay.id in names_of:
                for name, new in names_of[lay.id].items():
                    out.point_data[new] = lay.data.point_data[name]
                    legend[new] = lay.name
        if legend:
            from stelaevis._core import names

            names.write_json(out, names.LAYER_NAMES, legend)
        if self.doc.active is not None and self.viewer is not None and \
                self.viewer.last_display is not None:
            from stelaevis._core import names
            grey = np.asarray(self.viewer.last_display, dtype=np.uint8)
            out.point_data[names.GREY] = grey
            out.point_data[names.RGB] = np.repeat(grey[:, None], 3, axis=1)

        def job(progress):
            services.write(out, path, overwrite=True)
            return path

        self._start(job, "Saving the mesh", lambda p: self.status.emit(f"wrote {p}"))

    def export_relief_table(self, path: str) -> None:
        lays = [x for x in self.doc.layers if x.operation == "extract_relief"]
        if not lays:
            self.reporter.report("No relief table", ValueError(
                "run Relief extraction first (Processing ▸ Relief extraction)"))
            return
        self.guard("Cannot export the relief table", services.write_relief_table,
                   lays[-1].data, path)

    def export_sherd_profile(self, path: str) -> None:
        lays = [x for x in self.doc.layers if x.operation == "sherd_axis"]
        if not lays:
            self.reporter.report("No sherd profile", ValueError(
                "run Sherd axis first (Processing ▸ Sherd axis and drawing position)"))
            return
        self.guard("Cannot export the sherd profile", services.write_sherd_profile,
                   lays[-1].data, path)

    def save_line_drawing(self, path: str) -> None:
        lines = [lay for lay in self.doc.lines_on() if lay.data is not None]
        if not lines:
            self.reporter.report("No line drawing", ValueError(
                "compute Relief edges first (Processing ▸ Relief edges)"))
            return
        view = self.viewer.view_direction() if self.viewer else None
        up = self.viewer.view_up() if self.viewer else None
        self.guard("Cannot save the line drawing", services.lines_to_svg, lines[-1].data,
                   path, view_direction=view, view_up=up, mesh=self.doc.surface_mesh())

    # --- projects and recovery -------------------------------------------------------------
    def save_project(self, path: str) -> None:
        if not self.doc.is_open:
            self.reporter.report("Nothing to save", ValueError("open a mesh first"))
            return
        if not self.doc.path:
            self.reporter.report("Cannot save the project", ValueError(
                "this mesh has no file: save it first (File ▸ Save mesh), then open that file"))
            return
        res = self.guard("Cannot save the project", projectfile.save, path, self.doc,
                         self.meas, self.sections, self.light, camera=self._camera(),
                         viewpoints=self.viewpoints)
        if res is not None:
            self.project_path = str(res)
            self.status.emit(f"saved project {res}")

    def save_viewpoint(self, name: str) -> None:
        """Keep the current camera under ``name`` (saved in the project; same name replaces)."""
        name = name.strip()
        if not name or self.viewer is None:
            return
        self.viewpoints[name] = self.viewer.camera_state()
        self.viewpoints_changed.emit()
        self.status.emit(f"viewpoint {name!r} saved")
        self.autosave()

    def restore_viewpoint(self, name: str) -> None:
        """Put the camera where the viewpoint ``name`` was saved."""
        if self.viewer is not None and name in self.viewpoints:
            self.viewer.set_camera_state(self.viewpoints[name])

    def remove_viewpoint(self, name: str) -> None:
        if self.viewpoints.pop(name, None) is not None:
            self.viewpoints_changed.emit()

    def _camera(self) -> dict | None:
        return self.viewer.camera_state() if self.viewer is not None else None

    def open_project(self, path: str) -> None:
        data = self.guard("Cannot open the project", projectfile.load, path)
        if data is None:
            return
        mesh_path = data["mesh"].get("resolved_path")
        if mesh_path is None:
            from stelaevis._core.errors import MeshFileError

            self.reporter.report("Cannot open the project", MeshFileError(
                data["mesh"].get("path") or "?", "the project's mesh file is missing",
                "put the mesh back where it was, or beside the project file"))
            return
        units = data["mesh"].get("units", "auto")
        cleaned = bool(data["mesh"].get("cleaned"))

        def job(progress):
            mesh = services.read(mesh_path, units=units)
            if cleaned:
                mesh = services.clean(mesh)
            report = services.validate(mesh)
            layers = projectfile.restore_layers(data, self.doc)
            return mesh, report, layers

        def done(result):
            mesh, report, layers = result
            self.doc.set_mesh(mesh, path=mesh_path, units=units, report=report,
                              cleaned=cleaned)
            self.meas.clear()
            self.sections.clear()
            missing = []
            for lay in layers:
                if lay.data is not None:
                    self.doc.add_layer(lay, activate=False)
                else:
                    missing.append(lay)
            for rec, g in zip(data.get("measurements", []),
                              data.get("measurement_graphics", [{}] * 10**6)):
                self.meas.add(services.record_from_dict(rec), g)
            active = data.get("active")
            surf = data.get("active_surface", ORIGINAL)
            ids = {lay.id for lay in self.doc.layers}
            if surf in ids:
                self.doc.set_active_surface(surf)
            if active in ids:
                self.doc.set_active(active)
            for lay in missing:         # recompute what had no cache, in order
                self.run_operation(lay.operation, lay.params, lay.surface, layer_id=lay.id,
                                   activate=lay.id == active)
            for s in projectfile.restore_sections(data):
                if s.p0 is not None and s.p1 is not None:
                    self.add_section_line(s.p0, s.p1, s.view_direction or (0, 0, -1))
                elif s.origin is not None:
                    self.add_section_plane(s.origin, s.normal)
            light = data.get("light") or {}
            if light and self.viewer is not None:
                self.light.update(light)
                self.viewer.set_light(light.get("azimuth", 45.0), light.get("elevation", 20.0),
                                      raking=light.get("raking", True))
            self.viewpoints = dict(data.get("viewpoints") or {})
            self.viewpoints_changed.emit()
            if self.viewer is not None:
                self.viewer.set_camera_state(data.get("camera"))
            self.project_path = str(path)
            self.opened.emit(mesh_path)

        self._start(job, f"Opening project {os.path.basename(path)}", done)

    def autosave(self) -> None:
        """Write the recovery project (the user's measurements and layers survive a crash)."""
        if not self.doc.is_open or not self.doc.path:
            return
        try:
            projectfile.save(self.recovery_path, self.doc, self.meas, self.sections,
                             self.light, camera=self._camera(),
                         viewpoints=self.viewpoints)
            self.last_autosave = time.time()
        except Exception as exc:  # noqa: BLE001 - autosave must never interrupt work
            self.status.emit(f"autosave failed: {exc}")

    def _heartbeat(self) -> None:
        try:
            self.alive_path.parent.mkdir(parents=True, exist_ok=True)
            self.alive_path.write_text(str(time.time()))
        except OSError:
            pass            # a read-only home: recovery is then simply unavailable

    def pending_recovery(self) -> str | None:
        """The newest recovery project left by a session that did not exit (crashed)."""
        folder = self.recovery_path.parent
        if not folder.is_dir():
            return None
        from PySide6.QtCore import QLockFile

        found = []
        for f in folder.glob("recovery-*.stelaevis.json"):
            if f == self.recovery_path:
                continue
            lock = f.with_name(f.name.replace(".stelaevis.json", ".lock"))
            if lock.exists():
                # the owner's lock: taken at once when its process is gone (a crash)
                probe = QLockFile(str(lock))
                probe.setStaleLockTime(0)
                if not probe.tryLock(0):
                    continue                      # that session is alive
                probe.unlock()                    # its owner is gone: so is its heartbeat
                dead = f.with_name(f.name.replace(".stelaevis.json", ".alive"))
                try:
                    dead.unlink(missing_ok=True)
                except OSError:
                    pass
            else:                                 # no lock (an older version): the heartbeat
                alive = f.with_name(f.name.replace(".stelaevis.json", ".alive"))
                try:
                    fresh = alive.exists() and time.time() - alive.stat().st_mtime < STALE_S
                except OSError:
                    fresh = False
                if fresh:
                    continue
            try:
                found.append((f.stat().st_mtime, str(f)))
            except OSError:
                continue
        return max(found)[1] if found else None

    def discard_recovery(self, path: str | os.PathLike | None = None) -> None:
        """Delete a recovery project (default: this session's), its layer cache and heartbeat."""
        import shutil

        target = Path(path) if path is not None else self.recovery_path
        alive = target.with_name(target.name.replace(".stelaevis.json", ".alive"))
        lock = target.with_name(target.name.replace(".stelaevis.json", ".lock"))
        others = (alive,) if target == self.recovery_path else (alive, lock)
        for f in (target, *others):
            if f.exists():
                f.unlink()
        cdir = projectfile.cache_dir(target)
        if cdir.exists():
            shutil.rmtree(cdir, ignore_errors=True)

    def restore_recovery(self, path: str) -> None:
        """Reopen a crashed session's work; once restored it continues in this session's file."""
        def restored(_path):
            self.autosave()
            if Path(path) != self.recovery_path:
                self.discard_recovery(path)
            self.opened.disconnect(restored)

        self.opened.connect(restored)
        self.open_project(path)

    def shutdown(self, clean_exit: bool = True) -> None:
        """Stop the worker; on a clean exit the recovery file is no longer needed."""
        self.autosave_timer.stop()
        self.heartbeat_timer.stop()
        self._queue.clear()
        self.runner.cancel()
        self.runner.wait(30000)
        if self.process_worker is not None:
            self.process_worker.close()
        if clean_exit:
            self.discard_recovery()
        elif self.alive_path.exists():
            self.alive_path.unlink()
        self.lock.unlock()
