"""COLMAP sparse models (``cameras``, ``images``, ``points3D``; ``.txt`` or ``.bin``) read into
arrays, without pycolmap.

Conventions (COLMAP's): an image's pose is world-to-camera, ``x_c = R(q) x_w + t`` with
``q = QW QX QY QZ`` and OpenCV camera axes; pixel coordinates have the centre of the
top-left pixel at (0.5, 0.5). Binary layout as in COLMAP's ``src/colmap/scene/reconstruction_io``
(little endian): cameras ``uint64 n``, then ``int32 id, int32 model, uint64 w, uint64 h,
double params[]``; images ``uint64 n``, then ``int32 id, double q[4], double t[3], int32
camera_id, name\\0, uint64 n2d, (double x, double y, int64 point3D_id)[n2d]``; points3D
``uint64 n``, then ``uint64 id, double xyz[3], uint8 rgb[3], double error, uint64 len,
(int32 image_id, int32 point2D_idx)[len]``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError
from scenegen.geometry.axes import cv_from_colmap
from scenegen.geometry.rotations import matrix_from_q_wxyz
from scenegen.io.records import read_text

#: COLMAP camera models: id -> (name, number of parameters)
CAMERA_MODELS = {
    0: ("SIMPLE_PINHOLE", 3), 1: ("PINHOLE", 4), 2: ("SIMPLE_RADIAL", 4), 3: ("RADIAL", 5), 4: ("OPENCV", 8),
    5: ("OPENCV_FISHEYE", 8), 6: ("FULL_OPENCV", 12), 7: ("FOV", 5), 8: ("SIMPLE_RADIAL_FISHEYE", 4),
    9: ("RADIAL_FISHEYE", 5), 10: ("THIN_PRISM_FISHEYE", 12), 11: ("RAD_TAN_THIN_PRISM_FISHEYE", 16),
}  # fmt: skip
MODEL_PARAMS = {name: n for name, n in CAMERA_MODELS.values()}


@dataclass(frozen=True)
class ColmapCamera:
    camera_id: int
    model: str
    width_px: int
    height_px: int
    params: tuple[float, ...]  # COLMAP's order for the model; principal point in COLMAP pixels


@dataclass(frozen=True)
class ColmapModel:
    cameras: dict[int, ColmapCamera]
    image_ids: np.ndarray  # (n,) int
    names: list[str]  # (n,)
    camera_ids: np.ndarray  # (n,) int
    C_wc: np.ndarray  # (n, 3, 3) OpenCV camera axes to w
    pos_w: np.ndarray  # (n, 3) projection centres in w (m)
    xy_px: list[np.ndarray]  # per image (k, 2) keypoints, COLMAP pixels (+0.5)
    point3d_of_2d: list[np.ndarray]  # per image (k,) point3D id or -1
    point_ids: np.ndarray  # (m,) int
    X_w: np.ndarray  # (m, 3) points (m)
    tracks: list[np.ndarray]  # per point (len, 2): image_id, point2D_idx

    def index_of(self) -> dict[str, int]:
        return {n: k for k, n in enumerate(self.names)}


def _poses(q, t):
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    t = np.asarray(t, dtype=float).reshape(-1, 3)
    if len(q) == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return cv_from_colmap(matrix_from_q_wxyz(q), t)


def _lines(path: Path) -> list[str]:
    return [ln for ln in read_text(path, f"a COLMAP {path.name}").splitlines() if not ln.startswith("#")]


def _read_text(folder: Path) -> ColmapModel:
    cams = {}
    path = folder / "cameras.txt"
    for no, ln in enumerate(read_text(path, "a COLMAP cameras.txt").splitlines(), 1):
        f = ln.split()
        if not f or ln.startswith("#"):
            continue
        if len(f) < 4 or f[1] not in MODEL_PARAMS or len(f) != 4 + MODEL_PARAMS[f[1]]:
            raise DatasetError(
                f"{path}:{no}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS... of a known model, got '{ln[:60]}'"
            )
        try:
            cam = ColmapCamera(int(f[0]), f[1], int(f[2]), int(f[3]), tuple(float(v) for v in f[4:]))
        except ValueError:
            raise DatasetError(f"{path}:{no}: not a number in '{ln[:60]}'") from None
        if cam.camera_id in cams:
            raise DatasetError(f"{path}:{no}: camera {cam.camera_id} again")
        cams[cam.camera_id] = cam
    lines = _lines(folder / "images.txt")
    ids, names, cids, q, t, xy, p3 = [], [], [], [], [], [], []
    k = 0
    while k < len(lines):
        f = lines[k].split()
        if not f:
            k += 1
            continue
        if len(f) < 10:
            raise DatasetError(f"{folder}/images.txt: line '{lines[k][:60]}': expected IMAGE_ID QW QX QY QZ TX TY TZ "
                               "CAMERA_ID NAME")  # fmt: skip
        ids.append(int(f[0]))
        q.append([float(v) for v in f[1:5]])
        t.append([float(v) for v in f[5:8]])
        cids.append(int(f[8]))
        names.append(" ".join(f[9:]))
        pts = lines[k + 1].split() if k + 1 < len(lines) else []
        a = np.array(pts, dtype=float).reshape(-1, 3)
        xy.append(a[:, :2])
        p3.append(a[:, 2].astype(np.int64))
        k += 2
    pids, X, tracks = [], [], []
    for ln in _lines(folder / "points3D.txt"):
        f = ln.split()
        if not f:
            continue
        pids.append(int(f[0]))
        X.append([float(v) for v in f[1:4]])
        tracks.append(np.array(f[8:], dtype=np.int64).reshape(-1, 2))
    return _model(cams, ids, names, cids, q, t, xy, p3, pids, X, tracks)


def _model(cams, ids, names, cids, q, t, xy, p3, pids, X, tracks) -> ColmapModel:
    order = np.argsort(ids, kind="stable")
    C_wc, pos = _poses(np.array(q)[order] if len(q) else q, np.array(t)[order] if len(t) else t)
    return ColmapModel(
        cams, np.array(ids, dtype=np.int64)[order], [names[i] for i in order], np.array(cids, dtype=np.int64)[order],
        C_wc, pos, [xy[i] for i in order], [p3[i] for i in order], np.array(pids, dtype=np.int64),
        np.array(X, dtype=float).reshape(-1, 3), tracks,
    )  # fmt: skip


class _Reader:
    def __init__(self, path: Path):
        self.path, self.buf, self.at = path, path.read_bytes(), 0

    def take(self, fmt: str):
        n = struct.calcsize("<" + fmt)
        if self.at + n > len(self.buf):
            raise DatasetError(f"{self.path}: truncated at byte {self.at}")
        v = struct.unpack_from("<" + fmt, self.buf, self.at)
        self.at += n
        return v

    def array(self, dtype, count: int) -> np.ndarray:
        dt = np.dtype(dtype).newbyteorder("<")
        n = dt.itemsize * count
        if self.at + n > len(self.buf):
            raise DatasetError(f"{self.path}: truncated at byte {self.at}")
        a = np.frombuffer(self.buf, dtype=dt, count=count, offset=self.at)
        self.at += n
        return a

    def name(self) -> str:
        end = self.buf.index(b"\0", self.at)
        s = self.buf[self.at : end].decode()
        self.at = end + 1
        return s


def _read_binary(folder: Path) -> ColmapModel:
    r = _Reader(folder / "cameras.bin")
    cams = {}
    for _ in range(r.take("Q")[0]):
        cid, mid, w, h = r.take("iiQQ")
        if mid not in CAMERA_MODELS:
            raise DatasetError(f"{r.path}: camera {cid}: unknown model id {mid}")
        name, n = CAMERA_MODELS[mid]
        cams[cid] = ColmapCamera(cid, name, w, h, tuple(float(v) for v in r.take("d" * n)))
    r = _Reader(folder / "images.bin")
    ids, names, cids, q, t, xy, p3 = [], [], [], [], [], [], []
    for _ in range(r.take("Q")[0]):
        v = r.take("i7di")
        ids.append(v[0])
        q.append(v[1:5])
        t.append(v[5:8])
        cids.append(v[8])
        names.append(r.name())
        n2 = r.take("Q")[0]
        rec = r.array(np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<i8")]), n2)
        xy.append(np.column_stack([rec["x"], rec["y"]]))
        p3.append(rec["id"].astype(np.int64))
    r = _Reader(folder / "points3D.bin")
    pids, X, tracks = [], [], []
    for _ in range(r.take("Q")[0]):
        v = r.take("Q3d3BdQ")
        pids.append(v[0])
        X.append(v[1:4])
        tracks.append(r.array("<i4", 2 * v[8]).reshape(-1, 2).astype(np.int64))
    return _model(cams, ids, names, cids, q, t, xy, p3, pids, X, tracks)


def read_model(folder) -> ColmapModel:
    """A COLMAP sparse model folder, binary (``*.bin``) if present, else text (``*.txt``)."""
    folder = Path(folder)
    if all((folder / f"{n}.bin").is_file() for n in ("cameras", "images", "points3D")):
        return _read_binary(folder)
    if all((folder / f"{n}.txt").is_file() for n in ("cameras", "images", "points3D")):
        return _read_text(folder)
    raise DatasetError(f"{folder}: not a COLMAP model (expected cameras, images and points3D as .bin or .txt files)")
