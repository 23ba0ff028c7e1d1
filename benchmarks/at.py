"""``uavbench at DIR``: run the GCP-free AT on a dataset and score it against the truth.

Two inputs for the same flight (issue 4, paper A):

- mode ``a``: the tie points that ``uavbench match`` found in the rendered images;
  ground-point truth is each track's true 3D point (``matching/tracks_truth.csv``);
- mode ``b``: the paper's injected-noise block (a regular ground grid, ~5 x 5 points per
  image, 1 px Gaussian noise) on the same true EO and terrain.

With ``seeds > 1`` the GPS/IMU EO errors are drawn again (Monte Carlo; seed 0 is the
dataset's own ``eo/measured.csv``), and in mode b the image noise too. Results go to
``DIR/at/`` (docs/at.md): ``summary.json`` (every metric with its unit; written last),
``report.md`` (paper-style tables beside paper A's numbers), ``eo_adjusted.csv``,
``points.csv`` and ``residuals.csv`` for mode a, ``eo_adjusted_b.csv`` for mode b.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np

from estimators.at.bundle import adjust
from estimators.at.calibration import adjust_calibrated
from estimators.at.inputs import eo_prior, photo_m_from_px, read_table, tiepoint_block
from estimators.at.motion import LineModel, adjust_motion
from estimators.at.problem import ATConfig, Block, thin
from estimators.at.synthetic import injected_block
from matching.summary import checked_outputs
from scenegen.errors import DatasetError
from scenegen.flight.gnss import geotags
from scenegen.flight.gps_imu import eo_errors as draw_eo_errors
from scenegen.flight.gps_imu import sensor_rng
from scenegen.geometry.rolling import timing_of
from scenegen.geometry.rotations import rotvec_log
from scenegen.io import dataset as ds
from scenegen.run import parallel
from scenegen.scenario import of_dataset as scenario_of_dataset

from . import metrics
from .cache import cached_draw, draw_record
from .papers import PAPER_A, paper_a_key
from .spec import check_seeds

OUT = "at"


def true_eo(d: ds.Dataset) -> np.ndarray:
    """The true EO of every image ``(m, 6)`` (m, rad; ``eo/true.csv``)."""
    return d.eo("eo/true.csv")[2]


def prior_draw(d: ds.Dataset, eo_true: np.ndarray, draw: int) -> tuple[np.ndarray, np.ndarray]:
    """GPS/IMU EO and sigmas: the dataset's own for draw 0, a fresh draw otherwise."""
    _, _, eo, sig = eo_prior(d)
    if draw == 0:
        return eo, sig
    sc = d.json("scenario.json")
    se = sc["sensors"]
    t_s = d.eo("eo/true.csv")[1]

    gnss_se = scenario_of_dataset(d).sensors if se.get("gnss_mode") else None

    def errors(k):
        dpos, dang = draw_eo_errors(
            int(sc["seed"]), t_s, se["eo_position_sigma_m"], np.radians(se["eo_attitude_sigma_deg"]),
            se["eo_correlation_s"], k,
        )  # fmt: skip
        if gnss_se is not None:  # the receiver's geotags (docs/gnss.md): its fix schedule is the flight's
            dpos = geotags(int(sc["seed"]), gnss_se, t_s, k)[0]
        return np.column_stack([dpos, dang])

    if se.get("trigger_latency_ms", 0.0) or se.get("trigger_jitter_ms", 0.0) or "true" in d.json("camera.json"):
        # the rig recorded its poses at the stamps (docs/clocks.md), or with its nominal mount and
        # lever arm (docs/calibration.md): a draw's errors are added to those, the dataset's own
        # (draw 0's) less its errors
        return eo - errors(0) + errors(draw), sig
    return eo_true + errors(draw), sig


