"""``uavbench peer colmap DIR --images-only``: COLMAP given nothing but the image files.

Where ``uavbench peer colmap`` hands COLMAP the true camera and the GPS/IMU priors with their
covariance through the side channel (:mod:`.colmap_run`), this run gives it the folder of images
and COLMAP's defaults, as a user pointing COLMAP at a drone's images would: the camera (model
``SIMPLE_RADIAL``, one per make, model, size and focal length) and its focal length from the EXIF,
the WGS-84 position priors from the EXIF's GPS (``pose_priors``, no covariance: COLMAP reads no
GPS accuracy), spatial matching, incremental mapping with ``use_prior_position``, focal length and
distortion refined (COLMAP's default). The model is then georeferenced as COLMAP's
``model_aligner`` does it: the RANSAC similarity (``align_reconstruction_to_locations``) onto the
priors COLMAP read, converted by COLMAP's ``GPSTransform`` into the ENU frame at the dataset's
anchor, which is the map frame w. Then it is scored like every peer, and its checkpoints like
any pipeline's (:mod:`benchmarks.checkpoints`), beside the side-channel run when there is one.

What COLMAP 4.2 does with the EXIF's priors (its source, ``scene/database_cache.cc`` and
``estimators/bundle_adjustment_ceres.cc``): it converts the WGS-84 priors to east-north-up metres
at the first prior, and, the EXIF holding no covariance it reads, gives each the fallback
``prior_position_fallback_stddev`` of 1 m: its prior-position bundle adjustment weights a 2.25 m
GPS as a 1 m one, and its alignment to the priors, a RANSAC with a 2.8 m threshold
(sqrt(chi2_95,3) x 1 m), fails on a few images ("Alignment w.r.t. prior positions failed") and
leaves the model unaligned. Hence the alignment afterwards, with the EXIF's own sigma
(``GPSHPositioningError``, ``Camera:GPSXYAccuracy``).

Stages in ``DIR/peers/colmap-images/`` (``database.db`` with its stage marks, ``sparse/`` the
model in w), kept when complete; ``summary.json`` (last) and ``report.md``.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from scenegen.errors import UavBenchError
from scenegen.io import dataset as ds
from scenegen.run import parallel
from scenegen.survey.read import read_tags

from .. import checkpoints
from ..summaries import read_summary, write_summary
from .colmap_model import read_model
from .colmap_run import OUT as SIDE_CHANNEL_OUT
from .colmap_run import ColmapConfig, _done, _mark, _pycolmap, _write_model, matches_stage, sift_options
from .score import poses_from_colmap, score_points, score_poses

OUT = "peers/colmap-images"
HELD_OUT = "peers/colmap-images-held"  # the same, the EXIF's camera held fixed in the adjustments
ALIGN_SIGMAS = 3.0  # the georeferencing RANSAC's inlier threshold, in the EXIF's GPS sigmas


def _stages(pc, d: ds.Dataset, out: Path, cfg: ColmapConfig, threads: int, say) -> tuple[Path, dict, dict]:
    out.mkdir(parents=True, exist_ok=True)
    names = d.image_names()
    key = ds.json_text({"config": asdict(cfg), "dataset": d.content_key, "mode": "images only"})
    db = out / "database.db"
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    if not _done(out, "features", key):
        for st in ("features", "matches", "mapping"):
            (out / f"{st}.done.json").unlink(missing_ok=True)
        db.unlink(missing_ok=True)
        say(f"colmap (images only): SIFT features of {len(names)} images, camera and priors from their EXIF")
        ext = sift_options(pc, cfg, threads)
        pc.extract_features(db, d.images_dir, image_names=list(names), extraction_options=ext, device=pc.Device.cpu)
        _mark(out, "features", {"key": key, "wall_s": time.perf_counter() - t0})
    wall["features"] = _done(out, "features", key)["wall_s"]
    wall["matches"] = matches_stage(
        pc, db, cfg, threads, out, key,
        lambda: say("colmap (images only): spatial matching (pairs from the EXIF's GPS) and geometric verification"),
    )  # fmt: skip
    # what COLMAP took from the EXIF
    con = pc.Database.open(db)
    try:
        cams = [(str(c.model).split(".")[-1], [float(x) for x in c.params]) for c in con.read_all_cameras()]
        priors = con.read_all_pose_priors()
        by_id = {im.image_id: im.name for im in con.read_all_images()}
        read = {
            "cameras": [{"model": m, "params": p} for m, p in cams],
            "pose_priors": len(priors),
            "coordinate_systems": sorted({str(p.coordinate_system).split(".")[-1] for p in priors}),
            "with_covariance": int(sum(bool(p.has_position_cov()) for p in priors)),
        }
        lla = {by_id[p.corr_data_id.id]: np.asarray(p.position, float) for p in priors}
    finally:
        con.close()
    return db, read | {"key": key, "lla": lla}, wall


def run_colmap_images(root, cfg: ColmapConfig = ColmapConfig(), progress=None, hold_camera: bool = False) -> dict:
    """Run COLMAP on the images alone and score it; returns ``summary.json``'s content.
    ``hold_camera``: COLMAP's camera (from the EXIF) held fixed instead of refined, in
    :data:`HELD_OUT` (a user's ``--Mapper.ba_refine_focal_length 0`` and the like)."""
    pc = _pycolmap()
    say = progress or (lambda m: None)
    d = ds.Dataset(root)
    out = d.root / (HELD_OUT if hold_camera else OUT)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    threads = cfg.threads or parallel.cores()
    db, read, wall = _stages(pc, d, out, cfg, threads, say)
    key = ds.json_text({"stages": read["key"], "hold_camera": hold_camera})
    read.pop("key")
    lla = read.pop("lla")
    if not lla:
        raise UavBenchError(
            f"{d.root}: COLMAP read no GPS from the images' EXIF (rendered with camera.metadata = false?)"
        )
    t2 = time.perf_counter()
    if not _done(out, "mapping", key):
        say("colmap (images only): incremental mapping with the EXIF's position priors, camera refined")
        (out / "mapper").mkdir(exist_ok=True)
        opts = pc.IncrementalPipelineOptions()
        opts.use_prior_position = True
        opts.num_threads = threads
        opts.random_seed = cfg.seed
        if hold_camera:
            opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
        recs = pc.incremental_mapping(db, d.images_dir, out / "mapper", opts)
        if not recs:
            raise UavBenchError(f"{d.root}: COLMAP registered no model from the images alone")
        best = max(recs.values(), key=lambda r: r.num_reg_images())
        a = d.json("anchor.json")
        names = sorted(lla)
        enu = pc.GPSTransform().ellipsoid_to_enu(
            np.array([lla[n] for n in names]), a["lat_deg"], a["lon_deg"], a["h_m"]
        )
        # the largest sigma the images state (a receiver's sigma changes with its fix: docs/gnss.md)
        tags = [read_tags(d.path(f"images/{n}").read_bytes(), n) for n in names]
        sigma = max(max(t.sigma_horizontal_m, t.sigma_vertical_m) for t in tags)
        ro = pc.RANSACOptions()
        ro.max_error = ALIGN_SIGMAS * sigma
        ro.random_seed = cfg.seed
        sim = pc.align_reconstruction_to_locations(best, names, enu, 3, ro)
        if sim is None:
            raise UavBenchError(f"{d.root}: COLMAP's model could not be aligned to the EXIF's GPS")
        best.transform(sim)
        _write_model(best, out)
        _mark(out, "mapping", {"key": key, "wall_s": time.perf_counter() - t2, "models": len(recs),
                               "into_w": {"scale": float(sim.scale)}})  # fmt: skip
    info = _done(out, "mapping", key)
    wall["mapping"] = info["wall_s"]
    wall["total"] = wall["features"] + wall["matches"] + wall["mapping"]
    m = read_model(out / "sparse" / "bin")
    est = poses_from_colmap(m)
    summary = {"dataset": str(d.root), "scenario": d.json("scenario.json")["name"], "config": asdict(cfg),
               "colmap": pc.__version__, "mapper": "incremental, EXIF priors, images only"
               + (", the EXIF's camera held" if hold_camera else ", camera refined"), "read_from_exif": read,
               "models": info["models"], "into_w": info["into_w"], "wall_s": wall, "scores": {}}  # fmt: skip
    summary["cameras_refined"] = [{"model": c.model, "params": list(c.params)} for c in m.cameras.values()]
    for align in ("none", "sim3"):
        try:
            s, sim = score_poses(d, est, align)
        except ValueError as e:
            summary["scores"][align] = {"skipped": str(e)}
            continue
        summary["scores"][align] = s | score_points(d, m, sim)
    try:
        # given no ground control: every marker is an independent check
        summary["checkpoints"] = checkpoints.score_file(d.root, "colmap", out / "sparse" / "bin", True).to_dict()
        summary["checkpoints"]["errors_m"] = None  # per point: in the checkpoint score's own JSON
    except UavBenchError as e:
        summary["checkpoints"] = {"skipped": str(e)}
    side = d.root / SIDE_CHANNEL_OUT / "summary.json"
    side_s = read_summary(side, "peer-colmap", missing=None, dataset_key=d.content_key)
    summary["side_channel"] = side_s["scores"] if side_s is not None else None
    ds.remove_stale_temporaries(out)
    ds.atomic_write_text(out / "report.md", report(summary, d.camera()))
    write_summary(out / "summary.json", summary, d.content_key)
    return summary


def report(s: dict, cam) -> str:
    a, side = s["scores"]["none"], s["side_channel"]
    c = s["read_from_exif"]["cameras"][0]
    lines = [
        f"# Peer: COLMAP {s['colmap']} on {s['scenario']}, from the images alone ({s['mapper'].split(', ')[-1]})",
        "",
        f"Read from the EXIF: camera {c['model']}, focal length {c['params'][0]:.3f} px (true {cam.f_px:.3f} px); "
        f"{s['read_from_exif']['pose_priors']} pose priors ({', '.join(s['read_from_exif']['coordinate_systems'])}, "
        f"{s['read_from_exif']['with_covariance']} with a covariance). Refined by COLMAP: "
        + "; ".join(f"{r['model']} {', '.join(f'{v:.4g}' for v in r['params'])}" for r in s["cameras_refined"])
        + ".",
        "",
        "| metric | unit | images only (absolute) | side channel: true camera, GPS/IMU priors (absolute) |",
        "| --- | --- | --- | --- |",
    ]
    b = (side or {}).get("none")
    for part, keys in (("eo", ("X", "Y", "Z", "omega", "phi", "kappa")), ("gp", ("GP_X", "GP_Y", "GP_Z"))):
        for k in keys:
            v = a[part][k]
            w = f"{b[part][k]['rmse']:.3f}" if b else "-"
            lines.append(f"| {k.replace('_', ' ')} RMSE | {v['unit']} | {v['rmse']:.3f} | {w} |")
    lines.append(f"| images registered | - | {a['images_registered']} of {a['images_total']} | "
                 + (f"{b['images_registered']} of {b['images_total']} |" if b else "- |"))  # fmt: skip
    ck = s["checkpoints"]
    if "skipped" not in ck:
        lines += ["", f"Checkpoints ({ck['checkpoints_scored']} of {ck['checkpoints_total']}): RMSE_H "
                  f"{ck['rmse_h_m']:.3f} m, RMSE_V {ck['rmse_v_m']:.3f} m (ASPRS 2023 classes "
                  f"{ck['horizontal_class_cm']:g} cm and {ck['vertical_class_cm']:g} cm)."]  # fmt: skip
    lines += ["", f"Georeferenced by a similarity of scale {s['into_w']['scale']:.6f} onto the EXIF's GPS.", ""]
    return "\n".join(lines)
