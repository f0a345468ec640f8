"""Indicators from synthetic traces whose answers are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from paper.experiments import EXPERIMENTS
from paper.indicator_table import format_table
from paper.indicators import (
    Band,
    Trace,
    convergence_time_s,
    indicators,
    savgol_smooth,
    stage_indicators,
)
from paper.tables import paper_results

DT = 0.002
PAPER_FEATURES = {"D1": 45.0, "D2": 47.0, "D3": 52.0}
STAGE_KEYS = {"t_r_s", "ex_max_m", "ex_rmse_m", "ephi_max_rad", "ephi_rmse_rad"}
TOP_KEYS = {"experiment", "controller", "speed_mps", "source", "band", "stage1", "stage2",
            "converged", "tau_max_nm", "tau_tv_nm_per_s", "sim_s"}


def make_trace(e_x, e_phi=None, torque=None, speed=3.0, duration=20.0, dt=DT) -> Trace:
    """x_ref = speed * t, x = x_ref - e_x(t); phi_ref = 0.1, phi = phi_ref - e_phi(t)."""
    t = np.arange(round(duration / dt) + 1) * dt
    x_ref = speed * t
    ex = e_x(t) if callable(e_x) else np.full_like(t, e_x)
    ephi = np.zeros_like(t) if e_phi is None else e_phi(t)
    tau = np.zeros_like(t) if torque is None else torque(t)
    return Trace(t, x_ref - ex, x_ref, 0.1 - ephi, np.full_like(t, 0.1), tau)


def decay(e0: float = 3.0, tau: float = 1.5):
    return lambda t: e0 * np.exp(-t / tau)


# --- convergence_time_s ---------------------------------------------------------------------

def test_exponential_decay_gives_the_analytic_convergence_time():
    # given e(t) = 3 exp(-t / 1.5), band 0.05 m
    t = np.arange(0, 20 + DT / 2, DT)
    # when
    t_r = convergence_time_s(t, decay()(t), 0.0, Band())
    # then t_r = tau ln(e0 / eps), to within the interpolation error
    assert t_r == pytest.approx(1.5 * math.log(3.0 / 0.05), abs=1e-4)


def test_already_inside_the_band_converges_at_once():
    t = np.arange(0, 5 + DT / 2, DT)
    assert convergence_time_s(t, np.full_like(t, 0.01), 1.3, Band()) == 0.0


def test_a_brief_excursion_restarts_the_hold():
    # given outside on [0, 1), inside on [1, 1.5) (too short), outside again until 2 s
    t = np.arange(0, 10 + DT / 2, DT)
    err = np.where((t < 1.0 - 1e-9) | ((t >= 1.5 - 1e-9) & (t < 2.0 - 1e-9)), 0.2, 0.0)
    # when / then: the convergence instant is the second entry, interpolated between samples
    assert convergence_time_s(t, err, 0.0, Band()) == pytest.approx(2.0 - DT / 4, abs=1e-9)


def test_hold_window_must_fit_inside_the_record():
    # given the error enters the band at exactly t = 19 s, record ends at 20 s
    t = np.arange(0, 20 + DT / 2, DT)
    err = np.where(t < 19.0 - 1e-9, 1.0, 0.0)
    # when / then: a 1 s hold ends exactly at the record end and counts ...
    assert convergence_time_s(t, err, 0.0, Band()) == pytest.approx(19.0, abs=DT)
    # ... a longer hold, or an earlier end_s, does not
    assert convergence_time_s(t, err, 0.0, Band(hold_s=1.5)) is None
    assert convergence_time_s(t, err, 0.0, Band(), end_s=19.5) is None


def test_never_inside_and_nan_are_not_converged():
    t = np.arange(0, 20 + DT / 2, DT)
    assert convergence_time_s(t, np.full_like(t, 0.5), 0.0, Band()) is None
    lost = np.where(t < 5.0, 0.0, np.nan)
    assert convergence_time_s(t, lost, 0.0, Band()) == 0.0  # held for 1 s before being lost
    assert convergence_time_s(t, lost, 4.5, Band()) is None
    assert convergence_time_s(np.array([]), np.array([]), 0.0, Band()) is None


def test_mismatched_arrays_are_refused():
    with pytest.raises(ValueError):
        convergence_time_s(np.arange(3.0), np.arange(4.0), 0.0, Band())


# --- stage statistics and torque --------------------------------------------------------------

def test_max_and_rmse_of_a_sine_over_whole_periods():
    # given e_x = 0.2 sin(2 pi t), e_phi = 0.03 sin(2 pi t)
    trace = make_trace(lambda t: 0.2 * np.sin(2 * np.pi * t),
                       lambda t: 0.03 * np.sin(2 * np.pi * t), dt=0.001)
    # when over 10 whole periods
    s = stage_indicators(trace, 0.0, 10.0)
    # then max = A, RMSE = A / sqrt(2)
    assert s["ex_max_m"] == pytest.approx(0.2, rel=1e-4)
    assert s["ex_rmse_m"] == pytest.approx(0.2 / math.sqrt(2), rel=1e-4)
    assert s["ephi_max_rad"] == pytest.approx(0.03, rel=1e-4)
    assert s["ephi_rmse_rad"] == pytest.approx(0.03 / math.sqrt(2), rel=1e-4)


def test_rmse_is_time_weighted_for_non_uniform_sampling():
    # given a constant error sampled densely in one half and sparsely in the other
    t = np.concatenate((np.linspace(0, 1, 1001)[:-1], np.linspace(1, 2, 11)))
    e = np.where(t < 1.0, 1.0, 3.0)
    trace = Trace(t, -e, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    # when / then: half the time at 1, half at 3 -> sqrt(5), not the sample mean
    rmse = stage_indicators(trace, 0.0, 2.0, include_end=True)["ex_rmse_m"]
    assert rmse == pytest.approx(math.sqrt(5.0), rel=0.01)


def test_total_variation_of_a_square_wave():
    # given a +-1 N m square wave switching every 0.5 s for 20 s (40 switches of 2 N m)
    def square(t):
        return np.where((np.arange(t.size) // 250) % 2 == 0, 1.0, -1.0)

    report = indicators(make_trace(0.0, torque=square), EXPERIMENTS[1])
    # then TV / duration = 80 / 20
    assert report["tau_tv_nm_per_s"] == pytest.approx(4.0)
    assert report["tau_max_nm"] == 1.0
    assert report["sim_s"] == pytest.approx(20.0)


# --- indicators --------------------------------------------------------------------------------

def bump_after_d1(t):
    """Stage-1 exponential decay, then a 0.2 m half-sine bump of 0.6 s when x reaches 45 m."""
    e = decay()(t)
    e = np.where(t < 14.0, e, 0.0)
    phase = (t - 15.0) / 0.6
    return e + np.where((phase > 0) & (phase < 1), 0.2 * np.sin(np.pi * phase), 0.0)


def test_report_for_a_disturbance_after_a_feature():
    # given experiment 1 (x_ref = 3 t): x reaches D1 = 45 m at t = 15 s, where the bump starts
    report = indicators(make_trace(bump_after_d1), EXPERIMENTS[1],
                        features={**PAPER_FEATURES, "D9": 100.0}, controller="fai-hsmc")
    # then stage 1 converges analytically
    assert report["stage1"]["t_r_s"] == pytest.approx(1.5 * math.log(60.0), abs=1e-3)
    assert report["converged"] is True
    # and D1 recovers when the bump falls back below 0.05 m
    t_r = report["stage2"]["t_r_s"]
    assert t_r["D1"] == pytest.approx(0.6 * (1 - math.asin(0.25) / math.pi), abs=1e-3)
    # the later features are crossed inside the band, one is never reached
    assert t_r["D2"] == 0.0 and t_r["D3"] == 0.0 and t_r["D9"] is None
    assert report["stage2"]["ex_max_m"] == pytest.approx(0.2, abs=1e-4)


def test_report_is_plain_json_with_exactly_the_interface_keys():
    report = indicators(make_trace(bump_after_d1), EXPERIMENTS[2], features=PAPER_FEATURES,
                        controller="hsmc", source="telemetry", extra={"wall_s": np.float64(1.4)})
    assert set(report) == TOP_KEYS | {"wall_s"}
    assert set(report["stage1"]) == STAGE_KEYS and set(report["stage2"]) == STAGE_KEYS
    assert report["band"] == {"eps_x_m": 0.05, "hold_s": 1.0}
    assert (report["experiment"], report["speed_mps"], report["source"]) == (2, 3.5, "telemetry")
    assert type(report["wall_s"]) is float and type(report["stage1"]["ex_max_m"]) is float
    assert json.loads(json.dumps(report, allow_nan=False)) == report


def test_extra_keys_may_not_replace_indicators():
    with pytest.raises(ValueError):
        indicators(make_trace(0.0), EXPERIMENTS[1], extra={"converged": True})


def test_flat_course_has_no_stage2_times():
    report = indicators(make_trace(decay()), EXPERIMENTS[1])
    assert report["stage2"]["t_r_s"] == {}


def test_a_run_that_never_converges():
    report = indicators(make_trace(0.5), EXPERIMENTS[1], features=PAPER_FEATURES)
    assert report["stage1"]["t_r_s"] is None and report["converged"] is False
    assert report["stage2"]["t_r_s"] == {"D1": None, "D2": None, "D3": None}
    assert report["stage1"]["ex_max_m"] == pytest.approx(0.5)


def test_convergence_starting_after_stage1_does_not_count():
    # given the error enters the band at 11 s, after experiment 1's stage 1 (0-10 s)
    report = indicators(make_trace(decay(tau=11.0 / math.log(60.0))), EXPERIMENTS[1])
    assert report["stage1"]["t_r_s"] is None and report["converged"] is False


def test_hold_may_run_past_the_end_of_stage1():
    # given entry at 9.5 s, the 1 s hold ends in stage 2
    report = indicators(make_trace(decay(tau=9.5 / math.log(60.0))), EXPERIMENTS[1])
    assert report["stage1"]["t_r_s"] == pytest.approx(9.5, abs=1e-3)


def test_a_lost_robot_does_not_crash_and_is_not_converged():
    # given a run that converges, then the state becomes NaN at 16.5 s (robot lost)
    trace = make_trace(lambda t: np.where(t < 16.5, decay()(t), np.nan),
                       torque=lambda t: np.where(t < 16.5, 2.0, np.nan))
    # when
    report = indicators(trace, EXPERIMENTS[1], features=PAPER_FEATURES, smooth=True)
    # then the lost stage has no statistics, the run is not converged, and it is valid JSON
    assert report["converged"] is False
    assert report["stage1"]["t_r_s"] is not None and report["stage1"]["ex_max_m"] is not None
    assert report["stage2"]["ex_max_m"] is None and report["stage2"]["ex_rmse_m"] is None
    # D1 (15 s) held until lost, D2 (15.67 s) could not hold 1 s, D3 (52 m) never reached
    assert report["stage2"]["t_r_s"] == {"D1": 0.0, "D2": None, "D3": None}
    assert report["tau_max_nm"] == 2.0 and report["tau_tv_nm_per_s"] == 0.0
    json.dumps(report, allow_nan=False)


def test_samples_beyond_the_experiment_are_ignored():
    # given telemetry that goes on for 5 s after the 20 s experiment, with a large error
    trace = make_trace(lambda t: np.where(t <= 20.0 + 1e-9, 0.0, 9.0), duration=25.0)
    report = indicators(trace, EXPERIMENTS[1])
    assert report["stage2"]["ex_max_m"] == 0.0 and report["sim_s"] == pytest.approx(20.0)


# --- smoothing ---------------------------------------------------------------------------------

def test_smoothing_removes_noise_but_keeps_the_convergence_time():
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 0.015, round(20 / DT) + 1)
    trace = make_trace(lambda t: decay()(t) + noise)
    raw = indicators(trace, EXPERIMENTS[1])
    smooth = indicators(trace, EXPERIMENTS[1], smooth=True)
    assert raw["stage1"]["t_r_s"] is None  # 0.015 m noise keeps leaving the 0.05 m band
    assert smooth["stage1"]["t_r_s"] == pytest.approx(1.5 * math.log(60.0), abs=0.3)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 29, 30, 31])
def test_smoothing_short_records_and_nan_gaps(n):
    values = np.linspace(0.0, 1.0, n) ** 2
    out = savgol_smooth(values)
    assert out.shape == values.shape and np.all(np.isfinite(out))
    gapped = np.concatenate((values, [np.nan], values))
    out = savgol_smooth(gapped)
    assert np.isnan(out[n]) and np.isfinite(np.delete(out, n)).all()


def test_smoothing_preserves_a_parabola():
    # a quadratic is reproduced exactly by an order-2 Savitzky-Golay filter
    x = np.linspace(-1.0, 1.0, 200)
    assert np.allclose(savgol_smooth(3 * x**2 - x + 1), 3 * x**2 - x + 1)


# --- trace validation and the table ----------------------------------------------------------

def test_trace_refuses_ragged_or_unordered_arrays():
    with pytest.raises(ValueError):
        Trace(np.arange(3.0), np.zeros(2), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError):
        Trace(np.array([0.0, 2.0, 1.0]), *[np.zeros(3)] * 5)


def test_table_shows_reports_beside_the_paper_in_100_columns():
    good = indicators(make_trace(bump_after_d1), EXPERIMENTS[1], features=PAPER_FEATURES,
                      controller="fai-hsmc", source="telemetry")
    bad = indicators(make_trace(0.5), EXPERIMENTS[1], features=PAPER_FEATURES,
                     controller="hsmc", band=Band(0.1, 2.0))
    reports = [good, bad, good, bad]
    table = format_table(reports, paper=paper_results())
    lines = table.splitlines()
    assert max(map(len, lines)) <= 100
    assert "n.c." in table and "7.21" in table and "t_r D2 (s)" in table
    assert "band: |e_x| <= 0.05 m held for 1.0 s" in table
    assert "band: |e_x| <= 0.1 m held for 2.0 s" in table
    assert len(format_table(reports).splitlines()) == len(lines)


def test_table_for_a_controller_the_paper_does_not_have():
    report = indicators(make_trace(decay()), EXPERIMENTS[3], controller="pid")
    table = format_table([report], paper=paper_results())
    assert "pid" in table and "paper" in table and "—" in table


def test_long_controller_names_are_cut_to_keep_the_width():
    report = indicators(make_trace(decay()), EXPERIMENTS[1], controller="fai-hsmc-retuned-v2")
    table = format_table([report] * 4, paper=paper_results())
    assert max(map(len, table.splitlines())) <= 100 and "fai-hsmc…" in table


def test_a_trace_outside_the_experiment_window_gives_an_empty_report():
    trace = make_trace(0.0, duration=1.0)
    shifted = Trace(trace.t_s + 30.0, trace.x_m, trace.x_ref_m, trace.phi_rad,
                    trace.phi_ref_rad, trace.torque_nm)
    report = indicators(shifted, EXPERIMENTS[1], features=PAPER_FEATURES)
    assert report["converged"] is False and report["stage1"]["ex_max_m"] is None
    assert report["sim_s"] == 0.0 and report["tau_max_nm"] is None


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 0.1), min_size=1, max_size=60), st.floats(0.0, 3.0),
       st.floats(0.0, 1.5))
def test_a_convergence_time_satisfies_its_definition(errors, start_s, hold_s):
    # given a random error sequence sampled at 10 Hz
    err = np.asarray(errors)
    t = np.arange(err.size) * 0.1
    band = Band(0.05, hold_s)
    # when
    t_r = convergence_time_s(t, err, start_s, band)
    # then every sample of the hold window is inside, and the window fits the record
    if t_r is not None:
        entry = start_s + t_r
        window = (t >= entry - 1e-9) & (t <= entry + hold_s + 1e-9)
        assert t_r >= 0.0 and entry + hold_s <= t[-1] + 1e-9
        assert np.all(err[window] <= 0.05)
    # and no sample at or after start_s from which the band holds was overlooked
    later = [i for i in range(err.size) if t[i] >= start_s and t[i] + hold_s <= t[-1] + 1e-9
             and np.all(err[(t >= t[i]) & (t <= t[i] + hold_s + 1e-9)] <= 0.05)]
    if later:  # (the interpolated entry may also converge where no sample instant would)
        assert t_r is not None and start_s + t_r <= t[later[0]] + 1e-9
