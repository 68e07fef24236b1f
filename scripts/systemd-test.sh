#!/usr/bin/env bash
# The shipped unit (systemd/e2e-steer.service) under a real systemd: PID 1
# of its own PID, mount, network (loopback only), UTS and IPC namespaces,
# booted into a test target that holds nothing but the node. Checks what
# only a service manager shows (issue 17, the fault matrix's process rows):
#
#   1. start: Type=notify, READY=1 reaches systemd, the unit is active;
#   2. a missed watchdog ping (the node SIGSTOPped): systemd's watchdog
#      (WatchdogSec=2s) kills it and Restart=on-failure starts a new one;
#   3. SIGKILL: restarted after RestartSec;
#   4. systemctl stop (SIGTERM): the node writes its run report and exits
#      0 within TimeoutStopSec, and is not restarted (that its shutdown puts
#      the disengage on the wire first is the live::control_loop unit test);
#   5. a bad parameters file: the node names the key and exits 1, five
#      failed starts, then the start limit (StartLimitBurst=5) stops the
#      restarts.
#
#   scripts/systemd-test.sh [PATH/TO/e2e-steer]     (as root; default: target/debug)
#
# What differs from the car: ExecStart runs the binary with lexus.yaml and
# `--sim-pacmod` (this kernel has no CAN: the PACMod is simulated in the
# node's process), the CAN interface unit e2e-steer-can@ is a stub,
# stdout/stderr go to files (no journald in the namespace), and the engage
# token is a world-readable file named in the parameters instead of the
# unit's LoadCredential= (on this machine's kernel systemd 252 leaves every
# unit's credentials directory empty, even for a root service without
# DynamicUser; the node then refuses to start, as it should; the node warns
# about the readable file). Everything else is the shipped unit's:
# Type=notify, WatchdogSec, Restart*, StartLimit*, DynamicUser, the
# sandboxing, the environment. Nothing leaves the machine:
# the namespace has only loopback, DDS is restricted to it (lexus.yaml's
# io.dds_discovery: localhost and the unit's ROS_AUTOMATIC_DISCOVERY_RANGE).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${1:-${CARGO_TARGET_DIR:-$root/target}/debug/e2e-steer}"
[[ -x "$bin" ]] || { echo "systemd-test: no e2e-steer binary at $bin (cargo build first, or pass its path)" >&2; exit 1; }
[[ "$(id -u)" == 0 ]] || { echo "systemd-test: needs root (namespaces, systemd as PID 1)" >&2; exit 1; }
[[ -x /lib/systemd/systemd ]] || { echo "systemd-test: /lib/systemd/systemd missing (apt-get install systemd)" >&2; exit 1; }

work="$(mktemp -d)"
upid=""
# the cgroup directories that exist now: the test's systemd creates others
# (init.scope, system.slice, ...) in the same hierarchies; cleanup removes
# only those, once empty
cgroups_before="$(find /sys/fs/cgroup -mindepth 1 -type d 2>/dev/null | sort)"
cleanup() {
    if [[ -n "$upid" ]]; then
        # PID 1 of the namespace first: its end kills everything in it
        [[ -n "${spid:-}" ]] && kill -KILL "$spid" 2>/dev/null || true
        kill -KILL "$upid" 2>/dev/null || true
        wait "$upid" 2>/dev/null || true
        # the namespace's processes exit after their PID 1: retry for 5 s
        for _ in $(seq 50); do
            left="$(comm -13 <(echo "$cgroups_before") <(find /sys/fs/cgroup -mindepth 1 -type d 2>/dev/null | sort))"
            [[ -z "$left" ]] && break
            echo "$left" | sort -r | while read -r d; do rmdir "$d" 2>/dev/null || true; done
            sleep 0.1
        done
    fi
    rm -rf "$work"
}
trap cleanup EXIT
fail() {
    echo "FAIL: $*" >&2
    echo "--- systemd's log" >&2; tail -n 40 "$work/console" >&2 || true
    echo "--- the node's log" >&2; [[ -n "${spid:-}" ]] && nsenter -t "$spid" -m -p -- tail -n 20 /run/e2e-test/node.log >&2 2>/dev/null || true
    exit 1
}

# --- units: minimal targets, the shipped unit, a stub for the CAN unit
units="$work/units"
mkdir -p "$units/e2e-steer.service.d"
for t in sysinit basic shutdown sockets timers paths slices network-online multi-user; do
    printf '[Unit]\nDescription=%s (test stand-in)\n' "$t" > "$units/$t.target"
done
printf '[Unit]\nDescription=e2e-steer systemd test\n' > "$units/e2e-test.target"
cat > "$units/e2e-steer-can@.service" <<'EOF'
[Unit]
Description=stub for the PACMod CAN interface %i (the test runs the node with --sim-pacmod)
[Service]
Type=oneshot
RemainAfterExit=yes
ExecStart=/bin/true
EOF
grep -q '^ExecStart=/usr/local/bin/e2e-steer run --params /etc/e2e-steer/lexus.yaml$' "$root/systemd/e2e-steer.service" \
    || { echo "systemd-test: the unit's ExecStart changed; update this script" >&2; exit 1; }
