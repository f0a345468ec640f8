"""The estimator's numerical core in two implementations of one interface (``EKF_IMPL``).

:class:`FilterpyCore` (0) is the reference definition: filterpy's ``KalmanFilter`` holds the
mean and covariance and every measurement goes through its ``update`` (Joseph form); the
process model is :class:`.process.ProcessModel` in Python. :class:`CompiledCore` (1) runs the
same equations in :mod:`.ekf_kernel` on arrays it owns (no allocation per tick), within 1e-9
of the reference (tests/unit/estimation/test_ekf_kernel.py). The gating decisions, resets,
lockouts and history stay in :class:`~.kalman.PlanarEstimator`, shared by both.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from filterpy.kalman import KalmanFilter

from onboard import model_kernel

from . import ekf_kernel
from . import measurements as bounds
from .estimate import STATE_DIM
from .measurements import make_inv_small
from .params import EstimatorParams
from .process import ProcessModel

ACCEPTED, REJECTED, INVALID = ekf_kernel.ACCEPTED, ekf_kernel.REJECTED, ekf_kernel.INVALID
FILTERPY, COMPILED = 0, 1
"""``EKF_IMPL`` values."""


class FilterCore(Protocol):
    """Mean and covariance with the predict and the gated update (shared interface)."""

    process: ProcessModel

    @property
    def covariance(self) -> np.ndarray:
        """``P`` (the core's own array: copy before changing it)."""
        ...

    def set(self, xs: list[float], P: np.ndarray | None = None) -> None:
        """Replace the mean (and the covariance, when given)."""

    def set_disturbed(self, disturbed: bool) -> None:
        """The process noises of broken (True) or rolling contact."""

    def refresh_jacobian(self) -> None:
        """Recompute the process model's Jacobian at the next step."""

    def predict(
        self, xs: list[float], tau: float, h: float, n: int, accel: float | None
    ) -> tuple[list[float], list[float]] | None:
        """``n`` steps of ``h``: ``(mean, its derivative)``, None for a blown-up state."""

    def fuse(
        self, H: np.ndarray, R: np.ndarray, z0: float, z1: float | None, gate: float
    ) -> tuple[int, float, list[float]]:
        """Gated update: ``(ACCEPTED | REJECTED | INVALID, NIS, mean)``; only an accepted one
        changes the filter."""

    def symmetrise(self) -> None:
        """``P = (P + P') / 2``."""


def make_core(params: EstimatorParams) -> FilterCore:
    """The core ``params.ekf_impl`` selects (filterpy when numba is not there)."""
    if int(params.ekf_impl) == COMPILED and model_kernel.available():
        return CompiledCore(params)
    return FilterpyCore(params)


class FilterpyCore:
    """The reference: filterpy's ``KalmanFilter`` and the Python process model."""

    def __init__(self, params: EstimatorParams) -> None:
        self.process = ProcessModel(params)
        self._kf = KalmanFilter(dim_x=STATE_DIM, dim_z=2)
        self._kf.inv = make_inv_small()
        self._fp = np.empty((STATE_DIM, STATE_DIM))  # F P, reused by every prediction
        self._x_col = np.zeros((STATE_DIM, 1))  # the predicted mean as filterpy's column
        self._z2 = np.empty((2, 1))  # a 2-dof measurement as filterpy's column

    @property
    def covariance(self) -> np.ndarray:
        return self._kf.P

    def set(self, xs: list[float], P: np.ndarray | None = None) -> None:
        self._kf.x = np.array(xs).reshape(STATE_DIM, 1)
        if P is not None:
            self._kf.P = P

    def set_disturbed(self, disturbed: bool) -> None:
        self.process.set_disturbed(disturbed)

    def refresh_jacobian(self) -> None:
        self.process.refresh_jacobian()

    def predict(
        self, xs: list[float], tau: float, h: float, n: int, accel: float | None
    ) -> tuple[list[float], list[float]] | None:
        kf, proc = self._kf, self.process
        xdot: list[float] = []
        F, FT, Q, FP, dot = proc.F, proc.FT, proc.Q, self._fp, np.dot
        P = kf.P
        try:
            for _ in range(n):
                xs, xdot = proc.step(xs, tau, h, accel)
                # P = F P F' + Q, as filterpy's predict computes it (same products in the same
                # order: bit-identical) without its per-call checks, the discarded F x and copies
                P = dot(dot(F, P, out=FP), FT)
                P += Q
        except (OverflowError, ValueError):  # math on a blown-up state: sin(inf), huge**2
            return None
        if not bounds.valid(*xs, limit=bounds.STATE_MAX_ABS):
            return None
        x = self._x_col
        x[:, 0] = xs  # the mean is the model's
        kf.x = kf.x_prior = x
        kf.P = kf.P_prior = P
        return xs, xdot

    def fuse(
        self, H: np.ndarray, R: np.ndarray, z0: float, z1: float | None, gate: float
    ) -> tuple[int, float, list[float]]:
        kf = self._kf
        x0, P0 = kf.x, kf.P  # filterpy rebinds x and P: keeping them is the rollback
        # R through the filter's attribute: update(z, None, H) takes self.R without the
        # np.isscalar(R) test an explicit R costs (same arithmetic)
        kf.R = R
        if z1 is None:
            kf.update(z0, None, H)
            y = float(kf.y[0, 0])
            nis = y * y * float(kf.SI[0, 0])
        else:
            z2 = self._z2  # filterpy copies z (deepcopy) and never keeps this buffer
            z2[0, 0], z2[1, 0] = z0, z1
            kf.update(z2, None, H)
            (y0,), (y1,) = kf.y.tolist()
            (a, b), (c, d) = kf.SI.tolist()
            nis = y0 * (a * y0 + b * y1) + y1 * (c * y0 + d * y1)
        new = kf.x.ravel().tolist()
        finite = math.isfinite(sum(new) + sum(kf.P.diagonal().tolist()))
        if not (nis <= gate and finite):  # a NaN nis fails too
            kf.x, kf.P = x0, P0
            return (REJECTED if finite and math.isfinite(nis) else INVALID), nis, new
        return ACCEPTED, nis, new

    def symmetrise(self) -> None:
        kf = self._kf
        kf.P = 0.5 * (kf.P + kf.P.T)


class CompiledCore:
    """:mod:`.ekf_kernel` on preallocated arrays: the mean, ``P``, ``F``, ``Q`` and scratch."""

    def __init__(self, params: EstimatorParams) -> None:
        self.process = ProcessModel(params)  # its constants, noises and derivative()
        self._x = np.zeros(STATE_DIM)
        self._xdot = np.zeros(STATE_DIM)
        self._P = np.eye(STATE_DIM)
        self._F = np.eye(STATE_DIM)
        self._Q = np.zeros((STATE_DIM, STATE_DIM))
        self._fp = np.empty((STATE_DIM, STATE_DIM))
        self._work = np.empty((4, STATE_DIM, STATE_DIM))
        self._jac = np.zeros(12)
        self._ps = self.process.kernel_state()
        self._model = self.process.model.kernel_constants()
        self._warm_up()

    def _warm_up(self) -> None:
        """Call each kernel once with the argument types of the loop (no state kept), so they
        are loaded from the disk cache, or compiled, before the first tick."""
        x, P = self._x.copy(), self._P.copy()
        ekf_kernel.predict(x, self._xdot.copy(), P, self._F.copy(), self._Q.copy(), self._fp,
                           self._ps.copy(), self._jac.copy(), self._model, 0.0, 0.002, 1, 0.0,
                           False, bounds.STATE_MAX_ABS)  # fmt: skip
        for dof in (1, 2):
            ekf_kernel.fuse(x, P, np.zeros((dof, STATE_DIM)), np.eye(dof), 0.0, 0.0, 1.0,
                            self._work)  # fmt: skip
        ekf_kernel.symmetrise(P)

    @property
    def covariance(self) -> np.ndarray:
        return self._P

    def set(self, xs: list[float], P: np.ndarray | None = None) -> None:
        self._x[:] = xs
        if P is not None:
            self._P[:] = P

    def set_disturbed(self, disturbed: bool) -> None:
        if disturbed != self.process.disturbed:  # every tick: the kernel's copy on a change
            self.process.set_disturbed(disturbed)
            self.process.store_noises(self._ps)

    def refresh_jacobian(self) -> None:
        self._ps[ekf_kernel.P_COUNT] = 0.0

    def predict(
        self, xs: list[float], tau: float, h: float, n: int, accel: float | None
    ) -> tuple[list[float], list[float]] | None:
        x, xdot = self._x, self._xdot
        x[:] = xs  # the estimator's mean is the one to propagate (it holds it as floats)
        ok = ekf_kernel.predict(x, xdot, self._P, self._F, self._Q, self._fp, self._ps,
                                self._jac, self._model, tau, h, n,
                                0.0 if accel is None else accel, accel is not None,
                                bounds.STATE_MAX_ABS)  # fmt: skip
        if not ok:
            return None
        return x.tolist(), xdot.tolist()

    def fuse(
        self, H: np.ndarray, R: np.ndarray, z0: float, z1: float | None, gate: float
    ) -> tuple[int, float, list[float]]:
        result, nis = ekf_kernel.fuse(self._x, self._P, H, R, z0, 0.0 if z1 is None else z1,
                                      gate, self._work)  # fmt: skip
        return result, nis, self._x.tolist()

    def symmetrise(self) -> None:
        ekf_kernel.symmetrise(self._P)
