"""Base normals of a relief surface (ALGORITHMS.md §B5 steps 0-1).

The base is described by its normals only: Gaussian-smoothed vertex normals at per-vertex scales
(:func:`base_normals`), the scales taken from a ladder and limited near open borders, creases
(:func:`adaptive_scales`) and where the base bends (:func:`base_curvature`); sharp edges split
the surface into patches that are smoothed, integrated and thresholded apart
(:func:`crease_split`, :func:`crease_patches`).
"""

from __future__ import annotations

import numpy as np
from scipy.special import erfc

from stelaevis.relief._mesh import distance_to_border, normalise, row_norms
from stelaevis.relief.smoothing import Grid, crease_buckets, facing_bucket, smooth_normals


def base_curvature(V, E, nB, n):
    """Per-vertex |dn_B / dx| (1/mm), mean over incident edges."""
    if len(E) >= 100_000:
        from stelaevis.relief import _kernels

        return _kernels.edge_curvature(np.ascontiguousarray(E, dtype=np.int64),
                                       np.ascontiguousarray(V, dtype=np.float64),
                                       np.ascontiguousarray(nB, dtype=np.float64), int(n))
    d = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    k = np.linalg.norm(nB[E[:, 1]] - nB[E[:, 0]], axis=1) / np.maximum(d, 1e-12)
    s = np.bincount(E.ravel(), weights=np.repeat(k, 2), minlength=n)
    c = np.bincount(E.ravel(), minlength=n)
    return s / np.maximum(c, 1)


