#!/usr/bin/env bash
# The main job on a small default scenario: render ci-at (34 frames, 614 x 514 px) into out/ci-at.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/uavbench render "${1:-ci-at}" --out "out/${1:-ci-at}"
