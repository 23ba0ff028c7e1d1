"""``uavbench nav DIR``: INS only, INS/vision with DOP and INS/vision without DOP, scored
against the truth (paper B, Table 3).

Reads the IMU, the alignment and the landmark detections of ``uavbench match --landmarks-only``.
With ``seeds > 1`` the IMU errors and the alignment error are drawn again (Monte Carlo;
seed 0 is the dataset's own ``imu/data.csv``); the landmark detections are the rendered
ones every time. "Without DOP" uses a constant R equal to the median over the flight of
the with-DOP R of the same seed, so both weight vision the same on average. Writes
``DIR/nav/`` (docs/nav.md): ``summary.json`` (last), ``report.md``, per mode
``MODE_tum.txt`` (estimated body trajectory, TUM) and ``MODE_epochs.csv`` (per image:
landmarks, vision fix, DOP, PDOP, ADOP, innovation, NIS, errors and filter sigmas).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, replace

import numpy as np

from estimators.nav import errormodel as em
from estimators.nav import inputs
from estimators.nav.filter import NavConfig, run
from estimators.nav.strapdown import NavState
from estimators.nav.vision import sigma_from_resections
from matching.summary import checked_outputs
from scenegen.flight.gps_imu import draw_imu_errors, imu_measurements, sensor_rng
from scenegen.geometry.earth import C_en, ecef_from_lla
from scenegen.geometry.rotations import C_nb_from_rpy
from scenegen.io import dataset as ds
from scenegen.io.interchange import tum_text
from scenegen.run import parallel
from scenegen.scenario import of_dataset as scenario_of_dataset

from .cache import cached_draw, draw_record
from .papers import PAPER_B
from .results import time_offsets
from .spec import check_seeds

OUT = "nav"
MODES = {"ins_only": "ins", "with_dop": "dop", "without_dop": "const"}
AXES = ("N", "E", "D", "roll", "pitch", "yaw")


def truth_of(d: ds.Dataset):
    """The dataset's true trajectory: ``t_s (n,)``, ``lla (n, 3)`` rad/m, ``vel_n (n, 3)``, ``rpy (n, 3)`` rad."""
    head, tn, v = d.csv("truth/trajectory.csv")
    col = {h: i - 1 for i, h in enumerate(head)}
    t = np.array([float(x) for x in tn])
    lla = np.column_stack([np.radians(v[:, col["lat_deg"]]), np.radians(v[:, col["lon_deg"]]), v[:, col["h_m"]]])
    vel = v[:, [col["vN_mps"], col["vE_mps"], col["vD_mps"]]]
    rpy = np.radians(v[:, [col["roll_n_deg"], col["pitch_n_deg"], col["yaw_n_deg"]]])
    return t, lla, vel, rpy


def nav_errors(lat, lon, h, rpy, truth, idx) -> np.ndarray:
    """Errors (n, 6) of estimated positions (rad, rad, m) and Z-Y-X attitudes (rad) against the
    truth samples ``idx``: N, E, D (m) and roll, pitch, yaw (deg).

    The position error is the ECEF difference rotated into the truth's local NED frame: exact
    (its norm is the Euclidean distance, the one evo measures between the TUM files in ``w``),
    where differences of latitude and longitude on the local radii of curvature are first order
    (3.9e-6 of a 77 m INS-only error on ci-nav)."""
    _, lla, _, rpy_t = truth
    dr = ecef_from_lla(np.column_stack([lat, lon, h])) - ecef_from_lla(lla[idx])
    ned = np.einsum("nji,nj->ni", C_en(lla[idx, 0], lla[idx, 1]), dr)  # C_ne = C_en^T
    return np.column_stack([ned, np.degrees((rpy - rpy_t[idx] + np.pi) % (2 * np.pi) - np.pi)])


def _errors(log, truth, idx):
    """Errors at the image times: N, E, D (m), roll, pitch, yaw (deg), and the 9-state error."""
    _, lla, vel, rpy = truth
    e = nav_errors(log.lat, log.lon, log.h, log.rpy, truth, idx)
    full = np.array(
        [
            em.state_error(
                NavState(log.lat[j], log.lon[j], log.h[j], log.vel_n[j], C_nb_from_rpy(log.rpy[j])),
                NavState(lla[i, 0], lla[i, 1], lla[i, 2], vel[i], C_nb_from_rpy(rpy[i])),
            )
            for j, i in enumerate(idx)
        ]
    )
    return e, full


