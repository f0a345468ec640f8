"""Indicators from the simulator's truth beside telemetry (``ground.analysis.truth``): the time
alignment (ideal agreement gives zero error; a known lag is found), a lost robot that telemetry
cannot see, the same schema as telemetry's, and one-line errors for unusable logs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ground.analysis.telemetry import Start, TelemetryRun
from ground.analysis.truth import (
    LOST_PHI_RAD,
    States,
    TruthError,
    estimation_error,
    read_onboard_estimate,
    read_truth,
    torque_lag_s,
    truth_report,
)
from ground.commands.demo import add_truth
from ground.errors import InputError
from onboard.log import LogWriter
from paper.experiments import EXPERIMENTS
from paper.indicators import Trace

RATE_HZ = 500.0
PERIOD_S = 1.0 / RATE_HZ
T0_S = 2.0  # vehicle time of the mission start, on a tick
SPEED = 4.0
EXP = EXPERIMENTS[3]
TRUTH_COLS = [("t_s", "s"), ("x_m", "m"), ("xd_m_s", "m/s"), ("phi_rad", "rad"),
              ("phid_rad_s", "rad/s"), ("motor_torque_nm", "N.m")]
EST_COLS = [("t_s", "s"), ("x_m", "m"), ("xd_m_s", "m/s"), ("phi_rad", "rad"),
            ("torque_nm", "N.m")]


def x_true(t: np.ndarray) -> np.ndarray:
    s = np.maximum(t - T0_S, 0.0)
    return SPEED * s * (1.0 - np.exp(-s))  # e_x = v s exp(-s): converges to x_ref = v s


def xd_true(t: np.ndarray) -> np.ndarray:
    s = np.maximum(t - T0_S, 0.0)
    return SPEED * (1.0 - np.exp(-s) + s * np.exp(-s))


def phi_true(t: np.ndarray) -> np.ndarray:
    return 0.1 + 0.3 * np.sin(1.7 * t) * np.exp(-0.2 * t)


def command_nm(t: np.ndarray) -> np.ndarray:
    return np.where(t >= 1.0, 2.0 + np.sin(5.0 * t) + 0.5 * np.sin(23.0 * t), 0.0)


def write(path: Path, cols: list[tuple[str, str]], rows: np.ndarray) -> Path:
    with LogWriter(path, cols, on_full="wait", meta={"rate_hz": RATE_HZ}) as log:
        for row in rows:
            log.append(tuple(row))
    return path


def truth_rows(end_s: float = 24.0, phi=phi_true) -> np.ndarray:
    """As serve writes it: the state after each step; the torque applied during the step is
    the command of the tick before."""
    t = np.arange(1, round(end_s * RATE_HZ) + 1) * PERIOD_S
    return np.column_stack([t, x_true(t), xd_true(t), phi(t), np.zeros_like(t),
                            command_nm(t - PERIOD_S)])


def estimate_rows(end_s: float = 24.0, lag_ticks: int = 0) -> np.ndarray:
    """The vehicle's estimate at its ticks, ``lag_ticks`` late (0: ideal agreement)."""
    t = np.arange(round(end_s * RATE_HZ)) * PERIOD_S
    late = t - lag_ticks * PERIOD_S
    return np.column_stack([t, x_true(late), xd_true(late), phi_true(late), command_nm(t)])


def telemetry_run(phi=phi_true) -> TelemetryRun:
    """The run as telemetry saw it at 50 Hz (the estimate is the truth here)."""
    t_abs = T0_S + np.arange(0.0, EXP.duration_s + 1e-9, 0.02)
    s = t_abs - T0_S
    trace = Trace(s, x_true(t_abs), SPEED * s, phi(t_abs), np.full_like(s, 0.1),
                  command_nm(t_abs))
    return TelemetryRun(trace, xd_true(t_abs), Start(T0_S, 0.0, 0, "v_ref_m_s"), EXP, True,
                        None, {}, 10.0, 1, "GROUND_ROVER / GENERIC")


