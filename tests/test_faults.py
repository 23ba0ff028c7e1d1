"""The fault suite: damaged, edited and nonsensical inputs, each with its expected outcome.

Every case works on its own copy of a small matched and adjusted dataset and calls the
command line in-process. Outcomes:

- ``refused``: exit 1, exactly one line on stderr, naming what is wrong (a substring);
- ``recomputed``: exit 0 and the result of the unchanged inputs (a damaged cache entry is
  dropped and rebuilt, never used and never fatal);
- ``changed``: exit 0 and a result that differs from the one before the edit (a cache keyed
  by content must not hand back the old numbers);
- ``kept``: the refusal must also leave someone else's files as they were.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import remanifest

from benchmarks.cli import main
from benchmarks.report import sealed
from scenegen.io import dataset as ds

# ----------------------------------------------------------------------------- helpers


def cli(capsys, *argv) -> tuple[int, list[str], str]:
    capsys.readouterr()
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, [ln for ln in cap.err.splitlines() if ln.strip()], cap.out


def assert_refused(capsys, argv, *needles):
    code, err, _ = cli(capsys, *argv)
    assert code == 1, (code, err)
    lines = [ln for ln in err if not ln.startswith(("render", "match", "landmarks", "at:", "nav"))]
    assert len(lines) == 1, err
    assert "Traceback" not in lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def edit_csv_cell(path: Path, line: int, column: str, text: str) -> None:
    rows = path.read_text().splitlines()
    head = rows[0].split(",")
    cells = rows[line - 1].split(",")
    cells[head.index(column)] = text
    rows[line - 1] = ",".join(cells)
    path.write_text("\n".join(rows) + "\n")


def same_size_edit(path: Path) -> None:
    """Change one digit in the middle of the file (same size: a size check cannot see it)."""
    b = bytearray(path.read_bytes())
    k = next(i for i in range(len(b) // 2, len(b)) if chr(b[i]).isdigit() and chr(b[i]) != "7")
    b[k] = ord("7")
    path.write_bytes(bytes(b))


def at_result(root: Path) -> dict:
    s = json.loads((root / "at" / "summary.json").read_text())
    return s["modes"]["a"]["seed0"]["after"]


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def adjusted(matched_tiny, tmp_path_factory):
    """A matched copy of the tiny dataset with AT mode a run once (its draw cache filled)."""
    from benchmarks.at import run_at

    root = tmp_path_factory.mktemp("faults") / "ds"
    shutil.copytree(matched_tiny[0], root)
    run_at(root, ("a",), 1)
    return root


@pytest.fixture
def work(adjusted, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(adjusted, root)
    return root


@pytest.fixture(scope="module")
def navved(tiny_nav_dataset, tmp_path_factory):
    from benchmarks.nav import run_nav

    root = tmp_path_factory.mktemp("navfaults") / "ds"
    shutil.copytree(tiny_nav_dataset[0].root, root)
    run_nav(root, 1)
    return root


@pytest.fixture
def nav_work(navved, tmp_path):
    root = tmp_path / "nav"
    shutil.copytree(navved, root)
    return root


# ----------------------------------------------------------------------------- the matrix

# (case id, mutation of the dataset copy, command after DIR, needles of the one-line refusal)
# fmt: off
DATASET_REFUSALS = [
    ("eo-same-size-edit", lambda r: same_size_edit(r / "eo/measured.csv"), ["at"], ["eo/measured.csv", "sha256"]),
    ("camera-same-size-edit", lambda r: same_size_edit(r / "camera.json"), ["at"], ["camera.json", "sha256"]),
    ("scenario-same-size-edit", lambda r: same_size_edit(r / "scenario.json"), ["at"], ["scenario.json", "sha256"]),
    ("eo-true-edit", lambda r: same_size_edit(r / "eo/true.csv"), ["at"], ["eo/true.csv", "sha256"]),
    ("image-flip-bytes", lambda r: same_size_edit(r / "images/000001.png"), ["at"], ["images/000001.png"]),
    ("image-deleted", lambda r: (r / "images/000002.png").unlink(), ["at"], ["images/000002.png", "missing"]),
    ("image-truncated", lambda r: (r / "images/000000.png").write_bytes(b"\x89PNG"), ["at"], ["000000.png", "bytes"]),
    ("depth-truncated", lambda r: (r / "depth/000000.exr").write_bytes(b"v/1"), ["at"], ["depth/000000.exr"]),
    ("manifest-missing", lambda r: (r / "manifest.json").unlink(), ["at"], ["manifest.json"]),
    ("manifest-truncated", lambda r: (r / "manifest.json").write_text('{"format": "uav'), ["at"], ["not valid JSON"]),
    ("manifest-binary", lambda r: (r / "manifest.json").write_bytes(b"\xff\xfe\x00"), ["at"], ["manifest.json"]),
    ("manifest-list", lambda r: (r / "manifest.json").write_text("[]"), ["at"], ["JSON object"]),
    ("matching-summary-missing", lambda r: (r / "matching/summary.json").unlink(), ["at"], ["not matched"]),
    ("matching-summary-truncated", lambda r: (r / "matching/summary.json").write_text('{"con'), ["at"], ["damaged"]),
    ("tiepoints-same-size-edit", lambda r: same_size_edit(r / "matching/tiepoints.csv"), ["at"],
     ["tiepoints.csv", "changed after matching"]),
    ("tiepoints-truncated", lambda r: (r / "matching/tiepoints.csv").write_text("image,track\n"), ["at"],
     ["tiepoints.csv"]),
    ("tracks-truth-deleted", lambda r: (r / "matching/tracks_truth.csv").unlink(), ["at"], ["tracks_truth.csv"]),
    # valid JSON of the wrong shape, recorded in the manifest: one line naming the file and field
    ("camera-json-empty", lambda r: _recorded(r, "camera.json", "{}"), ["at"], ["camera.json", "'model'"]),
    ("camera-json-list", lambda r: _recorded(r, "camera.json", "[]"), ["at"],
     ["camera.json", "expected a JSON object"]),
    ("camera-model-field-missing", lambda r: _edit_json(r, "camera.json", ("model",), {"name": "x"}), ["at"],
     ["camera.json", "camera.width_px: missing"]),
    ("survey-json-empty", lambda r: _recorded(r, "markers/survey.json", "{}"), ["match"],
     ["survey.json", "'dictionary'"]),
    ("scenario-json-empty", lambda r: _recorded(r, "scenario.json", "{}"), ["match"],
     ["scenario.json", "'name' is missing"]),
    ("camera-model-field-text", lambda r: _edit_camera(r, "focal_m", "long"), ["at"],
     ["camera.json", "camera.focal_m: expected a finite number"]),
    ("colmap-matches-edited", lambda r: same_size_edit(r / "matching/colmap/matches.txt"), ["at"],
     ["colmap/matches.txt", "changed after matching"]),
    ("tiepoints-truth-deleted", lambda r: (r / "matching/tiepoints_truth.csv").unlink(), ["at"],
     ["tiepoints_truth.csv"]),
    ("frames-disagree", lambda r: _manifest_field(r, "frames", 3), ["at"], ["'frames'"]),
    ("manifest-path-escape", lambda r: _manifest_file(r, "../outside.csv"), ["at"], ["outside.csv"]),
    ("manifest-entry-malformed", lambda r: _manifest_file(r, "eo/true.csv", {"sha256": 3}), ["at"], ["eo/true.csv"]),
    ("eo-text-in-number", lambda r: (edit_csv_cell(r / "eo/measured.csv", 3, "X_m", "abc"),
                                     remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv:3", "'X_m'", "not a number"]),
    ("eo-nan", lambda r: (edit_csv_cell(r / "eo/measured.csv", 2, "Z_m", "nan"), remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv:2", "'Z_m'", "finite"]),
    ("eo-inf", lambda r: (edit_csv_cell(r / "eo/measured.csv", 4, "kappa_deg", "inf"),
                          remanifest(r, "eo/measured.csv")), ["at"], ["eo/measured.csv:4", "'kappa_deg'"]),
    ("eo-row-missing", lambda r: (_drop_last_line(r / "eo/measured.csv"), remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv", "rows", "expected"]),
    ("eo-short-line", lambda r: (_cut_line(r / "eo/measured.csv", 3), remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv:3", "fields"]),
    ("eo-column-missing", lambda r: (_drop_column(r / "eo/measured.csv", "sigma_Z_m"),
                                     remanifest(r, "eo/measured.csv")), ["at"], ["eo/measured.csv", "sigma_Z_m"]),
    ("eo-sigma-zero", lambda r: (edit_csv_cell(r / "eo/measured.csv", 2, "sigma_X_m", "0.0"),
                                 remanifest(r, "eo/measured.csv")), ["at"], ["eo/measured.csv", "sigma"]),
    ("eo-binary", lambda r: ((r / "eo/measured.csv").write_bytes(b"\xff\xfe\xfa"), remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv", "UTF-8"]),
    ("eo-empty", lambda r: ((r / "eo/measured.csv").write_text(""), remanifest(r, "eo/measured.csv")),
     ["at"], ["eo/measured.csv", "empty"]),
    ("camera-json-broken", lambda r: ((r / "camera.json").write_text("{"), remanifest(r, "camera.json")),
     ["at"], ["camera.json", "not valid JSON"]),
    ("scenario-json-broken", lambda r: ((r / "scenario.json").write_text("{"), remanifest(r, "scenario.json")),
     ["at"], ["scenario.json", "not valid JSON"]),
    ("edit-after-match", lambda r: (same_size_edit(r / "eo/measured.csv"), remanifest(r, "eo/measured.csv")),
     ["at"], ["summary.json", "dataset changed after it was matched"]),
    ("at-seeds-huge", lambda r: None, ["at", "--seeds", "1000000000"], ["seeds", "10000"]),
    ("at-seeds-zero", lambda r: None, ["at", "--seeds", "0"], ["seeds"]),
    ("match-cap-negative", lambda r: None, ["match", "--cap", "-1"], ["cap_per_image"]),
    ("match-workers-negative", lambda r: None, ["match", "--workers", "-1"], ["--workers", "positive"]),
    ("match-features-zero", lambda r: None, ["match", "--max-features", "0"], ["max_features"]),
    ("info-sha", lambda r: same_size_edit(r / "imu/data.csv"), ["info"], ["imu/data.csv", "sha256"]),
    ("export-sha", lambda r: same_size_edit(r / "eo/measured.csv"), ["export", "--format", "opk", "--out", "x"],
     ["eo/measured.csv", "sha256"]),
    ("score-sha", lambda r: same_size_edit(r / "eo/true.csv"), ["score", "--opk", "x.opk"], ["eo/true.csv"]),
]
# fmt: on


def _recorded(root: Path, rel: str, text: str) -> None:
    """Write ``text`` into ``rel`` and record it in the manifest (an edit made "properly")."""
    (root / rel).write_text(text)
    remanifest(root, rel)


def _edit_json(root: Path, rel: str, keys: tuple[str, ...], value) -> None:
    obj = json.loads((root / rel).read_text())
    node = obj
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    _recorded(root, rel, json.dumps(obj))


def _edit_camera(root: Path, field: str, value) -> None:
    cam = json.loads((root / "camera.json").read_text())
    cam["model"][field] = value
    _recorded(root, "camera.json", json.dumps(cam))


def _manifest_field(root, key, value):
    m = json.loads((root / ds.MANIFEST).read_text())
    m[key] = value
    (root / ds.MANIFEST).write_text(json.dumps(m))


def _manifest_file(root, rel, entry=None):
    m = json.loads((root / ds.MANIFEST).read_text())
    m["files"][rel] = entry or {"sha256": "0" * 64, "bytes": 1}
    (root / ds.MANIFEST).write_text(json.dumps(m))


def _drop_last_line(path):
    path.write_text("\n".join(path.read_text().splitlines()[:-1]) + "\n")


def _cut_line(path, line):
    rows = path.read_text().splitlines()
    rows[line - 1] = ",".join(rows[line - 1].split(",")[:-2])
    path.write_text("\n".join(rows) + "\n")


def _drop_column(path, column):
    rows = [r.split(",") for r in path.read_text().splitlines()]
    k = rows[0].index(column)
    path.write_text("\n".join(",".join(r[:k] + r[k + 1 :]) for r in rows) + "\n")


@pytest.mark.parametrize("case", DATASET_REFUSALS, ids=[c[0] for c in DATASET_REFUSALS])
def test_damaged_dataset_is_refused_with_one_line(case, work, capsys, monkeypatch, tmp_path):
    _, mutate, cmd, needles = case
    mutate(work)
    monkeypatch.chdir(tmp_path)
    if cmd[0] == "score":
        (tmp_path / "x.opk").write_text("# empty\n")
    argv = [cmd[0], work, *cmd[1:]]
    if cmd[0] == "at":
        argv += ["--mode", "a"]
    assert_refused(capsys, argv, *needles)


# fmt: off
NAV_REFUSALS = [
    ("imu-nan-unrecorded", lambda r: _imu_cell(r, 5, "nan"), ["imu/data.csv", "bytes"]),
    ("imu-nan", lambda r: (_imu_cell(r, 5, "nan"), remanifest(r, "imu/data.csv")), ["imu/data.csv:5", "finite"]),
    ("imu-text", lambda r: (_imu_cell(r, 7, "x1"), remanifest(r, "imu/data.csv")), ["imu/data.csv:7", "not a number"]),
    ("imu-time-backwards", lambda r: (_imu_time(r, 9), remanifest(r, "imu/data.csv")),
     ["imu/data.csv:", "does not increase"]),
    ("imu-header", lambda r: (_imu_header(r), remanifest(r, "imu/data.csv")), ["imu/data.csv", "EuRoC"]),
    ("landmarks-edited", lambda r: same_size_edit(r / "matching/landmarks.csv"), ["landmarks.csv", "changed"]),
    ("landmarks-summary-missing", lambda r: (r / "matching/landmarks_summary.json").unlink(), ["not matched"]),
    ("survey-corner-missing",
     lambda r: (_drop_last_line(r / "markers/survey.csv"), remanifest(r, "markers/survey.csv")),
     ["survey.csv", "corners"]),
    ("imu-errors-json", lambda r: ((r / "imu/errors.json").write_text("{"), remanifest(r, "imu/errors.json")),
     ["imu/errors.json", "not valid JSON"]),
    # valid JSON of the wrong shape, recorded in the manifest (JSON_SCHEMAS): one line naming the field
    ("anchor-json-empty", lambda r: _recorded(r, "anchor.json", "{}"), ["anchor.json", "'lat_deg' is missing"]),
    ("imu-errors-list", lambda r: _recorded(r, "imu/errors.json", "[]"), ["imu/errors.json", "expected a JSON object"]),
    ("imu-errors-field", lambda r: _edit_json(r, "imu/errors.json", ("spec", "gyro_bias_dph"), "fast"),
     ["imu/errors.json", "'spec.gyro_bias_dph'", "finite number"]),
    ("imu-errors-short", lambda r: _edit_json(r, "imu/errors.json", ("initial_ins_rpy_n_deg",), [1.0, 2.0]),
     ["imu/errors.json", "'initial_ins_rpy_n_deg'", "a list of 3"]),
    ("nav-seeds-huge", lambda r: None, ["seeds"]),
]
# fmt: on


def _imu_cell(root, line, text):
    p = root / "imu/data.csv"
    rows = p.read_text().splitlines()
    cells = rows[line - 1].split(",")
    cells[3] = text
    rows[line - 1] = ",".join(cells)
    p.write_text("\n".join(rows) + "\n")


def _imu_time(root, line):
    p = root / "imu/data.csv"
    rows = p.read_text().splitlines()
    rows[line - 1], rows[line] = rows[line], rows[line - 1]
    p.write_text("\n".join(rows) + "\n")


def _imu_header(root):
    p = root / "imu/data.csv"
    rows = p.read_text().splitlines()
    p.write_text("\n".join(["t,a,b"] + rows[1:]) + "\n")


@pytest.mark.parametrize("case", NAV_REFUSALS, ids=[c[0] for c in NAV_REFUSALS])
def test_damaged_nav_dataset_is_refused_with_one_line(case, nav_work, capsys):
    name, mutate, needles = case
    mutate(nav_work)
    extra = ["--seeds", "99999999"] if name == "nav-seeds-huge" else []
    assert_refused(capsys, ["nav", nav_work, *extra], *needles)


# ----------------------------------------------------------------------------- caches


def test_at_cache_follows_a_recorded_edit_of_the_measured_eo(work, capsys):
    """The stale-result bug: with the draw cache present, a changed eo/measured.csv (a
    proper edit: manifest updated, matching redone) must change the result."""
    before = at_result(work)
    edit_csv_cell(work / "eo/measured.csv", 3, "X_m", repr(float(
        ds.read_csv(work / "eo/measured.csv").col("X_m")[1]) + 4.0))  # fmt: skip
    remanifest(work, "eo/measured.csv")
    s = json.loads((work / "matching/summary.json").read_text())
    s["inputs"]["dataset"] = ds.Dataset(work).content_key  # as a re-match on the same pixels would record
    (work / "matching/summary.json").write_text(ds.json_text(s))
    code, err, _ = cli(capsys, "at", work, "--mode", "a")
    assert code == 0, err
    assert at_result(work) != before


def test_damaged_draw_cache_is_recomputed(work, capsys):
    before = at_result(work)
    p = work / "at" / "seeds" / "a-000.json"
    p.write_text(p.read_text()[:12])
    code, err, _ = cli(capsys, "at", work, "--mode", "a")
    assert code == 0, err
    assert at_result(work) == before
    assert json.loads(p.read_text())["run"]["after"] == before


def _swap_rows(path: Path, i: int, j: int) -> None:
    lines = path.read_text().splitlines(keepends=True)
    lines[i], lines[j] = lines[j], lines[i]
    path.write_text("".join(lines))


def test_per_image_tables_are_joined_by_name_not_position(work, capsys):
    """Two rows of eo/measured.csv and eo/true.csv swapped (and recorded in the manifest) give
    the same adjustment: every table is joined to the frames by image name. A row for no image,
    an image twice or without a row is refused naming the file and line."""
    before = at_result(work)
    for rel in ("eo/measured.csv", "eo/true.csv"):
        _swap_rows(work / rel, 2, 4)
    remanifest(work, "eo/measured.csv", "eo/true.csv")
    code, err, _ = cli(capsys, "match", work)  # the dataset changed: matched and adjusted again
    assert code == 0, err
    code, err, _ = cli(capsys, "at", work, "--mode", "a")
    assert code == 0, err
    assert at_result(work) == before
    p = work / "eo" / "measured.csv"
    lines = p.read_text().splitlines(keepends=True)
    first = lines[1].split(",")[0]
    p.write_text("".join([lines[0], lines[1], lines[1], *lines[3:]]))  # line 3 repeats line 2's image
    remanifest(work, "eo/measured.csv")
    assert_refused(capsys, ["at", work, "--mode", "a"], "eo/measured.csv:3", f"image {first} again")
    p.write_text("".join([lines[0], lines[1].replace(first, "999999.png", 1), *lines[2:]]))
    remanifest(work, "eo/measured.csv")
    assert_refused(capsys, ["at", work, "--mode", "a"], "eo/measured.csv:2", "'999999.png' is not one of")


def test_strips_are_joined_by_name(work):
    """The strip column too: the first frame's row put in strip 1 and moved to the end of
    eo/measured.csv gives the first frame strip 1 and every other frame its own."""
    before = ds.Dataset(work).strips()
    p = work / "eo" / "measured.csv"
    lines = p.read_text().splitlines(keepends=True)
    head = lines[0].rstrip("\n").split(",")
    f = lines[1].rstrip("\n").split(",")
    f[head.index("strip")] = str(before[0] + 1)
    p.write_text("".join([lines[0], *lines[2:], ",".join(f) + "\n"]))
    remanifest(work, "eo/measured.csv")
    after = ds.Dataset(work).strips()
    assert after[0] == before[0] + 1 and np.array_equal(after[1:], before[1:])


def test_a_marker_given_twice_is_refused(nav_work, capsys):
    p = nav_work / "markers" / "survey.csv"
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join([*lines, lines[1]]))  # the first corner of the first marker again, last
    remanifest(nav_work, "markers/survey.csv")
    mid, corner = lines[1].split(",")[:2]
    assert_refused(capsys, ["nav", nav_work], f"survey.csv:{len(lines) + 1}", f"marker {mid} corner {corner} again")


def test_an_image_of_another_size_is_refused(work, capsys):
    import cv2

    img = work / "images" / "000002.png"
    small = cv2.imread(str(img))[::2, ::2]
    img.write_bytes(cv2.imencode(".png", small)[1].tobytes())
    remanifest(work, "images/000002.png")
    shutil.rmtree(work / "matching")
    assert_refused(capsys, ["match", work], "000002.png", "camera.json says")


def test_a_colmap_model_of_other_images_is_refused(work, tmp_path, capsys):
    """A model whose camera is not the size of the dataset's images (another dataset's, with the
    same image names) is refused by the pose and the checkpoint scores, not scored as if it belonged."""
    model = tmp_path / "model"
    shutil.copytree(work / "colmap", model)
    assert cli(capsys, "score", work, "--colmap", model)[0] == 0
    cams = (model / "cameras.txt").read_text().splitlines()
    i = next(k for k, ln in enumerate(cams) if ln and not ln.startswith("#"))
    f = cams[i].split()
    f[2] = str(int(f[2]) * 2)
    cams[i] = " ".join(f)
    (model / "cameras.txt").write_text("\n".join(cams) + "\n")
    for extra in ((), ("--checkpoints", "--all-markers")):
        assert_refused(capsys, ["score", work, "--colmap", model, *extra], "model", "a model of other images")


def test_info_says_which_check_it_made(work, capsys):
    n = len(ds.Dataset(work, verify=False).manifest["files"])
    code, _, out = cli(capsys, "info", work, "--verify", "full")
    assert code == 0 and f"{n} files (sha256 of all {n} hashed now)" in out
    code, _, out = cli(capsys, "info", work)  # every file unchanged since: taken on the record, and said so
    assert code == 0 and f"sha256 of 0 hashed now; {n} unchanged in size and time" in out and "--verify full" in out
    code, _, out = cli(capsys, "info", work, "--quick")
    assert code == 0 and "sizes only, no sha256" in out


def test_a_draw_copied_over_another_is_not_reused(work, capsys):
    """Each kept draw names itself: draw 1's file replaced by draw 0's is recomputed, so the
    Monte-Carlo spread is not made of copies (its sigma came out 0 when this was reused)."""
    code, err, _ = cli(capsys, "at", work, "--mode", "a", "--seeds", "2")
    assert code == 0, err
    seeds = work / "at" / "seeds"
    draw1 = json.loads((seeds / "a-001.json").read_text())["run"]
    shutil.copy(seeds / "a-000.json", seeds / "a-001.json")
    code, err, _ = cli(capsys, "at", work, "--mode", "a", "--seeds", "2")
    assert code == 0, err
    assert "1 adjustment(s) to run" in " ".join(err)
    rec = json.loads((seeds / "a-001.json").read_text())
    assert rec["draw"] == "a-001" and rec["run"]["after"] == draw1["after"]


def test_draw_zeros_files_are_verified_by_hash_before_reuse(work, nav_work, capsys):
    """A truncated at/eo_adjusted.csv (or nav/with_dop_tum.txt) is written again, not kept because
    it exists."""
    eo = work / "at" / "eo_adjusted.csv"
    whole = eo.read_bytes()
    eo.write_bytes(whole[: len(whole) // 2])
    code, err, _ = cli(capsys, "at", work, "--mode", "a")
    assert code == 0, err
    assert eo.read_bytes() == whole
    tum = nav_work / "nav" / "with_dop_tum.txt"
    whole = tum.read_bytes()
    tum.write_bytes(whole[:-40])
    code, err, _ = cli(capsys, "nav", nav_work)
    assert code == 0, err
    assert tum.read_bytes() == whole


def test_nav_cache_follows_a_recorded_edit_of_the_imu(nav_work, capsys):
    before = json.loads((nav_work / "nav/summary.json").read_text())["modes"]["with_dop"]["seed0"]
    p = nav_work / "imu/data.csv"
    rows = p.read_text().splitlines()
    for k in range(100, 110):  # a 0.05 m/s^2 step on x for 0.1 s
        c = rows[k].split(",")
        c[4] = repr(float(c[4]) + 0.05)
        rows[k] = ",".join(c)
    p.write_text("\n".join(rows) + "\n")
    remanifest(nav_work, "imu/data.csv")
    for name in ("landmarks_summary.json",):
        s = json.loads((nav_work / "matching" / name).read_text())
        s["inputs"]["dataset"] = ds.Dataset(nav_work).content_key
        (nav_work / "matching" / name).write_text(ds.json_text(s))
    code, err, _ = cli(capsys, "nav", nav_work)
    assert code == 0, err
    after = json.loads((nav_work / "nav/summary.json").read_text())["modes"]["with_dop"]["seed0"]
    assert after != before


def test_feature_cache_is_keyed_by_the_image_content(work, capsys):
    """Replacing an image (manifest updated) must re-extract its features; a truncated
    cache entry is recomputed; the other entries are reused as they are."""
    feats = work / "matching" / "features"
    f0 = (feats / "000000.npz").read_bytes()
    f2 = (feats / "000002.npz").read_bytes()
    stamp3 = (feats / "000003.npz").stat().st_mtime_ns
    img = ds.decode_png((work / "images/000000.png").read_bytes())
    (work / "images/000000.png").write_bytes(ds.encode_png(np.ascontiguousarray(img[:, ::-1])))  # mirrored
    remanifest(work, "images/000000.png")
    (feats / "000002.npz").write_bytes(f2[: len(f2) // 2])
    code, err, _ = cli(capsys, "match", work, "--workers", "1")
    assert code == 0, err
    assert (feats / "000000.npz").read_bytes() != f0
    assert (feats / "000002.npz").read_bytes() == f2  # recomputed from the same image: the same bytes
    assert (feats / "000003.npz").stat().st_mtime_ns == stamp3  # reused, not rewritten


def test_marker_cache_is_keyed_by_the_image_content(nav_work, capsys):
    """The marker detections' cache: a replaced image is detected again, a truncated entry is
    detected again to the same bytes, the others are reused; the landmarks are those of a
    detection from scratch."""
    marks = nav_work / "matching" / "markers"
    code, err, _ = cli(capsys, "match", nav_work, "--landmarks-only", "--workers", "1")
    assert code == 0, err
    fresh = (nav_work / "matching" / "landmarks.csv").read_text()
    m2 = (marks / "000002.npz").read_bytes()
    stamp3 = (marks / "000003.npz").stat().st_mtime_ns
    (marks / "000002.npz").write_bytes(m2[: len(m2) // 2])
    code, err, _ = cli(capsys, "match", nav_work, "--landmarks-only", "--workers", "1")
    assert code == 0, err
    assert (marks / "000002.npz").read_bytes() == m2 and (marks / "000003.npz").stat().st_mtime_ns == stamp3
    assert (nav_work / "matching" / "landmarks.csv").read_text() == fresh
    m0 = (marks / "000000.npz").read_bytes()
    img = ds.decode_png((nav_work / "images/000000.png").read_bytes())
    (nav_work / "images/000000.png").write_bytes(ds.encode_png(np.ascontiguousarray(img[::-1, ::-1])))  # turned
    remanifest(nav_work, "images/000000.png")
    code, err, _ = cli(capsys, "match", nav_work, "--landmarks-only", "--workers", "1")
    assert code == 0, err
    assert (marks / "000000.npz").read_bytes() != m0
    h, w = img.shape[:2]
    rows = [r.split(",") for r in (nav_work / "matching" / "landmarks.csv").read_text().splitlines()[1:]]
    turned = {(r[1], r[2]): (float(r[3]), float(r[4])) for r in rows if r[0] == "000000.png"}
    before = {(r[1], r[2]): (float(r[3]), float(r[4])) for r in (x.split(",") for x in fresh.splitlines()[1:])
              if r[0] == "000000.png"}  # fmt: skip
    assert turned and set(turned) == set(before)  # the same markers, found where the turn puts them
    for k, (u, v) in before.items():
        assert abs(turned[k][0] - (w - 1 - u)) < 0.3 and abs(turned[k][1] - (h - 1 - v)) < 0.3


def test_columns_are_read_by_header_name(work):
    """A tiepoints.csv with its columns reordered (header too) gives the same block."""
    from estimators.at.inputs import tiepoint_block

    d = ds.Dataset(work)
    a = tiepoint_block(d)
    p = work / "matching" / "tiepoints.csv"
    rows = [r.split(",") for r in p.read_text().splitlines()]
    order = [0, 5, 3, 1, 4, 2]
    p.write_text("\n".join(",".join(r[k] for k in order) for r in rows) + "\n")
    b = tiepoint_block(d)
    assert np.array_equal(a.xy_m, b.xy_m) and np.array_equal(a.point, b.point) and np.array_equal(a.image, b.image)


def test_verification_fast_path_trusts_only_unchanged_files(work):
    d = ds.Dataset(work)
    rec = json.loads((work / ds.VERIFIED).read_text())
    assert set(rec) == set(d.manifest["files"])
    p = work / "eo" / "true.csv"
    same_size_edit(p)
    with pytest.raises(ds.DatasetError, match="eo/true.csv does not match its sha256"):
        ds.Dataset(work)
    ds.Dataset(work, verify=False)  # sizes only: an explicit choice


# ----------------------------------------------------------------------------- folders we do not own


def test_export_never_touches_a_folder_it_does_not_own(work, tiny_dataset, tmp_path, capsys):
    photos = tmp_path / "mine"
    (photos / "images").mkdir(parents=True)
    (photos / "images" / "holiday.jpg").write_bytes(b"precious")
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", photos], "not empty", "export.json")
    assert (photos / "images" / "holiday.jpg").read_bytes() == b"precious"
    other = tmp_path / "other"
    shutil.copytree(tiny_dataset.root, other)
    n = len(list((other / "images").iterdir()))
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", other], "holds a dataset")
    assert len(list((other / "images").iterdir())) == n and not (other / "images").is_symlink()
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert_refused(capsys, ["export", work, "--format", "tum", "--out", f], "is a file")
    assert_refused(capsys, ["export", work, "--format", "tum", "--out", work / "matching"], "inside the dataset")
    out = tmp_path / "exp"
    for _ in range(2):  # our own export folder: written again
        code, err, _ = cli(capsys, "export", work, "--format", "colmap", "--out", out)
        assert code == 0, err
    assert (out / "images").is_symlink() and json.loads((out / "export.json").read_text())["complete"]


def _dead_pid() -> int:
    import subprocess

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    return dead.pid


def test_a_folder_of_dotfiles_is_someone_elses(tmp_path, capsys):
    """Only a folder with our record is ours: a .git/ or a .config/ counts as someone's files, and a
    user's temporary of our writers' old pattern (.notes.PID.tmp) is never removed."""
    foreign = tmp_path / "x"
    (foreign / ".git").mkdir(parents=True)
    (foreign / ".config").mkdir()
    notes = foreign / ".config" / f".notes.{_dead_pid()}.tmp"
    notes.write_text("mine")
    assert_refused(capsys, ["render", "ci-at-clean", "--out", foreign], "not empty", ".config")
    assert notes.read_text() == "mine" and sorted(p.name for p in foreign.iterdir()) == [".config", ".git"]
    assert_refused(capsys, ["ablate", "ci-at-clean", "--out", foreign], "not empty", "ablation.json")
    assert sorted(p.name for p in foreign.iterdir()) == [".config", ".git"]
    # a folder that holds only a killed first write's temporary is still an empty one
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / f".scenario.json.{_dead_pid()}.{ds.TEMPORARY_TAG}.tmp").write_text("{")
    from scenegen.io.ownership import claim

    assert claim(fresh, "dataset") is False


def test_a_link_loop_is_one_line(work, tmp_path, capsys):
    """Links that lead to each other (Path.resolve raised RuntimeError: a traceback)."""
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    assert_refused(capsys, ["render", "ci-at-clean", "--out", tmp_path / "a"], "link that leads nowhere")
    assert_refused(capsys, ["export", work, "--format", "opk", "--out", tmp_path / "a"], "link that leads nowhere")
    assert_refused(capsys, ["info", tmp_path / "a"], str(tmp_path / "a"))
    (work / "images" / "loop.png").symlink_to(work / "images" / "loop.png")
    m = json.loads((work / ds.MANIFEST).read_text())
    m["files"]["images/loop.png"] = {"sha256": "0" * 64, "bytes": 1}
    (work / ds.MANIFEST).write_text(json.dumps(m))
    assert_refused(capsys, ["info", work], "loop.png")


def test_no_output_file_lands_inside_a_managed_folder(work, tmp_path, capsys):
    """--json into a dataset's truth is refused before any work; the truth is as it was."""
    code, err, _ = cli(capsys, "export", work, "--format", "opk", "--out", tmp_path / "opk")
    assert code == 0, err
    truth = (work / "eo" / "true.csv").read_bytes()
    opk = tmp_path / "opk" / "eo_true.opk"
    truth_path = work / "eo" / "true.csv"
    assert_refused(capsys, ["score", work, "--opk", opk, "--json", truth_path], "--json", "inside the dataset")
    assert (work / "eo" / "true.csv").read_bytes() == truth
    assert_refused(capsys, ["score", work, "--opk", opk, "--json", tmp_path / "opk" / "s.json"], "inside the export")
    link = tmp_path / "link"
    link.symlink_to(work)  # through a link: the same folder
    assert_refused(capsys, ["score", work, "--opk", opk, "--json", link / "scores.json"], "inside the dataset")
    code, err, _ = cli(capsys, "score", work, "--opk", opk, "--json", tmp_path / "scores.json")
    assert code == 0 and json.loads((tmp_path / "scores.json").read_text())["images_total"] > 0, err
    assert_refused(capsys, ["render", "ci-at-clean", "--out", work / "images" / "x"], "inside the dataset")


