#!/usr/bin/env bash
# The test suite (renders small scenes, kills and resumes every stage, runs the peers; about nine
# minutes on two cores after the set-up).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q "$@"
