#!/usr/bin/env bash
# The test command: set up (idempotent), then lint, type check and the tests.
# DDS stays on this machine: every test process claims a ROS_DOMAIN_ID of its
# own and sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (test/conftest.py).
#   ./test.sh                 everything
#   ./test.sh -k geodesy      pytest arguments pass through
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
# shellcheck disable=SC1091
. "${THEODOLITE_VENV:-$here/.venv}/bin/activate"
cd "$here"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY
echo "[test] ruff check"
ruff check .
ruff format --check .
echo "[test] mypy"
mypy
echo "[test] import layers (.importlinter)"
lint-imports --no-cache
echo "[test] pytest"
python -m pytest "$@"
