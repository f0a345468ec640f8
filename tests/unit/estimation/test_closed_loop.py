"""Given hsmc fed the ESTIMATE (not the true state), the robot still tracks x_d = 3 t."""

from __future__ import annotations

import math

import numpy as np

from onboard.control.registry import make_controller
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.msgs import Reference
from sim_bridge.plant import Course, Plant

DT = 0.002


def test_hsmc_on_the_estimate_tracks_the_reference() -> None:
    rng = np.random.default_rng(11)
    plant = Plant(course=Course.flat())
    s = plant.reset()
    est = PlanarEstimator(EstimatorParams(encoder_sign=-1.0))
    controller = make_controller("hsmc")
    controller.reset()
    quantum = 2.0 * math.pi / 16384
    fixes: list[tuple[float, float, float]] = []
    tau = 0.0
    errors = []
    for k in range(int(8.0 / DT)):
        t = k * DT
        est.predict(t, tau)
        enc = round((-(s.theta_rad + s.phi_rad) + 0.3) / quantum) * quantum
        est.update_encoder(t, enc, -(s.thetad_rad_s + s.phid_rad_s) + rng.normal(0, 0.05))
        if k % 5 != 4:  # 400 Hz
            pitch, rate = s.phi_rad + rng.normal(0, 0.0044), s.phid_rad_s + rng.normal(0, 0.0025)
            est.update_imu(t, pitch, rate)
        if k % 25 == 0:  # 20 Hz, delivered 25 ms later
            fixes.append((t, s.x_m + rng.normal(0, 0.008), s.xd_m_s + rng.normal(0, 0.03)))
        while fixes and fixes[0][0] + 0.025 <= t + 1e-9:
            tm, x, v = fixes.pop(0)
            est.update_rtk(tm, x, v, 0.008)
        e = est.estimate()
        if e.health.ready:
            tau, _ = controller.step(e.planar, Reference(3.0 * t, 3.0, 0.0), DT)
            errors.append(s.x_m - 3.0 * t)
        else:
            tau = 0.0
        s = plant.step(tau, DT)
    assert len(errors) > 0.9 * 8.0 / DT
    assert abs(errors[-1]) < 0.05
    assert np.max(np.abs(errors[-500:])) < 0.05
    assert not est.health().diverged
