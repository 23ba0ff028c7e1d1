"""What the field's software makes of a rendered survey: the figures of the survey package's
measurement (docs/measurements/, docs/survey.md), on a finished ``uavbench run`` folder.

    python -m benchmarks.studies.survey_clients RUN_DIR [--image NAME] [--skip-colmap]

Prints, in Markdown:
- ``exiftool -a -G1`` of one image (Debian's exiftool) and its count of our tags;
- what pycolmap's feature extraction takes from the images alone (camera, focal length against
  the true one, pose priors against the EXIF's positions);
- COLMAP side by side: the side-channel run (``uavbench peer colmap``: the true camera, the
  GPS/IMU priors with their covariance), from the images alone with the camera refined and with
  it held (``--images-only [--hold-camera]``), each run (or taken from its finished stages);
- the checkpoint table: our AT, the GPS/IMU EO (direct georeferencing) and the COLMAP runs, every
  marker a check (none of them used ground control), and the AT with the ``[markers] checkpoints``
  subset.
"""

from __future__ import annotations

import argparse
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks import checkpoints
from benchmarks.peers.opk import write_opk
from benchmarks.summaries import read_summary
from scenegen.io import dataset as ds
from scenegen.survey.read import read_tags

OURS = ("IFD0", "ExifIFD", "GPS", "XMP-Camera", "XMP-tiff")


def exiftool_section(d: ds.Dataset, name: str) -> list[str]:
    path = d.image_path(name)
    out = subprocess.run(["exiftool", "-a", "-G1", str(path)], capture_output=True, text=True, check=True).stdout
    tags = [ln for ln in out.splitlines() if ln.split("]")[0].strip("[ ") in OURS]
    return [f"### `exiftool -a -G1 {path.name}` ({len(tags)} of our tags)", "", "```", out.rstrip(), "```", ""]


def pycolmap_section(d: ds.Dataset) -> list[str]:
    import pycolmap

    names = d.image_names()[:5]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "images"
        folder.mkdir()
        for n in names:
            shutil.copy(d.image_path(n), folder)
        db = Path(tmp) / "db.db"
        pycolmap.extract_features(str(db), str(folder))
        con = sqlite3.connect(db)
        model, params = con.execute("SELECT model, params FROM cameras").fetchone()
        f = float(np.frombuffer(params, np.float64)[0])
        by_id = dict(con.execute("SELECT image_id, name FROM images"))
        rows = con.execute("SELECT corr_data_id, position, coordinate_system FROM pose_priors").fetchall()
    cam = d.camera()
    worst = 0.0
    for data_id, pos, _ in rows:
        t = read_tags((d.image_path(by_id[data_id])).read_bytes(), by_id[data_id])
        p = np.frombuffer(pos, np.float64)
        worst = max(worst, abs(p[0] - t.lat_deg), abs(p[1] - t.lon_deg))
    return [
        f"### pycolmap {pycolmap.__version__}, feature extraction on {len(names)} images alone",
        "",
        f"- camera model id {model}, focal length {f:.4f} px; true {cam.f_px:.4f} px "
        f"({100 * (f / cam.f_px - 1):+.4f} %)",
        f"- {len(rows)} pose priors, coordinate system {sorted({r[2] for r in rows})} (0 = WGS84); largest "
        f"difference from the EXIF's latitude/longitude {worst:.2e} deg",
        "",
    ]


def _peer(root: Path, *flags: str) -> dict:
    subprocess.run([sys.executable, "-m", "benchmarks.cli", "peer", "colmap", str(root), *flags], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    sub = "colmap-images-held" if "--hold-camera" in flags else "colmap-images" if flags else "colmap"
    return read_summary(root / "peers" / sub / "summary.json", "peer-colmap")


def colmap_section(root: Path) -> tuple[list[str], dict]:
    runs = {
        "side channel (true camera, GPS/IMU priors with covariance)": _peer(root),
        "images only, camera refined (COLMAP's default)": _peer(root, "--images-only"),
        "images only, the EXIF's camera held": _peer(root, "--images-only", "--hold-camera"),
    }
    keys = [("eo", k) for k in ("X", "Y", "Z", "omega", "phi", "kappa")] + [("gp", k) for k in ("GP_X", "GP_Y", "GP_Z")]
    lines = ["### COLMAP side by side (absolute, in w)", "",
             "| run | registered | focal (px) | " + " | ".join(f"{k} RMSE" for _, k in keys) + " | wall (s) |",
             "| --- | --- | --- | " + " | ".join("---" for _ in keys) + " | --- |"]  # fmt: skip
    for label, s in runs.items():
        a = s["scores"]["none"]
        cams = s.get("cameras_refined")
        f = f"{cams[0]['params'][0]:.1f}" if cams else "held (true)"
        cells = " | ".join(f"{a[p][k]['rmse']:.3f}" for p, k in keys)
        lines.append(f"| {label} | {a['images_registered']} of {a['images_total']} | {f} | {cells} | "
                     f"{s['wall_s']['total']:.0f} |")  # fmt: skip
    return lines + [""], runs


def checkpoint_section(root: Path, colmap_runs: dict | None) -> list[str]:
    d = ds.Dataset(root)
    with tempfile.TemporaryDirectory() as tmp:
        names, _, eo, sig = d.eo("eo/measured.csv")
        gps_imu = Path(tmp) / "gps_imu.opk"
        write_opk(gps_imu, names, eo, sig)
        rows = [
            ("our AT (mode a, seed 0)", checkpoints.score_file(root, "at", None, True)),
            ("our AT, the [markers] checkpoints only", checkpoints.score_file(root, "at", None, False)),
            ("GPS/IMU EO (direct georeferencing)", checkpoints.score_file(root, "opk", gps_imu, True)),
        ]  # fmt: skip
    for sub, label in (("colmap", "COLMAP, side channel"), ("colmap-images", "COLMAP, images only"),
                       ("colmap-images-held", "COLMAP, images only, camera held")):  # fmt: skip
        model = root / "peers" / sub / "sparse" / "bin"
        if colmap_runs is not None and model.is_dir():
            rows.append((label, checkpoints.score_file(root, "colmap", model, True)))
    lines = ["### Checkpoints", "", "| result | checkpoints | RMSE_x (m) | RMSE_y (m) | RMSE_H (m) | RMSE_V (m) | "
             "ASPRS 2023 H / V class (cm) |", "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for label, s in rows:
        lines.append(f"| {label} | {s.checkpoints_scored} of {s.checkpoints_total} | {s.rmse_x_m:.3f} | "
                     f"{s.rmse_y_m:.3f} | {s.rmse_h_m:.3f} | {s.rmse_v_m:.3f} | {s.horizontal_class_cm:g} / "
                     f"{s.vertical_class_cm:g} |")  # fmt: skip
    return lines + [""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a finished 'uavbench run' folder")
    ap.add_argument("--image", help="the image for exiftool (default: the middle one)")
    ap.add_argument("--skip-colmap", action="store_true", help="no COLMAP runs (pycolmap's extraction still runs)")
    a = ap.parse_args(argv)
    root = Path(a.run)
    d = ds.Dataset(root)
    names = d.image_names()
    out = [f"## Survey clients on {d.json('scenario.json')['name']} ({len(names)} images)", ""]
    out += exiftool_section(d, a.image or names[len(names) // 2])
    out += pycolmap_section(d)
    runs = None
    if not a.skip_colmap:
        lines, runs = colmap_section(root)
        out += lines
    out += checkpoint_section(root, runs)
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
