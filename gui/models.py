"""The app state as plain Python objects (no Qt): document, layers, measurements, sections.

Widgets observe these models through :class:`Observable` callbacks and change them only through
their methods, so everything a user can do with the mouse can also be done (and tested) from code.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any


class Observable:
    """Minimal observer: ``subscribe(callback)``; ``_emit(event, payload)`` calls them in order."""

    def __init__(self):
        self._observers: list[Callable[[str, Any], None]] = []

    def subscribe(self, callback: Callable[[str, Any], None]) -> None:
        self._observers.append(callback)

    def unsubscribe(self, callback) -> None:
        if callback in self._observers:
            self._observers.remove(callback)

    def _emit(self, event: str, payload: Any = None) -> None:
        for cb in list(self._observers):
            cb(event, payload)


@dataclass
class Style:
    """How a scalar layer is drawn: decile clipping, colour map, inversion."""

    cmap: str = "gray"
    clip: tuple[float, float] = (0.1, 0.9)
    invert: bool = False
    opacity: float = 1.0
    color: str = "red"          # line layers
    line_width: float = 2.0     # line layers

    def to_dict(self) -> dict:
        d = asdict(self)
        d["clip"] = list(self.clip)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Style:
        d = dict(d)
        if "clip" in d:
            d["clip"] = tuple(d["clip"])
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


ORIGINAL = "original"


@dataclass
class Layer:
    """One result: a scalar field on a surface, a new surface, or polylines drawn on top.

    ``surface`` is the id of the surface layer it was computed on (``"original"`` for the mesh as
    read). ``data`` is the PyVista object (never serialised in the project file; the project
    saves the parameters and a cache of the arrays).
    """

    id: str
    name: str
    kind: str
    operation: str
    params: dict
    array: str | None = None
    surface: str = ORIGINAL
    style: Style = field(default_factory=Style)
    visible: bool = True
    data: Any = None
    info: dict = field(default_factory=dict)
    cached: set = field(default_factory=set, repr=False)   # cache files holding ``data``

    def to_dict(self) -> dict:
        return {
            "id": self.id, "name": self.name, "kind": self.kind, "operation": self.operation,
            "params": dict(self.params), "array": self.array, "surface": self.surface,
            "style": self.style.to_dict(), "visible": self.visible, "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Layer:
        return cls(
            id=d["id"], name=d["name"], kind=d["kind"], operation=d["operation"],
            params=dict(d.get("params", {})), array=d.get("array"),
            surface=d.get("surface", ORIGINAL), style=Style.from_dict(d.get("style", {})),
            visible=bool(d.get("visible", True)), info=dict(d.get("info", {})),
        )


class Document(Observable):
    """The opened mesh, its validation report and the layers computed from it.

    Events: ``"opened"``, ``"closed"``, ``"layer_added"``, ``"layer_removed"``,
    ``"layer_changed"``, ``"active_changed"``, ``"surface_changed"``, ``"history_changed"``,
    ``"layers_reordered"``.

    Undo and redo: :meth:`replace_mesh` (Clean, Rescale), a new surface layer (Enhance) and
    :meth:`remove_layer` first record the document's state (:meth:`checkpoint`); :meth:`undo`
    and :meth:`redo` step through those states. The states share the meshes and layers (no
    copies: a cleaned mesh is a new object, the old one is simply kept; the mesh contexts
    are not kept).
    """

    MAX_UNDO = 20

    def __init__(self):
        super().__init__()
        self.path: str | None = None
        self.units: str = "auto"
        self.cleaned: bool = False
        self.mesh = None
        self.report = None
        self.layers: list[Layer] = []
        self.active: str | None = None         # id of the scalar layer shown (None = plain)
        self.active_surface: str = ORIGINAL    # surface that operations run on and that is shown
        self._ids = itertools.count(1)
        self._contexts: dict[str, Any] = {}    # surface id -> its stelaevis MeshContext
        self.undo_stack: list[tuple[str, dict]] = []
        self.redo_stack: list[tuple[str, dict]] = []

    # --- undo ------------------------------------------------------------------------------
    def _state(self) -> dict:
        return {"mesh": self.mesh, "path": self.path, "units": self.units,
                "report": self.report, "cleaned": self.cleaned, "layers": list(self.layers),
                "active": self.active, "active_surface": self.active_surface}

    def _set_state(self, st: dict) -> None:
        self.mesh, self.path, self.units = st["mesh"], st["path"], st["units"]
        self.report, self.cleaned = st["report"], st["cleaned"]
        self.layers = list(st["layers"])
        self.active, self.active_surface = st["active"], st["active_surface"]
        # contexts (ray scenes, solvers) are not kept in the history: rebuilt when first
        # needed (the history would otherwise hold a ray scene per state)
        self._contexts = {}
        self._emit("opened", self)

    def checkpoint(self, label: str) -> None:
        """Record the state before the change ``label`` (undo goes back to it)."""
        if not self.is_open:
            return
        self.undo_stack.append((label, self._state()))
        del self.undo_stack[:-self.MAX_UNDO]
        self.redo_stack.clear()
        self._emit("history_changed", None)

    def undo(self) -> str | None:
        """Go back to the state before the last change; returns its label (None: nothing)."""
        if not self.undo_stack:
            return None
        label, st = self.undo_stack.pop()
        self.redo_stack.append((label, self._state()))
        self._set_state(st)
        self._emit("history_changed", None)
        return label

    def redo(self) -> str | None:
        """Do again the last change undone; returns its label (None: nothing)."""
        if not self.redo_stack:
            return None
        label, st = self.redo_stack.pop()
        self.undo_stack.append((label, self._state()))
        self._set_state(st)
        self._emit("history_changed", None)
        return label

    # --- mesh ------------------------------------------------------------------------------
    def set_mesh(self, mesh, *, path: str | None, units: str, report=None,
                 cleaned: bool = False, keep_history: bool = False) -> None:
        if not keep_history:
            self.undo_stack.clear()
            self.redo_stack.clear()
        self._contexts.clear()
        self.layers.clear()
        self.active = None
        self.active_surface = ORIGINAL
        self._ids = itertools.count(1)
        self.mesh, self.path, self.units, self.report = mesh, path, units, report
        self.cleaned = cleaned
        self._emit("opened", self)

    def replace_mesh(self, mesh, *, cleaned: bool = True, report=None,
                     label: str = "Clean", units: str | None = None) -> None:
        """Swap the original mesh (after cleaning); the layers computed on it are dropped.

        Undoable: the state before is recorded as ``label``.
        """
        self.checkpoint(label)
        self.set_mesh(mesh, path=self.path, units=units or self.units, report=report,
                      cleaned=cleaned, keep_history=True)
        self._emit("history_changed", None)

    def close(self) -> None:
        self._contexts.clear()
        self.mesh = None
        self.path = None
        self.report = None
        self.layers.clear()
        self.active = None
        self.active_surface = ORIGINAL
        self._emit("closed", None)

    @property
    def is_open(self) -> bool:
        return self.mesh is not None

    # --- layers ----------------------------------------------------------------------------
    def new_id(self) -> str:
        while True:
            candidate = f"L{next(self._ids)}"
            if all(lay.id != candidate for lay in self.layers):
                return candidate

    def layer(self, layer_id: str) -> Layer:
        for lay in self.layers:
            if lay.id == layer_id:
                return lay
        raise KeyError(f"no layer {layer_id!r}")

    def surface_mesh(self, surface_id: str | None = None):
        """The PyVista mesh of a surface id (``"original"`` or a surface layer)."""
        sid = surface_id or self.active_surface
        if sid == ORIGINAL:
            return self.mesh
        return self.layer(sid).data

    def context(self, surface_id: str | None = None):
        """The mesh context of a surface, made on first use and kept while it is open.

        The :class:`stelaevis._core.context.MeshContext` of a surface (made on first use,
        kept while the surface is open): the ray scene, planes, solvers... of that surface are
        built once for every operation and measurement run on it. Call it on the GUI thread
        (computations on the worker read the context it returns).
        """
        sid = surface_id or self.active_surface
        ctx = self._contexts.get(sid)
        if ctx is None:
            from stelaevis._core.context import MeshContext

            ctx = self._contexts[sid] = MeshContext(self.surface_mesh(sid))
        return ctx

    def add_layer(self, layer: Layer, *, activate: bool = True) -> Layer:
        if any(lay.id == layer.id for lay in self.layers):
            layer.id = self.new_id()
        if layer.kind == "surface":
            self.checkpoint(f"{layer.name}")       # an enhanced surface: undoable
        self.layers.append(layer)
        self._emit("layer_added", layer)
        if activate:
            if layer.kind == "surface":
                self.set_active_surface(layer.id)
            elif layer.kind == "scalar":
                self.set_active(layer.id)
        return layer

    def move_layer(self, layer_id: str, step: int) -> bool:
        """Move a layer ``step`` places up (< 0) or down (> 0) among the listed layers.

        The listed layers are the non-surface ones (the layer list's order: line layers are
        drawn in it, projects keep it). Returns whether the layer moved.
        """
        listed = [i for i, x in enumerate(self.layers) if x.kind != "surface"]
        pos = [self.layers[i].id for i in listed].index(layer_id)
        new = pos + int(step)
        if step == 0 or not 0 <= new < len(listed):
            return False
        i, j = listed[pos], listed[new]
        lay = self.layers.pop(i)
        self.layers.insert(j, lay)
        self._emit("layers_reordered", layer_id)
        return True

    def remove_layer(self, layer_id: str, *, _top: bool = True) -> None:
        lay = self.layer(layer_id)
        if _top:
            self.checkpoint(f"Remove {lay.name}")
        dependants = [x.id for x in self.layers if x.surface == layer_id]
        for dep in dependants:
            self.remove_layer(dep, _top=False)
        self.layers.remove(lay)
        self._contexts.pop(layer_id, None)
        if self.active == layer_id:
            self.active = None
        if self.active_surface == layer_id:
            self.active_surface = ORIGINAL
        self._emit("layer_removed", lay)
        self._emit("active_changed", self.active)

    def set_active(self, layer_id: str | None) -> None:
        """Show a scalar layer (None = plain surface); its surface becomes the shown surface."""
        if layer_id is not None:
            lay = self.layer(layer_id)
            if lay.kind != "scalar":
                raise ValueError(f"layer {lay.name!r} is not a scalar layer")
            self.active_surface = lay.surface
        self.active = layer_id
        self._emit("active_changed", layer_id)

    def set_active_surface(self, surface_id: str) -> None:
        if surface_id != ORIGINAL and self.layer(surface_id).kind != "surface":
            raise ValueError("only a surface layer (or the original mesh) can be the surface")
        self.active_surface = surface_id
        if self.active is not None and self.layer(self.active).surface != surface_id:
            self.active = None
        self._emit("surface_changed", surface_id)
        self._emit("active_changed", self.active)

    def set_style(self, layer_id: str, **changes) -> None:
        lay = self.layer(layer_id)
        for k, v in changes.items():
            if not hasattr(lay.style, k):
                raise AttributeError(f"style has no field {k!r}")
            setattr(lay.style, k, tuple(v) if k == "clip" else v)
        self._emit("layer_changed", lay)

    def rename_layer(self, layer_id: str, name: str) -> None:
        """Give a layer a name of the user's (kept in projects)."""
        lay = self.layer(layer_id)
        lay.name = str(name)
        self._emit("layer_changed", lay)

    def show_array(self, layer_id: str, array: str) -> None:
        """Show another point array of a layer (a relief mask, its regions...)."""
        lay = self.layer(layer_id)
        if lay.data is None or array not in lay.data.point_data.keys():
            raise KeyError(f"layer {lay.name!r} has no array {array!r}")
        lay.array = array
        self._emit("layer_changed", lay)

    def set_visible(self, layer_id: str, visible: bool) -> None:
        lay = self.layer(layer_id)
        lay.visible = bool(visible)
        self._emit("layer_changed", lay)

    def lines_on(self, surface_id: str | None = None) -> list[Layer]:
        """Visible line layers drawn over a surface."""
        sid = surface_id or self.active_surface
        return [x for x in self.layers if x.kind == "lines" and x.visible and x.surface == sid]


