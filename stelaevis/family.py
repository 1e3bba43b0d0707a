"""A family of carved and raised stones with per-vertex ground truth (issue 14).

Every member is generated in code, deterministic for a seed, in mm, and comes in three variants:
``"open"`` (the carved face only, as a scan of one face), ``"holes"`` (the same with
photogrammetry holes, some across the carvings) and ``"closed"`` (a watertight solid: the same
face, vertex for vertex, plus sides and a back, or the whole rounded prism of a deer stone).

A member is a base surface (flat, cylinder, wavy, a strongly curved rock dome, a rounded prism, a
coin's disc) with stone roughness (part of the base), a relief design (engravings in U, V and
flat-bottomed profiles, rings, pecked dots and bands, flat-bottomed areas; raised letters, a seal,
a coin's portrait and lettering) displaced along the analytic base normal, and iid scan noise
along the normal. Ground truth per vertex: ``true_height`` (mm along the base normal over the
rough uncarved surface; carvings < 0, raised relief > 0) and ``true_relief_mask`` (uint8,
``|true_height| > threshold``, the threshold in field data ``mask_threshold``). Closed variants
also carry ``front_index`` (int64, the vertex's index in the open variant, -1 off the carved
face), so a closed extraction compares with the open one vertex by vertex.

>>> from stelaevis import family
>>> family.names()[:3]
['stela_flat', 'stela_cylinder_r300', 'stela_cylinder_r2000']
>>> mesh = family.build("stela_wavy", "closed")                 # doctest: +SKIP
>>> big = family.build("stela_wavy", "open", scale=4.0)          # a 1.2 x 1.6 m stela

The default members are small enough for tests (at most about 100 k vertices each, closed
variant included); ``scale`` enlarges the face (the design is tiled, so its density stays) and
``spacing`` sets the vertex spacing, for bench-time members.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace

import numpy as np
import pyvista as pv
from scipy.ndimage import gaussian_filter
from scipy.special import erf

from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis.synthetic import _patch, _zipper, punch_holes

__all__ = ["FRONT_INDEX", "VARIANTS", "Member", "build", "member", "names"]

#: point array: int64 index of a closed variant's vertex in the open variant (-1: not the face)
FRONT_INDEX = "front_index"
#: the variants of every member
VARIANTS = ("open", "holes", "closed")


# --------------------------------------------------------------------------------------------
# the members
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Member:
    """The recipe of one family member (lengths in mm).

    ``base``: "flat", "cylinder" (``radius`` about the vertical v axis), "wavy", "rock" (a
    strongly curved dome with bumps), "prism" (deer stone: rounded rectangular section
    ``section`` = (width, depth, corner radius)) or "coin" (disc of ``size[0] / 2``). ``design``:
    "engraved", "faint", "wide", "pecked", "letters", "seal", "coin". ``depths`` / ``widths``:
    the ranges drawn for the design's elements. ``threshold``: the truth mask's level.
    """

    name: str
    base: str
    size: tuple[float, float]
    spacing: float
    roughness: float
    noise: float
    design: str
    depths: tuple[float, float] = (0.5, 3.0)
    widths: tuple[float, float] = (2.0, 12.0)
    threshold: float = 0.25
    radius: float = 0.0
    section: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rough_wavelengths: tuple[float, ...] = (50.0, 28.0, 16.0, 9.0, 5.0)
    thickness: float = 60.0
    notes: str = ""
    extra: dict = field(default_factory=dict)


_MEMBERS = [
    Member("stela_flat", "flat", (200.0, 300.0), 1.0, 0.05, 0.02, "engraved",
           notes="polished flat stela, U/V/flat lines, rings, pecked dots"),
    Member("stela_cylinder_r300", "cylinder", (200.0, 300.0), 1.0, 0.15, 0.05, "engraved",
           radius=300.0, notes="cylindrical column face R = 300 mm"),
    Member("stela_cylinder_r2000", "cylinder", (240.0, 300.0), 1.2, 0.15, 0.05, "engraved",
           radius=2000.0, notes="gently curved face R = 2000 mm"),
    Member("stela_wavy", "wavy", (300.0, 400.0), 1.5, 0.25, 0.12, "engraved",
           depths=(1.0, 4.0), widths=(5.0, 10.0), extra={"band": (35.0, 2.0)},
           notes="the issue's realistic stela: wavy base, 0.25 mm roughness, 0.12 mm noise, "
                 "pecked band 35 mm tall, 2 mm deep"),
    Member("stela_faint", "flat", (60.0, 60.0), 0.3, 0.02, 0.01, "faint",
           depths=(0.3, 1.0), widths=(1.0, 3.0), threshold=0.1, thickness=20.0,
           notes="faint lines 0.3-1 mm deep, 1-3 mm wide, 0.3 mm spacing"),
    Member("stela_wide", "flat", (400.0, 500.0), 2.0, 0.4, 0.1, "wide",
           depths=(1.0, 5.0), widths=(20.0, 40.0), thickness=100.0,
           notes="weathered: flat-bottomed areas 20-40 mm wide, 1-5 mm deep, 2 mm spacing"),
    Member("deer_stone", "prism", (0.0, 300.0), 1.5, 0.2, 0.05, "engraved",
           depths=(1.0, 3.0), widths=(4.0, 10.0), section=(200.0, 120.0, 30.0),
           notes="rounded prism 200 x 120 x 300 mm (corner radius 30, flat sharp-edged caps), "
                 "carved on all four faces"),
    Member("rock_panel", "rock", (300.0, 300.0), 1.5, 0.6, 0.1, "pecked",
           depths=(1.0, 3.0), widths=(3.0, 15.0), rough_wavelengths=(40.0, 20.0, 10.0, 5.0, 3.0),
           thickness=80.0, notes="rough (0.6 mm), strongly curved natural panel (dome R = 250 "
                                 "mm with 8 mm bumps), pecked figures"),
    Member("letters", "cylinder", (200.0, 120.0), 0.6, 0.05, 0.02, "letters",
           depths=(1.0, 2.0), radius=600.0, thickness=40.0,
           notes="raised block letters 1-2 mm high on a R = 600 mm face"),
    Member("seal", "flat", (50.0, 50.0), 0.25, 0.01, 0.01, "seal", depths=(0.8, 0.8),
           threshold=0.15, thickness=10.0,
           notes="stamp seal: raised border, letters and a cross 0.8 mm high"),
    Member("coin", "coin", (20.0, 20.0), 0.07, 0.0, 0.004, "coin", depths=(0.15, 0.45),
           threshold=0.05, thickness=1.5,
           notes="20 mm coin: rim 0.3 mm, portrait up to 0.45 mm, lettering 0.15 mm"),
]


def names() -> list[str]:
    """The names of the family's members, in a fixed order.

    Returns
    -------
    list of str
        Member names (pass one to :func:`build`).
    """
    return [m.name for m in _MEMBERS]


def member(name: str) -> Member:
    """The recipe of a member.

    Parameters
    ----------
    name : str
        One of :func:`names`.

    Returns
    -------
    Member
        Its recipe (frozen dataclass).

    Raises
    ------
    InvalidParameterError
        An unknown name.
    """
    for m in _MEMBERS:
        if m.name == name:
            return m
    raise InvalidParameterError(f"unknown family member {name!r}: choose one of "
                                f"{', '.join(names())}")


# --------------------------------------------------------------------------------------------
# relief design: elements on the (u, v) chart of the face, mm
# --------------------------------------------------------------------------------------------

def _profile(u, kind, wall):
    """Depth fraction at normalised distance u = d / half-width (0 at the centre line)."""
    if kind == "V":
        return np.clip(1.0 - u, 0.0, 1.0)
    if kind == "U":
        return np.where(u < 1.0, 1.0 - np.minimum(u, 1.0) ** 4, 0.0)
    return np.clip((1.0 - u) / wall, 0.0, 1.0)          # flat bottom, linear walls


def _segment_distance(P, poly):
    D = np.full(len(P), np.inf)
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        ab = b - a
        t = np.clip(((P - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
        D = np.minimum(D, np.hypot(*(P - a - t[:, None] * ab).T))
    return D


def _element_value(P, e):
    """Value >= 0 of one element at points P (k, 2): depth (carved) or height (raised), mm."""
    t = e["type"]
    lo, hi = np.asarray(e["bbox"][:2]), np.asarray(e["bbox"][2:])
    sel = np.flatnonzero((P[:, 0] >= lo[0]) & (P[:, 0] <= hi[0])
                         & (P[:, 1] >= lo[1]) & (P[:, 1] <= hi[1]))
    out = np.zeros(len(P))
    if not len(sel):
        return out
    Q = P[sel]
    if t in ("line", "ring", "area"):
        hw = e.get("width", 0.0) / 2.0
        if t == "line":
            d = _segment_distance(Q, np.asarray(e["poly"]))
        elif t == "ring":
            d = np.abs(np.hypot(*(Q - e["center"]).T) - e["radius"])
        else:   # flat-bottomed superellipse area: distance inwards from its outline, approx.
            a, b = e["axes"]
            q = (np.abs(Q[:, 0] - e["center"][0]) / a) ** 4 + (np.abs(Q[:, 1] - e["center"][1])
                                                               / b) ** 4
            d = np.clip(1.0 - q ** 0.25, 0.0, None) * min(a, b)  # inward distance
            wall = e["wall"]
            out[sel] = e["depth"] * np.clip(d / wall, 0.0, 1.0)
            return out
        wall = min(1.0, max(e.get("wall", 0.0), 1e-6) / hw)
        out[sel] = e["depth"] * _profile(d / hw, e["profile"], wall)
    elif t == "pits":
        val = np.zeros(len(Q))
        for (px, py), a, dd in zip(e["centers"], e["radii"], e["depths"], strict=True):
            q = ((Q[:, 0] - px) ** 2 + (Q[:, 1] - py) ** 2) / (a * a)
            val = np.maximum(val, np.where(q < 1.0, dd * (1.0 - q), 0.0))
        out[sel] = val
    elif t == "rects":   # erf-blurred rectangles (u0, u1, v0, v1) in a rotated local frame
        c, s = np.cos(e["angle"]), np.sin(e["angle"])
        X = Q - e["origin"]
        lu, lv = X[:, 0] * c + X[:, 1] * s, -X[:, 0] * s + X[:, 1] * c
        s2 = np.sqrt(2.0) * e["sigma"]
        B = np.zeros(len(Q))
        for u0, u1, v0, v1 in e["rects"]:
            B += 0.25 * ((erf((lu - u0) / s2) - erf((lu - u1) / s2))
                         * (erf((lv - v0) / s2) - erf((lv - v1) / s2)))
        out[sel] = e["height"] * np.clip(B, 0.0, 1.0)
    elif t == "dome":    # portrait: smooth bump, a union of ellipses with a rounded top
        val = np.zeros(len(Q))
        for (cx, cy), (a, b), hgt in e["blobs"]:
            q = ((Q[:, 0] - cx) / a) ** 2 + ((Q[:, 1] - cy) / b) ** 2
            edge = np.clip((1.0 - np.sqrt(q)) * min(a, b) / e["wall"], 0.0, 1.0)
            val = np.maximum(val, hgt * edge * (0.75 + 0.25 * np.clip(1.0 - q, 0.0, 1.0)))
        out[sel] = val
    else:
        raise InvalidParameterError(f"internal: unknown design element {t!r}")
    return out


def design_height(P: np.ndarray, elements: list[dict]) -> np.ndarray:
    """Signed relief height (mm) of a design at chart points ``P`` (k, 2).

    Carved elements (``sign`` -1) take the deepest, raised ones (+1) the highest value; the
    height is raised minus carved.

    Parameters
    ----------
    P : (k, 2) array
        Points of the face's chart (u across, v up), mm.
    elements : list of dict
        The design (see the builders of this module).

    Returns
    -------
    (k,) array
        ``true_height`` in mm.
    """
    P = np.asarray(P, dtype=np.float64)
    raised = np.zeros(len(P))
    carved = np.zeros(len(P))
    for e in elements:
        v = _element_value(P, e)
        if e["sign"] > 0:
            raised = np.maximum(raised, v)
        else:
            carved = np.maximum(carved, v)
    return raised - carved


def _bbox(lo, hi, pad):
    return [float(lo[0] - pad), float(lo[1] - pad), float(hi[0] + pad), float(hi[1] + pad)]


def _line(poly, width, depth, profile, wall=0.0, sign=-1):
    poly = np.asarray(poly, dtype=float)
    return {"type": "line", "poly": poly.tolist(), "width": float(width), "depth": float(depth),
            "profile": profile, "wall": float(wall), "sign": sign,
            "bbox": _bbox(poly.min(0), poly.max(0), width / 2 + 1e-6)}


def _ring(center, radius, width, depth, profile, wall=0.0, sign=-1):
    c = np.asarray(center, dtype=float)
    r = radius + width / 2
    return {"type": "ring", "center": c.tolist(), "radius": float(radius), "width": float(width),
            "depth": float(depth), "profile": profile, "wall": float(wall), "sign": sign,
            "bbox": _bbox(c - r, c + r, 1e-6)}


def _pits(centers, radii, depths, sign=-1):
    c = np.asarray(centers, dtype=float)
    r = float(np.max(radii))
    return {"type": "pits", "centers": c.tolist(), "radii": list(map(float, radii)),
            "depths": list(map(float, depths)), "sign": sign,
            "bbox": _bbox(c.min(0), c.max(0), r + 1e-6)}


def _area(center, axes, depth, wall, sign=-1):
    c = np.asarray(center, dtype=float)
    return {"type": "area", "center": c.tolist(), "axes": [float(a) for a in axes],
            "depth": float(depth), "wall": float(wall), "sign": sign,
            "bbox": _bbox(c - np.asarray(axes), c + np.asarray(axes), 1e-6)}


_FONT = {
    "S": ["01111", "10000", "10000", "01110", "00001", "00001", "11110"],
    "T": ["11111", "00100", "00100", "00100", "00100", "00100", "00100"],
    "E": ["11111", "10000", "10000", "11110", "10000", "10000", "11111"],
    "L": ["10000", "10000", "10000", "10000", "10000", "10000", "11111"],
    "A": ["01110", "10001", "10001", "11111", "10001", "10001", "10001"],
    "I": ["01110", "00100", "00100", "00100", "00100", "00100", "01110"],
    "B": ["11110", "10001", "10001", "11110", "10001", "10001", "11110"],
    "R": ["11110", "10001", "10001", "11110", "10100", "10010", "10001"],
    "Y": ["10001", "10001", "01010", "00100", "00100", "00100", "00100"],
    "O": ["01110", "10001", "10001", "10001", "10001", "10001", "01110"],
    "N": ["10001", "11001", "10101", "10011", "10001", "10001", "10001"],
    "G": ["01110", "10001", "10000", "10111", "10001", "10001", "01110"],
    "D": ["11110", "10001", "10001", "10001", "10001", "10001", "11110"],
    "W": ["10001", "10001", "10001", "10101", "10101", "11011", "10001"],
    "F": ["11111", "10000", "10000", "11110", "10000", "10000", "10000"],
    "H": ["10001", "10001", "10001", "11111", "10001", "10001", "10001"],
    "1": ["00100", "01100", "00100", "00100", "00100", "00100", "01110"],
    "9": ["01110", "10001", "10001", "01111", "00001", "00010", "01100"],
    "2": ["01110", "10001", "00001", "00010", "00100", "01000", "11111"],
    "7": ["11111", "00001", "00010", "00100", "01000", "01000", "01000"],
    " ": ["00000"] * 7,
}


def _letter_rects(ch, cell):
    """The rectangles (u0, u1, v0, v1) of one 5 x 7 letter, origin at its centre, mm."""
    rows = _FONT[ch]
    out = []
    for r, row in enumerate(rows):
        for c, bit in enumerate(row):
            if bit == "1":
                u0 = (c - 2.5) * cell
                v1 = (3.5 - r) * cell
                out.append((u0, u0 + cell, v1 - cell, v1))
    return out


def _text(text, origin, cell, height, angle=0.0, sigma=None, sign=+1):
    """One element per letter, along a straight line from ``origin`` at ``angle`` (radians)."""
    sigma = cell / 5.0 if sigma is None else sigma
    els = []
    step = 6.0 * cell
    d = np.array([np.cos(angle), np.sin(angle)])
    o0 = np.asarray(origin, dtype=float) - d * step * (len(text) - 1) / 2
    for k, ch in enumerate(text):
        rects = _letter_rects(ch, cell)
        if not rects:
            continue
        o = o0 + k * step * d
        r = 4.5 * cell + 3 * sigma
        els.append({"type": "rects", "rects": rects, "origin": o.tolist(), "angle": float(angle),
                    "sigma": float(sigma), "height": float(height), "sign": sign,
                    "bbox": _bbox(o - r, o + r, 0.0)})
    return els


def _arc_text(text, center, radius, cell, height, a0, a1, sign=+1):
    """Letters along an arc from angle a0 to a1 (radians, clockwise reading when a0 > a1)."""
    els = []
    angs = np.linspace(a0, a1, len(text))
    for ch, a in zip(text, angs, strict=True):
        if ch == " ":
            continue
        o = np.asarray(center) + radius * np.array([np.cos(a), np.sin(a)])
        els += _text(ch, o, cell, height, angle=a - np.pi / 2, sign=sign)
    return els


def _engraved_cell(rng, c, cell, m: Member, spacing):
    """One 100 mm motif cell of engravings centred at c: a line, a ring, pecked dots, an area."""
    dmin, dmax = m.depths
    wmin, wmax = m.widths
    wall = max(spacing, 0.4)
    els = []
    prof = ["U", "V", "flat"]
    # a wavy line across the cell
    t = np.linspace(-0.4, 0.4, 41) * cell
    ph = rng.uniform(0, 2 * np.pi)
    w = rng.uniform(wmin, wmax)
    els.append(_line(np.column_stack([c[0] + t, c[1] + 0.3 * cell
                                      + 0.05 * cell * np.sin(t / cell * 6 + ph)]),
                     w, rng.uniform(dmin, dmax), prof[rng.integers(3)], wall))
    # a ring
    w = rng.uniform(wmin, wmax)
    rr = max(w, rng.uniform(0.12, 0.2) * cell)
    els.append(_ring((c[0] - 0.2 * cell, c[1] - 0.1 * cell), rr, w, rng.uniform(dmin, dmax),
                     prof[rng.integers(3)], wall))
    # a straight line, another profile
    w = rng.uniform(wmin, wmax)
    els.append(_line([(c[0] + 0.1 * cell, c[1] - 0.35 * cell),
                      (c[0] + 0.38 * cell, c[1] + 0.1 * cell)],
                     w, rng.uniform(dmin, dmax), prof[rng.integers(3)], wall))
    # pecked dots
    k = 9
    pc = np.column_stack([c[0] - 0.38 * cell + rng.uniform(0, 0.3 * cell, k),
                          c[1] - 0.42 * cell + rng.uniform(0, 0.08 * cell, k)])
    els.append(_pits(pc, rng.uniform(max(1.0, wmin / 2), max(1.5, wmax / 4), k),
                     rng.uniform(dmin, dmax, k)))
    return els


def _pecked_band(rng, lo, hi, depth, spacing):
    """A pecked band: a flat-bottomed area whose floor is textured by overlapping pits."""
    c = (np.asarray(lo) + np.asarray(hi)) / 2
    ax = (np.asarray(hi) - np.asarray(lo)) / 2
    area = _area(c, ax, 0.75 * depth, max(1.5, 2 * spacing))
    n = int(ax[0] * ax[1] / 6.0)
    pc = np.column_stack([rng.uniform(lo[0] + 3, hi[0] - 3, n), rng.uniform(lo[1] + 3,
                                                                              hi[1] - 3, n)])
    pits = _pits(pc, rng.uniform(1.5, 3.0, n), rng.uniform(0.8, 1.0, n) * depth)
    return [area, pits]


def _tiles(extent, cell):
    """Centres of the whole motif cells that fit the face ``extent`` (u0, u1, v0, v1)."""
    u0, u1, v0, v1 = extent
    nu, nv = max(1, int((u1 - u0) // cell)), max(1, int((v1 - v0) // cell))
    cu = (u0 + u1) / 2 + (np.arange(nu) - (nu - 1) / 2) * cell
    cv = (v0 + v1) / 2 + (np.arange(nv) - (nv - 1) / 2) * cell
    return [(a, b) for a in cu for b in cv]


def _design(m: Member, extent, spacing, rng) -> list[dict]:
    """The elements of a member's design on its face chart ``extent`` (u0, u1, v0, v1), mm."""
    u0, u1, v0, v1 = extent
    W, H = u1 - u0, v1 - v0
    els: list[dict] = []
    if m.design == "engraved":
        cell = min(100.0, 0.9 * min(W, H))
        for c in _tiles(extent, cell):
            els += _engraved_cell(rng, c, cell, m, spacing)
        if "band" in m.extra:
            bh, bd = m.extra["band"]
            vb = v0 + 0.12 * H
            els += _pecked_band(rng, (u0 + 0.15 * W, vb), (u1 - 0.15 * W, vb + bh), bd, spacing)
    elif m.design == "faint":
        cell = min(30.0, 0.9 * min(W, H))
        for c in _tiles(extent, cell):
            for k, prof in enumerate(("U", "V", "flat")):
                t = np.linspace(-0.4, 0.4, 21) * cell
                poly = np.column_stack([c[0] + t, c[1] + (k - 1) * 0.3 * cell
                                        + 0.04 * cell * np.sin(t / cell * 8 + k)])
                els.append(_line(poly, rng.uniform(*m.widths), rng.uniform(*m.depths), prof,
                                 max(spacing, 0.2)))
    elif m.design == "wide":
        cell = min(150.0, 0.9 * min(W, H))
        for c in _tiles(extent, cell):
            a = rng.uniform(*m.widths) / 2
            els.append(_area((c[0] - 0.2 * cell, c[1] + 0.15 * cell), (a, 1.5 * a),
                             rng.uniform(*m.depths), max(2 * spacing, 3.0)))
            els.append(_line([(c[0] + 0.15 * cell, c[1] - 0.35 * cell),
                              (c[0] + 0.3 * cell, c[1] + 0.35 * cell)],
                             rng.uniform(*m.widths), rng.uniform(*m.depths), "flat",
                             max(2 * spacing, 3.0)))
            els.append(_ring((c[0] - 0.15 * cell, c[1] - 0.25 * cell), 0.12 * cell, 12.0,
                             rng.uniform(*m.depths), "U"))
    elif m.design == "pecked":
        cell = min(100.0, 0.9 * min(W, H))
        for c in _tiles(extent, cell):
            # a pecked figure (an animal's body as a band) and an outline of pecked dots
            els += _pecked_band(rng, (c[0] - 0.35 * cell, c[1] - 0.05 * cell),
                                (c[0] + 0.1 * cell, c[1] + 0.15 * cell), rng.uniform(*m.depths),
                                spacing)
            t = np.linspace(0, 2 * np.pi, 22, endpoint=False)
            pc = np.column_stack([c[0] + 0.25 * cell + 0.13 * cell * np.cos(t),
                                  c[1] - 0.2 * cell + 0.13 * cell * np.sin(t)])
            els.append(_pits(pc, rng.uniform(2.0, 3.5, len(t)), rng.uniform(*m.depths, len(t))))
            els.append(_line([(c[0] - 0.4 * cell, c[1] - 0.35 * cell),
                              (c[0] + 0.05 * cell, c[1] - 0.3 * cell)],
                             rng.uniform(*m.widths), rng.uniform(*m.depths), "U"))
    elif m.design == "letters":
        cell = min(4.0, 0.055 * H)
        rows = ("STELE", "OF THE", "DEER")
        for k, word in enumerate(rows):
            els += _text(word, ((u0 + u1) / 2, v1 - (k + 1) * H / (len(rows) + 1)), cell,
                         float(np.interp(k, [0, len(rows) - 1], m.depths)))
    elif m.design == "seal":
        hgt = m.depths[1]
        c = ((u0 + u1) / 2, (v0 + v1) / 2)
        R = 0.42 * min(W, H)
        els.append(_ring(c, R, 0.06 * R * 2, hgt, "flat", max(spacing, 0.3), sign=+1))
        els += _arc_text("SEAL OF", c, 0.75 * R, 0.045 * R, hgt, 0.8 * np.pi, 0.2 * np.pi)
        arm = 0.35 * R
        els.append(_line([(c[0] - arm, c[1] - 0.15 * R), (c[0] + arm, c[1] - 0.15 * R)],
                         0.12 * R, hgt, "flat", max(spacing, 0.3), sign=+1))
        els.append(_line([(c[0], c[1] - 0.15 * R - arm), (c[0], c[1] - 0.15 * R + arm)],
                         0.12 * R, hgt, "flat", max(spacing, 0.3), sign=+1))
    elif m.design == "coin":
        lo_h, hi_h = m.depths
        R = 0.5 * W
        c = (0.0, 0.0)
        els.append(_ring(c, 0.96 * R, 0.07 * R, 0.3, "flat", max(spacing, 0.05), sign=+1))
        wall = max(spacing, 0.08)
        blobs = [((0.05 * R, 0.15 * R), (0.3 * R, 0.36 * R), hi_h),      # head
                 ((-0.2 * R, 0.2 * R), (0.08 * R, 0.12 * R), 0.8 * hi_h),  # ear / hair knot
                 ((0.02 * R, -0.25 * R), (0.17 * R, 0.2 * R), 0.8 * hi_h),  # neck
                 ((0.0, -0.52 * R), (0.42 * R, 0.16 * R), 0.7 * hi_h)]      # bust
        els.append({"type": "dome", "blobs": blobs, "wall": wall, "sign": +1,
                    "bbox": _bbox((-0.5 * R, -0.7 * R), (0.45 * R, 0.55 * R), 0.0)})
        els += _arc_text("LIBERTY", c, 0.8 * R, 0.028 * R, lo_h, 0.85 * np.pi, 0.15 * np.pi)
        els += _text("1927", (0.62 * R, -0.35 * R), 0.022 * R, lo_h)
    else:
        raise InvalidParameterError(f"internal: unknown design {m.design!r}")
    return els


