#!/usr/bin/env bash
# The test command (README, .ci/run): sets up what the tests need on a fresh
# Debian machine (apt packages, the Python reference-tool venv) and runs
# every test: unit and integration tests (against onnxruntime, OpenCV,
# cantools, rosbags), the SocketCAN tests inside a qemu VM with vcan, and
# the DDS interop tests, the live node end to end (scripts/node-e2e.sh) and
# a 2-minute soak (scripts/soak.sh) inside a loopback-only network namespace,
# a short run of every fuzz target (scripts/fuzz.sh --ci), and the line
# coverage of the safety code with a floor (scripts/coverage.sh).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }

step() { printf '\n=== %s (%ss)\n' "$*" "$SECONDS" >&2; }

step "system packages"
scripts/setup-system.sh
step "python venv"
scripts/setup-venv.sh "$root/.venv"
export E2E_STEER_PYTHON="$root/.venv/bin/python"

step "models are reproducible (tools/export_models.py --check)"
"$E2E_STEER_PYTHON" tools/export_models.py --check

step "cargo fmt --check, cargo clippy -D warnings"
if cargo fmt --version >/dev/null 2>&1 && cargo clippy --version >/dev/null 2>&1; then
  cargo fmt --all -- --check
  cargo clippy --locked --all-targets -- -D warnings
else
  echo "WARNING: rustfmt/clippy not installed (rustup component add rustfmt clippy): lint step not run" >&2
fi

step "cargo test (unit + integration: onnxruntime, OpenCV, cantools, rosbags)"
cargo test --locked

step "the transmit check catches planted upstream bugs (core, feature fault-injection)"
# --workspace keeps the workspace build's feature set for every dependency (with -p
# e2e-steer-core alone, cargo resolves them anew and rebuilds most of them: 9 min)
cargo test --locked --workspace --features e2e-steer-core/fault-injection --test tx_check_upstream

step "short fuzz run: every libFuzzer target 5 s on its seeds (scripts/fuzz.sh --ci)"
# the project's crates instrumented, every dependency reused from the cargo
# test build above (target/fuzz-ci); the long run is in docs/reliability.md
scripts/fuzz.sh --ci --seconds 5
rm -rf "$root/target/fuzz-ci"

step "line coverage of the safety code: every file at least 97 % of its lines (scripts/coverage.sh)"
# llvm-cov of rustc's own LLVM major version (Debian bookworm: llvm-22 for rustc 1.95)
llvm_major=$(rustc -vV | sed -nE 's/^LLVM version: ([0-9]+).*/\1/p')
if ! command -v "llvm-cov-$llvm_major" >/dev/null; then
  apt-get install -y -q --no-install-recommends "llvm-$llvm_major" >/dev/null 2>&1 ||
    { apt-get update -q >/dev/null && apt-get install -y -q --no-install-recommends "llvm-$llvm_major" >/dev/null; } || true
fi
if command -v "llvm-cov-$llvm_major" >/dev/null; then
  scripts/coverage.sh --fail-under 97
else
  echo "WARNING: llvm-$llvm_major (llvm-cov for rustc's LLVM) could not be installed: coverage step not run" >&2
fi
rm -rf "$root/target/coverage"

step "training recordings, smoke scale (tools/train/make_sim_recordings.sh: synth drive -> rosbags -> dataset export)"
rm -rf "$root/out/ci-sim"
E2E_STEER="$root/target/debug/e2e-steer" tools/train/make_sim_recordings.sh "$root/out/ci-sim" smoke
"$E2E_STEER_PYTHON" tools/train/e2e_dataset.py check "$root/out/ci-sim/dataset" > /dev/null
rm -rf "$root/out/ci-sim"

step "the ROS 2 Humble build compiles (cargo check --no-default-features --features humble)"
cargo check --locked --no-default-features --features humble

step "systemd unit (systemd-analyze verify)"
scripts/verify-systemd.sh

step "the unit under a real systemd (PID 1 in its own namespaces): READY, watchdog, SIGKILL, SIGTERM, start limit"
scripts/systemd-test.sh

step "SocketCAN tests inside a qemu VM with vcan"
scripts/vm-tests.sh

step "ROS 2 interop with Cyclone DDS (loopback-only network namespace)"
scripts/ros-interop.sh

step "live node end to end: e2e-steer run --sim-pacmod vs Cyclone DDS (loopback-only network namespace)"
scripts/node-e2e.sh

step "soak, 2 minutes (scripts/soak.sh: 1920x1208 JPEG at 30 Hz over Cyclone DDS, loopback-only network namespace)"
scripts/soak.sh

step "done"
