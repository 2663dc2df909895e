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
# Test harnesses of the packages in FOFTSIM_UNOPTIMISED_TESTS (units compiled with `--test`: a library or binary
# under cfg(test), an integration test) get `-C opt-level=0` after cargo's `-C opt-level=3` (rustc takes the last),
# which is what a plain `cargo test` (the `test` profile) would give them. The test build shares the release
# profile with `cargo run --release` so that no dependency is compiled twice, but it does not need LLVM's optimiser
# for test code that drives the service: the service package's test build (`cargo test --no-run -p foftsim` after
# touching its sources, its library rebuilt too) took 634 s of CPU with them at opt-level 3, 263 s at opt-level 0,
# and its tests ran no slower (`tests/api` 15.9 s, then 13.9 s). The code under test is the same: the integration tests link the release library as
# `cargo run --release` built it, and the libraries' unit tests are the same source at another opt-level (Rust
# defines one result for both; no fast-math). Benchmarks (`harness = false`: no `--test`) and the numerical crates'
# tests (200 000-step checks) are not listed and stay at opt-level 3.
#
#   FOFTSIM_CLIPPY_ROOT          the workspace root (crates whose CARGO_MANIFEST_DIR is under it are linted)
#   FOFTSIM_CLIPPY_DRIVER        the clippy-driver to use
#   FOFTSIM_UNOPTIMISED_TESTS    package names, space-separated, whose test harnesses are compiled at opt-level 0
set -eu
case "${CARGO_MANIFEST_DIR:-}/" in
"${FOFTSIM_CLIPPY_ROOT:?the workspace root}"/*) ;;
*) exec "$@" ;;
esac
driver="${FOFTSIM_CLIPPY_DRIVER:?a clippy-driver}"
case " ${FOFTSIM_UNOPTIMISED_TESTS:-} " in
*" ${CARGO_PKG_NAME:-} "*)
  for arg in "$@"; do
    if [ "$arg" = "--test" ]; then exec "$driver" "$@" -C opt-level=0; fi
  done
  ;;
esac
exec "$driver" "$@"
