"""The dataset's files other than the frames, made from its plan (:func:`metadata_files`).

The exterior orientation (true, measured, the rolling shutter's rates), the dense truth at the
IMU's rate, the IMU samples and errors (EuRoC), the GPS fixes, the marker survey and control
points, the COLMAP and TUM interchange files, ``camera.json``, ``anchor.json`` and
``scenario.json``. The measurement models are the sensors' (:mod:`scenegen.flight`); this module
only lays them out as files (docs/dataset.md).
"""

from __future__ import annotations

import numpy as np

from .flight import gnss
from .flight.gps_imu import (
    ImuErrors,
    alignment_error,
    draw_imu_errors,
    imu_measurements,
    navigation_truth,
    sensor_rng,
    true_imu,
)
from .flight.rig import Rig
from .geometry import camera as camera_mod
from .geometry.axes import opk_from_C_wc
from .geometry.rotations import q_wxyz_from_matrix, rpy_from_C_nb
from .io import dataset as ds
from .io import interchange
from .plan import Plan, frame_format
from .scenario import to_dict
from .survey import control
from .survey.projection import HEIGHTS_ELLIPSOIDAL, map_crs

POS_VEL_W = ["X_m", "Y_m", "Z_m", "vX_mps", "vY_mps", "vZ_mps"]  # CSV columns: position, velocity in w


