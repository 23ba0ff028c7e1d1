"""``uavbench match DIR``: features, pairs, matches, tracks, landmarks and their truth.

Reads a dataset made by ``uavbench render`` (images, camera, measured EO; the true EO
and depth only for the truth files) and writes ``DIR/matching/`` (docs/matching.md).
Work per image and per pair runs in a process pool; images are loaded per task. The stage's
rooms: what it reads (:mod:`.block`), its caches (:mod:`.cache`), its image reads
(:mod:`.images`), its tables and summary (:mod:`.summary`); the COLMAP import files are
written by :mod:`scenegen.io.colmap_import`.
"""

from __future__ import annotations

import contextlib
import functools
import time
from pathlib import Path

import numpy as np

from scenegen.io import dataset as ds
from scenegen.run import parallel
from scenegen.run.progress import Progress
from scenegen.scenario import of_dataset as scenario_of_dataset

from . import features as feat
from . import landmarks as lm
from .block import Block, MatchingError, load_block, rates_of
from .cache import (
    OUT,
    STAGE_FOLDERS,
    cached_pair,
    feature_cache_key,
    feature_path,
    marker_cache_key,
    marker_path,
    pair_bytes,
    pair_path,
)
from .config import MatchConfig
from .images import gray
from .landmarks import detect_markers
from .match import depth_consistent, putative, relative_pose, verify
from .summary import LANDMARK_OUTPUTS, OUTPUTS, landmark_error_stats, write_landmarks, write_outputs
from .tracks import build_tracks, cap_per_image
from .truth import backproject, depth_at

# ----------------------------------------------------------------------------- worker tasks


def _markers(root: Path, k: int, gray_of, dictionary: str | None, key: str | None) -> dict:
    """Image k's marker detections, from its cache entry when that was made for ``key``;
    else detected (on ``gray_of()``) and kept."""
    if not dictionary:
        return {}
    path = marker_path(root, k)
    marks = lm.cached(path, key)
    if marks is None:  # missing, damaged, or of other inputs: detect again
        marks = detect_markers(gray_of(), dictionary)
        ds.atomic_write_bytes(path, lm.to_bytes(marks, key))
    return marks


def _extract_task(args):
    """Image k's features and marker detections, each from its cache when it was made from
    the same inputs: an image whose both entries stand is not read at all."""
    root, k, name, cfg, dictionary, key, marker_key = args
    luma = functools.cache(lambda: gray(root, name))
    path = feature_path(root, k)
    if feat.cached(path, key) is None:  # missing, damaged, or of other inputs: recompute
        ds.atomic_write_bytes(path, feat.to_bytes(feat.extract(luma(), cfg), key))
    return k, _markers(root, k, luma, dictionary, marker_key)


def _match_task(args):
    """Match and verify one pair; the result is kept (keyed by both images' feature keys and
    the settings), so a killed stage resumes with the pairs it had not finished."""
    root, i, j, cam, cfg, key = args
    path = pair_path(root, i, j)
    kept = cached_pair(path, key)
    if kept is not None:
        return i, j, kept[0], kept[1]
    i, j, n_put, good = _match_pair(root, i, j, cam, cfg)
    ds.atomic_write_bytes(path, pair_bytes(n_put, good, key))
    return i, j, n_put, good


def _match_pair(root, i, j, cam, cfg):
    fa = feat.read_checked(feature_path(root, i))
    fb = feat.read_checked(feature_path(root, j))
    m = putative(fa, fb, cfg)
    if len(m) == 0:
        return i, j, 0, np.zeros((0, 2), int)
    inl, E = verify(cam, fa.xy[m[:, 0]], fb.xy[m[:, 1]], cfg, rng_seed=i * 100003 + j)
    if inl.sum() < cfg.min_inliers:
        return i, j, len(m), np.zeros((0, 2), int)
    good = m[inl]
    if cfg.depth_band > 0:
        xa, xb = fa.xy[good[:, 0]], fb.xy[good[:, 1]]
        R, t = relative_pose(cam, xa, xb, E)
        good = good[depth_consistent(cam, xa, xb, R, t, cfg.depth_band)]
        if len(good) < cfg.min_inliers:
            good = np.zeros((0, 2), int)
    return i, j, len(m), good


