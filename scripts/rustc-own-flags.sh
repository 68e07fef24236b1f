#!/bin/sh
# A RUSTC_WRAPPER that adds $E2E_STEER_OWN_RUSTFLAGS to the compilation of
# this project's own crates only (the libraries, binaries and tests under
# the project root), never to a dependency from the registry nor to a build
# script. Cargo does not count the wrapper in its fingerprints, so a target
# directory built without it keeps every dependency: a copy of the
# `cargo test` build, with the fingerprints of the project's crates removed,
# rebuilds just those crates instrumented. Used by scripts/fuzz.sh --ci
# (SanitizerCoverage for libFuzzer) and scripts/coverage.sh
# (-C instrument-coverage).
#
# cargo calls it as: rustc-own-flags.sh RUSTC ARGS...
# E2E_STEER_OWN_ROOT: the project root (absolute); sources given relative
# to the workspace, or under this root, are the project's.
# E2E_STEER_OWN_TESTS=0: leave test harness crates (rustc --test) plain too
# (a libFuzzer build has no use for instrumented tests, and they could not
# link the coverage callbacks without libFuzzer).
set -eu
rustc=$1
shift
own=0
build_script=0
test_crate=0
prev=""
for a in "$@"; do
  case "$prev" in
    --crate-name) case "$a" in build_script_*) build_script=1 ;; esac ;;
  esac
  [ "$a" = "--test" ] && test_crate=1
  case "$a" in
    *.rs)
      case "$a" in
        /*) case "$a" in "${E2E_STEER_OWN_ROOT:?}"/*) own=1 ;; esac ;;
        *) own=1 ;;
      esac
      ;;
  esac
  prev=$a
done
if [ "$test_crate" = 1 ] && [ "${E2E_STEER_OWN_TESTS:-1}" = 0 ]; then
  own=0
fi
if [ "$own" = 1 ] && [ "$build_script" = 0 ]; then
  # word splitting of the flag list is intended
  # shellcheck disable=SC2086
  exec "$rustc" "$@" ${E2E_STEER_OWN_RUSTFLAGS:-}
fi
exec "$rustc" "$@"
