"""Ambient-occlusion family on whole meshes (Part II; ALGORITHMS.md §A1–A7).

Ten per-vertex scalars, all computed by ray casting on the mesh itself (no projection):

=====================  ================================  ========  =================  =========
method (array name)    what                              plane     carving            grey
=====================  ================================  ========  =================  =========
``ao_sphere``          free fraction of the ball (A1)    0.5       < 0.5              dark
``ao_hemisphere``      free fraction, half ball on n_P   1         < 1                dark
``ao_hemisphere_bfrp`` same, half ball on the BFRP n     1         < 1                dark
``svf``                3D sky-view factor (A3)           1         < 1                dark
``po``                 3D positive openness, rad (A4)    π/2       < π/2              dark
``no``                 3D negative openness, rad         π/2       > π/2              inverted
``vo``                 V_free / V_solid in the ball (A5) 1         < 1                dark
``vo_positive``        free fraction, upper half ball    1         < 1                dark
``vo_negative``        solid fraction, lower half ball   1         1 (convex < 1)     inverted
``gi``                 visible fraction of lights (A6)   0.5       < 0.5              dark
=====================  ================================  ========  =================  =========

``vo`` also stores ``vo_fraction`` = V_free / V_ball = VO / (1 + VO) in [0, 1]. Every method
writes ``open_border`` (1 = within r of an open edge: the ball or hemisphere reaches past the
scanned surface; information only, those vertices are left out of the grey-scale limits and of
:mod:`stelaevis.evaluate`). There every method sees the surface continued past its open edges
(the exact VO's extension): samples and chords that cross no surface are decided by the
nearest surface point (:meth:`~stelaevis.occlusion._inside.Tracer.side_inside`), rays are also
stopped by a skirt along the open edges (:class:`~stelaevis.occlusion._inside.Skirt`), so an
open scan gives what the closed object gives (docs/occlusion.md, "Up to the open border").

Kernels are numpy functions on ``(V, F)``; :func:`ambient_occlusion` is the thin PyVista face.
Inside/outside decisions use oriented crossings on short segments, robust to holes and to a
missing base (:mod:`stelaevis.occlusion._inside`).

``method="vo"`` is by default the exact VO, the noise-free limit of the line samples
(:mod:`stelaevis.occlusion.exact`; ``method="vo_exact"`` is the same); with ``samples=`` it is
the sampled VO of Part II. Presets: ``samples=200`` reproduces the paper's comparison; 10–16
samples ("fast") are enough for the sampled VO (line samples integrate one dimension exactly)
and are the default of the other Monte Carlo methods. A fixed ``seed`` gives identical results
on every run; the random numbers of a vertex are a counter-based hash of its coordinates, the
seed and the method, so they do not depend on chunking, vertex order or the rest of the mesh.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names as N
from stelaevis._core.deprecation import renamed
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.documents.colour import grey_map

if TYPE_CHECKING:
    import pyvista as pv

    from stelaevis._core.context import MeshContext
    from stelaevis.occlusion._inside import Tracer

METHODS = (
    "ao_sphere", "ao_hemisphere", "ao_hemisphere_bfrp", "svf", "po", "no",
    "vo", "vo_positive", "vo_negative", "gi",
)
#: the methods without sampling or rays (the exact VO); ``method=`` takes both sets
EXACT_METHODS = ("vo_exact",)
ARRAY_NAMES = {
    "ao_sphere": N.AO_SPHERE, "ao_hemisphere": N.AO_HEMISPHERE,
    "ao_hemisphere_bfrp": N.AO_HEMISPHERE_BFRP, "svf": N.SVF, "po": N.PO, "no": N.NO,
    "vo": N.VO, "vo_positive": N.VO_POSITIVE, "vo_negative": N.VO_NEGATIVE, "gi": N.GI,
    "vo_exact": N.VO,
}
#: methods whose high values mean "closed/convex" for carvings: inverted in the grey map
INVERTED = frozenset({"no", "vo_negative"})
PRESETS = {"comparison": 200, "fast": 16}
#: the methods that draw samples (``samples=``); the others ignore it
SAMPLED_METHODS = frozenset({"ao_sphere", "ao_hemisphere", "ao_hemisphere_bfrp", "vo",
                             "vo_positive", "vo_negative"})
#: the sample count of a sampled method when ``samples=None`` (the fast preset)
DEFAULT_SAMPLES = PRESETS["fast"]

RAY_BUDGET = 1 << 18          # rays per chunk: ~25 MB of working arrays (cache-friendlier)
DEFAULT_EPSILON = 1e-3        # ray-origin offset, in mean edge lengths (§0.1)
#: how far (in r) the open edges are continued for the rays of svf, po, no and gi
SKIRT_REACH = 2.0
_METHOD_TAG = {m: i + 1 for i, m in enumerate(METHODS)}


# ------------------------------------------------------------------------------ helpers
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _mix(z: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (a bijective 64-bit hash), vectorised; wraps modulo 2^64."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _uniforms(seed: int, method: str, P: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Uniform numbers in [0, 1) (float32, 2^-32 resolution) per vertex at ``P``: (nv, *shape).

    Counter-based: the stream of a vertex is a hash of (its coordinates, seed, method), so a
    vertex gets the same samples whatever the chunking, the vertex order or the rest of the
    mesh (an open scan and its closed version, a crop) -- results are reproducible and
    directly comparable vertex by vertex. Each 64-bit hash gives two 32-bit numbers.
    """
    m = int(np.prod(shape))
    nh = (m + 1) // 2
    with np.errstate(over="ignore"):
        bits = np.ascontiguousarray(P, dtype=np.float64).view(np.uint64).reshape(-1, 3)
        k = _mix(np.uint64(int(seed) & 0xFFFFFFFFFFFF) * _GOLDEN
                 + np.uint64(_METHOD_TAG[method]))
        for c in range(3):
            k = _mix(bits[:, c] ^ k)
        ctr = np.arange(1, nh + 1, dtype=np.uint64) * _GOLDEN
        z = _mix(k[:, None] + ctr[None, :])
    u = np.empty((len(P), 2 * nh), dtype=np.float32)
    # top 24 bits of each half: exactly representable in float32, strictly below 1
    u[:, :nh] = (z >> np.uint64(40)).astype(np.float32) * np.float32(2.0 ** -24)
    u[:, nh:] = ((z >> np.uint64(8)) & np.uint64(0xFFFFFF)).astype(np.float32) * \
        np.float32(2.0 ** -24)
    return u[:, :m].reshape(len(P), *shape)


#: at least this many chunks per pass when the mesh has enough vertices: the progress bar then
#: moves in steps of at most 5 % (the samples do not depend on the chunking)
MIN_CHUNKS = 20
#: chords near open edges decided together by :func:`_virtual_chords`: held, their 25 bytes
#: and their vertices' rows of 192 bytes (16 chords), at most ~57 MB
VIRTUAL_BATCH = 1 << 18
#: the per-vertex sums over the chords compiled (:func:`._segment_kernels.vo_sums`); False:
#: the numpy reference
COMPILED_SUMS = True


