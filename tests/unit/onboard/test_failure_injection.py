"""MAV_CMD_INJECT_FAILURE: refused unless SYS_FAILURE_EN, then applied to the estimator's view."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from onboard.protocols.xbus import EulerAngles, ImuSample
from onboard.sensors.failure_injection import WRONG_PITCH_RAD, FailureInjector

GYRO, GPS, MOTOR = (mavlink2.FAILURE_UNIT_SENSOR_GYRO, mavlink2.FAILURE_UNIT_SENSOR_GPS,
                    mavlink2.FAILURE_UNIT_SYSTEM_MOTOR)  # fmt: skip
OK, OFF = mavlink2.FAILURE_TYPE_OK, mavlink2.FAILURE_TYPE_OFF
STUCK, WRONG = mavlink2.FAILURE_TYPE_STUCK, mavlink2.FAILURE_TYPE_WRONG


def sample(pitch: float) -> ImuSample:
    return ImuSample(euler=EulerAngles(0.0, pitch, 0.0))


def test_each_type_changes_what_the_estimator_gets() -> None:
    f = FailureInjector()
    assert f.imu(sample(0.1)) == sample(0.1) and not f.active
    assert f.inject(GYRO, WRONG, 0) is None and f.active
    wrong = f.imu(sample(0.1))
    assert wrong is not None and wrong.euler is not None
    assert wrong.euler.pitch_rad == 0.1 + WRONG_PITCH_RAD
    assert f.inject(GYRO, STUCK, 0) is None
    assert f.imu(sample(0.1)) == sample(0.1) and f.imu(sample(0.3)) == sample(0.1)
    assert f.inject(MOTOR, OFF, 0) is None and f.encoder(1.0, 2.0) is None
    assert f.inject(GPS, STUCK, 1) is None
    assert f.describe(GPS) == "RTK STUCK"
    for unit in (GYRO, MOTOR, GPS):
        assert f.inject(unit, OK, 0) is None
    assert not f.active and f.encoder(1.0, 2.0) == (1.0, 2.0)


def test_unknown_units_types_and_instances_are_refused_with_a_reason() -> None:
    f = FailureInjector()
    assert "unit 99" in (f.inject(99, OFF, 0) or "")
    assert "not supported for the RTK" in (f.inject(GPS, WRONG, 0) or "")
    assert "type 2.5" in (f.inject(GYRO, 2.5, 0) or "")
    assert "instance" in (f.inject(GYRO, OFF, 3) or "")
    assert not f.active

