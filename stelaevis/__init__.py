"""stelaevis — reveal carvings on whole 3D scans of carved stones.

``import stelaevis`` is fast and never imports Qt: the public functions below load their modules
on first use. Every length is in millimetres.

Scripting::

    import stelaevis
    mesh = stelaevis.read("stela.ply", units="auto")
    out = stelaevis.ambient_occlusion(mesh, method="vo", radius=10.0, samples=16)
    stelaevis.write(out, "stela_vo.ply")
    # or, through the PyVista accessor: mesh.stelaevis.ambient_occlusion(method="vo")
"""

from __future__ import annotations

import importlib

from stelaevis._version import __version__
from stelaevis.errors import (
    Cancelled,
    IllPosedError,
    InvalidMeshError,
    InvalidParameterError,
    MeshFileError,
    StelaevisError,
)

# public name -> module that defines it (loaded lazily)
_LAZY = {
    # I/O and validation
    "read": "stelaevis.io",
    "write": "stelaevis.io",
    "validate": "stelaevis.io",
    "clean": "stelaevis.io",
    # sample data
    "samples": "stelaevis.samples",
    # occlusion family
    "ambient_occlusion": "stelaevis.occlusion",
    "grey_map": "stelaevis.occlusion",
    "evaluate": "stelaevis.evaluate",
    # D.o.R.
    "curvature": "stelaevis.curvature",
    "curvature_coloring": "stelaevis.curvature",
    "relief_edges": "stelaevis.edges",
    "enhance": "stelaevis.enhance",
    "extract_relief": "stelaevis.relief",
    "sherd_axis": "stelaevis.axis",
    # measurement and documents
    "measure": "stelaevis.measure",
    "cross_section": "stelaevis.section",
    "project": "stelaevis.projection",
}

__all__ = [
    "__version__",
    "Cancelled",
    "IllPosedError",
    "InvalidMeshError",
    "InvalidParameterError",
    "MeshFileError",
    "StelaevisError",
    *sorted(_LAZY),
]


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'stelaevis' has no attribute {name!r}")
    module = importlib.import_module(mod)
    # a function named like its module (curvature, enhance) wins over the module itself
    value = getattr(module, name, module)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
