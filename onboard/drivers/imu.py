"""IMU reader: Xsens MTi MTData2 over a serial port (pyserial), decoded by
:mod:`onboard.protocols.xbus`.

Each sample carries two clocks: the host receive time (the injected ``time_fn`` when the read
that completed the frame returned; frames read together share it) and the device's own
SampleTimeFine (10 kHz ticks, wrapping every 4.97 days), unwrapped here into a monotonic
``device_time_s``. PacketCounter jumps (u16, wrapping) are counted as gaps and lost samples.
The main frame swings with the pendulum, so Xsens pitch measures ``phi`` (docs/paper.md section 1)
up to the mounting sign; that mapping belongs to the estimator.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from onboard.drivers.rate import RateEstimator
from onboard.drivers.serial_reader import SerialPort, SerialReader, open_serial
from onboard.protocols.xbus import (
    SAMPLE_TIME_FINE_TICK_US,
    ImuSample,
    XbusDeframer,
    XbusMessage,
    XbusStats,
)

DEFAULT_IMU_BAUD = 921600
DEFAULT_IMU_TIMEOUT_S = 0.05  # 20 samples at 400 Hz
_COUNTER_WRAP = 1 << 16
_TIME_WRAP_US = (1 << 32) * SAMPLE_TIME_FINE_TICK_US


def pitch_rad(sample: ImuSample) -> float | None:
    """Xsens pitch [rad]: from EulerAngles, else from the quaternion (ZYX order), else None."""
    if sample.euler is not None:
        return sample.euler.pitch_rad
    q = sample.quaternion
    if q is None:
        return None
    return math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.x * q.z))))


@dataclass(frozen=True, slots=True)
class ImuReading:
    """The latest sample with its clocks. ``device_time_s``: SampleTimeFine unwrapped since the
    first sample of this reader (None if the device does not send it)."""

    sample: ImuSample
    rx_time_s: float
    device_time_s: float | None
    sequence: int  # samples received before this one (for change detection)


@dataclass(frozen=True, slots=True)
class ImuSnapshot:
    """State of an :class:`ImuReader` at ``time_s``."""

    port: str
    time_s: float
    found: bool  # any valid MTData2 sample received
    latest: ImuReading | None
    rate_hz: float  # host receive rate over the sliding window
    samples: int
    other_messages: int  # valid non-MTData2 frames (Error, WakeUp...)
    checksum_errors: int
    garbage_bytes: int
    length_errors: int
    malformed_packets: int
    invalid_values: int
    counter_gaps: int  # PacketCounter jumps other than +1
    lost_samples: int  # samples missing according to the PacketCounter
    read_errors: int
    bytes_received: int
    last_error: str | None
    healthy: bool  # a sample within the timeout

    @property
    def pitch_rad(self) -> float | None:
        """Pitch of the latest sample (see :func:`pitch_rad`)."""
        return None if self.latest is None else pitch_rad(self.latest.sample)


class ImuReader(SerialReader):
    """Reads MTData2 samples from ``port`` in a thread (:meth:`start`); thread-safe accessors.

    ``timeout_s``: a sample older than this makes the IMU unhealthy.
    """

    def __init__(self, port: SerialPort, *, name: str = "imu",
                 time_fn: Callable[[], float] = time.monotonic,
                 timeout_s: float = DEFAULT_IMU_TIMEOUT_S, rate_window_s: float = 1.0) -> None:
        super().__init__(port, name=name, label="IMU", time_fn=time_fn)
        self.timeout_s = timeout_s
        self._deframer = XbusDeframer()
        self._rate = RateEstimator(rate_window_s)
        self._latest: ImuReading | None = None
        self._others = self._gaps = self._lost = 0
        self._last_counter: int | None = None
        self._last_ticks_us: int | None = None
        self._device_time_us = 0

    @classmethod
    def open(cls, port: str, baud: int = DEFAULT_IMU_BAUD, *,
             time_fn: Callable[[], float] = time.monotonic,
             timeout_s: float = DEFAULT_IMU_TIMEOUT_S, start: bool = True) -> ImuReader:
        """Open the serial port (raises DeviceError naming it) and return the reader, its
        thread started unless ``start`` is False (then an IoPoller reads it)."""
        reader = cls(open_serial(port, baud, "IMU"), name=port, time_fn=time_fn,
                     timeout_s=timeout_s)
        return reader.start() if start else reader

    def _on_bytes(self, data: bytes, now_s: float) -> None:
        for item in self._deframer.feed(data):
            if isinstance(item, XbusMessage):
                self._others += 1
                continue
            self._account(item)
            seq = self._latest.sequence + 1 if self._latest is not None else 0
            device_s = self._unwrap(item.sample_time_us)
            self._latest = ImuReading(item, now_s, device_s, seq)
            self._rate.add(now_s)
        self._lock.notify_all()

    def _account(self, sample: ImuSample) -> None:
        counter = sample.packet_counter
        if counter is None:
            return
        if self._last_counter is not None:
            step = (counter - self._last_counter) % _COUNTER_WRAP
            if step != 1:
                self._gaps += 1
                self._lost += step - 1 if step else 0
        self._last_counter = counter

    def _unwrap(self, ticks_us: int | None) -> float | None:
        if ticks_us is None:
            return None
        if self._last_ticks_us is not None:
            self._device_time_us += (ticks_us - self._last_ticks_us) % _TIME_WRAP_US
        self._last_ticks_us = ticks_us
        return self._device_time_us * 1e-6

    def latest(self) -> ImuReading | None:
        """The latest sample, or None before the first."""
        with self._lock:
            return self._latest

    def wait_for_sample(self, timeout_s: float, after: int | None = None) -> ImuReading | None:
        """Block until a sample with ``sequence > after`` (default: the next one) arrives;
        None on timeout (real time) or close."""
        with self._lock:
            last = self._latest.sequence if self._latest is not None else -1
            target = last if after is None else after

            def ready() -> bool:
                return (self._latest is not None and self._latest.sequence > target) \
                    or self._stop.is_set()

            self._lock.wait_for(ready, timeout_s)
            latest = self._latest
            return latest if latest is not None and latest.sequence > target else None

    def snapshot(self) -> ImuSnapshot:
        """Counters, rate, latest sample and health, consistently."""
        with self._lock:
            now = self._time()
            st: XbusStats = self._deframer.stats
            latest = self._latest
            return ImuSnapshot(
                port=self.name, time_s=now, found=latest is not None, latest=latest,
                rate_hz=self._rate.rate_hz(now), samples=st.samples,
                other_messages=self._others, checksum_errors=st.checksum_errors,
                garbage_bytes=st.garbage_bytes, length_errors=st.length_errors,
                malformed_packets=st.malformed_packets, invalid_values=st.invalid_values,
                counter_gaps=self._gaps, lost_samples=self._lost,
                read_errors=self._read_errors, bytes_received=self._bytes,
                last_error=self._last_error,
                healthy=latest is not None and now - latest.rx_time_s <= self.timeout_s)