def test_another_programs_file_that_is_binary_or_names_a_stranger_is_refused_naming_it(work, tmp_path, capsys):
    """Found by a fresh probe: a binary OPK file got UTF-8's own message (no file named), an OPK
    line for an image the dataset lacks named the dataset instead of the file, and a COLMAP image
    of a camera the model lacks named neither the image nor the files."""
    code, err, _ = cli(capsys, "export", work, "--format", "opk", "--out", tmp_path / "opk")
    assert code == 0, err
    opk = tmp_path / "opk" / "eo_true.opk"
    junk = tmp_path / "junk.opk"
    junk.write_bytes(bytes(range(128, 256)) * 8)
    assert_refused(capsys, ["score", work, "--opk", junk], "junk.opk", "not an OPK file", "not UTF-8")
    stranger = tmp_path / "stranger.opk"
    stranger.write_text(opk.read_text() + "nosuch.jpg 0 0 0 0 0 0\n")
    assert_refused(capsys, ["score", work, "--opk", stranger], "stranger.opk", "names image nosuch.jpg")
    model = tmp_path / "model"
    model.mkdir()
    code, err, _ = cli(capsys, "export", work, "--format", "colmap", "--out", tmp_path / "cm")
    assert code == 0, err
    src = next((tmp_path / "cm").rglob("images.txt")).parent
    for f in ("cameras.txt", "images.txt", "points3D.txt"):
        (model / f).write_text((src / f).read_text())
    rows = (model / "images.txt").read_text().splitlines()
    k = next(i for i, r in enumerate(rows) if r and not r.startswith("#"))
    f = rows[k].split()
    f[8] = "99"
    rows[k] = " ".join(f)
    (model / "images.txt").write_text("\n".join(rows) + "\n")
    assert_refused(capsys, ["score", work, "--colmap", model], "model", f"image {f[9]}", "uses camera 99")