def _imu_draw(d: ds.Dataset, draw: int):
    t, f, w = inputs.imu(d)
    if draw == 0:
        return t, f, w, None
    sc = scenario_of_dataset(d)
    se, seed = sc.sensors, sc.seed
    _, ft, wt = inputs.imu(d, "imu/truth.csv")
    err = draw_imu_errors(
        sensor_rng(seed, "imu", 1000 + draw),
        se.accel_bias_mg,
        se.accel_vrw_mps_rthr,
        se.gyro_bias_dph,
        se.gyro_arw_deg_rthr,
    )
    fa, wg = imu_measurements(sensor_rng(seed, "imu", 2000 + draw), ft, wt, float(t[1] - t[0]), err)
    e = d.json("imu/errors.json")
    align = sensor_rng(seed, "align", draw).normal(0.0, 1.0, 3) * np.radians(se.align_sigma_deg)
    return t, fa, wg, np.radians(e["initial_truth"]["rpy_n_deg"]) + align


def stats(e) -> dict:
    """Mean, variance and RMSE per axis of :func:`nav_errors` output (paper B, Table 3)."""
    return {
        a: {
            "mean": float(np.mean(e[:, i])),
            "variance": float(np.var(e[:, i])),
            "rmse": float(np.sqrt(np.mean(e[:, i] ** 2))),
            "unit": "m" if i < 3 else "deg",
        }
        for i, a in enumerate(AXES)
    }


SEED0_FILES = tuple(f"{n}_{x}" for n in MODES for x in ("tum.txt", "epochs.csv"))  # draw 0 writes these


def _seed_task(root: str, k: int, cfg_over: dict | None, imgs: inputs.Images) -> dict:
    """Monte-Carlo draw ``k`` (one task): the three modes, scored; draw 0 also writes the
    trajectories and per-epoch files. ``imgs``: the landmark detections with their shape
    check (:func:`estimators.nav.inputs.images`), made once per dataset.
    Returns ``{mode: scored run}`` (JSON-ready)."""
    d = ds.Dataset(root)
    truth = truth_of(d)
    t, f, w, rpy0 = _imu_draw(d, k)
    setup, cfg = inputs.setup(d, rpy0)
    if cfg_over:
        cfg = replace(cfg, **cfg_over)
    idx = np.clip(np.searchsorted(truth[0], imgs.t_s - 1e-9), 0, len(truth[0]) - 1)
    res, logs = {}, {}
    for name in ("ins_only", "with_dop", "without_dop"):
        mode = MODES[name]
        R_const = _const_R(logs["with_dop"], cfg) if mode == "const" else None
        log = run(t, f, w, imgs, setup, mode, cfg, R_const)
        e, full = _errors(log, truth, idx)
        upd = np.array([r["updated"] for r in log.epochs])
        nees = (
            np.array([full[j] @ np.linalg.solve(log.P_nav[j], full[j]) for j in range(len(full))])
            if mode != "ins"
            else np.zeros(0)
        )
        nis = np.array([r["nis"] for r in log.epochs if r["updated"]])
        logs[name] = log
        res[name] = {
            "stats": stats(e),
            "position_rmse_m": float(np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))),
            "epochs": len(log.epochs),
            "epochs_with_fix": int(upd.sum()),
            "nees_mean": float(np.mean(nees)) if mode != "ins" else None,
            # per-epoch NEES (9 states) inside the two-sided 95 % chi-square band [2.70, 19.02]
            "nees_inside_95pct": float(np.mean((nees > 2.700) & (nees < 19.023))) if mode != "ins" else None,
            "nis_mean": float(np.mean(nis)) if len(nis) else None,
            "updates_rejected_nis": int(sum(bool(r.get("nis_rejected")) for r in log.epochs)),
            "fixes_gated_by_landmarks": int(sum(bool(r.get("fix_gated")) for r in log.epochs)),
            # fixes taken with the gates open after nis_max_rejections gated ones; of them, those
            # whose NIS was over the gate, taken with R inflated to it
            "updates_gates_open": int(sum(bool(r.get("gates_open")) for r in log.epochs)),
            "updates_forced_nis": int(sum("R_inflation" in r for r in log.epochs)),
            "landmarks_misshapen": int(sum(r.get("landmarks_misshapen", 0) for r in log.epochs)),
            "landmarks_rejected": int(sum(r.get("landmarks_rejected", 0) for r in log.epochs)),
            "landmarks_gated": int(sum(r.get("landmarks_gated", 0) for r in log.epochs)),
            "normalised_error_rms": (
                np.sqrt(np.mean(full**2 / np.array([np.diag(P) for P in log.P_nav]), axis=0)).tolist()
                if mode != "ins"
                else None
            ),
            "wall_s": log.wall_s,
            "imu_samples": len(t),
        }
        if log.time_offset_s is not None:  # the camera-IMU time offset's estimate at the last image
            res[name]["time_offset_ms"] = float(log.time_offset_s[-1] * 1e3)
            res[name]["time_offset_sigma_ms"] = float(log.time_offset_sigma_s[-1] * 1e3)
        if k == 0:
            _write_seed0(d, name, log, e)
    return res


