"""RTK events: a position reset moves the mode's reference with the estimate and is reported;
the fix lost and regained is reported once per change."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from onboard.events.rtk_events import RtkEvents
from onboard.modes import AutoMode, GuidedMode, HoldMode, Mission, SpeedSegment
from onboard.msgs import PlanarState

AT_REST = PlanarState(0.0, 0.0, 0.0, 0.0)


@dataclass
class Health:
    """The EstimatorHealth fields RtkEvents reads."""

    initialised: bool = True
    rtk_ok: bool = True
    rtk_jump_resets: int = 0
    rtk_rejecting_s: float = 0.0


def test_a_jump_reset_is_returned_once_and_reported_as_a_jump() -> None:
    events = RtkEvents()
    assert events.update(0.0, Health()) == (0.0, [])  # type: ignore[arg-type]
    dx, texts = events.update(2.0, Health(rtk_jump_resets=1))  # type: ignore[arg-type]
    assert dx == 2.0 and texts == [(4, "RTK: position reset by +2.00 m (jump)")]
    assert events.update(2.0, Health(rtk_jump_resets=1)) == (0.0, [])  # type: ignore[arg-type]
    dx, texts = events.update(1.7, Health(rtk_jump_resets=1))  # type: ignore[arg-type]
    assert dx == pytest.approx(-0.3) and texts[0][1].endswith("-0.30 m (reacquired)")


def test_the_fix_lost_and_regained_is_reported_on_each_change_only() -> None:
    events = RtkEvents()
    seen = [events.update(0.0, Health(initialised=i, rtk_ok=ok))[1]  # type: ignore[arg-type]
            for i, ok in [(False, False), (True, True), (True, False), (True, False),
                          (True, True)]]
    assert seen == [[], [], [(4, "RTK: fix lost, dead reckoning")], [], [(6, "RTK: fix regained")]]
    rejecting = Health(rtk_ok=False, rtk_rejecting_s=0.4)
    assert events.update(0.0, rejecting)[1] == [  # type: ignore[arg-type]
        (4, "RTK: fixes rejected, dead reckoning")]


@pytest.mark.parametrize("mode", [GuidedMode(ramp=False), HoldMode()])
def test_a_shift_moves_the_reference_by_the_jump(mode: GuidedMode | HoldMode) -> None:
    mode.enter(0.0, AT_REST)
    before = mode.update(1.0, AT_REST)
    mode.shift(2.0)
    after = mode.update(1.0, AT_REST)
    assert after.x_m == pytest.approx(before.x_m + 2.0) and after.xd_m_s == before.xd_m_s


def test_an_auto_distance_segment_keeps_its_length_across_a_shift() -> None:
    auto = AutoMode()
    auto.load(Mission((SpeedSegment(speed_m_s=1.0, distance_m=3.0),)))
    auto.enter(0.0, AT_REST)
    auto.update(1.0, AT_REST)  # 1 m along
    auto.shift(2.0)
    auto.update(2.5, AT_REST)  # 2.5 m along: not done although the reference is at 4.5 m
    assert not auto.finished
    auto.update(3.01, AT_REST)
    assert auto.finished
