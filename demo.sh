#!/usr/bin/env bash
# The main job on a fresh machine: set up (idempotent), then `theodolite-comp demo`.
# It writes ./demo_output/ (replacing an earlier demo's output there, never
# anything else). Arguments pass through, e.g. ./demo.sh --quick --json report.json
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
exec "${THEODOLITE_VENV:-$here/.venv}/bin/theodolite-comp" demo --force "$@"
