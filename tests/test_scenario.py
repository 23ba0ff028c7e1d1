import subprocess
import sys

import pytest

from scenegen import scenario
from scenegen.errors import ScenarioError


def test_every_named_scenario_loads():
    names = scenario.names()
    for n in (
        "paper-a-200m-1x800",
        "paper-a-200m-2x500",
        "paper-a-400m-1x800",
        "paper-a-400m-2x500",
        "paper-b-figure8",
        "paper-b-figure8-clean",
        "ci-at",
        "ci-nav",
        "ci-at-clean",
        "ci-nav-clean",
        "paper-b-figure8-2hz-clean",
    ):
        assert n in names
        assert scenario.load(n).name == n


def test_each_survey_scenario_is_its_clean_twin_in_the_survey_look():
    """NAME (the survey look, gated in it) and NAME-clean (the regression baseline) fly the same
    flight over the same world with the same camera: only the look and the description differ."""
    twins = [n[: -len("-clean")] for n in scenario.names() if n.endswith("-clean")]
    want = {"ci-at", "ci-nav", "paper-a-200m-1x800", "paper-a-200m-2x500", "paper-b-figure8-2hz", "paper-b-figure8"}
    assert want <= set(twins)
    for n in twins:
        s, c = scenario.to_dict(scenario.load(n)), scenario.to_dict(scenario.load(f"{n}-clean"))
        assert s["realism"]["preset"] == "survey" and c["realism"]["preset"] == "clean", n
        assert s["description"] != c["description"]
        survey = scenario.to_dict(scenario.with_overrides(f"{n}-clean", {"realism": {"preset": "survey"}}))
        for k in s:
            if k not in ("name", "description"):
                assert s[k] == survey[k], (n, k)
        assert scenario.load(n).wind.enabled and not scenario.load(f"{n}-clean").wind.enabled


def test_round_trip_through_dict():
    s = scenario.load("paper-b-figure8", seed=9)
    assert s.seed == 9
    assert scenario.from_dict(scenario.to_dict(s)) == s


@pytest.mark.parametrize(
    "text,match",
    [
        ("[flight]\naltitude = 100\n", r"flight.altitude: unknown key; allowed: kind, altitude_m"),
        ("[flight]\nsidelap = 1.2\n", r"flight.sidelap: expected a value in \[0.0, 0.9\), got 1.2"),
        ('[flight]\nkind = "spiral"\n', r"flight.kind: expected one of strips, figure8, got 'spiral'"),
        ('[camera]\ndownscale = "x"\n', r"camera.downscale: expected a number, got 'x'"),
        ("[flight]\nlaps = 1.5\n", r"flight.laps: expected an integer, got 1.5"),
        ("[sensors]\nalign_sigma_deg = [1, 2]\n", r"sensors.align_sigma_deg: expected a list of 3 numbers"),
        ("colour = 3\n", r"colour: unknown key"),
        ("[flight\n", r"not valid TOML"),
        ('extends = "nope"\n', r"s.toml: extends: expected a TOML file or one of .*got 'nope' \(looked for .*nope\)"),
    ],
)
def test_bad_scenario_files_name_the_field(tmp_path, text, match):
    p = tmp_path / "s.toml"
    p.write_text('extends = "ci-at-clean"\n' + text if not text.startswith("extends") else text)
    with pytest.raises(ScenarioError, match=match) as e:
        scenario.load(str(p))
    assert str(p) in str(e.value)  # the file is named, whatever the field


def test_extends_is_read_beside_the_file_that_names_it(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "base.toml").write_text('extends = "ci-at-clean"\nseed = 7\n')
    (tmp_path / "a" / "mine.toml").write_text('extends = "base.toml"\n')
    monkeypatch.chdir(tmp_path)  # not the extending file's folder
    assert scenario.load("a/mine.toml").seed == 7
    (tmp_path / "base.toml").write_text('extends = "ci-at-clean"\nseed = 9\n')  # the current folder's is not read
    assert scenario.load("a/mine.toml").seed == 7


