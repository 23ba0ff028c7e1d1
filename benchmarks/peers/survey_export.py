"""The survey pipelines' projects (``uavbench export DIR --format odm|opensfm|metashape|pix4d``):
the images (linked, or copied with ``--copy``) with the side files each program reads, in the
dataset's projected CRS (:mod:`benchmarks.survey`). The checkpoints are never written: they
score the result (``uavbench score DIR --checkpoints``). Formats: :mod:`scenegen.survey.odm`,
:mod:`scenegen.survey.metashape`, :mod:`scenegen.survey.pix4d`, and docs/survey.md.

- ``odm``: ``images/``, ``geo.txt``, ``gcp_list.txt``, ``cameras.json`` (ODM's project folder;
  give ODM ``--cameras cameras.json`` to fix the camera, and ``--geo``/``--gcp`` if it does not
  find them; inside Docker use ``--copy``: a link out of the mounted folder leads nowhere);
- ``opensfm``: ``images/``, ``gcp_list.txt``, ``camera_models_overrides.json``, ``config.yaml``;
- ``metashape``: ``images/``, ``reference_cameras.csv``, ``reference_markers.csv``, ``calibration.xml``;
- ``pix4d``: ``images/``, ``image_geolocation_EPSGnnnnn.csv``, ``gcp_EPSGnnnnn.csv``.
"""

from __future__ import annotations

from datetime import date
from pathlib import Path

from scenegen.io import dataset as ds
from scenegen.survey import metashape, odm, pix4d
from scenegen.survey.exif import _rational

from ..survey import anchor_of, gcp_observations, image_references, read_control

FORMATS = ("odm", "opensfm", "metashape", "pix4d")


def _gcps(d: ds.Dataset):
    _, crs, undulation = anchor_of(d)
    ctl = read_control(d)
    return crs, ctl.points(False, undulation), gcp_observations(d, ctl)


def odm_camera_id(d: ds.Dataset) -> str:
    """ODM's id of the dataset's camera, as ODM computes it from the images' EXIF (the focal
    ratio from the FocalLength and FocalPlaneXResolution rationals, in ODM's float arithmetic)."""
    from scenegen.scenario import of_dataset

    cam, s = d.camera(), of_dataset(d)
    fn, fd = _rational(cam.focal_m * 1e3)
    rn, rd = _rational(1.0 / (cam.pixel_pitch_m * 1e3))
    focal, ppu = fn / fd, rn / rd
    ratio = focal / (cam.width_px * (1 / ppu) * 1)
    return odm.camera_id(s.camera.make, s.camera.model or cam.name, cam.width_px, cam.height_px, ratio)


def export_odm(d: ds.Dataset, out: Path, link) -> list[str]:
    crs, gcps, obs = _gcps(d)
    link(d.images_dir, out / "images")
    ds.atomic_write_text(out / "geo.txt", odm.geo_txt(crs.code, image_references(d)))
    ds.atomic_write_text(out / "gcp_list.txt", odm.gcp_list_txt(crs.code, gcps, obs))
    ds.atomic_write_text(out / "cameras.json", odm.cameras_json(odm_camera_id(d), d.camera()))
    return ["images", "geo.txt", "gcp_list.txt", "cameras.json"]


OPENSFM_CONFIG = """# uavbench export: OpenSfM's settings for this dataset (opensfm/config.py names them)
use_altitude_tag: yes
bundle_use_gcp: yes
"""


def export_opensfm(d: ds.Dataset, out: Path, link) -> list[str]:
    crs, gcps, obs = _gcps(d)
    link(d.images_dir, out / "images")
    ds.atomic_write_text(out / "gcp_list.txt", odm.gcp_list_txt(crs.code, gcps, obs))
    ds.atomic_write_text(out / "camera_models_overrides.json", odm.cameras_json(odm_camera_id(d), d.camera()))
    ds.atomic_write_text(out / "config.yaml", OPENSFM_CONFIG)
    return ["images", "gcp_list.txt", "camera_models_overrides.json", "config.yaml"]


def export_metashape(d: ds.Dataset, out: Path, link) -> list[str]:
    crs, gcps, _ = _gcps(d)
    link(d.images_dir, out / "images")
    ds.atomic_write_text(
        out / "reference_cameras.csv", metashape.reference_cameras_csv(crs.code, crs.name, image_references(d))
    )
    ds.atomic_write_text(out / "reference_markers.csv", metashape.reference_markers_csv(crs.code, crs.name, gcps))
    ds.atomic_write_text(out / "calibration.xml", metashape.calibration_xml(d.camera(), date.today().isoformat()))
    return ["images", "reference_cameras.csv", "reference_markers.csv", "calibration.xml"]


def export_pix4d(d: ds.Dataset, out: Path, link) -> list[str]:
    crs, gcps, _ = _gcps(d)
    link(d.images_dir, out / "images")
    geo, gcp = pix4d.file_name("image_geolocation", crs.epsg), pix4d.file_name("gcp", crs.epsg)
    ds.atomic_write_text(out / geo, pix4d.geolocation_csv(image_references(d)))
    ds.atomic_write_text(out / gcp, pix4d.gcp_csv(gcps))
    return ["images", geo, gcp]


EXPORTERS = {"odm": export_odm, "opensfm": export_opensfm, "metashape": export_metashape, "pix4d": export_pix4d}
