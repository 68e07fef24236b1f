#!/usr/bin/env bash
# The live node end to end (tests/node_e2e.rs): `e2e-steer run --sim-pacmod`
# against Cyclone DDS peers, inside a loopback-only network namespace. CI
# runs this as root (scripts/test.sh):
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/node-e2e.sh
#
# Extra arguments go to the test harness.
exec "$(dirname "${BASH_SOURCE[0]}")/dds-test.sh" node_e2e "$@"