def _truth_task(args):
    root, k, cam, C_wc, pos, uv, rates = args
    depth = ds.read_depth_exr(root / "depth" / f"{k:06d}.exr")
    z = depth_at(depth, uv)
    return k, backproject(cam, C_wc, pos, uv, z, rates)


# ----------------------------------------------------------------------------- pipeline


def match_dataset(
    root,
    cfg: MatchConfig = MatchConfig(),
    workers: int | None = None,
    progress_stream=None,
    executor=None,
    verify: bool = True,
) -> dict:
    """Run the matching stage on a rendered dataset; returns the summary (also written). Images
    and pairs run as tasks on ``executor`` (default: a local pool, see :mod:`scenegen.run.parallel`)."""
    from .pairs import select_pairs

    d = ds.Dataset(root, verify=verify)
    if not scenario_of_dataset(d).render.depth:
        raise MatchingError(
            f"{d.root}: rendered without depth (render.depth = false), which the tie-point truth needs; "
            "use --landmarks-only, or render with depth"
        )
    b = load_block(d)
    root = d.root
    out = root / OUT
    ds.remove_stale_temporaries(*(out / f for f in STAGE_FOLDERS))  # left by a killed run
    (out / "summary.json").unlink(missing_ok=True)  # written last: its presence marks a complete stage
    n = len(b.names)
    workers = workers or parallel.cores()
    cam = b.camera
    marks: dict[int, dict] = {}
    clock = {"t0": time.perf_counter()}
    with contextlib.ExitStack() as stack:
        pool = executor or stack.enter_context(parallel.pool(workers))
        prog = Progress("match: features", n, progress_stream)
        keys = [feature_cache_key(d.sha256(f"images/{b.names[k]}"), cfg) for k in range(n)]
        tasks = [(root, k, b.names[k], cfg, b.dictionary, keys[k], _marker_key(d, b, k)) for k in range(n)]
        for k, mk in pool.map(_extract_task, tasks):
            marks[k] = mk
            prog.update()
        clock["features"] = time.perf_counter()
        pairs = select_pairs(
            cam,
            b.C_wc_meas,
            b.pos_meas,
            b.strip,
            cfg.ground_height_m,
            cfg.min_overlap,
            cfg.neighbours,
            cfg.cross_neighbours,
        )
        if not pairs:
            raise MatchingError(f"{root}: no image pairs overlap by {cfg.min_overlap:.0%} or more")
        prog = Progress("match: pairs", len(pairs), progress_stream)
        matches, pair_rows = {}, []
        overlap = {(i, j): o for i, j, o in pairs}
        pkeys = {
            (i, j): ds.json_text({"a": keys[i], "b": keys[j], "match": cfg.to_dict()}).strip() for i, j, _ in pairs
        }
        tasks = [(root, i, j, cam, cfg, pkeys[(i, j)]) for i, j, _ in pairs]
        for i, j, n_put, good in pool.map(_match_task, tasks, chunksize=4):
            pair_rows.append([i, j, overlap[(i, j)], n_put, len(good)])
            if len(good):
                matches[(i, j)] = good
            prog.update()
        clock["pairs"] = time.perf_counter()
        feats = [feat.read_checked(feature_path(root, k)) for k in range(n)]
        tracks, conflicts = build_tracks([len(f) for f in feats], matches, cfg.min_track)
        tracks = cap_per_image(
            tracks, lambda im: feats[im].xy, cam.width_px, cam.height_px, cfg.cap_per_image, cfg.cap_grid, cfg.min_track
        )
        if not tracks:
            raise MatchingError(f"{root}: no tracks of {cfg.min_track} or more observations")
        # truth: every track's point from the image where it is nearest the principal point
        best = []
        for t in tracks:
            xy = np.array([feats[im].xy[ft] for im, ft in t])
            r = np.hypot(xy[:, 0] - cam.cx_px, xy[:, 1] - cam.cy_px)
            best.append(t[np.argmin(r)])
        best = np.array(best)
        X = np.full((len(tracks), 3), np.nan)
        tasks = []
        for k in np.unique(best[:, 0]):
            sel = np.nonzero(best[:, 0] == k)[0]
            uv = feats[k].xy[best[sel, 1]].astype(float)
            tasks.append((root, int(k), b.truth_camera, b.C_wc_true[k], b.pos_true[k], uv, rates_of(b, k), sel))
        prog = Progress("match: tracks' true points", len(tasks), progress_stream)
        for (_, Xk), task in zip(pool.map(_truth_task, [t[:7] for t in tasks]), tasks):
            X[task[7]] = Xk
            prog.update()
        clock["tracks"] = time.perf_counter()
        summary, colmap_files = write_outputs(
            out, b, cfg, feats, tracks, best, X, pair_rows, marks, conflicts, pool.map
        )
    clock["write"] = time.perf_counter()
    summary["wall_s"] = {
        "features_and_landmarks": clock["features"] - clock["t0"],
        "pairs": clock["pairs"] - clock["features"],
        "tracks_and_truth": clock["tracks"] - clock["pairs"],
        "write": clock["write"] - clock["tracks"],
        "workers": workers if executor is None else "executor",
    }
    summary["inputs"] = {"dataset": d.content_key}
    # the COLMAP import too: a peer or an export that reads it reads what was matched
    summary["files"] = {f: ds.sha256_file(out / f) for f in (*OUTPUTS, *colmap_files)}
    ds.atomic_write_text(out / "summary.json", ds.json_text(summary))
    return summary


