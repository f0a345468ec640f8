"""The paper's standard dynamic model of linear motion (eq. 1-13), as corrected in docs/paper.md.

Rows are the theta- and phi-equations (row 1 in torque units, i.e. the x-equation scaled by R):

    (M R + I1/R) xdd + m3 R L cos(phi) phidd - m3 R L sin(phi) phid^2
                                                            = tau + tau_c + tau_r - R F_drag
     m3 L cos(phi) xdd + (m3 L^2 + I2 + I3) phidd + k_g m3 g L sin(phi) = tau + tau_c

with ``k_g`` the gravity factor (1 correct, 2 as printed in eq. 1). Plain floats throughout:
2x2 work is several times faster without numpy's call overhead (docs/paper.md section 9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_M_S2 = 9.81
AIR_DENSITY_KG_M3 = 1.225


@dataclass(frozen=True, slots=True)
class RobotParams:
    """BYQ-GS parameters in SI units (paper Table 1 plus the estimates of docs/paper.md s. 6)."""

    total_mass_kg: float = 10.0
    pendulum_mass_kg: float = 6.9
    shell_mass_kg: float = 1.6
    frame_mass_kg: float = 1.5
    radius_m: float = 0.200
    arm_m: float = 0.124
    shell_inertia_kg_m2: float = 0.043
    frame_inertia_kg_m2: float = 0.008
    pendulum_inertia_kg_m2: float = 0.020
    rolling_resistance_m: float = 0.0015
    joint_viscous_nm_s_rad: float = 0.005
    drag_coefficient: float = 0.47
    frontal_area_m2: float = 0.126
    torque_limit_nm: float = 8.0
    max_speed_m_s: float = 8.0
    max_accel_m_s2: float = 3.0


BYQ_GS = RobotParams()


@dataclass(frozen=True, slots=True)
class Dynamics:
    """``qdd = f + g u`` at one state (eq. 10-12): drift ``f``, input gain ``g = M^-1 [1, 1]^T``."""

    f1_m_s2: float
    f2_rad_s2: float
    g1_m_s2_per_nm: float
    g2_rad_s2_per_nm: float


def smooth_sign(value: float, width: float) -> float:
    """``tanh(value/width)``: a sign function regularised so the model is smooth at rest."""
    return math.tanh(value / width) if width > 0.0 else math.copysign(1.0, value) * (value != 0.0)


class NominalModel:
    """The controller's model of the robot: M(q), N(q, qd), friction, drag, f, g, balance angle.

    ``gravity_factor`` is 1 (correct) or 2 (eq. 1 as printed). ``with_friction`` folds rolling
    resistance, joint viscous friction and drag into ``f`` (docs/paper.md section 9, the working
    feed-forward); without it ``f = -M^-1 N`` as in eq. 11 and ``compensation_torque_nm`` gives the
    printed eq. 8 term instead.
    """

    def __init__(
        self,
        params: RobotParams = BYQ_GS,
        *,
        gravity_factor: float = 1.0,
        with_friction: bool = True,
        sign_width_m_s: float = 0.05,
    ) -> None:
        p = params
        self.params = p
        self.gravity_factor = gravity_factor
        self.with_friction = with_friction
        self.sign_width_m_s = sign_width_m_s
        self._m11 = p.total_mass_kg * p.radius_m + p.shell_inertia_kg_m2 / p.radius_m
        self._m3rl = p.pendulum_mass_kg * p.radius_m * p.arm_m
        self._m3l = p.pendulum_mass_kg * p.arm_m
        self._m22 = (
            p.pendulum_mass_kg * p.arm_m**2 + p.frame_inertia_kg_m2 + p.pendulum_inertia_kg_m2
        )
        self._m3gl = p.pendulum_mass_kg * GRAVITY_M_S2 * p.arm_m
        self._weight_n = p.total_mass_kg * GRAVITY_M_S2
        self._drag_n_per_v2 = 0.5 * AIR_DENSITY_KG_M3 * p.drag_coefficient * p.frontal_area_m2

    # --- eq. 1 -------------------------------------------------------------------------------
    def mass_matrix(self, phi_rad: float) -> tuple[float, float, float, float]:
        """``M(q)`` of eq. 1 as ``(M11, M12, M21, M22)``."""
        c = math.cos(phi_rad)
        return self._m11, self._m3rl * c, self._m3l * c, self._m22

    def nonlinear_terms(self, phi_rad: float, phid_rad_s: float) -> tuple[float, float]:
        """``N(q, qd)`` of eq. 1 (gravity row scaled by ``gravity_factor``)."""
        s = math.sin(phi_rad)
        return -self._m3rl * s * phid_rad_s**2, self.gravity_factor * self._m3gl * s

    # --- eq. 5-8 and drag --------------------------------------------------------------------
    def drag_force_n(self, xd_m_s: float) -> float:
        """Aerodynamic drag on the shell, ``0.5 rho Cd A v |v|`` (N, opposing motion)."""
        return self._drag_n_per_v2 * xd_m_s * abs(xd_m_s)

    def joint_friction_nm(self, xd_m_s: float, phid_rad_s: float) -> float:
        """``tau_c = -zeta (xd/R + phid)`` (eq. 7), acting on both rows."""
        p = self.params
        return -p.joint_viscous_nm_s_rad * (xd_m_s / p.radius_m + phid_rad_s)

    def compensation_torque_nm(self, xd_m_s: float, phi_rad: float, phid_rad_s: float) -> float:
        """Row 1 of the printed ``tau_fc = tau_r + tau_c`` (eq. 8, with F_N of eq. 6 corrected,
        the ``phidd`` term dropped); the scalar the printed feed-forward ``tau = u - tau_fc``
        subtracts."""
        p = self.params
        sgn = smooth_sign(xd_m_s, self.sign_width_m_s)
        normal_n = self._weight_n + self._m3l * phid_rad_s**2 * math.cos(phi_rad)
        return -p.rolling_resistance_m * normal_n * sgn + self.joint_friction_nm(xd_m_s, phid_rad_s)

    # --- eq. 10-12 ---------------------------------------------------------------------------
    def dynamics(self, xd_m_s: float, phi_rad: float, phid_rad_s: float) -> Dynamics:
        """``f`` and ``g`` with ``qdd = f + g tau`` (eq. 10-11).

        With friction, rolling resistance ``-delta F_N sgn(xd)`` uses the corrected eq. 6, whose
        ``phidd sin(phi)`` part moves to the left-hand side (the ``M~`` of eq. 8), so the model
        stays exact without iteration.
        """
        return Dynamics(*self.dynamics_tuple(xd_m_s, phi_rad, phid_rad_s))

    def dynamics_tuple(
        self, xd_m_s: float, phi_rad: float, phid_rad_s: float
    ) -> tuple[float, float, float, float]:
        """:meth:`dynamics` as a plain ``(f1, f2, g1, g2)`` tuple, for the per-tick hot paths
        (estimator, F-AIHSMC): the same arithmetic inline, without building a dataclass."""
        sin, cos = math.sin, math.cos
        c = cos(phi_rad)
        m11, m12, m21, m22 = self._m11, self._m3rl * c, self._m3l * c, self._m22
        s = sin(phi_rad)
        pd2 = phid_rad_s**2
        r1 = -(-self._m3rl * s * pd2)  # -N1 (eq. 1)
        r2 = -(self.gravity_factor * self._m3gl * s)  # -N2
        if self.with_friction:
            p = self.params
            width = self.sign_width_m_s
            sgn = math.tanh(xd_m_s / width) if width > 0.0 else smooth_sign(xd_m_s, width)
            tau_c = -p.joint_viscous_nm_s_rad * (xd_m_s / p.radius_m + phid_rad_s)
            normal_static_n = self._weight_n + self._m3l * pd2 * c
            r1 += tau_c - p.rolling_resistance_m * normal_static_n * sgn
            r1 -= p.radius_m * (self._drag_n_per_v2 * xd_m_s * abs(xd_m_s))
            r2 += tau_c
            m12 += p.rolling_resistance_m * self._m3l * s * sgn
        det = m11 * m22 - m12 * m21
        return (
            (m22 * r1 - m12 * r2) / det,
            (m11 * r2 - m21 * r1) / det,
            (m22 - m12) / det,
            (m11 - m21) / det,
        )

    def kernel_constants(self) -> np.ndarray:
        """The constants of :meth:`dynamics_tuple` for a compiled transcription of it
        (:mod:`onboard.model_kernel`, its ``M_*`` order)."""
        p = self.params
        return np.array([self._m11, self._m3rl, self._m3l, self._m22, self.gravity_factor,
                         self._m3gl, float(self.with_friction), p.joint_viscous_nm_s_rad,
                         p.radius_m, self.sign_width_m_s, self._weight_n, p.rolling_resistance_m,
                         self._drag_n_per_v2, 2.0])  # fmt: skip

    # --- eq. 13 ------------------------------------------------------------------------------
    def balance_angle_rad(self, xd_m_s: float, *, include_drag: bool = True) -> float:
        """Steady-speed pendulum angle (corrected eq. 13, docs/paper.md section 9):
        ``asin((delta M g sgn(v) + R F_drag(v)) / (k_g m3 g L))`` (forward when moving forward)."""
        p = self.params
        sgn = smooth_sign(xd_m_s, self.sign_width_m_s)
        resisting_nm = p.rolling_resistance_m * self._weight_n * sgn
        if include_drag:
            resisting_nm += p.radius_m * self.drag_force_n(xd_m_s)
        ratio = resisting_nm / (self.gravity_factor * self._m3gl)
        return math.asin(max(-1.0, min(1.0, ratio)))