def test_export_removes_only_what_it_wrote(work, tmp_path, capsys):
    out = tmp_path / "exp"
    code, err, _ = cli(capsys, "export", work, "--format", "colmap", "--out", out)
    assert code == 0, err
    rec = json.loads((out / "export.json").read_text())
    assert rec["written"]["images"].startswith("link:") and "sparse_prior/cameras.txt" in rec["written"]
    # a user's own images/ where the export's link was: refused, kept
    (out / "images").unlink()
    (out / "images").mkdir()
    (out / "images" / "holiday.jpg").write_bytes(b"precious")
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", out], "changed since", "images")
    assert (out / "images" / "holiday.jpg").read_bytes() == b"precious"
    shutil.rmtree(out / "images")
    # a file the export wrote, edited by the user: refused, kept
    cams = out / "sparse_prior" / "cameras.txt"
    cams.write_text(cams.read_text() + "# my note\n")
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", out], "changed since", "cameras.txt")
    assert cams.read_text().endswith("# my note\n")
    cams.unlink()
    # a file the user added among the export's: refused, kept; one beside them: kept, untouched
    (out / "sparse_prior" / "notes.txt").write_text("mine")
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", out], "not written by", "notes.txt")
    (out / "sparse_prior" / "notes.txt").rename(out / "notes.txt")
    code, err, _ = cli(capsys, "export", work, "--format", "colmap", "--out", out)
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine" and (out / "images").is_symlink() and cams.is_file()
    # another format into the same folder: the colmap files stay, and stay recorded
    code, err, _ = cli(capsys, "export", work, "--format", "tum", "--out", out)
    assert code == 0, err
    rec = json.loads((out / "export.json").read_text())
    assert rec["complete"] and "images" in rec["written"] and "groundtruth_body.txt" in rec["written"]
    # a killed export's staging folder goes; an older record without hashes is refused
    stale = out / f".staging.{_dead_pid()}.{ds.TEMPORARY_TAG}.tmp"
    (stale / "sparse_prior").mkdir(parents=True)
    code, err, _ = cli(capsys, "export", work, "--format", "opk", "--out", out)
    assert code == 0 and not stale.exists(), err
    (out / "export.json").write_text(json.dumps({"format": "uavbench-export", "files": ["images"], "complete": True}))
    assert_refused(capsys, ["export", work, "--format", "colmap", "--out", out], "without its files' hashes")
    assert (out / "notes.txt").read_text() == "mine" and (out / "images").is_symlink()


