"""Each stage's throughput of one ``uavbench run``, so anyone can reproduce the figures.

    python -m benchmarks.perf.stages SCENARIO --out DIR [--workers N]
    python -m benchmarks.perf.stages --report DIR

Runs the scenario through ``uavbench run`` into ``DIR`` (a new folder measures it from scratch;
a kept folder reuses what is still valid and the table says "kept" for that stage), then prints
per stage the wall time, the peak memory of its process tree (``DIR/report.json``) and its
throughput: render frames/s and s per frame, matching s per image with its parts (features and
landmarks, pairs, tracks and their truth, writing; ``matching/summary.json``) and s per pair, the
estimator's s per adjustment (AT: draws x modes) or per draw (navigation), and the report; with
the machine's load average before and after. ``--report DIR`` prints the same for a finished run
without running anything. Writes ``DIR/stages.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from scenegen.errors import DatasetError
from scenegen.io.records import read_json


def _json(path: Path) -> dict | None:
    try:
        return read_json(path, dict, missing=None)
    except DatasetError:
        return None


def stages(root) -> dict:
    """The per-stage figures of the finished run in ``root`` (module docstring)."""
    root = Path(root)
    rep = _json(root / "report.json")
    if rep is None:
        raise SystemExit(f"stages: {root / 'report.json'}: no report (run the scenario first)")
    frames = (_json(root / "manifest.json") or {}).get("frames")
    summ = _json(root / "matching" / "summary.json") or {}
    timing = rep["timing"]
    est = rep.get("estimator", "at")
    seeds = int(rep.get("seeds", 1))
    modes = sorted({k.split(".")[1] for k in rep.get("metrics", {}) if k.startswith("at.")} & {"a", "b"})
    out = {"dataset": str(root), "scenario": rep.get("scenario"), "frames": frames, "stages": {}}

    def row(stage, unit_of_work, count):
        t = timing.get(stage)
        if t is None:
            return
        r = {"wall_s": t["wall_s"], "peak_rss_mb": t.get("peak_rss_mb"), "kept": bool(t.get("reused"))}
        if count and not r["kept"]:
            r[f"s_per_{unit_of_work}"] = t["wall_s"] / count
            r[f"{unit_of_work}s_per_s"] = count / t["wall_s"] if t["wall_s"] > 0 else None
        out["stages"][stage] = r

    row("render", "frame", frames)
    row("match", "image", summ.get("images") or frames)
    m = out["stages"].get("match")
    if m and not m["kept"]:
        parts = summ.get("wall_s") or {}
        n = summ.get("images") or frames or 0
        m["parts_s_per_image"] = {k: v / n for k, v in parts.items() if isinstance(v, (int, float)) and n}
        if summ.get("pairs"):
            m["s_per_pair"] = parts.get("pairs", 0.0) / summ["pairs"]
            m["pairs"] = summ["pairs"]
    if est == "at":
        row("at", "adjustment", seeds * max(len(modes), 1))
    else:
        row("nav", "draw", seeds)
    row("report", "report", None)
    out["total_wall_s"] = sum(s["wall_s"] for s in out["stages"].values())
    return out


def text(s: dict) -> str:
    lines = [f"{s['scenario']} in {s['dataset']} ({s['frames']} frames)"]
    for name, r in s["stages"].items():
        mem = f"{r['peak_rss_mb'] / 1024:.1f} GB" if r.get("peak_rss_mb") else "?"
        head = f"  {name:7s} {r['wall_s']:9.1f} s  peak {mem:>7s}"
        if r["kept"]:
            lines.append(head + "  (kept from an earlier run: not a measurement)")
            continue
        rate = [
            f"{k.replace('_', ' ')} {v:.3g}" for k, v in r.items() if k.startswith("s_per_") or k.endswith("s_per_s")
        ]
        lines.append((head + "  " + ", ".join(rate)).rstrip())
        if r.get("parts_s_per_image"):
            lines.append(
                "          per image: " + ", ".join(f"{k} {v:.2f} s" for k, v in r["parts_s_per_image"].items())
            )
    lines.append(f"  total   {s['total_wall_s']:9.1f} s")
    if "load_before" in s:
        lines.append(f"  load average before {s['load_before']}, after {s['load_after']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", help="a scenario name or file to run")
    ap.add_argument("--out", help="the run folder (new: from scratch)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--report", metavar="DIR", help="only print the figures of a finished run")
    a = ap.parse_args(argv)
    if a.report:
        root, load = Path(a.report), None
    else:
        if not a.scenario or not a.out:
            ap.error("give SCENARIO --out DIR, or --report DIR")
        from benchmarks.run import run

        load = os.getloadavg()
        run(a.scenario, a.out, workers=a.workers, progress=lambda m: print(m, file=sys.stderr, flush=True))
        root = Path(a.out)
    s = stages(root)
    if load is not None:
        s["load_before"], s["load_after"] = [round(x, 2) for x in load], [round(x, 2) for x in os.getloadavg()]
    (root / "stages.json").write_text(json.dumps(s, indent=1))
    print(text(s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
