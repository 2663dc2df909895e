#!/usr/bin/env bash
# The dashboard's browser test: builds and starts the real service on a free port with a temporary database, drives
# web/ in headless Chromium (Debian's package) with playwright-core, and stops the service. Exits non-zero on failure.
# Installs what it needs on a fresh machine (scripts/browser-deps.sh: chromium and Node.js from apt, tests/browser's
# npm packages), unless FOFTSIM_BROWSER_DEPS_READY=1 says scripts/test has already done so.
#
#   scripts/test-browser.sh            # CARGO_TARGET_DIR is respected; screenshots land in artifacts/
#   FOFTSIM_BIN=path/to/foftsim scripts/test-browser.sh    # that binary, without building one
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
mkdir -p artifacts

if [ "${FOFTSIM_BROWSER_DEPS_READY:-}" != 1 ]; then
  bash scripts/browser-deps.sh
fi

if [ -n "${FOFTSIM_BIN:-}" ]; then
  bin="$FOFTSIM_BIN"
else
  echo "test-browser: building the release binary"
  cargo build --release --locked --bin foftsim
  target_dir="${CARGO_TARGET_DIR:-$root/target}"
  bin="$target_dir/release/foftsim"
fi

tmp="$(mktemp -d)"
port="$(node -e 'const s=require("net").createServer();s.listen(0,"127.0.0.1",()=>{console.log(s.address().port);s.close()})')"
log="$root/artifacts/service.log"
"$bin" serve --bind "127.0.0.1:$port" --database "sqlite://$tmp/foftsim.db" >"$log" 2>&1 &
pid=$!
cleanup() {
  kill "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT

url="http://127.0.0.1:$port"
healthy() { node -e 'fetch(process.argv[1]).then((r) => process.exit(r.ok ? 0 : 1), () => process.exit(1))' "$url/healthz"; }
for _ in $(seq 1 150); do
  if healthy; then break; fi
  if ! kill -0 "$pid" 2>/dev/null; then
    echo "test-browser: the service exited early; its log:" >&2
    cat "$log" >&2
    exit 1
  fi
  sleep 0.2
done
healthy || { echo "test-browser: the service did not become healthy; log in $log" >&2; cat "$log" >&2; exit 1; }
echo "test-browser: service up at $url (log: artifacts/service.log)"

# The service serves web/ at / (ServeDir); the test drives that page and nothing else.
if ! node -e 'fetch(process.argv[1]).then(async (r) => process.exit(r.ok && (await r.text()).includes("foftsim dashboard") ? 0 : 1), () => process.exit(1))' "$url/"; then
  echo "test-browser: FAILED: the service does not serve the dashboard at $url/ (is web/ where --web-dir points?)" >&2
  exit 1
fi

status=0
FOFTSIM_URL="$url" node --test --test-concurrency=1 --test-timeout=170000 tests/browser/dashboard.test.mjs tests/browser/study.test.mjs tests/browser/models.test.mjs tests/browser/ndof.test.mjs tests/browser/robot.test.mjs || status=$?
if [ "$status" -ne 0 ]; then
  echo "test-browser: FAILED; the service log follows" >&2
  tail -n 50 "$log" >&2 || true
fi
exit "$status"
