"""Process-level fixtures: ``spherepilot-sim serve`` as a subprocess, always cleaned up."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import sim_bridge

ROOT = Path(sim_bridge.__file__).resolve().parents[1]


class Served:
    """A running ``serve`` process and the endpoints it printed."""

    def __init__(self, proc: subprocess.Popen[bytes], endpoints: dict[str, Any],
                 stderr_path: Path) -> None:
        self.proc = proc
        self.endpoints = endpoints
        self.stderr_path = stderr_path

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> int:
        """Send ``sig`` and wait for the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout_s)

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def serve_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sim_bridge.cli", "serve", *args]


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


class Tools:
    """Helpers for tests that run the CLI themselves (importlib mode: no conftest import)."""

    env = staticmethod(child_env)
    command = staticmethod(serve_command)
    pid_alive = staticmethod(pid_alive)


@pytest.fixture
def tools() -> type[Tools]:
    """:class:`Tools`: ``command(*args)``, ``env()``, ``pid_alive(pid)``."""
    return Tools


@pytest.fixture
def serve(tmp_path: Path) -> Iterator[Callable[..., Served]]:
    """``serve(*args)`` starts the simulator and waits for its endpoints line (10 s)."""
    started: list[Served] = []

    def start(*args: str, timeout_s: float = 15.0) -> Served:
        err = tmp_path / f"serve-{len(started)}.stderr"
        with open(err, "wb") as err_fh:
            proc = subprocess.Popen(serve_command(*args), stdout=subprocess.PIPE, stderr=err_fh,
                                    stdin=subprocess.DEVNULL, env=child_env())
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
        line = proc.stdout.readline() if ready else b""
        if not line:
            proc.kill()
            proc.wait()
            pytest.fail(f"serve did not print its endpoints: {err.read_text()[-2000:]}")
        served = Served(proc, json.loads(line), err)
        started.append(served)
        return served

    yield start
    for s in started:
        hub_pid = s.endpoints.get("hub_pid")
        if s.proc.poll() is None:
            s.proc.terminate()
            try:
                s.proc.wait(10)
            except subprocess.TimeoutExpired:
                s.proc.kill()
                s.proc.wait()
        if s.proc.stdout is not None:
            s.proc.stdout.close()
        if isinstance(hub_pid, int) and pid_alive(hub_pid):
            os.kill(hub_pid, signal.SIGKILL)
