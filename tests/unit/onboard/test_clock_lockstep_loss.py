"""The lockstep clock when a period's answer is lost on the bus or the simulator is gone."""

from __future__ import annotations

from onboard.loop.clock import LockstepClock


def test_given_lost_answers_then_it_ticks_on_until_the_loss_budget_is_spent() -> None:
    now = [0.0]
    answers = iter([True, False, False, True, False, False, False, False])

    def wait(timeout_s: float) -> bool:
        now[0] += timeout_s  # a lost answer costs the whole timeout
        return next(answers)

    clock = LockstepClock(500.0, wait, 0.25, lost_after_s=1.0, time_fn=lambda: now[0])
    ticks = [clock.next_tick() for _ in range(9)]
    assert ticks[:5] == [0.0, 0.002, 0.004, 0.006, 0.008]  # two lost, then an answer
    assert ticks[5:8] == [0.010, 0.012, 0.014]  # three lost in a row: 0.75 s of silence
    assert ticks[8] is None  # the 4th: 1 s of silence, the clock is lost
    assert clock.missed == 5


def test_given_no_loss_budget_then_the_first_silence_loses_the_clock() -> None:
    clock = LockstepClock(500.0, lambda timeout_s: False)
    assert clock.next_tick() == 0.0 and clock.next_tick() is None and clock.missed == 0
