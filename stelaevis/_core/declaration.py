"""The declaration of a capability: its parameters, presets and faces (data only).

:class:`Param`, :class:`Preset`, :class:`Capability` and the derived :class:`Operation` view
are plain frozen dataclasses, standard library only. :mod:`stelaevis.registry` keeps the
declared capabilities and re-exports these names; :mod:`stelaevis.capabilities` declares the
built-in ones with them (both import this module, neither the other at import time).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

#: Parameter types. ``vector``: a fixed-size sequence of floats (``size``); ``any``: passed as
#: given (arrays, masks, points or ids), never shown in a form.
TYPES = ("float", "int", "bool", "choice", "str", "vector", "any")

#: Result kinds: per-vertex scalar(s) on the input surface; a new surface (same role as the
#: input, e.g. the enhanced mesh); polylines to draw over a surface; figures only (no array);
#: a measurement record; orthographic rasters; a written document (file).
KINDS = ("scalar", "surface", "lines", "info", "measurement", "raster", "document")

#: Keyword parameters of the functions that are plumbing, not user parameters (``context``: the
#: caller's :class:`~stelaevis._core.context.MeshContext`).
PLUMBING = ("progress", "progress_bar", "context")


class _Required:
    """The default of a parameter the function requires (no default in its signature)."""

    _instance = None

    def __new__(cls):
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "REQUIRED"

    def __reduce__(self):
        return "REQUIRED"


#: Marks a parameter without a default (``Param(..., default=REQUIRED)``).
REQUIRED = _Required()


def _camel(name: str) -> str:
    return "".join(part[:1].upper() + part[1:] for part in name.split("_"))


@dataclass(frozen=True)
class Param:
    """One parameter of a capability, as every face shows it.

    Parameters
    ----------
    name : str
        The function's keyword (or positional) parameter.
    type : {"float", "int", "bool", "choice", "str", "vector", "any"}
    default
        The function's default (:data:`REQUIRED` when it has none). A test checks it against
        the signature.
    unit : str
        ``"mm"``, ``"mm²"``, ... (shown in help texts, tooltips and spin-box suffixes).
    minimum, maximum : float, optional
        Range of the GUI editors and of :meth:`validate` (the function checks its own).
    choices : tuple
        Allowed values of a ``choice``.
    optional, none_label : bool, str
        ``None`` is a valid value meaning ``none_label`` ("auto", "exact"...).
    label, help : str
        Short label of forms; one sentence or more of help (CLI help, tooltips, docstrings).
    step, decimals, suggest
        GUI spin-box step and decimals; ``suggest`` is offered when "auto" is switched off.
    size : int
        Length of a ``vector`` (0: any).
    positional : bool
        Passed positionally after the input(s) (``write(mesh, path)``).
    initial
        Starting value of the filter setter and the form when ``default`` is :data:`REQUIRED`.
    gui, cli, filter : bool or str
        Which faces show the parameter. ``cli`` may be the option string (``"--margin"``;
        a bool parameter whose default is True becomes a flag that switches it off, e.g.
        ``"--no-refine"``); ``filter`` may be the VTK name (``"FileName"``).
    cli_nargs : bool
        A vector given as separate numbers (``--up X Y Z``) instead of ``X,Y,Z``.
    metavar : str or tuple, optional
        The CLI metavar.
    needs : str
        The name of an optional parameter of the same form: this one matters only while that
        one has a value (the VO's sampling pattern only while samples are given, not for the
        exact VO); forms disable it otherwise. Empty: always used.
    """

    name: str
    type: str = "float"
    default: Any = None
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple = ()
    optional: bool = False
    none_label: str = ""
    label: str = ""
    help: str = ""
    step: float | None = None
    decimals: int = 2
    suggest: Any = None
    size: int = 0
    positional: bool = False
    initial: Any = None
    gui: bool = True
    cli: bool | str = True
    cli_nargs: bool = False
    metavar: str | tuple | None = None
    filter: bool | str = True
    needs: str = ""

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"parameter {self.name!r}: type {self.type!r} is not one of {TYPES}")
        if self.type == "choice" and not self.choices:
            raise ValueError(f"parameter {self.name!r}: a choice needs choices")
        if not self.label:
            object.__setattr__(self, "label", self.name.replace("_", " ").capitalize())

    def for_size(self, diagonal_mm: float, mean_edge_mm: float) -> Param:
        """The parameter with its range following a mesh's size (lengths in mm only).

        A length parameter (``unit="mm"``, float) gets its minimum lowered to a tenth of the
        mean edge length and its maximum raised to twice the bounding-box diagonal, enough
        decimals to show a tenth of an edge and a step of about one edge, so a 19 mm coin and a
        2 km survey both fit the form. Other parameters are returned unchanged.

        Parameters
        ----------
        diagonal_mm, mean_edge_mm : float
            Bounding-box diagonal and mean edge length of the mesh, mm.

        Returns
        -------
        Param
            A copy with the widened range (never narrower than the declared one).
        """
        import math

        if self.unit != "mm" or self.type != "float" or not (
                math.isfinite(diagonal_mm) and math.isfinite(mean_edge_mm)
                and diagonal_mm > 0 and mean_edge_mm > 0):
            return self
        fine = mean_edge_mm / 10.0
        lo = self.minimum if self.minimum is None or self.minimum <= 0 else \
            min(self.minimum, float(f"{fine:.1g}"))
        hi = None if self.maximum is None else max(self.maximum, float(f"{2 * diagonal_mm:.2g}"))
        decimals = max(self.decimals, min(9, 1 - math.floor(math.log10(fine))))
        step = self.step if self.step is None else float(f"{mean_edge_mm:.1g}")
        return replace(self, minimum=lo, maximum=hi, decimals=decimals, step=step)

    # --- derived names ------------------------------------------------------------------------
    @property
    def required(self) -> bool:
        """The function has no default for this parameter."""
        return self.default is REQUIRED

    @property
    def vtk_name(self) -> str:
        """The VTK setter suffix: ``SetBaseScale`` for ``base_scale``."""
        return self.filter if isinstance(self.filter, str) else _camel(self.name)

    @property
    def cli_flag(self) -> str:
        """The command-line option: ``--base-scale`` for ``base_scale``."""
        return self.cli if isinstance(self.cli, str) else "--" + self.name.replace("_", "-")

    @property
    def tooltip(self) -> str:
        """The help text (the GUI's name for it)."""
        return self.help

    @property
    def start(self):
        """The value a filter or a form starts with: the default, or ``initial``."""
        return self.initial if self.required else self.default

    def but(self, **changes) -> Param:
        """A copy with some fields changed (a preset's overrides)."""
        return replace(self, **changes)

    def validate(self, value):
        """Return ``value`` converted to the parameter's type, or raise ``ValueError``."""
        if value is None:
            if self.optional:
                return None
            raise ValueError(f"{self.label}: a value is required")
        if value is REQUIRED:
            raise ValueError(f"{self.label}: a value is required")
        if self.type == "bool":
            return bool(value)
        if self.type == "choice":
            if value not in self.choices:
                raise ValueError(f"{self.label}: {value!r} is not one of {list(self.choices)}")
            return value
        if self.type == "str":
            return str(value)
        if self.type == "any":
            return value
        if self.type == "vector":
            try:
                vec = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"{self.label}: {value!r} is not a vector of numbers") from None
            if self.size and len(vec) != self.size:
                raise ValueError(f"{self.label}: {self.size} numbers expected, got {len(vec)}")
            return vec
        num = int(value) if self.type == "int" else float(value)
        if self.minimum is not None and num < self.minimum:
            raise ValueError(f"{self.label}: {num} is below the minimum {self.minimum} {self.unit}")
        if self.maximum is not None and num > self.maximum:
            raise ValueError(f"{self.label}: {num} is above the maximum {self.maximum} {self.unit}")
        return num


