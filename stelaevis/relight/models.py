"""Per-pixel reflectance models fitted to a stack: PTM (6-term biquadratic) and HSH (order 2, 3).

PTM (Malzbender, Gelb & Wolters 2001): ``C(lu, lv) = a0 lu² + a1 lv² + a2 lu lv + a3 lu + a4 lv
+ a5`` with ``(lu, lv)`` the light vector projected on the image plane (x right, y up).
"LRGB": one luminance polynomial per pixel times a per-pixel colour; "RGB": one polynomial per
channel.

HSH (hemispherical harmonics, Gautron et al. 2004, as used by RTIViewer/RTIBuilder): ``C(θ, φ) =
Σ_k c_k H_k(θ, φ)`` with θ = acos(l_z), φ = atan2(l_y, l_x); order 2 has 4 terms, order 3 has 9.

Both are linear least-squares fits with one design matrix for all pixels (the lights are the
same everywhere), solved through its pseudo-inverse (singular values below 1e-9 of the largest
dropped: the 9-term HSH on two elevation rings is rank 8, the minimum-norm solution is used).
Intensities are linear, in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from stelaevis._core.errors import InvalidParameterError
from stelaevis.relight.render import Stack, light_vector

__all__ = ["ReflectanceModel", "fit_ptm", "fit_hsh", "ptm_basis", "hsh_basis", "psnr"]

FIT_CHUNK = 1 << 18
RCOND = 1e-9
#: HSH term degrees (l of each basis function, RTIViewer order)
HSH_DEGREE = (0, 1, 1, 1, 2, 2, 2, 2, 2)
#: weight of the degree-2 HSH terms in the minimum-norm choice (rank-deficient light sets)
HSH_L2_WEIGHT = 100.0


def ptm_basis(lights: ArrayLike) -> np.ndarray:
    """PTM basis at unit light vectors: lu², lv², lu lv, lu, lv, 1.

    Parameters
    ----------
    lights : (N, 3) array_like
        Unit light vectors.

    Returns
    -------
    (N, 6) array
        The basis values.
    """
    L = np.atleast_2d(np.asarray(lights, dtype=np.float64))
    lu, lv = L[:, 0], L[:, 1]
    return np.stack([lu * lu, lv * lv, lu * lv, lu, lv, np.ones_like(lu)], axis=1)


def hsh_basis(lights: ArrayLike, order: int = 3) -> np.ndarray:
    """Hemispherical-harmonics basis (N, order²) at unit light vectors (N, 3), order 2 or 3.

    With c = cos θ = l_z, s = √(c − c²), in RTIViewer's term order:
    H0 = 1/√(2π); H1 = √(6/π) cos φ s; H2 = √(3/(2π)) (2c − 1); H3 = √(6/π) sin φ s;
    H4 = √(30/π) cos 2φ (c² − c); H5 = √(30/π) cos φ (2c − 1) s; H6 = √(5/(2π)) (6c² − 6c + 1);
    H7 = √(30/π) sin φ (2c − 1) s; H8 = √(30/π) sin 2φ (c² − c).

    Parameters
    ----------
    lights : (N, 3) array_like
        Unit light vectors.
    order : {2, 3}
        HSH order.

    Returns
    -------
    (N, order²) array
        The basis values.

    Raises
    ------
    InvalidParameterError
        Another order.
    """
    if order not in (2, 3):
        raise InvalidParameterError(f"HSH order must be 2 or 3 (4 or 9 terms), got {order!r}")
    L = np.atleast_2d(np.asarray(lights, dtype=np.float64))
    L = L / np.linalg.norm(L, axis=1, keepdims=True)
    c = np.clip(L[:, 2], 0.0, 1.0)
    phi = np.arctan2(L[:, 1], L[:, 0])
    s = np.sqrt(np.maximum(c - c * c, 0.0))
    pi = math.pi
    cols = [np.full_like(c, 1.0 / math.sqrt(2 * pi)),
            math.sqrt(6 / pi) * np.cos(phi) * s,
            math.sqrt(3 / (2 * pi)) * (2 * c - 1),
            math.sqrt(6 / pi) * np.sin(phi) * s]
    if order == 3:
        cols += [math.sqrt(30 / pi) * np.cos(2 * phi) * (c * c - c),
                 math.sqrt(30 / pi) * np.cos(phi) * (2 * c - 1) * s,
                 math.sqrt(5 / (2 * pi)) * (6 * c * c - 6 * c + 1),
                 math.sqrt(30 / pi) * np.sin(phi) * (2 * c - 1) * s,
                 math.sqrt(30 / pi) * np.sin(2 * phi) * (c * c - c)]
    return np.stack(cols, axis=1)


def psnr(image: ArrayLike, reference: ArrayLike, mask: np.ndarray | None = None,
         peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB, ``10 log10(peak² / MSE)`` over ``mask`` (all channels).

    Parameters
    ----------
    image, reference : array_like
        Images of the same shape.
    mask : (H, W) bool array, optional
        Pixels compared (default all).
    peak : float
        The peak value.

    Returns
    -------
    float
        PSNR, dB (inf for identical images).

    Raises
    ------
    InvalidParameterError
        Images of different shapes.
    """
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise InvalidParameterError(f"image shape {a.shape} differs from reference {b.shape}")
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        a, b = a[m], b[m]
    mse = float(np.mean((a - b) ** 2)) if a.size else 0.0
    return math.inf if mse == 0 else 10.0 * math.log10(peak * peak / mse)


