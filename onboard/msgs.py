"""Typed messages passed between the parts of the autopilot.

Frames and signs follow docs/paper.md section 1: ``x`` is the forward displacement of the shell
centre (m), positive forward; ``phi`` is the ABSOLUTE pendulum swing angle from the vertical
(rad), positive when swung forward.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PlanarState:
    """Planar state a controller needs (true in desk runs, estimated on the robot)."""

    x_m: float
    xd_m_s: float
    phi_rad: float
    phid_rad_s: float


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired shell-centre trajectory and its first two derivatives."""

    x_m: float
    xd_m_s: float
    xdd_m_s2: float = 0.0
