"""Decoded sensor messages -> estimator updates: mounting signs, the test-field frame, latency.

Shared by the vehicle (which takes the messages from its drivers) and the in-process noisy desk
run (which decodes the emulators' bytes itself), so both fuse exactly the same way.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from onboard.estimation import PlanarEstimator
from onboard.protocols.nmea import Gga, Gst, Vtg
from onboard.protocols.xbus import ImuSample
from onboard.sensors.geo import GeoOrigin
from onboard.setup.config import Mounting

# sigma of a fix by GGA quality when no GST came with it (m): none, single, DGPS, -, RTK fixed,
# RTK float
_SIGMA_BY_QUALITY_M = {1: 1.5, 2: 0.5, 4: 0.01, 5: 0.3}
_DAY_S = 86400.0
RTK_LAG_WINDOW_S = 10.0


class ArrivalLag:
    """How much later than the least-delayed epochs of the last ``window_s`` an epoch arrives
    (s, >= 0), from ``received - utc`` of each GGA. A reader that fell behind (a starved
    thread, a backed-up port) hands over old epochs as new ones; an old fix taken as current
    moves the position by speed x delay (the simulated-hour soak: 1.9 m and 3.2 m at 1 m/s,
    through a reacquisition reset). The window follows clock drift and outlives a step of the
    receiver's clock by ``window_s`` at most."""

    def __init__(self, window_s: float = RTK_LAG_WINDOW_S) -> None:
        self.window_s = window_s
        self._offsets: deque[tuple[float, float]] = deque()
        self._last: float | None = None

    def lag_s(self, received_at_s: float, utc_s: float | None) -> float:
        if utc_s is None or not (math.isfinite(utc_s) and math.isfinite(received_at_s)):
            return 0.0
        offset = received_at_s - utc_s
        if self._last is not None:  # continuous across UTC midnight
            offset = self._last + math.remainder(offset - self._last, _DAY_S)
        self._last = offset
        # a monotonic queue: the window's minimum at its head, O(1) per sample (400 Hz IMU)
        window = self._offsets
        while window and window[-1][1] >= offset:
            window.pop()
        window.append((received_at_s, offset))
        while window[0][0] < received_at_s - self.window_s:
            window.popleft()
        return max(0.0, offset - window[0][1])


@dataclass(frozen=True, slots=True)
class RtkPoint:
    """An RTK fix in the test-field frame."""

    x_m: float
    speed_m_s: float | None
    sigma_m: float
    fix_quality: int


class SensorInputs:
    """Feeds a :class:`PlanarEstimator` from decoded messages."""

    def __init__(self, estimator: PlanarEstimator, origin: GeoOrigin, mounting: Mounting) -> None:
        self.estimator = estimator
        self.origin = origin
        self.mounting = mounting
        heading = math.radians(origin.heading_deg)
        self._forward = (math.cos(heading), math.sin(heading))  # (north, east) of local +x
        self.rtk_lag = ArrivalLag()
        self.imu_lag = ArrivalLag()

    def encoder(self, t_s: float, pos_rad: float, vel_rad_s: float) -> None:
        """Drive 0's relative angle ``theta + phi`` (motor shaft, rad) and rate."""
        self.estimator.update_encoder(t_s, pos_rad, vel_rad_s)

    def imu_measured_at(self, received_at_s: float, device_time_s: float | None) -> float:
        """When an IMU sample received at ``received_at_s`` was taken: as late as its device
        clock says it came (:class:`ArrivalLag`; a starved reader hands over old samples, and
        a stale pitch taken as current would reset the pendulum angle to the past)."""
        return received_at_s - self.imu_lag.lag_s(received_at_s, device_time_s)

    def imu(self, t_s: float, sample: ImuSample) -> None:
        """Pitch and pitch rate of the frame (= ``phi``, ``phid`` with the mounting sign), and
        the specific force's magnitude (impacts and flight) and the forward acceleration
        (sensor at the axle: the frame's pitch turns its x/z specific force level)."""
        if sample.euler is None:
            return
        sign = self.mounting.imu_pitch_sign
        rate = None if sample.rate_of_turn_rad_s is None else sign * sample.rate_of_turn_rad_s.y
        pitch = sample.euler.pitch_rad
        acc = sample.acceleration_m_s2
        force = forward = None
        if acc is not None:
            force = math.sqrt(acc.x * acc.x + acc.y * acc.y + acc.z * acc.z)
            # the sensor's x/z specific force turned to the level frame: forward = -sign * it
            forward = -sign * (math.cos(pitch) * acc.x + math.sin(pitch) * acc.z)
        self.estimator.update_imu(t_s, sign * pitch, rate, force, forward)

    def rtk_point(self, gga: Gga, vtg: Vtg | None, gst: Gst | None) -> RtkPoint | None:
        """The fix along the course's forward axis, or None without a position."""
        if gga.lat_deg is None or gga.lon_deg is None or int(gga.fix_quality) == 0:
            return None
        north, east = self.origin.from_lat_lon(gga.lat_deg, gga.lon_deg)
        x_m = north * self._forward[0] + east * self._forward[1]
        speed = None
        if vtg is not None and vtg.speed_m_s is not None and vtg.course_true_rad is not None:
            course = vtg.course_true_rad
            speed = vtg.speed_m_s * (
                math.cos(course) * self._forward[0] + math.sin(course) * self._forward[1]
            )
        sigma = None
        if gst is not None and gst.lat_sigma_m is not None and gst.lon_sigma_m is not None:
            sigma = math.hypot(gst.lat_sigma_m, gst.lon_sigma_m) / math.sqrt(2.0)
        quality = int(gga.fix_quality)
        if sigma is None or not sigma > 0.0:
            sigma = _SIGMA_BY_QUALITY_M.get(quality, 5.0)
        return RtkPoint(x_m, speed, sigma, quality)

    def rtk(self, received_at_s: float, gga: Gga, vtg: Vtg | None, gst: Gst | None) -> None:
        """An RTK epoch received at ``received_at_s`` (vehicle time), measured ``rtk_delay_s``
        earlier, or more if it came late (:class:`ArrivalLag`: then the estimator refers it
        to its past or, too old, ignores it)."""
        lag_s = self.rtk_lag.lag_s(received_at_s, gga.utc_time_s)
        point = self.rtk_point(gga, vtg, gst)
        if point is None:
            return
        measured_at = received_at_s - self.mounting.rtk_delay_s - lag_s
        self.estimator.update_rtk(measured_at, point.x_m, point.speed_m_s, point.sigma_m)
