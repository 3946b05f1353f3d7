#!/usr/bin/env bash
# The test command: sets up .venv, checks style with ruff, runs the whole test suite.
# Extra arguments go to pytest, e.g. ./test.sh tests/model -x
set -euo pipefail
root=$(cd "$(dirname "$0")" && pwd)
"$root/scripts/bootstrap.sh"
"$root/scripts/browser.sh" || echo "test.sh: no chromium; the browser tests will be skipped" >&2
cd "$root"
.venv/bin/ruff check brahma tests bench
exec .venv/bin/python -m pytest "$@"
