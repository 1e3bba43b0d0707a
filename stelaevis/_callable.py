"""Let a module stand for the public function of the same name.

``stelaevis.curvature`` is both a module and the function it defines. Importing the submodule
makes Python bind the package attribute to the module, which would hide the function; calling
the module therefore calls the function, so ``stelaevis.curvature(mesh)`` works whatever was
imported first.
"""

from __future__ import annotations

import sys
import types


def make_module_callable(module_name: str, function_name: str | None = None) -> None:
    """Make ``sys.modules[module_name](...)`` call its function ``function_name``."""
    module = sys.modules[module_name]
    fname = function_name or module_name.rsplit(".", 1)[-1]

    class _CallableModule(types.ModuleType):
        def __call__(self, *args, **kwargs):
            return getattr(self, fname)(*args, **kwargs)

    _CallableModule.__doc__ = module.__doc__
    module.__class__ = _CallableModule