def _write_seed0(d: ds.Dataset, name: str, log, e) -> None:
    from scenegen.geometry.earth import ecef_from_lla

    anchor = inputs.anchor_of(d)
    lla = np.column_stack([log.lat, log.lon, log.h])
    p_w = anchor.w_from_ecef(ecef_from_lla(lla))
    C_wb = np.stack([anchor.C_wn(lla[j]) @ C_nb_from_rpy(log.rpy[j]) for j in range(len(lla))])
    ds.atomic_write_text(d.root / OUT / f"{name}_tum.txt", tum_text(log.t_s, p_w, C_wb))
    ds.atomic_write_text(d.root / OUT / f"{name}_epochs.csv", _epochs_csv(log, e))


CACHE_FORMAT = 8  # version of the per-draw cache; part of its key


def _inputs_key(d: ds.Dataset, cfg_over: dict | None) -> str:
    """What a cached draw depends on: every dataset file's content (the verified manifest),
    the landmark detections, the filter settings (the code's defaults with the overrides: a
    changed default is a changed input; the IMU's figures come from the dataset) and the cache
    format."""
    return ds.json_text(
        {
            "dataset": d.content_key,
            "landmarks": checked_outputs(d, landmarks_only=True),
            "config": asdict(replace(NavConfig(), **(cfg_over or {}))),
            "format": CACHE_FORMAT,
        }
    )


def landmark_sigma(d: ds.Dataset, cfg_over: dict | None, imgs: inputs.Images) -> tuple[dict, dict]:
    """``cfg_over`` with the landmark sigma resolved (``nav.sigma_landmark``: the estimate of
    :func:`estimators.nav.vision.sigma_from_resections`, or the fixed value) and what was
    found, for the summary: source, sigma (px), degrees of freedom, images, landmarks dropped."""
    over = dict(cfg_over or {})
    cfg = replace(inputs.setup(d)[1], **over)
    if cfg.sigma_landmark == "fixed":
        return over, {"source": "fixed", "sigma_px": cfg.sigma_landmark_px}
    est = sigma_from_resections(imgs, cfg.marker_shape_px, cfg.outlier_px, cfg.rolling_shutter)
    rec = {
        "estimate_px": est.sigma_px if est.dof else None,
        "dof": est.dof,
        "images": est.images,
        "landmarks_dropped": est.dropped,
    }
    over["sigma_landmark"] = "fixed"
    if est.dof < cfg.min_sigma_dof:
        return over, {
            "source": f"fixed (redundancy {est.dof} < {cfg.min_sigma_dof})",
            "sigma_px": cfg.sigma_landmark_px,
            **rec,
        }
    over["sigma_landmark_px"] = est.sigma_px
    return over, {"source": "estimated", "sigma_px": est.sigma_px, **rec}


