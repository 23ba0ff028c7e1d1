"""``uavbench peer colmap DIR``: COLMAP (pycolmap) as a peer pipeline on a rendered dataset,
scored like our AT and reported beside it; ``uavbench peer colmap-gravity DIR``: the same with
the IMU's gravity and COLMAP's global mapper.

COLMAP gets what our AT gets: the rendered images, the true camera (``PINHOLE`` or ``OPENCV``,
held fixed) and the GPS/IMU projection centres as position priors with their covariance
(``eo/measured.csv``). It then runs its own SIFT extraction, spatial matching (image pairs
from the priors) and incremental mapping with ``use_prior_position`` (prior-position
bundle adjustment; the model comes out in the map frame w). No ground control.

With gravity (``colmap-gravity``): the same features and matches, each image's pose prior also
carrying the direction of gravity in its camera (``PosePrior.gravity``, "down" in COLMAP's
camera axes, which are ours: from the GPS/IMU attitude of ``eo/measured.csv``), and COLMAP's
global mapper (GLOMAP's rotation averaging with ``use_gravity``, global positioning, bundle
adjustment with the camera held fixed). The incremental mapper has no use for gravity, and the
global mapper none for position priors: its model comes out in a frame of its own and is put
in w by the similarity that takes the model's mean gravity (the priors' directions carried into
the model by its rotations) onto w's down and fits the rest (heading, scale, offset: four
parameters) to the GPS centres (:func:`gravity_similarity`). On one straight strip position
priors alone leave the roll about the flight line free (the incremental mapper's failure);
gravity fixes it.

Stages write into ``DIR/peers/colmap/`` (the incremental mapper; the features and matches both
use) and ``DIR/peers/colmap-gravity/`` (its own copy of the database with gravity, the global
model), and are kept when complete (``database.db`` with its stage marks, ``sparse/`` the model
as COLMAP binary and text, in w), so a killed run resumes with the stage it was in. Results:
``summary.json`` (last) and ``report.md`` in each.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError, UavBenchError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.geometry.rotations import angle_between
from scenegen.io import dataset as ds
from scenegen.io.records import read_json
from scenegen.run import parallel

from .. import metrics
from ..at import read_eo_adjusted, scored_track_truth
from ..summaries import read_summary, write_summary
from .colmap_model import read_model
from .score import Similarity, poses_from_colmap, poses_from_opk, score_points, score_poses

OUT = "peers/colmap"
GRAVITY_OUT = "peers/colmap-gravity"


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
    cam = d.camera()
    f, cx, cy = cam.f_px, cam.cx_px + 0.5, cam.cy_px + 0.5  # COLMAP pixel centres
    if cam.has_distortion:
        return "OPENCV", ",".join(repr(v) for v in (f, f, cx, cy, cam.k1, cam.k2, cam.p1, cam.p2))
    return "PINHOLE", ",".join(repr(v) for v in (f, f, cx, cy))


def _mark(out: Path, stage: str, info: dict) -> None:
    ds.atomic_write_text(out / f"{stage}.done.json", ds.json_text(info))


def matches_stage(pc, db, cfg, threads, out: Path, key: str, announce) -> float:
    """COLMAP's spatial matching into ``db``, run unless a finished one for ``key`` is kept
    (``announce()`` says it starts); its wall time (s), as measured by the run that made it."""
    t1 = time.perf_counter()
    if not _done(out, "matches", key):
        announce()
        match_spatially(pc, db, cfg, threads)
        _mark(out, "matches", {"key": key, "wall_s": time.perf_counter() - t1})
    return _done(out, "matches", key)["wall_s"]


def _done(out: Path, stage: str, key: str) -> dict | None:
    try:
        info = read_json(out / f"{stage}.done.json", {"key": str}, missing=None)
    except DatasetError:
        return None  # damaged: the stage runs again
    return info if info is not None and info["key"] == key else None


def gravity_similarity(C_wc, pos, down_c, pos_w) -> Similarity:
    """The similarity taking a model (cameras ``C_wc`` (n, 3, 3) to its frame, centres ``pos``
    (n, 3)) into w: its rotation takes the model's mean gravity (each camera's measured down
    ``down_c`` (n, 3), unit, carried into the model's frame by its rotation) onto w's down
    (0, 0, -1) and turns about the vertical; heading, scale and offset are the least-squares
    fit of the centres to ``pos_w`` (n, 3), the GPS: in plane a 2-D similarity (Umeyama), in
    height the offset at that scale. Needs two distinct centres, not three off a line."""
    g = np.einsum("nij,nj->ni", np.asarray(C_wc, float), np.asarray(down_c, float)).mean(axis=0)
    g /= np.linalg.norm(g)
    z = np.array([0.0, 0.0, -1.0])
    v, c = np.cross(g, z), float(g @ z)
    if c < -1 + 1e-12:  # upside down: half a turn about x
        R1 = np.diag([1.0, -1.0, -1.0])
    else:
        V = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R1 = np.eye(3) + V + V @ V / (1 + c)  # the shortest rotation taking g onto z
    a = np.asarray(pos, float) @ R1.T
    b = np.asarray(pos_w, float)
    ma, mb = a[:, :2].mean(axis=0), b[:, :2].mean(axis=0)
    A, B = a[:, :2] - ma, b[:, :2] - mb
    var = float(np.mean(np.sum(A * A, axis=1)))
    if var <= 0:
        raise ValueError("pos: the centres coincide; heading and scale are not determined")
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt))])
    R2 = U @ D @ Vt
    scale = float(np.trace(np.diag(S) @ D) / var)
    C = np.eye(3)
    C[:2, :2] = R2
    C = C @ R1
    t = np.empty(3)
    t[:2] = mb - scale * R2 @ ma
    t[2] = float(np.mean(b[:, 2] - scale * a[:, 2]))
    return Similarity(scale, C, t)


def sift_options(pc, cfg: ColmapConfig, threads: int):
    """COLMAP's feature extraction options of ``cfg`` (both COLMAP peers use them)."""
    ext = pc.FeatureExtractionOptions()
    ext.num_threads = threads
    ext.sift.max_num_features = cfg.max_num_features
    ext.sift.first_octave = cfg.first_octave
    return ext


