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


def length_label(length_mm: float) -> str:
    """A scale bar's label in the unit that reads best: µm below 1 mm, m from 1 m, else mm.

    Parameters
    ----------
    length_mm : float
        The bar's length in mm (a :func:`nice_length`).

    Returns
    -------
    str
        ``"500 µm"``, ``"5 mm"``, ``"2 m"``...
    """
    x = float(length_mm)
    if 0 < x < 1.0:
        return f"{x * 1000:.4g} µm"
    if x >= 1000.0:
        return f"{x / 1000:.4g} m"
    return f"{x:.4g} mm"


def xml_escape(s: str) -> str:
    """``&``, ``<`` and ``>`` escaped for XML text content."""
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` as UTF-8 (the ``write`` step of an atomic write)."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
