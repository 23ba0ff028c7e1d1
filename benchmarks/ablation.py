"""``uavbench ablate SCENARIO --out DIR``: what each physical effect costs the estimators.

Runs the whole pipeline (``uavbench run``) once per row: the ``clean`` look, then each
effect of the preset alone on top of the clean look (:func:`scenegen.realism.effect_alone`),
then the whole preset, then (``--without``) the whole preset with one effect switched off
(:func:`scenegen.realism.effect_removed`: what the look loses without it; ``noise`` takes
away the sensor's noise terms alone, its exposure kept). Every row is its
own run folder ``DIR/rows/NAME/`` (resumable; a finished row is kept) made from a scenario
file ``DIR/rows/NAME.toml`` that extends the given scenario with a ``[realism]`` table and
the world's tables, all of a row's look given (a scenario's own ``[realism]`` overrides do
not leak into a row); the rows share one tile-texture cache (``DIR/tiles/``, a folder per
world). Writes ``DIR/ablation.json`` and
``DIR/ablation.md``: per row, features and tie points per image, the tie points' true error
(median, p95) and residual under the true poses (median, mean), the true-outlier fraction,
the true outliers by cause (``matching.causes``), the residual of the static tracks (a moving
world), the landmark corner error, the AT mode-a RMSE after adjustment and the estimated image
sigma (strips), or the with-DOP position RMSE (figure-eight), and the render time per frame.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from scenegen import realism, scenario
from scenegen.errors import DatasetError
from scenegen.io import dataset as ds
from scenegen.io import ownership
from scenegen.io.records import NUM, read_json

from .run import run
from .summaries import read_summary

COLUMNS = [  # (metric key in report.json, label, format)
    ("match.features_per_image_median", "features / image", "{:.0f}"),
    ("match.tiepoints_per_image_median", "tie points / image", "{:.0f}"),
    ("match.true_error_median_px", "true error median (px)", "{:.3f}"),
    ("match.true_error_p95_px", "true error p95 (px)", "{:.3f}"),
    ("match.true_pose_residual_median_px", "residual at true poses, median (px)", "{:.3f}"),
    ("match.true_pose_residual_mean_px", "residual at true poses, mean (px)", "{:.3f}"),
    ("match.true_outlier_fraction", "true outliers (%)", "{:.2%}"),
    ("match.outliers_by_cause", "true outliers: moving / water / repetitive / other", "{}"),
    ("match.static_residual_median_px", "static tracks: residual median (px)", "{:.3f}"),
    ("match.static_residual_mean_px", "static tracks: residual mean (px)", "{:.3f}"),
    ("landmarks.corner_error_median_px", "landmark corner error median (px)", "{:.3f}"),
    ("at.a.after.X.rmse", "AT X (m)", "{:.3f}"),
    ("at.a.after.Y.rmse", "AT Y (m)", "{:.3f}"),
    ("at.a.after.Z.rmse", "AT Z (m)", "{:.3f}"),
    ("at.a.after.omega.rmse", "AT omega (deg)", "{:.3f}"),
    ("at.a.after.GP_Z.rmse", "AT ground Z (m)", "{:.3f}"),
    ("at.a.sigma_image_estimated_px", "AT image sigma (px)", "{:.3f}"),
    ("nav.with_dop.position_rmse", "nav with DOP position RMSE (m)", "{:.3f}"),
    ("render.seconds_per_frame", "render (s / frame)", "{:.2f}"),
]


def _toml_value(v) -> str:
    return json.dumps(v)  # TOML's strings, numbers and booleans read the same


def row_file(base: str, tables: dict, seeds: int) -> str:
    """A scenario file extending ``base`` with one row's ``[realism]`` and ``[light]`` tables."""
    src = os.path.realpath(base) if Path(base).suffix == ".toml" else base
    lines = [f"extends = {_toml_value(src)}"]
    for name, table in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    lines += ["[run]", f"seeds = {int(seeds)}", 'at_modes = ["a"]']
    return "\n".join(lines) + "\n"


def rows_for(preset: str, effects: list[str] | None = None, without: list[str] = ()) -> list[tuple[str, dict]]:
    """The rows ``(name, tables)``: clean, each of ``effects`` alone (default: every effect;
    ``[]``: none), the whole preset, then the preset without each of ``without``
    (``"PRESET-without-EFFECT"``)."""
    names = list(realism.EFFECTS) if effects is None else effects
    for flag, given, known in (
        ("--effects", names, list(realism.EFFECTS)),
        ("--without", without, list(realism.EFFECTS) + list(realism.PARTS)),
    ):
        for e in given:
            if e not in known:
                raise ValueError(f"{flag}: {e!r} is not one of {', '.join(known)}")
    if preset not in realism.PRESET_NAMES or preset == "clean":
        raise ValueError(f"--preset: expected survey or hard, got {preset!r}")
    return (
        [("clean", realism.look_tables("clean"))]
        + [(e, realism.effect_alone(preset, e)) for e in names]
        + [(preset, realism.look_tables(preset))]
        + [(f"{preset}-without-{e}", realism.effect_removed(preset, e)) for e in without]
    )


