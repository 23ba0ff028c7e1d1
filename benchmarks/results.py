"""The stages' results as typed objects (as evo's ``Result``): each is made from a summary its
stage returned or :func:`benchmarks.summaries.read_summary` checked, holds what a reader takes
from it, and prints its own rows (:meth:`lines`). The command line prints these; it digs no keys.

- :class:`Scores`: one estimate's RMSE per axis, and :func:`rmse_rows`, the one table of EO and
  ground-point RMSEs that the AT, COLMAP and the peers print side by side;
- :class:`MatchingRun` and :class:`LandmarksRun`: ``matching/summary.json`` and
  ``matching/landmarks_summary.json``;
- :class:`ATRun` (modes of :class:`ATMode`, draw 0 an :class:`ATDraw`): ``at/summary.json``;
- :class:`NavRun`: ``nav/summary.json``;
- :class:`RunReport`: ``report.json`` of ``uavbench run`` (the stages' timings and the gates).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

EO_POSITION = ("X", "Y", "Z")
EO_ATTITUDE = ("omega", "phi", "kappa")
GROUND = ("GP_X", "GP_Y", "GP_Z")
# the rows of an AT score table: label, axes
ROWS = (("EO X Y Z (m)", EO_POSITION), ("EO omega phi kappa (deg)", EO_ATTITUDE), ("GP X Y Z (m)", GROUND))


@dataclass(frozen=True)
class Scores:
    """One estimate's RMSE per axis (m for positions and ground points, deg for angles)."""

    rmse: Mapping[str, float]

    @classmethod
    def of(cls, row: Mapping) -> Scores:
        """From a table of statistics per axis (``{axis: {"rmse": ...}}``), or from a peer's row
        holding such tables under ``eo`` and ``gp``."""
        tables = [row[p] for p in ("eo", "gp") if p in row] or [row]
        return cls({a: float(st["rmse"]) for t in tables for a, st in t.items()})

    def cells(self, axes, fmt: str = "8.3f") -> str:
        return " ".join(f"{self.rmse[a]:{fmt}}" for a in axes)


def rmse_rows(columns: list[tuple[str, Scores | None]], rows=ROWS, width: int = 26) -> list[str]:
    """One line per ``(label, axes)`` of ``rows``: each column's name and its RMSE of the axes;
    a column without scores (None) is left out."""
    cols = [(name, s) for name, s in columns if s is not None]
    return [f"  {label:{width}s} " + "   ".join(f"{name} {s.cells(axes)}" for name, s in cols) for label, axes in rows]


@dataclass(frozen=True)
class LandmarksRun:
    """The marker detections' summary (``uavbench match --landmarks-only``)."""

    images: int
    detections: int
    markers_per_image_median: float
    corner_error_median_px: float | None

    @classmethod
    def of(cls, s: Mapping) -> LandmarksRun:
        return cls(
            s["images"],
            s["landmark_detections"],
            s["markers_per_image"]["median"],
            s["landmark_corner_error_px"]["median"],
        )

    def lines(self, where: str) -> list[str]:
        return [
            f"landmarks: {where}  ({self.detections} detections in {self.images} images, markers per image "
            f"median {self.markers_per_image_median:.0f}, corner error median {self.corner_error_median_px} px)"
        ]


@dataclass(frozen=True)
class MatchingRun:
    """The matching stage's summary: pairs, tracks, and the tie points' true image errors."""

    images: int
    pairs: int
    pairs_verified: int
    cross_strip_pairs: int
    tracks: int
    observations: int
    tiepoints_per_image_median: float
    cross_strip_tracks: int
    true_error_median_px: float
    true_error_rms_px: float
    true_outlier_fraction: float
    true_outlier_threshold_px: float
    landmark_detections: int
    corner_error_median_px: float | None

    @classmethod
    def of(cls, s: Mapping) -> MatchingRun:
        e = s["true_error_px"]
        return cls(
            s["images"], s["pairs"], s["pairs_verified"], s["cross_strip_pairs"], s["tracks"], s["observations"],
            s["tiepoints_per_image"]["median"], s["cross_strip_tracks"], e["median"], e["rms"],
            s["true_outlier_fraction"], s["true_outlier_threshold_px"], s["landmark_detections"],
            s["landmark_corner_error_px"]["median"],
        )  # fmt: skip

    def lines(self, where: str) -> list[str]:
        return [
            f"matching: {where}  ({self.images} images, {self.pairs_verified}/{self.pairs} pairs verified, "
            f"{self.cross_strip_pairs} across strips)",
            f"  tracks {self.tracks}, observations {self.observations}, tie points per image "
            f"{self.tiepoints_per_image_median:.0f} (median), cross-strip tracks {self.cross_strip_tracks}",
            f"  true image error: median {self.true_error_median_px:.3f} px, RMS {self.true_error_rms_px:.3f} px; "
            f"true outliers {100 * self.true_outlier_fraction:.2f} % (> {self.true_outlier_threshold_px} px)",
            f"  landmark detections {self.landmark_detections}, corner error median {self.corner_error_median_px} px",
        ]


