"""Drive 0's axis state follows the arm state: its heartbeat says whether it does.

Disarmed, drive 0 must be IDLE: a heartbeat still saying CLOSED_LOOP_CONTROL (its
Set_Axis_State was lost on the bus, or a killed predecessor left it armed) gets IDLE again, once
per heartbeat. Armed, it must be in closed loop: in the first ``ARM_HEARTBEATS`` heartbeats after
the arm a lost Set_Axis_State is sent again once per heartbeat; a drive that was in closed loop
and left it (rebooted, idled itself) cannot brake: nothing better than a disarm exists.
"""

from __future__ import annotations

import logging

from onboard.drivers import CanDriveClient
from onboard.drivers.drive_types import DriveSnapshot
from onboard.protocols.odrive_can import AxisState

log = logging.getLogger("spherepilot.vehicle")
_CLOSED_LOOP = AxisState.CLOSED_LOOP_CONTROL  # every tick: a 3.11 Enum member costs ~0.15 us
ARM_HEARTBEATS = 3  # heartbeats after an arm within which drive 0 must be in closed loop


class DriveAxisWatch:
    """Per-arm state of drive ``node``; ``armed`` at the arm, then once per tick ``keep_idle``
    (disarmed) or ``why_not_driving`` (armed)."""

    def __init__(self, drives: CanDriveClient, node: int) -> None:
        self._drives, self._node = drives, node
        self._idle_heartbeat = -1  # heartbeat count at the last IDLE re-sent
        self._arm_heartbeat = 0  # heartbeat count at the arm (and at the last re-send)
        self._closed_loop_seen = False  # reported CLOSED_LOOP_CONTROL since the arm
        self._retries = 0

    def armed(self, heartbeat_frames: int) -> None:
        """The arm sent its Set_Axis_State; ``heartbeat_frames``: the drive's count then."""
        self._arm_heartbeat, self._closed_loop_seen, self._retries = heartbeat_frames, False, 0

    def keep_idle(self, drive: DriveSnapshot) -> None:
        """Disarmed: IDLE again to a drive whose new heartbeat says CLOSED_LOOP_CONTROL."""
        if (drive.axis_state == _CLOSED_LOOP
                and drive.heartbeat_frames != self._idle_heartbeat):
            self._idle_heartbeat = drive.heartbeat_frames
            self._drives.set_axis_state(self._node, AxisState.IDLE)

    def why_not_driving(self, drive: DriveSnapshot) -> str | None:
        """Armed: why the drive does not drive (a disarm reason), or None."""
        state = drive.axis_state
        if state is None or state == _CLOSED_LOOP:
            self._closed_loop_seen = self._closed_loop_seen or state is not None
            return None
        if drive.heartbeat_frames - self._arm_heartbeat <= 0:
            return None  # no heartbeat since the arm (or the last re-send) yet
        try:
            name = AxisState(state).name
        except ValueError:
            name = str(state)
        if self._closed_loop_seen:
            log.warning("drive %d left closed loop while armed: %s", self._node, name)
            return f"drive {self._node} out of closed loop"  # STATUSTEXT: 50 characters at most
        if self._retries >= ARM_HEARTBEATS:
            log.warning("drive %d did not enter closed loop after the arm: %s", self._node, name)
            return f"drive {self._node} not in closed loop"
        self._retries += 1
        self._arm_heartbeat = drive.heartbeat_frames
        self._drives.set_axis_state(self._node, AxisState.CLOSED_LOOP_CONTROL)
        return None
