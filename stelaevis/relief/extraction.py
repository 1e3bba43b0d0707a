"""Relief extraction: height over a smoothed base, and a two-Gaussian split (ALGORITHMS.md §B5).

A relief surface is a base surface plus a height function over it (Zatzarinni, Tal & Shamir,
SIGGRAPH Asia 2009; the D.o.R. system of Gilboa et al. 2013). Only the *normals* of the base are
needed: along a mesh edge the height changes by ``h_j - h_i ~ <x_j - x_i, n_B>``, and one global
sparse least-squares problem turns these differences into heights. The heights are then split by a
two-component Gaussian mixture; the relief is the side of the crossing of the weighted components
away from the base.

Pipeline of :func:`extract_relief` (each step a function below, its pieces in the modules named):

0. sharp edges (:func:`_set_up_base`; :mod:`~stelaevis.relief.base`, :mod:`~stelaevis.relief.
   smoothing`): vertices in six buckets by their smoothed normal; buckets whose one-bucket
   normals disagree across their common edges by more than ``crease_angle`` are faces apart
   (see :func:`crease_buckets`): smoothed, integrated and thresholded separately;
1. base normals ``n_B`` (:func:`_detect`; :mod:`~stelaevis.relief.base`): Gaussian-weighted mean
   of the area-weighted vertex normals over a Euclidean ball of scale ``sigma`` (mm), computed on
   a voxel grid (see :func:`smooth_normals`), at a ladder of scales and blended per vertex
   (adaptive scale: smaller near open borders and where the base is strongly curved);
2. heights ``h`` by ``(L + eps M) h = b`` (see :func:`integrate_heights`,
   :mod:`~stelaevis.relief.heights`);
3. two-component ``GaussianMixture`` on ``h`` (area-weighted by resampling), threshold at the
   crossing between the means (see :func:`gmm_threshold`, :mod:`~stelaevis.relief.threshold`);
4. second pass (:func:`_refine`, then :func:`_choose_covariance`): the relief of pass 1, dilated
   by max(2 edges, sigma_B / 4), is left out of the normal smoothing; heights are recomputed and
   re-referenced to the local base level; step 3 is repeated (with the tied or the full
   mixture, see ``covariance``; one mixture per face of a closed block); with the hysteresis
   cut, the grown relief, where it reaches beyond pass 2's and pulls the normals, left out
   of a third base computed near it only (:func:`_hysteresis`, :func:`_third_base`);
5. connected regions (vertex graph) smaller than ``min_area`` are removed (and base holes smaller
   than ``min_area`` inside relief are filled) (:func:`_final_mask`,
   :mod:`~stelaevis.relief.regions`); one row of figures per region (:func:`region_table`,
   :mod:`~stelaevis.relief.table`).

The names of the steps' modules stay importable from here (``smooth_normals``,
``integrate_heights``, ``gmm_threshold``, ``relief_table``, ``write_relief_table``...).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse, special
from scipy.sparse import csgraph

from stelaevis._core import meshutil, names, provenance
from stelaevis._core.errors import InvalidMeshError, InvalidParameterError
from stelaevis._core.progress import Progress
from stelaevis.relief._memory import small_pages
from stelaevis.relief._mesh import adjacency, edge_list
from stelaevis.relief._mesh import edge_list as _edge_list  # noqa: F401 (the old name)
from stelaevis.relief._mesh import normalise as _normalise  # noqa: F401 (the old name)
from stelaevis.relief.base import (
    adaptive_scales,
    base_curvature,
    base_normals,
    claim_across_creases,
    crease_patches,
    crease_split,
    normals_reach,
)
from stelaevis.relief.heights import (
    base_residual,
    integrate_heights,
    local_rereference,
    prepare_solver,
    rereference,
)
from stelaevis.relief.regions import clean_regions, dilate, label_regions
from stelaevis.relief.scale import auto_base_scale, min_area_default
from stelaevis.relief.smoothing import (  # noqa: F401 (public here)
    Grid,
    crease_buckets,
    facing_bucket,
    serial_kernels,
    smooth_normals,
)
from stelaevis.relief.table import (  # noqa: F401 (public here)
    INFO_KEY,
    TABLE_COLUMNS,
    TABLE_KEY,
    region_table,
    relief_info,
    relief_table,
    write_relief_table,
)
from stelaevis.relief.threshold import (  # noqa: F401 (public here)
    FINAL_RESIDUAL_EDGES,
    FINAL_RESIDUAL_RINGS,
    HYSTERESIS_K,
    METHODS,
    MODES,
    REGION_FRACTION,
    RESIDUAL_EDGES,
    SEED_K,
    SPREAD_FULL,
    base_scatter,
    depth_spread,
    extend_walls,
    gmm_threshold,
    hysteresis_split,
    mixture_split,
    trim_to_fraction,
)
from stelaevis.relief.uncertainty import height_uncertainty

if TYPE_CHECKING:
    import pyvista as pv

_COVARIANCES = ("auto", "tied", "full")


# ----------------------------------------------------------------------------- the steps' data
@dataclass
class _Options:
    """The parameters of one extraction, checked (:func:`_check_options`, :func:`_surface`)."""

    base_scale: float
    mode: str
    min_area: float
    two_pass: bool
    adaptive: bool
    covariance: str
    local_reference: bool
    crease_angle: float | None
    solver: str
    seed: int
    method: str = "hysteresis"
    #: the grown relief left out of a third base (:func:`_hysteresis`)
    third_pass: bool = True
    #: wide shallow plateaus tested at larger base scales (:func:`_plateau_regions`)
    plateaus: bool = True
    #: the scale (mm) at which a block's faces are found (step 0); None: ``base_scale``
    crease_scale: float | None = None
    #: the noise seeds may descend the ladder below ``SEED_K`` (:func:`_noise_seeds`); off in
    #: a first pipeline that a retry at another scale may follow (:func:`extract_relief`)
    seed_ladder: bool = True

    @property
    def trim(self) -> str | None:
        """The side whose outliers the mixture leaves out (a chosen kind), else None."""
        return None if self.mode == "auto" else self.mode


@dataclass
class _Surface:
    """The mesh quantities every step reads.

    Vertices (mm, and centred ``Vc``), faces, unique edges and their face counts, mean edge length,
    vertex areas and normals, vertex graph.
    """

    V: np.ndarray
    F: np.ndarray
    E: np.ndarray
    ecount: np.ndarray
    ell: float
    areas: np.ndarray
    Vc: np.ndarray | None = None
    vn: np.ndarray | None = None
    W: sparse.csr_matrix | None = None
    #: the vertex normals, once computed (the scale-space's, reused by step 0)
    normals: np.ndarray | None = None
    #: the face areas (mm²) the vertex areas were made of (:data:`KEEP_FACE_AREAS`), or None
    face_areas: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.V)


@dataclass
class _Base:
    """How the base normals are smoothed and the heights integrated (step 0).

    The scale ladder, per-vertex scales, crease buckets, the edges kept for the integration
    (``Ei``), its connected parts, the patches of one mixture each, the smoothing weights ``vw`` and
    the caches reused between the passes.
    """

    ladder: list
    scales: np.ndarray
    floor: np.ndarray | None
    buckets: np.ndarray | None
    allow: np.ndarray | None
    crease: np.ndarray
    Ei: np.ndarray
    comp: np.ndarray
    ncomp: int
    patches: list | None
    vw: np.ndarray
    ncache: dict
    scache: dict
    #: the relief mask of pass 1 (each face's own detection), once found
    first: np.ndarray | None = None
    #: the scale the base's curvature allows at each vertex, R_B / 3 (pass 1; None: not adaptive)
    curvature_cap: np.ndarray | None = None
    #: pass 2's exclusion and its integrated heights (before any re-reference), for a third
    #: base computed near what it adds only (:func:`_third_base`); None once a block's
    #: creases moved (:func:`_claim_across_creases`)
    pass2: dict | None = None
    #: the last growth's heights before its membrane and the graph it was solved on
    #: (:func:`_height_uncertainty`)
    grow_inputs: tuple | None = None
    #: the future of the regions' height uncertainty (:func:`_start_uncertainty`)
    uncertainty: object | None = None

    @property
    def bkw(self) -> dict:
        """The crease arguments of the smoothing calls."""
        return {"buckets": self.buckets, "allow": self.allow}


@dataclass
class _Fit:
    """The current estimate: base normals, heights, solver figures, mixture, mask and kind."""

    nB: np.ndarray
    h: np.ndarray
    sinfo: dict
    gm: dict
    mask: np.ndarray | None
    kind: str
    passes: int = 1
    covariance: str = "tied"
    hysteresis: dict | None = None


# ----------------------------------------------------------------------------- the steps
def _check_options(mode: str, covariance: str, crease_angle) -> None:
    if covariance not in _COVARIANCES:
        raise InvalidParameterError(
            f"covariance must be 'auto', 'tied' or 'full', not {covariance!r}")
    if mode not in MODES:
        raise InvalidParameterError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    if crease_angle is not None and not (0.0 < float(crease_angle) < 180.0):
        raise InvalidParameterError(f"crease_angle must be in (0, 180) degrees or None, got "
                                    f"{crease_angle!r}")


def _auto_scale(V, F, E, ecount, ell, areas, crease_angle, seed, vn=None):
    """The data-chosen base scale: scale-space away from open borders and sharp creases.

    Creases are found at a provisional scale (8 mm, or 1/20 of the diagonal if smaller); each
    vertex is weighted by its distance to the nearest border or crease vertex (see
    :func:`~stelaevis.relief.scale.auto_base_scale`).
    """
    Vc = V - V.mean(axis=0)
    vn = meshutil.vertex_normals(V, F) if vn is None else vn
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    s_p = max(min(8.0, diag / 20.0), 2.0 * ell)
    seen = []
    for _ in range(FACE_ROUNDS):
        sigma, info, face_n = _scale_space(Vc, E, ecount, vn, areas, s_p, crease_angle, seed)
        seen.append(float(s_p))
        if face_n is None or sigma <= s_p:
            break
        # a closed block: its faces are those of the extraction's scale, not of the provisional
        # one (a rounded corner that a larger scale cuts, as an open scan of the face ends there)
        if _largest_face(Vc, E, vn, areas, sigma, crease_angle) >= (1.0 - FACE_SAME) * face_n:
            break
        s_p = sigma
    info["crease_scales_mm"] = seen
    return sigma, info


#: the scale-space's distances to the borders and creases (cKDTree queries of its 100 k
#: samples) on all cores (``workers=-1``; each point's search on its own, the same distances);
#: on the 1 M vertex stela 0.5-0.6 s on one core. False: one worker
PARALLEL_QUERY = True
#: a closed block's scale-space is taken again (at most this many times) on its largest face as
#: found at the chosen scale, while that face shrinks by more than FACE_SAME of its vertices
FACE_ROUNDS = 3
FACE_SAME = 0.05


def _largest_face(Vc, E, vn, areas, sigma, crease_angle) -> int:
    """Vertex count of the largest part between the creases found at ``sigma``."""
    _, _, crease = crease_split(Vc, E, vn, areas, sigma, crease_angle, {})
    nf, face = csgraph.connected_components(adjacency(E[~crease], len(Vc)), directed=False)
    return int(np.bincount(face, minlength=nf).max())


def _scale_space(Vc, E, ecount, vn, areas, s_p, crease_angle, seed):
    """One scale-space with the creases found at ``s_p``.

    Returns the scale, its record and, on a closed block, the vertex count of the face that set
    it (else None).
    """
    from scipy.spatial import cKDTree

    V = Vc
    buckets, allow, crease = crease_split(Vc, E, vn, areas, s_p, crease_angle, {})
    # fragments (scan debris: components under 5 % of the area) neither count nor cut
    ncomp, comp = csgraph.connected_components(adjacency(E, len(V)), directed=False)
    carea = np.bincount(comp, weights=areas, minlength=ncomp)
    big = carea[comp] >= 0.05 * carea.sum()
    # open borders and creases: only the chains of at least a tenth of the longest one (the
    # outline of a scan, the edges of a block; not small photogrammetry holes or the short
    # creases that noise makes on a decimated scan)
    edge = ((ecount == 1) | crease) & big[E[:, 0]]
    if edge.any():
        eb = E[edge]
        nl, lab = csgraph.connected_components(adjacency(eb, len(V)), directed=False)
        le = np.linalg.norm(V[eb[:, 0]] - V[eb[:, 1]], axis=1)
        chain = np.bincount(lab[eb[:, 0]], weights=le, minlength=nl)
        keep_e = np.zeros(len(E), dtype=bool)
        keep_e[np.flatnonzero(edge)[(chain >= 0.1 * chain.max())[lab[eb[:, 0]]]]] = True
        edge = keep_e
    dE = None
    if edge.any():
        # measured only at the vertices the scale-space uses (a sample of a big mesh)
        tree = cKDTree(Vc[np.unique(E[edge].ravel())])

        def dE(rows, upto):
            # (each point's search on its own: the same distances on any number of workers)
            workers = -1 if PARALLEL_QUERY and len(rows) >= 50_000 else 1
            return tree.query(Vc[rows], k=1, distance_upper_bound=upto, workers=workers)[0]
    w = np.where(big, areas, 0.0)
    face_n = None
    if crease.any() and not ((ecount == 1) & big[E[:, 0]]).any():
        # a closed block: the face with the most vertices (the scanned, carved one; a closed
        # model's sides and back are meshed coarser) sets the scale, as it would scanned alone
        nf, face = csgraph.connected_components(adjacency(E[~crease], len(V)), directed=False)
        counts = np.bincount(face[big], minlength=nf)
        main = face == int(np.argmax(counts))
        w = np.where(main, w, 0.0)
        face_n = int(counts.max())
    el = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    sigma, info = auto_base_scale(Vc, vn, w, float(np.median(el)), edge_distance=dE,
                                  buckets=buckets, allow=allow, seed=seed)
    if face_n is not None:
        inside = main[E[:, 0]] & main[E[:, 1]]
        info["face_mean_edge_mm"] = float(el[inside].mean())
    return sigma, info, face_n


def _surface(mesh, base_scale, min_area, seed=0, crease_angle=30.0
             ) -> tuple[_Surface, float, float, dict]:
    """The mesh's triangles, edges and areas.

    ``base_scale`` and ``min_area`` checked, or chosen from the data (``None``): the base scale
    by the scale-space of :func:`~stelaevis.relief.scale.auto_base_scale`, ``min_area`` as a
    disc of radius 1.5 mean edges (:func:`~stelaevis.relief.scale.min_area_default`). Returns
    the surface, both values and a record of how they were chosen.
    """
    V, F = meshutil.triangles(mesh)
    n = len(V)
    if n < 10:
        raise InvalidMeshError(f"mesh has only {n} vertices: relief extraction needs a surface")
    E, ecount = edge_list(F, n, counts=True)
    ell = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()) if len(E) else 0.0
    fa = None
    if KEEP_FACE_AREAS:
        # meshutil.vertex_areas' steps, the face areas kept for the region table
        fa = meshutil.face_areas(V, F)
        areas = np.bincount(F.ravel(), weights=np.repeat(fa / 3.0, 3), minlength=n)
    else:
        areas = meshutil.vertex_areas(V, F)
    chosen: dict = {"base_scale": "user" if base_scale is not None else "auto",
                    "min_area": "user" if min_area is not None else "auto"}
    vn = None
    if base_scale is None:
        vn = meshutil.vertex_normals(V, F)
        base_scale, chosen["scale_space"] = _auto_scale(V, F, E, ecount, ell, areas,
                                                        crease_angle, seed, vn=vn)
        base_scale = max(base_scale, 2 * ell)
    base_scale = float(base_scale)
    if not np.isfinite(base_scale) or base_scale <= 0:
        raise InvalidParameterError(f"base_scale must be a positive length in mm, got "
                                    f"{base_scale!r}")
    if base_scale < 2 * ell:
        raise InvalidParameterError(
            f"base_scale {base_scale:g} mm is below twice the mean edge length ({ell:.3g} mm): "
            "use a scale of at least the half-width of the relief (e.g. 8 mm for 20 mm letters)")
    if min_area is None:
        # a closed block: from the mean edge of the face that set the scale, as scanned alone
        # (its sides and back, meshed coarser, do not count: the closed rock panel's mean edge
        # is 2.26 mm, its face's 1.84 as open)
        ss = chosen.get("scale_space") or {}
        min_area = min_area_default(float(ss.get("face_mean_edge_mm", ell)))
    min_area = float(min_area)
    if min_area < 0:
        raise InvalidParameterError(f"min_area must be >= 0 mm², got {min_area}")
    return (_Surface(V, F, E, ecount, ell, areas, normals=vn, face_areas=fa), base_scale,
            min_area, chosen)


#: :func:`_surface` keeps the face areas of the vertex areas (``meshutil.vertex_areas``' own
#: steps, the same values) for the region table's areas, which made them again (on the 1 M
#: vertex stela 0.3 s, cProfile 2026-12-18 15:31 UTC, load 1.7). False: made twice
KEEP_FACE_AREAS = True


def _set_up_base(s: _Surface, o: _Options) -> _Base:
    """Step 0.

    Centred vertices, normals and graph; the scale ladder; sharp edges (a squared block: faces
    joined by a crease are smoothed and integrated apart, and the crease counts as an open border
    for the adaptive scale); patches; per-vertex scales.
    """
    n, E, areas, ell, base_scale = s.n, s.E, s.areas, s.ell, o.base_scale
    center = s.V.mean(axis=0)
    s.Vc = s.V - center
    s.vn = s.normals if s.normals is not None else meshutil.vertex_normals(s.V, s.F)
    s.W = adjacency(E, n)
    ladder = [base_scale, base_scale / 2.0, base_scale / 4.0] if o.adaptive else [base_scale]
    ladder = [sc for sc in ladder if sc >= 1.5 * ell] or [base_scale]
    ncache: dict = {}
    cs = ladder[0] if o.crease_scale is None else float(o.crease_scale)
    # the smoothing cache keeps the grid (and sums) of the crease scale as the ladder's first
    buckets, allow, crease = crease_split(s.Vc, E, s.vn, areas, cs, o.crease_angle,
                                          ncache if cs == ladder[0] else {})
    Ei = E[~crease]
    ncomp, comp = csgraph.connected_components(s.W if not crease.any() else adjacency(Ei, n),
                                               directed=False)
    patches = crease_patches(comp, ncomp, areas) if crease.any() else None
    vw = areas
    if crease.any():
        # the normals of vertices on a crease mix both faces: they only receive
        vw = areas.copy()
        vw[E[crease].ravel()] = 0.0
    scales, floor = np.full(n, base_scale), None
    if o.adaptive:
        scales, floor = adaptive_scales(s.V, E, s.ecount, crease, ell, base_scale)
    if crease.any():
        # so do the steep walls of a face's relief (their own normal faces another bucket than
        # their face) within sigma_B of a crease: there a relief's outer wall may belong to the
        # side (a coin's rim), and its inner wall alone would tilt the face's normals at the
        # small scales near the crease (an open scan keeps both walls, which cancel)
        vw[(facing_bucket(s.vn) != buckets) & (scales < base_scale / 2.0)] = 0.0
    return _Base(ladder=ladder, scales=scales, floor=floor, buckets=buckets, allow=allow,
                 crease=crease, Ei=Ei, comp=comp, ncomp=ncomp, patches=patches, vw=vw,
                 ncache=ncache, scache={})


def _pass1_normals(s: _Surface, b: _Base, o: _Options, check) -> np.ndarray:
    """Step 1.

    Base normals at the adaptive scales; then sigma <= R_B / 3 where the base bends (radius of
    curvature of these normals): applied in pass 2, or at once without one.
    """
    nB = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, cache=b.ncache, check=check,
                      **b.bkw)
    if o.adaptive and len(b.ladder) > 1:
        kB = base_curvature(s.Vc, b.Ei, nB, s.n)
        b.curvature_cap = 1.0 / (3.0 * np.maximum(kB, 1e-12))
        b.scales = np.minimum(b.scales, b.curvature_cap)
        if b.crease.any():
            b.scales = np.maximum(b.scales, b.floor)
        if not o.two_pass:
            nB = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, cache=b.ncache, check=check,
                              **b.bkw)
    return nB


#: a face of a block keeps its relief only when the relief's median |height| reaches this many
#: base scatters of the block's largest face (see :func:`faces_with_relief`)
FACE_K = 3.0


def _largest(patches, areas) -> int:
    """Index of the patch of most area (a block's scanned face: its noise is the scan's)."""
    return int(np.argmax([float(areas[idx].sum()) for idx in patches]))


def faces_with_relief(h, mask, patches, areas, k=FACE_K):
    """The relief mask without the faces of a block whose relief is too faint to be carved.

    Each face of a block gets its own mixture, and a mixture separates any two levels, however
    close: on a clean, modelled side or back the heights of a few hundredths of a mm (the
    integration's own ripple along the block's edges) come out as "relief". The scan's noise
    and roughness are those of its largest face: a face keeps its relief only when that
    relief's median ``|h|`` is at least ``k`` robust scatters of the largest face's base (its
    non-relief heights), i.e. when it would have been seen there. Returns the mask (a copy, or
    ``mask`` itself when nothing is dropped).
    """
    if patches is None or mask is None or not mask.any():
        return mask
    main = patches[_largest(patches, areas)]
    sb = base_scatter(h[main], ~mask[main])
    out = mask
    for idx in patches:
        mk = mask[idx]
        if mk.any() and float(np.median(np.abs(h[idx][mk]))) < k * sb:
            out = out.copy() if out is mask else out
            out[idx] = False
    return out


def _split(h, s: _Surface, b: _Base, o: _Options):
    """The tied mixture of passes 1-2 (per face), without the faces whose relief is too faint.

    A faint face must not set the kind either (the kind is that of the face with the largest
    relief): the mixture is taken again without the faces dropped.
    """
    patches = b.patches
    while True:
        gm, mask, kind = mixture_split(h, s.areas, patches, o.mode, trim=o.trim, seed=o.seed)
        kept = faces_with_relief(h, mask, b.patches, s.areas)
        if kept is mask or patches is None:
            return gm, kept, kind
        left = [idx for idx in patches if not (mask[idx].any() and not kept[idx].any())]
        if not left or len(left) == len(patches):
            return gm, kept, kind
        patches = left


def _detect(s: _Surface, b: _Base, o: _Options, prog: Progress) -> _Fit:
    """Pass 1 (steps 1-3): base normals, heights, the tied mixture's split."""
    # the integration's set-up in a thread while the base normals are smoothed (a big mesh)
    prepare_solver(b.Ei, s.n, s.areas, b.scache, solver=o.solver)
    _prepare_metric(s, b, o)
    nB = _pass1_normals(s, b, o, prog.check)
    prog.advance()
    # pass 1 only detects the relief to leave out: a looser tolerance is enough
    h, sinfo = integrate_heights(s.Vc, b.Ei, nB, s.areas, solver=o.solver, cache=b.scache,
                                 tol=1e-4 if o.two_pass else 1e-6, check=prog.check)
    prog.advance()
    h = rereference(h, b.comp, b.ncomp, None)
    if o.local_reference and o.two_pass:
        # level steps between the faces of a closed block would fool the first split: a
        # broad local reference (all vertices, 2 sigma_B) is enough for detection
        h = local_rereference(s.Vc, nB, h, s.areas, np.ones(s.n, dtype=bool),
                              2.0 * o.base_scale, b.ncache, **b.bkw)
    # passes 1-2 detect with the tied mixture (robust); ``covariance`` sets the final cut
    gm, mask, kind = _split(h, s, b, o)
    prog.advance()
    return _Fit(nB, h, sinfo, gm, mask, kind, passes=1)


