"""Fault-injection fixtures: the simulator (lockstep, flat course, ground-truth log) and the
onboard service as processes, a pymavlink GCS, and what each run left behind.

The process fixtures ``serve``, ``onboard`` and ``tools`` are those of
``tests/integration/conftest.py`` (loaded by path: with ``--import-mode=importlib`` there is no
package to import them from), so every process a test starts is stopped, also on failure.
"""

from __future__ import annotations

import importlib.util
import json
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from onboard.log import LogReader

ROOT = Path(__file__).resolve().parents[2]


def _load_integration_conftest() -> Any:
    spec = importlib.util.spec_from_file_location(
        "spherepilot_integration_conftest", ROOT / "tests" / "integration" / "conftest.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_IC = _load_integration_conftest()
serve = _IC.serve
onboard = _IC.onboard
tools = _IC.tools
child_env = _IC.child_env
pid_alive = _IC.pid_alive
stop_process = _IC.stop_process

ARM, SET_MODE, CHANGE_SPEED = 400, 176, 178
GUIDED, HOLD, AUTO = 15, 4, 10
RATE_HZ = 500.0
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
WATCHED = ["LOCAL_POSITION_NED", "STATUSTEXT", "HEARTBEAT", "SYS_STATUS", "NAMED_VALUE_FLOAT"]


@dataclass
class Seen:
    """What the GCS received, stamped with the vehicle time (s) of the latest position."""

    t_s: float = 0.0
    texts: list[tuple[float, str]] = field(default_factory=list)
    heartbeats: list[tuple[float, bool, int]] = field(default_factory=list)  # armed, mode
    positions: list[tuple[float, float, float]] = field(default_factory=list)  # x_m, vx_m_s
    sensors: list[tuple[float, int, int]] = field(default_factory=list)  # present, healthy
    named: dict[str, list[tuple[float, float]]] = field(default_factory=dict)

    def text(self, needle: str) -> tuple[float, str] | None:
        """The first STATUSTEXT containing ``needle``."""
        return next((t for t in self.texts if needle in t[1]), None)

    def modes(self) -> set[int]:
        return {mode for _t, _armed, mode in self.heartbeats}


@dataclass
class Outcome:
    """Everything a finished run left: onboard log, ground truth, simulator counters."""

    log: dict[str, np.ndarray]
    log_rows: int
    log_torn: bool
    rows_per_block: int
    truth: dict[str, np.ndarray]
    summary: dict[str, Any]
    seen: Seen
    onboard_rc: int | None

    def armed_changes(self) -> list[tuple[float, bool]]:
        """``(t_s, armed)`` at every change of the onboard log's ``armed`` column."""
        armed = self.log["armed"] > 0.5
        idx = np.nonzero(np.diff(armed.astype(int)))[0] + 1
        return [(float(self.log["t_s"][i]), bool(armed[i])) for i in idx]

    def armed_at(self) -> float:
        changes = [t for t, armed in self.armed_changes() if armed]
        assert changes, "the vehicle never armed"
        return changes[0]

    def settled_at(self, settle_s: float = 3.0) -> float:
        """``settle_s`` after the speed reference first moved (the end of the transient)."""
        moving = self.log["v_ref_m_s"] > 1e-6
        assert moving.any(), "no speed was commanded"
        return float(self.log["t_s"][np.argmax(moving)]) + settle_s

    def disarmed_after(self, t_s: float) -> float | None:
        """The first disarm at or after ``t_s`` (None: stayed armed)."""
        return next((t for t, armed in self.armed_changes() if not armed and t >= t_s), None)

    def truth_window(self, name: str, start_s: float, end_s: float) -> np.ndarray:
        t = self.truth["t_s"]
        return self.truth[name][(t >= start_s) & (t < end_s)]

    def log_window(self, name: str, start_s: float, end_s: float) -> np.ndarray:
        t = self.log["t_s"]
        return self.log[name][(t >= start_s) & (t < end_s)]

    def truth_at(self, name: str, t_s: np.ndarray) -> np.ndarray:
        """A truth column at the onboard log's times (step k's state is the time of row k)."""
        return np.interp(t_s, self.truth["t_s"], self.truth[name])


def read_log(log_dir: Path) -> LogReader:
    """The one onboard log in ``log_dir``."""
    logs = sorted(log_dir.glob("*.splog"))
    assert len(logs) == 1, logs
    return LogReader(logs[0])


class Rig:
    """``serve`` + ``onboard`` for one fault run; :meth:`finish` stops both and reads the logs."""

    def __init__(self, serve_fn: Callable[..., Any], onboard_fn: Callable[..., Any],
                 workdir: Path, sim_args: tuple[str, ...], onboard_args: tuple[str, ...]) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        self.workdir = workdir
        self.endpoints = workdir / "endpoints.json"
        self.truth_path = workdir / "truth.splog"
        self.log_dir = workdir / "logs"
        self.served = serve_fn("--lockstep", "--course", "flat", "--endpoints",
                               str(self.endpoints), "--truth-log", str(self.truth_path),
                               *sim_args)
        params = workdir / "vehicle.parm"
        if not params.exists():  # the fault tests read the onboard log before the arm too
            params.write_text("LOG_DISARMED 1\n")
        self.vehicle = onboard_fn(self.endpoints, "--params", str(params),
                                  "--log-dir", str(self.log_dir), *onboard_args)
        self.seen = Seen()

    # --- driving ----------------------------------------------------------------------------
    def drive(self, speed_m_s: float = 1.0, gcs_timeout_s: float | None = None) -> None:
        """GCS heartbeats on, GUIDED, arm as soon as ready, ``speed_m_s``."""
        v = self.vehicle
        v.start_heartbeats()
        v.heartbeat()
        if gcs_timeout_s is not None:
            self.set_param("FS_GCS_TIMEOUT", gcs_timeout_s)
        assert self.command(SET_MODE, 1.0, GUIDED) == 0
        deadline = time.monotonic() + 60.0
        while self.command(ARM, 1.0) != 0:
            assert time.monotonic() < deadline, f"could not arm: {self.seen.texts[-3:]}"
            time.sleep(0.2)
        self.speed(speed_m_s)

    def speed(self, speed_m_s: float) -> None:
        assert self.command(CHANGE_SPEED, 1.0, speed_m_s, -1.0) == 0, self.seen.texts[-3:]

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG; its result (None: no COMMAND_ACK). What arrives meanwhile is
        recorded in ``seen``."""
        v = self.vehicle
        values = [*params, *([0.0] * (7 - len(params)))]
        with v._send_lock:
            v.gcs.mav.command_long_send(1, 1, command, 0, *values)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = v.gcs.recv_match(type=[*WATCHED, "COMMAND_ACK"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() != "COMMAND_ACK":
                self._record(msg)
            elif msg.command == command:
                return int(msg.result)
        return None

    def set_param(self, name: str, value: float) -> None:
        gcs = self.vehicle.gcs
        gcs.mav.param_set_send(1, 1, name.encode(), value, 9)  # MAV_PARAM_TYPE_REAL32
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            msg = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name:
                assert abs(msg.param_value - value) < 1e-6, (name, msg.param_value)
                return
        raise AssertionError(f"no PARAM_VALUE echo for {name}")

    def watch(self, until_s: float, timeout_s: float = 120.0,
              stop: Callable[[Seen], bool] = lambda seen: False) -> Seen:
        """Record telemetry until vehicle time ``until_s``, ``stop(seen)``, or ``timeout_s``
        of wall time (the vehicle's clock may stop: then it returns what it saw)."""
        gcs, s = self.vehicle.gcs, self.seen
        deadline = time.monotonic() + timeout_s
        while s.t_s < until_s and time.monotonic() < deadline and not stop(s):
            msg = gcs.recv_match(type=WATCHED, blocking=True, timeout=0.5)
            if msg is not None:
                self._record(msg)
        return s

    def _record(self, msg: Any) -> None:
        s = self.seen
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            s.t_s = msg.time_boot_ms / 1000.0
            s.positions.append((s.t_s, msg.x, msg.vx))
        elif kind == "STATUSTEXT":
            s.texts.append((s.t_s, msg.text))
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            s.heartbeats.append((s.t_s, bool(msg.base_mode & ARMED_FLAG), msg.custom_mode))
        elif kind == "SYS_STATUS":
            s.sensors.append((s.t_s, msg.onboard_control_sensors_present,
                              msg.onboard_control_sensors_health))
        elif kind == "NAMED_VALUE_FLOAT":
            s.named.setdefault(msg.name, []).append((s.t_s, msg.value))

    # --- the end ----------------------------------------------------------------------------
    read_log = staticmethod(read_log)

    def finish(self) -> Outcome:
        """Stop the onboard service (SIGTERM, unless it is gone) and the simulator; read."""
        rc = self.vehicle.stop()
        return self.read(rc)

    def read(self, onboard_rc: int | None) -> Outcome:
        """Stop the simulator (SIGTERM) and read both logs and its counters."""
        self.served.stop(signal.SIGTERM, timeout_s=20.0)
        reader = self.read_log(self.log_dir)
        log = reader.read()
        return Outcome(log, reader.rows, reader.torn_tail, reader.rows_per_block,
                       LogReader(self.truth_path).read(), sim_summary(self.served.stderr),
                       self.seen, onboard_rc)


def sim_summary(stderr: str) -> dict[str, Any]:
    """The counters ``serve`` logs when it stops."""
    for line in reversed(stderr.splitlines()):
        head, sep, tail = line.partition("stopped: ")
        if sep:
            return dict(json.loads(tail))
    raise AssertionError(f"serve logged no summary: {stderr[-1500:]}")


def rss_kib(pid: int) -> int:
    """Resident set size of ``pid`` (KiB) from /proc/PID/status."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError(f"no VmRSS for {pid}")


class Faults:
    """Helpers for the tests (importlib mode: the tests cannot import this module)."""

    Rig = Rig
    Outcome = Outcome
    sim_summary = staticmethod(sim_summary)
    rss_kib = staticmethod(rss_kib)
    child_env = staticmethod(child_env)
    pid_alive = staticmethod(pid_alive)
    stop_process = staticmethod(stop_process)
    RATE_HZ = RATE_HZ
    GUIDED, HOLD, AUTO = GUIDED, HOLD, AUTO


@pytest.fixture
def faults() -> type[Faults]:
    """:class:`Faults`: constants and helpers."""
    return Faults


@pytest.fixture
def rig(serve: Callable[..., Any], onboard: Callable[..., Any],
        tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    """``rig(*sim_args, onboard_args=())``: a simulator with those fault flags and an onboard
    service (both stopped at teardown by ``serve``/``onboard``)."""
    count = [0]

    def start(*sim_args: str, onboard_args: tuple[str, ...] = ()) -> Rig:
        count[0] += 1
        return Rig(serve, onboard, tmp_path / f"rig-{count[0]}", sim_args, onboard_args)

    yield start