def states(rows: np.ndarray, source: str) -> States:
    return States(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, -1], source=source,
                  rate_hz=RATE_HZ)


def test_ideal_agreement_gives_zero_estimation_error_at_offset_zero(tmp_path: Path) -> None:
    # given a truth log and an onboard log that agree exactly, on the lockstep time base
    truth = read_truth(write(tmp_path / "truth.splog", TRUTH_COLS, truth_rows()))
    est = read_onboard_estimate(write(tmp_path / "onboard.splog", EST_COLS, estimate_rows()))
    # when the demo's truth report is computed
    out = truth_report(truth, telemetry_run(), est, clock="lockstep", controller="pid")
    err = out["estimation_error"]
    # then the error is zero, the torque lag is the one period it is by construction
    assert err["source"] == "onboard-log" and err["samples"] == 10_001
    for key in ("x_max_m", "xd_max_m_s", "phi_max_rad"):
        assert err[key] < 1e-9, key
    assert out["truth_alignment"]["offset_s"] == 0.0
    assert out["truth_alignment"]["torque_lag_s"] == pytest.approx(PERIOD_S)
    assert out["lost"] is False and out["truth"]["lost"] is False


def test_an_estimate_two_ticks_late_shows_the_expected_error() -> None:
    truth = states(truth_rows(), "truth")
    est = states(estimate_rows(lag_ticks=2), "onboard-log")
    err = estimation_error(est, truth, T0_S + 1.0, T0_S + 20.0)
    # then x lags by the speed times two periods
    speeds = xd_true(np.arange(T0_S + 1.0, T0_S + 20.0, PERIOD_S))
    assert err["x_max_m"] == pytest.approx(speeds.max() * 2 * PERIOD_S, rel=1e-3)
    assert err["x_rms_m"] == pytest.approx(np.sqrt(np.mean(speeds**2)) * 2 * PERIOD_S, rel=1e-2)


def test_the_wall_clock_offset_is_found_from_the_torque() -> None:
    # given a simulator that started 3.3 s before the vehicle's clock (realtime)
    truth = states(truth_rows(30.0), "truth")
    est_rows = estimate_rows(24.0)
    est_rows[:, 0] -= 3.3  # vehicle time = sim time - 3.3 s
    est_rows = est_rows[est_rows[:, 0] >= 0.0]
    est = states(est_rows, "onboard-log")
    lag = torque_lag_s(est, truth, 0.0, 10.0)
    assert lag == pytest.approx(3.3 + PERIOD_S, abs=1e-6)


def test_a_lost_robot_is_reported_lost_although_telemetry_converged(tmp_path: Path) -> None:
    # given a truth whose pendulum goes over the top at t = 17 s after the start
    def falls(t: np.ndarray) -> np.ndarray:
        return np.where(t - T0_S < 17.0, phi_true(t), 0.1 + 2.0 * (t - T0_S - 17.0) * 3.0)

    truth = read_truth(write(tmp_path / "truth.splog", TRUTH_COLS, truth_rows(phi=falls)))
    run = telemetry_run()  # the estimate saw nothing: the pendulum "stays" at phi_true
    out = truth_report(truth, run, None, clock="lockstep", controller="pid")
    rep = out["truth"]
    # then the truth says lost at the first sample past 150 deg, not converged
    want = 17.0 + (LOST_PHI_RAD - 0.1) / 6.0
    assert out["lost"] is True and rep["lost"] is True
    assert rep["lost_at_s"] == pytest.approx(want, abs=2 * PERIOD_S)
    assert rep["lost_phase"] == "experiment"
    assert rep["converged"] is False and rep["sim_s"] == pytest.approx(want, abs=2 * PERIOD_S)
    # and the estimation error (telemetry here) stops at the loss, where it is large
    err = out["estimation_error"]
    assert err["source"] == "telemetry"
    assert err["window_s"][1] == pytest.approx(T0_S + want, abs=2 * PERIOD_S)
    assert err["phi_max_rad"] > 2.0