#: pass 2 takes the first-order bias of the one-sided sums out of the base normals (see
#: :func:`~stelaevis.relief.base.base_normals`, ``recentre``)
RECENTRE = True

#: pass 2's edge metric (:func:`~stelaevis.relief.base._edge_metric` of the integration's
#: edges, which its recentring needs) made in a thread of its own while pass 1 runs, from
#: :data:`~stelaevis.relief.heights.PREPARE_VERTICES` vertices on: the same arrays, put in
#: the normals' cache (``ncache["metric"]``, keyed by the edges) before pass 2 reads them. On
#: the 1 M vertex stela 0.7 s of the main thread (cProfile, 2026-12-18 15:31 UTC, load 1.7).
#: False: made in pass 2 (main before 2026-12-18 16:00)
PREPARE_METRIC = True


def _prepare_metric(s: _Surface, b: _Base, o: _Options) -> None:
    """Start pass 2's edge metric in a thread (:data:`PREPARE_METRIC`)."""
    from stelaevis.relief.heights import PREPARE_VERTICES

    if (not PREPARE_METRIC or not RECENTRE or not o.two_pass or s.n < PREPARE_VERTICES
            or "metric" in b.ncache or "pending-metric" in b.ncache):
        return
    from concurrent.futures import ThreadPoolExecutor

    from stelaevis.relief.base import _edge_metric

    V, E = s.Vc, b.Ei
    pool = ThreadPoolExecutor(1)
    b.ncache["pending-metric"] = (E, pool.submit(_edge_metric, V, E))
    pool.shutdown(wait=False)


def _take_metric(b: _Base) -> None:
    """Wait for :func:`_prepare_metric`'s thread; its metric into ``ncache["metric"]``."""
    pending = b.ncache.pop("pending-metric", None)
    if pending is not None:
        E, future = pending
        metric = future.result()
        if "metric" not in b.ncache:
            b.ncache["metric"] = (E, metric)


def _refine(s: _Surface, b: _Base, o: _Options, fit: _Fit, prog: Progress) -> _Fit:
    """Pass 2 (step 4).

    The pass-1 relief, dilated, left out of the base normals; heights again (from the pass-1 ones),
    re-referenced to the base and to the local base level; the tied split again (twice with the
    local reference: once more with this pass's relief).
    """
    W = s.W
    excl = dilate(fit.mask, W, _exclusion_rings(s, o))
    _take_metric(b)
    nB = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl, cache=b.ncache,
                      check=prog.check, recentre=b.Ei if RECENTRE else None,
                      keep=o.third_pass and THIRD_LOCAL, **b.bkw)
    prog.advance()
    h, sinfo = integrate_heights(s.Vc, b.Ei, nB, s.areas, x0=fit.h, solver=o.solver,
                                 cache=b.scache, check=prog.check)
    prog.advance()
    b.pass2 = {"exclude": excl, "h": h}
    return _referenced(s, b, o, nB, h, sinfo, excl, prog)


