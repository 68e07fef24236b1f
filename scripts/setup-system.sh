#!/usr/bin/env bash
# Installs the Debian packages the build and the tests need, when missing.
#   cmake, nasm          libjpeg-turbo (turbojpeg crate) is built from source with SIMD
#   qemu-system-x86      the SocketCAN tests boot a throw-away VM with vcan
#   busybox-static       the VM's userland (the runner fetches it itself if absent)
#   iproute2             network namespaces for every DDS test (loopback only)
#   systemd              systemd-analyze verify of the unit file; systemd as PID 1 (scripts/systemd-test.sh)
#   fonts-dejavu-core    text in the replay report's plots
#   xz-utils, util-linux the VM runner (kernel unpacking, flock)
#   g++                  libFuzzer (C++, built by the libfuzzer-sys crate) for scripts/fuzz.sh
set -euo pipefail
pkgs=(cmake nasm qemu-system-x86 busybox-static iproute2 systemd fonts-dejavu-core xz-utils util-linux g++)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then exit 0; fi
if [ "$(id -u)" != 0 ]; then
  echo "missing Debian packages: ${missing[*]} (run as root or: sudo apt-get install ${missing[*]})" >&2
  exit 1
fi
echo "installing: ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -q >/dev/null
apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
