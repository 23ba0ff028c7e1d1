"""``uavbench``: thin subcommands over library functions.

Known failures (:class:`scenegen.errors.UavBenchError`, and ``ValueError`` from input
validation) print one line ``uavbench: error: ...`` and exit with code 1.
"""

from __future__ import annotations

import argparse
import errno
import sys

from . import results as typed
from .summaries import read_summary


def _say(lines) -> None:
    """Print a result's rows."""
    for line in lines:
        print(line)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 1, like every other refusal."""

    def error(self, message):
        self.exit(1, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _os_error_line(e: OSError) -> str:
    """One line for a failed file operation, naming the file and what the system said."""
    where = " -> ".join(str(f) for f in (e.filename, e.filename2) if f is not None) or "a file"
    why = e.strerror or str(e)
    if e.errno == errno.ENOSPC:
        why += " (free space and run the same command again: it resumes)"
    return f"{where}: {why}"


def _cmd_render(args) -> int:
    from scenegen import scenario
    from scenegen.generate import render_dataset

    s = scenario.load(args.scenario, seed=args.seed)
    res = render_dataset(s, args.out, frames=args.frames, workers=args.workers, tile_cache=args.tile_cache)
    if res.complete:
        from scenegen.io.dataset import Dataset

        d = Dataset(res.root, verify=False)
        print(f"dataset: {res.root}  ({s.name}, seed {s.seed})")
        print(
            f"  frames: {d.frames} ({res.frames_rendered} rendered now), "
            f"camera {s.camera.preset} x1/{s.camera.downscale:g}"
        )
        n = len(d.manifest["files"])
        size = sum(e["bytes"] for e in d.manifest["files"].values())
        print(f"  files: {n}, {size / 1e6:.1f} MB; layout in docs/dataset.md")
    else:
        print(
            f"partial dataset: {res.root}: {res.frames_rendered} frames rendered now; "
            f"run without --frames (or cover every range) to complete it"
        )
    return 0


def _cmd_match(args) -> int:
    from matching.config import MatchConfig
    from matching.pipeline import detect_landmarks, match_dataset

    if args.landmarks_only:
        s = detect_landmarks(args.dir, workers=args.workers, verify=not args.no_verify)
        _say(typed.LandmarksRun.of(s).lines(f"{args.dir}/matching/landmarks.csv"))
        return 0

    over = {
        k: v
        for k, v in (("detector", args.detector), ("max_features", args.max_features), ("cap_per_image", args.cap))
        if v is not None
    }
    s = match_dataset(args.dir, MatchConfig(**over), workers=args.workers, verify=not args.no_verify)
    _say(typed.MatchingRun.of(s).lines(f"{args.dir}/matching"))
    return 0


def _groups(text: str) -> tuple[str, ...]:
    """``--calibrate``'s comma-separated groups, each checked (an argparse error names the bad one)."""
    from estimators.at.calibration import GROUPS

    got = tuple(g.strip() for g in text.split(",") if g.strip())
    bad = [g for g in got if g not in GROUPS]
    if bad or not got:
        raise argparse.ArgumentTypeError(f"expected some of {', '.join(GROUPS)}, got {text!r}")
    return got


def _cmd_at(args) -> int:
    from estimators.at.problem import ATConfig

    from .at import run_at

    over = {k: v for k, v in (("sigma_image_px", args.sigma_px), ("thin_per_cell", args.per_cell)) if v is not None}
    over |= {k: True for k in ("rolling_shutter", "time_offset") if getattr(args, k)}
    if args.calibrate:
        over["calibrate"] = args.calibrate
    modes = ("a", "b") if args.mode == "both" else (args.mode,)
    s = run_at(
        args.dir, modes, args.seeds, ATConfig(**over), progress=lambda m: print(m, file=sys.stderr),
        verify=not args.no_verify,
    )  # fmt: skip
    run = typed.ATRun.of(s)
    _say(run.lines())
    print(f"results: {args.dir}/at/report.md, summary.json ({run.wall_s:.1f} s)")
    return 0


