"""Measurement on the 3D model.

Distances, volumes, carving depth, cross sections, orthographic projections, tracings.
"""

from __future__ import annotations

from stelaevis.measure.measurements import (  # noqa: F401 - the package's public names
    Measurement,
    Reference,
    carving_depth,
    carving_volume,
    clear_cache,
    depth_map,
    euclidean_distance,
    fit_reference,
    geodesic_distance,
    geodesic_field,
    region_area,
    save_measurements,
    volume,
)
from stelaevis.measure.projection import (  # noqa: F401 - the package's public names
    SIDES,
    Raster,
    principal_frame,
    project,
    view_axes,
)
from stelaevis.measure.section import (  # noqa: F401 - the package's public names
    ReliefProfile,
    Section,
    cross_section,
    plot_profile,
    relief_profile,
    save_profile,
    section_from_line,
)
from stelaevis.measure.tracing import (  # noqa: F401 - the package's public names
    TracedRegion,
    Tracing,
    trace,
)

__all__ = [
    "Measurement",
    "Raster",
    "Reference",
    "ReliefProfile",
    "SIDES",
    "Section",
    "TracedRegion",
    "Tracing",
    "carving_depth",
    "carving_volume",
    "clear_cache",
    "cross_section",
    "depth_map",
    "euclidean_distance",
    "fit_reference",
    "geodesic_distance",
    "geodesic_field",
    "plot_profile",
    "principal_frame",
    "project",
    "region_area",
    "relief_profile",
    "save_measurements",
    "save_profile",
    "section_from_line",
    "trace",
    "view_axes",
    "volume",
]
