"""The loop clocks: fixed rate without drift, overrun accounting, lockstep ticks."""

from __future__ import annotations

import subprocess
import sys

from onboard.loop.clock import LockstepClock, WallClock


def test_given_a_fake_time_when_on_schedule_then_ticks_are_period_apart() -> None:
    now = [0.0]
    clock = WallClock(500.0, time_fn=lambda: now[0])
    ticks = []
    for _ in range(5):
        ticks.append(clock.next_tick())
        now[0] += 0.002
    assert ticks == [0.0, 0.002, 0.004, 0.006, 0.008]
    assert clock.overruns == 0


def test_given_a_late_tick_then_it_is_counted_and_no_burst_follows() -> None:
    now = [0.0]
    clock = WallClock(500.0, time_fn=lambda: now[0])
    clock.next_tick()
    now[0] = 0.0105  # five periods late
    t = clock.next_tick()
    assert clock.overruns == 1
    assert t is not None and t >= 0.008
    now[0] = 0.0125
    assert clock.next_tick() == t + 0.002  # type: ignore[operator]


def test_given_the_real_clock_then_the_mean_period_is_right() -> None:
    import time

    clock = WallClock(1000.0)
    start = time.monotonic()
    for _ in range(100):
        clock.next_tick()
    assert 0.09 < time.monotonic() - start < 0.5


def test_given_lockstep_then_each_tick_waits_for_the_simulator() -> None:
    answers = iter([True, True, False])
    clock = LockstepClock(500.0, wait_fn=lambda timeout: next(answers))
    assert [clock.next_tick() for _ in range(3)] == [0.0, 0.002, 0.004]
    assert clock.next_tick() is None


def test_given_a_realtime_request_then_it_reports_what_it_got() -> None:
    """In a child process: a granted SCHED_FIFO must not leak into the test runner."""
    code = "from onboard.loop.clock import try_realtime_scheduling as t; print(t())"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=30, check=True)
    assert "SCHED_FIFO" in done.stdout and "memory" in done.stdout