# --------------------------------------------------------------------------------------------
# bases: chart (u, v) -> base point and unit normal
# --------------------------------------------------------------------------------------------

def _roughness(shape, spacing, rng, rms, wavelengths, wrap_u=False):
    """Multi-octave smooth noise (white noise low-passed per wavelength, weights λ^0.8), rms mm."""
    if rms <= 0:
        return np.zeros(shape)
    total = np.zeros(shape)
    mode = ("wrap", "reflect") if wrap_u else "reflect"
    for lam in wavelengths:
        w = gaussian_filter(rng.standard_normal(shape), sigma=lam / (2 * np.pi * spacing),
                            mode=mode)
        total += (lam ** 0.8) * w / w.std()
    return total * (rms / total.std())


def _sheet_base(m: Member, U, V):
    """Base points and unit normals of an open face, (nu, nv, 3) each."""
    Z0 = np.zeros_like(U)
    if m.base == "flat":
        P = np.stack([U, V, Z0], -1)
        Nn = np.stack([Z0, Z0, np.ones_like(U)], -1)
        return P, Nn
    if m.base == "cylinder":
        R = m.radius
        a = U / R
        P = np.stack([R * np.sin(a), V, R * np.cos(a) - R], -1)
        Nn = np.stack([np.sin(a), Z0, np.cos(a)], -1)
        return P, Nn
    if m.base == "wavy":
        lam, A = 280.0, 1.5
        ph = 2 * np.pi * (U + 0.3 * V) / lam + 0.4
        Z = -U ** 2 / 3000.0 - V ** 2 / 8000.0 + A * np.sin(ph)
        zu = -U / 1500.0 + A * np.cos(ph) * 2 * np.pi / lam
        zv = -V / 4000.0 + A * np.cos(ph) * 2 * np.pi * 0.3 / lam
    elif m.base == "rock":
        R = 250.0
        bumps = [((-60.0, 40.0), 70.0, 8.0), ((70.0, -50.0), 60.0, -6.0),
                 ((20.0, 90.0), 50.0, 5.0)]
        Z = -(U ** 2 + V ** 2) / (2 * R)
        zu, zv = -U / R, -V / R
        for (cx, cy), s, amp in bumps:
            g = amp * np.exp(-((U - cx) ** 2 + (V - cy) ** 2) / (2 * s * s))
            Z = Z + g
            zu = zu - g * (U - cx) / (s * s)
            zv = zv - g * (V - cy) / (s * s)
    else:
        raise InvalidParameterError(f"internal: {m.base!r} is not a sheet base")
    P = np.stack([U, V, Z], -1)
    Nn = np.stack([-zu, -zv, np.ones_like(U)], -1)
    return P, Nn / np.linalg.norm(Nn, axis=-1, keepdims=True)


