#!/usr/bin/env bash
# ROS 2 interop tests (tests/ros_interop.rs) against Cyclone DDS, inside a
# loopback-only network namespace. CI runs this as root:
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/ros-interop.sh
#
# Fails if the namespace cannot be made or Python/cyclonedds is missing.
# Extra arguments go to the test harness (e.g. a test name filter).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
: "${E2E_STEER_PYTHON:?set E2E_STEER_PYTHON to a Python with cyclonedds (e.g. .venv/bin/python)}"
"$E2E_STEER_PYTHON" -c "import cyclonedds, cv2" || {
    echo "ros-interop: $E2E_STEER_PYTHON lacks cyclonedds / opencv (scripts/setup-venv.sh)" >&2
    exit 1
}
# Build on the host, then run the test executable itself in the namespace
# (no cargo inside: nothing there may need the network, and the binary that
# runs is exactly the one just built).
exe="$(cargo test --test ros_interop --no-run --message-format=json \
    | "$E2E_STEER_PYTHON" -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "ros_interop" and m.get("executable"):
        print(m["executable"])')"
if [[ -z "$exe" || ! -x "$exe" ]]; then
    echo "ros-interop: could not build tests/ros_interop.rs" >&2
    exit 1
fi
exec scripts/netns-run.sh "$exe" --include-ignored --test-threads=1 --nocapture "$@"
