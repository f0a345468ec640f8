"""Devices gone: when the service can no longer do its job from this process, it exits with
status 1 so that its supervisor (the systemd unit in ``deploy/``, ``Restart=on-failure``)
starts it again, which reopens the CAN bus and the serial ports.

Gone means one of:

- no control tick for ``FS_DEV_EXIT`` seconds (wall): the simulator's lockstep clock is lost
  (it died, and its CAN hub with it) or the loop hangs. Decided armed or not: the drives'
  own watchdog has already stopped the motor (no torque command reaches them);
- disarmed, a device whose port keeps failing (read, receive or send errors growing) while
  nothing arrives from it, for ``FS_DEV_EXIT`` seconds: a USB-CAN adapter or serial cable
  unplugged. The drivers retry forever but never reopen a port; a new process does.

A device that is merely silent on a working port (drives powered off by the e-stop, a GNSS
receiver without output) is NOT gone: that is reported (SYS_STATUS, PreArm) and the service
stays up, as an autopilot keeps running with a failed sensor. Armed, a failing port does not
stop the service either: the failsafes act first (a drive timeout disarms), the exit follows.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from onboard.drivers import CanDriveClient, ImuReader, RtkReader
from onboard.params import Param

log = logging.getLogger("spherepilot.devices")
SAMPLE_S = 0.25  # how often the watch samples the counters (wall)

DEVICE_WATCH_PARAMS = (
    Param("FS_DEV_EXIT", 5.0, 0.0, 60.0, "s", "Devices gone this long (no control tick, or a "
          "port that keeps failing while disarmed): the service exits with status 1 for its "
          "supervisor to restart it; 0 = never exit"),
)


@dataclass(frozen=True, slots=True)
class DeviceProbe:
    """One device as the watch sees it: ``activity()`` counts what arrived from it (frames,
    bytes), ``errors()`` counts its port's failures (read, receive, send)."""

    name: str
    activity: Callable[[], int]
    errors: Callable[[], int]


class DevicesGone:
    """The decision, fed one sample at a time (pure: no thread, no clock of its own)."""

    def __init__(self, probes: Sequence[DeviceProbe]) -> None:
        self.probes = tuple(probes)
        self._last: dict[str, tuple[int, int]] = {}
        self._failing_since: dict[str, float] = {}
        self._ticks: int | None = None
        self._ticks_since = 0.0

    def sample(self, now_s: float, ticks: int, armed: bool, exit_after_s: float) -> str | None:
        """The reason the devices are gone at ``now_s``, or None (also when ``exit_after_s``
        is 0: never)."""
        if ticks != self._ticks:
            self._ticks, self._ticks_since = ticks, now_s
        for probe in self.probes:
            counts = (probe.activity(), probe.errors())
            last = self._last.get(probe.name, counts)
            self._last[probe.name] = counts
            if counts[1] > last[1] and counts[0] == last[0]:
                self._failing_since.setdefault(probe.name, now_s)
            else:  # data arrived, or a quiet port: not failing
                self._failing_since.pop(probe.name, None)
        if exit_after_s <= 0.0:
            return None
        if now_s - self._ticks_since >= exit_after_s:
            return f"no control tick for {now_s - self._ticks_since:.1f} s"
        if armed:
            return None
        failing = [name for name, since in self._failing_since.items()
                   if now_s - since >= exit_after_s]
        if failing:
            return f"{', '.join(sorted(failing))} port failing for {exit_after_s:g} s"
        return None


class DeviceWatch:
    """A daemon thread sampling :class:`DevicesGone` every ``SAMPLE_S``; calls
    ``on_gone(reason)`` once, then stops."""

    def __init__(self, gone: DevicesGone, *, ticks: Callable[[], int],
                 armed: Callable[[], bool], exit_after_s: Callable[[], float],
                 on_gone: Callable[[str], None],
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self._gone, self._ticks, self._armed = gone, ticks, armed
        self._exit_after_s, self._on_gone, self._time_fn = exit_after_s, on_gone, time_fn
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="device-watch", daemon=True)

    def start(self) -> DeviceWatch:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(2.0)

    def _run(self) -> None:
        while not self._stop.wait(SAMPLE_S):
            reason = self._gone.sample(self._time_fn(), self._ticks(), self._armed(),
                                       self._exit_after_s())
            if reason is not None:
                log.critical("devices gone (%s): exiting with status 1 for a restart", reason)
                self._on_gone(reason)
                return


def device_probes(drives: CanDriveClient, imu: ImuReader | None,
                  rtk: RtkReader | None) -> list[DeviceProbe]:
    """The probes of the service's devices: the drives' CAN bus and the serial readers."""

    def bus_errors() -> int:
        stats = drives.bus_stats()
        return stats.send_errors + stats.receive_errors

    probes = [DeviceProbe("CAN", lambda: drives.bus_stats().frames, bus_errors)]
    for name, reader in (("IMU", imu), ("RTK", rtk)):
        if reader is not None:
            probes.append(DeviceProbe(name, _bytes_of(reader), _errors_of(reader)))
    return probes


def _bytes_of(reader: ImuReader | RtkReader) -> Callable[[], int]:
    return lambda: reader.snapshot().bytes_received


def _errors_of(reader: ImuReader | RtkReader) -> Callable[[], int]:
    return lambda: reader.snapshot().read_errors
