"""``spherepilot-sim serve`` as a process: endpoints, signals, children, bad usage."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

KEYS = {"can", "imu", "rtk", "clock", "rate_hz", "drives"}


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_gone(pid: int, timeout_s: float = 5.0) -> bool:
    """True once ``pid`` is gone or a zombie (same test as the conftest's pid_alive)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.builtin_hub
def test_endpoints_file_matches_the_stdout_line_and_the_schema(
        serve: Callable[..., Any], tmp_path: Path) -> None:
    (tmp_path / "ep").mkdir()
    path = tmp_path / "ep" / "ep.json"
    path.write_text("stale")  # replaced, never appended to
    served = serve("--rate-hz", "250", "--seed", "9", "--endpoints", str(path))
    ep = json.loads(path.read_text())
    assert ep == served.endpoints and set(ep) >= KEYS
    assert ep["can"]["interface"] == "spherepilot_vcan"
    assert ep["can"]["channel"].startswith("127.0.0.1:")
    assert ep["imu"] == {"port": ep["imu"]["port"], "baud": 921600}
    assert ep["rtk"]["baud"] == 115200
    assert os.path.exists(ep["imu"]["port"]) and os.path.exists(ep["rtk"]["port"])
    assert (ep["clock"], ep["rate_hz"], ep["drives"], ep["seed"]) == ("lockstep", 250, [0, 1], 9)
    assert os.listdir(path.parent) == ["ep.json"]  # no temp file left beside it


@pytest.mark.builtin_hub
def test_sigterm_stops_cleanly_and_takes_the_hub_along(
        serve: Callable[..., Any], tmp_path: Path) -> None:
    path = tmp_path / "ep.json"
    served = serve("--realtime", "--course", "flat", "--endpoints", str(path))
    hub_pid = served.endpoints["hub_pid"]
    assert _alive(hub_pid)
    time.sleep(0.3)
    assert served.stop(signal.SIGTERM) == 0
    assert wait_gone(hub_pid)
    assert not os.path.exists(served.endpoints["imu"]["port"])  # pty closed
    assert path.exists()  # the endpoints file is the user's: kept
    assert "stopped" in served.stderr


def test_sigint_stops_cleanly(serve: Callable[..., Any]) -> None:
    served = serve("--lockstep")
    assert served.stop(signal.SIGINT) == 0
    assert wait_gone(served.endpoints["hub_pid"])


@pytest.mark.builtin_hub
def test_a_killed_simulator_does_not_leave_its_hub_behind(serve: Callable[..., Any]) -> None:
    served = serve("--lockstep")
    served.stop(signal.SIGKILL)
    assert wait_gone(served.endpoints["hub_pid"])


def test_duration_ends_a_realtime_run_with_status_0(serve: Callable[..., Any]) -> None:
    served = serve("--realtime", "--course", "flat", "--speedup", "4", "--duration", "1.0")
    assert served.proc.wait(10) == 0
    assert '"time_s": 1.0' in served.stderr


@pytest.mark.parametrize("args", [
    ["--speedup", "-1"], ["--lockstep", "--realtime"], ["--course", "moon"],
    ["--rate-hz", "abc"], ["--rtk-fix", "1:2"], ["--can-drop-rate", "1.5"],
    ["--faults", "/nonexistent.toml"],
])
def test_bad_usage_exits_2_with_one_line(args: list[str], tools: Any) -> None:
    res = subprocess.run(tools.command(*args), capture_output=True, text=True, env=tools.env(),
                         timeout=30)
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0]


def test_an_unwritable_endpoints_path_fails_with_status_1(tmp_path: Path, tools: Any) -> None:
    bad = str(tmp_path / "no" / "such" / "f.json")
    res = subprocess.run(tools.command("--endpoints", bad), capture_output=True, text=True,
                         env=tools.env(), timeout=30)
    assert res.returncode == 1
    assert "cannot write endpoints file" in res.stderr
