#!/bin/sh
# RUSTC_WRAPPER of scripts/test: cargo runs `clippy-wrapper.sh path/to/rustc ARGS…` for every crate it compiles.
# This workspace's crates go through clippy-driver (rustc with clippy's lints; CLIPPY_ARGS carries `-D warnings`),
# everything else through rustc itself, unchanged.
#
# Why RUSTC_WRAPPER and not RUSTC_WORKSPACE_WRAPPER (what `cargo clippy` uses): cargo mixes a workspace wrapper into
# the file names of the workspace's units, so under it the foftsim library, its binary and the three crates' libraries
# that `cargo run --release` built were all compiled a second time (≈ 1/3 of the test build's CPU). RUSTC_WRAPPER is
# in neither the file names nor the fingerprints, so the test build reuses those units as they are and compiles only
# what is new: every unit test (each library and binary under cfg(test): the same code with its tests, linted here),
# the integration tests, the benchmarks, gen-openapi. The reused non-test units are linted through their cfg(test)
# builds (nothing in the workspace is cfg(not(test))) and their rustc warnings are refused by scripts/test's first
# build (`--message-format` warnings check).
#
#   FOFTSIM_CLIPPY_ROOT   the workspace root (crates whose CARGO_MANIFEST_DIR is under it are linted)
#   FOFTSIM_CLIPPY_DRIVER the clippy-driver to use
set -eu
case "${CARGO_MANIFEST_DIR:-}/" in
"${FOFTSIM_CLIPPY_ROOT:?the workspace root}"/*) exec "${FOFTSIM_CLIPPY_DRIVER:?a clippy-driver}" "$@" ;;
*) exec "$@" ;;
esac
