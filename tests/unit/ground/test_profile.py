"""Speed-profile files (``run --profile``): parsing, one-line errors, the mission encoding (checked
against the vehicle's own decoder), a refused upload, and the per-segment indicators of a
synthetic vehicle tlog."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.analysis.profile_metrics import format_profile_report, profile_indicators
from ground.cli import main
from ground.experiment.profile import MAX_SEGMENTS, Profile, ProfileError, Segment, load_profile
from ground.runlog import RunCatalog, TlogWriter
from onboard.mavlink import mission_codec  # the vehicle's decoder (tests may import onboard)
from onboard.modes import Mission, SpeedSegment
from paper.indicators import DEFAULT_BAND, convergence_time_s

EXAMPLE = """name = "step 3 then 4 m/s"
[[segment]]
speed_m_s = 3.0
duration_s = 10.0
[[segment]]
speed_m_s = 4
distance_m = 40.0
"""


def write(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def seg(speed: float, *, t: float | None = None, d: float | None = None) -> str:
    length = f"duration_s = {t}" if t is not None else f"distance_m = {d}"
    return f"[[segment]]\nspeed_m_s = {speed}\n{length}\n"


# --- parsing -----------------------------------------------------------------------------------
def test_given_the_documented_example_then_it_parses_to_two_segments(tmp_path: Path) -> None:
    profile = load_profile(write(tmp_path, EXAMPLE))
    assert profile.name == "step 3 then 4 m/s"
    assert profile.path == (tmp_path / "p.toml").absolute()
    assert profile.segments == (Segment(3.0, duration_s=10.0), Segment(4.0, distance_m=40.0))
    assert profile.nominal_s == pytest.approx(20.0)
    assert profile.wait_s >= 10.0 + 2 * 10.0  # generous for the distance segment
    assert profile.to_json() == {"name": "step 3 then 4 m/s", "path": str(profile.path),
                                 "segments": [{"speed_m_s": 3.0, "duration_s": 10.0},
                                              {"speed_m_s": 4.0, "distance_m": 40.0}]}


def test_given_no_name_then_the_file_name_is_the_name(tmp_path: Path) -> None:
    profile = load_profile(write(tmp_path, seg(2, t=5), "slow-walk.toml"))
    assert profile.name == "slow-walk" and profile.segments == (Segment(2.0, duration_s=5.0),)


@pytest.mark.parametrize(("text", "expected"), [
    ("name = \n", "not valid TOML"),
    ("[[segment]]\nspeed_m_s = 1\nduration_s = 2\nspeed = 3\n", "segment 1: unknown key 'speed'"),
    ("title = 'x'\n" + seg(1, t=2), "unknown key 'title'"),
    ("[[segment]]\nspeed_m_s = 1\nduration_s = 2\ndistance_m = 3\n", "has both"),
    (seg(1, t=2) + "[[segment]]\nspeed_m_s = 1\n", "segment 2: needs duration_s"),
    ("[[segment]]\nduration_s = 2\n", "speed_m_s is missing"),
    ("[[segment]]\nspeed_m_s = nan\nduration_s = 2\n", "speed_m_s must be a finite number > 0"),
    ("[[segment]]\nspeed_m_s = inf\nduration_s = 2\n", "finite number > 0"),
    ("[[segment]]\nspeed_m_s = -1.5\nduration_s = 2\n", "speed_m_s must be a finite number > 0"),
    ("[[segment]]\nspeed_m_s = 1\nduration_s = 0\n", "duration_s must be a finite number > 0"),
    ("[[segment]]\nspeed_m_s = 1\ndistance_m = -4\n", "distance_m must be a finite number > 0"),
    ("[[segment]]\nspeed_m_s = '2'\nduration_s = 2\n", "speed_m_s must be a number"),
    ("[[segment]]\nspeed_m_s = true\nduration_s = 2\n", "speed_m_s must be a number"),
    ("[[segment]]\nspeed_m_s = 1\ndistance_m = 1e6\n", "what MISSION_ITEM_INT holds"),
    ("name = 'x'\n", "no segments"),
    ("", "no segments"),
    ("name = 3\n" + seg(1, t=2), "name must be a non-empty string"),
    ("[segment]\nspeed_m_s = 1\nduration_s = 2\n", "write each as [[segment]]"),
    (seg(1, t=2) * (MAX_SEGMENTS + 1), f"{MAX_SEGMENTS + 1} segments, at most {MAX_SEGMENTS}"),
])
def test_given_a_bad_profile_then_a_one_line_error_says_what(tmp_path: Path, text: str,
                                                             expected: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ProfileError) as caught:
        load_profile(path)
    message = caught.value.message
    assert expected in message and "\n" not in message and str(path) in message
    assert caught.value.exit_code == 2


def test_given_a_missing_or_unreadable_file_then_the_error_says_so(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match="not found"):
        load_profile(tmp_path / "none.toml")
    with pytest.raises(ProfileError, match="cannot be read"):
        load_profile(tmp_path)  # a folder
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ProfileError, match="not UTF-8"):
        load_profile(tmp_path / "bin.toml")


# --- the mission encoding ----------------------------------------------------------------------
def test_given_a_profile_then_each_segment_is_change_speed_then_delay_or_offset_waypoint(
    tmp_path: Path,
) -> None:
    items = load_profile(write(tmp_path, EXAMPLE)).mission_items()
    mission, offset = mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED
    assert [(i.command, i.frame) for i in items] == [
        (mavlink2.MAV_CMD_DO_CHANGE_SPEED, mission), (mavlink2.MAV_CMD_NAV_DELAY, mission),
        (mavlink2.MAV_CMD_DO_CHANGE_SPEED, mission), (mavlink2.MAV_CMD_NAV_WAYPOINT, offset)]
    assert (items[0].param1, items[0].param2, items[0].param3) == (1.0, 3.0, -1.0)
    assert (items[1].param1, items[1].param2, items[1].param3, items[1].param4) == (
        10.0, -1.0, -1.0, -1.0)
    assert items[2].param2 == 4.0
    assert (items[3].x, items[3].y, items[3].z) == (400_000, 0, 0.0)  # 40 m * 1e4 (INT scale)


def test_given_the_items_on_the_wire_then_the_vehicle_decodes_the_same_profile(
    tmp_path: Path,
) -> None:
    profile = load_profile(write(tmp_path, seg(1.5, t=3) + seg(2.5, d=4.25) + seg(0.7, d=333.3)))
    wire = [mavlink2.MAVLink_mission_item_int_message(
        1, 1, seq, i.frame, i.command, 0, i.autocontinue, i.param1, i.param2, i.param3,
        i.param4, i.x, i.y, i.z, 0) for seq, i in enumerate(profile.mission_items())]
    decoded = mission_codec.decode([mission_codec.from_message(m) for m in wire])
    assert decoded == Mission((SpeedSegment(1.5, duration_s=3.0),
                               SpeedSegment(2.5, distance_m=4.25),
                               SpeedSegment(0.7, distance_m=333.3)))


# --- the command line --------------------------------------------------------------------------
def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv", [
    ["run"], ["run", "--exp", "1", "--profile", "PROFILE"], ["run", "--profile", "BROKEN"],
    ["run", "--profile", "MISSING"],
])
def test_given_bad_run_usage_then_exit_2_with_one_error_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str],
) -> None:
    files = {"PROFILE": str(write(tmp_path, EXAMPLE)),
             "BROKEN": str(write(tmp_path, seg(1, t=-1), "broken.toml")),
             "MISSING": str(tmp_path / "missing.toml")}
    code, out, err = run_cli(capsys, "--master", "udpin:127.0.0.1:9",
                             *[files.get(a, a) for a in argv])
    assert (code, out) == (2, "")
    line, = err.strip().splitlines()
    assert line.startswith("spherepilot-gcs run: error: ")


def test_given_a_vehicle_that_refuses_the_mission_then_exit_1_with_its_reason_and_no_arming(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, fake_vehicle: Callable[..., Any],
) -> None:
    vehicle = fake_vehicle()

    def refuse(msg: Any) -> None:  # the SpherePilot vehicle's refusal: a MISSION_ACK + text
        vehicle.send(mavlink2.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), mavlink2.MAV_MISSION_DENIED, 0))
        vehicle.text(mavlink2.MAV_SEVERITY_WARNING,
                     "mission refused: speed 9 m/s beyond SPD_MAX 8 m/s")

    vehicle._on_mission_item_int = refuse
    vehicle.start()
    catalog = tmp_path / "runs.sqlite"
    code, out, err = run_cli(
        capsys, "--master", f"udpin:127.0.0.1:{vehicle.gcs[1]}", "--timeout", "2", "run",
        "--profile", str(write(tmp_path, seg(9, t=3))), "--catalog", str(catalog), "--json")
    assert (code, out) == (1, "")
    last = err.strip().splitlines()[-1]
    assert last == ("spherepilot-gcs: mission refused (DENIED): mission refused: speed 9 m/s "
                    "beyond SPD_MAX 8 m/s")
    arms = [m for m in vehicle.of_type("COMMAND_LONG")
            if m.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1.0]
    assert arms == []
    assert not [m for m in vehicle.of_type("COMMAND_LONG")
                if m.command == mavlink2.MAV_CMD_DO_SET_MODE and m.param2 == 10]  # never AUTO
    with RunCatalog(catalog) as runs:
        row, = runs.list()
    assert row.outcome == "failed" and row.experiment is None and row.indicators is None
    assert row.profile == str(tmp_path / "p.toml")
    assert row.parameters["profile"]["segments"] == [{"speed_m_s": 9.0, "duration_s": 3.0}]


# --- indicators from a synthetic vehicle tlog --------------------------------------------------
TICK_S, T0_S, X0_M, WALL0 = 0.002, 12.346, 2.0, 1_797_000_000.0
SEGMENTS = (Segment(1.5, duration_s=3.0), Segment(2.5, distance_m=6.0))  # ends at 3.0, 5.4 s
END_S = 5.4


def reference_m(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, END_S)
    return np.where(s < 3.0, 1.5 * s, 4.5 + 2.5 * (s - 3.0))


def error_m(s: np.ndarray) -> np.ndarray:
    """A transient after each segment start: into the 5 cm band at ~1.5 s, then ~0.65 s."""
    u = np.clip(s - 3.0, 0.0, None)
    return np.where(s > 0, 1.5 * s * np.exp(-s / 0.4), 0.0) + 2.0 * u * np.exp(-u / 0.2)


def simulate_profile_tlog(path: Path) -> Path:
    """HOLD, AUTO at T0_S (the profile), HOLD when it ends (whose reference starts again from
    the lagging robot, as the vehicle's does), disarm 1 s later;
    LOCAL_POSITION_NED and ATTITUDE 50 Hz, NAMED_VALUE_FLOAT 50 Hz, HEARTBEAT 1 Hz."""
    veh = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    with TlogWriter(path, fsync_interval_s=0) as log:
        def put(msg: Any, wall: float) -> None:
            log.write(bytes(msg.pack(veh)), sent=False, time_s=wall)

        for k in range(round((T0_S + END_S + 3.0) / TICK_S)):
            t = k * TICK_S
            s = t - T0_S
            auto, armed = 0.0 <= s < END_S, s < END_S + 1.0
            ref = X0_M + float(reference_m(np.array(s)))
            if k % 500 == 250:
                put(veh.heartbeat_encode(
                    mavlink2.MAV_TYPE_GROUND_ROVER, mavlink2.MAV_AUTOPILOT_GENERIC,
                    (128 if armed else 0) | 1, 10 if auto else 4, 4), WALL0 + t)
            if k % 10 == 0:
                x = ref - float(error_m(np.array(s))) if s >= 0 else X0_M
                put(veh.local_position_ned_encode(round(t * 1000), x, 0, 0, 0, 0, 0), WALL0 + t)
                put(veh.attitude_encode(round(t * 1000), 0, 0.1, 0, 0, 0, 0), WALL0 + t)
                v = 0.0 if not auto else (1.5 if s < 3.0 else 2.5)
                held = ref if s < END_S else ref - 0.8  # HOLD restarts it at the robot
                for name, value in {"x_ref_m": held, "v_ref_m_s": v, "phi_ref": 0.1,
                                    "tau_nm": 2.0 if auto else 0.0}.items():
                    put(veh.named_value_float_encode(round(t * 1000), name.encode(), value),
                        WALL0 + t)
    return path


def test_given_a_profile_tlog_then_segments_end_where_the_reference_says_and_converge(
    tmp_path: Path,
) -> None:
    tlog = simulate_profile_tlog(tmp_path / "run.tlog")
    profile = Profile("two steps", tmp_path / "p.toml", SEGMENTS)
    report = profile_indicators(tlog, SEGMENTS, profile=profile.to_json(), controller="pid",
                                extra={"run_id": "r1"})
    json.dumps(report, allow_nan=False)  # JSON-ready as it is
    assert report["profile"]["name"] == "two steps" and report["run_id"] == "r1"
    assert (report["experiment"], report["source"]) == (None, "telemetry")
    assert report["telemetry"]["complete"] is True
    first, second = report["segments"]
    assert first["start_s"] == pytest.approx(0.0, abs=2e-3)
    assert first["end_s"] == pytest.approx(3.0, abs=2e-3)
    assert second["end_s"] == pytest.approx(END_S, abs=5e-3)  # not a sample period late
    assert first["completed"] and second["completed"] and second["distance_m"] == 6.0
    fine = np.arange(0.0, END_S, 1e-4)
    for row, begin, end in ((first, 0.0, 3.0), (second, 3.0, END_S)):
        expected = convergence_time_s(fine, error_m(fine), begin, DEFAULT_BAND, end_s=end)
        assert expected is not None
        assert row["t_r_s"] == pytest.approx(expected, abs=0.02)
    assert report["ex_max_m"] == pytest.approx(float(np.max(error_m(fine))), abs=2e-3)
    assert report["ephi_max_rad"] == pytest.approx(0.0, abs=1e-6)
    assert report["tau_max_nm"] == pytest.approx(2.0) and report["converged"] is True
    assert report["sim_s"] == pytest.approx(END_S, abs=0.03)
    text = format_profile_report(report)
    assert "profile 'two steps'" in text and "6 m" in text and "3 s" in text
    assert "converged yes" in text and not math.isnan(report["ex_rmse_m"])