#: the local base level of pass 2 and later (relief left out) taken back from its support's
#: centre to the vertex, as the base normals are (:data:`RECENTRE`; see
#: :func:`~stelaevis.relief.heights.local_rereference`, ``recentre``), by no more than the
#: step the base's curvature change explains (``heights.LEVEL_GATE``). On the closed deer
#: stone it takes out the strip of false relief between a carving and a rounded corner (off
#: the face 72 -> 22 vertices, 38 -> 3 of them not next to true relief, IoU 0.913 -> 0.920);
#: without that bound, where the base levels on the two sides of a wide relief differ, the
#: Gaussian mean's blend of them read as a slope and was extrapolated (the holed
#: stela_cylinder_r300 0.954 -> 0.877; issue 14, docs/relief.md "The local level's one-sided
#: mean"). False: the plain Gaussian mean (main before 2026-12-18 07:00)
RECENTRE_LEVEL = True


def _level_edges(b: _Base):
    """The edges along which the local base level is recentred (None: not recentred)."""
    return b.Ei if RECENTRE_LEVEL else None


def _exclusion_rings(s: _Surface, o: _Options) -> int:
    """Rings by which relief is dilated before it is left out of the base normals.

    ``r = max(2 l, sigma_B / 4)`` in edges (pass 2, :func:`_grown_beyond`, :func:`_third_base`).
    """
    return int(np.ceil(max(2.0 * s.ell, o.base_scale / 4.0) / s.ell))


def _referenced(s: _Surface, b: _Base, o: _Options, nB, h, sinfo, excl, prog) -> _Fit:
    """The end of a pass (:func:`_refine`, :func:`_third_base`): references and the split."""
    W = s.W
    h = rereference(h, b.comp, b.ncomp, ~excl)
    if o.local_reference:
        h = local_rereference(s.Vc, nB, h, s.areas, ~excl, o.base_scale, b.ncache,
                              recentre=_level_edges(b), **b.bkw)
    gm, mask, kind = _split(h, s, b, o)
    if o.local_reference and mask is not None and mask.any():
        # once more with the base of this pass (the relief itself, dilated, left out)
        h = local_rereference(s.Vc, nB, h, s.areas, ~dilate(mask, W, 2), o.base_scale,
                              b.ncache, recentre=_level_edges(b), **b.bkw)
        gm, mask, kind = _split(h, s, b, o)
    prog.advance()
    return _Fit(nB, h, sinfo, gm, mask, kind, passes=2)


def _claim_across_creases(s: _Surface, b: _Base, fit: _Fit) -> _Fit:
    """A block's faces take back their relief that the creases gave to the next face.

    The vertices across a crease that stand on a face's relief (higher over its base than over
    their own, and inside their own face's base; see :func:`~stelaevis.relief.base.
    claim_across_creases`) join that face: a coin's rim wall at the edge of the disc, which
    faces like the side. The level is the main face's loose level (``HYSTERESIS_K`` robust
    scatters of its base heights: the scan's noise). The parts between creases, the patches
    and the integration's edges follow; the moved vertices take their heights and normals
    over the new face's base and only receive in any later smoothing.

    Closed blocks only (no open edge), as the closed-block fallback of :func:`_scale_face`:
    on an open scan with creases the parts between them are not the faces of one solid (the
    bird bath's birds sit on the bowl's rim, and the claim took in their feather grooves
    across the rim's crease: 1,152 -> 1,300 relief vertices, the grooves gone from the
    tracing).
    """
    if (b.patches is None or b.allow is None or fit.mask is None or not fit.mask.any()
            or fit.kind not in ("raised", "sunken") or bool((s.ecount == 1).any())):
        return fit
    main = b.patches[_largest(b.patches, s.areas)]
    level = HYSTERESIS_K * base_scatter(fit.h[main], ~fit.mask[main])
    moved, bk, _, h, nB = claim_across_creases(s.Vc, s.E, fit.h, fit.nB, b.buckets, b.allow,
                                               b.comp, level)
    if not moved.any():
        return fit
    E = s.E
    b.buckets = bk
    b.crease = ~b.allow[bk[E[:, 0]], bk[E[:, 1]]]
    b.Ei = E[~b.crease]
    b.ncomp, b.comp = csgraph.connected_components(adjacency(b.Ei, s.n), directed=False)
    b.patches = crease_patches(b.comp, b.ncomp, s.areas)
    b.vw = b.vw.copy()
    b.vw[moved] = 0.0
    # the integration's matrix and the plain sums of the old faces no longer hold
    b.scache.clear()
    for key in [k for k in b.ncache if k[0] == "full"]:
        del b.ncache[key]
    b.pass2 = None
    return replace(fit, h=h, nB=nB)


def _choose_covariance(s: _Surface, b: _Base, o: _Options, fit: _Fit) -> _Fit:
    """The final cut.

    The full mixture instead of the tied one when ``covariance`` asks for it ("full"; "auto": when
    the relief's heights spread widely, :data:`SPREAD_FULL`).
    """
    side = fit.kind if fit.kind in ("raised", "sunken") else o.mode
    if not (o.covariance != "tied" and fit.mask is not None and fit.mask.any()
            and side in ("raised", "sunken")):
        return fit
    h = fit.h
    gmf, mf, _ = mixture_split(h, s.areas, b.patches, side, trim=o.trim, seed=o.seed,
                               covariance="full")
    if o.covariance == "auto" and mf is not None and depth_spread(h, fit.mask) <= SPREAD_FULL:
        mf = None
    if mf is None:
        return fit
    gm, mask = gmf, mf
    if o.local_reference and o.two_pass:
        # the wider mask also leaves the shallow parts out of the base level
        h = local_rereference(s.Vc, fit.nB, h, s.areas, ~dilate(mask, s.W, 2), o.base_scale,
                              b.ncache, recentre=_level_edges(b), **b.bkw)
        gmf, mf, _ = mixture_split(h, s.areas, b.patches, side, trim=o.trim, seed=o.seed,
                                   covariance="full")
        if mf is not None:
            gm, mask = gmf, mf
    return _Fit(fit.nB, h, fit.sinfo, gm, mask, fit.kind, passes=fit.passes,
                covariance="full")


def _hysteresis(s: _Surface, b: _Base, o: _Options, fit: _Fit, prog: Progress | None = None
                ) -> _Fit:
    """The final cut of ``method="hysteresis"``.

    The tied mixture's relief (strict) seeds a region growing into every connected vertex
    beyond ``3 s_b`` on the relief's side, ``s_b`` the robust scatter of the base's own heights
    (per face of a block); see :func:`_grow` for the steps. When the mixture does not separate
    the seeds come from the base's noise (:func:`_noise_seeds`), and the grown relief is left
    out of a second base (:func:`_noise_pass`) before the final growth. When the mixture's
    seeds grow beyond the relief pass 2 left out of the base (:func:`_grown_beyond`), that
    grown relief is left out of a third base (:func:`_third_base`, computed near it only),
    the mixture's split of its heights seeds the final growth (recorded as
    ``grown_relief_excluded``; ``third_base``: whether it ran, locally, over how many
    vertices).
    """
    side = fit.kind if fit.kind in ("raised", "sunken") else o.mode
    seeds = fit.mask
    kind = fit.kind
    by_noise = seeds is None or not seeds.any()
    nrec = None
    if by_noise:
        # the mixture does not separate (relief of many depths on a rough base): seeds from
        # the base's own noise alone, beyond SEED_K robust scatters (or the ladder's first
        # level below it), if they cover min_area
        seeds, side, nrec = _noise_seeds(s, o, fit.h)
        if seeds is None:
            return fit
        kind = side
    if side not in ("raised", "sunken"):
        return fit
    rcache: dict = {}
    ahead = None
    if o.plateaus and o.third_pass and o.two_pass and fit.passes == 2 and not by_noise:
        # the plateau test's search bases depend on pass 2 alone: begun beside the growth
        pool: dict = {}
        got = _plateau_ahead(s, b, pool)
        ahead = None if got is None else (pool, got)
    h, mask, hinfo, seeds = _grow(s, b, o, fit, seeds, side, rcache)
    regrown, third = False, {"ran": False}
    if by_noise and o.two_pass and fit.passes == 1:
        fit, seeds = _noise_pass(s, b, o, fit, mask, seeds, side, prog, nrec["level_k"])
        h, mask, hinfo, seeds = _grow(s, b, o, fit, seeds, side)
    elif o.third_pass and o.two_pass and fit.passes == 2:
        wide = _grown_beyond(s, b, o, mask)
        flat, up, plateau = (_plateau_regions(s, b, o, fit, mask, side, _CheckOnly(prog),
                                              ahead)
                             if o.plateaus else (None, None, {"ran": False}))
        rescaled = None
        if flat is not None:
            wide = flat if wide is None else wide | flat
        if up is not None:
            # the plateaus' base at their own scale (within the ladder)
            sc = np.minimum(np.maximum(b.scales, b.scales * up), b.ladder[0])
            rescaled = sc != b.scales
            b.scales = sc
        if wide is not None:
            fit2, third = _third_base(s, b, o, fit, wide, _CheckOnly(prog), rescaled)
            sgn = 1.0 if side == "raised" else -1.0
            seeds2 = fit2.mask if fit2.kind == side else None
            if flat is not None:
                # the plateaus seed the growth (beyond the loose level: hysteresis_split keeps
                # only the seeds that pass it)
                on = flat & (sgn * fit2.h > 0)
                seeds2 = on if seeds2 is None else seeds2 | on
            if seeds2 is not None and seeds2.any():
                fit, regrown = replace(fit2, kind=kind, mask=seeds2), True
                h, mask, hinfo, seeds = _grow(s, b, o, fit, seeds2, side, rcache,
                                              plateaus=flat)
            else:
                third["kept"] = "pass 2 (the third base found no relief of this kind)"
        hinfo["plateaus"] = plateau
    hinfo["grown_relief_excluded"] = regrown
    hinfo["third_base"] = third
    gm = dict(fit.gm)
    if hinfo["detection_limit_mm"] is not None:
        gm["tau"] = hinfo["loose_limit_mm"] * (1.0 if side == "raised" else -1.0)
    hinfo["seeded_by"] = "noise" if by_noise else "mixture"
    hinfo["noise_seeds"] = nrec
    return _Fit(fit.nB, h, fit.sinfo, gm, mask, kind, passes=fit.passes,
                covariance="tied", hysteresis=hinfo)


#: ``third_pass`` (default on): the relief grown from the mixture's seeds, where it reaches
#: beyond pass 2's exclusion, is left out of the base normals once more before the final growth
#: (:func:`_grown_beyond`; issue 14, stela_wavy with holes: IoU 0.857 -> 0.927, height error
#: 0.170 -> 0.146 mm). Its cost: on the 1 M vertex stela (``bench/relief_family.py --big``) the
#: parts to leave out lie all over the 1.2 x 1.6 m face and the third base's reach covers 71 %
#: of the vertices, so even computed near them only it costs about 13 s CPU more (0.3.3; less
#: since its local normals and the membranes got cheaper); ``third_pass=False`` saves it (see
#: docs/relief.md). It runs only when one connected part of
#: that relief outside pass 2's exclusion has at least this share of the kernel's support
#: (``2 pi sigma_B^2``, :func:`_grown_beyond`)
GROWN_WEIGHT = 1.0 / 16.0