def _cmd_nav(args) -> int:
    from .nav import run_nav

    over = {"r_model": args.r_model} if args.r_model else {}
    if args.time_offset:
        over["time_offset"] = True
    if args.time_jitter_ms is not None:
        over["time_jitter_ms"] = args.time_jitter_ms
    if args.rolling_shutter:
        over["rolling_shutter"] = True
    over = over or None
    s = run_nav(args.dir, args.seeds, over, progress=lambda m: print(m, file=sys.stderr), verify=not args.no_verify)
    run = typed.NavRun.of(s)
    _say(run.lines())
    print(f"results: {args.dir}/nav/report.md, summary.json ({run.wall_s:.1f} s)")
    return 0


def _cmd_run(args) -> int:
    from pathlib import Path

    from .run import run

    rep = run(
        args.scenario, args.out, seeds=args.seeds, scheduler=args.scheduler, workers=args.workers,
        progress=lambda m: print(m, file=sys.stderr),
    )  # fmt: skip
    report = typed.RunReport.of(rep)
    summary = read_summary(Path(args.out) / report.estimator / "summary.json", report.estimator)
    _say((typed.ATRun if report.estimator == "at" else typed.NavRun).of(summary).lines())
    _say(report.lines(args.out))
    return 0


def _cmd_ablate(args) -> int:
    from .ablation import ablate

    effects = None if args.effects is None else [e for e in args.effects.split(",") if e and e != "none"]
    without = [e for e in (args.without or "").split(",") if e]
    res = ablate(args.scenario, args.out, args.preset, effects, args.seeds, args.workers,
                 progress=lambda m: print(m, file=sys.stderr), without=without)  # fmt: skip
    print(f"ablation: {len(res['rows'])} rows in {args.out}/ablation.md, ablation.json")
    return 0


def _cmd_gate(args) -> int:
    from .run import gate

    results = gate(args.dir, args.scenario)
    for r in results:
        print(f"{'pass' if r.passed else 'FAIL'}: {r.message}")
    bad = sum(not r.passed for r in results)
    print(f"gates: {len(results) - bad} of {len(results)} inside their bands")
    return 1 if bad else 0


def _cmd_peer(args) -> int:
    from .peers.table import write_table

    rc = 0 if args.pipeline == "table" else _run_peer(args)
    write_table(args.dir)
    print(f"every peer run on this dataset in one table: {args.dir}/peers/report.md, summary.json")
    return rc


def _peer_colmap_images(args) -> int:
    from .peers.colmap_images import HELD_OUT, OUT, run_colmap_images

    if args.pipeline != "colmap":
        raise ValueError("peer: --images-only goes with colmap")
    s = run_colmap_images(args.dir, progress=lambda m: print(m, file=sys.stderr), hold_camera=args.hold_camera)
    run = typed.ColmapRun.of(s)
    print(run.head(" from the images alone"))
    _say(
        typed.rmse_rows(
            [("images only", run.scores), ("side channel", run.side_channel)],
            (typed.ROWS[0], typed.ROWS[2]),
            14,
        )
    )
    print(f"results: {args.dir}/{HELD_OUT if args.hold_camera else OUT}/report.md, summary.json")
    return 0


def _peer_sgm(args) -> int:
    from .peers.dense.run import OUT, SgmConfig, run_sgm

    cfg = SgmConfig(eo=args.eo, base_to_height=args.base_to_height, scale=args.scale)
    r = run_sgm(args.dir, cfg, args.workers)
    e = r.dsm.overall.errors
    print(f"SGM baseline (OpenCV StereoSGBM, {r.pairs} pairs, EO: {cfg.eo}), {r.seconds:.0f} s:")
    print(f"  DSM: completeness {100 * r.dsm.overall.completeness:.1f} %, mean {e.mean_m:+.3f}  RMSE {e.rmse_m:.3f}  "
          f"NMAD {e.nmad_m:.3f}  LE90 {e.le90_m:.3f} m")  # fmt: skip
    if r.ortho is not None:
        print(f"  orthophoto: CE90 {r.ortho.ce90_m:.3f} m on {r.ortho.tiles_measured} tiles")
    for label in ("5 cm", "10 cm"):
        t = r.points.at(label)
        print(f"  cloud at {label}: accuracy {100 * t.accuracy:.1f} %, completeness {100 * t.completeness:.1f} %, "
              f"F {100 * t.f_score:.1f} %")  # fmt: skip
    print(f"results: {args.dir}/{OUT}/dsm.tif, ortho.tif, cloud.las; scores in {args.dir}/{OUT}/scores/report.md")
    return 0


