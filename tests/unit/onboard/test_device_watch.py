"""Devices gone (exit for the supervisor) and stale telemetry once the loop stops ticking."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from onboard.drivers.can_bus_health import CanBusHealth
from onboard.drivers.drive_types import DriveFault
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.failsafes.device_watch import DeviceProbe, DevicesGone
from onboard.mavlink import telemetry as tm
from onboard.mavlink.vehicle_api import MAV_STATE_CRITICAL, SensorHealth, Telemetry, stale_safe
from onboard.mavlink.vehicle_state import TELEMETRY_STALE_S
from onboard.protocols.can_error_frame import BusState
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle

EXIT_S = 5.0


class FakeDrives:
    """Healthy drives that accept every command."""

    config = SimpleNamespace(encoder_late_s=0.01)

    def snapshot(self, node: int) -> SimpleNamespace:
        return SimpleNamespace(encoder_frames=0, pos_rad=None, vel_rad_s=None, found=True,
                               healthy=True, axis_error=0, bus_voltage_v=24.0,
                               bus_current_a=0.5, axis_state=None, heartbeat_frames=0,
                               faults=DriveFault.NONE, late_frames=0)

    def snapshot_list(self, nodes: tuple[int, ...]) -> list[SimpleNamespace]:
        return [self.snapshot(n) for n in nodes]

    def bus_health(self) -> CanBusHealth:
        return CanBusHealth("fake", BusState.ACTIVE, 0, 0, None, None, None)

    def __getattr__(self, name: str) -> Any:  # set_input_torque, set_axis_state, ...
        return lambda *args, **kwargs: True


class Counters:
    def __init__(self) -> None:
        self.activity = self.errors = 0

    def probe(self, name: str) -> DeviceProbe:
        return DeviceProbe(name, lambda: self.activity, lambda: self.errors)


def run(gone: DevicesGone, seconds: float, *, ticking: bool = True, armed: bool = False,
        step: Counters | None = None, fail: bool = False, data: bool = False,
        start_s: float = 0.0, ticks0: int = 0) -> tuple[str | None, float]:
    """Sample every 0.25 s for ``seconds``: the first reason and when."""
    t, ticks = start_s, ticks0
    while t < start_s + seconds:
        t += 0.25
        ticks += 1 if ticking else 0
        if step is not None:
            step.errors += 1 if fail else 0
            step.activity += 1 if data else 0
        reason = gone.sample(t, ticks, armed, EXIT_S)
        if reason is not None:
            return reason, t - start_s
    return None, seconds


def test_given_ticks_that_stop_then_gone_after_the_bound_armed_or_not() -> None:
    for armed in (False, True):
        gone = DevicesGone([])
        assert run(gone, 10.0)[0] is None
        reason, after = run(gone, 10.0, ticking=False, armed=armed, start_s=10.0, ticks0=40)
        assert reason is not None and reason.startswith("no control tick")
        assert EXIT_S <= after <= EXIT_S + 0.5


def test_given_a_failing_port_then_gone_only_when_disarmed_and_nothing_arrives() -> None:
    c = Counters()
    gone = DevicesGone([c.probe("IMU")])
    assert run(gone, 20.0, step=c, fail=True, armed=True)[0] is None  # failsafes act first
    reason, after = run(gone, 10.0, step=c, fail=True, start_s=20.0, ticks0=80)
    assert reason == "IMU port failing for 5 s" and after <= 0.5  # failing since 20 s ago
    c2 = Counters()
    gone = DevicesGone([c2.probe("CAN")])
    assert run(gone, 20.0, step=c2, fail=True, data=True)[0] is None  # errors, but data too
    assert run(gone, 20.0, step=c2)[0] is None  # a quiet port (e-stop): not gone


def test_given_exit_disabled_then_never_gone() -> None:
    gone = DevicesGone([])
    assert gone.sample(0.0, 0, False, 0.0) is None
    assert gone.sample(100.0, 0, False, 0.0) is None


def test_given_a_stale_snapshot_then_sys_status_says_unhealthy_and_critical() -> None:
    good = Telemetry(sensors=SensorHealth(True, True, True, True, True, True, True))
    present, _enabled, health = tm.sensor_bits(good)
    stale = stale_safe(good)
    s_present, _e, s_health = tm.sensor_bits(stale)
    assert s_present == present and health & ~s_health == health & ~tm._S.MAV_SYS_STATUS_GEOFENCE
    assert stale.system_status == MAV_STATE_CRITICAL and stale.stale
    assert tm.heartbeat(stale).system_status == MAV_STATE_CRITICAL


def test_given_a_vehicle_whose_ticks_stop_then_its_telemetry_goes_stale() -> None:
    wall = [100.0]
    vehicle = Vehicle(VehicleConfig(params_path=None, log_dir=None),
                      Devices(FakeDrives(), None, None, (0, 1)),  # type: ignore[arg-type]
                      PlanarEstimator(EstimatorParams()), all_params(), rate_hz=500.0,
                      wall_fn=lambda: wall[0])
    for k in range(50):
        vehicle.tick(k * 0.002)
    assert not vehicle.telemetry().stale
    wall[0] += TELEMETRY_STALE_S * 0.9
    assert not vehicle.telemetry().stale
    wall[0] += TELEMETRY_STALE_S * 0.2
    t = vehicle.telemetry()
    assert t.stale and t.system_status == MAV_STATE_CRITICAL and not t.sensors.motors_healthy
    vehicle.tick(0.1)
    assert not vehicle.telemetry().stale