def _knots(lo, hi, spacing):
    n = max(2, int(round((hi - lo) / spacing)) + 1)
    return np.linspace(lo, hi, n)


# --------------------------------------------------------------------------------------------
# closing a face into a solid
# --------------------------------------------------------------------------------------------

def _loop(nu, nv):
    """Grid node indices (i, j) around the border of an nu x nv grid, counter-clockwise."""
    i = np.concatenate([np.arange(nu), np.full(nv - 2, nu - 1), np.arange(nu - 1, -1, -1),
                        np.zeros(nv - 2, dtype=int)])
    j = np.concatenate([np.zeros(nu, dtype=int), np.arange(1, nv - 1), np.full(nu, nv - 1),
                        np.arange(nv - 2, 0, -1)])
    return i, j


def _ring_strip(a, b):
    """Faces between two closed rings of equal length (vertex ids a, b)."""
    a2, b2 = np.roll(a, -1), np.roll(b, -1)
    return np.concatenate([np.stack([a, a2, b2], 1), np.stack([a, b2, b], 1)])


def _close_sheet(Pf, P0, Nn, thickness, spacing, coarse):
    """Front grid ``Pf`` (nu, nv, 3) closed by walls along ``-Nn`` and a back offset surface.

    The front's vertices keep their indices (0 .. nu*nv-1). Returns ``(V, F)``; orientation is
    fixed afterwards.
    """
    nu, nv = Pf.shape[:2]
    step = max(1, int(round(coarse / spacing)))
    iu = np.unique(np.r_[np.arange(0, nu, step), nu - 1])
    jv = np.unique(np.r_[np.arange(0, nv, step), nv - 1])
    li, lj = _loop(nu, nv)
    front_ids = li * nv + lj
    s_front = np.einsum("ijk,ijk->ij", Pf - P0, Nn)
    t0 = float(max(0.0, -s_front[li, lj].min())) + spacing
    nb = 3
    fine_t = t0 + spacing * np.arange(nb)
    T = max(thickness, fine_t[-1] + 2 * coarse)
    mrows = max(1, int(round((T - fine_t[-1]) / coarse)))
    coarse_t = fine_t[-1] + (T - fine_t[-1]) * np.arange(1, mrows + 1) / mrows
    coarse_t[-1] = T

    def off(i, j, t):
        return P0[i, j] - t * Nn[i, j]

    Vs = [Pf.reshape(-1, 3)]
    n0 = nu * nv
    Fs = [_patch(Pf)[1]]
    prev = front_ids
    # fine wall rings under the front's border
    for t in fine_t:
        ring = off(li, lj, t)
        ids = n0 + np.arange(len(ring))
        Vs.append(ring)
        n0 += len(ring)
        Fs.append(_ring_strip(prev, ids))
        prev = ids
    # the coarse loop: border nodes on the coarse knots (corners included)
    on = np.isin(li, iu) & np.isin(lj, jv) & (
        (li == 0) | (li == nu - 1) | (lj == 0) | (lj == nv - 1))
    pos = np.flatnonzero(on)
    cli, clj = li[pos], lj[pos]
    # zipper fine ring -> first coarse ring, periodic: close with the first node again
    ring = off(cli, clj, coarse_t[0])
    cids = n0 + np.arange(len(ring))
    Vs.append(ring)
    n0 += len(ring)
    ta = np.r_[np.arange(len(prev)), len(prev)].astype(float)
    tb = np.r_[pos, len(prev)].astype(float)
    Fz = _zipper(ta, tb)
    A = np.r_[prev, prev[0]]
    B = np.r_[cids, cids[0]]
    glob = np.r_[A, B]
    Fs.append(glob[Fz])
    prev = cids
    # coarse rings down to the back; the last one is the back's border
    back_ids = np.full((len(iu), len(jv)), -1, dtype=np.int64)
    ui = {v: k for k, v in enumerate(iu)}
    vj = {v: k for k, v in enumerate(jv)}
    for t in coarse_t[1:]:
        ring = off(cli, clj, t)
        ids = n0 + np.arange(len(ring))
        Vs.append(ring)
        n0 += len(ring)
        Fs.append(_ring_strip(prev, ids))
        prev = ids
    for k, (a, b) in enumerate(zip(cli, clj, strict=True)):
        back_ids[ui[a], vj[b]] = prev[k]
    # back: the coarse grid, its interior new vertices
    Iu, Jv = np.meshgrid(iu, jv, indexing="ij")
    inner = back_ids < 0
    Pb = off(Iu[inner], Jv[inner], T)
    back_ids[inner] = n0 + np.arange(len(Pb))
    Vs.append(Pb)
    n0 += len(Pb)
    _, Fb = _patch(np.zeros((len(iu), len(jv), 3)))
    Fs.append(back_ids.ravel()[Fb])
    V = np.concatenate(Vs)
    F = np.concatenate(Fs)
    return V, F


