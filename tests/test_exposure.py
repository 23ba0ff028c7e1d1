"""Auto-exposure: the controller against a closed-form lag and a single-frame split by hand, the
meter against the rendered images it predicts."""

import math

import cv2
import numpy as np
import pytest

from scenegen import colour, scenario
from scenegen.camera import exposure
from scenegen.camera import sensor as image_sensor
from scenegen.plan import make_plan

SPEC = image_sensor.sensor_for("gd155000c-17mm", 3.45e-6)


def test_without_a_lag_every_frame_gets_the_single_frame_setting(rng):
    rate = 10 ** rng.uniform(4, 8, 40)  # e-/s: from too dark (gain) to too bright (shortest exposure)
    t = np.arange(40) * 0.5
    e, g = exposure.schedule(rate, t, SPEC.full_well_e, 0.18, 0.004, 0.0)
    # the single-frame split by hand: 18 % of full well by exposure first (2e-5 s .. the 4 ms
    # blur budget), the rest by gain (up to 24 dB)
    want_e = 0.18 * SPEC.full_well_e
    t_hand = np.clip(want_e / rate, 2e-5, 0.004)
    g_hand = np.minimum(20 * np.log10(np.maximum(1.0, want_e / (rate * t_hand))), 24.0)
    np.testing.assert_allclose(e, t_hand, rtol=1e-12)
    np.testing.assert_allclose(g, g_hand, rtol=1e-9, atol=1e-9)
    assert (g > 0).any() and (g == 0).any() and (g == 24.0).any()
    ok = (g > 0) & (g < 24.0)  # where the gain is at work and not at its limit, the target is met
    np.testing.assert_allclose(rate[ok] * e[ok] * 10 ** (g[ok] / 20), want_e, rtol=1e-9)


@pytest.mark.parametrize("tau", [0.43, 2.0])
def test_a_step_in_brightness_is_followed_with_the_time_constant(tau):
    """Ground 4x darker from t = 5 s: the log of exposure x gain approaches the new value as
    1 - exp(-(t - 5) / tau) (the sampled first-order lag is exact at the frames)."""
    t = np.arange(0, 20, 0.5)
    rate = np.where(t < 5.0, 1e6, 2.5e5)  # e-/s at unit gain: 1.9 ms, then 7.6 ms wanted
    e, g = exposure.schedule(rate, t, SPEC.full_well_e, 0.18, 0.004, tau)
    total = np.log(e * 10 ** (g / 20))
    w0, w1 = np.log(0.18 * SPEC.full_well_e / 1e6), np.log(0.18 * SPEC.full_well_e / 2.5e5)
    expect = np.where(t < 5.0, w0, w1 + (w0 - w1) * np.exp(-(t - 5.0 + 0.5) / tau))
    # the first darker frame (t = 5) already moves by 1 - exp(-0.5 / tau): the lag starts one frame back
    np.testing.assert_allclose(total, expect, atol=1e-12)
    # the exposure opens first (to its 4 ms budget), then the gain rises
    assert np.all(np.diff(e) >= -1e-15) and e.max() == pytest.approx(0.004)
    assert g[-1] == pytest.approx(20 * math.log10(math.exp(expect[-1]) / 0.004), rel=1e-9)
    assert g[t < 5.0].max() == 0.0


def test_the_meter_tracks_the_rendered_images(tiny_nav_dataset):
    """The meter reads the ground from the geometry; the rendered frames' mean linear green is
    an independent measurement of what it should read (objects and markers included there)."""
    d, _ = tiny_nav_dataset
    s = scenario.from_dict(d.manifest["scenario"])
    p = make_plan(s)
    m = exposure.metered_reflectance(p.scene(), p.camera, p.C_wc, p.pos_w)
    names = sorted((d.root / "images").iterdir())
    img = np.array([colour.linear_from_srgb(cv2.imread(str(n))[..., 1:2]).mean() for n in names])
    assert len(img) == len(m)
    ratio = m / img
    assert 0.75 < ratio.min() and ratio.max() < 1.33, (ratio.min(), ratio.max())
    assert img.max() / img.min() > 1.5  # the flight sees darker and brighter ground ...
    assert np.corrcoef(np.log(m), np.log(img))[0, 1] > 0.9  # ... and the meter follows it


def test_the_meter_ignores_rays_that_miss_the_ground():
    s = scenario.load("ci-nav-clean")
    p = make_plan(s)
    meter = exposure.Meter(p.scene(), p.camera)
    # C_wc = I: the optical axis is w's z, up; no ray meets the ground and nothing is metered
    assert np.isnan(exposure.ground_hits(p.terrain, np.eye(3), p.pos_w[0], meter.rays)).all()
    assert math.isnan(meter.reflectance(np.eye(3), p.pos_w[0]))
    # looking down, every ray meets the relief at its height
    P = exposure.ground_hits(p.terrain, p.C_wc[0], p.pos_w[0], meter.rays)
    from scenegen.world.relief import height_points

    np.testing.assert_allclose(P[:, 2], height_points(p.terrain, P[:, 0], P[:, 1]), atol=1e-3)
