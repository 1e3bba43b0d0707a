"""The ``mesh.stelaevis`` accessor, registered through the ``pyvista.accessors`` entry point.

Each method calls the PyVista-facing function of the same name with this mesh first; see that
function's docstring for the parameters. The methods are the capabilities of
:mod:`stelaevis.registry` declared ``accessor``. Nothing is monkey-patched onto ``pv.PolyData``.
"""

from __future__ import annotations

import pyvista as pv

from stelaevis import registry


def _methods() -> list[str]:
    """Method names: every capability of :mod:`stelaevis.registry` declared ``accessor``."""
    return [cap.name for cap in registry.capabilities("accessor")]


@pv.register_dataset_accessor("stelaevis", pv.PolyData)
class StelaevisAccessor:
    """Namespace of stelaevis methods on a PyVista PolyData: ``mesh.stelaevis.<method>(...)``."""

    def __init__(self, mesh: pv.PolyData):
        self._mesh = mesh

    def __dir__(self):
        return sorted(set(_methods()) | set(super().__dir__()))

    def __getattr__(self, name: str):
        cap = None if name.startswith("_") else registry.find(name)
        if cap is None or not cap.accessor:
            raise AttributeError(f"mesh.stelaevis has no method {name!r}; "
                                 f"available: {', '.join(sorted(_methods()))}")
        func = registry.resolve(cap)
        mesh = self._mesh

        def method(*args, **kwargs):
            return func(mesh, *args, **kwargs)

        method.__name__ = name
        method.__doc__ = func.__doc__
        return method
