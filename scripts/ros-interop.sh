#!/usr/bin/env bash
# ROS 2 interop tests (tests/ros_interop.rs) against Cyclone DDS, inside a
# loopback-only network namespace. CI runs this as root:
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/ros-interop.sh
#
# Extra arguments go to the test harness (e.g. a test name filter).
exec "$(dirname "${BASH_SOURCE[0]}")/dds-test.sh" ros_interop "$@"
