"""What the navigation reads from a dataset: the IMU, the initial alignment, the camera
mounting, the landmark survey and the landmark detections (``uavbench match --landmarks-only``)."""

from __future__ import annotations

import math

import numpy as np

from scenegen.errors import DatasetError
from scenegen.geometry.camera import rays_c
from scenegen.geometry.earth import Anchor
from scenegen.geometry.planar import diagonal_intersection
from scenegen.geometry.rolling import timing_of as line_timing
from scenegen.geometry.rotations import C_nb_from_rpy
from scenegen.io import dataset as ds
from scenegen.io.interchange import read_euroc_imu

from ..at.inputs import read_table
from .filter import Images, NavConfig, Setup
from .strapdown import NavState
from .vision import marker_shape_residual


def anchor_of(d: ds.Dataset) -> Anchor:
    a = d.json("anchor.json")
    return Anchor(math.radians(a["lat_deg"]), math.radians(a["lon_deg"]), a["h_m"])


def imu(d: ds.Dataset, rel: str = "imu/data.csv"):
    """``t_s (n,)``, ``f_b (n, 3)`` (m/s^2), ``w_b (n, 3)`` (rad/s) of an EuRoC IMU file."""
    rate = d.json("imu/errors.json")["rate_hz"]
    t_ns, w, f = read_euroc_imu(d.path(rel), int(round(1e9 / rate)))
    return t_ns * 1e-9, f, w


def setup(d: ds.Dataset, init_rpy_rad=None) -> tuple[Setup, NavConfig]:
    """The vehicle, its aligned initial state and the IMU noise levels of the dataset's spec."""
    cam = d.json("camera.json")
    err = d.json("imu/errors.json")
    it = err["initial_truth"]
    rpy = np.radians(err["initial_ins_rpy_n_deg"]) if init_rpy_rad is None else np.asarray(init_rpy_rad)
    init = NavState(
        math.radians(it["lat_deg"]),
        math.radians(it["lon_deg"]),
        it["h_m"],
        np.array(it["vel_n_mps"]),
        C_nb_from_rpy(rpy),
    )
    sp = err["spec"]
    s = Setup(
        anchor_of(d),
        np.array(cam["C_bc"], dtype=float),
        np.array(cam["lever_arm_b_m"], dtype=float),
        init,
        np.radians(np.array(sp["align_sigma_deg"], dtype=float)),
    )
    cfg = NavConfig(
        accel_bias_sigma_mps2=sp["accel_bias_mg"] * 1e-3 * 9.80665,
        gyro_bias_sigma_radps=math.radians(sp["gyro_bias_dph"]) / 3600,
        accel_vrw=sp["accel_vrw_mps_rthr"] / 60,
        gyro_arw=math.radians(sp["gyro_arw_deg_rthr"]) / 60,
    )
    return s, cfg


def images(d: ds.Dataset) -> Images:
    """Landmark (marker-centre) detections per image, with their surveyed positions."""
    lm = d.root / "matching" / "landmarks.csv"
    if not lm.is_file():
        raise DatasetError(f"{d.root}: no landmark detections; run 'uavbench match {d.root} --landmarks-only' first")
    camera = d.camera()
    names, t, _, _ = d.eo("eo/measured.csv")
    survey = ds.read_survey(d)
    tab = read_table(lm)
    rows = np.column_stack([tab.cols("marker", "corner").astype(int), tab.cols("u_px", "v_px")])
    if np.any((rows[:, 1] < 0) | (rows[:, 1] > 3)):
        raise DatasetError(f"{lm}: column 'corner' must be 0..3")
    per: dict[str, dict[int, np.ndarray]] = {}
    for name, row in zip(tab.names, rows):
        per.setdefault(str(name), {}).setdefault(int(row[0]), np.full((4, 2), np.nan))[int(row[1])] = row[2:4]
    timing = line_timing(camera)
    xy_n, X_w, shape, dts = [], [], [], []
    for name in names:
        marks = {m: c for m, c in per.get(name, {}).items() if np.isfinite(c).all() and m in survey}
        if marks:
            ids = sorted(marks)
            uv = np.stack([marks[m] for m in ids])  # (k, 4, 2) px
            centre = diagonal_intersection(uv)
            xy_n.append(rays_c(camera, centre)[:, :2])
            dts.append(timing.dt_s(centre))
            X_w.append(np.stack([survey[m].mean(axis=0) for m in ids]))
            corners_n = rays_c(camera, uv.reshape(-1, 2))[:, :2].reshape(-1, 4, 2)
            shape.append(marker_shape_residual(corners_n, np.stack([survey[m] for m in ids])))
        else:
            xy_n.append(np.zeros((0, 2)))
            X_w.append(np.zeros((0, 3)))
            shape.append(np.zeros(0))
            dts.append(np.zeros(0))
    return Images(t, xy_n, X_w, camera.f_px, shape, dts if camera.readout_s > 0 else None)
