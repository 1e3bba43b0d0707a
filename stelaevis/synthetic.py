"""Analytic test fixtures in millimetres: planes, dimples, grooves, slots, steps, boxes, spheres.

Every fixture is deterministic (seeded through :func:`numpy.random.default_rng`), triangulated,
consistently oriented OUTWARD (face normals point to the air side; for a plane, +z) and built on
regular grids of a chosen spacing, so analytic values (ALGORITHMS.md §D) can be checked exactly.
Known quantities are stored in the field data under the parameter's name (``R``, ``depth``,
...) and the name of the fixture under :data:`stelaevis._core.names.FIXTURE` (``"fixture"``).

Open-mesh helpers turn a fixture into the cases a scan really gives: :func:`punch_holes`
(photogrammetry holes) and :func:`slab` (the closed solid under an open height-field patch), so
a test can compare the open and the closed version of the same feature vertex by vertex
(:func:`slab` keeps the patch's vertices first, in the same order).

Vertices lie exactly on the analytic surface before noise; faces are chords of curved surfaces,
so a face deviates from the surface by about ``h² / (8 R)`` for spacing ``h`` and curvature
radius ``R``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pyvista as pv
from numpy.typing import ArrayLike
from scipy.spatial import Delaunay

from stelaevis._core import names as N
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.meshutil import boundary_edges, face_normals, triangles, vertex_normals

#: point array: index of each vertex in the mesh it was cut from (:func:`punch_holes`)
SOURCE_INDEX = "source_index"
#: point array: uint8 1 = vertex of the original open patch (:func:`slab`)
SLAB_TOP = "slab_top"

__all__ = [
    "SLAB_TOP",
    "SOURCE_INDEX",
    "box",
    "carved_block",
    "carved_block_pair",
    "cylinder",
    "dimple",
    "gaussian_groove",
    "height_field",
    "rounded_rectangle",
    "open_scan",
    "plane",
    "punch_holes",
    "raised_square",
    "remove_base",
    "slab",
    "slot",
    "smoothed_step",
    "sphere",
    "v_groove",
]


# --------------------------------------------------------------------------------------------
# small builders (numpy in, numpy out)
# --------------------------------------------------------------------------------------------

def _check_positive(**kw) -> None:
    for name, value in kw.items():
        if not np.isfinite(value) or value <= 0:
            raise InvalidParameterError(f"{name} must be a positive length in mm, got {value!r}")


def _pair(size) -> tuple[float, float]:
    if np.ndim(size) == 0:
        return float(size), float(size)
    sx, sy = size
    return float(sx), float(sy)


def _knots(lo: float, hi: float, spacing: float, breaks: Sequence[float] = ()) -> np.ndarray:
    """Sorted 1-D grid from lo to hi, every ~spacing, containing every break point exactly."""
    pts = sorted({float(lo), float(hi), *(float(b) for b in breaks if lo < b < hi)})
    out = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, int(round((b - a) / spacing)))
        seg = np.linspace(a, b, n + 1)
        out.append(seg[:-1])
    out.append(np.array([pts[-1]]))
    return np.concatenate(out)


def _patch(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a structured (nu, nv, 3) grid of points with alternating diagonals.

    Faces are counter-clockwise in the (u, v) parameter plane, so their normals point along
    ``dP/du x dP/dv``. The diagonal alternates in a checkerboard to avoid directional bias.
    """
    nu, nv = P.shape[:2]
    idx = np.arange(nu * nv).reshape(nu, nv)
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
    even = ((i + j) % 2 == 0).ravel()
    a, b, c, d = a.ravel(), b.ravel(), c.ravel(), d.ravel()
    t1 = np.where(even[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    t2 = np.where(even[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    F = np.empty((2 * len(a), 3), dtype=np.int64)
    F[0::2], F[1::2] = t1, t2
    return P.reshape(-1, 3).astype(np.float64), F


def _zipper(ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Triangulate the strip between two rows of points.

    Triangulate the strip between row A (params ta) and row B (params tb), both sorted and
    sharing their first and last parameter. Indices: A = 0..na-1, B = na..na+nb-1.

    Faces are counter-clockwise when A lies above B (v up) and t grows to the right.
    """
    na, nb = len(ta), len(tb)
    # each step advances A or B: merge the remaining parameters, A first on ties
    steps_t = np.concatenate([ta[1:], tb[1:]])
    steps_is_a = np.concatenate([np.ones(na - 1, bool), np.zeros(nb - 1, bool)])
    order = np.lexsort((~steps_is_a, steps_t))
    is_a = steps_is_a[order]
    ia = np.concatenate([[0], np.cumsum(is_a)])[:-1]     # A index before the step
    ib = np.concatenate([[0], np.cumsum(~is_a)])[:-1]    # B index before the step
    Fa = np.stack([ia + 1, ia, na + ib], 1)              # A advances: (a+1, a, b)
    Fb = np.stack([na + ib, na + ib + 1, ia], 1)         # B advances: (b, b+1, a)
    return np.where(is_a[:, None], Fa, Fb).astype(np.int64)


def _orient(V: np.ndarray, F: np.ndarray, outward: Sequence[float]) -> np.ndarray:
    """Flip all faces of a piece if its total area vector points against ``outward``."""
    s = face_normals(V, F, unit=False).sum(axis=0) @ np.asarray(outward, dtype=float)
    return F[:, ::-1].copy() if s < 0 else F


def _assemble(pieces: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray,
                                                                          np.ndarray]:
    """Concatenate pieces, weld vertices with bit-identical coordinates, drop unused vertices.

    Vertices keep the order of their first occurrence, so a piece given first keeps its indices
    (when it has no duplicates of its own). Returns ``(V, F, kept)`` with ``kept`` the indices of
    the surviving vertices in the concatenated array.
    """
    Vs, Fs, off = [], [], 0
    for V, F in pieces:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    V = np.concatenate(Vs)
    F = np.concatenate(Fs)
    V = V + 0.0  # turn -0.0 into 0.0 so that equal coordinates weld
    _, first, inv = np.unique(V, axis=0, return_index=True, return_inverse=True)
    F = first[inv.ravel()][F]
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    new = np.cumsum(used) - 1
    F = new[F]
    bad = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    return V[used], F[~bad], np.flatnonzero(used)


def _polydata(V: np.ndarray, F: np.ndarray, fixture: str, **field) -> pv.PolyData:
    faces = np.hstack([np.full((len(F), 1), 3, dtype=np.int64), F]).ravel()
    mesh = pv.PolyData(np.ascontiguousarray(V, dtype=np.float64), faces)
    mesh.field_data[N.FIXTURE] = np.array([fixture])
    for k, v in field.items():
        mesh.field_data[k] = np.atleast_1d(np.asarray(v, dtype=np.float64))
    return mesh


def _known(mesh: pv.PolyData, fixture: str, **values: float) -> pv.PolyData:
    """Name a height-field fixture and store its known quantities under their own names."""
    mesh.field_data[N.FIXTURE] = np.array([fixture])
    for k, v in values.items():
        mesh.field_data[k] = [float(v)]
    return mesh


def _noise_along_normals(V, F, noise, seed, *, normals=None):
    if noise <= 0:
        return V
    rng = np.random.default_rng(seed)
    n = vertex_normals(V, F) if normals is None else normals
    return V + n * rng.normal(0.0, noise, size=len(V))[:, None]


def _disc(R: float, n_rim: int, spacing: float, z: float, theta0: float = 0.0):
    """Flat disc of radius R at height z.

    Concentric rings, rim = n_rim points at angles theta0 + 2πk/n_rim exactly (as the cylinder's
    side computes them).
    """
    th = theta0 + 2 * np.pi * np.arange(n_rim) / n_rim
    rim = np.stack([R * np.cos(th), R * np.sin(th)], 1)
    K = max(1, int(round(R / spacing)))
    pts = [np.zeros((1, 2))]
    for k in range(1, K):
        r = R * k / K
        m = max(6, int(round(2 * np.pi * r / spacing)))
        a = 2 * np.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        pts.append(np.stack([r * np.cos(a), r * np.sin(a)], 1))
    pts.append(rim)
    P = np.concatenate(pts)
    F = _delaunay(P)
    V = np.column_stack([P, np.full(len(P), z)])
    return V, F


def _delaunay(P2: np.ndarray) -> np.ndarray:
    tri = Delaunay(P2)
    F = tri.simplices.astype(np.int64)
    # make every triangle counter-clockwise in the plane
    a, b, c = P2[F[:, 0]], P2[F[:, 1]], P2[F[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    F[cross < 0] = F[cross < 0][:, ::-1]
    if len(np.unique(F)) != len(P2):
        raise RuntimeError("internal: a fixture vertex was left out of the triangulation")
    return F


# --------------------------------------------------------------------------------------------
# open height-field patches
# --------------------------------------------------------------------------------------------

def height_field(fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 size: float | tuple[float, float] = (100.0, 100.0), spacing: float = 0.5, *,
                 noise: float = 0.0, seed: int = 0, center: bool = True,
                 breaks_x: Sequence[float] = (), breaks_y: Sequence[float] = ()
                 ) -> pv.PolyData:
    """Open patch z = fn(x, y) on a regular grid, triangulated with alternating diagonals.

    Parameters
    ----------
    fn : callable
        Vectorised ``fn(x, y) -> z`` (mm).
    size : float or (float, float)
        Extent in x and y, mm.
    spacing : float
        Grid step, mm (adjusted so that the extent is a whole number of steps; the step used
        is stored in ``field_data["spacing"]``).
    noise : float
        Standard deviation (mm) of iid Gaussian noise added to z.
    seed : int
        Seed of the noise.
    center : bool
        x, y centred on 0 (else they start at 0).
    breaks_x, breaks_y : sequence of float
        Coordinates that must be grid lines exactly (kinks of the surface).

    Returns
    -------
    pyvista.PolyData
        Point arrays none; field data ``spacing``, ``size``, ``noise``, ``fixture``. Normals +z.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise.
    """
    sx, sy = _pair(size)
    _check_positive(size_x=sx, size_y=sy, spacing=spacing)
    if noise < 0:
        raise InvalidParameterError(f"noise must be >= 0 mm, got {noise}")
    x0, y0 = (-sx / 2, -sy / 2) if center else (0.0, 0.0)
    xs = _knots(x0, x0 + sx, spacing, breaks_x)
    ys = _knots(y0, y0 + sy, spacing, breaks_y)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Z = np.asarray(fn(X, Y), dtype=np.float64) + np.zeros_like(X)
    if noise > 0:
        Z = Z + np.random.default_rng(seed).normal(0.0, noise, size=Z.shape)
    V, F = _patch(np.stack([X, Y, Z], axis=-1))
    return _polydata(V, F, "height_field", spacing=sx / (len(xs) - 1), size=[sx, sy],
                     noise=noise)


def plane(size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
          noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Flat open square z = 0 (mm), normals +z; see :func:`height_field`.

    Parameters
    ----------
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (on z).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise.
    """
    m = height_field(lambda x, y: np.zeros_like(x), size, spacing, noise=noise, seed=seed)
    _known(m, "plane")
    return m


def gaussian_groove(depth: float = 1.0, sigma: float = 2.0, *,
                    size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
                    noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Straight groove along y: z = -depth · exp(-x² / (2 sigma²)).

    Its inflection lines (demarcating curves, ALGORITHMS.md §B2) are at x = ±sigma.
    Field data: ``depth``, ``sigma``.

    Parameters
    ----------
    depth : float
        Depth of the groove, mm.
    sigma : float
        Width parameter σ, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (on z).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise.
    """
    _check_positive(depth=depth, sigma=sigma)
    m = height_field(lambda x, y: -depth * np.exp(-x * x / (2 * sigma * sigma)), size, spacing,
                     noise=noise, seed=seed, breaks_x=(-sigma, 0.0, sigma))
    return _known(m, "gaussian_groove", depth=depth, sigma=sigma)


def smoothed_step(h: float = 1.0, s: float = 1.0, *,
                  size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
                  noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Step along y: z = h · sigmoid(x / s) = h / (1 + exp(-x / s)); inflection at x = 0.

    Field data: ``h``, ``s``.

    Parameters
    ----------
    h : float
        Height of the step, mm.
    s : float
        Width of the sigmoid, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (on z).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise.
    """
    _check_positive(h=h, s=s)
    m = height_field(lambda x, y: h / (1.0 + np.exp(-x / s)), size, spacing, noise=noise,
                     seed=seed, breaks_x=(0.0,))
    return _known(m, "smoothed_step", h=h, s=s)


def v_groove(w: float = 4.0, d: float = 1.0, length: float = 60.0, *,
             size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
             noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Straight V-groove along y, centred: width ``w`` at the surface, depth ``d``.

    z = -d · clip(min(1 - 2|x|/w, 1 - 2(|y| - (L - w)/2)/w), 0, 1): the cross-section is a V
    over |y| <= (L - w)/2 and the two ends are sloped like the sides (pyramidal), so the groove
    is exactly ``length`` long at the surface. Grid lines lie on every kink.

    Field data: ``w``, ``d``, ``length``, ``volume`` = d·w·(L - w)/2 + d·w²/3 (mm³, exact for
    the continuous surface; the grid surface is exact too when the kinks are grid lines).

    Parameters
    ----------
    w : float
        Width at the surface, mm.
    d : float
        Depth, mm.
    length : float
        Length at the surface, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (on z).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise, or ``length`` below ``w``.
    """
    _check_positive(w=w, d=d, length=length)
    if length < w:
        raise InvalidParameterError(f"length ({length} mm) must be >= w ({w} mm)")
    a = (length - w) / 2

    def fn(x, y):
        c = np.minimum(1 - 2 * np.abs(x) / w, 1 - 2 * (np.abs(y) - a) / w)
        return -d * np.clip(c, 0.0, 1.0)

    m = height_field(fn, size, spacing, noise=noise, seed=seed,
                     breaks_x=(-w / 2, 0.0, w / 2),
                     breaks_y=(-length / 2, -a, a, length / 2))
    return _known(m, "v_groove", w=w, d=d, length=length,
                  volume=d * w * (length - w) / 2 + d * w * w / 3)


def raised_square(side: float = 20.0, h: float = 1.0, wall: float = 0.5, *,
                  size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
                  noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Square relief of height ``h`` on a flat base, with sigmoid walls.

    z = h · S(x) · S(y),  S(t) = 1 / (1 + exp((|t| - side/2) / wall)); the half-height contour
    runs along the design square's sides.

    Point arrays: ``true_height`` (= z before noise, mm) and ``true_relief_mask`` (uint8 1 inside
    the design square |x|, |y| <= side/2; area side²). Field data ``side``, ``h``, ``wall``.

    Parameters
    ----------
    side : float
        Side of the design square, mm.
    h : float
        Height of the relief, mm.
    wall : float
        Width of the sigmoid walls, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (on z).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or negative noise.
    """
    _check_positive(side=side, h=h, wall=wall)

    def S(t):
        return 1.0 / (1.0 + np.exp((np.abs(t) - side / 2) / wall))

    m = height_field(lambda x, y: h * S(x) * S(y), size, spacing, noise=noise, seed=seed,
                     breaks_x=(-side / 2, side / 2), breaks_y=(-side / 2, side / 2))
    P = np.asarray(m.points)
    m.point_data[N.TRUE_HEIGHT] = h * S(P[:, 0]) * S(P[:, 1])
    inside = (np.abs(P[:, 0]) <= side / 2) & (np.abs(P[:, 1]) <= side / 2)
    m.point_data[N.RELIEF_MASK_TRUE] = inside.astype(np.uint8)
    return _known(m, "raised_square", side=side, h=h, wall=wall)


def dimple(R: float = 5.0, size: float | tuple[float, float] = 40.0, spacing: float = 0.25,
           *, noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Plane z = 0 with a hemispherical cavity of radius ``R`` centred at the origin.

    The cavity is meshed in rings of constant colatitude (geodesic step ≈ ``spacing``), with a
    single vertex exactly at the bottom (0, 0, -R) and a rim ring exactly on the circle
    x² + y² = R², z = 0, where it meets the grid of the plane (grid vertices closer than
    0.3·spacing to the circle are dropped). Every cavity vertex satisfies
    x² + y² + z² = R² to round-off; faces are chords, at most ≈ spacing²/(8R) inside the
    sphere (0.0016 mm for the defaults). Noise (mm, iid Gaussian) is along the vertex normals.

    Field data: ``R``, ``spacing``, ``volume`` = (2/3)πR³ (the cavity), ``fixture``.

    Parameters
    ----------
    R : float
        Radius of the cavity, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (along the vertex normals).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or a patch too small for the cavity.
    """
    _check_positive(R=R, spacing=spacing)
    sx, sy = _pair(size)
    if min(sx, sy) / 2 < R + 2 * spacing:
        raise InvalidParameterError(f"size {size} mm too small for a dimple of radius {R} mm")
    # rim and cavity rings (colatitude phi from the bottom)
    n_rim = max(8, int(round(2 * np.pi * R / spacing)))
    K = max(2, int(round(0.5 * np.pi * R / spacing)))
    rings_xyz, rings_map = [np.array([[0.0, 0.0, -R]])], [np.zeros((1, 2))]
    for k in range(1, K + 1):
        phi = 0.5 * np.pi * k / K
        m = n_rim if k == K else max(6, int(round(2 * np.pi * R * np.sin(phi) / spacing)))
        psi = 2 * np.pi * (np.arange(m) + (0.0 if k == K else 0.5 * (k % 2))) / m
        r = R if k == K else R * np.sin(phi)
        z = 0.0 if k == K else -R * np.cos(phi)
        rings_xyz.append(np.column_stack([r * np.cos(psi), r * np.sin(psi), np.full(m, z)]))
        rho = R * k / K  # azimuthal-equidistant map of the hemisphere onto the disc
        rings_map.append(np.column_stack([rho * np.cos(psi), rho * np.sin(psi)]))
    cav = np.concatenate(rings_xyz)
    cav_map = np.concatenate(rings_map)
    F_cav = _delaunay(cav_map)
    rim = rings_xyz[-1]
    # plane outside the rim: grid points beyond R + 0.3 spacing, plus the rim, Delaunay in xy
    xs = _knots(-sx / 2, sx / 2, spacing)
    ys = _knots(-sy / 2, sy / 2, spacing)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    G = np.column_stack([X.ravel(), Y.ravel()])
    G = G[np.hypot(G[:, 0], G[:, 1]) > R + 0.3 * spacing]
    P2 = np.concatenate([G, rim[:, :2]])
    F_out = _delaunay(P2)
    is_rim = np.arange(len(P2)) >= len(G)
    F_out = F_out[~is_rim[F_out].all(axis=1)]  # triangles of rim points only fill the cavity
    V_out = np.column_stack([P2, np.zeros(len(P2))])
    V_out[len(G):] = rim  # bit-identical rim coordinates in both pieces
    V, F, _ = _assemble([(V_out, F_out), (cav, F_cav)])
    if noise > 0:
        V = _noise_along_normals(V, F, noise, seed)
    return _polydata(V, F, "dimple", R=R, spacing=spacing, size=[sx, sy], noise=noise,
                     volume=2.0 / 3.0 * np.pi * R**3)


def slot(w: float = 2.0, d: float = 1.0, length: float = 60.0, *,
         size: float | tuple[float, float] = 100.0, spacing: float = 0.5,
         noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Plane z = 0 with a rectangular slot |x| <= w/2, |y| <= length/2, depth ``d``.

    The walls are real vertical faces (x = ±w/2 and y = ±length/2 for -d <= z <= 0), meshed with
    rows every ~spacing; the rim vertices (z = 0) and the floor-edge vertices (z = -d) share
    their x, y, which a height field cannot represent. Noise (mm) is along the vertex normals.

    Field data: ``w``, ``d``, ``length``, ``volume`` = w·d·length.

    Parameters
    ----------
    w : float
        Width, mm.
    d : float
        Depth, mm.
    length : float
        Length, mm.
    size : float or (float, float)
        Extent of the patch in x and y, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (along the vertex normals).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive, or a patch too small for the slot.
    """
    _check_positive(w=w, d=d, length=length, spacing=spacing)
    sx, sy = _pair(size)
    if w >= sx or length >= sy:
        raise InvalidParameterError(f"slot {w} x {length} mm does not fit in size {size} mm")
    xs = _knots(-sx / 2, sx / 2, spacing, (-w / 2, w / 2))
    ys = _knots(-sy / 2, sy / 2, spacing, (-length / 2, length / 2))
    zs = _knots(-d, 0.0, spacing)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Vt, Ft = _patch(np.stack([X, Y, np.zeros_like(X)], -1))
    c = Vt[Ft].mean(axis=1)
    inside = (np.abs(c[:, 0]) < w / 2) & (np.abs(c[:, 1]) < length / 2)
    Ft = Ft[~inside]
    xi = xs[(xs >= -w / 2) & (xs <= w / 2)]
    yi = ys[(ys >= -length / 2) & (ys <= length / 2)]
    Xi, Yi = np.meshgrid(xi, yi, indexing="ij")
    floor = _patch(np.stack([Xi, Yi, np.full_like(Xi, -d)], -1))
    pieces = [(Vt, Ft), floor]
    for xw, out in ((-w / 2, (1, 0, 0)), (w / 2, (-1, 0, 0))):
        Yw, Zw = np.meshgrid(yi, zs, indexing="ij")
        Vw, Fw = _patch(np.stack([np.full_like(Yw, xw), Yw, Zw], -1))
        pieces.append((Vw, _orient(Vw, Fw, out)))
    for yw, out in ((-length / 2, (0, 1, 0)), (length / 2, (0, -1, 0))):
        Xw, Zw = np.meshgrid(xi, zs, indexing="ij")
        Vw, Fw = _patch(np.stack([Xw, np.full_like(Xw, yw), Zw], -1))
        pieces.append((Vw, _orient(Vw, Fw, out)))
    V, F, _ = _assemble(pieces)
    if noise > 0:
        V = _noise_along_normals(V, F, noise, seed)
    return _polydata(V, F, "slot", w=w, d=d, length=length, spacing=spacing, size=[sx, sy],
                     noise=noise, volume=w * d * length)


# --------------------------------------------------------------------------------------------
# closed solids
# --------------------------------------------------------------------------------------------

def box(size: tuple[float, float, float] = (40.0, 30.0, 20.0), spacing: float = 1.0, *,
        noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Closed axis-aligned box centred at the origin, faces outward, grid step ~spacing.

    Field data: ``size`` (3,), ``volume``.

    Parameters
    ----------
    size : (float, float, float)
        Edge lengths in x, y, z, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (along the vertex normals).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive.
    """
    sx, sy, sz = (float(s) for s in size)
    _check_positive(size_x=sx, size_y=sy, size_z=sz, spacing=spacing)
    k = [_knots(-s / 2, s / 2, spacing) for s in (sx, sy, sz)]
    pieces = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        U, W = np.meshgrid(k[u], k[v], indexing="ij")
        for sgn in (-1.0, 1.0):
            P = np.empty(U.shape + (3,))
            P[..., u], P[..., v] = U, W
            P[..., axis] = k[axis][-1] if sgn > 0 else k[axis][0]
            Vp, Fp = _patch(P)
            out = np.zeros(3)
            out[axis] = sgn
            pieces.append((Vp, _orient(Vp, Fp, out)))
    V, F, _ = _assemble(pieces)
    if noise > 0:
        V = _noise_along_normals(V, F, noise, seed)
    return _polydata(V, F, "box", size=[sx, sy, sz], spacing=spacing, noise=noise,
                     volume=sx * sy * sz)


def sphere(R: float = 10.0, spacing: float = 1.0, *, noise: float = 0.0,
           seed: int = 0) -> pv.PolyData:
    """Closed sphere of radius ``R`` centred at the origin.

    A geodesic (class I) subdivision of the icosahedron, every vertex projected exactly onto the
    sphere; near-uniform edges of ~spacing. Faces outward. Field data ``R``, ``volume`` = (4/3)πR³,
    ``area`` = 4πR².

    Parameters
    ----------
    R : float
        Radius, mm.
    spacing : float
        Grid step, mm.
    noise : float
        Standard deviation of iid Gaussian noise, mm (along the vertex normals).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive.
    """
    _check_positive(R=R, spacing=spacing)
    t = (1 + 5**0.5) / 2
    ico = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                    [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                   dtype=float)
    ico /= np.linalg.norm(ico, axis=1, keepdims=True)
    faces = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                      [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                      [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                      [8, 6, 7], [9, 8, 1]])
    # frequency n gives a mean edge of ~1.2 R / n after projection (measured)
    n = max(1, int(round(1.2 * R / spacing)))
    # barycentric lattice of one face: (i, j) with i + j <= n
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = ii + jj <= n
    ii, jj = ii[keep], jj[keep]
    lid = -np.ones((n + 1, n + 1), dtype=np.int64)
    lid[ii, jj] = np.arange(len(ii))
    tri = []
    for i in range(n):
        for j in range(n - i):
            tri.append([lid[i, j], lid[i + 1, j], lid[i, j + 1]])
            if i + j < n - 1:
                tri.append([lid[i + 1, j], lid[i + 1, j + 1], lid[i, j + 1]])
    tri = np.array(tri, dtype=np.int64)
    A, B, C = ico[faces[:, 0]], ico[faces[:, 1]], ico[faces[:, 2]]
    wa = (n - ii - jj) / n
    P = (wa[None, :, None] * A[:, None] + (ii / n)[None, :, None] * B[:, None]
         + (jj / n)[None, :, None] * C[:, None]).reshape(-1, 3)
    P = P / np.linalg.norm(P, axis=1, keepdims=True)
    F = (tri[None] + (np.arange(20) * len(ii))[:, None, None]).reshape(-1, 3)
    # weld the shared edges (equal up to round-off): snap to a 1e-9 lattice first
    key = np.round(P * 1e9).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    F = first[inv.ravel()][F]
    used = np.zeros(len(P), bool)
    used[F.ravel()] = True
    F = (np.cumsum(used) - 1)[F]
    V = R * P[used]
    if noise > 0:
        V = _noise_along_normals(V, F, noise, seed, normals=V / R)
    return _polydata(V, F, "sphere", R=R, spacing=spacing, noise=noise,
                     volume=4.0 / 3.0 * np.pi * R**3, area=4 * np.pi * R**2)


def cylinder(R: float = 10.0, height: float = 30.0, spacing: float = 1.0, *,
             capped: bool = True, noise: float = 0.0, seed: int = 0) -> pv.PolyData:
    """Cylinder of radius ``R`` about the z axis, 0 <= z <= height.

    Side vertices exactly on x² + y² = R². ``capped=True`` closes it with flat discs (closed,
    outward); ``capped=False`` is the open tube (normals pointing away from the axis).

    Field data ``R``, ``height``, ``volume`` = πR²·height.

    Parameters
    ----------
    R : float
        Radius, mm.
    height : float
        Height, mm.
    spacing : float
        Grid step, mm.
    capped : bool
        Close the tube with flat discs.
    noise : float
        Standard deviation of iid Gaussian noise, mm (along the vertex normals).
    seed : int
        Seed of the noise.

    Returns
    -------
    pyvista.PolyData
        The fixture, with its known quantities in field data.

    Raises
    ------
    InvalidParameterError
        A length that is not positive.
    """
    _check_positive(R=R, height=height, spacing=spacing)
    n = max(8, int(round(2 * np.pi * R / spacing)))
    th = 2 * np.pi * np.arange(n) / n
    zs = _knots(0.0, height, spacing)
    ring = np.column_stack([R * np.cos(th), R * np.sin(th)])
    ring = np.vstack([ring, ring[:1]])  # seam column bit-identical to the first
    T, Z = np.meshgrid(np.arange(n + 1), zs, indexing="ij")
    P = np.stack([ring[T, 0], ring[T, 1], Z], -1)
    Vs, Fs = _patch(P)  # u = angle, v = z: normals point away from the axis
    pieces = [(Vs, Fs)]
    if capped:
        for z, out in ((0.0, (0, 0, -1)), (float(zs[-1]), (0, 0, 1))):
            Vc, Fc = _disc(R, n, spacing, z)
            pieces.append((Vc, _orient(Vc, Fc, out)))
    V, F, _ = _assemble(pieces)
    if noise > 0:
        V = _noise_along_normals(V, F, noise, seed)
    return _polydata(V, F, "cylinder", R=R, height=height, spacing=spacing, noise=noise,
                     volume=np.pi * R * R * height)


# --------------------------------------------------------------------------------------------
# open-mesh helpers
# --------------------------------------------------------------------------------------------

def _copy_arrays(src: pv.PolyData, dst: pv.PolyData, point_index: np.ndarray | None,
                 cell_index: np.ndarray | None) -> None:
    for name in src.point_data.keys():
        a = np.asarray(src.point_data[name])
        if point_index is not None:
            dst.point_data[name] = a[point_index]
    for name in src.cell_data.keys():
        a = np.asarray(src.cell_data[name])
        if cell_index is not None:
            dst.cell_data[name] = a[cell_index]
    for name in src.field_data.keys():
        dst.field_data[name] = src.field_data[name]


def punch_holes(mesh: pv.PolyData, centers: ArrayLike, radius: float | ArrayLike
                ) -> pv.PolyData:
    """Remove the faces whose centroid lies within ``radius`` (mm) of any centre.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh.
    centers : array (k, 2) or (k, 3)
        Hole centres, mm. With two columns the distance is measured in the xy plane (a hole
        through a height field); with three, in 3-D.
    radius : float or array (k,)
        Hole radius per centre, mm.

    Returns
    -------
    pyvista.PolyData
        New mesh without the removed faces and their now unreferenced vertices. Point, cell
        and field arrays are carried over; point array ``source_index`` (int64) gives each
        vertex's index in ``mesh``.

    Raises
    ------
    InvalidParameterError
        ``centers`` without 2 or 3 columns, or a radius that is not positive.
    """
    V, F = triangles(mesh)
    C = np.atleast_2d(np.asarray(centers, dtype=float))
    if C.shape[1] not in (2, 3):
        raise InvalidParameterError(f"centers must have 2 or 3 columns, got shape {C.shape}")
    r = np.broadcast_to(np.asarray(radius, dtype=float), (len(C),))
    if (r <= 0).any():
        raise InvalidParameterError("hole radius must be > 0 mm")
    cen = V[F].mean(axis=1)[:, : C.shape[1]]
    remove = np.zeros(len(F), dtype=bool)
    for c, rr in zip(C, r, strict=True):  # one pass per hole, vectorised over faces
        remove |= ((cen - c) ** 2).sum(axis=1) <= rr * rr
    out = _keep_faces(mesh, V, F, ~remove)
    out.field_data[N.HOLE_CENTERS] = C
    out.field_data[N.HOLE_RADIUS] = np.asarray(r, dtype=float)
    return out


def remove_base(mesh: pv.PolyData, *, direction: Sequence[float] = (0.0, 0.0, -1.0),
                angle: float = 45.0, below: float | None = None) -> pv.PolyData:
    """Remove the "base" of a mesh.

    The faces whose normal is within ``angle`` degrees of ``direction`` (default: facing down), and,
    with ``below``, every face whose centroid has z < ``below`` (mm).

    ``remove_base(box())`` is a box without its bottom; ``remove_base(slab(patch, t),
    angle=95)`` gives the patch back (the vertical sides and the back removed), as a scan
    without its base would be. Arrays are carried over as in :func:`punch_holes`
    (``source_index`` = index in ``mesh``).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh.
    direction : (3,) array_like
        Outward normal of the base (default: down).
    angle : float
        Faces whose normal is within this angle of ``direction`` are removed, degrees.
    below : float, optional
        Also remove the faces whose centroid has z below this, mm.

    Returns
    -------
    pyvista.PolyData
        The mesh without those faces and their unreferenced vertices (arrays carried over,
        point array ``source_index``).

    Raises
    ------
    InvalidParameterError
        A zero ``direction``, an angle outside [0, 180] degrees, or nothing left.
    """
    V, F = triangles(mesh)
    d = np.asarray(direction, dtype=float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise InvalidParameterError(f"direction must be a non-zero 3-vector, got {direction!r}")
    if not 0 <= angle <= 180:
        raise InvalidParameterError(f"angle must be in [0, 180] degrees, got {angle}")
    n = face_normals(V, F)
    remove = n @ (d / np.linalg.norm(d)) >= np.cos(np.radians(angle))
    if below is not None:
        remove |= V[F][:, :, 2].mean(axis=1) < below
    return _keep_faces(mesh, V, F, ~remove)


def _keep_faces(mesh, V, F, keep):
    keep_f = np.flatnonzero(keep)
    Fk = F[keep_f]
    if len(Fk) == 0:
        raise InvalidParameterError("this would remove every face of the mesh")
    used = np.zeros(len(V), dtype=bool)
    used[Fk.ravel()] = True
    new = np.cumsum(used) - 1
    kept = np.flatnonzero(used)
    out = _polydata(V[kept], new[Fk], "")
    _copy_arrays(mesh, out, kept, keep_f)
    out.point_data[SOURCE_INDEX] = kept.astype(np.int64)
    return out


def slab(height_field_mesh: pv.PolyData, thickness: float, *, side_spacing: float | None = None,
         back_spacing: float | None = None, band: float | None = None) -> pv.PolyData:
    """Close an open patch with a rectangular xy outline into a solid slab.

    The top is the patch itself (its vertices come first, in the same order, so per-vertex
    values compare directly with the open patch); four vertical sides go down from the patch
    outline to a flat back at ``z = min(z_top) - thickness``; the back faces -z. The side walls
    are meshed at the patch's outline resolution for a band of ``band`` mm under the top, then
    zipped to a coarser grid of ``back_spacing`` mm that also meshes the back.

    Parameters
    ----------
    height_field_mesh : pyvista.PolyData
        Open patch, normals +z, whose boundary is the rectangle ``[xmin, xmax] x [ymin, ymax]``
        (e.g. any :func:`height_field` fixture, :func:`slot`, :func:`dimple`).
    thickness : float
        Distance from the lowest top vertex to the back, mm.
    side_spacing : float, optional
        Vertical step of the side band (default: the outline's median step).
    back_spacing : float, optional
        Grid step of the back and the lower sides (default: ``side_spacing``).
    band : float, optional
        Height of the fine band of the sides (default: ``min(thickness / 2, 5 side_spacing)``).

    Returns
    -------
    pyvista.PolyData
        Closed, outward-oriented solid. Point arrays of the patch are kept (zero on the new
        vertices) and ``slab_top`` (uint8) marks the patch's vertices.

    Raises
    ------
    InvalidMeshError
        If the patch's open boundary is not an axis-aligned rectangle in xy.
    """
    _check_positive(thickness=thickness)
    V, F = triangles(height_field_mesh)
    be = boundary_edges(F)
    if len(be) == 0:
        raise InvalidMeshError("slab needs an open patch, this mesh is closed")
    bv = np.unique(be)
    xmin, xmax = V[:, 0].min(), V[:, 0].max()
    ymin, ymax = V[:, 1].min(), V[:, 1].max()
    on = ((V[bv, 0] == xmin) | (V[bv, 0] == xmax) | (V[bv, 1] == ymin) | (V[bv, 1] == ymax))
    if not on.all():
        raise InvalidMeshError(
            f"slab needs a patch whose only open edges are its xy rectangle; {int((~on).sum())} "
            "boundary vertices are inside (holes?): make the slab first, punch holes afterwards")
    zb = float(V[:, 2].min() - thickness)
    sides = []  # (boundary vertex ids sorted along the side, param, fixed axis, value, outward)
    for axis, val, out in ((1, ymin, (0, -1, 0)), (1, ymax, (0, 1, 0)),
                           (0, xmin, (-1, 0, 0)), (0, xmax, (1, 0, 0))):
        ids = bv[V[bv, axis] == val]
        par = V[ids, 1 - axis]
        o = np.argsort(par, kind="stable")
        sides.append((ids[o], par[o], axis, val, out))
    steps = np.concatenate([np.diff(s[1]) for s in sides])
    h = float(side_spacing or np.median(steps))
    hb = float(back_spacing or h)
    _check_positive(side_spacing=h, back_spacing=hb)
    band = min(thickness / 2, 5 * h) if band is None else float(band)
    nb = int(np.floor(band / h + 1e-9))
    ztop_min = float(V[:, 2].min())
    m = max(1, int(round((ztop_min - nb * h - zb) / hb)))
    # coarse knots along x and y (shared by the sides and the back)
    cx = np.linspace(xmin, xmax, max(1, int(round((xmax - xmin) / hb))) + 1)
    cy = np.linspace(ymin, ymax, max(1, int(round((ymax - ymin) / hb))) + 1)
    pieces = [(V, F)]
    for ids, par, axis, val, out in sides:
        zt = V[ids, 2]
        fine_par = par
        ck = cx if axis == 1 else cy
        zc = np.interp(ck, fine_par, zt)

        def pts(p, z, axis=axis, val=val):
            P = np.empty(np.shape(p) + (3,))
            P[..., 1 - axis] = p
            P[..., axis] = val
            P[..., 2] = z
            return P

        # fine band: rows j = 0..nb under the outline
        j = np.arange(nb + 1)
        Zf = zt[:, None] - j[None, :] * h
        Vf, Ff = _patch(pts(np.repeat(fine_par[:, None], nb + 1, 1), Zf))
        Vf = Vf.reshape(len(ids), nb + 1, 3)
        Vf[:, 0] = V[ids]  # the top row is the patch's own vertices, bit for bit
        Vf = Vf.reshape(-1, 3)
        pieces.append((Vf, _orient(Vf, Ff, out)))
        # coarse rows r = 1..m from the band's bottom down to the back (row m exactly zb)
        z0 = zc - nb * h
        r = np.arange(1, m + 1)
        Zc = z0[:, None] + (zb - z0[:, None]) * (r[None, :] / m)
        Zc[:, -1] = zb
        Vc, Fc = _patch(pts(np.repeat(ck[:, None], m, 1), Zc))
        pieces.append((Vc, _orient(Vc, Fc, out)))
        # zipper: fine band bottom row (A) to the first coarse row (B)
        A = pts(fine_par, zt - nb * h)
        B = pts(ck, Zc[:, 0])
        Vz = np.vstack([A, B])
        Fz = _zipper(fine_par, ck)
        pieces.append((Vz, _orient(Vz, Fz, out)))
    Xb, Yb = np.meshgrid(cx, cy, indexing="ij")
    Vb, Fb = _patch(np.stack([Xb, Yb, np.full_like(Xb, zb)], -1))
    pieces.append((Vb, _orient(Vb, Fb, (0, 0, -1))))
    Vo, Fo, kept = _assemble(pieces)
    n_top = len(V)
    if not np.array_equal(kept[:n_top], np.arange(n_top)):
        raise InvalidMeshError("slab needs a patch without duplicate vertices")
    out = _polydata(Vo, Fo, "")
    for name in height_field_mesh.point_data.keys():
        a = np.asarray(height_field_mesh.point_data[name])
        full = np.zeros((len(Vo),) + a.shape[1:], dtype=a.dtype)
        full[:n_top] = a
        out.point_data[name] = full
    for name in height_field_mesh.field_data.keys():
        out.field_data[name] = height_field_mesh.field_data[name]
    top = np.zeros(len(Vo), dtype=np.uint8)
    top[:n_top] = 1
    out.point_data[SLAB_TOP] = top
    out.field_data[N.THICKNESS] = [float(thickness)]
    return out


# --------------------------------------------------------------------------------------------
# a carved block and its open scan (issue 15: occlusion up to the open border)
# --------------------------------------------------------------------------------------------

def carved_block(size: float | tuple[float, float] = (120.0, 80.0), spacing: float = 1.0,
                 thickness: float = 40.0, *, grooves: int = 5, groove_width: float = 4.0,
                 groove_depth: float = 1.5, seed: int = 0) -> pv.PolyData:
    """A closed carved block: a rough front with grooves and a ring on a :func:`slab`.

    The front (facing +z, ``size`` mm at ``spacing``) is a gentle bulge plus roughness, cut by
    ``grooves`` straight V-grooves in random directions (width ``groove_width``, depth
    ``groove_depth``, profile ``d (1 - 2u/w)``) and one ring (centre-line radius a quarter of
    the smaller side, same profile); the slab's sides and back close it. Not a height field
    seen from any direction.

    Parameters
    ----------
    size : float or (float, float)
        Front extent in x and y, mm.
    spacing : float
        Front grid step, mm (the sides' band too; the back at 5 steps).
    thickness : float
        Depth of the block behind the lowest front point, mm.
    grooves : int
        Number of straight grooves.
    groove_width, groove_depth : float
        Groove (and ring) width and depth, mm.
    seed : int
        Seed of the groove directions and the roughness.

    Returns
    -------
    pyvista.PolyData
        Closed, outward oriented. Point arrays ``true_depth`` (mm) and ``carved_mask``
        (uint8, depth > 0.2 mm), both 0 off the front; ``slab_top`` marks the front.
    """
    sx, sy = _pair(size)
    _check_positive(size_x=sx, size_y=sy, spacing=spacing, thickness=thickness,
                    groove_width=groove_width, groove_depth=groove_depth)
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, np.pi, int(grooves))
    off = rng.uniform(-0.35, 0.35, int(grooves)) * min(sx, sy)
    ph = rng.uniform(0, 2 * np.pi, 4)
    ring_r = 0.25 * min(sx, sy)
    w, d = float(groove_width), float(groove_depth)

    def depth(x, y):
        u = np.full(np.shape(x), np.inf)
        for a, o in zip(ang, off, strict=True):
            u = np.minimum(u, np.abs(np.cos(a) * x + np.sin(a) * y - o))
        u = np.minimum(u, np.abs(np.hypot(x - 0.15 * sx, y + 0.1 * sy) - ring_r))
        return d * np.clip(1.0 - 2.0 * u / w, 0.0, None)

    def fn(x, y):
        z = -(x * x) / (25.0 * sx) - (y * y) / (25.0 * sy)
        z = z + 0.15 * np.sin(x * 0.9 + ph[0]) * np.sin(y * 1.3 + ph[1])
        z = z + 0.08 * np.sin(x * 2.1 + ph[2]) * np.cos(y * 1.7 + ph[3])
        return z - depth(x, y)

    front = height_field(fn, size=(sx, sy), spacing=spacing)
    V = np.asarray(front.points)
    dep = depth(V[:, 0], V[:, 1])
    front.point_data[N.TRUE_DEPTH] = dep
    front.point_data[N.CARVED_MASK] = (dep > 0.2).astype(np.uint8)
    mesh = slab(front, float(thickness), back_spacing=5.0 * spacing,
                band=min(float(thickness) / 2, 10.0 * spacing))
    mesh.field_data.pop(N.THICKNESS, None)
    return mesh


def open_scan(mesh: pv.PolyData, *, holes: ArrayLike = (), hole_radius: float | ArrayLike = 8.0,
              cut: float | None = None) -> pv.PolyData:
    """The open scan of a closed block: no back, sides cut, holes in the front.

    Parameters
    ----------
    mesh : pyvista.PolyData
        A closed block facing +z (:func:`carved_block`, :func:`slab`).
    holes : array (k, 2)
        xy centres of holes through the front, mm (each removes the front faces whose centroid
        lies within ``hole_radius`` in 3-D of the front point above it).
    hole_radius : float or array (k,)
        Hole radii, mm.
    cut : float, optional
        Keep only the faces whose centroid lies less than ``cut`` mm below the highest front
        point (the back and the lower sides go, as in a scan without its back); default: keep
        the sides, remove the back only.

    Returns
    -------
    pyvista.PolyData
        Open mesh; ``source_index`` (int64) gives each vertex's index in ``mesh``.
    """
    V, F = triangles(mesh)
    below = None if cut is None else float(V[:, 2].max() - float(cut))
    out = remove_base(mesh, angle=30.0, below=below)
    C = np.atleast_2d(np.asarray(holes, dtype=float)).reshape(-1, 2)
    if len(C):
        P, _ = triangles(out)
        top = np.asarray(out.point_data[SLAB_TOP]).astype(bool) if SLAB_TOP in out.point_data \
            else np.ones(len(P), dtype=bool)
        from scipy.spatial import cKDTree

        _, j = cKDTree(P[top, :2]).query(C)
        C3 = P[np.flatnonzero(top)[j]]
        src = np.asarray(out.point_data[SOURCE_INDEX])
        out = punch_holes(out, C3, hole_radius)
        out.point_data[SOURCE_INDEX] = src[np.asarray(out.point_data[SOURCE_INDEX])]
    return out


def carved_block_pair(vertices: int) -> tuple[pv.PolyData, pv.PolyData]:
    """The benchmarks' closed carved block of about ``vertices`` vertices and its open scan.

    :func:`carved_block` on a 0.5 mm grid, 60 mm thick, 4 : 3 in plan (grooves 3 mm wide, seed
    3), and its :func:`open_scan` with five holes of radius 8-15 mm at fixed random places in
    the middle 70 % of the face, the sides cut 30 mm below the top (seed 4): the objects of
    ``bench/occlusion.py`` and ``bench/exact_vo_memory.py`` and of the tests that check the
    kernels on them.

    Parameters
    ----------
    vertices : int
        About how many vertices the closed block has (the open scan has a few % fewer).

    Returns
    -------
    tuple of pyvista.PolyData
        ``(closed, open)``.
    """
    sp = 0.5
    nx = int(np.sqrt(int(vertices) / 0.75))
    closed = carved_block((nx * sp, 0.75 * nx * sp), sp, 60.0, groove_width=3.0, seed=3)
    P = np.asarray(closed.points)
    lo, hi = P[:, :2].min(axis=0), P[:, :2].max(axis=0)
    rng = np.random.default_rng(4)
    holes = lo + (hi - lo) * rng.uniform(0.15, 0.85, size=(5, 2))
    op = open_scan(closed, holes=holes, hole_radius=rng.uniform(8, 15, 5), cut=30.0)
    return closed, op


def rounded_rectangle(W: float = 80.0, D: float = 40.0, rc: float = 6.0
                      ) -> tuple[Callable[[ArrayLike], tuple[np.ndarray, np.ndarray]], float,
                                 np.ndarray]:
    """Arc-length parametrisation of a rounded rectangle, the section of a rounded prism.

    Centred on the origin, counter-clockwise from the bottom of the right face (x = W/2).

    Parameters
    ----------
    W, D : float
        Width (x) and depth (y), mm.
    rc : float
        Corner radius, mm (``0 < rc <= min(W, D)/2``).

    Returns
    -------
    at : callable
        ``at(s) -> (x, y)`` for arc lengths ``s`` (mm, taken modulo the perimeter).
    perimeter : float
        The perimeter, mm.
    starts : (9,) float array
        Arc length at the start of each of the 8 segments (4 faces, 4 corners) and the perimeter.

    Raises
    ------
    InvalidParameterError
        A corner radius that is not positive or exceeds half the width or depth.
    """
    if not (rc > 0 and 2 * rc <= min(W, D)):
        raise InvalidParameterError(f"corner radius {rc!r} mm must be in (0, min(W, D)/2]")
    a, b = W / 2 - rc, D / 2 - rc
    q = 0.5 * math.pi * rc
    cum = np.concatenate([[0.0], np.cumsum([2 * b, q, 2 * a, q, 2 * b, q, 2 * a, q])])
    per = float(cum[-1])
    lines = {0: ((W / 2, -b), (0, 1)), 2: ((a, D / 2), (-1, 0)), 4: ((-W / 2, b), (0, -1)),
             6: ((-a, -D / 2), (1, 0))}
    arcs = {1: (a, b, 0.0), 3: (-a, b, 0.5 * math.pi), 5: (-a, -b, math.pi),
            7: (a, -b, 1.5 * math.pi)}

    def at(s):
        s = np.mod(np.asarray(s, dtype=np.float64), per)
        x, y = np.zeros_like(s), np.zeros_like(s)
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, 7)
        t = s - cum[k]
        for i, ((ox, oy), (dx, dy)) in lines.items():
            sel = k == i
            x[sel], y[sel] = ox + dx * t[sel], oy + dy * t[sel]
        for i, (cx, cy, phi0) in arcs.items():
            sel = k == i
            x[sel] = cx + rc * np.cos(phi0 + t[sel] / rc)
            y[sel] = cy + rc * np.sin(phi0 + t[sel] / rc)
        return x, y

    return at, per, cum
