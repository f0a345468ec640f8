"""The loop runs ticks on its clock and measures them."""

from __future__ import annotations

import pytest

from onboard.loop.clock import LockstepClock, WallClock
from onboard.loop.control_loop import ControlLoop, LoopTimer


def test_given_a_fake_timer_then_periods_and_compute_are_measured() -> None:
    now = [0.0]
    timer = LoopTimer(0.002, time_fn=lambda: now[0])
    for k in range(10):
        now[0] = k * 0.002
        timer.begin()
        now[0] += 0.0005
        timer.end()
    stats = timer.stats(overruns=1)
    assert stats.ticks == 10 and stats.overruns == 1
    assert stats.period_p50_us == pytest.approx(2000.0)
    assert stats.compute_p99_us == pytest.approx(500.0)
    assert stats.load_pct == pytest.approx(25.0)


@pytest.mark.alone
def test_given_a_loop_then_ticks_run_until_stopped() -> None:
    seen: list[float] = []
    loop = ControlLoop(WallClock(1000.0), seen.append)
    loop.run(lambda: len(seen) >= 20)
    # ticks on the 1 ms grid from 0; a loaded machine may skip a late one (0.003 after 0.001)
    periods = [(b - a) / 0.001 for a, b in zip(seen, seen[1:], strict=False)]
    assert seen[0] == 0.0, seen[:5]
    assert all(round(n) >= 1 and abs(n - round(n)) < 1e-6 for n in periods), seen[:5]
    assert loop.stats().ticks == 20


def test_given_a_lost_lockstep_clock_then_the_callback_fires_once() -> None:
    answers = iter([True, False, False, True])
    lost: list[int] = []
    seen: list[float] = []
    clock = LockstepClock(500.0, wait_fn=lambda timeout: next(answers))
    loop = ControlLoop(clock, seen.append, on_clock_lost=lambda: lost.append(1))
    loop.run(lambda: len(seen) >= 3)
    assert lost == [1]
    assert seen == [0.0, 0.002, 0.004]
