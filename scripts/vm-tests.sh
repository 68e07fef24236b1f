#!/usr/bin/env bash
# vm-tests.sh: builds the SocketCAN test binaries and runs them inside a
# throw-away qemu VM with vcan0 and vcan1 (scripts/run-in-vcan-vm.sh): one
# boot for the SocketCAN tests, boots of its own for the real-time HIL test
# (up to VCANVM_RT_ATTEMPTS, below). Exits non-zero if any test fails or the
# VM does not report.
#
#   scripts/vm-tests.sh [--test NAME]...   (default: socketcan_vm, pacmod_vcan_vm, cli_vcan_vm,
#                                          hil_realtime_vm)
#
# Outside the VM these tests are #[ignore]d; here they run with
# --include-ignored and E2E_STEER_IN_VCAN_VM=1, and fail if vcan0 is missing.
# Kernel and busybox are cached under ${VCANVM_CACHE:-$HOME/.cache/vcanvm}.
# Needs: cargo, qemu-system-x86_64 (apt: qemu-system-x86), apt-get download
# access to a Debian bookworm mirror on first use (kernel, busybox-static).
#
# Internal: `vm-tests.sh --guest BIN...` is what runs inside the VM.
set -euo pipefail

if [ "${1:-}" = --guest ]; then
  shift
  export E2E_STEER_IN_VCAN_VM=1
  failed=0
  summary=()
  for bin in "$@"; do
    name=${bin##*/}
    echo "=== [vm] $name"
    set +e
    "$bin" --include-ignored --test-threads=1 --nocapture 2>&1 | tee /tmp/vm-test.out
    rc=${PIPESTATUS[0]}
    set -e
    line=$(grep -E '^test result:' /tmp/vm-test.out | tail -1 || true)
    summary+=("$name: ${line:-no test summary} (exit $rc)")
    [ "$rc" = 0 ] || failed=1
  done
  echo "=== [vm] summary"
  printf '  %s\n' "${summary[@]}"
  exit "$failed"
fi

root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
export VCANVM_CACHE=${VCANVM_CACHE:-$HOME/.cache/vcanvm}
export VCANVM_IFACES=${VCANVM_IFACES:-"vcan0 vcan1"}
# the payload must not need more than this (a hung test must not eat CI)
export VCANVM_TIMEOUT=${VCANVM_TIMEOUT:-240}
# the real-time HIL test runs a model: tract picks AVX kernels on `-cpu max`,
# which TCG emulates about 5x slower than SSE4.2 ones (PilotNet 2.5 s instead
# of 0.5 s per frame); two vCPUs let the harness and the node run side by side.
# Only its boots get these (VCANVM_RT_TCG_CPU, VCANVM_RT_SMP): on two vCPUs
# the SocketCAN tests saw kernel receive timestamps 0.2 ms out of order
# across the emulated CPUs, so they keep the runner's defaults.
rt_cpu=${VCANVM_RT_TCG_CPU:-Nehalem}
rt_smp=${VCANVM_RT_SMP:-2}

tests=()
while [ $# -gt 0 ]; do
  case $1 in
    --test) tests+=(--test "$2"); shift 2 ;;
    *) echo "usage: $0 [--test NAME]..." >&2; exit 2 ;;
  esac
done
[ ${#tests[@]} -gt 0 ] || tests=(--test socketcan_vm --test pacmod_vcan_vm --test cli_vcan_vm --test hil_realtime_vm)

t0=$(date +%s.%N)
# Build; collect the test executables and the e2e-steer binary (the CLI
# tests run it) from cargo's JSON messages.
json=$(cargo test --no-run "${tests[@]}" --message-format=json 2>/dev/null || true)
mapfile -t bins < <(printf '%s\n' "$json" | grep '"reason":"compiler-artifact"' |
  grep -E '"profile":\{[^}]*"test":true\}' | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p')
cli=$(printf '%s\n' "$json" | grep '"reason":"compiler-artifact"' | grep '"kind":\["bin"\]' |
  grep -E '"profile":\{[^}]*"test":false\}' | sed -n 's/.*"executable":"\([^"]*\/e2e-steer\)".*/\1/p' | tail -1)
if [ ${#bins[@]} -eq 0 ] || [ -z "$cli" ]; then
  echo "[vm-tests] build failed or no test binaries; cargo says:" >&2
  cargo test --no-run "${tests[@]}" >&2 || true
  exit 1
fi
# Run private copies: a target dir shared with other checkouts may get its
# binaries replaced while the VM runs.
stage=$(mktemp -d "${TMPDIR:-/tmp}/vm-tests.XXXXXX")
trap 'rm -rf "$stage"' EXIT
staged=()
for b in "${bins[@]}"; do cp "$b" "$stage/"; staged+=("$stage/${b##*/}"); done
cp "$cli" "$stage/e2e-steer"
export E2E_STEER_BIN=$stage/e2e-steer
t1=$(date +%s.%N)
echo "[vm-tests] built ${#bins[@]} test binary(ies) in $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s"

# The real-time HIL test gets boots of its own: it is a real-time run of
# the node and the harness on the emulated CPUs, and a host that starves the
# VM (TCG on 2 shared cores) can fail it (docs/hil.md, "Real-time mode": 3-4
# of 5 runs passed on a loaded host before its torque waited for the engaged
# node, 6 of 6 since). It is tried up to VCANVM_RT_ATTEMPTS
# (default 3) times and every attempt's result is printed; a harness or node
# defect fails every attempt.
rt=() rest=()
for b in "${staged[@]}"; do
  case ${b##*/} in hil_realtime_vm-*) rt+=("$b") ;; *) rest+=("$b") ;; esac
done
vm_run() {
  local t a rc
  t=$(date +%s.%N)
  set +e
  "$root/scripts/run-in-vcan-vm.sh" "$root/scripts/vm-tests.sh" --guest "$@"
  rc=$?
  set -e
  a=$(date +%s.%N)
  echo "[vm-tests] VM step (boot + tests + poweroff) took $(awk -v a="$t" -v b="$a" 'BEGIN{printf "%.1f", b-a}') s; exit $rc"
  case $rc in
    0) ;;
    124) echo "[vm-tests] FAILED: VM timed out after ${VCANVM_TIMEOUT}s" >&2 ;;
    125) echo "[vm-tests] FAILED: VM setup failed (see the console log above)" >&2 ;;
    *) echo "[vm-tests] FAILED: tests failed in the VM" >&2 ;;
  esac
  return "$rc"
}
rc=0
if [ ${#rest[@]} -gt 0 ]; then
  vm_run "${rest[@]}" || rc=$?
fi
if [ ${#rt[@]} -gt 0 ]; then
  attempts=${VCANVM_RT_ATTEMPTS:-3}
  for ((i = 1; i <= attempts; i++)); do
    echo "[vm-tests] real-time HIL test, attempt $i of $attempts"
    if VCANVM_TCG_CPU=$rt_cpu VCANVM_SMP=$rt_smp vm_run "${rt[@]}"; then
      echo "[vm-tests] real-time HIL test passed on attempt $i of $attempts"
      break
    fi
    if [ "$i" -eq "$attempts" ]; then
      echo "[vm-tests] FAILED: the real-time HIL test failed $attempts times" >&2
      rc=1
    fi
  done
fi
exit "$rc"