def base_normals(
    V: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    scales: np.ndarray,
    ladder: list[float],
    *,
    exclude: np.ndarray | None = None,
    max_voxels: int = 12_000_000,
    cache: dict | None = None,
    buckets: np.ndarray | None = None,
    allow: np.ndarray | None = None,
    check=None,
    recentre: np.ndarray | None = None,
    rows: np.ndarray | None = None,
    prev: np.ndarray | None = None,
    keep: bool = False,
    reuse: bool = False,
    by_scale: bool = False,
) -> np.ndarray:
    """Adaptive base normals: Gaussian-smoothed normals at per-vertex scales ``scales``.

    The sums are computed at the scales of ``ladder`` (descending, mm) and each vertex blends the
    two normals that bracket its own scale, linearly in ``log(sigma)``. ``exclude`` (bool) leaves
    vertices out of the sums (second pass: the relief of pass 1); where the remaining support is
    below 1e-3 of the full one (inside a relief wider than the kernel) the full sum takes over.
    ``buckets``/``allow`` (from :func:`crease_buckets`) keep the faces joined by sharp edges
    apart. ``check()`` is called after each smoothing (progress / cancel).

    ``recentre`` (the mesh edges, used with ``exclude``): next to the excluded relief (and an
    open border) the sums come from one side, and their mean normal is that of the support's
    centre ``x_bar``, not of ``x``: on a base of curvature ``kappa`` it leans by
    ``kappa |x_bar - x|`` (first order), and the heights integrated from it drift. For a
    Gaussian kernel ``sum_j g(x - x_j) w_j (x_j - x) = sigma^2 grad W(x)`` with ``W`` the
    summed weights, so ``x_bar - x = sigma^2 grad W / W`` (:func:`_support_shift`, per ladder
    scale, blended like the normals); the normal is then taken back from the centre to the
    vertex along the base normals' own derivative, ``n - (dn/dx) (x_bar - x)``
    (:func:`_recentre`). A plane (``dn/dx = 0``) and a full support (``x_bar = x``) are left
    as they were.

    ``rows`` (bool, N) with ``prev`` (N, 3): the normals of ``rows`` only, the others taken
    from ``prev``, the normals of the last full call with an exclusion (whose sums ``cache``
    keeps), which must differ from this one only where it cannot reach the other vertices
    (:func:`normals_reach`). The sums are read at ``rows`` and one ring of ``recentre`` edges
    around them (the support's shift and the normals' derivative at a vertex use its edges):
    the earlier call's sums minus the sums of the vertices whose exclusion changed (the sums
    are linear in the vectors; the grid's passes run only near those vertices), i.e. the
    full call's terms, to float32 round-off; each ladder scale's sums only at those of them
    that blend it and one ring of edges (:data:`ROWS_BY_SCALE`). Without creases (``allow``)
    the far side of a thin object is subtracted by the full call only where two opposite
    buckets are present:
    then the full call is made. ``keep``: a full call keeps its sums in ``cache`` for such a
    later call (N x 3 per ladder scale).

    ``reuse`` (the whole-mesh call): the sums with ``exclude`` are those of an earlier call
    that ``cache`` holds (``("excluded", k)``) when its ``"excluded-mask"`` is ``exclude``
    itself (the same object: the same sums); the plateau test's search base over pass 2's
    exclusion at scales pass 2 computed. (Those less the sums of the vertices whose exclusion
    changed, for the test's own bases, cost as much as new sums on the 1 M vertex stela: its
    candidates' reach is most of the mesh.) ``by_scale`` (the whole-mesh call with an
    exclusion, not ``keep``): a ladder scale blended by at most :data:`BY_SCALE_SHARE` of the
    vertices is computed at those and one ring of edges only (:func:`_scale_at_blending`; the
    same terms: elsewhere its weight is 0); the plateau test's bases, whose smaller scales few
    vertices blend (on the 1 M vertex stela 1.0-1.2 s CPU of its 13, the same medians).
    """
    if rows is not None and prev is not None:
        out = _normals_at(V, normals, areas, scales, ladder, exclude, cache, buckets, allow,
                          check, recentre, rows, prev)
        if out is not None:
            return out
    kw = {"buckets": buckets, "allow": allow} if allow is not None else {}
    vec = normals * areas[:, None]
    L = np.asarray(ladder, dtype=np.float64)
    out = np.zeros_like(V)
    s = np.clip(scales, L.min(), L.max())
    # position of each vertex on the ladder: t in [0, len-1]
    logL = np.log(L)
    t = np.interp(-np.log(s), -logL, np.arange(len(L)))
    prev = None
    shift = metric = None
    known = None if cache is None else cache.get("metric")
    # the earlier call's mask (``keep`` below replaces it)
    mask0 = None if cache is None or not reuse else cache.get("excluded-mask")
    if known is not None and recentre is not None and known[0] is recentre:
        # the edges' moments of an earlier call on the same edges (pass 2's, kept by ``keep``)
        metric = known[1]
    for k in range(len(L)):
        wk = np.clip(1.0 - np.abs(t - k), 0.0, 1.0)
        if not (wk > 0).any():
            continue
        cache = {} if cache is None else cache
        grid = cache.get(("grid", k))
        if grid is None:
            grid = cache[("grid", k)] = Grid(V, L[k], max_voxels)
        Sf = cache.get(("full", k))
        if Sf is None:
            Sf = cache[("full", k)] = smooth_normals(V, vec, L[k], normals=normals, grid=grid,
                                                     **kw)
            if check is not None:
                check()
        if by_scale and exclude is not None and exclude.any() and not keep:
            got = _scale_at_blending(V, normals, vec, wk, L[k], grid, Sf,
                                     cache.get(("excluded", k)) if mask0 is exclude else None,
                                     exclude, recentre, metric, kw)
            if got is not None:
                sub, nk_s, sh_s, metric = got
                if check is not None:
                    check()
                if sh_s is not None:
                    shift = np.zeros_like(V) if shift is None else shift
                    shift[sub] += wk[sub, None] * sh_s
                out[sub] += wk[sub, None] * nk_s
                prev = (normals if prev is None else prev).copy()
                prev[sub] = nk_s
                continue
        if exclude is not None and exclude.any():
            # (``reuse``: an earlier call's sums with this very mask)
            Se = cache.get(("excluded", k)) if mask0 is exclude else None
            if Se is None:
                Se = smooth_normals(V, vec * (~exclude)[:, None], L[k], normals=normals,
                                    grid=grid, **kw)
            if keep:
                # these sums, for a later call on some rows (_normals_at)
                cache[("excluded", k)] = Se
                cache["excluded-mask"] = exclude
            if check is not None:
                check()
            Sk = Se + 1e-3 * Sf
            if recentre is not None:
                # the support's centre: x_bar - x = sigma^2 grad W / W, W ~ |Se| (the summed
                # normals nearly agree within a scale)
                metric = _edge_metric(V, recentre) if metric is None else metric
                shift = (0.0 if shift is None else shift) + wk[:, None] * _support_shift(
                    recentre, metric, Se, Sf, L[k])
        else:
            Sk = Sf
        nk = normalise(Sk)
        out += wk[:, None] * nk
        prev = nk
    if keep and metric is not None:
        # the edges' moments, for a later call on some rows (the same at a row: all its edges)
        cache["metric"] = (recentre, metric)
    return _blended(out, shift, recentre, metric, normals if prev is None else prev)


#: ``base_normals(by_scale=True)``: a ladder scale blended by at most this share of the
#: vertices (and one ring of edges) is computed at those only
BY_SCALE_SHARE = 0.5


