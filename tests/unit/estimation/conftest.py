"""Ground truth from the simulated plant and seeded sensor streams made from it.

The plant (``Course.flat()``) is driven by hsmc on the TRUE state towards ``x_d = 3 t`` at
500 Hz, once per session. Sensors (seeded): drive encoder ``s (theta + phi) + offset`` with mounting
sign -1 and offset 1.234 rad, quantised to 16384 counts/turn, rate with 0.05 rad/s noise, every
tick; IMU at 400 Hz (pitch 0.25 deg, gyro 0.01 deg/s/sqrt(Hz) over 200 Hz + 0.05 deg/s bias);
RTK at 20 Hz (8 mm, speed 0.03 m/s) delivered 25 ms after it was measured. ``replay`` feeds them
to a :class:`PlanarEstimator` tick by tick, as the loop would: ``predict(t_k, tau_{k-1})``, the
encoder sample of the tick, then the IMU and RTK samples that arrived since the last tick.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from onboard.control.registry import make_controller
from onboard.estimation import EstimatorParams, Fusion, PlanarEstimator
from onboard.msgs import PlanarState, Reference
from sim_bridge.plant import Course, Plant

DT_S = 0.002
SPEED_M_S = 3.0
DURATION_S = 12.0
ENCODER_SIGN = -1.0
ENCODER_OFFSET_RAD = 1.234
RTK_LATENCY_S = 0.025
RTK_SIGMA_M = 0.008
PARAMS = EstimatorParams(encoder_sign=ENCODER_SIGN)

Modifier = Callable[[float, float], float | None]
"""``(measured_at_s, value) -> value`` (changed) or None (sample dropped)."""


@dataclass(frozen=True)
class Truth:
    """Plant state at the ticks ``t_s`` and the torque commanded at each tick."""

    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_s: np.ndarray
    theta_rad: np.ndarray
    thetad_rad_s: np.ndarray
    phi_rad: np.ndarray
    phid_rad_s: np.ndarray
    torque_nm: np.ndarray

    def index(self, t_s: float) -> int:
        """First tick at or after ``t_s``."""
        return int(np.searchsorted(self.t_s, t_s - 1e-9))


@dataclass(frozen=True)
class Streams:
    """Sensor samples: encoder per tick, IMU and RTK with their measurement times."""

    enc_angle_rad: np.ndarray
    enc_rate_rad_s: np.ndarray
    imu_t_s: np.ndarray
    imu_pitch_rad: np.ndarray
    imu_rate_rad_s: np.ndarray
    rtk_t_s: np.ndarray
    rtk_x_m: np.ndarray
    rtk_speed_m_s: np.ndarray


@dataclass
class Run:
    """What a replay produced, per tick: estimate columns, sigmas, flags; fix results."""

    estimator: PlanarEstimator
    t_s: np.ndarray
    x_m: np.ndarray
    xd_m_s: np.ndarray
    phi_rad: np.ndarray
    sigma_x_m: np.ndarray
    ready: np.ndarray
    rtk_ok: np.ndarray
    x_true_m: np.ndarray
    xd_true_m_s: np.ndarray
    phi_true_rad: np.ndarray
    rtk_results: list[tuple[float, Fusion]] = field(default_factory=list)
    """``(measured_at_s, result)`` of every RTK fix given to the estimator."""
    step_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Wall time of predict + encoder update per tick."""


def run_truth(duration_s: float = DURATION_S) -> Truth:
    """hsmc on the true state drives the flat-course plant towards ``x_d = 3 t``."""
    plant = Plant(course=Course.flat())
    s = plant.reset()
    controller = make_controller("hsmc")
    controller.reset()
    n = int(round(duration_s / DT_S)) + 1
    cols = np.zeros((8, n))
    for k in range(n):
        t = k * DT_S
        planar = PlanarState(s.x_m, s.xd_m_s, s.phi_rad, s.phid_rad_s)
        tau, _ = controller.step(planar, Reference(SPEED_M_S * t, SPEED_M_S, 0.0), DT_S)
        cols[:, k] = (t, s.x_m, s.xd_m_s, s.theta_rad, s.thetad_rad_s, s.phi_rad,
                      s.phid_rad_s, tau)  # fmt: skip
        s = plant.step(tau, DT_S)
    return Truth(*cols)


def synthesise(truth: Truth, seed: int = 1) -> Streams:
    """Seeded sensor streams of the module docstring."""
    rng = np.random.default_rng(seed)
    quantum = 2.0 * math.pi / 16384
    relative = ENCODER_SIGN * (truth.theta_rad + truth.phi_rad) + ENCODER_OFFSET_RAD
    enc_angle = np.round(relative / quantum) * quantum
    enc_rate = ENCODER_SIGN * (truth.thetad_rad_s + truth.phid_rad_s)
    enc_rate = enc_rate + rng.normal(0.0, 0.05, truth.t_s.size)
    imu_t = np.arange(0.0, truth.t_s[-1], 1.0 / 400.0)
    pitch = np.interp(imu_t, truth.t_s, truth.phi_rad)
    pitch = pitch + rng.normal(0.0, math.radians(0.25), imu_t.size)
    gyro_sigma = math.radians(0.01) * math.sqrt(200.0)
    rate = np.interp(imu_t, truth.t_s, truth.phid_rad_s) + math.radians(0.05)
    rate = rate + rng.normal(0.0, gyro_sigma, imu_t.size)
    rtk_t = np.arange(0.0, truth.t_s[-1] - RTK_LATENCY_S, 0.05)
    rtk_x = np.interp(rtk_t, truth.t_s, truth.x_m) + rng.normal(0.0, RTK_SIGMA_M, rtk_t.size)
    rtk_v = np.interp(rtk_t, truth.t_s, truth.xd_m_s) + rng.normal(0.0, 0.03, rtk_t.size)
    return Streams(enc_angle, enc_rate, imu_t, pitch, rate, rtk_t, rtk_x, rtk_v)


