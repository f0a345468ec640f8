"""Indicators from telemetry: a synthetic vehicle tlog of a known trajectory gives the same
indicators as ``metrics.indicators`` on the true samples; Table 5 comparisons; CSV and plots."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from ground.analysis.telemetry import (
    TelemetryError,
    compare,
    compare_table,
    export_csv,
    load_run,
    plot_runs,
    telemetry_indicators,
)
from ground.runlog import TlogWriter
from paper.course import PAPER_FEATURES
from paper.experiments import EXPERIMENTS
from paper.indicators import Trace, indicators
from paper.tables import paper_results

TICK_S = 0.002  # the vehicle's 500 Hz loop: telemetry is stamped on its ticks
T0_S = 12.346  # vehicle time (since boot) of the AUTO mission start, on a tick
X_START_M = 2.0
SPEED = 3.0  # experiment 1
PHI_REF = 0.12
WALL0 = 1_797_000_000.0
TOP_KEYS = {"experiment", "controller", "speed_mps", "source", "band", "stage1", "stage2",
            "converged", "tau_max_nm", "tau_tv_nm_per_s", "sim_s"}
# Tolerances of telemetry against the truth on the same instants: x and x_ref travel as
# float32 (4e-6 m at 60 m) and x_ref at 10 Hz (exact: it is linear in t); the start instant is
# recovered to ~1e-6 s; the torque is seen at 10 Hz only (a few percent on max and TV).
TOL_T_S, TOL_X_M, TOL_PHI_RAD, TOL_TAU_REL = 1e-3, 1e-4, 1e-6, 0.03


def error_m(s: np.ndarray) -> np.ndarray:
    """e_x: an exponential approach from rest to x_ref = 3 t, then a bump after D1 (45 m)."""
    bump = np.where(s > 15.2, 1.0 * (s - 15.2) * np.exp(-(s - 15.2) / 0.3), 0.0)
    return SPEED * s * np.exp(-s / 1.0) + bump


def phi_rad(s: np.ndarray) -> np.ndarray:
    return PHI_REF - 0.2 * np.exp(-s / 0.8) * np.sin(3.0 * s)


def torque_nm(s: np.ndarray) -> np.ndarray:
    return 1.0 + 5.0 * np.exp(-s / 2.0) * np.cos(0.5 * s)


def truth(s: np.ndarray) -> Trace:
    """The trajectory as the desk would record it at the instants ``s`` (from the start)."""
    return Trace(s, SPEED * s - error_m(s), SPEED * s, phi_rad(s), np.full_like(s, PHI_REF),
                 torque_nm(s))


def simulate_tlog(path: Path, *, named: bool = True, disarm_s: float | None = None,
                  reboot: bool = False, duration_s: float = 20.0,
                  reset: tuple[float, float] | None = None,
                  positions_until_s: float = math.inf) -> Path:
    """A vehicle's telemetry (sysid 1) plus our own traffic: HEARTBEAT 1 Hz, LOCAL_POSITION_NED
    and ATTITUDE 50 Hz, NAMED_VALUE_FLOAT 10 Hz, HOLD until T0_S, AUTO for ``duration_s``.

    ``disarm_s``: a failsafe disarms the robot that long after the start; as the real vehicle
    does, the mode stays AUTO, the reference freezes, v_ref keeps its value, the torque is 0.
    ``reset`` (at_s, dx_m): an RTK position reset moves the estimate and the reference by
    dx_m at at_s after the start. ``positions_until_s``: LOCAL_POSITION_NED stops that long
    after the start (a telemetry link that fails as the run begins)."""
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    us = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    other = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    auto_end = T0_S + duration_s
    disarm_at = math.inf if disarm_s is None else T0_S + disarm_s
    with TlogWriter(path, fsync_interval_s=0) as log:
        def put(mav: mavlink.MAVLink, msg: object, wall: float, sent: bool = False) -> None:
            log.write(bytes(msg.pack(mav)), sent=sent, time_s=wall)  # type: ignore[attr-defined]

        if reboot:  # a previous boot whose clock runs past the start: must be ignored
            for k in range(0, 10_000, 10):
                t = 10.0 + k * TICK_S
                put(veh, veh.local_position_ned_encode(round(t * 1000), 99.0, 0, 0, 0, 0, 0),
                    WALL0 - 100 + t)
                if k % 500 == 0:
                    put(veh, veh.heartbeat_encode(10, 0, 129, 4, 4), WALL0 - 100 + t)
        for k in range(round((T0_S + duration_s + 2.0) / TICK_S)):
            t = k * TICK_S
            wall, ms = WALL0 + t, round(t * 1000)
            s = t - T0_S
            moving = s >= 0.0
            mode = 10 if T0_S <= t < auto_end else 4
            x = X_START_M + (SPEED * s - float(error_m(np.array(s)))) if moving else X_START_M
            ref = X_START_M + SPEED * min(s, disarm_at - T0_S) if moving else X_START_M
            if reset is not None and moving and s >= reset[0]:
                x, ref = x + reset[1], ref + reset[1]
            armed = t < disarm_at
            if k % 500 == 250:
                base = (128 if armed else 0) | 1 | (8 if mode == 10 else 0)  # custom, guided
                put(veh, veh.heartbeat_encode(mavlink.MAV_TYPE_GROUND_ROVER,
                                              mavlink.MAV_AUTOPILOT_GENERIC, base, mode, 4), wall)
            if k % 500 == 0:
                put(us, us.heartbeat_encode(6, 8, 0, 0, 4), wall, sent=True)
                put(other, other.local_position_ned_encode(ms, -50.0, 0, 0, 0, 0, 0), wall)
            if k == round((T0_S - 0.01) / TICK_S):
                put(us, us.command_long_encode(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0), wall, True)
            if k % 10 == 0:
                phi = float(phi_rad(np.array(s))) if moving else 0.0
                vx = SPEED if moving else 0.0
                if s <= positions_until_s:
                    put(veh, veh.local_position_ned_encode(ms, x, 0.0, 0.0, vx, 0.0, 0.0), wall)
                put(veh, veh.attitude_encode(ms, 0.0, phi, 0.0, 0.0, 0.0, 0.0), wall)
            if named and k % 50 == 0:
                values = {"tau_nm": float(torque_nm(np.array(s))) if moving and armed else 0.0,
                          "x_ref_m": ref, "v_ref_m_s": SPEED if mode == 10 else 0.0,
                          "phi_ref": PHI_REF if moving else 0.0, "s1": 0.5}
                for name, value in values.items():
                    put(veh, veh.named_value_float_encode(ms, name.encode(), value), wall)
    return path


@pytest.fixture(scope="module")
def tlog(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate_tlog(tmp_path_factory.mktemp("telemetry") / "run.tlog")


def assert_agree(got: dict, want: dict) -> None:
    for stage in ("stage1", "stage2"):
        for key, tol in (("ex_max_m", TOL_X_M), ("ex_rmse_m", TOL_X_M),
                         ("ephi_max_rad", TOL_PHI_RAD), ("ephi_rmse_rad", TOL_PHI_RAD)):
            assert got[stage][key] == pytest.approx(want[stage][key], abs=tol), (stage, key)
    assert got["stage1"]["t_r_s"] == pytest.approx(want["stage1"]["t_r_s"], abs=TOL_T_S)
    for name, t_r in want["stage2"]["t_r_s"].items():
        assert got["stage2"]["t_r_s"][name] == pytest.approx(t_r, abs=TOL_T_S), name
    for key in ("tau_max_nm", "tau_tv_nm_per_s"):
        assert got[key] == pytest.approx(want[key], rel=TOL_TAU_REL), key
    assert got["converged"] == want["converged"]


def test_telemetry_indicators_agree_with_metrics_on_the_same_trajectory(tlog):
    # given the tlog of a run whose trajectory is known in closed form
    run = load_run(tlog, 1)
    # then t = 0 is the mission start, recovered between two 10 Hz samples
    assert run.start.boot_s == pytest.approx(T0_S, abs=1e-5)
    assert run.start.method == "v_ref_m_s+x_ref_m" and run.start.x_m == pytest.approx(X_START_M)
    assert run.complete and run.sysid == 1 and run.vehicle == "GROUND_ROVER / GENERIC"
    # when the indicators are computed from telemetry and from the truth at the same instants
    got = telemetry_indicators(run, controller="fai-hsmc", features=PAPER_FEATURES)
    want = indicators(truth(run.trace.t_s), EXPERIMENTS[1], features=PAPER_FEATURES,
                      controller="fai-hsmc")
    # then they agree within the stated tolerances, in the desk's schema
    assert set(got) >= TOP_KEYS and got["source"] == "telemetry"
    assert set(got["stage2"]["t_r_s"]) == {"D1", "D2", "D3"}
    assert want["stage1"]["t_r_s"] == pytest.approx(5.85, abs=0.05)  # the test means something
    assert want["stage2"]["t_r_s"]["D1"] > 0.1 and want["converged"]
    assert_agree(got, want)
    assert got["telemetry"]["rate_hz"] == pytest.approx(50.0)
    assert got["feature_reached_s"]["D1"] == pytest.approx(15.0, abs=0.2)
    json.dumps(got, allow_nan=False)


def test_a_reboot_before_the_run_and_foreign_traffic_change_nothing(tmp_path, tlog):
    rebooted = simulate_tlog(tmp_path / "reboot.tlog", reboot=True)
    got, want = telemetry_indicators(rebooted), telemetry_indicators(tlog)
    assert got["telemetry"]["start_boot_s"] == pytest.approx(T0_S, abs=1e-5)
    assert_agree(got, want)


def test_without_named_values_the_heartbeat_dates_the_start(tmp_path):
    run = load_run(simulate_tlog(tmp_path / "bare.tlog", named=False), 1)
    assert run.start.method == "heartbeat"
    assert T0_S <= run.start.boot_s <= T0_S + 1.0 + 0.02  # within a heartbeat period
    assert run.signals["x_ref"] == "x0 + v t" and run.signals["torque"].startswith("none")
    report = telemetry_indicators(run)
    assert report["tau_max_nm"] is None and report["stage1"]["ex_max_m"] is not None


def test_a_run_disarmed_early_ends_where_its_reference_froze_and_is_not_converged(tmp_path):
    # given a failsafe disarm at 8.03 s, seen by the next heartbeat only at ~8.9 s
    run = load_run(simulate_tlog(tmp_path / "abort.tlog", disarm_s=8.03), 1)
    # then the run ends where x_ref stopped advancing, not a heartbeat later
    assert not run.complete and run.left_auto_s == pytest.approx(8.03, abs=0.01)
    assert run.trace.t_s[-1] <= 8.03 + 0.01
    report = telemetry_indicators(run)
    assert report["converged"] is False and report["telemetry"]["complete"] is False


def test_a_run_without_position_telemetry_says_where_it_began_and_ended(tmp_path):
    # given a run whose position telemetry stops as it starts
    path = simulate_tlog(tmp_path / "instant.tlog", positions_until_s=0.0)
    # then the error names the start, the end and the last position sample, not only a count
    with pytest.raises(TelemetryError, match=r"between the start at [\d.]+ s \(vehicle time, "
                       r"[^)]+\) and the end at [\d.]+ s \(last sample: [\d.]+ s\)"):
        load_run(path, 1)


def test_a_position_reset_backwards_in_auto_is_not_the_end_of_the_run(tmp_path):
    # given an RTK reset moving the estimate and the mode's reference back 1.5 m at 17 s
    run = load_run(simulate_tlog(tmp_path / "reset.tlog", reset=(17.0, -1.5)), 1)
    # then the run goes on to its end (issue 21: real-time runs "ended" at the reset)
    assert run.complete and run.left_auto_s == pytest.approx(20.0, abs=0.6)


def test_a_torn_tlog_is_still_analysed(tmp_path, tlog):
    torn = tmp_path / "torn.tlog"
    torn.write_bytes(tlog.read_bytes()[:-5])
    assert telemetry_indicators(torn)["stage1"]["t_r_s"] == pytest.approx(
        telemetry_indicators(tlog)["stage1"]["t_r_s"])


def test_a_log_without_a_mission_says_so(tmp_path):
    path = tmp_path / "idle.tlog"
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    with TlogWriter(path) as log:
        for k in range(5):
            log.write(bytes(veh.heartbeat_encode(10, 0, 129, 4, 3).pack(veh)))
            log.write(bytes(veh.local_position_ned_encode(k, 0, 0, 0, 0, 0, 0).pack(veh)))
    with pytest.raises(TelemetryError, match="no AUTO mission"):
        load_run(path)
    gcs_only = tmp_path / "gcs.tlog"
    with TlogWriter(gcs_only) as log:
        log.write(bytes(veh.heartbeat_encode(6, 8, 0, 0, 0).pack(veh)))
    with pytest.raises(TelemetryError, match="no vehicle HEARTBEAT"):
        load_run(gcs_only)


def test_export_csv_writes_the_trace(tmp_path, tlog):
    out = export_csv(tlog, tmp_path / "out" / "run.csv")
    rows = list(csv.DictReader(out.open()))
    run = load_run(tlog)
    assert len(rows) == run.trace.t_s.size
    assert list(rows[0]) == ["t_s", "x_m", "x_ref_m", "e_x_m", "vx_m_s", "phi_rad",
                             "phi_ref_rad", "e_phi_rad", "torque_nm"]
    k = 300
    assert float(rows[k]["e_x_m"]) == pytest.approx(float(error_m(run.trace.t_s[k])), abs=1e-4)
    bare = export_csv(simulate_tlog(tmp_path / "bare.tlog", named=False), tmp_path / "b.csv")
    assert next(csv.DictReader(bare.open()))["torque_nm"] == ""


def test_plot_runs_writes_a_png(tmp_path, tlog):
    path = plot_runs({"fai-hsmc": load_run(tlog)}, tmp_path / "fig.png", title="exp 1")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- Table 5 --------------------------------------------------------------------------------

def paper_reports() -> list[dict]:
    return [{"experiment": e, "controller": c, **v} for (e, c), v in paper_results().items()]


def test_compare_reproduces_the_papers_table_5_from_its_tables_2_to_4():
    rows = {(r["experiment"], r["baseline"], r["stage"], r["indicator"], r["feature"]):
            r["improvement_pct"] for r in compare(paper_reports())}
    # Table 5, stage 1, F-AIHSMC against AHSMC in experiment 1 (t_r, e_x max, ..., e_phi RMSE)
    published = {"t_r_s": 10.66, "ex_max_m": 8.13, "ex_rmse_m": 11.73, "ephi_max_rad": 6.15,
                 "ephi_rmse_rad": 23.93}
    for key, pct in published.items():
        assert rows[(1, "ahsmc", "stage1", key, None)] == pytest.approx(pct, abs=0.01), key
    assert rows[(3, "hsmc", "stage1", "t_r_s", None)] is None  # HSMC does not converge at 4 m/s
    table = compare_table(paper_reports())
    assert "↓10.66%" in table and "—" in table and "t_r D1" in table
    assert len(table.splitlines()) == 1 + 3 * 2 * 3 + 1  # head, 3 lines x 2 baselines x 3 exp


def make_report(controller: str, t_r: float | None, ex_max: float,
                experiment: int = 1) -> dict:
    return {"experiment": experiment, "controller": controller,
            "stage1": {"t_r_s": t_r, "ex_max_m": ex_max},
            "stage2": {"t_r_s": {"D1": 1.0}}, "tau_tv_nm_per_s": 10.0}


@pytest.mark.parametrize("fai, base, expected", [
    (make_report("fai-hsmc", 4.0, 2.0), make_report("pid", 5.0, 1.0), ("↓20.00%", "↑100.00%")),
    (make_report("fai-hsmc", None, 2.0), make_report("pid", 5.0, 2.0), ("—", "0.00%")),
])
def test_compare_cells_show_direction_and_missing(fai, base, expected):
    rows = {(r["stage"], r["indicator"]): r for r in compare([fai, base])}
    cells = compare_table([fai, base])
    assert cells.splitlines()[1].split()[4:6] == list(expected)  # exp, vs, "stage 1"
    assert rows[("stage1", "t_r_s")]["baseline_value"] == 5.0


def test_several_runs_are_averaged_and_a_non_converged_one_poisons_the_mean():
    reports = [make_report("fai-hsmc", 4.0, 1.0), make_report("fai-hsmc", 6.0, 3.0),
               make_report("hsmc", 10.0, 4.0), make_report("hsmc", None, 4.0)]
    rows = {(r["stage"], r["indicator"]): r for r in compare(reports)}
    assert rows[("stage1", "ex_max_m")]["improvement_pct"] == pytest.approx(50.0)
    assert rows[("stage1", "t_r_s")]["baseline_value"] is None
    assert compare([make_report("hsmc", 1.0, 1.0)]) == []
    assert "nothing to compare" in compare_table([])