def metadata_files(plan: Plan) -> dict[str, bytes]:
    """Every non-frame file of the dataset, as bytes keyed by relative path."""
    s, cam, fl = plan.scenario, plan.camera, plan.flight
    seed = s.seed
    files: dict[str, str] = {}
    fmt = frame_format(plan.scenario)
    names = [fmt.image_name(k) for k in range(plan.frames)]
    crs = map_crs(s.anchor.lat_deg, s.anchor.lon_deg, s.anchor.epsg)
    files["scenario.json"] = ds.json_text(to_dict(s))
    rg = plan.rig
    files["camera.json"] = ds.json_text(
        {
            "model": camera_mod.camera_to_dict(rg.nominal),
            "pixel_convention": "OpenCV: the centre of the top-left pixel is (0, 0)",
            "mount": s.camera.mount,
            "C_bc": rg.C_bc_nominal.tolist(),
            "lever_arm_b_m": list(s.camera.lever_arm_m),
            **({} if rg.exact else {"true": _true_rig_json(rg)}),
            "render": {"blur_sigma_px": s.render.blur_sigma_px, "noise_sigma_dn": s.render.noise_sigma_dn},
            "realism": to_dict(s)["realism"],
            "light": _light_json(plan),
            "exposure_time": "EO and depth are at mid-exposure; motion blur integrates over it",
        }
    )
    # exterior orientation, true and measured (GPS/IMU)
    opk = opk_from_C_wc(plan.C_wc)
    t = fl.exposure_t
    se = s.sensors
    meas = plan.measured_eo
    eo_head = ["image", "t_s", "X_m", "Y_m", "Z_m", "omega_deg", "phi_deg", "kappa_deg", "strip"]
    true_rows = np.column_stack([t, plan.pos_w, np.degrees(opk), fl.strip])
    files["eo/true.csv"] = ds.csv_text(eo_head, true_rows, names, int_cols=(7,))
    if cam.readout_s > 0:  # a rolling shutter: each line's pose follows from the image's motion
        rates = np.array([np.concatenate(plan.camera_at(float(tk))[2:]) for tk in t])
        files[ds.TRUE_RATES] = ds.csv_text(["image", *ds.TRUE_RATES_COLUMNS], rates, names)
    sig = np.column_stack([meas.sigma_pos_w, np.full((len(t), 3), se.eo_attitude_sigma_deg)])
    meas_rows = np.column_stack([plan.stamps, meas.pos_w, np.degrees(meas.opk), fl.strip, sig])
    meas_head = eo_head + ["sigma_X_m", "sigma_Y_m", "sigma_Z_m", "sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg"]
    if meas.quality is not None:  # a [sensors] gnss_mode: each geotag's fix (docs/gnss.md)
        meas_rows, meas_head = np.column_stack([meas_rows, meas.quality]), meas_head + ["fix_quality"]
    files["eo/measured.csv"] = ds.csv_text(
        meas_head, meas_rows, names, int_cols=(7,) if meas.quality is None else (7, 14)
    )
    # dense truth at the IMU rate
    dt = 1.0 / se.imu_rate_hz
    n_imu = int(np.floor(fl.trajectory.duration_s / dt + 1e-9)) + 1
    t_ns = np.arange(n_imu, dtype=np.int64) * int(round(dt * 1e9))
    ti = t_ns * 1e-9
    st = fl.trajectory.at(ti)
    lla, vel_n, C_nb = navigation_truth(plan.anchor, st)
    q_wb = q_wxyz_from_matrix(st.C_wb)
    files["truth/trajectory.csv"] = ds.csv_text(
        [
            "t_s",
            *POS_VEL_W,
            "aX_mps2",
            "aY_mps2",
            "aZ_mps2",
            "qw_wb",
            "qx_wb",
            "qy_wb",
            "qz_wb",
            "wx_wb_b_radps",
            "wy_wb_b_radps",
            "wz_wb_b_radps",
            "lat_deg",
            "lon_deg",
            "h_m",
            "vN_mps",
            "vE_mps",
            "vD_mps",
            "roll_n_deg",
            "pitch_n_deg",
            "yaw_n_deg",
        ],  # fmt: skip
        np.column_stack(
            [
                st.pos_w,
                st.vel_w,
                st.acc_w,
                q_wb,
                st.omega_wb_b,
                np.degrees(lla[:, :2]),
                lla[:, 2],
                vel_n,
                np.degrees(rpy_from_C_nb(C_nb)),
            ]
        ),
        [repr(float(x)) for x in ti],
    )
    files["truth/trajectory_tum.txt"] = interchange.tum_text(ti, st.pos_w, st.C_wb)
    files["truth/cameras_tum.txt"] = interchange.tum_text(t, plan.pos_w, plan.C_wc)
    # IMU (EuRoC), truth and measured
    f_b, w_b = true_imu(plan.anchor, st)
    err = draw_imu_errors(
        sensor_rng(seed, "imu"), se.accel_bias_mg, se.accel_vrw_mps_rthr, se.gyro_bias_dph, se.gyro_arw_deg_rthr
    )
    fa, wg = imu_measurements(sensor_rng(seed, "imu", 1), f_b, w_b, dt, err)
    files["imu/truth.csv"] = interchange.euroc_imu_text(t_ns, w_b, f_b)
    files["imu/data.csv"] = interchange.euroc_imu_text(t_ns, wg, fa)
    align = alignment_error(seed, se.align_sigma_deg)
    rpy0 = rpy_from_C_nb(C_nb[0])
    files["imu/errors.json"] = ds.json_text(_imu_errors_json(err, se, dt, align, rpy0, lla[0], vel_n[0]))
    # GPS fixes
    gdt = 1.0 / se.gps_rate_hz
    tg = np.arange(int(np.floor(fl.trajectory.duration_s / gdt + 1e-9)) + 1) * gdt
    sg = fl.trajectory.at(tg)
    files["gps/fixes.csv"] = gps_fixes_csv(plan, tg, sg)
    # markers
    if plan.survey is not None:
        sv = plan.survey
        rows = [[int(i), c, *sv.corners_w[k, c]] for k, i in enumerate(sv.ids) for c in range(4)]
        files["markers/survey.csv"] = ds.csv_text(
            ["id", "corner", "X_m", "Y_m", "Z_m"], np.array(rows)[:, 1:], [str(r[0]) for r in rows], int_cols=(0,)
        )
        files["markers/survey.json"] = ds.json_text(
            {
                "dictionary": sv.dictionary,
                "side_m": sv.side_m,
                "count": len(sv.ids),
                "corner_order": "ArUco: top-left, top-right, bottom-right, bottom-left of the marker image",
                "frame": "w (map ENU, m)",
                "control": {
                    "file": CONTROL_FILE,
                    "checkpoints": s.markers.checkpoints,
                    "centre": "the mean of the marker's four surveyed corners",
                    "crs": crs.code,
                    "heights": HEIGHTS_ELLIPSOIDAL,
                },
            }
        )
        files[CONTROL_FILE] = control_csv(plan, crs)
    # interchange
    files["colmap/cameras.txt"] = interchange.colmap_cameras_text(cam)
    files["colmap/images.txt"] = interchange.colmap_images_text(names, plan.C_wc, plan.pos_w)
    files["colmap/points3D.txt"] = interchange.colmap_points_text()
    files["anchor.json"] = ds.json_text(
        {
            "lat_deg": s.anchor.lat_deg,
            "lon_deg": s.anchor.lon_deg,
            "h_m": s.anchor.h_m,
            "map_frame": "w: east-north-up tangent plane at the anchor, metres; Earth-fixed",
            "ellipsoid": "WGS-84",
            "crs": {"epsg": crs.epsg, "name": crs.name, "heights": HEIGHTS_ELLIPSOIDAL},
            "geoid_undulation_m": s.anchor.geoid_undulation_m,
            "exif_altitude": "the ellipsoidal height minus geoid_undulation_m (EXIF's GPSAltitude is above sea level)",
        }
    )
    return {k: v.encode("utf-8") for k, v in files.items()}


CONTROL_FILE = "markers/control.csv"


