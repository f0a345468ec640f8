"""Given RTK fixes delivered 25 ms late, referring them to their measurement time pays off."""

from __future__ import annotations

from dataclasses import replace
from typing import Any


def test_latency_compensation_beats_ignoring_latency(sim: Any, nominal: Any) -> None:
    # gates wide open so both runs fuse every fix and only the timing differs
    open_gates = replace(sim.params, rtk_gate_prob=1.0 - 1e-12, rtk_jump_reset_s=1e9)
    streams = sim.streams()
    compensated = sim.replay(streams, params=open_gates)
    ignored = sim.replay(streams, params=open_gates, compensate_latency=False)
    after = compensated.t_s > 1.0
    x = sim.truth.x_m[after]
    rms_comp = sim.rms(compensated.x_m[after] - x)
    rms_ignored = sim.rms(ignored.x_m[after] - x)
    assert rms_comp < 0.25 * rms_ignored  # measured about 2.5 mm vs 80 mm (3 m/s x 25 ms)
    # with the default gates, ignoring the latency gets fixes rejected at speed, in runs that
    # end in a declared jump (EKF_RTK_JUMP_S, 0.9 s: 18 fixes at 20 Hz)
    gated = sim.replay(streams, compensate_latency=False)
    assert gated.estimator.stats()["rtk"].rejected >= 18
    assert gated.estimator.health().rtk_jump_resets >= 1
    assert nominal.estimator.stats()["rtk"].rejected <= 2
