"""OpenDroneMap's and OpenSfM's side files, with their readers.

- ``geo.txt`` (ODM, "Image Geolocation Files"; read by ``opendm/geo.py``): a CRS line
  (``EPSG:NNNNN``), then per image ``name x y z yaw pitch roll horizontal_accuracy
  vertical_accuracy``, space-separated; ODM sets the image's yaw, pitch and roll from it as they
  are (no make-specific normalisation: pitch 0 = nadir, :mod:`.attitude`).
- ``gcp_list.txt`` (ODM and OpenSfM, ``opensfm/io.py read_gcp_list``): a CRS line, then per
  observation ``x y z pixel_x pixel_y image_name gcp_name``; OpenSfM takes pixel coordinates with
  the top-left pixel's centre at (0, 0) (``normalized_image_coordinates`` adds 0.5).
- ``cameras.json`` (ODM ``--cameras``; OpenSfM ``camera_models_overrides.json``): the camera in
  OpenSfM's ``brown`` model, lengths in units of the image's larger side, the principal point
  from the image centre, keyed by ODM's camera id (``opendm/photo.py camera_id``:
  ``v2 make model width height brown focal_ratio``, lower case), which ODM computes from the
  EXIF's FocalLength and FocalPlaneXResolution (no FocalLengthIn35mmFilm: :mod:`.exif`).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import DatasetError
from ..geometry.camera import Camera
from ..io.records import NUM, read_json, read_text
from .reference import ControlObservation, ControlPoint, ImageReference


def _f(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}f}"


def geo_txt(crs_code: str, refs: list[ImageReference]) -> str:
    lines = [crs_code]
    for r in refs:
        lines.append(
            " ".join(
                [
                    r.name,
                    _f(r.easting_m),
                    _f(r.northing_m),
                    _f(r.height_m),
                    _f(r.yaw_deg, 6),
                    _f(r.pitch_deg, 6),
                    _f(r.roll_deg, 6),
                    _f(r.sigma_horizontal_m),
                    _f(r.sigma_vertical_m),
                ]
            )  # fmt: skip
        )
    return "\n".join(lines) + "\n"


def gcp_list_txt(crs_code: str, points: list[ControlPoint], obs: list[ControlObservation]) -> str:
    at = {p.label: p for p in points}
    lines = [crs_code]
    for o in obs:
        p = at[o.label]
        lines.append(
            " ".join(
                [_f(p.easting_m), _f(p.northing_m), _f(p.height_m), _f(o.u_px, 3), _f(o.v_px, 3), o.image, o.label]
            )
        )
    return "\n".join(lines) + "\n"


def _lines(path: Path) -> list[tuple[int, list[str]]]:
    text = read_text(path, "an ODM text file")
    out = []
    for no, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if line:
            out.append((no, line.split()))
    if not out:
        raise DatasetError(f"{path}: empty")
    return out


def _crs(path, no, words) -> str:
    if len(words) != 1 or not words[0].upper().startswith("EPSG:") or not words[0][5:].isdigit():
        raise DatasetError(f"{path}:{no}: expected the CRS line EPSG:NNNNN, got {' '.join(words)!r}")
    return words[0].upper()


def _nums(path, no, words, names) -> list[float]:
    out = []
    for w, n in zip(words, names):
        try:
            out.append(float(w))
        except ValueError:
            raise DatasetError(f"{path}:{no}: {n}: expected a number, got {w!r}") from None
    return out


GEO_FIELDS = ("x", "y", "z", "yaw", "pitch", "roll", "horizontal_accuracy", "vertical_accuracy")


def read_geo_txt(path) -> tuple[str, list[ImageReference]]:
    """The CRS and the images of a ``geo.txt`` (9 fields per line, as :func:`geo_txt` writes)."""
    rows = _lines(path)
    crs = _crs(path, *rows[0])
    refs, seen = [], set()
    for no, w in rows[1:]:
        if len(w) != 9:
            raise DatasetError(f"{path}:{no}: expected name and {len(GEO_FIELDS)} numbers, got {len(w)} fields")
        if w[0] in seen:
            raise DatasetError(f"{path}:{no}: image {w[0]!r} listed twice")
        seen.add(w[0])
        v = _nums(path, no, w[1:], GEO_FIELDS)
        refs.append(ImageReference(w[0], *v[:6], v[6], v[7], float("nan")))
    return crs, refs


def read_gcp_list(path) -> tuple[str, list[tuple[float, float, float]], list[ControlObservation]]:
    """The CRS, each observation's ground coordinates and the observations of a ``gcp_list.txt``."""
    rows = _lines(path)
    crs = _crs(path, *rows[0])
    xyz, obs, seen = [], [], set()
    for no, w in rows[1:]:
        if len(w) < 6:
            raise DatasetError(f"{path}:{no}: expected x y z pixel_x pixel_y image [name], got {len(w)} fields")
        v = _nums(path, no, w[:5], ("x", "y", "z", "pixel_x", "pixel_y"))
        name = w[6] if len(w) > 6 else f"unnamed-{no}"
        if (name, w[5]) in seen:
            raise DatasetError(f"{path}:{no}: {name} observed twice in {w[5]}")
        seen.add((name, w[5]))
        xyz.append(tuple(v[:3]))
        obs.append(ControlObservation(name, w[5], v[3], v[4]))
    return crs, xyz, obs


def camera_id(make: str, model: str, width: int, height: int, focal_ratio: float) -> str:
    """ODM's camera id of an image (``opendm/photo.py``), the key of ``cameras.json``."""
    return " ".join(["v2", make.strip(), model.strip(), str(int(width)), str(int(height)), "brown",
                     str(float(focal_ratio))[:6]]).lower()  # fmt: skip


def brown(cam: Camera) -> dict:
    """``cam`` in OpenSfM's brown model (:func:`cameras_json`)."""
    size = float(max(cam.width_px, cam.height_px))
    return {
        "projection_type": "brown",
        "width": cam.width_px,
        "height": cam.height_px,
        "focal_x": cam.f_px / size,
        "focal_y": cam.f_px / size,
        "c_x": (cam.cx_px + 0.5 - cam.width_px / 2.0) / size,
        "c_y": (cam.cy_px + 0.5 - cam.height_px / 2.0) / size,
        "k1": cam.k1,
        "k2": cam.k2,
        "p1": cam.p1,
        "p2": cam.p2,
        "k3": 0.0,
    }


def cameras_json(key: str, cam: Camera) -> str:
    return json.dumps({key: brown(cam)}, indent=2) + "\n"


BROWN_KEYS = ("projection_type", "width", "height", "focal_x", "focal_y", "c_x", "c_y", "k1", "k2", "p1", "p2", "k3")


BROWN_SCHEMA = {"projection_type": str, **{k: NUM for k in BROWN_KEYS[1:]}}


def read_cameras_json(path) -> dict[str, dict]:
    """ODM's/OpenSfM's ``cameras.json``: cameras by id, each in the brown model with every field."""
    data = read_json(path, {"*": BROWN_SCHEMA})
    if not data:
        raise DatasetError(f"{path}: expected an object of cameras by id")
    for key, c in data.items():
        if c["projection_type"] != "brown":
            raise DatasetError(
                f"{path}: camera {key!r}: expected projection_type 'brown', got {c['projection_type']!r}"
            )
    return data
