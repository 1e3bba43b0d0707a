"""Compiled (numba) passes of :meth:`stelaevis.occlusion._inside.Tracer.segment_rays`.

The per-ray arithmetic around the first-hit cast of the sampled VO's chords: the orientation
test of the first crossing, the rays of the rest of each chord (the any-hit test), and the
inside fractions of the lower and upper halves. Imported lazily (``import stelaevis`` never
imports numba). ``@njit(cache=True)``, ``nogil``, serial, no ``fastmath``: every float32
operation is the numpy code's (kept in ``segment_rays`` as the reference,
``_inside.COMPILED_SEGMENTS = False``), one rounding each, in the same order, so the
fractions are the same bit for bit; numpy's dozen full-length passes and temporaries per
chunk become two loops.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def first_crossing(R, tF, nF, delta, single, g2):  # pragma: no cover
    """The first hits' orientation and the rest of the chords to test for a second hit.

    ``R`` (m, 6) float32 rays (origin, direction), ``tF`` (m,) float32 first-hit t (inf on a
    miss), ``nF`` (m, 3) float32 unit normals of the hit faces, ``delta`` (m,) float32 step past
    the hit, ``single`` (m,) bool rays certified to cross at most once, ``g2`` float32
    GRAZING². Returns ``(dn, ok, ti, B, pos)``: d·n per ray, whether the hit is on the
    segment with a known orientation (|d·n| > GRAZING |d|), the rays ``ti`` whose rest
    [t* + delta, 1] is to be tested, those rest rays ``B`` (k, 6) and whether each is
    non-empty.
    """
    m = R.shape[0]
    dn = np.empty(m, np.float32)
    ok = np.empty(m, np.bool_)
    nt = 0
    for i in range(m):
        d0 = R[i, 3]
        d1 = R[i, 4]
        d2 = R[i, 5]
        x = d0 * nF[i, 0]
        x += d1 * nF[i, 1]
        x += d2 * nF[i, 2]
        l2 = d0 * d0
        l2 += d1 * d1
        l2 += d2 * d2
        l2 *= g2
        dn[i] = x
        o = (x * x > l2) and (tF[i] <= 1.0)
        ok[i] = o
        if o and not single[i]:
            nt += 1
    ti = np.empty(nt, np.int64)
    B = np.empty((nt, 6), np.float32)
    pos = np.empty(nt, np.bool_)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    k = 0
    for i in range(m):
        if ok[i] and not single[i]:
            tc = tF[i] + delta[i]
            rest = one - tc
            if not rest > zero:
                rest = zero
            for c in range(3):
                B[k, c] = R[i, 3 + c] * tc + R[i, c]
                B[k, 3 + c] = R[i, 3 + c] * rest
            pos[k] = rest > zero
            ti[k] = i
            k += 1
    return dn, ok, ti, B, pos


@njit(cache=True, nogil=True)
def fractions(tF, dn, ok, more, out):  # pragma: no cover
    """Inside fractions of the chords crossed once; the rays for the general path and misses.

    A ray crossed once on its segment (``ok`` and not ``more``) is inside on [0, t*] when it
    leaves (d·n > 0), on [t*, 1] when it enters; ``out`` (m, 2) float32 gets the fractions of
    |d| inside on [0, ½] and [½, 1] (0 for the others). Returns ``(hit, none)``: the rays hit
    on the segment but not once (the general path) and the rays with no hit on it.
    """
    m = tF.shape[0]
    half = np.float32(0.5)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    nh = 0
    nn = 0
    for i in range(m):
        single = ok[i] and not more[i]
        ts = tF[i] if single else zero
        if dn[i] > 0:
            lo = zero
            hi = ts
        else:
            lo = ts
            hi = one if single else zero
        a = (hi if hi < half else half) - lo
        out[i, 0] = a if a > zero else zero
        b = hi - (lo if lo > half else half)
        out[i, 1] = b if b > zero else zero
        if tF[i] <= 1.0 and not single:
            nh += 1
        if tF[i] > 1.0:
            nn += 1
    hit = np.empty(nh, np.int64)
    none = np.empty(nn, np.int64)
    nh = 0
    nn = 0
    for i in range(m):
        single = ok[i] and not more[i]
        if tF[i] <= 1.0 and not single:
            hit[nh] = i
            nh += 1
        if tF[i] > 1.0:
            none[nn] = i
            nn += 1
    return hit, none


@njit(cache=True, nogil=True, error_model="numpy")
def vo_sums(frac, h, rows, vo, vo_fraction, vo_positive, vo_negative):  # pragma: no cover
    """The sampled VO's outputs of the vertices ``rows`` from their chords' fractions.

    ``frac`` (k, ns, 2) float32 fractions of |d| inside on each half (scaled by ``h`` in
    place, as the numpy code does), ``h`` (k, ns) float32 half-chords; per vertex the float64
    sums over the chords one chord at a time (the numpy code's order), then
    VO = L_out / L_in (inf where nothing inside), the free fraction, and the half balls'
    fractions, written at ``rows`` of the four outputs.
    """
    k, ns = h.shape
    for v in range(k):
        for j in range(ns):
            frac[v, j, 0] *= h[v, j]
            frac[v, j, 1] *= h[v, j]
        lo = np.float64(frac[v, 0, 0])
        up = np.float64(frac[v, 0, 1])
        half = np.float64(h[v, 0])
        for j in range(1, ns):
            lo += frac[v, j, 0]
            up += frac[v, j, 1]
            half += h[v, j]
        lin_lo = 2.0 * lo
        lin_up = 2.0 * up
        lin = lin_lo + lin_up
        lout = 2.0 * half - lin
        if lout < 0:
            lout = 0.0
        o = rows[v]
        vo[o] = lout / lin if lin > 0 else np.inf
        vo_fraction[o] = lout / (2.0 * half)
        p = 1.0 - lin_up / half
        if p < 0:
            p = 0.0
        elif p > 1:
            p = 1.0
        vo_positive[o] = p
        q = lin_lo / half
        if q < 0:
            q = 0.0
        elif q > 1:
            q = 1.0
        vo_negative[o] = q