def run_nav(
    root, seeds: int = 1, cfg_over: dict | None = None, progress=None, executor=None, verify: bool = True
) -> dict:
    """Run the three modes (per seed), score, and write ``DIR/nav/``; returns the summary.

    Every draw is an independent task on ``executor`` (default: in this process for one draw,
    a local process pool for more); finished draws are kept in ``DIR/nav/seeds/`` with the
    inputs they depend on, so a killed run resumes where it stopped."""
    t_start = time.perf_counter()
    say = progress or (lambda m: None)
    check_seeds(seeds)
    d = ds.Dataset(root, verify=verify)
    if cfg_over:
        replace(NavConfig(), **cfg_over)  # unknown fields fail here, not in a worker
    out = d.root / OUT
    ds.remove_stale_temporaries(out, out / "seeds")  # left by a killed run
    (out / "seeds").mkdir(parents=True, exist_ok=True)
    (out / "summary.json").unlink(missing_ok=True)
    inputs.imu(d), inputs.setup(d), ds.read_survey(d)  # damaged inputs are refused here, not in a worker
    imgs = inputs.images(d)  # the detections and their shape check, once for every draw
    cfg_over, sigma = landmark_sigma(d, cfg_over, imgs)  # once per dataset: the same for every draw
    ikey = _inputs_key(d, cfg_over)
    runs: dict[int, dict] = {}
    todo = []
    for k in range(seeds):
        files = SEED0_FILES if k == 0 else ()
        cached = cached_draw(out / "seeds" / f"{k:03d}.json", ikey, f"{k:03d}", out, files)
        if cached is not None:
            runs[k] = cached
        else:
            todo.append((str(d.root), k, cfg_over, imgs))
    for (_, k, _, _), r in parallel.each(_seed_task, todo, executor):
        files = {f: ds.sha256_file(out / f) for f in (SEED0_FILES if k == 0 else ())}
        ds.atomic_write_text(out / "seeds" / f"{k:03d}.json", ds.json_text(draw_record(ikey, f"{k:03d}", r, files)))
        runs[k] = r
        say(
            f"nav seed {k}: position RMSE INS only {r['ins_only']['position_rmse_m']:.1f} m, with DOP "
            f"{r['with_dop']['position_rmse_m']:.3f} m, without DOP {r['without_dop']['position_rmse_m']:.3f} m"
        )
    summary = _summary(d, [runs[k] for k in range(seeds)], seeds)
    summary["landmark_sigma"] = sigma
    summary["draws_run"] = len(todo)
    summary["wall_s"] = time.perf_counter() - t_start
    ds.atomic_write_text(out / "report.md", _report(summary))
    ds.atomic_write_text(out / "summary.json", ds.json_text(summary))
    return summary


def _const_R(log, cfg: NavConfig):
    # paper B's per-axis DOP R of the with-DOP run's fixes (whatever R that run used): a constant
    # diagonal R must be of that form; the diagonal of the full covariance would drop its strong
    # position-attitude correlation and make the filter over-confident (NEES ~1,000 on paper B)
    Rd = np.array([r["R_dop_diag"] for r in log.epochs if r["updated"]])
    med = np.median(Rd, axis=0) if len(Rd) else np.ones(6)
    if cfg.const_sigma_pos_m > 0:
        med[:3] = cfg.const_sigma_pos_m**2
    if cfg.const_sigma_att_deg > 0:
        med[3:] = math.radians(cfg.const_sigma_att_deg) ** 2
    return np.diag(med)


def _epochs_csv(log, e) -> str:
    head = [
        "t_s",
        "landmarks",
        "updated",
        "DOP",
        "PDOP",
        "ADOP",
        "vision_lat_deg",
        "vision_lon_deg",
        "vision_h_m",
        "vision_roll_deg",
        "vision_pitch_deg",
        "vision_yaw_deg",
        "nis",
        "err_N_m",
        "err_E_m",
        "err_D_m",
        "err_roll_deg",
        "err_pitch_deg",
        "err_yaw_deg",
        "sigma_N_m",
        "sigma_E_m",
        "sigma_D_m",
        "sigma_psiN_deg",
        "sigma_psiE_deg",
        "sigma_psiD_deg",
    ]
    rows, names = [], []
    for j, r in enumerate(log.epochs):
        v = r.get("vision_lat_lon_h", [np.nan] * 3)
        a = r.get("vision_rpy_rad", [np.nan] * 3)
        rows.append(
            [
                r["landmarks"],
                int(r["updated"]),
                r.get("DOP", np.nan),
                r.get("PDOP", np.nan),
                r.get("ADOP", np.nan),
                math.degrees(v[0]),
                math.degrees(v[1]),
                v[2],
                *np.degrees(a),
                r.get("nis", np.nan),
                *e[j],
                *log.sigma[j, 0:3],
                *np.degrees(log.sigma[j, 6:9]),
            ]
        )
        names.append(repr(float(r["t_s"])))
    return ds.csv_text(head, np.array(rows, dtype=float).reshape(-1, len(head) - 1), names, int_cols=(0, 1))


