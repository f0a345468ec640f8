"""A fake vehicle, a real ParamStore and an independent pymavlink GCS on loopback UDP.

The endpoint under test sends to ``udpout:127.0.0.1:PORT``; the GCS is a plain
``mavutil.mavlink_connection('udpin:127.0.0.1:PORT')`` that packs MAVLink 2 (its own
``common`` instance, so the process-wide mavutil dialect is never switched).
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import MavlinkEndpoint
from onboard.mavlink.vehicle_api import CommandOutcome, SensorHealth, Telemetry
from onboard.modes import Mission
from onboard.params import Param, ParamStore

ACCEPTED, DENIED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
LONG_NAME = "CTL_LONGNAME_16C"  # exactly 16 characters: sent without a NUL terminator
assert len(LONG_NAME) == 16


class FakeVehicle:
    """VehicleCommands with scripted answers; records every call."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.calls: list[tuple[str, Any]] = []
        self.ready = True
        self.armed = False
        self.mode = 4
        self.speed = 0.0
        self.mission_value = Mission()
        self.gcs_heartbeats = 0
        self.snapshot = Telemetry(
            time_s=12.5, x_m=1.25, vx_m_s=0.5, phi_rad=0.1, phid_rad_s=-0.2,
            lat_deg=48.1, lon_deg=11.5, alt_m=520.0, gps_fix_type=6, gps_satellites=14,
            gps_hdop=0.7, battery_voltage_v=24.8, battery_current_a=1.5, loop_load_pct=42.0,
            sensors=SensorHealth(True, True, True, False, True, True, True, False),
            diagnostics=(("s_fai", 0.01), ("a_very_long_name", 2.0)),
        )

    def _log(self, name: str, value: Any) -> None:
        with self.lock:
            self.calls.append((name, value))

    def telemetry(self) -> Telemetry:
        with self.lock:
            return replace(self.snapshot, armed=self.armed, custom_mode=self.mode)

    def arm(self, arm: bool, *, force: bool = False) -> CommandOutcome:
        self._log("arm", (arm, force))
        if arm and not self.ready and not force:
            return CommandOutcome(DENIED, "PreArm: estimator not ready")
        self.armed = arm
        return CommandOutcome(ACCEPTED)

    def set_mode(self, custom_mode: int) -> CommandOutcome:
        self._log("set_mode", custom_mode)
        if custom_mode not in (4, 10, 15):
            return CommandOutcome(DENIED, f"Unknown mode {custom_mode}")
        self.mode = custom_mode
        return CommandOutcome(ACCEPTED)

    def change_speed(self, speed_m_s: float) -> CommandOutcome:
        self._log("change_speed", speed_m_s)
        self.speed = speed_m_s
        return CommandOutcome(ACCEPTED)

    def velocity_setpoint(self, vx_m_s: float) -> CommandOutcome:
        self._log("velocity_setpoint", vx_m_s)
        if self.mode != 15:
            return CommandOutcome(DENIED, "Velocity setpoints need GUIDED")
        return CommandOutcome(ACCEPTED)

    def start_mission(self) -> CommandOutcome:
        self._log("start_mission", None)
        return CommandOutcome(ACCEPTED)

    def upload_mission(self, mission: Mission) -> CommandOutcome:
        self._log("upload_mission", mission)
        if any(s.speed_m_s > 5.0 for s in mission.segments):
            return CommandOutcome(DENIED, "Mission: speed above 5 m/s")
        self.mission_value = mission
        return CommandOutcome(ACCEPTED)

    def mission(self) -> Mission:
        return self.mission_value

    def gcs_heartbeat(self, wall_time_s: float) -> None:
        with self.lock:
            self.gcs_heartbeats += 1

    def called(self, name: str) -> list[Any]:
        with self.lock:
            return [v for n, v in self.calls if n == name]


