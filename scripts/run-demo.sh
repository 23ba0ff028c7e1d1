#!/usr/bin/env bash
# The main job on a small default scenario: render ci-at (34 frames, 614 x 514 px) into
# out/ci-at, match it, run the GCP-free AT on the tie points (mode a) and on paper A's
# injected-noise block (mode b), and print the RMSE table; results in out/ci-at/at/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
S="${1:-ci-at}"
.venv/bin/uavbench render "$S" --out "out/$S"
.venv/bin/uavbench match "out/$S"
.venv/bin/uavbench at "out/$S"