def test_run_keeps_the_report_when_it_refuses(work, tmp_path, capsys):
    rep = work / "report.json"
    rep.write_text('{"format": "uavbench-report"}')
    assert_refused(capsys, ["run", "ci-nav-clean", "--out", work], "another scenario")
    assert rep.is_file()
    sc = tmp_path / "tiny.toml"
    sc.write_text(_tiny_toml(work))
    assert_refused(capsys, ["run", sc, "--out", work, "--scheduler", "not a scheduler"], "--scheduler")
    assert rep.is_file()
    assert_refused(capsys, ["run", sc, "--out", work, "--seeds", "0"], "seeds")
    assert rep.is_file()


def _tiny_toml(root: Path) -> str:
    """A scenario file that resolves to the dataset's own scenario."""
    s = json.loads((root / "scenario.json").read_text())
    lines = []
    for k, v in s.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {json.dumps(v)}")
    for k, v in s.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{a} = {json.dumps(b)}" for a, b in v.items()]
    return "\n".join(lines) + "\n"


def test_render_refuses_bad_folders_before_writing(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert_refused(capsys, ["render", "ci-at-clean", "--out", f], "is a file")
    new = tmp_path / "new"
    assert_refused(capsys, ["render", "ci-at-clean", "--out", new, "--frames", "5:2"], "--frames")
    assert not new.exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert_refused(capsys, ["render", "ci-at-clean", "--out", foreign], "not empty")
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    assert_refused(capsys, ["render", "ci-at-clean", "--out", new, "--workers", "-1"], "--workers")


# fmt: off
SCENARIO_REFUSALS = [
    ("inf", 'extends = "ci-at-clean"\n[flight]\naltitude_m = inf\n', ["flight.altitude_m", "finite"]),
    ("nan", 'extends = "ci-at-clean"\n[flight]\nspeed_mps = nan\n', ["flight.speed_mps", "finite"]),
    ("huge-int", 'extends = "ci-at-clean"\n[flight]\naltitude_m = 1' + "0" * 400 + "\n", ["flight.altitude_m"]),
    ("tiny-speed", 'extends = "ci-at-clean"\n[flight]\nspeed_mps = 1e-9\n', ["flight.speed_mps", "limit"]),
    ("too-many-frames", 'extends = "ci-at-clean"\n[flight]\nframe_rate_hz = 99.0\nstrip_length_m = 20000.0\n',
     ["flight.frame_rate_hz", "limit"]),
    ("empty", "", ["empty"]),
    ("binary", b"\x00\xff\xfe\x01", ["UTF-8"]),
    ("bad-toml", "[flight\n", ["not valid TOML"]),
    ("unknown-key", 'extends = "ci-at-clean"\n[flight]\naltitud_m = 3.0\n', ["flight.altitud_m", "unknown"]),
    ("wrong-type", 'extends = "ci-at-clean"\n[flight]\naltitude_m = "high"\n', ["flight.altitude_m", "number"]),
    ("out-of-range", 'extends = "ci-at-clean"\n[flight]\nsidelap = 1.5\n', ["flight.sidelap"]),
    ("bad-extends", 'extends = "no-such"\n', ["no-such"]),
    ("format-conflict", 'extends = "ci-at-clean"\n[render]\nimage_format = "png"\n[realism]\npreset = "survey"\n',
     ["render.image_format = 'png' conflicts with 'jpeg'", "realism.preset 'survey'"]),
    # physical limits (docs/scenario-limits.md)
    ("datum-deep", 'extends = "ci-at-clean"\n[anchor]\nh_m = -1e7\n', ["anchor.h_m", "-500.0, 9000.0"]),
    ("lever-arm-huge", 'extends = "ci-at-clean"\n[camera]\nlever_arm_m = [0.0, 1e9, 0.0]\n',
     ["camera.lever_arm_m (y)"]),
    ("marker-huge", 'extends = "ci-at-clean"\n[markers]\nside_m = 1e6\n', ["markers.side_m"]),
    ("camera-under-terrain", 'extends = "ci-at-clean"\n[flight]\naltitude_m = 2.0\nstrip_count = 1\n',
     ["above the terrain at exposure", "at least 10 m"]),
    ("preset-list", 'extends = "ci-at-clean"\n[realism]\npreset = ["survey"]\n', ["realism.preset", "expected one of"]),
    ("bad-choice", 'extends = "ci-at-clean"\n[flight]\nkind = "circle"\n', ["flight.kind"]),
    ("run-seeds", 'extends = "ci-at-clean"\n[run]\nseeds = 0\n', ["run.seeds"]),
    ("gate-inf", 'extends = "ci-at-clean"\n[gates]\n"x" = { min = 0.0, max = inf, unit = "m" }\n', ["gates.x.max"]),
]
# fmt: on


@pytest.mark.parametrize("case", SCENARIO_REFUSALS, ids=[c[0] for c in SCENARIO_REFUSALS])
def test_bad_scenario_files_are_refused(case, tmp_path, capsys):
    _, text, needles = case
    p = tmp_path / "s.toml"
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    assert_refused(capsys, ["run", p, "--out", tmp_path / "out"], *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", [float("nan"), "abc", None])
def test_gate_fails_a_metric_that_is_not_a_finite_number(value, work, capsys):
    from benchmarks.run import report_inputs

    m = {"at.x": {"unit": "m", "value": value, "seeds": None}}
    rep = {"format": "uavbench-report", "metrics": m, "estimator": "at", "inputs": report_inputs(work, "at"),
           "gates": [{"metric": "at.x", "min": 0.0, "max": 1.0, "unit": "m", "stat": "value"}]}  # fmt: skip
    # as our writer would have written it (NaN it cannot: not JSON, refused when read)
    (work / "report.json").write_text(json.dumps(rep if isinstance(value, float) else sealed(rep)))
    code, err, out = cli(capsys, "gate", work)
    assert code == 1 and "inside [" not in out
    if isinstance(value, float):  # NaN is not JSON (our writers refuse it): the report is refused as damaged
        assert len(err) == 1 and "report.json" in err[0] and "NaN is not a JSON number" in err[0]
    else:
        assert "FAIL" in out


# ----------------------------------------------------------------------------- process hygiene


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.split(")")[-1].split()[0] != "Z"


def test_killing_the_parent_ends_its_workers(work):
    """SIGKILL of a `uavbench match` parent: its pool workers end themselves within seconds."""
    import os
    import signal
    import subprocess
    import sys
    import time

    shutil.rmtree(work / "matching")
    proc = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.cli", "match", str(work), "--workers", "2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"},
    )  # fmt: skip
    deadline = time.time() + 60
    kids: list[int] = []
    while time.time() < deadline and len(kids) < 2:
        time.sleep(0.2)
        kids = [k for k in _children(proc.pid) if _alive(k)]
    assert len(kids) >= 2, "the pool did not start"
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.2)
    assert not any(_alive(k) for k in kids)


