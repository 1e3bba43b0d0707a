"""Out-of-core processing of meshes too big for one process: tiles with halos, on Dask.

A mesh is split into spatial tiles (a k-d partition of its bounding box); each tile is loaded
with a *halo* — every face within the capability's reach of its core, :func:`halo` — so that
the in-core kernels, run on the tile in the whole mesh's frame, give its core vertices their
in-core results. The per-vertex results are stitched into arrays on disk; what depends on all
vertices (grey-map deciles, open borders, the automatic curvature contrast) is done in a final
streaming pass. Tiles run as tasks on a ``dask.distributed`` cluster (a local one by default),
with bounded memory per worker, progress and cancel, and resume from a manifest.

Entry point::

    from stelaevis.tiles import run_tiled
    res = run_tiled("big.ply", "ambient_occlusion", {"method": "vo", "radius": 10},
                    "big_vo.ply", tiles="auto", scheduler=None, workers=2,
                    memory_limit="4GB")

The command line: ``stelaevis ao BIG.ply -o BIG_vo.ply --tiles auto [--scheduler tcp://…]``
(and ``curvature --color``, ``relief``). A capability is tileable when its declaration names a
:class:`~stelaevis.tiles.capabilities.TileSpec` (``Capability(..., tiles=...)``).

See ``docs/scale.md`` for the design, the measured figures and the plan for 200 M vertices.
Importing this package is light: numpy, Dask and the kernels load on first use.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "run_tiled": "stelaevis.tiles.run",
    "TiledResult": "stelaevis.tiles.run",
    "read_events": "stelaevis.tiles.run",
    "tile_task": "stelaevis.tiles.run",
    "mesh_stats": "stelaevis.tiles.stats",
    "MeshStats": "stelaevis.tiles.stats",
    "plan_tiles": "stelaevis.tiles.plan",
    "TilePlan": "stelaevis.tiles.plan",
    "Tile": "stelaevis.tiles.plan",
    "load_tile": "stelaevis.tiles.extract",
    "TileMesh": "stelaevis.tiles.extract",
    "halo": "stelaevis.tiles.capabilities",
    "HALOS": "stelaevis.tiles.capabilities",
    "CAPABILITIES": "stelaevis.tiles.capabilities",
    "TileSpec": "stelaevis.tiles.capabilities",
    "tileable": "stelaevis.tiles.capabilities",
    "ArrayStore": "stelaevis.tiles.store",
    "write_stela_ply": "stelaevis.tiles.synthetic",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'stelaevis.tiles' has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
