"""The camera's motion in the adjustment: a rolling shutter's lines and a block-wide time offset.

**Rates.** Each image's velocity ``v`` (m/s, w) and angular rate ``w`` (rad/s, p axes) come from
the current EO of its neighbours in its strip (central differences over their times, one-sided
at a strip's ends), held during one adjustment and taken again from its result.

**Rolling shutter** (``cfg.rolling_shutter``). An observation on line ``r`` was seen ``dt(r)``
after its image's time (:mod:`scenegen.geometry.rolling`: the middle line's), from the pose
``(X_c + v dt, C_wp expm([w dt]x))``. The adjustment keeps its global-shutter collinearity
(eq. 1) and the observations are corrected instead: each by the difference between its point's
projection through its line's pose and through its image's pose, at the current estimates;
the block is adjusted again and the rates taken anew, until the EO moves by less than the AT's
tolerances. The fixed point is the least-squares solution of the rolling-shutter collinearity
with the rates held (the correction's own derivatives, relative size ``|shift| / Z``, left out).
ODM corrects its features the same way before OpenSfM's global-shutter bundle; Pix4D and
Metashape refine the rates as unknowns.

**Time offset** (``cfg.time_offset``). The GPS/IMU EO was recorded at the stamped time and the
exposure came ``dt0`` later (trigger latency): the EO priors become ``y_e + (v dt0, w dt0)``,
``dt0`` one unknown for the block. It is profiled: the adjustment's cost ``v^T P v`` at three
offsets, with the image sigma and the rejections of a first adjustment held, is a parabola in
``dt0`` (the priors are linear in it); its vertex is the estimate and its curvature gives the
posterior sigma, ``sigma0 sqrt(2 / cost'')`` (the profile of a least-squares cost is
``min + (dt0 - est)^2 / sigma_apriori^2``). It needs strips flown both ways (a constant
along-track shift of one direction is the datum's) and priors of centimetres (RTK, PPK).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from scenegen.geometry.rolling import LineTiming
from scenegen.geometry.rotations import opk_from_C_wp, rotvec_exp, rotvec_log

from .bundle import adjust
from .collinearity import R_from_opk, project
from .problem import ATConfig, ATError, ATResult, Block

MAX_OUTER = 6  # adjustments with the rates taken anew, at most
PROFILE_STEP_S = 0.01  # the profile's half-width (s)


@dataclass(frozen=True)
class LineModel:
    """When each observation's line was exposed: the camera's line timing and its pixel grid."""

    timing: LineTiming
    cx_px: float  # principal point (px, OpenCV convention)
    cy_px: float

    def dt_s(self, xy_m: np.ndarray, pixel_m: float) -> np.ndarray:
        """Line time (s) after the image's of photo coordinates ``xy_m`` (n, 2) (m, frame p)."""
        uv = np.column_stack([xy_m[:, 0] / pixel_m + self.cx_px, -xy_m[:, 1] / pixel_m + self.cy_px])
        return self.timing.dt_s(uv)


@dataclass(frozen=True)
class MotionResult:
    """An adjustment with the camera's motion modelled."""

    at: ATResult  # the final adjustment (its observations corrected, its priors shifted)
    rates: np.ndarray  # (m, 6) the images' held v (m/s, w) and w (rad/s, p axes)
    time_offset_s: float | None  # the block's exposure after its stamps (s); None: not estimated
    time_offset_sigma_s: float | None  # its posterior sigma (s)
    correction_rms_px: float  # RMS of the rolling-shutter corrections of the observations (px; 0: none)
    adjustments: int  # adjustments run


