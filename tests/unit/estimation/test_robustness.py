"""Start-up, bad inputs and divergence: refused, counted, and the state is never poisoned."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.estimation import EstimatorParams, Fusion, PlanarEstimator
from onboard.estimation.gating import chi2_gate

DT = 0.002
OFFSET_RAD = 0.5


def at_rest(ticks: int = 500, seed: int = 3) -> PlanarEstimator:
    """An estimator fed ``ticks`` ticks of a robot standing still at x = 1 m."""
    rng = np.random.default_rng(seed)
    est = PlanarEstimator()
    for k in range(ticks):
        t = k * DT
        est.predict(t, 0.0)
        est.update_encoder(t, 1.0 / 0.2 + OFFSET_RAD + rng.normal(0, 1e-4), rng.normal(0, 0.05))
        if k % 5 < 4:
            est.update_imu(t, rng.normal(0, 4e-3), rng.normal(0, 3e-3))
        if k % 25 == 0:
            est.update_rtk(t, 1.0 + rng.normal(0, 0.008), rng.normal(0, 0.03), 0.008)
    return est


def snapshot(est: PlanarEstimator) -> tuple[float, ...]:
    e = est.estimate()
    return (e.x_m, e.xd_m_s, e.phi_rad, e.phid_rad_s, e.d_m_s2, e.encoder_offset_rad, *e.sigma)


def test_waits_for_imu_and_rtk_then_calibrates_the_encoder() -> None:
    est = PlanarEstimator()
    est.predict(0.0, 0.0)
    assert est.update_encoder(0.0, 7.0) is Fusion.IGNORED
    assert est.update_imu(0.0, 0.01, 0.0) is Fusion.HELD
    e = est.estimate()
    assert math.isnan(e.x_m) and not e.health.initialised and not e.health.ready
    est.predict(0.002, 0.0)
    assert est.update_rtk(0.0, 2.0, 0.0, 0.008) is Fusion.RESET
    assert est.estimate().health.initialised and not est.estimate().health.encoder_calibrated
    assert est.update_encoder(0.002, 7.0) is Fusion.RESET  # calibration: theta = x / R
    e = est.estimate()
    assert e.x_m == pytest.approx(2.0)
    assert e.phi_rad == pytest.approx(0.01)
    assert e.encoder_offset_rad == pytest.approx(7.0 - (2.0 / 0.2 + 0.01))
    assert e.health.encoder_calibrated
    assert not e.health.ready  # the disturbance d has not converged yet (sigma 1 m/s^2)
    assert est.update_encoder(0.004, 7.0) is Fusion.ACCEPTED


def test_calibrated_offset_matches_the_mounting(sim: Any, nominal: Any) -> None:
    # streams: encoder = -(theta + phi) + 1.234 and the plant starts at x = theta = 0
    e = nominal.estimator.estimate()
    assert e.encoder_offset_rad == pytest.approx(1.234, abs=3.0 * e.encoder_offset_sigma_rad)
    assert e.encoder_offset_sigma_rad < 0.05


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300])
def test_bad_measurements_are_refused_counted_and_harmless(bad: float) -> None:
    est = at_rest()
    before = snapshot(est)
    t = est.time_s
    assert t is not None
    assert est.update_encoder(t, bad, 0.0) is Fusion.INVALID
    assert est.update_encoder(t, 5.5, bad) is Fusion.INVALID
    assert est.update_imu(t, bad, 0.0) is Fusion.INVALID
    assert est.update_imu(t, 0.0, bad) is Fusion.INVALID
    assert est.update_rtk(t, bad, 0.0, 0.008) is Fusion.INVALID
    assert est.update_rtk(t, 1.0, bad, 0.008) is Fusion.INVALID
    assert est.update_rtk(t, 1.0, 0.0, bad) is Fusion.INVALID
    if not math.isfinite(bad):
        assert est.update_imu(bad, 0.0, 0.0) is Fusion.INVALID
    assert snapshot(est) == before
    stats = est.stats()
    assert stats["encoder"].invalid == 2 and stats["rtk"].invalid == 3
    assert stats["imu"].invalid == (2 if math.isfinite(bad) else 3)
    assert not est.health().diverged


def test_bad_torque_and_time_are_counted_and_harmless() -> None:
    est = at_rest()
    t = est.time_s
    assert t is not None
    est.predict(t + DT, math.nan)
    est.predict(math.nan, 0.0)
    est.predict(t, 0.0)  # backwards
    est.predict(t + 2 * DT, 1e300)  # clamped to the torque limit
    assert est.invalid_inputs == 3
    assert all(math.isfinite(v) for v in snapshot(est))
    est.predict(t + 100.0, 0.0)  # a loop stall: propagated over max_predict_gap_s only
    assert est.invalid_inputs == 4 and est.time_s == t + 100.0
    assert all(math.isfinite(v) for v in snapshot(est))


def test_stale_and_future_measurements_are_ignored() -> None:
    est = at_rest()
    t = est.time_s
    assert t is not None
    assert est.update_rtk(t - 5.0, 1.0, 0.0, 0.008) is Fusion.IGNORED  # older than the history
    assert est.update_imu(t + 1.0, 0.0, 0.0) is Fusion.IGNORED  # from the future
    assert est.update_rtk(t - 0.1, 1.0, 0.0, 0.008) is Fusion.ACCEPTED  # within the history
    assert est.stats()["rtk"].ignored == 1 and est.stats()["imu"].ignored == 1


def test_outliers_are_gated_and_counted() -> None:
    est = at_rest()
    t = est.time_s
    assert t is not None
    before = snapshot(est)
    assert est.update_imu(t, math.radians(10.0), 0.0) is Fusion.REJECTED
    assert est.update_encoder(t, 1.0 / 0.2 + OFFSET_RAD + 0.1, 0.0) is Fusion.REJECTED
    assert est.update_rtk(t, 1.5, None, 0.008) is Fusion.REJECTED
    assert snapshot(est) == before
    stats = est.stats()
    assert stats["imu"].rejected == 1 and stats["encoder"].rejected == 1
    assert stats["rtk"].rejected == 1
    assert est.health().rtk_rejecting_s == pytest.approx(0.0)


def test_persistent_imu_disagreement_flags_an_inconsistency(sim: Any) -> None:
    def stuck(t_s: float, pitch: float) -> float:
        return pitch + math.radians(20.0) if t_s >= 3.0 else pitch

    run = sim.replay(imu_pitch=stuck, t_end_s=4.0)
    health = run.estimator.health()
    assert health.inconsistent and not health.diverged and not health.ready
    # each run of rejections ends in a lockout reset (EKF_IMU_RST_S) onto the stuck pitch,
    # which the model then pulls away from again: runs of rejections, not every sample
    assert run.estimator.stats()["imu"].rejected > 100
    assert health.imu_resets >= 3
    assert run.ready[sim.truth.index(2.9)]


def test_a_wrong_encoder_sign_flags_an_inconsistency(sim: Any) -> None:
    run = sim.replay(params=replace(sim.params, encoder_sign=1.0), t_end_s=2.0)
    assert run.estimator.health().inconsistent
    assert run.estimator.stats()["encoder"].rejected > 100


def test_chi2_gates() -> None:
    assert chi2_gate(0.999, 1) == pytest.approx(10.828, abs=1e-3)
    assert chi2_gate(0.999, 2) == pytest.approx(13.816, abs=1e-3)


@pytest.mark.parametrize(
    "change",
    [{"imu_pitch_sigma_rad": 0.0}, {"rtk_gate_prob": 1.0}, {"encoder_sign": 0.5},
     {"q_accel_m2_s3": -1.0}, {"history_samples": 1}, {"fresh_window_s": math.nan}],
)  # fmt: skip
def test_bad_parameters_are_refused(change: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        replace(EstimatorParams(), **change)


values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10.0, max_value=10.0),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), values, values, values), max_size=30))
def test_garbage_never_poisons_the_state(
    events: list[tuple[int, float, float, float]],
) -> None:
    est = at_rest(ticks=60)
    t = est.time_s
    assert t is not None
    for kind, a, b, c in events:
        t += DT
        if kind == 0:
            est.predict(t, a)
        elif kind == 1:
            est.update_encoder(t, a, b)
        elif kind == 2:
            est.update_imu(t, a, b)
        else:
            est.update_rtk(t - 0.025, a, b, c)
    assert all(math.isfinite(v) for v in snapshot(est))