def ablate(name_or_path: str, out, preset: str = "survey", effects=None, seeds: int = 1, workers=None,
           progress=None, without=()) -> dict:  # fmt: skip
    """Run every row (module docstring) into ``out``; returns the table (also written)."""
    say = progress or (lambda m: None)
    scenario.load(name_or_path)  # refused here, before any row starts
    root = Path(out)
    rows = rows_for(preset, effects, list(without))
    table = []
    res = {"format": "uavbench-ablation", "scenario": name_or_path, "preset": preset, "seeds": seeds,
           "rows_planned": [n for n, _ in rows], "rows": table}  # fmt: skip
    if not ownership.claim(root, "ablation"):  # new or empty (an ablation's folder resumes): never someone's
        _write(root, res)  # the record first: the folder is ours from now on (a killed first row resumes)
    for name, real in rows:
        f = root / "rows" / f"{name}.toml"
        ds.atomic_write_text(f, row_file(name_or_path, real, seeds))
        say(f"ablate: row {name}")
        # the rows of one world (the clean look and every camera effect) share its tile textures
        rep = run(str(f), root / "rows" / name, workers=workers, progress=say, tile_cache=root / "tiles")
        m = {k: v["value"] for k, v in rep["metrics"].items() if isinstance(v, dict) and "value" in v}
        summary = root / "rows" / name / "matching" / "summary.json"
        s = read_summary(summary, "matching", missing=None)
        if s is not None:
            if "features_per_image" in s:
                m["match.features_per_image_median"] = s["features_per_image"]["median"]
            if "true_outliers_by_cause" in s:
                c = s["true_outliers_by_cause"]
                m["match.outliers_by_cause"] = " / ".join(str(c[k]) for k in ("moving", "water", "repetitive", "other"))
            r = (s.get("static") or {}).get("true_pose_residual_px")
            if r:  # the tracks with no observation on a moving thing (a world with masks)
                m["match.static_residual_median_px"] = r["median"]
                m["match.static_residual_mean_px"] = r["mean_inliers"]
        m["render.seconds_per_frame"] = _render_time(root / "rows", name, rep)
        table.append({"row": name, "realism": real, "metrics": m})
        # the table so far, after every row: a long ablation stopped part-way keeps its finished rows
        _write(root, res)
    return res


def _write(root: Path, res: dict) -> None:
    ds.atomic_write_text(root / "ablation.json", ds.json_text(res))
    ds.atomic_write_text(root / "ablation.md", markdown(res))


def _render_time(rows: Path, name: str, rep: dict) -> float | None:
    """Seconds per frame of the row's render: measured by this run, or kept from the run that
    rendered it (``rows/NAME.render.json``, written when a run renders); None if neither."""
    rt = rep["timing"]["render"]
    f = rows / f"{name}.render.json"
    if not rt["reused"]:
        frames = read_json(rows / name / "manifest.json", {"frames": int})["frames"]
        rec = {"seconds_per_frame": rt["wall_s"] / frames, "wall_s": rt["wall_s"], "frames": frames}
        ds.atomic_write_text(f, ds.json_text(rec))
        return rec["seconds_per_frame"]
    try:
        return float(read_json(f, {"seconds_per_frame": NUM})["seconds_per_frame"])
    except DatasetError:
        return None  # not kept, or damaged: the time is unknown, not made up


def markdown(res: dict) -> str:
    cols = [c for c in COLUMNS if any(r["metrics"].get(c[0]) is not None for r in res["rows"])]
    planned = res.get("rows_planned") or [r["row"] for r in res["rows"]]
    out = [
        f"# Ablation: {res['scenario']}, preset {res['preset']}",
        "",
    ]
    if len(res["rows"]) < len(planned):
        left = ", ".join(planned[len(res["rows"]) :])
        out += [f"**{len(res['rows'])} of {len(planned)} rows** so far (still to run: {left}).", ""]
    out += [
        "Each row: the clean look with one effect of the preset switched on (its parameters as in the "
        "preset), then the whole preset, then (rows PRESET-without-EFFECT) the whole preset with that one "
        "effect as the clean look has it (noise: the sensor's noise terms alone taken away, its exposure kept). "
        "Render time from the run that rendered the row (— if unknown); "
        "the rows share the tile textures of their world, so only the first row of a world pays for them.",
        "",
        "| row | " + " | ".join(c[1] for c in cols) + " |",
        "| --- |" + " --- |" * len(cols),
    ]
    for r in res["rows"]:
        cells = []
        for key, _, fmt in cols:
            v = r["metrics"].get(key)
            cells.append("—" if v is None else fmt.format(v))
        out.append(f"| {r['row']} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
