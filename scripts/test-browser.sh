#!/usr/bin/env bash
# The dashboard's browser test: builds and starts the real service on a free port with a temporary database, drives
# web/ in headless Chromium (Debian's package) with playwright-core, and stops the service. Exits non-zero on failure.
# Installs what it needs on a fresh machine (scripts/browser-deps.sh: chromium and Node.js from apt, tests/browser's
# npm packages), unless FOFTSIM_BROWSER_DEPS_READY=1 says scripts/test has already done so.
#
# Two passes (FOFTSIM_BROWSER_BACKENDS, default "sqlite postgres", says which run):
#   sqlite    every browser test against `foftsim serve --database sqlite://…` (the embedded default);
#   postgres  the main dashboard test (the page loads; submit a comparison from the form, both progress bars to
#             100 %, the charts drawn, the metrics the API reports; no console error) against the scale-out
#             deployment: `foftsim serve --database postgres://… --workers 0` and one `foftsim worker` with a file
#             blob store, on a throwaway cluster (scripts/pg-cluster.sh); then the cluster's rows are checked to be
#             those runs, committed by that worker. Its screenshots go to artifacts/postgres/ (FOFTSIM_ARTIFACTS).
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
pid=""
worker_pid=""
pg_url=""
stop_all() {
  for p in "$pid" "$worker_pid"; do
    if [ -n "$p" ]; then
      kill "$p" 2>/dev/null || true
      wait "$p" 2>/dev/null || true
    fi
  done
  pid=""
  worker_pid=""
}
cleanup() {
  stop_all
  if [ -n "$pg_url" ]; then bash scripts/pg-cluster.sh stop "$pg_url" || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT

# Starts `foftsim serve` with the given flags on a free port, logging to $log; sets pid and url, waits until healthy
# and checks that it serves the dashboard.
start_service() {
  local port
  port="$(node -e 'const s=require("net").createServer();s.listen(0,"127.0.0.1",()=>{console.log(s.address().port);s.close()})')"
  "$bin" serve --bind "127.0.0.1:$port" "$@" >"$log" 2>&1 &
  pid=$!
  url="http://127.0.0.1:$port"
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
  echo "test-browser: service up at $url (log: ${log#"$root/"})"
  # The service serves web/ at / (ServeDir); the test drives that page and nothing else.
  if ! node -e 'fetch(process.argv[1]).then(async (r) => process.exit(r.ok && (await r.text()).includes("foftsim dashboard") ? 0 : 1), () => process.exit(1))' "$url/"; then
    echo "test-browser: FAILED: the service does not serve the dashboard at $url/ (is web/ where --web-dir points?)" >&2
    exit 1
  fi
}
healthy() { node -e 'fetch(process.argv[1]).then((r) => process.exit(r.ok ? 0 : 1), () => process.exit(1))' "$url/healthz"; }

backends="${FOFTSIM_BROWSER_BACKENDS:-sqlite postgres}"
status=0

if [[ " $backends " == *" sqlite "* ]]; then
  log="$root/artifacts/service.log"
  start_service --database "sqlite://$tmp/foftsim.db"
  FOFTSIM_URL="$url" node --test --test-concurrency=1 --test-timeout=170000 tests/browser/dashboard.test.mjs tests/browser/study.test.mjs tests/browser/models.test.mjs tests/browser/ndof.test.mjs tests/browser/robot.test.mjs || status=$?
  if [ "$status" -ne 0 ]; then
    echo "test-browser: FAILED; the service log follows" >&2
    tail -n 50 "$log" >&2 || true
    exit "$status"
  fi
  stop_all
fi

if [[ " $backends " == *" postgres "* ]]; then
  t0=$SECONDS
  bash scripts/pg-install.sh
  pg_url="$(bash scripts/pg-cluster.sh start --watch $$)"
  mkdir -p "$tmp/blobs" artifacts/postgres
  log="$root/artifacts/service-postgres.log"
  worker_log="$root/artifacts/worker-postgres.log"
  start_service --database "$pg_url" --workers 0 --blob-store "file://$tmp/blobs"
  "$bin" worker --database "$pg_url" --blob-store "file://$tmp/blobs" --name browser-test-worker \
    >"$tmp/worker.out" 2>"$worker_log" &
  worker_pid=$!
  # The main dashboard test only: the page, a comparison submitted from the form through to its charts and metrics,
  # and a console free of errors (UPDATE_SCREENSHOTS is for the SQLite pass's pictures).
  FOFTSIM_URL="$url" FOFTSIM_ARTIFACTS="$root/artifacts/postgres" UPDATE_SCREENSHOTS="" \
    node --test --test-concurrency=1 --test-timeout=170000 \
    --test-name-pattern='^(the page loads|comparison preset|no console errors)' tests/browser/dashboard.test.mjs ||
    status=$?
  # On PostgreSQL for real: the compared runs are the cluster's rows, committed by the worker process (the API has
  # no workers), and their trajectories are in the blob store.
  rows="$(bash scripts/pg-cluster.sh psql "$pg_url" -tA -F ' ' -c \
    "SELECT e.controller, e.status, e.worker, t.blob_key IS NOT NULL FROM experiments e
       LEFT JOIN trajectories t ON t.experiment_id = e.id ORDER BY e.controller")" || status=1
  stop_all
  expected="foftntsm succeeded browser-test-worker t
ftsmc succeeded browser-test-worker t"
  if [ "$status" -eq 0 ] && [ "$rows" != "$expected" ]; then
    printf 'test-browser: FAILED: the cluster holds\n%s\ninstead of the two compared runs committed by the worker:\n%s\n' \
      "$rows" "$expected" >&2
    status=1
  fi
  blobs="$(find "$tmp/blobs" -type f | wc -l)"
  if [ "$status" -eq 0 ] && [ "$blobs" -ne 2 ]; then
    echo "test-browser: FAILED: $blobs objects in the blob store instead of the 2 trajectories" >&2
    status=1
  fi
  if [ "$status" -ne 0 ]; then
    echo "test-browser: FAILED on PostgreSQL; the service's and the worker's logs follow" >&2
    tail -n 50 "$log" "$worker_log" >&2 || true
    exit "$status"
  fi
  echo "test-browser: PostgreSQL pass: the comparison's 2 runs in the cluster, committed by the worker process," \
    "trajectories in the blob store ($((SECONDS - t0)) s)"
fi
exit "$status"
