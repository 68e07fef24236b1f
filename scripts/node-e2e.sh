#!/usr/bin/env bash
# The live node end to end (tests/node_e2e.rs): `e2e-steer run --sim-pacmod`
# against Cyclone DDS peers, inside a loopback-only network namespace. CI
# runs this as root (scripts/test.sh):
#
#   E2E_STEER_PYTHON=.venv/bin/python scripts/node-e2e.sh
#
# Fails (never skips) if the namespace cannot be made or Python/cyclonedds
# is missing. Extra arguments go to the test harness.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
: "${E2E_STEER_PYTHON:?set E2E_STEER_PYTHON to a Python with cyclonedds (e.g. .venv/bin/python)}"
"$E2E_STEER_PYTHON" -c "import cyclonedds" || {
    echo "node-e2e: $E2E_STEER_PYTHON lacks cyclonedds (scripts/setup-venv.sh)" >&2
    exit 1
}
# Build on the host (the test executable and the e2e-steer binary it runs),
# then run the test executable itself in the namespace: no cargo inside.
exe="$(cargo test --test node_e2e --no-run --message-format=json \
    | "$E2E_STEER_PYTHON" -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "node_e2e" and m.get("executable"):
        print(m["executable"])')"
if [[ -z "$exe" || ! -x "$exe" ]]; then
    echo "node-e2e: could not build tests/node_e2e.rs" >&2
    exit 1
fi
exec scripts/netns-run.sh "$exe" --include-ignored --test-threads=1 --nocapture "$@"
