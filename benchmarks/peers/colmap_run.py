"""``uavbench peer colmap DIR``: COLMAP (pycolmap) as a peer pipeline on a rendered dataset,
scored like our AT and reported beside it.

COLMAP gets what our AT gets: the rendered images, the true camera (``PINHOLE`` or ``OPENCV``,
held fixed) and the GPS/IMU projection centres as position priors with their covariance
(``eo/measured.csv``). It then runs its own SIFT extraction, spatial matching (image pairs
from the priors) and incremental mapping with ``use_prior_position`` (prior-position
bundle adjustment; the model comes out in the map frame w). No ground control.

Stages write into ``DIR/peers/colmap/`` and are kept when complete (``database.db`` with
its stage marks, ``sparse/`` the model as COLMAP binary and text), so a killed run
resumes with the stage it was in. Results: ``summary.json`` (last) and ``report.md``.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from scenegen import dataset as ds
from scenegen import parallel
from scenegen.camera import camera_from_dict
from scenegen.errors import UavBenchError

from .. import metrics
from ..at import read_eo_adjusted
from .colmap_model import read_model
from .score import poses_from_colmap, poses_from_opk, score_points, score_poses

OUT = "peers/colmap"


@dataclass(frozen=True)
class ColmapConfig:
    max_num_features: int = 4096  # SIFT features per image (COLMAP's default 8192; ours 4000)
    first_octave: int = 0  # SIFT's first octave (COLMAP's default -1 doubles the image: 4x the time)
    neighbours: int = 20  # spatial matching: nearest images by prior position
    max_distance_m: float = 150.0  # spatial matching: farthest pair (m)
    threads: int = 0  # 0: one per core
    seed: int = 0  # COLMAP's random seed (RANSAC, initial pair trials)


def _pycolmap():
    try:
        import pycolmap
    except ImportError:
        raise UavBenchError(
            "uavbench peer colmap: needs pycolmap (pip install 'uavbench[colmap]', or pip install pycolmap)"
        ) from None
    return pycolmap


def _camera_args(d: ds.Dataset) -> tuple[str, str]:
    cam = camera_from_dict(d.json("camera.json")["model"])
    f, cx, cy = cam.f_px, cam.cx_px + 0.5, cam.cy_px + 0.5  # COLMAP pixel centres
    if cam.has_distortion:
        return "OPENCV", ",".join(repr(v) for v in (f, f, cx, cy, cam.k1, cam.k2, cam.p1, cam.p2))
    return "PINHOLE", ",".join(repr(v) for v in (f, f, cx, cy))


def _mark(out: Path, stage: str, info: dict) -> None:
    ds.atomic_write_text(out / f"{stage}.done.json", ds.json_text(info))


def _done(out: Path, stage: str, key: str) -> dict | None:
    p = out / f"{stage}.done.json"
    if not p.is_file():
        return None
    info = json.loads(p.read_text())
    return info if info.get("key") == key else None


def run_colmap(root, cfg: ColmapConfig = ColmapConfig(), progress=None) -> dict:
    """Run COLMAP on the dataset at ``root`` and score it; returns ``summary.json``'s content."""
    pc = _pycolmap()
    say = progress or (lambda m: None)
    d = ds.Dataset(root)
    out = d.root / OUT
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    threads = cfg.threads or parallel.cores()
    names, _, meas, meas_sig = d.eo("eo/measured.csv")
    model, params = _camera_args(d)
    key = ds.json_text({"config": asdict(cfg), "scenario": ds.sha256_file(d.root / "scenario.json")})
    db_path = out / "database.db"
    wall = {}

    t0 = time.perf_counter()
    if not _done(out, "features", key):
        for st in ("features", "matches", "mapping"):
            (out / f"{st}.done.json").unlink(missing_ok=True)
        db_path.unlink(missing_ok=True)
        say(f"colmap: SIFT features of {len(names)} images")
        reader = pc.ImageReaderOptions()
        reader.camera_model, reader.camera_params = model, params
        ext = pc.FeatureExtractionOptions()
        ext.num_threads = threads
        ext.sift.max_num_features = cfg.max_num_features
        ext.sift.first_octave = cfg.first_octave
        pc.extract_features(
            db_path, d.root / "images", image_names=list(names), camera_mode=pc.CameraMode.SINGLE,
            reader_options=reader, extraction_options=ext, device=pc.Device.cpu,
        )  # fmt: skip
        at = {n: k for k, n in enumerate(names)}
        db = pc.Database.open(db_path)
        try:
            for im in db.read_all_images():
                k = at[im.name]
                cov = np.diag(meas_sig[k, :3] ** 2)
                db.write_pose_prior(
                    pc.PosePrior(
                        corr_data_id=im.data_id, position=meas[k, :3].astype(float), position_covariance=cov,
                        coordinate_system=pc.PosePriorCoordinateSystem.CARTESIAN,
                    )
                )  # fmt: skip
        finally:
            db.close()
        _mark(out, "features", {"key": key, "wall_s": time.perf_counter() - t0})
    wall["features"] = _done(out, "features", key)["wall_s"]

    t1 = time.perf_counter()
    if not _done(out, "matches", key):
        say("colmap: spatial matching and geometric verification")
        mo = pc.FeatureMatchingOptions()
        mo.num_threads = threads
        po = pc.SpatialPairingOptions()
        po.max_num_neighbors, po.max_distance, po.num_threads = cfg.neighbours, cfg.max_distance_m, threads
        pc.match_spatial(db_path, matching_options=mo, pairing_options=po, device=pc.Device.cpu)
        _mark(out, "matches", {"key": key, "wall_s": time.perf_counter() - t1})
    wall["matches"] = _done(out, "matches", key)["wall_s"]

    t2 = time.perf_counter()
    sparse = out / "sparse"
    if not _done(out, "mapping", key):
        say("colmap: incremental mapping with position priors")
        shutil.rmtree(out / "mapper", ignore_errors=True)
        (out / "mapper").mkdir()
        opts = pc.IncrementalPipelineOptions()
        opts.use_prior_position = True
        opts.ba_refine_focal_length = False
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
        opts.num_threads = threads
        opts.random_seed = cfg.seed
        recs = pc.incremental_mapping(db_path, d.root / "images", out / "mapper", opts)
        if not recs:
            raise UavBenchError(f"{d.root}: COLMAP registered no model")
        best = max(recs.values(), key=lambda r: r.num_reg_images())
        tmp = out / "sparse.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        (tmp / "bin").mkdir(parents=True)
        (tmp / "txt").mkdir()
        best.write_binary(str(tmp / "bin"))
        best.write_text(str(tmp / "txt"))
        shutil.rmtree(sparse, ignore_errors=True)
        tmp.rename(sparse)
        _mark(out, "mapping", {"key": key, "wall_s": time.perf_counter() - t2, "models": len(recs)})
    info = _done(out, "mapping", key)
    wall["mapping"] = info["wall_s"]
    wall["total"] = wall["features"] + wall["matches"] + wall["mapping"]

    m = read_model(sparse / "bin")
    est = poses_from_colmap(m)
    summary = {"dataset": str(d.root), "scenario": d.json("scenario.json")["name"], "config": asdict(cfg),
               "colmap": pc.__version__, "models": info["models"], "wall_s": wall, "scores": {}}  # fmt: skip
    for align in ("none", "sim3"):
        try:
            s, sim = score_poses(d, est, align)
        except ValueError as e:  # a single straight strip: the similarity is not determined
            summary["scores"][align] = {"skipped": str(e)}
            continue
        summary["scores"][align] = s | score_points(d, m, sim)
    summary["ours"] = _ours(d)
    ds.atomic_write_text(out / "report.md", _report(summary))
    ds.atomic_write_text(out / "summary.json", ds.json_text(summary))
    return summary


