"""What the marker shape check keeps, and how good the kept detections are: the figures behind
``nav.marker_shape_px`` and ``nav.sigma_landmark_px``.

    python -m benchmarks.perf.landmark_shape DIR [DIR ...]

``DIR`` is a dataset with landmark detections (``uavbench match DIR --landmarks-only``). Per
shape threshold (px, root sum of squares of the four corner residuals at the best pose of the
marker alone, :func:`estimators.nav.vision.marker_shape_residual`): the detections kept, the
per-axis RMS of their centre errors (the diagonal intersection of the detected corners minus
that of the true corners, from ``matching/landmarks_truth.csv``), its 99th percentile and
maximum (px). Also the correlation of the shape residual with the detection's worst corner
error: the check sees real detection errors, not only noise.
"""

from __future__ import annotations

import argparse

import numpy as np

from estimators.at.inputs import read_table
from estimators.nav.vision import marker_shape_residual
from scenegen.geometry.camera import rays_c
from scenegen.geometry.planar import diagonal_intersection
from scenegen.io import dataset as ds

THRESHOLDS_PX = (np.inf, 2.0, 1.0, 0.5)


def _per_marker(path, cols) -> dict:
    t = read_table(path)
    rows = np.column_stack([t.cols("marker", "corner").astype(int), t.cols(*cols)])
    out: dict = {}
    for name, r in zip(t.names, rows):
        out.setdefault((str(name), int(r[0])), np.full((4, 2), np.nan))[int(r[1])] = r[2:4]
    return out


def measure(root) -> dict:
    d = ds.Dataset(root)
    cam = d.camera()
    survey = ds.read_survey(d)
    det = _per_marker(d.root / "matching" / "landmarks.csv", ("u_px", "v_px"))
    err = _per_marker(d.root / "matching" / "landmarks_truth.csv", ("err_u_px", "err_v_px"))
    keys = [k for k, c in det.items() if k[1] in survey and np.isfinite(c).all() and k in err]
    uv = np.stack([det[k] for k in keys])
    e = np.stack([err[k] for k in keys])
    xy = rays_c(cam, uv.reshape(-1, 2))[:, :2].reshape(-1, 4, 2)
    shape_px = marker_shape_residual(xy, np.stack([survey[k[1]] for k in keys])) * cam.f_px
    centre = diagonal_intersection(uv) - diagonal_intersection(uv - e)
    worst = np.linalg.norm(e, axis=2).max(axis=1)
    rows = []
    for thr in THRESHOLDS_PX:
        keep = shape_px <= thr
        c = centre[keep]
        r = np.linalg.norm(c, axis=1)
        rows.append(
            {
                "shape_px_max": float(thr),
                "kept": int(keep.sum()),
                "of": len(keep),
                "centre_rms_per_axis_px": float(np.sqrt(np.mean(c**2))),
                "centre_p99_px": float(np.percentile(r, 99)),
                "centre_max_px": float(r.max()),
            }
        )
    return {
        "dataset": str(d.root),
        "shape_px_percentiles_50_90_99": np.percentile(shape_px, [50, 90, 99]).tolist(),
        "corr_shape_worst_corner_error": float(np.corrcoef(shape_px, worst)[0, 1]),
        "rows": rows,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+")
    a = ap.parse_args(argv)
    for root in a.dirs:
        m = measure(root)
        p50, p90, p99 = m["shape_px_percentiles_50_90_99"]
        print(f"{m['dataset']}: shape residual median {p50:.3f} px, 90 % {p90:.3f}, 99 % {p99:.3f}; "
              f"correlation with the worst corner error {m['corr_shape_worst_corner_error']:.2f}")  # fmt: skip
        print("| shape residual at most (px) | detections kept | centre RMS per axis (px) | 99 % (px) | max (px) |")
        print("| ---: | --- | ---: | ---: | ---: |")
        for r in m["rows"]:
            print(
                f"| {r['shape_px_max']:g} | {r['kept']} of {r['of']} | {r['centre_rms_per_axis_px']:.4f}"
                f" | {r['centre_p99_px']:.3f} | {r['centre_max_px']:.3f} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