class Measurements(Observable):
    """Picked points and the measurement records computed from them.

    Picks are given as 3-D points (from the mouse or from code). Records are whatever the library
    returns (objects with ``value``, ``unit``, ``method``, ``inputs``) plus the GUI's drawing
    hints (path polyline, region mask) kept separately in ``graphics``.

    Events: ``"picks_changed"``, ``"added"``, ``"removed"``, ``"cleared"``, ``"region_changed"``.
    """

    def __init__(self):
        super().__init__()
        self.picks: list[tuple[float, float, float]] = []
        self.records: list[Any] = []
        self.graphics: list[dict] = []
        self.region: Any = None          # boolean vertex mask of the selected region
        self.region_info: dict = {}

    def add_pick(self, point) -> None:
        """Add a picked point; only the last two are kept (a distance needs two)."""
        p = tuple(float(x) for x in point)
        self.picks = (self.picks + [p])[-2:]
        self._emit("picks_changed", self.picks)

    def clear_picks(self) -> None:
        self.picks = []
        self._emit("picks_changed", self.picks)

    def add(self, record, graphics: dict | None = None) -> None:
        self.records.append(record)
        self.graphics.append(graphics or {})
        self._emit("added", record)

    def remove(self, index: int) -> None:
        rec = self.records.pop(index)
        self.graphics.pop(index)
        self._emit("removed", rec)

    def clear(self) -> None:
        self.records.clear()
        self.graphics.clear()
        self.picks = []
        self.region = None
        self._emit("cleared", None)

    def set_region(self, mask, info: dict | None = None) -> None:
        self.region = mask
        self.region_info = dict(info or {})
        self._emit("region_changed", mask)


