#!/usr/bin/env bash
# Mutation testing of the safety code with cargo-mutants (docs/reliability.md
# section 5): every mutant of the files in scripts/safety-code.list, each
# tested by the core crate's unit tests (the tests beside the code).
#
#   scripts/mutants.sh [--list] [-j N] [-o DIR] [-f FILE]... [-- CARGO-MUTANTS ARGS]
#
# -j N: N shards at once (cargo-mutants --shard k/N, each in its own copy).
# -o DIR: output under DIR instead of out/mutants.
# Tests: the core crate's unit tests and its integration tests pacmod_props,
# pacmod_loop, tx_check_props and tx_check_upstream (feature
# fault-injection). Mutants run in random order (--shuffle), so a run cut
# short is a random sample. Output: out/mutants/<group>/mutants.out/
# (caught.txt, missed.txt, unviable.txt, timeout.txt, outcomes.json; groups
# scheduler and rest, below) and a summary with the score,
# caught / (caught + missed). Needs cargo-mutants (`cargo install --locked
# cargo-mutants`; measured with 27.1.0) and, to reuse the dependencies, the
# `cargo test` build in target/ (copied into each scratch tree). The core
# crate is built at opt-level 0 here (the dev profile has 3) so that each
# mutant compiles in seconds; its dependencies stay optimised.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

mapfile -t files < <(grep -v '^#' "$root/scripts/safety-code.list")
jobs=1
out_base=out/mutants
list=0
chosen=()
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --list) list=1; shift ;;
    -j|--jobs) jobs="$2"; shift 2 ;;
    -f|--file) chosen+=("$2"); shift 2 ;;
    -o|--out) out_base="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "mutants.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ ${#chosen[@]} -gt 0 ]] && files=("${chosen[@]}")
command -v cargo-mutants >/dev/null || {
  echo "mutants.sh: cargo-mutants not found (cargo install --locked cargo-mutants)" >&2
  exit 1
}
# with the feature fault-injection: the planted upstream bugs of the
# transmit check's tests (tx_check_upstream) are code of the controller too
tests=(--features fault-injection --cargo-test-arg=--lib)
for t in pacmod_props pacmod_loop tx_check_props tx_check_upstream; do tests+=("--cargo-test-arg=--test=$t"); done
# The three scheduler tests that simulate 60 s in 0.1 ms steps take 10 s at
# opt-level 0 and drive CommandScheduler alone: the mutants of the other
# files run without them (they cannot fail there), scheduler.rs with them.
slow=(expected_setpoints_find_the_bus_free setpoints_told_late_still_find_the_bus_free
      slow_setpoints_find_the_bus_free_when_the_window_reaches_them)
sched=()
rest=()
for f in "${files[@]}"; do
  case "$f" in */pacmod/scheduler.rs) sched+=(-f "$f") ;; *) rest+=(-f "$f") ;; esac
done
if [[ $list == 1 ]]; then
  cargo mutants --list -p e2e-steer-core "${sched[@]}" "${rest[@]}" "${extra[@]}"
  exit 0
fi
# Each shard runs cargo-mutants --in-place in its own scratch copy of the
# tree (out/mutants/<group>-<k>/tree: the sources and target/debug copied
# with their mtimes, so every dependency stays fresh; cargo-mutants' own
# copy does not keep mtimes and rebuilds all). -j N runs N shards at once.
run_group() { # group name, then cargo-mutants file args and test args
  local name=$1
  shift
  local pids=() k
  for ((k = 0; k < jobs; k++)); do
    local dir="$out_base/$name-$k"
    rm -rf "$dir"
    mkdir -p "$dir/tree/target"
    tar -C "$root" --exclude=./target --exclude=./out --exclude=./.git \
      --exclude=./.venv --exclude=./.venv-train --exclude=./fuzz/target \
      --exclude=./fuzz/corpus --exclude=./models/reference -cf - . |
      tar -C "$dir/tree" -xf -
    # not the incremental caches (the baseline build makes its own); do not
    # build in this checkout while the copy runs
    mkdir -p "$dir/tree/target/debug"
    local e
    for e in target/debug/*; do
      [[ "$e" == target/debug/incremental ]] || cp -a "$e" "$dir/tree/target/debug/"
    done
    cp -a target/debug/.fingerprint "$dir/tree/target/debug/"
    echo "mutants.sh: group $name, shard $k/$jobs (log $dir/run.log)" >&2
    (
      cd "$dir/tree"
      nice cargo mutants -p e2e-steer-core --in-place \
        --shard "$k/$jobs" --shuffle \
        --output "$root/$dir" \
        --cargo-arg=--locked \
        "--cargo-arg=--config=profile.dev.package.e2e-steer-core.opt-level=0" \
        "${tests[@]}" \
        --minimum-test-timeout 60 \
        "${extra[@]}" "$@" > "$root/$dir/run.log" 2>&1
    ) &
    pids+=($!)
  done
  local pid rc
  for pid in "${pids[@]}"; do
    set +e
    wait "$pid"
    rc=$?
    set -e
    # 0: all caught, 2: some missed, 3: some timed out
    [[ $rc == 0 || $rc == 2 || $rc == 3 ]] || { echo "mutants.sh: cargo mutants failed (exit $rc, $out_base/$name-*/run.log)" >&2; exit "$rc"; }
  done
  for ((k = 0; k < jobs; k++)); do rm -rf "$out_base/$name-$k/tree"; groups+=("$name-$k"); done
}
groups=()
if [[ ${#sched[@]} -gt 0 ]]; then run_group scheduler "${sched[@]}"; fi
if [[ ${#rest[@]} -gt 0 ]]; then
  skips=()
  for t in "${slow[@]}"; do skips+=(--skip "$t"); done
  # after `--`: cargo test args; after the second `--`: the test binaries' args
  run_group rest "${rest[@]}" -- -- "${skips[@]}"
fi
# per file and in all: caught, missed, timeout, unviable, score
python3 - "${groups[@]/#/$out_base/}" <<'PY'
import collections, os, sys
kinds = ("caught", "missed", "timeout", "unviable")
per = collections.defaultdict(collections.Counter)
missed = []
for d in sys.argv[1:]:
    for k in kinds:
        p = os.path.join(d, "mutants.out", k + ".txt")
        if not os.path.exists(p):
            continue
        for line in open(p):
            line = line.strip()
            if line:
                per[line.split(":", 1)[0]][k] += 1
                if k == "missed":
                    missed.append(line)
def row(name, c):
    n = c["caught"] + c["missed"]
    score = f"{100 * c['caught'] / n:.1f} %" if n else "-"
    print(f"{name:<55} {c['caught']:>6} {c['missed']:>6} {c['timeout']:>7} {c['unviable']:>8}  {score}")
print(f"\n{'file':<55} {'caught':>6} {'missed':>6} {'timeout':>7} {'unviable':>8}  score")
total = collections.Counter()
for f in sorted(per):
    row(f, per[f])
    total.update(per[f])
row("all", total)
if missed:
    print("\nmissed:")
    print("\n".join(sorted(missed)))
PY
