"""``uavbench peer theia-at DIR``: TheiaSfM's bundle adjuster (pytheia) on the block our AT
adjusts, with the GPS/IMU positions **and attitudes** as priors, scored by our metrics and
reported beside ours.

Same inputs as our AT (mode a, draw 0): the thinned tie-point tracks of ``matching/``
(:func:`benchmarks.at.mode_a_block`), the GPS/IMU EO of ``eo/measured.csv`` with its sigmas,
the known camera (held fixed: photo coordinates as pixels of a ``PINHOLE`` camera about its
principal point), no ground control; the same start (the GPS/IMU EO and the ground points
intersected from it, :func:`estimators.at.bundle.initial_points`).

How the costs are made equal (``BundleAdjustReconstruction`` with ``use_position_priors``
and ``use_orientation_priors``; Ceres):

- Theia's reprojection residual is in pixels divided by the feature's "covariance" entry
  (pytheia 1.2 divides by the entry itself, not its square root): the features get the
  identity, the residuals are plain pixels, and the whole cost is ours times sigma^2: the
  priors' square-root informations go in multiplied by sigma, Ceres's Huber at
  ``huber_k * sigma`` pixels (the same function of the 2-D residual as ours);
- the position prior's residual is ``S (prior - position)``: ``S = sigma diag(1 / sigma_XYZ)``,
  ours exactly;
- the orientation prior's residual is ``S log(R R_prior^-1)`` on the world-to-camera rotation,
  ours is ``(opk - opk_prior) / sigma_opk``: with ``S = sigma diag(1 / sigma_opk) J`` (``J`` the
  derivative of omega-phi-kappa by that rotation vector at the prior, central differences) the
  two agree to first order; at attitude errors of a few sigma the difference of the costs is
  of the order of the angles cubed over sigma squared, far below the solvers' tolerances;
- no outlier rejection, no re-estimated image sigma, no readmitted points.

Written to ``DIR/peers/theia-at/summary.json`` and ``report.md``:

- ``peer``: Theia on the block as above (all thinned observations, the a-priori sigma, Theia's
  default solver settings but for inner iterations and homogeneous points, which diverged on
  the paper-A block: what a user of Theia gets);
- ``same_cost``: Theia given our AT's final observation set and image sigma, from the same
  start: it minimises the cost our last round minimised (the optima agree to the tolerances
  the summary states), both solutions scored by our cost (:func:`.at_peers.our_cost`).
"""

from __future__ import annotations

import time

import numpy as np

from estimators.at.bundle import adjust
from estimators.at.problem import ATConfig, Block
from scenegen.errors import UavBenchError
from scenegen.geometry.axes import C_wc_from_opk, opk_from_C_wc
from scenegen.geometry.rotations import rotvec_exp, rotvec_log

from .at_peers import (
    at_case,
    centred_camera,
    dist_version,
    inputs_record,
    largest_difference,
    metric_table,
    our_cost,
    ours_record,
    ours_same_problem,
    same_problem_sentence,
    same_start,
    scores,
    to_optimum,
    wrap,
    write_peer,
)

OUT = "peers/theia-at"


def _theia():
    try:
        import pytheia
    except ImportError:
        raise UavBenchError(
            "uavbench peer theia-at: needs pytheia (pip install 'uavbench[theia]', or pip install pytheia)"
        ) from None
    return pytheia