def _orient_closed(V, F):
    """Consistently orient a closed triangle mesh outwards (VTK), keeping vertex order."""
    mesh = pv.PolyData(V, np.hstack([np.full((len(F), 1), 3), F]).ravel())
    fixed = mesh.compute_normals(cell_normals=True, point_normals=False, split_vertices=False,
                                 consistent_normals=True, auto_orient_normals=True)
    Fo = fixed.faces.reshape(-1, 4)[:, 1:]
    return np.asarray(fixed.points), Fo


# --------------------------------------------------------------------------------------------
# builders
# --------------------------------------------------------------------------------------------

def _finish(V, F, true_h, m, variant, scale, spacing, elements, seed, front_index=None,
            face=None):
    mesh = pv.PolyData(np.ascontiguousarray(V, dtype=np.float64),
                       np.hstack([np.full((len(F), 1), 3), F]).ravel())
    mesh.point_data[N.TRUE_HEIGHT] = true_h
    mesh.point_data[N.RELIEF_MASK_TRUE] = (np.abs(true_h) > m.threshold).astype(np.uint8)
    if front_index is not None:
        mesh.point_data[FRONT_INDEX] = front_index.astype(np.int64)
    if face is not None:
        mesh.point_data["carved_face"] = face.astype(np.uint8)
    mesh.field_data[N.SAMPLE] = np.array([f"family:{m.name}:{variant}"])
    mesh.field_data[N.MASK_THRESHOLD] = np.array([m.threshold])
    mesh.field_data[N.UNIT] = np.array(["mm"])
    mesh.field_data[N.DESIGN] = np.array([json.dumps({
        "member": m.name, "variant": variant, "base": m.base, "scale": scale,
        "spacing_mm": spacing, "roughness_rms_mm": m.roughness, "scan_noise_mm": m.noise,
        "radius_mm": m.radius, "design": m.design, "depths_mm": list(m.depths),
        "widths_mm": list(m.widths), "threshold_mm": m.threshold, "seed": seed,
        "elements": len(elements), "notes": m.notes}, sort_keys=True)])
    return mesh


