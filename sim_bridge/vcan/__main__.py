"""Run a vcan hub standalone: ``python -m sim_bridge.vcan [--port N | --channel NAME] [--json]``.

Prints the channel (or ``{"interface": ..., "channel": ...}`` with --json) as one line on stdout
when ready, runs until SIGINT/SIGTERM, then prints its counters on stderr and exits 0.
Exit 1 if it cannot listen, 2 on bad usage.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from types import FrameType

import can

from sim_bridge.vcan import wire
from sim_bridge.vcan.hub import DEFAULT_MAX_QUEUE_BYTES, VirtualCanHub


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the hub until a signal, return the exit status."""
    parser = argparse.ArgumentParser(prog="python -m sim_bridge.vcan",
                                     description="SpherePilot virtual CAN hub (127.0.0.1 only)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--port", type=int, default=None,
                       help=f"TCP port on 127.0.0.1 (default {wire.DEFAULT_PORT}; 0 = any free)")
    where.add_argument("--channel", default=None,
                       help="a channel string or name (e.g. vcan0) to take the port from")
    parser.add_argument("--max-queue-bytes", type=int, default=DEFAULT_MAX_QUEUE_BYTES,
                        help="per-client output queue before frames are dropped")
    parser.add_argument("--json", action="store_true", help="print the endpoint as JSON")
    args = parser.parse_args(argv)
    try:
        port = wire.DEFAULT_PORT if args.port is None else args.port
        if args.channel is not None:
            port = wire.parse_channel(args.channel)[1]
        hub = VirtualCanHub(port=port, max_queue_bytes=args.max_queue_bytes)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        hub.start()
    except can.CanInitializationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if args.json:
        print(json.dumps({"interface": wire.INTERFACE_NAME, "channel": hub.channel}), flush=True)
    else:
        print(hub.channel, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        stats = hub.stats()
        hub.stop()
    print(json.dumps(stats), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