def rig_truth(d: ds.Dataset) -> dict[str, float]:
    """The rig's true errors in the calibration's unknowns and report units (um, deg, m; zero
    for a rig without errors), from camera.json's nominal and ``true`` (docs/calibration.md):
    the boresight and lever arm as they are, the interior orientation as the calibration's
    model expresses it (:func:`interior_truth`)."""
    cj = d.json("camera.json")
    C0 = np.asarray(cj["C_bc"], float)
    C1 = np.asarray(cj.get("true", cj)["C_bc"], float)
    b = np.degrees(rotvec_log(C0.T @ C1))
    dl = np.asarray(cj.get("true", cj)["lever_arm_b_m"], float) - np.asarray(cj["lever_arm_b_m"], float)
    io, _ = interior_truth(d.camera(), d.true_camera())
    return io | {"bx": b[0], "by": b[1], "bz": b[2], "dlx": dl[0], "dly": dl[1], "dlz": dl[2]}


def interior_truth(nominal, true, step_px: int = 16) -> tuple[dict[str, float], float]:
    """The true camera's difference from the nominal in the calibration's model
    (:mod:`estimators.at.calibration`: ``dc``, ``dx0``, ``dy0`` in um, ``dk1`` ... ``dp2``): the
    least-squares fit, over every ``step_px``-th pixel, of the model to the photo coordinates the
    nominal camera makes of each pixel against the ray the true camera sees through it; and the
    fit's largest residual (px), what the model cannot express. Zero for equal cameras. The
    Brown coefficients' differences are these to first order only (the model corrects the
    observations where the renderer distorts the rays)."""
    from estimators.at.calibration import PARAMETERS, observation_jacobian
    from scenegen.geometry.camera import rays_c

    v, u = np.mgrid[0 : nominal.height_px : step_px, 0 : nominal.width_px : step_px]
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    xy = photo_m_from_px(nominal, uv)
    ray = rays_c(true, uv)[:, :2] * [1.0, -1.0]  # frame p's normalised coordinates of the true rays
    c = nominal.focal_m
    # the model is linear in the interior orientation's corrections: its Jacobian at zero is the design
    A = observation_jacobian(xy, c * ray, c, np.zeros(len(PARAMETERS)))[:, :, :8]
    rhs = xy - c * ray
    theta, *_ = np.linalg.lstsq(A.reshape(-1, 8), rhs.ravel(), rcond=None)
    resid = (A.reshape(-1, 8) @ theta - rhs.ravel()).reshape(-1, 2)
    names = ("dc", "dx0", "dy0", "dk1", "dk2", "dk3", "dp1", "dp2")
    scale = (1e6, 1e6, 1e6, 1.0, 1.0, 1.0, 1.0, 1.0)
    out = {k: float(t * sc) for k, t, sc in zip(names, theta, scale)}
    return out, float(np.abs(resid).max() / nominal.pixel_pitch_m)


def calibration_record(cal, truth: dict[str, float]) -> dict:
    """A calibrated draw's unknowns: estimate, posterior and prior sigma, truth and error, each
    in its unit; the correlations above the warning's threshold and the warnings."""
    rows = {}
    for i, n in enumerate(cal.names):
        rows[n] = {
            "estimate": float(cal.estimate[i]), "sigma": float(cal.sigma[i]), "prior_sigma": float(cal.prior_sigma[i]),
            "truth": truth[n], "error": float(cal.estimate[i] - truth[n]), "unit": cal.units[i],
        }  # fmt: skip
    return {"unknowns": rows, "warnings": list(cal.warnings), "adjustments": cal.adjustments}


def line_model(d: ds.Dataset) -> LineModel:
    """The dataset camera's line timing for the AT's rolling-shutter model; refused for a global
    shutter (``at.rolling_shutter`` on a camera without a readout)."""
    cam = d.camera()
    if cam.readout_s == 0:
        raise DatasetError(f"{d.root}/camera.json: a global shutter (no readout_s); at.rolling_shutter needs one")
    return LineModel(timing_of(cam), cam.cx_px, cam.cy_px)


