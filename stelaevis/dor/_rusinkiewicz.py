"""O(F) curvature tensors and their derivatives from per-face finite differences (§B0.1, §B1).

Rusinkiewicz (2004), described in our own words: on each face, the second fundamental form is
the 2×2 tensor that best maps the three edge vectors to the differences of the vertex normals
along them (6 equations, 3 unknowns); the derivative tensor C is the symmetric 2×2×2 tensor that
best maps the edges to the differences of the vertex tensors (9 equations, 4 unknowns). Face
tensors are carried to the vertices by restricting their 3-D embedding to each vertex's tangent
plane and averaging with the face areas. On scans the vertex normals are first smoothed over
``rings`` of the mesh (the scale of the estimate), which is what makes the method usable on noisy
data; the tensors are smoothed the same way before C is estimated.

:func:`tensors` runs the whole estimate through compiled kernels
(:mod:`stelaevis.dor._rusinkiewicz_kernels`, 1 M vertices in ≈ 0.6 s); :func:`second_form` and
:func:`derivative` are the numpy reference they are tested against (identical with the same
per-face solve).
"""

from __future__ import annotations

import numpy as np

from stelaevis._core.neighbours import tangent_frame
from stelaevis.dor._rings import ring_and_corners, ring_apply  # noqa: F401 (re-exported)


def _face_frames(V, F):
    e0 = V[F[:, 2]] - V[F[:, 1]]                 # edge opposite vertex 0
    e1 = V[F[:, 0]] - V[F[:, 2]]
    e2 = V[F[:, 1]] - V[F[:, 0]]
    nf = np.cross(e2, -e1)
    area2 = np.linalg.norm(nf, axis=1)
    nf = nf / np.maximum(area2, 1e-300)[:, None]
    t = e0 / np.maximum(np.linalg.norm(e0, axis=1), 1e-300)[:, None]
    b = np.cross(nf, t)
    return (e0, e1, e2), t, b, 0.5 * area2


def _edges_uv(edges, t, b):
    return [((e * t).sum(1), (e * b).sum(1)) for e in edges]


def _to_vertices(V, F, comps, weights, n_vertices):
    """Area-weighted average of per-face quantities at the face's vertices."""
    den = np.zeros(n_vertices)
    out = np.zeros((n_vertices, len(comps)))
    for k in range(3):
        vid = F[:, k]
        den += np.bincount(vid, weights=weights, minlength=n_vertices)
        for j, c in enumerate(comps):
            out[:, j] += np.bincount(vid, weights=weights * c, minlength=n_vertices)
    return out / np.maximum(den, 1e-300)[:, None]


def _sums(uv):
    Suu = sum(u * u for u, _ in uv)
    Suv = sum(u * v for u, v in uv)
    Svv = sum(v * v for _, v in uv)
    return Suu, Suv, Svv


def _qf(T, x, y):
    """xᵀ T y for symmetric tensors T given as 6 columns (00, 01, 02, 11, 12, 22)."""
    return (T[:, 0] * x[:, 0] * y[:, 0] + T[:, 3] * x[:, 1] * y[:, 1]
            + T[:, 5] * x[:, 2] * y[:, 2]
            + T[:, 1] * (x[:, 0] * y[:, 1] + x[:, 1] * y[:, 0])
            + T[:, 2] * (x[:, 0] * y[:, 2] + x[:, 2] * y[:, 0])
            + T[:, 4] * (x[:, 1] * y[:, 2] + x[:, 2] * y[:, 1]))


def _project6(T, t1, t2):
    return np.stack([_qf(T, t1, t1), _qf(T, t1, t2), _qf(T, t2, t2)], 1)


def embed6(II, t1, t2):
    e, f, g = II.T
    return np.stack([e * t1[:, i] * t1[:, j] + f * (t1[:, i] * t2[:, j] + t2[:, i] * t1[:, j])
                     + g * t2[:, i] * t2[:, j]
                     for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))], 1)


