"""The demo's process start-up: the simulator (``python -m sim_bridge.cli serve --truth-log``)
and the onboard service (``python -m onboard run``) started as PROCESSES on this machine (never
imported), watched while the run goes, and stopped in a ``finally`` (the vcan hub runs inside
the simulator, so it stops with it)."""

from __future__ import annotations

import contextlib
import json
import select
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ground.commands.common import say
from ground.errors import GcsError
from ground.experiment.procedure import StageError

DEMO_START_TIMEOUT_S = 30.0
STOP_WAIT_S = 10.0
TRUTH_LOG = "truth.splog"


@dataclass(frozen=True, slots=True)
class Stack:
    """What :func:`demo_stack` yields: the GCS URL and where the processes write their logs."""

    master: str
    truth_log: Path
    onboard_log_dir: Path


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = STOP_WAIT_S,
                 sig: int = signal.SIGTERM) -> int:
    """Stop ``proc`` and reap it: ``sig`` if it still runs, ``timeout_s`` for it to exit, then
    SIGKILL; its stdout pipe (if any) is closed. Returns its exit status."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
    return int(proc.returncode)


def _tail(path: Path, n: int = 600) -> str:
    try:
        return " | ".join(path.read_text(errors="replace")[-n:].splitlines())
    except OSError:
        return ""


@contextlib.contextmanager
def demo_stack(workdir: Path, realtime: bool, seed: int = 0,
               speedup: float | None = None) -> Iterator[Stack]:
    """Start the simulator (writing its truth log; lockstep at most ``speedup`` times real
    time when given) and the onboard service; yield the :class:`Stack`; stop everything (so
    both logs are closed when this exits)."""
    procs: list[subprocess.Popen[bytes]] = []
    endpoints = workdir / "endpoints.json"
    truth_log = workdir / TRUTH_LOG
    try:
        serve_err = workdir / "serve.stderr"
        with open(serve_err, "wb") as err:
            serve = subprocess.Popen(
                [sys.executable, "-m", "sim_bridge.cli", "serve",
                 "--realtime" if realtime else "--lockstep", "--course", "paper",
                 "--seed", str(seed), "--endpoints", str(endpoints),
                 "--truth-log", str(truth_log),
                 *([] if speedup is None or realtime else ["--speedup", f"{speedup:g}"])],
                stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL)
        procs.append(serve)
        assert serve.stdout is not None
        ready, _, _ = select.select([serve.stdout], [], [], DEMO_START_TIMEOUT_S)
        line = serve.stdout.readline() if ready else b""
        if not line:
            raise StageError(f"the simulator did not start: {_tail(serve_err)}")
        json.loads(line)  # the endpoints document: serve is up (its vcan hub runs inside it)
        say(f"simulator running (pid {serve.pid})")
        port = free_udp_port()
        onboard_err = workdir / "onboard.stderr"
        with open(onboard_err, "wb") as err:
            onboard = subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
                 "--mavlink", f"udpout:127.0.0.1:{port}", "--params", str(workdir / "p.parm"),
                 "--log-dir", str(workdir / "logs")],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL)
        procs.append(onboard)
        say(f"onboard service running (pid {onboard.pid}), MAVLink on udp port {port}")
        try:
            yield Stack(f"udpin:127.0.0.1:{port}", truth_log, workdir / "logs")
        except GcsError as exc:
            if onboard.poll() is not None:
                raise StageError(f"{exc.message} (the onboard service exited "
                                 f"{onboard.returncode}: {_tail(onboard_err)})") from exc
            raise
    finally:
        for proc in reversed(procs):
            stop_process(proc)
        say("demo processes stopped")
