"""Small pieces shared by the document writers: scale-bar lengths, XML text, text files."""

from __future__ import annotations

import math


def nice_length(x: float) -> float:
    """The longest 1, 2 or 5 × 10^k not above ``x`` (a scale bar's length, mm); 0 if x ≤ 0.

    One copy for the section SVG, the line drawing SVG and the raster PNG, which each had
    their own.
    """
    if not x > 0:
        return 0.0
    k = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10 ** k <= x:
            return float(m * 10 ** k)
    return float(10 ** k)


def xml_escape(s: str) -> str:
    """``&``, ``<`` and ``>`` escaped for XML text content."""
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 (the ``write`` step of an atomic write)."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
