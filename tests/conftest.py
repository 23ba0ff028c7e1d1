"""Shared fixtures: one small rendered dataset per test session."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from scenegen import scenario
from scenegen.generate import render_dataset

TINY = {
    "extends": "ci-at",
    "name": "tiny",
    "flight": {"strip_count": 1, "strip_length_m": 40.0},
    "markers": {"spacing_m": 12.0},
}


def tiny_scenario(**over) -> scenario.Scenario:
    base = {k: v for k, v in TINY.items() if k != "extends"}
    return scenario.with_overrides("ci-at", base, over)


@pytest.fixture
def zombie():
    """A child process that has exited and is not yet reaped (a killed pool worker before init
    reaps it): its PID answers ``os.kill(pid, 0)``. Skips where there is no Linux /proc."""
    if not os.path.isfile("/proc/self/stat"):
        pytest.skip("needs Linux /proc to make a zombie")
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 30
    while open(f"/proc/{p.pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z":
        assert time.monotonic() < deadline
        time.sleep(0.01)
    yield p
    p.wait()


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    from scenegen.dataset import Dataset

    s = tiny_scenario()
    out = tmp_path_factory.mktemp("tiny") / "ds"
    res = render_dataset(s, out, workers=2)
    assert res.complete
    return Dataset(out)


@pytest.fixture(scope="session")
def tiny_nav_dataset(tmp_path_factory):
    """ci-nav (small figure-eight, scaled paper-B camera) with images at 1 Hz, landmarks detected."""
    from matching.pipeline import detect_landmarks
    from scenegen.dataset import Dataset

    s = scenario.with_overrides("ci-nav", {"name": "tiny-nav", "flight": {"frame_rate_hz": 1.0}})
    out = tmp_path_factory.mktemp("nav") / "ds"
    assert render_dataset(s, out, workers=2).complete
    summary = detect_landmarks(out, workers=2)
    return Dataset(out), summary


@pytest.fixture(scope="session")
def matched_tiny(tiny_dataset, tmp_path_factory):
    """A copy of the tiny dataset, matched: ``(root, matching summary)``."""
    import shutil

    from matching.config import MatchConfig
    from matching.pipeline import match_dataset

    root = tmp_path_factory.mktemp("m") / "ds"
    shutil.copytree(tiny_dataset.root, root)
    return root, match_dataset(root, MatchConfig(), workers=2)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
