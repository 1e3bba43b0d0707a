"""Relighting: raking-light stacks, virtual RTI (PTM / HSH), the best light, exaggerated shading.

* :func:`render` — orthographic raking-light stack (or one image) of a side at a stated pixel
  size, Lambert shading with ray-traced cast shadows (:mod:`stelaevis.relight.render` gives the
  light convention: azimuth clockwise from image up, elevation above the image plane);
* :func:`fit_ptm`, :func:`fit_hsh` — per-pixel PTM / HSH reflectance models, relit at any light;
* :func:`write_ptm`, :func:`write_rti`, :func:`write_lp`, :func:`write_stack`,
  :func:`write_images`, :func:`relight_to_folder` — the files RTI viewers and builders read;
* :func:`best_light` — a search over light directions for the one that shows the carvings best;
* :func:`exaggerated_shading`, :func:`radiance_scaling` (rasters) and their ``*_layer`` versions
  (per-vertex arrays on the mesh).
"""

from __future__ import annotations

from stelaevis.relight.best import (  # noqa: F401 - the package's public names
    BestLight,
    best_light,
    light_score,
    search_pixel,
)
from stelaevis.relight.files import (  # noqa: F401 - the package's public names
    RelightFiles,
    quantize_hsh,
    quantize_ptm,
    relight_to_folder,
    stack_sidecar,
    write_images,
    write_lp,
    write_ptm,
    write_rti,
    write_stack,
)
from stelaevis.relight.models import (  # noqa: F401 - the package's public names
    ReflectanceModel,
    fit_hsh,
    fit_ptm,
    hsh_basis,
    psnr,
    ptm_basis,
)
from stelaevis.relight.render import (  # noqa: F401 - the package's public names
    Stack,
    Surface,
    light_angles,
    light_grid,
    light_vector,
    render,
    screen_angles,
    surface,
)
from stelaevis.relight.shading import (  # noqa: F401 - the package's public names
    exaggerated_shading,
    exaggerated_shading_layer,
    normal_curvature,
    radiance_scaling,
    radiance_scaling_layer,
    scaling_factor,
)

__all__ = [
    "BestLight",
    "ReflectanceModel",
    "RelightFiles",
    "Stack",
    "Surface",
    "best_light",
    "exaggerated_shading",
    "exaggerated_shading_layer",
    "fit_hsh",
    "fit_ptm",
    "hsh_basis",
    "light_angles",
    "light_grid",
    "light_score",
    "light_vector",
    "normal_curvature",
    "psnr",
    "ptm_basis",
    "quantize_hsh",
    "quantize_ptm",
    "radiance_scaling",
    "radiance_scaling_layer",
    "relight_to_folder",
    "render",
    "scaling_factor",
    "screen_angles",
    "search_pixel",
    "stack_sidecar",
    "surface",
    "write_images",
    "write_lp",
    "write_ptm",
    "write_rti",
    "write_stack",
]
