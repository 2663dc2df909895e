#!/usr/bin/env bash
# External API tests: schemathesis against the running service's /openapi.json (every check), then a Python
# client generated from the committed openapi/openapi.json submits an experiment, waits and reads its results.
# Then the generated client's scenario once more against the scale-out deployment: `foftsim serve --database
# postgres://… --workers 0` (the API alone) and one `foftsim worker` process on a throwaway PostgreSQL cluster
# (scripts/pg-cluster.sh) with a file blob store; checked to be on PostgreSQL by reading the rows in the cluster and
# the worker's counters (schemathesis is not run again there: the store's conformance suite covers the backend).
#
# Needs cargo and python3 (3.11+, with venv and pip); schemathesis and openapi-python-client come from the cached venv
# of scripts/apitest-venv.sh; PostgreSQL's binaries from scripts/pg-install.sh. Exits non-zero on any failure.
#
# Environment: SCHEMATHESIS_MAX_EXAMPLES (default 120 per operation and phase, 40 before issue 7; on 18 operations 400
# generated 8 582 cases in 3 min 40 s idle and 1000 gave 17 222 in 8 min 54 s; beside the test build, niced, 400 took
# longer than the build itself and held the Rust tests back, and 250 finished 67 s after it), CARGO_TARGET_DIR (honoured), FOFTSIM_BIN (a built
# binary to test instead of building one: scripts/test runs this beside the benchmark build),
# FOFTSIM_API_EXTERNAL_BACKENDS (default "sqlite postgres": which passes run).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MAX_EXAMPLES="${SCHEMATHESIS_MAX_EXAMPLES:-120}"
BACKENDS="${FOFTSIM_API_EXTERNAL_BACKENDS:-sqlite postgres}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/foftsim-api-external.XXXXXX")"
TOKEN="external-test-token"
SERVER_PID=""
WORKER_PID=""
PG_URL=""

stop_process() { # pid: SIGTERM, then wait for it
    if [[ -n "$1" ]] && kill -0 "$1" 2>/dev/null; then
        kill -TERM "$1" 2>/dev/null || true
        wait "$1" 2>/dev/null || true
    fi
}
cleanup() {
    stop_process "$SERVER_PID"
    stop_process "$WORKER_PID"
    if [[ -n "$PG_URL" ]]; then bash "$ROOT/scripts/pg-cluster.sh" stop "$PG_URL" || true; fi
    rm -rf "$WORK"
}
trap cleanup EXIT

log() { printf '== %s\n' "$*"; }

if [[ -n "${FOFTSIM_BIN:-}" ]]; then
    BIN="$FOFTSIM_BIN"
else
    log "building the release binary"
    (cd "$ROOT" && cargo build --release --quiet --bin foftsim)
    TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
    BIN="$TARGET_DIR/release/foftsim"
fi

log "preparing the Python tools (scripts/apitest-venv.sh)"
VENV="$(bash "$ROOT/scripts/apitest-venv.sh")"

# Small step limits keep the specs that schemathesis generates cheap to run (the same for the API and the worker).
LIMITS=(--max-steps 20000 --max-exact-steps 2000 --max-output-points 20001)

# Starts `foftsim serve` on a free port with the given flags (log in $WORK/$1.log); sets SERVER_PID and BASE and
# waits until /readyz answers 200.
start_service() {
    local name="$1"
    shift
    local port
    port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
    BASE="http://127.0.0.1:$port"
    log "starting the service on $BASE ($name)"
    RUST_LOG=warn "$BIN" serve --bind "127.0.0.1:$port" --api-token "$TOKEN" "${LIMITS[@]}" --max-study-runs 50 \
        "$@" > "$WORK/$name.log" 2>&1 &
    SERVER_PID=$!
    for _ in $(seq 1 100); do
        if python3 -c "import urllib.request, sys; urllib.request.urlopen('$BASE/readyz', timeout=1)" 2>/dev/null; then
            return 0
        fi
        if ! kill -0 "$SERVER_PID" 2>/dev/null; then
            cat "$WORK/$name.log" >&2
            echo "the service exited during start-up" >&2
            exit 1
        fi
        sleep 0.1
    done
    cat "$WORK/$name.log" >&2
    echo "the service was not ready within 10 s" >&2
    exit 1
}

no_panic() { # log file
    if grep -q "panicked" "$1"; then
        cat "$1" >&2
        echo "a process panicked (its log above)" >&2
        exit 1
    fi
}

log "generating a Python client from the committed openapi/openapi.json"
cat > "$WORK/opc.yaml" <<'YAML'
project_name_override: foftsim_client
package_name_override: foftsim_client
# openapi-python-client 0.29.1 types a request body of two media types (POST /models) as `… | Unset` without
# importing `Unset`: the hook adds the import.
post_hooks:
  - "sed -i 's/^from ...types import Response, UNSET$/from ...types import Response, UNSET, Unset/' api/models/upload_model.py"
# The URDF routes speak application/xml, which the generator has no type for: it sends and reads raw bytes.
content_type_overrides:
  application/xml: application/octet-stream
YAML
"$VENV/bin/openapi-python-client" generate --path "$ROOT/openapi/openapi.json" --meta none \
    --config "$WORK/opc.yaml" --output-path "$WORK/client/foftsim_client" --fail-on-warning

