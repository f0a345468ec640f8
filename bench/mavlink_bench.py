"""How many MAVLink messages per second the onboard endpoint sustains, each way.

- ``send``: telemetry messages built from a real vehicle's snapshot (every stream of
  :data:`onboard.mavlink.telemetry.BUILDERS`, round robin) and sent with
  :meth:`MavlinkEndpoint.send` (MAVLink 2 pack + UDP ``sendto`` on loopback to a socket this
  process drains): encode and send, what the scheduler thread does at the stream rates.
- ``receive``: HEARTBEAT datagrams of a ground station handed to :meth:`MavlinkEndpoint.receive`
  (the receive thread's work after ``recvfrom``: parse, admit, dispatch to the services).

Both unsigned. For scale: the default streams are ~125 messages/s (telemetry.DEFAULT_RATES_HZ).
``python -m bench.mavlink_bench`` prints one JSON document.
"""

from __future__ import annotations

import json
import socket
import statistics
import threading
import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from bench.tick_bench import _Stack
from onboard.mavlink import telemetry as tm
from onboard.mavlink.endpoint import MavlinkEndpoint
from onboard.params import ParamStore


class _Sink:
    """A UDP socket on loopback that drains (and counts) what it gets, in a thread."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.count = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.sock.recv(65536)
                self.count += 1
            except OSError:
                continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def _gcs_heartbeats(n: int) -> list[bytes]:
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    return [gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs) for _ in range(n)]


def run(seconds: float = 2.0, repeats: int = 3) -> dict[str, Any]:
    """Messages per second (medians of ``repeats`` runs of ``seconds`` each)."""
    stack = _Stack(500.0, "fai-hsmc", None)
    for k in range(200):  # a live snapshot to encode
        stack.vehicle.tick(k * stack.dt_s)
        stack.answer()
    sink = _Sink()
    endpoint = MavlinkEndpoint(stack.vehicle, ParamStore(), (f"udpout:127.0.0.1:{sink.port}",),
                               rates_hz=dict.fromkeys(tm.BUILDERS, 0.0))  # streams off: we send
    endpoint.start()
    try:
        snapshot = stack.vehicle.telemetry()
        ids = [i for i in tm.BUILDERS if tm.build(i, snapshot)]
        link = endpoint.links[0]
        datagrams = _gcs_heartbeats(1000)
        sends, receives = [], []
        for _ in range(repeats):
            count, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds:
                for msg_id in ids:
                    for msg in tm.build(msg_id, snapshot):
                        endpoint.send(msg)
                        count += 1
            sends.append(count / (time.perf_counter() - start))
            count, start = 0, time.perf_counter()
            while time.perf_counter() - start < seconds:
                for data in datagrams:
                    endpoint.receive(link, data)
                count += len(datagrams)
            receives.append(count / (time.perf_counter() - start))
    finally:
        endpoint.stop()
        sink.close()
        stack.close()
    return {"send": round(statistics.median(sends)), "receive": round(statistics.median(receives))}


if __name__ == "__main__":
    print(json.dumps(run()))
