"""The onboard log keeps armed ticks and the window around each arm; LOG_DISARMED keeps all."""

from __future__ import annotations

from onboard.log.recording import LOG_PARAMS, ArmedRecording
from onboard.params import ParamStore


def record(armed_ticks: list[bool], log_disarmed: float = 0.0, window_rows: int = 3) -> list[int]:
    params = ParamStore(LOG_PARAMS)
    params.set("LOG_DISARMED", log_disarmed)
    kept: list[int] = []
    recording = ArmedRecording(lambda row: kept.append(int(row[0])), params, window_rows)
    for tick, armed in enumerate(armed_ticks):
        recording.row([float(tick)], armed)
    return kept


def test_given_idle_ticks_then_nothing_is_written() -> None:
    assert record([False] * 100) == []


def test_given_an_arm_then_the_window_before_it_and_after_the_disarm_is_written_in_order() -> None:
    ticks = [False] * 10 + [True] * 4 + [False] * 10 + [True] * 2 + [False] * 2
    kept = record(ticks)
    assert kept == [7, 8, 9, 10, 11, 12, 13, 14, 15, 16,  # 3 before, armed, 3 after
                    21, 22, 23, 24, 25, 26, 27]  # the next arm: 3 before (no repeat), 2 after
    assert kept == sorted(set(kept))


def test_given_log_disarmed_then_every_tick_is_written() -> None:
    ticks = [False] * 5 + [True] * 2 + [False] * 5
    assert record(ticks, log_disarmed=1.0) == list(range(len(ticks)))