sed -e 's#^ExecStart=.*#ExecStart=/run/e2e-test/e2e-steer run --params /run/e2e-test/lexus.yaml --sim-pacmod#' \
    -e 's#^LoadCredential=engage.token:.*#\# LoadCredential: see the header#' \
    "$root/systemd/e2e-steer.service" > "$units/e2e-steer.service"
cat > "$units/e2e-steer.service.d/10-test.conf" <<'EOF'
[Service]
StandardOutput=append:/run/e2e-test/report.jsonl
StandardError=append:/run/e2e-test/node.log
Environment=NO_COLOR=1
EOF

# --- what the service reads, copied into the namespace's /run (the
# service sees neither /tmp (PrivateTmp) nor /root and /home (ProtectHome))
stage="$work/stage"
mkdir -p "$stage"
cp "$bin" "$stage/e2e-steer"
cp "$root/models/trained/regression.onnx" "$stage/regression.onnx"
sed -e 's#path: \.\./models/trained/regression.onnx#path: /run/e2e-test/regression.onnx#' \
    -e 's#engage_token_file: /run/credentials/e2e-steer.service/engage.token#engage_token_file: /run/e2e-test/engage.token#' \
    "$root/launch-configs/lexus.yaml" > "$stage/lexus.yaml"
grep -q 'engage_token_file: /run/e2e-test/engage.token' "$stage/lexus.yaml" || { echo "systemd-test: lexus.yaml's engage_token_file changed" >&2; exit 1; }
grep -q 'path: /run/e2e-test/regression.onnx' "$stage/lexus.yaml" || { echo "systemd-test: lexus.yaml's model path changed" >&2; exit 1; }
cp "$stage/lexus.yaml" "$stage/lexus.good.yaml"
sed -e 's#inference_rate_hz: 12.0#inference_rate_hz: 12.0\n      no_such_key: 1#' "$stage/lexus.yaml" > "$stage/lexus.bad.yaml"
head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$stage/engage.token"
# the expert trajectory the speed control needs (a straight road)
awk 'BEGIN { print "t_ns,x,y,yaw,speed,steering_angle";
             for (i = 0; i < 400; i++) printf "%.0f,%.3f,0.000,0.0000,8.00,0.000\n", 1000000000 + i * 100000000, i * 0.8 }' \
    > "$stage/expert.csv"

