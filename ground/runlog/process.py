"""Who is writing a run, and whether that process still lives (to show dead runs 'incomplete').

A process is identified by host name, pid and, on Linux, the boot id and the process start time
(``/proc/<pid>/stat`` field 22), so neither a reboot nor a recycled pid passes for the writer.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from pathlib import Path

_BOOT_ID = Path("/proc/sys/kernel/random/boot_id")


@dataclass(frozen=True, slots=True)
class ProcessId:
    """A process: ``boot`` and ``start`` are '' where the platform cannot tell."""

    host: str
    pid: int
    boot: str = ""
    start: str = ""


def _stat(pid: int) -> tuple[str, str] | None:
    """(state, start time in clock ticks) from ``/proc/<pid>/stat``; None if unavailable."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[-1].split()  # the command name may hold spaces and ')'
    return (fields[0], fields[19]) if len(fields) > 19 else None


def _boot_id() -> str:
    try:
        return _BOOT_ID.read_text().strip()
    except OSError:
        return ""


def current_process() -> ProcessId:
    """This process."""
    stat = _stat(os.getpid())
    return ProcessId(socket.gethostname(), os.getpid(), _boot_id(), stat[1] if stat else "")


def is_alive(proc: ProcessId) -> bool | None:
    """True if ``proc`` still runs, False if it is known dead (or a zombie), None when it
    cannot be told (another host)."""
    if proc.host != socket.gethostname():
        return None
    boot = _boot_id()
    if proc.boot and boot and proc.boot != boot:
        return False
    stat = _stat(proc.pid)
    if stat is not None:
        state, start = stat
        return state not in ("Z", "X") and (not proc.start or proc.start == start)
    if Path("/proc/self/stat").exists():
        return False  # procfs works and has no such pid
    try:
        os.kill(proc.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True
