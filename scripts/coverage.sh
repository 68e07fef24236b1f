#!/usr/bin/env bash
# Line coverage of the safety code (docs/reliability.md section 5): the
# files mutation testing covers (scripts/safety-code.list), by the core crate's
# unit tests and the integration tests that drive that code.
#
#   scripts/coverage.sh                 report per file (and a total)
#   scripts/coverage.sh --show F        also print file F annotated with counts
#   scripts/coverage.sh --fail-under P  exit 1 if any file's line coverage, or
#                                       the total, is below P percent (CI: 97)
#
# -C instrument-coverage on the project's crates only (a copy of the
# `cargo test` build in target/coverage, scripts/build-own-instrumented.sh),
# then llvm-profdata / llvm-cov of the same LLVM major version as rustc
# (Debian: apt-get install llvm-22 for rustc 1.95; or set LLVM_PROFDATA and
# LLVM_COV). Needs target/debug from `cargo test --locked`.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

show=""
fail_under=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --show) show=${2:?--show needs a file}; shift 2 ;;
    --fail-under) fail_under=${2:?--fail-under needs a percentage}; shift 2 ;;
    *) echo "coverage.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

mapfile -t files < <(grep -v '^#' "$root/scripts/safety-code.list")
# the integration tests that drive this code through the node core
itests=(pacmod_props node_core pacmod_loop tx_check_props speed_offroute fault_matrix)

llvm_major=$(rustc -vV | sed -nE 's/^LLVM version: ([0-9]+).*/\1/p')
pick() { # env override, versioned tool, plain tool
  if [[ -n "${!1:-}" ]]; then echo "${!1}"; return; fi
  command -v "$2-$llvm_major" || command -v "$2" || true
}
profdata=$(pick LLVM_PROFDATA llvm-profdata)
llvmcov=$(pick LLVM_COV llvm-cov)
if [[ -z "$profdata" || -z "$llvmcov" ]]; then
  echo "coverage.sh: llvm-profdata / llvm-cov for LLVM $llvm_major not found (apt-get install llvm-$llvm_major)" >&2
  exit 1
fi
if ! "$llvmcov" --version | grep -q "LLVM version $llvm_major\."; then
  echo "coverage.sh: $llvmcov is not LLVM $llvm_major (rustc's); its profiles would not read" >&2
  exit 1
fi

out="$root/target/coverage"
prof="$out/profraw"
args=(--locked --workspace --exclude e2e-steer-fuzz --lib)
for t in "${itests[@]}"; do args+=(--test "$t"); done
# build (the node crate's unit tests too: one resolution of features for
# both packages, as cargo test; they are not run), then run the chosen
# binaries with one profile file per process
scripts/build-own-instrumented.sh "$out" "-Cinstrument-coverage" \
  test "${args[@]}" --no-run > "$root/target/coverage-build.log" 2>&1 || {
  tail -n 30 "$root/target/coverage-build.log" >&2
  echo "coverage.sh: the instrumented build failed (target/coverage-build.log)" >&2
  exit 1
}
unset RUSTFLAGS CARGO_ENCODED_RUSTFLAGS
export CARGO_TARGET_DIR="$out" RUSTC_WRAPPER="$root/scripts/rustc-own-flags.sh"
export E2E_STEER_OWN_ROOT="$root" E2E_STEER_OWN_RUSTFLAGS="-Cinstrument-coverage"
# "<package> <target kind> <executable>" per test binary
mapfile -t built < <(cargo test "${args[@]}" --no-run --message-format=json 2>/dev/null |
  python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable"):
        pkg = m["package_id"].split("#")[-1].split("@")[0].split("/")[-1]
        print(pkg, m["target"]["kind"][0], m["target"]["name"], m["executable"])
')
bins=()
for line in "${built[@]}"; do
  read -r pkg kind name exe <<<"$line"
  if [[ ( "$name" == e2e_steer_core && "$kind" == lib ) || " ${itests[*]} " == *" $name "* ]]; then
    bins+=("$exe")
  fi
done
[[ ${#bins[@]} -eq $((1 + ${#itests[@]})) ]] || {
  echo "coverage.sh: expected $((1 + ${#itests[@]})) test binaries, found ${#bins[@]}: ${built[*]}" >&2
  exit 1
}
rm -rf "$prof"
mkdir -p "$prof"
for b in "${bins[@]}"; do
  LLVM_PROFILE_FILE="$prof/%p-%m.profraw" "$b" -q 2>&1 | grep -E "^test result|FAILED|panicked" >&2 || true
done
"$profdata" merge -sparse "$prof"/*.profraw -o "$out/merged.profdata"
objects=("${bins[0]}")
for b in "${bins[@]:1}"; do objects+=(-object "$b"); done
echo
echo "line coverage ($(basename "$llvmcov"); unit tests of e2e-steer-core + ${itests[*]}):"
"$llvmcov" report --instr-profile "$out/merged.profdata" "${objects[@]}" \
  --show-region-summary=false --show-branch-summary=false \
  --show-instantiation-summary=false "${files[@]/#/$root/}" | tee "$out/report.txt"
if [[ -n "$fail_under" ]]; then
  # rows: file, functions, missed, executed %, lines, missed, cover %
  below=$(awk -v min="$fail_under" '
    $NF ~ /%$/ && NF == 7 { c = $NF; sub(/%/, "", c); n++; if (c + 0 < min + 0) print $1 " " $NF }
    END { if (n != '"$((${#files[@]} + 1))"') print "(expected '"$((${#files[@]} + 1))"' rows, read " n ")" }
  ' "$out/report.txt")
  if [[ -n "$below" ]]; then
    echo "coverage.sh: line coverage below $fail_under %:" >&2
    echo "$below" >&2
    exit 1
  fi
  echo "coverage.sh: every file and the total at least $fail_under % of lines"
fi
if [[ -n "$show" ]]; then
  "$llvmcov" show --instr-profile "$out/merged.profdata" "${objects[@]}" \
    --show-line-counts "$root/$show"
fi
