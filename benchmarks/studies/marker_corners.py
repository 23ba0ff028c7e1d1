"""How the ArUco corners of a finished run err: a marker's shift, scale and turn, what of it
stays with the corner from frame to frame, and what the image's tone curve has to do with it.

    python -m benchmarks.studies.marker_corners RUN_DIR [RUN_DIR ...] [--coverage] [--redetect N]

Reads ``matching/landmarks.csv`` (the detected corners) and ``matching/landmarks_truth.csv``
(each corner's true error, detected minus true, px) and prints for each run:

- the detections and the median corner error;
- every detected marker's error split into its four corners' mean (a **shift**), the mean of
  their components along the true centre-to-corner directions (**radial**: negative is a
  marker detected smaller than it is) and across them (**turn**);
- the share that is a **fixed bias** of the corner: the RMS over corners of their mean error
  (corners seen at least 3 times) beside the RMS of every error;
- the correlation of one corner's error with its own ``lag`` frames later (1 and 5): 0 when
  each frame's error is new, near 1 when it is the corner's own.

It also gives the error of each marker's **centre** (where the detected corners' diagonals meet,
:func:`scenegen.geometry.planar.diagonal_intersection`, against where the true ones' meet), which
is what the navigation's fixes use, with its own frame-to-frame correlation.

``--coverage`` counts the views of each surveyed marker wholly inside an image (its four
corners in front of the true camera, within its field of view and 40 px inside the border)
and how many of them found it, and names the markers found in under half their views.
When the run has ``nav/with_dop_epochs.csv``, the stretches of 2 s or more without a vision
update are listed with the largest position error in them, and the position RMSE over the
epochs inside and outside them.

``--redetect N`` detects the markers again on every N-th image of the first run, with the
pipeline's detector (:func:`matching.landmarks.detect_markers`) on the image as stored and on
it decoded to linear light by the sRGB curve (:func:`scenegen.colour.linear_from_srgb`, back
to 8 bits), and prints the radial mean and median error of both: a threshold or gradient on
an encoded edge that the optics blurred in linear light lies off the edge.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError
from scenegen.io import dataset as ds
from scenegen.io import storage
from scenegen.io.records import read_json

MIN_SEEN = 3  # a corner's mean error is a bias estimate from this many detections on


def read_corners(run: Path) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """``{(frame, marker): (true corners (4, 2), errors (4, 2))}`` px of one run's detections
    that have all four corners."""
    m = Path(run) / "matching"
    out: dict[tuple[int, int], list] = defaultdict(lambda: [np.full((4, 2), np.nan), np.full((4, 2), np.nan)])
    det, tru = ds.read_csv(m / "landmarks.csv"), ds.read_csv(m / "landmarks_truth.csv", finite=False)
    key_d, key_t = det.cols("marker", "corner"), tru.cols("marker", "corner")
    same = np.array(det.names) == np.array(tru.names) if len(det.names) == len(tru.names) else None
    if same is None:
        raise ValueError(f"{tru.path}: {len(tru.names)} rows, landmarks.csv has {len(det.names)}")
    same &= np.all(key_d == key_t, axis=1)
    if not same.all():
        n = int(np.flatnonzero(~same)[0]) + 2
        raise ValueError(f"{tru.path}:{n}: not the detection of landmarks.csv's line {n}")
    uv, err = det.cols("u_px", "v_px"), tru.cols("err_u_px", "err_v_px")
    for i, name in enumerate(det.names):
        key = (_number(det.path, i + 2, {"image": Path(name).stem}, "image", int), int(key_d[i, 0]))
        c = int(key_d[i, 1])
        out[key][0][c] = uv[i] - err[i]
        out[key][1][c] = err[i]
    return {k: (v[0], v[1]) for k, v in out.items() if np.isfinite(v[1]).all()}


def _number(path, line, row, field, kind, text=None):
    """``kind(text or row[field])``, or a ValueError naming the file, line and field."""
    text = row[field] if text is None else text
    try:
        return kind(text)
    except (TypeError, ValueError):
        raise ValueError(f"{path}:{line}: {field}: expected a number, got {text!r}") from None


def shift_radial_turn(true: np.ndarray, err: np.ndarray) -> tuple[np.ndarray, float, float]:
    """A marker's error ``err`` (4, 2) at its ``true`` corners (4, 2): the mean of the four
    (px, (2,)), and the mean of what is left along (radial) and across (turn) the directions
    from the true centre to each corner."""
    shift = err.mean(axis=0)
    r = true - true.mean(axis=0)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    left = err - shift
    radial = float(np.mean(np.sum(left * r, axis=1)))
    turn = float(np.mean(left[:, 1] * r[:, 0] - left[:, 0] * r[:, 1]))
    return shift, radial, turn


def lag_correlation(errors: dict, lag: int) -> tuple[int, float, float]:
    """``(pairs, r_u, r_v)``: the correlation of an error ``errors[(frame, marker)]`` ((n, 2):
    the corners', or (1, 2) the centre's) in frame k with its own in frame k + lag, over every
    one found in both."""
    a, b = [], []
    for (k, marker), e in errors.items():
        later = errors.get((k + lag, marker))
        if later is not None:
            a.append(e)
            b.append(later)
    if len(a) < 3:
        return len(a), float("nan"), float("nan")
    a, b = np.concatenate(a), np.concatenate(b)
    return len(a), float(np.corrcoef(a[:, 0], b[:, 0])[0, 1]), float(np.corrcoef(a[:, 1], b[:, 1])[0, 1])


def centre_errors(corners: dict) -> dict[tuple[int, int], np.ndarray]:
    """``{(frame, marker): (1, 2)}``: where the detected corners' diagonals meet minus where
    the true corners' do (px)."""
    from scenegen.geometry.planar import diagonal_intersection

    keys = list(corners)
    true = np.stack([corners[k][0] for k in keys])
    found = true + np.stack([corners[k][1] for k in keys])
    e = diagonal_intersection(found) - diagonal_intersection(true)
    return {k: e[i : i + 1] for i, k in enumerate(keys)}


