"""SIGKILL at a random point of every stage, then resume: the output is what an uninterrupted
run writes. ``python -m benchmarks.faults.kill_points`` runs 20 points per stage; the suite
runs two per stage (seeded: one at a uniform time, one mid-write), each a real kill of the
process group."""

import numpy as np
import pytest

from benchmarks.faults import kill_points as kp


@pytest.fixture(scope="module")
def stages(matched_tiny, tiny_nav_dataset, tmp_path_factory):
    top = tmp_path_factory.mktemp("kill")
    return top, kp.prepare_inputs(top, kp.STAGES, matched=matched_tiny[0], nav=tiny_nav_dataset[0].root)


@pytest.mark.parametrize("name", kp.STAGES)
def test_a_killed_stage_resumes_to_the_uninterrupted_output(stages, name):
    top, st = stages
    rng = np.random.default_rng(list(kp.STAGES).index(name) + 100)
    # one kill at a uniform time, one at the moment a writer has a temporary file (the resume
    # must clear it though the killed writer may not be reaped yet)
    res = kp.run_stage(st[name], top / "work" / name, 1, rng, progress=lambda m: None, mid_write=1)
    killed = [k for k in res.kills if k["outcome"] != "ended before the kill"]
    assert len(killed) == 2, res.kills
    for k in killed:
        assert k["outcome"] == "identical", (k.get("paths"), k)
        assert not k["workers_left"]


def test_the_comparison_sees_a_changed_value_and_ignores_timings(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "s.json").write_text('{"x": 1.0, "wall_s": 3.0, "m": {"timings_s": {"t": 1}, "y": [1, 2]}}')
    (tmp_path / "a" / "d.csv").write_text("u,v\n1,2\n")
    ref = kp.snapshot(tmp_path, "a")
    (tmp_path / "a" / "s.json").write_text('{"x": 1.0, "wall_s": 9.0, "m": {"timings_s": {"t": 7}, "y": [1, 2]}}')
    assert kp.differences(ref, kp.snapshot(tmp_path, "a")) == []
    (tmp_path / "a" / "s.json").write_text('{"x": 1.0000001, "wall_s": 9.0, "m": {"y": [1, 2]}}')
    assert kp.differences(ref, kp.snapshot(tmp_path, "a")) == ["a/s.json"]
    (tmp_path / "a" / ".s.json.tmp123").write_text("{")  # a left-over temporary file is a difference
    assert kp.differences(ref, kp.snapshot(tmp_path, "a")) == ["a/.s.json.tmp123", "a/s.json"]