def _holes(mesh, rng, extent_pts, n=3):
    """Punch ``n`` holes (radius 2-5 % of the face's size) at random front vertices."""
    span = float(np.linalg.norm(np.ptp(extent_pts, axis=0)))
    idx = rng.choice(len(extent_pts), size=n, replace=False)
    r = rng.uniform(0.02, 0.05, n) * span
    return punch_holes(mesh, extent_pts[idx], r)


def _sheet(m: Member, variant, scale, spacing, seed, carved=True):
    rng = np.random.default_rng(seed)
    W, H = m.size[0] * scale, m.size[1] * scale
    us, vs = _knots(-W / 2, W / 2, spacing), _knots(-H / 2, H / 2, spacing)
    U, V = np.meshgrid(us, vs, indexing="ij")
    margin = 0.04 * min(W, H)
    elements = _design(m, (-W / 2 + margin, W / 2 - margin, -H / 2 + margin, H / 2 - margin),
                       spacing, rng)
    true_h = design_height(np.column_stack([U.ravel(), V.ravel()]), elements).reshape(U.shape)
    if not carved:
        true_h = np.zeros_like(true_h)
    P0, Nn = _sheet_base(m, U, V)
    rough = _roughness(U.shape, spacing, rng, m.roughness, m.rough_wavelengths)
    noise = rng.normal(0.0, m.noise, U.shape) if m.noise > 0 else 0.0
    P0r = P0 + rough[..., None] * Nn            # the rough uncarved surface is the base
    Pf = P0r + (true_h + noise)[..., None] * Nn
    if variant == "closed":
        V3, F = _close_sheet(Pf, P0r, Nn, m.thickness * max(1.0, scale ** 0.5), spacing,
                             coarse=max(4 * spacing, min(W, H) / 40))
        V3, F = _orient_closed(V3, F)
        nf = U.size
        th = np.zeros(len(V3))
        th[:nf] = true_h.ravel()
        fi = np.full(len(V3), -1, dtype=np.int64)
        fi[:nf] = np.arange(nf)
        return _finish(V3, F, th, m, variant, scale, spacing, elements, seed, front_index=fi,
                       face=fi >= 0)
    Vf, F = _patch(Pf)
    mesh = _finish(Vf, F, true_h.ravel(), m, variant, scale, spacing, elements, seed)
    if variant == "holes":
        mesh = _holes(mesh, np.random.default_rng(seed + 1), Vf)
    return mesh


