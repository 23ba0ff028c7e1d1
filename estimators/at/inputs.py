"""Blocks from a matched dataset (mode a: tie points from the rendered images).

Reads only what a real system has: the camera, the measured EO with its sigmas
(``eo/measured.csv``) and the tie points of ``uavbench match`` (``matching/tiepoints.csv``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scenegen import dataset as ds
from scenegen.camera import Camera, camera_from_dict, rays_c
from scenegen.errors import DatasetError

from .problem import Block


def read_table(path: Path, name_dtype=str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """One of our CSV files: header, first column, numeric columns ``(rows, k)``."""
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    with open(path) as f:
        header = f.readline().strip().split(",")
    if len(header) < 2:
        raise DatasetError(f"{path}: expected a header with two or more columns, got {header}")
    first = np.loadtxt(path, delimiter=",", skiprows=1, usecols=0, dtype=name_dtype, ndmin=1)
    vals = np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(1, len(header)), ndmin=2)
    return header, first, vals


def photo_m_from_px(cam: Camera, uv_px) -> np.ndarray:
    """Photo coordinates (m, frame p, principal point origin), lens distortion removed."""
    r = rays_c(cam, uv_px)  # unit z, OpenCV axes
    return np.column_stack([r[:, 0] * cam.focal_m, -r[:, 1] * cam.focal_m])


def eo_prior(d: ds.Dataset) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Names, strips, the measured EO ``(m, 6)`` (m, rad) and its sigmas ``(m, 6)``."""
    head, names, v = d.csv("eo/measured.csv")
    if "sigma_X_m" not in head:
        raise DatasetError(f"{d.root}/eo/measured.csv: no sigma columns")
    eo = np.column_stack([v[:, 1:4], np.radians(v[:, 4:7])])
    sig = np.column_stack([v[:, 8:11], np.radians(v[:, 11:14])])
    return names, v[:, 7].astype(int), eo, sig


def tiepoint_block(d: ds.Dataset) -> Block:
    """The block of a matched dataset: every tie-point observation, EO from GPS/IMU."""
    match = d.root / "matching"
    if not (match / "summary.json").is_file():
        raise DatasetError(f"{d.root}: not matched (no matching/summary.json); run 'uavbench match {d.root}' first")
    cam = camera_from_dict(d.json("camera.json")["model"])
    names, strip, eo, sig = eo_prior(d)
    _, img_names, v = read_table(match / "tiepoints.csv")
    index = {n: i for i, n in enumerate(names)}
    try:
        image = np.array([index[n] for n in img_names], dtype=int)
    except KeyError as e:
        raise DatasetError(f"{match}/tiepoints.csv: image {e.args[0]!r} is not in eo/measured.csv") from None
    tracks, point = np.unique(v[:, 0].astype(np.int64), return_inverse=True)
    xy = photo_m_from_px(cam, v[:, 1:3])
    return Block(tuple(names), strip, cam.focal_m, cam.pixel_pitch_m, eo, sig, image, point, xy, len(tracks), tracks)