def _scale_at_blending(V, normals, vec, wk, sigma, grid, Sf, S0, exclude, recentre, metric,
                       kw):
    """One ladder scale's normals and support shift at the vertices that blend it only.

    ``(rows, normals, shift or None, metric)``, or None (the whole-mesh step) when more than
    :data:`BY_SCALE_SHARE` of the vertices blend it or, without creases, two opposite facing
    buckets are present (the whole call's far-side subtraction, which the rows' sums skip).
    """
    if (wk > 0).mean() > BY_SCALE_SHARE:
        return None             # (its ring only adds to it)
    on = _blending(wk, recentre)
    if on.mean() > BY_SCALE_SHARE:
        return None
    sub = np.flatnonzero(on)
    Sf_s = Sf[sub]
    Se_s = (S0[sub] if S0 is not None else
            smooth_normals(V, vec * (~exclude)[:, None], sigma, normals=normals, grid=grid,
                           rows=sub, **kw))
    if not kw:
        present = _present(Sf, normals, None) | _present(Se_s, normals[sub], None)
        if (present[0::2] & present[1::2]).any():
            return None
    sh = None
    if recentre is not None:
        metric = _edge_metric(V, recentre) if metric is None else metric
        Es, keep = _kept_edges(on, recentre)
        sh = _support_shift(Es, (metric[0][sub], metric[1][keep]), Se_s, Sf_s, sigma)
    return sub, normalise(Se_s + 1e-3 * Sf_s), sh, metric


def normals_reach(changed: np.ndarray, ladder: list[float], scales: np.ndarray, cache: dict,
                  E: np.ndarray | None) -> np.ndarray:
    """The vertices whose base normals a change of ``exclude`` on ``changed`` can change.

    Per ladder scale used by some vertex, the vertices within the grid's reach of ``changed``
    (:meth:`~stelaevis.relief.smoothing.Grid.within_reach`: the truncated kernel, splat and
    read-back), of those the ones that blend that scale; then one ring of the edges ``E``
    (the support's shift and the normals' derivative, :func:`_recentre`). The grids come from
    ``cache`` (a full :func:`base_normals` call made them).
    """
    L = np.asarray(ladder, dtype=np.float64)
    s = np.clip(scales, L.min(), L.max())
    t = np.interp(-np.log(s), -np.log(L), np.arange(len(L)))
    out = np.zeros(len(scales), dtype=bool)
    for k in range(len(L)):
        wk = np.clip(1.0 - np.abs(t - k), 0.0, 1.0) > 0
        if wk.any():
            out |= wk & cache[("grid", k)].within_reach(changed)
    if E is not None and out.any():
        ring = out[E[:, 0]] | out[E[:, 1]]
        out[E[ring].ravel()] = True
    return out


def _blended(out, shift, edges, metric, fallback):
    """The ladder's blend of normals normalised and recentred; ``fallback`` where it is zero.

    ``shift`` (None: no recentring) the blended support shift along ``edges`` (``metric``
    their per-vertex inverse moments, :func:`_recentre`); a vertex whose blend sums to zero
    takes its ``fallback`` normal (the last scale's, or the vertex normal).
    """
    out = normalise(out)
    if shift is not None:
        out = _recentre(edges, metric, out, shift)
    bad = row_norms(out) == 0
    if bad.any():
        out[bad] = fallback[bad]
    return out


