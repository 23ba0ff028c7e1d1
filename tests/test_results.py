"""The typed results (benchmarks.results): what they print is what their summaries hold."""

import json

import pytest

from benchmarks import results
from benchmarks.summaries import NAV, read_summary
from scenegen.errors import DatasetError
from scenegen.io.records import check_json


def _at_summary(**draw_extra):
    def stats(v):
        return {"rmse": v, "mean": 0.0, "std": v, "min": 0.0, "max": v, "n": 3, "unit": "m"}

    axes = (*results.EO_POSITION, *results.EO_ATTITUDE, *results.GROUND)
    draw = {
        "before": {a: stats(1.0 + i) for i, a in enumerate(axes)},
        "after": {a: stats(0.01 * (i + 1)) for i, a in enumerate(axes)},
        "posterior_sigma_rms": {},
        "counts": {"images": 12, "ground_points": 345},
        **draw_extra,
    }
    mc = {"seeds": 2, "empirical_over_posterior_groups": {"EO position": 1.25}}
    return {"modes": {"a": {"seed0": draw, "monte_carlo": mc, "runs": [draw]}}}


def test_an_at_run_prints_its_summarys_numbers_row_by_row(tmp_path):
    cal = {
        "unknowns": {"c": {"estimate": 0.5, "sigma": 0.25, "unit": "px", "truth": 0.0, "error": 0.5}},
        "warnings": ["c and Z correlate at 0.97"],
    }
    s = _at_summary(dome_m={"before": 0.5, "after": -0.125}, calibration=cal)
    p = tmp_path / "at" / "summary.json"
    p.parent.mkdir()
    p.write_text(json.dumps(s))
    lines = results.ATRun.of(read_summary(p, "at")).lines()
    assert lines[0] == "AT mode a: 12 images, 345 points"
    assert lines[1] == "  X Y Z              RMSE before    1.000    2.000    3.000  after   0.010   0.020   0.030 m"
    assert lines[3].startswith("  GP_X GP_Y GP_Z") and lines[3].endswith("  after   0.070   0.080   0.090 m")
    assert lines[4] == "  ground heights' dome (centre less edges) before +0.500 after -0.125 m"
    assert lines[5] == "  c          +0.5 +- 0.25 px  (truth +0, error +2.0 sigma)"
    assert lines[6:] == [
        "  warning: c and Z correlate at 0.97",
        "  empirical / posterior sigma over 2 seed(s): EO position 1.25",
    ]


@pytest.mark.parametrize(
    "extra, field",
    [
        ({"dome_m": {"before": 0.5, "after": "high"}}, "dome_m.after"),
        ({"motion": {"time_offset_s": [1], "time_offset_sigma_s": 0.1, "rolling_shutter_correction_rms_px": None}},
         "motion.time_offset_s"),
        ({"calibration": {"unknowns": {"c": {"estimate": 1}}, "warnings": []}}, "calibration.unknowns.c.sigma"),
    ],
)  # fmt: skip
def test_an_at_summary_whose_printed_fields_are_misshapen_is_refused_naming_the_field(tmp_path, extra, field):
    p = tmp_path / "at" / "summary.json"
    p.parent.mkdir()
    p.write_text(json.dumps(_at_summary(**extra)))
    with pytest.raises(DatasetError, match=rf"summary\.json: field 'modes\.a\.seed0\.{field}'"):
        read_summary(p, "at")


def test_rmse_rows_lay_out_each_column_and_leave_out_one_without_scores():
    a = results.Scores({"X": 1.0, "Y": 2.0, "Z": 3.0})
    b = results.Scores({"X": 0.5, "Y": 0.25, "Z": 0.125})
    rows = (results.ROWS[0],)
    assert results.rmse_rows([("p", a), ("q", None), ("ours", b)], rows, 14) == [
        "  EO X Y Z (m)   p    1.000    2.000    3.000   ours    0.500    0.250    0.125"
    ]


def test_a_nav_run_prints_its_time_offset_against_the_truth():
    st = {a: {"mean": 0.5, "variance": 0.25, "rmse": 1.0} for a in ("N", "E", "D", "roll", "pitch", "yaw")}
    mode = {"seed0": {"stats": st, "position_rmse_m": 1.0}, "position_rmse_m_over_seeds": [1.0, 2.0]}
    s = {
        "scenario": "x", "epochs": {"images": 10, "with_fix": 7},
        "modes": {"with_dop": {**mode, "time_offset_ms_over_seeds": [20.5, 19.5],
                               "time_offset_sigma_ms_over_seeds": [0.5, 0.5]}, "ins_only": mode},
        "time_offset_truth_ms": 20.0,
        "with_dop_better_in_position": {"of": 2, "mean_rmse_with_m": 1.5, "mean_rmse_without_m": 2.5},
    }  # fmt: skip
    check_json(s, NAV, "nav/summary.json")
    lines = results.NavRun.of(s).lines()
    assert lines[0] == "navigation: x, 10 images (7 with a vision fix)"
    assert lines[1].split() == ["run", "N", "E", "D", "roll", "pitch", "yaw"]
    assert len(lines) == 2 + 4 + 1 + 1
    assert lines[-1] == (
        "  Camera-IMU time offset (with dop): 20.50 +- 0.50 ms against the true 20.00 ms (the stamps to the "
        "exposures); error over 2 seed(s): mean +0.00 ms, RMS 0.50 ms."
    )


def test_the_peers_rows_show_their_summaries_numbers():
    def row(v):
        return {part: {a: {"rmse": v} for a in axes} for part, axes in
                (("eo", (*results.EO_POSITION, *results.EO_ATTITUDE)), ("gp", results.GROUND))}  # fmt: skip

    colmap = {"colmap": "3.12", "wall_s": {"total": 12.5}, "ours": row(0.25),
              "scores": {"none": {**row(0.5), "images_registered": 30, "images_total": 34, "points": 999}}}  # fmt: skip
    run = results.ColmapRun.of(colmap)
    assert run.head() == "COLMAP 3.12: 30 of 34 images registered, 999 points, 12.5 s"
    assert results.rmse_rows([("COLMAP", run.scores), ("ours", run.ours)])[2] == (
        "  GP X Y Z (m)               COLMAP    0.500    0.500    0.500   ours    0.250    0.250    0.250"
    )
    peer = {"peer": row(0.5), "ours": row(0.5), "same_cost": {"largest_difference_to_ours":
            {"eo_position_m": 2e-6, "eo_angle_deg": 1e-7, "ground_m": 3e-6}}}  # fmt: skip
    lines = results.PeerATRun.of(peer).lines("GTSAM")
    assert len(lines) == 4 and lines[3] == (
        "  same cost as our last round: GTSAM's optimum within 0.0020 mm, 0.00036 arcsec (EO) and 0.0030 mm "
        "(ground) of ours"
    )
    evo = {
        "estimate": "at",
        "evo": {"translation_m": {"rmse": 0.5}, "rotation_deg": {"rmse": 0.25}},
        "ours": {"translation_rmse_m": 0.5, "rotation_rmse_deg": 0.25},
        "translation_relative_difference": 0.0,
    }
    assert results.EvoRow.of(evo).line() == (
        "  at                 translation RMSE evo 0.500000 m, ours 0.500000 m (+0.0e+00); rotation evo 0.25000 deg, "
        "ours 0.25000 deg"
    )
