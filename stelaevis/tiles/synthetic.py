"""A synthetic carved stela of any size, written as binary PLY block by block (constant memory).

The carved face of a stela scanned as an open height field: a gently convex panel (cylindrical
bulge across its width) with carvings in the manner of deer stones — concentric ring grooves
(Gaussian section), sloping V-grooves (the "deer" lines), a belt groove — and fine pecking
noise. The grid is jittered (a counter-based hash of the grid index, so any block is
reproducible on its own) so that vertices do not sit on the cell boundaries of the kernels'
grids, as a real scan's do not. Faces alternate their diagonal in a checkerboard (as
:func:`stelaevis.synthetic.height_field`), counter-clockwise seen from +z (outward).

Rows are written in blocks: vertices, then the faces (computed from indices alone), so a 50 M
vertex file (1.8 GB) needs one block of memory.
"""

from __future__ import annotations

import os

import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_G = np.uint64(0x9E3779B97F4A7C15)


def _hash01(k: np.ndarray, salt: int) -> np.ndarray:
    """Uniform [0, 1) from uint64 counters (SplitMix64 finaliser)."""
    with np.errstate(over="ignore"):
        z = k * _G + np.uint64(salt) * _M2
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0 ** -53


def stela_height(x: np.ndarray, y: np.ndarray, width: float, height: float,
                 *, depth: float = 1.5, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Surface height z(x, y) (mm) and carving depth (≥ 0) of the synthetic stela."""
    w, h = float(width), float(height)
    cx = 0.5 * w
    R = 2.0 * w                                    # cylindrical bulge across the width
    z = -((x - cx) ** 2) / (2.0 * R)
    carve = np.zeros_like(x)
    s = max(0.004 * w, 0.4)                        # groove half-width scale, mm
    # rings: two sets of concentric grooves in the upper third
    for ux, uy in ((0.3, 0.78), (0.7, 0.78)):
        rr = np.hypot(x - ux * w, y - uy * h)
        for k in range(1, 4):
            carve += depth * np.exp(-0.5 * ((rr - k * 0.05 * w) / s) ** 2)
    # belt groove across the width
    carve += 0.8 * depth * np.exp(-0.5 * ((y - 0.55 * h) / (1.5 * s)) ** 2)
    # sloping V-grooves (deer lines), periodic in the lower half
    u = (x * 0.8 + y * 0.6) / (0.08 * w)
    dist = np.abs(u - np.round(u)) * 0.08 * w      # mm to the nearest line
    fade = np.clip((0.5 * h - y) / (0.05 * h), 0.0, 1.0)      # the lines end gently
    v = np.clip(1.0 - dist / (2.0 * s), 0.0, None) * fade
    carve += depth * v
    carve = np.minimum(carve, 1.5 * depth)
    return z - carve, carve


def write_stela_ply(path: str | os.PathLike, n_vertices: int | None = None, *,
                    nx: int | None = None, ny: int | None = None, spacing: float = 0.2,
                    jitter: float = 0.3, noise: float = 0.02, seed: int = 0,
                    block_rows: int | None = None, overwrite: bool = False) -> dict:
    """Write the synthetic carved stela as a binary PLY, block by block.

    Parameters
    ----------
    path : str or os.PathLike
    n_vertices : int, optional
        About this many vertices (a grid twice as tall as wide); or give ``nx`` and ``ny``.
    spacing : float
        Grid step, mm (0.2 mm: a deer stone scanned at 0.2 mm).
    jitter : float
        Random shift of each vertex in x and y, in grid steps (±jitter/2).
    noise : float
        Pecking noise amplitude, mm.
    seed : int
    block_rows : int, optional
        Rows per block (default ≈ 1 M vertices).

    Returns
    -------
    dict
        ``n_vertices``, ``n_faces``, ``nx``, ``ny``, ``width``, ``height`` (mm), ``bytes``.
    """
    from stelaevis.io.stream import PlyWriter

    if nx is None or ny is None:
        if n_vertices is None:
            raise ValueError("give n_vertices, or nx and ny")
        nx = max(int(round(np.sqrt(n_vertices / 2.0))), 2)
        ny = max(int(round(n_vertices / nx)), 2)
    nx, ny = int(nx), int(ny)
    sp = float(spacing)
    width, height = (nx - 1) * sp, (ny - 1) * sp
    nv, nf = nx * ny, 2 * (nx - 1) * (ny - 1)
    rows = int(block_rows or max(1, (1 << 20) // nx))
    props = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("carved_mask", "u1")]
    comments = [f"synthetic carved stela nx={nx} ny={ny} spacing={sp} jitter={jitter} "
                f"noise={noise} seed={seed}"]
    with PlyWriter(path, nv, nf, props, comments=comments, overwrite=overwrite) as w:
        i = np.arange(nx, dtype=np.float64)
        for j0 in range(0, ny, rows):
            j1 = min(j0 + rows, ny)
            J, I = np.meshgrid(np.arange(j0, j1, dtype=np.float64), i, indexing="ij")
            k = (np.arange(j0 * nx, j1 * nx, dtype=np.uint64))
            jx = (_hash01(k, 2 * seed + 1) - 0.5) * jitter
            jy = (_hash01(k, 2 * seed + 2) - 0.5) * jitter
            inner_x = (I.ravel() > 0) & (I.ravel() < nx - 1)
            inner_y = (J.ravel() > 0) & (J.ravel() < ny - 1)
            x = (I.ravel() + np.where(inner_x, jx, 0.0)) * sp
            y = (J.ravel() + np.where(inner_y, jy, 0.0)) * sp
            z, carve = stela_height(x, y, width, height, seed=seed)
            z = z + noise * (_hash01(k, 2 * seed + 3) - 0.5)
            w.write_vertices({"x": x, "y": y, "z": z,
                              "carved_mask": (carve > 0.1).astype(np.uint8)})
        fi = np.arange(nx - 1, dtype=np.int64)
        for j0 in range(0, ny - 1, rows):
            j1 = min(j0 + rows, ny - 1)
            J, I = np.meshgrid(np.arange(j0, j1, dtype=np.int64), fi, indexing="ij")
            I, J = I.ravel(), J.ravel()
            a = J * nx + I
            b, c, d = a + 1, a + 1 + nx, a + nx
            even = ((I + J) % 2 == 0)[:, None]
            t1 = np.where(even, np.stack([a, b, c], 1), np.stack([a, b, d], 1))
            t2 = np.where(even, np.stack([a, c, d], 1), np.stack([b, c, d], 1))
            F = np.empty((2 * len(a), 3), dtype=np.int64)
            F[0::2], F[1::2] = t1, t2
            w.write_faces(F)
    return {"n_vertices": nv, "n_faces": nf, "nx": nx, "ny": ny, "width": width,
            "height": height, "bytes": os.path.getsize(path)}
