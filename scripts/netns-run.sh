#!/usr/bin/env bash
# Runs CMD... inside a throw-away network namespace that has only `lo`
# (up, multicast on, route 224.0.0.0/4 dev lo), so that DDS discovery and
# data can never leave the machine (the project's network rule). The
# namespace is deleted on exit; the exit status is CMD's.
#
#   scripts/netns-run.sh cargo test --test ros_interop -- --include-ignored
#
# Needs root (CAP_SYS_ADMIN + CAP_NET_ADMIN); CI runs as root. Refuses to run
# CMD (exit 97) when the namespace cannot be created, instead of running it
# on the host network.
#
# Inside, E2E_STEER_NETNS is set to the namespace name, and CYCLONEDDS_URI
# (unless already set) restricts Cyclone DDS to `lo` as a second fence.
set -euo pipefail

if [[ $# -lt 1 ]]; then
    echo "usage: $0 CMD [ARGS...]" >&2
    exit 2
fi

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ns="e2e-steer-$$-${RANDOM}"

if ! command -v ip >/dev/null 2>&1; then
    echo "netns-run: 'ip' (iproute2) not found; refusing to run DDS outside a namespace" >&2
    exit 97
fi
if ! ip netns add "$ns" 2>/tmp/netns-run.$$.err; then
    echo "netns-run: cannot create network namespace $ns ($(cat /tmp/netns-run.$$.err)); needs root. Refusing to run DDS on the host network." >&2
    rm -f /tmp/netns-run.$$.err
    exit 97
fi
rm -f /tmp/netns-run.$$.err
cleanup() { ip netns del "$ns" 2>/dev/null || true; }
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

ip -n "$ns" link set lo up multicast on
ip -n "$ns" route add 224.0.0.0/4 dev lo

# Paranoia: the namespace must hold nothing but lo.
others="$(ip -n "$ns" -o link show | awk -F': ' '{print $2}' | grep -v '^lo$' || true)"
if [[ -n "$others" ]]; then
    echo "netns-run: namespace $ns has interfaces other than lo: $others" >&2
    exit 97
fi

export E2E_STEER_NETNS="$ns"
export CYCLONEDDS_URI="${CYCLONEDDS_URI:-file://$here/../tools/cyclonedds-lo.xml}"
# Not `exec`: the trap must delete the namespace after CMD.
set +e
ip netns exec "$ns" "$@"
status=$?
set -e
exit "$status"
