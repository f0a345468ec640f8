"""The estimator's numerical core compiled with numba: the process model's steps with the
covariance predict, and the gated Joseph-form measurement update, on preallocated arrays.

Transcriptions of :meth:`.process.ProcessModel.step` (with ``_jacobian`` and ``_fill``),
:meth:`onboard.model.NominalModel.dynamics_tuple` and filterpy's ``KalmanFilter.update``
(``y = z - H x``, ``S = H P H' + R``, ``K = P H' S^-1``, ``x += K y``,
``P = (I - K H) P (I - K H)' + K R K'``), operation for operation where the Python form is
scalar (the mean: bit-identical), as plain loops where it is a numpy product (the covariance:
the same sums in another order, within ~1e-15 relative). No ``fastmath``; nothing allocated in
a call. filterpy stays the reference (``EKF_IMPL`` 0; tests/unit/estimation/test_ekf_kernel.py).

Compiled once per change of this file and cached on disk (``cache=True``; numba falls back to
its user-wide cache directory when the package's own is not writable, e.g. an installed wheel).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.model_kernel import dynamics as _dynamics
from onboard.model_kernel import njit as _njit

# the process model's constants and step state (ProcessModel.kernel_state), in this order
(P_COUNT, P_PERIOD, P_QV, P_QW, P_QB0, P_QS_EXTRA, P_HC, P_FC, P_QT, P_QT_REL, P_QD, P_SLIP2,
 P_SLIP_B, P_TAU_C, P_VAR_C) = range(15)  # fmt: skip
N_PROCESS = 15
ACCEPTED, REJECTED, INVALID = 0, 1, 2
"""Results of :func:`fuse`: fused; gated out (finite); non-finite NIS, state or covariance."""
_EPS = 1.0e-6  # the process model's forward-difference step (process._EPS)
_DIM = 7


def _fill(F: np.ndarray, Q: np.ndarray, ps: np.ndarray, j: np.ndarray, tau: float, h: float,
          g1: float, g2: float, speed_abs: float, measured: bool) -> None:
    """``F = I + A h + (A h)^2/2`` and ``Q``: :meth:`ProcessModel._fill` entry for entry."""
    av, bv = j[0] + j[2] * tau, j[1] + j[3] * tau
    ap, bp = j[4] + j[6] * tau, j[5] + j[7] * tau
    aw, bw = j[8] + j[10] * tau, j[9] + j[11] * tau
    cd = 1.0
    if measured:
        av = ap = aw = g1 = cd = 0.0
    k = 0.5 * h * h
    F[0, 1], F[0, 2], F[0, 3], F[0, 4] = h + k * av, k * ap, k * aw, k * cd
    F[1, 1] = 1.0 + h * av + k * (av * av + aw * bv)
    F[1, 2] = h * ap + k * (av * ap + aw * bp)
    F[1, 3] = h * aw + k * (av * aw + ap + aw * bw)
    F[1, 4] = (h + k * av) * cd
    F[2, 1], F[2, 2], F[2, 3] = k * bv, 1.0 + k * bp, h + k * bw
    F[3, 1] = h * bv + k * (bv * av + bw * bv)
    F[3, 2] = h * bp + k * (bv * ap + bw * bp)
    F[3, 3] = 1.0 + h * bw + k * (bv * aw + bp + bw * bw)
    F[3, 4] = k * bv * cd
    qt = ps[P_QT] + ps[P_QT_REL] * tau * tau
    s11 = ps[P_QV] + qt * g1 * g1
    s22 = ps[P_QW] + qt * g2 * g2
    s12 = qt * g1 * g2
    h3 = h * h * h / 3.0
    qd = ps[P_QD]
    qs = (ps[P_SLIP2] * speed_abs * speed_abs + ps[P_QS_EXTRA]) * h
    q01, q23 = s11 * k, s22 * k
    q02, q03, q13 = s12 * h3, s12 * k, s12 * h
    q14, q04, q05 = qd * k * cd, qd * h * h * h / 6.0 * cd, ps[P_SLIP_B] * qs
    Q[0, 0], Q[1, 1], Q[2, 2], Q[3, 3] = s11 * h3 + qs, s11 * h, s22 * h3, s22 * h
    Q[0, 1] = Q[1, 0] = q01
    Q[2, 3] = Q[3, 2] = q23
    Q[0, 2] = Q[2, 0] = q02
    Q[0, 3] = Q[3, 0] = Q[1, 2] = Q[2, 1] = q03
    Q[1, 3] = Q[3, 1] = q13
    Q[4, 4] = qd * h
    Q[1, 4] = Q[4, 1] = q14
    Q[0, 4] = Q[4, 0] = q04
    Q[0, 5] = Q[5, 0] = q05
    Q[5, 5] = ps[P_QB0] * h + ps[P_SLIP_B] * ps[P_SLIP_B] * qs
    if h != ps[P_HC]:
        ps[P_HC] = h
        fc = math.exp(-h / ps[P_TAU_C])
        ps[P_FC] = fc
        F[6, 6], Q[6, 6] = fc, ps[P_VAR_C] * (1.0 - fc * fc)


def _product(A: np.ndarray, B: np.ndarray, out: np.ndarray, transposed: bool = False,
             columns: int = _DIM) -> None:
    """``out = A B`` or, ``transposed``, ``A B'`` (``A`` state-sized; the first ``columns``
    columns of ``out``, i.e. rows of ``B`` when transposed)."""
    for i in range(_DIM):
        for k in range(columns):
            acc = 0.0
            for m in range(_DIM):
                acc += A[i, m] * (B[k, m] if transposed else B[m, k])
            out[i, k] = acc


def predict(x: np.ndarray, xdot: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray,
            FP: np.ndarray, ps: np.ndarray, jac: np.ndarray, model: np.ndarray, tau: float,
            h: float, n: int, accel: float, measured: bool, state_max_abs: float) -> bool:
    """``n`` steps of ``h`` holding ``tau`` (``accel``: the measured forward acceleration when
    ``measured``): the mean as :meth:`ProcessModel.step`, ``P = F P F' + Q`` per step, in
    place. False (``x`` then undefined) when the state is non-finite or beyond
    ``state_max_abs``."""
    for _ in range(n):
        xv, v, phi, w, d, b, c = x[0], x[1], x[2], x[3], x[4], x[5], x[6]
        f1, f2, g1, g2 = _dynamics(model, v, phi, w)
        a = accel if measured else f1 + g1 * tau + d
        al = f2 + g2 * tau
        if ps[P_COUNT] == 0.0:
            for i in range(3):
                dv = _EPS if i == 0 else 0.0
                dp = _EPS if i == 1 else 0.0
                dw = _EPS if i == 2 else 0.0
                pf1, pf2, pg1, pg2 = _dynamics(model, v + dv, phi + dp, w + dw)
                jac[4 * i] = (pf1 - f1) / _EPS
                jac[4 * i + 1] = (pf2 - f2) / _EPS
                jac[4 * i + 2] = (pg1 - g1) / _EPS
                jac[4 * i + 3] = (pg2 - g2) / _EPS
        ps[P_COUNT] = (ps[P_COUNT] + 1.0) % ps[P_PERIOD]
        _fill(F, Q, ps, jac, tau, h, g1, g2, abs(v), measured)
        hh = 0.5 * h * h
        v1 = v + a * h
        w1 = w + al * h
        fc = ps[P_FC]
        x[0], x[1], x[2], x[3], x[4], x[5], x[6] = (xv + v * h + a * hh, v1,
                                                    phi + w * h + al * hh, w1, d, b, c * fc)
        xdot[0], xdot[1], xdot[2], xdot[3] = v1, a, w1, al
        xdot[4], xdot[5], xdot[6] = 0.0, 0.0, -c / ps[P_TAU_C]
        _product(F, P, FP)  # P = (F P) F' + Q
        _product(FP, F, P, True)
        for i in range(_DIM):
            for k in range(_DIM):
                P[i, k] += Q[i, k]
    for i in range(_DIM):  # noqa: SIM110 - a plain loop compiles; all(generator) costs more
        if not -state_max_abs <= x[i] <= state_max_abs:
            return False
    return True


def fuse(x: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray, z0: float, z1: float,
         gate: float, work: np.ndarray) -> tuple[int, float]:
    """Gate ``z`` (``H``'s rows: 1 or 2) at ``NIS = y' S^-1 y <= gate`` and, when it passes
    with a finite result, apply filterpy's update to ``x`` and ``P`` in place. ``work``:
    ``(4, 7, 7)`` scratch. Returns ``(ACCEPTED | REJECTED | INVALID, NIS)``."""
    dof = H.shape[0]
    K, A, B, Pn = work[0], work[1], work[2], work[3]  # K uses two columns
    hx0 = 0.0
    hx1 = 0.0
    for m in range(_DIM):
        hx0 += H[0, m] * x[m]
        if dof == 2:
            hx1 += H[1, m] * x[m]
    y0 = z0 - hx0
    y1 = z1 - hx1
    _product(P, H, A, True, dof)  # P H' into A's first columns
    s00 = 0.0
    for m in range(_DIM):
        s00 += H[0, m] * A[m, 0]
    s00 += R[0, 0]
    if dof == 1:
        if s00 == 0.0:  # filterpy's 1 / S is inf there, its update non-finite: refused
            return INVALID, math.inf
        i00 = 1.0 / s00
        nis = y0 * y0 * i00
        for i in range(_DIM):
            K[i, 0] = A[i, 0] * i00
    else:
        s01 = s10 = s11 = 0.0
        for m in range(_DIM):
            s01 += H[0, m] * A[m, 1]
            s10 += H[1, m] * A[m, 0]
            s11 += H[1, m] * A[m, 1]
        s01, s10, s11 = s01 + R[0, 1], s10 + R[1, 0], s11 + R[1, 1]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        nis = y0 * (i00 * y0 + i01 * y1) + y1 * (i10 * y0 + i11 * y1)
        for i in range(_DIM):
            K[i, 0] = A[i, 0] * i00 + A[i, 1] * i10
            K[i, 1] = A[i, 0] * i01 + A[i, 1] * i11
    for i in range(_DIM):  # A = I - K H
        for k in range(_DIM):
            acc = K[i, 0] * H[0, k]
            if dof == 2:
                acc += K[i, 1] * H[1, k]
            A[i, k] = (1.0 if i == k else 0.0) - acc
    _product(A, P, B)
    _product(B, A, Pn, True)  # Pn = (A P) A' + K R K'
    total = 0.0
    for i in range(_DIM):
        for k in range(_DIM):
            kr0 = K[i, 0] * R[0, 0]
            krk = kr0 * K[k, 0]
            if dof == 2:
                kr0 += K[i, 1] * R[1, 0]
                kr1 = K[i, 0] * R[0, 1] + K[i, 1] * R[1, 1]
                krk = kr0 * K[k, 0] + kr1 * K[k, 1]
            Pn[i, k] += krk
        total += Pn[i, i] + x[i] + K[i, 0] * y0 + (K[i, 1] * y1 if dof == 2 else 0.0)
    if not math.isfinite(total) or not math.isfinite(nis):
        return INVALID, nis
    if not nis <= gate:
        return REJECTED, nis
    for i in range(_DIM):
        x[i] += K[i, 0] * y0 + (K[i, 1] * y1 if dof == 2 else 0.0)
        for k in range(_DIM):
            P[i, k] = Pn[i, k]
    return ACCEPTED, nis


def symmetrise(P: np.ndarray) -> None:
    """``P = (P + P') / 2`` in place."""
    for i in range(_DIM):
        for k in range(i + 1, _DIM):
            mean = 0.5 * (P[i, k] + P[k, i])
            P[i, k] = P[k, i] = mean


if _njit is not None:
    _product = _njit(cache=True, nogil=True)(_product)
    _fill = _njit(cache=True, nogil=True)(_fill)
    predict = _njit(cache=True, nogil=True)(predict)
    fuse = _njit(cache=True, nogil=True)(fuse)
    symmetrise = _njit(cache=True, nogil=True)(symmetrise)
