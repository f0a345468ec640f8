"""The vcan hub as a CHILD PROCESS of the simulator (its own GIL: no added latency from the
simulator's busy loop), tied to the parent's life.

``python -m sim_bridge.service.hub_process PARENT_PID`` asks Linux to SIGTERM it when the parent
dies
(``prctl(PR_SET_PDEATHSIG)``; elsewhere it only checks the parent at start), then runs
``python -m sim_bridge.vcan --port 0 --json``. :class:`HubProcess` starts it in its own
process group (a terminal's Ctrl-C reaches the simulator, which then stops the hub itself).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

PR_SET_PDEATHSIG = 1


class HubStartError(RuntimeError):
    """The hub child did not come up."""


class HubProcess:
    """Start/stop the hub child; :attr:`channel` once started."""

    def __init__(self, start_timeout_s: float = 10.0) -> None:
        self.start_timeout_s = start_timeout_s
        self.channel = ""
        self.interface = ""
        self._proc: subprocess.Popen[bytes] | None = None

    @property
    def pid(self) -> int | None:
        """Process id of the hub child (None before start / after stop)."""
        return self._proc.pid if self._proc is not None else None

    def start(self) -> str:
        """Spawn the hub and wait for its endpoint line; return the channel."""
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "sim_bridge.service.hub_process", str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, env=env, process_group=0,
        )
        assert self._proc.stdout is not None
        ready, _, _ = select.select([self._proc.stdout], [], [], self.start_timeout_s)
        line = self._proc.stdout.readline() if ready else b""
        try:
            info = json.loads(line)
            self.channel, self.interface = str(info["channel"]), str(info["interface"])
        except (ValueError, KeyError, TypeError):
            code = self._proc.poll()
            self.stop()
            raise HubStartError(f"the vcan hub did not start (exit status {code}, "
                                f"output {line[:200]!r})") from None
        return self.channel

    def alive(self) -> bool:
        """True while the child runs."""
        return self._proc is not None and self._proc.poll() is None

    def stop(self, grace_s: float = 3.0) -> int | None:
        """SIGTERM, wait ``grace_s``, then SIGKILL; reap. Returns its exit status."""
        proc, self._proc = self._proc, None
        if proc is None:
            return None
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
        return proc.returncode


def _die_with_parent(parent_pid: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        sys.exit(0)


def main(argv: list[str]) -> int:
    """Child entry point: ``PARENT_PID`` then optional extra hub arguments."""
    if not argv or not argv[0].isdigit():
        print("usage: python -m sim_bridge.service.hub_process PARENT_PID [hub args]",
              file=sys.stderr)
        return 2
    _die_with_parent(int(argv[0]))
    from sim_bridge.vcan.__main__ import main as hub_main

    return hub_main(["--port", "0", "--json", *argv[1:]])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
