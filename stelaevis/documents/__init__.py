"""Documents: the files and pictures made from the science's results.

The science packages (``occlusion``, ``dor``, ``relief``, ``measure``) compute data objects and
point arrays; this package turns them into documents and display values, and nothing else:

============================ ==============================================================
module                        writes
============================ ==============================================================
:mod:`.colour`                grey levels and colours of values (``grey_map``, curvature RGB,
                              raster greys, hillshade)
:mod:`.sections`              a cross section: CSV, true-scale SVG, DXF, matplotlib figures
:mod:`.sherd_profile`         a sherd's profile: true-scale SVG, CSV
:mod:`.line_drawing`          line drawings: VTP/OBJ polylines, true-scale orthographic SVG
:mod:`.rasters`               orthographic rasters: TIFF (DEM, mask, layers), PNG, JSON sidecar
:mod:`.tables`                tables of figures (relief regions): CSV, JSON
============================ ==============================================================

Dependencies point one way: the science modules call these writers (``Section.save``,
``Raster.save``, ``lines_to_svg``...); this package imports only ``stelaevis._core`` and reads
the objects it is given through their attributes, so it never imports the science (checked by
``tests/core/test_architecture.py``). The format libraries (matplotlib, Pillow, tifffile, ezdxf)
are imported inside the functions that use them, so ``import stelaevis`` stays light.
"""

from __future__ import annotations

from stelaevis.documents.colour import (  # noqa: F401 - the package's public names
    colour_values,
    grey_image,
    grey_map,
    hillshade,
)
from stelaevis.documents.line_drawing import (  # noqa: F401 - the package's public names
    drawing_svg,
    write_lines,
)
from stelaevis.documents.rasters import (  # noqa: F401 - the package's public names
    figure_image,
    save_raster,
)
from stelaevis.documents.sections import (  # noqa: F401 - the package's public names
    plot_profile,
    save_profile,
    section_csv,
    section_dxf,
    section_svg,
)
from stelaevis.documents.sherd_profile import (  # noqa: F401 - the package's public names
    write_sherd_profile,
)
from stelaevis.documents.tables import (  # noqa: F401 - the package's public names
    write_table,
)

__all__ = [
    "colour_values",
    "drawing_svg",
    "figure_image",
    "grey_image",
    "grey_map",
    "hillshade",
    "plot_profile",
    "save_profile",
    "save_raster",
    "section_csv",
    "section_dxf",
    "section_svg",
    "write_lines",
    "write_sherd_profile",
    "write_table",
]
