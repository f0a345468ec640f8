"""MAV_CMD_INJECT_FAILURE (420), as PX4's failure injection: faults in the ESTIMATOR's inputs.

To test the estimator failsafe on a real or simulated robot. With ``SYS_FAILURE_EN = 1`` (as
PX4's parameter; the injected failures themselves live in memory only) a ground station may
make the estimator's
view of a sensor ``OFF`` (no samples), ``STUCK`` (the sample at the injection repeated, newly
stamped) or, for the IMU, ``WRONG`` (pitch off by ``WRONG_PITCH_RAD``), and restore it with
``OK``. The raw samples (what the failsafe brakes on, and the onboard log's raw columns) are
untouched: the fault is the estimator's alone, as in a filter that stopped believing its
sensors.

Units (``param1``): ``FAILURE_UNIT_SENSOR_GYRO`` or ``_ACCEL`` the IMU, ``_GPS`` the RTK
receiver, ``FAILURE_UNIT_SYSTEM_MOTOR`` the drive encoder; ``param2`` the type; ``param3``
the instance (0 = all; there is one of each).
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink2

from onboard.params import Param
from onboard.protocols.nmea import Gga, Gst, Vtg
from onboard.protocols.xbus import EulerAngles, ImuSample

WRONG_PITCH_RAD = math.radians(20.0)

FAILURE_PARAMS = (
    Param("SYS_FAILURE_EN", 0.0, 0.0, 1.0, "", "Failure injection (MAV_CMD_INJECT_FAILURE) "
          "into the estimator's inputs: 0 refused, 1 allowed (for tests)", integer=True),
)  # fmt: skip


class Unit(Enum):
    IMU = "IMU"
    RTK = "RTK"
    ENCODER = "encoder"


UNITS = {
    mavlink2.FAILURE_UNIT_SENSOR_GYRO: Unit.IMU,
    mavlink2.FAILURE_UNIT_SENSOR_ACCEL: Unit.IMU,
    mavlink2.FAILURE_UNIT_SENSOR_GPS: Unit.RTK,
    mavlink2.FAILURE_UNIT_SYSTEM_MOTOR: Unit.ENCODER,
}
OK, OFF = mavlink2.FAILURE_TYPE_OK, mavlink2.FAILURE_TYPE_OFF
STUCK, WRONG = mavlink2.FAILURE_TYPE_STUCK, mavlink2.FAILURE_TYPE_WRONG
TYPE_NAMES = {OK: "OK", OFF: "OFF", STUCK: "STUCK", WRONG: "WRONG"}

Fix = tuple[Gga, Vtg | None, Gst | None]


class FailureInjector:
    """The injected failure of each unit and the samples the estimator gets through it."""

    def __init__(self) -> None:
        self._types = {unit: OK for unit in Unit}
        self._held: dict[Unit, object] = {}
        self.active = False
        """Some unit has a failure (else the samples need not go through the injector)."""

    def inject(self, unit_code: float, type_code: float, instance: float) -> str | None:
        """Apply a command's parameters; the refusal's reason, or None when applied."""
        unit = UNITS.get(int(unit_code)) if float(unit_code).is_integer() else None
        if unit is None:
            return f"failure unit {unit_code:g} not supported (gyro/accel, GPS, motor)"
        kind = int(type_code) if float(type_code).is_integer() else -1
        allowed = (OK, OFF, STUCK, WRONG) if unit is Unit.IMU else (OK, OFF, STUCK)
        if kind not in allowed:
            names = ", ".join(TYPE_NAMES[k] for k in allowed)
            return f"failure type {type_code:g} not supported for the {unit.value} ({names})"
        if instance not in (0.0, 1.0):
            return f"there is one {unit.value} (instance 0 or 1, not {instance:g})"
        self._types[unit] = kind
        self._held.pop(unit, None)
        self.active = any(k != OK for k in self._types.values())
        return None

    def describe(self, unit_code: float) -> str:
        unit = UNITS[int(unit_code)]
        return f"{unit.value} {TYPE_NAMES[self._types[unit]]}"

    def imu(self, sample: ImuSample) -> ImuSample | None:
        kind = self._types[Unit.IMU]
        if kind == OK:
            return sample
        if kind == OFF:
            return None
        if kind == STUCK:
            held = self._held.setdefault(Unit.IMU, sample)
            return held if isinstance(held, ImuSample) else sample
        euler = sample.euler
        if euler is None:
            return sample
        return replace(sample, euler=EulerAngles(euler.roll_rad, euler.pitch_rad +
                                                 WRONG_PITCH_RAD, euler.yaw_rad))

    def encoder(self, pos_rad: float, vel_rad_s: float) -> tuple[float, float] | None:
        return self._through(Unit.ENCODER, (pos_rad, vel_rad_s))  # type: ignore[return-value]

    def rtk(self, fix: Fix) -> Fix | None:
        return self._through(Unit.RTK, fix)  # type: ignore[return-value]

    def _through(self, unit: Unit, value: object) -> object | None:
        kind = self._types[unit]
        if kind == OK:
            return value
        if kind == OFF:
            return None
        return self._held.setdefault(unit, value)
