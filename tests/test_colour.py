"""Colour: sRGB curves, the RGGB mosaic against OpenCV's demosaicing, white balance."""

import numpy as np
import pytest

from scenegen import colour
from scenegen.camera import cfa


def test_srgb_round_trip_is_exact_on_8_bits():
    v = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    assert np.array_equal(colour.srgb_from_linear(colour.linear_from_srgb(v)), v)
    assert colour.linear_from_srgb(np.array([[[0, 255, 128]]], np.uint8))[0, 0] == pytest.approx(
        [0.0, 1.0, 0.2158605], abs=1e-6
    )


def test_srgb_curves_are_the_iec_formulas_and_the_8_bit_lookup_is_the_float_curve(rng):
    # the curves written out in float64 (IEC 61966-2-1), an independent form of the float32 code
    lin = np.concatenate([np.linspace(-0.1, 0.01, 5001), rng.uniform(0.0, 1.2, 20000)]).astype(np.float32)
    c = np.clip(lin.astype(np.float64), 0.0, 1.0)
    ref = 255.0 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    out = colour.srgb_from_linear_float(lin)
    assert out.dtype == np.float32 and out.shape == lin.shape
    assert np.max(np.abs(out - ref)) < 1e-4
    assert np.array_equal(colour.srgb_from_linear(lin), np.clip(np.rint(ref), 0, 255).astype(np.uint8))
    # uint8 input is looked up: the same float32 numbers as the curve on those values, any shape
    u8 = rng.integers(0, 256, (37, 41, 3), dtype=np.uint8)
    assert np.array_equal(colour.linear_from_srgb(u8), colour.linear_from_srgb_float(u8.astype(np.float32)))
    assert colour.linear_from_srgb(u8[..., 1:2]).shape == (37, 41, 1)
    v = np.arange(256) / 255.0
    ref_lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    assert np.max(np.abs(colour.linear_from_srgb(np.arange(256, dtype=np.uint8)) - ref_lin)) < 1e-6


@pytest.mark.parametrize("rgb", [(1000, 0, 0), (0, 1000, 0), (0, 0, 1000), (900, 500, 200)])
def test_mosaic_and_demosaic_recover_a_flat_colour(rgb):
    img = np.broadcast_to(np.array(rgb, np.uint16), (16, 20, 3)).copy()
    raw = cfa.mosaic_rggb(img)
    assert raw[0, 0] == rgb[0] and raw[1, 1] == rgb[2] and raw[0, 1] == rgb[1] and raw[1, 0] == rgb[1]
    out = cfa.demosaic(raw)
    assert np.array_equal(out[4:-4, 4:-4], img[4:-4, 4:-4])


def test_channel_of_site_is_rggb():
    ch = cfa.channel_of_site(4, 4)
    assert ch[:2, :2].tolist() == [[0, 1], [1, 2]]


def test_white_balance_makes_grey_neutral():
    qe = (0.52, 0.64, 0.50)
    g = cfa.white_balance_gains(qe)
    assert np.allclose(np.array(qe) * g, qe[1])