@dataclass(frozen=True)
class Preset:
    """A GUI operation over a capability: fixed keywords, the parameters shown, their defaults.

    Empty ``label``, ``group``, ``description`` and ``outputs`` fall back to the capability's.

    Parameters
    ----------
    id : str
        The operation id (unique across capabilities).
    label, short : str
        Menu label; short name for layer lists.
    group : str
        Menu group.
    fixed : dict
        Keyword arguments fixed by the preset (``{"method": "vo_exact"}``).
    show : tuple of str, optional
        The parameters of the form (None: those with ``gui=True`` that are neither positional
        nor fixed).
    overrides : dict
        Parameter name -> field changes for this preset
        (``{"samples": {"default": 200, "help": "..."}}``).
    outputs : tuple of str, optional
        The arrays it produces (None: the capability's).
    display : str, optional
        The array shown when the result becomes a layer.
    colormap : str
        Colour map of the layer.
    invert : bool
        Show the layer inverted (carvings dark).
    description : str
        Help text of the operation.
    """

    id: str
    label: str = ""
    short: str = ""
    group: str = ""
    fixed: dict = field(default_factory=dict)
    show: tuple[str, ...] | None = None
    overrides: dict = field(default_factory=dict)
    outputs: tuple[str, ...] | None = None
    display: str | None = None
    colormap: str = "gray"
    invert: bool = False
    description: str = ""