def score(res, block: Block, eo_true: np.ndarray, X_true: np.ndarray) -> dict:
    """Before (direct georeferencing) and after (AT) statistics, the ratio, posterior sigmas."""
    e0 = metrics.eo_errors(block.eo_prior, eo_true)
    e1 = metrics.eo_errors(res.eo, eo_true)
    gm = res.point_used & np.isfinite(X_true[:, 0]) & np.isfinite(res.X0_w[:, 0])
    before = metrics.eo_table(e0) | metrics.gp_table((res.X0_w - X_true)[gm])
    after = metrics.eo_table(e1) | metrics.gp_table((res.X_w - X_true)[gm])
    ratio = {k: 100.0 * after[k]["rmse"] / before[k]["rmse"] for k in after if before[k]["rmse"]}
    post = {}
    if res.eo_cov is not None:
        v = np.sqrt(np.diagonal(res.eo_cov, axis1=1, axis2=2))
        v = np.column_stack([v[:, :3], np.degrees(v[:, 3:])])
        post |= {a: float(np.sqrt(np.mean(v[:, i] ** 2))) for i, a in enumerate(metrics.EO_AXES)}
        g = np.sqrt(np.diagonal(res.X_cov[gm], axis1=1, axis2=2))
        post |= {a: float(np.sqrt(np.mean(g[:, i] ** 2))) for i, a in enumerate(metrics.GP_AXES)}
    d_before = metrics.dome(X_true[gm, :2], (res.X0_w - X_true)[gm, 2])
    d_after = metrics.dome(X_true[gm, :2], (res.X_w - X_true)[gm, 2])
    return {
        "before": before,
        "after": after,
        "dome_m": {"before": d_before, "after": d_after},  # the height errors' dome (benchmarks.metrics.dome)
        "after_over_before_pct": ratio,
        "posterior_sigma_rms": post,
        "posterior_not_computed": res.covariance_skipped,
        "counts": {
            "images": block.images,
            "ground_points": int(res.point_used.sum()),
            "ground_points_scored": int(gm.sum()),
            "image_points": int(res.used.sum()),
            "rejected": int(res.rejected.sum()),
            "iterations": res.iterations,
            "iterations_last_round": res.iterations_last,
            "rounds": res.rounds,
        },
        "sigma0": res.sigma0,
        "redundancy": res.redundancy,
        "sigma_image_px": res.sigma_image_px,
        "sigma_image_estimated_px": res.sigma_image_estimated_px,
        "dropped": res.dropped,
        "components": res.components,
        "solver": res.solver,
        "timings_s": res.timings_s,
    }


def mode_a_block(d: ds.Dataset, cfg: ATConfig):
    """Mode a's block: ``(full, thinned, obs, X_true, truth)`` — every tie point of
    ``matching/``, the block our AT adjusts (thinned by ``cfg``), the mask of its observations in
    the full block, the true ground point of each track (NaN on moving things) and the thinned
    observations' true errors ``(err_u_px, err_v_px, outlier)``."""
    full = tiepoint_block(d)
    block, obs = thin(full, cfg.thin_cells, cfg.thin_per_cell)
    root = d.root / "matching"
    tid, X_scored, tt = scored_track_truth(d)
    pos = np.searchsorted(tid, block.point_ids)
    if np.any(pos >= len(tid)) or np.any(tid[np.minimum(pos, len(tid) - 1)] != block.point_ids):
        raise DatasetError(f"{root}/tracks_truth.csv: does not hold every track of tiepoints.csv")
    if len(tt.names) != len(full.image):
        raise DatasetError(f"{root}/tiepoints_truth.csv: {len(tt.names)} rows, tiepoints.csv has {len(full.image)}")
    return full, block, obs, X_scored[pos].copy(), tt.cols("err_u_px", "err_v_px", "outlier")[obs]