def image_rates(eo: np.ndarray, t_s: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """Every image's velocity (m/s, w) and angular rate (rad/s, p axes), ``(m, 6)``, from its
    strip neighbours' EO (central differences; one-sided at a strip's ends; zero for a strip of
    one image)."""
    eo, t_s, strip = np.asarray(eo, float), np.asarray(t_s, float), np.asarray(strip)
    m = len(eo)
    out = np.zeros((m, 6))
    C = np.swapaxes(R_from_opk(eo[:, 3:]), 1, 2)  # C_wp
    for s in np.unique(strip):
        idx = np.flatnonzero(strip == s)
        idx = idx[np.argsort(t_s[idx], kind="stable")]
        if len(idx) < 2:
            continue
        a, b = idx[:-1], idx[1:]
        dt = t_s[b] - t_s[a]
        if np.any(dt <= 0):
            raise ATError(f"rates: images of strip {s} share a time; the motion needs distinct times")
        v = (eo[b, :3] - eo[a, :3]) / dt[:, None]  # per interval
        w = rotvec_log(np.swapaxes(C[a], 1, 2) @ C[b]) / dt[:, None]
        seg = np.column_stack([v, w])
        per = np.empty((len(idx), 6))
        per[0], per[-1] = seg[0], seg[-1]
        per[1:-1] = 0.5 * (seg[:-1] + seg[1:])
        out[idx] = per
    return out


def line_poses(eo: np.ndarray, rates: np.ndarray, image: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
    """The EO (n, 6) of each observation's line: its image's EO moved by the held rates over
    ``dt_s`` (n,) (s)."""
    e, r = eo[image], rates[image]
    C = np.swapaxes(R_from_opk(e[:, 3:]), 1, 2) @ rotvec_exp(r[:, 3:] * dt_s[:, None])
    return np.column_stack([e[:, :3] + r[:, :3] * dt_s[:, None], opk_from_C_wp(C)])


def corrected_xy(block: Block, eo: np.ndarray, X_w: np.ndarray, rates: np.ndarray, lines: LineModel) -> np.ndarray:
    """The observations (n, 2) (m) moved to where a global shutter at the image's pose would have
    seen their points: ``xy - (xy(line pose) - xy(image pose))`` at the estimates ``eo``, ``X_w``;
    observations of points without an estimate stay."""
    X = X_w[block.point]
    ok = np.all(np.isfinite(X), axis=1)
    out = block.xy_m.copy()
    if not ok.any():
        return out
    img, Xo = block.image[ok], X[ok]
    dt = lines.dt_s(block.xy_m[ok], block.pixel_m)
    shift = project(line_poses(eo, rates, img, dt), Xo, block.c_m) - project(eo[img], Xo, block.c_m)
    out[ok] -= shift
    return out


def shifted_priors(eo_prior: np.ndarray, rates: np.ndarray, offset_s: float) -> np.ndarray:
    """The GPS/IMU EO moved ``offset_s`` later along the images' motion (m, 6)."""
    return line_poses(eo_prior, rates, np.arange(len(eo_prior)), np.full(len(eo_prior), float(offset_s)))


def _cost(res: ATResult) -> float:
    return float(res.sigma0**2 * res.redundancy)


def _profile(block: Block, prior0: np.ndarray, rates: np.ndarray, cfg: ATConfig, centre_s: float):
    """The time offset's estimate and posterior sigma (s) by the cost's parabola through three
    offsets around ``centre_s``, the block's observations and weights held (module docstring)."""
    h = PROFILE_STEP_S
    xs = np.array([centre_s - h, centre_s, centre_s + h])
    costs, sig0 = [], []
    for x in xs:
        r = adjust(replace(block, eo_prior=shifted_priors(prior0, rates, x)), cfg)
        costs.append(_cost(r))
        sig0.append(r.sigma0)
    c = np.polyfit(xs - centre_s, costs, 2)
    if c[0] <= 0:
        raise ATError("time offset: the block's cost has no minimum in it (strips flown one way only?)")
    est = centre_s - c[1] / (2 * c[0])
    sigma = float(np.median(sig0)) * np.sqrt(2.0 / (2.0 * c[0]))
    return float(est), float(sigma)


def adjust_motion(
    block: Block, cfg: ATConfig, t_s: np.ndarray, lines: LineModel | None, time_offset: bool
) -> MotionResult:
    """Adjust ``block`` with its images' motion modelled: a rolling shutter's lines (``lines``;
    None: a global shutter) and, with ``time_offset``, a block-wide offset of the exposures after
    their stamps ``t_s`` (m,) (s). Returns a :class:`MotionResult` (module docstring)."""
    res = adjust(block, cfg)
    n_adj = 1
    offset, sigma = (0.0, None) if time_offset else (None, None)
    rates = image_rates(res.eo, t_s, block.strip)
    b = block
    for _ in range(MAX_OUTER):
        b = block
        if lines is not None:
            b = replace(b, xy_m=corrected_xy(block, res.eo, res.X_w, rates, lines))
        if time_offset:
            held = replace(cfg, estimate_image_sigma=False, sigma_image_px=res.sigma_image_px, reject_k=0.0)
            keep = ~res.rejected
            pb = _drop_observations(b, keep)
            offset, sigma = _profile(pb, block.eo_prior, rates, held, offset)
            n_adj += 3
            b = replace(b, eo_prior=shifted_priors(block.eo_prior, rates, offset))
        new = adjust(b, cfg)
        n_adj += 1
        d = np.abs(new.eo - res.eo)
        res = new
        rates = image_rates(res.eo, t_s, block.strip)
        if d[:, :3].max() < cfg.tol_position_m and d[:, 3:].max() < cfg.tol_angle_rad:
            break
    corr = 0.0
    if lines is not None:
        corr = float(np.sqrt(np.mean(np.sum((b.xy_m - block.xy_m) ** 2, axis=1))) / block.pixel_m)
    return MotionResult(res, rates, offset, sigma, corr, n_adj)


def _drop_observations(block: Block, keep: np.ndarray) -> Block:
    """``block`` without the observations ``~keep`` (points keep their indices)."""
    return replace(block, image=block.image[keep], point=block.point[keep], xy_m=block.xy_m[keep])