def _ours(d: ds.Dataset) -> dict | None:
    """Our pipeline on the same dataset (mode a, seed 0) and its wall times, if it was run."""
    at = d.root / "at" / "summary.json"
    mt = d.root / "matching" / "summary.json"
    if not (at.is_file() and mt.is_file()):
        return None
    a = json.loads(at.read_text())
    if "a" not in a["modes"]:
        return None
    r = a["modes"]["a"]["seed0"]
    w = json.loads(mt.read_text())["wall_s"]
    match_s = sum(v for k, v in w.items() if k != "workers")
    out = {
        "eo": {k: r["after"][k] for k in metrics.EO_AXES},
        "gp": {k: r["after"][k] for k in metrics.GP_AXES},
        "images_registered": r["counts"]["images"],
        "wall_s": {"matching": match_s, "at": r["timings_s"]["total"], "total": match_s + r["timings_s"]["total"]},
    }
    # the same after a similarity to the truth, for the like-for-like internal accuracy
    names, eo, _ = read_eo_adjusted(d.root / "at" / "eo_adjusted.csv")
    est = poses_from_opk(names, eo)
    try:
        sc, sim = score_poses(d, est, "sim3")
    except ValueError:  # one straight strip
        return out
    _, pid, p = ds.read_csv(d.root / "at" / "points.csv", finite=False)
    _, tid, tt = ds.read_csv(d.root / "matching" / "tracks_truth.csv", finite=False)
    truth = dict(zip(tid, tt[:, :3]))
    use = [i for i in range(len(pid)) if p[i, -1] > 0 and pid[i] in truth]
    e = sim.points(p[use, :3]) - np.array([truth[pid[i]] for i in use]).reshape(-1, 3)
    out["sim3"] = {"eo": sc["eo"], "gp": metrics.gp_table(e)}
    return out


