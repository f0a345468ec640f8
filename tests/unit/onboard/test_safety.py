"""Arming checks, failsafes, setpoint validation and the loop watchdog."""

from __future__ import annotations

import math
import time

from onboard.failsafes.checks import (
    Action,
    Failsafes,
    SafetyConfig,
    VehicleHealth,
    check_speed_setpoint,
    prearm_failures,
)
from onboard.failsafes.loop_watchdog import LoopWatchdog

CONFIG = SafetyConfig()
GOOD = VehicleHealth((True, True), (True, True), (0, 0), True, False, False, 4, True)


def health(**changes: object) -> VehicleHealth:
    values = {f: getattr(GOOD, f) for f in GOOD.__dataclass_fields__}
    values.update(changes)
    return VehicleHealth(**values)  # type: ignore[arg-type]


def test_given_a_healthy_vehicle_then_no_prearm_failure() -> None:
    assert prearm_failures(GOOD, CONFIG) == []


def test_given_an_inconsistent_estimator_then_arming_is_refused_but_no_failsafe() -> None:
    failures = prearm_failures(health(estimator_inconsistent=True), CONFIG)
    assert failures == ["PreArm: sensors disagree with the model (check mounting signs)"]
    assert Failsafes(CONFIG).evaluate(health(estimator_inconsistent=True), 3.0, 0.0, 0.1,
                                      False) is None


def test_given_problems_then_each_has_a_prearm_text() -> None:
    failures = prearm_failures(
        health(drives_found=(True, False), estimator_ready=False, rtk_fix_quality=1), CONFIG
    )
    assert "PreArm: drive 1 not responding" in failures
    assert "PreArm: estimator not ready" in failures
    assert "PreArm: RTK fix quality 1 below 4" in failures
    assert all(f.startswith("PreArm: ") for f in failures)


def test_given_a_bus_off_then_the_prearm_text_names_the_bus_not_each_drive() -> None:
    off = health(drives_healthy=(False, False), drives_silent=(True, True), can_bus_off=True)
    assert prearm_failures(off, CONFIG) == [
        "PreArm: CAN bus off (check wiring, termination and bitrate)"]


def test_given_drive_timeout_then_disarm() -> None:
    event = Failsafes(CONFIG).evaluate(health(drives_healthy=(False, True)), 3.0, 0.0, 0.1, False)
    assert event is not None and event.action is Action.DISARM


def test_given_overspeed_or_lean_then_hold() -> None:
    failsafes = Failsafes(CONFIG)
    assert failsafes.evaluate(GOOD, 9.0, 0.0, 0.1, False).action is Action.HOLD  # type: ignore[union-attr]
    assert failsafes.evaluate(GOOD, 3.0, 1.5, 0.1, False).action is Action.HOLD  # type: ignore[union-attr]
    assert failsafes.evaluate(GOOD, 9.0, 0.0, 0.1, True) is None


def test_given_gcs_silence_then_hold_once_until_heard_again() -> None:
    failsafes = Failsafes(CONFIG)
    assert failsafes.evaluate(GOOD, 3.0, 0.0, None, False) is None
    event = failsafes.evaluate(GOOD, 3.0, 0.0, 6.0, False)
    assert event is not None and event.reason == "GCS heartbeat lost"
    assert failsafes.evaluate(GOOD, 3.0, 0.0, 7.0, False) is None  # latched
    assert failsafes.evaluate(GOOD, 3.0, 0.0, 0.5, False) is None  # heard again
    assert failsafes.evaluate(GOOD, 3.0, 0.0, 6.0, False) is not None


def test_given_gcs_failsafe_disabled_then_silence_is_ignored() -> None:
    failsafes = Failsafes(SafetyConfig(gcs_failsafe_enabled=False))
    assert failsafes.evaluate(GOOD, 3.0, 0.0, 60.0, False) is None


def test_given_bad_speed_setpoints_then_refused_with_reason() -> None:
    assert check_speed_setpoint(3.0, CONFIG) is None
    assert "SPD_MAX" in (check_speed_setpoint(50.0, CONFIG) or "")
    assert "finite" in (check_speed_setpoint(math.nan, CONFIG) or "")
    assert check_speed_setpoint(math.inf, CONFIG) is not None


def test_given_a_stalled_loop_then_the_watchdog_fires_once_while_armed() -> None:
    now = [0.0]
    fired: list[float] = []
    watchdog = LoopWatchdog(0.2, fired.append, time_fn=lambda: now[0])
    watchdog.kick(armed=True)
    now[0] = 0.1
    assert not watchdog.check()
    now[0] = 0.35
    assert watchdog.check() and fired == [0.35]
    now[0] = 1.0
    assert not watchdog.check()
    watchdog.kick(armed=False)
    now[0] = 5.0
    assert not watchdog.check()


def test_given_the_watchdog_thread_then_it_stops_cleanly() -> None:
    fired: list[float] = []
    watchdog = LoopWatchdog(0.05, fired.append).start()
    watchdog.kick(armed=True)
    deadline = time.monotonic() + 5.0  # generous: a loaded machine may delay the thread
    while not fired and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.1)
    watchdog.stop()
    assert len(fired) == 1
