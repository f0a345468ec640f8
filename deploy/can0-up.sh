#!/bin/sh
# Bring a CAN interface up at the drives' bit rate: can0-up.sh IFACE BITRATE
set -eu
iface=${1:-can0}
bitrate=${2:-1000000}
ip link set "$iface" down 2>/dev/null || true
ip link set "$iface" type can bitrate "$bitrate" restart-ms 100
ip link set "$iface" txqueuelen 1000
ip link set "$iface" up
