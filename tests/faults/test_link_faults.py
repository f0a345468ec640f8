"""Link faults: the GCS goes silent (HOLD); the simulator, i.e. every device at once, is killed
and restarted (SYS_STATUS unhealthy and CRITICAL, disarm with a reason, the service exits 1 for
its supervisor, a restarted service drives again)."""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import numpy as np
import pytest

SPEED_M_S = 1.0
FAULT_S = 3.5
GCS_TIMEOUT_S = 2.0  # FS_GCS_TIMEOUT (wall seconds); the test GCS beats at 1 Hz
ARM = 400
MAV_STATE_CRITICAL = 5
SENSOR_BITS = 0x20 | 0x8000 | 0x200000  # GPS, MOTOR_OUTPUTS, AHRS (the IMU's: 0x1 | 0x2)
STALE_BOUND_S = 3.0  # the lockstep clock is lost 1 s after the last answer, stale 0.5 s later,
# SYS_STATUS and HEARTBEAT then go out at once
DEV_EXIT_S = 5.0  # FS_DEV_EXIT


def test_given_the_gcs_goes_silent_then_the_vehicle_holds_and_stops(
    rig: Any, faults: Any
) -> None:
    r = rig()
    r.drive(SPEED_M_S, gcs_timeout_s=GCS_TIMEOUT_S)
    r.watch(FAULT_S)
    r.vehicle.stop_heartbeats()
    silent_at = time.monotonic()
    held_at: list[float] = []

    def held(seen: Any) -> bool:
        if not held_at and seen.text("GCS heartbeat lost"):
            held_at.append(time.monotonic())
        return bool(held_at) and seen.t_s > seen.text("GCS heartbeat lost")[0] + 3.0

    r.watch(1e9, timeout_s=30.0, stop=held)
    out = r.finish()
    t = out.log["t_s"]
    hold_s = float(t[np.argmax((t > FAULT_S) & (out.log["mode"] == faults.HOLD))])
    speed_end = float(np.abs(out.truth_window("xd_m_s", hold_s + 2.5, np.inf)).max())
    print(f"GCS silent: HOLD after {held_at[0] - silent_at:.2f} s wall (timeout "
          f"{GCS_TIMEOUT_S} s) at {hold_s:.3f} s; |speed| {speed_end:.3f} m/s 2.5 s later; "
          f"texts {[text for _t, text in out.seen.texts]}")
    assert GCS_TIMEOUT_S - 1.0 <= held_at[0] - silent_at <= GCS_TIMEOUT_S + 1.5
    assert out.seen.text("Failsafe: GCS heartbeat lost: HOLD") is not None
    assert out.armed_changes() == [(out.armed_at(), True)]  # HOLD, not disarm
    assert (out.log["mode"][t >= hold_s] == faults.HOLD).all()
    assert speed_end < 0.1


@pytest.mark.builtin_hub
def test_given_the_simulator_dies_then_it_reports_exits_1_and_a_restart_drives(
    rig: Any, faults: Any
) -> None:
    """SIGKILL the simulator (every device at once): the next SYS_STATUS shows the sensors
    unhealthy and the heartbeat CRITICAL (within ``STALE_BOUND_S`` of wall time), arming is
    refused, then the service says why and exits 1 after FS_DEV_EXIT (5 s) for its supervisor;
    its log is whole; a restarted service on a new simulator drives."""
    r = rig()
    r.drive(SPEED_M_S)
    r.watch(FAULT_S)
    hub_pid = r.served.endpoints["hub_pid"]
    gcs = r.vehicle.gcs
    os.kill(r.served.proc.pid, signal.SIGKILL)  # plant, drives, IMU, RTK and CAN hub at once
    killed = time.monotonic()
    r.served.proc.wait(10)
    unhealthy_at = critical_at = None
    health_before = r.seen.sensors[-1][2] if r.seen.sensors else 0
    while time.monotonic() - killed < STALE_BOUND_S + 1.0 and None in (unhealthy_at, critical_at):
        msg = gcs.recv_match(type=["SYS_STATUS", "HEARTBEAT", "STATUSTEXT"], blocking=True,
                             timeout=0.2)
        if msg is None:
            continue
        r._record(msg)
        if msg.get_type() == "SYS_STATUS" and unhealthy_at is None \
                and not msg.onboard_control_sensors_health & SENSOR_BITS:
            unhealthy_at = time.monotonic() - killed
        elif msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1 \
                and msg.system_status == MAV_STATE_CRITICAL and critical_at is None:
            critical_at = time.monotonic() - killed
    refused = r.command(ARM, 1.0)
    r.watch(1e9, timeout_s=0.7)  # its PreArm STATUSTEXT follows the ACK
    while r.vehicle.proc.poll() is None and time.monotonic() - killed < DEV_EXIT_S + 5.0:
        r.watch(1e9, timeout_s=0.2)  # read on: a full socket buffer would drop its last text
    exited = time.monotonic() - killed
    rc = r.vehicle.proc.wait(1.0)  # exited by itself
    r.watch(1e9, timeout_s=0.3)
    texts = [text for _t, text in r.seen.texts]
    print(f"simulator killed: SYS_STATUS sensors unhealthy after {unhealthy_at} s wall, "
          f"heartbeat CRITICAL after {critical_at} s (health before {health_before:#x}); "
          f"re-arm result {refused}; exit {rc} after {exited:.2f} s; texts {texts[-4:]}")
    assert health_before & SENSOR_BITS == SENSOR_BITS  # healthy while the simulator lived
    assert unhealthy_at is not None and unhealthy_at <= STALE_BOUND_S
    assert critical_at is not None and critical_at <= STALE_BOUND_S
    assert any(t.startswith("Failsafe: drive") and "disarming" in t for t in texts) or any(
        "no encoder frame" in t for t in texts), texts
    assert refused == 4 and any(t.startswith("PreArm: drive") for t in texts)  # FAILED
    assert rc == 1 and DEV_EXIT_S <= exited <= DEV_EXIT_S + 4.0  # for systemd to restart it
    assert any(t.startswith("Devices gone (") for t in texts), texts  # ports failing, or no tick
    assert not faults.pid_alive(hub_pid)
    # the onboard log of the lost run is whole and ends disarmed
    first = faults.Rig.read_log(r.log_dir)
    assert not first.torn_tail and first.read()["armed"][-1] == 0.0
    # recovery: a new simulator and a restarted service (what the systemd unit does)
    again = rig()
    again.drive(SPEED_M_S)
    again.watch(again.seen.t_s + 1.5)
    out = again.finish()
    assert out.armed_changes()[0][1] and out.truth["xd_m_s"][-1] > 0.5