@dataclass
class ReflectanceModel:
    """Fitted per-pixel reflectance: a PTM or an HSH model.

    Attributes
    ----------
    kind : {"PTM", "HSH"}
        The model.
    format : str
        ``"LRGB"`` or ``"RGB"`` (PTM); ``"RGB"`` (HSH).
    coefficients : (H, W, B, T) float32 array
        T basis terms (6 for PTM, 4 or 9 for HSH) for B bands: B = 1 for a grey stack or a PTM
        "LRGB" luminance, 3 for colour.
    chroma : (H, W, 3) array or None
        Per-pixel colour of an LRGB PTM (its largest channel is 1; the image is chroma ×
        luminance).
    mask : (H, W) bool array
        The object's pixels.
    order : int, optional
        HSH order (2 or 3).
    surface : Surface, optional
        The view the stack was rendered from (pixel size, axes).
    fit_psnr : float
        PSNR of the fit on the stack itself, dB.
    parameters : dict
        The fit's parameters.
    """

    kind: str
    format: str
    coefficients: np.ndarray = field(repr=False)
    chroma: np.ndarray | None = field(repr=False)
    mask: np.ndarray = field(repr=False)
    order: int | None = None
    surface: object = field(default=None, repr=False)
    fit_psnr: float = float("nan")
    parameters: dict = field(default_factory=dict, repr=False)

    @property
    def terms(self) -> int:
        """Number of basis terms per pixel."""
        return self.coefficients.shape[-1]

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the images."""
        return self.mask.shape

    @property
    def is_colour(self) -> bool:
        """Whether the model renders colour images (False for a model of a grey stack)."""
        return not self.parameters.get("grey", False)

    def basis(self, lights) -> np.ndarray:
        """Basis values of the model at the unit light vectors ``lights``, (L, terms)."""
        if self.kind == "PTM":
            return ptm_basis(lights)
        return hsh_basis(lights, self.order)

    def evaluate(self, light) -> np.ndarray:
        """The modelled image (float32) under one raster-frame light vector."""
        b = self.basis(np.asarray(light, dtype=np.float64).reshape(1, 3))[0].astype(np.float32)
        val = self.coefficients @ b                                   # (H, W, B)
        img = val if self.chroma is None else self.chroma * val       # LRGB: (H, W, 3)
        if not self.is_colour or img.shape[2] == 1:
            img = img[..., 0]                                         # grey: the bands agree
        m = self.mask if img.ndim == 2 else self.mask[..., None]
        return np.where(m, img, np.float32(0)).astype(np.float32)

    def relight(self, azimuth: float | None = None, elevation: float | None = None, *,
                light=None) -> np.ndarray:
        """The modelled image under a light given as azimuth/elevation (degrees) or a vector."""
        if light is None:
            if azimuth is None or elevation is None:
                raise InvalidParameterError("give azimuth and elevation, or light")
            light = light_vector(float(azimuth), float(elevation))
        return self.evaluate(light)


def _design_inverse(B: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted minimum-norm pseudo-inverse.

    ``c = W⁻¹ (B W⁻¹)⁺ I`` minimises ``‖W c‖`` among the least-squares solutions (the ordinary least
    squares when B has full column rank).
    """
    if weights is None:
        return np.linalg.pinv(B, rcond=RCOND)
    wi = 1.0 / np.asarray(weights, dtype=np.float64)
    return wi[:, None] * np.linalg.pinv(B * wi[None, :], rcond=RCOND)


