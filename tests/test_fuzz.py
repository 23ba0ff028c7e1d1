"""The fuzz suite's bounded run (benchmarks.faults.fuzz; the soak is that script): schema-aware
mutations of every file kind of a small dataset, each read by the project's reader of that kind,
must end in a one-line refusal naming the file or a result identical to the unmutated one."""

from __future__ import annotations

import pytest

from benchmarks.faults import fuzz

PER_KIND = 13  # one draw of every mutation a CSV kind has (5 on any file, 8 by schema)


@pytest.fixture(scope="module")
def outcomes(tiny_dataset):
    bad = []
    counts = fuzz.soak(tiny_dataset.root, PER_KIND * 13, seed=11, on_bad=lambda *x: bad.append(x))
    return counts, bad


def test_every_mutation_is_refused_in_one_line_or_reads_the_same(outcomes):
    counts, bad = outcomes
    assert not bad, "\n".join(f"{k}: {n}: {o}: {m[:160]}" for k, n, o, m in bad[:10])


def test_every_file_kind_was_mutated_and_refused_somewhere(outcomes):
    counts, _ = outcomes
    per = counts.pop("by mutation")
    assert set(counts) == set(fuzz._readers()) - set(fuzz.RUN_KINDS)  # no kind of a dataset was skipped
    for kind, c in counts.items():
        assert c["refused"] > 0 and sum(c.values()) >= 6, (kind, c)
    # the mutations that must read the same did so (a reader that refused everything would pass
    # the first test): rows joined by key, columns read by name, keys nobody reads ignored
    for kind in ("eo/measured.csv", "markers/control.csv"):
        assert per[(kind, "rows reversed", "identical")] + per[(kind, "column added", "identical")] >= 1, kind
    counts["by mutation"] = per


def test_the_classifier_catches_a_silent_reader(tiny_dataset, tmp_path):
    """A reader that ignores its file's content (here: the image count) reads a truncated file as
    'identical'; one that returns what it read reads a changed one as 'silent'."""
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(tiny_dataset.root, root)
    base = fuzz.same
    assert base({"a": [1.0, float("nan")]}, {"a": [1.0, float("nan")]}) and not base([1, 2], [2, 1])
    rel = "eo/true.csv"
    fuzz._apply(root, rel, True, (root / rel).read_text().replace(",0.0,", ",0.25,", 1).encode())
    got = fuzz.classify(lambda d: d.csv(rel).values, tiny_dataset.csv(rel).values, root, rel)
    assert got[0] == "silent"
