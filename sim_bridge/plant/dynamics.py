r"""Planar rigid-body dynamics of the pendulum-driven sphere and its fixed-step integrator.

Coordinates: shell centre ``(x, z)`` (free), shell roll angle ``theta`` (positive rolling
forward, i.e. clockwise with x right / z up) and ABSOLUTE pendulum angle ``phi`` (positive
forward). Pendulum CoM at ``(x + L sin phi, z - L cos phi)``; frame m2 at the centre turning
with the pendulum. ``M = m1 + m2 + m3``, ``J = I2 + I3 + m3 L^2``. Lagrange in ``(x, z, th, phi)``:

    T = 1/2 M (xd^2 + zd^2) + 1/2 I1 thd^2 + 1/2 J phid^2 + m3 L phid (cos(phi) xd + sin(phi) zd)
    V = M g z - m3 g L cos(phi) + sum 1/2 k d^2

Integrated in centre-of-mass coordinates ``X = x + e sin(phi)``, ``Z = z - e cos(phi)``,
``e = m3 L / M``, where the mass matrix is CONSTANT and gravity is ``M g Z``:

    T = 1/2 M (Xd^2 + Zd^2) + 1/2 I1 thd^2 + 1/2 Jr phid^2,     Jr = J - (m3 L)^2 / M
    M Xdd  = Fx                  M Zdd = Fz - M g
    I1 thdd = tau - zeta (thd + phid) - sum R F_t - sum delta F_N sat(thd / w_eps)
    Jr phidd = tau - zeta (thd + phid) - e (cos(phi) Fx + sin(phi) Fz)

``(Fx, Fz) = sum F_N n + sum F_t t - k_D |v| v`` act at the shell centre (contact normal ``n``,
tangent ``t = (n_z, -n_x)``, slip ``s = t.(xd, zd) - R thd``). Eliminating ``z`` and
``F_t`` with ``x = R theta`` on flat ground gives exactly the corrected equations of
docs/paper.md s. 2
(``(M R + I1/R) xdd + m3 R L cos(phi) phidd - ... = tau + tau_c + tau_r - R F_D``).

Integrator: symplectic Euler per substep ``h`` (kick with forces at the substep start, drift
with the new velocities). With a constant mass matrix and position forces it is symplectic, so
the energy error stays bounded (no drift). Friction is implicit per contact:
``F_t = -mu F_N sat(s+/eps)`` with ``s+ = s- + h w (F_t - F_t,prev)``, mobility
``w = 1/M + R^2/I1 + e^2 (cos(phi) t_x + sin(phi) t_z)^2 / Jr``, solved in closed form and
warm-started with the previous substep's force, so stiff stick friction is stable and removes
only the slip created by the change of the required force. The slip Jacobian (it depends on
``phi`` in CoM coordinates) is taken at the midpoint angle ``phi + h phid / 2``: at the start
angle the projected velocity slips by ``O(h)`` over the drift and rolling loses energy ``O(h)``
(1 % in 20 s of swinging at ``h = 0.5 ms``); at the midpoint the drift is gone.
Explicit-part stability: ``h sqrt(k w_n) < 2`` and ``h c w_n < 2`` with
``w_n <= 1/M + e^2/Jr``: 0.17 and 0.24 for the hard floor at ``h = 0.5 ms``. The regularised
rolling-resistance torque is capped at ``I1 |thd| / h`` so that a large ``F_N`` (impact on the
foam) cannot make it overshoot through ``thd = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel
from .contact import Terrain
from .params import PlantParams

State = tuple[float, float, float, float, float, float, float, float, float]
"""``(X, Xd, Z, Zd, theta, thetad, phi, phid, motor_torque)``: CoM coordinates, SI units."""


class Dynamics:
    """Equations of motion with all constants precomputed (plain floats, no numpy)."""

    __slots__ = (
        "_m",
        "_inv_m",
        "_i1",
        "_inv_i1",
        "_jr",
        "_inv_jr",
        "_e",
        "_g",
        "_r",
        "_zeta",
        "_kd",
        "_eps",
        "_inv_w_eps",
        "_ft_prev",
        "terrain",
        "_kernel",
        "_centre",
    )

    def __init__(self, params: PlantParams, terrain: Terrain) -> None:
        p = params
        m = p.total_mass_kg
        m3l = p.m3_kg * p.arm_m
        j = p.i2_kg_m2 + p.i3_kg_m2 + p.m3_kg * p.arm_m**2
        self._m = m
        self._inv_m = 1.0 / m
        self._i1 = p.i1_kg_m2
        self._inv_i1 = 1.0 / p.i1_kg_m2
        self._jr = j - m3l * m3l / m
        self._inv_jr = 1.0 / self._jr
        self._e = m3l / m
        self._g = p.gravity_m_s2
        self._r = p.radius_m
        self._zeta = p.joint_viscous_nm_s_rad if p.joint_friction else 0.0
        self._kd = p.drag_coeff_kg_m
        self._eps = p.slip_regularisation_m_s
        self._inv_w_eps = 1.0 / p.rolling_regularisation_rad_s
        self._ft_prev = [0.0] * terrain.n_features
        self.terrain = terrain
        self._kernel: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._centre: tuple[State, tuple[float, float, float, float]] | None = None
        if kernel.enabled():  # the compiled transcription of advance (same numbers, ~30x faster)
            consts = np.zeros(kernel.N_CONSTS)
            for index, value in ((kernel.C_INV_M, self._inv_m), (kernel.C_INV_I1, self._inv_i1),
                                 (kernel.C_INV_JR, self._inv_jr), (kernel.C_E, self._e),
                                 (kernel.C_R, self._r), (kernel.C_ZETA, self._zeta),
                                 (kernel.C_KD, self._kd), (kernel.C_EPS, self._eps),
                                 (kernel.C_INV_W_EPS, self._inv_w_eps), (kernel.C_G, self._g),
                                 (kernel.C_I1, self._i1)):  # fmt: skip
                consts[index] = value
            self._kernel = kernel.pack(consts, terrain.kernel_tables(), terrain.n_features)
            # load (or compile) the kernel now, not at the first step: numba's first call in a
            # process takes ~1 s, which a realtime or lockstep simulator must not spend mid-run
            kernel.warm_up(self._kernel)

    def clear_friction_memory(self) -> None:
        """Forget the warm-start friction forces (on reset)."""
        self._ft_prev = [0.0] * len(self._ft_prev)
        if self._kernel is not None:
            self._kernel[2][:] = 0.0  # the work array: friction memory, contact scratch

    def to_com(
        self, x: float, xd: float, z: float, zd: float, phi: float, phid: float
    ) -> tuple[float, float, float, float]:
        """Shell-centre position/velocity to CoM ``(X, Xd, Z, Zd)``."""
        e, sp, cp = self._e, math.sin(phi), math.cos(phi)
        return x + e * sp, xd + e * cp * phid, z - e * cp, zd + e * sp * phid

    def to_centre(self, s: State) -> tuple[float, float, float, float]:
        """CoM state to shell-centre ``(x, xd, z, zd)``."""
        cached = self._centre
        if cached is not None and cached[0] is s:  # computed by the kernel with the state
            return cached[1]
        X, Xd, Z, Zd, _th, _thd, phi, phid, _tau = s
        e, sp, cp = self._e, math.sin(phi), math.cos(phi)
        return X - e * sp, Xd - e * cp * phid, Z + e * cp, Zd - e * sp * phid

    def advance(
        self, s: State, tau_target_nm: float, n: int, h: float, motor_alpha: float
    ) -> tuple[State, float]:
        """``n`` substeps of length ``h`` with the motor torque relaxing towards ``tau_target``.

        ``tau += motor_alpha (tau_target - tau)`` per substep (exact first-order lag). Returns the
        new state and the total normal force of the last substep (0 when airborne).
        """
        if self._kernel is not None and kernel.advance_jit is not None:
            # floats always: another argument type would compile another specialisation
            state, fn_total, centre = kernel.advance_jit(s, float(tau_target_nm), n, h,
                                                         motor_alpha, *self._kernel)
            self._centre = (state, centre)  # to_centre(state) then costs a lookup
            return state, fn_total
        return self._advance_py(s, tau_target_nm, n, h, motor_alpha)

    def _advance_py(
        self, s: State, tau_target_nm: float, n: int, h: float, motor_alpha: float
    ) -> tuple[State, float]:
        """The reference implementation of :meth:`advance` (plain Python)."""
        X, Xd, Z, Zd, th, thd, phi, phid, tau = s
        inv_m, inv_i1, inv_jr, e, r = self._inv_m, self._inv_i1, self._inv_jr, self._e, self._r
        zeta, kd, eps, inv_w_eps = self._zeta, self._kd, self._eps, self._inv_w_eps
        hg = h * self._g
        hm, hi1, hj = h * inv_m, h * inv_i1, h * inv_jr
        i1_h = self._i1 / h
        w0 = inv_m + r * r * inv_i1
        e2_jr = e * e * inv_jr
        half_h = 0.5 * h
        ft_prev = self._ft_prev
        contacts = self.terrain.contacts
        sin, cos, sqrt = math.sin, math.cos, math.sqrt
        fn_total = 0.0
        for _ in range(n):
            tau += (tau_target_nm - tau) * motor_alpha
            esp = e * sin(phi)
            ecp = e * cos(phi)
            x = X - esp
            z = Z + ecp
            xd = Xd - ecp * phid
            zd = Zd - esp * phid
            tq = tau - zeta * (thd + phid)
            qth = tq
            if kd:
                drag = kd * sqrt(xd * xd + zd * zd)
                fx = -drag * xd
                fz = -drag * zd
            else:
                fx = fz = 0.0
            active = contacts(x, z)
            fn_total = 0.0
            if active:
                rres = 0.0
                for i, (d, nx, nz, k, c, mu, delta, fid) in enumerate(active):
                    fn = k * d - c * (xd * nx + zd * nz)
                    if fn < 0.0:
                        fn = 0.0
                    ft = ft_prev[fid] if fn > 0.0 else 0.0
                    active[i] = (fn, nx, nz, ft, c, mu, delta, fid)
                    fn_total += fn
                    fx += fn * nx + ft * nz
                    fz += fn * nz - ft * nx
                    qth -= r * ft
                    rres += delta * fn
                if rres:  # rolling resistance, never reversing thd within the substep
                    rr = thd * inv_w_eps
                    trr = rres * (1.0 if rr > 1.0 else (-1.0 if rr < -1.0 else rr))
                    cap = i1_h * (thd if thd > 0.0 else -thd)
                    qth -= trr if -cap <= trr <= cap else (cap if trr > 0.0 else -cap)
            Xd += hm * fx
            Zd += hm * fz - hg
            thd += hi1 * qth
            phid += hj * (tq - ecp * fx - esp * fz)
            if active:  # friction Jacobian at the substep's midpoint angle (no O(h) drift)
                phi_mid = phi + half_h * phid
                cm = cos(phi_mid)
                sm = sin(phi_mid)
            for fn, nx, nz, ft0, _c, mu, _delta, fid in active:
                if fn <= 0.0:
                    ft_prev[fid] = 0.0
                    continue
                tx = nz
                tz = -nx
                pt = cm * tx + sm * tz
                slip = (Xd - e * cm * phid) * tx + (Zd - e * sm * phid) * tz - r * thd
                w = w0 + e2_jr * pt * pt
                lim = mu * fn
                ft = -(slip - h * w * ft0) / (eps / lim + h * w)
                if ft > lim:
                    ft = lim
                elif ft < -lim:
                    ft = -lim
                ft_prev[fid] = ft
                df = ft - ft0
                Xd += hm * df * tx
                Zd += hm * df * tz
                thd -= hi1 * df * r
                phid -= hj * df * e * pt
            X += h * Xd
            Z += h * Zd
            th += h * thd
            phi += h * phid
        return (X, Xd, Z, Zd, th, thd, phi, phid, tau), fn_total

    def energy_j(self, s: State) -> float:
        """``T + V``: kinetic, gravity ``M g Z`` (zero at ``Z = 0``) and contact springs."""
        X, Xd, Z, Zd, _th, thd, phi, phid, _tau = s
        kinetic = 0.5 * (
            self._m * (Xd * Xd + Zd * Zd) + self._i1 * thd * thd + self._jr * phid * phid
        )
        x = X - self._e * math.sin(phi)
        z = Z + self._e * math.cos(phi)
        return kinetic + self._m * self._g * Z + self.terrain.spring_energy_j(x, z)