def _run_peer(args) -> int:
    if args.pipeline == "sgm":
        return _peer_sgm(args)
    if args.pipeline == "gtsam-at":
        return _peer_gtsam_at(args)
    if args.pipeline == "colmap-ba":
        return _peer_colmap_ba(args)
    if args.pipeline == "theia-at":
        return _peer_theia_at(args)
    if args.pipeline == "pyins":
        return _peer_pyins(args)
    if args.pipeline == "gtsam-nav":
        return _peer_gtsam_nav(args)
    if args.pipeline == "evo":
        return _peer_evo(args)
    from .peers.colmap_run import GRAVITY_OUT, OUT, run_colmap

    if args.hold_camera and not args.images_only:
        raise ValueError("peer: --hold-camera goes with --images-only")
    if args.images_only:
        return _peer_colmap_images(args)
    gravity = args.pipeline == "colmap-gravity"
    s = run_colmap(args.dir, progress=lambda m: print(m, file=sys.stderr), gravity=gravity)
    run = typed.ColmapRun.of(s)
    print(run.head())
    _say(typed.rmse_rows([("COLMAP", run.scores), ("ours", run.ours)]))
    print(f"results: {args.dir}/{GRAVITY_OUT if gravity else OUT}/report.md, summary.json")
    return 0


def _peer_gtsam_at(args) -> int:
    from .peers.gtsam_at import run_gtsam_at

    _say(typed.PeerATRun.of(run_gtsam_at(args.dir, progress=lambda m: print(m, file=sys.stderr))).lines("GTSAM"))
    print(f"results: {args.dir}/peers/gtsam-at/report.md, summary.json")
    return 0


def _peer_colmap_ba(args) -> int:
    from .peers.colmap_ba import run_colmap_ba

    s = run_colmap_ba(args.dir, progress=lambda m: print(m, file=sys.stderr))
    _say(typed.PeerATRun.of(s).lines("COLMAP"))
    print(f"results: {args.dir}/peers/colmap-ba/report.md, summary.json")
    return 0


def _peer_theia_at(args) -> int:
    from .peers.theia_at import run_theia_at

    _say(typed.PeerATRun.of(run_theia_at(args.dir, progress=lambda m: print(m, file=sys.stderr))).lines("Theia"))
    print(f"results: {args.dir}/peers/theia-at/report.md, summary.json")
    return 0


def _peer_pyins(args) -> int:
    from .peers.pyins_nav import LABELS, run_pyins

    s = run_pyins(args.dir, progress=lambda m: print(m, file=sys.stderr))
    _say(r.line() for r in typed.peer_nav_rows(s, LABELS))
    print(f"results: {args.dir}/peers/pyins/report.md, summary.json")
    return 0


def _peer_gtsam_nav(args) -> int:
    from .peers.gtsam_nav import LABELS, run_gtsam_nav

    s = run_gtsam_nav(args.dir, progress=lambda m: print(m, file=sys.stderr))
    _say(r.line() for r in typed.peer_nav_rows(s, LABELS))
    print(f"results: {args.dir}/peers/gtsam-nav/report.md, summary.json")
    return 0


def _peer_evo(args) -> int:
    from .peers.evo_score import run_evo

    s = run_evo(args.dir)
    _say(typed.EvoRow.of(r).line() for r in s["rows"])
    print(f"results: {args.dir}/peers/evo/report.md, summary.json")
    return 0


def _cmd_export(args) -> int:
    from .peers.export import export

    made = export(args.dir, args.format, args.out, copy=args.copy)
    print(f"export: {args.format} of {args.dir} in {args.out}: {', '.join(made)}")
    return 0