def gps_fixes_csv(plan: Plan, tg: np.ndarray, sg) -> str:
    """``gps/fixes.csv``: the receiver's fixes at its epochs ``tg`` (s) of the true states ``sg``.
    Paper A's model: white errors of ``gps_position_sigma_m``; a ``gnss_mode``: the receiver's
    solution (:mod:`scenegen.flight.gnss`), its vertical sigma and fix quality in two more columns."""
    s, se = plan.scenario, plan.scenario.sensors
    fx = gnss.fixes(s.seed, se, tg)
    gv = sg.vel_w + fx.vel_error_w
    head = ["t_s", "lat_deg", "lon_deg", "h_m", *POS_VEL_W, "sigma_pos_m", "sigma_vel_mps"]
    extra, int_cols = [], ()
    if fx.quality is not None:
        extra, int_cols = [fx.sigma_up_m, fx.quality], (12,)
        head = head + ["sigma_up_m", "fix_quality"]
    gp = sg.pos_w + fx.error_w
    glla = plan.anchor.lla_from_w(gp)
    sig_vel = np.full(len(tg), se.gps_velocity_sigma_mps)
    rows = np.column_stack([np.degrees(glla[:, :2]), glla[:, 2], gp, gv, fx.sigma_pos_m, sig_vel, *extra])
    return ds.csv_text(head, rows, [repr(float(x)) for x in tg], int_cols=int_cols)


def _true_rig_json(rg: Rig) -> dict:
    """camera.json's ``true``: the rig as it flew (the truth; ``model``, ``C_bc`` and
    ``lever_arm_b_m`` beside it are what its owner is told: docs/calibration.md)."""
    return {
        "model": camera_mod.camera_to_dict(rg.true),
        "C_bc": rg.C_bc.tolist(),
        "lever_arm_b_m": rg.lever_b_m.tolist(),
        "note": "the truth: the renders, eo/true.csv and every truth file use it; a pipeline is given the rest",
    }


def control_csv(plan: Plan, crs) -> str:
    """``markers/control.csv``: each marker's centre (w, the projected CRS, WGS-84) and whether it
    is a checkpoint (1) or a GCP (0) by ``[markers] checkpoints`` (:mod:`scenegen.survey.control`)."""
    sv = plan.survey
    role = control.roles(sv.ids, plan.scenario.markers.checkpoints)
    X = control.ground_centres(sv.corners_w)
    lla = plan.anchor.lla_from_w(X)
    lat, lon = np.degrees(lla[:, 0]), np.degrees(lla[:, 1])
    e, n = crs.projected_from_lla(lat, lon)
    check = np.array([role[int(i)] == control.CHECKPOINT for i in sv.ids], float)
    order = np.argsort(sv.ids)
    head = ["id", "checkpoint", "X_m", "Y_m", "Z_m", "E_m", "N_m", "h_m", "lat_deg", "lon_deg"]
    vals = np.column_stack([check, X, e, n, lla[:, 2], lat, lon])[order]
    return ds.csv_text(head, vals, [str(int(sv.ids[i])) for i in order], int_cols=(0,))


def _light_json(plan: Plan) -> dict | None:
    lit = plan.lighting
    if lit is None:
        return None
    return {
        "sun_azimuth_deg": float(np.degrees(lit.sun.azimuth_rad)),
        "sun_elevation_deg": float(np.degrees(lit.sun.elevation_rad)),
        "diffuse_fraction": lit.diffuse_fraction,
        "shadows": lit.shadows,
        "sun_w": lit.sun.direction_w.tolist(),
        "note": "one sun for the flight (at the flight's middle); map frame w is ENU",
    }


def _imu_errors_json(err: ImuErrors, se, dt, align, rpy0, lla0, vel0) -> dict:
    return {
        "frame": "b (body FRD); EuRoC columns of imu/data.csv are w (rad/s) then a (m/s^2) in b",
        "rate_hz": 1.0 / dt,
        "accel_bias_b_mps2": err.accel_bias_b.tolist(),
        "gyro_bias_b_radps": err.gyro_bias_b.tolist(),
        "accel_noise_density_mps_rts": err.accel_noise_density,
        "gyro_noise_density_rad_rts": err.gyro_noise_density,
        "spec": {
            "accel_bias_mg": se.accel_bias_mg,
            "accel_vrw_mps_rthr": se.accel_vrw_mps_rthr,
            "gyro_bias_dph": se.gyro_bias_dph,
            "gyro_arw_deg_rthr": se.gyro_arw_deg_rthr,
            "align_sigma_deg": list(se.align_sigma_deg),
        },
        "initial_truth": {
            "lat_deg": float(np.degrees(lla0[0])),
            "lon_deg": float(np.degrees(lla0[1])),
            "h_m": float(lla0[2]),
            "vel_n_mps": vel0.tolist(),
            "rpy_n_deg": np.degrees(rpy0).tolist(),
        },
        "initial_alignment_error_deg": np.degrees(align).tolist(),
        "initial_ins_rpy_n_deg": np.degrees(rpy0 + align).tolist(),
    }
