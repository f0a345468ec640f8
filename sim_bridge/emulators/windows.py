"""Time windows of scripted events (sensor dropouts, outages), in simulated seconds."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Window:
    """``start_s <= t < end_s``."""

    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not self.end_s > self.start_s >= 0.0:
            raise ValueError(f"window [{self.start_s}, {self.end_s}) needs 0 <= start < end")

    def __contains__(self, time_s: object) -> bool:
        return isinstance(time_s, int | float) and self.start_s <= time_s < self.end_s


def inside(windows: Iterable[Window], time_s: float) -> bool:
    """True when ``time_s`` lies in any of ``windows``."""
    return any(w.start_s <= time_s < w.end_s for w in windows)
