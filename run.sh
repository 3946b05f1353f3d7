#!/usr/bin/env bash
# The main job: sets up .venv, then regenerates every thesis reproduction into results/.
# Extra arguments go to `brahma reproduce`, e.g. ./run.sh kinematics --out /tmp/r
set -euo pipefail
root=$(cd "$(dirname "$0")" && pwd)
"$root/scripts/bootstrap.sh"
if [ $# -eq 0 ]; then set -- all --out "$PWD/results"; fi
exec "$root/.venv/bin/brahma" reproduce "$@"
