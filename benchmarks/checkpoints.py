"""Checkpoint scores of a pipeline's adjusted cameras (``uavbench score DIR --checkpoints``).

Each checkpoint's centre, as detected in the images (:func:`benchmarks.survey.detected_centres`),
is triangulated with the pipeline's own cameras (its poses and, for a COLMAP model, its own
intrinsics) by the linear method (the homogeneous least-squares solution of ``x_k x P_k X = 0``
over every image that sees it, in normalised image coordinates; Hartley & Zisserman, 12.2) and
compared with the surveyed centre (``markers/control.csv``). A checkpoint in fewer than two
registered images is not scored. The checkpoints are the markers ``[markers] checkpoints`` names;
for a result made without ground control (our GCP-free AT, COLMAP from the images alone) every
marker is an independent check (``every_marker``, ``--all-markers``).

Reported as the ASPRS Positional Accuracy Standards for Digital Geospatial Data, Edition 2
(2023) define them: RMSE_H = sqrt(RMSE_x^2 + RMSE_y^2) and RMSE_V, the product's horizontal and
vertical accuracy class "X-cm" being the smallest X with RMSE <= X (here RMSE rounded up to
0.1 cm; the checkpoints' own survey error is 0: the markers' coordinates are exact), and at least
30 checkpoints required (:data:`ASPRS_MIN_CHECKPOINTS`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from scenegen.errors import DatasetError
from scenegen.io import dataset as ds

from .survey import detected_centres, read_control

ASPRS_MIN_CHECKPOINTS = 30  # Edition 2 (2023), section 7.7: the least number of checkpoints


@dataclass(frozen=True)
class CameraModel:
    """Pixels to normalised image coordinates: an OpenCV camera matrix and distortion."""

    K: np.ndarray
    dist: np.ndarray

    def normalised(self, px) -> np.ndarray:
        return cv2.undistortPoints(np.asarray(px, float).reshape(-1, 1, 2), self.K, self.dist).reshape(-1, 2)


def camera_of_colmap(cam) -> CameraModel:
    """A COLMAP camera (:class:`benchmarks.peers.colmap_model.ColmapCamera`) as OpenCV's: COLMAP's
    pixel origin is the top-left pixel's corner, OpenCV's its centre (0.5 px apart)."""
    p = cam.params
    m = cam.model
    if m == "SIMPLE_PINHOLE":
        f, cx, cy, dist = p[0], p[1], p[2], (0.0, 0.0, 0.0, 0.0)
        fy = f
    elif m == "PINHOLE":
        f, fy, cx, cy, dist = p[0], p[1], p[2], p[3], (0.0, 0.0, 0.0, 0.0)
    elif m == "SIMPLE_RADIAL":
        f, cx, cy, dist = p[0], p[1], p[2], (p[3], 0.0, 0.0, 0.0)
        fy = f
    elif m == "RADIAL":
        f, cx, cy, dist = p[0], p[1], p[2], (p[3], p[4], 0.0, 0.0)
        fy = f
    elif m == "OPENCV":
        f, fy, cx, cy, dist = p[0], p[1], p[2], p[3], tuple(p[4:8])
    else:
        raise DatasetError(f"COLMAP camera {cam.camera_id}: model {m} is not scored here (PINHOLE, RADIAL, OPENCV...)")
    K = np.array([[f, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])
    return CameraModel(K, np.array(dist, float))


def triangulate(C_wc, pos_w, xn) -> np.ndarray:
    """The point seen at normalised image coordinates ``xn (k, 2)`` by cameras ``C_wc (k, 3, 3)``
    at ``pos_w (k, 3)``: the smallest right singular vector of the stacked ``x x P X = 0`` rows."""
    rows = []
    for C, c, (x, y) in zip(C_wc, pos_w, xn):
        R = C.T
        P = np.column_stack([R, -R @ c])  # x_c = R (X - c)
        rows += [x * P[2] - P[0], y * P[2] - P[1]]
    A = np.array(rows)
    scale = np.abs(A).max(axis=0)  # columns to one scale (metres against the homogeneous 1)
    scale[scale == 0] = 1.0
    X = np.linalg.svd(A / scale)[2][-1] / scale
    return X[:3] / X[3]


@dataclass(frozen=True)
class CheckpointScore:
    input: str
    checkpoints_total: int
    checkpoints_scored: int
    ids: list[int]
    errors_m: list[list[float]]  # per scored checkpoint: x, y, z (w: east, north, up) estimate minus survey
    rmse_x_m: float
    rmse_y_m: float
    rmse_h_m: float  # sqrt(rmse_x^2 + rmse_y^2)
    rmse_v_m: float
    mean_m: list[float]
    horizontal_class_cm: float  # ASPRS (2023) "X-cm": RMSE_H rounded up to 0.1 cm
    vertical_class_cm: float
    meets_asprs_minimum: bool  # at least ASPRS_MIN_CHECKPOINTS scored

    def to_dict(self) -> dict:
        return asdict(self)


def _class_cm(rmse_m: float) -> float:
    return math.ceil(rmse_m * 1000.0 - 1e-9) / 10.0


def score_checkpoints(
    d: ds.Dataset, names, C_wc, pos_w, camera_of, what: str, every_marker: bool = False
) -> CheckpointScore:
    """Checkpoints of dataset ``d`` triangulated with cameras ``(names, C_wc, pos_w)`` (w, OpenCV
    axes); ``camera_of(name) -> CameraModel`` the camera each image is seen with.
    ``every_marker``: for a result made without ground control (our GCP-free AT, COLMAP from the
    images alone), every surveyed marker is an independent check, GCPs included."""
    ctl = read_control(d)
    cen = detected_centres(d)
    at = {n: k for k, n in enumerate(names)}
    ids, errs = [], []
    check = np.arange(len(ctl.ids)) if every_marker else np.flatnonzero(ctl.checkpoint)
    what = what + (" (every marker: no ground control used)" if every_marker else "")
    for i in check:
        m = int(ctl.ids[i])
        seen = [(at[n], uv) for n, uv in sorted(cen.get(m, {}).items()) if n in at]
        if len(seen) < 2:
            continue
        k = np.array([s[0] for s in seen])
        xn = np.vstack([camera_of(names[j]).normalised(uv[None]) for j, (_, uv) in zip(k, seen)])
        X = triangulate(np.asarray(C_wc)[k], np.asarray(pos_w)[k], xn)
        ids.append(m)
        errs.append(X - ctl.X_w[i])
    if not errs:
        raise DatasetError(f"{d.root}: no checkpoint is seen in two registered images of {what}")
    e = np.array(errs)
    r = np.sqrt(np.mean(e**2, axis=0))
    rh = float(np.hypot(r[0], r[1]))
    return CheckpointScore(
        what, int(len(check)), len(ids), ids, e.tolist(), float(r[0]), float(r[1]), rh, float(r[2]),
        e.mean(axis=0).tolist(), _class_cm(rh), _class_cm(float(r[2])), len(ids) >= ASPRS_MIN_CHECKPOINTS,
    )  # fmt: skip


def score_file(root, kind: str, path, every_marker: bool = False) -> CheckpointScore:
    """Checkpoint scores of a COLMAP model (its own intrinsics), an OPK file or our AT's
    ``at/eo_adjusted.csv`` (``kind = "at"``; both with the dataset's camera)."""
    from scenegen.geometry.axes import C_wc_from_opk

    from .at import read_eo_adjusted
    from .peers.colmap_model import read_model
    from .peers.opk import read_opk
    from .peers.score import check_model_size

    d = ds.Dataset(root)
    cam = d.camera()
    ours = CameraModel(cam.K, cam.dist)
    if kind == "colmap":
        m = read_model(path)
        check_model_size(m, d.image_size(), path)
        cams = {cid: camera_of_colmap(c) for cid, c in m.cameras.items()}
        cid = dict(zip(m.names, m.camera_ids.tolist()))
        return score_checkpoints(
            d, list(m.names), m.C_wc, m.pos_w, lambda n: cams[cid[n]], f"COLMAP model {path}", every_marker
        )
    if kind == "opk":
        names, eo, _ = read_opk(path)
        return score_checkpoints(
            d, list(names), C_wc_from_opk(eo[:, 3:]), eo[:, :3], lambda n: ours, f"OPK {path}", every_marker
        )
    if kind == "at":
        p = d.root / "at" / "eo_adjusted.csv" if path is None else path
        if not p.is_file():
            raise DatasetError(f"{p}: missing: run 'uavbench at {d.root}' first")
        names, eo, _ = read_eo_adjusted(p)
        return score_checkpoints(
            d, list(names), C_wc_from_opk(eo[:, 3:]), eo[:, :3], lambda n: ours, f"our AT {p}", every_marker
        )
    raise ValueError(f"kind: expected colmap, opk or at, got {kind!r}")
