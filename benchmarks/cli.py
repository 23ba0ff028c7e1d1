"""``uavbench``: thin subcommands over library functions.

Known failures (:class:`scenegen.errors.UavBenchError`, and ``ValueError`` from input
validation) print one line ``uavbench: error: ...`` and exit with code 1.
"""

from __future__ import annotations

import argparse
import sys


def _cmd_render(args) -> int:
    from scenegen import scenario
    from scenegen.generate import render_dataset

    s = scenario.load(args.scenario, seed=args.seed)
    res = render_dataset(s, args.out, frames=args.frames, workers=args.workers)
    if res.complete:
        from scenegen.dataset import Dataset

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
    from matching.pipeline import match_dataset

    over = {
        k: v
        for k, v in (("detector", args.detector), ("max_features", args.max_features), ("cap_per_image", args.cap))
        if v is not None
    }
    s = match_dataset(args.dir, MatchConfig(**over), workers=args.workers)
    e = s["true_error_px"]
    print(
        f"matching: {args.dir}/matching  ({s['images']} images, {s['pairs_verified']}/{s['pairs']} pairs verified, "
        f"{s['cross_strip_pairs']} across strips)"
    )
    print(
        f"  tracks {s['tracks']}, observations {s['observations']}, tie points per image "
        f"{s['tiepoints_per_image']['median']:.0f} (median), cross-strip tracks {s['cross_strip_tracks']}"
    )
    print(
        f"  true image error: median {e['median']:.3f} px, RMS {e['rms']:.3f} px; true outliers "
        f"{100 * s['true_outlier_fraction']:.2f} % (> {s['true_outlier_threshold_px']} px)"
    )
    print(
        f"  landmark detections {s['landmark_detections']}, corner error median "
        f"{s['landmark_corner_error_px']['median']} px"
    )
    return 0


def _cmd_scenarios(args) -> int:
    from scenegen import scenario

    for name in scenario.names():
        print(f"{name:22s} {scenario.load(name).description}")
    return 0


def _cmd_info(args) -> int:
    from scenegen.dataset import Dataset

    d = Dataset(args.dir, verify=not args.quick)
    m = d.manifest
    print(
        f"{args.dir}: {m['scenario']['name']}, seed {m['seed']}, {m['frames']} frames, "
        f"{len(m['files'])} files verified" + (" (sizes only)" if args.quick else " (sha256)")
    )
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="uavbench", description="Rendered UAV photogrammetry and navigation benchmarks")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render", help="render a scenario into a dataset folder (resumable)")
    r.add_argument("scenario", help="a scenario name (see 'uavbench scenarios') or a TOML file")
    r.add_argument("--out", required=True, help="dataset folder")
    r.add_argument("--frames", help="only frames A:B (half-open, 0-based)")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--workers", type=int, help="render processes (default: one per core)")
    r.set_defaults(func=_cmd_render)
    m = sub.add_parser("match", help="tie points and landmark detections of a rendered dataset")
    m.add_argument("dir", help="a dataset folder made by 'uavbench render'")
    m.add_argument("--detector", choices=["sift", "orb", "akaze"])
    m.add_argument("--max-features", type=int, dest="max_features", help="features per image (default 4000)")
    m.add_argument("--cap", type=int, help="at most this many tie points per image, evenly spread")
    m.add_argument("--workers", type=int)
    m.set_defaults(func=_cmd_match)
    s = sub.add_parser("scenarios", help="list the named scenarios")
    s.set_defaults(func=_cmd_scenarios)
    i = sub.add_parser("info", help="validate a dataset folder and summarise it")
    i.add_argument("dir")
    i.add_argument("--quick", action="store_true", help="check sizes, not sha256")
    i.set_defaults(func=_cmd_info)
    args = p.parse_args(argv)
    from scenegen.errors import UavBenchError

    try:
        return args.func(args)
    except (UavBenchError, ValueError) as e:
        print(f"uavbench: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("uavbench: interrupted; run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
