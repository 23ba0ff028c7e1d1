"""``uavbench peer pyins DIR``: python-ins (``pyins``), an independent strapdown and
feedback Kalman filter, on our IMU and our vision fixes, scored by our Table-3 metrics beside
our filter.

Inputs, the same as our filter's draw 0: the dataset's IMU (``imu/data.csv``: rates and
specific forces, body frame FRD, turned into pyins's increments with its coning and sculling
corrections), the aligned initial state and its sigmas, the IMU's bias and noise figures of
the dataset's spec (random-constant biases and white noise, as ours), and the vision fixes
**our** with-DOP run took: for every image it updated at, the body position and roll, pitch,
yaw of the landmark resection, with the covariance it used (after its gates and any forced
inflation). The fixes enter pyins through a measurement of our own
(:class:`VisionFix`: ``z = INS - vision``, NED position in m and the Euler angles in deg, its
Jacobian from pyins's error model: ``position_error_jacobian`` and, for the angles,
``_phi_to_delta_rph``, the map of pyins's attitude error phi to roll, pitch and heading).

Rows of the report: ours (with DOP, and INS only), pyins with the fixes, pyins INS only (its
own mechanisation of the same IMU: an independent check of ours). What pyins does not do
that ours does: choose its fixes (no landmark gate, no NIS gate: it takes ours), estimate
the landmark sigma. Its earth model is its own (WGS84 and its gravity model).
"""

from __future__ import annotations

import math
import time

import numpy as np

from scenegen.errors import UavBenchError
from scenegen.geometry.rotations import rpy_from_C_nb

from .at_peers import dist_version
from .nav_peers import (
    common_summary,
    difference_to_ours_ins,
    nav_case,
    rows_table,
    scored,
    scored_log,
    taken_fixes,
    write_peer,
)

OUT = "peers/pyins"
DEG = 180.0 / math.pi


def _pyins():
    try:
        import pyins  # noqa: F401
        from pyins import error_model, filters, inertial_sensor, measurements, strapdown, transform, util
    except ImportError:
        raise UavBenchError(
            "uavbench peer pyins: needs python-ins (pip install 'uavbench[pyins]', or pip install python-ins)"
        ) from None
    return error_model, filters, inertial_sensor, measurements, strapdown, transform, util


def vision_fix_measurement(times, lla_deg, rpy_deg, R):
    """A pyins measurement of position and attitude: at ``times`` (k,) the body at ``lla_deg``
    (k, 3: deg, deg, m) with roll, pitch, heading ``rpy_deg`` (k, 3) and covariances ``R``
    (k, 6, 6; m^2 and deg^2, NED position then the angles)."""
    import pandas as pd

    error_model, _, _, measurements, _, transform, util = _pyins()

    class VisionFix(measurements.Measurement):
        def __init__(self):
            cols = util.LLA_COLS + util.RPH_COLS
            super().__init__(pd.DataFrame(np.column_stack([lla_deg, rpy_deg]), index=np.asarray(times), columns=cols))
            self.R = {float(t): np.asarray(r) for t, r in zip(times, R)}

        def compute_matrices(self, time, pva, em):
            if time not in self.data.index:
                return None
            row = self.data.loc[time]
            z = np.r_[
                transform.compute_lla_difference(pva[util.LLA_COLS], row[util.LLA_COLS]),
                util.to_180_range(np.asarray(pva[util.RPH_COLS], float) - np.asarray(row[util.RPH_COLS], float)),
            ]
            H = np.zeros((6, em.n_states))
            H[:3] = em.position_error_jacobian(pva)
            H[3:, em.PHI] = error_model._phi_to_delta_rph(np.asarray(pva[util.RPH_COLS], float))
            return z, H, self.R[float(time)]

    return VisionFix()


def _to_pyins_R(R: np.ndarray) -> np.ndarray:
    """Our fix covariance (m^2, rad^2) in pyins's units (m^2, deg^2)."""
    s = np.r_[np.ones(3), np.full(3, DEG)]
    return R * s[:, None] * s[None, :]


def pyins_run(t, f_b, w_b, setup, cfg, fixes=None, time_step_s: float | None = None) -> dict:
    """pyins's feedback filter on the IMU (``t`` s, ``f_b`` m/s^2, ``w_b`` rad/s) from our
    aligned initial state, with the ``fixes`` (``(times, lla_deg, rpy_deg, R)``, or None: INS
    only, its mechanisation alone). Its covariance step is ours (``cov_every`` samples) unless
    ``time_step_s``. Returns the trajectory at every IMU sample (``t``, ``lat``/``lon`` rad, ``h`` m,
    ``rpy`` rad) and the wall time."""
    import pandas as pd

    _, filters, inertial_sensor, _, strapdown, _, util = _pyins()
    imu = pd.DataFrame(np.column_stack([w_b, f_b]), index=np.asarray(t), columns=util.GYRO_COLS + util.ACCEL_COLS)
    inc = strapdown.compute_increments_from_imu(imu, "rate")
    st = setup.init
    rpy = np.degrees(rpy_from_C_nb(st.C_nb))
    pva = pd.Series(
        np.r_[math.degrees(st.lat), math.degrees(st.lon), st.h, st.vel_n, rpy],
        index=util.LLA_COLS + util.VEL_COLS + util.RPH_COLS,
        name=float(t[0]),
    )
    att = np.degrees(np.asarray(setup.init_sigma_att_rad, float))
    gyro = inertial_sensor.EstimationModel(bias_sd=cfg.gyro_bias_sigma_radps, noise=cfg.gyro_arw)
    accel = inertial_sensor.EstimationModel(bias_sd=cfg.accel_bias_sigma_mps2, noise=cfg.accel_vrw)
    dt = float(np.median(np.diff(t)))
    t0 = time.perf_counter()
    if fixes is None or not len(fixes[0]):  # its mechanisation alone (its filter needs a measurement)
        integrator = strapdown.Integrator(pva)
        integrator.integrate(inc)
        tr = integrator.trajectory
    else:
        res = filters.run_feedback_filter(
            pva, cfg.init_sigma_pos_m, cfg.init_sigma_vel_mps, float(max(att[0], att[1])), float(att[2]), inc,
            gyro_model=gyro, accel_model=accel, measurements=[vision_fix_measurement(*fixes)],
            time_step=cfg.cov_every * dt if time_step_s is None else time_step_s,
        )  # fmt: skip
        tr = res.trajectory
    wall = time.perf_counter() - t0
    return {
        "t": np.asarray(tr.index, float),
        "lat": np.radians(tr["lat"].to_numpy()),
        "lon": np.radians(tr["lon"].to_numpy()),
        "h": tr["alt"].to_numpy(),
        "rpy": np.radians(tr[util.RPH_COLS].to_numpy()),
        "wall_s": wall,
    }


