"""The one interface every controller implements, and helpers they share.

A controller is pure: ``reset()`` then ``step(state, reference, dt_s) -> (torque_nm, diagnostics)``
once per control period. It saturates its own output at ``torque_limit_nm`` and stops every
integrator or adaptive law from winding up while saturated. ``diagnostics`` maps short names
(<= 10 characters, so they can go out as MAVLink NAMED_VALUE_FLOAT) to floats.
"""

from __future__ import annotations

from typing import Protocol

from onboard.msgs import PlanarState, Reference

Diagnostics = dict[str, float]


class Controller(Protocol):
    """Computes the long-axis motor torque (N m, +tau on the pendulum) for one control period."""

    name: str

    def reset(self) -> None:
        """Forget all history (operators, integrators, adaptive estimates)."""

    def step(
        self, state: PlanarState, reference: Reference, dt_s: float
    ) -> tuple[float, Diagnostics]:
        """Advance one period and return the saturated torque command and the internals."""
        ...


def clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to ``[low, high]``."""
    return low if value < low else high if value > high else value


def sat(value: float, boundary: float) -> float:
    """The boundary-layer saturation of eq. 42: ``sign(v)`` outside ``|v| > boundary``, else
    ``v / boundary``."""
    return clamp(value / boundary, -1.0, 1.0)