def match_spatially(pc, db_path: Path, cfg: ColmapConfig, threads: int) -> None:
    """COLMAP's spatial matching (pairs from the priors) and geometric verification, by ``cfg``."""
    mo = pc.FeatureMatchingOptions()
    mo.num_threads = threads
    po = pc.SpatialPairingOptions()
    po.max_num_neighbors, po.max_distance, po.num_threads = cfg.neighbours, cfg.max_distance_m, threads
    pc.match_spatial(db_path, matching_options=mo, pairing_options=po, device=pc.Device.cpu)


def _database(pc, d: ds.Dataset, cfg: ColmapConfig, threads: int, say) -> tuple[Path, str, dict]:
    """The features and matches stages (in ``peers/colmap``, shared by both mappers): the
    database's path, the stages' key and their wall times."""
    out = d.root / OUT
    out.mkdir(parents=True, exist_ok=True)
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
        ext = sift_options(pc, cfg, threads)
        pc.extract_features(
            db_path, d.images_dir, image_names=list(names), camera_mode=pc.CameraMode.SINGLE,
            reader_options=reader, extraction_options=ext, device=pc.Device.cpu,
        )  # fmt: skip
        at = {n: k for k, n in enumerate(names)}
        db = pc.Database.open(db_path)
        try:
            # the images' EXIF gave COLMAP WGS-84 priors without a covariance: this run hands it
            # the side channel instead (the map frame w, with eo/measured.csv's sigmas)
            db.clear_pose_priors()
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

    announce = lambda: say("colmap: spatial matching and geometric verification")  # noqa: E731
    wall["matches"] = matches_stage(pc, db_path, cfg, threads, out, key, announce)
    return db_path, key, wall