def _grown_beyond(s: _Surface, b: _Base, o: _Options, grown):
    """The relief to leave out of a third base, or None when pass 2's exclusion holds.

    Pass 2 leaves out of the base normals the mixture's relief of pass 1, dilated by
    ``r = max(2 l, sigma_B / 4)`` (see :func:`_refine`). Where the growth finds more (the
    middle of a carving as wide as the base scale, which pass 1 saw too shallow: a 35 mm pecked
    band at sigma_B = 22 mm), that part still pulls the base normals towards itself and reads
    too shallow; next to a hole, which takes uncarved support out of the sums, so much more
    that it falls below the loose level and is lost (the band's middle on the holed stela_wavy:
    0.83 mm median depth error within 5-15 mm of a hole).

    The relief to leave out: the connected parts of the grown relief that hold pass-1 relief
    (the growth of a carving already found, not an island of roughness grown from the noise
    seeds), on a block its face of most area only (the scanned face; the other faces keep
    pass 2's exclusion: on the closed deer stone their grown edges would deepen into false
    relief). Taken only when one connected part of it outside pass 2's exclusion weighs at
    least :data:`GROWN_WEIGHT` of the kernel's support (``2 pi sigma_B^2``): smaller parts
    tilt the normals less than the base's own noise does, and leaving them out deepens
    the roughness grown onto a carving's edge (the holed rock panel).

    Of these (:data:`THIRD_ALL_GROWN` off) only the parts outside pass 2's exclusion that pull
    the normals are left out: a part of that weight, or one that holds a vertex where it
    makes at least :data:`GROWN_WEIGHT` of the support pass 2 left there (its area's Gaussian
    sum at sigma_B over that of the vertices pass 2 did not leave out: next to a hole or to
    pass 2's exclusion the same part weighs more). The thin rims the growth adds around every
    carving are left in: they would make the third base's reach the whole surface (on
    stela_wavy 84-100 % of the vertices lie within 2 sigma_B of them), and on the holed
    stela_wavy the weighty part alone, 95 mm from any hole, left the band's middle next to the
    hole lost (IoU 0.857; the pieces of the band there, 20-100 mm² each, make 0.08-0.18 of
    the support pass 2 left).
    """
    if b.first is None or not grown.any():
        return None
    idx = np.flatnonzero(grown)
    nl, lab = csgraph.connected_components(s.W[idx][:, idx], directed=False)
    hit = np.bincount(lab, weights=b.first[idx].astype(np.float64), minlength=nl) > 0
    wide = np.zeros(s.n, dtype=bool)
    wide[idx[hit[lab]]] = True
    if b.patches is not None:
        # a block: the face of most area only (the scanned one); the others keep pass 2's
        on = np.zeros(s.n, dtype=bool)
        on[b.patches[_largest(b.patches, s.areas)]] = True
        wide &= on
    ex2 = dilate(b.first, s.W, _exclusion_rings(s, o))
    new = np.flatnonzero(wide & ~ex2)
    if not len(new):
        return None
    nl, lab = csgraph.connected_components(s.W[new][:, new], directed=False)
    weighty = np.bincount(lab, weights=s.areas[new], minlength=nl) >= GROWN_WEIGHT * (
        2.0 * np.pi * o.base_scale ** 2)
    if not weighty.any():
        return None
    if not THIRD_ALL_GROWN:
        # the parts that pull the base normals: a weighty one, or one that holds a vertex
        # where they make GROWN_WEIGHT of the support pass 2 left (a hole takes support away)
        G = b.ncache[("grid", 0)]
        on_new = np.zeros(s.n, dtype=bool)
        on_new[new] = True
        X = np.stack([s.areas * on_new, s.areas * ~ex2, np.zeros(s.n)], axis=1)
        S = smooth_normals(s.Vc, X, b.ladder[0], normals=s.vn, grid=G, rows=new,
                           buckets=facing_bucket(s.vn) if b.allow is None else b.buckets,
                           allow=b.allow)
        share = S[:, 0] / np.maximum(S[:, 1], 1e-300)
        top = np.zeros(nl)
        np.maximum.at(top, lab, share)
        wide = np.zeros(s.n, dtype=bool)
        wide[new[(weighty | (top >= GROWN_WEIGHT))[lab]]] = True
    return wide


#: candidates: connected pass-2 heights beyond this many base scatters on the relief's side,
#: outside the grown relief (dilated by 2 rings)
PLATEAU_CAND_K = 2.0
#: ... of at least this share of the kernel's support 2 pi sigma_B^2
PLATEAU_AREA = 1.0 / 64.0
#: the larger base scales of the test, in sigma_B
PLATEAU_SCALES = (2.0, 4.0)
#: the candidates are also sought in the heights over these larger bases (pass 2's exclusion)
PLATEAU_SEARCH = (2.0,)
#: a plateau: its median height at each larger scale within this factor of the one before
PLATEAU_TOL = 1.1
#: ... and, left out of the base at sigma_B, beyond this many base scatters
PLATEAU_K = 2.5
#: after the base residual a region seeded by plateaus alone keeps its seeds (beyond 6 s_b)
#: only when they cover this share of it (:func:`_seeded_regions`): measured on the family,
#: stela_wide's kept elements 0.17-0.86, a roughness dip of stela_flat (0.05 mm rms) kept by
#: the test 0.07
PLATEAU_SEED_SHARE = 0.125
#: a candidate's vertices: enough for its median height to decide the level test, the
#: median's sampling error (1.2533 s_b / sqrt(n) for a normal scatter) at most the tolerance's
#: width at the least height kept, (PLATEAU_TOL - 1) PLATEAU_K: n >= 26. (The ratio test
#: compares the medians of the same vertices at each scale, whose sampling error the scales
#: share.) It was half that width (n >= 101) until branch relief-plateau3: the closed
#: stela_wide's face then lost a band piece of 95 vertices that its open scan tests with 103
#: (closed vs open 0.978); deer_stone's 3-13-vertex candidates stay out
PLATEAU_MIN_COUNT = int(np.ceil((1.2533 / ((PLATEAU_TOL - 1.0) * PLATEAU_K)) ** 2))


def _plateau_normals(s: _Surface, b: _Base, excl, k: float, pool: dict, prog, rows=None,
                     prev=None):
    """Pass 2's base normals at ``k`` times every scale with ``excl`` left out, at ``rows``.

    :func:`~stelaevis.relief.base.base_normals` at ``rows`` (bool, N; None: all) from the
    sums of a call with nothing excluded, i.e. the full sums of all vertices (computed once
    per scale and mesh, shared through ``pool``: scale -> grid and full sums, seeded with
    those of pass 1-2), less those of ``excl``, read on the whole mesh's grid of each scale:
    the terms of the whole mesh's call, to float32 round-off; the edges' moments of the
    recentring are pass 2's (``ncache["metric"]``). ``prev`` (N, 3): the normals given
    outside ``rows``. (For all rows it costs as much as the whole mesh's call, 4-5 s CPU on
    1 M vertices: its per-row bookkeeping eats what the reused moments save.)
    """
    if not pool:
        _pool_from(pool, b.ncache, b.ladder)
    ladder = [sc * k for sc in b.ladder]
    L = np.asarray(ladder, dtype=np.float64)
    t = np.interp(-np.log(np.clip(b.scales * k, L.min(), L.max())), -np.log(L),
                  np.arange(len(L)))
    kw = {"buckets": b.buckets, "allow": b.allow} if b.allow is not None else {}
    vec = s.vn * b.vw[:, None]
    cache: dict = {"excluded-mask": np.zeros(s.n, dtype=bool)}
    if "metric" in b.ncache:
        cache["metric"] = b.ncache["metric"]
    for i, sc in enumerate(ladder):
        if not (np.abs(t - i) < 1.0).any():
            continue        # a scale no vertex blends
        G, Sf = pool.get(round(sc, 9), (None, None))
        if G is None:
            G = Grid(s.Vc, sc, 12_000_000)
        if Sf is None:
            Sf = smooth_normals(s.Vc, vec, sc, normals=s.vn, grid=G, **kw)
            prog.check()
        pool[round(sc, 9)] = (G, Sf)
        cache[("grid", i)], cache[("full", i)], cache[("excluded", i)] = G, Sf, Sf
    rows = np.ones(s.n, dtype=bool) if rows is None else rows
    return base_normals(s.Vc, s.vn, b.vw, b.scales * k, ladder, exclude=excl, cache=cache,
                        check=prog.check, recentre=b.Ei if RECENTRE else None, rows=rows,
                        prev=s.vn if prev is None else prev, **b.bkw)


def _plateau_heights(s: _Surface, b: _Base, o: _Options, excl, k: float, pool: dict, x0,
                     prog, tol: float = 1e-4, ahead: dict | None = None, then=None):
    """The heights with ``excl`` left out of a base of ``k`` times the scales (pass 2's steps).

    The ladder and every vertex's scale times ``k`` (its limits by borders and curvature too:
    the question is whether the base's scale decides the height), the normals recentred as in
    pass 2, integrated from ``x0`` and referenced to the base outside ``excl`` and to its local
    level at ``k sigma_B``. ``pool`` (a dict, scale -> grid and full sums) shares the grids and
    the unexcluded sums between the calls: the ladders of 1, 2 and 4 sigma_B have scales in
    common, and those do not depend on the exclusion. Over pass 2's exclusion itself (the
    search) the sums of pass 2's scales are pass 2's (:data:`PLATEAU_REUSE`).
    """
    got = None if ahead is None else ahead.pop(float(k), None)
    if got is not None and got[0] is excl:
        # the base normals computed in a thread (:func:`_plateau_ahead`, :func:`_test_ahead`:
        # the same call)
        nB, cache, ladder = got[1].result()
        prog.check()
    else:
        nB, cache, ladder = _plateau_base(s, b, excl, k, pool, prog.check)
    _pool_from(pool, cache, ladder)
    if then is not None:
        then()
    # a detection test, as pass 1: a looser tolerance is enough
    h, _ = integrate_heights(s.Vc, b.Ei, nB, s.areas, x0=x0, solver=o.solver, cache=b.scache,
                             tol=tol, check=prog.check)
    h = rereference(h, b.comp, b.ncomp, ~excl)
    if o.local_reference:
        # (keyed by its scale: pass 2's reference grid at k = 1)
        h = local_rereference(s.Vc, nB, h, s.areas, ~excl, k * o.base_scale, b.ncache, **b.bkw)
    return h


def _plateau_base(s: _Surface, b: _Base, excl, k: float, pool: dict, check, scales=None):
    """The base normals of :func:`_plateau_heights`: ``(normals, cache, ladder)``.

    ``cache`` holds the grids and unexcluded sums it used or made (for ``pool``, which it
    reads; :func:`_pool_from`). It reads ``b.ncache`` and the grids only (none is smoothed on
    here that pass 2 made, over pass 2's exclusion: :data:`PLATEAU_REUSE`), so that it can run
    in a thread beside the first growth (:func:`_plateau_ahead`).
    """
    ladder = [sc * k for sc in b.ladder]
    if not pool:
        _pool_from(pool, b.ncache, b.ladder)
    cache: dict = {}
    if "metric" in b.ncache:
        # pass 2's edge moments (the same edges): not computed again per base
        cache["metric"] = b.ncache["metric"]
    for i, sc in enumerate(ladder):
        got = pool.get(round(sc, 9))
        if got is not None:
            cache[("grid", i)] = got[0]
            if got[1] is not None:
                cache[("full", i)] = got[1]
    reuse = (PLATEAU_REUSE and b.pass2 is not None and excl is b.pass2["exclude"]
             and b.ncache.get("excluded-mask") is excl)
    if reuse:
        # pass 2's sums over this very exclusion, at the scales of its ladder
        cache["excluded-mask"] = excl
        for i, sc in enumerate(ladder):
            for j, sl in enumerate(b.ladder):
                if abs(sl - sc) <= 1e-9 * sc and ("excluded", j) in b.ncache:
                    cache[("excluded", i)] = b.ncache[("excluded", j)]
    scales = b.scales if scales is None else scales
    nB = base_normals(s.Vc, s.vn, b.vw, scales * k, ladder, exclude=excl, cache=cache,
                      check=check, recentre=b.Ei if RECENTRE else None, reuse=reuse,
                      by_scale=PLATEAU_BY_SCALE, **b.bkw)
    return nB, cache, ladder


#: the plateau test's search bases (:data:`PLATEAU_SEARCH`, over pass 2's exclusion: they
#: depend on pass 2 alone) computed in a thread while the first growth runs
#: (:func:`_plateau_ahead`, from :data:`PLATEAU_AHEAD_VERTICES` vertices; the thread's
#: smoothings on numba's one-thread kernels, the same sums); False: on the main thread.
#: With :data:`PLATEAU_TEST_AHEAD`, on the 1 M vertex stela (2026-12-18, load 2.4-3.3): the
#: main thread 26.7-29.1 s against main's 30.3-32.5 s in alternating processes, the mask and
#: heights equal to the last bit (docs/relief.md, branch relief-speed9)
PLATEAU_AHEAD = True
PLATEAU_AHEAD_VERTICES = 200_000


def _plateau_ahead(s: _Surface, b: _Base, pool: dict):
    """Start the search bases' normals in a thread: ``{k: future}`` (None when not taken).

    Each future gives :func:`_plateau_base` over pass 2's exclusion at ``k`` in
    :data:`PLATEAU_SEARCH`, one after the other, filling ``pool`` (main touches it only
    after taking the futures' results, :func:`_plateau_heights`). The thread reads pass 2's
    sums, grids and edge moments, which the first growth does not change, and makes the grids
    of the larger scales itself.
    """
    if (not PLATEAU_AHEAD or b.pass2 is None or s.n < PLATEAU_AHEAD_VERTICES
            or not PLATEAU_SEARCH):
        return None
    from concurrent.futures import ThreadPoolExecutor

    ex2 = b.pass2["exclude"]
    if not (PLATEAU_REUSE and b.ncache.get("excluded-mask") is ex2):
        return None
    for k in PLATEAU_SEARCH:
        # every scale it blends either new (its grid made by the thread) or pass 2's, whose
        # sums it reads: the thread smooths on no grid the main thread uses
        L = np.asarray([sc * k for sc in b.ladder], dtype=np.float64)
        tk = np.interp(-np.log(np.clip(b.scales * k, L.min(), L.max())), -np.log(L),
                       np.arange(len(L)))
        for i, sc in enumerate(L):
            if not (np.abs(tk - i) < 1.0).any():
                continue
            j = [j for j, sl in enumerate(b.ladder) if abs(sl - sc) <= 1e-9 * sc]
            if j and not (("excluded", j[0]) in b.ncache and ("full", j[0]) in b.ncache):
                return None

    def run(k):
        with serial_kernels():
            return _plateau_base(s, b, ex2, k, pool, None)

    ex = ThreadPoolExecutor(1)
    out = {float(k): (ex2, ex.submit(run, float(k))) for k in PLATEAU_SEARCH}
    ex.shutdown(wait=False)
    return out


#: the plateau test's whole-mesh bases at the larger scales (:data:`PLATEAU_SCALES`) begun in a
#: thread once the first one's normals are done, while it is integrated (:func:`_test_ahead`;
#: the thread's smoothings on numba's one-thread kernels, each grid a view of its own
#: workspace: the same sums); False: each on the main thread in turn
PLATEAU_TEST_AHEAD = True


