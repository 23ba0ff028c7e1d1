"""A dataset in the formats other pipelines read (``uavbench export DIR --format F --out OUT``).

- ``colmap``: ``images/`` (a link to the dataset's images), ``sparse_prior/`` (a COLMAP text
  model of the GPS/IMU poses, no points: ``colmap point_triangulator`` input),
  ``pose_priors.txt`` (``NAME X Y Z`` and the 3 x 3 position covariance row-major, m and
  m^2, map frame w: the pycolmap pose-prior example's format, for ``Database.write_pose_prior``),
  ``ref_images.txt`` (``NAME X Y Z``: ``colmap model_aligner --ref_images_path``), and when the
  dataset is matched our verified matches for ``colmap feature_importer`` and
  ``colmap matches_importer --match_type inliers`` (``features/NAME.txt``, ``matches.txt``).
- ``opk``: ``eo_gps_imu.opk`` (the GPS/IMU EO with its accuracies) and ``eo_true.opk``
  (:mod:`.opk`).
- ``euroc``: the EuRoC/ASL layout ``mav0/cam0/{data/,data.csv,sensor.yaml}``,
  ``mav0/imu0/{data.csv,sensor.yaml}``, ``mav0/state_groundtruth_estimate0/data.csv``;
  R = map frame w (ENU), S = body b (FRD), timestamps in ns.
- ``tum``: ``groundtruth_body.txt``, ``groundtruth_cameras.txt``, ``gps_imu_cameras.txt`` and
  any navigation estimates (``nav_MODE.txt``).
- ``odm``, ``opensfm``, ``metashape``, ``pix4d``: the survey programs' projects
  (:mod:`.survey_export`).

Images are linked (symbolic links to the dataset's files), not copied, unless ``copy``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.geometry.camera import camera_from_dict
from scenegen.io import dataset as ds
from scenegen.io import ownership
from scenegen.io.interchange import colmap_cameras_text, colmap_images_text, colmap_points_text, tum_text
from scenegen.io.records import read_json
from scenegen.scenario import of_dataset as scenario_of_dataset

from .opk import write_opk
from .survey_export import EXPORTERS as SURVEY_EXPORTERS
from .survey_export import FORMATS as SURVEY_FORMATS

FORMATS = ("colmap", "opk", "euroc", "tum", *SURVEY_FORMATS)


RECORD = ownership.EXPORT_RECORD  # what made the folder and every file it wrote, with their hashes


def _link(src: Path, dst: Path, copy: bool) -> None:
    """``dst`` as a link to (or, with ``copy``, a copy of) ``src``. Replaces only what an
    earlier export made there: a link, or a file or folder inside an export folder that
    :func:`claim_export_folder` has already checked is ours."""
    if dst.is_symlink():
        dst.unlink()
    elif dst.is_dir():
        shutil.rmtree(dst)
    elif dst.exists():
        dst.unlink()
    if copy:
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, dst)
    else:
        os.symlink(src.resolve(), dst)


def export_colmap(d: ds.Dataset, out: Path, copy: bool = False) -> list[str]:
    cam = d.camera()
    names, _, eo, sig = d.eo("eo/measured.csv")
    C_wc = C_wc_from_opk(eo[:, 3:])
    _link(d.images_dir, out / "images", copy)
    sp = out / "sparse_prior"
    ds.atomic_write_text(sp / "cameras.txt", colmap_cameras_text(cam))
    ds.atomic_write_text(sp / "images.txt", colmap_images_text(names, C_wc, eo[:, :3]))
    ds.atomic_write_text(sp / "points3D.txt", colmap_points_text())
    cov = np.zeros((len(names), 3, 3))
    cov[:, [0, 1, 2], [0, 1, 2]] = sig[:, :3] ** 2
    lines = ["# image X_m Y_m Z_m then the position covariance row-major (m^2), map frame w (local ENU)"]
    lines += [" ".join([n] + [repr(float(x)) for x in (*eo[k, :3], *cov[k].ravel())]) for k, n in enumerate(names)]
    ds.atomic_write_text(out / "pose_priors.txt", "\n".join(lines) + "\n")
    ref = [" ".join([n] + [repr(float(x)) for x in eo[k, :3]]) for k, n in enumerate(names)]
    ds.atomic_write_text(out / "ref_images.txt", "\n".join(ref) + "\n")
    made = ["images", "sparse_prior", "pose_priors.txt", "ref_images.txt"]
    mc = d.root / "matching" / "colmap"
    if (mc / "matches.txt").is_file():
        _link(mc / "features", out / "features", True)
        shutil.copy2(mc / "matches.txt", out / "matches.txt")
        made += ["features", "matches.txt"]
    return made


def export_opk(d: ds.Dataset, out: Path) -> list[str]:
    names, _, eo, sig = d.eo("eo/measured.csv")
    write_opk(out / "eo_gps_imu.opk", names, eo, sig)
    names, _, eo, _ = d.eo("eo/true.csv")
    write_opk(out / "eo_true.opk", names, eo)
    return ["eo_gps_imu.opk", "eo_true.opk"]


def _yaml(obj: dict) -> str:
    def val(v):
        if isinstance(v, dict):
            return "\n" + "\n".join(f"  {k}: {val(x)}" for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(str(x) if isinstance(x, int) else repr(float(x)) for x in v) + "]"
        return str(v)

    return "%YAML:1.0\n" + "\n".join(f"{k}: {val(v)}" for k, v in obj.items()) + "\n"


def export_euroc(d: ds.Dataset, out: Path, copy: bool = False) -> list[str]:
    mav = out / "mav0"
    cj = d.json("camera.json")
    cam = camera_from_dict(cj["model"])
    names, t_s, _, _ = d.eo("eo/true.csv")
    (mav / "cam0" / "data").mkdir(parents=True, exist_ok=True)
    rows = ["#timestamp [ns],filename"]
    for n, t in zip(names, t_s):
        ns = int(round(t * 1e9))
        ext = Path(n).suffix
        _link(d.image_path(n), mav / "cam0" / "data" / f"{ns}{ext}", copy)
        rows.append(f"{ns},{ns}{ext}")
    ds.atomic_write_text(mav / "cam0" / "data.csv", "\n".join(rows) + "\n")
    T_bs = np.eye(4)
    T_bs[:3, :3] = np.array(cj["C_bc"])
    T_bs[:3, 3] = cj["lever_arm_b_m"]
    sc = scenario_of_dataset(d)
    ds.atomic_write_text(
        mav / "cam0" / "sensor.yaml",
        _yaml({
            "sensor_type": "camera",
            "comment": "uavbench: body b is FRD, camera axes OpenCV; T_BS maps camera into body",
            "T_BS": {"cols": 4, "rows": 4, "data": T_bs.ravel().tolist()},
            "rate_hz": sc.flight.frame_rate_hz,
            "resolution": [int(cam.width_px), int(cam.height_px)],
            "camera_model": "pinhole",
            "intrinsics": [cam.f_px, cam.f_px, cam.cx_px, cam.cy_px],
            "distortion_model": "radial-tangential",
            "distortion_coefficients": [cam.k1, cam.k2, cam.p1, cam.p2],
        }),
    )  # fmt: skip
    (mav / "imu0").mkdir(parents=True, exist_ok=True)
    shutil.copy2(d.path("imu/data.csv"), mav / "imu0" / "data.csv")
    err = d.json("imu/errors.json")
    ds.atomic_write_text(
        mav / "imu0" / "sensor.yaml",
        _yaml({
            "sensor_type": "imu",
            "comment": "uavbench: biases are random constants (no random walk); IMU frame = body b (FRD)",
            "T_BS": {"cols": 4, "rows": 4, "data": np.eye(4).ravel().tolist()},
            "rate_hz": err["rate_hz"],
            "gyroscope_noise_density": err["gyro_noise_density_rad_rts"],
            "gyroscope_random_walk": 0.0,
            "accelerometer_noise_density": err["accel_noise_density_mps_rts"],
            "accelerometer_random_walk": 0.0,
        }),
    )  # fmt: skip
    head, tn, v = d.csv("truth/trajectory.csv")
    c = {h: i - 1 for i, h in enumerate(head)}
    bw, ba = err["gyro_bias_b_radps"], err["accel_bias_b_mps2"]
    gt = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
          "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], "
          "b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"]  # fmt: skip
    cols = [c[k] for k in ("X_m", "Y_m", "Z_m", "qw_wb", "qx_wb", "qy_wb", "qz_wb", "vX_mps", "vY_mps", "vZ_mps")]
    for k, t in enumerate(tn):
        ns = int(round(float(t) * 1e9))
        gt.append(",".join([str(ns)] + [repr(float(x)) for x in (*v[k, cols], *bw, *ba)]))
    p = mav / "state_groundtruth_estimate0" / "data.csv"
    ds.atomic_write_text(p, "\n".join(gt) + "\n")
    return ["mav0"]


def export_tum(d: ds.Dataset, out: Path) -> list[str]:
    shutil.copy2(d.path("truth/trajectory_tum.txt"), out / "groundtruth_body.txt")
    shutil.copy2(d.path("truth/cameras_tum.txt"), out / "groundtruth_cameras.txt")
    names, t_s, eo, _ = d.eo("eo/measured.csv")
    ds.atomic_write_text(out / "gps_imu_cameras.txt", tum_text(t_s, eo[:, :3], C_wc_from_opk(eo[:, 3:])))
    made = ["groundtruth_body.txt", "groundtruth_cameras.txt", "gps_imu_cameras.txt"]
    for p in sorted((d.root / "nav").glob("*_tum.txt")):
        dst = f"nav_{p.name[: -len('_tum.txt')]}.txt"
        shutil.copy2(p, out / dst)
        made.append(dst)
    return made


def _digest(p: Path) -> str:
    """What an export wrote at ``p``: ``link:TARGET`` for a link, else the file's sha256 (a folder
    where the export wrote a file or a link is ``folder``: never what it wrote)."""
    if p.is_symlink():
        return f"link:{os.readlink(p)}"
    return "folder" if p.is_dir() else ds.sha256_file(p)


def _entries(top: Path, base: Path) -> list[str]:
    """The files and links at and under ``top`` (links are not followed), relative to ``base``."""
    if top.is_symlink() or not top.is_dir():
        return [top.relative_to(base).as_posix()] if top.is_symlink() or top.exists() else []
    out = []
    for dirpath, dirnames, filenames in os.walk(top):
        here = Path(dirpath)
        out += [(here / n).relative_to(base).as_posix() for n in filenames]
        out += [(here / n).relative_to(base).as_posix() for n in dirnames if (here / n).is_symlink()]
    return sorted(out)


def _previous(out: Path) -> dict[str, str]:
    """What the earlier exports into ``out`` wrote, from its record: relative path ->
    :func:`_digest`. A record without its files' hashes (an earlier uavbench's) is refused: its
    files cannot be told from the user's."""
    try:
        rec = read_json(out / RECORD, dict, missing={})
    except DatasetError as e:
        raise DatasetError(f"{e}; choose another --out") from None
    if not rec:
        return {}
    written = rec.get("written")
    if not isinstance(written, dict) or not all(isinstance(v, str) for v in written.values()):
        raise DatasetError(
            f"{out / RECORD}: written by an earlier uavbench without its files' hashes, so its files cannot be "
            "told from yours; move what you keep out of the folder and delete it, or choose another --out"
        )
    return written