def _normals_at(V, normals, areas, scales, ladder, exclude, cache, buckets, allow, check,
                recentre, rows, prev):
    """:func:`base_normals` at ``rows`` only, ``prev`` elsewhere (None: make the full call)."""
    L = np.asarray(ladder, dtype=np.float64)
    n = len(V)
    ext = rows.copy()
    if recentre is not None:
        ext = _blending(ext, recentre)
    idx = np.flatnonzero(ext)
    if exclude is None or not exclude.any() or cache is None or "excluded-mask" not in cache:
        return None
    delta = exclude.astype(np.float64) - cache["excluded-mask"]
    s = np.clip(scales[idx], L.min(), L.max())
    t = np.interp(-np.log(s), -np.log(L), np.arange(len(L)))
    # the changed vertices' vectors (the same product at every scale)
    dvec = (normals * areas[:, None]) * delta[:, None]
    kw = {"buckets": buckets, "allow": allow} if allow is not None else {}
    El = metric = shift = None
    if recentre is not None:
        El, inner = _kept_edges(ext, recentre)
        known = cache.get("metric")
        if known is not None and known[0] is recentre:
            # the earlier call's moments: at a row (all its edges in El) the same sums; the
            # ring's values only serve the ring's own normals, which are not kept
            metric = (known[1][0][idx], known[1][1][inner])
        else:
            metric = _edge_metric(V[idx], El)
    out = np.zeros((len(idx), 3))
    shift = None if recentre is None else np.zeros((len(idx), 3))
    prev_k = on_k = None
    for k in range(len(L)):
        wk = np.clip(1.0 - np.abs(t - k), 0.0, 1.0)
        if not (wk > 0).any():
            continue
        grid, Sf, S0 = cache.get(("grid", k)), cache.get(("full", k)), cache.get(("excluded", k))
        if grid is None or Sf is None or S0 is None:
            return None
        # the sums of this scale at the vertices that blend it and one ring of edges around
        # them (the support's shift at a vertex uses its edges) only (:data:`ROWS_BY_SCALE`):
        # elsewhere in ``idx`` they enter with weight 0
        on = _blending(wk, El) if ROWS_BY_SCALE else np.ones(len(idx), dtype=bool)
        sub = idx[on]
        Se = S0[sub] - smooth_normals(V, dvec, L[k], normals=normals,
                                      grid=grid, rows=sub, **kw)
        if allow is None:
            # the full call subtracts the far side where opposite buckets are present (the
            # buckets of its own sums: the earlier call's away from the rows, and at the
            # rows that do not blend this scale)
            out_rows = np.ones(n, dtype=bool)
            out_rows[sub] = False
            present = _present(S0, normals, out_rows) | _present(Se, normals[sub], None)
            if (present[0::2] & present[1::2]).any():
                return None
        if check is not None:
            check()
        Sfk = Sf[sub]
        if recentre is not None:
            Es, ms = El, metric
            if not on.all():
                # the edges within ``on``, numbered there (each vertex of weight > 0 keeps
                # all its edges of ``El``, in their order: the same sums)
                Es, keep = _kept_edges(on, El)
                ms = (metric[0][on], metric[1][keep])
            shift[on] += wk[on, None] * _support_shift(Es, ms, Se, Sfk, L[k])
        nk = normalise(Se + 1e-3 * Sfk)
        out[on] += wk[on, None] * nk
        prev_k, on_k = nk, on
    # the blend as :func:`_blended` makes it; its fallback (the last scale's normal) only
    # where that scale was computed
    out = normalise(out)
    if shift is not None:
        out = _recentre(El, metric, out, shift)
    bad = row_norms(out) == 0
    if bad.any():
        if prev_k is None:
            out[bad] = normals[idx][bad]
        elif not on_k[bad].all():
            return None
        else:
            last = np.zeros((len(idx), 3))
            last[on_k] = prev_k
            out[bad] = last[bad]
    res = prev.copy()
    res[rows] = out[rows[idx]]
    return res


#: :func:`_normals_at` computes each ladder scale's sums only at the rows that blend it (and
#: one ring of edges around them; the same normals: elsewhere that scale's weight is 0); on
#: the 1 M vertex stela 10 % and 7 % of the rows blend the two smaller scales. False: each
#: scale at all rows
ROWS_BY_SCALE = True


def _blending(wk, E):
    """The rows of weight ``wk > 0`` and one ring of the edges ``E`` (None: no ring) around them.

    ``wk`` may also be a bool array (its True rows).
    """
    on = wk.copy() if wk.dtype == np.bool_ else wk > 0
    if E is not None and len(E):
        if COMPILED_ROWS and len(E) >= COMPILED_ROWS_EDGES:
            from stelaevis.relief import _kernels

            return _kernels.edge_ring(on, np.ascontiguousarray(E))
        ring = on[E[:, 0]] | on[E[:, 1]]
        on[E[ring].ravel()] = True
    return on


#: :func:`_normals_at`'s boolean and index steps over the mesh's edges and rows in compiled
#: passes from :data:`COMPILED_ROWS_EDGES` edges on (:func:`~stelaevis.relief._kernels.
#: edge_ring`, ``kept_edges``, ``buckets_present``: the same masks, edges, rows and buckets).
#: On the 1 M vertex stela these steps took about 1.1 s of the call's 2.7 s (2026-12-18 15:32
#: UTC, load 1.6); the captured call 2.40 s -> 1.66-1.70 s CPU (16:00 UTC, load 2.2), the same
#: normals. False: numpy's steps
COMPILED_ROWS = True
COMPILED_ROWS_EDGES = 100_000


def _kept_edges(on, E):
    """The edges of ``E`` with both ends in ``on``, numbered among ``on``'s rows, and their rows.

    ``(E', rows)``: ``rows`` an int64 index array into ``E`` (the bool mask with numpy's steps).
    """
    if COMPILED_ROWS and len(E) >= COMPILED_ROWS_EDGES:
        from stelaevis.relief import _kernels

        return _kernels.kept_edges(on, np.ascontiguousarray(E))
    pos = np.cumsum(on) - 1
    keep = on[E[:, 0]] & on[E[:, 1]]
    return pos[E[keep]], keep


