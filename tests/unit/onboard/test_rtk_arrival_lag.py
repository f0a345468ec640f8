"""RTK epochs that arrive late (a reader that fell behind) are referred to when they were
measured, from their GGA time, instead of being taken as current."""

from __future__ import annotations

from typing import Any

import pytest

from onboard.protocols.nmea import Gga
from onboard.sensors.geo import GeoOrigin
from onboard.sensors.inputs import ArrivalLag, SensorInputs
from onboard.setup.config import Mounting


def test_given_epochs_on_time_then_no_lag_and_a_late_one_shows_its_delay() -> None:
    lag = ArrivalLag()
    utc0 = 43_200.0
    assert [lag.lag_s(100.0 + k * 0.05 + 0.026, utc0 + k * 0.05) for k in range(20)] == \
        pytest.approx([0.0] * 20, abs=1e-9)
    assert lag.lag_s(101.0 + 2.0, utc0 + 1.0) == pytest.approx(2.0 - 0.026)  # 2 s old


def test_given_utc_midnight_then_the_lag_stays_zero() -> None:
    lag = ArrivalLag()
    for k in range(40):
        utc = (86_399.0 + k * 0.05) % 86_400.0
        assert lag.lag_s(5.0 + k * 0.05, utc) == pytest.approx(0.0, abs=1e-6)


def test_given_a_receiver_clock_step_then_the_window_forgets_it() -> None:
    lag = ArrivalLag(window_s=10.0)
    for k in range(200):
        lag.lag_s(k * 0.05, k * 0.05)
    assert lag.lag_s(10.0, 9.0) == pytest.approx(1.0)  # the clock stepped back 1 s
    for k in range(1, 220):
        last = lag.lag_s(10.0 + k * 0.05, 9.0 + k * 0.05)
    assert last == pytest.approx(0.0)


class Recorder:
    def __init__(self) -> None:
        self.rtk: list[tuple[Any, ...]] = []

    def update_rtk(self, *args: Any) -> None:
        self.rtk.append(args)


def test_given_a_late_fix_then_the_estimator_gets_its_measurement_time() -> None:
    est = Recorder()
    inputs = SensorInputs(est, GeoOrigin(), Mounting(rtk_delay_s=0.025))  # type: ignore[arg-type]
    origin = GeoOrigin()

    def fix(utc: float) -> Gga:
        return Gga(utc, origin.lat_deg, origin.lon_deg, 4)

    for k in range(10):
        inputs.rtk(10.0 + k * 0.05 + 0.025, fix(1000.0 + k * 0.05), None, None)
    inputs.rtk(13.0, fix(1000.5), None, None)  # taken at 10.5 s, handed over 2.5 s late
    assert est.rtk[0][0] == pytest.approx(10.0)
    assert est.rtk[-1][0] == pytest.approx(10.5)