def _summary(d, runs, seeds) -> dict:
    out = {"dataset": str(d.root), "scenario": d.json("scenario.json").get("name"), "seeds": seeds, "modes": {}}
    for name in MODES:
        per = [r[name] for r in runs]
        s0 = per[0]
        entry = {
            "seed0": s0,
            "position_rmse_m_over_seeds": [p["position_rmse_m"] for p in per],
            "stats_over_seeds": [p["stats"] for p in per],
            "paper": PAPER_B[name],
        }
        if name != "ins_only":
            entry["nees_mean_over_seeds"] = [p["nees_mean"] for p in per]
        if "time_offset_ms" in s0:
            entry["time_offset_ms_over_seeds"] = [p["time_offset_ms"] for p in per]
            entry["time_offset_sigma_ms_over_seeds"] = [p["time_offset_sigma_ms"] for p in per]
        out["modes"][name] = entry
    if any("time_offset_ms" in e["seed0"] for e in out["modes"].values()):
        out["time_offset_truth_ms"] = _true_time_offset_ms(d)
    wd = np.array(out["modes"]["with_dop"]["position_rmse_m_over_seeds"])
    wo = np.array(out["modes"]["without_dop"]["position_rmse_m_over_seeds"])
    out["with_dop_better_in_position"] = {
        "seeds": int(np.sum(wd < wo)),
        "of": seeds,
        "mean_rmse_with_m": float(wd.mean()),
        "mean_rmse_without_m": float(wo.mean()),
    }
    s0 = runs[0]["with_dop"]
    out["cost_per_imu_sample_us"] = {n: 1e6 * runs[0][n]["wall_s"] / runs[0][n]["imu_samples"] for n in MODES}
    dur = float(runs[0]["ins_only"]["imu_samples"]) / 100.0
    out["speed_over_real_time"] = {n: dur / runs[0][n]["wall_s"] for n in MODES}
    out["epochs"] = {
        "images": s0["epochs"],
        "with_fix": s0["epochs_with_fix"],
        "without_fix": s0["epochs"] - s0["epochs_with_fix"],
    }
    return out


def _true_time_offset_ms(d: ds.Dataset) -> float:
    """The images' mean time from their stamps (eo/measured.csv) to their exposures (eo/true.csv), ms."""
    _, t_true, _, _ = d.eo("eo/true.csv")
    _, t_stamp, _, _ = d.eo("eo/measured.csv")
    return float(np.mean(t_true - t_stamp) * 1e3)


def _sigma_line(sig: dict | None) -> str:
    if not sig:
        return ""
    line = f"Landmark sigma {sig['sigma_px']:.4f} px per axis ({sig['source']}"
    if "dof" in sig:
        est = "-" if sig["estimate_px"] is None else f"{sig['estimate_px']:.4f} px"
        line += f"; resections: {est} over {sig['dof']} degrees of freedom in {sig['images']} images"
    return line + ")."


def _report(s: dict) -> str:
    lines = [
        f"# INS/vision navigation: {s['scenario']}",
        "",
        "Table 3 of paper B beside ours (seed 0): mean and variance of the error.",
        "",
    ]
    lines += [
        "| run | statistic | N (m) | E (m) | D (m) | roll (deg) | pitch (deg) | yaw (deg) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in MODES:
        st = s["modes"][name]["seed0"]["stats"]
        pp = s["modes"][name]["paper"]
        for stat in ("mean", "variance"):
            lines.append(
                f"| {name.replace('_', ' ')} (ours) | {stat} | " + " | ".join(f"{st[a][stat]:.4g}" for a in AXES) + " |"
            )
            lines.append(
                f"| {name.replace('_', ' ')} (paper) | {stat} | " + " | ".join(f"{v:.4g}" for v in pp[stat]) + " |"
            )
    b = s["with_dop_better_in_position"]
    lines += [
        "",
        f"Position RMSE over {b['of']} seed(s): with DOP {b['mean_rmse_with_m']:.3f} m, without DOP "
        f"{b['mean_rmse_without_m']:.3f} m; with DOP better in {b['seeds']} of {b['of']}.",
        f"Images: {s['epochs']['images']}, with a vision fix {s['epochs']['with_fix']}, "
        f"without {s['epochs']['without_fix']}.",
        _sigma_line(s.get("landmark_sigma")),
        *(t.line() for t in time_offsets(s)),
        "Cost per IMU sample (us): " + ", ".join(f"{k} {v:.1f}" for k, v in s["cost_per_imu_sample_us"].items()),
        "Speed over real time: " + ", ".join(f"{k} {v:.0f}x" for k, v in s["speed_over_real_time"].items()),
        "",
    ]
    return "\n".join(lines)
