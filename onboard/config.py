"""The onboard service's configuration file (TOML), validated with one-line errors.

    [devices]            # see onboard.devices (CAN bus, drive nodes, IMU and RTK ports)
    [mavlink]
    urls = ["udpout:127.0.0.1:14550"]   # pymavlink URLs; loopback unless you say otherwise
    sysid = 1
    [loop]
    realtime = false     # ask for SCHED_FIFO + mlockall (the systemd unit allows it)
    [storage]
    params = "spherepilot.parm"         # parameters persist here across restarts
    log_dir = "logs"                    # onboard logs (one .splog per run of the service)
    [origin]             # the test field: lat/lon of local x = 0 and the direction of +x
    lat_deg = 47.397742
    lon_deg = 8.545594
    alt_m = 488.0
    heading_deg = 0.0
    [mounting]
    encoder_sign = 1.0   # drive encoder = sign * (theta + phi) + offset
    imu_pitch_sign = -1.0  # Xsens ENU pitch is nose-down positive: pitch = -phi (x forward)
    rtk_delay_s = 0.025  # RTK latency (the fix describes the robot this long ago)

Relative paths are relative to the configuration file. Every table is optional. Without
``[storage]`` the parameters and logs live in ``$XDG_STATE_HOME/spherepilot`` (by default
``~/.local/state/spherepilot``).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from onboard.errors import ConfigError
from onboard.geo import GeoOrigin

DEFAULT_MAVLINK_URL = "udpout:127.0.0.1:14550"
_TABLES: dict[str, dict[str, type | tuple[type, ...]]] = {
    "mavlink": {"urls": list, "sysid": int},
    "loop": {"realtime": bool},
    "storage": {"params": str, "log_dir": str},
    "origin": {"lat_deg": (int, float), "lon_deg": (int, float), "alt_m": (int, float),
               "heading_deg": (int, float)},
    "mounting": {"encoder_sign": (int, float), "imu_pitch_sign": (int, float),
                 "rtk_delay_s": (int, float)},
}


@dataclass(frozen=True, slots=True)
class Mounting:
    """How the sensors are mounted (signs) and how late the RTK fixes are."""

    encoder_sign: float = 1.0
    imu_pitch_sign: float = -1.0
    rtk_delay_s: float = 0.025


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Everything but the devices (``DeviceConfig``) and the parameters (``ParamStore``)."""

    mavlink_urls: tuple[str, ...] = (DEFAULT_MAVLINK_URL,)
    sysid: int = 1
    realtime: bool = False
    params_path: Path | None = field(default_factory=lambda: state_dir() / "params.parm")
    log_dir: Path | None = field(default_factory=lambda: state_dir() / "logs")
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    mounting: Mounting = field(default_factory=Mounting)

    @classmethod
    def from_toml(cls, path: str | Path) -> VehicleConfig:
        """Parse ``path``; unknown keys in known tables and wrong types are errors."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"config {path} cannot be read: {exc.strerror}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config {path} is not valid TOML: {exc}") from exc
        tables = {name: _table(doc, name, path) for name in _TABLES}
        base = path.parent
        mav, store = tables["mavlink"], tables["storage"]
        urls = tuple(mav.get("urls", [DEFAULT_MAVLINK_URL]))
        if not urls or not all(isinstance(u, str) and u for u in urls):
            raise ConfigError(f"config {path}: [mavlink] urls must be a list of pymavlink URLs")
        sysid = mav.get("sysid", 1)
        if not 1 <= sysid <= 255:
            raise ConfigError(f"config {path}: [mavlink] sysid must be 1..255, got {sysid}")
        try:
            origin = GeoOrigin(**{k: float(v) for k, v in _origin_fields(tables["origin"]).items()})
            mounting = Mounting(**{k: float(v) for k, v in tables["mounting"].items()})
        except ValueError as exc:
            raise ConfigError(f"config {path}: {exc}") from exc
        return cls(
            mavlink_urls=urls,
            sysid=sysid,
            realtime=tables["loop"].get("realtime", False),
            params_path=(
                base / store["params"] if "params" in store else state_dir() / "params.parm"
            ),
            log_dir=base / store["log_dir"] if "log_dir" in store else state_dir() / "logs",
            origin=origin,
            mounting=mounting,
        )


def state_dir() -> Path:
    """Where the service keeps its state by default (XDG base directory spec)."""
    root = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(root) / "spherepilot"


def _origin_fields(table: dict[str, Any]) -> dict[str, Any]:
    renamed = dict(table)
    if "alt_m" in renamed:
        renamed["altitude_msl_m"] = renamed.pop("alt_m")
    return renamed


def _table(doc: dict[str, Any], name: str, path: Path) -> dict[str, Any]:
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"config {path}: [{name}] must be a table")
    schema = _TABLES[name]
    for key, value in table.items():
        if key not in schema:
            known = ", ".join(schema)
            raise ConfigError(f"config {path}: unknown key {name}.{key} (known: {known})")
        expected = schema[key]
        if isinstance(value, bool) and expected is not bool:
            raise ConfigError(f"config {path}: {name}.{key} has the wrong type")
        if not isinstance(value, expected):
            raise ConfigError(f"config {path}: {name}.{key} has the wrong type")
    return table
