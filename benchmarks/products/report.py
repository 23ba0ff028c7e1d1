"""The product scores' report: ``report.md`` (tables), ``report.json`` (the scores and their
``metrics``, the shape :mod:`benchmarks.gates` checks), ``dsm_error.png`` and ``ortho_shift.png``,
in a folder of its own (``uavbench score DIR --dsm ... --out FOLDER``; its record is
``product_score.json``)."""

from __future__ import annotations

from pathlib import Path

from scenegen.io import dataset as ds
from scenegen.io.ownership import PRODUCT_SCORE_RECORD, claim
from scenegen.products.truth import FOLDER, RECORD

from .dsm import DsmScore, error_map
from .ortho import OrthoScore, shift_plot
from .points import PointScore

FORMAT = "uavbench-product-score"
TRUTH_RECORD = f"{FOLDER}/{RECORD}"
REPORT_SCHEMA = {"format": str, "dataset": str, "inputs": {"*": str}, "metrics": {"*": {"value": float, "unit": str}}}


def gate(folder, gates: list) -> list:
    """The product gates (metrics named ``products.*``) of ``gates`` checked against the product
    score in ``folder``, refused when the files it scored, or the truth, have changed since."""
    from benchmarks import gates as gates_mod
    from scenegen.errors import UavBenchError
    from scenegen.io.records import read_json

    p = Path(folder) / "report.json"
    rep = read_json(p, REPORT_SCHEMA, error=UavBenchError)
    for path, sha in rep["inputs"].items():
        f = Path(rep["dataset"]) / TRUTH_RECORD if path == "truth" else Path(path)
        if not f.is_file() or ds.sha256_file(f) != sha:
            raise UavBenchError(f"{p}: made from {f}, which has changed since (or is gone); score it again")
    mine = [g for g in gates if g.metric.startswith(PREFIX)]
    if not mine:
        raise UavBenchError(f"{p}: the scenario has no gates on product metrics ({PREFIX}*) in its [gates]")
    return gates_mod.check(rep["metrics"], mine)


PREFIX = "products."  # a scenario's [gates] on these apply to a product score, not to a run's report


def metrics(dsm: DsmScore | None, ortho: OrthoScore | None, points: PointScore | None) -> dict:
    """Name -> {value, unit}: what a scenario's ``[gates]`` may gate (``products.dsm_nmad_m``, ...)."""
    return {PREFIX + k: v for k, v in _metrics(dsm, ortho, points).items()}


def _metrics(dsm: DsmScore | None, ortho: OrthoScore | None, points: PointScore | None) -> dict:
    m: dict = {}
    if dsm is not None and dsm.overall.errors is not None:
        e = dsm.overall.errors
        m.update({
            "dsm_mean_m": e.mean_m, "dsm_rmse_m": e.rmse_m, "dsm_nmad_m": e.nmad_m, "dsm_le90_m": e.le90_m,
            "dsm_le95_m": e.le95_m, "dsm_std_m": e.std_m,
        })  # fmt: skip
        m = {k: {"value": v, "unit": "m"} for k, v in m.items()}
        m["dsm_completeness"] = {"value": dsm.overall.completeness, "unit": "1"}
    if ortho is not None:
        m["ortho_ce90_m"] = {"value": ortho.ce90_m, "unit": "m"}
        m["ortho_rmse_radial_m"] = {"value": ortho.rmse_radial_m, "unit": "m"}
    if points is not None:
        for t in points.tolerances:
            tag = t.label.replace(" ", "")
            m[f"points_f_{tag}"] = {"value": t.f_score, "unit": "1"}
            m[f"points_accuracy_{tag}"] = {"value": t.accuracy, "unit": "1"}
            m[f"points_completeness_{tag}"] = {"value": t.completeness, "unit": "1"}
    return m


def _cm(x) -> str:
    return "" if x is None else f"{100 * x:.1f}"


