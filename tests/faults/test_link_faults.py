"""Link faults: the GCS goes silent (HOLD); the simulator, i.e. every device at once, is killed
and restarted (disarm with a reason, the link stays up, a restarted service drives again)."""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import numpy as np

SPEED_M_S = 1.0
FAULT_S = 3.5
GCS_TIMEOUT_S = 2.0  # FS_GCS_TIMEOUT (wall seconds); the test GCS beats at 1 Hz
ARM = 400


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


def test_given_the_simulator_dies_then_the_vehicle_disarms_reports_and_a_restart_drives(
    rig: Any, faults: Any
) -> None:
    r = rig()
    r.drive(SPEED_M_S)
    r.watch(FAULT_S)
    hub_pid = r.served.endpoints["hub_pid"]
    os.kill(r.served.proc.pid, signal.SIGKILL)  # plant, drives, IMU, RTK and CAN hub at once
    r.served.proc.wait(10)
    beats = len(r.seen.heartbeats)
    r.watch(1e9, timeout_s=2.5)  # vehicle time stops; the link must not
    refused = r.command(ARM, 1.0)
    r.watch(1e9, timeout_s=0.7)  # its PreArm STATUSTEXT follows the ACK
    texts = [text for _t, text in r.seen.texts]
    after = r.seen.heartbeats[beats:]
    print(f"simulator killed: texts {texts[-3:]}, {len(after)} heartbeats in 3 s wall, "
          f"armed {sorted({armed for _t, armed, _m in after})}, re-arm result {refused}")
    assert any(t.startswith("Failsafe: drive") and "disarming" in t for t in texts), texts
    assert len(after) >= 2 and not after[-1][1]  # alive and disarmed
    assert refused == 4 and any(t.startswith("PreArm: drive") for t in texts)  # FAILED
    assert r.vehicle.proc.poll() is None and not faults.pid_alive(hub_pid)
    assert r.vehicle.stop() == 0  # a clean exit on SIGTERM, log closed
    # the onboard log of the lost run is whole and ends disarmed
    first = faults.Rig.read_log(r.log_dir)
    assert not first.torn_tail and first.read()["armed"][-1] == 0.0
    # recovery: a new simulator and a restarted service (what the systemd unit does)
    again = rig()
    again.drive(SPEED_M_S)
    again.watch(again.seen.t_s + 1.5)
    out = again.finish()
    assert out.armed_changes()[0][1] and out.truth["xd_m_s"][-1] > 0.5
