"""Which devices the onboard process opens: the ``[devices]`` table of the configuration file,
or the endpoints JSON written by ``spherepilot-sim serve`` (docs/interfaces.md).

Configuration file (TOML; other top-level tables belong to other parts and are ignored here,
``[devices]`` itself is validated strictly)::

    [devices]
    drives = [0, 1]                 # CANSimple node ids: long-axis drive 0, short-axis drive 1
    [devices.can]
    interface = "socketcan"         # any python-can interface; omit interface/channel to use
    channel = "can0"                # python-can's CAN_INTERFACE / CAN_CHANNEL / ~/.canrc
    bitrate = 1000000
    [devices.imu]
    port = "/dev/ttyUSB0"           # a device path or a pyserial URL
    baud = 921600
    [devices.rtk]
    port = "/dev/ttyUSB1"
    baud = 115200

Each of ``can``, ``imu`` and ``rtk`` may be left out (that device is then not configured).
Errors are :class:`~onboard.support.errors.ConfigError` with one line naming the file and the key.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from onboard.protocols.odrive_can import MAX_NODE_ID
from onboard.support.errors import ConfigError

DEFAULT_BITRATE = 1_000_000
DEFAULT_IMU_BAUD = 921600
DEFAULT_RTK_BAUD = 115200
_DEVICE_KEYS = ("can", "drives", "imu", "rtk")
_CAN_KEYS = ("interface", "channel", "bitrate")
_SERIAL_KEYS = ("port", "baud")


@dataclass(frozen=True, slots=True)
class CanConfig:
    """A python-can bus; None interface/channel: python-can's own configuration decides."""

    interface: str | None
    channel: str | int | None
    bitrate: int = DEFAULT_BITRATE


@dataclass(frozen=True, slots=True)
class SerialDeviceConfig:
    """A serial device: path (or pyserial URL) and baud rate [bit/s]."""

    port: str
    baud: int


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """Every device of the robot; None = not configured. ``sim_clock`` ("lockstep" or
    "realtime") and ``sim_rate_hz`` are set only from a simulator's endpoints."""

    can: CanConfig | None
    drives: tuple[int, ...]
    imu: SerialDeviceConfig | None
    rtk: SerialDeviceConfig | None
    sim_clock: str | None = None
    sim_rate_hz: float | None = None

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> DeviceConfig:
        """The ``[devices]`` table of a TOML configuration file."""
        where = f"config {path}"
        try:
            doc = tomllib.loads(_read(path, "config file"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where} is not valid TOML: {exc}; fix the file") from None
        if "devices" not in doc:
            raise ConfigError(
                f"{where} has no [devices] table; add one (see onboard.setup.devices)"
            )
        return _devices(_table(doc["devices"], "devices", where), where)

    @classmethod
    def from_sim_endpoints(cls, path: str | os.PathLike[str]) -> DeviceConfig:
        """The endpoints JSON of ``spherepilot-sim serve`` (unknown keys are ignored)."""
        where = f"sim endpoints {path}"
        try:
            doc = json.loads(_read(path, "sim endpoints file"))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{where} is not valid JSON: {exc}; is 'spherepilot-sim serve' "
                              "still writing it?") from None
        doc = _table(doc, "the document", where)
        can_doc = doc.get("can")
        can = None
        if can_doc is not None:
            can_doc = _table(can_doc, "can", where)
            channel = _get(can_doc, "can.channel", (str, int), where, required=True)
            can = CanConfig(_get(can_doc, "can.interface", str, where, required=True),
                            str(channel), _positive(can_doc, "can.bitrate", DEFAULT_BITRATE, where))
        drives = _drives(doc.get("drives", []), "drives", where) if can else ()
        rate = _get(doc, "rate_hz", (int, float), where)
        if rate is not None and not (math.isfinite(rate) and rate > 0):
            raise ConfigError(f"{where}: rate_hz must be a positive number, not {rate!r}")
        return cls(can, drives, _serial(doc.get("imu"), "imu", DEFAULT_IMU_BAUD, where, False),
                   _serial(doc.get("rtk"), "rtk", DEFAULT_RTK_BAUD, where, False),
                   sim_clock=_get(doc, "clock", str, where),
                   sim_rate_hz=None if rate is None else float(rate))


