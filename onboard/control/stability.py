"""Linearised closed loop about steady motion, for choosing gains by analysis.

The reference is steady motion ``x_d = v t`` (``xd_d = v``, ``xdd_d = 0``). In coordinates
relative to it the closed loop is time-invariant, so we take ``t = 0`` and use the state

    z = (e1, e2, e3, e4, internal...) = (x - x_d, xd - v, phi - phi_b(v), phid, ...)

with ``phi_b`` the plant's balance angle (corrected eq. 13). The plant is the corrected flat-ground
model of docs/paper.md section 2 (``qdd = f + g tau``, ``onboard/model.py``), the controller its
continuous-time law with every ``sgn``/``sat`` in its linear region and no torque saturation.
The equilibrium is found numerically (so a controller whose feed-forward is not exact still gets
linearised at its true operating point), the Jacobian by central finite differences, and the
eigenvalues returned. Plain numerics; nothing here runs on the robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import fsolve

from onboard.model import NominalModel
from onboard.msgs import PlanarState, Reference


class Linearisable(Protocol):
    """A controller that can state its law in continuous time (linear region, unsaturated)."""

    def internal_guess(self, reference: Reference) -> tuple[float, ...]:
        """Internal states (integrators, filters) at steady motion: the equilibrium search start."""
        ...

    def continuous_law(
        self, state: PlanarState, reference: Reference, internal: Sequence[float]
    ) -> tuple[float, tuple[float, ...]]:
        """Unsaturated torque (N m) and the time derivatives of the internal states."""
        ...


@dataclass(frozen=True)
class Linearisation:
    """Result of :func:`linearise` at one reference speed."""

    speed_m_s: float
    equilibrium: np.ndarray
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    steady_torque_nm: float

    @property
    def stable(self) -> bool:
        """All eigenvalues strictly in the left half plane."""
        return bool(np.all(self.eigenvalues.real < 0.0))

    @property
    def slowest_rate_1_s(self) -> float:
        """``-max Re(lambda)``: the decay rate of the slowest mode (1/s)."""
        return float(-np.max(self.eigenvalues.real))

    @property
    def min_damping(self) -> float:
        """Smallest damping ratio ``-Re/|lambda|`` over all modes (1 for real poles)."""
        return float(np.min(damping_ratios(self.eigenvalues)))


def damping_ratios(eigenvalues: np.ndarray) -> np.ndarray:
    """``zeta = -Re(lambda) / |lambda|`` per eigenvalue (1 for a pole at the origin's left)."""
    mag = np.abs(eigenvalues)
    return np.where(mag > 0.0, -eigenvalues.real / np.where(mag > 0.0, mag, 1.0), 1.0)


def closed_loop_rhs(
    controller: Linearisable, plant: NominalModel, speed_m_s: float, z: Sequence[float] | np.ndarray
) -> np.ndarray:
    """``dz/dt`` of the continuous closed loop in reference-relative coordinates (module doc)."""
    reference = Reference(x_m=0.0, xd_m_s=speed_m_s, xdd_m_s2=0.0)
    phi_b = plant.balance_angle_rad(speed_m_s)
    state = PlanarState(
        x_m=float(z[0]), xd_m_s=speed_m_s + float(z[1]), phi_rad=phi_b + float(z[2]),
        phid_rad_s=float(z[3]),
    )
    torque_nm, internal_dot = controller.continuous_law(state, reference, [float(v) for v in z[4:]])
    d = plant.dynamics(state.xd_m_s, state.phi_rad, state.phid_rad_s)
    return np.array(
        [
            z[1],
            d.f1_m_s2 + d.g1_m_s2_per_nm * torque_nm - reference.xdd_m_s2,
            z[3],
            d.f2_rad_s2 + d.g2_rad_s2_per_nm * torque_nm,
            *internal_dot,
        ],
        dtype=float,
    )


def linearise(
    controller: Linearisable,
    speed_m_s: float,
    *,
    plant: NominalModel | None = None,
    step: float = 1e-6,
) -> Linearisation:
    """Equilibrium, Jacobian (central differences) and eigenvalues of the closed loop at ``v``.

    ``plant`` defaults to the nominal model (controller model = plant); pass a different
    :class:`NominalModel` to check robustness to model error.
    """
    plant = plant if plant is not None else NominalModel()
    reference = Reference(x_m=0.0, xd_m_s=speed_m_s, xdd_m_s2=0.0)
    z0 = np.array([0.0, 0.0, 0.0, 0.0, *controller.internal_guess(reference)], dtype=float)

    def rhs(z: np.ndarray) -> np.ndarray:
        return closed_loop_rhs(controller, plant, speed_m_s, z)

    z_eq, _info, ier, msg = fsolve(rhs, z0, full_output=True, xtol=1e-12)
    if ier != 1 and float(np.max(np.abs(rhs(z_eq)))) > 1e-8:
        raise RuntimeError(f"no steady-motion equilibrium at {speed_m_s} m/s: {msg}")
    n = z_eq.size
    jac = np.empty((n, n))
    for j in range(n):
        h = step * max(1.0, abs(z_eq[j]))
        zp, zm = z_eq.copy(), z_eq.copy()
        zp[j] += h
        zm[j] -= h
        jac[:, j] = (rhs(zp) - rhs(zm)) / (2.0 * h)
    phi_b = plant.balance_angle_rad(speed_m_s)
    state = PlanarState(
        x_m=float(z_eq[0]), xd_m_s=speed_m_s + float(z_eq[1]), phi_rad=phi_b + float(z_eq[2]),
        phid_rad_s=float(z_eq[3]),
    )
    torque_nm, _ = controller.continuous_law(state, reference, [float(v) for v in z_eq[4:]])
    return Linearisation(
        speed_m_s=speed_m_s,
        equilibrium=z_eq,
        jacobian=jac,
        eigenvalues=np.linalg.eigvals(jac),
        steady_torque_nm=float(torque_nm),
    )


def settling_time_s(rate_1_s: float, initial_error_m: float, band_m: float = 0.05) -> float:
    """Rough time for a mode decaying at ``rate_1_s`` to shrink ``initial_error_m`` into ``band_m``:
    ``ln(e0 / band) / rate`` (a lower bound once saturation has ended)."""
    if rate_1_s <= 0.0:
        return math.inf
    return math.log(max(initial_error_m / band_m, 1.0)) / rate_1_s
