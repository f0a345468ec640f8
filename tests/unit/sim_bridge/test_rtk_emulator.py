"""The emulated BD982: 20 Hz of simulated time, 25 ms latency, noise, fixes, outages."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from onboard.protocols import nmea
from onboard.sensors.geo import GeoOrigin
from sim_bridge.emulators.motion import MotionHistory
from sim_bridge.emulators.rtk import FixWindow, Jump, RtkConfig, RtkEmulator
from sim_bridge.emulators.windows import Window
from sim_bridge.plant import PlantState

DT = 0.002
UTC0 = 43_200.0
QUIET = RtkConfig(sigma_h_m=0.0, sigma_v_m=0.0, speed_sigma_m_s=0.0)


def state(t: float, x: float = 0.0, xd: float = 0.0, z: float = 0.2) -> PlantState:
    return PlantState(t, x, xd, z, 0.0, x / 0.2, xd / 0.2, 0.0, 0.0, 0.0, 98.0, True)


def rolling(speed: float) -> Callable[[float], PlantState]:
    return lambda t: state(t, x=speed * t, xd=speed)


AT_REST = rolling(0.0)


def run(config: RtkConfig, duration_s: float, motion: Callable[[float], PlantState] = AT_REST,
        seed: int = 1) -> tuple[list[tuple[float, list[nmea.NmeaMessage]]], nmea.NmeaReader]:
    """(emission time, messages) per epoch, and the reader that decoded them all."""
    rtk = RtkEmulator(config, np.random.default_rng(seed))
    hist = MotionHistory(motion(0.0))
    reader = nmea.NmeaReader()
    out = []
    for k in range(1, round(duration_s / DT) + 1):
        t = k * DT
        hist.push(motion(t), t)
        for epoch in rtk.poll(t, hist):
            out.append((t, reader.feed(epoch)))
    return out, reader


def ggas(epochs: list[tuple[float, list[nmea.NmeaMessage]]]) -> list[nmea.Gga]:
    return [m for _t, ms in epochs for m in ms if isinstance(m, nmea.Gga)]


def test_given_2s_then_20hz_epochs_of_gga_vtg_gst_with_clean_checksums() -> None:
    epochs, reader = run(RtkConfig(), 2.0)
    assert len(epochs) == 40  # t_k = 0 .. 1.95 emitted by 1.975
    assert all([type(m) for m in ms] == [nmea.Gga, nmea.Vtg, nmea.Gst] for _t, ms in epochs)
    st = reader.stats
    assert st.checksum_errors == st.malformed == st.garbage_bytes == 0
    times = [g.utc_time_s - UTC0 for g in ggas(epochs)]
    assert times == pytest.approx([0.05 * k for k in range(40)], abs=1e-6)
    assert all(g.fix_quality == nmea.FixQuality.RTK_FIXED and 10 <= g.satellites <= 20
               and 0.5 <= g.hdop <= 1.5 for g in ggas(epochs))


def test_given_25ms_latency_then_a_sample_describes_the_position_before_it_is_emitted() -> None:
    speed, origin = 2.0, GeoOrigin()
    epochs, _ = run(QUIET, 1.0, rolling(speed))
    for emit_s, ms in epochs:
        gga = ms[0]
        assert isinstance(gga, nmea.Gga)
        t_meas = gga.utc_time_s - UTC0
        assert 0.025 <= emit_s - t_meas < 0.025 + DT + 1e-9
        north, east = origin.from_lat_lon(gga.lat_deg, gga.lon_deg)
        assert north == pytest.approx(speed * t_meas, abs=5e-4)  # not speed * emit_s (5 cm on)
        assert east == pytest.approx(0.0, abs=5e-4)


def test_given_heading_east_then_forward_motion_moves_east_and_vtg_agrees() -> None:
    config = replace(QUIET, origin=GeoOrigin(heading_deg=90.0))
    epochs, _ = run(config, 0.5, rolling(1.5))
    gga, vtg = epochs[-1][1][0], epochs[-1][1][1]
    north, east = config.origin.from_lat_lon(gga.lat_deg, gga.lon_deg)
    assert east == pytest.approx(1.5 * (gga.utc_time_s - UTC0), abs=5e-4)
    assert north == pytest.approx(0.0, abs=5e-4)
    assert vtg.speed_m_s == pytest.approx(1.5, abs=1e-3)
    assert math.degrees(vtg.course_true_rad) == pytest.approx(90.0, abs=0.01)


def test_noise_statistics_match_gst() -> None:
    origin = GeoOrigin()
    epochs, _ = run(RtkConfig(), 60.0, seed=5)
    ne = np.array([origin.from_lat_lon(g.lat_deg, g.lon_deg) for g in ggas(epochs)])
    alt = np.array([g.altitude_msl_m for g in ggas(epochs)])
    assert np.std(ne[:, 0]) == pytest.approx(0.008, rel=0.15)
    assert np.std(ne[:, 1]) == pytest.approx(0.008, rel=0.15)
    assert np.std(alt) == pytest.approx(0.015, rel=0.15)
    assert np.mean(alt) == pytest.approx(488.2, abs=0.003)
    gst = [m for _t, ms in epochs for m in ms if isinstance(m, nmea.Gst)]
    assert {(g.lat_sigma_m, g.lon_sigma_m, g.alt_sigma_m) for g in gst} == {(0.008, 0.008, 0.015)}


def test_scripted_fix_changes_and_outage_then_float_then_fixed() -> None:
    config = replace(RtkConfig(), fixes=(FixWindow(1.0, 2.0, 5), FixWindow(2.0, 3.0, 1)),
                     outages=(Window(4.0, 5.0),), refix_s=1.0)
    epochs, reader = run(config, 7.0)
    assert reader.stats.malformed == reader.stats.checksum_errors == 0
    by_time = {round(g.utc_time_s - UTC0, 3): g for g in ggas(epochs)}
    expect = {0.5: 4, 1.5: 5, 2.5: 1, 3.5: 4, 4.5: 0, 5.5: 5, 6.5: 4}
    assert {t: int(by_time[t].fix_quality) for t in expect} == expect
    assert by_time[4.5].lat_deg is None and by_time[4.5].lon_deg is None
    gst_float = [m for _t, ms in epochs for m in ms
                 if isinstance(m, nmea.Gst) and round(m.utc_time_s - UTC0, 3) == 1.5]
    assert gst_float[0].lat_sigma_m == 0.25


def test_dropout_silences_the_receiver() -> None:
    epochs, _ = run(replace(RtkConfig(), dropouts=(Window(1.0, 1.5),)), 2.0)
    emitted = [t for t, _ms in epochs]
    assert not [t for t in emitted if 1.0 <= t < 1.5]
    assert len(epochs) == 40 - 10


def test_position_jump_is_applied_for_its_duration() -> None:
    origin = GeoOrigin()
    config = replace(QUIET, jumps=(Jump(1.0, forward_m=0.5, duration_s=0.5),))
    epochs, _ = run(config, 2.0)
    north = {round(g.utc_time_s - UTC0, 3): origin.from_lat_lon(g.lat_deg, g.lon_deg)[0]
             for g in ggas(epochs)}
    assert north[0.95] == pytest.approx(0.0, abs=5e-4)
    assert north[1.0] == pytest.approx(0.5, abs=5e-4)
    assert north[1.45] == pytest.approx(0.5, abs=5e-4)
    assert north[1.5] == pytest.approx(0.0, abs=5e-4)
