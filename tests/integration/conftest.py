"""Process-level fixtures: ``spherepilot-sim serve`` as a subprocess, always cleaned up.

The simulator's drives live on the bus ``$SPHEREPILOT_TEST_CAN`` names (``INTERFACE:CHANNEL``,
e.g. ``socketcan:vcan0`` or ``spherepilot_vcan:127.0.0.1:29536``; the built-in hub when unset),
except in tests marked ``builtin_hub`` (they are about the hub). A named bus that cannot be
opened here skips the test with the reason (pytest ``-ra`` prints it).
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

import sim_bridge
from ground.demo import processes as demo_processes

ROOT = Path(sim_bridge.__file__).resolve().parents[1]
TEST_CAN_ENV = "SPHEREPILOT_TEST_CAN"


def env_can_bus() -> tuple[str, str] | None:
    """``(interface, channel)`` from ``$SPHEREPILOT_TEST_CAN``; None: the built-in hub."""
    text = os.environ.get(TEST_CAN_ENV, "").strip()
    if not text:
        return None
    interface, sep, channel = text.partition(":")
    if not (sep and interface and channel):
        raise pytest.UsageError(f"{TEST_CAN_ENV}={text!r}: expected INTERFACE:CHANNEL, "
                                "e.g. socketcan:vcan0")
    return interface, channel


def kernel_can_missing(channel: str) -> str | None:
    """Why the kernel CAN link ``channel`` cannot be used here (None: it can)."""
    try:
        socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError) as exc:
        return (f"no kernel CAN on this machine (socket(PF_CAN): {exc}); on a Linux host "
                f"with the vcan module run 'make vcan' (deploy/vcan-up.sh)")
    link = Path("/sys/class/net") / channel
    if not link.exists():
        return f"no CAN link {channel} (create it: 'make vcan' or deploy/vcan-up.sh {channel})"
    state = (link / "operstate").read_text().strip() if (link / "operstate").exists() else "?"
    if state not in ("up", "unknown"):
        return f"CAN link {channel} is {state}: 'sudo ip link set up {channel}'"
    return None


def can_bus_missing(interface: str, channel: str) -> str | None:
    """Why python-can cannot open ``interface``/``channel`` here (None: it can)."""
    if interface == "socketcan":
        reason = kernel_can_missing(channel)
        if reason is not None:
            return reason
    try:
        import can

        can.Bus(interface=interface, channel=channel).shutdown()
    except Exception as exc:  # noqa: BLE001 - any backend's failure is a reason to skip
        return f"CAN {interface} {channel} cannot be opened: {exc}"
    return None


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


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = 15.0,
                 sig: int = signal.SIGTERM) -> int:
    """Stop and reap ``proc`` as the demo does (:func:`ground.demo.processes.stop_process`),
    giving it the tests' 15 s (not the demo's 10 s) to exit before SIGKILL."""
    return demo_processes.stop_process(proc, timeout_s, sig)


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


class Tools:
    """Helpers for tests that run the CLI themselves (importlib mode: no conftest import):
    ``command``, ``env``, ``pid_alive``, ``kernel_can_missing``, ``stop_process``."""

    env = staticmethod(child_env)
    command = staticmethod(serve_command)
    pid_alive = staticmethod(pid_alive)
    stop_process = staticmethod(stop_process)
    kernel_can_missing = staticmethod(kernel_can_missing)


@pytest.fixture
def tools() -> type[Tools]:
    """:class:`Tools`: ``command(*args)``, ``env()``, ``pid_alive(pid)``,
    ``stop_process(proc)``."""
    return Tools


def bus_args(request: pytest.FixtureRequest, args: tuple[str, ...]) -> tuple[str, ...]:
    """The ``--can-*`` options for the environment's bus (skip if it cannot be opened)."""
    named = env_can_bus()
    if named is None or "--can-interface" in args or request.node.get_closest_marker(
            "builtin_hub") is not None:
        return ()
    reason = can_bus_missing(*named)
    if reason is not None:
        pytest.skip(f"{TEST_CAN_ENV}={':'.join(named)}: {reason}")
    return ("--can-interface", named[0], "--can-channel", named[1])


@pytest.fixture
def serve(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Callable[..., Served]]:
    """``serve(*args)`` starts the simulator and waits for its endpoints line (10 s)."""
    started: list[Served] = []

    def start(*args: str, timeout_s: float = 15.0) -> Served:
        args = (*args, *bus_args(request, args))
        err = tmp_path / f"serve-{len(started)}.stderr"
        with open(err, "wb") as err_fh:
            proc = subprocess.Popen(serve_command(*args), stdout=subprocess.PIPE, stderr=err_fh,
                                    stdin=subprocess.DEVNULL, env=child_env())
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
        line = proc.stdout.readline() if ready else b""
        if not line:
            stop_process(proc, sig=signal.SIGKILL)
            pytest.fail(f"serve did not print its endpoints: {err.read_text()[-2000:]}")
        served = Served(proc, json.loads(line), err)
        started.append(served)
        return served

    yield start
    for s in started:
        stop_process(s.proc, 10.0)  # the vcan hub runs inside serve: it stops with it


@pytest.fixture
def vcan_hub() -> Iterator[str]:
    """A standalone vcan hub process on a free loopback port; yields its channel."""
    proc = subprocess.Popen([sys.executable, "-m", "sim_bridge.vcan", "--port", "0", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            stdin=subprocess.DEVNULL, env=child_env())
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 15.0)
        line = proc.stdout.readline() if ready else b""
        if not line:
            pytest.fail("the vcan hub did not print its channel")
        yield str(json.loads(line)["channel"])
    finally:
        stop_process(proc, 10.0)


