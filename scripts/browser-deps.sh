#!/usr/bin/env bash
# What the browser test (scripts/test-browser.sh) needs on a fresh Debian machine: chromium and Node.js >= 20 with
# npm (Debian packages), and tests/browser's npm packages (npm ci). scripts/test starts it at the beginning, in the
# background, so the downloads overlap the Rust build, and tells test-browser.sh (FOFTSIM_BROWSER_DEPS_READY=1)
# not to run it again.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

if [ ! -x /usr/bin/chromium ]; then
  echo "browser-deps: installing chromium (Debian package)"
  as_root apt-get update -qq
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq chromium >/dev/null
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "browser-deps: installing nodejs and npm (Debian packages)"
  as_root apt-get update -qq
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq nodejs npm >/dev/null
fi
node_major="$(node -p 'process.versions.node.split(".")[0]')"
if [ "$node_major" -lt 20 ]; then
  echo "browser-deps: Node.js >= 20 is needed (playwright-core); found $(node --version)" >&2
  exit 1
fi

(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)