def _read(path: str | os.PathLike[str], what: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"{what} {path} cannot be read: {reason}") from None


def _devices(table: Mapping[str, Any], where: str) -> DeviceConfig:
    _no_unknown(table, "devices", _DEVICE_KEYS, where)
    can = None
    if "can" in table:
        t = _table(table["can"], "devices.can", where)
        _no_unknown(t, "devices.can", _CAN_KEYS, where)
        can = CanConfig(_get(t, "devices.can.interface", str, where),
                        _get(t, "devices.can.channel", (str, int), where),
                        _positive(t, "devices.can.bitrate", DEFAULT_BITRATE, where))
    if can is not None and "drives" not in table:
        raise ConfigError(f"{where}: missing key devices.drives (the drive node ids on the "
                          "CAN bus, e.g. drives = [0, 1])")
    if can is None and table.get("drives"):
        raise ConfigError(f"{where}: devices.drives needs a [devices.can] table (the bus the "
                          "drives are on)")
    drives = _drives(table["drives"], "devices.drives", where) if can else ()
    imu = _serial(table.get("imu"), "devices.imu", DEFAULT_IMU_BAUD, where, True)
    rtk = _serial(table.get("rtk"), "devices.rtk", DEFAULT_RTK_BAUD, where, True)
    if can is None and imu is None and rtk is None:
        raise ConfigError(f"{where}: [devices] configures no device; add [devices.can], "
                          "[devices.imu] or [devices.rtk]")
    return DeviceConfig(can, drives, imu, rtk)


def _serial(value: object, key: str, default_baud: int, where: str,
            strict: bool) -> SerialDeviceConfig | None:
    if value is None:
        return None
    t = _table(value, key, where)
    if strict:
        _no_unknown(t, key, _SERIAL_KEYS, where)
    port = _get(t, f"{key}.port", str, where, required=True)
    if not port:
        raise ConfigError(f"{where}: {key}.port is empty; give the serial device path")
    return SerialDeviceConfig(port, _positive(t, f"{key}.baud", default_baud, where))


def _drives(value: object, key: str, where: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not all(_is_int(v) for v in value):
        raise ConfigError(f"{where}: {key} must be a list of node ids, e.g. [0, 1], "
                          f"not {value!r}")
    bad = [v for v in value if not 0 <= v <= MAX_NODE_ID]
    if bad:
        raise ConfigError(f"{where}: {key} node id {bad[0]} out of range 0..{MAX_NODE_ID}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where}: {key} lists a node id twice: {value!r}")
    return tuple(value)


def _table(value: object, key: str, where: str) -> Mapping[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: {key} must be a table, not {_kind(value)}")
    return value


def _no_unknown(table: Mapping[str, Any], key: str, known: tuple[str, ...], where: str) -> None:
    for name in table:
        if name not in known:
            raise ConfigError(f"{where}: unknown key {key}.{name} (allowed: {', '.join(known)})")


def _get(table: Mapping[str, Any], key: str, types: type | tuple[type, ...], where: str,
         required: bool = False) -> Any:
    name = key.rpartition(".")[2]
    if name not in table:
        if required:
            raise ConfigError(f"{where}: missing key {key}")
        return None
    value = table[name]
    if isinstance(value, bool) or not isinstance(value, types):
        wanted = (types,) if isinstance(types, type) else types
        want = "number" if float in wanted else " or ".join(
            _TYPE_NAMES.get(t, t.__name__) for t in wanted)
        raise ConfigError(f"{where}: {key} must be {_a(want)}, not {_kind(value)} ({value!r})")
    return value


def _positive(table: Mapping[str, Any], key: str, default: int, where: str) -> int:
    value = _get(table, key, int, where)
    if value is None:
        return default
    if value <= 0:
        raise ConfigError(f"{where}: {key} must be a positive integer, not {value}")
    return int(value)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


_TYPE_NAMES = {str: "string", int: "integer", float: "number", bool: "boolean", list: "list",
               dict: "table"}


def _kind(value: object) -> str:
    return _a(_TYPE_NAMES.get(type(value), type(value).__name__))


def _a(name: str) -> str:
    return f"an {name}" if name[0] in "aeiou" else f"a {name}"
