"""Optics: the PSF kernel against the analytic system MTF, the lens term, vignetting."""

import math

import numpy as np
import pytest

from scenegen.camera import optics
from scenegen.geometry.camera import centred


def kernel_mtf(k: np.ndarray, f_cy_px: float) -> float:
    """|DTFT| of the tap kernel at ``f_cy_px`` along x."""
    r = (k.shape[1] - 1) // 2
    x = np.arange(-r, r + 1)
    return float(abs(np.sum(k.sum(axis=0) * np.exp(-2j * np.pi * f_cy_px * x))))


@pytest.mark.parametrize("f_number,mtf50,fill", [(5.6, 90.0, 1.0), (4.0, 60.0, 1.0), (11.0, 120.0, 0.5)])
def test_kernel_mtf_matches_the_analytic_product(f_number, mtf50, fill):
    """The sampled kernel's MTF equals diffraction x Gaussian lens x pixel box (an
    independent, closed-form construction) at frequencies up to 0.4 cycles/px, within the
    truncation of the Airy tails (about 2 % of the energy at the default radius)."""
    pitch, lam = 3.45e-6, 540e-9
    k = optics.psf_kernel(pitch, f_number, lam, mtf50, fill)
    assert k.shape[0] == 2 * optics.default_radius_px(pitch, f_number, lam) + 1
    assert k.sum() == pytest.approx(1.0, abs=1e-6)
    assert np.allclose(k, k[::-1, ::-1], atol=1e-7)
    for f in (0.1, 0.2, 0.3, 0.4):
        want = float(optics.mtf_analytic(f, pitch, f_number, lam, mtf50, fill))
        got = kernel_mtf(k, f)
        assert want - 0.005 < got < want + 0.03, f  # truncation only ever raises the MTF


def test_diffraction_grows_with_the_f_number():
    pitch, lam = 3.45e-6, 550e-9
    sharp = kernel_mtf(optics.psf_kernel(pitch, 2.8, lam, 1000.0), 0.3)
    soft = kernel_mtf(optics.psf_kernel(pitch, 16.0, lam, 1000.0), 0.3)
    assert soft < 0.75 * sharp


def test_lens_sigma_gives_half_contrast_at_mtf50():
    s = optics.lens_sigma_m(90.0)
    f = 90e3
    assert math.exp(-2 * math.pi**2 * s * s * f * f) == pytest.approx(0.5, rel=1e-12)


def test_airy_first_zero_at_1_22_lambda_n():
    lam, n = 550e-9, 4.0
    r0 = 1.2196698912665045 * lam * n  # first zero of J1 / pi
    assert optics.airy(np.array([0.0]), lam, n)[0] == pytest.approx(1.0)
    assert optics.airy(np.array([r0]), lam, n)[0] < 1e-10
    # the Gaussian approximation of the issue: sigma = 0.42 lambda N, 0.27 px at f/4 on 3.45 um
    assert 0.42 * lam * n / 3.45e-6 == pytest.approx(0.27, abs=0.005)


def test_vignetting_is_cos4_times_the_lens_term():
    cam = centred("t", 64, 48, 3.45e-6, 17e-3 / 40)  # a wide view: strong falloff
    v = optics.vignetting(cam, 0.3)
    corner = math.atan(math.hypot(cam.cx_px, cam.cy_px) / cam.f_px)
    assert v[0, 0] == pytest.approx(math.cos(corner) ** 4 * 0.7, rel=1e-5)
    c = v[24, 32]  # half a pixel from the centre
    assert c == pytest.approx(1.0, abs=1e-3)
    assert np.all(np.diff(v[24, 32:]) < 0)  # falls off monotonically outwards


def test_the_psf_widens_from_centre_to_corner_as_the_lens_model_says():
    """A point source on the axis and one off axis, through the field-dependent PSF: each spot's
    MTF is the closed-form diffraction x Gaussian x box product (:func:`optics.mtf_analytic`) with
    the lens sigma the field height gives by hand (quadratic from the centre's MTF50 to the
    corner's); the uniform PSF's spot is the same everywhere."""
    pitch, f_number, centre, corner = 3.45e-6, 5.6, 90.0, 40.0
    cam = centred("t", 401, 301, pitch, 17e-3)
    sig = optics.field_sigmas_m(centre, corner)
    assert sig[0] == pytest.approx(optics.lens_sigma_m(centre)) and sig[-1] == pytest.approx(
        optics.lens_sigma_m(corner)
    )
    lam = optics.WAVELENGTH_M[1]
    kernels = [[optics.psf_kernel(pitch, f_number, lam, centre, lens_sigma=float(s), radius_px=12)] for s in sig]
    rho = optics.field_height(cam)
    assert rho[150, 200] == 0.0 and rho[0, 0] == pytest.approx(1.0)
    # an off-axis pixel at two thirds of the field height (a ring of the PSF, to 0.2 %)
    v0, u0 = 150 + 60, 200 + int(round(np.sqrt((2 / 3 * 250.0) ** 2 - 60.0**2)))
    rho_px = float(rho[v0, u0])
    assert abs(rho_px - 2 / 3) < 2e-3
    img = np.zeros((301, 401, 1), np.float32)
    img[150, 200] = img[v0, u0] = 1.0
    weights = optics.field_weights(rho)
    assert np.allclose(weights.sum(axis=0), 1.0) and weights[0][150, 200] == 1.0
    out = optics.apply_psf_field(img, kernels, weights)[..., 0]
    assert out.sum() == pytest.approx(2.0, rel=1e-3)
    for (v, u), r in (((150, 200), 0.0), ((v0, u0), rho_px)):
        spot = out[v - 12 : v + 13, u - 12 : u + 13]
        s_lens = optics.lens_sigma_m(centre) + (optics.lens_sigma_m(corner) - optics.lens_sigma_m(centre)) * r * r
        f50 = math.sqrt(math.log(2) / 2) / (math.pi * s_lens) / 1e3  # lp/mm of that sigma
        for f in (0.1, 0.2, 0.3):
            want = float(optics.mtf_analytic(f, pitch, f_number, lam, f50))
            assert want - 0.005 < kernel_mtf(spot / spot.sum(), f) < want + 0.03, (r, f)
    # the off-axis spot is measurably softer than the axis's
    ratio = kernel_mtf(out[v0 - 12 : v0 + 13, u0 - 12 : u0 + 13], 0.25) / kernel_mtf(out[138:163, 188:213], 0.25)
    assert ratio < 0.9
