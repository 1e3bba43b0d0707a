"""Sample meshes with ground truth: a carved stela section, a relief object, a vessel sherd.

The generators are deterministic (fixed seeds through :func:`numpy.random.default_rng`, grid
construction, no library call whose result depends on threads or timing): on one machine they
give the same mesh bit for bit, run after run. Across CPUs the last bits of NumPy's vectorised
transcendental functions differ, so ``stelaevis sample --regenerate --check`` compares with the
committed files in ``sample_data/`` within :data:`POINT_ATOL` (mm, points) and
:data:`ARRAY_RTOL` (float arrays), exactly for integer arrays, strings and faces.
Everything is in millimetres.

=================  ===================================================================
name               what
=================  ===================================================================
``stela_closed``   watertight stela section, 300 x 400 x ~155 mm, carved front (+z)
``stela_open``     the same front face only (no back, no sides), with 3 holes
``relief``         raised letters and a frame on a cylinder patch (R = 80 mm), open
``sherd``          25 % of an axially symmetric vessel wall, closed, randomly placed
=================  ===================================================================

Examples
--------
>>> from stelaevis import samples
>>> mesh = samples.load("stela_open")                  # the committed file, in mm
>>> depth = mesh.point_data["true_depth"]             # ground truth, mm below the surface
>>> fresh = samples.stela("open")                      # the same mesh, regenerated
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pyvista as pv
from scipy.ndimage import gaussian_filter
from scipy.special import erf

from stelaevis._core import names as _names
from stelaevis._core.errors import InvalidParameterError
from stelaevis.synthetic import _assemble, _orient, _patch, _polydata, slab

__all__ = ["ARRAY_RTOL", "FILES", "POINT_ATOL", "SAMPLE_DIR", "build", "check", "compare",
           "load", "names", "path", "regenerate", "relief_object", "sherd", "stela",
           "write_sample"]

#: the committed sample files: name -> file name in ``sample_data/``
FILES = {
    "stela_closed": "stela_closed.vtp",
    "stela_open": "stela_open.vtp",
    "relief": "relief.vtp",
    "sherd": "sherd.vtp",
}

#: ``sample_data/`` at the top of the source tree (override with STELAEVIS_SAMPLE_DATA)
SAMPLE_DIR = Path(os.environ.get("STELAEVIS_SAMPLE_DATA",
                                 Path(__file__).resolve().parents[1] / "sample_data"))

#: a vertex is ``carved_mask = 1`` where the design depth exceeds this (mm)
MASK_DEPTH = 0.2

#: stela point array: uint8 1 = vertex of the carved front face (closed variant)
FRONT_FACE = "front_face"
#: stela open variant: int64 index of each vertex in the closed variant
CLOSED_INDEX = "closed_index"

#: field data naming the unit of the coordinates (as stelaevis.io.files writes it): "mm"
UNIT_FIELD = _names.UNIT

# Tolerances of :func:`compare` (and so of ``stelaevis sample --regenerate --check``). The
# generators call np.sin, np.hypot, np.exp (NumPy picks their SIMD kernels per CPU: SSE4.2,
# AVX2, AVX-512 round the last bit differently, each within ~1 ulp), scipy's erf and
# gaussian_filter, and float reductions. A value made by n ~ 50 such steps, each off by <= 1 ulp
# of values <= 200 mm, may move by n * eps * |x| = 50 * 2.2e-16 * 200 mm = 2.2e-12 mm (relative:
# 50 * 2.2e-16 = 1.1e-14). Measured: 1.4e-14 mm on points, 4.4e-16 mm in true_depth (AVX2 or
# SSE4.2 vs AVX-512). The tolerances are ~500 x that bound and 5e7 x below the smallest designed
# quantity (0.05 mm scan noise), so any real change of a generator still fails the check.
#: largest coordinate difference accepted by :func:`compare`, mm
POINT_ATOL = 1e-9
#: largest difference of a float array accepted by :func:`compare`, relative to the array's
#: largest magnitude (``|a - b| <= ARRAY_RTOL * max(|b|)``, elementwise)
ARRAY_RTOL = 1e-9

# carving kinds in ``carving_id``
RING, VGROOVE, FAINT, PECKED = 1, 2, 3, 4


def names() -> list[str]:
    """The sample names :func:`load` accepts.

    Returns
    -------
    list of str
        ``stela_closed``, ``stela_open``, ``relief``, ``sherd``.
    """
    return list(FILES)


def path(name: str) -> Path:
    """Path of a committed sample file.

    Parameters
    ----------
    name : str
        A sample name (:func:`names`).

    Returns
    -------
    pathlib.Path
        ``sample_data/<file>`` (or under ``STELAEVIS_SAMPLE_DATA``); it may not exist in an
        installed wheel.

    Raises
    ------
    InvalidParameterError
        Unknown sample.
    """
    if name not in FILES:
        raise InvalidParameterError(f"unknown sample {name!r}: use one of {', '.join(FILES)}")
    return SAMPLE_DIR / FILES[name]


def load(name: str) -> pv.PolyData:
    """Read a committed sample (``sample_data/<name>.vtp``) in mm, with its ground truth.

    Reads through :func:`stelaevis.read` (``units="mm"``) when the I/O module is available,
    else with PyVista. Where the file is absent (an installed wheel has no ``sample_data/``)
    the sample is generated in memory instead, with a warning: the same mesh (bit for bit on the
    machine that wrote the files, else within the tolerances of :func:`compare`).

    Parameters
    ----------
    name : str
        A sample name (:func:`names`).

    Returns
    -------
    pyvista.PolyData
        The sample, with its ground-truth point arrays and field data.

    Raises
    ------
    InvalidParameterError
        Unknown sample.
    """
    p = path(name)
    if not p.is_file():  # e.g. installed from a wheel, without the source tree's sample_data/
        import warnings

        warnings.warn(f"sample file {p} not found: generating {name!r} in memory (the same "
                      "mesh; `stelaevis sample NAME -o FILE` writes it)", UserWarning,
                      stacklevel=2)
        return build(name)
    try:
        from stelaevis.io.files import read

        return read(p, units="mm")
    except ImportError:  # the I/O module (or one of its format readers) is not in this build
        return pv.read(str(p))


# --------------------------------------------------------------------------------------------
# stone surface helpers (grids, numpy)
# --------------------------------------------------------------------------------------------

def _roughness(shape, spacing, rng, rms=0.35, wavelengths=(50.0, 28.0, 16.0, 9.0, 5.0)):
    """Multi-octave smooth noise on a grid.

    White noise low-passed at each wavelength, each octave normalised, weighted ∝ λ^0.8, the sum
    scaled to ``rms`` mm.
    """
    total = np.zeros(shape)
    for lam in wavelengths:
        w = gaussian_filter(rng.standard_normal(shape), sigma=lam / (2 * np.pi * spacing),
                            mode="reflect")
        total += (lam ** 0.8) * w / w.std()
    return total * (rms / total.std())


def _grid_window(xs, ys, lo, hi):
    i0, i1 = np.searchsorted(xs, lo[0]), np.searchsorted(xs, hi[0], side="right")
    j0, j1 = np.searchsorted(ys, lo[1]), np.searchsorted(ys, hi[1], side="right")
    return slice(i0, i1), slice(j0, j1)


def _polyline_distance(xs, ys, poly, reach):
    """Distance from every grid node to a polyline.

    Distance from every grid node to a polyline (inf beyond ``reach``), one pass per
    segment over the nodes of its bounding box.
    """
    D = np.full((len(xs), len(ys)), np.inf)
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        si, sj = _grid_window(xs, ys, np.minimum(a, b) - reach, np.maximum(a, b) + reach)
        X, Y = np.meshgrid(xs[si], ys[sj], indexing="ij")
        ab = b - a
        t = np.clip(((X - a[0]) * ab[0] + (Y - a[1]) * ab[1]) / (ab @ ab), 0.0, 1.0)
        d = np.hypot(X - a[0] - t * ab[0], Y - a[1] - t * ab[1])
        D[si, sj] = np.minimum(D[si, sj], d)
    return D


def _curve(fx, fy, t):
    return np.column_stack([fx(t), fy(t)])


def _stela_design():
    """The engravings: lists of (kind, parameters); coordinates on the front in mm."""
    t = np.linspace(0.0, 1.0, 80)
    antler = _curve(lambda s: -100 + 220 * s, lambda s: 15 + 45 * np.sin(np.pi * s) + 8 * s, t)
    tines = []
    for s0, length, ang in ((0.25, 30, 1.9), (0.5, 34, 1.7), (0.75, 28, 1.45)):
        p = antler[int(s0 * 79)]
        tines.append(np.array([p, p + length * np.array([np.cos(ang), np.sin(ang)])]))
    xb = np.linspace(-135, 135, 91)
    belt = np.column_stack([xb, -40 + 3 * np.sin(xb / 40)])
    xf = np.linspace(-120, 120, 81)
    faint = np.column_stack([xf, -100 + 4 * np.sin(xf / 60)])
    return {
        "rings": [  # centre, centre-line radius, width, depth
            ((-60.0, 120.0), 30.0, 9.0, 4.0),
            ((70.0, 130.0), 14.0, 7.0, 3.0),
        ],
        "vgrooves": [(antler, 5.0, 2.0), *[(tn, 5.0, 2.0) for tn in tines], (belt, 5.0, 2.0)],
        "faint": [(faint, 3.0, 1.0)],
        "band": ((-110.0, -175.0), (110.0, -145.0), 260, (1.5, 3.0), (0.6, 1.3)),
        # holes of the open variant: centres (x, y), radii; the first one's edge is 17 mm
        # from ring 1's outer edge (radius 30 + 4.5): centre at 34.5 + 17 + 8 mm
        "holes": (np.array([[-60 + 59.5 * np.cos(np.radians(200)),
                             120 + 59.5 * np.sin(np.radians(200))],
                            [-110.0, -70.0], [110.0, 95.0]]), np.array([8.0, 12.0, 6.0])),
    }


def _stela_front(seed: int):
    """Front face of the stela on a 1 mm grid: (V, F, depth, kind, design)."""
    rng = np.random.default_rng(seed)
    h = 1.0
    xs = np.linspace(-150.0, 150.0, 301)
    ys = np.linspace(-200.0, 200.0, 401)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    base = (-(X ** 2) / (2 * 1500.0) - (Y ** 2) / (2 * 4000.0)
            + 1.5 * np.sin(2 * np.pi * (X + 0.3 * Y) / 280.0 + 0.4))
    rough = _roughness(X.shape, h, rng)
    design = _stela_design()
    depth = np.zeros_like(X)
    kind = np.zeros(X.shape, dtype=np.uint8)

    def put(d, k):
        better = d > depth
        depth[better] = d[better]
        kind[better] = k

    for (cx, cy), rc, w, d in design["rings"]:
        u = np.abs(np.hypot(X - cx, Y - cy) - rc) / (w / 2)
        put(np.where(u < 1, d * (1 - u ** 4), 0.0), RING)
    for poly, w, d in design["vgrooves"]:
        u = _polyline_distance(xs, ys, poly, w / 2) / (w / 2)
        put(np.where(u < 1, d * (1 - u), 0.0), VGROOVE)
    for poly, w, d in design["faint"]:
        u = _polyline_distance(xs, ys, poly, w / 2) / (w / 2)
        put(np.where(u < 1, d * (1 - u ** 2), 0.0), FAINT)
    lo, hi, n_pits, (rmin, rmax), (dmin, dmax) = design["band"]
    pits = np.column_stack([rng.uniform(lo[0], hi[0], n_pits), rng.uniform(lo[1], hi[1], n_pits),
                            rng.uniform(rmin, rmax, n_pits), rng.uniform(dmin, dmax, n_pits)])
    for px, py, a, d in pits:  # one pass per pit over its bounding box
        si, sj = _grid_window(xs, ys, (px - a, py - a), (px + a, py + a))
        q = ((X[si, sj] - px) ** 2 + (Y[si, sj] - py) ** 2) / (a * a)
        dd = np.where(q < 1, d * (1 - q), 0.0)
        sub_d, sub_k = depth[si, sj], kind[si, sj]
        better = dd > sub_d
        sub_d[better] = dd[better]
        sub_k[better] = PECKED
    noise = rng.normal(0.0, 0.05, size=X.shape)  # scan noise, iid
    uncarved = base + rough
    V, F = _patch(np.stack([X, Y, uncarved - depth + noise], -1))
    parts = {"uncarved_z": uncarved.ravel(), "noise": noise.ravel()}
    return V, F, depth.ravel(), kind.ravel(), design, pits, parts


def _json(d) -> np.ndarray:
    return np.array([json.dumps(d, sort_keys=True)])


def stela(variant: str = "closed", seed: int = 0) -> pv.PolyData:
    """A section of a carved stela, in mm, with per-vertex ground truth.

    The front face (300 x 400 mm, x across, y up, facing +z) is a 1 mm grid (301 x 401
    vertices, alternating diagonals, mean edge 1.14 mm) on a gently curved and undulating
    surface ``z0 = -x²/3000 - y²/8000 + 1.5 sin(2π(x + 0.3 y)/280 + 0.4)`` plus stone
    roughness (multi-octave smooth noise, wavelengths 5-50 mm, 0.35 mm RMS). Carvings are
    cut into it (depth measured along -z below the rough uncarved surface):

    - 2 pecked rings (deer-stone "sun" and "earring"): centre-line radius 30 / 14 mm, width
      9 / 7 mm, depth 4 / 3 mm, profile ``d (1 - (2u/w)^4)`` (u = distance to the centre line);
    - V-grooves, width 5 mm, depth 2 mm, profile ``d (1 - 2u/w)``: a stylised antler (curved
      beam and three tines) and a wavy belt line;
    - a faint line, width 3 mm, depth 1 mm, profile ``d (1 - (2u/w)²)``;
    - a pecked band (x in ±110 mm, y in [-175, -145]) of 260 random cup pits, radius
      1.5-3 mm, depth 0.6-1.3 mm, profile ``d (1 - r²/a²)``;

    where carvings overlap the deeper one counts. Then iid scan noise of 0.05 mm on z.

    Parameters
    ----------
    variant : {"closed", "open"}
        ``"closed"``: watertight outward-oriented solid (front, four sides, flat back 150 mm
        behind the lowest front point; sides and back on a 5 mm grid; 0.05 mm noise there
        too). ``"open"``: the front face only, with 3 holes (radius 8, 12 and 6 mm; the first
        17 mm from the big ring's outer edge), like a photogrammetry model.
    seed : int
        Seed of the roughness, pits and noise (the committed files use 0).

    Returns
    -------
    pyvista.PolyData
        Point arrays ``true_depth`` (float64 mm, >= 0, 0 outside carvings), ``carved_mask``
        (uint8, 1 where ``true_depth > 0.2`` mm), ``carving_id`` (uint8: 0 none, 1 ring,
        2 V-groove, 3 faint line, 4 pecked pit); closed: ``front_face`` (uint8); open:
        ``closed_index`` (int64, the same vertex in the closed variant: bit-identical
        coordinates). Field data: ``sample``, ``design`` (JSON of the parameters),
        ``ring_depth``, ``vgroove_depth``, ``faint_depth``, ``mask_threshold``; open:
        ``hole_centers`` (xy), ``hole_radius``, ``hole_clearance`` (mm from each hole's edge
        to the nearest carved vertex).

    Raises
    ------
    InvalidParameterError
        Another ``variant``.
    """
    if variant not in ("closed", "open"):
        raise InvalidParameterError(f"variant={variant!r}: use 'closed' or 'open'")
    V, F, depth, kind, design, pits, _ = _stela_front(seed)
    front = _polydata(V, F, "")
    front.point_data[_names.TRUE_DEPTH] = depth
    front.point_data[_names.CARVED_MASK] = (depth > MASK_DEPTH).astype(np.uint8)
    front.point_data[_names.CARVING_ID] = kind
    if variant == "closed":
        mesh = slab(front, 150.0, back_spacing=5.0, band=5.0)
        top = np.asarray(mesh.point_data.pop("slab_top"))
        mesh.point_data[FRONT_FACE] = top
        # scan noise on the sides and back (the front already has its own)
        rng = np.random.default_rng([seed, 1])
        from stelaevis._core.meshutil import vertex_normals

        P = np.array(mesh.points)
        new = top == 0
        n = vertex_normals(P, np.asarray(mesh.regular_faces))
        P[new] += n[new] * rng.normal(0.0, 0.05, size=int(new.sum()))[:, None]
        mesh.points = P
        mesh.field_data.pop(_names.THICKNESS, None)
    else:
        from stelaevis.synthetic import punch_holes

        centers, radii = design["holes"]
        mesh = punch_holes(front, centers, radii)
        mesh.point_data[CLOSED_INDEX] = np.asarray(mesh.point_data.pop("source_index"))
        # clearance: xy distance from each hole's edge to the nearest carved vertex
        carved = V[depth > 0, :2]
        gap = np.hypot(carved[:, None, 0] - centers[None, :, 0],
                       carved[:, None, 1] - centers[None, :, 1]).min(axis=0) - radii
        mesh.field_data[_names.HOLE_CLEARANCE] = gap
        mesh.field_data.pop(_names.FIXTURE, None)
    mesh.field_data.pop(_names.FIXTURE, None)
    mesh.field_data[_names.SAMPLE] = np.array([f"stela_{variant}"])
    mesh.field_data[UNIT_FIELD] = np.array(["mm"])
    mesh.field_data[_names.RING_DEPTH] = np.array([r[3] for r in design["rings"]])
    mesh.field_data[_names.VGROOVE_DEPTH] = np.array([2.0])
    mesh.field_data[_names.FAINT_DEPTH] = np.array([1.0])
    mesh.field_data[_names.MASK_THRESHOLD] = np.array([MASK_DEPTH])
    mesh.field_data[_names.DESIGN] = _json({
        "seed": seed, "front_mm": [300, 400], "spacing_mm": 1.0, "thickness_mm": 150.0,
        "roughness_rms_mm": 0.35, "roughness_wavelengths_mm": [50, 28, 16, 9, 5],
        "scan_noise_mm": 0.05,
        "rings": [{"center": list(c), "radius": r, "width": w, "depth": d}
                  for c, r, w, d in design["rings"]],
        "vgrooves": {"width": 5.0, "depth": 2.0, "count": len(design["vgrooves"])},
        "faint_line": {"width": 3.0, "depth": 1.0},
        "pecked_band": {"x": [-110, 110], "y": [-175, -145], "pits": int(len(pits)),
                        "radius": [1.5, 3.0], "depth": [0.6, 1.3]},
    })
    return mesh


# --------------------------------------------------------------------------------------------
# relief object
# --------------------------------------------------------------------------------------------

# 5 x 7 block letters (rows top to bottom)
_FONT = {
    "S": ["01111", "10000", "10000", "01110", "00001", "00001", "11110"],
    "T": ["11111", "00100", "00100", "00100", "00100", "00100", "00100"],
    "E": ["11111", "10000", "10000", "11110", "10000", "10000", "11111"],
    "L": ["10000", "10000", "10000", "10000", "10000", "10000", "11111"],
    "A": ["01110", "10001", "10001", "11111", "10001", "10001", "10001"],
}


def _relief_rectangles(text="STELA", cell=2.4, frame=(74.0, 54.0), frame_w=2.0):
    """Design as disjoint axis-aligned rectangles (u0, u1, v0, v1) in mm, centred on 0."""
    rects = []
    gap = cell
    width = len(text) * 5 * cell + (len(text) - 1) * gap
    u_start, v_top = -width / 2, 7 * cell / 2
    for k, ch in enumerate(text):
        for r, row in enumerate(_FONT[ch]):
            for c, bit in enumerate(row):
                if bit == "1":
                    u0 = u_start + k * (5 * cell + gap) + c * cell
                    v1 = v_top - r * cell
                    rects.append((u0, u0 + cell, v1 - cell, v1))
    fu, fv = frame[0] / 2, frame[1] / 2
    rects += [(-fu, fu, fv - frame_w, fv), (-fu, fu, -fv, -fv + frame_w),
              (-fu, -fu + frame_w, -fv + frame_w, fv - frame_w),
              (fu - frame_w, fu, -fv + frame_w, fv - frame_w)]
    return np.array(rects)


def relief_object(seed: int = 0) -> pv.PolyData:
    """Raised letters "STELA" in a raised frame on a cylinder patch (a seal-like object), open.

    The base is a cylinder of radius 80 mm about the y axis, 80 x 60 mm (arc length u across,
    v along the axis), meshed on a 0.4 mm (u, v) grid (201 x 151 vertices). The design is a set
    of disjoint rectangles (5 x 7 block letters of 2.4 mm cells, 12 x 16.8 mm each; a 74 x 54 mm
    frame 2 mm wide), blurred by a Gaussian of σ = 0.5 mm for sloped walls (exact:
    ``B = Σ ¼ [erf((u-u0)/√2σ) - erf((u-u1)/√2σ)] [erf((v-v0)/√2σ) - erf((v-v1)/√2σ)]``),
    raised by 1.5 mm along the cylinder normal: ``r = 80 + 1.5 B + roughness``; roughness
    0.03 mm RMS (5-20 mm wavelengths) is part of the base; then 0.02 mm iid scan noise along
    the normal. Normals point away from the axis (+z at the centre).

    Parameters
    ----------
    seed : int
        Seed of the roughness and the noise (the committed file uses 0).

    Returns
    -------
    pyvista.PolyData
        Point arrays ``true_height`` (float64 mm = 1.5 B, over the base) and
        ``true_relief_mask`` (uint8, B >= 0.5: the half-height contour, i.e. the design
        rectangles). Field data ``sample``, ``design_relief_height`` (1.5), ``base_radius`` (80),
        ``design_area`` (mm² of the design, measured along the base), ``design`` (JSON).
    """
    rng = np.random.default_rng(seed)
    Rc, hgt, sigma, h = 80.0, 1.5, 0.5, 0.4
    us = np.linspace(-40.0, 40.0, 201)
    vs = np.linspace(-30.0, 30.0, 151)
    U, Vv = np.meshgrid(us, vs, indexing="ij")
    rects = _relief_rectangles()
    s2 = np.sqrt(2.0) * sigma
    B = np.zeros_like(U)
    for u0, u1, v0, v1 in rects:  # one pass per rectangle over the whole grid
        B += 0.25 * ((erf((U - u0) / s2) - erf((U - u1) / s2))
                     * (erf((Vv - v0) / s2) - erf((Vv - v1) / s2)))
    rough = _roughness(U.shape, h, rng, rms=0.03, wavelengths=(20.0, 10.0, 5.0))
    r = Rc + hgt * B + rough + rng.normal(0.0, 0.02, size=U.shape)
    ang = U / Rc
    P = np.stack([r * np.sin(ang), Vv, r * np.cos(ang) - Rc], -1)
    V, F = _patch(P)
    mesh = _polydata(V, F, "")
    mesh.field_data.pop(_names.FIXTURE, None)
    mesh.point_data[_names.TRUE_HEIGHT] = (hgt * B).ravel()
    mesh.point_data[_names.RELIEF_MASK_TRUE] = (B >= 0.5).ravel().astype(np.uint8)
    area = float(((rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])).sum())
    mesh.field_data[_names.SAMPLE] = np.array(["relief"])
    mesh.field_data[UNIT_FIELD] = np.array(["mm"])
    mesh.field_data[_names.DESIGN_RELIEF_HEIGHT] = np.array([hgt])
    mesh.field_data[_names.CYLINDER_RADIUS] = np.array([Rc])
    mesh.field_data[_names.DESIGN_AREA] = np.array([area])
    mesh.field_data[_names.DESIGN] = _json({
        "seed": seed, "text": "STELA", "cell_mm": 2.4, "frame_mm": [74.0, 54.0],
        "frame_width_mm": 2.0, "wall_sigma_mm": sigma, "base": "cylinder about y",
        "base_radius_mm": Rc, "patch_mm": [80.0, 60.0], "spacing_mm": h,
        "roughness_rms_mm": 0.03, "scan_noise_mm": 0.02})
    return mesh


# --------------------------------------------------------------------------------------------
# sherd
# --------------------------------------------------------------------------------------------

def _random_rotation(rng) -> np.ndarray:
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    return np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                     [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                     [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])


def _wiggle(rng, t, amp):
    k = np.arange(1, 4)
    ph = rng.uniform(0, 2 * np.pi, 3)
    a = rng.normal(0, 1, 3) / k
    return amp * (np.sin(np.pi * np.outer(t, k) * 1.5 + ph) @ a) / np.abs(a).sum()


def sherd(seed: int = 0) -> pv.PolyData:
    """A closed fragment of an axially symmetric vessel, under a random rigid motion.

    Vessel frame: axis = z, outer profile ρ(z) = 50 + 10 sin(z/20) mm, inner surface
    ρ(z) - 6 mm (wall 6 mm, radial), 0 <= z <= 60 mm, angles 0 to π/2 (25 % of the
    circumference). The fracture outline wiggles by up to ~0.06 rad and ~2.5 mm (smooth random
    curves), the four fracture facets join the outer and inner outlines with flat-ruled strips.
    Outer and inner faces on a ~0.5 mm grid, facets every ~0.5 mm across the wall. Then a
    random rotation and a translation of up to ±100 mm, then 0.05 mm iid noise along the
    vertex normals. Closed, outward oriented.

    Parameters
    ----------
    seed : int
        Seed of the roughness and the noise (the committed file uses 0).

    Returns
    -------
    pyvista.PolyData
        Field data (after the motion): ``axis_point`` (3,) the image of the vessel-frame origin
        (z = 0 on the axis), ``axis_direction`` (3,) unit, pointing to increasing profile z;
        ``profile_z`` and ``profile_r`` (121 samples of the outer profile, z from
        ``axis_point`` along ``axis_direction``); ``wall_thickness`` (6), ``rotation`` (3, 3)
        and ``translation`` (3,) of the motion x' = R x + t; ``sample``, ``design`` (JSON).
        Point array ``outer`` (uint8, 1 on the outer surface).
    """
    rng = np.random.default_rng(seed)
    ns, nt, nw = 158, 121, 13     # angle steps (~0.5 mm at r = 50), z steps, wall layers
    s = np.linspace(0.0, 1.0, ns)
    t = np.linspace(0.0, 1.0, nt)
    w = np.linspace(0.0, 1.0, nw)  # 0 = outer, 1 = inner
    th0 = _wiggle(rng, t, 0.06)
    th1 = np.pi / 2 + _wiggle(rng, t, 0.06)
    z0 = _wiggle(rng, s, 2.5) + 2.5
    z1 = 57.5 + _wiggle(rng, s, 2.5)
    S, T, W = np.meshgrid(s, t, w, indexing="ij")
    TH = th0[None, :, None] + S * (th1 - th0)[None, :, None]
    Z = z0[:, None, None] + T * (z1 - z0)[:, None, None]
    RHO = 50.0 + 10.0 * np.sin(Z / 20.0) - 6.0 * W
    L = np.stack([RHO * np.cos(TH), RHO * np.sin(TH), Z], -1)  # one lattice: shared faces weld
    mid = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0])
    pieces = []
    for P, out in ((L[:, :, 0], mid), (L[:, :, -1], -mid),
                   (L[0, :, :], (np.sin(th0[nt // 2]), -np.cos(th0[nt // 2]), 0.0)),
                   (L[-1, :, :], (-np.sin(th1[nt // 2]), np.cos(th1[nt // 2]), 0.0)),
                   (L[:, 0, :], (0, 0, -1)), (L[:, -1, :], (0, 0, 1))):
        Vp, Fp = _patch(np.ascontiguousarray(P))
        pieces.append((Vp, _orient(Vp, Fp, out)))
    V, F, kept = _assemble(pieces)
    outer = np.zeros(len(V), dtype=np.uint8)
    outer[: ns * nt] = 1  # the outer piece comes first and keeps its indices
    Rm = _random_rotation(rng)
    tr = rng.uniform(-100.0, 100.0, 3)
    V = V @ Rm.T + tr
    from stelaevis._core.meshutil import vertex_normals

    V = V + vertex_normals(V, F) * rng.normal(0.0, 0.05, size=len(V))[:, None]
    mesh = _polydata(V, F, "")
    mesh.field_data.pop(_names.FIXTURE, None)
    mesh.point_data["outer"] = outer
    pz = np.linspace(0.0, 60.0, 121)
    mesh.field_data[_names.SAMPLE] = np.array(["sherd"])
    mesh.field_data[UNIT_FIELD] = np.array(["mm"])
    mesh.field_data[_names.AXIS_POINT] = tr.copy()
    mesh.field_data[_names.AXIS_DIRECTION] = Rm[:, 2].copy()
    mesh.field_data[_names.PROFILE_Z] = pz
    mesh.field_data[_names.PROFILE_R] = 50.0 + 10.0 * np.sin(pz / 20.0)
    mesh.field_data[_names.WALL_THICKNESS] = np.array([6.0])
    mesh.field_data[_names.ROTATION] = Rm
    mesh.field_data[_names.TRANSLATION] = tr
    mesh.field_data[_names.DESIGN] = _json({
        "seed": seed, "profile": "rho(z) = 50 + 10 sin(z/20) mm", "z_mm": [0, 60],
        "angle": "0 to pi/2 (25 %)", "wall_mm": 6.0, "noise_mm": 0.05,
        "outline_wiggle": {"angle_rad": 0.06, "z_mm": 2.5}})
    return mesh


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------

def build(name: str, seed: int = 0) -> pv.PolyData:
    """Generate a sample in memory.

    Parameters
    ----------
    name : str
        A sample name (see :data:`FILES`).
    seed : int
        Seed of its random parts (the committed files use 0).

    Returns
    -------
    pyvista.PolyData
        The sample (:func:`stela`, :func:`relief_object` or :func:`sherd`).

    Raises
    ------
    InvalidParameterError
        Unknown sample.
    """
    makers = {"stela_closed": lambda: stela("closed", seed),
              "stela_open": lambda: stela("open", seed),
              "relief": lambda: relief_object(seed), "sherd": lambda: sherd(seed)}
    if name not in makers:
        raise InvalidParameterError(f"unknown sample {name!r}: use one of {', '.join(FILES)}")
    return makers[name]()


def write_sample(mesh: pv.PolyData, filename: str | os.PathLike, *,
                 overwrite: bool = False) -> str:
    """Write a sample as binary, LZMA-compressed VTP (float64, all arrays kept).

    Parameters
    ----------
    mesh : pyvista.PolyData
        The sample.
    filename : str or os.PathLike
        A ``.vtp`` file (another extension goes through :func:`stelaevis.write`).
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    str
        The path written (atomically).

    Raises
    ------
    MeshFileError
        The file exists and ``overwrite`` is False.
    InvalidParameterError
        Not ``.vtp`` and :mod:`stelaevis.io.files` is not available.
    """
    filename = os.fspath(filename)
    if os.path.exists(filename) and not overwrite:
        from stelaevis._core.errors import MeshFileError

        raise MeshFileError(filename, "already exists; refusing to overwrite it",
                            "choose another name, or pass overwrite=True (--overwrite)")
    if not filename.lower().endswith(".vtp"):
        try:
            from stelaevis.io.files import write
        except ImportError as exc:
            raise InvalidParameterError("only .vtp can be written without stelaevis.io.files") \
                from exc
        return write(mesh, filename, overwrite=overwrite)
    from stelaevis._core.fileutil import atomic_write

    return atomic_write(filename, lambda tmp: mesh.save(tmp, binary=True, compression="lzma"))


def regenerate(folder: str | os.PathLike | None = None, *,
               which: Iterable[str] | None = None,
               progress: Callable[[str], object] | None = None) -> list[str]:
    """Rewrite the sample files from the generator.

    Parameters
    ----------
    folder : str or os.PathLike, optional
        Where to write them (default: the committed ones in ``sample_data/``).
    which : iterable of str, optional
        The samples to write (default: all).
    progress : callable, optional
        Called with each sample's name before it is built.

    Returns
    -------
    list of str
        The files written.

    Raises
    ------
    InvalidParameterError
        An unknown sample name.
    """
    folder = Path(folder) if folder is not None else SAMPLE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in which or FILES:
        if progress:
            progress(name)
        if name not in FILES:
            raise InvalidParameterError(f"unknown sample {name!r}: use one of {', '.join(FILES)}")
        out.append(write_sample(build(name), folder / FILES[name], overwrite=True))
    return out


def _read_plain(p) -> pv.PolyData:
    """Read a sample file exactly as stored (no unit handling, no source record)."""
    return pv.read(str(p))


def _largest(x: np.ndarray, y: np.ndarray) -> float:
    """Largest ``|x - y|`` (0 for empty arrays; inf where only one side is NaN)."""
    if x.size == 0:
        return 0.0
    d = np.abs(x - y)
    both_nan = np.isnan(x) & np.isnan(y)
    return float(np.where(both_nan, 0.0, np.nan_to_num(d, nan=np.inf)).max())


def compare(a: pv.PolyData, b: pv.PolyData, *, exact: bool = False,
            atol: float = POINT_ATOL, rtol: float = ARRAY_RTOL,
            largest: dict | None = None) -> list[str]:
    """Differences between two sample meshes: points, faces, point/cell/field arrays.

    Faces, integer and boolean arrays and strings must be equal; points within ``atol`` mm;
    float arrays within ``rtol`` times their largest magnitude (``|a - b| <= rtol * max |b|``;
    NaN matches NaN). ``exact=True`` compares everything bit for bit (``np.array_equal``): true
    for files written and read on one machine, not across CPUs (see :data:`POINT_ATOL`).
    dtypes and shapes must always agree. The reader's source record is ignored.

    Parameters
    ----------
    a, b : pyvista.PolyData
        The meshes (``b`` is the reference: the committed file).
    exact : bool
        Bit for bit instead of within the tolerances.
    atol, rtol : float
        Tolerances on coordinates (mm) and on float arrays (relative).
    largest : dict, optional
        Filled with the largest absolute difference of the points (key ``"points"``) and of
        every float array compared (keys like ``"point array 'true_depth'"``).

    Returns
    -------
    list of str
        Empty when the meshes agree.
    """
    from stelaevis._core.provenance import SOURCE_KEY

    if exact:
        atol = rtol = 0.0
    largest = {} if largest is None else largest
    diffs = []
    pa, pb = np.asarray(a.points), np.asarray(b.points)
    if pa.dtype != pb.dtype or pa.shape != pb.shape:
        diffs.append(f"points differ: {pa.dtype}{pa.shape} vs {pb.dtype}{pb.shape}")
    else:
        largest["points"] = dp = _largest(pa, pb)
        if not (np.array_equal(pa, pb) if exact else dp <= atol):
            diffs.append(f"points differ by up to {dp:.3g} mm"
                         + ("" if exact else f" (tolerance {atol:g} mm)"))
    if not np.array_equal(np.asarray(a.faces), np.asarray(b.faces)):
        diffs.append("faces differ")
    for kind, da, db in (("point", a.point_data, b.point_data), ("cell", a.cell_data, b.cell_data),
                         ("field", a.field_data, b.field_data)):
        ka = set(da.keys()) - {SOURCE_KEY}
        kb = set(db.keys()) - {SOURCE_KEY}
        if ka != kb:
            diffs.append(f"{kind} arrays differ: {sorted(ka ^ kb)}")
        for k in sorted(ka & kb):
            x, y = np.asarray(da[k]), np.asarray(db[k])
            label = f"{kind} array {k!r}"
            if x.dtype != y.dtype or x.shape != y.shape:
                diffs.append(f"{label} differs: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
            elif not np.issubdtype(x.dtype, np.floating):
                if not np.array_equal(x, y):
                    diffs.append(f"{label} differs")
            else:
                largest[label] = d = _largest(x, y)
                scale = float(np.nanmax(np.abs(y))) if np.isfinite(y).any() else 0.0
                if exact and not np.array_equal(x, y, equal_nan=True):
                    diffs.append(f"{label} differs by up to {d:.3g}")
                elif not exact and not d <= rtol * scale:
                    diffs.append(f"{label} differs by up to {d:.3g} (tolerance {rtol:g} x "
                                 f"{scale:.3g})")
    return diffs


def check(folder: str | os.PathLike | None = None, *, which: Iterable[str] | None = None,
          progress: Callable[[str], object] | None = None, exact: bool = False,
          largest: dict | None = None) -> dict[str, list[str]]:
    """Regenerate every sample and compare it with the committed file read back.

    The comparison is :func:`compare`'s: within :data:`POINT_ATOL` / :data:`ARRAY_RTOL`, or
    bit for bit with ``exact=True`` (which holds only on the machine that wrote the files). It
    is with the generator's in-memory mesh, so it also catches anything the file format would
    lose.

    Parameters
    ----------
    folder : str or os.PathLike, optional
        The folder of the files (default: ``sample_data/``).
    which : iterable of str, optional
        The samples to check (default: all).
    progress : callable, optional
        Called with each sample's name before it is checked.
    exact : bool
        Bit for bit instead of within the tolerances.
    largest : dict, optional
        Filled with ``{name: {what: largest absolute difference}}``.

    Returns
    -------
    dict of str to list of str
        ``{name: [differences]}``: empty lists when everything matches; a missing committed file
        is reported as a difference.
    """
    folder = Path(folder) if folder is not None else SAMPLE_DIR
    result = {}
    for name in which or FILES:
        if progress:
            progress(name)
        committed = folder / FILES[name]
        if not committed.is_file():
            result[name] = [f"{committed} is missing"]
            continue
        found = {}
        result[name] = compare(build(name), _read_plain(committed), exact=exact, largest=found)
        if largest is not None:
            largest[name] = found
    return result