def _cmd_truth(args) -> int:
    from scenegen.products.truth import write_truth

    r = write_truth(args.dir, args.gsd, args.cloud_spacing, args.workers)
    g = r.grid
    what = "made" if r.made else "up to date, kept"
    print(f"truth: {r.folder} ({what}, {r.seconds:.1f} s): {g.width} x {g.height} cells of {g.gsd_m:g} m in "
          f"EPSG:{g.epsg}, {r.cells_covered} in the block, {r.points} cloud points")  # fmt: skip
    print("  " + ", ".join(f"{n} {b / 1e6:.1f} MB" for n, b in r.bytes.items()))
    return 0


def _cmd_score_products(args) -> int:
    from scenegen.products.truth import read_products

    from .products import report
    from .products.dsm import score_dsm
    from .products.ortho import score_ortho
    from .products.points import score_points

    if args.colmap or args.opk or args.tum or args.checkpoints:
        raise ValueError("score: --dsm, --ortho and --points go without --colmap, --opk, --tum and --checkpoints")
    if args.out:
        from scenegen.io.ownership import claim

        claim(args.out, "product score")
    if args.json:
        from scenegen.io.ownership import check_output_file

        check_output_file(args.json, "--json")
    pr = read_products(args.dir)
    dsm = score_dsm(pr, args.dsm, args.crs, args.heights) if args.dsm else None
    ortho = score_ortho(pr, args.ortho, args.crs) if args.ortho else None
    pts = score_points(pr, args.points, args.crs) if args.points else None
    if dsm is not None:
        e = dsm.overall.errors
        print(f"{dsm.input}: DSM over {100 * dsm.overall.completeness:.1f} % of the block's {dsm.overall.cells} cells")
        print(
            f"  error mean {e.mean_m:+.3f}  RMSE {e.rmse_m:.3f}  NMAD {e.nmad_m:.3f}  LE90 {e.le90_m:.3f}  "
            f"LE95 {e.le95_m:.3f} m; offset removed: RMSE {e.std_m:.3f}  LE90 {e.le90_offset_removed_m:.3f} m"
        )
    if ortho is not None:
        print(
            f"{ortho.input}: orthophoto shift on {ortho.tiles_measured} of {ortho.tiles_total} tiles: mean "
            f"({ortho.mean_shift_m[0]:+.3f}, {ortho.mean_shift_m[1]:+.3f}) m, CE90 {ortho.ce90_m:.3f} m"
        )
    if pts is not None:
        print(
            f"{pts.input}: {pts.points_scored} of {pts.points} points over the block, median distance "
            f"{pts.median_distance_m:.3f} m"
        )
        for t in pts.tolerances:
            print(
                f"  {t.label:>7s}: accuracy {100 * t.accuracy:5.1f} %  completeness {100 * t.completeness:5.1f} %"
                f"  F {100 * t.f_score:5.1f} %"
            )
    if args.out:
        made = report.write(args.out, args.dir, dsm, ortho, pts)
        print(f"report: {args.out}: {', '.join(made)}")
    if args.json:
        from pathlib import Path

        from scenegen.io import dataset as ds

        ds.atomic_write_text(Path(args.json), ds.json_text({"metrics": report.metrics(dsm, ortho, pts)}))
    return 0


def _cmd_score(args) -> int:
    from .peers.score import score_file

    if args.dsm or args.ortho or args.points:
        return _cmd_score_products(args)
    if args.out or args.crs:
        raise ValueError("score: --out and --crs go with --dsm, --ortho or --points")
    if args.checkpoints:
        return _cmd_score_checkpoints(args)
    if args.at or args.all_markers:
        raise ValueError("score: --at and --all-markers go with --checkpoints")
    kinds = [(k, getattr(args, k)) for k in ("colmap", "opk", "tum") if getattr(args, k)]
    if len(kinds) != 1:
        raise ValueError("score: give exactly one of --colmap MODEL, --opk FILE, --tum FILE")
    kind = "tum-body" if kinds[0][0] == "tum" and args.tum_kind == "body" else kinds[0][0]
    if args.json:  # refused before any work: never a file in a dataset, a run or an export
        from scenegen.io.ownership import check_output_file

        check_output_file(args.json, "--json")
    s = score_file(args.dir, kind, kinds[0][1], args.align)
    _say((typed.TrajectoryScore if kind == "tum-body" else typed.FileScore).of(s).lines())
    if args.json:
        from pathlib import Path

        from scenegen.io import dataset as ds

        ds.atomic_write_text(Path(args.json), ds.json_text(s))
    return 0


