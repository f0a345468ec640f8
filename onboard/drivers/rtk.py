"""RTK GNSS reader: NMEA 0183 GGA/VTG/GST over a serial port (pyserial), parsed by the
project's streaming reader (:class:`onboard.protocols.nmea.NmeaReader`).

The latest GGA, VTG and GST are kept with their host receive times (the injected ``time_fn``);
each also carries the receiver's own UTC time of day where the sentence has one (GGA, GST).
The rate is the GGA rate (one GGA per epoch). Health: a GGA within ``timeout_s``; the fix
quality is reported, judging it is the estimator's job.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from onboard.drivers.rate import RateEstimator
from onboard.drivers.serial_reader import SerialPort, SerialReader, open_serial
from onboard.protocols.nmea import FixQuality, Gga, Gst, NmeaReader, Vtg

DEFAULT_RTK_BAUD = 115200
DEFAULT_RTK_TIMEOUT_S = 0.5  # 10 epochs at 20 Hz


@dataclass(frozen=True, slots=True)
class RtkFix:
    """The latest sentence of each kind, with host receive times [s, ``time_fn`` clock].
    ``sequence``: number of GGA received before the latest one."""

    gga: Gga | None = None
    gga_rx_time_s: float | None = None
    vtg: Vtg | None = None
    vtg_rx_time_s: float | None = None
    gst: Gst | None = None
    gst_rx_time_s: float | None = None
    sequence: int = -1

    @property
    def lat_deg(self) -> float | None:
        """Latitude [deg], north positive."""
        return None if self.gga is None else self.gga.lat_deg

    @property
    def lon_deg(self) -> float | None:
        """Longitude [deg], east positive."""
        return None if self.gga is None else self.gga.lon_deg

    @property
    def altitude_msl_m(self) -> float | None:
        """Altitude above mean sea level [m]."""
        return None if self.gga is None else self.gga.altitude_msl_m

    @property
    def fix_quality(self) -> FixQuality | int | None:
        """GGA fix quality (4 = RTK fixed, 5 = RTK float)."""
        return None if self.gga is None else self.gga.fix_quality

    @property
    def satellites(self) -> int | None:
        """Satellites used in the fix."""
        return None if self.gga is None else self.gga.satellites

    @property
    def hdop(self) -> float | None:
        """Horizontal dilution of precision."""
        return None if self.gga is None else self.gga.hdop

    @property
    def utc_time_s(self) -> float | None:
        """The receiver's UTC time of the fix [s since midnight]."""
        return None if self.gga is None else self.gga.utc_time_s

    @property
    def lat_sigma_m(self) -> float | None:
        """GST 1-sigma latitude error [m]."""
        return None if self.gst is None else self.gst.lat_sigma_m

    @property
    def lon_sigma_m(self) -> float | None:
        """GST 1-sigma longitude error [m]."""
        return None if self.gst is None else self.gst.lon_sigma_m

    @property
    def alt_sigma_m(self) -> float | None:
        """GST 1-sigma altitude error [m]."""
        return None if self.gst is None else self.gst.alt_sigma_m

    @property
    def speed_m_s(self) -> float | None:
        """VTG speed over ground [m/s]."""
        return None if self.vtg is None else self.vtg.speed_m_s

    @property
    def course_true_rad(self) -> float | None:
        """VTG course over ground [rad, clockwise from true north]."""
        return None if self.vtg is None else self.vtg.course_true_rad


@dataclass(frozen=True, slots=True)
class RtkSnapshot:
    """State of an :class:`RtkReader` at ``time_s``."""

    port: str
    time_s: float
    found: bool  # any valid GGA/VTG/GST received
    fix: RtkFix
    rate_hz: float  # GGA receive rate over the sliding window
    sentences: int
    checksum_errors: int
    malformed: int
    unsupported: int
    garbage_bytes: int
    overlong_lines: int
    read_errors: int
    bytes_received: int
    last_error: str | None
    healthy: bool  # a GGA within the timeout


class RtkReader(SerialReader):
    """Reads NMEA from ``port`` in a thread (:meth:`start`); thread-safe accessors."""

    def __init__(self, port: SerialPort, *, name: str = "rtk",
                 time_fn: Callable[[], float] = time.monotonic,
                 timeout_s: float = DEFAULT_RTK_TIMEOUT_S, rate_window_s: float = 1.0) -> None:
        super().__init__(port, name=name, label="RTK", time_fn=time_fn)
        self.timeout_s = timeout_s
        self._nmea = NmeaReader()
        self._rate = RateEstimator(rate_window_s)
        self._fix = RtkFix()

    @classmethod
    def open(cls, port: str, baud: int = DEFAULT_RTK_BAUD, *,
             time_fn: Callable[[], float] = time.monotonic,
             timeout_s: float = DEFAULT_RTK_TIMEOUT_S, start: bool = True) -> RtkReader:
        """Open the serial port (raises DeviceError naming it) and return the reader, its
        thread started unless ``start`` is False (then an IoPoller reads it)."""
        reader = cls(open_serial(port, baud, "RTK"), name=port, time_fn=time_fn,
                     timeout_s=timeout_s)
        return reader.start() if start else reader

    def _on_bytes(self, data: bytes, now_s: float) -> None:
        fix = self._fix
        for msg in self._nmea.feed(data):
            if isinstance(msg, Gga):
                fix = replace(fix, gga=msg, gga_rx_time_s=now_s, sequence=fix.sequence + 1)
                self._rate.add(now_s)
            elif isinstance(msg, Vtg):
                fix = replace(fix, vtg=msg, vtg_rx_time_s=now_s)
            else:
                fix = replace(fix, gst=msg, gst_rx_time_s=now_s)
        if fix is not self._fix:
            self._fix = fix
            self._lock.notify_all()

    def latest(self) -> RtkFix:
        """The latest sentences (fields None before the first of each kind)."""
        with self._lock:
            return self._fix

    def snapshot(self) -> RtkSnapshot:
        """Counters, GGA rate, latest fix and health, consistently."""
        with self._lock:
            now = self._time()
            st, fix = self._nmea.stats, self._fix
            gga_t = fix.gga_rx_time_s
            return RtkSnapshot(
                port=self.name, time_s=now, found=st.sentences > 0, fix=fix,
                rate_hz=self._rate.rate_hz(now), sentences=st.sentences,
                checksum_errors=st.checksum_errors, malformed=st.malformed,
                unsupported=st.unsupported, garbage_bytes=st.garbage_bytes,
                overlong_lines=st.overlong_lines, read_errors=self._read_errors,
                bytes_received=self._bytes, last_error=self._last_error,
                healthy=gga_t is not None and now - gga_t <= self.timeout_s)
