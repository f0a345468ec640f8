"""Measurement models (all linear, ``z = H s + v``, ``v ~ N(0, R)``) and input validation.

With ``s = [x, xd, phi, phid, d, b, c]``, mounting sign ``s_e`` and shell radius ``R``::

    encoder  angle  z = s_e (x / R + phi) + b     rate  z = s_e (xd / R + phid)
    IMU      pitch  z = phi + c                    rate  z = phid
    RTK      x      z = x                          speed z = xd  (signed, forward axis)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .estimate import IB, IC, IPHI, IPHID, IX, IXD, STATE_DIM
from .params import EstimatorParams

Rows = tuple[tuple[tuple[int, float], ...], ...]
"""Sparse rows of ``H``: per row ``((column, coefficient), ...)``."""

MAX_ABS_INPUT = 1.0e9
"""Measurement values beyond this magnitude (m, rad, m/s, rad/s) are refused as implausible."""
PITCH_MAX_RAD = math.pi
"""An IMU pitch beyond this is no angle the sensor reports."""
RATE_MAX_RAD_S = 35.0
"""The widest MTi gyroscope range, 2000 deg/s: an IMU rate beyond it is corrupt (a reset from
one would put a pendulum rate of any size into the state)."""
ACCEL_MAX_M_S2 = 200.0
"""The MTi accelerometer's range, 20 g (D1's lip gives 60-70 m/s^2)."""
ENCODER_RATE_MAX_RAD_S = 2000.0
"""Beyond any motor speed (19,000 rpm; 8 m/s is 40 rad/s of the shell)."""
STATE_MAX_ABS = 1.0e6
"""A state component beyond this (m, m/s, rad, rad/s...) is a blown-up filter, not a robot."""


def valid(*values: float, limit: float = MAX_ABS_INPUT) -> bool:
    """All finite and plausible (``|v| <= limit``; False for NaN)."""
    for v in values:  # noqa: SIM110 - a loop is 3x faster than all(generator): every sample
        if not -limit <= v <= limit:
            return False
    return True


def inv_small(S: np.ndarray) -> np.ndarray:
    """Inverse of a 1x1 or 2x2 ``S`` in plain floats (``np.linalg.inv`` costs ~10 us); the
    ``inv`` hook of filterpy's KalmanFilter."""
    if S.shape[0] == 1:
        return 1.0 / S
    if S.shape[0] == 2:
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        return np.array([[d / det, -b / det], [-c / det, a / det]])
    return np.linalg.inv(S)


def make_inv_small() -> Callable[[np.ndarray], np.ndarray]:
    """:func:`inv_small` writing 2x2 inverses into one buffer of its own: for a filter's
    ``inv`` hook, whose result (``SI``) is used at once and replaced by the next update. The
    same divisions, without a fresh array per update."""
    out = np.empty((2, 2))

    def inv(S: np.ndarray) -> np.ndarray:
        if S.shape[0] != 2:
            return inv_small(S)
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        out[0, 0] = d / det
        out[0, 1] = -b / det
        out[1, 0] = -c / det
        out[1, 1] = a / det
        return out

    return inv


@dataclass(frozen=True, slots=True, eq=False)
class Measurement:
    """One measurement model: sparse rows (to refer ``z`` to another time cheaply), ``H`` and
    ``R`` for filterpy (``R`` None: given per sample, e.g. the RTK fix's sigma)."""

    rows: Rows
    H: np.ndarray
    R: np.ndarray | None

    @property
    def dof(self) -> int:
        return len(self.rows)


def _measurement(rows: Rows, variances: tuple[float, ...] | None) -> Measurement:
    H = np.zeros((len(rows), STATE_DIM))
    for i, row in enumerate(rows):
        for j, c in row:
            H[i, j] = c
    return Measurement(rows, H, None if variances is None else np.diag(variances))


def measurement_models(p: EstimatorParams) -> dict[str, Measurement]:
    """``encoder``/``encoder_angle`` (with/without rate), ``imu``/``imu_pitch``, ``rtk`` (its
    R per fix) and ``rtk_speed``."""
    s, r = p.encoder_sign, p.robot.radius_m
    enc: Rows = (((IX, s / r), (IPHI, s), (IB, 1.0)), ((IXD, s / r), (IPHID, s)))
    imu: Rows = (((IPHI, 1.0), (IC, 1.0)), ((IPHID, 1.0),))
    ea, er = p.encoder_angle_sigma_rad**2, p.encoder_rate_sigma_rad_s**2
    ip, ir = p.imu_pitch_sigma_rad**2, p.imu_rate_sigma_rad_s**2
    return {
        "encoder": _measurement(enc, (ea, er)),
        "encoder_angle": _measurement(enc[:1], (ea,)),
        "imu": _measurement(imu, (ip, ir)),
        "imu_pitch": _measurement(imu[:1], (ip,)),
        "rtk": _measurement((((IX, 1.0),),), None),
        "rtk_speed": _measurement((((IXD, 1.0),),), (p.rtk_speed_sigma_m_s**2,)),
    }

