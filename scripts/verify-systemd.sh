#!/usr/bin/env bash
# `systemd-analyze verify` for the units in systemd/. verify needs every
# ExecStart binary to exist, so the units are checked as temporary copies
# whose ExecStart points at a built e2e-steer binary (default: the debug build
# under $CARGO_TARGET_DIR or target/; or pass one). The units themselves keep
# the installed path /usr/local/bin/e2e-steer.
#
#   scripts/verify-systemd.sh [PATH/TO/e2e-steer]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${1:-${CARGO_TARGET_DIR:-$root/target}/debug/e2e-steer}"
if [[ ! -x "$bin" ]]; then
    echo "verify-systemd: no e2e-steer binary at $bin (cargo build first, or pass its path)" >&2
    exit 1
fi
bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
command -v systemd-analyze >/dev/null || { echo "verify-systemd: systemd-analyze not installed (apt-get install systemd)" >&2; exit 1; }

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
sed "s#/usr/local/bin/e2e-steer#$bin#g" "$root/systemd/e2e-steer.service" > "$tmp/e2e-steer.service"
cp "$root/systemd/e2e-steer-can@.service" "$tmp/"
# An instance of the template, as e2e-steer.service requires it.
cp "$root/systemd/e2e-steer-can@.service" "$tmp/e2e-steer-can@can0.service"

status=0
for unit in "$tmp/e2e-steer.service" "$tmp/e2e-steer-can@can0.service"; do
    # SYSTEMD_UNIT_PATH: our units first, then the system's (trailing colon).
    # verify exits 0 on "Unknown key" / "Failed to parse" (it ignores the
    # line), so any output at all counts as a failure here.
    if out="$(SYSTEMD_UNIT_PATH="$tmp:" systemd-analyze verify --man=no "$unit" 2>&1)" && [[ -z "$out" ]]; then
        echo "ok: $(basename "$unit")"
    else
        echo "FAIL: $(basename "$unit")" >&2
        echo "$out" >&2
        status=1
    fi
done
exit "$status"