def _present(S, normals, rows):
    """Which facing buckets the sums ``S`` fall in (their normals where they vanish): bool (6,).

    ``rows`` (bool, None: all): the rows that count.
    """
    if COMPILED_ROWS and len(S) >= COMPILED_ROWS_EDGES // 3:
        from stelaevis.relief import _kernels

        skip = np.zeros(len(S), dtype=bool) if rows is None else ~rows
        return _kernels.buckets_present(np.ascontiguousarray(S, dtype=np.float64),
                                        np.ascontiguousarray(normals, dtype=np.float64), skip)
    if rows is not None:
        S, normals = S[rows], normals[rows]
    return np.bincount(facing_bucket(np.where(row_norms(S)[:, None] > 0, S, normals)),
                       minlength=6) > 0


def _edge_metric(V, E):
    """Per vertex the inverse of sum over its edges of dx dx^T (regularised along the normal)."""
    from stelaevis.relief import _kernels

    n = len(V)
    d = V[E[:, 1]] - V[E[:, 0]]
    M = _kernels.edge_moments(np.ascontiguousarray(E, dtype=np.int64), d, n)
    # along the normal the edges span nothing (regularised by 1e-3 of the trace); a vertex
    # without edges gets a zero gradient (identity)
    return _kernels.regularised_inverse(M), d


#: :func:`_support_shift`: the gradient's part along the normal left out (the centre moves along
#: the surface); False: as before issue 14's closed = open work (a R 50 mm strip read shifts of
#: 0.4 sigma along the normal 3 sigma from any cut)
TANGENT_SHIFT = True
#: :func:`_support_shift`: the shift divided by the rate at which the support's centre follows
#: the vertex (:func:`_centre_gain`); False: the plain shift, of which the recentring took out
#: about half of the tilt
CENTRE_GAIN = True
#: :func:`_centre_gain`: that rate floored at this value, i.e. the shift at most doubled (a
#: straight cut gives 0.36 at its edge, and the shift's cap at sigma 0.27, but the derivative J
#: it multiplies comes from one ring of edges, one-sided at a border: at 0.3 the open / holed
#: deer stone 0.908 / 0.893 -> 0.899 / 0.881, its belt's wall row lost under the regions' 1/8
#: cut, against 0.901 / 0.885 at 0.5, both measured before the return to 1 inside the cut;
#: closed rock panel and deer stone alike; issue 14)
CENTRE_GAIN_FLOOR = 0.5
# the half-space model of :func:`_centre_gain`: r(u) = phi(u) / Phi(u), decreasing in u
_U = np.linspace(-3.0, 8.0, 2201)
_R = np.exp(-0.5 * _U ** 2) / np.sqrt(2.0 * np.pi) / (0.5 * erfc(-_U / np.sqrt(2.0)))
_R0 = float(np.sqrt(2.0 / np.pi))              # r at the cut's edge (u = 0)


def _support_shift(E, metric, Se, Sf, sigma):
    """The shift of the support's centre, ``x_bar - x = sigma^2 grad W / W`` (mm).

    ``W ~ |Se|`` (the summed normals nearly agree within a scale). Where less than a
    hundredth of the full support is left (inside a relief wider than the kernel, where the
    full sums take over) no shift; it is at most ``sigma`` (a half-space cut: 0.8 sigma).
    Only its part along the surface counts (:data:`TANGENT_SHIFT`): the edges span little
    along the normal, and the regularised metric of :func:`_edge_metric` turns the grid's
    ripple there into shifts of 0.4 sigma where the support is whole. Returned divided by
    the rate at which the centre follows the vertex (:func:`_centre_gain`,
    :data:`CENTRE_GAIN`), as :func:`_recentre` needs it.
    """
    W = row_norms(Se)
    ok = W > 1e-2 * row_norms(Sf)
    g = sigma ** 2 * _vertex_gradient(E, metric, np.log(np.maximum(W, 1e-300)))
    g[~ok] = 0.0
    if TANGENT_SHIFT:
        nrm = normalise(Se)
        g -= np.einsum("ij,ij->i", g, nrm)[:, None] * nrm
    ln = row_norms(g)[:, None]
    g = g * np.minimum(1.0, sigma / np.maximum(ln, 1e-300))
    if not CENTRE_GAIN:
        return g
    return g * _centre_gain(row_norms(g) / sigma)[:, None]


