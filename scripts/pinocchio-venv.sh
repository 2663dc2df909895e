#!/usr/bin/env bash
# Installs PyPI `pin` (Pinocchio) and `example-robot-data` into a venv under ${XDG_CACHE_HOME:-~/.cache}/foftsim
# (reused across runs) and prints its python's path: the reference for crates/urdf/tests/pinocchio.rs and the
# dynamics benchmark, through FOFTSIM_PINOCCHIO_PYTHON (scripts/test sets it). Needs python3 with venv and pip.
set -euo pipefail
PIN_VERSION="4.1.0"
ERD_VERSION="6.0.0"
CACHE="${XDG_CACHE_HOME:-$HOME/.cache}/foftsim"
VENV="$CACHE/pin-venv-pin${PIN_VERSION}-erd${ERD_VERSION}"
if ! "$VENV/bin/python" -c "import pinocchio" >/dev/null 2>&1; then
    rm -rf "$VENV"
    mkdir -p "$CACHE"
    python3 -m venv "$VENV" >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        "pin==$PIN_VERSION" "example-robot-data==$ERD_VERSION" >&2
fi
echo "$VENV/bin/python"
