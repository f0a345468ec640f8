"""The vehicle says why it leaves a mode or disarms ("Mode A->B: <cause>", "Disarmed: <cause>"),
and refuses structural parameters while armed."""

from __future__ import annotations

from onboard.failsafes.checks import Action, FailsafeEvent
from onboard.mavlink.vehicle_api import ACCEPTED
from onboard.modes import Mission, SpeedSegment
from tests.unit.onboard.test_vehicle import make_vehicle


def test_given_an_armed_vehicle_when_commanded_to_disarm_then_it_says_commanded() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.arm(True, force=True)
    vehicle.arm(False)
    assert texts[-1] == "Disarmed: commanded"
    vehicle.arm(False)  # already disarmed: nothing more to say
    assert texts.count("Disarmed: commanded") == 1


def test_given_commanded_mode_changes_then_each_names_old_new_and_cause() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.set_mode(15)
    vehicle.upload_mission(Mission((SpeedSegment(3.0, duration_s=20.0),)))
    vehicle.set_mode(10)
    assert [t for t in texts if t.startswith("Mode ")] == [
        "Mode HOLD->GUIDED: commanded", "Mode GUIDED->AUTO: commanded"]


def test_given_a_finished_mission_then_auto_to_hold_says_mission_complete() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.upload_mission(Mission((SpeedSegment(3.0, duration_s=20.0),)))
    vehicle.set_mode(10)
    vehicle.auto.finished = True
    vehicle.tick(0.002)
    assert vehicle.mode is vehicle.hold
    assert "Mode AUTO->HOLD: mission complete" in texts


def test_given_a_hold_failsafe_in_auto_then_the_mode_change_names_the_failsafe() -> None:
    vehicle, _, texts = make_vehicle()
    vehicle.upload_mission(Mission((SpeedSegment(3.0, duration_s=20.0),)))
    vehicle.arm(True, force=True)
    vehicle.set_mode(10)
    event = FailsafeEvent(Action.HOLD, "GCS heartbeat lost")
    vehicle.failsafes.evaluate = lambda *args: event  # type: ignore[method-assign]
    vehicle.tick(0.002)
    assert vehicle.mode is vehicle.hold and vehicle.armed
    assert "Mode AUTO->HOLD: failsafe: GCS heartbeat lost" in texts


def test_given_a_disarming_failsafe_then_the_disarm_names_the_same_reason() -> None:
    vehicle, drives, texts = make_vehicle()
    vehicle.arm(True, force=True)
    drives.healthy = False
    vehicle.tick(0.002)
    assert not vehicle.armed
    reason = next(t for t in texts if t.startswith("Failsafe: ")).split(": ")[1]
    assert f"Disarmed: failsafe: {reason}" in texts


def test_given_an_armed_vehicle_then_structural_parameters_are_refused_with_a_reason() -> None:
    vehicle, _, _ = make_vehicle()
    before = vehicle.controller
    vehicle.arm(True, force=True)
    for name, value in (("CTL_TYPE", 2.0), ("FAI_FRAC", 1.0)):
        result = vehicle.params.set(name, value)
        assert not result.accepted and "not while armed" in result.reason
    assert vehicle.params.get("CTL_TYPE") == 0.0 and vehicle.controller is before
    assert vehicle.params.set("FAI_K1", 0.8).accepted  # a gain waits for the disarm instead
    assert vehicle.arm(False).result == ACCEPTED
    assert vehicle.params.set("CTL_TYPE", 2.0).accepted
    assert vehicle.controller.name == "hsmc"
