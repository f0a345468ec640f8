"""The practitioner's PID cascade (ArduPilot Rover speed controller + balance-bot lean control).

Signs (docs/paper.md section 1): ``+tau`` swings the pendulum forward; its reaction first rolls
the shell BACK (non-minimum phase, section 3), and the robot accelerates forward once the
pendulum leads. So the cascade commands a lean, never an acceleration directly::

    v_cmd   = clamp(xd_d + Kx (x_d - x), +-v_max)                     position P -> speed
    a_ref   = clamp(Ka (v_cmd - v_ref), +-a_max);  v_ref' = a_ref      accel-limited speed ref
    phi_ref = clamp(lean(v_ref, a_ref) + Kp e_v + I,  +-lean_max),  e_v = v_ref - xd,  I' = Ki e_v
    tau     = kg m3 g L sin(phi_ref) + m3 L cos(phi_ref) a_ref - tau_c
              + Kp_phi (phi_ref - phi) - Kd_phi phid                   pendulum PD + feed-forward

``lean(v, a)`` is the exact steady lean for acceleration ``a`` at speed ``v``
(``phid = phidd = 0`` in docs/paper.md section 2; row 1 minus row 2)::

    kg m3 g L sin(phi) + m3 L a cos(phi) = (M R + I1/R) a + delta M g sgn(v) + R F_drag(v)

solved in closed form. The notes' ``asin(a (M R + I1/R)/(m3 g L))`` drops the ``m3 L a cos``
term and overstates the lean (52 instead of 32 deg at 3 m/s^2). The feed-forward torque is row 2
at ``phi_ref``, less the measured joint friction ``tau_c`` (eq. 7).

Anti-windup: the speed integrator ``I`` (kept in rad) is clamped to ``+-i_max`` and not advanced
while the lean or the torque is saturated in the direction ``e_v`` would push it (conditional
integration). ``v_ref`` starts at the measured speed (bumpless start). Non-finite input (or
``dt_s < 0``, or overflowing input) returns torque 0 (the pendulum hangs passively),
``{"fault": 1}``, and changes no state.

Default gains (by analysis, ``onboard/control/stability.py``, then a grid of closed-loop runs
from rest at 3 and 4 m/s): pendulum PD ``Kp_phi = 20 N m/rad, Kd_phi = 4 N m s/rad``; speed PI
``Kp = 0.25 rad s/m, Ki = 0.1 rad/m`` (crossover ~1.5 rad/s, well below the non-minimum-phase
zero of speed-from-lean at ~15 rad/s); ``Ka = 4 /s``, ``Kx = 1.2 /s``. Poles at 3-4 m/s:
-20.9, -12.9 (pendulum), -1.68 +- 1.84j, -0.62 +- 0.26j (integrator pair; zeta_min 0.67);
t_r 2.6 / 2.9 / 3.2 s at 3 / 3.5 / 4 m/s, pendulum peak 38 deg, torque saturated 0.04 s.
The integrator pair is slow but barely excited on the nominal plant (the feed-forward is
exact); with model error it sets the tail (t_r 3.7 / 5.2 s at 3 / 4 m/s on a sponge-level plant).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from onboard.control.base import Diagnostics, clamp
from onboard.control.hsmc import inputs_finite
from onboard.model import GRAVITY_M_S2, NominalModel, smooth_sign
from onboard.msgs import PlanarState, Reference


@dataclass(frozen=True, slots=True)
class PidGains:
    """Cascade gains and limits (module docstring for the law)."""

    kx_per_s: float = 1.2
    ka_per_s: float = 4.0
    accel_max_m_s2: float = 3.0
    speed_max_m_s: float = 8.0
    kp_rad_s_m: float = 0.25
    ki_rad_m: float = 0.1
    i_max_rad: float = 0.3
    lean_max_rad: float = 1.0
    kp_phi_nm_rad: float = 20.0
    kd_phi_nm_s_rad: float = 4.0


PRESETS: dict[str, PidGains] = {
    "default": PidGains(),
}

_FAULT: Diagnostics = {"fault": 1.0}


class Pid:
    """PID cascade controller (module docstring)."""

    name = "pid"

    def __init__(
        self,
        gains: PidGains = PRESETS["default"],
        *,
        model: NominalModel | None = None,
        torque_limit_nm: float | None = None,
    ) -> None:
        self.gains = gains
        self.model = model if model is not None else NominalModel()
        p = self.model.params
        self.torque_limit_nm = p.torque_limit_nm if torque_limit_nm is None else torque_limit_nm
        m11, _m12, m3l, _m22 = self.model.mass_matrix(0.0)
        self._m11 = m11
        self._m3l = m3l
        self._gravity_nm = self.model.gravity_factor * m3l * GRAVITY_M_S2
        self._rolling_nm = p.rolling_resistance_m * p.total_mass_kg * GRAVITY_M_S2
        self.reset()

    def reset(self) -> None:
        """Integrator to 0; the speed reference restarts from the next measured speed."""
        self.v_ref_m_s = math.nan
        self.i_rad = 0.0

    # --- pieces of the law ------------------------------------------------------------------
    def lean_rad(self, speed_m_s: float, accel_m_s2: float) -> float:
        """Steady lean for ``accel_m_s2`` at ``speed_m_s`` (module docstring, closed form)."""
        m = self.model
        resist_nm = self._rolling_nm * smooth_sign(speed_m_s, m.sign_width_m_s) + (
            m.params.radius_m * m.drag_force_n(speed_m_s)
        )
        big_a = self._gravity_nm
        big_b = self._m3l * accel_m_s2
        ratio = (self._m11 * accel_m_s2 + resist_nm) / math.hypot(big_a, big_b)
        return math.asin(clamp(ratio, -1.0, 1.0)) - math.atan2(big_b, big_a)

    def _law(
        self, state: PlanarState, reference: Reference, v_ref: float, i_rad: float
    ) -> tuple[float, float, float, float, bool]:
        """``(unsaturated torque, a_ref, phi_ref, e_v, lean limited)`` for given internals."""
        g = self.gains
        v_cmd = clamp(
            reference.xd_m_s + g.kx_per_s * (reference.x_m - state.x_m),
            -g.speed_max_m_s, g.speed_max_m_s,
        )
        a_ref = clamp(g.ka_per_s * (v_cmd - v_ref), -g.accel_max_m_s2, g.accel_max_m_s2)
        e_v = v_ref - state.xd_m_s
        phi_raw = self.lean_rad(v_ref, a_ref) + g.kp_rad_s_m * e_v + i_rad
        phi_ref = clamp(phi_raw, -g.lean_max_rad, g.lean_max_rad)
        tau_ff = (
            self._gravity_nm * math.sin(phi_ref) + self._m3l * math.cos(phi_ref) * a_ref
            - self.model.joint_friction_nm(state.xd_m_s, state.phid_rad_s)
        )
        u = tau_ff + g.kp_phi_nm_rad * (phi_ref - state.phi_rad)
        u -= g.kd_phi_nm_s_rad * state.phid_rad_s
        return u, a_ref, phi_ref, e_v, phi_ref != phi_raw

    def step(
        self, state: PlanarState, reference: Reference, dt_s: float
    ) -> tuple[float, Diagnostics]:
        """One control period: saturated torque (N m) and diagnostics."""
        if not inputs_finite(state, reference, dt_s):
            return 0.0, dict(_FAULT)
        g = self.gains
        v_ref = state.xd_m_s if not math.isfinite(self.v_ref_m_s) else self.v_ref_m_s
        try:
            u, a_ref, phi_ref, e_v, lean_sat = self._law(state, reference, v_ref, self.i_rad)
        except (ArithmeticError, ValueError):  # overflow on absurd finite input
            return 0.0, dict(_FAULT)
        lim = self.torque_limit_nm
        tau = clamp(u, -lim, lim)
        if not math.isfinite(tau):
            return 0.0, dict(_FAULT)
        tau_sat = tau != u
        # conditional integration: not while saturated in the direction e_v pushes
        pushing = (e_v > 0.0 and (phi_ref >= g.lean_max_rad or u > lim)) or (
            e_v < 0.0 and (phi_ref <= -g.lean_max_rad or u < -lim)
        )
        if not pushing:
            self.i_rad = clamp(self.i_rad + g.ki_rad_m * e_v * dt_s, -g.i_max_rad, g.i_max_rad)
        self.v_ref_m_s = v_ref + a_ref * dt_s
        return tau, {
            "v_ref": self.v_ref_m_s, "a_ref": a_ref, "phi_ref": phi_ref, "e_v": e_v,
            "i": self.i_rad, "u": u, "sat": float(tau_sat), "lean_sat": float(lean_sat),
            "fault": 0.0,
        }

    # --- stability.Linearisable ---------------------------------------------------------------
    def internal_guess(self, reference: Reference) -> tuple[float, ...]:
        """``(v_ref, I)`` at steady motion: the reference speed and no integral."""
        return (reference.xd_m_s, 0.0)

    def continuous_law(
        self, state: PlanarState, reference: Reference, internal: Sequence[float]
    ) -> tuple[float, tuple[float, ...]]:
        """Unsaturated torque and ``(v_ref', I')`` (clamps inactive at steady motion)."""
        v_ref, i_rad = internal
        u, a_ref, _phi_ref, e_v, _ = self._law(state, reference, v_ref, i_rad)
        return u, (a_ref, self.gains.ki_rad_m * e_v)