def markdown(root, dsm: DsmScore | None, ortho: OrthoScore | None, points: PointScore | None,
             title: str | None = None) -> str:  # fmt: skip
    out = [f"# Product scores{' of ' + title if title else ''} against the truth of {root}", ""]
    if dsm is not None:
        out += [f"## DSM: {dsm.input}", "",
                f"CRS {dsm.crs}, cell {dsm.gsd_m:g} m, heights {dsm.heights}; "
                "error = pipeline - truth (cm); offset removed = after subtracting the mean", "",
                "| group | cells | completeness % | mean | RMSE | NMAD | LE90 | LE95 | RMSE, offset removed | "
                "LE90, offset removed |",
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]  # fmt: skip
        for grp in (dsm.overall, *dsm.by_class, *dsm.by_land_cover):
            e = grp.errors
            kind = "" if grp is dsm.overall else ("class " if grp in dsm.by_class else "land cover ")
            if e is None:
                out.append(f"| {kind}{grp.name} | {grp.cells} | {100 * grp.completeness:.1f} | | | | | | | |")
                continue
            out.append(f"| {kind}{grp.name} | {grp.cells} | {100 * grp.completeness:.1f} | {_cm(e.mean_m)} | "
                       f"{_cm(e.rmse_m)} | {_cm(e.nmad_m)} | {_cm(e.le90_m)} | {_cm(e.le95_m)} | {_cm(e.std_m)} | "
                       f"{_cm(e.le90_offset_removed_m)} |")  # fmt: skip
        out += ["", "![DSM error](dsm_error.png)", ""]
    if ortho is not None:
        out += [f"## Orthophoto: {ortho.input}", "",
                f"{ortho.tiles_measured} of {ortho.tiles_total} tiles measured by phase correlation; mean shift "
                f"east {_cm(ortho.mean_shift_m[0])} cm, north {_cm(ortho.mean_shift_m[1])} cm; RMSE radial "
                f"{_cm(ortho.rmse_radial_m)} cm; CE90 {_cm(ortho.ce90_m)} cm ({ortho.ce90_m / ortho.gsd_m:.2f} "
                "truth cells)", "", "![shift vectors](ortho_shift.png)", ""]  # fmt: skip
    if points is not None:
        out += [f"## Point cloud: {points.input}", "",
                f"{points.points_scored} of {points.points} points over the block; {points.truth_points} truth "
                f"points; median distance to the true surface {_cm(points.median_distance_m)} cm", "",
                "| tolerance | accuracy % | completeness % | F-score % |", "| --- | ---: | ---: | ---: |"]  # fmt: skip
        for t in points.tolerances:
            out.append(f"| {t.label} ({100 * t.tolerance_m:.1f} cm) | {100 * t.accuracy:.1f} | "
                       f"{100 * t.completeness:.1f} | {100 * t.f_score:.1f} |")  # fmt: skip
        names = list(points.tolerances[0].by_class)
        out += ["", "By class (accuracy / completeness %):", "",
                "| tolerance | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]  # fmt: skip
        for t in points.tolerances:
            cells = [f"{_cm(a) or '-'} / {_cm(c) or '-'}" for a, c in t.by_class.values()]
            out.append(f"| {t.label} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) + "\n"


def write(folder, root, dsm: DsmScore | None, ortho: OrthoScore | None, points: PointScore | None,
          claim_folder: bool = True, title: str | None = None) -> list[str]:  # fmt: skip
    """Write the report into ``folder`` (a new or empty folder, or an earlier product score's;
    ``claim_folder=False``: a folder the caller owns, a peer's inside its dataset)."""
    folder = Path(folder)
    if claim_folder:
        claim(folder, "product score")
    folder.mkdir(parents=True, exist_ok=True)
    ds.atomic_write_text(folder / PRODUCT_SCORE_RECORD, ds.json_text({"format": FORMAT, "dataset": str(root)}))
    for stale in ("dsm_error.png", "ortho_shift.png"):
        if (folder / stale).exists():
            (folder / stale).unlink()
    made = []
    if dsm is not None:
        error_map(dsm, folder / "dsm_error.png")
        made.append("dsm_error.png")
    if ortho is not None:
        shift_plot(ortho, folder / "ortho_shift.png")
        made.append("ortho_shift.png")
    ds.atomic_write_text(folder / "report.md", markdown(root, dsm, ortho, points, title))
    scored = [x.input for x in (dsm, ortho, points) if x is not None]
    inputs = {"truth": ds.sha256_file(Path(root) / TRUTH_RECORD), **{p: ds.sha256_file(Path(p)) for p in scored}}
    body = {"format": FORMAT, "dataset": str(Path(root).resolve()), "inputs": inputs,
            "metrics": metrics(dsm, ortho, points),
            "dsm": dsm.to_dict() if dsm else None, "ortho": ortho.to_dict() if ortho else None,
            "points": points.to_dict() if points else None}  # fmt: skip
    ds.atomic_write_text(folder / "report.json", ds.json_text(body))
    return [*made, "report.md", "report.json"]
