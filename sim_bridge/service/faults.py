"""Fault injection for ``spherepilot-sim serve``: a TOML file and/or command-line flags.

All times are SIMULATED seconds. File format (every table optional, unknown keys rejected)::

    [can]
    rx_drop_rate = 0.01        # host -> drives frames lost (0..1)
    tx_drop_rate = 0.0         # drives -> host frames lost (0..1)

    [[imu.dropout]]            # IMU silent (no bytes) for start_s <= t < end_s
    start_s = 5.0
    end_s = 5.5

    [[rtk.dropout]]            # RTK receiver silent
    start_s = 9.0
    end_s = 9.2

    [[rtk.outage]]             # no fix (quality 0, empty position), then float for refix_s
    start_s = 10.0
    end_s = 12.0

    [[rtk.fix]]                # forced fix quality: 5 float, 1 single, 2 DGPS, 0 none
    start_s = 3.0
    end_s = 4.0
    quality = 5

    [[rtk.jump]]               # position offset in the course frame (metres)
    at_s = 8.0
    forward_m = 0.5            # also left_m, up_m; duration_s (omitted: for good)
    duration_s = 1.0

    [[drive.reset]]            # drive reboots: silent ~0.3 s, then IDLE, errors cleared
    node = 0
    at_s = 6.0

    [[drive.encoder_dropout]]  # drive sends no Get_Encoder_Estimates (heartbeats go on)
    node = 0
    start_s = 7.0
    end_s = 8.0

Flags add to the file's lists (``--imu-dropout 5:5.5``, ``--rtk-dropout S:E``,
``--rtk-outage S:E``, ``--rtk-fix S:E:Q``, ``--rtk-jump AT:FORWARD_M[:DURATION_S]``,
``--drive-reset NODE@AT``, ``--encoder-dropout NODE@START:END``) and override its drop rates
(``--can-drop-rate P`` sets both directions, ``--can-rx-drop-rate``, ``--can-tx-drop-rate``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from sim_bridge.emulators.rtk import FixWindow, Jump
from sim_bridge.emulators.windows import Window


class FaultConfigError(ValueError):
    """A fault file or flag that cannot be used (one-line message)."""


@dataclass(frozen=True, slots=True)
class DriveReset:
    """Reboot drive ``node`` at simulated time ``at_s``."""

    node: int
    at_s: float

    def __post_init__(self) -> None:
        if self.at_s < 0.0 or not 0 <= self.node <= 63:
            raise ValueError("drive reset needs node 0..63 and at_s >= 0")


@dataclass(frozen=True, slots=True)
class EncoderDropout:
    """Drive ``node`` sends no encoder estimates for ``start_s <= t < end_s``."""

    node: int
    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        Window(self.start_s, self.end_s)  # validates the span
        if not 0 <= self.node <= 63:
            raise ValueError("encoder dropout needs node 0..63")

    def __contains__(self, time_s: object) -> bool:
        return isinstance(time_s, int | float) and self.start_s <= time_s < self.end_s


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """Every fault to inject in one run."""

    can_rx_drop_rate: float = 0.0
    can_tx_drop_rate: float = 0.0
    imu_dropouts: tuple[Window, ...] = ()
    rtk_dropouts: tuple[Window, ...] = ()
    rtk_outages: tuple[Window, ...] = ()
    rtk_fixes: tuple[FixWindow, ...] = ()
    rtk_jumps: tuple[Jump, ...] = ()
    drive_resets: tuple[DriveReset, ...] = ()
    encoder_dropouts: tuple[EncoderDropout, ...] = ()

    def __post_init__(self) -> None:
        for rate in (self.can_rx_drop_rate, self.can_tx_drop_rate):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"drop rate {rate} not in 0..1")

    def plus(self, other: FaultConfig, *, rx_rate: float | None = None,
             tx_rate: float | None = None) -> FaultConfig:
        """This config with ``other``'s events appended and the given rates overriding."""
        return replace(
            self,
            can_rx_drop_rate=self.can_rx_drop_rate if rx_rate is None else rx_rate,
            can_tx_drop_rate=self.can_tx_drop_rate if tx_rate is None else tx_rate,
            imu_dropouts=self.imu_dropouts + other.imu_dropouts,
            rtk_dropouts=self.rtk_dropouts + other.rtk_dropouts,
            rtk_outages=self.rtk_outages + other.rtk_outages,
            rtk_fixes=self.rtk_fixes + other.rtk_fixes,
            rtk_jumps=self.rtk_jumps + other.rtk_jumps,
            drive_resets=self.drive_resets + other.drive_resets,
            encoder_dropouts=self.encoder_dropouts + other.encoder_dropouts,
        )

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description (for logs and the endpoints file)."""
        out = asdict(self)
        for jump in out["rtk_jumps"]:
            if math.isinf(jump["duration_s"]):
                jump["duration_s"] = None
        return out


_TABLES: dict[str, dict[str, tuple[str, type, set[str]]]] = {
    "imu": {"dropout": ("imu_dropouts", Window, {"start_s", "end_s"})},
    "rtk": {
        "dropout": ("rtk_dropouts", Window, {"start_s", "end_s"}),
        "outage": ("rtk_outages", Window, {"start_s", "end_s"}),
        "fix": ("rtk_fixes", FixWindow, {"start_s", "end_s", "quality"}),
        "jump": ("rtk_jumps", Jump, {"at_s", "forward_m", "left_m", "up_m", "duration_s"}),
    },
    "drive": {
        "reset": ("drive_resets", DriveReset, {"node", "at_s"}),
        "encoder_dropout": ("encoder_dropouts", EncoderDropout, {"node", "start_s", "end_s"}),
    },
}


def load_faults(path: str | Path) -> FaultConfig:
    """Read a fault TOML file; raise :class:`FaultConfigError` with a one-line reason."""
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise FaultConfigError(f"cannot read fault file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise FaultConfigError(f"fault file {path} is not valid TOML: {exc}") from None
    try:
        return _from_doc(doc)
    except (TypeError, ValueError) as exc:
        raise FaultConfigError(f"fault file {path}: {exc}") from None


def _from_doc(doc: dict[str, Any]) -> FaultConfig:
    unknown = set(doc) - {"can", *_TABLES}
    if unknown:
        raise ValueError(f"unknown section(s) {sorted(unknown)}; expected can, imu, rtk, drive")
    can = doc.get("can", {})
    extra = set(can) - {"rx_drop_rate", "tx_drop_rate"}
    if extra:
        raise ValueError(f"unknown key(s) in [can]: {sorted(extra)}")
    fields: dict[str, Any] = {
        "can_rx_drop_rate": float(can.get("rx_drop_rate", 0.0)),
        "can_tx_drop_rate": float(can.get("tx_drop_rate", 0.0)),
    }
    for section, kinds in _TABLES.items():
        body = doc.get(section, {})
        bad = set(body) - set(kinds)
        if bad:
            raise ValueError(f"unknown table(s) in [{section}]: {sorted(bad)}")
        for kind, (name, cls, keys) in kinds.items():
            entries = body.get(kind, [])
            if not isinstance(entries, list):
                raise ValueError(f"{section}.{kind} must be an array of tables ([[{section}."
                                 f"{kind}]])")
            items = []
            for entry in entries:
                extra = set(entry) - keys
                if extra:
                    raise ValueError(f"unknown key(s) in [[{section}.{kind}]]: {sorted(extra)}")
                items.append(cls(**entry))
            fields[name] = tuple(items)
    return FaultConfig(**fields)


def _floats(text: str, n_min: int, n_max: int, what: str) -> list[float]:
    parts = text.split(":")
    if not n_min <= len(parts) <= n_max:
        raise FaultConfigError(f"{what}: expected {n_min}..{n_max} ':'-separated numbers, "
                               f"got {text!r}")
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise FaultConfigError(f"{what}: {text!r} is not made of numbers") from None


def faults_from_flags(imu_dropouts: list[str], rtk_dropouts: list[str], rtk_outages: list[str],
                      rtk_fixes: list[str], rtk_jumps: list[str],
                      drive_resets: list[str],
                      encoder_dropouts: list[str] | None = None) -> FaultConfig:
    """The events given as command-line strings; raise :class:`FaultConfigError`."""
    try:
        resets = []
        for text in drive_resets:
            node, sep, at = text.partition("@")
            if not sep or not node.strip().isdigit():
                raise FaultConfigError(f"--drive-reset expects NODE@AT_S, got {text!r}")
            resets.append(DriveReset(int(node), _floats(at, 1, 1, "--drive-reset")[0]))
        encoders = []
        for text in encoder_dropouts or []:
            node, sep, span = text.partition("@")
            if not sep or not node.strip().isdigit():
                raise FaultConfigError(f"--encoder-dropout expects NODE@START:END, got {text!r}")
            start, end = _floats(span, 2, 2, "--encoder-dropout")
            encoders.append(EncoderDropout(int(node), start, end))
        fixes = []
        for text in rtk_fixes:
            s, e, q = _floats(text, 3, 3, "--rtk-fix")
            if q != int(q):
                raise FaultConfigError(f"--rtk-fix quality must be an integer, got {text!r}")
            fixes.append(FixWindow(s, e, int(q)))
        jumps = []
        for text in rtk_jumps:
            v = _floats(text, 2, 3, "--rtk-jump")
            jumps.append(Jump(v[0], forward_m=v[1], duration_s=v[2] if len(v) == 3 else math.inf))
        return FaultConfig(
            imu_dropouts=tuple(Window(*_floats(t, 2, 2, "--imu-dropout")) for t in imu_dropouts),
            rtk_dropouts=tuple(Window(*_floats(t, 2, 2, "--rtk-dropout")) for t in rtk_dropouts),
            rtk_outages=tuple(Window(*_floats(t, 2, 2, "--rtk-outage")) for t in rtk_outages),
            rtk_fixes=tuple(fixes), rtk_jumps=tuple(jumps), drive_resets=tuple(resets),
            encoder_dropouts=tuple(encoders),
        )
    except FaultConfigError:
        raise
    except ValueError as exc:
        raise FaultConfigError(str(exc)) from None
