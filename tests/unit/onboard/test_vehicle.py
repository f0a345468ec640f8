"""The vehicle's decisions with fake drives: arming checks, failsafes, command validation."""

from __future__ import annotations

import math
import threading
from types import SimpleNamespace
from typing import Any

import pytest

from onboard.drivers.can_bus_health import CanBusHealth
from onboard.drivers.drive_types import DriveFault
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.mavlink.vehicle_api import ACCEPTED, DENIED, FAILED
from onboard.modes import Mission, SpeedSegment
from onboard.protocols.can_error_frame import BusState
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle


class FakeDrives:
    """Records commands; ``healthy`` toggles the drives' health."""

    def __init__(self) -> None:
        self.healthy = True
        self.commands: list[tuple[str, Any]] = []
        self.axis_state: Any = None
        self.heartbeats = 0
        self.config = SimpleNamespace(encoder_late_s=0.01)
        self.bus_state = BusState.ACTIVE
        self.lost_fault = DriveFault.ENCODER_TIMEOUT

    def snapshot(self, node: int) -> SimpleNamespace:
        faults = DriveFault.NONE if self.healthy else self.lost_fault
        return SimpleNamespace(encoder_frames=0, pos_rad=None, vel_rad_s=None, found=True,
                               healthy=self.healthy, axis_error=0, bus_voltage_v=24.0,
                               bus_current_a=0.5, axis_state=self.axis_state,
                               heartbeat_frames=self.heartbeats, faults=faults, late_frames=0)

    def snapshot_list(self, nodes: tuple[int, ...]) -> list[SimpleNamespace]:
        return [self.snapshot(n) for n in nodes]

    def set_input_torque(self, node: int, torque: float) -> bool:
        self.commands.append(("torque", torque))
        return True

    def set_axis_state(self, node: int, state: Any) -> bool:
        self.commands.append(("state", int(state)))
        return True

    def set_controller_mode(self, node: int, *modes: Any) -> bool:
        return True

    def clear_errors(self, node: int) -> bool:
        return True

    def request_bus_voltage(self, node: int) -> bool:
        return True

    def bus_health(self) -> CanBusHealth:
        return CanBusHealth("fake", self.bus_state, 0, 0, None, None, None)

    def poll_bus_state(self) -> None:
        pass


def make_vehicle() -> tuple[Vehicle, FakeDrives, list[str]]:
    drives = FakeDrives()
    texts: list[str] = []
    vehicle = Vehicle(
        VehicleConfig(params_path=None, log_dir=None),
        Devices(drives, None, None, (0, 1)),  # type: ignore[arg-type]
        PlanarEstimator(EstimatorParams()),
        all_params(),
        rate_hz=500.0,
        statustext=lambda severity, text: texts.append(text),
    )
    return vehicle, drives, texts


def test_given_no_estimate_then_arming_fails_with_prearm_texts() -> None:
    vehicle, _, _ = make_vehicle()
    outcome = vehicle.arm(True)
    assert outcome.result == FAILED and outcome.text is not None
    assert outcome.text.startswith("PreArm: ")
    assert not vehicle.armed


def test_given_a_forced_arm_at_rest_then_a_lost_drive_disarms_and_idles_it() -> None:
    vehicle, drives, texts = make_vehicle()
    assert vehicle.arm(True, force=True).result == ACCEPTED
    assert ("state", 8) in drives.commands  # CLOSED_LOOP_CONTROL
    drives.healthy = False
    vehicle.tick(0.002)
    assert not vehicle.armed
    assert ("state", 1) in drives.commands  # IDLE
    assert any(t.startswith("Failsafe: ") and t.endswith("disarming") for t in texts)
    assert drives.commands[-1] == ("torque", 0.0)