def _ours(out: Path, previous: dict[str, str]) -> set[str]:
    """The entries of ``previous`` still as the export wrote them; one that was changed since is
    refused (it is the user's now)."""
    ours = set()
    for rel, digest in previous.items():
        parts = Path(rel).parts
        if not parts or Path(rel).is_absolute() or any(x in ("..", ".") for x in parts):
            raise DatasetError(f"{out / RECORD}: written: {rel!r} is not a path inside the export folder")
        p = out.joinpath(*parts)  # not resolved: a link the export made is judged as a link
        if not (p.exists() or p.is_symlink()):
            continue
        if _digest(p) != digest:
            raise DatasetError(
                f"--out: {p} was changed since 'uavbench export' wrote it; move it out of {out} or choose another --out"
            )
        ours.add(rel)
    return ours


def _remove(out: Path, rels) -> None:
    """Remove the files and links ``rels`` (relative to ``out``) and the folders they leave empty."""
    folders = set()
    for rel in rels:
        p = out / rel
        p.unlink()
        folders.update(q for q in p.parents if out in q.parents)
    for f in sorted(folders, key=lambda q: len(q.parts), reverse=True):
        if f.is_dir() and not f.is_symlink() and not any(f.iterdir()):
            f.rmdir()


STAGING = "staging"  # the export is made in out/.staging.PID.uavbench.tmp, then moved into place


