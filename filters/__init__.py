"""VTK pipeline filters wrapping stelaevis (``VTKPythonAlgorithmBase`` subclasses).

Each filter holds no maths: ``RequestData`` wraps its input with ``pyvista.wrap``, calls the
PyVista-facing function and shallow-copies the result into the output (one data object per output
port: ``ProjectionFilter``'s rasters are images on port 1). There is one class per capability
of :mod:`stelaevis.registry` with a ``vtk_class``, generated from its declaration (see
:mod:`stelaevis.filters._generated`) or written by hand in a module of this package.

Errors: ``filter.Update()`` (hence ``(reader >> filter).update()``) and :func:`run` raise the
first failure anywhere upstream, in a stelaevis filter (its own error, e.g.
:class:`~stelaevis.InvalidParameterError`, with its traceback) or in a plain VTK algorithm
(:class:`StelaevisFilterError` naming it); ``run(algorithm)`` also works when the last algorithm
is a plain VTK one, whose C++ ``Update()`` cannot raise. See :mod:`stelaevis.filters._pipeline`.
"""

from __future__ import annotations

import importlib

_BASE = ("run", "StelaevisFilterError")


def __getattr__(name: str):
    if name in _BASE:
        value = getattr(importlib.import_module("stelaevis.filters._base"), name)
        globals()[name] = value
        return value
    generated = importlib.import_module("stelaevis.filters._generated")
    if name == "__all__":
        return sorted([*_BASE, *generated.names()])
    if name.startswith("__"):
        raise AttributeError(f"module 'stelaevis.filters' has no attribute {name!r}")
    return generated.filter_class(name)     # not cached: the registry stays the one truth


def __dir__():
    generated = importlib.import_module("stelaevis.filters._generated")
    return sorted(set(globals()) | {*_BASE, *generated.names()})
