"""The records the pipelines' side files are made of, in the dataset's projected CRS: each image's
measured position and attitude, and the ground control with its image observations. Heights are
the EXIF's (ellipsoidal minus ``[anchor] geoid_undulation_m``), so a pipeline that mixes the
images' EXIF with these files sees one datum."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import DatasetError


@dataclass(frozen=True)
class ImageReference:
    name: str  # the image's file name
    easting_m: float
    northing_m: float
    height_m: float  # the EXIF's datum (see the module docstring)
    yaw_deg: float  # scenegen.survey.attitude's convention (pitch 0 = nadir)
    pitch_deg: float
    roll_deg: float
    sigma_horizontal_m: float  # 1 sigma per horizontal axis
    sigma_vertical_m: float
    sigma_angle_deg: float  # 1 sigma per angle


@dataclass(frozen=True)
class ControlPoint:
    label: str  # "gcp-<marker id>" or "check-<marker id>"
    easting_m: float
    northing_m: float
    height_m: float
    sigma_horizontal_m: float  # the accuracy stated to the pipeline (the coordinates are exact)
    sigma_vertical_m: float


@dataclass(frozen=True)
class ControlObservation:
    label: str  # the ControlPoint's
    image: str  # the image's file name
    u_px: float  # the marker's centre as detected, OpenCV pixels (top-left pixel's centre = 0, 0)
    v_px: float


def label(marker_id: int, checkpoint: bool) -> str:
    return f"{'check' if checkpoint else 'gcp'}-{int(marker_id)}"


def label_rows(path, numbered_lines, columns: int) -> list[list]:
    """Rows ``[label, numbers...]`` of comma-separated ``(line number, text)`` lines of ``columns``
    fields each, every label once; one line naming the file and line otherwise."""
    rows, seen = [], set()
    for no, line in numbered_lines:
        f = line.split(",")
        if len(f) != columns:
            raise DatasetError(f"{path}:{no}: expected {columns} fields, got {len(f)}")
        if f[0] in seen:
            raise DatasetError(f"{path}:{no}: {f[0]!r} listed twice")
        seen.add(f[0])
        try:
            rows.append([f[0], *map(float, f[1:])])
        except ValueError:
            raise DatasetError(f"{path}:{no}: expected numbers after the label") from None
    return rows