def opk_by_rotation_vector(R_cw: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d(omega, phi, kappa) / d(theta) at the world-to-camera rotation ``R_cw`` perturbed as
    ``exp(theta) R_cw`` (Theia's orientation-prior error), ``(3, 3)``; central differences."""
    J = np.zeros((3, 3))
    for c in range(3):
        d = np.zeros(3)
        d[c] = h
        plus = opk_from_C_wc((rotvec_exp(d) @ R_cw).T[None])[0]
        minus = opk_from_C_wc((rotvec_exp(-d) @ R_cw).T[None])[0]
        J[:, c] = wrap(plus - minus) / (2 * h)
    return J


def solve(block: Block, obs: np.ndarray, points: np.ndarray, X0: np.ndarray, sigma_px: float, huber_k: float,
          robust: bool = True, eo_start=None, tight: bool = True) -> dict:  # fmt: skip
    """Theia's bundle adjustment of the observations ``obs`` (bool ``(n,)``) of ``block``
    whose points are in ``points`` (bool ``(n_points,)``), started from the GPS/IMU EO (or
    ``eo_start``) and ``X0``, with position and orientation priors; ``tight``: Ceres run to
    the optimum (500 iterations, tolerances 1e-14), else with Theia's defaults. Returns the EO ``(m, 6)``,
    the points ``(n_points, 3)`` (NaN where not solved), our cost at the solution, sigma0,
    Theia's own final cost (pixels), success and the solve time (the adjuster only)."""
    pt = _theia()
    use = obs & points[block.point]
    uv, half, f_px = centred_camera(block)
    start = block.eo_prior if eo_start is None else np.asarray(eo_start, dtype=float)
    R0 = np.swapaxes(C_wc_from_opk(start[:, 3:]), 1, 2)  # world to camera (OpenCV axes)
    R_prior = np.swapaxes(C_wc_from_opk(block.eo_prior[:, 3:]), 1, 2)
    rec = pt.sfm.Reconstruction()
    views = []
    for i in range(block.images):
        v = rec.AddView(block.names[i], float(i))
        views.append(v)
        view = rec.MutableView(v)
        cam = view.MutableCamera()
        cam.SetImageSize(int(2 * half[0]), int(2 * half[1]))
        cam.SetFocalLength(f_px)
        cam.SetPrincipalPoint(half[0], half[1])
        cam.SetPosition(start[i, :3])
        cam.SetOrientationFromRotationMatrix(R0[i])
        view.SetIsEstimated(True)
        view.SetPositionPrior(block.eo_prior[i, :3], sigma_px * np.diag(1.0 / block.eo_sigma[i, :3]))
        S = sigma_px * np.diag(1.0 / block.eo_sigma[i, 3:]) @ opk_by_rotation_vector(R_prior[i])
        view.SetOrientationPrior(rotvec_log(R_prior[i]), S)
    track_of = {}
    for o in np.flatnonzero(use):
        j = int(block.point[o])
        if j not in track_of:
            t = rec.AddTrack()
            track_of[j] = t
            tr = rec.MutableTrack(t)
            tr.SetPoint(np.append(np.asarray(X0[j], dtype=float), 1.0))
            tr.SetIsEstimated(True)
        rec.AddObservation(views[int(block.image[o])], track_of[j], pt.sfm.Feature(uv[o]))
    opts = pt.sfm.BundleAdjustmentOptions()
    opts.use_position_priors = True
    opts.use_orientation_priors = True
    opts.intrinsics_to_optimize = pt.sfm.OptimizeIntrinsicsType.NONE
    # Theia's defaults use inner iterations and homogeneous points: on paper-a-200m-2x500 (162
    # images) that diverged (our cost 3.4e6 at Theia's end against 75,235 at ours; either one
    # alone off: 3.5e5 and 1.1e9, Ceres "consecutive invalid steps"); both off, it converges
    opts.use_inner_iterations = False
    opts.use_homogeneous_point_parametrization = False
    if tight:  # to the optimum, on one thread (repeatable); else Theia's defaults (100 iterations,
        # function tolerance 1e-6, 2 threads: its result varies run to run)
        opts.num_threads = 1
        opts.max_num_iterations = 500
        opts.function_tolerance = 1e-14
        opts.gradient_tolerance = 1e-14
        opts.parameter_tolerance = 1e-12
    opts.verbose = False
    if robust:
        opts.loss_function_type = pt.sfm.LossFunctionType.HUBER
        opts.robust_loss_width = float(huber_k * sigma_px)
    else:
        opts.loss_function_type = pt.sfm.LossFunctionType.TRIVIAL
    t0 = time.perf_counter()
    summary = pt.sfm.BundleAdjustReconstruction(opts, rec)
    solve_s = time.perf_counter() - t0
    eo = np.zeros((block.images, 6))
    for i, v in enumerate(views):
        cam = rec.View(v).Camera()
        eo[i, :3] = cam.GetPosition()
        eo[i, 3:] = opk_from_C_wc(np.asarray(cam.GetOrientationAsRotationMatrix()).T[None])[0]
    Xw = np.full((block.n_points, 3), np.nan)
    for j, t in track_of.items():
        p = np.asarray(rec.Track(t).Point(), dtype=float)
        Xw[j] = p[:3] / p[3]
    redundancy = 2 * int(use.sum()) - 3 * len(track_of)
    cost = our_cost(block, use, eo, Xw, sigma_px, huber_k if robust else None)
    return {
        "eo": eo,
        "X_w": Xw,
        "error": cost,
        "theia_final_cost": float(summary.final_cost),
        "sigma0": float(np.sqrt(2 * cost / redundancy)) if redundancy > 0 else float("nan"),
        "redundancy": redundancy,
        "success": bool(summary.success),
        "observations": int(use.sum()),
        "solve_s": solve_s,
    }


def run_theia_at(root, cfg: ATConfig = ATConfig(), progress=None) -> dict:
    """Both solves (module docstring) on a matched dataset; writes and returns the summary."""
    say = progress or (lambda m: None)
    t_start = time.perf_counter()
    case = at_case(root, cfg)
    block, robust = case.block, cfg.robust == "huber"
    all_obs = np.ones(len(block.image), bool)
    say(f"theia-at: {block.images} images, {int(case.start_points.sum())} points, solving")
    peer = solve(block, all_obs, case.start_points, case.X0, cfg.sigma_image_px, cfg.huber_k, robust, tight=False)
    say(f"theia-at: {peer['solve_s']:.1f} s; our AT for the same-cost check")
    t0 = time.perf_counter()
    ours = adjust(block, cfg)
    ours_s = time.perf_counter() - t0
    final = ours.used & ~ours.rejected
    Xs = same_start(case, block, ours)
    same = solve(block, final, ours.point_used, Xs, ours.sigma_image_px, cfg.huber_k, robust)
    same["settings"] = "to the optimum (500 iterations, tolerances 1e-14)"
    if not same["success"]:  # seen on the single 800 m strip of paper-a-200m-1x800: Ceres gave up
        say("theia-at: the same-cost solve to the optimum failed (no usable solution); again with Theia's defaults")
        same = solve(block, final, ours.point_used, Xs, ours.sigma_image_px, cfg.huber_k, robust, tight=False)
        same["settings"] = "Theia's defaults (the run to the optimum gave no usable solution)"
    ours_cost = our_cost(block, final, ours.eo, ours.X_w, ours.sigma_image_px, cfg.huber_k if robust else None)
    diff = largest_difference(same, ours.eo, ours.X_w, ours.point_used)
    # and with Theia's own defaults (where an ordinary user stops; 2 threads: varies run to run)
    same_def = solve(block, final, ours.point_used, Xs, ours.sigma_image_px, cfg.huber_k, robust, tight=False)
    same_def["largest_difference_to_optimum"] = to_optimum(same_def, same, ours.point_used)
    same_ours = ours_same_problem(case, block, ours, same)
    say(
        f"theia-at: same cost as our last round: within {diff['eo_position_m'] * 1e3:.4f} mm, "
        f'{diff["eo_angle_deg"] * 3600:.5f}" (EO) and {diff["ground_m"] * 1e3:.4f} mm (ground) of ours '
        f"(cost {same['error']:.8g} against {ours_cost:.8g} at ours)"
    )

    def rec(sol, points):
        keys = ("sigma0", "observations", "solve_s", "success", "error", "theia_final_cost")
        keys += ("settings",) if "settings" in sol else ()
        return {**scores(case, sol["eo"], sol["X_w"], points), **{k: sol[k] for k in keys}}

    summary = {
        "format": "uavbench-peer-theia-at",
        "dataset": str(case.d.root),
        "pytheia": dist_version("pytheia"),
        "inputs": inputs_record(case),
        "peer": rec(peer, case.start_points),
        "same_cost": {
            **rec(same, ours.point_used),
            "sigma_image_px": ours.sigma_image_px,
            "error_at_ours": ours_cost,
            "largest_difference_to_ours": diff,
        },
        "ours": ours_record(case, ours, ours_s),
        "same_cost_defaults": {
            **rec(same_def, ours.point_used),
            "largest_difference_to_optimum": same_def["largest_difference_to_optimum"],
        },
        "ours_same_problem": same_ours,
        "wall_s": time.perf_counter() - t_start,
    }
    return write_peer(case, OUT, summary, report(summary))


def report(s: dict) -> str:
    cols = (("ours", "ours"), ("peer", "Theia"), ("same_cost", "Theia, our final observations and sigma"))
    cols += tuple(
        c
        for c in (
            ("same_cost_defaults", "the same, Theia's default settings"),
            ("ours_same_problem", "ours, the same problem"),
        )
        if s.get(c[0])
    )
    lines = [
        f"# TheiaSfM's bundle adjuster (pytheia {s['pytheia']}) on our AT's block (mode a, draw 0)",
        "",
        f"{s['inputs']['images']} images, {s['inputs']['observations']} thinned observations, "
        f"{s['inputs']['points_at_start']} points at the start; image sigma {s['inputs']['sigma_image_px']} px, "
        f"robust {s['inputs']['robust']} (k = {s['inputs']['huber_k']}); GPS/IMU positions and attitudes as "
        "priors, no ground control. Absolute errors against the truth. Theia's attitude prior is on the "
        "rotation vector (ours on omega-phi-kappa: the same to first order). Theia has no outlier rejection "
        "nor variance-component rounds: ours rejects observations and re-estimates the image sigma.",
        "",
    ]
    lines += metric_table(s, cols)
    d = s["same_cost"]["largest_difference_to_ours"]
    lines += [
        "",
        f"Same cost as our last round (our final observation set and image sigma "
        f"{s['same_cost']['sigma_image_px']:.3f} px, the same start): Theia's optimum lies within "
        f"{d['eo_position_m'] * 1e3:.4f} mm in EO position, {d['eo_angle_deg'] * 3600:.5f} arcsec in attitude and "
        f"{d['ground_m'] * 1e3:.4f} mm in the ground points of ours; our cost (whitened, our collinearity) "
        f"{s['same_cost']['error']:.11g} at Theia's solution against {s['same_cost']['error_at_ours']:.11g} at ours "
        f"(Theia's solver: {s['same_cost'].get('settings', '')}; usable solution: {s['same_cost']['success']}).",
        same_problem_sentence(s, "Theia"),
        f"Wall time {s['wall_s']:.1f} s (the two Theia solves and our AT).",
    ]
    return "\n".join(lines) + "\n"