def _centre_gain(r):
    """``1 / (1 + D)`` for a support of relative shift ``r = |x_bar - x| / sigma``.

    The one-sided sums' normal is that of the support's centre ``c = x + shift``; its
    derivative is ``d n_bar / dx = J (I + D)``, ``D = d shift / dx``: where the shift changes
    towards the relief the centre follows the vertex slower, and the derivative of the
    one-sided sums (the ``J`` of :func:`_recentre`) is too small by ``1 + D`` along the shift,
    so ``J_true shift = J shift / (1 + D)``. ``D`` is not taken from the shift's own
    derivative (a second derivative of the grid-smoothed weights: their ripple made the tilt
    scatter by +-3 degrees from row to row on a R 50 mm strip) but from the model of a
    support cut by a straight edge at distance ``u sigma``: ``W = Phi(u)``,
    ``r = phi(u) / Phi(u)`` and ``1 + D = 1 - r (u + r)`` along the shift, a function of
    ``r`` alone (0.36 at the edge, 1 where the support is whole), floored at
    :data:`CENTRE_GAIN_FLOOR`. Inside the cut (``r`` beyond its value at the edge,
    ``sqrt(2 / pi)``) the factor returns linearly to 1 at the shift's cap (``r = 1``), where
    the shift no longer changes (``D = 0``): capped shifts doubled in the middle of the holed
    stela_wavy's pecked band next to a hole read it 1.5 mm too shallow.
    """
    u = np.interp(r, _R[::-1], _U[::-1])
    gain = 1.0 / np.maximum(1.0 - r * (u + r), CENTRE_GAIN_FLOOR)
    # beyond the cut's edge (r > phi(0) / Phi(0)) towards the shift's cap at sigma, where
    # the shift no longer changes (D = 0), back to 1
    w = np.clip((1.0 - r) / (1.0 - _R0), 0.0, 1.0)
    return 1.0 + w * (gain - 1.0)


def _vertex_gradient(E, metric, f):
    """Least-squares gradient of a per-vertex field over each vertex's edges."""
    from stelaevis.relief import _kernels

    Minv, d = metric
    r = _kernels.edge_gradient_sums(np.ascontiguousarray(E, dtype=np.int64), d,
                                    np.ascontiguousarray(f, dtype=np.float64), len(f))
    return _kernels.apply_metric(Minv, r)


def _recentre(E, metric, nB, shift):
    """Base normals at the vertex, from normals summed around the support's centre.

    Next to excluded relief (pass 2) or a border the sums come from one side: their mean normal
    is that of the support's centre ``x + shift``, on a curved base tilted by ``J shift``
    (``J = d n / dx``, from the edges). Returns ``n_bar - J shift``, normalised, with ``J``
    taken from the one-sided sums themselves: where the shift grows towards the relief their
    derivative is too small (``d n_bar / dx = J (1 + d shift / dx)``), which ``shift``
    already makes up for (:func:`_centre_gain`: on a R 50 mm cylinder at 8 mm next to an
    excluded band the tilt 5.0 -> 0.8 degrees on average, 3.0 without; taking ``J`` from the
    corrected normals again diverges).
    """
    from stelaevis.relief import _kernels

    Minv, d = metric
    B = _kernels.edge_jacobian_sums(np.ascontiguousarray(E, dtype=np.int64), d,
                                    np.ascontiguousarray(nB, dtype=np.float64), len(nB))
    return normalise(_kernels.recentred(B, Minv, np.ascontiguousarray(nB, dtype=np.float64),
                                        np.ascontiguousarray(shift, dtype=np.float64)))


def crease_split(V: np.ndarray, E: np.ndarray, normals: np.ndarray, areas: np.ndarray,
                 sigma: float, angle: float | None, cache: dict):
    """Sharp edges of the surface (step 0): facing buckets, which of them may mix, crease edges.

    Parameters
    ----------
    V, E : vertices (mm) and unique edges.
    normals, areas : unit vertex normals and vertex areas.
    sigma : the first (largest) scale of the ladder, mm.
    angle : crease angle in degrees, or None (no crease test).
    cache : the smoothing cache of :func:`base_normals`; the grid of scale 0 is stored in it,
        and the plain sums too when no crease is found (pass 1 reuses them).

    Returns
    -------
    buckets : (N,) int or None, allow : (6, 6) bool or None (see :func:`crease_buckets
    <stelaevis.relief.smoothing.crease_buckets>`), crease : (len(E),) bool, the edges joining
    buckets that may not mix.
    """
    buckets, allow, crease = None, None, np.zeros(len(E), dtype=bool)
    if angle is not None:
        grid0 = cache[("grid", 0)] = Grid(V, sigma, 12_000_000)
        full0 = smooth_normals(V, normals * areas[:, None], sigma, normals=normals, grid=grid0)
        buckets, allow = crease_buckets(V, E, normals, areas, sigma, angle=angle,
                                        grid=grid0, full=full0)
        if allow is not None:
            buckets, allow = _fine_creases(V, E, normals, areas, sigma, angle, buckets, allow)
        if allow is not None:
            crease = ~allow[buckets[E[:, 0]], buckets[E[:, 1]]]
        else:
            cache[("full", 0)] = full0     # the plain pass-1 sums, reused
    return buckets, allow, crease


