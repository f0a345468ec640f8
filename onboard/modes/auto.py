"""AUTO: runs an uploaded mission, a speed profile of timed or distance-based segments
(the paper's experiments are one 20 s segment at 3, 3.5 or 4 m/s). When the last segment ends
the mode is ``finished`` and the vehicle switches to HOLD."""

from __future__ import annotations

from dataclasses import dataclass

from onboard.modes.base import Mode
from onboard.modes.reference import SpeedReference
from onboard.msgs import PlanarState, Reference


@dataclass(frozen=True, slots=True)
class SpeedSegment:
    """Drive at ``speed_m_s`` for ``duration_s`` seconds or for ``distance_m`` metres."""

    speed_m_s: float
    duration_s: float | None = None
    distance_m: float | None = None

    def __post_init__(self) -> None:
        if (self.duration_s is None) == (self.distance_m is None):
            raise ValueError("a segment needs exactly one of duration_s or distance_m")


@dataclass(frozen=True, slots=True)
class Mission:
    """An ordered speed profile."""

    segments: tuple[SpeedSegment, ...] = ()


class AutoMode(Mode):
    name = "AUTO"
    number = 10

    def __init__(self, *, ramp: bool = False, accel_max_m_s2: float = 3.0) -> None:
        self._reference = SpeedReference(accel_max_m_s2=accel_max_m_s2, ramp=ramp)
        self.mission = Mission()
        self.current = 0
        self.runs = 0  # starts of the mission so far
        self._segment_start: tuple[float, float] = (0.0, 0.0)  # (time, reference position)

    def load(self, mission: Mission) -> None:
        """Replace the mission (takes effect at the next ``enter``)."""
        self.mission = mission

    def enter(self, now_s: float, state: PlanarState) -> None:
        self.finished = not self.mission.segments
        self.current = 0
        self.runs += 1
        self._reference.set_speed(0.0)
        self._reference.start(now_s, state.x_m, state.xd_m_s)
        if not self.finished:
            self._begin(now_s, state.x_m)

    def _begin(self, now_s: float, x_m: float) -> None:
        self._segment_start = (now_s, x_m)
        self._reference.set_speed(self.mission.segments[self.current].speed_m_s)

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED during the mission: drive the current segment at ``speed_m_s``
        (the next segment brings its own speed; a finished mission stays stopped)."""
        if not self.finished:
            self._reference.set_speed(speed_m_s)

    @property
    def target_m_s(self) -> float:
        return self._reference.target_m_s

    def update(self, now_s: float, state: PlanarState) -> Reference:
        reference = self._reference.update(now_s)
        if self.finished:
            return reference
        segment = self.mission.segments[self.current]
        t0, x0 = self._segment_start
        done = (
            now_s - t0 >= segment.duration_s
            if segment.duration_s is not None
            else abs(reference.x_m - x0) >= (segment.distance_m or 0.0)
        )
        if done:
            self.current += 1
            if self.current >= len(self.mission.segments):
                self.finished = True
                self._reference.set_speed(0.0)
            else:
                self._begin(now_s, reference.x_m)
        return reference

    def shift(self, dx_m: float) -> None:
        self._reference.shift(dx_m)
        t0, x0 = self._segment_start
        self._segment_start = (t0, x0 + dx_m)  # a distance segment keeps its length