def our_fixes(fixes: dict) -> tuple:
    """The fixes our with-DOP run took (:func:`.nav_peers.taken_fixes`) in pyins's units:
    ``(image indices, lla_deg, rpy_deg, R)``."""
    ks = sorted(fixes)
    lla = np.array([fixes[k][0] for k in ks]).reshape(-1, 3)
    lla = np.column_stack([np.degrees(lla[:, :2]), lla[:, 2]])
    rpy = np.degrees(np.array([fixes[k][1] for k in ks]).reshape(-1, 3))
    R = np.array([_to_pyins_R(fixes[k][2]) for k in ks]).reshape(-1, 6, 6)
    return ks, lla, rpy, R


def at_images(sol: dict, img_t: np.ndarray) -> dict:
    """The pyins estimate at each image time (its sample at, or the first after, the time):
    ``lat``, ``lon``, ``h``, ``rpy``."""
    k = np.clip(np.searchsorted(sol["t"], img_t - 1e-9), 0, len(sol["t"]) - 1)
    return {key: sol[key][k] for key in ("lat", "lon", "h", "rpy")}


def run_pyins(root, cfg_over: dict | None = None, progress=None, time_step_s: float | None = None) -> dict:
    """Ours and pyins (module docstring) on a dataset with landmark detections; writes and
    returns the summary. ``time_step_s``: pyins's covariance step (default: ours)."""
    say = progress or (lambda m: None)
    say(f"pyins: {root}: our filter (with DOP, INS only)")
    c = nav_case(root, cfg_over)
    ks, lla, rpy, R = our_fixes(taken_fixes(c.ours))
    fixes = (c.images.t_s[ks], lla, rpy, R)
    say(f"pyins: {len(c.t)} IMU samples, {len(ks)} fixes; pyins with them, then INS only")
    peer = pyins_run(c.t, c.f_b, c.w_b, c.setup, c.cfg, fixes, time_step_s)
    peer_ins = pyins_run(c.t, c.f_b, c.w_b, c.setup, c.cfg, None)
    rows = {
        "ours_with_dop": scored_log(c, c.ours),
        "pyins_with_our_fixes": scored(c, **at_images(peer, c.images.t_s), wall_s=peer["wall_s"]),
        "ours_ins_only": scored_log(c, c.ours_ins),
        "pyins_ins_only": scored(c, **at_images(peer_ins, c.images.t_s), wall_s=peer_ins["wall_s"]),
    }
    gap = difference_to_ours_ins(c, **at_images(peer_ins, c.images.t_s))
    summary = {
        **common_summary(c, "uavbench-peer-pyins", {"pyins": dist_version("python-ins")}, len(ks)),
        "pyins_time_step_s": c.cfg.cov_every * float(np.median(np.diff(c.t))) if time_step_s is None else time_step_s,
        "rows": rows,
        # the two mechanisations of the same IMU, INS only: pyins minus ours at the image times
        "ins_only_difference_max": {
            "horizontal_m": float(np.max(np.hypot(gap[:, 0], gap[:, 1]))),
            "down_m": float(np.max(np.abs(gap[:, 2]))),
            "attitude_deg": float(np.max(np.abs(gap[:, 3:]))),
        },
    }
    return write_peer(c, OUT, summary, report)


LABELS = {
    "ours_with_dop": "ours, with DOP",
    "pyins_with_our_fixes": "pyins, our fixes",
    "ours_ins_only": "ours, INS only",
    "pyins_ins_only": "pyins, INS only",
}


def report(s: dict) -> str:
    lines = [
        f"# python-ins {s['pyins']} on our IMU and our vision fixes (draw 0)",
        "",
        f"{s['imu_samples']} IMU samples, {s['images']} images, {s['fixes']} vision fixes (those our with-DOP run "
        f"took, with the covariance it used; landmark sigma {s['landmark_sigma']['sigma_px']:.4f} px, "
        f"{s['landmark_sigma']['source']}). Errors at the image times against the truth (paper B, Table 3).",
        "",
    ]
    lines += rows_table(s, LABELS)
    g = s["ins_only_difference_max"]
    lines += [
        "",
        "N E D in m, angles in deg. INS only, the two mechanisations of the same IMU differ at most by "
        f"{g['horizontal_m']:.2e} m horizontally, {g['down_m']:.2e} m down and {g['attitude_deg']:.2e} deg.",
        f"Wall time {s['wall_s']:.1f} s.",
    ]
    return "\n".join(lines) + "\n"
