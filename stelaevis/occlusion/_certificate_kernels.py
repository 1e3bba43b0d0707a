"""Compiled (numba) kernel of the VO height-field certificate (:mod:`stelaevis.occlusion._inside`).

Imported lazily by :meth:`stelaevis.occlusion._inside.Tracer.single_crossing_balls`, so
``import stelaevis`` never imports numba. ``@njit(cache=True)``, ``nogil``, no ``fastmath``;
each vertex is decided by one thread, so the result does not depend on the thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from stelaevis._core._plane_kernels import lookup


@njit(cache=True, nogil=True, parallel=True)
def certify(P, m, r, s, origin, dims, tab, a, alpha, margin, out):  # pragma: no cover
    """Whether every occupied cell that reaches within ``r`` of each point lies in its cone.

    ``P`` (n, 3) points, ``m`` (n, 3) unit disc normals; cells of size ``s`` at ``origin`` +
    multiples of s (``dims`` cells per axis), cell (i, j, k) keyed
    ``(i dims[1] + j) dims[2] + k`` in the hash table ``tab``
    (:func:`stelaevis._core._plane_kernels.build_table`) to its row of ``a`` (unit mean normal,
    float32) and ``alpha`` (half-angle of the cone of its faces' normals; π: untrusted). A
    cell reaches the ball when its box is within r (squared distance ≤ r² (1 + 1e-6)); it
    passes when alpha + margin < π/2 and m·a > sin(alpha + margin) + 1e-6 (float32 rounding).
    """
    r2 = r * r * (1.0 + 1e-6)
    half_pi = 0.5 * np.pi
    st1 = dims[2]
    st0 = dims[1] * dims[2]
    for p in prange(P.shape[0]):
        lo0 = max(int(np.floor((P[p, 0] - r - origin[0]) / s)), 0)
        lo1 = max(int(np.floor((P[p, 1] - r - origin[1]) / s)), 0)
        lo2 = max(int(np.floor((P[p, 2] - r - origin[2]) / s)), 0)
        hi0 = min(int(np.floor((P[p, 0] + r - origin[0]) / s)), dims[0] - 1)
        hi1 = min(int(np.floor((P[p, 1] + r - origin[1]) / s)), dims[1] - 1)
        hi2 = min(int(np.floor((P[p, 2] + r - origin[2]) / s)), dims[2] - 1)
        ok = True
        for i in range(lo0, hi0 + 1):
            if not ok:
                break
            x0 = origin[0] + i * s
            d0 = max(x0 - P[p, 0], 0.0, P[p, 0] - (x0 + s))
            for j in range(lo1, hi1 + 1):
                if not ok:
                    break
                y0 = origin[1] + j * s
                d1 = max(y0 - P[p, 1], 0.0, P[p, 1] - (y0 + s))
                for k in range(lo2, hi2 + 1):
                    z0 = origin[2] + k * s
                    d2 = max(z0 - P[p, 2], 0.0, P[p, 2] - (z0 + s))
                    if d0 * d0 + d1 * d1 + d2 * d2 > r2:
                        continue
                    c = lookup(tab, i * st0 + j * st1 + k)
                    if c < 0:
                        continue
                    al = alpha[c]
                    if al + margin >= half_pi:
                        ok = False
                        break
                    dot = m[p, 0] * a[c, 0] + m[p, 1] * a[c, 1] + m[p, 2] * a[c, 2]
                    if not dot > np.sin(al + margin) + 1e-6:
                        ok = False
                        break
        out[p] = ok
