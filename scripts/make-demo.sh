#!/usr/bin/env bash
# Regenerates the demo recording tests/data/demo/ (a rosbag2 MCAP with zstd
# chunks, at most 10 MB): renders the demo drive with the Rust procedural
# road renderer (`e2e-steer synth demo`: 4 s of 1920x1208 JPEG frames at
# 30 Hz, poses and PACMod reports every 10 ms, and bag.json, the recording as
# a spec), then writes the bag with the PyPI `rosbags` package
# (tools/write_bag.py). Deterministic: running it again gives byte-identical
# frames and bag.
#
# Usage: scripts/make-demo.sh            (python: $E2E_STEER_PYTHON, else .venv/bin/python)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
py=${E2E_STEER_PYTHON:-$root/.venv/bin/python}
[ -x "$py" ] || { echo "python with rosbags not found at $py: run scripts/setup-venv.sh or set E2E_STEER_PYTHON" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo run --quiet --bin e2e-steer -- synth demo --out "$work/render" --seconds 4 --quality 78
"$py" tools/write_bag.py "$work/render/bag.json" "$work/demo"
mkdir -p tests/data/demo
rm -f tests/data/demo/demo.mcap tests/data/demo/metadata.yaml   # README.md stays
cp "$work/demo/demo.mcap" "$work/demo/metadata.yaml" tests/data/demo/
size=$(du -b tests/data/demo/demo.mcap | cut -f1)
if [ "$size" -gt 10000000 ]; then
  echo "tests/data/demo/demo.mcap is $size bytes, over the 10 MB budget" >&2
  exit 1
fi
echo "tests/data/demo: $size bytes"
