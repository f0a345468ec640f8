"""Recent plant motion, sampled at any time between control periods (for the sensors).

The plant is stepped once per control period; the IMU (400 Hz) and the RTK receiver (20 Hz,
measured 25 ms before it speaks) sample it at their own instants. :class:`MotionHistory` keeps
the last states and interpolates positions and velocities linearly; accelerations are the
constant ``dv/dt`` of the step that contains the instant.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass

from sim_bridge.plant import PlantState


@dataclass(frozen=True, slots=True)
class Motion:
    """Planar motion of the robot at ``time_s`` (SI, signs of docs/paper.md s. 1; ``z`` is the
    shell-centre height, ``phi`` the absolute frame/pendulum angle)."""

    time_s: float
    x_m: float
    z_m: float
    xd_m_s: float
    zd_m_s: float
    xdd_m_s2: float
    zdd_m_s2: float
    theta_rad: float
    thetad_rad_s: float
    phi_rad: float
    phid_rad_s: float
    phidd_rad_s2: float


class MotionHistory:
    """The last ``keep_s`` seconds of plant states (and at least two)."""

    __slots__ = ("_times", "_states", "_keep_s")

    def __init__(self, initial: PlantState, time_s: float = 0.0, keep_s: float = 0.25) -> None:
        self._keep_s = keep_s
        self._times: deque[float] = deque([time_s])
        self._states: deque[PlantState] = deque([initial])

    def push(self, state: PlantState, time_s: float) -> None:
        """Append the state reached at ``time_s`` (strictly after the last one)."""
        if time_s <= self._times[-1]:
            raise ValueError("states must be pushed in increasing time")
        self._times.append(time_s)
        self._states.append(state)
        while len(self._times) > 2 and self._times[1] < time_s - self._keep_s:
            self._times.popleft()
            self._states.popleft()

    @property
    def latest_time_s(self) -> float:
        """Time of the newest state."""
        return self._times[-1]

    @property
    def latest(self) -> PlantState:
        """The newest state."""
        return self._states[-1]

    def at(self, time_s: float) -> Motion:
        """Motion at ``time_s``, clamped to the stored span (before the first state: the
        first state at rest-acceleration; after the last: the last)."""
        times, states = self._times, self._states
        if len(times) == 1:
            s = states[0]
            return _motion(time_s, s, s, 0.0, 1.0)
        i = bisect.bisect_left(times, time_s)
        i = min(max(i, 1), len(times) - 1)
        t0, t1 = times[i - 1], times[i]
        u = min(max((time_s - t0) / (t1 - t0), 0.0), 1.0)
        return _motion(time_s, states[i - 1], states[i], u, t1 - t0)


def _motion(time_s: float, a: PlantState, b: PlantState, u: float, dt_s: float) -> Motion:
    v = 1.0 - u
    inv = 0.0 if a is b else 1.0 / dt_s
    return Motion(
        time_s=time_s,
        x_m=v * a.x_m + u * b.x_m,
        z_m=v * a.z_m + u * b.z_m,
        xd_m_s=v * a.xd_m_s + u * b.xd_m_s,
        zd_m_s=v * a.zd_m_s + u * b.zd_m_s,
        xdd_m_s2=(b.xd_m_s - a.xd_m_s) * inv,
        zdd_m_s2=(b.zd_m_s - a.zd_m_s) * inv,
        theta_rad=v * a.theta_rad + u * b.theta_rad,
        thetad_rad_s=v * a.thetad_rad_s + u * b.thetad_rad_s,
        phi_rad=v * a.phi_rad + u * b.phi_rad,
        phid_rad_s=v * a.phid_rad_s + u * b.phid_rad_s,
        phidd_rad_s2=(b.phid_rad_s - a.phid_rad_s) * inv,
    )