def _write_model(rec, out: Path) -> None:
    """``rec`` as ``out/sparse/{bin,txt}``, replaced whole (written aside, then renamed)."""
    sparse, tmp = out / "sparse", out / "sparse.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "bin").mkdir(parents=True)
    (tmp / "txt").mkdir()
    rec.write_binary(str(tmp / "bin"))
    rec.write_text(str(tmp / "txt"))
    shutil.rmtree(sparse, ignore_errors=True)
    tmp.rename(sparse)


def _map_incremental(pc, d: ds.Dataset, db_path: Path, key: str, cfg: ColmapConfig, threads: int, say) -> dict:
    out = d.root / OUT
    t2 = time.perf_counter()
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
        recs = pc.incremental_mapping(db_path, d.images_dir, out / "mapper", opts)
        if not recs:
            raise UavBenchError(f"{d.root}: COLMAP registered no model")
        _write_model(max(recs.values(), key=lambda r: r.num_reg_images()), out)
        _mark(out, "mapping", {"key": key, "wall_s": time.perf_counter() - t2, "models": len(recs)})
    return _done(out, "mapping", key)


def _map_global(pc, d: ds.Dataset, db_src: Path, key: str, cfg: ColmapConfig, threads: int, say) -> dict:
    out = d.root / GRAVITY_OUT
    out.mkdir(parents=True, exist_ok=True)
    # the global model depends on the very database it maps (COLMAP's matching is not repeatable)
    key = ds.json_text({"stages": key, "database": ds.sha256_file(db_src), "mapper": "global, gravity"})
    t2 = time.perf_counter()
    if not _done(out, "mapping", key):
        say("colmap: global mapping with the IMU's gravity")
        (out / "mapping.done.json").unlink(missing_ok=True)
        names, _, meas, _ = d.eo("eo/measured.csv")
        down = dict(zip(names, np.einsum("nji,j->ni", C_wc_from_opk(meas[:, 3:]), [0.0, 0.0, -1.0])))
        gps = dict(zip(names, meas[:, :3]))
        tmp = out / "database.db.tmp"
        shutil.copyfile(db_src, tmp)
        db = pc.Database.open(tmp)
        try:
            by_id = {im.image_id: im.name for im in db.read_all_images()}
            for p in db.read_all_pose_priors():
                p.gravity = down[by_id[p.corr_data_id.id]]
                db.update_pose_prior(p)
        finally:
            db.close()
        tmp.replace(out / "database.db")
        shutil.rmtree(out / "mapper", ignore_errors=True)
        (out / "mapper").mkdir()
        o = pc.GlobalPipelineOptions()
        o.num_threads = o.mapper.num_threads = threads
        o.random_seed = o.mapper.random_seed = o.mapper.rotation_averaging.random_seed = cfg.seed
        o.mapper.rotation_averaging.use_gravity = True
        ba = o.mapper.bundle_adjustment
        ba.refine_focal_length = ba.refine_principal_point = ba.refine_extra_params = False
        recs = pc.global_mapping(out / "database.db", d.images_dir, out / "mapper", o)
        if not recs:
            raise UavBenchError(f"{d.root}: COLMAP's global mapper registered no model")
        best = max(recs.values(), key=lambda r: r.num_reg_images())
        ims = [im for im in best.images.values() if im.has_pose]
        C = np.array([im.cam_from_world().rotation.matrix().T for im in ims])
        centres = np.array([im.projection_center() for im in ims])
        sim = gravity_similarity(C, centres, np.array([down[im.name] for im in ims]),
                                 np.array([gps[im.name] for im in ims]))  # fmt: skip
        best.transform(pc.Sim3d(np.column_stack([sim.scale * sim.C, sim.t])))
        _write_model(best, out)
        into_w = {"scale": sim.scale, "rotation_deg": float(np.degrees(angle_between(np.eye(3), sim.C)))}
        _mark(out, "mapping", {"key": key, "wall_s": time.perf_counter() - t2, "models": len(recs), "into_w": into_w})
    return _done(out, "mapping", key)