#: a thin block's faces are told apart at this fraction of the base scale (see
#: :func:`_fine_creases`)
CREASE_FINE = 0.25


def _thickness(V, buckets, areas) -> float:
    """Median distance (mm) from the largest bucket's vertices to the opposite-facing bucket.

    The thickness of a slab or a coin through its main face (inf when nothing faces away).
    """
    from scipy.spatial import cKDTree

    barea = np.bincount(buckets, weights=areas, minlength=6)
    p = int(np.argmax(barea))
    q = p + 1 if p % 2 == 0 else p - 1
    if barea[q] <= 0:
        return float("inf")
    d, _ = cKDTree(V[buckets == q]).query(V[buckets == p], k=1)
    return float(np.median(d))


def _fine_creases(V, E, normals, areas, sigma, angle, buckets, allow):
    """A thin block's buckets and creases again at ``CREASE_FINE sigma`` (at least 3 edges).

    When the block is thinner than the base scale through its main face (a 1.5 mm coin
    smoothed at 5 mm), its faces blend at that scale: the outer half of the coin's face leans
    over to the side and takes the side's bucket, so the face is cut in parts that are
    integrated apart. A crease is a local property, and a finer scale still keeps a relief's
    walls with their face (it is several times the relief's height), so the faces are found
    again there. Thick blocks keep the base scale's faces: there a rounded corner (the deer
    stone's R 30 mm) is cut where an open scan of the face ends, and a strongly curved face (a
    dome) is not cut where it turns through 45 degrees.
    """
    if _thickness(V, buckets, areas) >= sigma:
        return buckets, allow
    el = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    fine = max(CREASE_FINE * sigma, 3.0 * float(np.median(el)))
    if fine >= sigma:
        return buckets, allow
    return crease_buckets(V, E, normals, areas, fine, angle=angle)


def crease_patches(comp: np.ndarray, ncomp: int, areas: np.ndarray) -> list[np.ndarray]:
    """Vertex index arrays of the large parts between creases.

    Vertex index arrays of the parts between creases with at least 2 % of the area (one
    mixture each; smaller parts get no relief).
    """
    pa = np.bincount(comp, weights=areas, minlength=ncomp)
    big = np.flatnonzero(pa >= 0.02 * pa.sum())
    order = np.argsort(comp, kind="stable")
    cuts = np.cumsum(np.bincount(comp, minlength=ncomp))[:-1]
    groups = np.split(order, cuts)
    return [groups[c] for c in big]


def adaptive_scales(V: np.ndarray, E: np.ndarray, ecount: np.ndarray, crease: np.ndarray,
                    ell: float, base_scale: float):
    """Per-vertex scales limited by the distance to open borders and creases (d_border / 2).

    Returns ``(scales, floor)``: ``floor`` (None without creases) is at least 1.5 local edge
    lengths on the coarse parts (edges > 2 x the mean ``ell``: the sides and back of a scanned
    block), applied again after the curvature limit of pass 1.
    """
    scales = np.full(len(V), base_scale)
    floor = None
    db = distance_to_border(V, E, ecount, ell / 4.0, upto=2.0 * base_scale, extra=E[crease])
    scales = np.minimum(scales, db / 2.0)
    if crease.any():
        # coarse parts (the sides and back of a scanned block, edges > 2 x the mean):
        # at least 1.5 local edge lengths
        n = len(V)
        le = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
        loc = (np.bincount(E.ravel(), weights=np.repeat(le, 2), minlength=n)
               / np.maximum(np.bincount(E.ravel(), minlength=n), 1))
        floor = np.where(loc > 2.0 * ell, 1.5 * loc, 0.0)
        scales = np.maximum(scales, floor)
    return scales, floor


#: rounds of :func:`claim_across_creases` (each moves one more ring of a band)
CLAIM_ROUNDS = 16


