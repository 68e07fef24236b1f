#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ and runs each in turn (one process,
# one core, under nice) until a time or an execution budget; prints
# executions, exec/s, corpus and coverage per target and a verdict. Exit
# status 1 if any target crashed, hung, ran out of memory or did not start.
#
#   scripts/fuzz.sh [--seconds N] [--runs N] [TARGET...]
#       every target (or those named), each for N seconds (default 60)
#       or N executions (--runs), whichever comes first
#   scripts/fuzz.sh --ci [--seconds N] [TARGET...]
#       the short run of CI: instruments the project's own crates only and
#       reuses every dependency of the `cargo test` build (below)
#   scripts/fuzz.sh --build-only
#   scripts/fuzz.sh [--ci] --no-build ...
#       run the targets built before (e.g. several runs on several cores,
#       each with its own targets, after one --build-only)
#   scripts/fuzz.sh --list
#
# CI (scripts/test.sh) runs `scripts/fuzz.sh --ci --seconds 5` after
# `cargo test`; the documented long run is
# `scripts/fuzz.sh --seconds 1800 --runs 10000000` (docs/reliability.md
# section 4).
#
# Stable Rust, no cargo-fuzz: the build passes what `cargo fuzz build -s
# none --dev` passes (SanitizerCoverage through -Cpasses/-Cllvm-args, both
# stable options; `--cfg fuzzing`, debug assertions, overflow checks) and
# no sanitizer (the code under test is safe Rust plus libjpeg-turbo,
# sqlite and zstd; a panic, an abort, a hang or running out of memory is
# what we look for). The explicit --target keeps the flags off build
# scripts and proc macros. libfuzzer-sys builds libFuzzer with a C++
# compiler (g++, scripts/setup-system.sh).
#
# --ci: the same flags on the project's crates alone (e2e-steer,
# e2e-steer-core, the fuzz targets), through scripts/build-own-instrumented.sh
# into target/fuzz-ci: a copy of the `cargo test` build whose dependencies
# stay as they are (optimised, not instrumented, no debug assertions), so
# the build is the project's crates only. libFuzzer is then guided by the
# coverage of our code alone; a panic or overflow inside a dependency is
# found by the full build only (an abort or a hang by both).
#
# Seeds: fuzz/seeds/<target>/ (tracked; fuzz/make_seeds.py writes them from
# tests/data; crash inputs found are kept there as crash-<sha1>, replayed by
# `cargo test --test fuzz_seeds`). The corpus grown by runs:
# fuzz/corpus/<target>/; crash inputs: fuzz/artifacts/<target>/; logs:
# fuzz/logs/ (none tracked). Reproduce a crash:
#   fuzz/target/x86_64-unknown-linux-gnu/debug/<target> <input>   (--ci: target/fuzz-ci/debug/<target>)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

seconds=60
runs=""
list=0
build_only=0
no_build=0
ci=0
targets=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --seconds=*) seconds="${1#*=}"; shift ;;
    --runs) runs="$2"; shift 2 ;;
    --runs=*) runs="${1#*=}"; shift ;;
    --list) list=1; shift ;;
    --build-only) build_only=1; shift ;;
    --no-build) no_build=1; shift ;;
    --ci) ci=1; shift ;;
    -h|--help) sed -n '2,45p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
[[ "$seconds" =~ ^[0-9]+$ && "$seconds" -gt 0 ]] || { echo "fuzz.sh: --seconds needs a positive integer, got '$seconds'" >&2; exit 2; }
[[ -z "$runs" || ( "$runs" =~ ^[0-9]+$ && "$runs" -gt 0 ) ]] || { echo "fuzz.sh: --runs needs a positive integer, got '$runs'" >&2; exit 2; }

