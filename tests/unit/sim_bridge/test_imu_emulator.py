"""The emulated MTi-300: rate and timestamps in simulated time, signs, noise, faults."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from onboard.protocols import xbus
from sim_bridge.emulators.imu import STATUS_CLIP_GYR_X, ImuConfig, ImuEmulator
from sim_bridge.emulators.motion import MotionHistory
from sim_bridge.emulators.windows import Window
from sim_bridge.plant import PlantState

DT = 0.002


def state(t: float = 0.0, x: float = 0.0, xd: float = 0.0, phi: float = 0.0,
          phid: float = 0.0, z: float = 0.2) -> PlantState:
    """A PlantState with the given kinematics (theta rolls without slip)."""
    return PlantState(t, x, xd, z, 0.0, x / 0.2, xd / 0.2, phi, phid, 0.0, 98.0, True)


def drive_history(duration_s: float, motion: Callable[[float], PlantState],
                  poll: Callable[[float, MotionHistory], list[bytes]]) -> list[tuple[float, bytes]]:
    """Step a synthetic motion every DT for ``duration_s``; return (emit time, bytes)."""
    hist = MotionHistory(motion(0.0))
    out: list[tuple[float, bytes]] = []
    for k in range(1, round(duration_s / DT) + 1):
        t = k * DT
        hist.push(motion(t), t)
        out += [(t, b) for b in poll(t, hist)]
    return out


QUIET = ImuConfig(gyro_noise_deg_s_rthz=0.0, gyro_bias_deg_h=0.0, accel_noise_ug_rthz=0.0,
                  accel_bias_ug=0.0, roll_pitch_error_deg=0.0, heading_error_deg=0.0)


def samples(config: ImuConfig, duration_s: float, motion=lambda t: state(t), seed: int = 1,
            imu: ImuEmulator | None = None) -> tuple[list[xbus.ImuSample], xbus.XbusDeframer]:
    imu = imu or ImuEmulator(config, np.random.default_rng(seed))
    packets = drive_history(duration_s, motion, imu.poll)
    deframer = xbus.XbusDeframer()
    out = deframer.feed(b"".join(p for _t, p in packets))
    assert all(isinstance(s, xbus.ImuSample) for s in out)
    return out, deframer  # type: ignore[return-value]


def test_given_1s_of_simulated_time_then_400_packets_with_10khz_sample_times() -> None:
    out, deframer = samples(ImuConfig(), 1.0)
    assert len(out) == 401  # k = 0 .. 400 (t = 0 .. 1.0 inclusive)
    assert deframer.stats.checksum_errors == 0 and deframer.stats.garbage_bytes == 0
    assert [s.packet_counter for s in out] == list(range(401))
    assert [s.sample_time_us for s in out] == [2500 * k for k in range(401)]
    assert all(s.euler and s.quaternion and s.acceleration_m_s2 and s.rate_of_turn_rad_s
               and s.status_word == 0x3 for s in out)


def test_given_the_default_mounting_then_pitch_is_minus_phi_and_gyro_y_minus_phid() -> None:
    out, _ = samples(QUIET, 0.1, lambda t: state(t, phi=0.1 + 0.5 * t, phid=0.5))
    s = out[-1]
    t = s.sample_time_us * 1e-6
    assert s.euler.pitch_rad == pytest.approx(-(0.1 + 0.5 * t), abs=1e-6)
    assert s.euler.roll_rad == pytest.approx(0.0, abs=1e-7)
    assert s.euler.yaw_rad == pytest.approx(math.pi / 2, abs=1e-6)  # heading north = ENU 90 deg
    assert s.rate_of_turn_rad_s.y == pytest.approx(-0.5, abs=1e-6)
    phi = 0.1 + 0.5 * t  # at rest apart from the swing: specific force is gravity, tilted
    assert s.acceleration_m_s2.x == pytest.approx(9.81 * math.sin(phi), abs=1e-4)
    assert s.acceleration_m_s2.z == pytest.approx(9.81 * math.cos(phi), abs=1e-4)
    q = s.quaternion  # same attitude: the sensor x axis in ENU points north and up
    x_axis_enu = (1 - 2 * (q.y**2 + q.z**2), 2 * (q.x * q.y + q.w * q.z),
                  2 * (q.x * q.z - q.w * q.y))
    assert x_axis_enu == pytest.approx((0.0, math.cos(phi), math.sin(phi)), abs=1e-5)


def test_given_x_backward_mounting_then_pitch_is_plus_phi() -> None:
    out, _ = samples(replace(QUIET, mounting="x_backward", heading_deg=90.0), 0.05,
                     lambda t: state(t, phi=0.2, phid=0.3))
    s = out[-1]
    assert s.euler.pitch_rad == pytest.approx(0.2, abs=1e-6)
    assert s.rate_of_turn_rad_s.y == pytest.approx(0.3, abs=1e-6)
    assert s.euler.yaw_rad == pytest.approx(math.pi, abs=1e-6)  # east = 0, facing west (aft)


def test_given_forward_acceleration_then_it_appears_on_x() -> None:
    out, _ = samples(QUIET, 0.2, lambda t: state(t, x=0.5 * 2.0 * t * t, xd=2.0 * t))
    assert out[-1].acceleration_m_s2.x == pytest.approx(2.0, abs=1e-6)
    assert out[-1].acceleration_m_s2.z == pytest.approx(9.81, abs=1e-6)


def test_noise_at_rest_matches_the_data_sheet() -> None:
    out, _ = samples(ImuConfig(), 10.0, seed=7)
    gyro_y = np.array([s.rate_of_turn_rad_s.y for s in out])
    acc_z = np.array([s.acceleration_m_s2.z for s in out])
    gyro_sigma = math.radians(0.01 * math.sqrt(400.0))  # 0.2 deg/s per sample
    acc_sigma = 60e-6 * 9.80665 * math.sqrt(400.0)
    assert np.std(gyro_y) == pytest.approx(gyro_sigma, rel=0.1)
    assert abs(np.mean(gyro_y)) < math.radians(0.02)  # 10 deg/h bias << white noise
    assert np.std(acc_z) == pytest.approx(acc_sigma, rel=0.1)
    assert np.mean(acc_z) == pytest.approx(9.81, abs=0.002)
    pitch = np.degrees([s.euler.pitch_rad for s in out])
    assert np.max(np.abs(pitch)) < 1.5  # 0.25 deg Gauss-Markov: 6 sigma
    assert np.max(np.abs(np.diff(pitch))) < 0.02  # slowly varying, not white


def test_attitude_error_spread_across_seeds_is_about_a_quarter_degree() -> None:
    first = [samples(ImuConfig(), 0.01, seed=s)[0][0].euler.pitch_rad for s in range(200)]
    assert np.degrees(np.std(first)) == pytest.approx(0.25, rel=0.2)


def test_same_seed_same_bytes_other_seed_other_bytes() -> None:
    def stream(seed: int) -> bytes:
        imu = ImuEmulator(ImuConfig(), np.random.default_rng(seed))
        return b"".join(p for _t, p in drive_history(0.2, lambda t: state(t), imu.poll))

    assert stream(3) == stream(3) != stream(4)


def test_given_a_dropout_then_silence_and_the_counter_keeps_counting() -> None:
    out, _ = samples(replace(ImuConfig(), dropouts=(Window(0.1, 0.2),)), 0.3)
    times = [s.sample_time_us for s in out]
    assert not [t for t in times if 100_000 <= t < 200_000]
    i = times.index(200_000)
    assert out[i].packet_counter - out[i - 1].packet_counter == 41


def test_given_goto_config_then_acked_and_silent_until_goto_measurement() -> None:
    imu = ImuEmulator(ImuConfig(), np.random.default_rng(0))
    ack = imu.feed_input(xbus.encode_frame(xbus.Mid.GOTO_CONFIG))
    assert xbus.XbusDeframer().feed(b"".join(ack))[0].mid == 0x31
    assert drive_history(0.1, lambda t: state(t), imu.poll) == []
    imu.feed_input(xbus.encode_frame(xbus.Mid.GOTO_MEASUREMENT))
    assert imu.measuring


def test_given_a_spin_beyond_range_then_clipped_and_flagged() -> None:
    out, _ = samples(QUIET, 0.02, lambda t: state(t, phid=10.0))
    assert out[-1].rate_of_turn_rad_s.y == pytest.approx(-math.radians(450.0), rel=1e-6)
    assert out[-1].status_word & (STATUS_CLIP_GYR_X << 1)
