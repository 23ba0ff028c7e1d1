"""Colour: sRGB curves, the RGGB mosaic against OpenCV's demosaicing, white balance."""

import numpy as np
import pytest

from scenegen import colour


def test_srgb_round_trip_is_exact_on_8_bits():
    v = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    assert np.array_equal(colour.srgb_from_linear(colour.linear_from_srgb(v)), v)
    assert colour.linear_from_srgb(np.array([[[0, 255, 128]]], np.uint8))[0, 0] == pytest.approx(
        [0.0, 1.0, 0.2158605], abs=1e-6
    )


@pytest.mark.parametrize("rgb", [(1000, 0, 0), (0, 1000, 0), (0, 0, 1000), (900, 500, 200)])
def test_mosaic_and_demosaic_recover_a_flat_colour(rgb):
    img = np.broadcast_to(np.array(rgb, np.uint16), (16, 20, 3)).copy()
    raw = colour.mosaic_rggb(img)
    assert raw[0, 0] == rgb[0] and raw[1, 1] == rgb[2] and raw[0, 1] == rgb[1] and raw[1, 0] == rgb[1]
    out = colour.demosaic(raw)
    assert np.array_equal(out[4:-4, 4:-4], img[4:-4, 4:-4])


def test_channel_of_site_is_rggb():
    ch = colour.channel_of_site(4, 4)
    assert ch[:2, :2].tolist() == [[0, 1], [1, 2]]


def test_white_balance_makes_grey_neutral():
    qe = (0.52, 0.64, 0.50)
    g = colour.white_balance_gains(qe)
    assert np.allclose(np.array(qe) * g, qe[1])
