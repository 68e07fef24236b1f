#!/usr/bin/env bash
# The soak (tests/soak.rs, issue 17 item 6): `e2e-steer run --sim-pacmod`
# against a Cyclone DDS publisher of 1920x1208 JPEG at 30 Hz, an override
# every minute, inside a loopback-only network namespace.
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/soak.sh            # 2 minutes (CI)
#   E2E_STEER_SOAK_S=3600 E2E_STEER_SOAK_STRICT=1 \
#       E2E_STEER_PYTHON=.venv/bin/python scripts/soak.sh        # the issue's hour
#
# E2E_STEER_SOAK_STRICT=1 also fails on any gap over 40 ms between
# STEERING_CMD frames. E2E_STEER_SOAK_RT_PRIO=40 runs the node alone
# SCHED_FIFO 40 (the unit's real-time option; the camera publisher and the
# observer stay ordinary processes).
exec "$(dirname "${BASH_SOURCE[0]}")/dds-test.sh" soak "$@"