def summary(run: Path) -> dict:
    corners = read_corners(run)
    if not corners:
        raise ValueError(f"{Path(run) / 'matching' / 'landmarks.csv'}: no marker with four corners")
    parts = [shift_radial_turn(t, e) for t, e in corners.values()]
    shift = np.array([p[0] for p in parts])
    radial = np.array([p[1] for p in parts])
    turn = np.array([p[2] for p in parts])
    err = np.concatenate([e for _, e in corners.values()])
    seen: dict[tuple[int, int], list] = defaultdict(list)
    for (_, marker), (_, e) in corners.items():
        for c in range(4):
            seen[(marker, c)].append(e[c])
    bias = np.array([np.mean(v, axis=0) for v in seen.values() if len(v) >= MIN_SEEN]).reshape(-1, 2)
    centres = centre_errors(corners)
    centre = np.concatenate(list(centres.values()))
    return {
        "markers": len(corners),
        "corner_error_median_px": float(np.median(np.hypot(err[:, 0], err[:, 1]))),
        "error_rms_px": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "shift_rms_px": float(np.sqrt(np.mean(np.sum(shift**2, axis=1)))),
        "radial_mean_px": float(radial.mean()),
        "radial_rms_px": float(np.sqrt(np.mean(radial**2))),
        "turn_rms_px": float(np.sqrt(np.mean(turn**2))),
        "corner_bias_rms_px": float(np.sqrt(np.mean(np.sum(bias**2, axis=1)))) if len(bias) else float("nan"),
        "lag": {lag: lag_correlation({k: e for k, (_, e) in corners.items()}, lag) for lag in (1, 5)},
        "centre_error_rms_px": float(np.sqrt(np.mean(np.sum(centre**2, axis=1)))),
        "centre_lag": {lag: lag_correlation(centres, lag) for lag in (1, 5)},
    }


def in_field_of_view(cam, X_c, tangents: tuple[float, float] | None = None) -> np.ndarray:
    """Whether points ``X_c (n, 3)`` in the camera frame lie in front of it and within the
    field of view its image's border spans (n,): a far point that the lens model's polynomial
    folds back into the image (a barrel ``k1`` turns over beyond ``r^2 = -1 / k1``) stays out.
    ``tangents``: :func:`field_tangents` of ``cam``, when called for many points."""
    tan_x, tan_y = field_tangents(cam) if tangents is None else tangents
    X = np.asarray(X_c, dtype=float)
    return (X[:, 2] > 0) & (np.abs(X[:, 0]) <= tan_x * X[:, 2]) & (np.abs(X[:, 1]) <= tan_y * X[:, 2])


