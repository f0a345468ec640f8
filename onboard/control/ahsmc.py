"""Adaptive hierarchical sliding-mode control (AHSMC, paper ref. [22]): a RECONSTRUCTION.

The HSMC law of ``onboard/control/hsmc.py`` (same surfaces, equivalent control and guarded
denominator, reused by subclassing) with the switching gain estimated online
(docs/paper.md section 5; Yu Tao, Sun Hanxu et al. 2018)::

    u         = [a (xdd_d - c1 e2 - f1) + (phidd_d - c2 e4 - f2) - k S - eta_hat sat(S/Phi)]
                / (a g1 + g2)
    eta_hat'  = gamma max(|S| - Phi, 0)                 (grows only outside the boundary layer)

``eta_hat`` starts at ``eta_rad_s2``, is projected onto ``[0, eta_max_rad_s2]`` and is FROZEN
while the torque saturates (anti-windup: a saturated loop cannot reduce ``|S|`` any faster, so
adapting then only winds the gain up). Euler integration with the control period.

Default gains. The surfaces are the HSMC default (c1, c2, a, k) = (0.8, 15, 4.5, 2). In the
linear region the switching term is a gain ``eta_hat/Phi`` on ``S``, so on the nominal model
``eta_hat`` moves only the reaching pole ``-(k + eta_hat/Phi)`` (-2 ... -22 over
``[0, eta_max]``); the sliding poles stay at -1.02 +- 0.80j, -15.0 (zeta 0.79), checked over the
projection interval by tests/unit/onboard/test_stability.py. ``gamma`` and ``eta_max`` were
chosen on the rigid plant from rest (a 3-4 m lag, |S| up to a v = 18 rad/s): a larger gain
speeds the reaching phase slightly but swings the pendulum further (gamma 2: +5 deg for -0.05 s).
(eta0, gamma, eta_max, Phi) = (0.5, 0.5, 10, 0.5): t_r 3.9 / 4.0 / 4.3 s at 3 / 3.5 / 4 m/s,
pendulum peak 39 / 47 / 53 deg, ``eta_hat`` ends at 3.0 / 3.4 / 3.7 rad/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

from onboard.control.hsmc import Hsmc, HsmcGains
from onboard.model import NominalModel


@dataclass(frozen=True, slots=True)
class AhsmcGains(HsmcGains):
    """HSMC gains (``eta_rad_s2`` = initial estimate) plus the adaptation law."""

    eta_rad_s2: float = 0.5
    gamma_per_s2: float = 0.5
    eta_max_rad_s2: float = 10.0


PRESETS: dict[str, AhsmcGains] = {
    "default": AhsmcGains(),
    "proto": AhsmcGains(c1_per_s=1.0, c2_per_s=20.0, a_rad_per_m=5.0, k_per_s=2.0),
}


class Ahsmc(Hsmc):
    """AHSMC controller (module docstring). ``step``, non-finite input handling and
    ``continuous_law`` are :class:`Hsmc`'s; the diagnostic ``eta`` is the estimate used this
    step, and the linearisation holds ``eta_hat`` at its current value (inside the layer
    ``eta_hat' = 0``: a parameter of the linearisation, not a state; set it with ``reset``)."""

    name = "ahsmc"
    gains: AhsmcGains

    def __init__(
        self,
        gains: AhsmcGains = PRESETS["default"],
        *,
        model: NominalModel | None = None,
        torque_limit_nm: float | None = None,
    ) -> None:
        if not gains.layer_rad_s > 0.0:
            raise ValueError("AHSMC needs a boundary layer: set layer_rad_s > 0")
        if not 0.0 <= gains.eta_rad_s2 <= gains.eta_max_rad_s2:
            raise ValueError("need 0 <= eta_rad_s2 <= eta_max_rad_s2")
        super().__init__(gains, model=model, torque_limit_nm=torque_limit_nm)

    def reset(self, eta_hat_rad_s2: float | None = None) -> None:
        """Forget history; ``eta_hat`` back to ``eta_rad_s2`` (or the value given, projected)."""
        super().reset()
        g = self.gains
        eta = g.eta_rad_s2 if eta_hat_rad_s2 is None else eta_hat_rad_s2
        self.eta_hat_rad_s2 = min(max(eta, 0.0), g.eta_max_rad_s2)

    def _eta(self) -> float:
        return self.eta_hat_rad_s2

    def _adapt(self, big_s: float, saturated: bool, dt_s: float) -> None:
        """``eta_hat' = gamma max(|S| - Phi, 0)``, projected, frozen while saturated."""
        if saturated:
            return
        g = self.gains
        excess = abs(big_s) - g.layer_rad_s
        if excess > 0.0:
            eta = self.eta_hat_rad_s2 + g.gamma_per_s2 * excess * dt_s
            self.eta_hat_rad_s2 = eta if eta < g.eta_max_rad_s2 else g.eta_max_rad_s2
