#!/usr/bin/env bash
# Regenerates the replay regression references of the demo recording
# (openpilot "process replay" style): tests/data/demo/expected/frames.csv
# and metrics.json, which `cargo test --test replay_engine` compares field by
# field (floats to their last printed digit: tract's kernels differ by CPU;
# everything else exactly). Run it only when a change of the replay output is intended (a new
# model, a pre-processing or control change, a new demo bag), look at the
# diff it prints, and commit the new references with the change.
#
#   scripts/update-replay-refs.sh            # uses tests/data/replay/regression.yaml
set -euo pipefail
cd "$(dirname "$0")/.."
params=tests/data/replay/regression.yaml
bag=tests/data/demo
refs=tests/data/demo/expected
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cargo run --quiet -- replay --params "$params" "$bag" --out "$tmp" --no-plots
mkdir -p "$refs"
for f in frames.csv metrics.json; do
  if [ -f "$refs/$f" ]; then
    diff -u "$refs/$f" "$tmp/$f" | head -40 || true
  fi
  cp "$tmp/$f" "$refs/$f"
done
echo "updated $refs (frames.csv, metrics.json); review with git diff and commit"
