"""Process model: the nominal dynamics ``qdd = f(q, qd) + g(q) tau`` (+ ``d`` on the x-row).

Continuous model with state ``s = [x, xd, phi, phid, d, b, c]`` and torque input ``tau``::

    x'    = xd                          phi'  = phid
    xd'   = f1 + g1 tau + d + w_x       phid' = f2 + g2 tau + w_phi
    d'    = w_d                         b'    = w_b - (s_e/R) w_s,   x' += w_s (slip)
    c'    = -c / tau_c + w_c            (IMU pitch error, Gauss-Markov)

While the rolling contact is disturbed (impact, flight: :mod:`.contact`) ``w_x``, ``w_phi``,
``w_b`` and the slip channel take the larger ``*_disturbed`` PSDs of :class:`EstimatorParams`,
and ``xd' = a_imu + w_x``: the IMU's forward acceleration replaces the rolling model (which
predicts no flight and no impact), as EKF2/EKF3 predict with the IMU's delta velocities.

``f, g`` from :meth:`onboard.model.NominalModel.dynamics` (friction and drag folded in).
Discretised per step ``h``: the mean by constant acceleration over the step
(``x += xd h + a h^2/2``, ``xd += a h``), the covariance with
``F = I + A h + (A h)^2 / 2`` (``A = ds'/ds`` at the current estimate, forward differences of
``f`` and ``g``, refreshed every ``jacobian_period`` steps; the torque enters every step) and

    Q = [[S h^3/3, S h^2/2], [S h^2/2, S h]]   over (x, phi | xd, phid),
    S = diag(q_accel, q_ang_accel) + (q_torque + k^2 T tau^2) g g',   Q_dd = q_d h,   Q_bb = q_b h,
    F_cc = exp(-h / tau_c),   Q_cc = sigma_c^2 (1 - F_cc^2)   (exact discretisation of ``c``)

(the continuous-white-acceleration form), plus the slip channel
``gamma = [1, 0, 0, 0, 0, -s_e/R]`` with PSD ``(k |xd|)^2`` (m^2/s): rolling slip moves ``x``
against the shell rotation, so it leaves the encoder reading ``s_e (x/R + phi) + b`` unchanged
and makes the position uncertainty grow while RTK is missing (1-sigma ``k |xd| sqrt(t * 1 s)``,
``k = odometry_slip_fraction``). Plain floats: 2x2 model work is several times faster without
numpy call overhead; only ``F`` and ``Q`` are numpy (for filterpy).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.model import NominalModel

from .estimate import IC, STATE_DIM
from .params import EstimatorParams

_EPS = 1.0e-6  # forward-difference step for the Jacobian (m/s, rad, rad/s)


def _flat(*entries: tuple[int, int]) -> np.ndarray:
    """Row-major flat indices of ``(row, column)`` entries of a state-sized matrix."""
    return np.array([i * STATE_DIM + j for i, j in entries], dtype=np.intp)


# the entries of F and Q that _fill writes, in the order of its value tuples
_F_INDEX = _flat((0, 1), (0, 2), (0, 3), (0, 4), (1, 1), (1, 2), (1, 3), (1, 4),
                 (2, 1), (2, 2), (2, 3), (3, 1), (3, 2), (3, 3), (3, 4))  # fmt: skip
_Q_INDEX = _flat((0, 0), (1, 1), (2, 2), (3, 3), (0, 1), (1, 0), (2, 3), (3, 2), (0, 2), (2, 0),
                 (0, 3), (3, 0), (1, 2), (2, 1), (1, 3), (3, 1), (4, 4), (1, 4), (4, 1), (0, 4),
                 (4, 0), (0, 5), (5, 0), (5, 5))  # fmt: skip


class ProcessModel:
    """One prediction step of the estimator's state; fills :attr:`F` and :attr:`Q` for it."""

    __slots__ = ("model", "_period", "_count", "_jac", "_qv", "_qw", "_qt", "_qd", "_qb0",
                 "_slip2", "_slip_b", "_tau_c", "_var_c", "_hc", "_fc", "F", "FT", "Q",
                 "_f_flat", "_q_flat", "_rolling_q", "_disturbed_q", "_qs_extra", "_qt_rel",
                 "disturbed")  # fmt: skip

    def __init__(self, params: EstimatorParams) -> None:
        self.model = NominalModel(params.robot, gravity_factor=params.gravity_factor)
        self._period = params.jacobian_period
        self._count = 0
        self._jac: tuple[float, ...] = (0.0,) * 12
        self._qt = params.q_torque_nm2_s
        self._qt_rel = params.torque_error_fraction**2 * params.torque_error_time_s
        self._qd = params.q_disturbance_m2_s5
        # (q_accel, q_ang_accel, q_encoder_offset, extra slip) rolling and disturbed
        self._rolling_q = (params.q_accel_m2_s3, params.q_ang_accel_rad2_s3,
                           params.q_encoder_offset_rad2_s, 0.0)  # fmt: skip
        self._disturbed_q = (
            params.q_accel_m2_s3 + params.q_accel_disturbed_m2_s3,
            params.q_ang_accel_rad2_s3 + params.q_ang_accel_disturbed_rad2_s3,
            params.q_encoder_offset_rad2_s + params.q_encoder_offset_disturbed_rad2_s,
            params.q_slip_disturbed_m2_s,
        )  # fmt: skip
        self._qv, self._qw, self._qb0, self._qs_extra = self._rolling_q
        self.disturbed = False
        self._slip2 = params.odometry_slip_fraction**2
        self._slip_b = -params.encoder_sign / params.robot.radius_m
        self._tau_c = params.imu_pitch_bias_tau_s
        self._var_c = params.imu_pitch_bias_sigma_rad**2
        self._hc = math.nan  # the step F_cc and Q_cc were computed for
        self._fc = 1.0
        self.F = np.eye(STATE_DIM)
        self.FT = self.F.T  # a view: always the transpose of the current F
        self.Q = np.zeros((STATE_DIM, STATE_DIM))
        self._f_flat = self.F.reshape(-1)  # views for one fancy-indexed store per step
        self._q_flat = self.Q.reshape(-1)

    def set_disturbed(self, disturbed: bool) -> None:
        """Rolling contact broken (:mod:`.contact`): the inflated noises, else the nominal."""
        if disturbed != self.disturbed:
            self.disturbed = disturbed
            q = self._disturbed_q if disturbed else self._rolling_q
            self._qv, self._qw, self._qb0, self._qs_extra = q

    def kernel_state(self) -> np.ndarray:
        """The constants and step state of :func:`.ekf_kernel.predict` (its ``P_*`` order):
        a fresh array, the Jacobian due at the next step."""
        ps = np.array([0.0, self._period, 0.0, 0.0, 0.0, 0.0, self._hc, self._fc, self._qt,
                       self._qt_rel, self._qd, self._slip2, self._slip_b, self._tau_c,
                       self._var_c])  # fmt: skip
        self.store_noises(ps)
        return ps

    def store_noises(self, ps: np.ndarray) -> None:
        """Write the current (rolling or disturbed) noise densities into a kernel state."""
        ps[2:6] = self._qv, self._qw, self._qb0, self._qs_extra

    def refresh_jacobian(self) -> None:
        """Recompute the Jacobian at the next step."""
        self._count = 0

    def step(
        self, s: list[float], tau_nm: float, h_s: float, accel_m_s2: float | None = None
    ) -> tuple[list[float], list[float]]:
        """Propagate ``s`` by ``h_s`` holding ``tau_nm``: ``(new state, state derivative)``.
        ``accel_m_s2``: the measured forward acceleration (IMU), replacing the rolling model's
        ``xd`` row while the contact is disturbed.

        Also sets :attr:`F` and :attr:`Q` for the covariance step."""
        x, v, phi, w, d, b, c = s
        f1, f2, g1, g2 = self.model.dynamics_tuple(v, phi, w)
        a = f1 + g1 * tau_nm + d if accel_m_s2 is None else accel_m_s2
        al = f2 + g2 * tau_nm
        if self._count == 0:
            self._jac = self._jacobian(v, phi, w, f1, f2, g1, g2)
        self._count = (self._count + 1) % self._period
        self._fill(tau_nm, h_s, g1, g2, abs(v), accel_m_s2 is not None)
        hh = 0.5 * h_s * h_s
        v1 = v + a * h_s
        w1 = w + al * h_s
        fc = self._fc
        new = [x + v * h_s + a * hh, v1, phi + w * h_s + al * hh, w1, d, b, c * fc]
        return new, [v1, a, w1, al, 0.0, 0.0, -c / self._tau_c]

    def derivative(self, s: list[float], tau_nm: float) -> list[float]:
        """``s'`` at ``s`` (for referring a measurement to a nearby time)."""
        _x, v, phi, w, d, _b, c = s
        dyn = self.model.dynamics(v, phi, w)
        return [v, dyn.f1_m_s2 + dyn.g1_m_s2_per_nm * tau_nm + d, w,
                dyn.f2_rad_s2 + dyn.g2_rad_s2_per_nm * tau_nm, 0.0, 0.0,
                -c / self._tau_c]  # fmt: skip

    def _jacobian(
        self, v: float, phi: float, w: float, f1: float, f2: float, g1: float, g2: float
    ) -> tuple[float, ...]:
        """Forward differences ``(df1, df2, dg1, dg2)`` with respect to ``(xd, phi, phid)``."""
        dynamics = self.model.dynamics_tuple
        out: list[float] = []
        for dv, dp, dw in ((_EPS, 0.0, 0.0), (0.0, _EPS, 0.0), (0.0, 0.0, _EPS)):
            pf1, pf2, pg1, pg2 = dynamics(v + dv, phi + dp, w + dw)
            out += [(pf1 - f1) / _EPS, (pf2 - f2) / _EPS, (pg1 - g1) / _EPS, (pg2 - g2) / _EPS]
        return tuple(out)

    def _fill(
        self, tau: float, h: float, g1: float, g2: float, speed_abs: float, measured: bool
    ) -> None:
        """``F = I + A h + (A h)^2/2`` and ``Q`` (module docstring) for this step; ``measured``:
        the ``xd`` row is the measured acceleration (no state, torque or ``d`` in it)."""
        j = self._jac
        # A rows 1 (xd) and 3 (phid): partials of the accelerations w.r.t. (xd, phi, phid)
        av, bv = j[0] + j[2] * tau, j[1] + j[3] * tau
        ap, bp = j[4] + j[6] * tau, j[5] + j[7] * tau
        aw, bw = j[8] + j[10] * tau, j[9] + j[11] * tau
        cd = 1.0  # how d enters the xd row
        if measured:
            av = ap = aw = g1 = cd = 0.0
        k = 0.5 * h * h
        # F: the entries that differ from the identity (rows xd, phid and their integrals),
        # stored with one fancy-indexed assignment (a numpy __setitem__ per entry costs more)
        self._f_flat[_F_INDEX] = (
            h + k * av, k * ap, k * aw, k * cd,
            1.0 + h * av + k * (av * av + aw * bv),
            h * ap + k * (av * ap + aw * bp),
            h * aw + k * (av * aw + ap + aw * bw),
            (h + k * av) * cd,
            k * bv, 1.0 + k * bp, h + k * bw,
            h * bv + k * (bv * av + bw * bv),
            h * bp + k * (bv * ap + bw * bp),
            1.0 + h * bw + k * (bv * aw + bp + bw * bw),
            k * bv * cd,
        )  # fmt: skip
        qt = self._qt + self._qt_rel * tau * tau  # the torque response's relative error
        s11 = self._qv + qt * g1 * g1
        s22 = self._qw + qt * g2 * g2
        s12 = qt * g1 * g2
        h3 = h * h * h / 3.0
        qd = self._qd
        # slip: x drifts against the rolling odometry, s (x/R) + b (the encoder) unchanged
        qs = (self._slip2 * speed_abs * speed_abs + self._qs_extra) * h
        q01, q23 = s11 * k, s22 * k
        q02, q03, q13 = s12 * h3, s12 * k, s12 * h
        q14, q04, q05 = qd * k * cd, qd * h * h * h / 6.0 * cd, self._slip_b * qs
        self._q_flat[_Q_INDEX] = (
            s11 * h3 + qs, s11 * h, s22 * h3, s22 * h,
            q01, q01, q23, q23, q02, q02, q03, q03, q03, q03, q13, q13,
            qd * h, q14, q14, q04, q04, q05, q05,
            self._qb0 * h + self._slip_b * self._slip_b * qs,
        )  # fmt: skip
        F, Q = self.F, self.Q
        if h != self._hc:  # the loop's step is fixed: exp() once, not per tick
            self._hc = h
            fc = math.exp(-h / self._tau_c)
            self._fc = fc
            F[IC, IC], Q[IC, IC] = fc, self._var_c * (1.0 - fc * fc)
