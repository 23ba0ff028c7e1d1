"""Interchange formats written with every dataset, and their readers.

- COLMAP text model (``cameras.txt``, ``images.txt``, ``points3D.txt``): world-to-camera
  poses ``x_c = R(q) x_w + t`` with OpenCV camera axes, ``q`` as QW QX QY QZ, pixel
  centres at half-integers (COLMAP's convention: OpenCV principal point + 0.5).
- TUM trajectory: ``timestamp tx ty tz qx qy qz qw``, the pose of the sensor in the
  world (``T_world_sensor``), seconds and metres, quaternion scalar *last*.
- EuRoC/ASL IMU CSV: ``#timestamp [ns],w_RS_S_x [rad s^-1],...,a_RS_S_z [m s^-2]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..geometry.axes import colmap_from_cv, cv_from_colmap
from ..geometry.camera import Camera
from ..geometry.rotations import matrix_from_q_wxyz, q_wxyz_from_matrix
from .records import read_text

EUROC_IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)


def _g(x: float) -> str:
    return repr(float(x))


# ----------------------------------------------------------------------------- COLMAP


def colmap_cameras_text(cam: Camera, camera_id: int = 1) -> str:
    fx = _g(cam.f_px)
    cx, cy = _g(cam.cx_px + 0.5), _g(cam.cy_px + 0.5)
    if cam.has_distortion:
        model, params = "OPENCV", [fx, fx, cx, cy, _g(cam.k1), _g(cam.k2), _g(cam.p1), _g(cam.p2)]
    else:
        model, params = "PINHOLE", [fx, fx, cx, cy]
    return (
        "# Camera list with one line of data per camera:\n"
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        "# Number of cameras: 1\n"
        f"{camera_id} {model} {cam.width_px} {cam.height_px} {' '.join(params)}\n"
    )


def colmap_images_text(names, C_wc, pos_w, camera_id: int = 1) -> str:
    C_cw, t_c = colmap_from_cv(C_wc, pos_w)
    q = q_wxyz_from_matrix(C_cw)
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(names)}, mean observations per image: 0",
    ]
    for k, name in enumerate(names):
        vals = " ".join(_g(v) for v in (*q[k], *t_c[k]))
        lines += [f"{k + 1} {vals} {camera_id} {name}", ""]
    return "\n".join(lines) + "\n"


def colmap_points_text() -> str:
    return (
        "# 3D point list with one line of data per point:\n"
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
        "# Number of points: 0, mean track length: 0\n"
    )


@dataclass(frozen=True)
class ColmapImages:
    names: list[str]
    C_wc: np.ndarray  # (n, 3, 3) OpenCV camera to world
    pos_w: np.ndarray  # (n, 3) projection centres (m)


def read_colmap_images(path: Path) -> ColmapImages:
    """Poses from a COLMAP ``images.txt`` (in file order of IMAGE_ID)."""
    rows = []
    lines = [ln for ln in read_text(path, "a COLMAP images.txt").splitlines() if not ln.startswith("#")]
    for k in range(0, len(lines), 2):
        if not lines[k].strip():
            continue
        f = lines[k].split()
        if len(f) < 10:
            raise DatasetError(f"{path}: line '{lines[k][:60]}': expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME")
        rows.append((int(f[0]), [float(v) for v in f[1:8]], f[9]))
    rows.sort()
    q = np.array([r[1][:4] for r in rows]).reshape(-1, 4)
    t = np.array([r[1][4:] for r in rows]).reshape(-1, 3)
    C_wc, pos = cv_from_colmap(matrix_from_q_wxyz(q), t)
    return ColmapImages([r[2] for r in rows], C_wc, pos)


def read_colmap_camera(path: Path) -> Camera:
    for no, ln in enumerate(read_text(path, "a COLMAP cameras.txt").splitlines(), 1):
        if ln.startswith("#") or not ln.strip():
            continue
        f = ln.split()
        model = f[1] if len(f) > 1 else ""
        if model not in ("PINHOLE", "OPENCV"):
            raise DatasetError(f"{path}:{no}: camera model {model!r} is not read here (PINHOLE or OPENCV)")
        n_params = {"PINHOLE": 4, "OPENCV": 8}[model]
        if len(f) != 4 + n_params:
            raise DatasetError(f"{path}:{no}: {model} takes {n_params} parameters: '{ln[:60]}'")
        try:
            model, w, h = f[1], int(f[2]), int(f[3])
            p = [float(v) for v in f[4:]]
        except ValueError:
            raise DatasetError(f"{path}:{no}: not a number in '{ln[:60]}'") from None
        if model not in ("PINHOLE", "OPENCV") or p[0] != p[1]:
            raise DatasetError(f"{path}: camera model {model} with fx != fy is not read here")
        dist = dict(zip(("k1", "k2", "p1", "p2"), p[4:8])) if model == "OPENCV" else {}
        return Camera(f"colmap-{f[0]}", w, h, 1e-3, p[0] * 1e-3, p[2] - 0.5, p[3] - 0.5, **dist)
    raise DatasetError(f"{path}: no camera")


# ----------------------------------------------------------------------------- TUM


def tum_text(t_s, pos_w, C_ws) -> str:
    q = q_wxyz_from_matrix(C_ws)
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for k in range(len(t_s)):
        lines.append(" ".join(_g(v) for v in (t_s[k], *pos_w[k], q[k, 1], q[k, 2], q[k, 3], q[k, 0])))
    return "\n".join(lines) + "\n"


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (n,) s, positions (n, 3) m, rotations sensor-to-world (n, 3, 3) of a TUM trajectory
    (``timestamp tx ty tz qx qy qz qw`` per line, ``#`` comments). A line that is not eight finite
    numbers, a quaternion not of unit norm (to 1e-3: the digits other programs write) and a time
    not after the one before are refused naming the file and the line."""
    path = Path(path)
    text = read_text(path, "a TUM trajectory")
    rows, lines = [], []
    for no, ln in enumerate(text.splitlines(), 1):
        f = ln.split("#", 1)[0].split()
        if not f:
            continue
        if len(f) != 8:
            raise DatasetError(f"{path}:{no}: {len(f)} fields, expected 8 (timestamp tx ty tz qx qy qz qw)")
        try:
            v = [float(x) for x in f]
        except ValueError:
            raise DatasetError(f"{path}:{no}: not a number in {ln.strip()!r:.60}") from None
        if not all(math.isfinite(x) for x in v):
            raise DatasetError(f"{path}:{no}: NaN or inf in {ln.strip()!r:.60}")
        rows.append(v)
        lines.append(no)
    if not rows:
        raise DatasetError(f"{path}: no poses (an empty TUM trajectory)")
    a = np.array(rows)
    norm = np.linalg.norm(a[:, 4:8], axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
    if len(bad):
        raise DatasetError(f"{path}:{lines[bad[0]]}: quaternion of norm {norm[bad[0]]:.6g}, expected 1 (qx qy qz qw)")
    back = np.flatnonzero(np.diff(a[:, 0]) <= 0)
    if len(back):
        k = back[0] + 1
        t0, t1 = float(a[k - 1, 0]), float(a[k, 0])
        raise DatasetError(f"{path}:{lines[k]}: time {t1!r} not after the line before's {t0!r}")
    q = np.column_stack([a[:, 7], a[:, 4:7]])
    return a[:, 0], a[:, 1:4], matrix_from_q_wxyz(q)


# ----------------------------------------------------------------------------- EuRoC


def euroc_imu_text(t_ns, omega_b, f_b) -> str:
    lines = [EUROC_IMU_HEADER]
    for k in range(len(t_ns)):
        lines.append(",".join([str(int(t_ns[k]))] + [_g(v) for v in (*omega_b[k], *f_b[k])]))
    return "\n".join(lines) + "\n"


def read_euroc_imu(path: Path, period_ns: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Timestamps (n,) ns int64, angular rate (n, 3) rad/s, specific force (n, 3) m/s^2.

    Refuses (file, line and column named) a cell that is not a number, NaN or inf, timestamps
    that do not increase, a file without two samples and (``period_ns``: the sampling period the
    dataset states) a missing or extra sample: a step other than the period (1 ns of rounding)."""
    lines = read_text(path, "an EuRoC IMU file").splitlines()
    if not lines or lines[0].strip() != EUROC_IMU_HEADER:
        raise DatasetError(f"{path}: expected the EuRoC IMU header {EUROC_IMU_HEADER!r}")
    cols = EUROC_IMU_HEADER.lstrip("#").split(",")
    body = [ln.split(",") for ln in lines[1:] if ln.strip() and not ln.startswith("#")]
    try:
        t = np.array([f[0] for f in body], dtype=np.int64)
        a = np.array([f[1:] for f in body], dtype=float).reshape(len(body), 6)
        ok = bool(np.all(np.isfinite(a)))
    except ValueError:
        ok = False
    if not ok:
        for k, f in enumerate(body):
            if len(f) != 7:
                raise DatasetError(f"{path}:{k + 2}: {len(f)} fields, expected 7")
            for c, cell in enumerate(f):
                try:
                    v = int(cell) if c == 0 else float(cell)
                except ValueError:
                    raise DatasetError(
                        f"{path}:{k + 2}: column {cols[c].strip()!r}: {cell!r} is not a number"
                    ) from None
                if not np.isfinite(v):
                    raise DatasetError(f"{path}:{k + 2}: column {cols[c].strip()!r}: {cell} (expected a finite number)")
    if len(body) < 2:
        raise DatasetError(f"{path}: {len(body)} samples, expected at least 2")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if len(bad):
        raise DatasetError(f"{path}:{bad[0] + 3}: timestamp does not increase")
    if period_ns is not None:
        gap = np.nonzero(np.abs(np.diff(t) - period_ns) > 1)[0]
        if len(gap):
            k = int(gap[0])
            raise DatasetError(
                f"{path}:{k + 3}: a step of {int(t[k + 1] - t[k])} ns after the sample before, expected the "
                f"{period_ns} ns period (a sample missing or added)"
            )
    return t, a[:, :3], a[:, 3:]
