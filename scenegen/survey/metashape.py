"""Agisoft Metashape's side files, with their readers (Metashape Professional user manual:
"Reference pane", "Import reference"; appendix "Camera models").

- ``reference_cameras.csv``: comment lines (``#``) naming the CRS and the columns, then per image
  ``label,easting,northing,height,yaw,pitch,roll,acc_x,acc_y,acc_z,acc_yaw,acc_pitch,acc_roll``
  (the columns Import Reference is told in its dialog; angles in :mod:`.attitude`'s convention,
  which is Metashape's yaw, pitch, roll: 0, 0, 0 a nadir camera whose image top points north).
- ``reference_markers.csv``: ``label,easting,northing,height,acc_x,acc_y,acc_z`` of the GCPs.
- ``calibration.xml``: the camera in Metashape's frame model. Its pixel origin is the top-left
  *corner* of the image and its principal point an offset from the image centre,
  ``u = w / 2 + cx + f x'``; its tangential terms are OpenCV's swapped:
  ``x' = x (1 + K1 r^2 + K2 r^4 + K3 r^6) + P1 (r^2 + 2 x^2) + 2 P2 x y``, so P1 = OpenCV's p2
  and P2 = OpenCV's p1 (tests/test_survey_formats.py checks it against OpenCV's projection).
Metashape is proprietary: these files are tested against its documented equations, not the program.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ..errors import DatasetError
from ..geometry.camera import Camera
from ..io.records import read_text
from .reference import ControlPoint, ImageReference, label_rows

CAMERA_COLUMNS = ("label", "easting", "northing", "height", "yaw", "pitch", "roll",
                  "acc_x", "acc_y", "acc_z", "acc_yaw", "acc_pitch", "acc_roll")  # fmt: skip
MARKER_COLUMNS = ("label", "easting", "northing", "height", "acc_x", "acc_y", "acc_z")


def _head(crs_code: str, crs_name: str, columns) -> list[str]:
    return [
        f"# CRS: {crs_code} ({crs_name}); heights: the images' EXIF datum (docs/survey.md)",
        "#" + ",".join(columns),
    ]


def reference_cameras_csv(crs_code: str, crs_name: str, refs: list[ImageReference]) -> str:
    lines = _head(crs_code, crs_name, CAMERA_COLUMNS)
    for r in refs:
        h, z, a = r.sigma_horizontal_m, r.sigma_vertical_m, r.sigma_angle_deg
        v = [r.easting_m, r.northing_m, r.height_m, r.yaw_deg, r.pitch_deg, r.roll_deg, h, h, z, a, a, a]
        lines.append(",".join([r.name, *(f"{x:.6f}" for x in v)]))
    return "\n".join(lines) + "\n"


def reference_markers_csv(crs_code: str, crs_name: str, points: list[ControlPoint]) -> str:
    lines = _head(crs_code, crs_name, MARKER_COLUMNS)
    for p in points:
        v = [p.easting_m, p.northing_m, p.height_m, p.sigma_horizontal_m, p.sigma_horizontal_m, p.sigma_vertical_m]
        lines.append(",".join([p.label, *(f"{x:.6f}" for x in v)]))
    return "\n".join(lines) + "\n"


def read_reference_csv(path, columns=CAMERA_COLUMNS) -> tuple[str, list[list]]:
    """The CRS code and the rows (label, then numbers) of a file :func:`reference_cameras_csv` or
    :func:`reference_markers_csv` (``columns=MARKER_COLUMNS``) wrote."""
    lines = read_text(path, "a Metashape reference file").splitlines()
    if len(lines) < 2 or not lines[0].startswith("# CRS: EPSG:"):
        raise DatasetError(f"{path}:1: expected '# CRS: EPSG:NNNNN ...'")
    crs = lines[0].split()[2]
    if lines[1] != "#" + ",".join(columns):
        raise DatasetError(f"{path}:2: expected the columns #{','.join(columns)}")
    rows = label_rows(path, enumerate(lines[2:], 3), len(columns))
    return crs, rows


def calibration_xml(cam: Camera, date: str) -> str:
    root = ET.Element("calibration")
    vals = [
        ("projection", "frame"),
        ("width", str(cam.width_px)),
        ("height", str(cam.height_px)),
        ("f", repr(cam.f_px)),
        ("cx", repr(cam.cx_px + 0.5 - cam.width_px / 2.0)),
        ("cy", repr(cam.cy_px + 0.5 - cam.height_px / 2.0)),
        ("k1", repr(cam.k1)),
        ("k2", repr(cam.k2)),
        ("k3", "0"),
        ("p1", repr(cam.p2)),  # Metashape's P1 is OpenCV's p2 (module docstring)
        ("p2", repr(cam.p1)),
        ("date", date),
    ]
    for k, v in vals:
        ET.SubElement(root, k).text = v
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


CALIBRATION_FIELDS = ("width", "height", "f", "cx", "cy", "k1", "k2", "k3", "p1", "p2")


def read_calibration_xml(path) -> dict[str, float]:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise DatasetError(f"{path}: not readable as XML ({e})") from None
    if root.tag != "calibration" or root.findtext("projection") != "frame":
        raise DatasetError(f"{path}: expected <calibration> with <projection>frame</projection>")
    out = {}
    for k in CALIBRATION_FIELDS:
        v = root.findtext(k)
        if v is None:
            raise DatasetError(f"{path}: <{k}> is missing")
        try:
            out[k] = float(v)
        except ValueError:
            raise DatasetError(f"{path}: <{k}>: expected a number, got {v!r}") from None
    return out