def test_given_a_failing_controller_then_the_vehicle_disarms_instead_of_crashing() -> None:
    vehicle, drives, texts = make_vehicle()
    vehicle.arm(True, force=True)

    class Broken:
        name = "broken"

        def reset(self) -> None: ...

        def step(self, *args: Any) -> tuple[float, dict[str, float]]:
            raise ZeroDivisionError

    vehicle.controller = Broken()  # type: ignore[assignment]
    vehicle.failsafes.evaluate = lambda *args: None  # type: ignore[method-assign]
    vehicle.tick(0.002)
    assert not vehicle.armed
    assert "Disarmed: controller failed (ZeroDivisionError)" in texts  # the cause, named


def test_given_a_command_during_a_tick_then_it_acts_after_the_tick() -> None:
    # a command landing between a tick's estimate and its decision made that tick act on it or
    # not by the wall clock: two lockstep runs of one seed entered the mode on different ticks
    vehicle, drives, _ = make_vehicle()
    in_tick, release = threading.Event(), threading.Event()
    read_drives = drives.snapshot_list

    def read_slowly(nodes: tuple[int, ...]) -> list[SimpleNamespace]:
        in_tick.set()
        release.wait(5.0)
        return read_drives(nodes)

    drives.snapshot_list = read_slowly  # type: ignore[method-assign]
    ticking = threading.Thread(target=vehicle.tick, args=(0.002,))
    ticking.start()
    assert in_tick.wait(5.0)
    outcomes: list[Any] = []
    arming = threading.Thread(target=lambda: outcomes.append(vehicle.arm(True, force=True)))
    arming.start()
    arming.join(0.2)
    assert arming.is_alive() and not vehicle.armed  # the tick in progress comes first
    release.set()
    ticking.join(5.0)
    arming.join(5.0)
    assert outcomes[0].result == ACCEPTED and vehicle.armed


@pytest.mark.parametrize("speed", [50.0, math.nan, math.inf, -9.0])
def test_given_bad_speeds_then_denied_with_a_reason(speed: float) -> None:
    vehicle, _, _ = make_vehicle()
    outcome = vehicle.change_speed(speed)
    assert outcome.result == DENIED and outcome.text


def test_given_each_mode_then_change_speed_acts_only_where_the_mode_drives() -> None:
    vehicle, _, _ = make_vehicle()
    assert vehicle.change_speed(1.0).result == DENIED  # HOLD stands still: not a silent yes
    assert vehicle.change_speed(0.0).result == ACCEPTED  # standing still is what it does
    assert vehicle.set_mode(15).result == ACCEPTED
    assert vehicle.change_speed(1.0).result == ACCEPTED and vehicle.guided.target_m_s == 1.0
    assert vehicle.upload_mission(Mission((SpeedSegment(3.0, duration_s=20.0),))).result == ACCEPTED
    assert vehicle.set_mode(10).result == ACCEPTED
    assert vehicle.change_speed(2.0).result == ACCEPTED and vehicle.auto.target_m_s == 2.0
    assert vehicle.guided.target_m_s == 1.0


def test_given_modes_then_unknown_and_empty_auto_are_denied() -> None:
    vehicle, _, _ = make_vehicle()
    assert vehicle.set_mode(99).result == DENIED
    assert vehicle.set_mode(10).result == DENIED  # no mission
    assert vehicle.velocity_setpoint(1.0).result == DENIED  # not GUIDED
    assert vehicle.set_mode(15).result == ACCEPTED
    assert vehicle.velocity_setpoint(1.0).result == ACCEPTED
    mission = Mission((SpeedSegment(3.0, duration_s=20.0),))
    assert vehicle.upload_mission(mission).result == ACCEPTED
    assert vehicle.set_mode(10).result == ACCEPTED
    bad = Mission((SpeedSegment(30.0, duration_s=1.0),))
    assert vehicle.upload_mission(bad).result == DENIED


def test_given_a_gain_change_while_armed_then_it_waits_for_disarm() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.arm(True, force=True)
    before = vehicle.controller
    assert vehicle.params.set("FAI_K1", 0.8).accepted
    assert vehicle.controller is before
    assert any("takes effect when disarmed" in t for t in texts)
    vehicle.arm(False)
    assert vehicle.controller is not before