cat > "$work/boot.sh" <<EOF
#!/bin/sh
set -e
mount --make-rprivate /
mount -t tmpfs tmpfs /run
mount -t tmpfs tmpfs /var/lib
mount -t tmpfs tmpfs /var/log
mkdir -p /run/systemd /run/e2e-test /var/lib/private/e2e-steer
chmod 0700 /var/lib/private
cp "$stage"/* /run/e2e-test/
chmod 0644 /run/e2e-test/engage.token
cp "$stage/expert.csv" /var/lib/private/e2e-steer/expert.csv
touch "$work/console"
# systemd's log: a file in place of /dev/kmsg (as console, it would want a
# terminal and write to /dev/null)
mount --bind "$work/console" /dev/kmsg
ip link set lo up
exec env -i container=e2e-steer-test SYSTEMD_UNIT_PATH="$units" PATH=/usr/sbin:/usr/bin:/sbin:/bin \
    /lib/systemd/systemd --system --unit=e2e-test.target --log-target=kmsg --log-level=info --show-status=no
EOF
chmod +x "$work/boot.sh"

unshare --pid --fork --mount --net --uts --ipc --mount-proc "$work/boot.sh" > "$work/boot.out" 2>&1 &
upid=$!
spid=""
for _ in $(seq 100); do
    spid="$(cat "/proc/$upid/task/$upid/children" 2>/dev/null | awk '{ print $1 }' || true)"
    [[ -n "$spid" ]] && break
    sleep 0.1
done
[[ -n "$spid" ]] || { cat "$work/boot.out" >&2; fail "systemd did not start"; }
ns() { nsenter -t "$spid" -m -p -n -- "$@"; }
sctl() { ns systemctl "$@"; }
prop() { sctl show -p "$1" --value e2e-steer.service; }
for _ in $(seq 100); do
    st="$(sctl is-system-running 2>/dev/null || true)"
    [[ "$st" == running || "$st" == degraded ]] && break
    sleep 0.2
done
[[ "$st" == running || "$st" == degraded ]] || fail "systemd not running ($st)"
# the node's own files, seen from the host (through the namespace's /run)
nodelog() { ns cat /run/e2e-test/node.log; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
# wait_for SECONDS DESCRIPTION COMMAND...: polls every 0.1 s
wait_for() {
    local limit="$1" what="$2"
    shift 2
    local end=$(( $(date +%s) + limit ))
    until "$@"; do
        (( $(date +%s) < end )) || fail "$what: not within ${limit} s"
        sleep 0.1
    done
}
active_pid_other_than() {
    [[ "$(prop ActiveState)" == active && "$(prop SubState)" == running ]] || return 1
    local p
    p="$(prop MainPID)"
    [[ "$p" != 0 && "$p" != "$1" ]]
}
restarts() { prop NRestarts; }

echo "== 1. start (Type=notify)"
t0="$(now)"
sctl start e2e-steer.service || fail "systemctl start failed"
echo "active after $(since "$t0") s: $(sctl show -p ActiveState,SubState,MainPID,User --value e2e-steer.service | tr '\n' ' ')"
nodelog | grep -q "e2e_steer running" || fail "no 'e2e_steer running' in the node's log"
ns sh -c 'test "$(stat -c %U /proc/$(systemctl show -p MainPID --value e2e-steer.service))" != root' \
    || fail "the node runs as root (DynamicUser)"
[[ "$(restarts)" == 0 ]] || fail "restarted already"

echo "== 2. a missed watchdog ping (SIGSTOP: the control loop and every thread stop)"
pid="$(prop MainPID)"
t0="$(now)"
ns kill -STOP "$pid"
wait_for 30 "watchdog restart" active_pid_other_than "$pid"
echo "new main PID $(prop MainPID) active $(since "$t0") s after the SIGSTOP; NRestarts $(restarts)"
grep -q "e2e-steer.service: Watchdog timeout" "$work/console" || fail "systemd logged no watchdog timeout"
grep "e2e-steer.service: \(Watchdog timeout\|Main process exited\|Scheduled restart\)" "$work/console" | sed 's/^/  systemd: /'
[[ "$(restarts)" == 1 ]] || fail "NRestarts $(restarts), expected 1"

echo "== 3. SIGKILL"
kills() { grep -c "e2e-steer.service: Main process exited, code=killed, status=9/KILL" "$work/console" || true; }
kills_before="$(kills)"
pid="$(prop MainPID)"
t0="$(now)"
ns kill -KILL "$pid"
wait_for 30 "restart after SIGKILL" active_pid_other_than "$pid"
echo "new main PID $(prop MainPID) active $(since "$t0") s after the SIGKILL; NRestarts $(restarts)"
(( $(kills) == kills_before + 1 )) || fail "no SIGKILL exit in systemd's log"
[[ "$(restarts)" == 2 ]] || fail "NRestarts $(restarts), expected 2"

echo "== 4. systemctl stop (SIGTERM)"
pid="$(prop MainPID)"
reports_before="$(ns sh -c 'grep -c . /run/e2e-test/report.jsonl || true')"
t0="$(now)"
sctl stop e2e-steer.service
echo "stopped after $(since "$t0") s: $(sctl show -p ActiveState,Result,ExecMainCode,ExecMainStatus --value e2e-steer.service | tr '\n' ' ')"
[[ "$(prop Result)" == success && "$(prop ExecMainStatus)" == 0 ]] || fail "the node did not exit 0 on SIGTERM"
reports_after="$(ns sh -c 'grep -c . /run/e2e-test/report.jsonl || true')"
(( reports_after == reports_before + 1 )) || fail "no run report on stdout after the stop"
sleep 3
[[ "$(prop ActiveState)" == inactive ]] || fail "restarted after a clean stop ($(prop ActiveState))"
echo "still inactive 3 s later (a clean stop is not restarted)"

echo "== 5. a bad parameters file: the start limit"
ns cp /run/e2e-test/lexus.bad.yaml /run/e2e-test/lexus.yaml
sctl reset-failed e2e-steer.service 2>/dev/null || true
t0="$(now)"
sctl start e2e-steer.service 2>/dev/null && fail "started with a bad parameters file"
limited() { grep -q "e2e-steer.service: Start request repeated too quickly" "$work/console"; }
wait_for 60 "the start limit" limited
sleep 3
echo "start limit hit after $(since "$t0") s: $(sctl show -p ActiveState,Result --value e2e-steer.service | tr '\n' ' ')"
[[ "$(prop ActiveState)" == failed ]] || fail "ActiveState $(prop ActiveState) after the start limit, expected failed"
nodelog | grep -q "no_such_key" || fail "the node's error does not name the bad key"
nodelog | grep "no_such_key" | tail -n 1 | sed 's/^/  node: /'
n="$(grep -c "e2e-steer.service: Main process exited, code=exited, status=1/FAILURE" "$work/console" || true)"
echo "failed starts: $n, then no more (3 s later: $(sctl show -p ActiveState --value e2e-steer.service))"
(( n == 5 )) || fail "$n failed starts, expected 5 (StartLimitBurst)"
echo "ok: systemd-test"