@dataclass(frozen=True)
class Unknown:
    """One of the rig's calibrated unknowns: estimate, posterior sigma and error against the truth."""

    name: str
    estimate: float
    sigma: float
    unit: str
    truth: float
    error: float

    def line(self) -> str:
        return (
            f"  {self.name:4s} {self.estimate:+10.4g} +- {self.sigma:.3g} {self.unit:3s} (truth {self.truth:+.4g}, "
            f"error {self.error / self.sigma:+.1f} sigma)"
        )


@dataclass(frozen=True)
class ATDraw:
    """One adjustment's scores: before (direct georeferencing) and after the AT."""

    images: int
    ground_points: int
    before: Scores
    after: Scores
    dome_before_m: float | None = None
    dome_after_m: float | None = None
    time_offset_s: float | None = None
    time_offset_sigma_s: float | None = None
    rolling_shutter_correction_rms_px: float | None = None
    unknowns: tuple[Unknown, ...] = ()
    warnings: tuple[str, ...] = ()

    @classmethod
    def of(cls, r: Mapping) -> ATDraw:
        dm, mo, cal = r.get("dome_m") or {}, r.get("motion") or {}, r.get("calibration") or {}
        unknowns = tuple(
            Unknown(n, u["estimate"], u["sigma"], u["unit"], u["truth"], u["error"])
            for n, u in cal.get("unknowns", {}).items()
        )
        return cls(
            r["counts"]["images"], r["counts"]["ground_points"], Scores.of(r["before"]), Scores.of(r["after"]),
            dm.get("before"), dm.get("after"), mo.get("time_offset_s"), mo.get("time_offset_sigma_s"),
            mo.get("rolling_shutter_correction_rms_px"), unknowns, tuple(cal.get("warnings", ())),
        )  # fmt: skip

    def lines(self) -> list[str]:
        out = []
        for axes, unit in ((EO_POSITION, "m"), (EO_ATTITUDE, "deg"), (GROUND, "m")):
            out.append(
                f"  {' '.join(axes):18s} RMSE before {self.before.cells(axes)}  after "
                f"{self.after.cells(axes, '7.3f')} {unit}"
            )
        if self.dome_after_m is not None:
            out.append(
                f"  ground heights' dome (centre less edges) before {self.dome_before_m:+.3f} "
                f"after {self.dome_after_m:+.3f} m"
            )
        if self.time_offset_s is not None:
            out.append(
                f"  time offset {1e3 * self.time_offset_s:.2f} ms +- {1e3 * self.time_offset_sigma_s:.2f} ms (1 sigma)"
            )
        if self.rolling_shutter_correction_rms_px:
            out.append(
                f"  rolling shutter: observations corrected by {self.rolling_shutter_correction_rms_px:.2f} px RMS"
            )
        out += [u.line() for u in self.unknowns]
        out += [f"  warning: {w}" for w in self.warnings]
        return out


@dataclass(frozen=True)
class ATMode:
    """One AT mode: draw 0's scores and the Monte-Carlo ratio of empirical to posterior sigma."""

    mode: str
    seed0: ATDraw
    seeds: int
    sigma_ratio: Mapping[str, float]  # per group of unknowns (EO position, EO attitude, ground points)

    def lines(self) -> list[str]:
        out = [f"AT mode {self.mode}: {self.seed0.images} images, {self.seed0.ground_points} points"]
        out += self.seed0.lines()
        if self.sigma_ratio:
            out.append(
                f"  empirical / posterior sigma over {self.seeds} seed(s): "
                + ", ".join(f"{g} {v:.2f}" for g, v in self.sigma_ratio.items())
            )
        return out