def test_extends_cycle_is_named_file_by_file_and_long_chains_load(tmp_path):
    (tmp_path / "x.toml").write_text('extends = "y.toml"\n')
    (tmp_path / "y.toml").write_text('extends = "z.toml"\n')
    (tmp_path / "z.toml").write_text('extends = "y.toml"\n')
    y, z = tmp_path / "y.toml", tmp_path / "z.toml"
    with pytest.raises(ScenarioError, match=rf"extends: a cycle: {y} -> {z} -> {y}$"):
        scenario.load(str(tmp_path / "x.toml"))
    (tmp_path / "c0.toml").write_text('extends = "ci-at-clean"\nseed = 3\n')
    for k in range(1, 12):  # a legitimate chain of 12 files (the former limit was 8)
        (tmp_path / f"c{k}.toml").write_text(f'extends = "c{k - 1}.toml"\n')
    assert scenario.load(str(tmp_path / "c11.toml")).seed == 3
    for k in range(12, scenario.MAX_EXTENDS + 1):
        (tmp_path / f"c{k}.toml").write_text(f'extends = "c{k - 1}.toml"\n')
    with pytest.raises(ScenarioError, match=rf"a chain of more than {scenario.MAX_EXTENDS} files"):
        scenario.load(str(tmp_path / f"c{scenario.MAX_EXTENDS}.toml"))


def test_extends_overrides_only_what_it_names(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('extends = "paper-a-200m-1x800"\nseed = 4\n[flight]\naltitude_m = 250.0\n')
    s = scenario.load(str(p))
    base = scenario.load("paper-a-200m-1x800")
    assert s.name == "mine" and s.seed == 4 and s.flight.altitude_m == 250.0
    assert s.flight.strip_length_m == base.flight.strip_length_m and s.terrain == base.terrain


def test_cli_reports_one_line_and_exit_1(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('extends = "ci-at-clean"\n[markers]\nplacement = "random"\n')
    r = subprocess.run(
        [sys.executable, "-m", "benchmarks.cli", "render", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0
    assert "markers.placement: expected one of grid, path, none, got 'random'" in r.stderr
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.cli",
            "render",
            "ci-at-clean",
            "--out",
            str(tmp_path / "o"),
            "--frames",
            "9:3",
        ],  # fmt: skip
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "--frames: expected 0 <= A < B <=" in r.stderr
    r = subprocess.run([sys.executable, "-m", "benchmarks.cli", "info", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 1 and "no manifest.json" in r.stderr


def test_paper_b_at_10_hz_stores_jpeg_and_the_flights_extending_it_keep_png():
    # paper-b-figure8-clean takes JPEG 95 to fit a laptop's disk (docs/throughput.md), as its
    # survey twin does by its look; the 2 Hz and short flights extend it and keep the lossless
    # clean look their figures were measured on; the 2 Hz flight's survey twin keeps PNG too
    clean = (("paper-b-figure8-clean", "jpeg"), ("paper-b-figure8-2hz-clean", "png"), ("paper-b-figure8-short", "png"))
    for name, fmt in clean:
        r = scenario.load(name).realism
        assert (r.preset, r.image_format, r.physical) == ("clean", fmt, False)
    for name, fmt in (("paper-b-figure8", "jpeg"), ("paper-b-figure8-2hz", "png")):
        r = scenario.load(name).realism
        assert (r.preset, r.image_format, r.physical) == ("survey", fmt, True)


def test_every_named_scenario_plans_within_the_physical_limits():
    """docs/scenario-limits.md: each named scenario loads and its flight keeps its clearance."""
    from scenegen.plan import MIN_CLEARANCE_M, make_plan
    from scenegen.world.relief import surface_height

    for name in scenario.names():
        p = make_plan(scenario.load(name))
        clear = p.pos_w[:, 2] - surface_height(p.terrain, p.pos_w[:, 0], p.pos_w[:, 1])
        assert clear.min() >= MIN_CLEARANCE_M, name
