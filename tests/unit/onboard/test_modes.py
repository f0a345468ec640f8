"""Modes turn setpoints into references: HOLD stops, GUIDED follows, AUTO runs a profile."""

from __future__ import annotations

import pytest

from onboard.modes import AutoMode, GuidedMode, HoldMode, Mission, SpeedSegment
from onboard.modes.reference import SpeedReference
from onboard.msgs import PlanarState

DT_S = 0.002
MOVING = PlanarState(10.0, 3.0, 0.05, 0.0)


def run(mode, seconds: float, state: PlanarState = MOVING, t0: float = 0.0):  # type: ignore[no-untyped-def]
    refs = []
    for k in range(int(seconds / DT_S) + 1):
        refs.append(mode.update(t0 + k * DT_S, state))
    return refs


def test_given_step_reference_then_x_d_is_x0_plus_v_t() -> None:
    ref = SpeedReference(ramp=False)
    ref.set_speed(3.0)
    ref.start(0.0, 1.0, 0.0)
    out = [ref.update(k * DT_S) for k in range(501)]
    assert out[-1].x_m == pytest.approx(1.0 + 3.0 * 1.0)
    assert out[-1].xd_m_s == 3.0 and out[-1].xdd_m_s2 == 0.0


def test_given_ramp_reference_then_acceleration_is_limited() -> None:
    ref = SpeedReference(ramp=True, accel_max_m_s2=2.0)
    ref.set_speed(3.0)
    ref.start(0.0, 0.0, 0.0)
    out = [ref.update(k * DT_S) for k in range(1001)]
    assert out[250].xd_m_s == pytest.approx(1.0, abs=0.01)
    assert max(r.xdd_m_s2 for r in out) <= 2.0 + 1e-9
    assert out[-1].xd_m_s == 3.0


def test_given_motion_when_hold_then_reference_decelerates_to_rest_and_stays() -> None:
    hold = HoldMode(decel_m_s2=2.0)
    hold.enter(0.0, MOVING)
    refs = run(hold, 3.0)
    assert refs[0].xd_m_s == pytest.approx(3.0, abs=0.01)
    assert refs[-1].xd_m_s == 0.0
    assert refs[-1].x_m == pytest.approx(10.0 + 3.0**2 / (2 * 2.0), abs=0.02)


def test_given_guided_when_change_speed_then_followed() -> None:
    guided = GuidedMode(ramp=False)
    guided.enter(0.0, PlanarState(0.0, 0.0, 0.0, 0.0))
    guided.set_speed(3.0)
    refs = run(guided, 2.0)
    assert refs[-1].x_m == pytest.approx(6.0, abs=0.01)


def test_given_velocity_stream_stops_then_guided_falls_back_to_zero() -> None:
    guided = GuidedMode(ramp=False, setpoint_timeout_s=1.0)
    guided.enter(0.0, PlanarState(0.0, 0.0, 0.0, 0.0))
    guided.set_velocity(0.0, 2.0)
    refs = run(guided, 2.0)
    assert refs[100].xd_m_s == 2.0
    assert refs[-1].xd_m_s == 0.0 and guided.target_m_s == 0.0


def test_given_a_mission_when_auto_then_segments_run_and_it_finishes() -> None:
    auto = AutoMode(ramp=False)
    auto.load(Mission((SpeedSegment(3.0, duration_s=1.0), SpeedSegment(1.0, distance_m=0.5))))
    auto.enter(0.0, PlanarState(0.0, 0.0, 0.0, 0.0))
    refs = run(auto, 2.0)
    assert refs[250].xd_m_s == 3.0
    assert auto.finished
    assert refs[-1].x_m == pytest.approx(3.5, abs=0.01)


def test_given_empty_mission_then_auto_finishes_at_once() -> None:
    auto = AutoMode()
    auto.enter(0.0, MOVING)
    assert auto.finished


def test_given_bad_segment_then_refused() -> None:
    with pytest.raises(ValueError):
        SpeedSegment(3.0)
