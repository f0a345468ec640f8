"""The simulated robot: ``Plant.step(torque_cmd_nm, dt_s)`` advances the physics by ``dt_s``.

The command is held over the step (zero-order hold), limited to ``+-torque_limit_nm`` and passed
through the first-order current-loop lag ``T_m dtau/dt = sat(cmd) - tau`` before it acts
(``+tau`` on the pendulum, ``-tau`` on the shell, docs/paper.md s. 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .contact import Terrain
from .course import Course
from .dynamics import Dynamics, State
from .params import PlantParams


@dataclass(frozen=True, slots=True)
class PlantState:
    """Plant state after a step (SI; signs as in docs/paper.md s. 1; ``z`` is the centre height)."""

    time_s: float
    x_m: float
    xd_m_s: float
    z_m: float
    zd_m_s: float
    theta_rad: float
    thetad_rad_s: float
    phi_rad: float
    phid_rad_s: float
    motor_torque_nm: float
    """Torque actually applied, after limit and lag."""
    normal_force_n: float
    """Sum of the contact normal forces (last internal substep); 0 when airborne."""
    in_contact: bool


class Plant:
    """Planar pendulum-driven sphere on a course, integrated with fixed internal substeps."""

    __slots__ = ("params", "course", "_dyn", "_substeps", "_s", "_fn", "_t_ns", "_state", "_plan")

    def __init__(
        self,
        params: PlantParams = PlantParams(),  # noqa: B008  (frozen, immutable default)
        course: Course = Course.flat(),  # noqa: B008  (never mutated)
        *,
        substeps: int | None = None,
    ) -> None:
        if substeps is not None and substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.params = params
        self.course = course
        self._dyn = Dynamics(params, Terrain(course, params))
        self._substeps = substeps
        self._plan: tuple[float, int, float, float] = (-1.0, 1, 0.0, 1.0)
        self._s: State = (0.0,) * 9
        self._fn = 0.0
        self._t_ns = 0
        self._state = self.reset()

    def reset(self, x_m: float = 0.0, xd_m_s: float = 0.0, phi_rad: float = 0.0) -> PlantState:
        """Place the robot on the terrain at ``x_m``, rolling at ``xd_m_s`` without slip.

        The centre height is the static equilibrium of the contact springs under ``M g`` (Newton
        on ``z``); ``theta = x / R``, ``thetad = xd / R``, pendulum at ``phi_rad`` with
        ``phid = 0``, no motor torque, ``time_s = 0``.
        """
        p = self.params
        r = p.radius_m
        mg = p.total_mass_kg * p.gravity_m_s2
        terrain = self._dyn.terrain
        z = self.course.height_m(x_m) + r
        for _ in range(200):
            fz = kz = 0.0
            for d, _nx, nz, k, _c, _mu, _dl, _id in terrain.contacts(x_m, z):
                fz += k * d * nz
                kz += k * nz * nz
            if kz == 0.0:
                z -= 1e-4  # not touching yet: lower until it does
                continue
            dz = (fz - mg) / kz
            z += dz
            if abs(dz) < 1e-12:
                break
        X, Xd, Z, Zd = self._dyn.to_com(x_m, xd_m_s, z, 0.0, phi_rad, 0.0)
        self._s = (X, Xd, Z, Zd, x_m / r, xd_m_s / r, float(phi_rad), 0.0, 0.0)
        self._dyn.clear_friction_memory()
        self._t_ns = 0
        self._fn = mg
        self._state = self._make_state()
        return self._state

    def step(self, torque_cmd_nm: float, dt_s: float) -> PlantState:
        """Advance by ``dt_s`` (e.g. 0.002 or 0.001 s) holding ``torque_cmd_nm``.

        ``+-inf`` saturates at the limit; NaN raises ``ValueError``.
        """
        plan = self._plan
        if dt_s != plan[0]:
            plan = self._plan = self._make_plan(dt_s)
        if torque_cmd_nm != torque_cmd_nm:
            raise ValueError("torque command is NaN: the controller failed; fix it or stop the run")
        p = self.params
        if p.motor:
            lim = p.torque_limit_nm
            target = (
                lim if torque_cmd_nm > lim else (-lim if torque_cmd_nm < -lim else torque_cmd_nm)
            )
        else:
            target = 0.0
        self._s, self._fn = self._dyn.advance(self._s, target, plan[1], plan[2], plan[3])
        self._t_ns += round(dt_s * 1e9)  # integer clock: no drift of time_s over long runs
        self._state = self._make_state()
        return self._state

    @property
    def state(self) -> PlantState:
        """State after the last ``reset``/``step``."""
        return self._state

    @property
    def substeps(self) -> int:
        """Internal substeps of the last step size used."""
        return self._plan[1]

    def energy_j(self) -> float:
        """Kinetic + gravitational + contact-spring energy (J); conserved when lossless."""
        return self._dyn.energy_j(self._s)

    def _make_plan(self, dt_s: float) -> tuple[float, int, float, float]:
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        n = self._substeps or max(1, math.ceil(dt_s / self.params.max_substep_s - 1e-9))
        h = dt_s / n
        tm = self.params.motor_time_constant_s
        alpha = 1.0 - math.exp(-h / tm) if tm > 0.0 else 1.0
        return (dt_s, n, h, alpha)

    def _make_state(self) -> PlantState:
        x, xd, z, zd = self._dyn.to_centre(self._s)
        _X, _Xd, _Z, _Zd, th, thd, phi, phid, tau = self._s
        fn = self._fn
        t = self._t_ns * 1e-9
        return PlantState(t, x, xd, z, zd, th, thd, phi, phid, tau, fn, fn > 0.0)
