#!/usr/bin/env bash
# The main job on a fresh machine: set up (idempotent), then `theodolite-comp demo`.
# Arguments pass through, e.g. ./demo.sh --out demo_output
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
exec "${THEODOLITE_VENV:-$here/.venv}/bin/theodolite-comp" demo "$@"
