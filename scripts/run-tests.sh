#!/usr/bin/env bash
# The test suite (renders small scenes; about two minutes on two cores).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q "$@"