def _rounded_rect(width, depth, rc, n):
    """Points evenly spaced by arc length around a rounded rectangle (CCW), with normals."""
    a, b = width / 2 - rc, depth / 2 - rc
    segs = [2 * b, np.pi * rc / 2, 2 * a, np.pi * rc / 2, 2 * b, np.pi * rc / 2, 2 * a,
            np.pi * rc / 2]
    L = float(sum(segs))
    s = np.arange(n) * L / n
    # s = 0 at the bottom of the +x face's flat part, going up (+y); the front (+y) face's
    # centre is at s0 (see _prism)
    P = np.zeros((n, 2))
    Nn = np.zeros((n, 2))
    edges = np.cumsum([0.0] + segs)
    corners = [(a, b), (-a, b), (-a, -b), (a, -b)]
    starts = [(a + rc, -b), (a, b + rc), (-a - rc, b), (-a, -b - rc)]
    dirs = [(0, 1), (-1, 0), (0, -1), (1, 0)]
    for k in range(4):
        lo, mid, hi = edges[2 * k], edges[2 * k + 1], edges[2 * k + 2]
        sel = (s >= lo) & (s < mid)
        t = s[sel] - lo
        P[sel] = np.asarray(starts[k]) + t[:, None] * np.asarray(dirs[k])
        Nn[sel] = np.asarray([dirs[k][1], -dirs[k][0]])
        sel = (s >= mid) & (s < hi)
        ang = (s[sel] - mid) / rc + k * np.pi / 2
        P[sel] = np.asarray(corners[k]) + rc * np.column_stack([np.cos(ang), np.sin(ang)])
        Nn[sel] = np.column_stack([np.cos(ang), np.sin(ang)])
    return P, Nn, s, L


