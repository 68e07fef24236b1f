#!/usr/bin/env bash
# The main job on the bundled default: replays the demo recording
# (tests/data/demo: 4 s of 1920x1208 JPEG at 30 Hz, poses, recorded PACMod
# CAN) through the node core with a bundled model, and writes frames.csv,
# metrics.json, timing.json, plots and an MCAP of the node's outputs.
#   scripts/demo.sh [OUT_DIR] [PARAMS]   (default: out/demo, the regression model)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=${1:-out/demo}
params=${2:-tests/data/replay/regression.yaml}
command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }
scripts/setup-system.sh
cargo run --locked -q -- replay --params "$params" tests/data/demo --out "$out"
echo "outputs in $out" >&2