def field_tangents(cam) -> tuple[float, float]:
    """The largest ``|x/z|`` and ``|y/z|`` of the rays through the image's border."""
    from scenegen.geometry.camera import rays_c

    w, h = cam.width_px, cam.height_px
    edge = rays_c(cam, np.array([[0, 0], [w / 2, 0], [w, 0], [w, h / 2], [w, h], [w / 2, h], [0, h], [0, h / 2]]))
    return float(np.abs(edge[:, 0]).max()), float(np.abs(edge[:, 1]).max())


def coverage(run: Path, margin_px: float = 40.0) -> tuple[dict[int, int], dict[int, int]]:
    """``(views, found)``: per surveyed marker, the images that hold it wholly (its four
    corners in front of the true camera, inside the field of view the image's border spans and
    ``margin_px`` inside the border) and how many of those detected it."""
    from matching.truth import project_w
    from scenegen.geometry.axes import C_wc_from_opk

    d = ds.Dataset(run)
    cam = d.camera()
    names, _, true, _ = d.eo("eo/true.csv")
    survey = ds.read_survey(d)
    ids = list(survey)
    corners = np.concatenate([np.asarray(survey[m], dtype=float) for m in ids])  # (4 m, 3), marker by marker
    tangents = field_tangents(cam)
    lo, hi = margin_px, np.array([cam.width_px, cam.height_px]) - margin_px
    seen: dict[str, set] = defaultdict(set)
    lm = ds.read_csv(Path(run) / "matching" / "landmarks.csv")
    for name, marker in zip(lm.names, lm.col("marker").astype(int), strict=True):
        seen[name].add(int(marker))
    C = C_wc_from_opk(true[:, 3:])
    rates = d.true_rates() if cam.readout_s > 0 else None  # a rolling shutter's truth is per line
    views, found = defaultdict(int), defaultdict(int)
    for k, name in enumerate(names):
        ok = in_field_of_view(cam, (corners - true[k, :3]) @ C[k], tangents).reshape(-1, 4).all(axis=1)
        if not ok.any():
            continue
        idx = np.flatnonzero(ok)
        pts = corners.reshape(-1, 4, 3)[idx].reshape(-1, 3)
        uv = project_w(cam, C[k], true[k, :3], pts, None if rates is None else rates[k]).reshape(-1, 4, 2)
        for i in idx[np.all((uv >= lo) & (uv <= hi), axis=(1, 2))]:
            views[ids[i]] += 1
            found[ids[i]] += ids[i] in seen[name]
    return dict(views), dict(found)


def no_fix_stretches(run: Path, min_s: float = 2.0) -> tuple[list[tuple[float, float, float]], float, float]:
    """From ``nav/with_dop_epochs.csv``: the stretches of at least ``min_s`` without a vision
    update ``[(t_start, t_end, largest position error m)]``, and the position RMSE (m) over the
    epochs inside them and outside."""
    ep = ds.read_csv(Path(run) / "nav" / "with_dop_epochs.csv", finite=False)
    t = np.array(ep.names, dtype=float)  # the first column: t_s
    up = ep.col("updated").astype(bool)
    e = np.sqrt(sum(ep.col(f"err_{a}_m") ** 2 for a in "NED"))
    out, inside = [], np.zeros(len(t), dtype=bool)
    k = 0
    while k < len(t):
        if up[k]:
            k += 1
            continue
        j = k
        while j + 1 < len(t) and not up[j + 1]:
            j += 1
        if t[j] - t[k] >= min_s:
            out.append((float(t[k]), float(t[j]), float(e[k : j + 1].max())))
            inside[k : j + 1] = True
        k = j + 1
    rms = lambda x: float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")  # noqa: E731
    return out, rms(e[inside]), rms(e[~inside])


STATES = (("N", "err_N_m", "sigma_N_m"), ("E", "err_E_m", "sigma_E_m"), ("D", "err_D_m", "sigma_D_m"),
          ("roll", "err_roll_deg", "sigma_psiN_deg"), ("pitch", "err_pitch_deg", "sigma_psiE_deg"),
          ("yaw", "err_yaw_deg", "sigma_psiD_deg"))  # fmt: skip


def normalised_errors(run: Path) -> dict[str, float]:
    """From ``nav/with_dop_epochs.csv``: per position and attitude state, the mean over the
    epochs of (error / the filter's sigma)^2; 1 for a consistent filter, more where it is
    over-confident. (Roll, pitch and yaw are set against the sigmas of the tilt errors about
    N, E and D, which they equal for a level vehicle.)"""
    ep = ds.read_csv(Path(run) / "nav" / "with_dop_epochs.csv", finite=False)
    return {name: float(np.mean((ep.col(e) / ep.col(sd)) ** 2)) for name, e, sd in STATES}