def _report(s: dict) -> str:
    ours = s["ours"]
    a, b = s["scores"]["none"], s["scores"]["sim3"]
    if "skipped" in b:  # no similarity (one straight strip): a dash, and why below
        b = None
    lines = [
        f"# Peer: COLMAP {s['colmap']} on {s['scenario']}",
        "",
        "COLMAP's own SIFT, spatial matching and incremental mapping with GPS position priors, the true "
        "camera held fixed, no ground control; our pipeline: our tie points and GCP-free AT (mode a, seed 0).",
        "",
        "| metric | unit | ours (absolute) | COLMAP (absolute) | ours (after 7-parameter similarity) "
        "| COLMAP (after 7-parameter similarity) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    o_sim = (ours or {}).get("sim3")

    def cell(block, part, k, key="rmse"):
        if not block or part not in block:
            return "-"
        v = block[part][k] if key is None else block[part][k][key]
        return "-" if v is None else f"{v:.3f}"

    for k in metrics.EO_AXES:
        lines.append(f"| EO {k} RMSE | {a['eo'][k]['unit']} | {cell(ours, 'eo', k)} | {cell(a, 'eo', k)} | "
                     f"{cell(o_sim, 'eo', k)} | {cell(b, 'eo', k)} |")  # fmt: skip
    rows = (  # label, part, statistic key (None: the value itself), with our columns
        ("RMSE", "gp", "rmse", True),
        ("RMSE, COLMAP points in 3+ images", "gp_3plus", "rmse", False),
        ("median absolute error, COLMAP", "gp_median_abs_m", None, False),
    )
    for label, part, key, with_ours in rows:
        for k in metrics.GP_AXES:
            o1, o2 = (cell(ours, part, k, key), cell(o_sim, part, k, key)) if with_ours else ("", "")
            lines.append(f"| {k.replace('_', ' ')} {label} | m | {o1} | {cell(a, part, k, key)} | {o2} | "
                         f"{cell(b, part, k, key)} |")  # fmt: skip
    reg = f"{ours['images_registered']}" if ours else "-"
    lines.append(f"| images registered | - | {reg} of {a['images_total']} | {a['images_registered']} of "
                 f"{a['images_total']} | | |")  # fmt: skip
    lines.append(f"| ground points scored (in 3+ images) | - | | {a['points_with_truth']} ({a['points_3plus']}) | | |")
    w = s["wall_s"]
    ow = f"{ours['wall_s']['total']:.1f}" if ours else "-"
    lines.append(f"| wall time, matching to model | s | {ow} | {w['total']:.1f} | | |")
    lines += [
        "",
        f"COLMAP wall time: features {w['features']:.1f} s, matching {w['matches']:.1f} s, mapping "
        f"{w['mapping']:.1f} s ({s['models']} model(s); the largest scored)."
        + (f" Ours: matching {ours['wall_s']['matching']:.1f} s, AT {ours['wall_s']['at']:.1f} s." if ours else ""),
        (
            f"Similarity to the truth: scale {b['similarity']['scale']:.6f}, rotation "
            f"{b['similarity']['rotation_deg']:.4f} deg, translation "
            + " ".join(f"{v:.3f}" for v in b["similarity"]["translation_m"])
            + " m."
            if b
            else f"No similarity column: {s['scores']['sim3']['skipped']}."
        ),
        "",
    ]
    return "\n".join(lines)
