"""The lost-drive reaction (brake in HOLD, then disarm; hysteresis on recovery), the BRAKE
failsafe, and the windowed overrun judgement of the prearm check."""

from __future__ import annotations

from onboard.failsafes.checks import Action, Failsafes, SafetyConfig, VehicleHealth
from onboard.failsafes.drive_loss import DriveLossReaction, LateFrameWarner, Verdict
from onboard.loop.control_loop import OverrunWindow

CONFIG = SafetyConfig(drive_recover_s=0.5, brake_max_s=3.0, brake_stop_m_s=0.1)
GOOD = VehicleHealth((True, True), (True, True), (0, 0), True, False, False, 4, True,
                     (False, False))


def _health(healthy: tuple[bool, bool], silent: tuple[bool, bool]) -> VehicleHealth:
    return VehicleHealth((True, True), healthy, (0, 0), True, False, False, 4, True, silent)


def test_given_a_silent_drive_then_brake_and_a_failed_one_then_disarm() -> None:
    failsafes = Failsafes(CONFIG)
    silent = failsafes.evaluate(_health((False, True), (True, False)), 3.0, 0.0, 0.1, False)
    failed = failsafes.evaluate(_health((False, True), (False, False)), 3.0, 0.0, 0.1, False)
    assert silent is not None and silent.action is Action.BRAKE
    assert silent.reason == "drive 0 lost"
    assert failed is not None and failed.action is Action.DISARM


def test_given_a_silent_drive_and_a_diverged_estimator_then_disarm() -> None:
    h = VehicleHealth((True, True), (False, True), (0, 0), True, True, False, 4, True,
                      (True, False))
    event = Failsafes(CONFIG).evaluate(h, 3.0, 0.0, 0.1, False)
    assert event is not None and event.action is Action.DISARM


def test_given_a_lost_drive_at_speed_then_brake_until_slow_then_disarm() -> None:
    r = DriveLossReaction()
    assert r.update(10.0, None, 3.0, CONFIG) is Verdict.NONE
    assert r.update(10.1, "drive 0 lost", 3.0, CONFIG) is Verdict.BRAKE
    assert r.update(11.0, "drive 0 lost", 1.2, CONFIG) is Verdict.NONE  # still braking
    assert r.update(11.6, "drive 0 lost", 0.05, CONFIG) is Verdict.DISARM


def test_given_a_lost_drive_at_rest_or_without_a_speed_then_disarm_at_once() -> None:
    assert DriveLossReaction().update(0.0, "drive 0 lost", 0.02, CONFIG) is Verdict.DISARM
    assert DriveLossReaction().update(0.0, "drive 0 lost", float("nan"), CONFIG) \
        is Verdict.DISARM


def test_given_a_lost_drive_that_never_slows_then_disarm_after_the_brake_time() -> None:
    r = DriveLossReaction()
    r.update(0.0, "drive 0 lost", 3.0, CONFIG)
    assert r.update(2.9, "drive 0 lost", 3.0, CONFIG) is Verdict.NONE
    assert r.update(3.0, "drive 0 lost", 3.0, CONFIG) is Verdict.DISARM


def test_given_a_drive_back_then_regained_only_after_the_recovery_time() -> None:
    r = DriveLossReaction()
    r.update(0.0, "drive 0 lost", 3.0, CONFIG)
    assert r.update(0.2, None, 2.5, CONFIG) is Verdict.NONE
    assert r.update(0.4, "drive 0 lost", 2.4, CONFIG) is Verdict.NONE  # one good frame: no
    assert r.update(0.5, None, 2.3, CONFIG) is Verdict.NONE
    assert r.update(0.9, None, 2.0, CONFIG) is Verdict.NONE
    assert r.update(1.0, None, 2.0, CONFIG) is Verdict.REGAINED
    assert not r.active and r.losses == 1


def test_given_late_frames_then_one_warning_per_interval() -> None:
    w = LateFrameWarner(every_s=10.0)
    assert w.update(0.0, 0, 0.01) is None
    text = w.update(1.0, 3, 0.01)
    assert text == "CAN: 3 encoder frames late >10ms (3 total)"
    assert w.update(2.0, 5, 0.01) is None
    assert w.update(11.5, 5, 0.01) is not None


def test_given_one_long_tick_then_the_loop_is_still_healthy() -> None:
    window = OverrunWindow(window_s=5.0, max_overruns=5, period_s=0.002)
    assert window.update(1.0, 0, 2000.0)
    assert window.update(2.0, 1, 2000.0)  # one long tick (an overrun): healthy
    assert not window.update(3.0, 10, 2000.0)  # a burst of overruns: not
    for t in range(4, 9):
        window.update(float(t), 10, 2000.0)
    assert window.update(9.0, 10, 2000.0)  # the burst left the window
    assert window.update(10.0, 10, 4100.0)  # slow periods without overruns: lockstep's pace
    assert not window.update(11.0, 11, 4100.0)  # an overrun with p99 over two periods