def with_control(d: ds.Dataset, block: Block, X_true: np.ndarray, truth: np.ndarray, count: int):
    """``block`` with ``count`` GCPs (-1: every one) as ground control, their truth and their
    observations' truth rows: each GCP marker of ``markers/control.csv`` detected in two or more
    images is a point (id ``-1 - marker``) observed at its detected centres
    (:func:`benchmarks.survey.detected_centres`) with its surveyed centre as a prior at the
    sigmas the survey exports state (``benchmarks.survey.STATED_SIGMA_*``). The GCPs are chosen
    spread: the one farthest from the block's middle first, then each farthest from those chosen.
    Their ground points are not scored (NaN truth): they are control, not checkpoints."""
    from .survey import STATED_SIGMA_H_M, STATED_SIGMA_V_M, detected_centres, read_control

    ctl = read_control(d)
    cen = detected_centres(d)
    index = {n: i for i, n in enumerate(block.names)}
    cand = [
        i for i in np.flatnonzero(~ctl.checkpoint)
        if sum(n in index for n in cen.get(int(ctl.ids[i]), {})) >= 2
    ]  # fmt: skip
    if count != 0 and not cand:
        raise DatasetError(f"{d.root}: at.gcps = {count}, but no GCP marker is detected in two images")
    chosen: list[int] = []
    if cand and count != 0:
        xy = ctl.X_w[cand, :2]
        dist = np.linalg.norm(xy - xy.mean(axis=0), axis=1)
        n = len(cand) if count < 0 else min(count, len(cand))
        for _ in range(n):
            k = int(np.argmax(dist))
            chosen.append(cand[k])
            dist = np.minimum(dist, np.linalg.norm(xy - xy[k], axis=1))
            dist[k] = -1.0
    cam = d.camera()
    img, pt, uv = [], [], []
    for j, i in enumerate(chosen):
        for name, c in sorted(cen[int(ctl.ids[i])].items()):
            if name in index:
                img.append(index[name])
                pt.append(block.n_points + j)
                uv.append(c)
    g = len(chosen)
    prior = np.full((block.n_points + g, 3), np.nan)
    sig = np.full((block.n_points + g, 3), np.nan)
    if block.point_prior is not None:
        prior[: block.n_points], sig[: block.n_points] = block.point_prior, block.point_prior_sigma
    prior[block.n_points :] = ctl.X_w[chosen]
    sig[block.n_points :] = [STATED_SIGMA_H_M, STATED_SIGMA_H_M, STATED_SIGMA_V_M]
    out = replace(
        block,
        image=np.concatenate([block.image, np.asarray(img, int)]),
        point=np.concatenate([block.point, np.asarray(pt, int)]),
        xy_m=np.concatenate([block.xy_m, photo_m_from_px(cam, np.asarray(uv, float).reshape(-1, 2))]),
        n_points=block.n_points + g,
        point_ids=np.concatenate([block.point_ids, -1 - ctl.ids[chosen].astype(np.int64)]),
        point_prior=prior,
        point_prior_sigma=sig,
    )
    t_rows = np.column_stack([np.full((len(img), 2), np.nan), np.zeros(len(img))])
    return out, np.concatenate([X_true, np.full((g, 3), np.nan)]), np.concatenate([truth, t_rows])


def scored_track_truth(d: ds.Dataset):
    """``(track ids, X_true (n, 3), tiepoints_truth table)`` of ``matching/``: every track's
    true point, NaN where it is not scored — on a moving thing (a swaying crown, a car: no true
    position) or not seen (:func:`true_point_seen`)."""
    root = d.root / "matching"
    tr = read_table(root / "tracks_truth.csv", finite=False)
    try:
        tid = np.array(tr.names, dtype=np.int64)
    except ValueError:
        raise DatasetError(f"{root}/tracks_truth.csv: the track column must hold integers") from None
    if np.any(np.diff(tid) <= 0):
        raise DatasetError(f"{root}/tracks_truth.csv: the tracks must be in increasing order")
    X_true = tr.cols("X_m", "Y_m", "Z_m")[:, :3].copy()
    if tr.has("moving"):
        X_true[tr.col("moving") == 1] = np.nan
    tt = read_table(root / "tiepoints_truth.csv", finite=False)
    X_true[~true_point_seen(tt.col("track"), tt.col("outlier"), tid)] = np.nan
    return tid, X_true, tt


def true_point_seen(obs_track, obs_outlier, track_ids) -> np.ndarray:
    """Per track of ``track_ids``: does its true point (``tracks_truth.csv``: the depth under the
    observation nearest a principal point) reproject within the outlier threshold into at least
    two and at least half of its observations? A track most of whose observations miss its
    truth is a feature of no 3D point: a notch between two crowns' silhouettes over the ground,
    tracked as a point at the crowns' rim while the depth under its keypoint is the ground
    10-15 m lower (its neighbouring images may still fall within the threshold at 400 m). Its
    ground-point error measures the truth's pixel, not the estimator: not scored, like a point
    on a moving thing (docs/at.md, "Which ground points are scored")."""
    k = np.searchsorted(track_ids, np.asarray(obs_track, dtype=np.int64))
    k = np.minimum(k, len(track_ids) - 1)
    inl = np.bincount(k, weights=(np.asarray(obs_outlier) == 0), minlength=len(track_ids))
    n = np.bincount(k, minlength=len(track_ids))
    return (inl >= 2) & (2 * inl >= n)


