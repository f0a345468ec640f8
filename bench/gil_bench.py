"""What the interpreter lock costs a reader thread, against a loop that reads its own sockets.

A child process sends a frame (its ``time.monotonic`` inside) every 2 ms on a socket; this
process runs a 500 Hz loop whose tick computes ``compute_s`` in Python, as the onboard tick
does. Variant ``thread``: a reader thread blocks in ``recv`` and stamps each frame; variant
``poll``: the loop waits in ``select`` until its next deadline and stamps frames itself. The
delay (stamp - send time) is what a frame waits for the lock (thread) or for the tick to end
(poll). A third thread works 1 ms every 50 ms (the RTK reader's NMEA parse). Both processes
ask for SCHED_FIFO when allowed, so the run queue is out of the figure.

``python -m bench.gil_bench`` prints one JSON line per (variant, switch interval).
"""

from __future__ import annotations

import json
import os
import select
import socket
import struct
import sys
import threading
import time
from typing import Any

import numpy as np

PERIOD_S = 0.002
FRAME = struct.Struct("<d")


def _fifo(priority: int) -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, PermissionError, OSError):
        return False


def _sender(sock: socket.socket, seconds: float) -> None:
    _fifo(40)
    end = time.monotonic() + seconds
    next_s = time.monotonic()
    while (now := time.monotonic()) < end:
        if now >= next_s:
            sock.send(FRAME.pack(now))
            next_s += PERIOD_S * 1.013  # drifts against the loop: every phase is hit
        time.sleep(max(0.0, min(next_s - time.monotonic(), 0.001)))
    sock.close()


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 0
    while time.perf_counter() < end:
        x += 1


def measure(variant: str, switch_s: float, compute_s: float = 0.0006,
            seconds: float = 4.0) -> dict[str, Any]:
    """One run; frame delays (ms) p50/p99/max and what scheduling was granted."""
    ours, theirs = socket.socketpair()
    pid = os.fork()
    if pid == 0:  # the sender: no Python state of ours is touched
        ours.close()
        _sender(theirs, seconds + 0.5)
        os._exit(0)
    theirs.close()
    fifo = _fifo(50)
    sys.setswitchinterval(switch_s)
    delays: list[float] = []
    stop = threading.Event()

    def record(data: bytes) -> None:
        now = time.monotonic()
        for (sent,) in FRAME.iter_unpack(data[: len(data) // FRAME.size * FRAME.size]):
            delays.append(now - sent)

    def rtk_parser() -> None:  # another thread's work, as the RTK reader's NMEA parse at 20 Hz
        while not stop.wait(0.05):
            _busy(0.001)

    threading.Thread(target=rtk_parser, daemon=True).start()
    reader = None
    if variant == "thread":
        def read() -> None:
            while not stop.is_set():
                data = ours.recv(4096)
                if not data:
                    return
                record(data)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
    ours.setblocking(variant == "thread")
    end = time.monotonic() + seconds
    deadline = time.monotonic()
    while deadline < end:
        deadline += PERIOD_S
        while (left := deadline - time.monotonic()) > 0:
            if variant == "poll":
                if select.select([ours], [], [], left)[0]:
                    data = ours.recv(4096)
                    if data:
                        record(data)
            else:
                time.sleep(left)
        _busy(compute_s)
    stop.set()
    os.waitpid(pid, 0)
    ours.close()
    if reader is not None:
        reader.join(1.0)
    sys.setswitchinterval(0.005)
    d = np.array(delays[50:]) * 1e3
    return {"variant": variant, "switch_us": round(switch_s * 1e6), "fifo": fifo,
            "frames": int(d.size), "delay_ms_p50": round(float(np.percentile(d, 50)), 3),
            "delay_ms_p99": round(float(np.percentile(d, 99)), 3),
            "delay_ms_max": round(float(d.max()), 3)}


def main() -> int:
    for variant, switch_s in (("thread", 0.005), ("thread", 0.001), ("thread", 0.0002),
                              ("poll", 0.005), ("poll", 0.001)):
        print(json.dumps(measure(variant, switch_s)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