def replay(
    truth: Truth,
    streams: Streams,
    params: EstimatorParams = PARAMS,
    *,
    t_end_s: float | None = None,
    rtk_x: Modifier | None = None,
    imu_pitch: Modifier | None = None,
    compensate_latency: bool = True,
) -> Run:
    """Feed the streams tick by tick (``compensate_latency=False`` stamps fixes with their
    arrival time instead of their measurement time: the filter then ignores the latency)."""
    est = PlanarEstimator(params)
    n = truth.t_s.size if t_end_s is None else truth.index(t_end_s) + 1
    t_list = truth.t_s.tolist()
    tau = truth.torque_nm.tolist()
    ea, er = streams.enc_angle_rad.tolist(), streams.enc_rate_rad_s.tolist()
    it, ip, ir = (streams.imu_t_s.tolist(), streams.imu_pitch_rad.tolist(),
                  streams.imu_rate_rad_s.tolist())  # fmt: skip
    rt, rx, rv = (streams.rtk_t_s.tolist(), streams.rtk_x_m.tolist(),
                  streams.rtk_speed_m_s.tolist())  # fmt: skip
    cols = np.full((n, 7), np.nan)
    steps = np.zeros(n)
    results: list[tuple[float, Fusion]] = []
    i = r = 0
    clock = time.perf_counter
    for k in range(n):
        t = t_list[k]
        start = clock()
        est.predict(t, tau[k - 1] if k else 0.0)
        est.update_encoder(t, ea[k], er[k])
        steps[k] = clock() - start
        while i < len(it) and it[i] <= t + 1e-9:
            pitch = ip[i] if imu_pitch is None else imu_pitch(it[i], ip[i])
            if pitch is not None:
                est.update_imu(it[i], pitch, ir[i])
            i += 1
        while r < len(rt) and rt[r] + RTK_LATENCY_S <= t + 1e-9:
            x = rx[r] if rtk_x is None else rtk_x(rt[r], rx[r])
            if x is not None:
                stamp = rt[r] if compensate_latency else t
                results.append((rt[r], est.update_rtk(stamp, x, rv[r], RTK_SIGMA_M)))
            r += 1
        e = est.estimate()
        cols[k] = (e.x_m, e.xd_m_s, e.phi_rad, e.sigma[0], e.health.ready, e.health.rtk_ok,
                   e.health.diverged)  # fmt: skip
    return Run(est, truth.t_s[:n], cols[:, 0], cols[:, 1], cols[:, 2], cols[:, 3],
               cols[:, 4] > 0.5, cols[:, 5] > 0.5, truth.x_m[:n], truth.xd_m_s[:n],
               truth.phi_rad[:n], results, steps)  # fmt: skip


def rms(values: np.ndarray) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(np.square(values))))


@dataclass(frozen=True)
class Sim:
    """Handle the tests use: truth, stream synthesis, replay, rms."""

    truth: Truth
    params: EstimatorParams = PARAMS

    def streams(self, seed: int = 1) -> Streams:
        return synthesise(self.truth, seed)

    def replay(self, streams: Streams | None = None, **kwargs: object) -> Run:
        return replay(self.truth, streams or self.streams(), **kwargs)  # type: ignore[arg-type]

    @staticmethod
    def rms(values: np.ndarray) -> float:
        return rms(values)


@pytest.fixture(scope="session")
def sim() -> Sim:
    """Ground truth (12 s of hsmc on the plant, run once) and the helpers."""
    return Sim(run_truth())


@pytest.fixture(scope="session")
def nominal(sim: Sim) -> Run:
    """The default replay: all sensors, seed 1."""
    return sim.replay()


def feed_at_rest(est: PlanarEstimator, t_from_s: float, t_to_s: float,
                 until_ready: bool = False) -> float:
    """A robot at rest from ``t_from_s`` to ``t_to_s`` (or until ``ready``): encoder and IMU
    every 2 ms, RTK at 20 Hz, all agreeing; returns the time reached."""
    t = t_from_s
    while t < t_to_s and not (until_ready and est.health().ready):
        est.predict(t, 0.0)
        est.update_encoder(t, 0.0, 0.0)
        est.update_imu(t, 0.0, 0.0, 9.81, 0.0)
        if abs(t / 0.05 - round(t / 0.05)) < 1e-6:
            est.update_rtk(t, 0.0, 0.0, 0.01)
        t = round(t + DT_S, 6)
    return t


def settled_estimator() -> PlanarEstimator:
    """An estimator after 1 s at rest (:func:`feed_at_rest`), ready."""
    est = PlanarEstimator(EstimatorParams())
    feed_at_rest(est, 0.0, 1.0)
    assert est.health().ready
    return est
