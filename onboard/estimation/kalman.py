"""Planar state estimator: an EKF (filterpy, or its compiled transcription) fusing drive
encoder, IMU and RTK at their own rates.

State ``s = [x, xd, phi, phid, d, b]`` (:mod:`.estimate`), process model with the torque
command as input (:mod:`.process`), linear measurement models (:mod:`.measurements`). The
encoder offset ``b`` is calibrated at the first encoder sample so that ``theta = x / R`` and
then tracked: without it the encoder (0.15 mrad, i.e. 0.03 mm of position at 500 Hz) would pin
``x`` to the first fix's error for ever and no RTK fix could correct it; with it, the encoder
carries the relative motion and RTK the absolute position.

Timing: every measurement carries its own time ``t_m``. Its innovation is taken against the
estimate at ``t_m``: by first-order extrapolation ``s(t_m) = s - (t - t_m) s'`` when fresh
(``t - t_m <= fresh_window_s``: encoder, IMU), from the state history otherwise (RTK, 25 ms
old). The correction is applied NOW with the current covariance ("past innovation, present
covariance": filterpy's update with ``z + H (s_now - s(t_m))``). That is exact when the error
dynamics over the latency are the identity, which they nearly are for position over 25 ms
(``x`` error <- ``xd`` error x 25 ms, with ``xd`` known to ~1 mm/s); PX4/EKF3's delayed fusion
horizon with an output predictor would replay the model 12 steps per tick, too costly here.
The same correction is added to the history, so a later fix is not compared against an
estimate that misses it.

Gating: ``NIS = y' S^-1 y <= chi2.ppf(p, dof)`` per sensor, else the state is left untouched.
Position resets (:mod:`.resets`): ``x`` from the fix, its covariance to the fix's, the ``d``
covariance to its initial value, and the encoder offset re-anchored so odometry is continuous.
No lockout (:mod:`.lockout`): an IMU rejected without interruption for ``imu_reset_s`` resets
``phi, phid`` from it; an encoder for ``encoder_reset_s`` re-anchors ``b``. Broken contact
(:mod:`.contact`): while the IMU's specific force says impact or flight, the process noise is
inflated, the IMU's forward acceleration drives ``xd``, the IMU gate is widened and the encoder
is fused by angle only (its rate assumes rolling).
"""

from __future__ import annotations

import math

import numpy as np

from . import measurements as bounds
from .contact import ContactMonitor
from .delay import StateHistory
from .estimate import (
    IB,
    IC,
    ID,
    IPHI,
    IPHID,
    IX,
    IXD,
    STATE_DIM,
    Estimate,
    EstimatorHealth,
    Fusion,
    SensorStats,
)
from .filter_core import ACCEPTED, REJECTED, make_core
from .gating import InnovationMonitor
from .lockout import RejectionTimer
from .measurements import Measurement, measurement_models, valid
from .params import EstimatorParams
from .resets import RtkSupervisor

SENSORS = ("encoder", "imu", "rtk", "rtk_speed")
_SYMMETRISE_EVERY = 512
# module names for the results: a 3.11 Enum member read from its class costs ~0.15 us
_ACCEPTED, _REJECTED, _IGNORED, _RESET = (Fusion.ACCEPTED, Fusion.REJECTED, Fusion.IGNORED,
                                          Fusion.RESET)


