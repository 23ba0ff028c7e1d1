"""The rig's timing in the navigation filter: the camera-IMU time offset as a filter state
(docs/nav.md, "The camera's clock") and a rolling shutter's row times ("A rolling-shutter
camera", :func:`row_shift`).

The rig stamps an image at ``t`` (the autopilot's trigger time, on the IMU's and GNSS's clock);
the image was exposed at ``t + td``: a trigger latency, or a camera clock that is off. The
filter keeps ``td`` as a 16th state, a random constant, as OpenVINS does (Li and Mourikis 2014,
"Online temporal calibration for camera-IMU systems", IJRR 33(7)): at an image stamped ``t``
the vision fix is compared with the INS state carried forward by the current estimate,

    z = INS(t + td_hat) - vision = dx - c (td - td_hat),   c = d(position, Euler angles)/dt,

so the measurement matrix gains the column ``-c`` (NED velocity for the position rows, the
Euler angles' rates from the gyros for the attitude rows); the update's correction of ``td`` is
added to ``td_hat``.
"""

from __future__ import annotations

import math

import numpy as np

from scenegen.geometry.rotations import rpy_from_C_nb

from .strapdown import NavState, _radii, exp_so3

RATE_STEP_S = 1e-3  # the Euler rates by a central difference over +-1 ms of rotation at the gyro rate


def shifted(st: NavState, w_b, dt: float) -> NavState:
    """The state ``dt`` seconds on at constant NED velocity and body rate ``w_b`` (rad/s): the
    first-order extrapolation the time offset needs (``|dt|`` of tens of ms)."""
    R_M, R_N = _radii(st.lat)
    vN, vE, vD = st.vel_n
    return NavState(
        st.lat + vN * dt / (R_M + st.h),
        st.lon + vE * dt / ((R_N + st.h) * math.cos(st.lat)),
        st.h - vD * dt,
        st.vel_n,
        st.C_nb @ exp_so3(np.asarray(w_b, float) * dt),
    )


def row_shift(st: NavState, w_b, camera_pose, X_w, dt_s) -> np.ndarray:
    """``(k, 2)``: how far each landmark ``X_w (k, 3)`` moves in the image (normalised, OpenCV
    axes) between the image's time and its row's, ``dt_s (k,)`` later, with the state carried on
    at its velocity and body rate ``w_b``: subtracted from a rolling-shutter detection, it leaves
    where the camera at the image's time would have seen the landmark (first order in the
    motion, as the AT's line model, estimators.at.motion). ``camera_pose(state) -> (C_wc, pos_w)``."""
    C0, p0 = camera_pose(st)
    X = np.asarray(X_w, float)
    Xc0 = (X - p0) @ C0
    out = np.zeros((len(X), 2))
    for i, (Xi, d) in enumerate(zip(X, np.asarray(dt_s, float))):
        C, p = camera_pose(shifted(st, w_b, float(d)))
        Xc = (Xi - p) @ C
        out[i] = Xc[:2] / Xc[2] - Xc0[i, :2] / Xc0[i, 2]
    return out


def rates(st: NavState, w_b) -> np.ndarray:
    """``c (6,)``: the rate of the vision measurement's quantities, NED position (m/s) and Euler
    angles roll, pitch, yaw (rad/s, by a central difference of the attitude turned at ``w_b``)."""
    h = RATE_STEP_S
    a = rpy_from_C_nb(st.C_nb @ exp_so3(np.asarray(w_b, float) * h))
    b = rpy_from_C_nb(st.C_nb @ exp_so3(-np.asarray(w_b, float) * h))
    d = (a - b + np.pi) % (2 * np.pi) - np.pi
    return np.r_[st.vel_n, d / (2 * h)]
