"""Drive faults while driving at 1 m/s: a drive reboot, encoder estimates that stop, and the
onboard process killed with SIGKILL (then only the drive's own watchdog can stop the motor).

Times come from the logs in simulated seconds: the onboard log's ``armed`` column (one row per
tick) and the simulator's ground truth (one row per step: drive 0's state and counters).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

SPEED_M_S = 1.0
FAULT_S = 3.5
PERIOD_S = 1.0 / 500.0
ENCODER_TIMEOUT_S = 3.5 * PERIOD_S  # onboard.service.ENCODER_TIMEOUT_PERIODS
WATCHDOG_S = 0.1  # the emulated drive's axis.config.watchdog_timeout
IDLE, CLOSED_LOOP = 1.0, 8.0  # ODrive AxisState


def assert_stopped_after(out: Any, t_s: float, until_s: float = np.inf) -> None:
    """From ``t_s`` on drive 0 commands no torque (motor current decays within 10 ms)."""
    t = out.truth["t_s"]
    assert (out.truth["drive_torque_nm"][(t >= t_s) & (t < until_s)] == 0.0).all()
    assert np.abs(out.truth["motor_torque_nm"][(t >= t_s + 0.01) & (t < until_s)]).max() < 1e-3


def test_given_encoder_estimates_that_stop_then_a_reboot_then_each_disarms_with_a_reason(
    rig: Any
) -> None:
    silent_s, reboot_s = 3.5, 6.0
    r = rig("--encoder-dropout", f"0@{silent_s}:{silent_s + 0.5}", "--drive-reset",
            f"0@{reboot_s}")
    r.drive(SPEED_M_S)
    rearms = []
    for back_s in (silent_s + 1.0, reboot_s + 0.5):  # the drive answers again: re-arm, drive
        r.watch(back_s)
        rearms.append(r.command(400, 1.0))
        r.speed(SPEED_M_S)
    r.watch(reboot_s + 1.0)
    out = r.finish()
    tr = out.truth
    encoder_s = out.disarmed_after(silent_s - 1.0)
    idle_s = float(tr["t_s"][np.argmax((tr["t_s"] >= silent_s) & (tr["axis_state"] == IDLE))])
    rebooted_s = out.disarmed_after(silent_s + 1.0)
    texts = [text for _t, text in out.seen.texts]
    print(f"encoder silent from {silent_s} s: disarmed at {encoder_s} s, drive IDLE at "
          f"{idle_s} s (last estimate {silent_s - PERIOD_S} s, timeout "
          f"{ENCODER_TIMEOUT_S * 1e3:.0f} ms); reboot at {reboot_s} s: disarmed at {rebooted_s}"
          f" s; re-arm results {rearms}; texts {texts}")
    assert out.summary["core"]["encoder_silenced"] > 0
    assert out.summary["core"]["resets_done"] == 1
    assert texts.count("Failsafe: drive 0 timeout: disarming") == 2
    assert encoder_s is not None and rebooted_s is not None
    assert silent_s < encoder_s <= silent_s - PERIOD_S + ENCODER_TIMEOUT_S + 2 * PERIOD_S
    assert idle_s <= encoder_s + 2 * PERIOD_S  # the onboard's Set_Axis_State(IDLE) arrived
    assert reboot_s <= rebooted_s <= reboot_s + ENCODER_TIMEOUT_S + PERIOD_S
    changes = out.armed_changes()
    assert rearms == [0, 0] and [armed for _t, armed in changes] == [True, False] * 2 + [True]
    assert_stopped_after(out, encoder_s + PERIOD_S, until_s=changes[2][0])
    assert_stopped_after(out, reboot_s, until_s=changes[4][0])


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
