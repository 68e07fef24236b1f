#!/usr/bin/env bash
# ROS 2 interop tests (tests/ros_interop.rs) against Cyclone DDS, inside a
# loopback-only network namespace. CI runs this as root:
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/ros-interop.sh
#
# The test binary is built first on the host (cargo may need the network for
# nothing, but it must not build inside the namespace), then run inside the
# namespace with --include-ignored. Fails if the namespace cannot be made or
# Python/cyclonedds is missing.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
: "${E2E_STEER_PYTHON:?set E2E_STEER_PYTHON to a Python with cyclonedds (e.g. .venv/bin/python)}"
"$E2E_STEER_PYTHON" -c "import cyclonedds, cv2" || {
    echo "ros-interop: $E2E_STEER_PYTHON lacks cyclonedds / opencv (scripts/setup-venv.sh)" >&2
    exit 1
}
cargo test --test ros_interop --no-run
exec scripts/netns-run.sh cargo test --offline --test ros_interop -- --include-ignored --test-threads=1 --nocapture "$@"