def test_the_truth_has_the_telemetry_schema(tmp_path: Path) -> None:
    from paper.indicators import indicators

    truth = states(truth_rows(), "truth")
    out = truth_report(truth, telemetry_run(), None, clock="lockstep")["truth"]
    tel = indicators(telemetry_run().trace, EXP, source="telemetry")
    assert set(tel) <= set(out) and out["source"] == "truth"
    assert set(out["stage1"]) == set(tel["stage1"]) and out["experiment"] == 3
    # x_d = v t from the true start: the truth converges where v s exp(-s) enters 5 cm
    s = out["stage1"]["t_r_s"]
    assert SPEED * s * math.exp(-s) == pytest.approx(0.05, abs=1e-3) and s > 1.0


def test_the_lost_threshold_is_the_desks() -> None:
    from sim_bridge.desk.experiment import LOST_PHI_RAD as DESK_LOST

    assert LOST_PHI_RAD == DESK_LOST


def test_a_truth_log_from_another_run_is_refused_in_one_line(tmp_path: Path) -> None:
    truth = states(truth_rows(1.5), "truth")  # ends before the mission started
    with pytest.raises(TruthError, match="before the run started"):
        truth_report(truth, telemetry_run(), None, clock="lockstep")


@pytest.mark.parametrize("make, needle", [
    (lambda p: None, "cannot read"),
    (lambda p: p.write_bytes(b"SPLOG01\n"), "too short"),
    (lambda p: write(p, [("t_s", "s"), ("x_m", "m")], np.zeros((3, 2)) + [[0, 0]]), "lacks"),
    (lambda p: write(p, TRUTH_COLS, truth_rows(0.002)), "valid row"),
])
def test_a_missing_or_truncated_truth_log_gives_one_line(tmp_path: Path, make, needle) -> None:
    path = tmp_path / "truth.splog"
    make(path)
    report = {"tlog": str(tmp_path / "no.tlog"), "experiment": 3, "run_id": "r1"}
    with pytest.raises(InputError) as err:
        add_truth(report, path, None, "lockstep")
    assert needle in err.value.message and "\n" not in err.value.message


def test_a_truncated_truth_log_is_used_as_far_as_it_goes(tmp_path: Path) -> None:
    path = write(tmp_path / "truth.splog", TRUTH_COLS, truth_rows())
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2 + 77])  # torn mid-run
    truth = read_truth(path)
    out = truth_report(truth, telemetry_run(), None, clock="lockstep")["truth"]
    assert out["truth_log"]["damage"] is not None and out["truth_log"]["covers_run"] is False
    assert out["converged"] is False and out["sim_s"] < EXP.duration_s


def test_a_truth_log_of_another_run_is_told_by_its_torque() -> None:
    truth = states(truth_rows(), "truth")
    t = np.arange(T0_S, T0_S + 20.0, 0.1)  # telemetry's tau_nm at 10 Hz
    out = truth_report(truth, telemetry_run(), None, clock="lockstep",
                       torque_samples=(t, command_nm(t)))
    assert out["truth_alignment"]["torque_mismatch_nm"] < 1e-9
    with pytest.raises(TruthError, match="does not match this run"):
        truth_report(truth, telemetry_run(), None, clock="lockstep",
                     torque_samples=(t, command_nm(t + 0.37)))


def test_a_profile_run_gets_lost_and_the_estimation_error_without_indicators() -> None:
    from ground.analysis.truth import truth_check

    out = truth_check(states(truth_rows(), "truth"), states(estimate_rows(), "onboard-log"),
                      clock="lockstep")
    assert out["lost"] is False and out["estimation_error"]["phi_max_rad"] < 1e-9
    assert out["estimation_error"]["window_s"][0] == pytest.approx(1.0)  # first torque
