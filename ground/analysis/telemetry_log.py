"""The vehicle's time series in a tlog: what the telemetry indicators are computed from.

Only packets RECEIVED from the vehicle count (``sysid``: the first HEARTBEAT from something that
is not a ground station, unless given). Every series is on the vehicle's clock
(``time_boot_ms``, simulated time in lockstep), never on the tlog's wall-clock stamps. A clock
that jumps back by more than a second (a vehicle reboot) starts a new ``epoch``. A HEARTBEAT
carries no time: it is dated with the last ``time_boot_ms`` received before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from ground.runlog.tlog import TlogReader

REBOOT_BACKSTEP_S = 1.0
_NON_VEHICLE_TYPES = frozenset({mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER})
_TIMED = ("LOCAL_POSITION_NED", "ATTITUDE", "NAMED_VALUE_FLOAT")


class TelemetryError(ValueError):
    """The tlog lacks what an analysis needs (the message says what is missing)."""


@dataclass(frozen=True, slots=True)
class Series:
    """Samples in file order: vehicle time (s), value, epoch."""

    t_s: np.ndarray
    value: np.ndarray
    epoch: np.ndarray

    def in_epoch(self, epoch: int) -> tuple[np.ndarray, np.ndarray]:
        """(t, value) of one epoch, sorted, one sample per instant (the last one)."""
        keep = self.epoch == epoch
        t, v = self.t_s[keep], self.value[keep]
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        last = np.concatenate((t[1:] != t[:-1], [True])) if t.size else np.zeros(0, bool)
        return t[last], v[last]


@dataclass(frozen=True, slots=True)
class Heartbeat:
    t_s: float
    """Vehicle time of the last timed message before it (NaN if none yet)."""
    epoch: int
    custom_mode: int
    armed: bool


@dataclass(frozen=True, slots=True)
class TelemetryLog:
    """The vehicle's streams from one tlog."""

    sysid: int
    vehicle: str
    x_m: Series
    vx_m_s: Series
    pitch_rad: Series
    named: dict[str, Series]
    heartbeats: tuple[Heartbeat, ...]
    wall_s: Series = field(repr=False)
    """tlog (Unix) time of each LOCAL_POSITION_NED sample."""


class _SeriesBuilder:
    def __init__(self) -> None:
        self.t: list[float] = []
        self.v: list[float] = []
        self.e: list[int] = []

    def add(self, t_s: float, value: float, epoch: int) -> None:
        self.t.append(t_s)
        self.v.append(value)
        self.e.append(epoch)

    def build(self) -> Series:
        return Series(np.asarray(self.t, float), np.asarray(self.v, float),
                      np.asarray(self.e, int))


def _enum_name(enum: str, value: int, prefix: str) -> str:
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def describe(heartbeat: Any) -> str:
    """``GROUND_ROVER / GENERIC``: the vehicle type and autopilot of a HEARTBEAT."""
    return (f"{_enum_name('MAV_TYPE', heartbeat.type, 'MAV_TYPE_')} / "
            f"{_enum_name('MAV_AUTOPILOT', heartbeat.autopilot, 'MAV_AUTOPILOT_')}")


def _vehicle_sysid(messages: list[Any]) -> tuple[int, str]:
    for msg in messages:
        if msg.get_type() == "HEARTBEAT" and msg.type not in _NON_VEHICLE_TYPES and \
                msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            return int(msg.get_srcSystem()), describe(msg)
    raise TelemetryError("no vehicle HEARTBEAT in the tlog: is it a vehicle's telemetry?")


def read_telemetry(tlog: str | Path, *, sysid: int | None = None) -> TelemetryLog:
    """The vehicle's LOCAL_POSITION_NED (x, vx), ATTITUDE pitch, NAMED_VALUE_FLOAT values and
    HEARTBEAT modes from ``tlog``."""
    received = [r.message for r in TlogReader(tlog) if not r.sent]
    found, vehicle = _vehicle_sysid(received) if sysid is None else (sysid, "")
    x, vx, pitch, wall = (_SeriesBuilder() for _ in range(4))
    named: dict[str, _SeriesBuilder] = {}
    beats: list[Heartbeat] = []
    epoch, newest_s, last_s = 0, -math.inf, math.nan
    for msg in received:
        kind = msg.get_type()
        if msg.get_srcSystem() != found:
            continue
        if kind == "HEARTBEAT":
            if msg.type in _NON_VEHICLE_TYPES:
                continue
            vehicle = vehicle or describe(msg)
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            beats.append(Heartbeat(last_s, epoch, int(msg.custom_mode), armed))
            continue
        if kind not in _TIMED:
            continue
        t = msg.time_boot_ms * 1e-3
        if t < newest_s - REBOOT_BACKSTEP_S:
            epoch, newest_s = epoch + 1, -math.inf
        newest_s, last_s = max(newest_s, t), t
        if kind == "LOCAL_POSITION_NED":
            x.add(t, msg.x, epoch)
            vx.add(t, msg.vx, epoch)
            wall.add(t, msg._timestamp, epoch)
        elif kind == "ATTITUDE":
            pitch.add(t, msg.pitch, epoch)
        else:
            name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else str(msg.name)
            named.setdefault(name, _SeriesBuilder()).add(t, msg.value, epoch)
    return TelemetryLog(found, vehicle, x.build(), vx.build(), pitch.build(),
                        {k: b.build() for k, b in named.items()}, tuple(beats), wall.build())