def run_colmap(root, cfg: ColmapConfig = ColmapConfig(), progress=None, gravity: bool = False) -> dict:
    """Run COLMAP on the dataset at ``root`` and score it (``gravity``: the global mapper with the
    IMU's gravity, module docstring); returns ``summary.json``'s content."""
    pc = _pycolmap()
    say = progress or (lambda m: None)
    d = ds.Dataset(root)
    out = d.root / (GRAVITY_OUT if gravity else OUT)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    threads = cfg.threads or parallel.cores()
    db_path, key, wall = _database(pc, d, cfg, threads, say)
    mapper = _map_global if gravity else _map_incremental
    info = mapper(pc, d, db_path, key, cfg, threads, say)
    wall["mapping"] = info["wall_s"]
    wall["total"] = wall["features"] + wall["matches"] + wall["mapping"]

    m = read_model(out / "sparse" / "bin")
    est = poses_from_colmap(m)
    summary = {"dataset": str(d.root), "scenario": d.json("scenario.json")["name"], "config": asdict(cfg),
               "colmap": pc.__version__, "mapper": "global, IMU gravity" if gravity else "incremental, GPS priors",
               "models": info["models"], "wall_s": wall, "scores": {}}  # fmt: skip
    if gravity:
        summary["into_w"] = info["into_w"]
    for align in ("none", "sim3"):
        try:
            s, sim = score_poses(d, est, align)
        except ValueError as e:  # a single straight strip: the similarity is not determined
            summary["scores"][align] = {"skipped": str(e)}
            continue
        summary["scores"][align] = s | score_points(d, m, sim)
    summary["ours"] = _ours(d)
    ds.remove_stale_temporaries(out)  # left by a killed peer run
    ds.atomic_write_text(out / "report.md", _report(summary))
    write_summary(out / "summary.json", summary, d.content_key)
    return summary


def _ours(d: ds.Dataset) -> dict | None:
    """Our pipeline on the same dataset (mode a, seed 0) and its wall times, if it was run."""
    at = d.root / "at" / "summary.json"
    mt = d.root / "matching" / "summary.json"
    if not (at.is_file() and mt.is_file()):
        return None
    a = read_summary(at, "at")
    if "a" not in a["modes"]:
        return None
    r = a["modes"]["a"]["seed0"]
    w = read_summary(mt, "matching").get("wall_s", {})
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
    tid, X_true, _ = scored_track_truth(d)  # the points our AT's score counts (docs/at.md)
    truth = {str(t): x for t, x in zip(tid, X_true) if np.isfinite(x[0])}
    use = [i for i in range(len(pid)) if p[i, -1] > 0 and pid[i] in truth]
    e = sim.points(p[use, :3]) - np.array([truth[pid[i]] for i in use]).reshape(-1, 3)
    out["sim3"] = {"eo": sc["eo"], "gp": metrics.gp_table(e)}
    return out


def _report(s: dict) -> str:
    ours = s["ours"]
    grav = "into_w" in s
    a, b = s["scores"]["none"], s["scores"]["sim3"]
    if "skipped" in b:  # no similarity (one straight strip): a dash, and why below
        b = None
    lines = [
        f"# Peer: COLMAP {s['colmap']} on {s['scenario']}" + (", global mapper with the IMU's gravity" if grav else ""),
        "",
        (
            "COLMAP's own SIFT and spatial matching, its global mapper (rotation averaging with each image's "
            "gravity from the GPS/IMU attitude, global positioning, bundle adjustment), the true camera held "
            "fixed, no ground control; its model put in w by the similarity that aligns its mean gravity with "
            "w's down and fits heading, scale and offset to the GPS centres (four parameters"
            + (f": scale {s['into_w']['scale']:.6f}, rotation {s['into_w']['rotation_deg']:.3f} deg)" if grav else ")")
            if grav
            else "COLMAP's own SIFT, spatial matching and incremental mapping with GPS position priors, the true "
            "camera held fixed, no ground control"
        )
        + "; our pipeline: our tie points and GCP-free AT (mode a, seed 0).",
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
