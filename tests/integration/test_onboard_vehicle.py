"""The autopilot as MAVLink vehicle: ``spherepilot-sim serve --lockstep`` and
``spherepilot-onboard run`` as processes, an independent pymavlink client as the GCS."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink import mavutil

ARM, SET_MODE, CHANGE_SPEED = 400, 176, 178
GUIDED, HOLD = 15, 4


def start(serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path,
          *sim_args: str, extra: tuple[str, ...] = ()) -> Any:
    endpoints = tmp_path / "endpoints.json"
    serve("--lockstep", "--speedup", "10", "--course", "flat", "--endpoints", str(endpoints),
          *sim_args)
    return onboard(endpoints, "--params", str(tmp_path / "vehicle.parm"), *extra)


def fetch_params(vehicle: Any) -> dict[str, float]:
    vehicle.gcs.mav.param_request_list_send(1, 1)
    values: dict[str, float] = {}
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        msg = vehicle.gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is None:
            continue
        values[msg.param_id] = msg.param_value
        if len(values) >= msg.param_count:
            break
    return values


def set_param(vehicle: Any, name: str, value: float) -> float:
    vehicle.gcs.mav.param_set_send(1, 1, name.encode(), value,
                                   mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        msg = vehicle.gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == name:
            return float(msg.param_value)
    raise AssertionError(f"no PARAM_VALUE echo for {name}")


def test_given_a_simulated_robot_then_a_gcs_flies_it_at_3_m_s(
    serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path
) -> None:
    vehicle = start(serve, onboard, tmp_path)
    vehicle.start_heartbeats()
    heartbeat = vehicle.heartbeat()
    assert heartbeat.type == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
    assert heartbeat.get_srcSystem() == 1 and heartbeat.get_srcComponent() == 1
    params = fetch_params(vehicle)
    assert len(params) >= 20 and {"CTL_TYPE", "FAI_K1", "FAI_ALPHA"} <= set(params)
    assert abs(set_param(vehicle, "FAI_K1", 0.75) - 0.75) < 1e-6
    assert abs(set_param(vehicle, "FAI_K1", -5.0) - 0.75) < 1e-6  # refused: unchanged echo
    assert abs(set_param(vehicle, "FAI_K1", 0.697) - 0.697) < 1e-6
    assert vehicle.command(SET_MODE, 1.0, GUIDED)[0] == 0
    vehicle.arm_when_ready(timeout_s=40.0)
    assert vehicle.command(CHANGE_SPEED, 1.0, 3.0, -1.0)[0] == 0
    position = vehicle.wait_vehicle_time(15.0)
    assert abs(position.vx - 3.0) < 0.15
    result, texts = vehicle.command(CHANGE_SPEED, 1.0, 50.0, -1.0)
    assert result == mavutil.mavlink.MAV_RESULT_DENIED
    assert vehicle.command(31000, 1.0)[0] == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
    garbage_to(vehicle, 300)
    assert vehicle.heartbeat(timeout_s=5.0) is not None
    assert vehicle.command(ARM, 0.0)[0] == 0
    assert vehicle.proc.poll() is None


def garbage_to(vehicle: Any, count: int) -> None:
    """Send ``count`` garbage datagrams to where the vehicle's packets come from."""
    vehicle.heartbeat()
    (address,) = vehicle.gcs.clients  # pymavlink's udpin keeps the peers it heard from
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for k in range(count):
            sock.sendto(bytes([0xFD, k % 256, 0, 0]) + bytes(range(k % 50)), address)


def test_given_an_unready_estimator_then_arming_is_refused_with_a_prearm_text(
    serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path
) -> None:
    vehicle = start(serve, onboard, tmp_path, "--rtk-outage", "0:1000")
    vehicle.heartbeat()
    result, texts = vehicle.command(ARM, 1.0)
    assert result == mavutil.mavlink.MAV_RESULT_FAILED
    assert any(text.startswith("PreArm: ") for text in texts), texts


def test_given_the_gcs_goes_silent_then_the_vehicle_holds(
    serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path
) -> None:
    vehicle = start(serve, onboard, tmp_path)
    vehicle.start_heartbeats()
    vehicle.heartbeat()
    assert set_param(vehicle, "FS_GCS_TIMEOUT", 2.0) == 2.0
    assert vehicle.command(SET_MODE, 1.0, GUIDED)[0] == 0
    vehicle.arm_when_ready()
    assert vehicle.command(CHANGE_SPEED, 1.0, 1.0, -1.0)[0] == 0
    vehicle.stop_heartbeats()
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:  # no GCS heartbeats from now on
        msg = vehicle.gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if msg is not None and msg.custom_mode == HOLD:
            break
    else:
        raise AssertionError("the vehicle did not switch to HOLD")


def test_given_a_drive_that_stops_answering_then_the_vehicle_disarms(
    serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path
) -> None:
    vehicle = start(serve, onboard, tmp_path, "--drive-reset", "0@6")
    vehicle.start_heartbeats()
    vehicle.heartbeat()
    vehicle.arm_when_ready()
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        msg = vehicle.gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if msg is not None and not msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    else:
        raise AssertionError("the vehicle stayed armed through a drive reset")


def test_given_a_parameter_change_then_it_survives_a_restart(
    serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path
) -> None:
    endpoints = tmp_path / "endpoints.json"
    serve("--lockstep", "--course", "flat", "--endpoints", str(endpoints))
    params_file = tmp_path / "vehicle.parm"
    first = onboard(endpoints, "--params", str(params_file))
    first.heartbeat()
    assert abs(set_param(first, "HSMC_K", 2.5) - 2.5) < 1e-6
    time.sleep(1.0)  # saved shortly after the change
    assert first.stop() == 0
    second = onboard(endpoints, "--params", str(params_file))
    second.heartbeat()
    assert abs(fetch_params(second)["HSMC_K"] - 2.5) < 1e-6
