"""What each capability needs to run per tile: parameters, halo, tile kernel, global finish.

A capability is tileable when its declaration (:mod:`stelaevis.capabilities`) names a
:class:`TileSpec` with ``tiles="stelaevis.tiles.capabilities:NAME"``; its parameters are the
declared ones (names, defaults, renames), and the spec gives

``resolve(params, stats)``
    Checks the parameters as the in-core function does and fixes every automatic value
    *once, globally* (the curvature radius from the streamed mean edge length, ...): a value
    chosen per tile would differ between tiles. The result is recorded in the manifest.
``halo(params, stats)``
    How far (mm) from a vertex the in-core computation looks (:data:`HALOS`); the tile plan
    grows every core box by it.
``run(tile, params, frame)``
    The in-core kernels on the tile mesh, in the whole mesh's frame (``frame``: centroid,
    lower corner, mean edge, ... from :class:`~stelaevis.tiles.stats.MeshStats`), returning
    per-vertex arrays for the core vertices and a few per-tile facts.
``finish(ctx)``
    The global pass after every tile: what depends on all vertices (the decile limits of the
    grey map, the open-border flags, the automatic curvature contrast λ).

Supported: ``ambient_occlusion`` (every sampled or scanned method but ``gi``, whose lights are
at 100 m, and exact VO) and ``curvature_coloring`` (``cubic`` and ``rusinkiewicz``): per vertex
as in-core. ``extract_relief``: heights per tile with the base levels reconciled across tiles
and one mixture split for the whole mesh: close to in-core, not equal (its height integration
is a global least-squares problem), and without the region table (``docs/scale.md``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis.tiles.quantile import blocked_quantiles

#: relative safety margin on every halo (floating-point slack of the ball tests)
HALO_MARGIN = 1.02


@dataclass
class TileSpec:
    """How a capability runs tile by tile (see the module docstring)."""

    name: str
    resolve: Callable
    halo: Callable
    run: Callable
    finish: Callable
    bytes_per_vertex: float         # peak memory of the tile kernel per loaded vertex
    outputs: Callable               # params -> {array name: (dtype, width)}


# ------------------------------------------------------------------------------------- AO
#: the methods a tile cannot run: gi (its lights are 100 m away, every vertex sees the whole
#: mesh) and the exact voxel VO (its grid is the whole mesh's)
#: samples drawn by a tiled sampled method when none are given (the in-core default of vo is
#: the exact VO, which is not tiled)
TILED_SAMPLES = 16

_UNTILED = {"gi": "its lights are 100 m away, so every vertex sees the whole mesh; run it "
                  "in-core (stelaevis.ambient_occlusion) on a decimated copy",
            "vo_exact": "its voxel grid is the whole mesh's; use the sampled vo (e.g. "
                        "samples=64) or run it in-core"}


def declared_defaults(name: str) -> dict:
    """The keyword parameters of capability ``name`` and their defaults, from its declaration.

    Parameters
    ----------
    name : str
        A capability of :mod:`stelaevis.capabilities` (the registry's declaration).

    Returns
    -------
    dict
        Parameter name -> declared default (the plumbing ``progress``/``context`` excluded).
    """
    from stelaevis import registry

    return {q.name: q.default for q in registry.get(name).params if not q.positional}


def _declared(name: str, params: dict, *, skip=()) -> dict:
    """``params`` over the declared defaults; old names renamed (with the registry's warning)."""
    from stelaevis import registry
    from stelaevis._core.deprecation import warn_deprecated

    cap = registry.get(name)
    params = dict(params)
    for old, new in cap.renamed.items():
        if old in params:
            if new in params:
                raise InvalidParameterError(f"{name}: give {new}= only ({old}= is its old name)")
            warn_deprecated(f"{name}({old}=...) is deprecated since stelaevis {cap.since}: "
                            f"use {new}=", stacklevel=4)
            params[new] = params.pop(old)
    defaults = {k: v for k, v in declared_defaults(name).items() if k not in skip}
    unknown = set(params) - set(defaults)
    if unknown:
        raise InvalidParameterError(
            f"{name} has no parameter(s) {sorted(unknown)} when tiled; known: "
            f"{', '.join(sorted(defaults))}")
    return {**defaults, **params}


def ao_resolve(params: dict, stats) -> dict:
    """Check the parameters of :func:`stelaevis.ambient_occlusion` and fill the defaults.

    Parameters
    ----------
    params : dict
        Keyword arguments, names as declared in :mod:`stelaevis.capabilities`.
    stats : MeshStats
        The whole mesh's statistics.

    Returns
    -------
    dict
        The resolved parameters (method as a list).
    """
    from stelaevis.occlusion import ambient as A

    p = _declared("ambient_occlusion", params)
    methods = A._methods_list(p["method"])
    for m in methods:
        if m in _UNTILED:
            raise InvalidParameterError(f"method {m!r} cannot be tiled: {_UNTILED[m]}")
    r = A._check_positive("radius (mm)", p["radius"])
    # the in-core default of vo (samples=None) is the exact VO, whose voxel grid is the whole
    # mesh's: tile by tile the sampled method runs instead, with TILED_SAMPLES unless a count
    # is given; the count drawn is what the output records
    samples = TILED_SAMPLES if p["samples"] is None else p["samples"]
    samples = int(A._check_positive("samples", samples, integer=True))
    A._check_positive("azimuths", p["azimuths"], integer=True)
    if int(A._check_positive("elevations", p["elevations"], integer=True)) < 2:
        raise InvalidParameterError(f"elevations must be >= 2, got {p['elevations']}")
    if p["frame"] not in (None, "bfrp", "vertex"):
        raise InvalidParameterError(f"frame must be 'bfrp' or 'vertex', got {p['frame']!r}")
    if p["epsilon"] is not None:
        A._check_positive("epsilon (mean edge lengths)", p["epsilon"], strict=False)
    ell = float(stats.mean_edge)
    if r <= ell:
        raise InvalidParameterError(
            f"radius {r:g} mm is not larger than the mean edge length {ell:.3g} mm: the ball "
            "would see only the vertex's own triangles. Is the mesh in mm? Choose r of 1-3 "
            "groove widths, e.g. 10 mm for deer stones")
    return dict(p, method=methods, radius=r, samples=samples, seed=int(p["seed"]),
                azimuths=int(p["azimuths"]), elevations=int(p["elevations"]),
                mask_border=bool(p["mask_border"]), grey=bool(p["grey"]))


def ao_halo(params: dict, stats) -> float:
    """Reach of the occlusion kernels around a vertex, mm.

    * chords and samples lie in the ball B(P, r); a chord that crosses nothing looks for the
      nearest crossings up to the winding radius 2r past its ends, and the winding number
      counts the faces within 2r of a point of the chord: 3r;
    * the best-fit plane at P blends the planes of its 4 nearest sites (cells of r/3) fitted on
      the cells (r/6) within r of them: about 2.5r;
    * the height-field certificate reads the 27 cells of side r around P's cell: 2r;
    * the horizon methods (svf, po, no) cast rays of length r.

    * near an open edge (the vertices within r of one), rays are also stopped by the skirt,
      a band continuing the open edges ``SKIRT_REACH`` r (2r) past them, whose reach is cut
      where the band comes within t/2 of other surface (t ≤ 2r along it): r + 2r + r = 4r.

    Plus the longest edge twice (faces reaching into those balls are whole) and 2 %.
    """
    from stelaevis.occlusion.ambient import SKIRT_REACH

    r = float(params["radius"])
    reach = max(3.0, 1.0 + 1.5 * float(SKIRT_REACH)) * r
    return HALO_MARGIN * reach + 2.0 * float(stats.max_edge)


def _kinds(p: dict) -> dict:
    """Method -> the frame it uses ("bfrp" or "vertex"), by the in-core rule."""
    from stelaevis.occlusion.ambient import _KERNELS

    return {m: _KERNELS[m].frame(p["frame"]) for m in p["method"]}


def ao_outputs(p: dict) -> dict:
    """The per-vertex arrays a tile returns: array name -> (dtype code, width)."""
    from stelaevis._core import names as N
    from stelaevis.occlusion.ambient import ARRAY_NAMES

    out = {}
    for m in p["method"]:
        out[ARRAY_NAMES[m]] = ("f8", 1)
        if m == "vo":
            out[N.VO_FRACTION] = ("f8", 1)
    return out


def tile_context(tm, frame):
    """The mesh context of a tile, in the whole mesh's frame.

    Its ray scene and best-fit-plane grids are centred on the whole mesh's centroid and its
    mean edge length is the whole mesh's, so that the in-core kernels give the tile's core
    vertices their in-core values; held while the tile runs, so that the kernels that look a
    context up (:func:`stelaevis._core.context.context_of`) find this one.
    """
    from stelaevis._core.context import MeshContext

    return MeshContext(tm.V, tm.F, center=frame.center, mean_edge=frame.mean_edge)


def ao_run(tm, p: dict, frame) -> dict:
    """In-core :func:`stelaevis.ambient_occlusion` kernels on one tile, core vertices only.

    Parameters
    ----------
    tm : TileMesh
        The tile (core and halo).
    p : dict
        Resolved parameters (:func:`ao_resolve`).
    frame : Frame
        The whole mesh's frame.

    Returns
    -------
    dict
        ``arrays`` (per core vertex) and ``extra`` (the open edges the tile owns).
    """
    from stelaevis._core import names as N
    from stelaevis.occlusion import ambient as A
    from stelaevis.tiles.extract import open_edges

    V, F = tm.V, tm.F
    core = np.flatnonzero(tm.core)
    r, samples, seed = p["radius"], p["samples"], p["seed"]
    ctx = tile_context(tm, frame)
    kinds = _kinds(p)
    frames = {"bfrp": None, "vertex": None}
    if "bfrp" in kinds.values():
        # the context's frames, as in-core: the same planes bit for bit at the core vertices
        # (the open-border chords of VO bisect against the surface and would amplify any
        # rounding difference), and the ones the open-edge skirt is built with
        frames["bfrp"] = ctx.frames(r)[0]
    if "vertex" in kinds.values():
        frames["vertex"] = ctx.vertex_normals
    tracer = A.shared_tracer(V, F, r, context=ctx)
    # the ray step of the whole mesh (its largest centred coordinate), not the tile's
    tracer.shared_cache["extent"] = float(frame.extent)

    arrays: dict[str, np.ndarray] = {}
    vo_res = None
    kw = dict(epsilon=p["epsilon"], tracer=tracer, vertices=core, context=ctx)
    for m in p["method"]:
        nrm = frames[kinds[m]]
        if m in ("ao_sphere", "ao_hemisphere", "ao_hemisphere_bfrp"):
            arrays[A.ARRAY_NAMES[m]] = A.sphere_ao(V, F, r, samples, seed=seed,
                                                   hemisphere=m != "ao_sphere", normals=nrm,
                                                   _tag=m, **kw)
        elif m == "svf":
            arrays[N.SVF] = A.sky_view_factor(V, F, r, azimuths=p["azimuths"],
                                              elevations=p["elevations"], normals=nrm, **kw)
        elif m in ("po", "no"):
            arrays[A.ARRAY_NAMES[m]] = A.openness(V, F, r, negative=(m == "no"),
                                                  azimuths=p["azimuths"],
                                                  elevations=p["elevations"], normals=nrm,
                                                  **kw)
        elif m.startswith("vo"):
            if vo_res is None:
                vo_res = A.volumetric_obscurance(V, F, r, samples, seed=seed, normals=nrm, **kw)
            arrays[A.ARRAY_NAMES[m]] = vo_res[m]
            if m == "vo":
                arrays[N.VO_FRACTION] = vo_res["vo_fraction"]
    # the open edges this tile owns (the lower end is a core vertex): each counted once
    be = open_edges(tm)
    lower = np.minimum(tm.gid[be[:, 0]], tm.gid[be[:, 1]])
    own = tm.core[np.where(tm.gid[be[:, 0]] == lower, be[:, 0], be[:, 1])]
    be = be[own]
    edges = np.stack([V[be[:, 0]], V[be[:, 1]]], axis=1) if len(be) else np.empty((0, 2, 3))
    return {"arrays": arrays, "extra": {"open_edges": edges}}


def ao_finish(ctx) -> dict:
    """Open-border flags (within r of an open edge of the whole mesh), grey map and RGB.

    The open edges of every tile are gathered (each once), sampled as
    :func:`stelaevis._core.meshutil.distance_to_boundary` samples them, and every vertex is
    tested against them in blocks; the grey map's deciles are taken over all reliable vertices
    (the rule of :func:`stelaevis.grey_map`).
    """
    from scipy.spatial import cKDTree

    from stelaevis._core import names as N
    from stelaevis.occlusion.ambient import ARRAY_NAMES, INVERTED

    p, stats, store = ctx.params, ctx.stats, ctx.store
    r = p["radius"]
    n = stats.n_vertices
    edges = ctx.gather_extra("open_edges")
    edges = np.concatenate(edges) if edges else np.empty((0, 2, 3))
    store.create(N.OPEN_BORDER, "u1", 1, fill=0)
    n_border = 0
    if p["mask_border"] and len(edges):
        a, b = edges[:, 0], edges[:, 1]
        L = np.linalg.norm(b - a, axis=1)
        # the samples of the in-core border test: every quarter of the unique-edge mean
        step = max(float(stats.mean_edge) / 4.0, 1e-12)
        k = np.maximum(np.ceil(L / step).astype(int), 1)
        idx = np.repeat(np.arange(len(edges)), k)
        t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
        pts = np.vstack([a[idx] + t[:, None] * (b - a)[idx], b])
        tree = cKDTree(pts)
        # only vertices in the 27 cells (side r) around a sample's cell can be within r of it
        o = np.asarray(stats.lo, float) - 2 * r
        keys = _cell_keys(pts, r, o)
        near = np.unique((keys[:, None, :] + _OFFS[None]).reshape(-1, 3) @ _PACK)
        for s, P in ctx.ply.vertex_chunks(ctx.block):
            kv = _cell_keys(P, r, o) @ _PACK
            pos = np.minimum(np.searchsorted(near, kv), len(near) - 1)
            cand = np.flatnonzero(near[pos] == kv)
            flag = np.zeros(len(P), np.uint8)
            if len(cand):
                d, _ = tree.query(P[cand], workers=-1, distance_upper_bound=r)
                flag[cand] = d < r
            store.write(N.OPEN_BORDER, s, flag)
            n_border += int(flag.sum())
    out = {"open_edges": int(len(edges)), "border_vertices": n_border}
    if p["grey"]:
        first = ARRAY_NAMES[p["method"][0]]

        def reliable():       # the values grey_map takes its deciles from, block by block
            for s in range(0, n, ctx.block):
                v = store.read(first, s, s + ctx.block)
                ok = (store.read(N.OPEN_BORDER, s, s + ctx.block) == 0) & np.isfinite(v)
                yield v[ok]

        store.create(N.GREY, "u1", 1, fill=128)
        store.create(N.RGB, "u1", 3, fill=128)
        qlo, qhi = blocked_quantiles(reliable, [0.1, 0.9])      # np.quantile's, exactly
        limits = None
        if qlo is not None:
            limits = [qlo, qhi]
            inv = p["method"][0] in INVERTED
            for s in range(0, n, ctx.block):
                e = min(s + ctx.block, n)
                gg = _grey_block(store.read(first, s, e), qlo, qhi, inv)
                store.write(N.GREY, s, gg)
                store.write(N.RGB, s, np.repeat(gg[:, None], 3, axis=1))
        out["grey_limits"] = limits
    return out


_OFFS = np.stack(np.meshgrid(*([np.arange(-1, 2)] * 3), indexing="ij"), -1).reshape(-1, 3)
_PACK = np.array([1 << 42, 1 << 21, 1], dtype=np.int64)


def _cell_keys(P: np.ndarray, size: float, origin: np.ndarray) -> np.ndarray:
    """Integer cell coordinates (side ``size``) from ``origin`` (below every point).

    Clipped to 21 bits per axis (2 M cells: 20 km at r = 10 mm; beyond, cells merge, still correct).
    """
    return np.clip(np.floor((P - origin) / size).astype(np.int64), 1, (1 << 21) - 2)


def _grey_block(a: np.ndarray, qlo: float, qhi: float, invert: bool) -> np.ndarray:
    """:func:`stelaevis.grey_map` for one block, with the global limits."""
    out = np.full(len(a), 128, dtype=np.uint8)
    ok = ~np.isnan(a)
    if qhi > qlo:
        y = (np.clip(a[ok], qlo, qhi) - qlo) / (qhi - qlo)
        gg = np.rint(255.0 * y).astype(np.uint8)
        out[ok] = 255 - gg if invert else gg
    return out


# ------------------------------------------------------------------------------ curvature
def cc_resolve(params: dict, stats) -> dict:
    """Check the parameters of :func:`stelaevis.curvature_coloring` and fix the automatic ones.

    The automatic radius (3 mean edge lengths, the streamed ℓ̄) and base scale (10 radii) are
    fixed once for the whole mesh.

    Parameters
    ----------
    params : dict
        Keyword arguments, names as declared in :mod:`stelaevis.capabilities`.
    stats : MeshStats
        The whole mesh's statistics.

    Returns
    -------
    dict
        The resolved parameters.
    """
    from stelaevis.dor import curvatures as C

    p = _declared("curvature_coloring", params)
    if p.pop("reuse"):
        raise InvalidParameterError("reuse=True cannot be tiled: the tiled run computes κ_p "
                                    "once; rerun the colour step with another lam instead")
    if p["colormap"] not in ("grey", "diverging"):
        raise InvalidParameterError(
            f"colormap must be 'grey' or 'diverging', got {p['colormap']!r}")
    if p["method"] not in ("cubic", "rusinkiewicz"):
        raise InvalidParameterError(
            f"method must be 'cubic' or 'rusinkiewicz' (C is needed), got {p['method']!r}")
    lam = None if p["lam"] is None else C._positive("lam", p["lam"])
    if stats.n_vertices < 10:
        raise InvalidMeshError(f"mesh has {stats.n_vertices} vertices: curvature needs at "
                               "least 10")
    ell = float(stats.mean_edge)
    rus = p["method"] == "rusinkiewicz"
    need = 1.0 if rus else 2.5
    radius = C._positive("radius", p["radius"])
    auto_radius = radius is None
    if radius is None:
        radius = C.RADIUS_EDGES * ell
    elif radius < need * ell:
        raise InvalidParameterError(
            f"radius {radius:g} mm is below {need:g} mean edge lengths ({need * ell:.3g} mm): "
            f"the ball holds too few vertices for a {'smoothing' if rus else 'cubic'} fit; use "
            f"at least {need * ell:.3g} mm (default {C.RADIUS_EDGES:g} edges = "
            f"{C.RADIUS_EDGES * ell:.3g} mm)")
    if p["base_scale"] is not None and float(p["base_scale"]) == 0.0:
        base = None
    else:
        base = C._positive("base_scale", p["base_scale"])
        base = C.BASE_FACTOR * radius if base is None else base
        if base <= radius:
            raise InvalidParameterError(
                f"base_scale ({base:g} mm) must exceed radius ({radius:g} mm): the base is "
                "the surface smoothed at a larger scale (use 0 to keep the base curvature)")
    return dict(radius=float(radius), base_scale=base, lam=lam, colormap=p["colormap"],
                method=p["method"], radius_auto=auto_radius, mean_edge=ell,
                ring_passes=C.ring_passes(float(radius), ell))


def cc_halo(params: dict, stats) -> float:
    """Reach of the curvature colouring around a vertex, mm.

    * the frames: area normals averaged over 2 rings; the fit: the neighbours within r;
    * the prominent direction: 2 passes of ``k`` 1-ring averages (``ring_passes``) of the
      fitted line tensors (Rusinkiewicz: k more passes for its tensors);
    * the base (radius R_B): the 4 nearest cells (side h = R_B/4) of a vertex, each averaging
      the cells within R_B, each cell the mean of its vertices: R_B + 2h + √3 h ≈ 1.93 R_B,
      plus the fit radius for the tensors of those vertices.

    Rings are counted in longest edges; plus 4 longest edges and 2 %.
    """
    r = float(params["radius"])
    e = float(stats.max_edge)
    k = int(params["ring_passes"])
    rings = 2 * k + (k if params["method"] == "rusinkiewicz" else 0) + 3
    reach = r + rings * e
    if params["base_scale"] is not None:
        R = float(params["base_scale"])
        reach = max(reach, R * (1.5 + np.sqrt(3) / 4) + r + 3 * e)
    return HALO_MARGIN * reach + 4 * e


def cc_outputs(p: dict) -> dict:
    """The per-vertex arrays a tile returns: array name -> (dtype code, width)."""
    from stelaevis._core import names as N

    return {N.PROMINENT_DIR: ("f8", 3), N.PROMINENT_CURVATURE: ("f8", 1)}


def cc_run(tm, p: dict, frame) -> dict:
    """In-core :func:`stelaevis.curvature_coloring` kernels on one tile (κ_p, v_p)."""
    from stelaevis._core import names as N
    from stelaevis.dor import _jet
    from stelaevis.dor import curvatures as C

    V, F = tm.V, tm.F
    core = np.flatnonzero(tm.core)
    radius = p["radius"]
    ctx = tile_context(tm, frame)       # held: the kernels' mean edge is the whole mesh's
    if p["method"] == "rusinkiewicz":
        jet, A, k = C._rusinkiewicz_jet(V, F, radius, None, ell=p["mean_edge"])
        field = C.Field(V, F, radius, jet, None, _ring=(A, k))
    else:
        A = C.ring_matrix(F, len(V))
        normals = C.smoothed_normals(V, F, A=A)
        nb = _jet.ball(V, radius, area_per_point=frame.area_per_vertex, normals=normals,
                       center=frame.center)
        jet = _jet.jet_fit(V, normals, nb, cubic=True)
        del nb
        field = C.Field(V, F, radius, jet, None, _ring=(A, C.ring_passes(radius,
                                                                         p["mean_edge"])))
    degenerate = int(np.count_nonzero(field.jet.degenerate[core]))
    C.prominent(field, p["base_scale"], origin=frame.lo, center=frame.center)
    del ctx
    return {"arrays": {N.PROMINENT_DIR: field.prominent_dir[core],
                       N.PROMINENT_CURVATURE: field.kappa_p[core]},
            "extra": {"degenerate": degenerate}}


def cc_finish(ctx) -> dict:
    """The fit-support check, the automatic contrast and the colour, in blocks.

    The automatic contrast is λ = 1.5 / P99 |κ_p| over the whole mesh; the colour is
    atan(λ κ_p) with its RGB.
    """
    from stelaevis._core import names as N
    from stelaevis.dor import curvatures as C

    p, n = ctx.params, ctx.stats.n_vertices
    bad = sum(int(x) for x in ctx.gather_extra("degenerate")) / max(n, 1)
    if bad > 0.5:
        raise InvalidParameterError(
            f"{100 * bad:.0f} % of the vertices have too few neighbours within radius "
            f"{p['radius']:g} mm for the fit: increase the radius (the mesh may be sparser than "
            "its mean edge length suggests)")
    store = ctx.store
    lam = p["lam"]
    if lam is None:           # auto_lambda over the whole mesh: 1.5 / P99 |κ_p|, in blocks

        def absolute():
            for s in range(0, n, ctx.block):
                a = np.abs(store.read(N.PROMINENT_CURVATURE, s, s + ctx.block))
                yield a[np.isfinite(a)]

        ref = blocked_quantiles(absolute, [99 / 100])[0]
        lam = C.LAMBDA_C / ref if ref is not None and ref > 0 else 1.0
    store.create(N.CURVATURE_COLOR, "f8", 1)
    store.create(N.RGB, "u1", 3)
    for s in range(0, n, ctx.block):
        e = min(s + ctx.block, n)
        v = np.arctan(lam * store.read(N.PROMINENT_CURVATURE, s, e))
        store.write(N.CURVATURE_COLOR, s, v)
        store.write(N.RGB, s, C.colour_values(v, p["colormap"]))
    return {"curvature_lambda": float(lam), "lam_auto": p["lam"] is None}


# --------------------------------------------------------------------------------- relief
def relief_resolve(params: dict, stats) -> dict:
    """Check the parameters of :func:`stelaevis.extract_relief` and fix the automatic ones.

    The automatic base scale (8 mm, or 1/20 of the whole mesh's diagonal) and minimum area
    (40 mean vertex areas) are fixed once for the whole mesh.
    """
    p = _declared("extract_relief", params)
    if p["mode"] not in ("auto", "raised", "sunken"):
        raise InvalidParameterError(f"mode must be auto, raised or sunken, not {p['mode']!r}")
    if p["covariance"] == "auto":       # decided from all heights at once: tied when tiled
        p["covariance"] = "tied"
    if p.get("method") == "hysteresis":
        # the hysteresis growth runs over the whole mesh's vertex graph: tiled, the relief is
        # the mixture cut (recorded in the manifest and the output's comment)
        p["method"] = "mixture"
        p["tiled_note"] = "method hysteresis -> mixture (its growth needs the whole mesh)"
    if p["covariance"] not in ("tied", "full"):
        raise InvalidParameterError("covariance must be 'tied' or 'full' when tiled ('auto' "
                                    "decides from all relief heights at once)")
    diag = float(np.linalg.norm(np.asarray(stats.hi) - np.asarray(stats.lo)))
    sigma = min(8.0, diag / 20.0) if p["base_scale"] is None else float(p["base_scale"])
    if not np.isfinite(sigma) or sigma <= 0:
        raise InvalidParameterError(f"base_scale must be a positive length in mm, got "
                                    f"{p['base_scale']!r}")
    if sigma < 2 * stats.mean_edge:
        raise InvalidParameterError(
            f"base_scale {sigma:g} mm is below twice the mean edge length "
            f"({stats.mean_edge:.3g} mm): use a scale of at least the half-width of the relief")
    min_area = 40.0 * stats.area / max(stats.n_vertices, 1) if p["min_area"] is None \
        else float(p["min_area"])
    return dict(p, base_scale=sigma, min_area=min_area, seed=int(p["seed"]))


def relief_halo(params: dict, stats) -> float:
    """Reach of the relief extraction's *local* steps around a vertex, mm.

    Base normals are Gaussians of σ_B truncated at 4σ_B, in pass 1, then in pass 2 with the
    pass-1 relief (dilated by σ_B/4) left out, then the local base level, a Gaussian at σ_B
    (4σ_B): 12.25σ_B.
    The height integration and the mixture split are global: the tiles' base levels are
    reconciled and the split made once in the global pass (see ``docs/scale.md``).
    """
    sigma = params.get("base_scale") or 8.0
    return HALO_MARGIN * 12.25 * float(sigma) + 4 * float(stats.max_edge)


def relief_outputs(p: dict) -> dict:
    """The per-vertex arrays a tile returns (``_tile``, ``_area``: bookkeeping, not output)."""
    from stelaevis._core import names as N

    return {N.RELIEF_HEIGHT: ("f8", 1), "_tile": ("i4", 1), "_area": ("f8", 1)}


def relief_run(tm, p: dict, frame) -> dict:
    """In-core :func:`stelaevis.extract_relief` on the tile.

    Heights of the core and of the band of neighbouring cores within 2σ_B of this core (for
    the base-level reconciliation).
    """
    import pyvista as pv

    from stelaevis._core import meshutil
    from stelaevis._core import names as N
    from stelaevis.relief.extraction import extract_relief

    mesh = pv.PolyData.from_regular_faces(tm.V, tm.F)
    kw = {k: p[k] for k in declared_defaults("extract_relief")}
    out = extract_relief(mesh, **kw)
    h = np.asarray(out.point_data[N.RELIEF_HEIGHT], dtype=np.float64)
    core = tm.core
    lo, hi = np.asarray(tm.box[0]), np.asarray(tm.box[1])
    band_w = 2.0 * p["base_scale"]
    band = ~core & np.all((tm.V >= lo - band_w) & (tm.V <= hi + band_w), axis=1)
    areas = meshutil.vertex_areas(tm.V, tm.F)
    return {"arrays": {N.RELIEF_HEIGHT: h[core],
                       "_tile": np.full(int(core.sum()), tm.index, np.int32),
                       "_area": areas[core]},
            "extra": {"band_gid": tm.gid[band], "band_h": h[band]}}


def relief_finish(ctx) -> dict:
    """Reconcile the tiles' base levels, then one mixture split for the whole mesh.

    Each tile's heights are known up to its own base level (the integration constant and the
    reference of its part). For every pair of neighbouring tiles (t, s) the median of
    h_s − h_t over the vertices of s's core in t's band estimates c_t − c_s; the offsets c
    solve that graph least-squares problem (weighted by the band sizes, gauge: area-weighted
    mean 0) and are added tile by tile. The relief mask is then the side of the mixture
    threshold (:func:`stelaevis.relief.extraction.gmm_threshold` on an area-weighted sample of
    up to 2 M vertices) given by ``mode``.
    """
    from stelaevis._core import names as N
    from stelaevis.relief.threshold import gmm_threshold, split_at_threshold

    p, stats, store = ctx.params, ctx.stats, ctx.store
    n, T = stats.n_vertices, ctx.n_tiles
    owner = store.load("_tile")
    hcore = store.load(N.RELIEF_HEIGHT)
    rows, rhs, wts = [], [], []
    bands = ctx.gather_extra("band_gid")
    bh = ctx.gather_extra("band_h")
    for t, (g, ht) in enumerate(zip(bands, bh)):
        if len(g) == 0:
            continue
        s_of = owner[g]
        d = hcore[g] - ht
        for s in np.unique(s_of):
            sel = s_of == s
            if s == t or sel.sum() < 10:
                continue
            rows.append((t, int(s)))
            rhs.append(float(np.median(d[sel])))        # ≈ c_t - c_s
            wts.append(float(sel.sum()))
    c = np.zeros(T)
    if rows:
        A = np.zeros((len(rows) + 1, T))
        b = np.zeros(len(rows) + 1)
        w = np.sqrt(np.asarray(wts) / max(wts))
        for k, (t, s) in enumerate(rows):
            A[k, t], A[k, s], b[k] = w[k], -w[k], w[k] * rhs[k]
        area_t = np.bincount(owner, weights=store.load("_area"), minlength=T)
        A[-1] = area_t / max(area_t.sum(), 1e-300)        # gauge: area-weighted mean 0
        c = np.linalg.lstsq(A, b, rcond=None)[0]
    del hcore
    for s0 in range(0, n, ctx.block):
        e0 = min(s0 + ctx.block, n)
        h = store.read(N.RELIEF_HEIGHT, s0, e0) + c[owner[s0:e0]]
        store.write(N.RELIEF_HEIGHT, s0, h)
    # one mixture for the whole mesh, on an area-weighted sample
    h = store.load(N.RELIEF_HEIGHT)
    areas = store.load("_area")
    ok = np.isfinite(h)
    trim = None if p["mode"] == "auto" else p["mode"]
    gm = gmm_threshold(h[ok], areas[ok], max_samples=2_000_000, covariance=p["covariance"],
                       trim=trim, seed=p["seed"])
    mask, kind = split_at_threshold(h, gm, p["mode"])
    store.create(N.RELIEF_MASK, "u1", 1, fill=0)
    if mask is not None:
        for s0 in range(0, n, ctx.block):
            store.write(N.RELIEF_MASK, s0, mask[s0:s0 + ctx.block].astype(np.uint8))
    return {"offsets_mm": c.tolist(), "threshold_mm": gm["tau"], "kind": kind,
            "mixture": gm, "pairs": len(rows)}


AMBIENT_OCCLUSION = TileSpec("ambient_occlusion", ao_resolve, ao_halo, ao_run, ao_finish,
                               800.0, ao_outputs)
CURVATURE_COLORING = TileSpec("curvature_coloring", cc_resolve, cc_halo, cc_run, cc_finish,
                                1000.0, cc_outputs)
EXTRACT_RELIEF = TileSpec("extract_relief", relief_resolve, relief_halo, relief_run,
                            relief_finish, 1500.0, relief_outputs)

#: capability name -> tile specification, for the capabilities the built-in declarations
#: (:mod:`stelaevis.capabilities`) name here with ``tiles=``
CAPABILITIES: dict[str, TileSpec] = {c.name: c for c in
                                       (AMBIENT_OCCLUSION, CURVATURE_COLORING, EXTRACT_RELIEF)}

#: capability name -> ``halo(params, mesh_stats)`` in mm (params as resolved)
HALOS: dict[str, Callable] = {name: c.halo for name, c in CAPABILITIES.items()}


def tileable() -> list[str]:
    """The registered capabilities that can run tile by tile (declared with ``tiles=``)."""
    from stelaevis import registry

    return sorted(c.name for c in registry.capabilities() if getattr(c, "tiles", None))


def get(name: str) -> TileSpec:
    """The tile specification of capability ``name``, from its declaration's ``tiles=``.

    Raises
    ------
    InvalidParameterError
        ``name`` is not a capability, or one that cannot be tiled (the message names those
        that can).
    """
    import importlib

    from stelaevis import registry

    try:
        decl = registry.get(name)
    except (KeyError, InvalidParameterError):
        decl = None
    target = getattr(decl, "tiles", None)
    if not target:
        raise InvalidParameterError(f"capability {name!r} cannot be tiled; tiled: "
                                    f"{', '.join(tileable())}")
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def halo(name: str, params: dict, mesh_stats) -> float:
    """The halo (mm) of capability ``name`` for ``params`` on a mesh with ``mesh_stats``.

    ``params`` are resolved first where the capability is tiled (automatic values fixed), so
    ``halo("curvature_coloring", {}, stats)`` is the halo of the default radius.
    """
    cap = get(name)
    return float(cap.halo(cap.resolve(dict(params), mesh_stats), mesh_stats))