class PlanarEstimator:
    """Multi-rate EKF for the planar state of a pendulum-driven sphere (pure: no I/O, no clock).

    Per loop tick: ``predict(t, torque)`` then any ``update_*`` whose samples arrived, then
    ``estimate()``. Times are seconds on the loop's clock; measurements carry their own time.
    """

    def __init__(self, params: EstimatorParams | None = None) -> None:
        p = self.params = params or EstimatorParams()
        self._core = make_core(p)  # EKF_IMPL: filterpy (the reference) or compiled
        self._process = self._core.process
        self._history = StateHistory(p.history_samples, STATE_DIM)
        self._models = measurement_models(p)
        self._radius_m = p.robot.radius_m
        # variance limits of the health flags: diverged (xd, phi), ready (x, xd, phi, d)
        self._variance_limits = (
            p.diverged_sigma_xd_m_s**2, p.diverged_sigma_phi_rad**2, p.ready_sigma_x_m**2,
            p.ready_sigma_xd_m_s**2, p.ready_sigma_phi_rad**2, p.ready_sigma_d_m_s2**2,
        )  # fmt: skip
        self.state_resets = 0
        """Times the state blew up (corrupt inputs) and the filter started again; never cleared."""
        self.position_shift_m = 0.0
        """Sum of the position resets' jumps of ``x`` (m), never cleared: a change between two
        ticks is a reset the modes' references must follow (ArduPilot's EKF reset handling)."""
        self.reset()

    # --- lifecycle ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything; wait for the first IMU and RTK samples to initialise."""
        p = self.params
        self._cached: Estimate | None = None
        self._t: float | None = None
        self._tau = 0.0
        self._initialised = False
        self._calibrated = False
        self._xs = [0.0] * STATE_DIM
        self._xdot = [0.0] * STATE_DIM
        self._pending_imu: tuple[float, float, float | None] | None = None
        self._pending_rtk: tuple[float, float, float | None, float] | None = None
        self._history.clear()
        self._core.refresh_jacobian()
        probs = (p.encoder_gate_prob, p.imu_gate_prob, p.rtk_gate_prob, p.rtk_gate_prob)
        self._mon = {
            name: InnovationMonitor(prob, p.nis_recent_samples, p.nis_cap_factor)
            for name, prob in zip(SENSORS, probs, strict=True)
        }
        self._last: dict[str, float | None] = {"encoder": None, "imu": None, "rtk": None}
        self._rtk = RtkSupervisor(p.rtk_outage_reset_s, p.rtk_jump_reset_s)
        self._contact = ContactMonitor(p.disturbed_specific_force_m_s2, p.disturbed_hold_s)
        self._accel = (-math.inf, 0.0)  # (time, forward acceleration) of the last IMU sample
        self._core.set_disturbed(False)
        self._timers = {
            "encoder": RejectionTimer(p.encoder_reset_s),
            "imu": RejectionTimer(p.imu_reset_s),
            "rtk": RejectionTimer(p.rtk_jump_reset_s),  # the supervisor resets; seen times only
        }
        bounds = {"encoder": p.encoder_lockout_s, "imu": p.imu_lockout_s, "rtk": p.rtk_lockout_s}
        self._lockout_bounds = [(name, timer, bounds[name]) for name, timer in self._timers.items()]
        self._invalid_inputs = 0
        self._predicts = 0

    @property
    def time_s(self) -> float | None:
        """Filter time (last prediction), None before the first."""
        return self._t

    @property
    def invalid_inputs(self) -> int:
        """Non-finite or backward ``predict`` times, non-finite torques, loop stalls."""
        return self._invalid_inputs

    # --- prediction --------------------------------------------------------------------------
    def predict(self, t_s: float, torque_nm: float) -> None:
        """Propagate to ``t_s`` with ``torque_nm`` held since the previous call (the command
        written last tick), clamped to the motor's limit. A NaN torque is replaced by the last
        valid one; a non-finite or backward time is skipped; both are counted."""
        t_s, torque_nm = float(t_s), float(torque_nm)  # numpy scalars would slow all below
        self._cached = None
        p = self.params
        if not math.isfinite(torque_nm):
            self._invalid_inputs += 1
            torque_nm = self._tau
        limit = p.robot.torque_limit_nm
        torque_nm = limit if torque_nm > limit else (-limit if torque_nm < -limit else torque_nm)
        if not math.isfinite(t_s):
            self._invalid_inputs += 1
            return
        self._tau = torque_nm
        self._core.set_disturbed(self._contact.disturbed(t_s))
        if self._t is None or not self._initialised:
            if self._t is None or t_s > self._t:
                self._t = t_s
            return
        dt = t_s - self._t
        if dt <= 0.0:
            self._invalid_inputs += dt < 0.0
            return
        self._history.push(self._t, self._xs)
        if dt > p.max_predict_gap_s:
            self._invalid_inputs += 1
            dt = p.max_predict_gap_s
        accel = None  # while disturbed, a fresh measured forward acceleration drives xd
        if self._process.disturbed and t_s - self._accel[0] <= p.accel_fresh_s:
            accel = self._accel[1]
        n = 1 if dt <= p.max_predict_step_s else math.ceil(dt / p.max_predict_step_s)
        h = dt / n
        predicted = self._core.predict(self._xs, torque_nm, h, n, accel)
        if predicted is None:  # a state no robot has (non-finite, beyond STATE_MAX_ABS)
            self._blowup(t_s)
            return
        self._xs, self._xdot = predicted
        self._t = t_s
        self._predicts += 1
        if self._predicts % _SYMMETRISE_EVERY == 0:
            self._core.symmetrise()

    def _blowup(self, t_s: float) -> None:
        """A state no robot has (non-finite or beyond ``STATE_MAX_ABS``): start again from the
        next samples (not ready, so the vehicle's failsafes act), counted in ``state_resets``."""
        self.state_resets += 1
        shift = self.position_shift_m
        self.reset()
        self.position_shift_m = shift
        self._t = t_s

    # --- measurements ------------------------------------------------------------------------
    def update_encoder(
        self, measured_at_s: float, angle_rad: float, rate_rad_s: float | None = None
    ) -> Fusion:
        """Fuse the drive encoder: relative angle ``theta + phi`` (multi-turn, rad, mounting
        sign and offset included) and optionally its rate (rad/s)."""
        self._cached = None
        mon = self._mon["encoder"]
        t_m, angle = float(measured_at_s), float(angle_rad)
        rate = None if rate_rad_s is None else float(rate_rad_s)
        if not (math.isfinite(t_m) and valid(angle)
                and (rate is None or valid(rate, limit=bounds.ENCODER_RATE_MAX_RAD_S))):
            mon.invalid += 1
            return Fusion.INVALID
        if not self._initialised:
            mon.ignored += 1
            return _IGNORED
        if not self._calibrated:
            past = self._state_at(t_m)
            if past is None:
                mon.ignored += 1
                return _IGNORED
            s, r, xs = self.params.encoder_sign, self._radius_m, self._xs
            # the reading referred to now: plus the motion s (dx/R + dphi) since it was taken
            self._anchor_offset(angle + s * ((xs[IX] - past[IX]) / r + xs[IPHI] - past[IPHI]))
            self._last["encoder"] = t_m
            return _RESET
        timer = self._timers["encoder"]
        R = None  # the models' own, unless the time stamp's jitter adds rate x jitter
        jitter = self.params.encoder_time_jitter_s
        if jitter > 0.0 and rate is not None:
            R = self._encoder_r(rate * jitter, self._process.disturbed)
        if rate is None or self._process.disturbed:  # the rate assumes rolling
            res = self._fuse(mon, self._models["encoder_angle"], t_m, angle, R=R)
        else:
            res = self._fuse(mon, self._models["encoder"], t_m, angle, rate, R=R)
        if res is not _IGNORED:  # gated (a sample too old for the history is late)
            timer.seen(t_m)
        if res is _REJECTED and timer.rejected(t_m):
            res = self._reset_from_encoder(t_m, angle)
        if res is _ACCEPTED or res is _RESET:
            timer.accepted()
            self._last["encoder"] = t_m
        return res

    def update_imu(
        self, measured_at_s: float, pitch_rad: float, rate_rad_s: float | None = None,
        specific_force_m_s2: float | None = None, forward_accel_m_s2: float | None = None,
    ) -> Fusion:  # fmt: skip
        """Fuse IMU pitch (= ``phi``, rad) and optionally the pitch rate (= ``phid``, rad/s);
        the specific force's magnitude (m/s^2), if given, tells impacts and flight, and the
        forward acceleration of the shell (m/s^2) then drives ``xd``."""
        self._cached = None
        mon = self._mon["imu"]
        t_m, pitch = float(measured_at_s), float(pitch_rad)
        rate = None if rate_rad_s is None else float(rate_rad_s)
        if not (math.isfinite(t_m) and valid(pitch, limit=bounds.PITCH_MAX_RAD)
                and (rate is None or valid(rate, limit=bounds.RATE_MAX_RAD_S))):
            mon.invalid += 1
            return Fusion.INVALID
        acc_max = bounds.ACCEL_MAX_M_S2
        if specific_force_m_s2 is not None and valid(float(specific_force_m_s2), limit=acc_max):
            self._contact.observe(t_m, float(specific_force_m_s2))
        if forward_accel_m_s2 is not None and valid(float(forward_accel_m_s2), limit=acc_max):
            self._accel = (t_m, float(forward_accel_m_s2))
        if not self._initialised:
            self._pending_imu = (t_m, pitch, rate)
            return self._try_initialise()
        timer = self._timers["imu"]
        # an impact changes phid faster than any process noise predicts: the direct
        # measurement of phi and phid is trusted through it (a wider gate while disturbed)
        scale = self.params.disturbed_imu_gate_scale if self._process.disturbed else 1.0
        if rate is None:
            res = self._fuse(mon, self._models["imu_pitch"], t_m, pitch, gate_scale=scale)
        else:
            res = self._fuse(mon, self._models["imu"], t_m, pitch, rate, gate_scale=scale)
        if res is not _IGNORED:  # gated (a sample too old for the history is late)
            timer.seen(t_m)
        if res is _REJECTED and timer.rejected(t_m):
            res = self._reset_from_imu(t_m, pitch, rate)
        if res is _ACCEPTED or res is _RESET:
            timer.accepted()
            self._last["imu"] = t_m
        return res

    def update_rtk(
        self, measured_at_s: float, x_m: float, speed_m_s: float | None, sigma_m: float
    ) -> Fusion:
        """Fuse an RTK fix taken at ``measured_at_s``: position along the forward axis (m,
        local frame), optional SIGNED forward speed (m/s) and the fix's 1-sigma (m).

        Returns the position's result (``RESET`` for a reacquisition or a declared jump); the
        speed is gated and counted on its own (``stats()["rtk_speed"]``)."""
        self._cached = None
        p = self.params
        mon = self._mon["rtk"]
        t_m, x, sigma = float(measured_at_s), float(x_m), float(sigma_m)
        speed = None if speed_m_s is None else float(speed_m_s)
        ok = math.isfinite(t_m) and valid(x) and (speed is None or valid(speed))
        if not (ok and 0.0 < sigma <= p.rtk_max_sigma_m):
            mon.invalid += 1
            return Fusion.INVALID
        sigma = max(sigma, p.rtk_sigma_floor_m)
        if not self._initialised:
            self._pending_rtk = (t_m, x, speed, sigma)
            return self._try_initialise()
        good = sigma <= p.rtk_good_sigma_m
        sup = self._rtk
        if sup.reacquired(t_m, good):
            res = self._reset_position(t_m, x, sigma)
            sup.reacquire_resets += res is _RESET
        else:
            R = np.array([[sigma * sigma]])  # 20 Hz: not per tick
            res = self._fuse(mon, self._models["rtk"], t_m, x, R=R)
            if res is _REJECTED and sup.jumped(t_m, good):
                res = self._reset_position(t_m, x, sigma)
                sup.jump_resets += res is _RESET
        if res is not _IGNORED:
            self._timers["rtk"].seen(t_m)
        if res is _ACCEPTED or res is _RESET:
            sup.fused()
            self._last["rtk"] = t_m
        if speed is not None:
            self._fuse(self._mon["rtk_speed"], self._models["rtk_speed"], t_m, speed)
        return res

    # --- outputs -----------------------------------------------------------------------------
    def estimate(self) -> Estimate:
        """The current estimate (NaN values and infinite sigmas before initialisation).

        Computed once per filter change: every ``predict``/``update_*``/``reset`` invalidates
        it, so the loop, the log and telemetry asking again in one tick cost nothing."""
        cached = self._cached
        if cached is not None:
            return cached
        self._cached = cached = self._compute_estimate()
        return cached

    def _compute_estimate(self) -> Estimate:
        variances = self._core.covariance.diagonal().tolist()
        health = self._health(variances)
        t = math.nan if self._t is None else self._t
        if not self._initialised:
            nan, inf = math.nan, math.inf
            return Estimate(t, nan, nan, nan, nan, nan, (inf,) * 5, nan, inf, health, nan, inf)
        x, v, phi, w, d, b, c = self._xs
        sx, sv, sp, sw, sd, sb, sc = [math.sqrt(q) if q > 0.0 else 0.0 for q in variances]
        return Estimate(t, x, v, phi, w, d, (sx, sv, sp, sw, sd), b, sb, health, c, sc)

    def mean_and_covariance(self) -> tuple[list[float], np.ndarray]:
        """Copies of the state ``s`` (:mod:`.estimate`'s order) and its covariance ``P``."""
        return list(self._xs), self._core.covariance.copy()

    def health(self) -> EstimatorHealth:
        """Flags and counters now (see :class:`EstimatorHealth`)."""
        return self.estimate().health

    def stats(self) -> dict[str, SensorStats]:
        """Per-stream counters and NIS statistics: encoder, imu, rtk (position), rtk_speed."""
        return {name: mon.stats() for name, mon in self._mon.items()}

    # --- internals ---------------------------------------------------------------------------
    def _health(self, var: list[float]) -> EstimatorHealth:
        p, last, sup = self.params, self._last, self._rtk
        t = math.nan if self._t is None else self._t
        enc, imu, rtk = last["encoder"], last["imu"], last["rtk"]
        init = self._initialised
        div_xd, div_phi, ready_x, ready_xd, ready_phi, ready_d = self._variance_limits
        finite = math.isfinite(sum(self._xs) + sum(var)) and min(var) >= 0.0
        diverged = init and (not finite or var[IXD] > div_xd or var[IPHI] > div_phi)
        inconsistent = init and (
            self._mon["imu"].recent_per_dof() > p.diverged_nis_per_dof
            or self._mon["encoder"].recent_per_dof() > p.diverged_nis_per_dof
        )
        rtk_ok = init and rtk is not None and t - rtk <= p.rtk_timeout_s

        imu_ok = init and imu is not None and t - imu <= p.imu_timeout_s
        encoder_ok = init and enc is not None and t - enc <= p.encoder_timeout_s
        rejecting_s = sup.rejecting_s(t) if self._t is not None else 0.0
        timers = self._timers
        lockout = ""
        if init:  # unaccepted_s() > bound, inline (the bounds are > 0): the common no lockout
            locked = [name for name, timer, bound in self._lockout_bounds
                      if (seen := timer.last_seen_s) is not None
                      and (ok := last[name]) is not None and seen - ok > bound]  # fmt: skip
            lockout = ",".join(locked) if locked else ""
        ready = (
            init and self._calibrated and not diverged and not inconsistent and not lockout
            and var[IX] < ready_x and var[IXD] < ready_xd and var[IPHI] < ready_phi
            and var[ID] < ready_d
        )  # fmt: skip
        return EstimatorHealth(  # positional, in field order (keywords cost ~1 us more)
            init, self._calibrated, ready, rtk_ok, imu_ok, encoder_ok, init and not rtk_ok,
            diverged, inconsistent, enc, imu, rtk, rejecting_s, sup.reacquire_resets,
            sup.jump_resets, self._process.disturbed, lockout, timers["imu"].resets,
            timers["encoder"].resets, self._contact.events,
        )  # fmt: skip

    def _state_at(self, t_m: float) -> list[float] | None:
        """The estimate at ``t_m``: extrapolated when fresh, from the history when older, None
        when from the future or older than the history."""
        t = self._t if self._t is not None else t_m
        age = t - t_m
        p = self.params
        if age < -p.max_future_s:
            return None
        if age <= p.fresh_window_s:
            return [a - age * q for a, q in zip(self._xs, self._xdot, strict=True)]
        return self._history.at(t_m, t, self._xs)

    def _fuse(
        self, mon: InnovationMonitor, model: Measurement, t_m: float, z0: float,
        z1: float | None = None, R: np.ndarray | None = None, gate_scale: float = 1.0,
    ) -> Fusion:  # fmt: skip
        """Gate ``z = (z0[, z1])`` (taken at ``t_m``; ``z1`` for a 2-dof ``model``) at
        ``gate_scale`` times the chi-square bound and fuse it with the core's update."""
        p = self.params
        t = self._t if self._t is not None else t_m
        age = t - t_m
        xs = self._xs
        if age < -p.max_future_s:
            mon.ignored += 1
            return _IGNORED
        delayed = age > p.fresh_window_s
        if delayed:
            past = self._history.at(t_m, t, xs)
            if past is None:
                mon.ignored += 1
                return _IGNORED
            dx = [a - b for a, b in zip(xs, past, strict=True)]
        else:
            dx = [age * q for q in self._xdot]
        # z + H (s_now - s(t_m)): the innovation against the estimate at t_m, the (at most
        # two) rows unrolled: no per-sample lists
        rows = model.rows
        for j, c in rows[0]:
            z0 += c * dx[j]
        if z1 is not None:
            for j, c in rows[1]:
                z1 += c * dx[j]
        dof = 1 if z1 is None else 2
        noise = model.R if R is None else R
        if noise is None:  # a model whose R comes per sample (RTK) given none: a bug
            raise ValueError("this measurement model needs its R with every sample")
        result, nis, new = self._core.fuse(model.H, noise, z0, z1, mon.gates[dof] * gate_scale)
        if result != ACCEPTED:
            if result == REJECTED:
                mon.record(nis, dof, False)
                return _REJECTED
            mon.invalid += 1
            return Fusion.INVALID
        mon.record(nis, dof, True)
        if delayed:
            self._history.shift([a - b for a, b in zip(new, xs, strict=True)])
        self._xs = new
        return _ACCEPTED

    def _try_initialise(self) -> Fusion:
        """Initialise from the held IMU and RTK samples once both exist (each referred to the
        filter time with its own rate)."""
        if self._pending_imu is None or self._pending_rtk is None:
            return Fusion.HELD
        p = self.params
        t_i, pitch, rate = self._pending_imu
        t_r, x_m, speed, sigma = self._pending_rtk
        t0 = self._t if self._t is not None else max(t_i, t_r)
        w = 0.0 if rate is None else rate
        v = 0.0 if speed is None else speed
        sv = p.init_sigma_xd_m_s if speed is None else p.rtk_speed_sigma_m_s
        sw = p.init_sigma_phid_rad_s if rate is None else p.imu_rate_sigma_rad_s
        lag = max(0.0, t0 - t_r)
        self._xs = [x_m + lag * v, v, pitch + (t0 - t_i) * w, w, 0.0, 0.0, 0.0]
        sc2 = p.imu_pitch_bias_sigma_rad**2  # phi = pitch - c: the pitch error is phi's too
        P = np.diag([sigma**2 + (lag * sv) ** 2, sv**2, p.imu_pitch_sigma_rad**2 + sc2, sw**2,
                     p.init_sigma_d_m_s2**2, 0.0, sc2])  # fmt: skip
        P[IPHI, IC] = P[IC, IPHI] = -sc2
        self._core.set(self._xs, P)
        self._xdot = self._process.derivative(self._xs, self._tau)
        self._t = t0
        self._initialised = True
        self._calibrated = False
        self._rtk.start(t_r)
        self._last["rtk"], self._last["imu"] = t_r, t_i
        self._history.clear()
        self._pending_imu = self._pending_rtk = None
        return _RESET

    def _odometry_reading(self) -> float:
        """The encoder reading the state predicts now: ``s (x/R + phi) + b``."""
        xs = self._xs
        return self.params.encoder_sign * (xs[IX] / self._radius_m + xs[IPHI]) + xs[IB]

    def _anchor_offset(self, reading_rad: float) -> None:
        """Set ``b`` so that the encoder reading (referred to now) equals ``s (x/R + phi) + b``:
        ``b = z - s (x/R + phi)`` with that expression's covariance, ``J = [-s/R, 0, -s, 0, 0,
        0]``: ``P_bb = J P J' + sigma_enc^2``, ``P_b* = J P``."""
        s, r = self.params.encoder_sign, self._radius_m
        xs = self._xs
        xs[IB] = reading_rad - s * (xs[IX] / r + xs[IPHI])
        P = self._core.covariance.copy()
        P[IB, :] = 0.0
        P[:, IB] = 0.0
        J = np.zeros(STATE_DIM)
        J[IX], J[IPHI] = -s / r, -s
        PJ = P @ J
        P[IB, :] = PJ
        P[:, IB] = PJ
        P[IB, IB] = float(J @ PJ) + self.params.encoder_angle_sigma_rad**2
        self._core.set(xs, P)
        self._calibrated = True

    def _reset_position(self, t_m: float, x_m: float, sigma_m: float) -> Fusion:
        """Reset ``x`` to the fix (referred to now through the history), its covariance to the
        fix's (cross terms zero), the ``d`` covariance to its initial value; re-anchor the
        encoder offset so the odometry reading ``s (x/R + phi) + b`` is unchanged."""
        past = self._state_at(t_m)
        if past is None:
            self._mon["rtk"].ignored += 1
            return _IGNORED
        xs = self._xs
        reading = self._odometry_reading()
        new_x = x_m + (xs[IX] - past[IX])
        delta = [0.0] * STATE_DIM
        delta[IX] = new_x - xs[IX]
        self.position_shift_m += delta[IX]
        xs[IX] = new_x
        P = self._core.covariance.copy()
        for i in (IX, ID):
            P[i, :] = 0.0
            P[:, i] = 0.0
        P[IX, IX] = sigma_m * sigma_m
        P[ID, ID] = self.params.init_sigma_d_m_s2**2
        self._core.set(xs, P)
        if self._calibrated:
            self._anchor_offset(reading)
        self._history.shift(delta)
        return _RESET

    def _encoder_r(self, timing_sigma_rad: float, angle_only: bool) -> np.ndarray:
        """The encoder's R with the time stamp's share ``(rate x jitter)^2`` on the angle."""
        p = self.params
        var = p.encoder_angle_sigma_rad**2 + timing_sigma_rad * timing_sigma_rad
        if angle_only:
            return np.array([[var]])
        return np.array([[var, 0.0], [0.0, p.encoder_rate_sigma_rad_s**2]])

    def _reset_from_imu(self, t_m: float, pitch: float, rate: float | None) -> Fusion:
        """Lockout reset: ``phi = pitch - c`` and ``phid = rate`` (referred to now), with the
        IMU's covariance (``phi`` correlated with ``c`` only); the encoder offset re-anchored so
        the odometry reading ``s (x/R + phi) + b`` is unchanged."""
        xs, p = self._xs, self.params
        age = max(0.0, (self._t if self._t is not None else t_m) - t_m)
        if age > p.imu_reset_max_age_s:
            self._mon["imu"].ignored += 1
            return _IGNORED
        reading = self._odometry_reading()
        w = xs[IPHID] if rate is None else rate
        delta = [0.0] * STATE_DIM
        delta[IPHI] = pitch - xs[IC] + age * w - xs[IPHI]
        delta[IPHID] = w - xs[IPHID]
        xs[IPHI] += delta[IPHI]
        xs[IPHID] = w
        P = self._core.covariance.copy()
        reset_rows = (IPHI,) if rate is None else (IPHI, IPHID)
        for i in reset_rows:
            P[i, :] = 0.0
            P[:, i] = 0.0
        var_c = P[IC, IC]
        P[IPHI, IPHI] = p.imu_pitch_sigma_rad**2 + var_c
        P[IPHI, IC] = P[IC, IPHI] = -var_c
        if rate is not None:
            P[IPHID, IPHID] = p.imu_rate_sigma_rad_s**2
        self._core.set(xs, P)
        self._timers["imu"].resets += 1
        self._history.shift(delta)
        self._anchor_offset(reading)
        return _RESET

    def _reset_from_encoder(self, t_m: float, angle: float) -> Fusion:
        """Lockout reset: the offset re-anchored to the reading (referred to now), as at
        calibration (slip or flight moved the shell against ``x = R theta``). ``xd`` is left
        to the filter: a wrong encoder (a mounting sign) must not reset the speed."""
        past = self._state_at(t_m)
        if past is None:
            self._mon["encoder"].ignored += 1
            return _IGNORED
        xs, p = self._xs, self.params
        s, r = p.encoder_sign, self._radius_m
        self._timers["encoder"].resets += 1
        self._anchor_offset(angle + s * ((xs[IX] - past[IX]) / r + xs[IPHI] - past[IPHI]))
        return _RESET
