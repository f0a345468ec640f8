"""The onboard service's configuration file (TOML), validated with one-line errors.

    [devices]            # see onboard.setup.devices (CAN bus, drive nodes, IMU and RTK ports)
    [mavlink]
    urls = ["udpout:127.0.0.1:14550"]   # pymavlink URLs; loopback unless you say otherwise
    sysid = 1
    [signing]            # MAVLink 2 signing (off without a key)
    key = "signing.key"  # 32 raw bytes ('spherepilot-gcs keygen FILE'); --signing-key wins
    allow_unsigned_read = false  # true: a GCS without the key may still read (telemetry
                         # rates, REQUEST_MESSAGE, parameter/mission downloads), never change
    timestamp = "signing-timestamp"  # last signing timestamp (default: in the state dir)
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
``~/.local/state/spherepilot``), and so does the signing timestamp without
``[signing] timestamp``.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from onboard.sensors.geo import GeoOrigin
from onboard.support.errors import ConfigError

DEFAULT_MAVLINK_URL = "udpout:127.0.0.1:14550"
SIGNING_TIMESTAMP_FILE = "signing-timestamp"
MAX_RTK_DELAY_S = 1.0  # the estimator's delay buffer holds about a second
MAX_ORIGIN_ABS = {"alt_m": 20_000.0, "heading_deg": 360.0}  # lat/lon: GeoOrigin checks them
_TABLES: dict[str, dict[str, type | tuple[type, ...]]] = {
    "mavlink": {"urls": list, "sysid": int},
    "signing": {"key": str, "allow_unsigned_read": bool, "timestamp": str},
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

    def __post_init__(self) -> None:
        for name in ("encoder_sign", "imu_pitch_sign"):
            if getattr(self, name) not in (-1.0, 1.0):
                raise ValueError(f"mounting.{name} must be 1 or -1, not {getattr(self, name)!r}")
        if not (math.isfinite(self.rtk_delay_s) and 0.0 <= self.rtk_delay_s <= MAX_RTK_DELAY_S):
            raise ValueError(f"mounting.rtk_delay_s must be in [0, {MAX_RTK_DELAY_S:g}] s, not "
                             f"{self.rtk_delay_s!r}")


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
    signing_key_path: Path | None = None
    signing_allow_unsigned_read: bool = False
    signing_timestamp_path: Path | None = field(
        default_factory=lambda: state_dir() / SIGNING_TIMESTAMP_FILE)

    @classmethod
    def from_toml(cls, path: str | Path) -> VehicleConfig:
        """Parse ``path``; unknown keys in known tables and wrong types are errors."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"config {path} cannot be read: {exc.strerror}") from exc
        except UnicodeDecodeError as exc:
            raise ConfigError(f"config {path} is not UTF-8 text (byte {exc.start}): a TOML "
                              "file is expected") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config {path} is not valid TOML: {exc}") from exc
        tables = {name: _table(doc, name, path) for name in _TABLES}
        base = path.parent
        mav, store, signing = tables["mavlink"], tables["storage"], tables["signing"]
        urls = tuple(mav.get("urls", [DEFAULT_MAVLINK_URL]))
        if not urls or not all(isinstance(u, str) and u for u in urls):
            raise ConfigError(f"config {path}: [mavlink] urls must be a list of pymavlink URLs")
        sysid = mav.get("sysid", 1)
        if not 1 <= sysid <= 255:
            raise ConfigError(f"config {path}: [mavlink] sysid must be 1..255, got {sysid}")
        for key in ("key", "timestamp"):
            if key in signing and not signing[key]:
                raise ConfigError(f"config {path}: signing.{key} must be a file name")
        for key, value in tables["origin"].items():
            limit = MAX_ORIGIN_ABS.get(key, math.inf)
            if not math.isfinite(value) or abs(value) > limit:
                raise ConfigError(f"config {path}: origin.{key} must be a finite number"
                                  f"{f' within +-{limit:g}' if limit < math.inf else ''}, "
                                  f"not {value!r}")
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
            signing_key_path=base / signing["key"] if "key" in signing else None,
            signing_allow_unsigned_read=signing.get("allow_unsigned_read", False),
            signing_timestamp_path=(
                base / signing["timestamp"] if "timestamp" in signing
                else state_dir() / SIGNING_TIMESTAMP_FILE
            ),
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