@dataclass
class SectionLine:
    """A cross-section: a line drawn on the view (two points + view direction) or a plane."""

    p0: tuple | None = None
    p1: tuple | None = None
    view_direction: tuple | None = None
    origin: tuple | None = None
    normal: tuple | None = None
    profile: Any = None

    def to_dict(self) -> dict:
        return {k: (list(v) if v is not None else None) for k, v in (
            ("p0", self.p0), ("p1", self.p1), ("view_direction", self.view_direction),
            ("origin", self.origin), ("normal", self.normal))}

    @classmethod
    def from_dict(cls, d: dict) -> SectionLine:
        return cls(**{k: (tuple(v) if v is not None else None) for k, v in d.items()
                      if k in ("p0", "p1", "view_direction", "origin", "normal")})


class Sections(Observable):
    """The cross sections drawn so far; the last one is shown in the profile dock.

    Events: ``"added"``, ``"cleared"``.
    """

    def __init__(self):
        super().__init__()
        self.items: list[SectionLine] = []

    def add(self, section: SectionLine) -> None:
        self.items.append(section)
        self._emit("added", section)

    def clear(self) -> None:
        self.items.clear()
        self._emit("cleared", None)

    @property
    def current(self) -> SectionLine | None:
        return self.items[-1] if self.items else None
