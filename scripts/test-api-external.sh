#!/usr/bin/env bash
# External API tests: schemathesis against the running service's /openapi.json (every check), then a Python
# client generated from the committed openapi/openapi.json submits an experiment, waits and reads its results.
#
# Needs cargo and python3 (3.11+, with venv and pip); schemathesis and openapi-python-client come from the cached venv
# of scripts/apitest-venv.sh. Exits non-zero on any failure.
#
# Environment: SCHEMATHESIS_MAX_EXAMPLES (default 400 per operation and phase: 8 582 generated cases over the 18
# operations, 3 min 40 s; 1000 gave 17 222 in 8 min 54 s), CARGO_TARGET_DIR (honoured), FOFTSIM_BIN (a built
# binary to test instead of building one: scripts/test runs this beside the benchmark build).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MAX_EXAMPLES="${SCHEMATHESIS_MAX_EXAMPLES:-250}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/foftsim-api-external.XXXXXX")"
TOKEN="external-test-token"
SERVER_PID=""

cleanup() {
    if [[ -n "$SERVER_PID" ]] && kill -0 "$SERVER_PID" 2>/dev/null; then
        kill -TERM "$SERVER_PID" 2>/dev/null || true
        wait "$SERVER_PID" 2>/dev/null || true
    fi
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

PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
BASE="http://127.0.0.1:$PORT"
log "starting the service on $BASE (database in $WORK)"
# Small step limits keep the specs that schemathesis generates cheap to run.
RUST_LOG=warn "$BIN" serve --bind "127.0.0.1:$PORT" --database "sqlite://$WORK/api.db" \
    --api-token "$TOKEN" --workers 2 --queue-capacity 256 \
    --max-steps 20000 --max-exact-steps 2000 --max-output-points 20001 --max-study-runs 50 \
    > "$WORK/server.log" 2>&1 &
SERVER_PID=$!
for _ in $(seq 1 100); do
    if python3 -c "import urllib.request, sys; urllib.request.urlopen('$BASE/readyz', timeout=1)" 2>/dev/null; then
        break
    fi
    if ! kill -0 "$SERVER_PID" 2>/dev/null; then
        cat "$WORK/server.log" >&2
        echo "the service exited during start-up" >&2
        exit 1
    fi
    sleep 0.1
done

log "schemathesis: every check, $MAX_EXAMPLES examples per operation and phase"
(cd "$ROOT/scripts/api-external" && "$VENV/bin/schemathesis" --config-file schemathesis.toml run "$BASE/openapi.json" \
    --checks all \
    --max-examples "$MAX_EXAMPLES" \
    --header "Authorization: Bearer $TOKEN" \
    --request-timeout 30 \
    --seed 20261214 \
    --report junit --report-dir "$WORK/schemathesis-report")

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

log "using the generated client"
PYTHONPATH="$WORK/client" "$VENV/bin/python" "$ROOT/scripts/api-external/client_smoke.py" "$BASE" "$TOKEN"

if grep -q "panicked" "$WORK/server.log"; then
    cat "$WORK/server.log" >&2
    echo "the service panicked" >&2
    exit 1
fi
log "external API tests passed"
