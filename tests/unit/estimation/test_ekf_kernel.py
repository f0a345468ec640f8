"""The compiled estimator core (EKF_IMPL 1) against its reference definition, filterpy's
KalmanFilter with the Python process model (EKF_IMPL 0): fed the same calls, every predict and
every update gives the same result (accepted, rejected, reset, ...) and the same mean and
covariance within 1e-9, over desk runs with the emulated devices (impacts and flight at D1
included) and replays that force gate rejections, lockout resets and position resets."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from onboard.control.registry import make_controller
from onboard.estimation import EstimatorParams, Fusion, PlanarEstimator
from onboard.estimation.filter_core import CompiledCore, FilterpyCore
from onboard.msgs import Reference
from sim_bridge.desk import rigs as desk_rigs
from sim_bridge.desk.experiment import DeskSetup, make_rig
from sim_bridge.plant import Course

from . import conftest

TOLERANCE = 1e-9
"""Largest difference of a mean or covariance entry (SI units) after any call."""
FUSING = ("predict", "update_encoder", "update_imu", "update_rtk")


class TwinEstimator:
    """A compiled and a reference estimator fed every call alike; checks them after each."""

    def __init__(self, params: EstimatorParams) -> None:
        self.compiled = PlanarEstimator(replace(params, ekf_impl=1))
        self.reference = PlanarEstimator(replace(params, ekf_impl=0))
        self.results: Counter[tuple[str, str]] = Counter()
        self.disturbed_predicts = 0
        self.worst = 0.0

    def __getattr__(self, name: str) -> Any:
        compiled = getattr(self.compiled, name)
        if name not in FUSING:
            return compiled
        reference = getattr(self.reference, name)

        def both(*args: Any, **kwargs: Any) -> Any:
            got, want = compiled(*args, **kwargs), reference(*args, **kwargs)
            assert got == want, (name, args)
            self.results[name, str(got)] += 1
            self._compare(name, args)
            return got

        return both

    def _compare(self, name: str, args: tuple[Any, ...]) -> None:
        (x, P), (x_ref, P_ref) = (e.mean_and_covariance() for e in (self.compiled,
                                                                      self.reference))
        if not self.reference.estimate().health.initialised:
            return
        diff = max(float(np.max(np.abs(np.subtract(x, x_ref)))),
                   float(np.max(np.abs(P - P_ref))))  # fmt: skip
        assert diff <= TOLERANCE, (name, args, diff)
        self.worst = max(self.worst, diff)
        self.disturbed_predicts += name == "predict" and self.reference.health().disturbed


@pytest.fixture
def twins(monkeypatch: pytest.MonkeyPatch) -> list[TwinEstimator]:
    """Every estimator the desk rig and the replays build is a twin (collected here)."""
    made: list[TwinEstimator] = []

    def make(params: EstimatorParams | None = None) -> TwinEstimator:
        made.append(TwinEstimator(params or EstimatorParams()))
        return made[-1]

    monkeypatch.setattr(desk_rigs, "PlanarEstimator", make)
    monkeypatch.setattr(conftest, "PlanarEstimator", make)
    return made


def fly_desk(experiment: int, seed: int, seconds: float) -> None:
    """F-AIHSMC on the desk with the emulated devices through the estimator (noisy sensing)."""
    setup = DeskSetup(experiment=experiment, sensors="noisy", seed=seed)
    rig = make_rig(setup, Course.named(setup.course, setup.height_scale))
    controller = make_controller("fai-hsmc")
    speed = {1: 3.0, 2: 3.5, 3: 4.0}[experiment]
    x0_m = rig.observe().x_m
    for k in range(round(seconds * setup.rate_hz)):
        t_s = k / setup.rate_hz
        tau, _ = controller.step(rig.observe(), Reference(x0_m + speed * t_s, speed, 0.0),
                                 1.0 / setup.rate_hz)  # fmt: skip
        rig.apply(tau, 1.0 / setup.rate_hz)


@pytest.mark.parametrize("seed", [1, 2])
def test_desk_runs_match_the_reference(twins: list[TwinEstimator], seed: int) -> None:
    fly_desk(1, seed, 3.0)
    (twin,) = twins
    assert twin.results["predict", "None"] > 1400
    assert twin.results["update_encoder", str(Fusion.ACCEPTED)] > 1400


def test_the_d1_impact_and_flight_match_the_reference(twins: list[TwinEstimator]) -> None:
    fly_desk(3, 5, 12.5)  # D1 at 45 m: the robot reaches it at ~11.5 s
    (twin,) = twins
    assert twin.disturbed_predicts > 10  # the IMU's acceleration drove the prediction
    assert twin.results["update_encoder", str(Fusion.REJECTED)] > 0


def test_lockout_resets_match_the_reference(twins: list[TwinEstimator]) -> None:
    def stuck(t_s: float, pitch: float) -> float:
        return pitch + math.radians(20.0) if t_s >= 3.0 else pitch

    sim = conftest.Sim(conftest.run_truth(4.0))
    run = sim.replay(imu_pitch=stuck, t_end_s=4.0)
    assert run.estimator.health().imu_resets >= 3
    assert twins[0].results["update_imu", str(Fusion.REJECTED)] > 100


def test_rtk_jump_and_outage_resets_match_the_reference(twins: list[TwinEstimator]) -> None:
    sim = conftest.Sim(conftest.run_truth(6.0))

    def jump(t_s: float, x_m: float) -> float:
        return x_m + 2.0 if t_s >= 2.0 else x_m

    def outage(t_s: float, x_m: float) -> float | None:
        return None if 3.0 <= t_s < 5.0 else x_m

    assert sim.replay(rtk_x=jump).estimator.health().rtk_jump_resets == 1
    assert sim.replay(rtk_x=outage).estimator.health().rtk_reacquire_resets == 1
    assert all(twin.results["update_rtk", str(Fusion.REJECTED)] > 0 for twin in twins[:1])


def test_encoder_lockout_and_garbage_match_the_reference(twins: list[TwinEstimator]) -> None:
    est = conftest.PlanarEstimator(EstimatorParams())
    t = conftest.feed_at_rest(est, 0.0, 1.0)
    for k in range(200):  # the encoder slips by 0.5 rad (rejected, then re-anchored); impacts
        t = round(t + conftest.DT_S, 6)
        est.predict(t, 0.5)
        est.update_encoder(t, 0.5 if k < 100 else 0.6, 0.0)
        est.update_imu(t, 0.0, 0.0, 9.81 if k < 150 else 40.0, 0.0 if k < 150 else 3.0)
    for bad in (math.nan, math.inf, 1e300):
        est.update_imu(t, bad, 0.0)
        est.update_encoder(t, bad)
        est.predict(t + 0.002, bad)
    assert est.health().encoder_resets >= 1
    assert twins[0].results["update_encoder", str(Fusion.RESET)] >= 2  # calibration + lockout
    assert twins[0].disturbed_predicts > 10


def test_the_cores_start_alike() -> None:
    params = EstimatorParams()
    compiled, reference = CompiledCore(params), FilterpyCore(params)
    xs = [0.1, 2.0, 0.2, 0.3, 0.0, 1.2, 0.01]
    for core in (compiled, reference):
        core.set(xs, np.diag([1e-4, 1e-2, 1e-3, 1e-2, 1.0, 0.0, 1e-5]))
    got, want = compiled.predict(xs, 1.5, 0.002, 3, None), reference.predict(xs, 1.5, 0.002, 3,
                                                                              None)  # fmt: skip
    assert got is not None and want is not None
    assert got[0] == want[0] and got[1] == want[1]  # the mean: the same operations, bit for bit
    np.testing.assert_allclose(compiled.covariance, reference.covariance, rtol=1e-13, atol=0)
