"""The state history: interpolation, capacity, shifting."""

from __future__ import annotations

import pytest

from onboard.estimation.delay import StateHistory


def test_interpolates_between_entries_and_up_to_now() -> None:
    h = StateHistory(capacity=4, dim=2)
    for k in range(3):
        h.push(0.1 * k, [float(k), 10.0 * k])
    assert h.at(0.05, 0.3, [3.0, 30.0]) == pytest.approx([0.5, 5.0])
    assert h.at(0.2, 0.3, [3.0, 30.0]) == pytest.approx([2.0, 20.0])
    assert h.at(0.25, 0.3, [3.0, 30.0]) == pytest.approx([2.5, 25.0])  # newest bracket: now
    assert h.at(-0.01, 0.3, [3.0, 30.0]) is None


def test_wraps_around_and_forgets_the_oldest() -> None:
    h = StateHistory(capacity=3, dim=1)
    for k in range(5):
        h.push(float(k), [float(k)])
    assert len(h) == 3 and h.oldest_s() == 2.0
    assert h.at(1.5, 5.0, [5.0]) is None
    assert h.at(3.5, 5.0, [5.0]) == pytest.approx([3.5])


def test_shift_moves_every_entry_and_clear_forgets() -> None:
    h = StateHistory(capacity=3, dim=2)
    h.push(0.0, [1.0, 2.0])
    h.push(1.0, [2.0, 3.0])
    h.shift([0.5, -1.0])
    assert h.at(0.0, 2.0, [0.0, 0.0]) == pytest.approx([1.5, 1.0])
    h.clear()
    assert len(h) == 0 and h.at(0.0, 2.0, [0.0, 0.0]) is None