def make_store() -> ParamStore:
    return ParamStore(
        [
            Param("CTL_TYPE", 0, 0, 3, "", "controller", integer=True),
            Param("FAI_K1", 2.5, 0.0, 100.0, "", "gain"),
            Param("FAI_LAMBDA", 0.8, 0.0, 10.0, "", "surface slope"),
            Param(LONG_NAME, 1.0, 0.0, 5.0, "", "a 16-character name"),
            *(Param(f"PID_G{i:02d}", float(i), 0.0, 1000.0, "", "filler") for i in range(40)),
        ]
    )


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Gcs:
    """An independent pymavlink ground station (sysid 255, compid 190)."""

    def __init__(self, port: int, *, sysid: int = 255, compid: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid
        )
        self.conn.mav = mavlink2.MAVLink(self.conn, srcSystem=sysid, srcComponent=compid)
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.mav = self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def recv(
        self, types: str | list[str], timeout: float = 3.0,
        cond: Callable[[Any], bool] | None = None,
    ) -> Any:
        """The next message of ``types`` (satisfying ``cond``), or None after ``timeout``."""
        wanted = [types] if isinstance(types, str) else types
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            m = self.conn.recv_match(type=wanted, blocking=True, timeout=min(left, 0.2))
            if m is not None and (cond is None or cond(m)):
                return m
        return None

    def collect(self, types: str | list[str], seconds: float) -> list[Any]:
        """Every message of ``types`` arriving within ``seconds``."""
        wanted = [types] if isinstance(types, str) else types
        out = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            m = self.conn.recv_match(type=wanted, blocking=True, timeout=min(left, 0.1))
            if m is not None:
                out.append(m)
        return out

    def collect_n(self, types: str | list[str], n: int, timeout: float = 3.0) -> list[Any]:
        """Messages of ``types`` until ``n`` arrived or ``timeout`` passed."""
        out: list[Any] = []
        deadline = time.monotonic() + timeout
        while len(out) < n and (left := deadline - time.monotonic()) > 0:
            m = self.recv(types, left)
            if m is not None:
                out.append(m)
        return out

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def command(self, command: int, *params: float, target: int = 1, timeout: float = 3.0) -> Any:
        """COMMAND_LONG; returns its COMMAND_ACK (or None)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.mav.command_long_send(target, 1, command, 0, *p)
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)


@pytest.fixture
def vehicle() -> FakeVehicle:
    return FakeVehicle()


@pytest.fixture
def store() -> ParamStore:
    return make_store()


@pytest.fixture
def link_factory(
    vehicle: FakeVehicle, store: ParamStore
) -> Iterator[Callable[..., tuple[MavlinkEndpoint, Gcs]]]:
    """``make(**endpoint_kwargs) -> (endpoint, gcs)``, the GCS already heard a heartbeat."""
    opened: list[tuple[MavlinkEndpoint, Gcs]] = []

    def make(**kwargs: Any) -> tuple[MavlinkEndpoint, Gcs]:
        port = free_udp_port()
        gcs = Gcs(port)
        endpoint = MavlinkEndpoint(vehicle, store, [f"udpout:127.0.0.1:{port}"], **kwargs)
        opened.append((endpoint, gcs))
        endpoint.start()
        assert gcs.recv("HEARTBEAT", 3.0) is not None, "no heartbeat from the endpoint"
        return endpoint, gcs

    yield make
    for endpoint, gcs in opened:
        endpoint.stop()
        with contextlib.suppress(OSError):
            gcs.close()


@pytest.fixture
def gcs_pair(
    vehicle: FakeVehicle, store: ParamStore
) -> Iterator[tuple[MavlinkEndpoint, list[Gcs]]]:
    """One endpoint with two udpout URLs, a GCS on each."""
    ports = [free_udp_port(), free_udp_port()]
    stations = [Gcs(p) for p in ports]
    endpoint = MavlinkEndpoint(vehicle, store, [f"udpout:127.0.0.1:{p}" for p in ports])
    endpoint.start()
    try:
        yield endpoint, stations
    finally:
        endpoint.stop()
        for gcs in stations:
            gcs.close()


@pytest.fixture
def link(
    link_factory: Callable[..., tuple[MavlinkEndpoint, Gcs]],
) -> tuple[MavlinkEndpoint, Gcs]:
    return link_factory()


def wait_until(predicate: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    """Poll ``predicate`` until true (True) or ``timeout_s`` passed (False)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture
def until() -> Callable[..., bool]:
    return wait_until
