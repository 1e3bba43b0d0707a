"""Relief extraction (height over a base, two-Gaussian threshold) and sherd axes.

:mod:`.extraction` runs the steps of :func:`extract_relief` in order; the steps live in
:mod:`.smoothing` (Gaussian smoothing on a voxel grid, crease buckets), :mod:`.base` (base
normals and their scales), :mod:`.heights` (height integration, reference levels),
:mod:`.threshold` (the two-Gaussian split), :mod:`.regions` and :mod:`.table` (regions and their
figures). :mod:`.axis`: rotation axes of sherds.
"""

from __future__ import annotations

from stelaevis._core.deprecation import moved
from stelaevis.relief.axis import (  # noqa: F401 - the package's public names
    AxisResult,
    axis_result,
    fit_axis,
    position_sherd,
    sherd_axis,
    write_profile,
)
from stelaevis.relief.extraction import extract_relief  # noqa: F401 - the package's public names
from stelaevis.relief.table import (  # noqa: F401 - the package's public names
    relief_info,
    relief_table,
    write_relief_table,
)

__all__ = [
    "AxisResult",
    "axis_result",
    "extract_relief",
    "fit_axis",
    "position_sherd",
    "relief_info",
    "relief_table",
    "sherd_axis",
    "write_profile",
    "write_relief_table",
]

#: internal steps that were public names before 0.2: they warn for one release
__getattr__ = moved(__name__, {
    "base_normals": "stelaevis.relief.base",
    "crease_buckets": "stelaevis.relief.smoothing",
    "gmm_threshold": "stelaevis.relief.threshold",
    "integrate_heights": "stelaevis.relief.heights",
    "line_geometry_axis": "stelaevis.relief.axis",
    "smooth_normals": "stelaevis.relief.smoothing",
    "smooth_parts": "stelaevis.relief.axis",
}, since="0.2")