def redetect(run: Path, every: int) -> dict[str, tuple[int, float, float]]:
    """``{"as stored" | "linearised": (markers, radial mean px, median corner error px)}`` of
    the markers detected again on every ``every``-th image with a detection."""

    from matching.landmarks import detect_markers
    from scenegen.colour import linear_from_srgb

    run = Path(run)
    corners = read_corners(run)
    dictionary = read_json(run / "markers" / "survey.json", {"dictionary": str})["dictionary"]
    frames = sorted({k for k, _ in corners})[::every]
    names = {int(p.stem): p for p in (run / "images").iterdir()}
    found: dict[str, list] = {"as stored": [], "linearised": []}
    for k in frames:
        try:
            gray = storage.decode_luma(names[k].read_bytes())
        except DatasetError:
            raise ValueError(f"{names[k]}: not an image OpenCV reads") from None
        lin = np.rint(255.0 * linear_from_srgb(gray)).astype(np.uint8)
        for look, img in (("as stored", gray), ("linearised", lin)):
            for marker, c in detect_markers(img, dictionary).items():
                if (k, marker) in corners:
                    true = corners[(k, marker)][0]
                    e = c - true
                    found[look].append((shift_radial_turn(true, e)[1], np.hypot(e[:, 0], e[:, 1])))
    return {
        look: (len(v), float(np.mean([r for r, _ in v])), float(np.median(np.concatenate([d for _, d in v]))))
        if v
        else (0, float("nan"), float("nan"))
        for look, v in found.items()
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.studies.marker_corners", description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--coverage", action="store_true", help="the surveyed markers' views and detections")
    ap.add_argument("--redetect", type=int, metavar="N", help="detect again on every N-th image of the first run")
    a = ap.parse_args(argv)
    try:
        for run in a.runs:
            s = summary(run)
            print(f"{run}: {s['markers']} marker detections, corner error median {s['corner_error_median_px']:.3f} px")
            print(
                f"  shift rms {s['shift_rms_px']:.3f} px, radial mean {s['radial_mean_px']:+.3f} px "
                f"(rms {s['radial_rms_px']:.3f}), turn rms {s['turn_rms_px']:.3f} px"
            )
            print(
                f"  corners' fixed bias rms {s['corner_bias_rms_px']:.3f} px of an error rms {s['error_rms_px']:.3f} px"
            )
            for lag, (n, ru, rv) in s["lag"].items():
                print(f"  the same corner {lag} frame(s) later: r {ru:.2f} (u), {rv:.2f} (v) over {n} pairs")
            print(f"  centres (where the diagonals meet): error rms {s['centre_error_rms_px']:.3f} px")
            for lag, (n, ru, rv) in s["centre_lag"].items():
                print(f"  the same centre {lag} frame(s) later: r {ru:.2f} (u), {rv:.2f} (v) over {n} pairs")
            if a.coverage:
                views, found = coverage(run)
                nv, nf = sum(views.values()), sum(found.values())
                share = 100 * nf / max(nv, 1)
                print(f"  views of surveyed markers wholly inside an image: {nv}, detected {nf} ({share:.1f} %)")
                few = {m: f"{found.get(m, 0)} of {v}" for m, v in sorted(views.items()) if found.get(m, 0) < 0.5 * v}
                print(f"  markers found in under half their views: {few or 'none'}")
            if (run / "nav" / "with_dop_epochs.csv").is_file():
                gaps, rms_in, rms_out = no_fix_stretches(run)
                for t0, t1, emax in gaps:
                    print(f"  no vision update {t0:.1f}-{t1:.1f} s: position error up to {emax:.3f} m")
                print(
                    f"  with-DOP position RMSE, draw 0: {rms_in:.3f} m inside those stretches, {rms_out:.3f} m outside"
                )
                z = normalised_errors(run)
                print("  mean (error / sigma)^2, draw 0: " + ", ".join(f"{k} {v:.2f}" for k, v in z.items()))
        if a.redetect:
            for look, (n, radial, med) in redetect(a.runs[0], a.redetect).items():
                print(
                    f"  detected again, {look}: {n} markers, radial mean {radial:+.3f} px, "
                    f"corner error median {med:.3f} px"
                )
    except (OSError, ValueError, KeyError, DatasetError) as e:
        print(f"marker_corners: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