@dataclass(frozen=True)
class Capability:
    """One public function and its faces.

    Parameters
    ----------
    name : str
        The public function's name (``stelaevis.<name>``, ``mesh.stelaevis.<name>``, the batch
        ``op``), and the registry key.
    function : str or callable
        ``"package.module:attr"`` (imported on first use) or the function itself.
    kind : str
        One of :data:`KINDS`: what the function returns.
    params : tuple of Param
        Every parameter of the function but the inputs and :attr:`plumbing`.
    outputs : tuple of str
        Point arrays the result carries (names of :mod:`stelaevis._core.names`).
    label, group, description : str
        For menus, forms, help and docstrings.
    inputs : int
        Datasets passed first (0 for :func:`stelaevis.read`; 1: the mesh).
    vtk_class : str, optional
        Name of the VTK filter class in :mod:`stelaevis.filters`.
    cli : str, optional
        The subcommand (``"ao"``; ``"measure volume"`` for a nested one). Without a hand-written
        module of that name the CLI generates one (read, call, write by kind).
    accessor, batch, lazy : bool
        A ``mesh.stelaevis`` method; a batch step; a lazy ``stelaevis.<name>``.
    gui : bool
        An operation in the GUI's Processing panel (one from the parameters when ``presets``
        is empty).
    presets : tuple of Preset
        The GUI operations over this capability.
    plumbing : tuple of str
        Keyword parameters that are not user parameters (progress callbacks).
    renamed : dict of str to str
        Old parameter name -> its new name, accepted for one release with a
        :class:`~stelaevis._core.deprecation.StelaevisDeprecationWarning` by every face: the
        function (``@renamed``, checked against this), a hidden CLI option, a VTK setter, a
        batch step's keyword and a GUI project's saved value.
    since : str
        The version of the renames (stated in the warnings).
    tiles : str, optional
        ``"package.module:attr"`` of the capability's tile specification (its halo, per-tile
        kernel and global pass, :mod:`stelaevis.tiles`): it can then run out of core on a mesh
        file of any size (``stelaevis.tiles.run_tiled``, the CLI's ``--tiles``). None: in-core
        only.
    """

    name: str
    function: str | Callable
    kind: str = "scalar"
    params: tuple[Param, ...] = ()
    outputs: tuple[str, ...] = ()
    label: str = ""
    group: str = ""
    description: str = ""
    inputs: int = 1
    vtk_class: str | None = None
    cli: str | None = None
    accessor: bool = True
    batch: bool = False
    lazy: bool = True
    gui: bool = False
    presets: tuple[Preset, ...] = ()
    plumbing: tuple[str, ...] = PLUMBING
    renamed: dict = field(default_factory=dict)
    since: str = ""
    tiles: str | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"capability {self.name!r}: kind {self.kind!r} is not one of {KINDS}")
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f"capability {self.name!r}: a parameter is declared twice")
        if self.accessor and self.inputs < 1:
            raise ValueError(f"capability {self.name!r}: an accessor method needs an input mesh")
        if not self.label:
            object.__setattr__(self, "label", self.name.replace("_", " ").capitalize())
        for old, new in self.renamed.items():
            if new not in names or old in names:
                raise ValueError(f"capability {self.name!r}: renamed {old!r} -> {new!r} needs "
                                 f"{new!r} declared and {old!r} not")
        if self.renamed and not self.since:
            raise ValueError(f"capability {self.name!r}: renamed parameters need since=")

    def param(self, name: str) -> Param:
        """The declared parameter ``name`` (``KeyError`` naming the known ones)."""
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"{self.name} has no parameter {name!r}; "
                       f"known: {', '.join(p.name for p in self.params)}")

    def defaults(self) -> dict:
        """Keyword defaults of the function (required and positional parameters left out)."""
        return {p.name: p.default for p in self.params if not p.required and not p.positional}

    @property
    def filter_params(self) -> tuple[Param, ...]:
        """Parameters with a VTK setter."""
        return tuple(p for p in self.params if p.filter)

    @property
    def cli_params(self) -> tuple[Param, ...]:
        """Parameters with a command-line option."""
        return tuple(p for p in self.params if p.cli)

    @property
    def module(self) -> str | None:
        """The module of a ``"module:attr"`` function (None for a callable)."""
        return self.function.partition(":")[0] if isinstance(self.function, str) else None

    def presets_or_default(self) -> tuple[Preset, ...]:
        """The GUI presets; one over the shown parameters when ``gui`` and none is declared."""
        if self.presets:
            return self.presets
        if self.gui:
            return (Preset(self.name),)
        return ()

    def check_arguments(self, kwargs: dict) -> None:
        """Raise ``ValueError`` naming unknown keywords (the batch and the CLI use it)."""
        known = {p.name for p in self.params} | set(self.plumbing) | set(self.renamed)
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"{self.name}: unknown parameter(s) {unknown}; "
                             f"known: {', '.join(p.name for p in self.params)}")


