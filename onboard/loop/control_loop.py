"""The fixed-rate loop: read -> estimate -> mode -> control -> write, once per clock tick, with
timing statistics (period, compute time, overruns) for telemetry, the log and benchmarks."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from onboard.loop.clock import Clock
from onboard.params import Param

STATS_WINDOW = 2048  # ticks kept for the percentiles

LOOP_PARAMS = (
    Param("LOOP_RATE_HZ", 500.0, 50.0, 1000.0, "Hz", "Control loop rate (on the simulator's "
          "lockstep clock the simulator's rate applies)", integer=True, reboot_required=True),
    Param("LOOP_IO_POLL", 1.0, 0.0, 1.0, "", "1: the loop thread reads the CAN bus (wall "
          "clock) and the serial ports itself (one selector, no reader threads), 0 one reader "
          "thread per device", integer=True, reboot_required=True),
    Param("LOOP_SWITCH_US", 1000.0, 100.0, 5000.0, "us", "Python thread switch interval "
          "(sys.setswitchinterval) on the wall clock: the longest the loop waits for another "
          "thread to give back the interpreter lock", reboot_required=True),
    Param("LOOP_OVR_WIN", 5.0, 1.0, 60.0, "s", "Window over which overruns are counted for "
          "the prearm check"),
    Param("LOOP_OVR_MAX", 12.0, 0.0, 1000.0, "", "Overruns allowed in the window "
          "before arming is refused (one long tick is not an overrunning loop; 12 in 5 s is "
          "0.5 % of the ticks at 500 Hz)", integer=True),
)


@dataclass(frozen=True, slots=True)
class LoopStats:
    """Timing over the last ``STATS_WINDOW`` ticks (microseconds) and totals."""

    ticks: int
    overruns: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    compute_p50_us: float
    compute_p99_us: float
    load_pct: float
    """Compute time as a share of the nominal period (p50)."""


class LoopTimer:
    """Ring buffers of tick periods and compute times (no allocation per tick)."""

    def __init__(self, period_s: float, time_fn: Callable[[], float] = time.perf_counter) -> None:
        self._period_s = period_s
        self._time_fn = time_fn
        self._periods = np.zeros(STATS_WINDOW)
        self._computes = np.zeros(STATS_WINDOW)
        self._count = 0
        self._period_count = 0
        self._last_start: float | None = None
        self._start = 0.0
        self.max_period_s = 0.0
        """Longest period since the start (the ring buffer keeps only the last window)."""
        self.late_periods = 0
        """Periods longer than 1.5 nominal periods since the start."""
        self.last_compute_s = 0.0
        """Compute time of the previous tick (s), for the log."""

    def begin(self) -> None:
        """Mark the start of a tick's work."""
        now = self._time_fn()
        if self._last_start is not None:
            period = now - self._last_start
            self._periods[self._period_count % STATS_WINDOW] = period
            self._period_count += 1
            if period > self.max_period_s:
                self.max_period_s = period
            if period > 1.5 * self._period_s:
                self.late_periods += 1
        self._last_start = now
        self._start = now

    def end(self) -> float:
        """Mark the end of a tick's work; returns its compute time (s)."""
        compute = self._time_fn() - self._start
        self._computes[self._count % STATS_WINDOW] = compute
        self._count += 1
        self.last_compute_s = compute
        return compute

    def stats(self, overruns: int) -> LoopStats:
        n = min(self._count, STATS_WINDOW)
        n_periods = min(self._period_count, STATS_WINDOW)
        if n_periods < 1:
            return LoopStats(self._count, overruns, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        periods = self._periods[:n_periods] * 1e6
        computes = self._computes[:n] * 1e6
        p50, p99 = np.percentile(periods, [50.0, 99.0])
        c50, c99 = np.percentile(computes, [50.0, 99.0])
        return LoopStats(
            ticks=self._count,
            overruns=overruns,
            period_p50_us=float(p50),
            period_p99_us=float(p99),
            period_max_us=float(periods.max()),
            compute_p50_us=float(c50),
            compute_p99_us=float(c99),
            load_pct=float(100.0 * c50 / (self._period_s * 1e6)),
        )


class OverrunWindow:
    """Judges the loop on the last ``window_s``: healthy while at most ``max_overruns`` ticks
    started late in that window, and none if the period p99 reached two periods (ArduPilot's
    "Main loop slow" prearm check also looks at a rate over time, not one long loop). On the
    lockstep clock there are no overruns: the wall periods are the simulator's pace."""

    def __init__(self, window_s: float, max_overruns: int, period_s: float) -> None:
        self.window_s, self.max_overruns, self.period_s = window_s, max_overruns, period_s
        self._marks: list[tuple[float, int]] = []  # (time, cumulative overruns) per update

    def update(self, now_s: float, overruns: int, period_p99_us: float) -> bool:
        """Feed the totals at ``now_s``; True if the loop is healthy over the window."""
        self._marks.append((now_s, overruns))
        while len(self._marks) > 1 and self._marks[1][0] <= now_s - self.window_s:
            self._marks.pop(0)
        in_window = overruns - self._marks[0][1]
        slow = period_p99_us >= 2e6 * self.period_s  # (lockstep: wall periods, no overruns)
        return in_window <= self.max_overruns and not (in_window and slow)

    def overruns_in_window(self) -> int:
        return self._marks[-1][1] - self._marks[0][1] if self._marks else 0


class ControlLoop:
    """Runs ``tick(t_s)`` on every tick of ``clock`` until ``should_stop()`` or the clock fails
    (``on_clock_lost`` is then called once and the loop keeps trying)."""

    def __init__(
        self,
        clock: Clock,
        tick: Callable[[float], None],
        *,
        on_clock_lost: Callable[[], None] = lambda: None,
    ) -> None:
        self.clock = clock
        self._tick = tick
        self._on_clock_lost = on_clock_lost
        self.timer = LoopTimer(clock.period_s)

    def run(self, should_stop: Callable[[], bool]) -> None:
        lost = False
        while not should_stop():
            t_s = self.clock.next_tick()
            if t_s is None:
                if not lost:
                    self._on_clock_lost()
                lost = True
                continue
            lost = False
            self.timer.begin()
            self._tick(t_s)
            self.timer.end()

    def stats(self) -> LoopStats:
        return self.timer.stats(self.clock.overruns)

    def run_stats(self) -> dict[str, float]:
        """Whole-run figures (JSON-friendly): ticks, overruns, periods over 1.5 nominal, the
        longest period, and the last window's p50/p99."""
        s, t = self.stats(), self.timer
        return {"ticks": s.ticks, "overruns": s.overruns, "late_periods": t.late_periods,
                "period_max_us": round(t.max_period_s * 1e6, 1),
                "period_p50_us": round(s.period_p50_us, 1),
                "period_p99_us": round(s.period_p99_us, 1)}
