#!/usr/bin/env bash
# Installs schemathesis and openapi-python-client into a venv under ${XDG_CACHE_HOME:-~/.cache}/foftsim (reused
# across runs) and prints the venv's path: the tools of scripts/test-api-external.sh. Needs python3 with venv and
# pip. scripts/test starts it at the beginning, in the background, so the download overlaps the Rust build.
set -euo pipefail
SCHEMATHESIS_VERSION="4.32.5"
OPENAPI_PYTHON_CLIENT_VERSION="0.29.1"
CACHE="${XDG_CACHE_HOME:-$HOME/.cache}/foftsim"
VENV="$CACHE/apitest-venv-st${SCHEMATHESIS_VERSION}-opc${OPENAPI_PYTHON_CLIENT_VERSION}"
if [[ ! -x "$VENV/bin/schemathesis" || ! -x "$VENV/bin/openapi-python-client" ]]; then
    rm -rf "$VENV"
    mkdir -p "$CACHE"
    python3 -m venv "$VENV" >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        "schemathesis==$SCHEMATHESIS_VERSION" "openapi-python-client==$OPENAPI_PYTHON_CLIENT_VERSION" >&2
fi
echo "$VENV"
