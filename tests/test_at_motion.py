"""The AT with the camera's motion (estimators.at.motion): a planted time offset recovered within
its sigma, a rolling-shutter block's EO restored by the line model, the rates against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.at.collinearity import project
from estimators.at.motion import LineModel, adjust_motion, image_rates, line_poses
from estimators.at.problem import ATConfig, Block
from scenegen.geometry.rolling import LineTiming

C_M, PIX, W, H = 0.017, 3.45e-6, 2456, 2058
SPEED, ALT, RATE_HZ = 10.0, 200.0, 2.0


def _flight(n_per_strip=14):
    """Two strips flown both ways: true EO (m, 6), times (m,), strips (m,), true rates (m, 6)."""
    eo, t, strip, rates = [], [], [], []
    for s, (y, sign) in enumerate(((0.0, 1.0), (60.0, -1.0))):
        for i in range(n_per_strip):
            k = len(eo)
            x = sign * (i - n_per_strip / 2) * SPEED / RATE_HZ
            kappa = 0.0 if sign > 0 else np.pi
            eo.append([x, y, ALT, 0.0, 0.0, kappa])  # steady: the rates are the flight's
            t.append(k / RATE_HZ + 20.0 * s)
            strip.append(s)
            rates.append([sign * SPEED, 0.0, 0.0, 0.0, 0.0, 0.0])
    return np.array(eo), np.array(t), np.array(strip), np.array(rates)


def _points(rng, n=1500):
    xy = np.column_stack([rng.uniform(-80, 80, n), rng.uniform(-45, 105, n)])
    return np.column_stack([xy, rng.uniform(-5.0, 5.0, n)])


def _observe(eo, rates, X, lines: LineModel | None, rng, sigma_px=0.3):
    """Every point's photo coordinates in every image that sees it: through its own line's pose
    (solved by iteration) for a rolling shutter."""
    m, k = len(eo), len(X)
    img, pt = np.repeat(np.arange(m), k), np.tile(np.arange(k), m)
    xy = project(eo[img], X[pt], C_M)
    if lines is not None:
        for _ in range(8):
            xy = project(line_poses(eo, rates, img, lines.dt_s(xy, PIX)), X[pt], C_M)
    inside = (np.abs(xy[:, 0]) < W * PIX / 2 * 0.95) & (np.abs(xy[:, 1]) < H * PIX / 2 * 0.95)
    img, pt, xy = img[inside], pt[inside], xy[inside]
    seen = np.bincount(pt, minlength=k) >= 2
    keep = seen[pt]
    return img[keep], pt[keep], xy[keep] + rng.standard_normal((keep.sum(), 2)) * sigma_px * PIX


def _block(eo_prior, sig, strip, img, pt, xy, k):
    return Block(tuple(f"{i:06d}.png" for i in range(len(eo_prior))), strip, C_M, PIX, eo_prior, sig, img, pt, xy, k)


def _sigmas(m, pos_m, att_deg):
    return np.tile([pos_m] * 3 + [np.radians(att_deg)] * 3, (m, 1))


def test_rates_from_the_eo_are_the_flights():
    eo, t, strip, rates = _flight()
    r = image_rates(eo, t, strip)
    assert np.abs(r[:, :3] - rates[:, :3]).max() < 1e-9
    assert np.abs(r[:, 3:]).max() < 1e-9


def test_planted_time_offset_recovered_within_its_sigma():
    """Priors recorded 20 ms before the exposures (a trigger latency) with RTK-grade sigmas:
    the offset comes back within 3 sigma, and sigma below 1 ms (the issue's target)."""
    rng = np.random.default_rng(11)
    eo, t, strip, rates = _flight()
    X = _points(rng)
    img, pt, xy = _observe(eo, rates, X, None, rng)
    sig = _sigmas(len(eo), 0.02, 0.01)
    latency = 0.020
    prior = eo.copy()
    prior[:, :3] -= rates[:, :3] * latency
    prior += rng.standard_normal(prior.shape) * sig
    block = _block(prior, sig, strip, img, pt, xy, len(X))
    r = adjust_motion(block, ATConfig(sigma_image_px=0.3, thin_per_cell=0), t, None, time_offset=True)
    assert r.time_offset_sigma_s < 1e-3
    assert abs(r.time_offset_s - latency) < 3 * r.time_offset_sigma_s
    pos = np.sqrt(np.mean((r.at.eo[:, :3] - eo[:, :3]) ** 2))
    assert pos < 0.05  # the block back on its true positions (the offset's 0.2 m gone)


def test_rolling_shutter_block_restored_by_the_line_model():
    """Observations through a 33 ms rolling shutter (the image sheared by 0.33 m of motion): the
    global-shutter AT bends the block (ground X error, attitudes), the line model does not."""
    rng = np.random.default_rng(12)
    eo, t, strip, rates = _flight()
    X = _points(rng)
    lines = LineModel(LineTiming(0.033, "top-down", W, H), (W - 1) / 2, (H - 1) / 2)
    img, pt, xy = _observe(eo, rates, X, lines, rng)
    sig = _sigmas(len(eo), 0.05, 0.05)
    prior = eo + rng.standard_normal(eo.shape) * sig
    block = _block(prior, sig, strip, img, pt, xy, len(X))
    cfg = ATConfig(sigma_image_px=0.3, thin_per_cell=0)
    off = adjust_motion(block, cfg, t, None, time_offset=False)
    on = adjust_motion(block, cfg, t, lines, time_offset=False)

    def gp_x(r):
        e = r.at.X_w[:, 0] - X[:, 0]
        return float(np.sqrt(np.nanmean(e**2)))

    def att(r):
        return float(np.sqrt(np.mean((r.at.eo[:, 3:] - eo[:, 3:]) ** 2)))

    assert on.correction_rms_px > 1.0  # the shutter moved the observations by pixels
    assert gp_x(on) < 0.5 * gp_x(off)
    assert att(on) < 0.7 * att(off)
    assert on.at.sigma_image_estimated_px == pytest.approx(0.3, rel=0.05)  # the residuals are the noise


def test_the_line_models_jacobians_against_finite_differences_of_the_rolling_collinearity():
    """The AT's rolling-shutter observation is ``xy - shift`` with the shift held, linearised by the
    global collinearity's Jacobians (estimators.at.motion). Against central differences of the
    exact rolling-shutter collinearity (each observation through its own line's pose, the image's
    EO moved by the held rates over the line's time) they agree within the neglected part, the
    shift's own derivatives, of the order of |v dt| / Z + |w dt| (measured 3.5e-3 of the largest
    entry per column at 10 m/s, 200 m, 33 ms and 0.02 rad/s; below 5e-3 asked); with the rates
    zero the two are one function and agree to the differences' accuracy (1e-10)."""
    from estimators.at.collinearity import jacobians

    rng = np.random.default_rng(5)
    eo, t, strip, rates = _flight(6)
    rates = rates + np.column_stack([np.zeros((len(eo), 3)), rng.normal(0, 0.02, (len(eo), 3))])  # turning too
    lines = LineModel(LineTiming(0.033, "top-down", W, H), (W - 1) / 2, (H - 1) / 2)
    X = _points(rng, 60)
    img, pt, xy = _observe(eo, rates, X, lines, rng, sigma_px=0.0)
    dt = lines.dt_s(xy, PIX)  # the observed lines' times, held

    def rolling(e, Xw, r):
        return project(line_poses(e, r, img, dt), Xw[pt], C_M)

    _, J_eo, J_X = jacobians(eo, X[pt], C_M, img)
    worst = []
    for r, tol in ((rates, 5e-3), (np.zeros_like(rates), 1e-6)):
        F_eo = np.zeros_like(J_eo)
        for c in range(6):
            h = 1e-3 if c < 3 else 1e-6
            d = np.zeros(6)
            d[c] = h
            F_eo[:, :, c] = (rolling(eo + d, X, r) - rolling(eo - d, X, r)) / (2 * h)
        F_X = np.zeros_like(J_X)
        for c in range(3):
            d = np.zeros(3)
            d[c] = 1e-3
            F_X[:, :, c] = (rolling(eo, X + d, r) - rolling(eo, X - d, r)) / 2e-3
        for J, F in ((J_eo, F_eo), (J_X, F_X)):
            rel = np.abs(F - J).max(axis=(0, 1)) / np.abs(J).max(axis=(0, 1))
            assert rel.max() < tol, (tol, rel)
            worst.append(rel.max())
    assert worst[0] > 1e-5 and worst[0] > 30 * max(worst[2:])  # the neglected part is there, and small
