"""One streaming pass over a big binary PLY: the global facts every tile must share.

A tile sees only part of the mesh, but several quantities of the in-core kernels are properties
of the *whole* mesh: the centroid (the float32 frame of the ray scene and of the neighbour
searches), the lower corner (the anchor of the curvature base grid), the largest coordinate
offset (the ray step), the mean edge length ℓ̄ (the ray-origin offset, the automatic curvature
radius, the smoothing passes, the open-border samples), the area per vertex (the
neighbour-ball size). They are measured here once and handed to every tile: the centroid in
the order numpy sums it (bit for bit the in-core ``V.mean(axis=0)``), ℓ̄ as the mean over the
*unique* edges (:func:`stelaevis._core.meshutil.mean_edge_length`, the one definition of
stelaevis), from buckets of edges by their smaller vertex id, each sorted once, summed as numpy
sums them (bit for bit the in-core value).

The same pass records a vertex-density histogram for the tile plan and, per block of the file,
the bounding box of the vertices and the vertex-id range of the faces, so that a tile reads only
the blocks that can touch it.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from stelaevis._core.errors import MeshFileError

#: rows per block of the stats pass and of the tile reads (the block index is per this size)
BLOCK = 1 << 20
#: cells of the density histogram along the longest axis
HIST_CELLS = 128
#: half-edges per bucket of the unique-edge pass (8 bytes each, sorted in place)
EDGE_ROWS = 1 << 25


@dataclass
class MeshStats:
    """Global facts of a mesh file, measured in one streaming pass (:func:`mesh_stats`).

    Attributes
    ----------
    path, sha256 : the file and its SHA-256 (the resume key).
    n_vertices, n_faces : counts.
    lo, hi : (3,) bounding box, mm.
    center : (3,) vertex centroid, exactly the in-core ``V.mean(axis=0)``.
    extent : max |V − center| over coordinates (at least 1), the in-core ray-step scale.
    mean_edge : mean length of the unique edges ℓ̄, mm: bit for bit the in-core
        :func:`~stelaevis._core.meshutil.mean_edge_length`.
    n_edges : number of unique edges.
    max_edge : the longest edge (mm): the margin that keeps every face of a tile whole.
    area : total surface area, mm².
    half_edge_sum : Σ of the half-edge lengths (each face's three edges).
    hist, hist_origin, hist_cell : vertex counts on a grid of cubic cells (plan density).
    vertex_blocks : (n_blocks, 6) bounding box (lo, hi) of each block of ``block`` vertices.
    face_blocks : (n_blocks, 2) smallest and largest vertex id of each block of faces.
    block : rows per block.
    unit : the unit the file states, if any.
    """

    path: str
    sha256: str
    n_vertices: int
    n_faces: int
    lo: np.ndarray
    hi: np.ndarray
    center: np.ndarray
    extent: float
    mean_edge: float
    n_edges: int
    max_edge: float
    area: float
    half_edge_sum: float
    hist: np.ndarray
    hist_origin: np.ndarray
    hist_cell: float
    vertex_blocks: np.ndarray
    face_blocks: np.ndarray
    block: int = BLOCK
    unit: str | None = None
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def area_per_vertex(self) -> float:
        """Surface area per vertex, mm²."""
        return self.area / max(self.n_vertices, 1)

    def to_json(self) -> dict:
        """A JSON-able dict (arrays as lists; floats exact through ``repr``)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        out["hist_shape"] = list(self.hist.shape)
        out["hist"] = _rle(self.hist.ravel())
        return out

    @classmethod
    def from_json(cls, d: dict) -> MeshStats:
        """The statistics of :meth:`to_json`'s dict."""
        d = dict(d)
        shape = d.pop("hist_shape")
        d["hist"] = _unrle(d["hist"]).reshape(shape)
        for k in ("lo", "hi", "center", "hist_origin"):
            d[k] = np.asarray(d[k], dtype=np.float64)
        d["vertex_blocks"] = np.asarray(d["vertex_blocks"], dtype=np.float64).reshape(-1, 6)
        d["face_blocks"] = np.asarray(d["face_blocks"], dtype=np.int64).reshape(-1, 2)
        return cls(**d)


def _rle(a: np.ndarray) -> list:
    """Run-length code of a mostly-empty integer histogram: [value, run, value, run, ...]."""
    if len(a) == 0:
        return []
    change = np.flatnonzero(np.diff(a)) + 1
    starts = np.concatenate([[0], change])
    runs = np.diff(np.concatenate([starts, [len(a)]]))
    return np.stack([a[starts], runs], axis=1).ravel().tolist()


def _unrle(r: list) -> np.ndarray:
    r = np.asarray(r, dtype=np.int64).reshape(-1, 2)
    return np.repeat(r[:, 0], r[:, 1])


def sha256_file(path: str, chunk: int = 1 << 24) -> str:
    """SHA-256 of a file, read in blocks (constant memory)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def mesh_stats(path: str | os.PathLike, *, block: int = BLOCK, sha256: str | None = None,
               progress=None) -> MeshStats:
    """Measure the global facts of a binary PLY in one streaming pass (constant memory).

    Memory: one block of vertices and faces, plus the vertex positions gathered by the
    faces through a read-only memory map of the file (the page cache, shared by processes).

    Raises
    ------
    MeshFileError
        Everything :class:`~stelaevis.io.stream.PlyFile` refuses, NaN coordinates, face
        corners out of range, a mesh without faces.
    """
    import time

    from stelaevis.io.stream import PlyFile

    t0 = time.perf_counter()
    path = os.fspath(path)
    ply = PlyFile(path)
    nv, nf = ply.n_vertices, ply.n_faces
    if nv == 0:
        raise MeshFileError(path, "contains no vertices", "the file is empty or not a mesh")
    if nf == 0:
        raise MeshFileError(path, f"has {nv:,} points but no faces: it is a point cloud, and "
                            "stelaevis needs a triangle surface",
                            "reconstruct a surface first, e.g. screened Poisson "
                            "reconstruction in MeshLab, CloudCompare or Open3D")
    sha = sha256 or sha256_file(path)
    nblocks_v = -(-nv // block)
    total = nblocks_v * 2 + 2 * (-(-nf // block)) + _edge_steps(nf, block)
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress is not None and progress(min(done / total, 1.0), "mesh statistics") is False:
            from stelaevis._core.errors import Cancelled

            raise Cancelled("mesh statistics cancelled")

    # pass 1: bounding box, centroid (sequential sum, as numpy's axis-0 mean), block boxes
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    run = np.zeros(3)
    vblocks = np.empty((nblocks_v, 6))
    for k, (_, P) in enumerate(ply.vertex_chunks(block)):
        lo = np.minimum(lo, P.min(axis=0))
        hi = np.maximum(hi, P.max(axis=0))
        vblocks[k, :3], vblocks[k, 3:] = P.min(axis=0), P.max(axis=0)
        run = np.add.reduce(np.vstack([run[None], P]), axis=0)
        tick()
    center = run / nv
    ext = max(float(np.max(np.maximum(hi - center, center - lo))), 1.0)
    # density histogram on cubic cells (HIST_CELLS along the longest axis)
    span = np.maximum(hi - lo, 1e-9)
    cell = float(span.max() / HIST_CELLS)
    dims = np.maximum(np.ceil(span / cell).astype(np.int64), 1)
    while int(np.prod(dims)) > 8_000_000:
        cell *= 1.25
        dims = np.maximum(np.ceil(span / cell).astype(np.int64), 1)
    hist = np.zeros(int(np.prod(dims)), dtype=np.int64)
    for _, P in ply.vertex_chunks(block):
        c = np.minimum(((P - lo) / cell).astype(np.int64), dims - 1)
        hist += np.bincount((c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2],
                            minlength=len(hist))
        tick()
    # pass 2: faces: edge lengths (sequential in face order), longest edge, area, id ranges,
    # one compiled loop per block over the coordinates through the file's memory map
    from stelaevis.tiles._kernels import face_pass

    nblocks_f = -(-nf // block)
    fblocks = np.empty((nblocks_f, 2), dtype=np.int64)
    esum = 0.0
    emax = 0.0
    area = 0.0
    rec = ply.vertex_records()
    cols = [rec[k] for k in ("x", "y", "z")]
    if any(c.dtype.byteorder not in ("=", "|", "<" if np.little_endian else ">")
           for c in cols):
        cols = [np.ascontiguousarray(c, dtype=c.dtype.newbyteorder("=")) for c in cols]
    for k, (_, F) in enumerate(ply.face_chunks(block)):
        tick()
        esum, emx, ar, flo, fhi = face_pass(cols[0], cols[1], cols[2], F, esum)
        fblocks[k] = flo, fhi
        emax = max(emax, emx)
        area += ar
        tick()
    usum, ucount = _unique_edges(ply, cols, nv, nf, block, tick)
    del rec, cols
    ply.close()
    return MeshStats(path=path, sha256=sha, n_vertices=nv, n_faces=nf, lo=lo, hi=hi,
                     center=center, extent=ext, mean_edge=usum / max(ucount, 1),
                     n_edges=int(ucount), max_edge=emax,
                     area=area, half_edge_sum=esum, hist=hist.reshape(tuple(dims)),
                     hist_origin=lo.copy(), hist_cell=cell, vertex_blocks=vblocks,
                     face_blocks=fblocks, block=block, unit=ply.unit,
                     seconds=time.perf_counter() - t0)


def _edge_steps(nf: int, block: int) -> int:
    """Progress steps of :func:`_unique_edges` (a histogram pass, then one pass per bucket)."""
    buckets = max(1, -(-3 * nf // EDGE_ROWS))
    return (1 + buckets) * (-(-nf // block))


def _unique_edges(ply, cols, nv: int, nf: int, block: int, tick) -> tuple[float, int]:
    """Σ length and count of the unique undirected edges, in bounded memory.

    The half-edges are bucketed by their smaller vertex id (contiguous id ranges of at most
    :data:`EDGE_ROWS` half-edges, from a histogram pass); each bucket's int64 keys are sorted
    once and its distinct edges' lengths appended to a scratch file next to the input's
    statistics (8 bytes per edge, removed at the end). The buckets come in id order and the
    keys sorted, so the file holds the lengths in the order of
    :func:`stelaevis._core.meshutil.unique_edges`; their sum is numpy's pairwise sum of that
    array (:func:`_pairwise_file`), so the mean is bit for bit the in-core
    ``mean_edge_length``.
    """
    import tempfile

    from stelaevis.tiles._kernels import edge_keys, min_id_hist, unique_edge_lengths

    bins = int(min(max(nv // 64, 1), 1 << 16))
    hist = np.zeros(bins, dtype=np.int64)
    for _, F in ply.face_chunks(block):
        min_id_hist(F, nv, hist)
        tick()
    # bin b holds the ids [ceil(b nv / bins), ceil((b + 1) nv / bins))
    edges_of_bin = (np.arange(bins + 1, dtype=np.int64) * nv + bins - 1) // bins
    groups, start, rows = [], 0, 0
    for b in range(bins):
        if rows and rows + hist[b] > EDGE_ROWS:
            groups.append((start, b, rows))
            start, rows = b, 0
        rows += int(hist[b])
    groups.append((start, bins, rows))
    planned = max(1, -(-3 * nf // EDGE_ROWS))
    count = 0
    fd, scratch = tempfile.mkstemp(prefix="stelaevis_edges_", suffix=".f8")
    try:
        with os.fdopen(fd, "wb") as fh:
            for g, (b0, b1, n_rows) in enumerate(groups):
                v0, v1 = int(edges_of_bin[b0]), int(edges_of_bin[b1])
                keys = np.empty(n_rows, dtype=np.int64)
                n = 0
                for _, F in ply.face_chunks(block):
                    n = edge_keys(F, v0, v1, nv, keys, n)
                    if g < planned:
                        tick()
                keys = keys[:n]
                keys.sort()
                lengths = np.empty(n, dtype=np.float64)
                c = unique_edge_lengths(keys, v0, nv, cols[0], cols[1], cols[2], lengths)
                del keys
                lengths[:c].tofile(fh)
                count += c
                del lengths
        total = _pairwise_file(scratch, count)
    finally:
        os.remove(scratch)
    return total, count


#: elements per read of :func:`_pairwise_file` (32 MB)
_PAIRWISE_READ = 1 << 22


def _pairwise_file(path: str, n: int, lo: int = 0) -> float:
    """The pairwise sum (numpy's) of the ``n`` float64 values of a file from element ``lo``.

    The recursion of ``np.add.reduce`` (halves at multiples of 8) is followed down to pieces
    of at most :data:`_PAIRWISE_READ` values, each read once and summed compiled.
    """
    from stelaevis.tiles._kernels import pairwise_sum

    if n <= _PAIRWISE_READ:
        a = np.fromfile(path, dtype=np.float64, count=n, offset=8 * lo)
        return float(pairwise_sum(a, 0, n))
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_file(path, n2, lo) + _pairwise_file(path, n - n2, lo + n2)