def _mode_b_block(d: ds.Dataset, eo_true, prior, sig, seed: int, draw: int, cfg: ATConfig):
    from scenegen.plan import make_plan
    from scenegen.world.relief import height_points

    plan = make_plan(scenario_of_dataset(d))
    cam = d.camera()
    names, strip, _, _ = eo_prior(d)
    rng = sensor_rng(seed, "image-noise", draw)
    return injected_block(
        names, strip, eo_true, prior, sig, cam.focal_m, cam.pixel_pitch_m, (cam.width_px, cam.height_px),
        lambda x, y: height_points(plan.terrain, x, y), rng, cfg.sigma_image_px,
    )  # fmt: skip


def _aggregate(runs: list[dict]) -> dict:
    """Monte-Carlo statistics of every after/before RMSE, and empirical / posterior sigma."""
    out = {"seeds": len(runs), "after_rmse": {}, "before_rmse": {}, "empirical_over_posterior": {}}
    for k in runs[0]["after"]:
        out["after_rmse"][k] = metrics.across(r["after"][k]["rmse"] for r in runs) | {
            "unit": runs[0]["after"][k]["unit"]
        }
        out["before_rmse"][k] = metrics.across(r["before"][k]["rmse"] for r in runs)
        if all(k in r["posterior_sigma_rms"] for r in runs):
            emp = np.sqrt(np.mean([r["after"][k]["rmse"] ** 2 for r in runs]))
            post = np.sqrt(np.mean([r["posterior_sigma_rms"][k] ** 2 for r in runs]))
            out["empirical_over_posterior"][k] = float(emp / post)
    groups = {
        "EO position": ("X", "Y", "Z"),
        "EO attitude": ("omega", "phi", "kappa"),
        "ground points": metrics.GP_AXES,
    }
    eop = out["empirical_over_posterior"]
    out["empirical_over_posterior_groups"] = {
        g: float(np.sqrt(np.mean([eop[a] ** 2 for a in axes])))
        for g, axes in groups.items()
        if all(a in eop for a in axes)
    }
    return out


def _csv_eo(names, eo, cov) -> str:
    sig = np.sqrt(np.diagonal(cov, axis1=1, axis2=2)) if cov is not None else np.full((len(eo), 6), np.nan)
    rows = np.column_stack([eo[:, :3], np.degrees(eo[:, 3:]), sig[:, :3], np.degrees(sig[:, 3:])])
    head = ["image", "X_m", "Y_m", "Z_m", "omega_deg", "phi_deg", "kappa_deg",
            "sigma_X_m", "sigma_Y_m", "sigma_Z_m", "sigma_omega_deg", "sigma_phi_deg", "sigma_kappa_deg"]  # fmt: skip
    return ds.csv_text(head, rows, list(names))


