"""A dataset's survey records, read back from its files: the projected CRS (``anchor.json``), each
image's measured position and attitude in it (``eo/measured.csv``, as the images' EXIF/XMP carry
them), the ground control and checkpoints (``markers/control.csv``) and the markers' centres as
detected in the images (``matching/landmarks.csv``: the diagonals of the four detected corners,
undistorted, meeting; what a person clicking the target's centre would give).

Used by the pipelines' side files (:mod:`benchmarks.peers.survey_export`) and the checkpoint
scores (:mod:`benchmarks.checkpoints`)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.geometry.earth import Anchor
from scenegen.geometry.planar import diagonal_intersection
from scenegen.io import dataset as ds
from scenegen.survey.attitude import ypr_from_C_wc
from scenegen.survey.projection import MapCrs, map_crs
from scenegen.survey.reference import ControlObservation, ControlPoint, ImageReference, label

from .summaries import read_summary

CONTROL_FILE = "markers/control.csv"
# the accuracy the side files state for the GCPs: a network-RTK survey of targets (1 cm horizontal,
# 2 cm vertical, 1 sigma). The coordinates themselves are exact; a pipeline needs a positive sigma
STATED_SIGMA_H_M, STATED_SIGMA_V_M = 0.01, 0.02
LANDMARKS = "matching/landmarks.csv"


def anchor_of(d: ds.Dataset) -> tuple[Anchor, MapCrs, float]:
    """The dataset's anchor, projected CRS and geoid undulation (m), from ``anchor.json``."""
    a = d.json("anchor.json")
    crs = a.get("crs")
    if not isinstance(crs, dict) or not isinstance(crs.get("epsg"), int):
        raise DatasetError(f"{d.path('anchor.json')}: no crs.epsg (written before the survey package): render it again")
    anchor = Anchor(np.radians(a["lat_deg"]), np.radians(a["lon_deg"]), a["h_m"])
    return anchor, map_crs(a["lat_deg"], a["lon_deg"], crs["epsg"]), float(a.get("geoid_undulation_m", 0.0))


def image_references(d: ds.Dataset) -> list[ImageReference]:
    """Every image's measured (GPS/IMU) position in the projected CRS and its yaw, pitch, roll."""
    anchor, crs, undulation = anchor_of(d)
    names, _, eo, sig = d.eo("eo/measured.csv")
    lla = anchor.lla_from_w(eo[:, :3])
    lat, lon = np.degrees(lla[:, 0]), np.degrees(lla[:, 1])
    e, n = crs.projected_from_lla(lat, lon)
    ypr = ypr_from_C_wc(C_wc_from_opk(eo[:, 3:]), anchor.C_ew, lla[:, 0], lla[:, 1])
    if sig is None:
        raise DatasetError(f"{d.path('eo/measured.csv')}: no sigma columns")
    return [
        ImageReference(
            names[k],
            float(e[k]),
            float(n[k]),
            float(lla[k, 2] - undulation),
            *map(float, ypr[k]),
            float(sig[k, 0]),
            float(sig[k, 2]),
            float(np.degrees(sig[k, 3])),
        )  # fmt: skip
        for k in range(len(names))
    ]


@dataclass(frozen=True)
class Control:
    """``markers/control.csv``: every marker's centre and role."""

    ids: np.ndarray  # (k,) int
    checkpoint: np.ndarray  # (k,) bool
    X_w: np.ndarray  # (k, 3) centres in w (m)
    easting_m: np.ndarray  # (k,) in the dataset's CRS
    northing_m: np.ndarray
    h_m: np.ndarray  # (k,) ellipsoidal

    def points(self, checkpoints: bool, undulation: float) -> list[ControlPoint]:
        sel = np.flatnonzero(self.checkpoint == checkpoints)
        return [
            ControlPoint(
                label(self.ids[i], checkpoints),
                float(self.easting_m[i]),
                float(self.northing_m[i]),
                float(self.h_m[i] - undulation),
                STATED_SIGMA_H_M,
                STATED_SIGMA_V_M,
            )
            for i in sel
        ]