def _prism(m: Member, variant, scale, spacing, seed, carved=True):
    """Deer stone: rounded rectangular prism, carved on every face, flat caps with sharp edges."""
    rng = np.random.default_rng(seed)
    width, depth, rc = (x * scale for x in m.section)
    H = m.size[1] * scale
    L0 = 2 * (width + depth) - (8 - 2 * np.pi) * rc
    n = int(round(L0 / spacing))
    P2, N2, s, L = _rounded_rect(width, depth, rc, n)
    zs = _knots(0.0, H, spacing)
    S, Z = np.meshgrid(s, zs, indexing="ij")
    # the chart: u = arc length measured from the front face's centre (+y face, s0), v = z - H/2
    s0 = 2 * (depth / 2 - rc) + np.pi * rc / 2 + (width / 2 - rc)
    Uc = (S - s0 + L / 2) % L - L / 2
    Vc = Z - H / 2
    margin = 0.05 * H
    elements = []
    # each face: its own motif cells; a belt of lines around all faces (wraps the corners)
    a_, b_, q_ = width / 2 - rc, depth / 2 - rc, np.pi * rc / 2
    faces = [(b_, 2 * b_), (2 * b_ + q_ + a_, 2 * a_), (3 * b_ + 2 * q_ + 2 * a_, 2 * b_),
             (4 * b_ + 3 * q_ + 3 * a_, 2 * a_)]          # (+x, +y, -x, -y): centre s, width
    for cs, fw in faces:
        cu = ((cs - s0 + L / 2) % L) - L / 2
        ext = (cu - fw / 2, cu + fw / 2, -H / 2 + margin + 0.25 * H, H / 2 - margin)
        elements += _design(replace(m, design="engraved"), ext, spacing, rng)
    belt_v = -H / 2 + margin + 0.12 * H
    t = np.linspace(-L / 2 + 1e-6, L / 2 - 1e-6, 200)
    w = float(np.mean(m.widths))
    elements.append(_line(np.column_stack([t, np.full_like(t, belt_v)]), w, m.depths[1], "V"))
    pts = np.column_stack([Uc.ravel(), Vc.ravel()])
    # wrap-around: evaluate also at u +- L so elements near the seam are continuous
    th = design_height(pts, elements)
    for sh in (L, -L):
        th2 = design_height(pts + np.array([sh, 0.0]), elements)
        th = np.where(np.abs(th2) > np.abs(th), th2, th)
    th = th.reshape(S.shape)
    if not carved:
        th = np.zeros_like(th)
    rough = _roughness(S.shape, spacing, rng, m.roughness, m.rough_wavelengths, wrap_u=True)
    noise = rng.normal(0.0, m.noise, S.shape) if m.noise > 0 else 0.0
    P0 = np.stack([P2[:, 0][:, None] + 0 * Z, P2[:, 1][:, None] + 0 * Z, Z], -1)
    Nn = np.stack([N2[:, 0][:, None] + 0 * Z, N2[:, 1][:, None] + 0 * Z, 0 * Z], -1)
    Pf = P0 + (rough + th + noise)[..., None] * Nn
    nz = len(zs)
    if variant == "closed":
        Vt = Pf.reshape(-1, 3)
        # tube faces, periodic in s (the last column joins the first)
        idx = np.arange(n * nz).reshape(n, nz)
        i, j = np.meshgrid(np.arange(n), np.arange(nz - 1), indexing="ij")
        a, b = idx[i, j], idx[(i + 1) % n, j]
        c, d = idx[(i + 1) % n, j + 1], idx[i, j + 1]
        a, b, c, d = a.ravel(), b.ravel(), c.ravel(), d.ravel()
        Ft = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
        Vs, Fs, n0 = [Vt], [Ft], len(Vt)
        for jz in (0, nz - 1):
            rim = idx[:, jz]
            c0 = Pf[:, jz].mean(axis=0)
            K = max(2, int(round(min(width, depth) / 2 / (3 * spacing))))
            prev = rim
            for k in range(K - 1, 0, -1):
                ring = c0 + (k / K) * (Pf[:, jz] - c0)
                ids = n0 + np.arange(n)
                Vs.append(ring)
                n0 += n
                Fs.append(_ring_strip(prev, ids))
                prev = ids
            Vs.append(c0[None])
            Fs.append(np.stack([prev, np.roll(prev, -1), np.full(n, n0)], 1))
            n0 += 1
        V3, F = _orient_closed(np.concatenate(Vs), np.concatenate(Fs))
        thv = np.zeros(len(V3))
        thv[: n * nz] = th.ravel()
        # the open variant is the front face: its vertices' indices there
        front = _front_mask(Uc, width, rc)
        fi = np.full(len(V3), -1, dtype=np.int64)
        fi[np.flatnonzero(front.ravel())] = np.arange(int(front.sum()))
        return _finish(V3, F, thv, m, variant, scale, spacing, elements, seed, front_index=fi,
                       face=fi >= 0)
    front = _front_mask(Uc, width, rc)
    cols = np.flatnonzero(front[:, 0])
    Pf2 = Pf[cols]
    Vf, F = _patch(Pf2)
    mesh = _finish(Vf, F, th[cols].ravel(), m, variant, scale, spacing, elements, seed)
    if variant == "holes":
        mesh = _holes(mesh, np.random.default_rng(seed + 1), Vf)
    return mesh


