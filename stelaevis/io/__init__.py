"""Reading, checking, cleaning and writing meshes, in millimetres.

Formats: PLY, OBJ, STL, OFF, VTK/VTP/VTU, glTF/GLB.
"""

from __future__ import annotations

from stelaevis.io.check import (  # noqa: F401 - the package's public names
    orient_faces,
)
from stelaevis.io.files import (  # noqa: F401 - the package's public names
    READ_FORMATS,
    UNITS,
    WRITE_FORMATS,
    ValidationReport,
    clean,
    guess_units,
    parse_units,
    read,
    rescale,
    validate,
    write,
)

__all__ = [
    "READ_FORMATS",
    "UNITS",
    "ValidationReport",
    "WRITE_FORMATS",
    "clean",
    "guess_units",
    "orient_faces",
    "parse_units",
    "read",
    "rescale",
    "validate",
    "write",
]
