"""An emulated Xsens MTi-300 AHRS: MTData2 packets at 400 Hz of SIMULATED time, as bytes.

Packet items: PacketCounter, SampleTimeFine (10 kHz ticks of simulated time), Quaternion and
EulerAngles (either may be switched off), Acceleration, RateOfTurn, StatusWord, encoded with
:mod:`onboard.protocols.xbus` (float32, ENU).

Frames and signs. The IMU sits on the main frame, which swings with the pendulum (docs/paper.md
s. 1: IMU pitch measures ``phi``). Default mounting ``x_forward``: sensor x along the robot's
forward axis, y to its left, z up when ``phi = 0``. Xsens Euler angles are ZYX in ENU, and a
positive pitch about y (left) turns the nose DOWN, while a positive ``phi`` (pendulum swung
forward) turns the frame nose UP, so with ``x_forward``::

    pitch_rad = -phi        rate_of_turn.y = -phid        yaw = 90 deg - heading
    acceleration = R^T (a - g)  (specific force: +9.81 m/s^2 on z at rest)

Mounting ``x_backward`` (x aft, y right, z up) gives ``pitch_rad = +phi``, ``rate.y = +phid``
and yaw + 180 deg. ``heading_deg`` is the robot's forward axis, clockwise from true north.

Noise (MTi-300 data sheet, seeded): gyro white noise 0.01 deg/s/sqrt(Hz) and bias instability
10 deg/h (Gauss-Markov, 100 s), accelerometer 60 ug/sqrt(Hz) and 15 ug bias, orientation
errors 0.25 deg roll/pitch and 1 deg heading (Gauss-Markov, 20 s: a slowly varying error).
Values beyond the ranges (450 deg/s, 200 m/s^2) are clipped and flagged in the StatusWord.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from onboard.protocols import xbus
from sim_bridge.emulators.motion import Motion, MotionHistory
from sim_bridge.emulators.noise import GaussMarkov, NormalSource, white_sigma
from sim_bridge.emulators.windows import Window, inside

_EPS_S = 1e-9
_G0 = 9.80665
STATUS_SELFTEST = 0x1
STATUS_FILTER_VALID = 0x2
STATUS_CLIP_ACC_X = 0x100  # ClipAccX/Y/Z: bits 8..10, ClipGyrX/Y/Z: bits 11..13
STATUS_CLIP_GYR_X = 0x800
_ACK: dict[int, int] = {xbus.Mid.GOTO_CONFIG: 0x31, xbus.Mid.GOTO_MEASUREMENT: 0x11}


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """Output, mounting and noise of the emulated IMU (data-sheet units where named so)."""

    rate_hz: float = 400.0
    heading_deg: float = 0.0
    mounting: Literal["x_forward", "x_backward"] = "x_forward"
    lever_arm_m: float = 0.0  # sensor distance from the axle, along the frame towards the bob
    gravity_m_s2: float = 9.81
    quaternion: bool = True
    euler: bool = True
    gyro_noise_deg_s_rthz: float = 0.01
    gyro_bias_deg_h: float = 10.0
    gyro_bias_tau_s: float = 100.0
    accel_noise_ug_rthz: float = 60.0
    accel_bias_ug: float = 15.0
    accel_bias_tau_s: float = 100.0
    roll_pitch_error_deg: float = 0.25
    heading_error_deg: float = 1.0
    attitude_error_tau_s: float = 20.0
    gyro_range_deg_s: float = 450.0
    accel_range_m_s2: float = 200.0
    dropouts: tuple[Window, ...] = ()

    def __post_init__(self) -> None:
        if self.rate_hz <= 0.0:
            raise ValueError("IMU rate_hz must be > 0")
        if self.mounting not in ("x_forward", "x_backward"):
            raise ValueError(f"unknown IMU mounting {self.mounting!r}")


@dataclass(slots=True)
class ImuStats:
    """Counters of the emulated IMU."""

    samples: int = 0  # produced (PacketCounter advanced)
    sent: int = 0
    dropped_dropout: int = 0
    dropped_config_mode: int = 0
    clipped: int = 0
    commands: int = 0  # Xbus messages received from the host


class ImuEmulator:
    """MTData2 stream of the plant's frame motion; ``poll(now_s, history)`` returns the packets
    whose sample instant ``k / rate_hz`` has been reached."""

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        c = self.config = config
        self.stats = ImuStats()
        n = self._normal = NormalSource(rng)
        deg = math.radians
        self._gyro_sigma = deg(white_sigma(c.gyro_noise_deg_s_rthz, c.rate_hz))
        self._accel_sigma = white_sigma(c.accel_noise_ug_rthz * 1e-6 * _G0, c.rate_hz)
        gb, ab = deg(c.gyro_bias_deg_h / 3600.0), c.accel_bias_ug * 1e-6 * _G0
        self._gyro_bias = [GaussMarkov(gb, c.gyro_bias_tau_s, n) for _ in range(3)]
        self._accel_bias = [GaussMarkov(ab, c.accel_bias_tau_s, n) for _ in range(3)]
        rp, hd, tau = deg(c.roll_pitch_error_deg), deg(c.heading_error_deg), c.attitude_error_tau_s
        self._att_err = [GaussMarkov(rp, tau, n), GaussMarkov(rp, tau, n), GaussMarkov(hd, tau, n)]
        self._sign = -1.0 if c.mounting == "x_forward" else 1.0
        yaw = math.pi / 2.0 - deg(c.heading_deg) + (0.0 if c.mounting == "x_forward" else math.pi)
        self._yaw_rad = math.remainder(yaw, 2.0 * math.pi)
        self._k = 0
        self._deframer = xbus.XbusDeframer()
        self.measuring = True

    @property
    def next_due_s(self) -> float:
        """Instant of the next sample."""
        return self._k / self.config.rate_hz

    def poll(self, now_s: float, history: MotionHistory) -> list[bytes]:
        """Encode every sample due by ``now_s`` (noise advances even when nothing is sent)."""
        out: list[bytes] = []
        st = self.stats
        while self._k / self.config.rate_hz <= now_s + _EPS_S:
            t = self._k / self.config.rate_hz
            sample = self.sample(self._k, history.at(t))
            self._k += 1
            st.samples += 1
            if inside(self.config.dropouts, t):
                st.dropped_dropout += 1
            elif not self.measuring:
                st.dropped_config_mode += 1
            else:
                st.sent += 1
                out.append(xbus.encode_mtdata2(sample))
        return out

    def sample(self, k: int, m: Motion) -> xbus.ImuSample:
        """Sample ``k`` of motion ``m`` (true values + noise), in SI units."""
        c, n, dt = self.config, self._normal, 1.0 / self.config.rate_hz
        s = self._sign
        er, ep, ey = (e.step(dt) for e in self._att_err)
        pitch_true = s * m.phi_rad
        roll, pitch, yaw = er, pitch_true + ep, math.remainder(self._yaw_rad + ey, 2 * math.pi)
        # specific force of the sensor point in the heading-aligned frame (fwd/left/up)
        d, sp, cp = c.lever_arm_m, math.sin(m.phi_rad), math.cos(m.phi_rad)
        w2 = m.phid_rad_s * m.phid_rad_s
        ax = m.xdd_m_s2 + d * (m.phidd_rad_s2 * cp - w2 * sp)
        az = m.zdd_m_s2 + d * (m.phidd_rad_s2 * sp + w2 * cp) + c.gravity_m_s2
        if s > 0.0:  # x aft: heading frame turned by 180 deg
            ax = -ax
        cq, sq = math.cos(pitch_true), math.sin(pitch_true)
        acc = [cq * ax - sq * az, 0.0, sq * ax + cq * az]
        gyro = [0.0, s * m.phid_rad_s, 0.0]
        status = STATUS_SELFTEST | STATUS_FILTER_VALID
        acc_lim, gyr_lim = c.accel_range_m_s2, math.radians(c.gyro_range_deg_s)
        for i in range(3):
            a = acc[i] + self._accel_bias[i].step(dt) + self._accel_sigma * n()
            g = gyro[i] + self._gyro_bias[i].step(dt) + self._gyro_sigma * n()
            if abs(a) > acc_lim:
                a, status = math.copysign(acc_lim, a), status | STATUS_CLIP_ACC_X << i
            if abs(g) > gyr_lim:
                g, status = math.copysign(gyr_lim, g), status | STATUS_CLIP_GYR_X << i
            acc[i], gyro[i] = a, g
        if status & 0x3F00:
            self.stats.clipped += 1
        ticks = round(k * 10_000 / c.rate_hz)
        return xbus.ImuSample(
            packet_counter=k & 0xFFFF,
            sample_time_us=(ticks & 0xFFFF_FFFF) * xbus.SAMPLE_TIME_FINE_TICK_US,
            quaternion=_quaternion(roll, pitch, yaw) if c.quaternion else None,
            euler=xbus.EulerAngles(roll, pitch, yaw) if c.euler else None,
            acceleration_m_s2=xbus.Vector3(*acc),
            rate_of_turn_rad_s=xbus.Vector3(*gyro),
            status_word=status,
        )

    def feed_input(self, data: bytes) -> list[bytes]:
        """Bytes the host wrote to the port: GoToConfig / GoToMeasurement are acknowledged
        (MTData2 stops / resumes), ReqDID answered; anything else is ignored."""
        out: list[bytes] = []
        for msg in self._deframer.feed(data):
            if not isinstance(msg, xbus.XbusMessage):
                continue
            self.stats.commands += 1
            if msg.mid in _ACK:
                self.measuring = msg.mid == xbus.Mid.GOTO_MEASUREMENT
                out.append(xbus.encode_frame(_ACK[msg.mid]))
            elif msg.mid == xbus.Mid.REQ_DID:
                out.append(xbus.encode_frame(xbus.Mid.DEVICE_ID, (0x03_80_0001).to_bytes(4, "big")))
        return out


def _quaternion(roll: float, pitch: float, yaw: float) -> xbus.Quaternion:
    """ZYX Euler angles -> unit quaternion (w, x, y, z), sensor to ENU."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return xbus.Quaternion(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