def _front_mask(Uc, width, rc):
    """The front face of the prism (+y, flat part plus half of each rounded corner)."""
    half = width / 2 - rc + np.pi * rc / 4
    return np.abs(Uc) <= half


def _coin(m: Member, variant, scale, spacing, seed, carved=True):
    """A coin: a disc with raised rim, portrait and lettering; closed = with side and back."""
    from stelaevis.synthetic import _disc
    rng = np.random.default_rng(seed)
    R = m.size[0] / 2 * scale
    n_rim = int(round(2 * np.pi * R / spacing))
    Vd, Fd = _disc(R, n_rim, spacing, 0.0)
    elements = _design(m, (-R, R, -R, R), spacing, rng)
    th = design_height(Vd[:, :2], elements)
    if not carved:
        th = np.zeros_like(th)
    noise = rng.normal(0.0, m.noise, len(Vd)) if m.noise > 0 else 0.0
    Vt = Vd.copy()
    Vt[:, 2] = th + noise
    nt = len(Vt)
    if variant == "closed":
        T = m.thickness * scale
        rim = np.arange(nt - n_rim, nt)    # _disc puts the rim last
        nrow = max(2, int(round(T / spacing)))
        Vs, Fs, n0 = [Vt], [Fd], nt
        prev = rim
        th_rim = np.arctan2(Vt[rim, 1], Vt[rim, 0])
        for k in range(1, nrow + 1):
            z = -T * k / nrow
            ring = np.column_stack([R * np.cos(th_rim), R * np.sin(th_rim), np.full(n_rim, z)])
            ids = n0 + np.arange(n_rim)
            Vs.append(ring)
            n0 += n_rim
            Fs.append(_ring_strip(prev, ids))
            prev = ids
        Vb, Fb = _disc(R, n_rim, max(spacing, 4 * spacing), -T)
        # the back's rim is the side's last ring
        nb = len(Vb)
        inner = nb - n_rim
        mapb = np.r_[n0 + np.arange(inner), prev]
        Vs.append(Vb[:inner])
        Fs.append(mapb[Fb])
        V3, F = _orient_closed(np.concatenate(Vs), np.concatenate(Fs))
        thv = np.zeros(len(V3))
        thv[:nt] = th
        fi = np.full(len(V3), -1, dtype=np.int64)
        fi[:nt] = np.arange(nt)
        return _finish(V3, F, thv, m, variant, scale, spacing, elements, seed, front_index=fi,
                       face=fi >= 0)
    mesh = _finish(Vt, Fd, th, m, variant, scale, spacing, elements, seed)
    if variant == "holes":
        mesh = _holes(mesh, np.random.default_rng(seed + 1), Vt)
    return mesh


def build(name: str, variant: str = "open", *, scale: float = 1.0,
          spacing: float | None = None, seed: int = 0, carved: bool = True) -> pv.PolyData:
    """Generate one family member with its ground truth.

    Parameters
    ----------
    name : str
        A member (:func:`names`).
    variant : {"open", "holes", "closed"}
        The carved face alone, the same with 3 holes, or a watertight solid.
    scale : float
        Linear size factor of the face (the design is tiled to keep its density; the coin and
        the seal scale as a whole). The defaults stay under about 100 k vertices.
    spacing : float, optional
        Vertex spacing in mm (default: the member's).
    seed : int
        Seed of the design's random choices, the roughness and the noise.
    carved : bool
        False: the same surface (the same roughness and noise for the same seed) with its
        carvings left out, ``true_height`` zero everywhere: a null for false relief.

    Returns
    -------
    pyvista.PolyData
        The mesh (mm) with point arrays ``true_height``, ``true_relief_mask`` (and, closed,
        ``front_index`` and ``carved_face``), field data ``sample``, ``mask_threshold``,
        ``stelaevis_unit`` ("mm") and ``design`` (JSON).

    Raises
    ------
    InvalidParameterError
        An unknown member or variant, or a size that is not positive.
    """
    m = member(name)
    if variant not in VARIANTS:
        raise InvalidParameterError(f"variant must be one of {', '.join(VARIANTS)}, not "
                                    f"{variant!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise InvalidParameterError(f"scale must be > 0, got {scale!r}")
    h = float(m.spacing if spacing is None else spacing)
    if not (np.isfinite(h) and h > 0):
        raise InvalidParameterError(f"spacing must be a positive length in mm, got {spacing!r}")
    if m.base == "prism":
        return _prism(m, variant, scale, h, seed, carved)
    if m.base == "coin":
        return _coin(m, variant, scale, h, seed, carved)
    return _sheet(m, variant, scale, h, seed, carved)
