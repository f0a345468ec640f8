"""Each tick's new sensor samples: the raw values (the estimator failsafe's and the onboard
log's) and, through the failure injector, the estimator's inputs.

A sample is new when its frame count (encoder), sequence (IMU) or reception time (GGA) changed
since the last tick. On the wall clock an encoder sample is as old as its frame's reception
stamp says (lockstep: the period's frames are the tick's).
"""

from __future__ import annotations

import math

from onboard.drivers import ImuReader, RtkReader
from onboard.drivers.drive_types import DriveSnapshot
from onboard.sensors.failure_injection import FailureInjector
from onboard.sensors.inputs import SensorInputs


class SensorReadout:
    """``read`` once per tick; ``raw`` holds the last raw samples (NaN before the first)."""

    def __init__(self, inputs: SensorInputs, failures: FailureInjector, *,
                 stamp_by_reception: bool) -> None:
        self._inputs, self._failures = inputs, failures
        self._stamp_by_reception = stamp_by_reception
        self._seen = {"encoder": -1, "imu": -1, "rtk": -1.0}
        self.raw = {"enc_pos_rad": math.nan, "enc_vel_rad_s": math.nan, "imu_pitch_rad": math.nan,
                    "imu_rate_rad_s": math.nan, "imu_t_s": -math.inf}

    def read(self, t_s: float, drive: DriveSnapshot, imu: ImuReader | None,
             rtk: RtkReader | None) -> None:
        """Feed this tick's new samples of drive 0's encoder, the IMU and the RTK (through
        the failure injector while it has a failure)."""
        failures = self._failures
        position = drive.pos_rad
        if drive.encoder_frames != self._seen["encoder"] and position is not None:
            self._seen["encoder"] = drive.encoder_frames
            velocity = drive.vel_rad_s
            if velocity is None:
                velocity = 0.0
            self.raw["enc_pos_rad"], self.raw["enc_vel_rad_s"] = position, velocity
            t_m = t_s
            if self._stamp_by_reception and drive.encoder_stamp_s is not None:
                t_m = t_s - max(0.0, drive.time_s - drive.encoder_stamp_s)
            if not failures.active:  # the common case: no hook to go through
                self._inputs.encoder(t_m, position, velocity)
            elif (encoder := failures.encoder(position, velocity)) is not None:
                self._inputs.encoder(t_m, *encoder)
        if imu is not None:
            latest = imu.latest()
            if latest is not None and latest.sequence != self._seen["imu"]:
                self._seen["imu"] = latest.sequence
                measured_at_s = self._inputs.imu_measured_at(t_s, latest.device_time_s)
                if latest.sample.euler is not None:
                    self.raw["imu_pitch_rad"] = latest.sample.euler.pitch_rad
                    self.raw["imu_t_s"] = measured_at_s
                rate = latest.sample.rate_of_turn_rad_s
                self.raw["imu_rate_rad_s"] = rate.y if rate is not None else math.nan
                sample = failures.imu(latest.sample) if failures.active else latest.sample
                if sample is not None:
                    self._inputs.imu(measured_at_s, sample)
        if rtk is not None:
            fix = rtk.latest()
            if fix.gga is not None and fix.gga_rx_time_s != self._seen["rtk"]:
                self._seen["rtk"] = fix.gga_rx_time_s or 0.0
                if not failures.active:
                    self._inputs.rtk(t_s, fix.gga, fix.vtg, fix.gst)
                elif (injected := failures.rtk((fix.gga, fix.vtg, fix.gst))) is not None:
                    self._inputs.rtk(t_s, *injected)
