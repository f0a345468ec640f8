"""Physical parameters of the simulated robot (SI units), BYQ-GS defaults (docs/paper.md s. 6).

The plant is the simulator's stand-in for the real robot. It is deliberately independent of the
onboard nominal model: same conventions (docs/paper.md s. 1), own derivation, own numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


@dataclass(frozen=True, slots=True)
class ContactMaterial:
    """Compliant shell/terrain contact law of one surface material.

    Normal force ``F_N = max(0, k d - c vn)`` (``d`` penetration, ``vn`` velocity of the shell
    centre along the outward normal), regularised Coulomb friction ``|F_t| <= mu F_N`` on the
    slip velocity, rolling-resistance torque ``-delta F_N sgn(thetad)`` on the shell.
    """

    stiffness_n_m: float
    damping_n_s_m: float
    friction_mu: float
    rolling_resistance_m: float


def _hard_floor() -> ContactMaterial:
    # 0.2 mm static sinkage, impact damping ratio ~0.5 for the whole robot mass.
    return ContactMaterial(
        stiffness_n_m=5.0e5, damping_n_s_m=2200.0, friction_mu=0.8, rolling_resistance_m=0.0015
    )


def _foam() -> ContactMaterial:
    # Soft, lossy sponge: ~10 mm static sinkage, about critically damped.
    return ContactMaterial(
        stiffness_n_m=1.0e4, damping_n_s_m=600.0, friction_mu=0.8, rolling_resistance_m=0.010
    )


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Rigid-body, contact, motor and air parameters of the simulated robot.

    Bodies: shell ``m1`` (inertia ``I1`` about its centre), frame ``m2`` at the centre rotating
    with the pendulum (``I2``), pendulum ``m3`` at ``L`` below the centre (``I3`` about its CoM).
    The loss switches (``rolling_resistance``, ``joint_friction``, ``drag``, ``contact_damping``)
    and ``motor`` exist for conservation tests; see :meth:`lossless`.
    """

    m1_kg: float = 1.6
    m2_kg: float = 1.5
    m3_kg: float = 6.9
    radius_m: float = 0.200
    arm_m: float = 0.124
    i1_kg_m2: float = 0.043
    i2_kg_m2: float = 0.008
    i3_kg_m2: float = 0.020
    gravity_m_s2: float = 9.81
    # losses
    joint_viscous_nm_s_rad: float = 0.005
    drag_cd: float = 0.47
    drag_area_m2: float = 0.126
    air_density_kg_m3: float = 1.225
    # contact
    hard_floor: ContactMaterial = field(default_factory=_hard_floor)
    foam: ContactMaterial = field(default_factory=_foam)
    slip_regularisation_m_s: float = 1.0e-4
    rolling_regularisation_rad_s: float = 0.05
    # motor (long-axis drive): limit and first-order current-loop lag
    torque_limit_nm: float = 8.0
    motor_time_constant_s: float = 0.001
    # integration: largest internal substep when Plant(substeps=None)
    max_substep_s: float = 0.0005
    # switches
    rolling_resistance: bool = True
    joint_friction: bool = True
    drag: bool = True
    contact_damping: bool = True
    motor: bool = True

    @property
    def total_mass_kg(self) -> float:
        """``M = m1 + m2 + m3``."""
        return self.m1_kg + self.m2_kg + self.m3_kg

    @property
    def drag_coeff_kg_m(self) -> float:
        """``k_D = 0.5 rho Cd A`` so that ``F_drag = k_D v |v|`` (0 when drag is off)."""
        if not self.drag:
            return 0.0
        return 0.5 * self.air_density_kg_m3 * self.drag_cd * self.drag_area_m2

    def lossless(self) -> PlantParams:
        """Copy with every dissipation and the motor switched off (energy is then conserved).

        Coulomb friction at the contact stays on (it is what makes the shell roll); in rolling
        without slip it does no work.
        """
        return replace(
            self,
            rolling_resistance=False,
            joint_friction=False,
            drag=False,
            contact_damping=False,
            motor=False,
        )

    def balance_lean_rad(
        self, speed_m_s: float, rolling_resistance_m: float | None = None
    ) -> float:
        """Steady-speed pendulum angle ``asin((delta M g + R F_drag) / (m3 g L)) sgn(v)``.

        ``F_drag = k_D v^2``; ``delta`` defaults to the hard floor's (0 when switched off).
        """
        if not self.rolling_resistance:
            delta = 0.0
        elif rolling_resistance_m is None:
            delta = self.hard_floor.rolling_resistance_m
        else:
            delta = rolling_resistance_m
        g = self.gravity_m_s2
        sgn = math.copysign(1.0, speed_m_s) if speed_m_s != 0.0 else 0.0
        resist = (
            delta * self.total_mass_kg * g + self.radius_m * self.drag_coeff_kg_m * speed_m_s**2
        )
        return math.asin(sgn * resist / (self.m3_kg * g * self.arm_m))