# --- the onboard service against a simulator, with a pymavlink GCS ----------------------------

def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Onboard:
    """A running onboard service and a GCS connection to it."""

    def __init__(self, endpoints: Path, workdir: Path, env: dict[str, str], *extra: str) -> None:
        self.port = free_udp_port()
        self.workdir = workdir
        self.stderr_path = workdir / f"onboard-{self.port}.stderr"
        self.gcs = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.port}", source_system=255, source_component=190
        )
        self._send_lock = threading.Lock()
        self._beating = threading.Event()
        self._closed = threading.Event()
        self._beat_thread: threading.Thread | None = None
        with open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
                 "--mavlink", f"udpout:127.0.0.1:{self.port}",
                 "--log-dir", str(workdir / "logs"), *extra],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL, env=env,
            )

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def heartbeat(self, timeout_s: float = 20.0) -> Any:
        msg = self.gcs.wait_heartbeat(timeout=timeout_s)
        assert msg is not None, f"no heartbeat: {self.stderr[-2000:]}"
        return msg

    def send_gcs_heartbeat(self) -> None:
        with self._send_lock:
            self.gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def start_heartbeats(self) -> None:
        """Send GCS heartbeats at 1 Hz (as a ground station does) until ``stop_heartbeats``."""
        self._beating.set()
        if self._beat_thread is None:
            self._beat_thread = threading.Thread(target=self._beat, daemon=True)
            self._beat_thread.start()

    def stop_heartbeats(self) -> None:
        self._beating.clear()

    def _beat(self) -> None:
        while not self._closed.wait(1.0):
            if self._beating.is_set():
                self.send_gcs_heartbeat()

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> tuple[int | None,
                                                                                     list[str]]:
        """COMMAND_LONG; returns (result, STATUSTEXTs seen meanwhile)."""
        values = [*params, *([0.0] * (7 - len(params)))]
        with self._send_lock:
            self.gcs.mav.command_long_send(1, 1, command, 0, *values)
        texts: list[str] = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True,
                                      timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.command == command:
                return int(msg.result), texts + self._texts_for(0.5)
        return None, texts

    def _texts_for(self, seconds: float) -> list[str]:
        """STATUSTEXTs arriving within ``seconds`` (they are queued after the ACK)."""
        texts = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = self.gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
            if msg is not None:
                texts.append(msg.text)
        return texts

    def wait_vehicle_time(self, seconds: float, timeout_s: float = 120.0) -> Any:
        """The LOCAL_POSITION_NED ``seconds`` of vehicle time from now."""
        start = None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1.0)
            if msg is None:
                continue
            start = msg.time_boot_ms if start is None else start
            if msg.time_boot_ms - start >= seconds * 1000.0:
                return msg
        raise AssertionError("vehicle time did not advance")

    def arm_when_ready(self, timeout_s: float = 40.0) -> list[str]:
        """Arm as soon as the prearm checks pass; returns the refusals seen before."""
        refusals: list[str] = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.send_gcs_heartbeat()
            result, texts = self.command(400, 1.0)
            if result == 0:
                return refusals
            refusals += texts
            time.sleep(0.5)
        raise AssertionError(f"could not arm within {timeout_s} s: {refusals[-3:]}")

    def stop(self) -> int:
        self._closed.set()
        if self._beat_thread is not None:
            self._beat_thread.join(timeout=2.0)
        status = stop_process(self.proc)
        self.gcs.close()
        return status


@pytest.fixture
def onboard(tmp_path: Path) -> Iterator[Callable[..., Onboard]]:
    """``onboard(endpoints_path, *extra_args)`` starts ``spherepilot-onboard run``."""
    started: list[Onboard] = []

    def start(endpoints: Path, *extra: str) -> Onboard:
        vehicle = Onboard(endpoints, tmp_path, child_env(), *extra)
        started.append(vehicle)
        return vehicle

    yield start
    for vehicle in started:
        vehicle.stop()


# --- the stack for another MAVLink client (MAVSDK, a scripted QGroundControl) ----------------

class ClientStack:
    """``serve`` (lockstep at real-time pace, flat course, truth log) and ``onboard run``
    sending to 127.0.0.1:``port``, where the client under test listens."""

    def __init__(self, served: Served, proc: subprocess.Popen[bytes], port: int,
                 workdir: Path) -> None:
        self.served, self.proc, self.port, self.workdir = served, proc, port, workdir
        self.truth_path = workdir / "truth.splog"
        self.params_path = workdir / "vehicle.parm"

    def stop(self) -> None:
        """Stop the vehicle, then the simulator (its truth log is complete afterwards)."""
        stop_process(self.proc)
        self.served.stop(timeout_s=30.0)


@pytest.fixture
def client_stack(serve: Callable[..., Served],
                 tmp_path: Path) -> Iterator[Callable[..., ClientStack]]:
    """``client_stack(*onboard_args)`` starts the stack; stopped after the test."""
    started: list[ClientStack] = []

    def start(*extra: str) -> ClientStack:
        endpoints = tmp_path / "endpoints.json"
        served = serve("--lockstep", "--speedup", "1", "--course", "flat", "--endpoints",
                       str(endpoints), "--truth-log", str(tmp_path / "truth.splog"))
        port = free_udp_port()
        with open(tmp_path / "onboard.stderr", "wb") as err:
            proc = subprocess.Popen(
                [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
                 "--mavlink", f"udpout:127.0.0.1:{port}",
                 "--params", str(tmp_path / "vehicle.parm"),
                 "--log-dir", str(tmp_path / "logs"), *extra],
                stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
                env=child_env(),
            )
        started.append(ClientStack(served, proc, port, tmp_path))
        return started[-1]

    yield start
    for stack in started:
        stack.stop()
