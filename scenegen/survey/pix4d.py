"""Pix4D's side files, with their readers (Pix4D support: "Image geolocation and orientation
import format", "Tie points (GCPs, CPs) import format"). Neither format has a header line, so the
CRS is in the file name (``..._EPSG32652.csv``) and in the export's README.

- image geolocation: per image ``imagename,easting,northing,z,yaw,pitch,roll,accuracy_horizontal,
  accuracy_vertical`` (9 columns; the coordinates in the CRS's axis order: UTM is easting first);
  yaw, pitch, roll in the convention of Pix4D's XMP ``Camera:`` tags (:mod:`.attitude`);
- GCPs: ``label,easting,northing,z,accuracy_horizontal,accuracy_vertical`` (6 columns).
Pix4D's marks (a GCP's image coordinates) have no documented import format: a Pix4D user marks
the GCPs in the program (or takes ODM's ``gcp_list.txt``).
"""

from __future__ import annotations

from ..errors import DatasetError
from ..io.records import read_text
from .reference import ControlPoint, ImageReference, label_rows


def file_name(stem: str, epsg: int) -> str:
    return f"{stem}_EPSG{epsg}.csv"


def geolocation_csv(refs: list[ImageReference]) -> str:
    rows = []
    for r in refs:
        v = [r.easting_m, r.northing_m, r.height_m, r.yaw_deg, r.pitch_deg, r.roll_deg, r.sigma_horizontal_m,
             r.sigma_vertical_m]  # fmt: skip
        rows.append(",".join([r.name, *(f"{x:.6f}" for x in v)]))
    return "\n".join(rows) + "\n"


def gcp_csv(points: list[ControlPoint]) -> str:
    rows = []
    for p in points:
        v = [p.easting_m, p.northing_m, p.height_m, p.sigma_horizontal_m, p.sigma_vertical_m]
        rows.append(",".join([p.label, *(f"{x:.6f}" for x in v)]))
    return "\n".join(rows) + "\n"


def read_csv(path, columns: int) -> list[list]:
    """Rows (label, then numbers) of a file of ``columns`` comma-separated fields."""
    lines = read_text(path, "a Pix4D CSV file").splitlines()
    rows = label_rows(path, enumerate(lines, 1), columns)
    if not rows:
        raise DatasetError(f"{path}: empty")
    return rows
