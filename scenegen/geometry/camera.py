"""Camera model from physical specifications, presets, projection and distortion.

A :class:`Camera` is a record: pixel grid, pixel pitch, focal length, principal point
(OpenCV pixel convention, frame ``i``) and optional Brown distortion (k1, k2, p1, p2 on
normalised coordinates, the OpenCV model). Functions project points given in the
OpenCV camera frame ``c``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace

import numpy as np

from ..errors import check_positive, check_shape

READOUTS = ("top-down", "bottom-up", "left-right", "right-left")  # a rolling shutter's first line


@dataclass(frozen=True)
class Camera:
    name: str
    width_px: int  # image width (pixels)
    height_px: int  # image height (pixels)
    pixel_pitch_m: float  # pixel size on the sensor (m)
    focal_m: float  # focal length / principal distance c (m)
    cx_px: float  # principal point, OpenCV convention: top-left pixel centre = (0, 0)
    cy_px: float
    k1: float = 0.0  # radial distortion (unitless, on normalised coordinates)
    k2: float = 0.0
    p1: float = 0.0  # tangential distortion
    p2: float = 0.0
    readout_s: float = 0.0  # rolling shutter: first line to last (s); 0: a global shutter (geometry.rolling)
    readout: str = "top-down"  # which line is read first: top-down | bottom-up | left-right | right-left

    def __post_init__(self):
        for f in ("pixel_pitch_m", "focal_m"):
            check_positive(f"camera.{f}", getattr(self, f))
        if not (np.isfinite(self.readout_s) and 0 <= self.readout_s < 1):
            raise ValueError(f"camera.readout_s: expected a number in [0, 1) s, got {self.readout_s!r}")
        if self.readout not in READOUTS:
            raise ValueError(f"camera.readout: expected one of {', '.join(READOUTS)}, got {self.readout!r}")
        for f in ("width_px", "height_px"):
            v = getattr(self, f)
            if not (isinstance(v, int) and v >= 16):
                raise ValueError(f"camera.{f}: expected an integer >= 16, got {v!r}")

    @property
    def f_px(self) -> float:
        """Focal length in pixels."""
        return self.focal_m / self.pixel_pitch_m

    @property
    def K(self) -> np.ndarray:
        """3x3 OpenCV intrinsic matrix (pixels)."""
        return np.array([[self.f_px, 0, self.cx_px], [0, self.f_px, self.cy_px], [0, 0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """OpenCV distortion vector (k1, k2, p1, p2)."""
        return np.array([self.k1, self.k2, self.p1, self.p2])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    @property
    def sensor_size_m(self) -> tuple[float, float]:
        return self.width_px * self.pixel_pitch_m, self.height_px * self.pixel_pitch_m

    @property
    def fov_rad(self) -> tuple[float, float]:
        """Full horizontal and vertical field of view (rad), undistorted."""
        w, h = self.sensor_size_m
        return 2 * np.arctan(w / (2 * self.focal_m)), 2 * np.arctan(h / (2 * self.focal_m))

    def gsd_m(self, distance_m: float) -> float:
        """Ground sample distance at ``distance_m`` along the optical axis (m)."""
        return self.pixel_pitch_m * distance_m / self.focal_m


def centred(name, width_px, height_px, pixel_pitch_m, focal_m, **dist) -> Camera:
    """A camera with the principal point at the image centre."""
    return Camera(
        name, width_px, height_px, pixel_pitch_m, focal_m, (width_px - 1) / 2.0, (height_px - 1) / 2.0, **dist
    )


PRESETS = {
    # paper A: GEVICAM GD155000C with Schneider XNP 1.4/17
    "gd155000c-17mm": centred("gd155000c-17mm", 2456, 2058, 3.45e-6, 17e-3),
    # paper B: vision sensor, 25 mm, 4000 x 3000 px of 8 um
    "paper-b-vision": centred("paper-b-vision", 4000, 3000, 8e-6, 25e-3),
}


def preset(name: str, downscale: float = 1.0) -> Camera:
    """A preset camera, optionally scaled down (same field of view, fewer pixels)."""
    if name not in PRESETS:
        raise ValueError(f"camera.preset: expected one of {sorted(PRESETS)}, got {name!r}")
    cam = PRESETS[name]
    if downscale == 1.0:
        return cam
    check_positive("camera.downscale", downscale)
    w = int(round(cam.width_px / downscale))
    h = int(round(cam.height_px / downscale))
    pitch = cam.pixel_pitch_m * cam.width_px / w
    return replace(
        centred(f"{name}/{downscale:g}", w, h, pitch, cam.focal_m), k1=cam.k1, k2=cam.k2, p1=cam.p1, p2=cam.p2
    )


def distort_normalised(cam: Camera, xy) -> np.ndarray:
    """Brown model on normalised coordinates ``(n, 2) -> (n, 2)`` (OpenCV's formula)."""
    xy = np.asarray(xy, dtype=float)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + cam.k1 * r2 + cam.k2 * r2 * r2
    xd = x * radial + 2 * cam.p1 * x * y + cam.p2 * (r2 + 2 * x * x)
    yd = y * radial + cam.p1 * (r2 + 2 * y * y) + 2 * cam.p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_normalised(cam: Camera, xy_d, iterations: int = 20) -> np.ndarray:
    """Inverse of :func:`distort_normalised` by fixed-point iteration."""
    xy_d = np.asarray(xy_d, dtype=float)
    xy = xy_d.copy()
    for _ in range(iterations):
        err = distort_normalised(cam, xy) - xy_d
        xy = xy - err
    return xy


def project_c(cam: Camera, xyz_c) -> np.ndarray:
    """Pixels ``(n, 2)`` of points ``(n, 3)`` in the OpenCV camera frame (m).

    Points behind the camera give NaN.
    """
    xyz = check_shape("xyz_c", xyz_c, (None, 3))
    z = xyz[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = xyz[:, :2] / z[:, None]
    xy[z <= 0] = np.nan
    if cam.has_distortion:
        xy = distort_normalised(cam, xy)
    return np.stack([cam.f_px * xy[:, 0] + cam.cx_px, cam.f_px * xy[:, 1] + cam.cy_px], axis=1)


def rays_c(cam: Camera, uv_px) -> np.ndarray:
    """Rays ``(n, 3)`` in frame c with unit z (so ``z-depth * ray`` is the point)."""
    uv = check_shape("uv_px", uv_px, (None, 2))
    xy = np.stack([(uv[:, 0] - cam.cx_px) / cam.f_px, (uv[:, 1] - cam.cy_px) / cam.f_px], axis=1)
    if cam.has_distortion:
        xy = undistort_normalised(cam, xy)
    return np.concatenate([xy, np.ones((len(xy), 1))], axis=1)


def points_w(cam: Camera, C_wc, pos_w, uv_px, z) -> np.ndarray:
    """The points ``(n, 3)`` in w of pixels ``uv_px`` ``(n, 2)`` at z-depths ``z`` ``(n,)`` (m),
    seen from the pose ``C_wc`` (camera axes to w) and ``pos_w``."""
    ray = rays_c(cam, np.asarray(uv_px, dtype=np.float64))
    return (
        np.asarray(pos_w, dtype=np.float64)
        + (ray * np.asarray(z, dtype=np.float64)[:, None]) @ np.asarray(C_wc, dtype=np.float64).T
    )


def view_box_w(cam: Camera, C_wc, pos_w, depth: np.ndarray, step: int = 16) -> tuple[float, float, float, float] | None:
    """The horizontal box ``(x0, x1, y0, y1)`` in w (m) of what a view's ``depth`` (h, w) shows,
    from every ``step``-th pixel, grown by ``step`` pixels' footprint at the farthest depth; None
    when nothing is drawn."""
    h, w = depth.shape
    vs, us = np.mgrid[0:h:step, 0:w:step]
    dc = depth[vs, us].astype(np.float64)
    ok = np.isfinite(dc)
    if not ok.any():
        return None
    p = points_w(cam, C_wc, pos_w, np.column_stack([us[ok], vs[ok]]), dc[ok])
    pad = step * float(dc[ok].max()) / cam.f_px
    return p[:, 0].min() - pad, p[:, 0].max() + pad, p[:, 1].min() - pad, p[:, 1].max() + pad


def photo_mm_from_px(cam: Camera, uv_px) -> np.ndarray:
    """Photo coordinates (mm, principal-point origin, x right, y up: frame p) from pixels."""
    uv = np.asarray(uv_px, dtype=float)
    pitch_mm = cam.pixel_pitch_m * 1e3
    return np.stack([(uv[..., 0] - cam.cx_px) * pitch_mm, -(uv[..., 1] - cam.cy_px) * pitch_mm], axis=-1)


def px_from_photo_mm(cam: Camera, xy_mm) -> np.ndarray:
    """Inverse of :func:`photo_mm_from_px`."""
    xy = np.asarray(xy_mm, dtype=float)
    pitch_mm = cam.pixel_pitch_m * 1e3
    return np.stack([xy[..., 0] / pitch_mm + cam.cx_px, -xy[..., 1] / pitch_mm + cam.cy_px], axis=-1)


def camera_to_dict(cam: Camera) -> dict:
    """The camera's fields; a global shutter's readout fields are left out (camera.json as before)."""
    d = {k: getattr(cam, k) for k in Camera.__dataclass_fields__}
    if cam.readout_s == 0:
        del d["readout_s"], d["readout"]
    return d


def camera_from_dict(d: dict) -> Camera:
    """The camera of a dict as :func:`camera_to_dict` writes it, validated: a missing, unknown or
    non-numeric field raises ``ValueError`` naming it (never a ``TypeError`` from the constructor)."""
    if not isinstance(d, dict):
        raise ValueError(f"camera: expected an object of camera fields, got {type(d).__name__}")
    fields = Camera.__dataclass_fields__
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"camera.{unknown[0]}: unknown field; allowed: {', '.join(fields)}")
    missing = [k for k, f in fields.items() if f.default is dataclasses.MISSING and k not in d]
    if missing:
        raise ValueError(f"camera.{missing[0]}: missing")
    for k, v in d.items():
        if k in ("name", "readout"):
            if not isinstance(v, str):
                raise ValueError(f"camera.{k}: expected a string, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"camera.{k}: expected a finite number, got {v!r}")
    return Camera(**d)
