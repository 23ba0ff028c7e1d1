#!/usr/bin/env bash
# The main job on a small default scenario: `uavbench run ci-at` renders ci-at (34 frames,
# 614 x 514 px, the survey look) into out/ci-at, matches it, runs the GCP-free AT on the tie points (mode a)
# and on paper A's injected-noise block (mode b) for the scenario's Monte-Carlo draws,
# scores, and writes out/ci-at/report.md, report.json and plots/. Resumable; any scenario
# name or TOML file can be given instead.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
S="${1:-ci-at}"
.venv/bin/uavbench run "$S" --out "out/$S"
