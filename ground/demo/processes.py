"""The demo's process start-up: the simulator (``python -m sim_bridge.cli serve --truth-log``)
and the onboard service (``python -m onboard run``) started as PROCESSES on this machine (never
imported), watched while the run goes, and stopped in a ``finally`` (their bus hub too)."""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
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


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False
    except OSError:
        return True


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


def _stop_pid(pid: int) -> None:
    """A process the simulator started for us (its bus hub), if it outlived the simulator."""
    if not _alive(pid):
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + STOP_WAIT_S
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if _alive(pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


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
    hub_pids: list[int] = []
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
        info = json.loads(line)
        if isinstance(info, dict) and isinstance(info.get("hub_pid"), int):
            hub_pids.append(int(info["hub_pid"]))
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
        for pid in hub_pids:
            _stop_pid(pid)
        say("demo processes stopped")