@dataclass(frozen=True)
class ATRun:
    """The AT stage's result (``at/summary.json``)."""

    modes: tuple[ATMode, ...]
    wall_s: float | None = None  # the stage's time (s), when this run made it

    @classmethod
    def of(cls, s: Mapping) -> ATRun:
        return cls(
            tuple(
                ATMode(
                    mode,
                    ATDraw.of(r["seed0"]),
                    r["monte_carlo"]["seeds"],
                    dict(r["monte_carlo"]["empirical_over_posterior_groups"]),
                )  # fmt: skip
                for mode, r in s["modes"].items()
            ),
            s.get("wall_s"),
        )

    def lines(self) -> list[str]:
        return [line for m in self.modes for line in m.lines()]


@dataclass(frozen=True)
class TimeOffset:
    """A filter run's estimate of the camera-IMU time offset, seed by seed (ms)."""

    run: str
    estimate_ms: tuple[float, ...]
    sigma_ms: tuple[float, ...]
    truth_ms: float

    def line(self) -> str:
        err = np.array(self.estimate_ms) - self.truth_ms
        return (
            f"Camera-IMU time offset ({self.run.replace('_', ' ')}): {self.estimate_ms[0]:.2f} +- "
            f"{self.sigma_ms[0]:.2f} ms against the true {self.truth_ms:.2f} ms (the stamps to the exposures); "
            f"error over {len(err)} seed(s): mean {err.mean():+.2f} ms, RMS {np.sqrt(np.mean(err**2)):.2f} ms."
        )


def time_offsets(s: Mapping) -> tuple[TimeOffset, ...]:
    """The filter runs of a navigation summary that estimated the camera-IMU time offset."""
    truth = s.get("time_offset_truth_ms")
    if truth is None:
        return ()
    return tuple(
        TimeOffset(name, tuple(m["time_offset_ms_over_seeds"]), tuple(m["time_offset_sigma_ms_over_seeds"]), truth)
        for name, m in s["modes"].items()
        if "time_offset_ms_over_seeds" in m
    )


@dataclass(frozen=True)
class NavRun:
    """The navigation stage's result (``nav/summary.json``)."""

    scenario: str | None
    images: int
    with_fix: int
    axes: tuple[str, ...]
    stats: Mapping[str, Mapping[str, Mapping[str, float]]]  # run -> axis -> mean, variance
    dop_seeds: int
    mean_rmse_with_dop_m: float
    mean_rmse_without_dop_m: float
    time_offsets: tuple[TimeOffset, ...] = ()
    wall_s: float | None = None  # the stage's time (s), when this run made it

    @classmethod
    def of(cls, s: Mapping) -> NavRun:
        b = s["with_dop_better_in_position"]
        stats = {name: m["seed0"]["stats"] for name, m in s["modes"].items()}
        axes = tuple(next(iter(stats.values()), {}))
        return cls(
            s["scenario"], s["epochs"]["images"], s["epochs"]["with_fix"], axes, stats,
            b["of"], b["mean_rmse_with_m"], b["mean_rmse_without_m"], time_offsets(s), s.get("wall_s"),
        )  # fmt: skip

    def lines(self) -> list[str]:
        out = [
            f"navigation: {self.scenario}, {self.images} images ({self.with_fix} with a vision fix)",
            f"  {'run':12s} {'':9s} " + " ".join(f"{a:>9s}" for a in self.axes),
        ]
        for name, st in self.stats.items():
            for stat in ("mean", "variance"):
                out.append(f"  {name:12s} {stat:9s} " + " ".join(f"{st[a][stat]:9.3g}" for a in self.axes))
        out.append(
            f"  position RMSE over {self.dop_seeds} seed(s): with DOP {self.mean_rmse_with_dop_m:.3f} m, "
            f"without {self.mean_rmse_without_dop_m:.3f} m"
        )
        return out + ["  " + t.line() for t in self.time_offsets]


@dataclass(frozen=True)
class StageTime:
    stage: str
    wall_s: float
    peak_rss_mb: float
    reused: bool


