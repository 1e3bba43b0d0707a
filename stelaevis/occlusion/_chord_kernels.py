"""Compiled (numba) kernels of the sampled VO's chords (:func:`~.ambient.vo_chords`).

Imported lazily by :func:`~stelaevis.occlusion.ambient.vo_chords`, so ``import stelaevis`` never
imports numba. ``@njit(cache=True)``, ``nogil`` (the chords of the next chunk are made on a
worker thread while Embree traces this one), serial, no ``fastmath``: every float32 operation
is the one of the numpy reference (:func:`~stelaevis.occlusion.ambient._vo_chords_numpy`),
one rounding each, in the same order, so the chords are the same bit for bit. The cosine and
sine stay numpy's (its float32 ``cos``/``sin`` are not libm's).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, inline="always")
def _mix(z):  # pragma: no cover
    """SplitMix64 finaliser (:func:`stelaevis.occlusion.ambient._mix`), wrapping modulo 2^64."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def disc_samples(bits, k0, ns, r, r2, two_pi, u_max):  # pragma: no cover
    """The VO's disc samples of each vertex: ρ, φ and the half chord h, float32 (nv, ns).

    ``bits`` (nv, 3) uint64: the vertices' float64 coordinates as bits; ``k0`` the hash of
    (seed, method). The uniforms are those of :func:`stelaevis.occlusion.ambient._uniforms`
    with shape (2, ns): U[0, j] and U[1, j] are the top and the low 24-bit halves of the hash
    of the vertex's key and the counter j + 1. ``r``, ``r2``, ``two_pi``, ``u_max``: float32
    r, r² (rounded once from float64), 2π and 1 − 1e-6, as there.
    """
    nv = bits.shape[0]
    nh = ns                     # (2 * ns + 1) // 2 hashes: 2 * ns numbers
    rho = np.empty((nv, ns), dtype=np.float32)
    phi = np.empty((nv, ns), dtype=np.float32)
    h = np.empty((nv, ns), dtype=np.float32)
    scale = np.float32(2.0 ** -24)
    mask = np.uint64(0xFFFFFF)
    u = np.empty(2 * nh, dtype=np.float32)
    for i in range(nv):
        k = k0
        for c in range(3):
            k = _mix(bits[i, c] ^ k)
        for j in range(nh):
            z = _mix(k + np.uint64(j + 1) * _GOLDEN)
            u[j] = np.float32(z >> np.uint64(40)) * scale
            u[nh + j] = np.float32((z >> np.uint64(8)) & mask) * scale
        for j in range(ns):
            a = u[j]                # U[:, 0, j]
            b = u[ns + j]           # U[:, 1, j]
            rr = r * np.sqrt(min(a, u_max))
            rho[i, j] = rr
            phi[i, j] = two_pi * b
            h[i, j] = np.sqrt(r2 - rr * rr)
    return rho, phi, h


@njit(cache=True, nogil=True)
def chord_rays(Pc, n, t1, t2, rho, cphi, sphi, h, R):  # pragma: no cover
    """The chords a = ((Pc + c t1) + s t2) − h n, d = 2 h n into ``R`` (nv, ns, 6) float32.

    c = ρ cos φ, s = ρ sin φ (``cphi``, ``sphi`` numpy's cosine and sine); every operand
    float32, each operation rounded once, in the numpy reference's order.
    """
    nv, ns = h.shape
    for i in range(nv):
        for j in range(ns):
            rr = rho[i, j]
            c = rr * cphi[i, j]
            s = rr * sphi[i, j]
            hj = h[i, j]
            h2 = hj + hj
            for k in range(3):
                o = Pc[i, k] + c * t1[i, k]
                o = o + s * t2[i, k]
                R[i, j, k] = o - hj * n[i, k]
                R[i, j, 3 + k] = h2 * n[i, k]
