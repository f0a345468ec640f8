"""An emulated Trimble BD982 RTK receiver: GGA, VTG and GST at 20 Hz of SIMULATED time.

Epoch ``k`` describes the antenna at ``t_k = k / rate_hz`` (GGA/GST carry that time as UTC)
and is emitted ``latency_s`` later (25 ms). Position: the plant's ``x`` along the course's
forward axis (the robot's local x) and its centre height, converted to latitude/longitude
from a :class:`~onboard.sensors.geo.GeoOrigin`. Noise per axis is Gaussian (white, or
Gauss-Markov with ``noise_tau_s``) with the sigma of the current fix: RTK fixed 8 mm
horizontal / 15 mm vertical (BD982 data sheet), float 0.25 / 0.40 m, single 1.2 / 2.0 m;
GST reports exactly those sigmas.

Scripted behaviour (simulated seconds): ``fixes`` windows force a fix quality (5 float,
1 single, 2 DGPS, 0 none); ``outages`` give quality 0 with empty position fields, followed
by ``refix_s`` of RTK float; ``jumps`` add a position offset; ``dropouts`` silence the
receiver (no bytes at all; the emission time decides). Sentences are built with
:mod:`onboard.protocols.nmea`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onboard.protocols import nmea
from onboard.protocols.nmea import FixQuality
from onboard.sensors.geo import GeoOrigin
from sim_bridge.emulators.motion import MotionHistory
from sim_bridge.emulators.noise import GaussMarkov, NormalSource
from sim_bridge.emulators.windows import Window, inside

_EPS_S = 1e-9


@dataclass(frozen=True, slots=True)
class FixWindow:
    """Force fix ``quality`` for ``start_s <= t < end_s``."""

    start_s: float
    end_s: float
    quality: int

    def __post_init__(self) -> None:
        Window(self.start_s, self.end_s)  # validates the span
        if self.quality not in (0, 1, 2, 4, 5):
            raise ValueError(f"fix quality {self.quality} not one of 0, 1, 2, 4, 5")


@dataclass(frozen=True, slots=True)
class Jump:
    """Position offset in the course frame from ``at_s`` for ``duration_s`` (inf: for good)."""

    at_s: float
    forward_m: float = 0.0
    left_m: float = 0.0
    up_m: float = 0.0
    duration_s: float = math.inf

    def __post_init__(self) -> None:
        if self.at_s < 0.0 or not self.duration_s > 0.0:
            raise ValueError("jump needs at_s >= 0 and duration_s > 0")

    def active(self, time_s: float) -> bool:
        """True while the offset applies."""
        return self.at_s <= time_s < self.at_s + self.duration_s


# horizontal (per axis) and vertical 1-sigma by fix quality
_SIGMAS_M: dict[int, tuple[float, float]] = {
    FixQuality.GPS: (1.2, 2.0), FixQuality.DGPS: (0.4, 0.8), FixQuality.RTK_FLOAT: (0.25, 0.40),
}
_MODE: dict[int, str] = {FixQuality.INVALID: "N", FixQuality.GPS: "A"}


@dataclass(frozen=True, slots=True)
class RtkConfig:
    """Output, geometry, accuracy and scripted events of the emulated receiver."""

    rate_hz: float = 20.0
    latency_s: float = 0.025
    origin: GeoOrigin = GeoOrigin()
    antenna_height_m: float = 0.0  # above the shell centre
    sigma_h_m: float = 0.008
    sigma_v_m: float = 0.015
    noise_tau_s: float = 0.0
    speed_sigma_m_s: float = 0.007
    satellites: int = 16
    hdop: float = 0.8
    correction_age_s: float = 1.0
    base_station_id: int = 1
    utc_start_s: float = 43_200.0  # UTC time of day at simulated t = 0 (12:00:00)
    refix_s: float = 1.0
    talker: str = "GP"
    fixes: tuple[FixWindow, ...] = ()
    outages: tuple[Window, ...] = ()
    jumps: tuple[Jump, ...] = ()
    dropouts: tuple[Window, ...] = ()

    def __post_init__(self) -> None:
        if self.rate_hz <= 0.0 or self.latency_s < 0.0:
            raise ValueError("RTK rate_hz must be > 0 and latency_s >= 0")


@dataclass(slots=True)
class RtkStats:
    """Counters of the emulated receiver."""

    epochs: int = 0
    sent: int = 0
    dropped_dropout: int = 0
    no_fix: int = 0


class RtkEmulator:
    """NMEA stream of the plant's position; ``poll(now_s, history)`` returns the epochs (each
    GGA + VTG + GST, one bytes object) whose emission time has been reached."""

    def __init__(self, config: RtkConfig, rng: np.random.Generator) -> None:
        c = self.config = config
        self.stats = RtkStats()
        n = self._normal = NormalSource(rng)
        self._pos_noise = [GaussMarkov(1.0, c.noise_tau_s, n) for _ in range(3)]
        self._k = 0

    def quality(self, time_s: float) -> int:
        """Fix quality at measurement time ``time_s``."""
        c = self.config
        if inside(c.outages, time_s):
            return FixQuality.INVALID
        forced = [w.quality for w in c.fixes if w.start_s <= time_s < w.end_s]
        if forced:
            return forced[-1]
        if any(0.0 <= time_s - w.end_s < c.refix_s for w in c.outages):
            return FixQuality.RTK_FLOAT
        return FixQuality.RTK_FIXED

    def sigmas_m(self, quality: int) -> tuple[float, float]:
        """(horizontal per axis, vertical) 1-sigma of a fix of ``quality``."""
        if quality == FixQuality.RTK_FIXED:
            return self.config.sigma_h_m, self.config.sigma_v_m
        return _SIGMAS_M.get(quality, (math.nan, math.nan))

    def poll(self, now_s: float, history: MotionHistory) -> list[bytes]:
        """Encode every epoch whose emission time ``t_k + latency_s`` is <= ``now_s``."""
        c, out = self.config, []
        while self._k / c.rate_hz + c.latency_s <= now_s + _EPS_S:
            t = self._k / c.rate_hz
            epoch = self.epoch(t, history)
            self._k += 1
            self.stats.epochs += 1
            if inside(c.dropouts, t + c.latency_s):
                self.stats.dropped_dropout += 1
            else:
                self.stats.sent += 1
                out.append(epoch)
        return out

    def epoch(self, time_s: float, history: MotionHistory) -> bytes:
        """GGA + VTG + GST describing measurement time ``time_s`` (noise advances)."""
        c, n = self.config, self._normal
        dt = 1.0 / c.rate_hz
        e_f, e_l, e_u = (g.step(dt) for g in self._pos_noise)
        v_f, v_l = n() * c.speed_sigma_m_s, n() * c.speed_sigma_m_s
        q = self.quality(time_s)
        utc = (c.utc_start_s + time_s) % 86_400.0
        sats = c.satellites + (int(time_s // 30.0) % 3) - 1  # drifts by one now and then
        if q == FixQuality.INVALID:
            self.stats.no_fix += 1
            return b"".join((
                nmea.encode(nmea.Gga(utc, None, None, q, max(0, sats - 12), None, None, None,
                                     talker=c.talker)),
                nmea.encode(nmea.Vtg(None, None, None, "N", talker=c.talker)),
                nmea.encode(nmea.Gst(utc, None, None, None, None, None, None, None,
                                     talker=c.talker)),
            ))
        m = history.at(time_s)
        sh, sv = self.sigmas_m(q)
        fwd, left, up = m.x_m, 0.0, m.z_m + c.antenna_height_m
        for j in c.jumps:
            if j.active(time_s):
                fwd, left, up = fwd + j.forward_m, left + j.left_m, up + j.up_m
        o = c.origin
        north, east = o.to_north_east(fwd + sh * e_f, left + sh * e_l)
        lat, lon = o.to_lat_lon(north, east)
        vn, ve = o.to_north_east(m.xd_m_s + v_f, v_l)
        differential = q in (FixQuality.DGPS, FixQuality.RTK_FIXED, FixQuality.RTK_FLOAT)
        age = (c.correction_age_s * (0.2 + (time_s % 1.0))) if differential else None
        return b"".join((
            nmea.encode(nmea.Gga(
                utc, lat, lon, q, sats, c.hdop if q != FixQuality.GPS else 1.4 * c.hdop,
                o.altitude_msl_m + up + sv * e_u, o.geoid_separation_m, age,
                c.base_station_id if differential else None, talker=c.talker)),
            nmea.encode(nmea.Vtg(math.atan2(ve, vn) % (2.0 * math.pi), math.hypot(vn, ve),
                                 None, _MODE.get(q, "D"), talker=c.talker)),
            nmea.encode(nmea.Gst(utc, 2.0 * sh, sh, sh, 0.0, sh, sh, sv, talker=c.talker)),
        ))
