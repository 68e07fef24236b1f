#!/usr/bin/env bash
# Runs one DDS integration test target (tests/NAME.rs) against Cyclone DDS,
# inside a loopback-only network namespace (scripts/netns-run.sh). Used by
# scripts/ros-interop.sh and scripts/node-e2e.sh; CI runs them as root.
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/dds-test.sh NAME [harness args...]
#
# Fails (never skips) if the namespace cannot be made or Python lacks
# cyclonedds / opencv. Extra arguments go to the test harness (e.g. a test
# name filter).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
name="${1:?usage: scripts/dds-test.sh TEST_TARGET [harness args...]}"
shift
: "${E2E_STEER_PYTHON:?set E2E_STEER_PYTHON to a Python with cyclonedds (e.g. .venv/bin/python)}"
"$E2E_STEER_PYTHON" -c "import cyclonedds, cv2" || {
    echo "$name: $E2E_STEER_PYTHON lacks cyclonedds / opencv (scripts/setup-venv.sh)" >&2
    exit 1
}
# Build on the host (the test executable, and the e2e-steer binary it may
# run), then run the test executable itself in the namespace: no cargo
# inside, nothing there may need the network, and the binary that runs is
# exactly the one just built.
exe="$(cargo test --test "$name" --no-run --message-format=json \
    | TEST_NAME="$name" "$E2E_STEER_PYTHON" -c 'import json,os,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == os.environ["TEST_NAME"] and m.get("executable"):
        print(m["executable"])')"
if [[ -z "$exe" || ! -x "$exe" ]]; then
    echo "$name: could not build tests/$name.rs" >&2
    exit 1
fi
exec scripts/netns-run.sh "$exe" --include-ignored --test-threads=1 --nocapture "$@"
