"""Telemetry streams: message builders from the Telemetry snapshot, per-message intervals
(MAV_CMD_SET_MESSAGE_INTERVAL), one-shot messages (MAV_CMD_REQUEST_MESSAGE), TIMESYNC.

Frames: the robot's forward axis is local x (NED north); ATTITUDE pitch = phi (pendulum),
LOCAL_POSITION_NED x = shell-centre displacement. GLOBAL_POSITION_INT is the configured origin
moved ``x`` north (or the raw GNSS fix when no origin is configured).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import status_messages as sm
from onboard.mavlink.heartbeat import heartbeat
from onboard.mavlink.link import Message
from onboard.mavlink.vehicle_api import CommandOutcome, Telemetry

ACCEPTED, DENIED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
MSG_HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = mavlink2.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
MSG_LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GPS_RAW_INT = mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT
MSG_GLOBAL_POSITION_INT = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_BATTERY_STATUS = mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS
MSG_NAMED_VALUE_FLOAT = mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
MSG_AUTOPILOT_VERSION = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ESTIMATOR_STATUS = mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS

DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_HEARTBEAT: 1.0,
    MSG_SYS_STATUS: 1.0,
    MSG_ATTITUDE: 50.0,
    MSG_LOCAL_POSITION_NED: 50.0,
    MSG_GPS_RAW_INT: 5.0,
    MSG_GLOBAL_POSITION_INT: 5.0,
    MSG_BATTERY_STATUS: 1.0,
    MSG_NAMED_VALUE_FLOAT: 10.0,
    MSG_ESTIMATOR_STATUS: 5.0,
    sm.MSG_MISSION_CURRENT: 1.0,
}
"""Streams sent without being asked (Hz); every one of them can be re-timed or disabled.
EXTENDED_SYS_STATE, HOME_POSITION and CURRENT_MODE stream only when asked for (MAVSDK asks for
EXTENDED_SYS_STATE at 1 Hz)."""
MIN_INTERVAL_US = 5_000  # 200 Hz
MAX_INTERVAL_US = 60_000_000  # one a minute
NAME_CHARS = 10  # NAMED_VALUE_FLOAT.name
EARTH_RADIUS_M = 6_378_137.0
UINT16_MAX = 0xFFFF
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
)
"""AUTOPILOT_VERSION.capabilities, each one true: MAVLink 2, MISSION_ITEM and MISSION_ITEM_INT
(both are answered), REAL32 parameters (C cast and bytewise encodings agree on them),
COMMAND_INT and SET_POSITION_TARGET_LOCAL_NED. Not set: fence and rally missions, FTP, terrain,
global-frame setpoints, flight termination, compass calibration, parameter extensions
(MAV_PROTOCOL_CAPABILITY has no bit for signing)."""

_S = mavlink2
_IMU_BITS = _S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_GPS_BITS = _S.MAV_SYS_STATUS_SENSOR_GPS
_MOTOR_BITS = _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_AHRS_BITS = _S.MAV_SYS_STATUS_AHRS
_RC_BITS = _S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER


def _ms(t_s: float) -> int:
    return int(max(0.0, t_s) * 1000.0) & 0xFFFFFFFF


def _clamp_int(value: float, lo: int, hi: int, unknown: int) -> int:
    if not math.isfinite(value):
        return unknown
    return int(min(max(round(value), lo), hi))


def _f(value: float) -> float:
    """A float32-safe value (non-finite stays as is; huge values are clamped)."""
    if math.isfinite(value):
        return min(max(value, -3.0e38), 3.0e38)
    return value


def sensor_bits(t: Telemetry) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, healthy): a present sensor is enabled; health is true
    only for a present, healthy sensor. The estimator counts as AHRS (always present); the
    arming checks are PREARM_CHECK (healthy when they pass, as ArduPilot reports). There is
    no geofence; its health bit means "not breached" and is set, as ArduPilot does (otherwise
    MAVProxy announces a fence breach)."""
    s = t.sensors
    present = enabled = _AHRS_BITS | _S.MAV_SYS_STATUS_PREARM_CHECK
    health = (_AHRS_BITS if s.estimator_healthy else 0) | _S.MAV_SYS_STATUS_GEOFENCE
    if s.prearm_ok:
        health |= _S.MAV_SYS_STATUS_PREARM_CHECK
    for is_present, healthy, bits in (
        (s.imu_present, s.imu_healthy, _IMU_BITS),
        (s.gps_present, s.gps_healthy, _GPS_BITS),
        (s.motors_present, s.motors_healthy, _MOTOR_BITS),
        (s.rc_present, s.rc_present, _RC_BITS),
    ):
        if is_present:
            present |= bits
            enabled |= bits
            if healthy:
                health |= bits
    return present, enabled, health


