"""``spherepilot-gcs demo`` end to end: simulator + onboard service as processes, the ground
station's ``run`` through MAVLink, the run in a catalog under tmp, ``logs`` on it, the tlog
readable by pymavlink's own ``mavlogdump.py``, and the indicators against the desk experiment.

The demo runs ONCE per module (it takes ~20 s); loopback only, free ports (the demo picks them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

DEMO_LIMIT_S = 180.0
MAVLOGDUMP = Path(sys.executable).with_name("mavlogdump.py")

# Telemetry against the desk. The demo's simulator and the desk's --sensors noisy run the same
# plant and the same emulated devices from the same seed, but the full stack puts the vehicle's
# ESTIMATED state (what it sends) at the stream rate (50 Hz asked; ~25 Hz of vehicle time in
# lockstep at ~2x real time) into the indicators, with torque and references interpolated from
# NAMED_VALUE_FLOAT, while the desk samples the TRUE plant state at 500 Hz. The devices' frames
# also reach the estimator through real ptys and a CAN hub, so they are fused a tick or two
# later than on the desk and the noise realisation drifts apart after the first ticks. The 5 cm
# band crossing therefore moves by a couple of sample periods plus the estimator's error on a
# slowly shrinking e_x: 1 s on t_r. Measured with the default (tuned) F-AIHSMC: 5.82-5.83 s in
# three demos against 5.75 s on the desk for seed 0; the desk's seed-to-seed spread is 5.5-6.0 s
# (seeds 0-11, all converge) and stage 1 ends at 10 s. With the paper's gains (paper-alpha1) the
# demo crossed at 9.2-9.7 s, so close to the end of stage 1 that a CI run missed it. Peaks are
# missed between samples and biased by the estimate (RTK noise ~1-2 cm, estimator lag at the
# start transient): 0.3 m on ex_max.
T_R_TOL_S = 1.0
EX_MAX_TOL_M = 0.3
DEMO_SEED = 0


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["XDG_DATA_HOME"] = str(tmp / "xdg")  # never the user's catalog
    env["TMPDIR"] = str(tmp)  # the demo's work folder (so leftovers can be looked for)
    return env


def _gcs(tmp: Path, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ground.cli", *args,
                           "--catalog", str(tmp / "runs.sqlite")],
                          capture_output=True, text=True, timeout=timeout_s, env=_env(tmp),
                          stdin=subprocess.DEVNULL)


def _processes_mentioning(text: str) -> list[str]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            found.append(f"{entry.name}: {cmdline}")
    return found


class Demo:
    def __init__(self, proc: subprocess.CompletedProcess[str], wall_s: float, tmp: Path) -> None:
        self.proc, self.wall_s, self.tmp = proc, wall_s, tmp
        assert proc.stdout.strip(), f"no JSON on stdout; stderr: {proc.stderr[-3000:]}"
        self.report: dict[str, Any] = json.loads(proc.stdout)


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Demo:
    tmp = tmp_path_factory.mktemp("gcs-demo")
    began = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "ground.cli", "demo", "--exp", "1", "--controller", "fai-hsmc",
         "--seed", str(DEMO_SEED), "--json", "--catalog", str(tmp / "runs.sqlite")],
        capture_output=True, text=True, timeout=DEMO_LIMIT_S + 30, env=_env(tmp),
        stdin=subprocess.DEVNULL)
    return Demo(proc, time.monotonic() - began, tmp)


def test_demo_runs_the_stack_logs_the_run_and_stops_everything(demo: Demo) -> None:
    report, tmp = demo.report, demo.tmp
    assert demo.wall_s < DEMO_LIMIT_S, demo.wall_s
    assert demo.proc.returncode in (0, 1), demo.proc.stderr[-3000:]
    assert report["source"] == "telemetry"
    assert report["experiment"] == 1 and report["controller"] == "fai-hsmc"
    assert {"stage1", "stage2", "converged", "tau_max_nm", "band"} <= set(report)
    tlog = Path(report["tlog"])
    assert tlog.is_file() and tlog.stat().st_size > 10_000
    assert Path(report["plot"]).is_file()
    # nothing the demo started outlives it
    assert _processes_mentioning(str(tmp)) == []

    listed = _gcs(tmp, "logs", "list", "--json")
    assert listed.returncode == 0, listed.stderr
    runs = {r["id"]: r for r in json.loads(listed.stdout)}
    assert report["run_id"] in runs
    row = runs[report["run_id"]]
    assert {"id", "started", "controller", "outcome"} <= set(row)
    assert row["controller"] == "fai-hsmc"
    assert row["outcome"] in ("complete", "failed")

    shown = _gcs(tmp, "logs", "show", report["run_id"][:15], "--json")
    assert shown.returncode == 0, shown.stderr
    doc = json.loads(shown.stdout)
    assert Path(doc["tlog"]) == tlog
    assert doc["parameters"]["ctl_type"] == 0 and doc["indicators"]["source"] == "telemetry"
    assert doc["parameters"]["sim_seed"] == DEMO_SEED

    dumped = subprocess.run([sys.executable, str(MAVLOGDUMP), "--types",
                             "HEARTBEAT,LOCAL_POSITION_NED", str(tlog)],
                            capture_output=True, text=True, timeout=60)
    assert dumped.returncode == 0, dumped.stderr[-2000:]
    assert "HEARTBEAT {" in dumped.stdout and "LOCAL_POSITION_NED {" in dumped.stdout

    reported = _gcs(tmp, "logs", "report", report["run_id"], "--json")
    assert reported.returncode == 0, reported.stderr
    assert json.loads(reported.stdout)["stage1"] == report["stage1"]
    csv = tmp / "run.csv"
    exported = _gcs(tmp, "logs", "export", report["run_id"], "--csv", str(csv))
    assert exported.returncode == 0, exported.stderr
    assert csv.read_text().startswith("t_s,x_m,x_ref_m")


def test_demo_reports_the_truth_beside_telemetry_and_keeps_its_logs(demo: Demo) -> None:
    """``truth`` (same schema, source truth), ``estimation_error`` and ``lost`` in the report;
    the truth and onboard logs attached to the run (tests/integration/test_demo_truth.py holds
    the estimation-error bounds)."""
    report, tmp = demo.report, demo.tmp
    truth = report["truth"]
    assert truth["source"] == "truth" and truth["experiment"] == 1
    assert {"stage1", "stage2", "converged", "tau_max_nm", "band", "sim_s"} <= set(truth)
    assert set(truth["stage1"]) == set(report["stage1"])
    assert isinstance(report["lost"], bool) and report["lost"] == truth["lost"]
    err = report["estimation_error"]
    assert {"x_rms_m", "x_max_m", "xd_rms_m_s", "xd_max_m_s", "phi_rms_rad",
            "phi_max_rad"} <= set(err)
    shown = json.loads(_gcs(tmp, "logs", "show", report["run_id"], "--json").stdout)
    assert Path(shown["paths"]["truth"][0]).is_file()
    assert Path(shown["paths"]["onboard-log"][0]).is_file()
    assert shown["indicators"]["truth"]["stage1"] == truth["stage1"]


def test_demo_converges_and_agrees_with_the_desk_experiment(demo: Demo) -> None:
    """Same controller, course and sensor seed: the full stack against ``experiment --sensors
    noisy`` (the tolerances above)."""
    desk_proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "experiment", "--exp", "1", "--controller",
         "fai-hsmc", "--sensors", "noisy", "--seed", str(DEMO_SEED), "--json"],
        capture_output=True, text=True, timeout=120)
    assert desk_proc.returncode == 0, desk_proc.stderr[-2000:]
    desk, tel = json.loads(desk_proc.stdout), demo.report
    assert desk["source"] == "desk" and desk["sensors"] == "noisy"
    assert tel["converged"] is True, tel.get("ended_early")
    assert demo.proc.returncode == 0
    assert tel["stage1"]["t_r_s"] is not None and desk["stage1"]["t_r_s"] is not None
    assert abs(tel["stage1"]["t_r_s"] - desk["stage1"]["t_r_s"]) <= T_R_TOL_S
    assert abs(tel["stage1"]["ex_max_m"] - desk["stage1"]["ex_max_m"]) <= EX_MAX_TOL_M


def test_hsmc_demo_agrees_with_the_desk(tmp_path: Path) -> None:
    """The whole stack (estimated state, telemetry at ~25-50 Hz of vehicle time) against the
    desk (true state at 500 Hz), same controller and course: t_r within T_R_TOL_S, e_x max
    within EX_MAX_TOL_M."""
    proc = subprocess.run(
        [sys.executable, "-m", "ground.cli", "demo", "--exp", "1", "--controller", "hsmc",
         "--json", "--catalog", str(tmp_path / "runs.sqlite")],
        capture_output=True, text=True, timeout=DEMO_LIMIT_S + 30, env=_env(tmp_path),
        stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    tel = json.loads(proc.stdout)
    desk_proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "experiment", "--exp", "1", "--controller",
         "hsmc", "--json"], capture_output=True, text=True, timeout=120)
    desk = json.loads(desk_proc.stdout)
    assert tel["converged"] is True and desk["converged"] is True
    assert abs(tel["stage1"]["t_r_s"] - desk["stage1"]["t_r_s"]) <= T_R_TOL_S
    assert abs(tel["stage1"]["ex_max_m"] - desk["stage1"]["ex_max_m"]) <= EX_MAX_TOL_M


def test_demo_with_a_profile_drives_it_through_the_stack_and_plots_it(tmp_path: Path) -> None:
    profile = tmp_path / "walk.toml"
    profile.write_text('name = "walk"\n[[segment]]\nspeed_m_s = 1.5\nduration_s = 3.0\n')
    proc = subprocess.run(
        [sys.executable, "-m", "ground.cli", "demo", "--profile", str(profile), "--json",
         "--catalog", str(tmp_path / "runs.sqlite")],
        capture_output=True, text=True, timeout=DEMO_LIMIT_S, env=_env(tmp_path),
        stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert report["profile"]["name"] == "walk" and len(report["segments"]) == 1
    assert report["segments"][0]["completed"] is True and report["telemetry"]["complete"]
    assert Path(report["plot"]).read_bytes()[:4] == b"\x89PNG"
    assert _processes_mentioning(str(tmp_path)) == []
    shown = json.loads(_gcs(tmp_path, "logs", "show", report["run_id"], "--json").stdout)
    assert shown["parameters"]["demo"] is True and shown["profile"] == str(profile)
