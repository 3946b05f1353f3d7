#!/usr/bin/env bash
# The main job: sets up .venv, then runs the HIL rig (`brahma run`, under the default watchdog
# policy: the classical rig — target, controller node and dashboard as separate processes — for
# the reference scenario). It prints
# the dashboard URL and writes runs/<timestamp>/ (MCAP logs, report.html).
# With arguments it runs that brahma command instead, e.g.
#   ./run.sh run --rig hybrid --duration 20      ./run.sh reproduce all --out results
set -euo pipefail
root=$(cd "$(dirname "$0")" && pwd)
"$root/scripts/bootstrap.sh"
if [ $# -eq 0 ]; then set -- run; fi
exec "$root/.venv/bin/brahma" "$@"