def _grid_view(G: Grid) -> Grid:
    """``G`` with work grids of its own (its vertices' voxels shared): for another thread."""
    import copy

    v = copy.copy(G)
    v._work, v._work_clean = None, False
    return v


def _test_ahead(s: _Surface, b: _Base, excl, ks, pool: dict) -> dict:
    """Start the test's base normals over ``excl`` at ``ks`` in a thread: ``{k: (excl, future)}``.

    The thread reads views of ``pool``'s grids (:func:`_grid_view`) and its unexcluded sums;
    it makes the grids of new scales itself. Unused results (a candidate closed, a local
    step) are dropped: the futures not begun are cancelled by :func:`_drop_ahead`.
    """
    from concurrent.futures import ThreadPoolExecutor

    view = {sc: (_grid_view(G), Sf) for sc, (G, Sf) in pool.items()}
    scales = b.scales.copy()

    def run(k):
        with serial_kernels():
            return _plateau_base(s, b, excl, k, view, None, scales=scales)

    ex = ThreadPoolExecutor(1)
    out = {float(k): (excl, ex.submit(run, float(k))) for k in ks}
    ex.shutdown(wait=False)
    return out


def _drop_ahead(ahead: dict) -> None:
    """Cancel the futures of :func:`_test_ahead` not begun (a running one ends by itself)."""
    for _, f in ahead.values():
        f.cancel()
    ahead.clear()


#: the plateau test's search base over pass 2's exclusion takes pass 2's sums with it at the
#: scales of pass 2's ladder (the same sums, not computed again: :func:`_plateau_heights`);
#: False: computed again
PLATEAU_REUSE = True
#: the test's bases compute each ladder scale at the vertices that blend it only
#: (``base_normals(by_scale=True)``)
PLATEAU_BY_SCALE = True
#: the plateau test's heights at 1, 2 and 4 sigma_B computed near the candidates still tested
#: only (:func:`_plateau_local`); False: over the whole mesh (:func:`_plateau_heights`)
PLATEAU_LOCAL = True
#: ... taken when the vertices it integrates are at most this share of the mesh (beyond it the
#: submesh's own integration hierarchy costs more than the whole mesh's, which pass 2 built)
PLATEAU_LOCAL_SHARE = 0.6


def _plateau_local(s: _Surface, b: _Base, o: _Options, excl, k: float, on, pool: dict, x0,
                   prev, prog, tol: float = 1e-4):
    """The heights of :func:`_plateau_heights` at the vertices ``on``, computed near them only.

    The height at a vertex ``i`` of ``on`` is its integrated height minus the local base level
    at ``k sigma_B``, a Gaussian sum of the heights of the vertices within that grid's reach
    of ``i`` (:meth:`~stelaevis.relief.smoothing.Grid.within_reach`, per axis
    ``int(4 sg + 0.5) + 1`` voxels of ``k sigma_B / 2``: about ``4.5 k sigma_B``). Those
    vertices, ``near``, are the submesh: their base normals are the whole mesh's, term by term
    (:func:`~stelaevis.relief.base.base_normals` at ``rows=near``: the sums of all vertices
    less those of ``excl``, each read on the whole mesh's grid, to float32 round-off; the
    full sums of a scale once per mesh, shared through ``pool``), their heights are
    integrated over the submesh (from ``x0``), referenced to its base outside ``excl``
    (per connected part), and the local base level is taken on the whole mesh's grid, so that
    at ``on`` only these heights enter it. What differs from the whole mesh: the integration
    over the submesh (a least-squares integration of the same normals over less of the surface:
    the whole mesh's edge residuals on the cut edges are missing; they are the base normals'
    lack of integrability, far below the heights' scatter, and the local level takes out the
    constant they leave) and the reference's constant (removed by the local level but for
    ``1 - (d / (d + e))^2`` of it, ``e = 1e-3`` of the largest support ``d``: at most 2e-3 of
    it where the support is whole). ``prev``: normals for the vertices outside the submesh
    (facing buckets only). Returns ``(heights (N,), NaN outside on, vertices integrated)``, or
    None when the submesh would hold more than :data:`PLATEAU_LOCAL_SHARE` of the mesh.
    """
    kr = float(k * o.base_scale)
    Gr = b.ncache.get(("grid-ref", kr))
    if Gr is None:
        Gr = b.ncache[("grid-ref", kr)] = Grid(s.Vc, kr, 12_000_000)
    near = Gr.within_reach(on) | on
    if near.sum() > PLATEAU_LOCAL_SHARE * s.n:
        return None
    nB = _plateau_normals(s, b, excl, k, pool, prog, rows=near, prev=prev)
    vidx = np.flatnonzero(near)
    pos = np.full(s.n, -1, dtype=np.int64)
    pos[vidx] = np.arange(len(vidx))
    El = pos[b.Ei[near[b.Ei[:, 0]] & near[b.Ei[:, 1]]]]
    hs, _ = integrate_heights(s.Vc[vidx], El, nB[vidx], s.areas[vidx], x0=x0[vidx],
                              solver=o.solver, cache={}, tol=tol, check=prog.check)
    nc, comp = csgraph.connected_components(adjacency(El, len(vidx)), directed=False)
    h = np.zeros(s.n)
    h[vidx] = rereference(hs, comp, nc, ~excl[vidx])
    if o.local_reference:
        h = local_rereference(s.Vc, nB, h, s.areas, ~excl, kr, b.ncache, **b.bkw)
    out = np.full(s.n, np.nan)
    out[on] = h[on]
    return out, len(vidx)


def _plateau_open(M, ks, j, scale_med, sigma_b) -> np.ndarray:
    """The candidates that can still be kept once the heights ``M`` at ``ks[:j]`` are known.

    Those with a plateau scale among ``ks[:j]`` so far (:func:`_plateau_first`), and those
    whose scale times ``ks[j]`` is at most sigma_B (a plateau may start there); the others
    cannot be kept whatever the larger scales give, and their heights there are spared.
    """
    future = ks[j] * scale_med <= sigma_b * (1.0 + 1e-9)
    if j == 0:
        return np.ones(len(scale_med), dtype=bool)
    return (_plateau_first(M[:j], ks[:j], scale_med, sigma_b) >= 0) | future


def _plateau_first(M, ks, scale_med, sigma_b) -> np.ndarray:
    """Each candidate's plateau scale (an index into ``ks``), or -1, given its heights ``M``.

    The smallest scale ``k_i`` so far at which the height is beyond :data:`PLATEAU_K`, that
    the base may take there (``k_i`` times the candidate's scale at most sigma_B: a vertex
    whose scale a border or a hole lowered, d / 2; a height that holds only beyond sigma_B is
    the base's own undulation at the scales the scale-space left to the base), and from which
    the height holds within :data:`PLATEAU_TOL` at every larger scale computed.
    """
    first = np.full(M.shape[1], -1)
    for i in range(len(ks) - 1, -1, -1):
        run = (M[i] > PLATEAU_K) & (ks[i] * scale_med <= sigma_b * (1.0 + 1e-9))
        for j in range(i + 1, len(ks)):
            run &= (M[j - 1] > 0) & (np.abs(np.log(np.maximum(M[j], 1e-300)
                                                   / np.maximum(M[j - 1], 1e-300)))
                                     <= np.log(PLATEAU_TOL))
        for j in range(max(i, 2), len(ks)) if PLATEAU_ACCEL else ():
            # (the step into the plateau scale counts: a basin does not start holding there)
            run &= ~_plateau_accelerates(M[j - 2], M[j - 1], M[j])
        first = np.where(run, i, first)
    return first


#: a height that deepens at two successive scales, at the larger one faster (by more than
#: :data:`PLATEAU_ACCEL_MARGIN` in log), is the base's own undulation, not a plateau
#: (:func:`_plateau_accelerates`); False: the ratio test alone
PLATEAU_ACCEL = True
#: ... a quarter of the tolerance's log-width: measured on stela_wide (branch relief-plateau3)
#: the natural dip's second octave deepens faster by 0.040 / 0.047 (open / closed), the carved
#: candidates' by at most 0.0004
PLATEAU_ACCEL_MARGIN = float(np.log(PLATEAU_TOL)) / 4.0


