"""How small a carving-height error any base taken from the surroundings can reach (issue 14).

The family's stones carry a roughness that is part of their base: the true height of a carving
floor is measured from the *rough* uncarved surface, which the scan does not show under the
carving. Any base that sees only the scan must guess the roughness there from the surroundings.
This bench measures two oracle figures, each given the true mask and the true roughness + noise
of every uncarved vertex (recorded from the member's generator, same seed; the noise is the
mesh's own, recovered exactly):

* the **membrane oracle**: the base-residual membrane of
  :func:`stelaevis.relief.heights.base_residual` (the one the defaults use) fitted to the true
  roughness + noise outside the true mask and stretched over the carvings, at smoothing lengths
  of 1/8 to 8 edges; the best length is kept;
* the **Bayes (kriging) bound**: the roughness of ``family._roughness`` is a Gaussian random field
  whose covariance follows exactly from the generator (:class:`OctaveCovariance`), so the best
  predictor of the roughness under a carving from everything outside it is the conditional mean
  (kriging), and its conditional variance ``v`` gives the expected error: the roughness given
  the data is N(mean, v), so no estimator that uses only the surroundings has a larger
  P(|error| < t) for any t, and the median ``|error|`` at a vertex is ``0.6745 sqrt(v)`` (over
  the deep vertices: the median of the mixture, :func:`mixture_median`). Solved over the whole
  face (all uncarved vertices, the exact ``reflect`` borders) by conjugate gradients, the
  covariance applied by DCTs (:class:`OctaveCovariance`); the variance at a random sample of
  deep vertices, the measured error at all of them, and a Monte Carlo over fresh draws.

The error is taken on carvings deeper than 1 mm, without and with the floor vertex's own scan
noise (a height at a vertex carries its noise unless the heights are smoothed along the floor,
which could remove part of the noise but none of the roughness). It prints the smooth-base error
(``median |rough + noise|``), both oracles, the defaults' own error, and the defaults' error
against two alternative truths (heights over the roughness low-passed: its octaves with
wavelength >= the widest carving, or a Gaussian at the defaults' σ_B), with the kriging bound
of each (the low-passed roughness predicted from the same data). Figures (2026-12-18, load
2.6-4.0, open variants, with the floor's noise): expected bound 0.173 mm on ``stela_wide``,
0.191 on ``rock_panel`` against the defaults' 0.290 / 0.322; docs/relief.md has the table.
Run: ``python bench/relief_height_bound.py [--members a,b] [--targets 128] [--mc 8]
[--windows]`` (``--windows``: the conditional variance also from local windows of 1-3
correlation lengths 2σ of the longest octave, radius at most 32 cells, at 12 of the sampled
vertices: a convergence check against the global solve). About 5-10 min per member on the
shared 2-core machine.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.fft import dct, dctn, idctn
from scipy.linalg import cho_factor, cho_solve
from scipy.ndimage import gaussian_filter, gaussian_filter1d
from scipy.optimize import brentq
from scipy.special import erf

from stelaevis import family
from stelaevis._core import meshutil
from stelaevis._core import names as N
from stelaevis.relief import extract_relief, relief_info
from stelaevis.relief.heights import base_residual

LENGTHS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)   # membrane smoothing lengths, in edges
MEDIAN_Z = 0.6744897501960817                       # median of |N(0, 1)|


# --------------------------------------------------------------------------------------------
# the generator's roughness, recorded
# --------------------------------------------------------------------------------------------

@dataclass
class Recorded:
    """One open sheet member as its generator drew it, on the generator's (u, v) grid.

    ``rough`` (nu, nv) mm, ``components`` (K, nu, nv) the octaves each divided by its sample
    std, ``s`` their raw sample stds, ``c`` the final scale (``rough = c Σ λ^0.8 components``),
    ``noise`` (nu, nv) the mesh's own scan noise, ``th`` the true height; vertex ``k`` of the
    mesh is grid cell ``(k // nv, k % nv)`` (``np.meshgrid(..., indexing="ij")``, raveled).
    """

    name: str
    mesh: object
    shape: tuple
    spacing: float
    wavelengths: tuple
    rms: float
    noise_rms: float
    rough: np.ndarray
    components: np.ndarray
    s: np.ndarray
    c: float
    noise: np.ndarray
    th: np.ndarray


def record(name: str, seed: int = 0) -> Recorded:
    """Build the open member ``name`` and recover its roughness octaves and its noise exactly.

    The generator's ``_roughness`` is wrapped to keep its random generator's state; the octaves
    are redrawn from that state (checked against what it returned to 1e-9 mm) and the noise is
    the mesh's displacement from the base along the base normal minus roughness and true height
    (checked against the redrawn ``rng.normal`` that follows, to 1e-9 mm).
    """
    m = family.member(name)
    if m.base in ("prism", "coin"):
        raise ValueError(f"{name}: only the sheet members (flat, cylinder, wavy, rock) are set up")
    cap = {}
    real = family._roughness

    def recording(shape, spacing, rng, rms, wavelengths, wrap_u=False):
        cap["before"] = copy.deepcopy(rng.bit_generator.state)
        r = real(shape, spacing, rng, rms, wavelengths, wrap_u)
        cap["after"] = copy.deepcopy(rng.bit_generator.state)
        cap["args"] = (tuple(shape), float(spacing), float(rms), tuple(wavelengths), wrap_u)
        cap["rough"] = np.array(r)
        return r

    family._roughness = recording
    try:
        mesh = family.build(name, "open", seed=seed)
    finally:
        family._roughness = real
    shape, spacing, rms, lams, wrap_u = cap["args"]
    if wrap_u or mesh.n_points != shape[0] * shape[1]:
        raise RuntimeError(f"{name}: the open front is not the generator's grid")
    g = np.random.Generator(np.random.PCG64())
    g.bit_generator.state = cap["before"]
    comps, s = [], []
    for lam in lams:
        w = gaussian_filter(g.standard_normal(shape), sigma=lam / (2 * np.pi * spacing),
                            mode="reflect")
        s.append(w.std())
        comps.append(w / w.std())
    comps = np.asarray(comps)
    total = np.tensordot(np.asarray(lams) ** 0.8, comps, axes=1)
    c = rms / total.std()
    rough = cap["rough"]
    if np.max(np.abs(c * total - rough)) > 1e-9:
        raise RuntimeError(f"{name}: the redrawn roughness differs from the generator's")
    # the noise: displacement along the base normal minus roughness and true height
    W, H = m.size
    U, V = np.meshgrid(family._knots(-W / 2, W / 2, spacing), family._knots(-H / 2, H / 2, spacing),
                       indexing="ij")
    P0, Nn = family._sheet_base(m, U, V)
    disp = np.einsum("ijk,ijk->ij", np.asarray(mesh.points).reshape(*shape, 3) - P0, Nn)
    th = np.asarray(mesh.point_data[N.TRUE_HEIGHT]).reshape(shape)
    noise = disp - rough - th
    g.bit_generator.state = cap["after"]
    redrawn = g.normal(0.0, m.noise, shape) if m.noise > 0 else np.zeros(shape)
    if np.max(np.abs(noise - redrawn)) > 1e-9:
        raise RuntimeError(f"{name}: the mesh's noise is not the generator's next draw")
    return Recorded(name, mesh, shape, spacing, lams, rms, float(m.noise), rough, comps,
                    np.asarray(s), float(c), redrawn, th)


# --------------------------------------------------------------------------------------------
# the covariance of the roughness
# --------------------------------------------------------------------------------------------

class OctaveCovariance:
    """A covariance on an (nu, nv) grid: ``C = Σ_k α_k Mu_k ⊗ Mv_k`` (separable octaves).

    ``Cov(f[i, j], f[i', j']) = Σ_k α_k Mu_k[i, i'] Mv_k[j, j']``. For the generator's octave k,
    white noise filtered by ``gaussian_filter(σ_k, mode="reflect")`` is ``Au X Av^T`` with
    ``Au = gaussian_filter1d(I, σ_k, axis=0, mode="reflect")`` (the filter's exact matrix:
    truncated, normalised discrete kernel, mirrored borders), so its covariance is exactly
    ``(Au Au^T) ⊗ (Av Av^T)``; in the interior and for σ_k of a few cells that is
    ``(4πσ_k²)^-1 exp(-d²/(4σ_k²))`` (the analytic form), below about one cell it is not.
    A symmetric kernel with half-sample mirrored borders is diagonal in the orthonormal DCT-II
    basis (checked to 1e-9 here), so when every term is, ``C`` is applied by two 2-D DCTs and
    ``(C + s² I)^-1`` on the whole grid is exact (the kriging's preconditioner).
    """

    def __init__(self, terms) -> None:
        self.terms = [(np.asarray(Mu, float), np.asarray(Mv, float), float(a))
                      for Mu, Mv, a in terms]
        nu, nv = len(self.terms[0][0]), len(self.terms[0][1])
        Du = dct(np.eye(nu), type=2, norm="ortho", axis=0)
        Dv = dct(np.eye(nv), type=2, norm="ortho", axis=0)
        spec = np.zeros((nu, nv))
        for Mu, Mv, a in self.terms:
            Tu, Tv = Du @ Mu @ Du.T, Dv @ Mv @ Dv.T
            lu, lv = np.diag(Tu), np.diag(Tv)
            if (np.abs(Tu - np.diag(lu)).max() > 1e-9 * max(1.0, np.abs(lu).max())
                    or np.abs(Tv - np.diag(lv)).max() > 1e-9 * max(1.0, np.abs(lv).max())):
                spec = None
                break
            spec += a * np.outer(lu, lv)
        self.spec = spec

    @classmethod
    def of_generator(cls, shape, spacing, wavelengths, rms, s=None,
                     c=None) -> OctaveCovariance:
        """The covariance of ``family._roughness(shape, spacing, ., rms, wavelengths)``.

        With ``s`` and ``c`` (a member's recorded octave stds and scale) the normalisations are
        that draw's; without them the theoretical ones: each octave's *expected sample*
        variance over the grid (``mean diag C_k - mean C_k``: the mirrored borders' higher
        variance and the grid mean's variance included; the interior variance instead puts the
        interior 10 % too high on a 96 x 96 grid), and the total's ``rms² / Σ λ^1.6``
        (independent octaves of unit sample variance). The randomness of the sample stds
        themselves is left out (a few % on small grids, see the tests).
        """
        nu, nv = shape
        terms, raw = [], []
        for lam in wavelengths:
            sg = lam / (2 * np.pi * spacing)
            Au = gaussian_filter1d(np.eye(nu), sg, axis=0, mode="reflect")
            Av = gaussian_filter1d(np.eye(nv), sg, axis=0, mode="reflect")
            Mu, Mv = Au @ Au.T, Av @ Av.T
            raw.append(np.mean(np.diag(Mu)) * np.mean(np.diag(Mv)) - Mu.mean() * Mv.mean())
            terms.append([Mu, Mv, lam ** 1.6])
        if s is None:
            c = rms / np.sqrt(sum(lam ** 1.6 for lam in wavelengths))
            s2 = raw
        else:
            s2 = np.asarray(s) ** 2
        for t, v in zip(terms, s2, strict=True):
            t[2] *= c * c / v
        return cls(terms)

    def smoothed(self, sigma) -> tuple[OctaveCovariance, OctaveCovariance]:
        """``(G C, G C G)``: the covariances of the field smoothed by
        ``gaussian_filter(sigma cells, mode="reflect")`` with the field, and with itself."""
        nu, nv = len(self.terms[0][0]), len(self.terms[0][1])
        Gu = gaussian_filter1d(np.eye(nu), sigma, axis=0, mode="reflect")
        Gv = gaussian_filter1d(np.eye(nv), sigma, axis=0, mode="reflect")
        return (OctaveCovariance([(Gu @ Mu, Gv @ Mv, a) for Mu, Mv, a in self.terms]),
                OctaveCovariance([(Gu @ Mu @ Gu.T, Gv @ Mv @ Gv.T, a)
                                  for Mu, Mv, a in self.terms]))

    def subset(self, keep) -> OctaveCovariance:
        """The covariance of the octaves ``keep`` (indices) alone."""
        return OctaveCovariance([self.terms[k] for k in keep])

    def apply(self, Y) -> np.ndarray:
        """``C y`` for grid vectors ``Y`` (..., nu, nv)."""
        if self.spec is not None:
            return idctn(self.spec * dctn(Y, type=2, norm="ortho", axes=(-2, -1)), type=2,
                         norm="ortho", axes=(-2, -1))
        out = np.zeros_like(Y)
        for Mu, Mv, a in self.terms:
            out += a * (Mu @ Y @ Mv.T)
        return out

    def solve_full(self, Y, s2) -> np.ndarray:
        """``(C + s2 I)^-1 y`` on the whole grid (needs the DCT form)."""
        return idctn(dctn(Y, type=2, norm="ortho", axes=(-2, -1)) / (self.spec + s2), type=2,
                     norm="ortho", axes=(-2, -1))

    def block(self, ia, ja, ib, jb) -> np.ndarray:
        """The dense block ``C[(ia, ja), (ib, jb)]``."""
        out = np.zeros((len(ia), len(ib)))
        for Mu, Mv, a in self.terms:
            out += a * (Mu[np.ix_(ia, ib)] * Mv[np.ix_(ja, jb)])
        return out


# --------------------------------------------------------------------------------------------
# kriging
# --------------------------------------------------------------------------------------------

def batched_cg(op, B, rtol=1e-8, maxiter=5000, precond=None) -> tuple[np.ndarray, int]:
    """Preconditioned conjugate gradients for ``op(X) = B``, each row of ``B`` (m, n) its own
    system; returns the solutions and the iterations taken (all rows below ``rtol`` relative
    residual)."""
    X = np.zeros_like(B)
    R = B.copy()
    Z = precond(R) if precond else R
    P = Z.copy()
    rz = np.einsum("ij,ij->i", R, Z)
    stop = rtol * rtol * np.einsum("ij,ij->i", R, R)
    for it in range(1, maxiter + 1):
        AP = op(P)
        alpha = rz / np.einsum("ij,ij->i", P, AP)
        X += alpha[:, None] * P
        R -= alpha[:, None] * AP
        if np.all(np.einsum("ij,ij->i", R, R) <= stop):
            return X, it
        Z = precond(R) if precond else R
        rn = np.einsum("ij,ij->i", R, Z)
        P = Z + (rn / rz)[:, None] * P
        rz = rn
    raise RuntimeError(f"conjugate gradients did not converge in {maxiter} iterations")


class Kriging:
    """Gaussian conditioning of a field with covariance ``cov`` on the grid cells ``obs``.

    The data are ``f + e`` at the observed cells, ``e`` white noise of variance ``noise2``;
    ``K = C_oo + noise2 I`` is solved by :func:`batched_cg` with ``C`` applied on the grid,
    preconditioned by the whole grid's exact ``(C + noise2 I)^-1`` restricted to the observed
    cells where the covariance has its DCT form.
    """

    def __init__(self, cov: OctaveCovariance, obs: np.ndarray, noise2: float,
                 rtol=1e-8) -> None:
        self.cov, self.obs, self.noise2, self.rtol = cov, np.asarray(obs, bool), noise2, rtol
        self.shape = self.obs.shape
        self.io = np.flatnonzero(self.obs.ravel())
        self.iterations = []

    def _scatter(self, X):
        G = np.zeros((len(X), self.shape[0] * self.shape[1]))
        G[:, self.io] = X
        return G.reshape(len(X), *self.shape)

    def _gather(self, G):
        return G.reshape(len(G), -1)[:, self.io]

    def _op(self, X):
        return self._gather(self.cov.apply(self._scatter(X))) + self.noise2 * X

    def _pre(self, X):
        return self._gather(self.cov.solve_full(self._scatter(X), self.noise2))

    def solve(self, B) -> np.ndarray:
        """``K^-1 b`` for the rows of ``B`` (m, n_obs)."""
        pre = self._pre if self.cov.spec is not None and self.noise2 > 0 else None
        X, it = batched_cg(self._op, np.atleast_2d(B), self.rtol, precond=pre)
        self.iterations.append(it)
        return X

    def mean(self, data, cov_target=None) -> np.ndarray:
        """The conditional mean on the whole grid of the field ``cov_target`` covaries with
        (default the field itself: ``C_to K^-1 y``), from ``data`` (nu, nv) at the observed."""
        a = self.solve(np.asarray(data).ravel()[self.io][None])
        return (cov_target or self.cov).apply(self._scatter(a))[0]

    def variance(self, cells, cov_target=None, batch=16, prior=None) -> np.ndarray:
        """The conditional variance at grid cells ``cells`` (m, 2) of a target field whose
        covariance with the field is ``cov_target`` (default: the field itself) and whose own
        covariance is ``prior`` (default ``cov_target``: a part of independent octaves)."""
        ct = cov_target or self.cov
        pc = prior or ct
        cells = np.asarray(cells)
        ii, jj = self.io // self.shape[1], self.io % self.shape[1]
        out = []
        for b in range(0, len(cells), batch):
            cb = cells[b:b + batch]
            Ct = ct.block(cb[:, 0], cb[:, 1], ii, jj)           # (m, n_obs)
            p0 = np.diag(pc.block(cb[:, 0], cb[:, 1], cb[:, 0], cb[:, 1]))
            out.append(p0 - np.einsum("ij,ij->i", Ct, self.solve(Ct)))
        return np.concatenate(out)


def window_kriging(cov, obs, noise2, data, cell, radius) -> tuple[float, float, int]:
    """Dense local kriging at one ``cell`` from the observed cells within ``radius`` cells
    (a square window): ``(mean, variance, n_obs)``. A window sees less than the whole grid, so
    its variance is never below the global one."""
    i, j = cell
    nu, nv = obs.shape
    i0, i1, j0, j1 = max(0, i - radius), min(nu, i + radius + 1), max(0, j - radius), \
        min(nv, j + radius + 1)
    wi, wj = np.nonzero(obs[i0:i1, j0:j1])
    wi, wj = wi + i0, wj + j0
    K = cov.block(wi, wj, wi, wj) + noise2 * np.eye(len(wi))
    c = cov.block(np.array([i]), np.array([j]), wi, wj)[0]
    f = cho_factor(K)
    a = cho_solve(f, c)
    prior = cov.block(np.array([i]), np.array([j]), np.array([i]), np.array([j]))[0, 0]
    return float(a @ data[wi, wj]), float(prior - a @ c), len(wi)


def mixture_median(variances) -> float:
    """The median of ``|e|`` when ``e`` is drawn at a vertex picked at random from a set whose
    errors are N(0, v_i): t with ``mean_i erf(t / sqrt(2 v_i)) = 1/2``."""
    v = np.asarray(variances, float)
    sd = np.sqrt(np.maximum(v, 0.0))
    if np.all(sd == 0):
        return 0.0
    return float(brentq(lambda t: np.mean(erf(t / (np.sqrt(2.0) * np.maximum(sd, 1e-300))))
                        - 0.5, 0.0, 10.0 * sd.max()))


# --------------------------------------------------------------------------------------------
# the bench
# --------------------------------------------------------------------------------------------

def membrane_oracle(rec: Recorded, e, free, deep) -> tuple[float, float]:
    """Best median ``|e - membrane|`` on ``deep`` over :data:`LENGTHS` (and that length)."""
    mesh = rec.mesh
    F = meshutil.triangles(mesh)[1]
    E, _ = meshutil.unique_edges(F)
    V = np.asarray(mesh.points)
    ell = meshutil.mean_edge_length(V, F, edges=E)
    best = (np.inf, None)
    for L in LENGTHS:
        r = base_residual(e.ravel(), free.ravel(), E, L * ell, ell).reshape(rec.shape)
        best = min(best, (float(np.median(np.abs(e[deep] - r[deep]))), L))
    return best


def bootstrap(v, fn, n=400, seed=3) -> tuple[float, float]:
    """The 2.5 / 97.5 % bootstrap interval of ``fn(v)`` over the sampled vertices."""
    rng = np.random.default_rng(seed)
    vals = [fn(v[rng.integers(0, len(v), len(v))]) for _ in range(n)]
    return float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))


def measure(name: str, n_targets: int = 128, n_mc: int = 8, windows: bool = False,
            seed: int = 0) -> dict:
    """Every figure of one member (see the module's docstring); a dict."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = record(name, seed)
    m = family.member(name)
    deep = np.abs(rec.th) > 1.0
    free = np.asarray(rec.mesh.point_data[N.RELIEF_MASK_TRUE]).reshape(rec.shape) == 0
    y = rec.rough + rec.noise
    n2 = rec.noise_rms ** 2
    out = {"name": name, "n": int(rec.th.size), "deep": int(deep.sum()),
           "rough_rms": m.roughness, "noise_rms": m.noise}
    out["smooth"] = float(np.median(np.abs(y[deep])))
    out["membrane"], out["membrane_L"] = membrane_oracle(rec, y, free, deep)
    cells = np.argwhere(deep)
    pick = cells[np.random.default_rng(7).choice(len(cells), min(n_targets, len(cells)),
                                                 replace=False)]
    for kind in ("recorded", "theory"):
        cov = OctaveCovariance.of_generator(rec.shape, rec.spacing, rec.wavelengths, rec.rms,
                                            *((rec.s, rec.c) if kind == "recorded" else ()))
        kr = Kriging(cov, free, n2)
        mu = kr.mean(y)
        err = rec.rough - mu
        v = kr.variance(pick)
        out[f"krig_{kind}"] = float(np.median(np.abs(err[deep])))
        out[f"krig_{kind}_noise"] = float(np.median(np.abs(err[deep] + rec.noise[deep])))
        out[f"exp_{kind}"] = mixture_median(v)
        out[f"exp_{kind}_noise"] = mixture_median(v + n2)
        out[f"exp_{kind}_ci"] = bootstrap(v, mixture_median)
        out[f"exp_{kind}_noise_ci"] = bootstrap(v + n2, mixture_median)
        out[f"cg_it_{kind}"] = list(kr.iterations)
        if kind == "recorded":
            cov_rec, kr_rec, v_rec, mu_rec = cov, kr, v, mu
        else:
            kr_th = kr
    out["realised_at_picked"] = float(np.median(np.abs((rec.rough - mu_rec)[tuple(pick.T)])))
    # Monte Carlo: fresh draws of the generator's own roughness and noise, the theoretical
    # covariance's kriging, its errors pooled over every deep vertex of every draw
    e_mc, en_mc, per = [], [], []
    for k in range(n_mc):
        rng = np.random.default_rng(1000 + k)
        r = family._roughness(rec.shape, rec.spacing, rng, rec.rms, rec.wavelengths)
        nz = rng.normal(0.0, rec.noise_rms, rec.shape) if rec.noise_rms > 0 else 0.0 * r
        ek = (r - kr_th.mean(r + nz))[deep]
        e_mc.append(ek)
        en_mc.append(ek + nz[deep])
        per.append(float(np.median(np.abs(ek))))
    out["mc"] = float(np.median(np.abs(np.concatenate(e_mc)))) if n_mc else float("nan")
    out["mc_noise"] = float(np.median(np.abs(np.concatenate(en_mc)))) if n_mc else float("nan")
    out["mc_range"] = (min(per), max(per)) if n_mc else (float("nan"),) * 2
    if windows:
        sg = max(rec.wavelengths) / (2 * np.pi * rec.spacing)
        rows = []
        for f in (1.0, 2.0, 3.0):
            R = int(round(f * 2 * sg))
            if R > 32:                     # (2R + 1)² > 4225 observations: too slow here
                continue
            vw, dm, nobs = [], [], []
            for cell in pick[:12]:
                mw, vv, no = window_kriging(cov_rec, free, n2, y, cell, R)
                vw.append(vv)
                dm.append(mw - mu_rec[tuple(cell)])
                nobs.append(no)
            rows.append((f, R, float(np.mean(np.sqrt(vw))),
                         float(np.mean(np.sqrt(v_rec[:12]))),
                         float(np.sqrt(np.mean(np.square(dm)))), int(np.max(nobs))))
        out["windows"] = rows
    # defaults
    t1 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = extract_relief(rec.mesh)
    out["defaults_s"] = time.perf_counter() - t1
    h = np.asarray(res.point_data[N.RELIEF_HEIGHT]).reshape(rec.shape)
    out["defaults"] = float(np.median(np.abs(h[deep] - rec.th[deep])))
    sb = float(relief_info(res)["base_scale_mm"])
    out["sigma_B"] = sb
    # alternative truths: heights over the roughness low-passed at the carvings' scale
    lp_keep = [k for k, lam in enumerate(rec.wavelengths) if lam >= m.widths[1]]
    lam08 = np.asarray(rec.wavelengths) ** 0.8
    lp = rec.c * np.tensordot(lam08[lp_keep], rec.components[lp_keep], axes=1)
    out["lp_keep"] = [rec.wavelengths[k] for k in lp_keep]
    out["alt_lp_defaults"] = float(np.median(np.abs((h - rec.th - (rec.rough - lp))[deep])))
    if lp_keep:
        cov_lp = cov_rec.subset(lp_keep)
        mu_lp = kr_rec.mean(y, cov_lp)
        out["alt_lp_krig"] = float(np.median(np.abs((lp - mu_lp)[deep])))
        out["alt_lp_krig_noise"] = float(np.median(np.abs((lp - mu_lp + rec.noise)[deep])))
        v_lp = kr_rec.variance(pick, cov_lp)
        out["alt_lp_exp"] = mixture_median(v_lp)
        out["alt_lp_exp_noise"] = mixture_median(v_lp + n2)
    else:
        for k in ("alt_lp_krig", "alt_lp_krig_noise", "alt_lp_exp", "alt_lp_exp_noise"):
            out[k] = 0.0
    gb = gaussian_filter(rec.rough, sb / rec.spacing, mode="reflect")
    out["alt_gauss_defaults"] = float(np.median(np.abs((h - rec.th - (rec.rough - gb))[deep])))
    cross, own = cov_rec.smoothed(sb / rec.spacing)
    eg = (gb - kr_rec.mean(y, cross))[deep]
    out["alt_gauss_krig"] = float(np.median(np.abs(eg)))
    out["alt_gauss_krig_noise"] = float(np.median(np.abs(eg + rec.noise[deep])))
    v_g = kr_rec.variance(pick, cross, prior=own)
    out["alt_gauss_exp"] = mixture_median(v_g)
    out["alt_gauss_exp_noise"] = mixture_median(v_g + n2)
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", default="stela_flat,stela_wavy,stela_wide,rock_panel")
    ap.add_argument("--targets", type=int, default=128,
                    help="deep vertices at which the conditional variance is solved")
    ap.add_argument("--mc", type=int, default=8,
                    help="fresh draws of the generator for the Monte Carlo check")
    ap.add_argument("--windows", action="store_true",
                    help="also local-window kriging at 12 of them (convergence check)")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"machine: {platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
          f"load {load[0]:.1f} (shared machine); "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    rows = []
    for n in args.members.split(","):
        rows.append(measure(n, args.targets, args.mc, args.windows))
        print(f"  {n} done {time.strftime('%H:%M:%S', time.gmtime())}", flush=True)
    print("\nmedian |error| (mm) on carvings deeper than 1 mm, open variants; each cell: "
          "roughness alone / with the floor vertex's own scan noise (+n). kriging measured: "
          "against this draw's true roughness; expected: from the conditional variance at the "
          "sampled deep vertices (95 % bootstrap interval over them); Monte Carlo: fresh draws "
          "of the generator, pooled; recorded normalisations, the theoretical ones in brackets")
    print("| member | vertices | deep | roughness / noise rms | smooth base (+n) | "
          "membrane oracle (+n) | kriging measured | kriging expected | Monte Carlo | "
          "defaults (+n) | defaults / expected bound (+n) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ci, cin = r["exp_recorded_ci"], r["exp_recorded_noise_ci"]
        print(f"| {r['name']} | {r['n']} | {r['deep']} | {r['rough_rms']} / {r['noise_rms']} | "
              f"{r['smooth']:.3f} | {r['membrane']:.3f} (L = {r['membrane_L']:g} edges) | "
              f"{r['krig_recorded']:.3f} / {r['krig_recorded_noise']:.3f} "
              f"({r['krig_theory']:.3f} / {r['krig_theory_noise']:.3f}) | "
              f"{r['exp_recorded']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}] / "
              f"{r['exp_recorded_noise']:.3f} [{cin[0]:.3f}, {cin[1]:.3f}] "
              f"({r['exp_theory']:.3f} / {r['exp_theory_noise']:.3f}) | "
              f"{r['mc']:.3f} / {r['mc_noise']:.3f} | "
              f"{r['defaults']:.3f} | {r['defaults'] / r['exp_recorded_noise']:.2f} |")
    print("\nalternative truths (heights over the roughness low-passed; defaults' error "
          "against them, and the kriging bound of the low-pass part, measured / expected, +n)")
    print("| member | σ_B (mm) | octaves kept (λ >= widest carving, mm) | defaults vs low-pass "
          "truth | kriging bound, low-pass part (+n) | defaults vs Gaussian(σ_B) truth | "
          "kriging bound, Gaussian(σ_B) part (+n) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} | {r['sigma_B']:.1f} | {r['lp_keep']} | "
              f"{r['alt_lp_defaults']:.3f} | {r['alt_lp_krig']:.3f} / {r['alt_lp_exp']:.3f} "
              f"({r['alt_lp_krig_noise']:.3f} / {r['alt_lp_exp_noise']:.3f}) | "
              f"{r['alt_gauss_defaults']:.3f} | {r['alt_gauss_krig']:.3f} / "
              f"{r['alt_gauss_exp']:.3f} ({r['alt_gauss_krig_noise']:.3f} / "
              f"{r['alt_gauss_exp_noise']:.3f}) |")
    print("\nper member: CG iterations (mean, variance batches), checks, time")
    for r in rows:
        print(f"  {r['name']}: CG {r['cg_it_recorded']} / {r['cg_it_theory']}; realised median "
              f"|error| at the sampled deep vertices {r['realised_at_picked']:.3f}; Monte Carlo "
              f"per draw {r['mc_range'][0]:.3f}-{r['mc_range'][1]:.3f}; defaults "
              f"{r['defaults_s']:.1f} s; all {r['wall_s']:.0f} s wall, {r['cpu_s']:.0f} s CPU")
        for f, R, sw, sg_, dm, no in r.get("windows", []):
            print(f"    window {f:g} corr. lengths (R = {R} cells, <= {no} obs.): mean cond. sd "
                  f"{sw:.4f} vs global {sg_:.4f} mm; window mean - global mean rms {dm:.4f} mm")


if __name__ == "__main__":
    main()
