"""The ambient-occlusion family (Part II).

Sphere and hemisphere AO, sky-view factor, openness, volumetric obscurance (sampled and exact),
global illumination.
"""

from __future__ import annotations

from stelaevis._core.deprecation import moved
from stelaevis.occlusion.ambient import (  # noqa: F401 - the package's public names
    ambient_occlusion,
    best_fit_frames,
    clear_cache,
    global_illumination,
    grey_map,
    openness,
    sky_view_factor,
    sphere_ao,
    volumetric_obscurance,
)
from stelaevis.occlusion.exact import (  # noqa: F401 - the package's public names
    exact_volumetric_obscurance,
)

__all__ = [
    "ambient_occlusion",
    "best_fit_frames",
    "clear_cache",
    "exact_volumetric_obscurance",
    "global_illumination",
    "grey_map",
    "openness",
    "sky_view_factor",
    "sphere_ao",
    "volumetric_obscurance",
]

#: internal steps that were public names before 0.2: they warn for one release
__getattr__ = moved(__name__, {
    "ball_kernel": "stelaevis.occlusion.exact",
    "brick_occupancy": "stelaevis.occlusion.exact",
    "light_directions": "stelaevis.occlusion.ambient",
    "shared_tracer": "stelaevis.occlusion.ambient",
    "vo_chords": "stelaevis.occlusion.ambient",
}, since="0.2")
