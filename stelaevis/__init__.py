"""stelaevis — reveal carvings on whole 3D scans of carved stones.

``import stelaevis`` is fast and never imports Qt: the public functions (every capability of
:mod:`stelaevis.registry` declared ``lazy``) load their modules on first use. Every length is
in millimetres.

Scripting::

    import stelaevis
    mesh = stelaevis.read("stela.ply", units="auto")
    out = stelaevis.ambient_occlusion(mesh, method="vo", radius=10.0)   # exact VO
    stelaevis.write(out, "stela_vo.ply")
    # or, through the PyVista accessor: mesh.stelaevis.ambient_occlusion(method="vo")
"""

from __future__ import annotations

import importlib
import sys
import warnings

from stelaevis._core.deprecation import StelaevisDeprecationWarning

# re-exported names (``__all__`` is built on demand: it lists the registry's public functions)
from stelaevis._core.errors import (  # noqa: F401
    Cancelled,
    IllPosedError,
    InvalidMeshError,
    InvalidParameterError,
    MeshFileError,
    StelaevisError,
)
from stelaevis._version import __version__  # noqa: F401

# old spellings warn for one release: show those warnings by default (Python hides a
# DeprecationWarning outside __main__), unless the user set warning options (-W, PYTHONWARNINGS)
if not sys.warnoptions:
    warnings.filterwarnings("default", category=StelaevisDeprecationWarning)

# modules offered as top-level names (the public functions come from the registry)
_MODULES = {
    "samples": "stelaevis.samples",
    "evaluate": "stelaevis.evaluate",
    "measure": "stelaevis.measure",
    # relighting (a package: stelaevis.relight.render, .fit_ptm, .relight_to_folder, ...)
    "relight": "stelaevis.relight",
}

_EAGER = [
    "__version__",
    "Cancelled",
    "IllPosedError",
    "InvalidMeshError",
    "InvalidParameterError",
    "MeshFileError",
    "StelaevisDeprecationWarning",
    "StelaevisError",
]


def _lazy_names() -> list[str]:
    """``stelaevis.<name>`` of every capability declared ``lazy`` (see stelaevis.registry)."""
    registry = importlib.import_module("stelaevis.registry")
    return [cap.name for cap in registry.capabilities("lazy")]


def __getattr__(name: str):
    if name == "__all__":
        return [*_EAGER, *sorted({*_lazy_names(), *_MODULES})]
    if name.startswith("__"):
        raise AttributeError(f"module 'stelaevis' has no attribute {name!r}")
    mod = _MODULES.get(name)
    if mod is not None:
        value = globals()[name] = importlib.import_module(mod)
        return value
    registry = importlib.import_module("stelaevis.registry")
    cap = registry.find(name)
    if cap is None or not cap.lazy:
        raise AttributeError(f"module 'stelaevis' has no attribute {name!r}")
    return registry.resolve(cap)     # not cached: the registry stays the one truth


def __dir__():
    return sorted(set(globals()) | set(_lazy_names()) | set(_MODULES))
