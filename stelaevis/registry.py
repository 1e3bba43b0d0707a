"""One declaration per capability: the registry every face of stelaevis is built from.

A :class:`Capability` declares one public function of the library: its parameters
(:class:`Param`: name, type, unit, range, default, label, help, and which faces show it), its
output arrays, its kind, and its faces: the lazy top-level name ``stelaevis.<name>``, the
``mesh.stelaevis.<name>`` accessor method, the batch step, the VTK filter class
(``vtk_class``), the CLI subcommand (``cli``) and the GUI operations (:class:`Preset`).
The built-in declarations are in :mod:`stelaevis.capabilities`; every face reads them from here:

* ``stelaevis.<name>`` (``stelaevis/__init__.py``) and ``mesh.stelaevis.<name>``
  (``stelaevis/accessor.py``) resolve :attr:`Capability.function`;
* :mod:`stelaevis.batch` accepts the capabilities with ``batch=True`` as steps;
* :mod:`stelaevis.filters` generates a ``StelaevisFilter`` subclass per ``vtk_class`` (setters,
  getters, ``Modified()`` only on change);
* :mod:`stelaevis.cli` adds one option per CLI parameter (type, default, choices, help with
  the unit) and a generic subcommand for a capability without a hand-written one;
* the desktop app builds its operation list and forms from :func:`operations`.

This module is standard library only and imports nothing of stelaevis until asked: functions
are ``"module:attr"`` strings resolved by :func:`resolve`.

Examples
--------
>>> from stelaevis import registry
>>> cap = registry.get("ambient_occlusion")
>>> cap.param("radius").default, cap.param("radius").unit, cap.param("radius").vtk_name
(10.0, 'mm', 'Radius')
>>> registry.operation("vo").arguments({})
{'method': 'vo', 'radius': 10.0, 'samples': 16, 'seed': 0}
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from stelaevis._core.declaration import (  # noqa: F401 - re-exported: the registry's vocabulary
    KINDS,
    PLUMBING,
    REQUIRED,
    TYPES,
    Capability,
    Operation,
    Param,
    Preset,
    _camel,
    _Required,
)

__all__ = [
    "Capability",
    "KINDS",
    "Operation",
    "PLUMBING",
    "Param",
    "Preset",
    "REQUIRED",
    "TYPES",
    "by_vtk_class",
    "capabilities",
    "cli_commands",
    "find",
    "get",
    "groups",
    "operation",
    "operations",
    "register",
    "resolve",
    "signature_problems",
    "unregister",
]

_CAPS: dict[str, Capability] = {}
_LOADED = False


def _ensure() -> None:
    global _LOADED
    if not _LOADED:
        _LOADED = True
        from stelaevis.capabilities import BUILTIN

        for cap in BUILTIN:
            _add(cap, False)


def _add(cap: Capability, replace_existing: bool) -> None:
    if not isinstance(cap, Capability):
        raise TypeError(f"register() takes a Capability, got {type(cap).__name__}")
    if cap.name in _CAPS and not replace_existing:
        raise ValueError(f"capability {cap.name!r} is already registered")
    others = [c for n, c in _CAPS.items() if n != cap.name]
    if cap.vtk_class and any(c.vtk_class == cap.vtk_class for c in others):
        raise ValueError(f"{cap.name}: the VTK class {cap.vtk_class!r} is already declared")
    ids = {p.id for c in others for p in c.presets_or_default()}
    for p in cap.presets_or_default():
        if p.id in ids:
            raise ValueError(f"{cap.name}: the GUI operation {p.id!r} is already declared")
        for name in (p.show or ()) + tuple(p.overrides) + tuple(p.fixed):
            cap.param(name)            # KeyError: a preset names an undeclared parameter
    _CAPS[cap.name] = cap


def register(cap: Capability, *, replace: bool = False) -> Capability:
    """Add a capability to the registry; every face picks it up.

    Parameters
    ----------
    cap : Capability
        The declaration.
    replace : bool
        Replace a capability of the same name instead of refusing it.

    Returns
    -------
    Capability
        ``cap``.

    Raises
    ------
    ValueError
        The name, the VTK class or a GUI operation id is taken (unless ``replace``), or a preset
        names an undeclared parameter.
    TypeError
        ``cap`` is not a :class:`Capability`.
    """
    _ensure()
    _add(cap, replace)
    return cap


def unregister(name: str) -> Capability:
    """Remove a capability (for tests and plug-ins).

    Parameters
    ----------
    name : str
        The capability's name.

    Returns
    -------
    Capability
        The capability removed.

    Raises
    ------
    KeyError
        No capability of that name is registered.
    """
    _ensure()
    try:
        return _CAPS.pop(name)
    except KeyError:
        raise KeyError(f"no capability {name!r} is registered") from None


def get(name: str) -> Capability:
    """The capability called ``name``.

    Parameters
    ----------
    name : str
        The capability's name (``"ambient_occlusion"``).

    Returns
    -------
    Capability
        Its declaration.

    Raises
    ------
    KeyError
        Unknown name; the message lists the known ones.
    """
    _ensure()
    try:
        return _CAPS[name]
    except KeyError:
        raise KeyError(f"unknown capability {name!r}; known: {', '.join(_CAPS)}") from None


def find(name: str) -> Capability | None:
    """The capability called ``name``, or None.

    Parameters
    ----------
    name : str
        The capability's name.

    Returns
    -------
    Capability or None
        Its declaration, None when no capability has that name.
    """
    _ensure()
    return _CAPS.get(name)


def capabilities(face: str | None = None) -> tuple[Capability, ...]:
    """All capabilities in declaration order, or those showing one face.

    Parameters
    ----------
    face : {"lazy", "accessor", "batch", "vtk_class", "cli", "gui"}, optional
        Only the capabilities with this face (None: all).

    Returns
    -------
    tuple of Capability
        In declaration order.
    """
    _ensure()
    caps = tuple(_CAPS.values())
    if face is None:
        return caps
    if face == "gui":
        return tuple(c for c in caps if c.presets_or_default())
    return tuple(c for c in caps if getattr(c, face))


def by_vtk_class(name: str) -> Capability | None:
    """The capability whose VTK filter class is called ``name``.

    Parameters
    ----------
    name : str
        A VTK filter class name (``"AmbientOcclusionFilter"``).

    Returns
    -------
    Capability or None
        The capability declaring it, None when none does.
    """
    for cap in capabilities("vtk_class"):
        if cap.vtk_class == name:
            return cap
    return None


def cli_commands() -> dict[str, list[Capability]]:
    """Top-level subcommands and the capabilities each serves.

    Returns
    -------
    dict of str to list of Capability
        Subcommand -> its capabilities, in declaration order (``"measure"`` serves several).
    """
    out: dict[str, list[Capability]] = {}
    for cap in capabilities("cli"):
        out.setdefault(cap.cli.split()[0], []).append(cap)
    return out


def resolve(cap: Capability | str | Callable) -> Callable:
    """The function of a capability, imported on first use.

    Parameters
    ----------
    cap : Capability, str or callable
        A capability, a capability name, a ``"module:attr"`` string or a function (returned as
        it is).

    Returns
    -------
    callable
        The function.

    Raises
    ------
    KeyError
        Unknown capability name.
    ImportError, AttributeError
        The declared module or attribute does not exist.
    """
    if isinstance(cap, str) and ":" not in cap:
        cap = get(cap)
    target = cap.function if isinstance(cap, Capability) else cap
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


# --- GUI operations -------------------------------------------------------------------------
def _operation(cap: Capability, preset: Preset) -> Operation:
    if preset.show is None:
        shown = [p.name for p in cap.params
                 if p.gui and not p.positional and p.name not in preset.fixed
                 and p.type not in ("vector", "any")]
    else:
        shown = list(preset.show)
    params = tuple(cap.param(n).but(**preset.overrides.get(n, {})) for n in shown)
    return Operation(
        id=preset.id, label=preset.label or cap.label, group=preset.group or cap.group or "Other",
        capability=cap.name, filter=cap.vtk_class, function=cap.function, kind=cap.kind,
        fixed=dict(preset.fixed), params=params,
        outputs=tuple(cap.outputs if preset.outputs is None else preset.outputs),
        display=preset.display, colormap=preset.colormap, invert=preset.invert,
        description=preset.description or cap.description, short=preset.short,
        renamed={o: n for o, n in cap.renamed.items() if n in shown}, since=cap.since,
    )


def operations() -> tuple[Operation, ...]:
    """Every GUI operation, in declaration order.

    Returns
    -------
    tuple of Operation
        One per preset of every capability shown in the GUI.
    """
    return tuple(_operation(cap, preset) for cap in capabilities("gui")
                 for preset in cap.presets_or_default())


#: operation ids of earlier versions -> the operation that now does the same (saved sessions)
OPERATION_ALIASES = {"vo_exact": "vo"}     # 0.2: the exact VO became the default "vo"


def operation(op_id: str) -> Operation:
    """The GUI operation called ``op_id``.

    Parameters
    ----------
    op_id : str
        The operation id (``"vo"``, ``"vo_sampled"``...; an earlier id of
        :data:`OPERATION_ALIASES`, such as ``"vo_exact"``, gives its successor).

    Returns
    -------
    Operation
        The preset resolved against its capability.

    Raises
    ------
    KeyError
        Unknown id; the message lists the known ones.
    """
    ops = operations()
    op_id = OPERATION_ALIASES.get(op_id, op_id)
    for op in ops:
        if op.id == op_id:
            return op
    raise KeyError(f"unknown operation {op_id!r}; known: {', '.join(o.id for o in ops)}")


def groups() -> dict[str, list[Operation]]:
    """GUI operations by group, in declaration order.

    Returns
    -------
    dict of str to list of Operation
        Group label -> its operations.
    """
    out: dict[str, list[Operation]] = {}
    for op in operations():
        out.setdefault(op.group, []).append(op)
    return out


# --- checks ---------------------------------------------------------------------------------
def signature_problems(cap: Capability) -> list[str]:
    """Differences between a declaration and its function's signature.

    Each declared parameter must exist with the same default (none for :data:`REQUIRED`), every
    parameter of the function after the inputs must be declared or be plumbing, and the renames
    the function accepts must be those declared.

    Parameters
    ----------
    cap : Capability
        The declaration to check.

    Returns
    -------
    list of str
        One line per difference; empty when they agree.
    """
    import inspect

    sig = inspect.signature(resolve(cap))
    params = list(sig.parameters.values())
    problems = []
    inputs = params[:cap.inputs]
    if len(inputs) < cap.inputs or any(p.kind is p.KEYWORD_ONLY for p in inputs):
        problems.append(f"{cap.name}: the function takes fewer than {cap.inputs} inputs")
    rest = {p.name: p for p in params[cap.inputs:]}
    for decl in cap.params:
        actual = rest.get(decl.name)
        if actual is None:
            problems.append(f"{cap.name}: declares {decl.name!r}, the function has no such "
                            "parameter")
            continue
        has_default = actual.default is not inspect.Parameter.empty
        if decl.required and has_default:
            problems.append(f"{cap.name}.{decl.name}: declared required, the function's "
                            f"default is {actual.default!r}")
        elif not decl.required and not has_default:
            problems.append(f"{cap.name}.{decl.name}: declared default {decl.default!r}, "
                            "the function requires it")
        elif has_default and not _equal(actual.default, decl.default):
            problems.append(f"{cap.name}.{decl.name}: declared default {decl.default!r}, "
                            f"the function's is {actual.default!r}")
        if decl.positional and actual.kind is actual.KEYWORD_ONLY:
            problems.append(f"{cap.name}.{decl.name}: declared positional, it is keyword-only")
    renames = getattr(resolve(cap), "__stelaevis_renamed__", {})
    if renames != cap.renamed:
        problems.append(f"{cap.name}: declares the renames {cap.renamed}, the function accepts "
                        f"{renames} (decorate it with stelaevis._core.deprecation.renamed)")
    declared = {p.name for p in cap.params} | set(cap.plumbing)
    for name, actual in rest.items():
        if actual.kind in (actual.VAR_POSITIONAL, actual.VAR_KEYWORD):
            continue
        if name not in declared:
            problems.append(f"{cap.name}: the function's parameter {name!r} is not declared")
    return problems


def _equal(a, b) -> bool:
    return type(a) is type(b) and a == b or (
        isinstance(a, (int, float)) and isinstance(b, (int, float))
        and not isinstance(a, bool) and not isinstance(b, bool) and a == b)