def _plateau_accelerates(a, b, c) -> np.ndarray:
    """Whether heights ``a, b, c`` at three successive scales deepen, the second step faster.

    ``log(b / a) > 0`` and ``log(c / b) > log(b / a) +`` :data:`PLATEAU_ACCEL_MARGIN`. A
    carving left out of the base approaches its depth as the scale grows (each octave adds
    less), while a basin of the base's own undulation keeps deepening as the larger scales
    leave more of the undulation's long wavelengths to the heights (stela_wide's roughness:
    61 % of its variance at a 50 mm wavelength). NaN (a height not computed) never counts.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        g1 = np.log(np.maximum(b, 1e-300) / np.maximum(a, 1e-300))
        g2 = np.log(np.maximum(c, 1e-300) / np.maximum(b, 1e-300))
        return (g1 > 0) & (g2 > g1 + PLATEAU_ACCEL_MARGIN)


def _group_median(group, values, n) -> np.ndarray:
    """The median of ``values`` per group ``0..n-1`` (as :func:`numpy.median`; 0 when empty)."""
    order = np.lexsort((values, group))
    v = np.asarray(values, dtype=np.float64)[order]
    counts = np.bincount(group, minlength=n)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    out = np.zeros(n)
    lo = start[has] + (counts[has] - 1) // 2
    hi = start[has] + counts[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def _pool_from(pool: dict, cache: dict, ladder) -> None:
    """Add the grids and unexcluded sums of a :func:`base_normals` cache to ``pool`` by scale."""
    for i, sc in enumerate(ladder):
        if ("grid", i) in cache:
            pool[round(float(sc), 9)] = (cache[("grid", i)], cache.get(("full", i)))


def _plateau_regions(s: _Surface, b: _Base, o: _Options, fit: _Fit, grown, side, prog,
                     ahead=None):
    """Wide shallow relief that no seed reached: the candidates whose height is the base's choice.

    A flat-bottomed carving as wide as the base scale (1.0-1.1 mm deep, 40 mm wide at
    sigma_B = 58 mm on stela_wide) stays in pass 2's base when pass 1 missed it, and reads at
    0.3-0.7 of its depth, under any seed level on a rough stone. The candidates: the connected
    parts beyond :data:`PLATEAU_CAND_K` base scatters on the relief's side, outside the grown
    relief (dilated by 2 rings; on a block, the face of most area), of pass 2's heights and of
    those over the bases of :data:`PLATEAU_SEARCH` times every vertex's scale (next to a hole
    the adaptive scale falls to d / 2 and the base follows a wide floor more), of at least
    :data:`PLATEAU_AREA` of the kernel's support ``2 pi sigma_B^2`` and
    :data:`PLATEAU_MIN_COUNT` vertices, where the base's curvature allows the largest test
    scale (``R_B / 3``, pass 1's rule). They are left out of the base (dilated as pass 2's
    exclusion) at 1 and :data:`PLATEAU_SCALES` times every scale: a carving's height reaches
    its depth once left out and stays there as the scale grows (a plateau), while a basin of
    the base's own undulation keeps deepening. A candidate is kept at the smallest scale
    (:func:`_plateau_first`) from which its median height holds within :data:`PLATEAU_TOL` at
    every larger scale, if it is beyond :data:`PLATEAU_K` scatters there and that scale times
    its vertices' scale is at most sigma_B. At each scale only the candidates that can still be
    kept are computed (:func:`_plateau_open`; the others' heights are recorded as None), and
    near them only when they and the local level's reach around them hold at most
    :data:`PLATEAU_LOCAL_SHARE` of the mesh (:func:`_plateau_local`; ``local_vertices`` in the
    record: the vertices integrated per scale, None for the whole mesh).

    Returns ``(mask or None, scale factors or None, record)``: the kept candidates, each
    vertex's factor for the third base (a kept plateau's scale over it and pass 2's exclusion
    margin, 1 elsewhere; None when all are 1), and the record
    (``relief_info["hysteresis"]["plateaus"]``: candidates, testable, kept, their areas in
    mm², median heights in scatters per scale, kept flags, plateau scales, the scatter, the
    vertices integrated per scale).
    """
    sgn = 1.0 if side == "raised" else -1.0
    pool: dict = {}
    if ahead is not None:
        # the search bases begun beside the first growth (:func:`_plateau_ahead`): their
        # thread is done before anything else here reads the grids
        pool, ahead = ahead
        for _, f in ahead.values():
            f.result()
    h = fit.h
    base = ~dilate(grown, s.W, 2)
    face = np.ones(s.n, dtype=bool)
    if b.patches is not None:
        face = np.zeros(s.n, dtype=bool)
        face[b.patches[_largest(b.patches, s.areas)]] = True
    sb = base_scatter(h[face], (base & face)[face])
    rec: dict = {"ran": True, "candidates": 0, "kept": 0}
    if sb <= 0 or b.pass2 is None:
        return None, None, rec
    cand = sgn * h > PLATEAU_CAND_K * sb
    ex2 = b.pass2["exclude"]
    for k in PLATEAU_SEARCH:
        # the candidates as a larger base sees them too (next to a hole the adaptive scale
        # falls to d/2 and pass 2's base follows a wide carving's floor)
        hk = _plateau_heights(s, b, o, ex2, k, pool, h, prog, ahead=ahead)
        cand |= sgn * hk > PLATEAU_CAND_K * base_scatter(hk[face], (base & face)[face])
    cand &= base & face
    idx = np.flatnonzero(cand)
    if not len(idx):
        return None, None, rec
    nl, lab = csgraph.connected_components(s.W[idx][:, idx], directed=False)
    area = np.bincount(lab, weights=s.areas[idx], minlength=nl)
    count = np.bincount(lab, minlength=nl)
    big = (area >= PLATEAU_AREA * 2.0 * np.pi * o.base_scale ** 2) & (count >= PLATEAU_MIN_COUNT)
    rec["candidates"] = int(big.sum())
    scale_med = _group_median(lab, b.scales[idx], nl)
    if b.curvature_cap is not None:
        # the larger bases only where the base's curvature allows them (sigma <= R_B / 3, the
        # rule of pass 1): on a rounded stone every dip deepens as the base cuts the curve
        room = _group_median(lab, b.curvature_cap[idx] / np.maximum(b.scales[idx], 1e-300), nl)
        big &= room >= max(PLATEAU_SCALES)
    big = np.flatnonzero(big)
    rec["testable"] = int(len(big))
    if not len(big):
        return None, None, rec
    on = np.zeros(s.n, dtype=bool)
    keep_lab = np.zeros(nl, dtype=bool)
    keep_lab[big] = True
    on[idx[keep_lab[lab]]] = True
    excl = b.pass2["exclude"] | dilate(on, s.W, _exclusion_rings(s, o))
    ks = np.array((1.0,) + tuple(PLATEAU_SCALES))
    M = np.full((len(ks), len(big)), np.nan)
    local = []
    test_ahead: dict = {}
    for j, k in enumerate(ks):
        # only the candidates that can still be kept (the others' heights are spared)
        todo = _plateau_open(M, ks, j, scale_med[big], b.ladder[0])
        if not todo.any():
            break
        keep_lab[:] = False
        keep_lab[big[todo]] = True
        on_j = np.zeros(s.n, dtype=bool)
        on_j[idx[keep_lab[lab]]] = True
        got = (_plateau_local(s, b, o, excl, float(k), on_j, pool, h, fit.nB, prog)
               if PLATEAU_LOCAL else None)
        if got is None:
            start = None
            if (PLATEAU_TEST_AHEAD and j == 0 and len(ks) > 1
                    and s.n >= PLATEAU_AHEAD_VERTICES):
                def start():
                    test_ahead.update(_test_ahead(s, b, excl, ks[1:], pool))
            hk = _plateau_heights(s, b, o, excl, float(k), pool, h, prog, ahead=test_ahead,
                                  then=start)
            local.append(None)
        else:
            hk, nv = got
            local.append(nv)
        sel = keep_lab[lab]
        med = _group_median(lab[sel], sgn * hk[idx[sel]], nl)
        M[j, todo] = med[big[todo]] / sb
    _drop_ahead(test_ahead)
    first = _plateau_first(M, ks, scale_med[big], b.ladder[0])
    ok = first >= 0
    factor = np.where(ok, ks[np.maximum(first, 0)], 1.0)
    rec.update(kept=int(ok.sum()), area_mm2=[float(a) for a in area[big]],
               heights_in_scatters=[[None if np.isnan(x) else float(x) for x in col]
                                    for col in M.T],
               scales=[float(k) for k in ks], kept_candidates=[bool(x) for x in ok],
               plateau_scale=[float(f) if k else None for f, k in zip(factor, ok, strict=True)],
               scatter_mm=float(sb), local_vertices=local)
    if not ok.any():
        return None, None, rec
    keep_lab[:] = False
    keep_lab[big[ok]] = True
    out = np.zeros(s.n, dtype=bool)
    out[idx[keep_lab[lab]]] = True
    # each kept plateau's base at its own scale, over it and pass 2's exclusion margin
    up = np.ones(s.n)
    rings = _exclusion_rings(s, o)
    for f in np.unique(factor[ok]):
        if f > 1.0:
            lab_f = np.zeros(nl, dtype=bool)
            lab_f[big[ok & (factor == f)]] = True
            m = np.zeros(s.n, dtype=bool)
            m[idx[lab_f[lab]]] = True
            m = dilate(m, s.W, rings)
            up[m] = np.maximum(up[m], f)
    return out, (up if (up > 1.0).any() else None), rec


#: the third base leaves out all of the grown relief of found carvings (True), or only its
#: parts beyond pass 2's exclusion that weigh :data:`GROWN_WEIGHT` (False: the rims the growth
#: adds around every carving tilt the normals less than the base's noise, and leaving them
#: out would make the third base's reach the whole surface, :func:`_third_base`)
THIRD_ALL_GROWN = False
#: each region's height uncertainty measured on the scan (:func:`_height_uncertainty`)
HEIGHT_UNCERTAINTY = True
#: the third base computed near what it adds to the exclusion only (:func:`_third_base`);
#: False: a full pass (:func:`_refine`)
THIRD_LOCAL = True


def _third_base(s: _Surface, b: _Base, o: _Options, fit: _Fit, wide, prog, rescaled=None):
    """Pass 2 again with ``wide`` left out of the base normals too, computed near it only.

    Pass 2 left ``excl2``, its relief of pass 1 dilated by ``r = max(2 l, sigma_B / 4)``,
    out of the normal sums; this pass leaves out ``excl3 = excl2 | dilate(wide, r)``.
    The base normals are Gaussian sums truncated at 4 sigma on a voxel grid: a vertex's
    normal can change only when it lies within the grid's reach of ``X = excl3 & ~excl2``
    (per axis ``(int(4 sg + 0.5) + 1)`` voxels, per ladder scale it blends) or one edge from
    such a vertex (the support's shift, :func:`~stelaevis.relief.base.normals_reach`). Only
    those normals are computed (the same sums as the full pass, the grids and full sums of
    pass 2 reused); the others are pass 2's, term by term. The heights are integrated over
    the whole mesh from pass 2's integrated heights (the right-hand side differs on the edges
    of the changed normals only: a few preconditioned iterations with pass 2's hierarchy);
    references and split as in pass 2 (:func:`_referenced`). After a block's creases moved
    (:func:`_claim_across_creases`: the plain sums and the integration's edges changed) or
    with :data:`THIRD_LOCAL` off, the full pass (:func:`_refine`).

    Returns ``(fit, record)``: the record says whether the pass was local and over how many
    vertices its normals were computed (``relief_info["hysteresis"]["third_base"]``).
    """
    if b.pass2 is None or not THIRD_LOCAL:
        fit2 = _refine(s, b, o, replace(fit, mask=b.first | wide), prog)
        return fit2, {"ran": True, "local": False, "vertices": s.n}
    ex2 = b.pass2["exclude"]
    excl = ex2 | dilate(wide, s.W, _exclusion_rings(s, o))
    changed = excl & ~ex2
    Er = b.Ei if RECENTRE else None
    rows = normals_reach(changed, b.ladder, b.scales, b.ncache, Er)
    if rescaled is not None:
        # vertices whose own scale changed (a plateau's, :func:`_plateau_regions`), and one
        # ring (the support's shift and the normals' derivative)
        rows = rows | dilate(rescaled, s.W, 1)
    nB = base_normals(s.Vc, s.vn, b.vw, b.scales, b.ladder, exclude=excl, cache=b.ncache,
                      check=prog.check, recentre=Er, rows=rows, prev=fit.nB, **b.bkw)
    h, sinfo = integrate_heights(s.Vc, b.Ei, nB, s.areas, x0=b.pass2["h"], solver=o.solver,
                                 cache=b.scache, check=prog.check)
    fit2 = _referenced(s, b, o, nB, h, sinfo, excl, prog)
    return fit2, {"ran": True, "local": True, "vertices": int(rows.sum()),
                  "excluded_vertices_added": int(changed.sum()),
                  "integration_iterations": sinfo.get("iterations")}


class _CheckOnly:
    """The progress of an extra pass: cancel checks only (no steps of its own)."""

    def __init__(self, prog):
        self._prog = prog

    def check(self):
        """Ask the caller's progress whether to go on."""
        if self._prog is not None:
            self._prog.check()

    def advance(self, n: int = 1):
        """Nothing to count."""


#: after the base residual a region keeps its seeds only where they cover min_area in all
#: (:func:`_seeded_regions`; issue 14, rock_panel)
SEED_AREA = True
#: each noise-limited region's outline carried one ring down its wall (:func:`extend_walls`)
WALL_EXTENSION = True


def _grow(s: _Surface, b: _Base, o: _Options, fit: _Fit, seeds, side, rcache=None,
          plateaus=None):
    """Seeds grown by hysteresis, over a base level taken without the relief.

    1. growth into the vertices beyond ``3 s_b`` (:func:`hysteresis_split`);
    2. (``local_reference``, two passes) the local base level again without the grown relief,
       growth again;
    3. the base's residual undulation (a membrane fitted to the heights outside the dilated
       relief at :data:`RESIDUAL_EDGES` mean edges, :func:`base_residual`) subtracted: the
       roughness of the uncarved surface at wavelengths the base scale leaves in the heights
       no longer sets ``s_b``; the seeds are then the vertices of the relief found so far
       beyond ``SEED_K s_b`` (no new regions; only in the regions where those seeds cover
       ``min_area`` in all, :func:`_seeded_regions`) and the growth is repeated;
    4. each region cut at :data:`REGION_FRACTION` of its own height
       (:func:`trim_to_fraction`);
    5. each noise-limited region's outline carried one ring down its own wall
       (:func:`extend_walls`, recorded as ``info["wall_extension"]``).

    ``plateaus`` (bool, N): seeds kept by the plateau test (:func:`_plateau_regions`); a
    region seeded by them alone keeps its seeds after the base residual only where those
    cover :data:`PLATEAU_SEED_SHARE` of its area.

    ``rcache`` (a dict) keeps the membrane's solver and solution for a later growth on the
    same surface (after the third base, :func:`_third_base`): that membrane starts from this
    one, preconditioned by its hierarchy (see :func:`~stelaevis.relief.heights.base_residual`).

    Returns ``(h, mask, info, seeds)``.
    """
    h = fit.h
    # the growth stays on its face: it does not cross a block's creases (a side without
    # relief of its own has a tiny scatter, and the front's relief would spill onto it)
    Wg = adjacency(b.Ei, s.n) if b.crease.any() else s.W
    mask, hinfo = hysteresis_split(h, seeds, side, Wg, b.patches, base=~dilate(seeds, s.W, 2))
    if o.local_reference and o.two_pass:
        h = local_rereference(s.Vc, fit.nB, h, s.areas, ~dilate(mask, s.W, 2), o.base_scale,
                              b.ncache, recentre=_level_edges(b), **b.bkw)
        seeds = seeds & (h > 0 if side == "raised" else h < 0)
        mask, hinfo = hysteresis_split(h, seeds, side, Wg, b.patches,
                                       base=~dilate(mask, s.W, 2))
    if RESIDUAL_EDGES > 0 and mask.any():
        sgn = 1.0 if side == "raised" else -1.0
        # the membrane's heights and graph, for the regions' height uncertainty (the last
        # growth's are the final ones: :func:`_height_uncertainty`)
        b.grow_inputs = (h, Wg)
        base = ~dilate(mask, s.W, 2)
        hr = h - base_residual(h, base, b.Ei, RESIDUAL_EDGES * s.ell, s.ell, solver=o.solver,
                               cache=rcache, W=Wg, amg=b.scache.get("amg"))
        strict = np.zeros(s.n, dtype=bool)
        post = []
        for idx in [np.arange(s.n)] if b.patches is None else b.patches:
            sb = base_scatter(hr[idx], base[idx])
            strict[idx] = sgn * hr[idx] > SEED_K * sb
            if mask[idx].any():
                post.append(SEED_K * sb)
        # the seeds: the relief found so far, where it stands beyond SEED_K s_b of the new
        # heights. No new regions: what the membrane leaves beyond that level outside the
        # relief found is mostly narrower than the membrane, a sharp edge of the base (a
        # bowl's rim) or a noise spike
        new_seeds = mask & strict
        dropped = 0
        if SEED_AREA:
            new_seeds, dropped = _seeded_regions(
                mask, new_seeds, Wg, s.areas, max(o.min_area, 3.0 * float(s.areas.mean())),
                weak=None if plateaus is None else (seeds & ~plateaus, PLATEAU_SEED_SHARE))
        if new_seeds.any():
            # (else no seed stands out of the new scatter: the relief found so far is kept)
            pre = hinfo["detection_limit_mm"]
            h, seeds = hr, new_seeds
            mask, hinfo = hysteresis_split(h, seeds, side, Wg, b.patches, base=base,
                                           k_seed=np.inf)
            hinfo["detection_limit_mm"] = max([pre or 0.0] + post)
            hinfo["regions_seeds_under_min_area"] = dropped
    mask = _above_main_limit(h, mask, b.patches, s.areas, side, hinfo)
    mask = trim_to_fraction(h, mask, seeds, side, Wg, REGION_FRACTION)
    if WALL_EXTENSION:
        sb = np.full(s.n, float(hinfo["base_scatter_mm"][0]))
        if b.patches is not None:
            for idx, v in zip(b.patches, hinfo["base_scatter_mm"], strict=True):
                sb[idx] = v
        mask, hinfo["wall_extension"] = extend_walls(h, mask, side, Wg, s.Vc, sb)
    return h, mask, hinfo, seeds


def _seeded_regions(mask, seeds, W, areas, need, weak=None):
    """The seeds of the regions of ``mask`` whose seeds cover at least ``need`` (mm²) in all.

    ``weak = (strong, share)``: a region holding no vertex of ``strong`` (the mixture's seeds:
    a region seeded by the plateau test alone) keeps its seeds only when they also cover
    ``share`` of its area.

    Returns ``(seeds, number of regions whose seeds were dropped)``.

    After the base residual a region stands out of the new scatter only where its seeds do as
    a body, over ``min_area`` as the noise seeds must: a roughness dip grown onto the relief
    before the residual keeps one to five vertices beyond the seed level, a carved figure of
    pecked dots (each pit its own few seeds) tens.
    """
    idx = np.flatnonzero(mask)
    if not len(idx):
        return seeds, 0
    nl, lab = csgraph.connected_components(W[idx][:, idx], directed=False)
    got = np.bincount(lab, weights=areas[idx] * seeds[idx], minlength=nl)
    ok = got >= need
    if weak is not None:
        strong, share = weak
        held = np.bincount(lab, weights=strong[idx].astype(np.float64), minlength=nl) > 0
        ok &= held | (got >= share * np.bincount(lab, weights=areas[idx], minlength=nl))
    out = np.zeros(len(mask), dtype=bool)
    out[idx] = seeds[idx] & ok[lab]
    return out, int(((got > 0) & ~ok).sum())


def _noise_pass(s: _Surface, b: _Base, o: _Options, fit: _Fit, grown, seeds, side, prog,
                k=SEED_K):
    """The second pass of a noise-seeded cut: the pass-1 base followed the carvings in.

    The relief grown from the noise seeds over the pass-1 heights is left out of the base
    normals as the mixture's relief is in :func:`_refine`; on the new heights the seeds are the
    mixture's relief if it now separates on the relief's side, else the noise seeds again
    (beyond ``k`` scatters of the base outside the grown relief: the level the noise seeds
    took, :func:`_noise_seeds`). Returns ``(fit, seeds)``.
    """
    fit2 = _refine(s, b, o, replace(fit, mask=grown), prog or _NoProgress())
    sgn = 1.0 if side == "raised" else -1.0
    if fit2.mask is not None and fit2.mask.any() and fit2.kind == side:
        return replace(fit2, mask=None, kind=side), fit2.mask
    sb = base_scatter(fit2.h, ~dilate(grown, s.W, 2))
    new = clean_regions(sgn * fit2.h > k * sb, s.W, s.areas,
                        max(o.min_area, 3.0 * float(s.areas.mean())))
    if not new.any():
        new = seeds & (sgn * fit2.h > 0)
    return replace(fit2, mask=None, kind=side), new


class _NoProgress:
    """A stand-in progress for the optional extra pass (no step of its own)."""

    def check(self):
        """Nothing to check."""

    def advance(self, n: int = 1):
        """Nothing to count."""


def _above_main_limit(h, mask, patches, areas, side, hinfo):
    """The grown relief of a block's other faces, cut at the main face's detection limit.

    The loose level of a clean, modelled side is a few thousandths of a mm (its own scatter):
    the growth there would take its ripple for relief. No face detects below the main face's
    (the face with the largest relief area) loose level: the scan's noise and roughness are
    the same all round (the main face: the largest, see :func:`faces_with_relief`).
    """
    if patches is None or not mask.any():
        return mask
    lim = hinfo["loose_mm"][_largest(patches, areas)]
    sgn = 1.0 if side == "raised" else -1.0
    out = mask.copy()
    for idx, lv in zip(patches, hinfo["loose_mm"], strict=True):
        if lv < lim:
            out[idx] &= sgn * h[idx] > lim
    return out


#: the noise seeds' ladder (:func:`_noise_seeds`): when no region covers ``min_area`` beyond
#: ``SEED_K`` scatters, the level descends by this step ...
SEED_STEP = 0.5
#: ... down to this many scatters at the lowest (or the Gaussian level whose tail area is
#: ``min_area``, :func:`_noise_seeds`, if higher). On the family's rough panel with its carvings
#: left out (``family.build("rock_panel", carved=False)``, open and with holes, both base
#: scales the cut is tried at) the largest connected region beyond 4 scatters covers
#: 38.6 mm^2, over ``min_area`` (23.7 mm^2): a false seed; beyond 4.5 at most 4.9 mm^2
SEED_FLOOR = 4.5


def _largest_region(cand, W, areas):
    """The area (mm^2) of the largest connected region of ``cand``."""
    idx = np.flatnonzero(cand)
    if not len(idx):
        return 0.0
    _, lab = csgraph.connected_components(W[idx][:, idx], directed=False)
    return float(np.bincount(lab, weights=areas[idx]).max())


def _noise_seeds(s: _Surface, o: _Options, h):
    """Seeds beyond ``k`` robust scatters of all heights, on the side with more area.

    ``k`` is :data:`SEED_K` where a region covers ``min_area`` (at least 3 vertex areas) there;
    else the first level of the ladder ``SEED_K - SEED_STEP``, ... where a region on one side
    covers it while none on the other side does (relief is one-sided, the base's roughness
    two-sided: a level where both sides cover ``min_area`` is within the roughness's reach),
    down to ``max(SEED_FLOOR, z)``, ``z`` the level beyond which a Gaussian scatter's tail
    holds ``min_area`` of the surface's area in all (so not even all of it in one region
    could seed). A relief hanging on one patch just over ``min_area`` at ``SEED_K`` no longer
    vanishes when a little noise shrinks the patch: the next level seeds it. The ladder only
    with ``o.seed_ladder``: it is off in a first pipeline that a retry at another scale may
    follow (:func:`extract_relief`), so the strict level is tried at every scale first (on the
    holed rock panel the ladder at the first scale, 32 mm, preempted the retry at 16 mm).

    Returns ``(seeds, kind, record)``, or ``(None, kind, record)`` when no level seeds (a plane
    or an uncarved rough surface): ``record`` (``relief_info["hysteresis"]["noise_seeds"]``)
    gives the level used (``level_k``, ``level_mm``), the ladder's floor and the seeds' area.
    """
    sb = base_scatter(h, np.ones(len(h), dtype=bool))
    need = max(o.min_area, 3.0 * float(s.areas.mean()))
    tail = need / max(float(s.areas.sum()), need)
    floor = max(SEED_FLOOR, float(-special.ndtri(min(tail, 0.5))))
    rec = {"level_k": None, "level_mm": None, "floor_k": floor, "base_scatter_mm": sb,
           "seed_area_mm2": 0.0, "ladder": bool(o.seed_ladder)}
    if sb <= 0:
        return None, o.mode, rec
    sides = [kd for kd in ("raised", "sunken") if o.mode == "auto" or kd == o.mode]
    ladder = [SEED_K]
    while o.seed_ladder and ladder[-1] - SEED_STEP >= floor - 1e-9:
        ladder.append(ladder[-1] - SEED_STEP)
    for k in ladder:
        cands = {"raised": h > k * sb, "sunken": h < -k * sb}
        best = (None, o.mode, 0.0)
        for kind in sides:
            cand = clean_regions(cands[kind], s.W, s.areas, need)
            a = float(s.areas[cand].sum())
            if a > best[2]:
                best = (cand, kind, a)
        if best[2] <= 0:
            continue
        if k < SEED_K:
            other = "sunken" if best[1] == "raised" else "raised"
            if _largest_region(cands[other], s.W, s.areas) >= need:
                # both sides reach min_area: the roughness's level, not the relief's
                break
        rec.update(level_k=float(k), level_mm=float(k * sb), seed_area_mm2=best[2])
        return best[0], best[1], rec
    return None, o.mode, rec


def _final_mask(s: _Surface, b: _Base, o: _Options, fit: _Fit):
    """Step 5.

    Small regions removed, small holes filled; (``method="hysteresis"``) the base's residual
    undulation fitted just outside the final relief taken out of the heights
    (:data:`~stelaevis.relief.threshold.FINAL_RESIDUAL_RINGS`,
    :data:`~stelaevis.relief.threshold.FINAL_RESIDUAL_EDGES`); heights re-referenced to the
    median of the base of each connected part, the threshold moved with them; regions numbered.
    Returns ``(h, mask, region, tau)``.
    """
    mask = fit.mask if fit.mask is not None else np.zeros(s.n, dtype=bool)
    mask = clean_regions(mask, s.W, s.areas, o.min_area)
    region = label_regions(mask, s.W)
    # the regions' height uncertainty needs the final regions only: begun beside the final
    # membrane (:func:`_height_uncertainty` collects it)
    b.uncertainty = _start_uncertainty(s, b, o, mask, region)
    h = fit.h
    if (o.method == "hysteresis" and FINAL_RESIDUAL_EDGES > 0 and mask.any()
            and (~mask).any()):
        # the heights over the final relief: the base's residual undulation fitted just
        # outside it (the mask is final now, so closer than the growth's membrane)
        base = ~dilate(mask, s.W, FINAL_RESIDUAL_RINGS)
        if base.any():
            h = h - base_residual(h, base, b.Ei, FINAL_RESIDUAL_EDGES * s.ell, s.ell,
                                  solver=o.solver, W=None if b.crease.any() else s.W,
                                  amg=b.scache.get("amg"))
    shift = 0.0
    if mask.any() and (~mask).any():
        h_before = h
        h = rereference(h, b.comp, b.ncomp, ~mask)
        shift = float(np.median(h_before - h))
    tau = fit.gm["tau"] if mask.any() else None
    if tau is not None and mask.any() and (~mask).any():
        tau = tau - shift
    return h, mask, region, tau


def _annotated(mesh, o: _Options, s: _Surface, b: _Base, fit: _Fit, h, mask, region, tau,
               table, chosen=None):
    """The output.

    A copy of ``mesh`` with the point arrays, ``relief_info``, ``relief_table`` and the provenance
    entry.
    """
    out = mesh.copy(deep=True)
    out.point_data[names.RELIEF_HEIGHT] = h
    out.point_data[names.RELIEF_MASK] = mask.astype(np.uint8)
    out.point_data[names.RELIEF_REGION] = region.astype(np.int32)
    info = {
        "kind": fit.kind, "threshold_mm": tau, "mixture": fit.gm, "covariance": fit.covariance,
        "patches": 1 if b.patches is None else len(b.patches), "base_scale_mm": o.base_scale,
        "crease_scale_mm": o.base_scale if o.crease_scale is None else o.crease_scale,
        "ladder_mm": b.ladder, "passes": fit.passes, "min_area_mm2": o.min_area,
        "mean_edge_mm": s.ell, "solver": fit.sinfo, "regions": len(table),
        "relief_area_mm2": float(sum(row["area_mm2"] for row in table)),
        "chosen": chosen or {}, "method": o.method,
        "hysteresis": fit.hysteresis,
        "detection_limit_mm": (fit.hysteresis or {}).get("detection_limit_mm"),
    }
    names.write_json(out, INFO_KEY, info, default=provenance._json_default)
    names.write_json(out, TABLE_KEY, table, default=provenance._json_default)
    params = {"base_scale": o.base_scale, "mode": o.mode, "min_area": o.min_area,
              "two_pass": bool(o.two_pass), "adaptive": bool(o.adaptive),
              "covariance": o.covariance, "local_reference": bool(o.local_reference),
              "crease_angle": o.crease_angle, "solver": o.solver, "seed": o.seed,
              "method": o.method, "third_pass": bool(o.third_pass),
              "plateaus": bool(o.plateaus)}
    provenance.stamp(out, "extract_relief", params, source_mesh=mesh,
                     outputs=[names.RELIEF_HEIGHT, names.RELIEF_MASK, names.RELIEF_REGION])
    return out


def _scale_face(mask, b: _Base, block: bool) -> np.ndarray:
    """The relief on the surface that chose the base scale: all of it, or a block's largest face.

    On a closed block (``block``: faces between creases and no open edge; the face of most
    vertices, as in :func:`_auto_scale`: the scanned, carved one) the face's relief counts only
    where its own pass-1 mixture found some: an open scan of the face that finds nothing in
    pass 1 stops there, while on the block the other faces' relief takes it into pass 2. An
    open mesh with creases (a scanned bowl whose birds are not on its largest part) keeps all
    of its relief.
    """
    if b.patches is None or not block:
        return mask
    idx = max(b.patches, key=len)
    first = np.zeros(len(mask), dtype=bool) if b.first is None else b.first
    return mask[idx] & first[idx].any()


def _pipeline(s: _Surface, o: _Options, prog: Progress):
    """Steps 0-5 at one base scale: ``(base, fit, h, mask, region, tau, table)``."""
    s.Vc = s.vn = s.W = None
    b = _set_up_base(s, o)                                      # step 0: scales, creases
    prog.advance()
    fit = _detect(s, b, o, prog)                                # pass 1: steps 1-3
    b.first = fit.mask
    if o.two_pass and fit.mask is not None and fit.mask.any():
        fit = _refine(s, b, o, fit, prog)                       # pass 2: step 4
    fit = _claim_across_creases(s, b, fit)                      # relief over a block's edge
    if o.method == "hysteresis":
        fit = _hysteresis(s, b, o, fit, prog)                   # strict seeds, loose growth
    else:
        fit = _choose_covariance(s, b, o, fit)                  # tied or full mixture
    h, mask, region, tau = _final_mask(s, b, o, fit)            # step 5: regions
    table = region_table(s.V, s.F, h, s.areas, region, fit.kind, tau,
                         face_areas=s.face_areas)
    rec = _height_uncertainty(b, table)
    if fit.hysteresis is not None:
        fit.hysteresis["height_uncertainty"] = rec
    return b, fit, h, mask, region, tau, table


def _start_uncertainty(s: _Surface, b: _Base, o: _Options, mask, region):
    """The future of :func:`~stelaevis.relief.uncertainty.height_uncertainty`, or None.

    It runs in a thread of its own (local direct solves, k-d trees, a Dijkstra over the
    relief) while the main thread fits the final membrane; the same figures as in line.
    """
    got = b.grow_inputs
    if (not HEIGHT_UNCERTAINTY or got is None or o.method != "hysteresis" or not mask.any()
            or mask.all()):
        return None
    from concurrent.futures import ThreadPoolExecutor

    h_grow, Wg = got
    border = np.zeros(s.n, dtype=bool)
    border[s.E[s.ecount == 1].ravel()] = True
    ex = ThreadPoolExecutor(1)
    fut = ex.submit(height_uncertainty, s.V, Wg, b.Ei, h_grow, mask, region, s.ell,
                    grow_rings=2, grow_length=RESIDUAL_EDGES * s.ell,
                    final_rings=FINAL_RESIDUAL_RINGS,
                    final_length=FINAL_RESIDUAL_EDGES * s.ell, border=border,
                    patches=b.patches, seed=o.seed)
    ex.shutdown(wait=False)
    return fut


def _height_uncertainty(b: _Base, table) -> dict | None:
    """Each region's ``height_uncertainty_mm`` in ``table`` (:mod:`stelaevis.relief.uncertainty`).

    The median absolute height that filling a disc of the region's half-width from its
    surroundings leaves on the uncarved surface, by the growth's and the final membranes;
    None where the base has no room for such a disc (or no growth membrane ran). Returns
    the record, or None.
    """
    fut, b.uncertainty = b.uncertainty, None
    per, rec = fut.result() if fut is not None else ([None] * len(table), None)
    for row, u in zip(table, per, strict=True):
        row["height_uncertainty_mm"] = u
    return rec


# ----------------------------------------------------------------------------- public API

def extract_relief(
    mesh: pv.PolyData,
    *,
    base_scale: float | None = None,
    mode: str = "auto",
    min_area: float | None = None,
    two_pass: bool = True,
    adaptive: bool = True,
    covariance: str = "auto",
    local_reference: bool = True,
    crease_angle: float | None = 30.0,
    solver: str = "auto",
    seed: int = 0,
    method: str = "hysteresis",
    third_pass: bool = True,
    plateaus: bool = True,
    progress_bar: bool = False,
    progress: Callable[[float, str], bool | None] | None = None,
) -> pv.PolyData:
    """Separate relief from base: heights over the base and a two-Gaussian relief mask.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle surface in mm (open meshes with holes and no base are fine).
    base_scale : float, optional
        Gaussian scale sigma_B of the base normals, mm; at least the half-width of the widest
        relief element (a 20 mm letter: 8-10 mm). Default (None): chosen from the data by a
        scale-space of the relief height, the scale beyond which the relief no longer changes
        (:func:`~stelaevis.relief.scale.auto_base_scale`); the choice, its ladder and change
        ratios are recorded in ``relief_info["chosen"]``. A given value is used as is.
    mode : {"auto", "raised", "sunken"}
        Relief above the base (raised), below it (sunken, carved/incised), or detected: the
        lighter mixture component is the relief.
    min_area : float, optional
        Regions smaller than this (mm^2) are removed, and base islands smaller than it inside
        relief are filled. Default (None): a disc of radius 1.5 mean edges, ``pi (1.5 l)^2``
        (recorded in ``relief_info["min_area_mm2"]``).
    two_pass : bool
        Recompute the base normals with the pass-1 relief (dilated by 2 rings) left out: heights
        are then much closer to the truth (§B5: 0.92 instead of 0.50 of the height at 8 mm).
    adaptive : bool
        Per-vertex scale ``sigma = clip(min(sigma_B, d_border / 2, R_B / 3), sigma_B / 4,
        sigma_B)`` (``d_border`` distance to an open edge, ``R_B`` radius of curvature of the
        pass-1 base normals); False uses ``sigma_B`` everywhere.
    covariance : {"auto", "tied", "full"}
        Variances of the two mixture components. "tied" (one shared variance; the crossing is
        then the mid-point shifted by ``s^2 ln(pi_b / pi_r) / (mu_r - mu_b)``) puts the border
        of a relief with a clean plateau at mid-height (20 mm square: 2 % area error). "full"
        (two variances) puts it where the base's own scatter ends: better for carvings of many
        depths on a rough surface (stela engravings), but on a noise-free base it drops to the
        noise floor and takes in the whole foot of the walls. "auto" (default) takes "full" only
        when the heights the tied split calls relief spread widely:
        ``(P90 - P10) / P50`` of ``|h|`` over them above 0.75. One relief level (a plateau or
        a groove, walls included) gives 0.3-0.67 (raised squares of 6-20 mm, raised letters,
        a V-groove); carvings of many depths give more (the sample stela's 1-4 mm carvings:
        0.83). BIC cannot choose: it always favours the extra variance. The choice is in
        ``relief_info``.
    local_reference : bool
        In pass 2, subtract the local base level (Gaussian mean of the heights over base
        vertices at ``base_scale``): removes slow drift and the level steps between faces of
        closed objects joined by sharp edges.
    crease_angle : float or None
        Sharp edges (degrees, default 30): the vertices are put in six buckets by their normal
        smoothed at ``base_scale``; two buckets whose one-bucket base normals differ by more
        than this across the mesh edges joining them are split by a crease (the front and
        sides of a squared block). Across a crease the normals are not smoothed together,
        the height integration is cut (each face gets its own base level), the crease counts
        as an open border for the adaptive scale, and each face gets its own mixture. A smooth
        surface turning across buckets (a cylinder) has no crease. None: no crease test.
    solver : {"auto", "amg", "direct", "cg"}
        Linear solver of the height integration (see :func:`integrate_heights`).
    seed : int
        Seed of the area-weighted resampling fed to the mixture.
    method : {"hysteresis", "mixture"}
        The final cut. "hysteresis" (default): the tied mixture's relief seeds a region that
        grows into every connected vertex beyond ``3 s_b`` on the relief's side, ``s_b`` the
        robust scatter of the base's own heights (per face of a block); the base's residual
        undulation (a membrane over the heights outside the relief) is then subtracted, the
        seeds kept beyond ``6 s_b`` and the growth repeated, and each region is cut at 1/8 of
        its own height. The seed level ``6 s_b`` is the detection limit reported in
        ``relief_info["detection_limit_mm"]`` (the outline's level ``3 s_b`` in
        ``relief_info["hysteresis"]["loose_limit_mm"]``). "mixture": the D.o.R. two-Gaussian
        cut alone (``covariance`` then chooses tied or full), kept for comparison.
    third_pass : bool
        With the hysteresis cut and two passes: where the grown relief reaches beyond what pass
        2 left out of the base (the middle of a carving as wide as the base scale, which pass 1
        saw too shallow, above all next to a hole, which takes uncarved support away), it is
        left out of a third base, computed near what it changes only, before the final growth
        (the holed stela_wavy: IoU 0.857 -> 0.927, median height error 0.170 -> 0.146 mm;
        near its holes 0.83 -> 0.11 mm). Recorded in ``relief_info["hysteresis"]["third_base"]``.
        False saves its cost: about 1.4x the time on a 1 M vertex stela whose carvings cover
        the face.
    plateaus : bool
        With the third pass: wide shallow relief that no seed reached is tested at larger
        base scales (:func:`_plateau_regions`): the candidates whose height, left out of the
        base, holds from some scale (at most sigma_B) on as the scale doubles (a
        flat-bottomed carving, not the stone's own undulation) are left out of the third base
        at that scale and seed the final growth (stela_wide's 1.0-1.1 mm flat areas: IoU
        0.793 / 0.792 / 0.794 -> 0.909 / 0.870 / 0.906 open / holes / closed); recorded in
        ``relief_info["hysteresis"]["plateaus"]``. On by default since 0.3.9: every tested
        scale is a further base, computed near the candidates only where they and their local
        level's reach hold at most :data:`PLATEAU_LOCAL_SHARE` of the mesh, else over the
        whole mesh; on the 1 M vertex bench stela (119 candidates spread over its face, 1
        kept) it adds about 6-7 s (0.3.9, AMD EPYC 2 cores, quiet: 29.4-29.6 s wall against
        22.0-23.7 s without). False saves that where no wide, shallow, flat-bottomed carving
        is expected.
    progress_bar, progress
        tqdm bar / callback ``(fraction, message) -> bool | None`` (False cancels).

    Returns
    -------
    pyvista.PolyData
        Copy of the mesh with point arrays ``relief_height`` (mm, base = 0, sunken < 0),
        ``relief_mask`` (uint8) and ``relief_region`` (int32, -1 = base), and field data
        ``relief_table`` (JSON, one row per region; read it with :func:`relief_table`; with
        the hysteresis cut each row's ``height_uncertainty_mm`` is the median |error| that
        filling the region's base from its surroundings costs on this scan,
        :mod:`stelaevis.relief.uncertainty`) and ``relief_info`` (JSON: threshold, kind,
        mixture, scales, solver; ``["hysteresis"]["height_uncertainty"]`` the discs' record).

    Raises
    ------
    InvalidMeshError
        Not a triangle surface, or too small for the base scale.
    InvalidParameterError
        A parameter out of range or an unknown mode, covariance or solver.

    Notes
    -----
    Height integration (§B5): ``(L + eps M) h = b``, ``b_i = sum_j <x_i - x_j, n_ij>``; the heights
    are re-referenced so that the median over base vertices of each connected part is 0, then (pass
    2, ``local_reference``) to the local base level. The threshold is the crossing
    ``pi_b N(tau; mu_b, s_b) = pi_r N(tau; mu_r, s_r)`` between the means. Closed solids with
    sharp edges (a squared block) are split into faces at the creases (``crease_angle``).
    In ``auto`` mode no relief is reported when the mixture does not separate (BIC gain <= 10,
    or ``|mu_r - mu_b| < 2 s_b``): a noisy plane gives an empty mask.

    References
    ----------
    Zatzarinni, Tal, Shamir, "Relief analysis and extraction", ACM TOG 28(5), 2009.
    Gilboa, Tal, Shimshoni, Kolomenkin, J. Archaeol. Sci. 40 (2013) 1329-1339, §3.3.

    Examples
    --------
    >>> out = extract_relief(mesh, base_scale=8.0)                      # doctest: +SKIP
    >>> write_relief_table(out, "regions.csv")                          # doctest: +SKIP
    """
    _check_options(mode, covariance, crease_angle)
    if method not in METHODS:
        raise InvalidParameterError(f"method must be one of {', '.join(METHODS)}, not "
                                    f"{method!r}")
    # 4 KiB pages for the big arrays (the voxel grids are written near the surface only:
    # stelaevis.relief._memory)
    with small_pages():
        s, base_scale, min_area, chosen = _surface(mesh, base_scale, min_area, seed, crease_angle)
        o = _Options(base_scale=base_scale, mode=mode, min_area=min_area, two_pass=two_pass,
                     adaptive=adaptive, covariance=covariance, local_reference=local_reference,
                     crease_angle=crease_angle, solver=solver, seed=seed, method=method,
                     third_pass=bool(third_pass), plateaus=bool(plateaus))
        ss = chosen.get("scale_space") or {}
        cap = ss.get("curvature_cap_mm")
        retry = cap is not None and cap < base_scale and cap >= 2 * s.ell
        steps = 10 if two_pass else 5
        with Progress(2 * steps if retry else steps, "relief extraction", progress_bar=progress_bar,
                      progress=progress) as prog:
            # a lower noise-seed level is a last resort: the strict one is tried at every scale
            # first (the ladder only in the last pipeline, :func:`_noise_seeds`)
            b, fit, h, mask, region, tau, table = _pipeline(s, replace(o, seed_ladder=not retry),
                                                            prog)
            block = b.patches is not None and not bool((s.ecount == 1).any())
            if retry and not _scale_face(mask, b, block).any():
                # nothing at the chosen scale on the surface that chose it (an open scan; a closed
                # block's largest face, as if scanned alone): the base's curvature may swamp the
                # relief there (a bumpy natural panel, a rounded stone); try the scale where it does
                # not yet. A block keeps the faces found at the chosen scale (a rounded corner is
                # cut there, where the open scan of the face ends)
                o = replace(o, base_scale=float(cap),
                            crease_scale=o.base_scale if block else None)
                chosen["fallback"] = "curvature_cap"
                b, fit, h, mask, region, tau, table = _pipeline(s, o, prog)
            prog.advance(prog.total - prog.done)
        return _annotated(mesh, o, s, b, fit, h, mask, region, tau, table, chosen)
