"""The processing operations of the Processing panel: a view of :mod:`stelaevis.registry` (no Qt).

Each :class:`~stelaevis.registry.Operation` is a GUI preset of a capability (``vo``, ``vo_sampled``,
``ao_sphere``... are presets of ``ambient_occlusion``), with the parameters the form shows (unit,
the papers' default, range, tooltip), what it returns and its output arrays. It names the
capability's VTK filter class (``op.filter``, a class of :mod:`stelaevis.filters`) and its
function (``op.function``); :func:`resolve` turns either into the object. The list is read from
the registry each time, so a capability registered at run time appears in the panel.

Examples
--------
>>> from stelaevis.gui import operations
>>> op = operations.get("vo")
>>> op.defaults()["radius"]
10.0
>>> [p.name for p in op.params]
['radius', 'samples', 'seed']
>>> op.defaults()["samples"] is None       # the exact VO; a number gives the sampled one
True
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from stelaevis import registry
from stelaevis.registry import KINDS, Operation, Param

__all__ = ["KINDS", "Operation", "Param", "get", "groups", "resolve"]  # and OPERATIONS


def get(op_id: str) -> Operation:
    """The operation called ``op_id`` (``KeyError`` naming the known ids otherwise)."""
    return registry.operation(op_id)


def groups() -> dict[str, list[Operation]]:
    """Operations by group, in declaration order."""
    return registry.groups()


def resolve(target: str | Callable):
    """The object an operation names.

    A function (``"module:attr"`` or the callable itself) or a VTK filter class name of
    :mod:`stelaevis.filters` (ImportError/AttributeError).
    """
    if callable(target):
        return target
    if ":" in target:
        return registry.resolve(target)
    return getattr(importlib.import_module("stelaevis.filters"), target)


def __getattr__(name: str):
    if name == "OPERATIONS":
        return registry.operations()
    raise AttributeError(f"module 'stelaevis.gui.operations' has no attribute {name!r}")
