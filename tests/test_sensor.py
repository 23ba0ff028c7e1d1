"""The EMVA 1288 sensor model on flat fields: photon transfer, saturation, fixed patterns."""

import numpy as np
import pytest

from scenegen.camera import sensor as sen
from scenegen.flight.gps_imu import sensor_rng

SPEC = sen.SENSORS["gd155000c-17mm"]


def test_photon_transfer_line_slope_is_the_gain_and_intercept_the_dark_variance():
    """EMVA 1288 method: two frames per level, variance from their difference (FPN cancels),
    mean above black; the fitted line has slope K and intercept K^2 sigma_d^2 + 1/12."""
    shape = (256, 256)
    fpn = sen.fixed_patterns(shape, SPEC, np.random.default_rng(1))
    t = 1e-3
    means, variances = [], []
    for i, level in enumerate(np.linspace(200, 8000, 9)):
        ph = np.full(shape, level / SPEC.qe[1], np.float32)
        a = sen.capture(ph, SPEC.qe[1], SPEC, t, 0.0, fpn, np.random.default_rng(10 + 2 * i)).astype(float)
        b = sen.capture(ph, SPEC.qe[1], SPEC, t, 0.0, fpn, np.random.default_rng(11 + 2 * i)).astype(float)
        means.append(0.5 * (a.mean() + b.mean()) - SPEC.black_dn)
        variances.append(np.var(a - b) / 2)
    slope, intercept = np.polyfit(means, variances, 1)
    K = SPEC.base_gain()
    assert slope == pytest.approx(K, rel=0.03)
    dark_var = K * K * (SPEC.dark_noise_e**2 + SPEC.dark_current_e_s * t) + 1 / 12
    assert intercept == pytest.approx(dark_var, abs=0.35)


def test_gain_in_db_scales_the_system_gain():
    shape = (128, 128)
    fpn = (np.ones(shape, np.float32), np.zeros(shape, np.float32))
    ph = np.full(shape, 1000.0, np.float32)
    lo = sen.capture(ph, 0.64, SPEC, 1e-3, 0.0, fpn, np.random.default_rng(3)).mean() - SPEC.black_dn
    hi = sen.capture(ph, 0.64, SPEC, 1e-3, 12.0, fpn, np.random.default_rng(3)).mean() - SPEC.black_dn
    assert hi / lo == pytest.approx(10 ** (12 / 20), rel=0.01)


def test_full_well_saturates():
    shape = (32, 32)
    fpn = sen.fixed_patterns(shape, SPEC, np.random.default_rng(2))
    dn = sen.capture(np.full(shape, 1e6, np.float32), 0.64, SPEC, 1e-3, 0.0, fpn, np.random.default_rng(4))
    assert np.all(dn == round(SPEC.black_dn + SPEC.base_gain() * SPEC.full_well_e))
    assert SPEC.dynamic_range_db == pytest.approx(73.2, abs=0.2)


def test_fixed_patterns_are_per_camera():
    a = sen.fixed_patterns((64, 64), SPEC, sensor_rng(7, "sensor-fpn"))
    b = sen.fixed_patterns((64, 64), SPEC, sensor_rng(7, "sensor-fpn"))
    c = sen.fixed_patterns((64, 64), SPEC, sensor_rng(8, "sensor-fpn"))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert np.std(a[0]) == pytest.approx(SPEC.prnu, rel=0.1)
    assert np.std(a[1]) == pytest.approx(SPEC.dsnu_e, rel=0.1)


def test_binned_sensor_scales_like_summed_pixels():
    b = sen.sensor_for("gd155000c-17mm", 4 * 3.45e-6)
    assert b.full_well_e == pytest.approx(16 * SPEC.full_well_e)
    assert b.dark_noise_e == pytest.approx(4 * SPEC.dark_noise_e)
    assert b.dynamic_range_db == pytest.approx(SPEC.dynamic_range_db + 20 * np.log10(4), abs=1e-9)


def test_radiometry_of_a_meadow_by_hand():
    """A 12 % reflectance under 1.3 W/m^2/nm (100 nm band) at f/5.6, 1 ms, 3.45 um, 540 nm:
    E = 0.12 * 130 * 0.9 / (4 * 31.36) = 0.1119 W/m^2; 0.1119 * 1.19e-11 m^2 * 1e-3 s /
    3.68e-19 J = 3,620 photons."""
    E = sen.sensor_irradiance_w_m2(0.12, 1.3, 5.6)
    assert E == pytest.approx(0.12 * 130 * 0.9 / (4 * 5.6**2))
    n = sen.photons(E, 3.45e-6, 1e-3, 540e-9)
    assert n == pytest.approx(3620, rel=0.01)


def test_the_noiseless_chain_is_the_expected_signal_digitised():
    """``capture_mean``: the expected electrons (qe times photons, plus the mean dark current)
    through the same gain, ADC and full well as ``capture``, and the mean of ``capture`` over
    its noise."""
    shape = (256, 256)
    flat = (np.ones(shape, np.float32), np.zeros(shape, np.float32))  # no fixed pattern
    t, qe = 2e-3, SPEC.qe[1]
    for level, gain_db in ((800.0, 0.0), (5000.0, 6.0)):
        ph = np.full(shape, level, np.float32)
        got = sen.capture_mean(ph, qe, SPEC, t, gain_db)
        K = SPEC.base_gain() * 10 ** (gain_db / 20)
        expected_dn = SPEC.black_dn + K * (qe * level + SPEC.dark_current_e_s * t)
        assert np.all(got == round(expected_dn))
        noisy = sen.capture(ph, qe, SPEC, t, gain_db, flat, np.random.default_rng(5)).astype(float)
        assert noisy.mean() == pytest.approx(expected_dn, abs=0.05)
        assert noisy.std() > 1.0  # the noise it leaves out is there in capture
    full = sen.capture_mean(np.full(shape, 1e6, np.float32), qe, SPEC, t, 0.0)
    assert np.all(full == round(SPEC.black_dn + SPEC.base_gain() * SPEC.full_well_e))