def _fit(values: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Least-squares coefficients for values (N, npix) with pseudo-inverse P (T, N): (npix, T)."""
    npix = values.shape[1]
    out = np.empty((npix, P.shape[0]), np.float32)
    P32 = P.astype(np.float32)
    for i in range(0, npix, FIT_CHUNK):
        out[i:i + FIT_CHUNK] = (P32 @ values[:, i:i + FIT_CHUNK]).T
    return out


def _check_stack(stack: Stack) -> None:
    if not isinstance(stack, Stack):
        raise InvalidParameterError("fit a Stack from stelaevis.relight.render")
    if len(stack) < 6:
        raise InvalidParameterError(f"a fit needs at least 6 images with distinct lights, got "
                                    f"{len(stack)}")


def _luminance(stack: Stack):
    """LRGB split of a colour stack.

    Per-pixel chroma (largest channel 1) and the luminance ``Y_k = (I_k · ĉ)/(ĉ · ĉ)`` (exact when
    I_k = ĉ·s_k, e.g. Lambert with a colour albedo).
    """
    imgs = stack.images                                              # (N, H, W, 3)
    csum = imgs.sum(axis=0, dtype=np.float64)
    mx = csum.max(axis=2, keepdims=True)
    chroma = np.divide(csum, mx, out=np.ones_like(csum), where=mx > 0).astype(np.float32)
    cc = np.einsum("hwc,hwc->hw", chroma, chroma)
    Y = np.einsum("nhwc,hwc->nhw", imgs, chroma) / cc[None]
    return chroma, Y.astype(np.float32)


def fit_ptm(stack: Stack, format: str = "LRGB") -> ReflectanceModel:
    """Fit a PTM to a stack.

    Parameters
    ----------
    stack : Stack
        The renders (:func:`render`), at least 6 distinct lights.
    format : {"LRGB", "RGB"}
        "LRGB": one luminance polynomial and a colour per pixel (a grey stack has colour 1);
        "RGB": one polynomial per channel (a grey stack gives three equal ones).

    Returns
    -------
    ReflectanceModel
        ``kind="PTM"``; coefficients (H, W, 1, 6) for LRGB, (H, W, 3, 6) for RGB.

    Raises
    ------
    InvalidParameterError
        Not a stack, fewer than 6 distinct lights, or another format.
    """
    _check_stack(stack)
    fmt = str(format).upper()
    if fmt not in ("LRGB", "RGB"):
        raise InvalidParameterError(f"PTM format must be 'LRGB' or 'RGB', got {format!r}")
    B = ptm_basis(stack.lights)
    return _fit_model(stack, "PTM", fmt, B, None, None)


def fit_hsh(stack: Stack, order: int = 3) -> ReflectanceModel:
    """Fit hemispherical harmonics of order 2 (4 terms) or 3 (9 terms) per pixel and channel.

    Parameters
    ----------
    stack : Stack
        The renders (:func:`render`), at least 6 distinct lights.
    order : {2, 3}
        HSH order (4 or 9 terms).

    Returns
    -------
    ReflectanceModel
        ``kind="HSH"``, coefficients (H, W, B, order²), B = 1 for a grey stack, 3 for colour.

    Raises
    ------
    InvalidParameterError
        Not a stack, too few lights, or another order.
    """
    _check_stack(stack)
    B = hsh_basis(stack.lights, order)
    w = np.where(np.array(HSH_DEGREE[:B.shape[1]]) >= 2, HSH_L2_WEIGHT, 1.0)
    return _fit_model(stack, "HSH", "RGB", B, int(order), w)


def _fit_error(stack: Stack, model: ReflectanceModel, B: np.ndarray) -> tuple[float, int]:
    """Sum of squared residuals of the model on its own stack, and the number of values."""
    mask = stack.mask.ravel()
    N = len(stack)
    coef = model.coefficients.reshape(-1, *model.coefficients.shape[2:])     # (npix, b, T)
    imgs = stack.images.reshape(N, -1, *stack.images.shape[3:])
    chroma = None if model.chroma is None else model.chroma.reshape(-1, 3)
    B32 = B.astype(np.float32)
    err = 0.0
    cnt = 0
    step = max(FIT_CHUNK // max(N, 1), 1024)
    for i in range(0, len(mask), step):
        m = mask[i:i + step]
        if not m.any():
            continue
        vals = np.einsum("pbt,nt->npb", coef[i:i + step], B32)             # (N, p, b)
        pred = vals if chroma is None else vals[..., :1] * chroma[i:i + step][None]
        if not model.is_colour or pred.shape[2] == 1:
            pred = pred[..., 0]
        d = pred - imgs[:, i:i + step]
        d = d[:, m]
        err += float(np.vdot(d, d))
        cnt += d.size
    return err, cnt


def _fit_model(stack, kind, fmt, B, order, weights):
    P = _design_inverse(B, weights)
    H, W = stack.shape
    N = len(stack)
    grey = not stack.is_colour
    chroma = None
    if kind == "PTM" and fmt == "LRGB":
        if grey:
            chroma = np.ones((H, W, 3), np.float32)
            Y = stack.images
        else:
            chroma, Y = _luminance(stack)
        coef = _fit(Y.reshape(N, -1), P).reshape(H, W, 1, -1)
    elif grey:
        coef = _fit(stack.images.reshape(N, -1), P).reshape(H, W, 1, -1)
        if kind == "PTM":                       # RGB PTM of a grey stack: three equal channels
            coef = np.repeat(coef, 3, axis=2)
    else:
        imgs = np.moveaxis(stack.images, 3, 1)                       # (N, 3, H, W)
        coef = _fit(imgs.reshape(N, -1), P).reshape(3, H, W, -1).transpose(1, 2, 0, 3)
    coef = np.ascontiguousarray(coef * stack.mask[:, :, None, None])
    if chroma is not None:
        chroma = np.where(stack.mask[..., None], chroma, np.float32(0)).astype(np.float32)
    model = ReflectanceModel(kind=kind, format=fmt, coefficients=coef.astype(np.float32),
                             chroma=chroma, mask=stack.mask.copy(), order=order,
                             surface=stack.surface,
                             parameters={"grey": grey, "lights": stack.lights.tolist(),
                                         "rcond": 1e-9,
                                         "rank": int(np.linalg.matrix_rank(B, tol=1e-9 *
                                                     np.linalg.norm(B, 2)))})
    err, cnt = _fit_error(stack, model, B)
    model.fit_psnr = math.inf if err == 0 else 10 * math.log10(cnt / err) if cnt else math.nan
    return model
