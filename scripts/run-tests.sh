#!/usr/bin/env bash
# The test suite (renders small scenes, kills and resumes every stage, runs the peers) in two
# pytest-xdist workers: on two cores 13 min instead of 17.6 min serially (measured in one stop,
# docs/throughput.md "The test suite"). UAVBENCH_TEST_WORKERS=N sets the workers (0: serial);
# further arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m pytest -q -n "${UAVBENCH_TEST_WORKERS:-2}" "$@"