all=()
for f in fuzz/fuzz_targets/*.rs; do
  name=$(basename "$f" .rs)
  grep -q "^name = \"$name\"" fuzz/Cargo.toml && all+=("$name")
done
if [[ $list == 1 ]]; then printf '%s\n' "${all[@]}"; exit 0; fi
[[ ${#targets[@]} -gt 0 ]] || targets=("${all[@]}")
for t in "${targets[@]}"; do
  [[ " ${all[*]} " == *" $t "* ]] || { echo "fuzz.sh: no target '$t' (have: ${all[*]})" >&2; exit 2; }
done
command -v c++ >/dev/null || { echo "fuzz.sh: a C++ compiler is needed to build libFuzzer (apt-get install g++)" >&2; exit 1; }

triple=x86_64-unknown-linux-gnu
sancov="--cfg fuzzing -Clink-dead-code -Cpasses=sancov-module \
-Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters \
-Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares \
-Cllvm-args=-sanitizer-coverage-stack-depth \
-Cdebug-assertions -Coverflow-checks"
t0=$SECONDS
mkdir -p fuzz/logs
if [[ $ci == 1 ]]; then
  [[ $no_build == 1 ]] || echo "fuzz.sh: building the fuzz targets, the project's crates instrumented (scripts/build-own-instrumented.sh target/fuzz-ci; log fuzz/logs/build.log)" >&2
  bindir=$root/target/fuzz-ci/debug
  # with e2e-steer and e2e-steer-core and a test target, cargo resolves the
  # features as `cargo test` did (fuzz/tests/targets_built.rs), and the
  # test crate stays plain (E2E_STEER_OWN_TESTS=0)
  build=(env E2E_STEER_OWN_TESTS=0 scripts/build-own-instrumented.sh target/fuzz-ci "$sancov"
    build --locked -p e2e-steer -p e2e-steer-core -p e2e-steer-fuzz --test targets_built)
else
  [[ $no_build == 1 ]] || echo "fuzz.sh: building the fuzz targets, every crate instrumented (cargo build --target $triple -p e2e-steer-fuzz into fuzz/target; log fuzz/logs/build.log)" >&2
  bindir=$root/fuzz/target/$triple/debug
  build=(env RUSTFLAGS="$sancov" CARGO_TARGET_DIR="$root/fuzz/target" \
    cargo build --locked -p e2e-steer-fuzz --target "$triple" --bins)
fi
if [[ $no_build == 1 ]]; then
  echo "fuzz.sh: --no-build: running the targets in $bindir" >&2
  for t in "${targets[@]}"; do
    [[ -x "$bindir/$t" ]] || { echo "fuzz.sh: $bindir/$t not built (run with --build-only first)" >&2; exit 1; }
  done
elif ! nice "${build[@]}" > fuzz/logs/build.log 2>&1; then
  tail -n 30 fuzz/logs/build.log >&2
  echo "fuzz.sh: the build failed (fuzz/logs/build.log)" >&2
  exit 1
fi
build_s=$((SECONDS - t0))
echo "fuzz.sh: build took ${build_s} s" >&2
[[ $build_only == 1 ]] && exit 0

failed=0
printf '\n%-16s %12s %8s %10s %7s %7s %7s %7s  %s\n' target executions time_s exec_per_s corpus cov ft rss_mb result
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  log="fuzz/logs/$t.log"
  start=$SECONDS
  # -timeout: one input taking 10 s is a hang; -rss_limit_mb: an input that
  # makes the code allocate 2 GB (or one malloc of that size) is a crash;
  # inputs grow up to the largest seed (libFuzzer's default -max_len). New
  # inputs go to the first directory (fuzz/corpus/<t>), never to the seeds.
  args=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048
        -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/")
  [[ -n "$runs" ]] && args+=(-runs="$runs")
  set +e
  nice "$bindir/$t" "${args[@]}" "fuzz/corpus/$t" "fuzz/seeds/$t" > "$log" 2>&1
  rc=$?
  set -e
  took=$((SECONDS - start))
  final=$(grep -E '^#[0-9]+[[:space:]]+(DONE|pulse|NEW|REDUCE|INITED)' "$log" | tail -n 1 || true)
  cov=$(sed -nE 's/.*cov: ([0-9]+).*/\1/p' <<<"$final")
  ft=$(sed -nE 's/.* ft: ([0-9]+).*/\1/p' <<<"$final")
  execs=$(sed -nE 's/^stat::number_of_executed_units:[[:space:]]+([0-9]+)/\1/p' "$log" | tail -n 1)
  eps=$(sed -nE 's/^stat::average_exec_per_sec:[[:space:]]+([0-9]+)/\1/p' "$log" | tail -n 1)
  rss=$(sed -nE 's/^stat::peak_rss_mb:[[:space:]]+([0-9]+)/\1/p' "$log" | tail -n 1)
  corpus=$(find "fuzz/corpus/$t" -type f | wc -l)
  if [[ $rc == 0 ]]; then
    result=ok
  else
    failed=1
    artifact=$(sed -nE 's/.*Test unit written to (.*)$/\1/p' "$log" | tail -n 1)
    result="FAILED (exit $rc${artifact:+, input $artifact}; log $log)"
    grep -m1 -E "panicked at|ERROR: libFuzzer" "$log" >&2 || true
  fi
  printf '%-16s %12s %8s %10s %7s %7s %7s %7s  %s\n' "$t" "${execs:-?}" "$took" "${eps:-?}" "$corpus" "${cov:-?}" "${ft:-?}" "${rss:-?}" "$result"
done
echo "fuzz.sh: total $((SECONDS - t0)) s (build ${build_s} s)" >&2
if [[ $failed != 0 ]]; then
  echo "fuzz.sh: a target failed; reproduce with $bindir/<target> <input>" >&2
fi
exit $failed