def test_match_resumes_with_its_finished_pairs(work, capsys):
    """After a kill in the write phase (outputs and summary gone, pair results kept) a rerun
    reuses every pair and writes the same tie points."""
    out = work / "matching"
    before = (out / "tiepoints.csv").read_bytes()
    code, err, _ = cli(capsys, "match", work, "--workers", "1")  # fills the pair cache
    assert code == 0, err
    pairs = sorted((out / "pairs").glob("*.npz"))
    stamps = {p: p.stat().st_mtime_ns for p in pairs}
    assert pairs
    for f in ("summary.json", "tiepoints.csv", "tracks_truth.csv"):
        (out / f).unlink()
    code, err, _ = cli(capsys, "match", work, "--workers", "1")
    assert code == 0, err
    assert {p: p.stat().st_mtime_ns for p in pairs} == stamps
    assert (out / "tiepoints.csv").read_bytes() == before


def test_render_prints_nothing_stray(tmp_path):
    import os
    import subprocess
    import sys

    sc = tmp_path / "one.toml"
    sc.write_text('extends = "ci-at-clean"\n[flight]\nstrip_count = 1\nstrip_length_m = 30.0\n')
    r = subprocess.run(
        [sys.executable, "-m", "benchmarks.cli", "render", str(sc), "--out", str(tmp_path / "d"), "--workers", "1"],
        capture_output=True, text=True, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"}, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].startswith("dataset:"), r.stdout