def read_control(d: ds.Dataset) -> Control:
    if not d.path(CONTROL_FILE).is_file():
        raise DatasetError(
            f"{d.path(CONTROL_FILE)}: missing (a dataset without markers, or rendered before it existed)"
        )
    t = d.csv(CONTROL_FILE)
    try:
        ids = np.array([int(x) for x in t.names])
    except ValueError:
        raise DatasetError(f"{t.path}: the id column must hold integers") from None
    seen: set[int] = set()
    for row, i in enumerate(ids.tolist(), 2):
        if i in seen:
            raise DatasetError(f"{t.path}:{row}: marker {i} listed twice")
        seen.add(i)
    chk = t.col("checkpoint")
    if not np.all(np.isin(chk, (0.0, 1.0))):
        raise DatasetError(f"{t.path}: checkpoint: expected 0 (GCP) or 1 (checkpoint)")
    surveyed = set(ds.read_survey(d))
    if set(ids.tolist()) != surveyed:
        odd = sorted(set(ids.tolist()) ^ surveyed)
        raise DatasetError(f"{t.path}: marker {odd[0]} is in one of it and markers/survey.csv, not in both")
    o = np.argsort(ids, kind="stable")  # joined by id: the file's row order does not matter
    return Control(
        ids[o], (chk == 1.0)[o], t.cols("X_m", "Y_m", "Z_m")[o], t.col("E_m")[o], t.col("N_m")[o], t.col("h_m")[o]
    )


def _landmarks(d: ds.Dataset) -> ds.Table:
    """``matching/landmarks.csv``, checked against the matching stage's summary: written by a
    complete stage (its summary lists the file's sha256) for this dataset's content."""
    path = d.root / LANDMARKS
    for summary in ("summary.json", "landmarks_summary.json"):
        sp = d.root / "matching" / summary
        s = read_summary(sp, "matching", missing=None)
        if s is None or "landmarks.csv" not in s["files"]:
            continue
        files = s["files"]
        if s["inputs"]["dataset"] != d.content_key:
            raise DatasetError(f"{sp}: made from other dataset files (stale): run 'uavbench match {d.root}' again")
        if not path.is_file() or ds.sha256_file(path) != files["landmarks.csv"]:
            raise DatasetError(
                f"{path}: not the file {sp} lists (changed or missing): run 'uavbench match {d.root}' again"
            )
        return ds.read_csv(path)
    raise DatasetError(
        f"{d.root}: not matched: run 'uavbench match {d.root}' first (the GCPs' image coordinates are its detections)"
    )


def detected_centres(d: ds.Dataset) -> dict[int, dict[str, np.ndarray]]:
    """marker id -> image name -> its centre as detected (OpenCV pixels, (2,)): the diagonals of
    the four detected corners meeting, in the undistorted image, then distorted back."""
    t = _landmarks(d)
    mk, corner = t.col("marker").astype(int), t.col("corner").astype(int)
    uv = t.cols("u_px", "v_px")
    cam = d.camera()
    K, dist = cam.K, cam.dist
    groups: dict[tuple[int, str], np.ndarray] = {}
    for i, name in enumerate(t.names):
        g = groups.setdefault((int(mk[i]), name), np.full((4, 2), np.nan))
        if not 0 <= corner[i] < 4:
            raise DatasetError(f"{t.path}:{i + 2}: corner: expected 0-3, got {corner[i]}")
        g[corner[i]] = uv[i]
    keys = [k for k, g in groups.items() if np.all(np.isfinite(g))]
    out: dict[int, dict[str, np.ndarray]] = {}
    if not keys:
        return out
    corners = np.stack([groups[k] for k in keys])
    xn = cv2.undistortPoints(corners.reshape(-1, 1, 2), K, dist).reshape(-1, 4, 2)
    cn = diagonal_intersection(xn)
    pts = np.column_stack([cn, np.ones(len(cn))])
    px, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    for (m, name), c in zip(keys, px.reshape(-1, 2)):
        out.setdefault(m, {})[name] = c
    return out


def gcp_observations(d: ds.Dataset, ctl: Control, checkpoints: bool = False) -> list[ControlObservation]:
    """The image observations of the GCPs (or of the checkpoints), as detected."""
    cen = detected_centres(d)
    obs = []
    for i in np.flatnonzero(ctl.checkpoint == checkpoints):
        m = int(ctl.ids[i])
        for name in sorted(cen.get(m, {})):
            u, v = cen[m][name]
            obs.append(ControlObservation(label(m, checkpoints), name, float(u), float(v)))
    return obs