def _cmd_score_checkpoints(args) -> int:
    from .checkpoints import score_file

    kinds = [(k, getattr(args, k)) for k in ("colmap", "opk") if getattr(args, k)] + ([("at", None)] if args.at else [])
    if len(kinds) != 1 or args.tum:
        raise ValueError("score --checkpoints: give exactly one of --colmap MODEL, --opk FILE, --at")
    if args.align != "none":
        raise ValueError("score --checkpoints: the checkpoints are scored absolute (no --align)")
    if args.json:
        from scenegen.io.ownership import check_output_file

        check_output_file(args.json, "--json")
    s = score_file(args.dir, *kinds[0], every_marker=args.all_markers)
    print(f"{s.input}: {s.checkpoints_scored} of {s.checkpoints_total} checkpoints scored (seen in >= 2 images)")
    print(f"  RMSE x {s.rmse_x_m:.3f}  y {s.rmse_y_m:.3f}  H {s.rmse_h_m:.3f}  V {s.rmse_v_m:.3f} m; "
          f"mean {s.mean_m[0]:+.3f} {s.mean_m[1]:+.3f} {s.mean_m[2]:+.3f} m")  # fmt: skip
    print(f"  ASPRS (2023): horizontal class {s.horizontal_class_cm:g} cm, vertical class {s.vertical_class_cm:g} cm"
          + ("" if s.meets_asprs_minimum else " (below the standard's minimum of 30 checkpoints)"))  # fmt: skip
    if args.json:
        from pathlib import Path

        from scenegen.io import dataset as ds

        ds.atomic_write_text(Path(args.json), ds.json_text(s.to_dict()))
    return 0


def _cmd_scenarios(args) -> int:
    from scenegen import scenario

    for name in scenario.names():
        print(f"{name:22s} {scenario.load(name).description}")
    return 0


def _cmd_info(args) -> int:
    from scenegen.io.dataset import Dataset

    d = Dataset(args.dir, verify=not args.quick, full=args.verify == "full")
    m = d.manifest
    if args.quick:
        how = "sizes only, no sha256"
    elif d.trusted == 0:
        how = f"sha256 of all {d.hashed} hashed now"
    else:
        how = (
            f"sha256 of {d.hashed} hashed now; {d.trusted} unchanged in size and time since they were hashed "
            "(.verified.json; --verify full hashes every file)"
        )
    name, n = m["scenario"]["name"], len(m["files"])
    print(f"{args.dir}: {name}, seed {m['seed']}, {m['frames']} frames, {n} files ({how})")
    return 0