def claim_across_creases(V: np.ndarray, E: np.ndarray, h: np.ndarray, nB: np.ndarray,
                         buckets: np.ndarray, allow: np.ndarray, comp: np.ndarray,
                         level: float):
    """Vertices across a crease that stand on a face's relief: they join that face.

    A crease is found from the surface's normals, so a relief that reaches the very edge of a
    face is cut along its own wall: a coin's rim ends in a 0.3 mm outer wall at the edge of
    the disc, which faces like the side it meets and is put in the side's bucket (an open scan
    of the face keeps it). Which face such a vertex belongs to is decided here by its heights
    over both bases: a vertex ``v`` of face ``G`` next to face ``F`` (an edge across a crease)
    has its height over ``G``'s base (``h[v]``, integrated on ``G``) and one over ``F``'s
    base, ``h_F(v)``, the mean over its neighbours ``u`` in ``F`` of
    ``h[u] + <x_v - x_u, n_B(u)>`` (one step of ``F``'s integration). It joins ``F`` when it
    stands outside ``F``'s base and inside ``G``'s, each by more than ``level``:
    ``h_F(v) > level`` and ``h[v] < -level``. On a convex edge the solid lies below both bases,
    so such a point is relief of ``F`` rising over the edge (it belongs to the face it stands
    highest over). A plain side (on its own base, ``h ~ 0``), a carving of either face (below
    both bases) and a concave edge (the other face rises from this one's base but stands on
    its own) keep their vertices. Repeated while vertices move (one ring of a band per round,
    at most :data:`CLAIM_ROUNDS`); a move that would join two faces (an edge between them no
    longer a crease) is undone. Of several faces, ``v`` joins the one it stands highest over.

    Parameters
    ----------
    V, E : vertices (mm) and unique edges.
    h : (N,) heights, each face's base at 0 (pass 2).
    nB : (N, 3) base normals.
    buckets, allow : the crease buckets (see :func:`crease_split`).
    comp : (N,) int, the parts between creases.
    level : the noise level of the heights (mm, the main face's loose level).

    Returns
    -------
    moved : (N,) bool, and the new ``buckets``, ``comp``, ``h`` and ``nB`` (copies; the
    inputs themselves when nothing moved).
    """
    moved = np.zeros(len(V), dtype=bool)
    nb, cp, hh, nn = buckets, comp, h, nB
    for _ in range(CLAIM_ROUNDS):
        cr = ~allow[nb[E[:, 0]], nb[E[:, 1]]]
        if not cr.any():
            break
        Ec = E[cr]
        u = np.r_[Ec[:, 0], Ec[:, 1]]          # in F
        v = np.r_[Ec[:, 1], Ec[:, 0]]          # across the crease, in G
        # (two buckets that may not mix can still share a part, through a third one)
        other = cp[u] != cp[v]
        u, v = u[other], v[other]
        if not len(u):
            break
        hf = hh[u] + np.einsum("ij,ij->i", V[v] - V[u], nn[u])
        # mean over each (v, F) pair
        nc = int(cp.max()) + 1
        key, inv = np.unique(v.astype(np.int64) * nc + cp[u], return_inverse=True)
        hfm = np.bincount(inv, weights=hf) / np.bincount(inv)
        kv, kf = key // nc, key % nc
        hv = hh[kv]
        ok = (hv < -level) & (hfm > level)
        if not ok.any():
            break
        # per vertex the face it stands highest over
        kv, kf, hfm = kv[ok], kf[ok], hfm[ok]
        order = np.lexsort((-hfm, kv))
        first = np.r_[True, kv[order][1:] != kv[order][:-1]]
        sel = order[first]
        kv, kf, hfm = kv[sel], kf[sel], hfm[sel]
        if nb is buckets:
            nb, cp, hh, nn = buckets.copy(), comp.copy(), h.copy(), nB.copy()
        # the bucket of a neighbour in F, and F's normal (mean over the neighbours in F)
        pick = np.zeros(len(V), dtype=bool)
        pick[kv] = True
        target = np.full(len(V), -1, dtype=np.int64)
        target[kv] = kf
        inF = pick[v] & (cp[u] == target[v])
        bu = np.full(len(V), -1, dtype=np.int64)
        bu[v[inF]] = nb[u[inF]]
        ns = np.zeros((len(V), 3))
        np.add.at(ns, v[inF], nn[u[inF]])
        old = (nb[kv].copy(), cp[kv].copy(), hh[kv].copy(), nn[kv].copy())
        nb[kv], cp[kv], hh[kv] = bu[kv], kf, hfm
        nn[kv] = ns[kv] / np.maximum(np.linalg.norm(ns[kv], axis=1, keepdims=True), 1e-300)
        # a move must not join two faces: every edge between different parts stays a crease
        bad = (cp[E[:, 0]] != cp[E[:, 1]]) & allow[nb[E[:, 0]], nb[E[:, 1]]]
        if bad.any():
            back = np.zeros(len(V), dtype=bool)
            back[E[bad].ravel()] = True
            back &= pick
            r = np.flatnonzero(back[kv])
            nb[kv[r]], cp[kv[r]], hh[kv[r]], nn[kv[r]] = (x[r] for x in old)
            pick[kv[r]] = False
        if not pick.any():
            break
        moved |= pick
    return moved, nb, cp, hh, nn
