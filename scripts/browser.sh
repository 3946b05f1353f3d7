#!/usr/bin/env bash
# Installs Debian's chromium for the browser tests when it is missing (Playwright's own download fails here).
set -euo pipefail
if [ -x /usr/bin/chromium ]; then exit 0; fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "browser: /usr/bin/chromium is missing; install Debian's 'chromium' package" >&2; exit 1
fi
echo "browser: installing chromium with apt-get ..." >&2
DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