def _landmark_task(args):
    root, k, name, dictionary, marker_key = args
    return k, _markers(root, k, lambda: gray(root, name), dictionary, marker_key)


def _marker_key(d: ds.Dataset, b: Block, k: int) -> str | None:
    return marker_cache_key(d.sha256(f"images/{b.names[k]}"), b.dictionary) if b.dictionary else None


def detect_landmarks(
    root, workers: int | None = None, progress_stream=None, executor=None, verify: bool = True
) -> dict:
    """Only the landmark detections (ArUco markers) of a rendered dataset, for navigation:
    writes ``matching/landmarks.csv``, ``landmarks_truth.csv`` and ``landmarks_summary.json`` (last)."""
    d = ds.Dataset(root, verify=verify)
    b = load_block(d)
    if b.dictionary is None:
        raise MatchingError(f"{d.root}: the dataset has no markers (markers/survey.json)")
    out = d.root / OUT
    out.mkdir(exist_ok=True)
    ds.remove_stale_temporaries(*(out / f for f in STAGE_FOLDERS))  # left by a killed run
    (out / "landmarks_summary.json").unlink(missing_ok=True)
    t0 = time.perf_counter()
    n = len(b.names)
    prog = Progress("landmarks", n, progress_stream)
    marks: dict[int, dict] = {}
    tasks = [(d.root, k, b.names[k], b.dictionary, _marker_key(d, b, k)) for k in range(n)]
    with contextlib.ExitStack() as stack:
        ex = executor or stack.enter_context(parallel.pool(workers))
        for k, mk in ex.map(_landmark_task, tasks, chunksize=4):
            marks[k] = mk
            prog.update()
    truth = write_landmarks(out, b, marks)
    per_image = np.array([len(marks.get(k, {})) for k in range(n)])
    summary = {
        "images": n,
        "landmark_detections": int(len(truth) // 4),
        "markers_per_image": {
            "median": float(np.median(per_image)),
            "min": int(per_image.min()),
            "max": int(per_image.max()),
        },
        **landmark_error_stats(truth),
        "wall_s": time.perf_counter() - t0,
        "inputs": {"dataset": d.content_key},
        "files": {f: ds.sha256_file(out / f) for f in LANDMARK_OUTPUTS},
    }
    ds.atomic_write_text(out / "landmarks_summary.json", ds.json_text(summary))
    return summary