def test_given_a_watchdog_request_then_the_next_tick_disarms() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.arm(True, force=True)
    vehicle.request_disarm("control loop stalled for 250 ms")
    vehicle.tick(0.002)
    assert not vehicle.armed and any("stalled" in t for t in texts)


def test_given_a_disarmed_vehicle_whose_drive_stays_armed_then_idle_is_sent_again() -> None:
    vehicle, drives, _ = make_vehicle()
    drives.axis_state, drives.heartbeats = 8, 5  # CLOSED_LOOP_CONTROL: the IDLE was lost
    vehicle.tick(0.0)
    vehicle.tick(0.002)  # same heartbeat: no second IDLE
    assert drives.commands.count(("state", 1)) == 1
    drives.heartbeats = 6
    vehicle.tick(0.004)
    assert drives.commands.count(("state", 1)) == 2
    drives.axis_state, drives.heartbeats = 1, 7
    vehicle.tick(0.006)
    assert drives.commands.count(("state", 1)) == 2


def test_failure_injection_is_refused_unless_sys_failure_en() -> None:
    vehicle, _, _ = make_vehicle()
    gyro, off = 0, 1  # FAILURE_UNIT_SENSOR_GYRO, FAILURE_TYPE_OFF
    refused = vehicle.inject_failure(gyro, off, 0)
    assert refused.result == DENIED and "SYS_FAILURE_EN" in (refused.text or "")
    assert not vehicle.failures.active
    vehicle.params.set("SYS_FAILURE_EN", 1.0)
    accepted = vehicle.inject_failure(gyro, off, 0)
    assert accepted.result == ACCEPTED and vehicle.failures.active
    assert accepted.text == "Failure injected into the estimator: IMU OFF"


def test_given_an_armed_drive_that_leaves_closed_loop_then_the_vehicle_disarms() -> None:
    vehicle, drives, texts = make_vehicle()
    vehicle.failsafes.evaluate = lambda *args: None  # type: ignore[method-assign]
    drives.axis_state = 8
    vehicle.arm(True, force=True)
    drives.heartbeats = 1
    vehicle.tick(0.002)
    assert vehicle.armed
    drives.axis_state, drives.heartbeats = 1, 2  # IDLE: it rebooted or idled itself
    vehicle.tick(0.004)
    assert not vehicle.armed
    assert "Failsafe: drive 0 out of closed loop: disarming" in texts


def test_given_a_lost_closed_loop_request_then_it_is_sent_again_then_disarm() -> None:
    vehicle, drives, texts = make_vehicle()
    vehicle.failsafes.evaluate = lambda *args: None  # type: ignore[method-assign]
    drives.axis_state = 1
    vehicle.arm(True, force=True)
    for beat in range(1, 4):  # each heartbeat still IDLE: the request is sent again
        drives.heartbeats = beat
        vehicle.tick(0.002 * beat)
        assert vehicle.armed
    assert drives.commands.count(("state", 8)) == 4
    drives.heartbeats = 4
    vehicle.tick(0.01)
    assert not vehicle.armed
    assert "Failsafe: drive 0 not in closed loop: disarming" in texts


def test_given_a_bus_off_while_armed_then_it_is_reported_and_handled_as_a_lost_drive() -> None:
    vehicle, drives, texts = make_vehicle()
    vehicle.arm(True, force=True)
    drives.healthy, drives.lost_fault = False, DriveFault.BUS_OFF
    drives.bus_state = BusState.BUS_OFF
    for k in range(1, 21):
        vehicle.tick(0.002 * k)
    assert "CAN bus-off: drives unreachable" in texts
    assert not any("drive 0 fault" in t for t in texts)  # lost (may come back), not failed
    assert not vehicle.armed and drives.commands[-1] == ("torque", 0.0)
    drives.healthy, drives.bus_state = True, BusState.ACTIVE
    for k in range(21, 41):
        vehicle.tick(0.002 * k)
    assert "CAN bus error-active after bus-off" in texts
    assert sum(t.startswith("CAN bus-off") for t in texts) == 1
