"""``spherepilot-gcs run --profile FILE`` as a process against the whole stack (``spherepilot-sim
serve --lockstep`` and ``spherepilot-onboard run`` as processes, MAVLink over loopback UDP): a
profile the vehicle refuses fails before arming, then a two-segment profile (timed, then
distance) runs, is reported per segment from telemetry, lands in the catalog, and leaves the
vehicle in HOLD, disarmed."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

FIRST_CONTACT_S = "20"  # the onboard service needs a few seconds to come up
PROFILE = """name = "walk then trot"
[[segment]]
speed_m_s = 1.5
duration_s = 3.0
[[segment]]
speed_m_s = 2.5
distance_m = 4.0
"""
TOO_FAST = "[[segment]]\nspeed_m_s = 9.0\nduration_s = 2.0\n"  # over the default SPD_MAX 8


class Robot:
    """The onboard service of one stack, and ``spherepilot-gcs`` calls against it."""

    def __init__(self, port: int, proc: subprocess.Popen[bytes], stderr_path: Path,
                 env: dict[str, str], catalog: Path) -> None:
        self.port, self.proc, self.stderr_path = port, proc, stderr_path
        self.env, self.catalog = env, catalog

    def gcs(self, *args: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{self.port}",
             *args], capture_output=True, text=True, env=self.env, timeout=timeout_s,
            stdin=subprocess.DEVNULL, check=False)

    def onboard_log(self) -> str:
        return self.stderr_path.read_text(errors="replace")[-2000:]


@contextlib.contextmanager
def robot_stack(serve: Callable[..., Any], tools: Any, tmp_path: Path, speedup: str,
                serve_timeout_s: float = 15.0) -> Iterator[Robot]:
    """``serve --lockstep --speedup SPEEDUP`` (flat course) and ``onboard run`` as processes,
    cleaned up."""
    endpoints = tmp_path / "endpoints.json"
    serve("--lockstep", "--speedup", speedup, "--course", "flat", "--endpoints", str(endpoints),
          timeout_s=serve_timeout_s)
    from ground.demo.processes import free_udp_port

    port = free_udp_port()
    err = tmp_path / "onboard.stderr"
    env = dict(tools.env(), XDG_DATA_HOME=str(tmp_path / "xdg"))  # never the user's catalog
    with open(err, "wb") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "onboard", "run", "--sim-endpoints", str(endpoints),
             "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path / "logs"),
             "--params", str(tmp_path / "vehicle.parm")],
            stdout=subprocess.DEVNULL, stderr=fh, stdin=subprocess.DEVNULL, env=env)
    try:
        yield Robot(port, proc, err, env, tmp_path / "runs.sqlite")
    finally:
        tools.stop_process(proc)


@pytest.fixture
def robot(serve: Callable[..., Any], tools: Any, tmp_path: Path) -> Iterator[Robot]:
    with robot_stack(serve, tools, tmp_path, "10") as stack:
        yield stack


def test_given_a_two_segment_profile_then_run_reports_per_segment_logs_and_ends_disarmed(
    robot: Robot, tmp_path: Path
) -> None:
    began = time.monotonic()
    catalog = ("--catalog", str(robot.catalog))
    too_fast = tmp_path / "too-fast.toml"
    too_fast.write_text(TOO_FAST)
    refused = robot.gcs("--timeout", FIRST_CONTACT_S, "run", "--profile", str(too_fast),
                        "--json", *catalog)
    assert (refused.returncode, refused.stdout) == (1, ""), (refused.stderr, robot.onboard_log())
    last = refused.stderr.strip().splitlines()[-1]
    assert last.startswith("spherepilot-gcs: mission refused (") and "SPD_MAX" in last
    assert "arming" not in refused.stderr and "AUTO" not in refused.stderr

    profile = tmp_path / "walk-trot.toml"
    profile.write_text(PROFILE)
    result = robot.gcs("--timeout", FIRST_CONTACT_S, "run", "--profile", str(profile),
                       "--controller", "fai-hsmc", "--json", *catalog)
    run_wall_s = time.monotonic() - began
    assert result.returncode == 0, (result.stdout, result.stderr[-3000:], robot.onboard_log())
    report = json.loads(result.stdout)
    print(json.dumps({k: report[k] for k in ("segments", "ex_max_m", "ex_rmse_m",
                                             "ephi_max_rad", "ephi_rmse_rad", "tau_max_nm",
                                             "tau_tv_nm_per_s", "converged", "sim_s")}),
          f"wall {run_wall_s:.1f} s", file=sys.stderr)
    assert report["profile"] == {"name": "walk then trot", "path": str(profile),
                                 "segments": [{"speed_m_s": 1.5, "duration_s": 3.0},
                                              {"speed_m_s": 2.5, "distance_m": 4.0}]}
    assert (report["source"], report["controller"]) == ("telemetry", "fai-hsmc")
    assert report["telemetry"]["complete"] is True and report["telemetry"]["x_ref"] == "x_ref_m"
    first, second = report["segments"]
    assert first["completed"] and second["completed"]
    assert first["end_s"] == pytest.approx(3.0, abs=0.05)
    assert second["end_s"] == pytest.approx(3.0 + 4.0 / 2.5, abs=0.1)  # a step reference
    assert report["sim_s"] == pytest.approx(4.6, abs=0.2)
    for key in ("ex_max_m", "ex_rmse_m", "ephi_max_rad", "ephi_rmse_rad", "tau_max_nm",
                "tau_tv_nm_per_s"):
        assert isinstance(report[key], float) and report[key] >= 0.0, key
    assert 0.0 < report["ex_rmse_m"] <= report["ex_max_m"] < 2.0
    assert all(s["t_r_s"] is None or 0.0 <= s["t_r_s"] <= 3.0 for s in report["segments"])

    shown = robot.gcs("logs", "show", report["run_id"], "--json", *catalog)
    assert shown.returncode == 0, shown.stderr
    row = json.loads(shown.stdout)
    assert (row["outcome"], row["experiment"], row["controller"]) == (
        "complete", None, "fai-hsmc")
    assert row["profile"] == str(profile) and Path(row["tlog"]).stat().st_size > 10_000
    assert row["parameters"]["profile"] == report["profile"]
    assert row["parameters"]["ctl_type"] == 0
    assert row["indicators"]["segments"] == report["segments"]
    reported = robot.gcs("logs", "report", report["run_id"], "--json", *catalog)
    assert reported.returncode == 0, reported.stderr
    assert json.loads(reported.stdout)["segments"] == report["segments"]
    table = robot.gcs("logs", "report", report["run_id"], *catalog)
    assert table.returncode == 0 and "segment" in table.stdout.lower(), table.stdout
    csv_path, png_path = tmp_path / "profile.csv", tmp_path / "profile.png"
    exported = robot.gcs("logs", "export", report["run_id"], "--csv", str(csv_path), *catalog)
    assert exported.returncode == 0, exported.stderr
    rows = csv_path.read_text().splitlines()
    assert rows[0].startswith("t_s,x_m,x_ref_m,e_x_m,vx_m_s") and len(rows) > 50
    last_t_s = float(rows[-1].split(",")[0])
    assert last_t_s == pytest.approx(report["sim_s"], abs=0.2)
    plotted = robot.gcs("logs", "plot", report["run_id"], "--out", str(png_path), *catalog)
    assert plotted.returncode == 0, plotted.stderr
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    listed = json.loads(robot.gcs("logs", "list", "--json", *catalog).stdout)
    assert [r["outcome"] for r in listed] == ["complete", "failed"]  # newest first

    status = robot.gcs("status", "--json")
    assert status.returncode == 0, status.stderr
    doc = json.loads(status.stdout)
    assert (doc["mode"], doc["armed"]) == ("HOLD", False)