@dataclass(frozen=True)
class Operation:
    """A GUI operation: a preset resolved against its capability.

    What runs it, what the user sets, what comes out.

    Parameters
    ----------
    id, label, group : str
        As the preset's (or the capability's).
    capability : str
        The capability's name.
    filter : str, optional
        Its VTK filter class.
    function : str or callable
        Its function.
    kind : str
        One of :data:`KINDS`.
    fixed : dict
        Fixed keyword arguments.
    params : tuple of Param
        The parameters of the form (with the preset's overrides).
    outputs : tuple of str
        The arrays it produces.
    display : str, optional
        The array shown as a layer.
    colormap : str
        Colour map of the layer.
    invert : bool
        Show the layer inverted.
    description, short : str
        Help text; short name for layer lists.
    renamed : dict of str to str
        Old parameter names of the shown parameters (a saved project's values are mapped).
    since : str
        The version of the renames.
    """

    id: str
    label: str
    group: str
    capability: str
    filter: str | None
    function: str | Callable
    kind: str = "scalar"
    fixed: dict = field(default_factory=dict)
    params: tuple[Param, ...] = ()
    outputs: tuple[str, ...] = ()
    display: str | None = None
    colormap: str = "gray"
    invert: bool = False
    description: str = ""
    short: str = ""
    renamed: dict = field(default_factory=dict)
    since: str = ""

    @property
    def short_label(self) -> str:
        """A short name for layer lists ("VO", "SVF", ...)."""
        return self.short or self.label

    def defaults(self) -> dict:
        """The papers' defaults of the user parameters."""
        return {p.name: p.start for p in self.params}

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"operation {self.id!r} has no parameter {name!r}")

    def for_size(self, diagonal_mm: float, mean_edge_mm: float) -> Operation:
        """The operation with its length parameters' ranges following a mesh's size.

        See :meth:`Param.for_size`.
        """
        return replace(self, params=tuple(p.for_size(diagonal_mm, mean_edge_mm)
                                          for p in self.params))

    def arguments(self, values: dict | None = None) -> dict:
        """All keyword arguments of the function: fixed ones plus validated user values.

        A value under a parameter's old name (a project saved by an older version) is taken
        for the new name, with a deprecation warning.
        """
        values = dict(values or {})
        for old, new in self.renamed.items():
            if old in values:
                from stelaevis._core.deprecation import warn_deprecated

                warn_deprecated(f"{self.label}: the parameter {old!r} is called {new!r} since "
                                f"stelaevis {self.since}", stacklevel=2)
                value = values.pop(old)
                values.setdefault(new, value)
        unknown = set(values) - {p.name for p in self.params}
        if unknown:
            raise ValueError(f"{self.label}: unknown parameter(s) {sorted(unknown)}")
        out = dict(self.fixed)
        for p in self.params:
            out[p.name] = p.validate(values.get(p.name, p.start))
        return out

    @property
    def display_array(self) -> str | None:
        """The array shown when the result becomes a layer."""
        return self.display or (self.outputs[0] if self.outputs else None)


# --- the registry ---------------------------------------------------------------------------
