"""VTK filter classes generated from the capability declarations of :mod:`stelaevis.registry`.

Every capability with a ``vtk_class`` gets a :class:`CapabilityFilter` subclass of that name:
``_parameters`` (``VTKName -> (keyword, default)``) comes from the declared parameters, so the
setters, getters, ``On``/``Off`` of booleans and ``Modified()`` only on change are those of
:class:`~stelaevis.filters._base.StelaevisFilter`, and ``_function`` is the declared function
(imported on first use). A filter that needs more than "input mesh → function → output mesh"
(a section kept as an attribute, rasters, a source) is written by hand in a public module of
this package, as a subclass taking its declaration::

    class CrossSectionFilter(CapabilityFilter, capability="cross_section"):
        def compute(self, mesh): ...

and :func:`filter_class` prefers it to a generated one (same name as the ``vtk_class``).
No maths here.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import textwrap
import types

from stelaevis import registry
from stelaevis.filters._base import StelaevisFilter


def parameters_of(cap: registry.Capability) -> dict:
    """``VTKName -> (keyword, initial value)`` of the declared parameters with a setter."""
    return {p.vtk_name: (p.name, p.start) for p in cap.filter_params}


class _DeclaredFunction:
    """Class attribute: the capability's function, resolved (imported) on first access."""

    def __init__(self, cap: registry.Capability):
        self.cap = cap

    def __get__(self, obj, owner=None):
        return registry.resolve(self.cap)


class CapabilityFilter(StelaevisFilter):
    """A :class:`StelaevisFilter` whose function and parameters come from a declaration.

    Subclass it with ``capability="<name>"`` (a registered capability): ``_function`` and
    ``_parameters`` are then set from :mod:`stelaevis.registry` before the VTK setters are
    generated.
    """

    _capability: str | None = None

    def __init_subclass__(cls, capability: str | None = None, **kw):
        if capability is not None:
            cap = registry.get(capability)
            cls._capability = cap.name
            cls._function = _DeclaredFunction(cap)
            cls._parameters = parameters_of(cap)
        super().__init_subclass__(**kw)
        if capability is not None:
            for old, new in registry.get(capability).renamed.items():
                cls._add_renamed(registry._camel(old), cap.param(new), cap.since)

    @classmethod
    def _add_renamed(cls, old: str, new: registry.Param, since: str) -> None:
        """``Set<Old>``/``Get<Old>`` of a renamed parameter: warn, then the new accessors."""
        if not new.filter:
            return
        from stelaevis._core.deprecation import warn_deprecated

        note = (f"{cls.__name__}.{{}}{old} is deprecated since stelaevis {since}: "
                f"use {{}}{new.vtk_name}")

        def setter(self, value):
            warn_deprecated(note.format("Set", "Set"), stacklevel=2)
            getattr(self, f"Set{new.vtk_name}")(value)

        def getter(self):
            warn_deprecated(note.format("Get", "Get"), stacklevel=2)
            return getattr(self, f"Get{new.vtk_name}")()

        setter.__name__, getter.__name__ = f"Set{old}", f"Get{old}"
        setter.__doc__ = f"Deprecated since {since}: :meth:`Set{new.vtk_name}`."
        getter.__doc__ = f"Deprecated since {since}: :meth:`Get{new.vtk_name}`."
        setattr(cls, f"Set{old}", setter)
        setattr(cls, f"Get{old}", getter)

    def compute(self, mesh):
        """Run the declared function on a PyVista mesh with the current parameters."""
        fn = type(self)._function
        kwargs = self.parameters()
        if "progress" in inspect.signature(fn).parameters:
            kwargs["progress"] = self._progress
        return fn(mesh, **kwargs)


def _doc(cap: registry.Capability) -> str:
    where = cap.function.replace(":", ".") if isinstance(cap.function, str) else cap.name
    wrap = textwrap.TextWrapper(width=96)
    lines = [f"vtkPolyData → vtkPolyData: {cap.label} (:func:`{where}`).", ""]
    if cap.description:
        lines += [*wrap.wrap(cap.description), ""]
    if cap.outputs:
        lines += [*wrap.wrap(f"Output point arrays: {', '.join(cap.outputs)}."), ""]
    lines += ["Setters (generated from the declaration in stelaevis.registry; each calls",
              "``Modified()`` only when the value changes; booleans also have ``On``/``Off``):",
              ""]
    item = textwrap.TextWrapper(width=96, initial_indent="* ", subsequent_indent="  ")
    for p in cap.filter_params:
        unit = f", {p.unit}" if p.unit else ""
        lines += item.wrap(f"``Set{p.vtk_name}`` ({p.name}{unit}, default {p.start!r}): "
                           f"{p.help}")
    first = next((p for p in cap.filter_params if p.type in ("float", "int")), None)
    lines += ["", "Example::", "",
              f"    f = {cap.vtk_class}()",
              "    f.SetInputConnection(reader.GetOutputPort())"]
    if first is not None:
        lines.append(f"    f.Set{first.vtk_name}({first.start!r})")
    lines.append("    mesh = run(f)        # raises the real error if the computation failed")
    return "\n".join(lines)


_GENERATED: dict[str, tuple[registry.Capability, type]] = {}
_HANDWRITTEN: dict[str, type] | None = None


def _handwritten() -> dict[str, type]:
    """Classes defined in the public modules of this package, by name (imported once)."""
    global _HANDWRITTEN
    if _HANDWRITTEN is None:
        found: dict[str, type] = {}
        package = importlib.import_module("stelaevis.filters")
        for info in pkgutil.iter_modules(package.__path__):
            if info.name.startswith("_"):
                continue
            module = importlib.import_module(f"stelaevis.filters.{info.name}")
            for name, obj in vars(module).items():
                if inspect.isclass(obj) and obj.__module__ == module.__name__:
                    found[name] = obj
        _HANDWRITTEN = found
    return _HANDWRITTEN


def filter_class(name: str) -> type:
    """The VTK filter class ``name`` of a registered capability.

    Hand-written where this package has one, else generated (``AttributeError`` when no capability
    declares it).
    """
    cap = registry.by_vtk_class(name)
    if cap is None:
        raise AttributeError(f"module 'stelaevis.filters' has no attribute {name!r}")
    hand = _handwritten().get(name)
    if hand is not None:
        return hand
    hit = _GENERATED.get(name)
    if hit is not None and hit[0] is cap:
        return hit[1]
    if cap.kind not in ("scalar", "surface", "lines") or cap.inputs != 1:
        raise TypeError(f"{cap.name}: only a one-input capability returning a mesh gets a "
                        f"generated filter; write its {name} by hand in a module of "
                        "stelaevis.filters (see _generated.py)")
    cls = types.new_class(name, (CapabilityFilter,), {"capability": cap.name},
                          lambda ns: ns.update({"__doc__": _doc(cap),
                                                "__module__": "stelaevis.filters"}))
    _GENERATED[name] = (cap, cls)
    return cls


def names() -> list[str]:
    """The VTK class names of every registered capability."""
    return [cap.vtk_class for cap in registry.capabilities("vtk_class")]
