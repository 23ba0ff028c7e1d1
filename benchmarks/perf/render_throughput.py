"""Render throughput, peak memory and SIFT keypoint coverage of a full-size scenario.

    python -m benchmarks.perf.render_throughput [SCENARIO] [--out DIR] [--docs docs/img]

Renders SCENARIO (default ``paper-a-200m-1x800``, full size) from scratch, then counts
OpenCV-default SIFT keypoints on every frame: the median per image, and the minimum
over a 5 x 5 grid of image cells. Writes ``DIR.bench_render.json`` beside DIR and, with
``--docs``, a downscaled frame and the scene's orthophoto as PNGs.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from scenegen.io import storage


def _sift_counts(path: str) -> tuple[int, list[int]]:
    img = storage.decode_luma(Path(path).read_bytes())
    kp = cv2.SIFT_create().detect(img, None)
    h, w = img.shape
    pts = np.array([k.pt for k in kp]).reshape(-1, 2)
    cx = np.minimum((pts[:, 0] / w * 5).astype(int), 4)
    cy = np.minimum((pts[:, 1] / h * 5).astype(int), 4)
    cells = np.bincount(cy * 5 + cx, minlength=25)
    return len(kp), cells.tolist()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="paper-a-200m-1x800")
    ap.add_argument("--out", default=None)
    ap.add_argument("--docs", default=None, help="folder for the downscaled frame and orthophoto PNGs")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--keep", action="store_true", help="reuse an existing dataset (timing then covers the rest only)")
    a = ap.parse_args(argv)
    from scenegen import scenario
    from scenegen.generate import render_dataset
    from scenegen.io.dataset import Dataset
    from scenegen.plan import make_plan

    s = scenario.load(a.scenario)
    out = Path(a.out or f"/tmp/uavbench-bench/{s.name}")
    if out.exists() and not a.keep:
        shutil.rmtree(out)
    t0 = time.perf_counter()
    res = render_dataset(s, out, workers=a.workers)
    wall = time.perf_counter() - t0
    rss_children_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    rss_self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    d = Dataset(out, verify=False)
    images = [str(out / f"images/{k:06d}.png") for k in range(d.frames)]
    t1 = time.perf_counter()
    with ProcessPoolExecutor(a.workers or os.cpu_count()) as ex:
        counts = list(ex.map(_sift_counts, images))
    sift_s = time.perf_counter() - t1
    per_image = np.array([c[0] for c in counts])
    cell_min = np.array([min(c[1]) for c in counts])
    water_cells, dry_min = _attribute_sparse_cells(s, d, counts)
    bytes_total = sum(e["bytes"] for e in d.manifest["files"].values())
    report = {
        "scenario": s.name,
        "frames": d.frames,
        "frames_rendered": res.frames_rendered,
        "image_px": [make_plan(s).camera.width_px, make_plan(s).camera.height_px],
        "workers": a.workers or s.render.workers or os.cpu_count(),
        "render_wall_s": wall,
        "frames_per_s": res.frames_rendered / wall if res.frames_rendered else None,
        "peak_rss_worker_mb": rss_children_mb,
        "peak_rss_parent_mb": rss_self_mb,
        "dataset_mb": bytes_total / 1e6,
        "sift_per_image_median": float(np.median(per_image)),
        "sift_per_image_min": int(per_image.min()),
        "sift_per_image_max": int(per_image.max()),
        "sift_cell5x5_min_over_flight": int(cell_min.min()),
        "sift_cell5x5_min_median": float(np.median(cell_min)),
        "images_with_an_empty_cell": int((cell_min == 0).sum()),
        "sparse_cells_lt20_mostly_water": water_cells[0],
        "sparse_cells_lt20_total": water_cells[1],
        "sift_cell5x5_min_over_flight_cells_under_half_water": dry_min,
        "sift_seconds_per_image": sift_s / d.frames * (a.workers or os.cpu_count()),
    }
    (out.parent / f"{out.name}.bench_render.json").write_text(json.dumps(report, indent=1))
    if a.docs:
        _docs(s, d, Path(a.docs))
    for k, v in report.items():
        print(f"{k:32s} {v}")
    return 0


def _attribute_sparse_cells(s, d, counts, sparse: int = 20):
    """For every 5 x 5 cell with fewer than ``sparse`` keypoints, the fraction of its ground
    (back-projected through the rendered depth and the true pose) that is water; returns
    ((sparse cells mostly water, sparse cells), min keypoints over cells under half water)."""
    from scenegen.plan import make_plan
    from scenegen.world.parcels import landcover_points
    from scenegen.world.terrain import WATER

    plan = make_plan(s)
    cam = plan.camera
    u = (np.arange(10) + 0.5) / 10
    water, total, dry_min = 0, 0, None
    for k, (_, cells) in enumerate(counts):
        depth = None
        for c, n in enumerate(cells):
            cy, cx = divmod(c, 5)
            if n >= sparse:
                frac = 0.0
            else:
                if depth is None:
                    depth = d.depth(k)
                U, V = np.meshgrid((cx + u) / 5 * cam.width_px, (cy + u) / 5 * cam.height_px)
                uv = np.column_stack([U.ravel(), V.ravel()])
                z = depth[uv[:, 1].astype(int), uv[:, 0].astype(int)].astype(float)
                xy1 = np.column_stack([(uv - [cam.cx_px, cam.cy_px]) / cam.f_px, np.ones(len(uv))])
                X = plan.pos_w[k] + (z[:, None] * xy1) @ plan.C_wc[k].T
                frac = float(np.mean(landcover_points(plan.terrain, X[:, 0], X[:, 1]) == WATER))
                total += 1
                water += frac >= 0.5
            if frac < 0.5:
                dry_min = n if dry_min is None else min(dry_min, n)
    return (water, total), dry_min


def _docs(s, d, folder: Path) -> None:
    from scenegen.plan import make_plan
    from scenegen.render import render_orthophoto

    folder.mkdir(parents=True, exist_ok=True)
    img = d.image(d.frames // 2)
    small = cv2.resize(img, (img.shape[1] // 4, img.shape[0] // 4), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(folder / f"{s.name}-frame.png"), small[..., ::-1])
    crop = img[img.shape[0] // 2 - 256 : img.shape[0] // 2 + 256, img.shape[1] // 2 - 256 : img.shape[1] // 2 + 256]
    cv2.imwrite(str(folder / f"{s.name}-frame-crop-full-res.png"), crop[..., ::-1])
    plan = make_plan(s)
    lo, hi = plan.pos_w[:, :2].min(0) - 60, plan.pos_w[:, :2].max(0) + 60
    ortho = render_orthophoto(plan.scene(), lo[0], hi[0], lo[1], hi[1], 0.5)
    cv2.imwrite(str(folder / f"{s.name}-orthophoto.png"), ortho[..., ::-1])


if __name__ == "__main__":
    sys.exit(main())