def main(argv=None) -> int:
    p = _Parser(prog="uavbench", description="Rendered UAV photogrammetry and navigation benchmarks")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    r = sub.add_parser("render", help="render a scenario into a dataset folder (resumable)")
    r.add_argument("scenario", help="a scenario name (see 'uavbench scenarios') or a TOML file")
    r.add_argument("--out", required=True, help="dataset folder")
    r.add_argument("--frames", help="only frames A:B (half-open, 0-based)")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--workers", type=_positive_int, help="render processes (default: one per core)")
    r.add_argument(
        "--tile-cache", dest="tile_cache",
        help="folder of tile textures to share with other renders of the same world (kept; default: "
        "the dataset's cache/tiles, removed when the render completes)",
    )  # fmt: skip
    r.set_defaults(func=_cmd_render)
    m = sub.add_parser("match", help="tie points and landmark detections of a rendered dataset")
    m.add_argument("dir", help="a dataset folder made by 'uavbench render'")
    m.add_argument("--detector", choices=["sift", "orb", "akaze"])
    m.add_argument("--max-features", type=int, dest="max_features", help="features per image (default 4000)")
    m.add_argument("--cap", type=int, help="at most this many tie points per image, evenly spread")
    m.add_argument("--workers", type=_positive_int)
    m.add_argument(
        "--landmarks-only", action="store_true", dest="landmarks_only", help="only the marker detections (navigation)"
    )
    m.set_defaults(func=_cmd_match)
    no_verify = "trust the dataset's files by size (skip the sha256 check against its manifest)"
    m.add_argument("--no-verify", action="store_true", dest="no_verify", help=no_verify)
    a = sub.add_parser("at", help="GCP-free aerial triangulation of a matched dataset, scored against the truth")
    a.add_argument("dir", help="a dataset folder matched by 'uavbench match'")
    a.add_argument(
        "--mode", choices=["a", "b", "both"], default="both", help="a: rendered tie points, b: injected noise"
    )
    a.add_argument("--seeds", type=int, default=1, help="Monte-Carlo draws of the GPS/IMU errors (default 1)")
    a.add_argument("--sigma-px", type=float, dest="sigma_px", help="a-priori image sigma (px, default 1)")
    a.add_argument("--per-cell", type=int, dest="per_cell", help="tracks kept per 5 x 5 image cell (0: all)")
    a.add_argument(
        "--rolling-shutter", action="store_true", dest="rolling_shutter",
        help="mode a: model the camera's rolling shutter (its readout from camera.json; docs/at.md)",
    )  # fmt: skip
    a.add_argument(
        "--time-offset", action="store_true", dest="time_offset",
        help="mode a: estimate one offset of the exposures after their stamps, with its sigma (docs/at.md)",
    )  # fmt: skip
    a.add_argument(
        "--calibrate", type=_groups, metavar="GROUPS",
        help="mode a: calibrate the rig, a comma-separated list of focal, principal-point, radial, tangential, "
        "boresight, lever-arm (priors at the nominal values; docs/calibration.md)",
    )  # fmt: skip
    a.add_argument("--no-verify", action="store_true", dest="no_verify", help=no_verify)
    a.set_defaults(func=_cmd_at)
    nv = sub.add_parser("nav", help="INS only and INS/vision (with and without DOP) on a dataset, scored")
    nv.add_argument("dir", help="a dataset with landmark detections ('uavbench match DIR --landmarks-only')")
    nv.add_argument("--seeds", type=int, default=1, help="Monte-Carlo draws of the IMU and alignment errors")
    nv.add_argument(
        "--r-model", choices=["dop", "covariance"], dest="r_model",
        help="with-DOP R: the fix's full covariance (default) or paper B's (sigma PDOP)^2/3 per axis (its Table 3)",
    )  # fmt: skip
    nv.add_argument(
        "--time-offset", action="store_true", dest="time_offset",
        help="the camera-IMU time offset as a filter state, estimated online (docs/nav.md)",
    )  # fmt: skip
    nv.add_argument(
        "--time-jitter-ms", type=float, dest="time_jitter_ms",
        help="the images' timing noise (ms per image, a trigger's jitter), in every fix's R (default 0)",
    )  # fmt: skip
    nv.add_argument(
        "--rolling-shutter", action="store_true", dest="rolling_shutter",
        help="a rolling-shutter camera: each landmark taken at its row's time (docs/nav.md)",
    )  # fmt: skip
    nv.add_argument("--no-verify", action="store_true", dest="no_verify", help=no_verify)
    nv.set_defaults(func=_cmd_nav)
    rn = sub.add_parser("run", help="render, match, estimate, score and report a scenario (resumable)")
    rn.add_argument("scenario", help="a scenario name (see 'uavbench scenarios') or a TOML file")
    rn.add_argument("--out", required=True, help="run folder (the dataset, stage outputs and the report)")
    rn.add_argument("--seeds", type=int, help="Monte-Carlo draws of the sensor errors (default: the scenario's [run])")
    rn.add_argument("--workers", type=_positive_int, help="local processes (default: one per core)")
    rn.add_argument("--scheduler", help="run the tasks on this Dask scheduler (tcp://HOST:PORT)")
    rn.set_defaults(func=_cmd_run)
    ab = sub.add_parser("ablate", help="run a scenario clean, with each effect of a realism preset alone, and all")
    ab.add_argument("scenario", help="a scenario name or TOML file")
    ab.add_argument("--out", required=True, help="folder for the rows' runs and ablation.md / ablation.json")
    ab.add_argument("--preset", default="survey", choices=["survey", "hard"])
    ab.add_argument("--effects", help="the effects alone, comma-separated (default: every effect; none: no such row)")
    ab.add_argument(
        "--without",
        help="rows of the whole preset with one of these effects off, comma-separated (or noise: the sensor's noise)",
    )
    ab.add_argument("--seeds", type=_positive_int, default=1, help="Monte-Carlo draws per row (default 1)")
    ab.add_argument("--workers", type=_positive_int)
    ab.set_defaults(func=_cmd_ablate)
    g = sub.add_parser("gate", help="check a run's report against its scenario's accuracy gates")
    g.add_argument("dir", help="a run folder of 'uavbench run'")
    g.add_argument("--scenario", help="take the gates from this scenario name or file instead of the report")
    g.set_defaults(func=_cmd_gate)
    pe = sub.add_parser("peer", help="run another pipeline on a dataset and score it beside ours")
    pe.add_argument(
        "pipeline",
        choices=["colmap", "colmap-gravity", "gtsam-at", "colmap-ba", "theia-at", "gtsam-nav", "pyins", "evo", "sgm",
                 "table"],
        help="colmap: pycolmap's features, matching and incremental mapping with GPS priors; colmap-gravity: the "
        "same features and matches, COLMAP's global mapper with the IMU's gravity; gtsam-at: GTSAM's bundle "
        "adjustment on our AT's block; colmap-ba: COLMAP's pose-prior bundle adjuster on our AT's block (GPS "
        "positions only); theia-at: TheiaSfM's bundle adjuster on it (positions and attitudes); gtsam-nav: GTSAM's "
        "IMU preintegration with our vision fixes (iSAM2 and smoother); pyins: python-ins's filter on our IMU and "
        "our vision fixes; evo: our navigation and AT scores recomputed by evo from the TUM files; table: only "
        "rewrite DIR/peers/report.md, the table of every peer run on the dataset (each peer run rewrites it too)",
    )  # fmt: skip
    pe.add_argument("dir", help="a rendered dataset (best also matched and adjusted by 'uavbench run')")
    pe.add_argument(
        "--images-only", action="store_true", dest="images_only", help="colmap: give COLMAP only the image files"
    )
    pe.add_argument("--eo", choices=["at", "true", "measured"], default="at",
                    help="sgm: the orientations it matches with (default: our AT's)")  # fmt: skip
    pe.add_argument("--base-to-height", type=float, default=0.15, dest="base_to_height",
                    help="sgm: the pairs' base-to-height ratio (default 0.15)")  # fmt: skip
    pe.add_argument("--scale", type=float, default=1.0, help="sgm: the images' scale for matching (default 1)")
    pe.add_argument("--workers", type=_positive_int, help="sgm: processes (default: one per core)")
    pe.add_argument(
        "--hold-camera", action="store_true", dest="hold_camera", help="with --images-only: hold the EXIF's camera"
    )
    pe.set_defaults(func=_cmd_peer)
    ex = sub.add_parser(
        "export",
        help="write a dataset for other pipelines: COLMAP, OPK, EuRoC/ASL, TUM, ODM, OpenSfM, Metashape, Pix4D",
    )
    ex.add_argument("dir", help="a dataset folder")
    ex.add_argument(
        "--format", required=True, choices=["colmap", "opk", "euroc", "tum", "odm", "opensfm", "metashape", "pix4d"]
    )
    ex.add_argument("--out", required=True, help="folder to write into")
    ex.add_argument("--copy", action="store_true", help="copy the images instead of linking them")
    ex.set_defaults(func=_cmd_export)
    sc = sub.add_parser("score", help="score another pipeline's result against a dataset's truth")
    sc.add_argument("dir", help="the dataset the result was computed on")
    sc.add_argument("--colmap", help="a COLMAP sparse model folder (binary or text)")
    sc.add_argument("--opk", help="an OPK file (image X Y Z omega phi kappa, degrees)")
    sc.add_argument("--tum", help="a TUM trajectory: of the camera at the exposure times, or of the body")
    sc.add_argument("--tum-kind", choices=["camera", "body"], default="camera", dest="tum_kind",
                    help="camera (OpenCV axes; AT metrics, default) or body (FRD; navigation metrics)")  # fmt: skip
    sc.add_argument("--align", choices=["none", "sim3"], default="none",
                    help="none: absolute (default); sim3: after a 7-parameter similarity to the truth")  # fmt: skip
    sc.add_argument(
        "--checkpoints", action="store_true", help="score the checkpoints triangulated with the result's cameras"
    )
    sc.add_argument("--at", action="store_true", help="with --checkpoints: our AT's at/eo_adjusted.csv")
    sc.add_argument(
        "--all-markers", action="store_true", dest="all_markers",
        help="with --checkpoints: the result used no ground control, so every marker is a checkpoint",
    )  # fmt: skip
    sc.add_argument("--dsm", help="a pipeline's DSM (GeoTIFF or any GDAL raster, any CRS and cell size)")
    sc.add_argument("--ortho", help="a pipeline's orthophoto (RGB or RGBA raster)")
    sc.add_argument("--points", help="a pipeline's point cloud (LAS, LAZ or PLY)")
    sc.add_argument("--crs", help="with --dsm/--ortho/--points: the CRS of a file that names none (EPSG:NNNN)")
    sc.add_argument("--heights", choices=["exif", "ellipsoidal"], default="exif",
                    help="the DSM's heights: the images' EXIF datum (default) or WGS-84 ellipsoidal")  # fmt: skip
    sc.add_argument("--out", help="with --dsm/--ortho/--points: a folder for report.md, report.json and the maps")
    sc.add_argument("--json", help="also write the scores to this JSON file")
    sc.set_defaults(func=_cmd_score)
    tr = sub.add_parser("truth", help="the truth DSM, DTM, orthophoto, classes (GeoTIFF) and cloud (LAS) of a dataset")
    tr.add_argument("dir", help="a rendered dataset")
    tr.add_argument("--gsd", type=float, default=0.05, help="the products' cell (m, default 0.05)")
    tr.add_argument("--cloud-spacing", type=float, dest="cloud_spacing",
                    help="the point cloud's spacing (m, a multiple of --gsd; default twice it)")  # fmt: skip
    tr.add_argument("--workers", type=_positive_int, help="processes (default: one per core)")
    tr.set_defaults(func=_cmd_truth)
    s = sub.add_parser("scenarios", help="list the named scenarios")
    s.set_defaults(func=_cmd_scenarios)
    i = sub.add_parser("info", help="validate a dataset folder and summarise it")
    i.add_argument("dir")
    i.add_argument("--quick", action="store_true", help="check sizes, not sha256")
    i.add_argument(
        "--verify", choices=["record", "full"], default="record",
        help="record: hash only files whose size or time changed since .verified.json (default); full: hash every file",
    )  # fmt: skip
    i.set_defaults(func=_cmd_info)
    try:
        args = p.parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed on one line
        return int(e.code or 0)
    from scenegen.errors import UavBenchError

    try:
        return args.func(args)
    except (UavBenchError, ValueError) as e:
        print(f"uavbench: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"uavbench: error: {_os_error_line(e)}", file=sys.stderr)
        return 1
    except MemoryError:
        print("uavbench: error: out of memory (a scenario or option asks for more than this machine has)",
              file=sys.stderr)  # fmt: skip
        return 1
    except KeyboardInterrupt:
        print("uavbench: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
