"""Enhancement of eroded carvings: prominent-field bilateral filter + inverse curvature flow.

ALGORITHMS.md §B4 and §B6 (Kolomenkin, Shimshoni & Tal 2011; Fleishman, Drori & Cohen-Or 2003;
Gilboa et al. 2013 §3.2.4). Two steps, as in the paper:

1. **bilateral filtering** (``bilateral_iterations`` passes, default 1) along the prominent
   field: for vertex p with (mollified) normal n and prominent direction v, neighbours q_j
   within 2σ_c,
   t_j = |p − q_j|, h_j = ⟨n, p − q_j⟩, r_j = ⟨v, q_j − p⟩,
   w_j = exp(−t_j²/2σ_c²) exp(−h_j²/2σ_s²) exp(−r_j²/2σ_p²), p′ = p − n Σ w_j h_j / Σ w_j,
   σ_s = 0.5 σ_c, σ_p = 0.4 σ_c; the r_j term keeps points across a carving's edge out of the
   average, so noise is removed along edges while the cross-section is kept;
2. **inverse curvature flow** (up to ``iterations``) in the prominent direction:
   p ← p + δt g κ_p n (κ_p relief curvature along v_p), which deepens concave and raises
   convex parts of real features only:
   the gate g = clip(S/T − 1, 0, 1) is 0 where the edge strength S = |C(v_p, v_p, v_p)| is below
   the noise threshold T of :func:`stelaevis.relief_edges` and 1 above 2T.

The flow is the heat equation run backwards, which is ill-posed: with κ from cubic jets at
radius r (a Gaussian of σ = r/2), a wavelength λ = 2π/k grows at the rate k² exp(−k²r²/8),
at most 8/(e r²) for λ ≈ 2.2 r. Its total time Σ δt is therefore bounded by ``flow_time``
τ = r²/8 (no scale grows by more than e^(1/e) = 1.44 ×); the iterations share τ (finer steps
of the same flow, κ_p refitted each time), so iterating does not keep sharpening the stone's
roughness along with the carvings.

Stopping (the paper's criterion is "a point should not exceed the extremum of the height
function in its neighbourhood"): each vertex's cumulative displacement along the base normal
n_B (vertex normals averaged over a Gaussian of 4σ_c) is clamped to [min_j H_j, max_j H_j],
H_j = ⟨n_B, q_j − p⟩ the heights of its original neighbours within 2σ_c — a carving's shoulder
may rise towards the plateau beside it, a bump cannot grow above its neighbourhood (heights
above the vertex's own tangent plane would forbid both: every neighbour of a convex point lies
below that plane) — and to ±``max_displacement``; the iteration stops when τ is spent, when the
relative increase of the feature energy E = Σ_i A_i κ_p,i² falls below ``tol``, or after
``iterations``. Every step is limited to 0.5 ℓ̄ (no flipped triangles); open-border vertices do
not move.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from stelaevis._core import names as N
from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.meshutil import boundary_vertices, face_areas, vertex_areas
from stelaevis._core.progress import Progress
from stelaevis.dor import _jet
from stelaevis.dor.curvatures import (
    BASE_FACTOR,
    Field,
    _positive,
    _prepare,
    curvature_field,
    prominent,
    ring_passes,
    smoothed_normals,
)
from stelaevis.dor.edges import THRESH_ABS, THRESH_MEDIAN

if TYPE_CHECKING:
    import pyvista as pv

#: default σ_c of the bilateral step in mean edge lengths
SIGMA_EDGES = 1.3
#: default inverse-flow time τ in squared fit radii (see :func:`enhance`, ``flow_time``)
FLOW_TIME = 1.0 / 8.0
#: the base normal n_B of the displacement bound: vertex normals averaged over a Gaussian of
#: σ = BASE_NORMAL_SIGMAS · σ_c (twice the 2σ_c neighbourhood whose heights bound the motion)
BASE_NORMAL_SIGMAS = 4.0
#: one flow step moves the CFL_PERCENTILE-th percentile gated vertex by at most 0.5 ℓ̄
CFL_PERCENTILE = 95.0


def _bilateral(V, n, v, nb: _jet.Ball, sigma_c, step_cap, fixed, chunk=16384, check=None):
    """One prominent-field bilateral step (numpy kernel).

    Returns the new positions. ``check()`` is called between chunks (progress / cancel).
    """
    ss2 = 2.0 * (0.5 * sigma_c) ** 2
    sp2 = 2.0 * (0.4 * sigma_c) ** 2
    sc2 = 2.0 * sigma_c ** 2
    Vp = np.vstack([V, np.zeros((1, 3))])
    out = V.copy()
    for i in range(0, len(V), chunk):
        s = slice(i, i + chunk)
        idx = nb.idx[s]
        valid = np.isfinite(nb.dist[s])
        D = V[s][:, None, :] - Vp[idx]                            # p − q_j
        t2 = (D * D).sum(-1)
        h = np.einsum("ckj,cj->ck", D, n[s])
        r = -np.einsum("ckj,cj->ck", D, v[s])
        w = np.exp(-t2 / sc2 - h * h / ss2 - r * r / sp2) * valid
        delta = (w * h).sum(1) / np.maximum(w.sum(1), 1e-300)
        delta = np.clip(delta, -step_cap, step_cap)
        out[s] = V[s] - n[s] * delta[:, None]
        if check is not None:
            check()
    out[fixed] = V[fixed]
    return out


def _height_range(V, n, nb: _jet.Ball, chunk=16384, check=None):
    """Base normals and the range of the neighbour heights over each vertex's ball.

    Base normals n_B (the mean normal over each vertex's ball) and the min/max over the ball
    of the neighbour heights ⟨n_B, q_j − p⟩ above the vertex (original mesh).

    Heights are taken along the ball's mean normal, not the vertex's own: relative to its own
    tangent plane every neighbour of a convex point lies below it (and of a concave point above),
    so the range would forbid exactly the motion the inverse flow makes (raising a shoulder
    towards the plateau next to it).
    """
    Vp = np.vstack([V, np.zeros((1, 3))])
    npad = np.vstack([n, np.zeros((1, 3))])
    nB = np.empty_like(n)
    lo = np.zeros(len(V))
    hi = np.zeros(len(V))
    for i in range(0, len(V), chunk):
        s = slice(i, i + chunk)
        valid = np.isfinite(nb.dist[s])
        m = (npad[nb.idx[s]] * valid[..., None]).sum(1) + n[s]
        m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
        nB[s] = m
        H = np.einsum("ckj,cj->ck", Vp[nb.idx[s]] - V[s][:, None, :], m)
        lo[s] = np.where(valid, H, np.inf).min(1)
        hi[s] = np.where(valid, H, -np.inf).max(1)
        if check is not None:
            check()
    return nB, np.minimum(lo, 0.0), np.maximum(hi, 0.0)


def _clamp(V, V0, n0, lo, hi):
    """The paper's stopping rule: each vertex stays within its neighbourhood's height range."""
    h = np.einsum("ij,ij->i", V - V0, n0)
    return V + n0 * (np.clip(h, lo, hi) - h)[:, None]


def _field_at(V, F, radius, base, nb: _jet.Ball | None = None, prog=None) -> Field:
    """Jets and prominent field at the current positions; ``prog`` a Progress of total 100."""
    if nb is None:
        field = curvature_field(V, F, radius=radius, cubic=True, prog=prog, span=1.0)
    else:
        jet = _jet.jet_fit(V, smoothed_normals(V, F), nb, cubic=True,
                           prog=None if prog is None else prog.sub(0.85, total=len(V)))
        if prog is not None:
            prog.advance(85)
        field = Field(V, F, radius, jet, nb)
    return prominent(field, base, prog=prog)


def enhance(mesh: pv.PolyData, *, sigma: float | None = None, iterations: int = 5,
            flow_step: float | None = None, flow_time: float | None = None,
            max_displacement: float | None = None, tol: float = 0.01,
            bilateral_only: bool = False, bilateral_iterations: int = 1,
            radius: float | None = None, progress_bar: bool = False,
            progress: Callable[[float, str], bool | None] | None = None) -> pv.PolyData:
    """Denoise along the prominent field and sharpen eroded carvings (a new, moved mesh).

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangle mesh in mm, outward faces.
    sigma : float, optional
        σ_c in mm, the spatial scale of the bilateral filter (the neighbourhood is 2σ_c);
        σ_s = 0.5 σ_c, σ_p = 0.4 σ_c as in the paper. Default 1.3 mean edge lengths (at 2 ℓ̄
        one pass already blurs the sample stela's 1.5 mm cup pits: W1 1.72 → 1.64).
    iterations : int
        Maximum number of inverse-flow iterations (step 2). They share the flow time: more
        iterations integrate the same flow in finer steps (κ_p refitted each time), they do
        not sharpen further.
    flow_step : float, optional
        δt of one inverse-flow iteration in mm² (displacement δt·g·κ_p). Default: the remaining
        flow time over the remaining iterations, at most 0.5 ℓ̄ / P95(|g κ_p|) over the gated
        vertices (the 95th-percentile feature vertex moves at most half an edge).
    flow_time : float, optional
        Total time τ (mm²) of the inverse flow, default r²/8 with r the fit radius. The flow
        runs the heat equation backwards, and the cubic-fit curvature at radius r makes a
        wavelength λ grow at the rate k² exp(−k² r²/8) (k = 2π/λ, Gaussian σ = r/2), at most
        8/(e r²): τ = r²/8 grows no scale by more than e^(1/e) = 1.44 ×. Longer flows sharpen
        the stone's roughness as much as the carvings (the sample stela's W1 fell from 1.77
        to 1.64 in three unbounded steps).
    max_displacement : float, optional
        Bound (mm) on any vertex's cumulative displacement, default 0.5 σ_c.
    tol : float
        Stop when E = Σ A κ_p² grows by less than this fraction in an iteration.
    bilateral_only : bool
        Only the bilateral steps (denoising, no sharpening).
    bilateral_iterations : int
        Bilateral steps before the flow (step 1), default 1. Each one also smooths faint
        carvings shallower than σ_s, so more than one or two lowers their contrast.
    radius : float, optional
        Fit radius for the curvature and the prominent field (default 3 ℓ̄); it sets the scale
        the flow sharpens (and its time, see ``flow_time``).
    progress_bar, progress
        tqdm bar / cancel-able callback.

    Returns
    -------
    pyvista.PolyData
        Copy of ``mesh`` with moved points (same connectivity and arrays), point array
        ``enhance_displacement`` (mm along the original normal, + outward) and field data
        ``enhance_iterations`` (flow iterations done) and ``enhance_stop`` (reason:
        "iterations", "energy" or "flow_time").

    Raises
    ------
    InvalidParameterError
        A parameter out of range; the message names the valid range.

    Notes
    -----
    Inverse flow p ← p + δt g κ_p n, g = clip(S/T − 1, 0, 1), Σ δt ≤ τ. Each vertex's
    cumulative displacement along the base normal n_B (normals averaged over ≈ 4σ_c) stays
    within the heights ⟨n_B, q_j − p⟩ of its original neighbours within 2σ_c (no new extremum:
    a shoulder may rise to the plateau beside it, a roughness bump cannot grow) and within
    ± ``max_displacement``.
    """
    import pyvista as pv

    from stelaevis._core.provenance import stamp

    V0, F, radius, ell = _prepare(mesh, radius)
    sigma = _positive("sigma", sigma)
    sigma = SIGMA_EDGES * ell if sigma is None else sigma
    try:
        iterations = int(iterations)
        bilateral_iterations = int(bilateral_iterations)
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"iterations must be integers, got {iterations!r}, {bilateral_iterations!r}") from None
    if iterations < 1 or bilateral_iterations < 0:
        raise InvalidParameterError(
            f"iterations must be >= 1 and bilateral_iterations >= 0, got {iterations}, "
            f"{bilateral_iterations}")
    flow_step = _positive("flow_step", flow_step)
    flow_time = _positive("flow_time", flow_time)
    budget = FLOW_TIME * radius ** 2 if flow_time is None else flow_time
    max_disp = _positive("max_displacement", max_displacement)
    max_disp = 0.5 * sigma if max_disp is None else max_disp
    if not (0 <= tol < 1):
        raise InvalidParameterError(f"tol must be in [0, 1), got {tol}")
    base = BASE_FACTOR * radius
    fixed = boundary_vertices(F, len(V0))
    area_pt = float(face_areas(V0, F).sum()) / len(V0)
    cap = 0.5 * ell
    V = V0.copy()
    used = 0.0
    stop = "iterations"
    done = 0
    energy = None
    # progress in 100 units: set-up 10, first field 20, bilateral 10, flow 60 (or 70 / 80
    # when a step is absent); the long phases report from inside (chunks, jet fits)
    n_flow = 0 if bilateral_only else iterations
    u_bil = 10 if bilateral_iterations else 0
    u_flow = 90 - 20 - u_bil if n_flow else 0
    u_field = 100 - 10 - u_bil - u_flow
    with Progress(100, "enhance", progress_bar=progress_bar, progress=progress) as prog:
        n0 = smoothed_normals(V0, F)
        bball = _jet.ball(V0, 2.0 * sigma, area_per_point=area_pt, normals=n0, k_max=96,
                          prog=prog.sub(0.07, "neighbourhoods", total=len(V0)))
        prog.advance(7)
        nbase = smoothed_normals(V0, F, rings=ring_passes(2.0 * BASE_NORMAL_SIGMAS * sigma, ell))
        prog.check()
        nB, lo, hi = _height_range(V0, nbase, bball, check=prog.check)
        lo = np.maximum(lo, -max_disp)
        hi = np.minimum(hi, max_disp)
        prog.advance(3)
        field = _field_at(V, F, radius, base, prog=prog.sub(u_field / 100, total=100))
        prog.advance(u_field)
        fit_ball = field.ball
        # step 1: bilateral filtering along the prominent field (denoising)
        for _ in range(bilateral_iterations):
            n = smoothed_normals(V, F)
            V = _bilateral(V, n, field.prominent_dir, bball, sigma, cap, fixed, check=prog.check)
            V = _clamp(V, V0, nB, lo, hi)
            prog.advance(u_bil // bilateral_iterations)
        prog.advance(u_bil - (u_bil // bilateral_iterations) * bilateral_iterations
                     if bilateral_iterations else 0)
        # step 2: inverse curvature flow in the prominent direction (sharpening)
        per = u_flow // n_flow if n_flow else 0
        for it in range(n_flow):
            left = budget - used
            if left <= 1e-9 * budget:
                stop = "flow_time"
                break
            field = _field_at(V, F, radius, base, fit_ball,
                              prog=prog.sub(per / 100, "flow", total=100))
            A = vertex_areas(V, F)
            e = float((A * field.kappa_p ** 2).sum())
            if energy is not None and e < energy * (1.0 + tol):
                stop = "energy"
                break
            energy = e
            # only real features flow: gate by the edge strength over the noise floor
            S = field.strength
            fitted = ~field.jet.degenerate & np.isfinite(S)
            T = max(THRESH_MEDIAN * float(np.median(S[fitted] if fitted.any() else S)),
                    THRESH_ABS / radius ** 2)
            gate = np.clip(S / T - 1.0, 0.0, 1.0)
            kp = gate * field.kappa_p
            if flow_step is None:
                gated = np.abs(kp[gate > 0])
                ref = float(np.percentile(gated, CFL_PERCENTILE)) if len(gated) else 0.0
                dt = min(0.5 * ell / ref if ref > 0 else 0.0, left / (iterations - it))
            else:
                dt = min(flow_step, left)
            used += dt
            step = np.clip(dt * kp, -cap, cap)
            V = V + field.jet.n * step[:, None]
            V[fixed] = V0[fixed]
            V = _clamp(V, V0, nB, lo, hi)
            done = it + 1
            prog.advance(per)
        prog.advance(100 - prog.done)
    out = pv.PolyData(mesh, deep=True)
    out.points = V
    out.point_data[N.ENHANCE_DISPLACEMENT] = np.einsum("ij,ij->i", V - V0, n0)
    out.field_data[N.ENHANCE_ITERATIONS] = [done]
    out.field_data[N.ENHANCE_STOP] = np.array([stop])
    return stamp(out, "enhance", {"sigma_c": sigma, "sigma_s": 0.5 * sigma,
                                  "sigma_p": 0.4 * sigma, "iterations": iterations,
                                  "bilateral_iterations": bilateral_iterations,
                                  "iterations_done": done, "stop": stop,
                                  "flow_step": flow_step, "flow_time": budget,
                                  "flow_time_used": used, "max_displacement": max_disp,
                                  "tol": tol, "bilateral_only": bilateral_only,
                                  "radius": radius}, source_mesh=mesh)


