"""Shared fixtures: one small rendered dataset per test session."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from scenegen import scenario
from scenegen.generate import render_dataset
from scenegen.io import dataset as ds

TINY = {
    "extends": "ci-at-clean",
    "name": "tiny",
    "flight": {"strip_count": 1, "strip_length_m": 40.0},
    "markers": {"spacing_m": 12.0},
}


# a small injected-noise strip block for the AT tests: the GD155000C scaled 1/4 at 100 m over
# rolling ground, GPS/IMU sigmas of paper A
AT_C_M = 0.017
AT_PIX = 13.8e-6
AT_SIZE = (614, 514)
AT_SIG = np.array([2.25, 2.25, 2.25, *np.radians([2.0, 2.0, 2.0])])


def _height(x, y):
    return 3.0 * np.sin(x / 17.0) * np.cos(y / 23.0)


def strip_eo(strips=1, n=14, base=5.0, H=100.0, gap=35.0, offset=0.0):
    """True EO ``(strips * n, 6)`` of parallel strips flown back and forth."""
    rows = []
    for s in range(strips):
        for k in range(n):
            x = k * base if s % 2 == 0 else (n - 1 - k) * base
            kappa = 0.0 if s % 2 == 0 else np.pi
            rows.append([x, offset + s * gap, H, 0.01 * np.sin(k), -0.01 * np.cos(k), kappa + 0.005 * k])
    return np.array(rows)


def synthetic_block(rng, eo_true, prior=None, sigma_px=1.0, pix=AT_PIX, size=AT_SIZE):
    """:func:`estimators.at.synthetic.injected_block` of ``eo_true`` (prior drawn from ``AT_SIG``
    unless given): ``(block, X_true)``."""
    from estimators.at.synthetic import injected_block

    m = len(eo_true)
    if prior is None:
        prior = eo_true + rng.standard_normal((m, 6)) * AT_SIG
    strip = (eo_true[:, 1] > eo_true[0, 1] + 1).astype(int)
    names = [f"{i:04d}" for i in range(m)]
    sig = np.tile(AT_SIG, (m, 1))
    return injected_block(names, strip, eo_true, prior, sig, AT_C_M, pix, size, _height, rng, sigma_px)


def tiny_scenario(**over) -> scenario.Scenario:
    base = {k: v for k, v in TINY.items() if k != "extends"}
    return scenario.with_overrides("ci-at-clean", base, over)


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
    from scenegen.io.dataset import Dataset

    s = tiny_scenario()
    out = tmp_path_factory.mktemp("tiny") / "ds"
    res = render_dataset(s, out, workers=2)
    assert res.complete
    return Dataset(out)


@pytest.fixture(scope="session")
def tiny_nav_dataset(tmp_path_factory):
    """ci-nav (small figure-eight, scaled paper-B camera) with images at 1 Hz, landmarks detected."""
    from matching.pipeline import detect_landmarks
    from scenegen.io.dataset import Dataset

    s = scenario.with_overrides("ci-nav-clean", {"name": "tiny-nav", "flight": {"frame_rate_hz": 1.0}})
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


def remanifest(root, *rels: str) -> None:
    """Record the current content of ``rels`` in the manifest (an edit made "properly")."""
    m = json.loads((root / ds.MANIFEST).read_text())
    for rel in rels:
        p = root / rel
        m["files"][rel] = {"sha256": ds.sha256_file(p), "bytes": p.stat().st_size}
    (root / ds.MANIFEST).write_text(ds.json_text(m))
