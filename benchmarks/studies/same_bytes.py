"""Two renders (or runs) of one scenario, file by file: what a change left byte-identical, which
images differ only in their metadata (every decoded pixel equal), and what else changed.

    python -m benchmarks.studies.same_bytes OLD_DIR NEW_DIR

The check behind "the clean look's bytes" (docs/measurements/): render the same scenario with
the code before and after a change (``git worktree add`` for the old one) and compare. With
both folders holding a ``report.json``, its metrics are compared too (the run keys, which hold
times, are left out). Prints Markdown; exits 1 if a file differs in anything but metadata.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks.report import without_run_keys
from scenegen.errors import DatasetError
from scenegen.io import storage
from scenegen.io.records import read_json

IMAGE = (".png", ".jpg", ".jpeg")
REPORT = {"metrics": {"*": dict}}


def files(root: Path) -> dict[str, Path]:
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*")) if p.is_file() and p.name[0] != "."}


def compare(old: Path, new: Path) -> dict[str, list[str]]:
    """Relative paths by outcome: identical, pixels (images whose decoded pixels are equal),
    changed, only_old, only_new."""
    a, b = files(old), files(new)
    out: dict[str, list[str]] = {k: [] for k in ("identical", "pixels", "changed", "only_old", "only_new")}
    for rel in sorted(set(a) | set(b)):
        if rel not in b:
            out["only_old"].append(rel)
        elif rel not in a:
            out["only_new"].append(rel)
        elif a[rel].read_bytes() == b[rel].read_bytes():
            out["identical"].append(rel)
        elif rel.lower().endswith(IMAGE) and _same_pixels(a[rel], b[rel]):
            out["pixels"].append(rel)
        else:
            out["changed"].append(rel)
    return out


def _same_pixels(p: Path, q: Path) -> bool:
    try:
        return bool(np.array_equal(storage.decode(p.read_bytes()), storage.decode(q.read_bytes())))
    except DatasetError:
        return False


def metrics_differing(old: Path, new: Path) -> tuple[int, list[str]] | None:
    """(metrics compared, names of those whose values differ) of two runs' report.json; None if
    either has none."""
    if not ((old / "report.json").is_file() and (new / "report.json").is_file()):
        return None
    m0 = without_run_keys(read_json(old / "report.json", REPORT)["metrics"])
    m1 = without_run_keys(read_json(new / "report.json", REPORT)["metrics"])
    names = sorted(set(m0) | set(m1))
    return len(names), [k for k in names if m0.get(k) != m1.get(k)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.studies.same_bytes", description=__doc__.split("\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    a = ap.parse_args(argv)
    old, new = Path(a.old), Path(a.new)
    try:
        got = compare(old, new)
        m = metrics_differing(old, new)
    except (OSError, DatasetError) as e:
        print(f"same_bytes: error: {e}", file=sys.stderr)
        return 1
    print(f"# `{old}` against `{new}`\n")
    print(f"- byte-identical: {len(got['identical'])} files")
    print(f"- images with every decoded pixel equal (their bytes differ): {len(got['pixels'])}")
    for key, label in (("changed", "changed"), ("only_old", "only in the old"), ("only_new", "only in the new")):
        print(f"- {label}: {len(got[key])}" + (": " + ", ".join(got[key][:40]) if got[key] else ""))
    if m is not None:
        n, diff = m
        print(f"- report.json: {n} metrics, {len(diff)} differ" + (": " + ", ".join(diff) if diff else ""))
    return 1 if got["changed"] else 0


if __name__ == "__main__":
    sys.exit(main())
