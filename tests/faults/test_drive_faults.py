"""Drive faults while driving at 1 m/s: a drive reboot, encoder estimates that stop, and the
onboard process killed with SIGKILL (then only the drive's own watchdog can stop the motor).

Times come from the logs in simulated seconds: the onboard log's ``armed`` column (one row per
tick) and the simulator's ground truth (one row per step: drive 0's state and counters).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

SET_MODE, GUIDED = 176, 15.0  # MAV_CMD_DO_SET_MODE, Rover GUIDED
SPEED_M_S = 1.0
FAULT_S = 3.5
PERIOD_S = 1.0 / 500.0
ENCODER_TIMEOUT_S = 0.1  # FS_ENC_TIMEOUT
WATCHDOG_S = 0.1  # the emulated drive's axis.config.watchdog_timeout
IDLE, CLOSED_LOOP = 1.0, 8.0  # ODrive AxisState


def assert_stopped_after(out: Any, t_s: float, until_s: float = np.inf) -> None:
    """From ``t_s`` on drive 0 commands no torque (motor current decays within 10 ms)."""
    t = out.truth["t_s"]
    assert (out.truth["drive_torque_nm"][(t >= t_s) & (t < until_s)] == 0.0).all()
    assert np.abs(out.truth["motor_torque_nm"][(t >= t_s + 0.01) & (t < until_s)]).max() < 1e-3


def test_given_encoder_estimates_that_stop_then_a_reboot_then_brake_ride_through_and_disarm(
    rig: Any
) -> None:
    """Encoder estimates silent for 0.5 s: the drive is lost after FS_ENC_TIMEOUT, the vehicle
    brakes in HOLD and rides the silence through armed (the drive comes back within the
    braking, healthy FS_DRV_RECOVER later). A reboot: lost, braking, then the drive is back
    IDLE (out of closed loop): nothing better than a disarm."""
    silent_s, reboot_s = 3.5, 6.0
    r = rig("--encoder-dropout", f"0@{silent_s}:{silent_s + 0.5}", "--drive-reset",
            f"0@{reboot_s}")
    r.drive(SPEED_M_S)
    r.watch(silent_s + 1.5)
    assert r.command(SET_MODE, 1.0, GUIDED) == 0
    r.speed(SPEED_M_S)
    r.watch(reboot_s + 1.0)
    out = r.finish()
    tr = out.truth
    rebooted_s = out.disarmed_after(silent_s - 1.0)
    texts = [text for _t, text in out.seen.texts]
    lost_s = [t for t, text in out.seen.texts if text == "Failsafe: drive 0 lost: braking in HOLD"]
    print(f"encoder silent {silent_s}-{silent_s + 0.5} s: braking texts at {lost_s}; reboot at "
          f"{reboot_s} s: disarmed at {rebooted_s} s; texts {texts}")
    assert out.summary["core"]["encoder_silenced"] > 0
    assert out.summary["core"]["resets_done"] == 1
    assert len(lost_s) == 2 and "Drives back: staying in HOLD" in texts
    assert "Failsafe: drive 0 out of closed loop: disarming" in texts
    assert rebooted_s is not None
    assert reboot_s + ENCODER_TIMEOUT_S <= rebooted_s <= reboot_s + 0.3 + 0.2 + PERIOD_S
    changes = out.armed_changes()
    assert [armed for _t, armed in changes] == [True, False]  # rode the silence through
    braking = (tr["t_s"] > silent_s + ENCODER_TIMEOUT_S) & (tr["t_s"] < silent_s + 0.5)
    assert np.abs(tr["drive_torque_nm"][braking]).max() > 0.0  # a controlled brake, not 0 N m
    assert_stopped_after(out, rebooted_s + 2 * PERIOD_S)
    assert tr["axis_state"][-1] == IDLE


def test_given_the_onboard_process_killed_then_the_drive_watchdog_stops_the_motor(
    rig: Any
) -> None:
    r = rig("--free-run-after", "1.0")  # the world goes on without a client, as on the robot
    r.drive(SPEED_M_S)
    r.watch(FAULT_S)
    r.vehicle.proc.kill()
    r.vehicle.proc.wait(10)
    time.sleep(1.5)  # 1 s of wall silence, then 0.5 s of time going on at 1x
    out = r.read(r.vehicle.proc.returncode)
    tr = out.truth
    commands = tr["torque_commands"]
    last_s = float(tr["t_s"][np.argmax(commands == commands[-1])])  # step of the last command
    trip_s = float(tr["t_s"][np.argmax(tr["watchdog_trips"] > 0)])
    torque_before = float(tr["drive_torque_nm"][tr["t_s"] < trip_s][-1])
    print(f"killed: last torque command at {last_s:.3f} s ({torque_before:.3f} N.m held), "
          f"watchdog trip at {trip_s:.3f} s (+{(trip_s - last_s) * 1e3:.0f} ms), "
          f"free steps {out.summary['free_steps']}")
    assert out.onboard_rc == -9
    assert out.summary["free_runs"] == 1 and tr["t_s"][-1] > trip_s + 0.2
    assert tr["watchdog_trips"][-1] == 1
    assert (tr["axis_state"][tr["t_s"] < trip_s][-50:] == CLOSED_LOOP).all()  # it was armed
    assert WATCHDOG_S - PERIOD_S <= trip_s - last_s <= WATCHDOG_S + PERIOD_S
    assert (tr["axis_state"][tr["t_s"] >= trip_s] == IDLE).all()
    assert_stopped_after(out, trip_s)
