"""The Part II evaluation metrics (ALGORITHMS.md §A7): W1 separation, AO variability, sharpness.

* :func:`wasserstein` -- 1-D Wasserstein distance between the standardised values of carved and
  uncarved vertices (larger = carvings easier to see), in units of the method's SD.
* :func:`spatial_variability` -- inverse-distance-weighted variance of a per-vertex value within
  r (self excluded), the paper's "spatial variability of AO".
* :func:`laplacian_variance` -- variance of the Laplacian of a raster (Pech-Pacheco et al.
  2000), the sharpness score of projected images.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from stelaevis._core.errors import InvalidParameterError
from stelaevis._core.progress import Progress

__all__ = [
    "laplacian_variance",
    "spatial_variability",
    "wasserstein",
]


def _mask(x, n, name):
    if x is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(x).ravel()
    if len(m) != n:
        raise InvalidParameterError(f"{name} has {len(m)} entries for {n} values: one per vertex")
    return m.astype(bool)


def wasserstein(values: np.ndarray, carved_mask: np.ndarray, *,
                reliable: np.ndarray | None = None, weights: np.ndarray | None = None,
                standardize: bool = True) -> float:
    """W1 between carved and uncarved vertices of standardised values (Part II; §A7.1).

    z = (a − mean(a)) / sd(a) over the evaluated vertices (``reliable`` and finite; weighted by
    ``weights`` if given, e.g. vertex areas to remove mesh-density bias), then

        W1 = ∫ |F_carved(z) − F_uncarved(z)| dz   (``scipy.stats.wasserstein_distance``).

    Sign-free; 0 for identical distributions; δ/sd for a shift by δ.

    Parameters
    ----------
    values : (n,) array
        Per-vertex values.
    carved_mask : (n,) bool or uint8 array
        1 = carved.
    reliable : (n,) bool array, optional
        Vertices to evaluate (e.g. ``open_border == 0``).
    weights : (n,) float array, optional
        Per-vertex weights.
    standardize : bool
        False gives W1 in the values' own unit.

    Returns
    -------
    float
        The distance, in standard deviations of the values (or their unit).

    Raises
    ------
    InvalidParameterError
        Arrays of different lengths, or a class without evaluated vertices.
    """
    from scipy.stats import wasserstein_distance

    a = np.asarray(values, dtype=np.float64).ravel()
    n = len(a)
    carved = _mask(carved_mask, n, "carved_mask")
    use = _mask(reliable, n, "reliable") & np.isfinite(a)
    w = None if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if w is not None:
        if len(w) != n:
            raise InvalidParameterError(f"weights has {len(w)} entries for {n} values")
        use &= np.isfinite(w) & (w > 0)
    if not (use & carved).any() or not (use & ~carved).any():
        raise InvalidParameterError(
            "wasserstein needs both carved and uncarved vertices among the evaluated ones "
            f"({int((use & carved).sum())} carved, {int((use & ~carved).sum())} uncarved)")
    z = a[use]
    wz = None if w is None else w[use]
    if standardize:
        mu = np.average(z, weights=wz)
        sd = np.sqrt(np.average((z - mu) ** 2, weights=wz))
        z = (z - mu) / sd if sd > 0 else np.zeros_like(z)
    c = carved[use]
    return float(wasserstein_distance(z[c], z[~c], None if wz is None else wz[c],
                                      None if wz is None else wz[~c]))


def spatial_variability(V: np.ndarray, values: np.ndarray, radius: float, *,
                        power: float = 1.0, max_pairs: int = 20_000_000,
                        progress_bar: bool = False,
                        progress: Callable[[float, str], bool | None] | None = None
                        ) -> np.ndarray:
    """Inverse-distance-weighted variance of ``values`` within ``radius`` (Part II; §A7.2).

    For vertex i, J = {j : 0 < d_ij ≤ r} (self excluded), w_ij = d_ij^(−p),
    m_i = Σ w a_j / Σ w, s_i² = Σ w (a_j − m_i)² / Σ w. NaN where J is empty or a value in J
    is not finite. On a plane with a linear field a = g·x and uniform density, s² → g² r²
    (2 − p) / (2 (4 − p)) (g² r²/6 for p = 1).

    Memory is bounded: the neighbour pairs are built for chunks of at most ``max_pairs``.

    Parameters
    ----------
    V : (n, 3) array
        Vertex positions, mm.
    values : (n,) array
        Per-vertex values.
    radius : float
        Neighbourhood radius r, mm.
    power : float
        Weight exponent p.
    max_pairs : int
        Neighbour pairs built at once.
    progress_bar : bool
        Show a tqdm bar.
    progress : callable, optional
        ``progress(fraction, message)``; returning False cancels.

    Returns
    -------
    (n,) float array
        s_i², NaN where undefined.

    Raises
    ------
    InvalidParameterError
        ``values`` not one per vertex, or ``radius`` not positive.
    """
    V = np.asarray(V, dtype=np.float64)
    a = np.asarray(values, dtype=np.float64).ravel()
    if len(a) != len(V):
        raise InvalidParameterError(f"{len(a)} values for {len(V)} vertices: one per vertex")
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise InvalidParameterError(f"radius must be > 0 mm, got {radius!r}")
    finite = np.isfinite(a)
    ac = np.where(finite, a - (a[finite].mean() if finite.any() else 0.0), 0.0)
    tree = cKDTree(V)
    n = len(V)
    probe = V[np.linspace(0, n - 1, min(n, 200)).astype(int)]
    k_est = max(float(np.mean([len(x) for x in tree.query_ball_point(probe, r)])), 1.0)
    chunk = max(int(max_pairs / k_est), 1)
    out = np.full(n, np.nan)
    with Progress(n, "spatial variability", progress_bar=progress_bar,
                  progress=progress) as prog:
        for i in range(0, n, chunk):
            q = V[i:i + chunk]
            M = cKDTree(q).sparse_distance_matrix(tree, r, output_type="coo_matrix")
            keep = M.data > 0
            rows, cols, d = M.row[keep], M.col[keep], M.data[keep]
            w = d ** (-float(power))
            m = len(q)
            sw = np.bincount(rows, weights=w, minlength=m)
            bad = np.bincount(rows, weights=(~finite[cols]).astype(float), minlength=m) > 0
            s1 = np.bincount(rows, weights=w * ac[cols], minlength=m)
            mean = np.divide(s1, sw, out=np.zeros(m), where=sw > 0)
            dev = ac[cols] - mean[rows]
            s2 = np.bincount(rows, weights=w * dev * dev, minlength=m)
            var = np.divide(s2, sw, out=np.full(m, np.nan), where=sw > 0)
            var[bad] = np.nan
            out[i:i + chunk] = var
            prog.advance(m)
    return out


def laplacian_variance(image: np.ndarray, mask: np.ndarray | None = None,
                       erode: int = 2) -> float:
    """Sharpness: variance of the Laplacian over valid pixels (Pech-Pacheco et al. 2000; §A7.4).

    L = I ∗ [[0, 1, 0], [1, −4, 1], [0, 1, 0]]; valid = ``mask`` (default: finite pixels)
    eroded by ``erode`` pixels, so the silhouette edges of a projected object do not dominate.
    Compare only images of equal size, pixel size and grey mapping.

    Parameters
    ----------
    image : (H, W) array
        The image.
    mask : (H, W) bool array, optional
        Valid pixels (default: the finite ones).
    erode : int
        Pixels eroded from the valid region.

    Returns
    -------
    float
        The variance (0 for a constant image).

    Raises
    ------
    InvalidParameterError
        Not a 2-D image, a mask of another shape, or no valid pixel left.
    """
    from scipy import ndimage

    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 3:          # colour -> luminance
        img = img[..., :3] @ np.array([0.299, 0.587, 0.114])
    if img.ndim != 2:
        raise InvalidParameterError(f"laplacian_variance needs a 2-D image, got shape "
                                    f"{np.shape(image)}")
    valid = np.isfinite(img)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != img.shape:
            raise InvalidParameterError(f"mask shape {m.shape} differs from image {img.shape}")
        valid &= m
    filled = np.where(np.isfinite(img), img, 0.0)
    L = ndimage.laplace(filled, mode="nearest")
    if erode > 0:
        valid = ndimage.binary_erosion(valid, iterations=int(erode), border_value=0)
    if not valid.any():
        raise InvalidParameterError("no valid pixel left after erosion: enlarge the mask or "
                                    "lower erode")
    return float(L[valid].var())
