#!/usr/bin/env bash
# Builds (or tests) with extra rustc flags on this project's own crates
# only, reusing every dependency compiled by the plain `cargo test` build:
#
#   scripts/build-own-instrumented.sh DEST "RUSTC FLAGS" CARGO-SUBCOMMAND ARGS...
#
# DEST (a target directory, e.g. target/fuzz-ci) becomes a copy of
# target/debug's libraries, build-script outputs and fingerprints (not the
# test executables, not the incremental caches), the fingerprints of the
# project's crates are removed, and cargo runs with CARGO_TARGET_DIR=DEST
# and scripts/rustc-own-flags.sh as RUSTC_WRAPPER, which adds the flags to
# the project's crates alone. Cargo does not fingerprint the wrapper, so the
# dependencies stay fresh and only the project's crates are compiled again.
# target/debug itself is not touched (its artefacts stay uninstrumented).
#
# Used by scripts/fuzz.sh --ci (SanitizerCoverage) and scripts/coverage.sh
# (-C instrument-coverage).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
[[ $# -ge 3 ]] || { sed -n '2,17p' "$0" >&2; exit 2; }
dest=$1
flags=$2
shift 2
case "$dest" in /*) ;; *) dest="$root/$dest" ;; esac
src="$root/target/debug"
if [[ ! -d "$src/deps" || ! -d "$src/.fingerprint" ]]; then
  echo "build-own-instrumented.sh: no cargo build in target/debug to reuse (run cargo test --locked first)" >&2
  exit 1
fi
t0=$SECONDS
rm -rf "$dest"
mkdir -p "$dest/debug/deps"
cp -a "$src/build" "$src/.fingerprint" "$dest/debug/"
# libraries, metadata and dep-info; not the executables (no dot in the name)
find "$src/deps" -maxdepth 1 -type f -name '*.*' -exec cp -a -t "$dest/debug/deps" {} +
rm -rf "$dest"/debug/.fingerprint/e2e-steer-*
echo "build-own-instrumented.sh: copied the cargo test build to ${dest#"$root"/} in $((SECONDS - t0)) s" >&2
unset RUSTFLAGS CARGO_ENCODED_RUSTFLAGS
CARGO_TARGET_DIR="$dest" \
  RUSTC_WRAPPER="$root/scripts/rustc-own-flags.sh" \
  E2E_STEER_OWN_ROOT="$root" \
  E2E_STEER_OWN_RUSTFLAGS="$flags" \
  cargo "$@"
