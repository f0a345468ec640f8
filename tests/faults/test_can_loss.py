"""CAN frame loss in both directions (``--can-drop-rate``) while driving at 1 m/s.

"Tracking" is the speed from 5 s after the command (after F-AIHSMC's catch-up overshoot,
1.24 m/s at 1 s and 1.04-1.12 m/s at 3 s from run to run without loss) to 10 s within
0.1 m/s of the setpoint and on average within 0.05. At 10 % three encoder estimates of one
drive in a row are lost about once a second (p = 1e-3 per period and drive): the old
3-period drive timeout disarmed within a second. The timeout is now time-based
(``FS_ENC_TIMEOUT``, 100 ms = 50 frames in a row, p = 1e-50): the vehicle keeps driving, the
gaps are counted as late frames (over ``FS_ENC_LATE``) and warned about.
"""

from __future__ import annotations

from typing import Any

import numpy as np

SPEED_M_S = 1.0
SPEED_TOL_M_S = 0.1
SETTLE_S = 5.0
END_S = 10.0
MEAN_TOL_M_S = 0.05


def dropped(out: Any) -> str:
    core = out.summary["core"]
    sent = core["tx_frames"] + core["tx_dropped"]
    return (f"host->drive {core['rx_dropped']}/{core['rx_frames']}, "
            f"drive->host {core['tx_dropped']}/{sent}")


def test_given_1_percent_frame_loss_then_the_speed_is_still_tracked(rig: Any) -> None:
    r = rig("--can-drop-rate", "0.01", "--seed", "3")
    r.drive(SPEED_M_S)
    r.watch(END_S)
    out = r.finish()
    armed_s = out.armed_at()
    speed = out.truth_window("xd_m_s", out.settled_at(SETTLE_S), END_S)
    print(f"1 %: {dropped(out)}; speed {speed.min():.3f}..{speed.max():.3f} m/s, mean "
          f"{speed.mean():.3f}")
    assert out.armed_changes() == [(armed_s, True)], out.seen.texts
    assert out.summary["core"]["tx_dropped"] > 50 and out.summary["core"]["rx_dropped"] > 20
    assert np.abs(speed - SPEED_M_S).max() < SPEED_TOL_M_S
    assert abs(speed.mean() - SPEED_M_S) < MEAN_TOL_M_S
    assert out.onboard_rc == 0


def test_given_10_percent_frame_loss_then_it_keeps_tracking_with_late_frames_counted(
    rig: Any
) -> None:
    r = rig("--can-drop-rate", "0.1", "--seed", "3")
    r.drive(SPEED_M_S)
    r.watch(END_S)
    out = r.finish()
    changes = out.armed_changes()
    speed = out.truth_window("xd_m_s", out.settled_at(SETTLE_S), END_S)
    late = int(out.log["late_frames"][-1])
    print(f"10 %: {dropped(out)}; armed/disarmed at {changes}; late frames {late}; speed "
          f"{speed.min():.3f}..{speed.max():.3f} m/s; texts "
          f"{[text for _t, text in out.seen.texts]}")
    core = out.summary["core"]
    assert 0.07 < core["tx_dropped"] / (core["tx_frames"] + core["tx_dropped"]) < 0.13
    assert changes == [(out.armed_at(), True)], out.seen.texts  # no disarm
    assert out.seen.text("Failsafe") is None
    assert np.abs(speed - SPEED_M_S).max() < SPEED_TOL_M_S
    assert abs(speed.mean() - SPEED_M_S) < MEAN_TOL_M_S
    assert out.onboard_rc == 0