# Runs the generated client's scenario against $BASE; its output in $WORK/$1.client.
use_client() {
    log "using the generated client ($1)"
    PYTHONPATH="$WORK/client" "$VENV/bin/python" "$ROOT/scripts/api-external/client_smoke.py" "$BASE" "$TOKEN" |
        tee "$WORK/$1.client"
}

if [[ " $BACKENDS " == *" sqlite "* ]]; then
    start_service sqlite --database "sqlite://$WORK/api.db" --workers 2 --queue-capacity 256

    log "schemathesis: every check, $MAX_EXAMPLES examples per operation and phase"
    (cd "$ROOT/scripts/api-external" && "$VENV/bin/schemathesis" --config-file schemathesis.toml run "$BASE/openapi.json" \
        --checks all \
        --max-examples "$MAX_EXAMPLES" \
        --header "Authorization: Bearer $TOKEN" \
        --request-timeout 30 \
        --seed 20261214 \
        --report junit --report-dir "$WORK/schemathesis-report")

    use_client sqlite
    stop_process "$SERVER_PID"
    SERVER_PID=""
    no_panic "$WORK/sqlite.log"
fi

if [[ " $BACKENDS " == *" postgres "* ]]; then
    # The scale-out deployment: a throwaway cluster (removed by cleanup, or by its watchdog if this shell is killed),
    # the API alone and one worker process, sharing the database and a file blob store.
    bash "$ROOT/scripts/pg-install.sh"
    log "starting a throwaway PostgreSQL cluster (scripts/pg-cluster.sh)"
    PG_URL="$(bash "$ROOT/scripts/pg-cluster.sh" start --watch $$)"
    BLOBS="$WORK/blobs"
    mkdir -p "$BLOBS"
    start_service postgres --database "$PG_URL" --workers 0 --blob-store "file://$BLOBS"
    RUST_LOG=warn "$BIN" worker --database "$PG_URL" --blob-store "file://$BLOBS" --concurrency 2 \
        --name api-external-worker "${LIMITS[@]}" > "$WORK/worker.out" 2> "$WORK/worker.log" &
    WORKER_PID=$!

    use_client postgres
    # The worker's counters (one JSON line on standard output at shutdown) say it ran every run: the API process
    # has no workers of its own.
    stop_process "$WORKER_PID"
    WORKER_PID=""
    stop_process "$SERVER_PID"
    SERVER_PID=""
    no_panic "$WORK/postgres.log"
    no_panic "$WORK/worker.log"
    psql() { bash "$ROOT/scripts/pg-cluster.sh" psql "$PG_URL" -tA "$@"; }
    experiment="$(sed -n 's/.* experiment \([0-9a-f-]*\) succeeded.*/\1/p' "$WORK/postgres.client")"
    study="$(sed -n 's/.* study \([0-9a-f-]*\) succeeded.*/\1/p' "$WORK/postgres.client")"
    cancelled="$(sed -n 's/.* experiment \([0-9a-f-]*\) cancelled.*/\1/p' "$WORK/postgres.client")"
    "$VENV/bin/python" - "$WORK/worker.out" "$experiment" "$study" "$BLOBS" \
        "$(psql -c "SELECT count(*) FROM experiments e JOIN trajectories t ON t.experiment_id = e.id WHERE e.status = 'cancelled'")" \
        "$cancelled" \
        "$(psql -c "SELECT status || ' ' || coalesce(worker, '-') FROM experiments WHERE id = '$experiment'")" \
        "$(psql -c "SELECT count(*) FROM experiments WHERE study_id = '$study' AND status = 'succeeded'")" \
        "$(psql -c "SELECT count(*) FROM experiments WHERE status = 'succeeded'")" \
        "$(psql -c "SELECT blob_key FROM trajectories WHERE experiment_id = '$experiment'")" <<'PY'
import json, os, sys
worker_out, experiment, study, blobs, cancelled_stored, cancelled, row, children, succeeded, blob_key = sys.argv[1:]
assert experiment and study, "the client's summary line names no experiment or study"
stats = json.loads(open(worker_out).read().strip().splitlines()[-1])
# The experiment row in the cluster, finished by the worker process (stamped with its --name).
assert row == "succeeded api-external-worker", row
assert children == "6", f"study children succeeded in the cluster: {children}"
# Every run that succeeded is one the worker committed (the API process runs none with --workers 0).
assert stats["succeeded"] == int(succeeded) >= 7, (stats, succeeded)
assert stats["failed"] == 0, stats
# The cancelled run, if the worker had claimed it before the cancel, was stopped by the worker's cancellation check
# or its commit was refused (the row was no longer the worker's): either way its result was dropped (no cancelled
# row has a trajectory). Every other claim was committed.
assert stats["stopped"] + stats["refused"] <= (1 if cancelled else 0), (stats, cancelled)
assert stats["succeeded"] + stats["stopped"] + stats["refused"] == stats["claimed"], stats
assert cancelled_stored == "0", f"{cancelled_stored} cancelled rows have a stored trajectory"
# The trajectory went to the blob store: its key is in the row and the object is in the directory.
assert blob_key.startswith(f"trajectories/{experiment}/"), blob_key
assert os.path.isfile(os.path.join(blobs, blob_key)), f"no blob {blob_key} under {blobs}"
print(f"on PostgreSQL: experiment {experiment} and the 6 children of study {study} in the cluster, "
      f"{stats['succeeded']} runs committed by the worker process, the trajectory in the blob store")
PY
fi
log "external API tests passed"