@dataclass(frozen=True)
class RunReport:
    """What ``uavbench run`` prints of its ``report.json``: the estimator, the stages' times and
    the gates."""

    estimator: str
    stages: tuple[StageTime, ...]
    gates_passed: int
    gates: int
    outside: tuple[str, ...]
    plots: int

    @classmethod
    def of(cls, rep: Mapping) -> RunReport:
        bad = tuple(g["metric"] for g in rep["gates"] if not g["passed"])
        stages = tuple(StageTime(n, t["wall_s"], t["peak_rss_mb"], t["reused"]) for n, t in rep["timing"].items())
        return cls(rep["estimator"], stages, len(rep["gates"]) - len(bad), len(rep["gates"]), bad, len(rep["plots"]))

    def lines(self, where: str) -> list[str]:
        out = ["  stage      wall (s)  peak memory (MB)"]
        out += [
            f"  {t.stage:9s} {t.wall_s:9.1f} {t.peak_rss_mb:12.0f}{'  (kept)' if t.reused else ''}" for t in self.stages
        ]
        if self.gates:
            out.append(
                f"gates: {self.gates_passed} of {self.gates} inside their bands"
                + (f"; outside: {', '.join(self.outside)}" if self.outside else "")
            )
        out.append(f"report: {where}/report.md, report.json, plots/ ({self.plots} PNG)")
        return out


@dataclass(frozen=True)
class SameCost:
    """A peer's optimum of our own cost: its largest difference to ours."""

    eo_position_m: float
    eo_angle_deg: float
    ground_m: float

    @classmethod
    def of(cls, same_cost: Mapping | None) -> SameCost | None:
        if same_cost is None:
            return None
        d = same_cost["largest_difference_to_ours"]
        return cls(d["eo_position_m"], d["eo_angle_deg"], d["ground_m"])

    def line(self, what: str) -> str:
        return (
            f"  same cost as {what} within {self.eo_position_m * 1e3:.4f} mm, {self.eo_angle_deg * 3600:.5f} arcsec "
            f"(EO) and {self.ground_m * 1e3:.4f} mm (ground) of ours"
        )


@dataclass(frozen=True)
class PeerATRun:
    """A peer adjustment's summary (GTSAM, Theia, COLMAP's bundle adjuster) beside ours."""

    peer: Scores
    ours: Scores
    same_cost: SameCost | None
    positions_only: Scores | None = None  # ours with the positions' prior only (COLMAP's bundle adjuster)
    positions_only_failed: str | None = None

    @classmethod
    def of(cls, s: Mapping) -> PeerATRun:
        pos = s.get("ours_positions_only")
        failed = pos.get("failed") if pos else None
        return cls(
            Scores.of(s["peer"]),
            Scores.of(s["ours"]),
            SameCost.of(s.get("same_cost")),
            Scores.of(pos) if pos and failed is None else None,
            failed,
        )

    def lines(self, label: str) -> list[str]:
        cols = [(label, self.peer), ("ours, positions only", self.positions_only), ("ours", self.ours)]
        out = rmse_rows(cols)
        if self.same_cost is not None:
            ours = "our positions-only last round" if self.positions_only is not None else "our last round"
            out.append(self.same_cost.line(f"{ours}: {label}'s optimum"))
        elif self.positions_only_failed:
            out.append(f"  no same-cost comparison: {self.positions_only_failed}")
        return out


@dataclass(frozen=True)
class PeerNavRow:
    """One row of a peer filter's summary (pyins, GTSAM's navigation)."""

    label: str
    position_rmse_m: float
    attitude_rmse_deg: tuple[float, float, float]  # roll, pitch, yaw
    us_per_imu_sample: float

    def line(self) -> str:
        att = " ".join(f"{v:.4f}" for v in self.attitude_rmse_deg)
        return (
            f"  {self.label:36s} position RMSE {self.position_rmse_m:9.4f} m, attitude RMSE {att} deg, "
            f"{self.us_per_imu_sample:8.1f} us per IMU sample"
        )


def peer_nav_rows(s: Mapping, labels: Mapping[str, str]) -> list[PeerNavRow]:
    """The rows of a peer filter's summary, in the order of ``labels`` (row key -> label)."""
    return [
        PeerNavRow(
            label,
            s["rows"][key]["position_rmse_m"],
            tuple(s["rows"][key]["stats"][a]["rmse"] for a in ("roll", "pitch", "yaw")),
            s["rows"][key]["us_per_imu_sample"],
        )
        for key, label in labels.items()
    ]


