"""The lens: point spread function, vignetting, and the lens class's distortion.

The PSF is the convolution of three terms on the sensor plane, sampled into pixel taps:

- diffraction at a circular aperture of f-number N (Airy: ``I(r) = (2 J1(x) / x)^2``,
  ``x = pi r / (lambda N)``), per colour channel at its centre wavelength;
- a lens blur (residual aberrations), Gaussian with the sigma that gives the lens MTF50:
  ``MTF(f) = exp(-2 pi^2 sigma^2 f^2) = 1/2``, so ``sigma = sqrt(ln 2 / 2) / (pi f50)``;
- the pixel aperture: a box of ``fill_factor`` times the pitch, integrated over.

The system MTF is the product of the three MTFs (diffraction: ``(2/pi)(acos v - v sqrt(1 - v^2))``,
``v = f lambda N``; Gaussian; ``sinc(f w)``), which the tests check against the tap kernel.
Vignetting: ``cos^4`` of the field angle times a lens term ``1 - loss (r / r_corner)^2``.

**Centre to corner** (optional: ``lens_mtf50_corner_lp_mm``): a lens resolves less towards the
edge of its field. The lens blur's sigma grows with the square of the field height ``rho``
(``r / r_corner`` about the principal point), the way the Seidel field aberrations that dominate
off axis (astigmatism, field curvature) grow, from the centre's MTF50 to the corner's:
``sigma(rho) = sigma_c + (sigma_corner - sigma_c) rho^2``. The PSF is made at ``FIELD_RINGS``
field heights and each output pixel takes the PSF interpolated linearly between its two
neighbouring rings (the image convolved with each ring's kernel, blended per pixel: the PSF of
every output pixel is then exactly the interpolated kernel).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.special import j1

from ..geometry.camera import Camera, rays_c

WAVELENGTH_M = (610e-9, 540e-9, 465e-9)  # centre wavelengths of the R, G, B channels (m)
SUPERSAMPLE = 9  # PSF grid points per pixel (odd: the centre sample sits on the tap centre)

# Brown coefficients (k1, k2, p1, p2) typical of each preset camera's lens class:
# a 17 mm machine-vision lens on a 2/3" sensor, -0.3 % at the corner (data sheets of the
# class give |distortion| < 0.5 %); paper B's 25 mm on a 32 x 24 mm sensor, -1 % at the corner.
LENS_DISTORTION = {
    "gd155000c-17mm": (-0.028, 0.0, 0.0, 0.0),
    "paper-b-vision": (-0.0156, 0.0, 0.0, 0.0),
}


FIELD_RINGS = 4  # field heights 0, 1/3, 2/3, 1 at which a centre-to-corner PSF is made


def lens_sigma_m(mtf50_lp_mm: float) -> float:
    """Sigma (m) of the Gaussian lens blur whose MTF is 1/2 at ``mtf50_lp_mm`` (lp/mm)."""
    f50 = mtf50_lp_mm * 1e3  # cycles per metre
    return math.sqrt(math.log(2) / 2) / (math.pi * f50)


def airy(r_m: np.ndarray, wavelength_m: float, f_number: float) -> np.ndarray:
    """Airy intensity (peak 1) at radius ``r_m`` (m) on the sensor."""
    x = np.pi * np.asarray(r_m, dtype=float) / (wavelength_m * f_number)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(x > 1e-9, 2 * j1(x) / x, 1.0)
    return v * v


def default_radius_px(pitch_m: float, f_number: float, wavelength_m: float) -> int:
    """Kernel radius (px) holding all but about 2 % of the Airy energy: the energy outside
    radius r is about ``2 lambda N / (pi^2 r)``, so r = 10 lambda N."""
    return max(4, math.ceil(10 * wavelength_m * f_number / pitch_m))


def psf_kernel(
    pitch_m: float,
    f_number: float,
    wavelength_m: float,
    mtf50_lp_mm: float,
    fill_factor: float = 1.0,
    radius_px: int | None = None,
    lens_sigma: float | None = None,
) -> np.ndarray:
    """The PSF as pixel taps ``(2 radius + 1, 2 radius + 1)``, float32, summing to 1;
    ``lens_sigma`` (m) replaces the lens blur's sigma from ``mtf50_lp_mm`` when given."""
    if radius_px is None:
        radius_px = default_radius_px(pitch_m, f_number, wavelength_m)
    n = (2 * radius_px + 1) * SUPERSAMPLE
    h = pitch_m / SUPERSAMPLE
    c = (np.arange(n) - (n - 1) / 2) * h
    X, Y = np.meshgrid(c, c)
    fine = airy(np.hypot(X, Y), wavelength_m, f_number)
    s = (lens_sigma if lens_sigma is not None else lens_sigma_m(mtf50_lp_mm)) / h  # in fine samples
    fine = cv2.GaussianBlur(fine, (0, 0), s, borderType=cv2.BORDER_CONSTANT)
    # pixel aperture: a box of fill * pitch around each tap centre (whole fine samples)
    w = 2 * int(round((fill_factor * SUPERSAMPLE - 1) / 2)) + 1  # odd: centred on the tap
    box = cv2.blur(fine, (w, w), borderType=cv2.BORDER_CONSTANT) * (w * w)
    taps = box[SUPERSAMPLE // 2 :: SUPERSAMPLE, SUPERSAMPLE // 2 :: SUPERSAMPLE]
    taps = taps[: 2 * radius_px + 1, : 2 * radius_px + 1]
    return (taps / taps.sum()).astype(np.float32)


def mtf_analytic(f_cy_px: np.ndarray, pitch_m: float, f_number: float, wavelength_m: float, mtf50_lp_mm: float,
                 fill_factor: float = 1.0) -> np.ndarray:  # fmt: skip
    """The system MTF at spatial frequencies ``f_cy_px`` (cycles per pixel): diffraction x
    Gaussian lens x pixel box (an independent construction of what :func:`psf_kernel` samples)."""
    f = np.asarray(f_cy_px, dtype=float) / pitch_m  # cycles per metre
    v = np.clip(f * wavelength_m * f_number, 0.0, 1.0)
    diff = (2 / np.pi) * (np.arccos(v) - v * np.sqrt(1 - v * v))
    s = lens_sigma_m(mtf50_lp_mm)
    gauss = np.exp(-2 * np.pi**2 * s * s * f * f)
    box = np.abs(np.sinc(f * fill_factor * pitch_m))
    return diff * gauss * box


def apply_psf(image: np.ndarray, kernels: list[np.ndarray]) -> np.ndarray:
    """Convolve each channel of ``image (h, w, c)`` float32 with its kernel (edges mirrored)."""
    out = np.empty_like(image)
    for ch in range(image.shape[2]):
        out[..., ch] = cv2.filter2D(image[..., ch], -1, kernels[ch], borderType=cv2.BORDER_REFLECT)
    return out


def field_sigmas_m(mtf50_lp_mm: float, mtf50_corner_lp_mm: float, rings: int = FIELD_RINGS) -> np.ndarray:
    """The lens blur's sigma (m) at ``rings`` field heights ``0 .. 1`` (module docstring:
    quadratic in the field height between the centre's and the corner's MTF50)."""
    rho = np.linspace(0.0, 1.0, rings)
    s_c, s_k = lens_sigma_m(mtf50_lp_mm), lens_sigma_m(mtf50_corner_lp_mm)
    return s_c + (s_k - s_c) * rho**2


def field_kernels(
    pitch_m: float, f_number: float, mtf50_lp_mm: float, mtf50_corner_lp_mm: float, fill_factor: float = 1.0
) -> list[list[np.ndarray]]:
    """The PSF of each field ring and colour channel (``[ring][channel]``, :func:`psf_kernel` with
    the ring's lens sigma from :func:`field_sigmas_m`), all of one radius: the diffraction's, or
    four of the widest lens sigmas if that is larger."""
    sig = field_sigmas_m(mtf50_lp_mm, mtf50_corner_lp_mm)
    return [
        [
            psf_kernel(
                pitch_m, f_number, lam, mtf50_lp_mm, fill_factor, lens_sigma=float(s),
                radius_px=max(default_radius_px(pitch_m, f_number, lam), math.ceil(4 * float(sig.max()) / pitch_m)),
            )
            for lam in WAVELENGTH_M
        ]
        for s in sig
    ]  # fmt: skip


def field_height(cam: Camera) -> np.ndarray:
    """``rho (h, w)`` float32: each pixel's distance from the principal point over the farthest
    corner's (0 on the axis, 1 at the corner farthest from it)."""
    u = np.arange(cam.width_px, dtype=np.float32) - np.float32(cam.cx_px)
    v = np.arange(cam.height_px, dtype=np.float32) - np.float32(cam.cy_px)
    r = np.hypot(u[None, :], v[:, None])
    return (r / r.max()).astype(np.float32)


def field_weights(rho: np.ndarray, rings: int = FIELD_RINGS) -> np.ndarray:
    """``(rings, h, w)`` float32: each pixel's weight of the PSF made at field height
    ``i / (rings - 1)``, linear between its two neighbouring rings (a pixel's weights sum to 1)."""
    t = np.clip(rho, 0.0, 1.0) * np.float32(rings - 1)
    lo = np.minimum(np.floor(t).astype(np.int32), rings - 2)
    f = (t - lo).astype(np.float32)  # weight of ring lo + 1
    w = np.zeros((rings,) + rho.shape, np.float32)
    for i in range(rings - 1):
        at = lo == i
        w[i][at] = 1.0 - f[at]
        w[i + 1][at] = f[at]
    return w


def apply_psf_field(image: np.ndarray, ring_kernels: list[list[np.ndarray]], weights: np.ndarray) -> np.ndarray:
    """Convolve ``image (h, w, c)`` float32 with a PSF that varies over the field:
    ``ring_kernels[i][ch]`` is channel ch's kernel at field height ``i / (rings - 1)`` and
    ``weights`` (:func:`field_weights`) blend the rings' results per pixel (edges mirrored)."""
    out = np.zeros_like(image)
    for i, ks in enumerate(ring_kernels):
        w = weights[i]
        for ch in range(image.shape[2]):
            out[..., ch] += w * cv2.filter2D(image[..., ch], -1, ks[ch], borderType=cv2.BORDER_REFLECT)
    return out


def vignetting(cam: Camera, lens_loss: float) -> np.ndarray:
    """Relative illumination ``(h, w)`` float32: ``cos^4`` of the field angle (of the
    undistorted ray through each pixel) times ``1 - lens_loss (r / r_corner)^2``."""
    u, v = np.meshgrid(np.arange(cam.width_px, dtype=float), np.arange(cam.height_px, dtype=float))
    ray = rays_c(cam, np.column_stack([u.ravel(), v.ravel()]))
    r2 = (ray[:, 0] ** 2 + ray[:, 1] ** 2).reshape(cam.height_px, cam.width_px)
    cos4 = 1.0 / (1.0 + r2) ** 2
    r2_corner = r2.max()
    return (cos4 * (1.0 - lens_loss * r2 / r2_corner)).astype(np.float32)