def _vertex_chunks(n: int, per_vertex_rays: int):
    """Chunks of vertex positions of about RAY_BUDGET rays each, and at least MIN_CHUNKS."""
    step = max(RAY_BUDGET // max(int(per_vertex_rays), 1), 1)
    step = max(min(step, -(-n // MIN_CHUNKS)), 1)
    for i in range(0, n, step):
        yield i, min(i + step, n)


def _normals_of(rng_std: np.ndarray) -> np.ndarray:
    ln = np.linalg.norm(rng_std, axis=-1, keepdims=True)
    return rng_std / np.maximum(ln, 1e-300)


def _sel(vertices, n):
    return np.arange(n) if vertices is None else np.asarray(vertices, dtype=np.int64)


def _context(V, F, context):
    """The mesh context of (V, F): ``context`` if given, else the shared one of this geometry."""
    from stelaevis._core.context import context_of

    return context_of(V, F, context=context)


def _tracer(ctx, tracer, radius):
    """``tracer`` if given, else the context's tracer for ``radius`` (its shared scene)."""
    return tracer if tracer is not None else _context_tracer(ctx, radius)


def _base_tracer(ctx):
    """The context's tracer on its ray scene: built once per mesh, whatever the radius."""
    from stelaevis.occlusion._inside import Tracer

    return ctx.cached("tracer_base", lambda: Tracer(ctx.points, ctx.faces, scene=ctx.ray_scene))


def _prime_scene(ctx) -> None:
    """Build the context's ray scene and its Embree BVH (built at the first query)."""
    rs = ctx.ray_scene
    rs.occluded(rs.center[None, :], np.array([[0.0, 0.0, 1e-3]]))


def _needs_priming(ctx, radius, kernels) -> bool:
    """Whether :func:`_prime` has something to build for these kernels on this context.

    Nothing for the exact VO alone on a closed mesh with
    :data:`stelaevis.occlusion.exact.COMPILED_COLUMNS`: its column crossings need no ray
    scene (no BVH, no Open3D import); nor on an open mesh with
    :data:`~stelaevis.occlusion.exact.COMPILED_CLOSEST` too (its extension's closest points
    are compiled as well).
    """
    if set(kernels) == {"vo_exact"}:
        from stelaevis.occlusion import exact

        if exact.COMPILED_COLUMNS and (ctx.is_closed or exact.COMPILED_CLOSEST):
            return False
    if ctx.get("ray_scene") is None:
        return True
    if "vo" in kernels or "vo_positive" in kernels or "vo_negative" in kernels:
        tr = ctx.get("tracer", radius=radius)
        return tr is None or not tr.has_cone_cells(radius)
    return False


def _sampled_vo(kernels) -> bool:
    return bool({"vo", "vo_positive", "vo_negative"} & set(kernels))


#: seconds the worker waits for the caller to enter the planes before building the BVH anyway
GATE_TIMEOUT = 30.0


def _prime(ctx, radius, kernels, gate=None) -> None:
    """What a first call builds once per mesh, in the order the kernels need it.

    The ray scene and its BVH; for the sampled VO then the tracer of r, the certificate's
    cells and, on an open mesh, the side test's pseudo-normals and the vertices within 3r of
    an open edge. Everything goes into the
    context (built once whichever thread asks first): the caller's thread takes the last
    three when it is done with the planes first (:func:`_prime_rest`).

    ``gate`` (a ``threading.Event``, optional): the BVH build waits for it (at most
    :data:`GATE_TIMEOUT` s). Open3D holds the GIL for the whole build (about 1 s per million
    triangles, on one core), so the caller's thread runs beside it only inside a compiled
    call it entered before; the caller opens the gate just before it enters the planes'
    single compiled call (:meth:`MeshContext.frames`, ``on_kernel``), which then runs on the
    other core while the BVH is built.
    """
    _ = ctx.ray_scene           # the scene's arrays (the BVH waits for the gate)
    if gate is not None:
        gate.wait(GATE_TIMEOUT)
    _prime_scene(ctx)
    if _sampled_vo(kernels):
        # the tracer after the BVH, not before: the BVH then starts as soon as the caller is
        # inside the planes (the tracer's arrays delayed it by 0.5-0.7 s of a 1 M first call,
        # and the planes ran beside them instead of beside the BVH)
        tr = _context_tracer(ctx, radius)
        tr.cone_cells(radius)
        if not ctx.is_closed:
            tr._pseudo_normals()
            _beyond_zone(ctx, radius)


def _prime_rest(ctx, radius, kernels) -> None:
    """The caller's share of :func:`_prime`, once its planes are done.

    The one-offs of the sampled VO that need no BVH: the 3r zone (the mesh's edges only),
    then, if the worker has built the tracer already, the certificate's cells and the
    pseudo-normals (the tracer's arrays). The caller never builds the scene itself (that
    would import Open3D on two threads at once, which some of its imports do not survive).
    One that the worker is building already is waited for (the context's and the tracer's
    locks), not built twice; none changes a value.
    """
    if not _sampled_vo(kernels):
        return
    if not ctx.is_closed:
        _beyond_zone(ctx, radius)
    tr = ctx.get("tracer", radius=radius)
    if tr is None:
        return
    tr.cone_cells(radius)
    if not ctx.is_closed:
        tr._pseudo_normals()


def _context_tracer(ctx, radius):
    """The tracer of winding radius 2r on the context's ray scene.

    The tracer of winding radius 2r on the context's ray scene, kept per radius (with the
    VO certificate's cell cones); the scene, the arrays and the winding tree are built once
    per mesh, whatever r.
    """
    return ctx.cached("tracer", lambda: _base_tracer(ctx).with_radius(2.0 * float(radius)),
                      radius=radius)


def _ell(ctx) -> float:
    """The mean edge length ℓ̄ of the mesh (the context's, computed once with its edges)."""
    return ctx.mean_edge_length


def _cached(tr, key, fn):
    """A radius-independent quantity kept on the tracer's mesh (shared by every radius)."""
    cache = getattr(tr, "shared_cache", None)
    if cache is None:
        return fn()
    if key not in cache:
        cache[key] = fn()
    return cache[key]


def _eps(ctx, epsilon) -> float:
    rel = DEFAULT_EPSILON if epsilon is None else float(epsilon)
    return rel * _ell(ctx)


def _delta(tr, eps):
    """Step past a crossing (mm): a few float32 ulps of the centred coordinates, at least ε."""
    ext = _cached(tr, "extent", lambda: float(np.abs(tr.Vc).max(initial=1.0)))
    return max(eps, 8.0 * np.finfo(np.float32).eps * ext, 1e-9)


def _border(ctx, radius) -> np.ndarray:
    """Bool per vertex: within r of an open edge (the ball reaches past the scanned surface)."""
    if ctx.is_closed:
        return np.zeros(ctx.n_points, dtype=bool)
    return ctx.open_border(radius).astype(bool)


def _beyond_zone(ctx, radius) -> np.ndarray:
    """Bool per vertex: within r + 2r of an open edge.

    A chord that crosses nothing is decided by the crossings up to 2r past its ends
    (:meth:`Tracer._beyond`), so the missing part can mislead the chords of vertices up to
    3r from an open edge; theirs are decided by the nearest surface point instead.
    """
    if ctx.is_closed:
        return np.zeros(ctx.n_points, dtype=bool)

    def build():
        from stelaevis._core import meshutil

        reach = 3.0 * float(radius)
        d = meshutil.distance_to_boundary(ctx.points, ctx.faces, max_distance=reach,
                                          boundary=(ctx.boundary_edges, ctx.mean_edge_length))
        # the same distances give the open-border flags of r (MeshContext.open_border's own
        # search, bounded at r, finds the same nearest samples below r): one search, not two
        ctx.cached("open_border", lambda: (d < float(radius)).astype(np.uint8), radius=radius)
        ctx.cached("zone_far", lambda: _far_of(d, ctx, radius), radius=radius)
        return d < reach

    return ctx.cached("beyond_zone", build, radius=radius)


def _far_of(d: np.ndarray, ctx, radius) -> np.ndarray:
    """Bool per vertex: more than 2r from every open edge (by the sampled distances ``d``).

    The sampled distance exceeds the exact one by at most half the sample step, ℓ̄/8
    (:func:`~stelaevis._core.meshutil.distance_to_boundary`), so the margin keeps the
    exact distance above 2r.
    """
    return d > 2.0 * float(radius) + ctx.mean_edge_length / 8.0


def _zone_far(ctx, radius) -> np.ndarray:
    """Bool per vertex: more than 2r from every open edge (all True on a closed mesh).

    No point q of the ball B(P, r) of such a vertex P has its nearest surface point on an
    open edge: |q − c(q)| ≤ |q − P| ≤ r < D − r ≤ dist(q, open edges), D the distance of P
    to the open edges. The side test (:meth:`~stelaevis.occlusion._inside.Tracer.side_inside`)
    flips in free space only where the nearest point is on an open edge (the surface
    continued past it), so the two ends of a chord of that ball which crosses no surface
    are on the same side: one closest-point query decides the chord, not two and a
    bisection (:func:`_virtual_chords`). Built with :func:`_beyond_zone`'s distances.
    """
    if ctx.is_closed:
        return np.ones(ctx.n_points, dtype=bool)

    def build():
        from stelaevis._core import meshutil

        d = meshutil.distance_to_boundary(ctx.points, ctx.faces,
                                          max_distance=3.0 * float(radius),
                                          boundary=(ctx.boundary_edges, ctx.mean_edge_length))
        return _far_of(d, ctx, radius)

    return ctx.cached("zone_far", build, radius=radius)


def _skirt(ctx, tr, radius):
    """The open edges continued by :data:`SKIRT_REACH` r (a :class:`_inside.Skirt`), or None.

    Kept in the context per radius; a closed mesh has none.
    """
    if ctx.is_closed:
        return None
    from stelaevis.occlusion._inside import Skirt

    return ctx.cached("skirt", lambda: Skirt(ctx.points, ctx.faces, ctx.boundary_edges,
                                             SKIRT_REACH * float(radius), tr.center,
                                             tr.threads, normals=ctx.frames(radius)[0]),
                      radius=radius)


def _virtual_chords(tr, Rn: np.ndarray, steps: int = 11,
                    same: np.ndarray | None = None) -> np.ndarray:
    """Inside fractions (lower, upper half) of chords that cross no real surface.

    For the chords ``Rn`` (float32 (k, 6), centred) on which Embree found no hit, the state
    of both ends is taken from the nearest surface point (:meth:`Tracer.side_inside`, the
    surface continued past its open edges); ``same`` (bool per chord, optional) marks the
    chords whose ends are known to be on one side (:func:`_zone_far`): one query at their
    middle decides them. Where the ends differ the crossing of the
    continued surface is where the chord meets the planes seen from both ends if they agree
    (within 2^-(steps+1) of the chord), else found by bisection, at most ``steps`` steps (to
    2^-steps of the chord), stopping at the step where the planes seen from both ends of the
    bracket agree. Returns their (k, 2) fractions of |d| inside on [0, ½] and [½, 1].
    """
    none = np.arange(len(Rn))
    Rn = np.asarray(Rn).astype(np.float64)
    a, d = Rn[:, :3], Rn[:, 3:]
    if same is None or not np.any(same):
        sa, ca, na = tr.side_planes(a)
        sb, cb, nb = tr.side_planes(a + d)
    else:
        # one side for the whole chord, taken at its middle (where the side test has failed,
        # on creases and thin parts, the two ends can disagree: the middle then says what
        # the winding number says); both ends of the others
        one = np.asarray(same, bool)
        other = np.flatnonzero(~one)
        sa = np.empty(len(none), dtype=bool)
        ca = np.zeros((len(none), 3), dtype=np.float32)
        na = np.zeros((len(none), 3), dtype=np.float32)
        sa[one] = tr.side_planes(a[one] + 0.5 * d[one])[0]
        sb = sa.copy()
        cb, nb = ca.copy(), na.copy()
        if len(other):
            sa[other], ca[other], na[other] = tr.side_planes(a[other])
            sb[other], cb[other], nb[other] = tr.side_planes(a[other] + d[other])
    lo = np.zeros(len(none))
    hi = np.ones(len(none))
    tol = 2.0 ** -(int(steps) + 1)

    def meet(ids, c, n):
        """Where the chords ``ids`` meet the planes (c, n) (nan if parallel)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.einsum("ij,ij->i", c - a[ids], n) / np.einsum("ij,ij->i", d[ids], n)

    cut = np.flatnonzero(sa != sb)
    if len(cut):
        # where the planes seen from both ends agree (the same face, or the same open edge
        # continued), the crossing is where the chord meets that plane: no bisection
        ta = meet(cut, ca[cut], na[cut])
        tb = meet(cut, cb[cut], nb[cut])
        good = (np.abs(ta - tb) <= tol) & (ta >= 0) & (ta <= 1) & (tb >= 0) & (tb <= 1)
        t_ = 0.5 * (ta[good] + tb[good])
        lo[cut[good]] = t_
        hi[cut[good]] = t_
        # the bracket ends' planes, kept for the same test after each bisection step
        tl, th = ta[~good], tb[~good]
        cut = cut[~good]
    for _ in range(int(steps)):
        if len(cut) == 0:
            break
        mid = 0.5 * (lo[cut] + hi[cut])
        sm, cm, nm = tr.side_planes(a[cut] + mid[:, None] * d[cut])
        same = sm == sa[cut]
        lo[cut] = np.where(same, mid, lo[cut])
        hi[cut] = np.where(same, hi[cut], mid)
        # the plane at the new bracket end against the plane at the other one: where they
        # agree within the bracket, the crossing is there (most chords stop after a step or
        # two instead of bisecting to the end: each step is a closest-point query)
        tm = meet(cut, cm, nm)
        tl = np.where(same, tm, tl)
        th = np.where(same, th, tm)
        good = ((np.abs(tl - th) <= tol) & (tl >= lo[cut]) & (tl <= hi[cut])
                & (th >= lo[cut]) & (th <= hi[cut]))
        t_ = 0.5 * (tl[good] + th[good])
        lo[cut[good]] = t_
        hi[cut[good]] = t_
        cut, tl, th = cut[~good], tl[~good], th[~good]
    ts = 0.5 * (lo + hi)
    # inside: [0, 1] both ends in, [0, t*] lower end in only, [t*, 1] upper end in only
    i0 = np.where(sa, 0.0, np.where(sb, ts, 1.0))
    i1 = np.where(sa, np.where(sb, 1.0, ts), np.where(sb, 1.0, 1.0))
    out = np.empty((len(none), 2), np.float32)
    out[:, 0] = np.clip(np.minimum(i1, 0.5) - i0, 0, None)
    out[:, 1] = np.clip(i1 - np.maximum(i0, 0.5), 0, None)
    return out


def _sub(progress, start: float, span: float):
    if progress is None:
        return None

    def cb(fraction, message=""):
        return progress(start + span * fraction, message)

    return cb


# ------------------------------------------------------------------------------ frames
def best_fit_frames(V: np.ndarray, F: np.ndarray, radius: float, *, progress_bar: bool = False,
                    progress: Callable[[float, str], bool | None] | None = None,
                    context: MeshContext | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best-fit-plane frames (normal, t1, t2) at every vertex (§0.3), cached for reuse.

    Kept in the mesh context (``context``, default the shared context of this geometry,
    :func:`stelaevis._core.context.context_of`) per radius, so switching method on the same
    mesh, as the GUI does, does not pay the ~3 s CPU per million vertices again; 72 bytes per
    vertex and radius, until :func:`clear_cache` (shared contexts) or the context goes.

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    radius : float
        Radius of the plane fits, mm.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.

    Returns
    -------
    normal, t1, t2 : (N, 3) float arrays
        Unit best-fit-plane normal (oriented by the vertex normal) and two tangents.
    """
    return _context(V, F, context).frames(radius, progress_bar=progress_bar, progress=progress)


def shared_tracer(V: np.ndarray, F: np.ndarray, radius: float, *, context=None):
    """The ray scene (:class:`~stelaevis.occlusion._inside.Tracer`) of a mesh for radius r, reused.

    Kept in the mesh context (``context``, default the shared context of this geometry):
    running several methods, or the same one again, on one mesh builds the Embree scene, its
    BVH and the winding-number tree once, and changing only r builds none of them again (the
    tracer of a new r is a view of the same scene with winding radius 2r, plus its own VO
    certificate cones). With the planes it holds about 0.3 kB per vertex (see
    docs/occlusion.md) until :func:`clear_cache` (shared contexts) or the context goes.
    """
    return _context_tracer(_context(V, F, context), radius)


def clear_cache() -> None:
    """Forget the shared mesh contexts.

    Best-fit-plane frames, ray scenes and per-mesh facts of the meshes nobody holds a context for
    (about 0.3 kB per vertex). Contexts held by a caller (the GUI's) are left alone: ``ctx.clear()``
    empties one.
    """
    from stelaevis._core.context import clear_shared

    clear_shared()


def _frames(ctx, radius, normals, progress_bar, progress):
    from stelaevis._core.neighbours import tangent_frame

    if normals is None:
        return ctx.frames(radius, progress_bar=progress_bar, progress=progress)
    kept = ctx.get("frames", radius=radius)
    if kept is not None and normals is kept[0]:
        # the context's planes of r (what ambient_occlusion passes): their own tangent frame,
        # not normalised and framed again on every call (0.1-0.3 s per million vertices)
        return kept
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    t1, t2 = tangent_frame(n)
    return n, t1, t2


# ------------------------------------------------------------------------------ kernels
def vo_chords(P: np.ndarray, Pc: np.ndarray, n: np.ndarray, t1: np.ndarray, t2: np.ndarray,
              r: float, ns: int, seed: int = 0, *,
              out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The VO chords of vertices at ``P`` (mm; hashed for the random numbers), ``Pc`` centred.

    q = P + ρ (cos φ t1 + sin φ t2), ρ = r √U, φ = 2π U'; chord a = q − h n → a + 2 h n,
    h = √(r² − ρ²). Returns the float32 ray buffer (nv·ns, 6) (``out`` if given) and h (nv, ns).
    Compiled (:mod:`stelaevis.occlusion._chord_kernels`, 3-4 times faster than the numpy
    reference :func:`_vo_chords_numpy`, the same chords bit for bit).
    """
    from stelaevis.occlusion import _chord_kernels as ck

    nv = len(P)
    with np.errstate(over="ignore"):
        bits = np.ascontiguousarray(P, dtype=np.float64).view(np.uint64).reshape(-1, 3)
        k0 = _mix(np.uint64(int(seed) & 0xFFFFFFFFFFFF) * _GOLDEN + np.uint64(_METHOD_TAG["vo"]))
    rho, phi, h = ck.disc_samples(bits, np.uint64(k0), int(ns), np.float32(r),
                                  np.float32(r * r), np.float32(2 * np.pi),
                                  np.float32(1 - 1e-6))
    R = np.empty((nv, ns, 6), dtype=np.float32) if out is None else out.reshape(nv, ns, 6)
    f32 = np.float32
    ck.chord_rays(np.ascontiguousarray(Pc, dtype=f32), np.ascontiguousarray(n, dtype=f32),
                  np.ascontiguousarray(t1, dtype=f32), np.ascontiguousarray(t2, dtype=f32),
                  rho, np.cos(phi), np.sin(phi), h, R)
    return R.reshape(-1, 6), h


def _vo_chords_numpy(P: np.ndarray, Pc: np.ndarray, n: np.ndarray, t1: np.ndarray,
                     t2: np.ndarray, r: float, ns: int, seed: int = 0, *,
                     out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`vo_chords` in numpy: the reference of the compiled kernels (tests)."""
    nv = len(P)
    U = _uniforms(seed, "vo", P, (2, ns))
    rho = np.float32(r) * np.sqrt(np.minimum(U[:, 0], np.float32(1 - 1e-6)))
    phi = np.float32(2 * np.pi) * U[:, 1]
    h = np.sqrt(np.float32(r * r) - rho * rho)                               # (nv, ns)
    c, s = rho * np.cos(phi), rho * np.sin(phi)
    n = np.asarray(n, dtype=np.float32)
    t1 = np.asarray(t1, dtype=np.float32)
    t2 = np.asarray(t2, dtype=np.float32)
    Pc = np.asarray(Pc, dtype=np.float32)
    R = np.empty((nv, ns, 6), dtype=np.float32) if out is None else out.reshape(nv, ns, 6)
    h2 = h + h
    o = np.empty((nv, ns), dtype=np.float32)
    tmp = np.empty((nv, ns), dtype=np.float32)
    for k in range(3):      # in place: a = ((P + c t1) + s t2) - h n, d = 2 h n
        np.multiply(c, t1[:, k, None], out=o)
        np.add(Pc[:, k, None], o, out=o)
        o += np.multiply(s, t2[:, k, None], out=tmp)
        np.subtract(o, np.multiply(h, n[:, k, None], out=tmp), out=R[:, :, k])
        np.multiply(h2, n[:, k, None], out=R[:, :, 3 + k])
    return R.reshape(-1, 6), h


def volumetric_obscurance(
    V: np.ndarray, F: np.ndarray, radius: float = 10.0, samples: int = 16, *, seed: int = 0,
    normals: np.ndarray | None = None, epsilon: float | None = None,
    vertices: np.ndarray | None = None, tracer: Tracer | None = None,
    progress_bar: bool = False, progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None,
) -> dict[str, np.ndarray]:
    """Volumetric obscurance by line sampling (Loos & Sloan 2010; Part II; §A5).

    n points q_i uniform on the disc of radius r through P, perpendicular to the frame normal
    m (the BFRP normal by default); through each, the chord a_i = q_i − h_i m, b_i = q_i + h_i m,
    h_i = √(r² − ρ_i²). Each chord is split exactly into its parts inside and outside the solid
    (oriented crossings, §0.6), and

        VO = Σ L_out,i / Σ L_in,i ,

    which, with area-uniform disc samples, estimates V_free / V_solid of the ball B(P, r)
    (the disc orientation only changes the noise). Plane: 1; concave < 1; convex > 1; a dimple
    bottom (cavity radius R ≥ r): (8R − 3r)/(8R + 3r).

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    radius : float
        Ball radius r, mm.
    samples : int
        Chords per vertex (16 fast, 200 comparison).
    seed : int
        Fixed seed, results reproducible.
    normals : (N, 3) array, optional
        Disc normals; default the best-fit-plane normals within r.
    epsilon : float, optional
        Step past a crossing, in mean edge lengths (default 1e-3).
    vertices : int array, optional
        Evaluate only these vertices (the scene is still whole).
    tracer : Tracer, optional
        Reuse a ray scene built on the same (V, F).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.

    Returns
    -------
    dict
        ``vo`` (V_free/V_solid, inf where no solid was sampled), ``vo_fraction`` (free
        fraction in [0, 1]), ``vo_positive`` (free fraction of the half ball on the +m side:
        plane 1, concave < 1), ``vo_negative`` (solid fraction of the half ball on the −m side:
        plane 1, convex < 1).
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    r = float(radius)
    ns = int(samples)
    sel = _sel(vertices, len(V))
    nsel = len(sel)
    ctx = _context(V, F, context)
    with Progress(nsel + (nsel if normals is None else 0), "volumetric obscurance",
                  progress_bar=progress_bar, progress=progress) as prog:
        if normals is None:
            n_all, t1_all, t2_all = _frames(ctx, r, None, False, _sub(progress, 0.0, 0.5))
            prog.advance(nsel)
        else:
            n_all, t1_all, t2_all = _frames(ctx, r, normals, False, None)
        tr = _tracer(ctx, tracer, r)
        # the chords' kernels are imported here, never first on the worker (imports beside
        # another thread's imports are what failed with PySide6 loaded, see ambient_occlusion)
        from stelaevis.occlusion import _chord_kernels  # noqa: F401
        # the next chunk's chords are generated on a worker thread while Embree traces this
        # one (both release the GIL), so the chord work hides behind the ray tracing; the
        # cell cones of the certificate are built there too, while the mean edge is measured
        with ThreadPoolExecutor(1) as pool:
            cones = pool.submit(tr.single_crossing_balls, n_all[:0], r, sel[:0])
            eps = _eps(ctx, epsilon)
            delta_mm = _delta(tr, eps)
            border = _beyond_zone(ctx, r)
            any_border = bool(border[sel].any())
            far = _zone_far(ctx, r) if any_border else None
            out = {k: np.empty(nsel) for k in ("vo", "vo_fraction", "vo_positive", "vo_negative")}
            Vc32 = _cached(tr, "Vc32", lambda: tr.Vc.astype(np.float32))

            def prepare(i0, i1):
                idx = sel[i0:i1]
                R, h = vo_chords(V[idx], Vc32[idx], n_all[idx], t1_all[idx], t2_all[idx], r, ns,
                                 seed)
                dl = np.divide(np.float32(delta_mm / 2), h).ravel()
                # balls that are height fields over the disc: each chord crosses at most once
                one = np.repeat(tr.single_crossing_balls(n_all[idx], r, idx), ns)
                zone = np.repeat(border[idx], ns) if any_border else None
                return R, h, dl, one, zone

            chunks = list(_vertex_chunks(nsel, ns))
            cones.result()

            from stelaevis.occlusion import _segment_kernels as sk

            def reduce(i0, frac, h):
                """The outputs of the vertices i0.. from their chords' fractions (k, ns, 2)."""
                nv = len(h)
                if COMPILED_SUMS:
                    rows = np.arange(i0, i0 + nv) if isinstance(i0, int) else i0
                    sk.vo_sums(frac, h, rows, out["vo"], out["vo_fraction"],
                               out["vo_positive"], out["vo_negative"])
                    return
                frac *= h[:, :, None]          # half the inside length, mm (L = 2 h)
                # float64 sums over the chords, one chord at a time (the order of a numpy
                # axis-1 reduction, twice as fast on these strided (nv, 2) slices)
                lin = frac[:, 0].astype(np.float64)
                half = h[:, 0].astype(np.float64)
                for j in range(1, ns):
                    lin += frac[:, j]
                    half += h[:, j]
                lin_lo = 2.0 * lin[:, 0]
                lin_up = 2.0 * lin[:, 1]
                lin = lin_lo + lin_up
                lout = np.clip(2.0 * half - lin, 0, None)
                o = slice(i0, i0 + nv) if isinstance(i0, int) else i0
                with np.errstate(divide="ignore", invalid="ignore"):
                    out["vo"][o] = np.where(lin > 0, lout / np.where(lin > 0, lin, 1), np.inf)
                out["vo_fraction"][o] = lout / (2.0 * half)
                out["vo_positive"][o] = np.clip(1.0 - lin_up / half, 0, 1)
                out["vo_negative"][o] = np.clip(lin_lo / half, 0, 1)

            # the chords near an open edge that cross nothing are decided together, a few
            # closest-point queries of many points instead of several small ones per chunk
            # (each chord is decided alone, so the values are the same): their vertices'
            # rows wait in ``held`` until VIRTUAL_BATCH chords are pending or the end
            held: list = []

            def flush():
                if not held:
                    return
                Rb = np.concatenate([x[4] for x in held])
                fb = _virtual_chords(tr, Rb, same=np.concatenate([x[5] for x in held]))
                k0 = 0
                for rows, fr, hh, pos, _, _ in held:
                    fr.reshape(-1, 2)[pos] = fb[k0:k0 + len(pos)]
                    k0 += len(pos)
                    reduce(rows, fr, hh)
                held.clear()

            pending = 0
            nxt = pool.submit(prepare, *chunks[0]) if chunks else None
            for k, (i0, i1) in enumerate(chunks):
                R, h, dl, one, zone = nxt.result()
                if k + 1 < len(chunks):
                    nxt = pool.submit(prepare, *chunks[k + 1])
                nv = i1 - i0
                # open edge within 3r: a chord that crosses nothing may pass through the
                # missing part (or see through it past its ends): the surface continued past
                # the edge decides it, not the crossings beyond its ends
                frac, missed = tr.segment_rays(R, delta=dl, single=one, missed=True,
                                               undecided=zone)
                bo = missed[zone[missed]] if zone is not None else missed[:0]
                frac = frac.reshape(nv, ns, 2)
                if len(bo):
                    rows = np.unique(bo // ns)
                    at = np.searchsorted(rows, bo // ns)
                    held.append((i0 + rows, frac[rows], h[rows], at * ns + bo % ns,
                                 R[bo], far[sel[i0 + bo // ns]]))
                    pending += len(bo)
                del R, dl, one, zone
                reduce(i0, frac, h)   # the held rows are written again at the flush
                if pending >= VIRTUAL_BATCH:
                    flush()
                    pending = 0
                prog.advance(nv)
            flush()
    return out


def sphere_ao(
    V: np.ndarray, F: np.ndarray, radius: float = 10.0, samples: int = 200, *, seed: int = 0,
    hemisphere: bool = False, normals: np.ndarray | None = None,
    epsilon: float | None = None, vertices: np.ndarray | None = None,
    tracer: Tracer | None = None, progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None, _tag: str = "ao_sphere",
) -> np.ndarray:
    """Crytek-style ambient occlusion in object space (Mittring 2007; Part II; §A1–A2).

    A(P) = (1/n) Σ 𝟙[s_i outside the solid], s_i uniform in the ball B(P, r) (or, with
    ``hemisphere=True``, in the half ball on the side of the normal m). Each sample is
    classified from the known-outside anchor P + ε m by the oriented crossings on the segment
    anchor → s_i (§0.6 b, winding-number fallback). Monte Carlo error √(A(1 − A)/n).
    Plane 0.5 (ball) / 1 (half ball); dimple bottom ½ − 3r/(16R) / 1 − 3r/(8R); convex box
    edge 0.75, corner 0.875 (ball).

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    radius : float
        Ball radius r, mm.
    samples : int
        Points per vertex.
    seed : int
        Fixed seed.
    hemisphere : bool
        Sample the half ball on the side of ``normals``.
    normals : (N, 3) array, optional
        Anchor / hemisphere normals (default: vertex normals).
    epsilon : float, optional
        Anchor offset in mean edge lengths (default 1e-3).
    vertices : int array, optional
        Evaluate only these vertices.
    tracer : Tracer, optional
        Reuse a ray scene built on the same (V, F).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.
    _tag : str
        The random stream of the method (internal: ``ao_hemisphere`` and ``ao_hemisphere_bfrp``
        draw different samples).

    Returns
    -------
    (N,) float array
        The free fraction, in [0, 1].
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    r, ns = float(radius), int(samples)
    sel = _sel(vertices, len(V))
    ctx = _context(V, F, context)
    m_all = ctx.vertex_normals if normals is None else np.asarray(normals, float)
    tr = _tracer(ctx, tracer, r)
    eps = _delta(tr, _eps(ctx, epsilon))    # at least a few float32 ulps of the coordinates
    border = _border(ctx, r)
    res = np.empty(len(sel))
    with Progress(len(sel), "ambient occlusion", progress_bar=progress_bar,
                  progress=progress) as prog:
        for i0, i1 in _vertex_chunks(len(sel), ns):
            idx = sel[i0:i1]
            nv = len(idx)
            U = _uniforms(seed, _tag, V[idx], (3, ns))
            # uniform direction (z uniform in [-1, 1], azimuth uniform), radius r U^(1/3)
            z = 2 * U[:, 0] - 1
            ph = np.float32(2 * np.pi) * U[:, 1]
            sz = np.sqrt(np.clip(1 - z * z, 0, None))
            u = np.stack([sz * np.cos(ph), sz * np.sin(ph), z], axis=-1)      # (nv, ns, 3)
            rho = np.float32(r) * np.cbrt(U[:, 2])
            m = m_all[idx].astype(np.float32)
            if hemisphere:
                un = np.einsum("vsk,vk->vs", u, m)
                u -= 2 * np.minimum(un, 0)[..., None] * m[:, None, :]
            A = (tr.Vc[idx] + eps * m_all[idx]).astype(np.float32)            # anchors
            P = tr.Vc[idx].astype(np.float32)
            R = np.empty((nv, ns, 6), dtype=np.float32)
            R[:, :, :3] = A[:, None, :]
            R[:, :, 3:] = P[:, None, :] + rho[..., None] * u - A[:, None, :]
            free = tr.point_rays_outside(R.reshape(-1, 6)).reshape(nv, ns)
            bo = np.flatnonzero(border[idx])
            if len(bo):
                # open edge within r: a segment that crosses no surface may pass through the
                # missing part; the nearest surface point decides those samples (a segment
                # that crosses real surface does not also cross its local continuation)
                fb = free[bo]
                vi, si = np.nonzero(fb)
                q = P[bo[vi]] + rho[bo[vi], si, None] * u[bo[vi], si]
                fb[vi, si] = ~tr.side_inside(q)
                free[bo] = fb
            res[i0:i1] = free.mean(axis=1)
            prog.advance(nv)
    return res


def _horizon_scan(tr, P, n, t1, t2, r, eps, azimuths, elevations, refine, *, zenith_down,
                  skirt=None, border=None):
    """Per (vertex, azimuth): the horizon angle by a top-down scan with early exit + bisection.

    ``zenith_down=False`` (SVF): elevations θ from π/2 (zenith) down to 0; returns the highest
    blocked elevation (0 if none). ``zenith_down=True`` (openness): zenith angles φ from 0 to
    π; returns the first blocked zenith angle (π if none). Rays of length r from P + ε n; a
    blocked sample is refined by ``refine`` bisection steps against its free neighbour and the
    midpoint returned (error ≤ step / 2^(refine+1)).
    """
    nv, K = len(P), int(azimuths)
    az = 2.0 * np.pi * np.arange(K) / K
    dk = (np.cos(az)[None, :, None] * t1[:, None, :] + np.sin(az)[None, :, None] * t2[:, None, :])
    dk = dk.reshape(-1, 3).astype(np.float32)                  # (nv*K, 3)
    nk = np.repeat(n, K, axis=0).astype(np.float32)
    o = np.repeat(P + eps * n, K, axis=0).astype(np.float32)
    step = 0.5 * np.pi / (int(elevations) - 1)

    def direction(ids, ang):
        ang = np.asarray(ang, dtype=np.float32)
        if zenith_down:   # zenith angle φ: sin φ d + cos φ n
            return np.float32(r) * (np.sin(ang)[:, None] * dk[ids]
                                    + np.cos(ang)[:, None] * nk[ids])
        return np.float32(r) * (np.cos(ang)[:, None] * dk[ids] + np.sin(ang)[:, None] * nk[ids])

    pair_border = None if skirt is None or border is None else np.repeat(border, K)

    def blocked(ids, ang):
        d = direction(ids, ang)
        b = tr.occluded(o[ids], d)
        if pair_border is not None:   # rays through a hole or past a cut side
            j = np.flatnonzero(pair_border[ids] & ~b)
            if len(j):
                b[j] = skirt.occluded_rays(tr.rays(o[ids[j]], d[j]))
        return b

    npair = nv * K
    found = np.full(npair, -1, dtype=np.int64)
    active = np.arange(npair)
    steps = range(0, 2 * (int(elevations) - 1) + 1) if zenith_down else \
        range(int(elevations) - 1, -1, -1)
    for m in steps:
        if len(active) == 0:
            break
        hit = blocked(active, np.full(len(active), m * step))
        found[active[hit]] = m
        active = active[~hit]
    ang = np.full(npair, np.pi if zenith_down else 0.0)
    if zenith_down:
        ids = np.flatnonzero(found > 0)
        lo, hi = (found[ids] - 1) * step, found[ids] * step        # lo free, hi blocked
        ang[found == 0] = 0.0
    else:
        ids = np.flatnonzero((found >= 0) & (found < int(elevations) - 1))
        lo, hi = found[ids] * step, (found[ids] + 1) * step        # lo blocked, hi free
        ang[found == int(elevations) - 1] = 0.5 * np.pi
    for _ in range(int(refine)):
        if len(ids) == 0:
            break
        mid = 0.5 * (lo + hi)
        b = blocked(ids, mid)
        if zenith_down:
            hi = np.where(b, mid, hi)
            lo = np.where(b, lo, mid)
        else:
            lo = np.where(b, mid, lo)
            hi = np.where(b, hi, mid)
    ang[ids] = 0.5 * (lo + hi)
    return ang.reshape(nv, K)


def _horizon_kernel(V, F, radius, azimuths, elevations, refine, normals, epsilon, vertices,
                    tracer, progress_bar, progress, context, *, desc, zenith_down, flip=False):
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    r = float(radius)
    sel = _sel(vertices, len(V))
    ctx = _context(V, F, context)
    with Progress(2 * len(sel) if normals is None else len(sel), desc,
                  progress_bar=progress_bar, progress=progress) as prog:
        if normals is None:
            n_all, t1_all, t2_all = _frames(ctx, r, None, False, _sub(progress, 0.0, 0.5))
            prog.advance(len(sel))
        else:
            n_all, t1_all, t2_all = _frames(ctx, r, normals, False, None)
        if flip:   # negative openness: the inverted solid (zenith −n, rays start inside)
            n_all, t2_all = -n_all, -t2_all
        tr = _tracer(ctx, tracer, r)
        eps = _delta(tr, _eps(ctx, epsilon))
        per = int(azimuths) * (2 * int(elevations) if zenith_down else int(elevations))
        border = _border(ctx, r)
        skirt = _skirt(ctx, tr, r) if border.any() else None
        res = np.empty((len(sel), int(azimuths)))
        for i0, i1 in _vertex_chunks(len(sel), max(per // 3, 1)):
            idx = sel[i0:i1]
            res[i0:i1] = _horizon_scan(tr, tr.Vc[idx], n_all[idx], t1_all[idx], t2_all[idx], r,
                                       eps, azimuths, elevations, refine,
                                       zenith_down=zenith_down, skirt=skirt,
                                       border=border[idx])
            prog.advance(len(idx))
    return res


def sky_view_factor(
    V: np.ndarray, F: np.ndarray, radius: float = 10.0, *, azimuths: int = 8,
    elevations: int = 18, refine: int = 4, normals: np.ndarray | None = None,
    epsilon: float | None = None, vertices: np.ndarray | None = None,
    tracer: Tracer | None = None, progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None,
) -> np.ndarray:
    """3D sky-view factor (Zakšek et al. 2011, in 3D as in Part II; §A3).

    SVF = 1 − (1/k) Σ_k sin θ_k, θ_k the highest blocked elevation above the best-fit plane in
    azimuth k (k = ``azimuths`` directions in the BFRP, j = ``elevations`` samples on each
    meridian from the horizon to the zenith, scanned top-down with early exit, then
    ``refine`` bisection steps); rays of length r from P + ε n. Plane 1; dimple bottom
    1 − r/(2R) (r ≤ √2 R); slot w = 2, d = 1 floor centre ≈ 0.5345.

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    radius : float
        Ray length r, mm.
    azimuths : int
        k azimuth directions in the best-fit plane.
    elevations : int
        j samples per meridian from the horizon to the zenith (>= 2).
    refine : int
        Bisection steps refining the blocked angle.
    normals : (N, 3) array, optional
        Frame normals (default: the best-fit-plane normals within r).
    epsilon : float, optional
        Ray-origin offset in mean edge lengths (default 1e-3).
    vertices : int array, optional
        Evaluate only these vertices (the scene is still whole).
    tracer : Tracer, optional
        Reuse a ray scene built on the same (V, F).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.

    Returns
    -------
    (n_vertices,) float array in [0, 1].
    """
    th = _horizon_kernel(V, F, radius, azimuths, elevations, refine, normals, epsilon, vertices,
                         tracer, progress_bar, progress, context, desc="sky-view factor",
                         zenith_down=False)
    return 1.0 - np.sin(np.clip(th, 0, None)).mean(axis=1)


def openness(
    V: np.ndarray, F: np.ndarray, radius: float = 10.0, *, negative: bool = False,
    azimuths: int = 8, elevations: int = 18, refine: int = 4,
    normals: np.ndarray | None = None, epsilon: float | None = None,
    vertices: np.ndarray | None = None, tracer: Tracer | None = None,
    progress_bar: bool = False, progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None,
) -> np.ndarray:
    """3D positive (or negative) openness in radians (Yokoyama et al. 2002, in 3D; §A4).

    PO = (1/k) Σ_k φ_k, φ_k the first blocked zenith angle (from the BFRP normal) in azimuth k,
    scanned from the zenith towards the nadir in steps of (π/2)/(j − 1), refined by bisection;
    π when nothing within r blocks the half meridian. Negative openness is the positive
    openness of the inverted solid (zenith −n, rays from P − ε n through the solid).
    Plane π/2; dimple bottom (r ≥ √2 R) π/4; slot w = 2, d = 1: 61.12°; convex 90° box edge
    118.88°.

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    radius : float
        Ray length r, mm.
    azimuths : int
        k azimuth directions in the best-fit plane.
    elevations : int
        j samples per meridian from the horizon to the zenith (>= 2).
    negative : bool
        Negative openness (seen from below the surface).
    refine : int
        Bisection steps refining the blocked angle.
    normals : (N, 3) array, optional
        Frame normals (default: the best-fit-plane normals within r).
    epsilon : float, optional
        Ray-origin offset in mean edge lengths (default 1e-3).
    vertices : int array, optional
        Evaluate only these vertices (the scene is still whole).
    tracer : Tracer, optional
        Reuse a ray scene built on the same (V, F).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.

    Returns
    -------
    (n_vertices,) float array in [0, π].
    """
    ph = _horizon_kernel(V, F, radius, azimuths, elevations, refine, normals, epsilon, vertices,
                         tracer, progress_bar, progress, context,
                         desc="negative openness" if negative else "positive openness",
                         zenith_down=True, flip=negative)
    return ph.mean(axis=1)


def light_directions(n: int, domain: str = "sphere") -> np.ndarray:
    """Near-uniform unit directions.

    Fibonacci sphere z_k = 1 − (2k+1)/n, φ_k = kπ(3 − √5); ``domain="hemisphere"``: the same spiral
    on z ≥ 0, z_k = 1 − (k + ½)/n.
    """
    k = np.arange(int(n)) + 0.5
    z = 1.0 - 2.0 * k / n if domain == "sphere" else 1.0 - k / n
    phi = (k - 0.5) * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(np.clip(1.0 - z * z, 0, None))
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def global_illumination(
    V: np.ndarray, F: np.ndarray, *, lights: int = 1024, distance: float = 1e5,
    domain: str = "sphere", normals: np.ndarray | None = None, epsilon: float | None = None,
    vertices: np.ndarray | None = None, tracer: Tracer | None = None,
    progress_bar: bool = False, progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None, radius: float = 10.0,
) -> np.ndarray:
    """Fraction of distant point lights visible from each vertex (Part II; §A6).

    GI(P) = (1/n) Σ_k 𝟙[segment P + ε n_P → L_k unoccluded], L_k = centroid + D u_k, u_k on a
    Fibonacci sphere (``domain="sphere"``, the paper's set-up: plane 0.5, dimple bottom
    (1 − cos 45°)/2 = 0.146) or on the upper hemisphere z ≥ 0 (plane facing +z: 1).
    D = 1e5 mm (100 m) makes the lights effectively directional.

    Parameters
    ----------
    V : (N, 3) float array
        Vertices, mm.
    F : (M, 3) int array
        Triangles, outward oriented.
    lights : int
        Number of lights n.
    distance : float
        Their distance D from the centroid, mm.
    domain : {"sphere", "hemisphere"}
        Lights on a sphere or on the upper hemisphere z ≥ 0.
    normals : (N, 3) array, optional
        Ray-origin offset directions (default: vertex normals).
    epsilon : float, optional
        Ray-origin offset in mean edge lengths (default 1e-3).
    vertices : int array, optional
        Evaluate only these vertices (the scene is still whole).
    tracer : Tracer, optional
        Reuse a ray scene built on the same (V, F).
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh context of (V, F) (:mod:`stelaevis._core.context`): frames, ray scene and mean
        edge come from it; default the shared one of this geometry.
    radius : float
        Open meshes: the rays of the vertices within ``radius`` mm of an open edge are also
        stopped by the surface continued :data:`SKIRT_REACH` ``radius`` past it (a hole or a
        cut side blocks them as the closed object would); :func:`ambient_occlusion` passes its r.

    Returns
    -------
    (n_vertices,) float array in [0, 1].
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    sel = _sel(vertices, len(V))
    ctx = _context(V, F, context)
    nrm = ctx.vertex_normals if normals is None else np.asarray(normals, float)
    r_border = _check_positive("radius (mm)", radius)
    # the winding radius only matters on the general path; 20 mm, not kept per radius
    tr = tracer if tracer is not None else _base_tracer(ctx).with_radius(20.0)
    eps = _delta(tr, _eps(ctx, epsilon))
    L = float(distance) * light_directions(lights, domain)    # centroid = origin (centred)
    nl = len(L)
    L32 = L.astype(np.float32)
    border = _border(ctx, r_border)
    skirt = _skirt(ctx, tr, r_border) if border[sel].any() else None
    res = np.empty(len(sel))
    with Progress(len(sel), "global illumination", progress_bar=progress_bar,
                  progress=progress) as prog:
        for i0, i1 in _vertex_chunks(len(sel), nl):
            idx = sel[i0:i1]
            o = (tr.Vc[idx] + eps * nrm[idx]).astype(np.float32)
            R = np.empty((len(idx), nl, 6), dtype=np.float32)
            R[:, :, :3] = o[:, None, :]
            R[:, :, 3:] = L32[None, :, :] - o[:, None, :]
            occ = tr.occluded_rays(R.reshape(-1, 6)).reshape(len(idx), nl)
            bo = np.flatnonzero(border[idx])
            if skirt is not None and len(bo):   # rays leaving through a hole or a cut side
                down = np.einsum("vk,lk->vl", nrm[idx[bo]], L32) < \
                    np.einsum("vk,vk->v", nrm[idx[bo]], o[bo])[:, None]
                cand = ~occ[bo] & down       # towards lights below the tangent plane
                j = np.flatnonzero(cand.ravel())
                if len(j):
                    ob = occ[bo].ravel()
                    ob[j] = skirt.occluded_rays(R[bo].reshape(-1, 6)[j])
                    occ[bo] = ob.reshape(len(bo), nl)
            res[i0:i1] = 1.0 - occ.mean(axis=1)
            prog.advance(len(idx))
    return res


# ------------------------------------------------------------------------------ dispatch
@dataclass
class _Call:
    """The arguments of one :func:`ambient_occlusion` call that the kernels share."""

    V: np.ndarray
    F: np.ndarray
    r: float
    samples: int | None
    seed: int
    azimuths: int
    elevations: int
    lights: int
    light_distance: float
    light_domain: str
    epsilon: float | None
    progress_bar: bool
    context: object
    tracer: object
    vo: dict | None = None      # one set of chords serves vo, vo_positive and vo_negative

    def kw(self, progress) -> dict:
        return dict(epsilon=self.epsilon, tracer=self.tracer, progress_bar=self.progress_bar,
                    progress=progress, context=self.context)


def _run_sphere(c: _Call, m, normals, progress):
    return {ARRAY_NAMES[m]: sphere_ao(c.V, c.F, c.r, c.samples, seed=c.seed,
                                      hemisphere=m != "ao_sphere", normals=normals, _tag=m,
                                      **c.kw(progress))}


def _run_svf(c: _Call, m, normals, progress):
    return {N.SVF: sky_view_factor(c.V, c.F, c.r, azimuths=c.azimuths, elevations=c.elevations,
                                   normals=normals, **c.kw(progress))}


def _run_openness(c: _Call, m, normals, progress):
    return {ARRAY_NAMES[m]: openness(c.V, c.F, c.r, negative=m == "no", azimuths=c.azimuths,
                                     elevations=c.elevations, normals=normals,
                                     **c.kw(progress))}


def _run_vo(c: _Call, m, normals, progress):
    if c.vo is None:
        c.vo = volumetric_obscurance(c.V, c.F, c.r, c.samples, seed=c.seed, normals=normals,
                                     **c.kw(progress))
    out = {ARRAY_NAMES[m]: c.vo[m]}
    if m == "vo":
        out[N.VO_FRACTION] = c.vo["vo_fraction"]
    return out


def _run_exact_vo(c: _Call, m, normals, progress):
    from stelaevis.occlusion.exact import exact_volumetric_obscurance

    ctx = c.context
    # an open mesh: the pseudo-normals of the surface extension, shared with the tracer's;
    # none with the compiled closest points (they give them where they are needed, the same
    # whether or not a sampled method has built the tracer's)
    pseudo = None
    if not ctx.is_closed:
        from stelaevis.occlusion import exact

        if not (exact.COMPILED_COLUMNS and exact.COMPILED_CLOSEST):
            pseudo = _base_tracer(ctx)._pseudo_normals()
    res = exact_volumetric_obscurance(c.V, c.F, c.r, voxel=None, normals=normals,
                                      progress_bar=c.progress_bar, progress=progress,
                                      context=ctx, pseudo=pseudo)
    return {N.VO: np.asarray(res["vo"], dtype=np.float64),
            N.VO_FRACTION: 1.0 - np.asarray(res["solid_fraction"], np.float64)}


def _run_gi(c: _Call, m, normals, progress):
    return {N.GI: global_illumination(c.V, c.F, lights=c.lights, distance=c.light_distance,
                                      domain=c.light_domain, normals=normals, radius=c.r,
                                      **c.kw(progress))}


@dataclass(frozen=True)
class _Kernel:
    """A method of :func:`ambient_occlusion`: its kernel adapter and its frame.

    ``run(call, method, normals, progress)`` returns the method's arrays by name. ``default``
    is the frame it uses by default (``"bfrp"``: best-fit planes within r, ``"vertex"``: vertex
    normals); ``follows_frame``: whether the ``frame=`` argument overrides it. ``traced``: it
    casts rays (needs the ray scene).
    """

    run: Callable[[_Call, str, np.ndarray, Callable | None], dict[str, np.ndarray]]
    default: str
    follows_frame: bool = True
    traced: bool = True

    def frame(self, frame: str | None) -> str:
        return frame if self.follows_frame and frame is not None else self.default


#: method -> kernel, for the Monte Carlo / ray-cast methods
_KERNELS = {
    "ao_sphere": _Kernel(_run_sphere, "vertex", follows_frame=False),
    "ao_hemisphere": _Kernel(_run_sphere, "vertex"),
    "ao_hemisphere_bfrp": _Kernel(_run_sphere, "bfrp", follows_frame=False),
    "svf": _Kernel(_run_svf, "bfrp"),
    "po": _Kernel(_run_openness, "bfrp"),
    "no": _Kernel(_run_openness, "bfrp"),
    "vo": _Kernel(_run_vo, "bfrp"),
    "vo_positive": _Kernel(_run_vo, "bfrp"),
    "vo_negative": _Kernel(_run_vo, "bfrp"),
    "gi": _Kernel(_run_gi, "vertex", follows_frame=False),
    # the exact (voxel) VO, on the vertex normals, without samples (stelaevis.occlusion.exact)
    "vo_exact": _Kernel(_run_exact_vo, "vertex", follows_frame=False, traced=False),
}
assert set(_KERNELS) == set(METHODS + EXACT_METHODS)



# ------------------------------------------------------------------------------ PyVista face
def _methods_list(method) -> list[str]:
    ms = [method] if isinstance(method, str) else list(method)
    if not ms:
        raise InvalidParameterError("method list is empty: pass e.g. method='vo'")
    bad = [m for m in ms if m not in METHODS + EXACT_METHODS]
    if bad:
        raise InvalidParameterError(
            f"unknown occlusion method {bad[0]!r}: choose from "
            f"{', '.join(METHODS + EXACT_METHODS)}")
    seen: list[str] = []
    for m in ms:
        if m not in seen:
            seen.append(m)
    return seen


def _check_positive(name, value, *, integer=False, minimum=0.0, strict=True):
    try:
        v = int(value) if integer else float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a number, got {value!r}") from None
    if integer and v != value:
        raise InvalidParameterError(f"{name} must be an integer, got {value!r}")
    if not np.isfinite(v) or (v <= minimum if strict else v < minimum):
        op = ">" if strict else ">="
        raise InvalidParameterError(f"{name} must be {op} {minimum:g}, got {value!r}")
    return v


@renamed({"normal": "frame"}, since="0.2")
def ambient_occlusion(
    mesh: pv.PolyData, *, method: str | Sequence[str] = "vo", radius: float = 10.0,
    samples: int | None = None, seed: int = 0, frame: str | None = None, azimuths: int = 8,
    elevations: int = 18, lights: int = 1024, light_distance: float = 1e5,
    light_domain: str = "sphere", epsilon: float | None = None, mask_border: bool = True,
    grey: bool = True, progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
    context: MeshContext | None = None,
) -> pv.PolyData:
    """Ambient occlusion, sky visibility or volumetric obscurance at every vertex (Part II).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm with outward-oriented faces; open meshes (holes, no base) are
        fine.
    method : str or list of str
        One of ``ao_sphere``, ``ao_hemisphere`` (half ball on the vertex normal),
        ``ao_hemisphere_bfrp`` (on the best-fit-plane normal), ``svf``, ``po``, ``no``,
        ``vo`` (default; also stores ``vo_fraction``; exact unless ``samples`` is given),
        ``vo_positive``, ``vo_negative``, ``gi``, ``vo_exact`` (the same as ``vo`` with
        ``samples=None``); a list computes several in one call, sharing the ray scene and the
        planes.
    radius : float
        Analysis radius r in mm (paper: 10 mm; choose 1–3 times the groove width).
    samples : int or None
        ``None`` (default): ``vo`` is the exact VO, the noise-free limit of the line samples by
        voxel occupancy (:mod:`stelaevis.occlusion.exact`; right up to open borders, and
        about as fast as 16 samples), and the other Monte Carlo methods
        (``ao_*``, ``vo_positive``, ``vo_negative``) draw 16 samples. An integer: samples per
        vertex for every Monte Carlo method, ``vo`` included (the sampled VO of Part II: 200 =
        the paper's comparison preset, 10–16 = its fast preset). Ignored by
        ``method="vo_exact"``. The record says ``vo_algorithm="exact"`` or ``"sampled"``, and
        ``samples`` the count drawn (None when nothing is sampled).
    seed : int
        Fixed seed: identical results on every run.
    frame : {"bfrp", "vertex"}, optional
        The normal the local frame is built on, for ``ao_hemisphere``, ``svf``, ``po``, ``no``
        and the sampled ``vo*``: the best-fit regression plane within r or the vertex normal.
        Default: the vertex normal for ``ao_hemisphere``, the best-fit plane for the others.
        (Called ``normal`` before 0.2; the old keyword warns.)
    azimuths, elevations : int
        k azimuths and j samples per meridian for ``svf``/``po``/``no`` (defaults 8 and 18).
    lights : int
        Number of distant lights for ``gi`` (1024).
    light_distance : float
        Their distance, mm (1e5 = 100 m).
    light_domain : {"sphere", "hemisphere"}
        Lights on a sphere (paper) or on the upper hemisphere (z ≥ 0).
    epsilon : float, optional
        Ray-origin offset in mean edge lengths (default 1e-3).
    mask_border : bool
        Flag vertices within r of an open edge in ``open_border`` and leave them out of the
        grey-scale limits (their values come from the surface continued past the edge,
        whatever this flag).
    grey : bool
        Add ``grey`` (uint8, decile-clipped, carvings dark) and ``RGB`` for the first method.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    context : MeshContext, optional
        The mesh's context (:class:`stelaevis._core.context.MeshContext`), which keeps the ray
        scene, the planes per radius, the mean edge and the open-border flags between calls
        (the GUI holds one per surface). Default: the context of this geometry that a caller
        holds, else the shared one (:func:`stelaevis._core.context.context_of`, emptied by
        :func:`clear_cache`).

    Returns
    -------
    pyvista.PolyData
        A copy of the mesh with one point array per method (names in :mod:`stelaevis._core.names`),
        ``open_border``, and ``grey``/``RGB``; provenance recorded in field data.

    Raises
    ------
    InvalidMeshError
        A closed mesh oriented inwards; the message names the fix.
    InvalidParameterError
        A parameter out of range, an unknown method, ``vo`` and ``vo_exact`` together, or a
        radius not larger than the mean edge (is the mesh in mm?).

    Examples
    --------
    >>> out = stelaevis.ambient_occlusion(mesh, method="vo", radius=10.0)    # exact VO
    >>> out = stelaevis.ambient_occlusion(mesh, method="vo", radius=10.0, samples=16)  # sampled
    >>> out = mesh.stelaevis.ambient_occlusion(method=["vo", "po"])
    """
    from stelaevis._core import provenance
    methods = _methods_list(method)
    r = _check_positive("radius (mm)", radius)
    # samples=None: the exact VO for vo (the default), the default count for the sampled rest
    vo_algorithm = None
    if "vo" in methods or "vo_exact" in methods:
        vo_algorithm = "exact" if samples is None or "vo_exact" in methods else "sampled"
    kernels = ["vo_exact" if m == "vo" and vo_algorithm == "exact" else m for m in methods]
    if kernels.count("vo_exact") > 1 or ("vo" in kernels and "vo_exact" in kernels):
        raise InvalidParameterError(
            "method 'vo' and 'vo_exact' both write the vo array: compute them in two calls")
    if any(m in SAMPLED_METHODS for m in kernels):
        samples = (DEFAULT_SAMPLES if samples is None
                   else int(_check_positive("samples", samples, integer=True)))
    else:
        samples = None          # nothing is sampled (recorded so)
    _check_positive("azimuths", azimuths, integer=True)
    if int(_check_positive("elevations", elevations, integer=True)) < 2:
        raise InvalidParameterError(f"elevations must be >= 2, got {elevations}")
    _check_positive("lights", lights, integer=True)
    _check_positive("light_distance (mm)", light_distance)
    if light_domain not in ("sphere", "hemisphere"):
        raise InvalidParameterError(
            f"light_domain must be 'sphere' or 'hemisphere', got {light_domain!r}")
    if frame not in (None, "bfrp", "vertex"):
        raise InvalidParameterError(f"frame must be 'bfrp' or 'vertex', got {frame!r}")
    if epsilon is not None:
        _check_positive("epsilon (mean edge lengths)", epsilon, strict=False)
    ctx = _context(mesh, None, context)
    V, F = ctx.points, ctx.faces
    table = _KERNELS
    kinds = {m: table[m].frame(frame) for m in kernels}
    # a first call on this mesh: the ray scene (the Embree BVH) and what the kernels build
    # once per mesh (the VO certificate's cells, the side test's pseudo-normals) are built on
    # a worker thread while this one measures the edges and fits the planes (numpy sorts and
    # compiled kernels that release the GIL). Open3D is imported here first, never on the
    # worker: its import (dash, pydantic) beside another thread's imports (numba's, on this
    # one) failed one first call in three with an ImportError once PySide6 was loaded
    # (shiboken's import hook); imports hold the GIL anyway, so little overlap is lost
    # The worker builds the BVH once this thread has entered the planes' one compiled call
    # (the gate): Open3D holds the GIL while it builds, so only a thread already inside a
    # GIL-free kernel runs beside it
    prime = gate = None
    traced = any(table[m].traced for m in kernels)
    needs_planes = "bfrp" in kinds.values()
    if _needs_priming(ctx, r, kernels):
        from stelaevis._core.rays import import_open3d

        import_open3d()     # its visualisation package (plotly, dash) at its first use only
        if needs_planes and ctx.get("frames", radius=r) is None:
            gate = threading.Event()
        prime = ThreadPoolExecutor(1)
        primed = prime.submit(_prime, ctx, r, kernels, gate)
    steps = len(kernels) + (1 if needs_planes else 0) + 1
    span = 1.0 / steps
    pos = 0.0
    frames = {"bfrp": None, "vertex": None}
    try:
        ell = _ell(ctx)
        if r <= ell:
            suggested = float(f"{8 * ell:.2g}")     # eight edges: the ball sees a neighbourhood
            raise InvalidParameterError(
                f"radius {r:g} mm is not larger than the mean edge length {ell:.3g} mm: the "
                "ball would see only the vertex's own triangles. Is the mesh in mm (read it "
                "with its unit, stelaevis.read(..., units=...), or rescale it)? Choose r of 1-3 "
                f"groove widths, e.g. 10 mm for deer stones; r = {suggested:g} mm is 8 mean "
                "edges here", param="radius", suggested=suggested)
        if ctx.is_closed and ctx.signed_volume < 0:
            raise InvalidMeshError(
                "the closed mesh is oriented inwards (negative volume): flip it first, "
                "e.g. mesh.flip_faces() (pyvista >= 0.45: mesh.flip_faces(inplace=True))")
        prog = Progress(steps, "ambient occlusion", progress=progress)
        if "vo_exact" in kernels:
            from stelaevis.occlusion import exact

            exact.load_kernels()         # numba's cache, here while the scene is built
        if needs_planes:
            frames["bfrp"] = ctx.frames(r, progress_bar=progress_bar,
                                        progress=_sub(progress, pos, span),
                                        on_kernel=None if gate is None else gate.set)[0]
            pos += span
            prog.advance(1)
        # the exact VO needs none: they would only orient an open mesh against the context's
        # own vertex normals, which always agree with themselves (no flip)
        if any(k == "vertex" and m != "vo_exact" for m, k in kinds.items()):
            frames["vertex"] = ctx.vertex_normals
        if prime is not None:
            _prime_rest(ctx, r, kernels)    # what the worker has not started yet, here
    finally:
        if gate is not None:
            gate.set()          # an error (or no planes) here: the worker goes on at once
        if prime is not None:
            prime.shutdown(wait=True)
    if prime is not None:
        primed.result()         # its error, if any, here
    call = _Call(V=V, F=F, r=r, samples=samples, seed=seed, azimuths=azimuths,
                 elevations=elevations, lights=lights, light_distance=light_distance,
                 light_domain=light_domain, epsilon=epsilon, progress_bar=progress_bar,
                 context=ctx, tracer=_context_tracer(ctx, r) if traced else None)
    arrays: dict[str, np.ndarray] = {}
    for m in kernels:
        arrays.update(table[m].run(call, m, frames[kinds[m]], _sub(progress, pos, span)))
        pos += span
        prog.advance(1)

    out = mesh.copy(deep=True)
    for name, val in arrays.items():
        out.point_data[name] = val
    border = ctx.open_border(r).copy() if mask_border else np.zeros(len(V), dtype=np.uint8)
    out.point_data[N.OPEN_BORDER] = border
    if grey:
        first = methods[0]
        g = grey_map(arrays[ARRAY_NAMES[first]], mask=border == 0, invert=first in INVERTED)
        out.point_data[N.GREY] = g
        out.point_data[N.RGB] = np.repeat(g[:, None], 3, axis=1)
    prog.advance(1)
    prog.close()
    params = dict(method=methods if len(methods) > 1 else methods[0], radius=r,
                  samples=samples, seed=int(seed), frame=frame, azimuths=int(azimuths),
                  elevations=int(elevations), lights=int(lights),
                  light_distance=float(light_distance), light_domain=light_domain,
                  epsilon=DEFAULT_EPSILON if epsilon is None else float(epsilon),
                  mask_border=bool(mask_border))
    if vo_algorithm is not None:
        params["vo_algorithm"] = vo_algorithm
    provenance.stamp(out, "ambient_occlusion", params, source_mesh=mesh,
                     geometry_hash=ctx.geometry_hash if context is None else None)
    return out
