"""Given the simulated robot accelerating to 3 m/s with all sensors, the estimator tracks it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from onboard.estimation import Fusion
from onboard.msgs import PlanarState


def test_becomes_ready_within_half_a_second(nominal: Any) -> None:
    # when replaying the nominal streams, then ready comes early and stays
    first = int(np.argmax(nominal.ready))
    assert nominal.ready[first]
    assert nominal.t_s[first] < 0.5
    assert nominal.ready[first:].all()
    health = nominal.estimator.health()
    assert health.encoder_calibrated and health.rtk_ok and health.imu_ok and health.encoder_ok
    assert not health.diverged and not health.dead_reckoning


def test_position_rms_under_2_cm_after_convergence(sim: Any, nominal: Any) -> None:
    after = nominal.t_s > 1.0
    x_rms = sim.rms(nominal.x_m[after] - nominal.x_true_m[after])
    assert x_rms < 0.02  # measured about 2.5 mm
    assert sim.rms(nominal.xd_m_s[after] - nominal.xd_true_m_s[after]) < 0.02
    # 0.105 deg: the pitch-error state c (Gauss-Markov, 0.25 deg) takes some of the IMU's white
    # noise for a slow error before the torque balance pins it (0.03 deg without that state)
    assert sim.rms(nominal.phi_rad[after] - nominal.phi_true_rad[after]) < math.radians(0.15)


def test_other_seeds_track_as_well(sim: Any) -> None:
    run = sim.replay(sim.streams(seed=7), t_end_s=6.0)
    after = run.t_s > 1.0
    assert sim.rms(run.x_m[after] - run.x_true_m[after]) < 0.02


def test_sigma_covers_the_error(sim: Any, nominal: Any) -> None:
    # the reported position sigma is honest: errors beyond 3 sigma are rare
    after = nominal.t_s > 1.0
    err = np.abs(nominal.x_m[after] - nominal.x_true_m[after])
    assert np.mean(err > 3.0 * nominal.sigma_x_m[after]) < 0.01


def test_gating_counters_and_nis_are_consistent(nominal: Any) -> None:
    stats = nominal.estimator.stats()
    dof = {"encoder": 2, "imu": 2, "rtk": 1, "rtk_speed": 1}
    for name, s in stats.items():
        assert s.invalid == 0
        assert s.accepted > 0
        assert s.rejected <= 0.01 * (s.accepted + s.rejected), name
        assert 0.3 < s.nis_mean / dof[name] < 2.5, (name, s.nis_mean)
    # every tick's encoder sample is counted: ignored only before initialisation
    assert stats["encoder"].accepted + stats["encoder"].rejected + stats["encoder"].ignored == (
        nominal.t_s.size - 1  # the calibration sample is a RESET
    )
    assert stats["rtk"].accepted + stats["rtk"].rejected == len(nominal.rtk_results) - 1
    assert nominal.rtk_results[0][1] is Fusion.RESET  # the first fix initialised the state


def test_estimate_gives_the_controller_a_planar_state(nominal: Any) -> None:
    e = nominal.estimator.estimate()
    assert isinstance(e.planar, PlanarState)
    assert (e.planar.x_m, e.planar.xd_m_s, e.planar.phi_rad, e.planar.phid_rad_s) == (
        e.x_m, e.xd_m_s, e.phi_rad, e.phid_rad_s,
    )  # fmt: skip
    assert len(e.sigma) == 5 and all(s > 0.0 for s in e.sigma)
    assert abs(e.d_m_s2) < 0.2  # the plant matches the nominal model on the flat floor