@dataclass(frozen=True)
class ColmapRun:
    """COLMAP's reconstruction, scored with no alignment, beside ours or its side channel."""

    version: str
    registered: int
    total: int
    points: int | None
    wall_s: float
    scores: Scores
    ours: Scores | None = None  # our AT on the same observations (COLMAP on our matches)
    side_channel: Scores | None = None  # COLMAP told the camera and the geotags (from the images alone)

    @classmethod
    def of(cls, s: Mapping) -> ColmapRun:
        a = s["scores"]["none"]
        side = (s.get("side_channel") or {}).get("none")
        return cls(
            s["colmap"], a["images_registered"], a["images_total"], a.get("points"), s["wall_s"]["total"],
            Scores.of(a), Scores.of(s["ours"]) if s.get("ours") else None, Scores.of(side) if side else None,
        )  # fmt: skip

    def head(self, how: str = "") -> str:
        pts = "" if self.points is None else f"{self.points} points, "
        return (
            f"COLMAP {self.version}{how}: {self.registered} of {self.total} images registered, {pts}{self.wall_s:.1f} s"
        )


@dataclass(frozen=True)
class FileScore:
    """A pipeline's poses scored against the truth (``uavbench score --colmap / --opk / --tum``)."""

    input: str
    registered: int
    total: int
    alignment: str
    scores: Scores
    points_with_truth: int

    @classmethod
    def of(cls, s: Mapping) -> FileScore:
        points = s.get("points_with_truth") or 0
        return cls(s["input"], s["images_registered"], s["images_total"], s["alignment"],
                   Scores.of({"eo": s["eo"], **({"gp": s["gp"]} if points else {})}), points)  # fmt: skip

    def lines(self) -> list[str]:
        out = [f"{self.input}: {self.registered} of {self.total} images, {self.alignment}"]
        for axes, unit in ((EO_POSITION, "m"), (EO_ATTITUDE, "deg")):
            out.append(f"  EO {' '.join(axes):16s} RMSE {self.scores.cells(axes)} {unit}")
        if self.points_with_truth:
            out.append(f"  GP X Y Z{'':9s} RMSE {self.scores.cells(GROUND)} m ({self.points_with_truth} points)")
        return out


@dataclass(frozen=True)
class TrajectoryScore:
    """A body trajectory (TUM) scored against the truth: statistics per navigation axis."""

    input: str
    epochs: int
    epochs_total: int
    stats: Mapping[str, Mapping[str, float]]  # axis -> mean, variance, rmse
    position_rmse_m: float

    @classmethod
    def of(cls, s: Mapping) -> TrajectoryScore:
        return cls(s["input"], s["epochs"], s["epochs_total"], s["navigation"], s["position_rmse_m"])

    def lines(self) -> list[str]:
        out = [
            f"{self.input}: {self.epochs} of {self.epochs_total} poses matched to the truth, absolute",
            f"  {'':9s} " + " ".join(f"{a:>9s}" for a in self.stats),
        ]
        for stat in ("mean", "variance", "rmse"):
            out.append(f"  {stat:9s} " + " ".join(f"{v[stat]:9.3g}" for v in self.stats.values()))
        return out + [f"  position RMSE {self.position_rmse_m:.3f} m"]


@dataclass(frozen=True)
class EvoRow:
    """One estimate scored by evo beside our own figures (``uavbench peer evo``)."""

    estimate: str
    evo_translation_rmse_m: float
    ours_translation_rmse_m: float
    relative_difference: float
    evo_rotation_rmse_deg: float
    ours_rotation_rmse_deg: float

    @classmethod
    def of(cls, r: Mapping) -> EvoRow:
        e, o = r["evo"], r["ours"]
        return cls(r["estimate"], e["translation_m"]["rmse"], o["translation_rmse_m"],
                   r["translation_relative_difference"], e["rotation_deg"]["rmse"], o["rotation_rmse_deg"])  # fmt: skip

    def line(self) -> str:
        return (
            f"  {self.estimate:18s} translation RMSE evo {self.evo_translation_rmse_m:.6f} m, ours "
            f"{self.ours_translation_rmse_m:.6f} m ({self.relative_difference:+.1e}); rotation evo "
            f"{self.evo_rotation_rmse_deg:.5f} deg, ours {self.ours_rotation_rmse_deg:.5f} deg"
        )
