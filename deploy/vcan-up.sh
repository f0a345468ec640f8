#!/bin/sh
# Create and bring up a virtual SocketCAN link for the simulator and the tests:
#   deploy/vcan-up.sh [IFACE]     (default vcan0; needs root: run with sudo, or as root in CI)
# Exit 0 when IFACE is up; 1 with one line saying why when this kernel cannot have it
# (no vcan module: containers, WSL1, macOS), 2 on bad usage.
set -eu
iface=${1:-vcan0}
case "$iface" in
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    ''|*[!A-Za-z0-9_.-]*) echo "vcan-up: bad interface name '$iface'" >&2; exit 2 ;;
esac
fail() { echo "vcan-up: $*" >&2; exit 1; }
command -v ip >/dev/null 2>&1 || fail "no 'ip' command (install iproute2)"
if [ "$(id -u)" -ne 0 ]; then
    fail "creating $iface needs root: sudo $0 $iface"
fi
if ! ip link show "$iface" >/dev/null 2>&1; then
    if ! grep -qw vcan /proc/modules 2>/dev/null; then
        modprobe vcan 2>/dev/null || fail "this kernel has no vcan module ('modprobe vcan' \
failed; on Ubuntu: apt-get install linux-modules-extra-\$(uname -r)); the socketcan tests \
will be skipped"
    fi
    ip link add dev "$iface" type vcan 2>/dev/null \
        || fail "'ip link add dev $iface type vcan' failed: no kernel CAN support here"
fi
ip link set up "$iface" || fail "'ip link set up $iface' failed"
echo "vcan-up: $iface is up (SPHEREPILOT_TEST_CAN=socketcan:$iface make test)"