def sys_status(t: Telemetry, errors_comm: int = 0) -> Message:
    present, enabled, health = sensor_bits(t)
    return _S.MAVLink_sys_status_message(
        present,
        enabled,
        health,
        _clamp_int(t.loop_load_pct * 10.0, 0, 1000, 0),
        _clamp_int(t.battery_voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),
        _clamp_int(t.battery_current_a * 100.0, -32768, 32767, -1),
        -1,
        0,
        min(int(errors_comm), UINT16_MAX),
        min(int(t.loop_overruns), UINT16_MAX),
        0,
        0,
        0,
    )


def attitude(t: Telemetry) -> Message:
    return _S.MAVLink_attitude_message(
        _ms(t.time_s), 0.0, _f(t.phi_rad), 0.0, 0.0, _f(t.phid_rad_s), 0.0
    )


def local_position_ned(t: Telemetry) -> Message:
    return _S.MAVLink_local_position_ned_message(
        _ms(t.time_s), _f(t.x_m), 0.0, 0.0, _f(t.vx_m_s), 0.0, 0.0
    )


def gps_raw_int(t: Telemetry) -> Message:
    fix = int(t.gps_fix_type)
    lat = _clamp_int(t.lat_deg * 1e7, -900_000_000, 900_000_000, 0) if fix >= 2 else 0
    lon = _clamp_int(t.lon_deg * 1e7, -1_800_000_000, 1_800_000_000, 0) if fix >= 2 else 0
    return _S.MAVLink_gps_raw_int_message(
        int(max(0.0, t.time_s) * 1e6),
        fix,
        lat,
        lon,
        _clamp_int(t.alt_m * 1000.0, -(2**31), 2**31 - 1, 0) if fix >= 3 else 0,
        _clamp_int(t.gps_hdop * 100.0, 0, UINT16_MAX - 1, UINT16_MAX) if t.gps_hdop > 0
        else UINT16_MAX,
        UINT16_MAX,
        _clamp_int(t.gps_speed_m_s * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        UINT16_MAX,
        min(max(int(t.gps_satellites), 0), 254) if fix > 0 or t.gps_satellites else 255,
    )


def global_position(t: Telemetry) -> tuple[float, float, float] | None:
    """(lat, lon, alt) of the robot: the origin moved x north, else the GNSS fix, else None."""
    if math.isfinite(t.origin_lat_deg) and math.isfinite(t.origin_lon_deg):
        lat = t.origin_lat_deg + math.degrees(t.x_m / EARTH_RADIUS_M)
        alt = t.origin_alt_m if math.isfinite(t.origin_alt_m) else 0.0
        return lat, t.origin_lon_deg, alt
    if t.gps_fix_type >= 3 and math.isfinite(t.lat_deg) and math.isfinite(t.lon_deg):
        return t.lat_deg, t.lon_deg, t.alt_m if math.isfinite(t.alt_m) else 0.0
    return None


def global_position_int(t: Telemetry) -> Message | None:
    pos = global_position(t)
    if pos is None:
        return None
    lat, lon, alt = pos
    return _S.MAVLink_global_position_int_message(
        _ms(t.time_s),
        _clamp_int(lat * 1e7, -900_000_000, 900_000_000, 0),
        _clamp_int(lon * 1e7, -1_800_000_000, 1_800_000_000, 0),
        _clamp_int(alt * 1000.0, -(2**31), 2**31 - 1, 0),
        0,
        _clamp_int(t.vx_m_s * 100.0, -32768, 32767, 0),
        0,
        0,
        0,  # heading: forward is north
    )


def estimator_status(t: Telemetry) -> Message:
    """ESTIMATOR_STATUS: the EKF's solution flags and test ratios (MAVProxy's and QGC's EKF
    status; the pendulum angle is the "attitude", the forward axis the horizontal plane)."""
    e = t.estimator
    return _S.MAVLink_estimator_status_message(
        int(max(0.0, t.time_s) * 1e6), e.flags, _f(e.vel_ratio), _f(e.pos_horiz_ratio),
        0.0, 0.0, 0.0, 0.0, _f(e.pos_horiz_accuracy_m), 0.0,
    )  # fmt: skip


def battery_status(t: Telemetry) -> Message | None:
    """The drive bus as the battery; None while its voltage is unknown (cell 0 = UINT16_MAX
    would read as 65.535 V: MAVSDK shows that)."""
    if not math.isfinite(t.battery_voltage_v):
        return None
    voltages = [UINT16_MAX] * 10
    voltages[0] = _clamp_int(t.battery_voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX)
    return _S.MAVLink_battery_status_message(
        0,
        _S.MAV_BATTERY_FUNCTION_ALL,
        _S.MAV_BATTERY_TYPE_UNKNOWN,
        32767,  # temperature unknown
        voltages,
        _clamp_int(t.battery_current_a * 100.0, -32768, 32767, -1),
        -1,
        -1,
        -1,
    )


def named_values(t: Telemetry) -> list[tuple[str, float]]:
    """Controller internals: torque and reference first, then the controller's diagnostics
    (names cut to 10 characters, first occurrence wins)."""
    out: dict[str, float] = {}
    core = (
        ("tau_nm", t.torque_nm),
        ("x_ref_m", t.reference_x_m),
        ("v_ref_m_s", t.reference_v_m_s),
        ("phi_ref", t.reference_phi_rad),
    )
    for name, value in (*core, *t.diagnostics):
        key = str(name)[:NAME_CHARS]
        if key and key not in out:
            out[key] = float(value)
    return list(out.items())


def named_value_floats(t: Telemetry) -> list[Message]:
    return [
        _S.MAVLink_named_value_float_message(
            _ms(t.time_s), name.encode("ascii", errors="replace"), _f(value)
        )
        for name, value in named_values(t)
    ]


def flight_sw_version() -> int:
    """The distribution's version as MAVLink's 0xMMmmpp<type> (type DEV for 0.x)."""
    try:
        text = metadata.version("spherepilot")
    except metadata.PackageNotFoundError:
        return 0
    parts = [int(p) if p.isdigit() else 0 for p in text.split(".")[:3]] + [0, 0, 0]
    kind = _S.FIRMWARE_VERSION_TYPE_DEV if parts[0] == 0 else _S.FIRMWARE_VERSION_TYPE_OFFICIAL
    return (parts[0] & 0xFF) << 24 | (parts[1] & 0xFF) << 16 | (parts[2] & 0xFF) << 8 | kind


def autopilot_version(uid: int) -> Message:
    zeros8 = [0] * 8
    return _S.MAVLink_autopilot_version_message(
        CAPABILITIES, flight_sw_version(), 0, 0, 0, zeros8, zeros8, zeros8, 0, 0,
        uid & 0xFFFFFFFFFFFFFFFF,
    )


def timesync_reply(msg: Message, now_ns: int) -> Message | None:
    """The answer to a TIMESYNC request (tc1 == 0): tc1 = our time, ts1 echoed; else None."""
    if msg.tc1 != 0:
        return None
    return _S.MAVLink_timesync_message(int(now_ns), int(msg.ts1))


_Builder = Callable[[Telemetry, int], Sequence[Message]]


def _one(fn: Callable[[Telemetry], Message | None]) -> _Builder:
    def build(t: Telemetry, _errors: int) -> Sequence[Message]:
        m = fn(t)
        return [] if m is None else [m]

    return build


BUILDERS: dict[int, _Builder] = {
    MSG_HEARTBEAT: _one(heartbeat),
    MSG_SYS_STATUS: lambda t, errors: [sys_status(t, errors)],
    MSG_ATTITUDE: _one(attitude),
    MSG_LOCAL_POSITION_NED: _one(local_position_ned),
    MSG_GPS_RAW_INT: _one(gps_raw_int),
    MSG_GLOBAL_POSITION_INT: _one(global_position_int),
    MSG_BATTERY_STATUS: _one(battery_status),
    MSG_ESTIMATOR_STATUS: _one(estimator_status),
    MSG_NAMED_VALUE_FLOAT: lambda t, _errors: named_value_floats(t),
    sm.MSG_EXTENDED_SYS_STATE: _one(sm.extended_sys_state),
    sm.MSG_HOME_POSITION: _one(sm.home_position),
    sm.MSG_MISSION_CURRENT: _one(sm.mission_current),
    sm.MSG_CURRENT_MODE: _one(sm.current_mode),
}
"""Every message that can be streamed or requested from the snapshot."""


@dataclass(slots=True)
class _Stream:
    default_us: int | None
    interval_us: int | None
    next_due_s: float = 0.0


class TelemetryStreams:
    """Which stream is due when (thread-safe: commands retime, the scheduler polls)."""

    def __init__(self, rates_hz: dict[int, float] | None = None) -> None:
        rates = dict(DEFAULT_RATES_HZ)
        rates.update(rates_hz or {})
        self._lock = threading.Lock()
        self._streams: dict[int, _Stream] = {}
        for msg_id in BUILDERS:
            hz = rates.get(msg_id, 0.0)
            default = int(round(1e6 / hz)) if hz > 0 else None
            self._streams[msg_id] = _Stream(default, default)

    def interval_us(self, msg_id: int) -> int | None:
        """The interval in force (None = disabled or not a stream)."""
        with self._lock:
            s = self._streams.get(msg_id)
            return None if s is None else s.interval_us

    def set_interval(self, msg_id: float, interval_us: float, now_s: float) -> CommandOutcome:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default, else
        [MIN_INTERVAL_US, MAX_INTERVAL_US]; anything else is DENIED with a reason."""
        if msg_id != int(msg_id) or int(msg_id) not in self._streams:
            return CommandOutcome(DENIED, f"Message {msg_id:g} cannot be streamed")
        mid = int(msg_id)
        if interval_us == -1:
            if mid == MSG_HEARTBEAT:
                return CommandOutcome(DENIED, "HEARTBEAT cannot be disabled")
            new: int | None = None
        elif interval_us == 0:
            new = self._streams[mid].default_us
        elif MIN_INTERVAL_US <= interval_us <= MAX_INTERVAL_US:
            new = int(round(interval_us))
        else:
            return CommandOutcome(
                DENIED,
                f"Interval {interval_us:g} us: use -1, 0 or {MIN_INTERVAL_US}-{MAX_INTERVAL_US}",
            )
        with self._lock:
            stream = self._streams[mid]
            stream.interval_us = new
            stream.next_due_s = now_s
        return CommandOutcome(ACCEPTED)

    def due(self, now_s: float) -> list[int]:
        """Message ids due now (their next time advances on a fixed grid, without drift)."""
        out = []
        with self._lock:
            for msg_id, s in self._streams.items():
                if s.interval_us is None or now_s < s.next_due_s:
                    continue
                out.append(msg_id)
                period = s.interval_us * 1e-6
                s.next_due_s += period
                if s.next_due_s <= now_s:  # fell behind (or first run): restart the grid
                    s.next_due_s = now_s + period
        return out

    def next_deadline(self) -> float:
        """The earliest time any stream is due (inf when all are disabled)."""
        with self._lock:
            times = [s.next_due_s for s in self._streams.values() if s.interval_us is not None]
        return min(times, default=math.inf)


def build(msg_id: int, t: Telemetry, errors_comm: int = 0) -> list[Message]:
    """The messages for ``msg_id`` from snapshot ``t`` ([] when there is nothing to say)."""
    builder = BUILDERS.get(msg_id)
    return [] if builder is None else list(builder(t, errors_comm))