def read_eo_adjusted(path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``eo_adjusted.csv`` as written by :func:`_csv_eo`: names, EO ``(n, 6)`` and posterior
    sigmas ``(n, 6)`` (NaN without covariance), X Y Z in m, omega phi kappa in rad."""
    _, names, v = ds.read_csv(path, finite=False)
    return (
        names,
        np.column_stack([v[:, :3], np.radians(v[:, 3:6])]),
        np.column_stack([v[:, 6:9], np.radians(v[:, 9:12])]),
    )


def _table(run: dict, agg: dict | None, paper: dict | None, title: str) -> str:
    lines = [f"### {title}", ""]
    hdr = "| parameter | unit | ours before | ours after | % |"
    sep = "| --- | --- | --- | --- | --- |"
    if agg and agg["seeds"] > 1:
        hdr += f" after over {agg['seeds']} seeds: mean ± σ |"
        sep += " --- |"
    if paper:
        hdr += f" paper (Table {paper['table']}) before | paper after | paper % |"
        sep += " --- | --- | --- |"
    lines += [hdr, sep]
    for k in [*metrics.EO_AXES, *metrics.GP_AXES]:
        b, a = run["before"][k], run["after"][k]
        label = "EO " + k if k in metrics.EO_AXES else k.replace("_", " ")
        pct = run["after_over_before_pct"][k]
        row = f"| {label} | {a['unit']} | {b['rmse']:.3f} | {a['rmse']:.3f} | {pct:.1f} |"
        if agg and agg["seeds"] > 1:
            s = agg["after_rmse"][k]
            row += f" {s['mean']:.3f} ± {s['std']:.3f} |"
        if paper:
            pb, pa = paper["before"][k], paper["after"][k]
            row += f" {pb:.3f} | {pa:.3f} | {100 * pa / pb:.1f} |"
        lines.append(row)
    c = run["counts"]
    for name, key in (
        ("images", "images"),
        ("ground points", "ground_points"),
        ("ground points scored (docs/at.md)", "ground_points_scored"),
        ("image points", "image_points"),
        ("iterations", "iterations"),
    ):
        row = f"| {name} | - | | {c[key]} | |"
        if agg and agg["seeds"] > 1:
            row += " |"
        if paper:
            row += f" | {paper.get(key, '-')} | |"
        lines.append(row)
    lines.append("")
    lines.append(
        f"sigma0 {run['sigma0']:.3f}, redundancy {run['redundancy']:.0f}, "
        f"image sigma used {run['sigma_image_px']:.3f} px "
        f"(estimated {run['sigma_image_estimated_px']:.3f} px), rejected {c['rejected']} observations, "
        f"{run['components']} connected part(s), solver {run['solver']}, adjustment {run['timings_s']['total']:.2f} s."
    )
    if "calibration" in run:  # estimators.at.calibration
        lines += [
            "", "The rig calibrated (docs/calibration.md):", "",
            "| unknown | unit | estimate | posterior σ | prior σ | truth | error / σ |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]  # fmt: skip
        for n, u in run["calibration"]["unknowns"].items():
            lines.append(
                f"| {n} | {u['unit'] or '-'} | {u['estimate']:.4g} | {u['sigma']:.3g} | {u['prior_sigma']:.3g} | "
                f"{u['truth']:.4g} | {u['error'] / u['sigma']:+.2f} |"
            )
        lines += [""] + [f"- warning: {w}" for w in run["calibration"]["warnings"]]
    if agg and agg["empirical_over_posterior"]:
        e = agg["empirical_over_posterior"]
        lines.append("")
        lines.append(
            f"Empirical RMSE / posterior sigma over {agg['seeds']} seed(s): "
            + ", ".join(f"{k} {v:.2f}" for k, v in e.items())
        )
    lines.append("")
    return "\n".join(lines)


_MODE_A: dict = {}  # this process's mode-a inputs, by the inputs key of the draws that read them


def _mode_a_inputs(d: ds.Dataset, cfg: ATConfig, ikey: str):
    """:func:`mode_a_block`, read once per process for the draws of one inputs key (the
    content of the dataset and of the matching outputs): parsing the tie points took 5.5 s
    of a 7 s draw on `paper-a-200m-1x800`. The arrays are made read-only, since every draw
    of the process shares them."""
    if ikey not in _MODE_A:
        _MODE_A.clear()
        full, block, obs, X_true, tp_truth = mode_a_block(d, cfg)
        if cfg.gcps:  # ground control (benchmarks.at.with_control)
            block, X_true, tp_truth = with_control(d, block, X_true, tp_truth, cfg.gcps)
        for a in (full.image, full.point, full.xy_m, block.image, block.point, block.xy_m, obs, X_true, tp_truth):
            a.setflags(write=False)
        _MODE_A[ikey] = (full, block, obs, X_true, tp_truth)
    return _MODE_A[ikey]


def _seed_task(root: str, mode: str, k: int, cfg: ATConfig, ikey: str) -> dict:
    """One Monte-Carlo draw ``k`` of ``mode`` (one task): adjust and score; draw 0 also writes
    the per-image and per-point files. Returns the scored run (JSON-ready). ``ikey``: the
    draw's inputs key (:func:`_inputs_key`)."""
    d = ds.Dataset(root)
    eo_true = true_eo(d)
    prior, sig = prior_draw(d, eo_true, k)
    if mode == "a":
        full, block, obs, X_true, tp_truth = _mode_a_inputs(d, cfg, ikey)
        block = replace(block, eo_prior=prior)
    else:
        block, X_true = _mode_b_block(d, eo_true, prior, sig, scenario_of_dataset(d).seed, k, cfg)
    motion = cal = None
    if mode == "a" and cfg.calibrate:  # the rig's unknowns (estimators.at.calibration)
        cal = adjust_calibrated(
            block, replace(cfg, thin_per_cell=0), cfg.calibration, np.asarray(d.json("camera.json")["C_bc"], float)
        )
        res = cal.at
    elif mode == "a" and (cfg.rolling_shutter or cfg.time_offset):  # the camera's motion (estimators.at.motion)
        motion = adjust_motion(
            block, replace(cfg, thin_per_cell=0), d.eo("eo/measured.csv")[1],
            line_model(d) if cfg.rolling_shutter else None,
            cfg.time_offset,
        )  # fmt: skip
        res = motion.at
    else:
        res = adjust(block, replace(cfg, thin_per_cell=0))
    r = score(res, block, eo_true, X_true)
    if motion is not None:
        r["motion"] = {
            "time_offset_s": motion.time_offset_s, "time_offset_sigma_s": motion.time_offset_sigma_s,
            "rolling_shutter_correction_rms_px": motion.correction_rms_px, "adjustments": motion.adjustments,
        }  # fmt: skip
    if cal is not None:
        r["calibration"] = calibration_record(cal, rig_truth(d))
    if mode == "a":
        outl = tp_truth[:, 2] > 0
        r["true_outliers"] = {
            "in_block": int(outl.sum()),
            "rejected": int((outl & res.rejected).sum()),
            "rejected_but_not_outliers": int((~outl & res.rejected).sum()),
            "threshold_px": 3.0,
        }
        r["counts"]["tie_points_matched"] = int(len(full.image))
    if k == 0:
        _write_seed0(d.root / OUT, mode, block, res)
    return r


def _write_seed0(out, mode: str, block: Block, res) -> None:
    suffix = "" if mode == "a" else "_b"
    ds.atomic_write_text(out / f"eo_adjusted{suffix}.csv", _csv_eo(block.names, res.eo, res.eo_cov))
    if mode != "a":
        return
    sigp = (
        np.sqrt(np.diagonal(res.X_cov, axis1=1, axis2=2))
        if res.X_cov is not None
        else np.full((block.n_points, 3), np.nan)
    )
    nobs = np.bincount(block.point[res.used], minlength=block.n_points)
    rows = np.column_stack([res.X_w, sigp, nobs, res.point_used.astype(int)])
    ds.atomic_write_text(
        out / "points.csv",
        ds.csv_text(["track", "X_m", "Y_m", "Z_m", "sigma_X_m", "sigma_Y_m", "sigma_Z_m", "observations",
                     "used"], rows, [str(int(i)) for i in block.point_ids], int_cols=(6, 7)),
    )  # fmt: skip
    v = res.residual_m / block.pixel_m
    rows = np.column_stack([block.point_ids[block.point], v, res.used.astype(int), res.rejected.astype(int)])
    ds.atomic_write_text(
        out / "residuals.csv",
        ds.csv_text(["image", "track", "vx_px", "vy_px", "used", "rejected"], rows,
                    [block.names[i] for i in block.image], int_cols=(0, 3, 4)),
    )  # fmt: skip


SEED0_FILES = {"a": ("eo_adjusted.csv", "points.csv", "residuals.csv"), "b": ("eo_adjusted_b.csv",)}


CACHE_FORMAT = 5  # version of the per-draw cache; part of its key (5: ground points scored only where seen)


def _inputs_key(d: ds.Dataset, mode: str, cfg: ATConfig) -> str:
    """What a cached draw depends on: the content of every dataset file (its verified
    manifest), the matching outputs (mode a), the mode, the config and the cache format."""
    parts = {"dataset": d.content_key, "mode": mode, "config": asdict(cfg), "format": CACHE_FORMAT}
    if mode == "a":
        parts["matching"] = checked_outputs(d)
    return ds.json_text(parts)


def run_at(
    root, modes=("a", "b"), seeds: int = 1, cfg: ATConfig = ATConfig(), progress=None, executor=None,
    verify: bool = True,
) -> dict:  # fmt: skip
    """Adjust and score; returns the summary written to ``DIR/at/summary.json``.

    Every (mode, draw) is an independent task run on ``executor`` (default: in this process
    for one draw, a local process pool for more; :mod:`scenegen.run.parallel`). Each finished
    draw is kept in ``DIR/at/seeds/`` with the inputs it depends on, so a killed run resumes
    with the draws it had not finished, and a repeated run only re-scores."""
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    for m in modes:
        if m not in ("a", "b"):
            raise ValueError(f"modes: expected 'a' and/or 'b', got {m!r}")
    check_seeds(seeds)
    d = ds.Dataset(root, verify=verify)
    sc = d.json("scenario.json")
    key = paper_a_key(sc.get("name", ""))
    paper = PAPER_A.get(key) if key else None
    out = d.root / OUT
    ds.remove_stale_temporaries(out, out / "seeds")  # left by a killed run
    (out / "seeds").mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)  # written last: marks a complete stage
    runs: dict[tuple[str, int], dict] = {}
    todo, ikeys = [], {}
    eo_prior(d), true_eo(d), d.camera()  # refused here, not in a worker
    if cfg.rolling_shutter and "a" in modes:
        line_model(d)
    for mode in modes:
        ikey = ikeys[mode] = _inputs_key(d, mode, cfg)
        for k in range(seeds):
            files = SEED0_FILES[mode] if k == 0 else ()
            cached = cached_draw(out / "seeds" / f"{mode}-{k:03d}.json", ikey, f"{mode}-{k:03d}", out, files)
            if cached is not None:
                runs[(mode, k)] = cached
            else:
                todo.append((str(d.root), mode, k, cfg, ikey))
    if todo:
        say(f"at: {len(todo)} adjustment(s) to run, {len(runs)} kept from an earlier run")
    for (_, mode, k, _, _), r in parallel.each(_seed_task, todo, executor):
        files = {f: ds.sha256_file(out / f) for f in (SEED0_FILES[mode] if k == 0 else ())}
        rec = draw_record(ikeys[mode], f"{mode}-{k:03d}", r, files)
        ds.atomic_write_text(out / "seeds" / f"{mode}-{k:03d}.json", ds.json_text(rec))
        runs[(mode, k)] = r
        say(
            f"at {mode} seed {k}: EO after {r['after']['X']['rmse']:.3f} {r['after']['Y']['rmse']:.3f} "
            f"{r['after']['Z']['rmse']:.3f} m, GP after {r['after']['GP_Z']['rmse']:.3f} m (Z), "
            f"{r['timings_s']['total']:.2f} s"
        )
    summary = {
        "dataset": str(d.root), "scenario": sc.get("name"), "paper_a": key, "config": asdict(cfg),
        "draws_run": len(todo), "modes": {},
    }  # fmt: skip
    report = [f"# GCP-free AT: {sc.get('name')}", ""]
    for mode in modes:
        mr = [runs[(mode, k)] for k in range(seeds)]
        agg = _aggregate(mr)
        summary["modes"][mode] = {"seed0": mr[0], "monte_carlo": agg, "runs": mr}
        title = {
            "a": "mode a: tie points matched in the rendered images",
            "b": "mode b: injected noise (paper A's simulation)",
        }[mode]
        report.append(_table(mr[0], agg, paper, title))
    summary["wall_s"] = time.perf_counter() - t_start
    ds.atomic_write_text(out / "report.md", "\n".join(report))
    ds.atomic_write_text(out / "summary.json", ds.json_text(summary))
    return summary