def second_form(V: np.ndarray, F: np.ndarray, normals: np.ndarray, t1: np.ndarray,
                t2: np.ndarray, *, solve=np.linalg.solve) -> np.ndarray:
    """Vertex second fundamental forms (e, f, g) in (t1, t2).

    Vertex II as (e, f, g) in (t1, t2), convex > 0 for outward ``normals`` (the numpy
    reference of :func:`tensors`; ``solve(M, r)`` solves the batched face systems).
    """
    edges, t, b, area = _face_frames(V, F)
    uv = _edges_uv(edges, t, b)
    # edge j runs from vertex (j+1) to (j+2): normal difference along the same direction
    dn = [normals[F[:, 2]] - normals[F[:, 1]], normals[F[:, 0]] - normals[F[:, 2]],
          normals[F[:, 1]] - normals[F[:, 0]]]
    Suu, Suv, Svv = _sums(uv)
    r = np.zeros((len(F), 3))
    for (u, v), d in zip(uv, dn):
        dt, db = (d * t).sum(1), (d * b).sum(1)
        # rows [u, v, 0]·(e, f, g) = dt and [0, u, v]·(e, f, g) = db
        r[:, 0] += u * dt
        r[:, 1] += v * dt + u * db
        r[:, 2] += v * db
    M = np.zeros((len(F), 3, 3))
    eps = 1e-12 * (Suu + Svv) + 1e-300
    M[:, 0, 0] = Suu + eps
    M[:, 1, 1] = Suu + Svv + eps
    M[:, 2, 2] = Svv + eps
    M[:, 0, 1] = M[:, 1, 0] = M[:, 1, 2] = M[:, 2, 1] = Suv
    efg = solve(M, r[..., None])[..., 0]
    e, f, g = efg.T
    comps = [e * t[:, i] * t[:, j] + f * (t[:, i] * b[:, j] + b[:, i] * t[:, j])
             + g * b[:, i] * b[:, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
    T = _to_vertices(V, F, comps, area, len(V))
    return _project6(T, t1, t2)


def _form3(C, x, y, z):
    """Multilinear C(x, y, z) of (a, b, c, d) for 2-vectors given as (x1, x2) arrays."""
    a, b, c, d = C
    return (a * x[0] * y[0] * z[0]
            + b * (x[0] * y[0] * z[1] + x[0] * y[1] * z[0] + x[1] * y[0] * z[0])
            + c * (x[0] * y[1] * z[1] + x[1] * y[0] * z[1] + x[1] * y[1] * z[0])
            + d * x[1] * y[1] * z[1])


def derivative(V: np.ndarray, F: np.ndarray, II: np.ndarray, t1: np.ndarray,
               t2: np.ndarray, *, solve=np.linalg.solve) -> np.ndarray:
    """Vertex derivative tensors C = (a, b, c, d) in (t1, t2).

    Vertex derivative tensors C = (a, b, c, d) in (t1, t2) from the vertex tensors II (the
    numpy reference of :func:`tensors`; ``solve`` as in :func:`second_form`).
    """
    edges, t, b, area = _face_frames(V, F)
    uv = _edges_uv(edges, t, b)
    T6 = embed6(II, t1, t2)
    Fv = [_project6(T6[F[:, k]], t, b) for k in range(3)]      # vertex tensors, face frame
    dII = [Fv[2] - Fv[1], Fv[0] - Fv[2], Fv[1] - Fv[0]]
    Suu, Suv, Svv = _sums(uv)
    # ΔII = [[a u + b v, b u + c v], [b u + c v, c u + d v]]: rows [u v 0 0], [0 u v 0],
    # [0 0 u v]; their normal matrix is tridiagonal in Suu, Suv, Svv
    r = np.zeros((len(F), 4))
    for (u, v), d in zip(uv, dII):
        r[:, 0] += u * d[:, 0]
        r[:, 1] += v * d[:, 0] + u * d[:, 1]
        r[:, 2] += v * d[:, 1] + u * d[:, 2]
        r[:, 3] += v * d[:, 2]
    M = np.zeros((len(F), 4, 4))
    eps = 1e-12 * (Suu + Svv) + 1e-300
    M[:, 0, 0] = Suu + eps
    M[:, 1, 1] = M[:, 2, 2] = Suu + Svv + eps
    M[:, 3, 3] = Svv + eps
    for i in range(3):
        M[:, i, i + 1] = M[:, i + 1, i] = Suv
    C = solve(M, r[..., None])[..., 0].T
    # restrict to the vertex frames, corner by corner: x = (t·t1, b·t1), y = (t·t2, b·t2)
    out = np.zeros((len(V), 4))
    den = np.zeros(len(V))
    for k in range(3):
        vid = F[:, k]
        a1, a2 = t1[vid], t2[vid]
        x = ((t * a1).sum(1), (b * a1).sum(1))
        y = ((t * a2).sum(1), (b * a2).sum(1))
        for j, c in enumerate((_form3(C, x, x, x), _form3(C, x, x, y), _form3(C, x, y, y),
                               _form3(C, y, y, y))):
            out[:, j] += np.bincount(vid, weights=area * c, minlength=len(V))
        den += np.bincount(vid, weights=area, minlength=len(V))
    return out / np.maximum(den, 1e-300)[:, None]


def frames(normals):
    return tangent_frame(normals)


def tensors(V: np.ndarray, F: np.ndarray, normals: np.ndarray, A, passes: int, *,
            corners=None, prog=None):
    """The whole O(F) estimate through the compiled kernels (``_rusinkiewicz_kernels``).

    ``normals``: unsmoothed unit vertex normals; ``A``: the CSR 1-ring operator
    (:func:`stelaevis.dor._rings.ring_matrix`); ``passes``: ring passes for the normals and for
    the tensors. Returns (n, t1, t2, II, C): the smoothed normals, their tangent frames, the
    smoothed II (e, f, g) and C (a, b, c, d) in those frames. The same arithmetic, in the same
    order, as the numpy path (:func:`second_form`, ring products, :func:`_project6`,
    :func:`derivative`) except the per-face 3 × 3 / 4 × 4 solves (tridiagonal LDLᵀ against
    LAPACK's LU: last-bit differences). ``prog``: a :class:`~stelaevis._core.progress.Progress`
    asked between the steps (cancel); ``corners``: the :func:`ring_and_corners` lists if
    already built.
    """
    from stelaevis.dor import _curvature_kernels as ck
    from stelaevis.dor import _rusinkiewicz_kernels as rk
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F)
    n = rk.ring_smooth(A.indptr, A.indices, A.data,
                       np.ascontiguousarray(normals, dtype=np.float64), int(passes), True)
    t1, t2 = ck.tangent_frame(n)
    _check(prog)
    ptr, ent = rk.corner_lists(F, len(V)) if corners is None else corners
    # one face buffer for both steps (fresh pages are slow on large meshes): II's 7 columns,
    # then C's 11
    fd = np.empty((len(F), 11))
    rk.face_second_form(V, F, n, fd[:, :7])
    T6 = np.empty((len(V), 6))
    rk.vertex_second_form(ptr, ent, fd[:, :7], t1, t2, T6)
    _check(prog)
    T6 = rk.ring_smooth(A.indptr, A.indices, A.data, T6, int(passes), False)
    II = np.empty((len(V), 3))
    E6 = np.empty((len(V), 6))
    rk.project_embed(T6, t1, t2, II, E6)
    T6 = None
    _check(prog)
    rk.face_derivative(V, F, E6, fd)
    E6 = None
    C = np.empty((len(V), 4))
    rk.vertex_derivative(ptr, ent, fd, t1, t2, C)
    return n, t1, t2, II, C


def reference_tensors(V: np.ndarray, F: np.ndarray, normals: np.ndarray, A, passes: int, *,
                      solve=np.linalg.solve):
    """The numpy path that :func:`tensors` replaced.

    The numpy path that :func:`tensors` replaced (same arguments and returns; the
    reference of the tests and of ``bench/rusinkiewicz.py``).
    """
    n = normals
    for _ in range(passes):
        n = ring_apply(A, n)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    t1, t2 = frames(n)
    II = second_form(V, F, n, t1, t2, solve=solve)
    T6 = embed6(II, t1, t2)
    for _ in range(passes):
        T6 = ring_apply(A, T6)
    II = _project6(T6, t1, t2)
    C = derivative(V, F, II, t1, t2, solve=solve)
    return n, t1, t2, II, C


def _check(prog) -> None:
    if prog is not None:
        prog.check()
