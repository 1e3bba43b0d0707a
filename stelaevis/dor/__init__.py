"""The D.o.R.

Methods (Gilboa et al. 2013): curvature tensors and prominent-direction colouring, relief-edge line
drawings, enhancement.
"""

from __future__ import annotations

from stelaevis._core.deprecation import moved
from stelaevis.dor.curvatures import (  # noqa: F401 - the package's public names
    curvature,
    curvature_coloring,
)
from stelaevis.dor.edges import (  # noqa: F401 - the package's public names
    lines_to_svg,
    relief_edges,
    write_lines,
)
from stelaevis.dor.enhancement import enhance  # noqa: F401 - the package's public names

__all__ = [
    "curvature",
    "curvature_coloring",
    "enhance",
    "lines_to_svg",
    "relief_edges",
    "write_lines",
]

#: internal steps that were public names before 0.2: they warn for one release
__getattr__ = moved(__name__, {
    "Field": "stelaevis.dor.curvatures",
    "area_normals": "stelaevis.dor.curvatures",
    "auto_lambda": "stelaevis.dor.curvatures",
    "base_tensor": "stelaevis.dor.curvatures",
    "colour_values": "stelaevis.dor.curvatures",
    "curvature_field": "stelaevis.dor.curvatures",
    "curvedness": "stelaevis.dor.curvatures",
    "default_radius": "stelaevis.dor.curvatures",
    "filter_segments": "stelaevis.dor.edges",
    "mean_edge_length": "stelaevis.dor.curvatures",
    "principal": "stelaevis.dor.curvatures",
    "prominent": "stelaevis.dor.curvatures",
    "ring_apply": "stelaevis.dor.curvatures",
    "ring_matrix": "stelaevis.dor.curvatures",
    "ring_passes": "stelaevis.dor.curvatures",
    "shape_index": "stelaevis.dor.curvatures",
    "smoothed_normals": "stelaevis.dor.curvatures",
    "typical_spacing": "stelaevis.dor.edges",
    "view_basis": "stelaevis.dor.edges",
    "zero_crossings": "stelaevis.dor.edges",
}, since="0.2")