def export(root, fmt: str, out, copy: bool = False) -> list[str]:
    """Write dataset ``root`` as ``fmt`` (one of :data:`FORMATS`) into ``out``; the paths made.

    ``out`` is new, empty, or an earlier export's folder (:func:`claim_export_folder`). The export
    is made in a staging folder inside ``out``; then what earlier exports wrote under the names it
    makes (as their record lists it, with hashes) is removed, and only that: a file the user added
    or changed is never removed or overwritten (a name the new export needs that is not ours is
    refused before anything changes); an earlier export's other files stay, and stay recorded.
    The record (``export.json``) lists every file and link with its sha256 or target before they
    are moved into place, and ``complete`` once they are."""
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    d = ds.Dataset(root)
    out = Path(out)
    claim_export_folder(d, out)
    previous = _previous(out)
    ours = _ours(out, previous)
    out.mkdir(parents=True, exist_ok=True)
    for p in out.glob(f".{STAGING}.*.{ds.TEMPORARY_TAG}.tmp"):  # a killed export's staging folder
        if p.is_dir() and not p.is_symlink() and not ds.process_alive(ds.temporary_pid(p.name) or -1):
            shutil.rmtree(p)
    stage = ds.temporary_path(out / STAGING)
    stage.mkdir()
    try:
        if fmt in SURVEY_EXPORTERS:
            made = SURVEY_EXPORTERS[fmt](d, stage, lambda src, dst: _link(src, dst, copy))
        else:
            made = {
                "colmap": lambda: export_colmap(d, stage, copy),
                "opk": lambda: export_opk(d, stage),
                "euroc": lambda: export_euroc(d, stage, copy),
                "tum": lambda: export_tum(d, stage),
            }[fmt]()
        written = {rel: _digest(stage / rel) for top in made for rel in _entries(stage / top, stage)}
        for top in made:  # a name the export needs, held by anything that is not ours: refused
            p = out / top
            if p.exists() or p.is_symlink():
                entries = _entries(p, out)
                foreign = [rel for rel in entries if rel not in ours] or ([] if entries else [top])
                if foreign:
                    raise DatasetError(
                        f"--out: {out / foreign[0]} was not written by 'uavbench export'; "
                        f"move it out of {out} or choose another --out"
                    )
        rec = {"format": "uavbench-export", "dataset": os.path.realpath(d.root), "export_format": fmt, "copy": copy}
        replaced = sorted(rel for rel in ours if rel.split("/")[0] in made)
        written = {rel: previous[rel] for rel in sorted(ours) if rel not in replaced} | written  # others' kept
        _remove(out, replaced)
        # the record lists what is about to be in place before it is: a kill from here on leaves
        # only files the next export knows as its own
        ds.atomic_write_text(out / RECORD, ds.json_text(rec | {"files": made, "written": written, "complete": False}))
        for top in made:
            os.replace(stage / top, out / top)
        ds.atomic_write_text(out / RECORD, ds.json_text(rec | {"files": made, "written": written, "complete": True}))
    finally:
        if stage.is_dir():
            shutil.rmtree(stage)
    return made


def claim_export_folder(d: ds.Dataset, out: Path) -> None:
    """Refuse an ``--out`` that is the dataset, inside it, a file, another dataset, or a
    non-empty folder that no export of ours wrote (its ``export.json`` says so; see
    :mod:`scenegen.io.ownership`)."""
    o, r = Path(os.path.realpath(out)), Path(os.path.realpath(d.root))  # a link loop is a path, not an error
    if o == r or r in o.parents:
        raise DatasetError(f"--out: {out} is inside the dataset {d.root}; choose a folder outside it")
    if o in r.parents:
        raise DatasetError(f"--out: {out} contains the dataset {d.root}; choose another folder")
    ownership.claim(out, "export")  # a file, a dataset, someone's folder: refused
