"""Speed-profile files for ``spherepilot-gcs run --profile FILE``: TOML, parsed and encoded.

A profile is an optional ``name`` and one ``[[segment]]`` table per segment, in driving order::

    name = "step 3 then 4 m/s"      # optional; default: the file name without its suffix

    [[segment]]                     # drive at 3 m/s for 10 s ...
    speed_m_s = 3.0
    duration_s = 10.0

    [[segment]]                     # ... then at 4 m/s for 40 m
    speed_m_s = 4.0
    distance_m = 40.0

Every segment has ``speed_m_s`` (> 0) and exactly one of ``duration_s`` (a timed segment) or
``distance_m`` (a distance segment, counted along the vehicle's reference), all finite and > 0;
no other keys; 1 to :data:`MAX_SEGMENTS` segments. Whether a speed is allowed is the vehicle's
call (SpherePilot refuses a mission with a speed over ``SPD_MAX``); the upload reports it.

The vehicle's encoding (the SpherePilot onboard mission codec), two MISSION_ITEM_INTs per
segment: ``MAV_CMD_DO_CHANGE_SPEED`` (param1 1 = ground speed, **param2 = v** m/s, param3 -1),
then ``MAV_CMD_NAV_DELAY`` (**param1 = T** s, param2-4 -1) or ``MAV_CMD_NAV_WAYPOINT`` in
``MAV_FRAME_LOCAL_OFFSET_NED`` with **x = D** metres forward, sent as ``round(D * 1e4)``
(MISSION_ITEM_INT scales a local-frame x by 1e4), y = z = 0. When the last segment ends the
vehicle switches to HOLD.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError
from ground.mavlink.mission_client import MissionItem

MAX_SEGMENTS = 256
"""512 mission items, the SpherePilot vehicle's mission size."""
LOCAL_SCALE = 1e4
"""MISSION_ITEM_INT: a local-frame x is metres * 1e4 (common.xml)."""
MAX_DISTANCE_M = (2**31 - 1) / LOCAL_SCALE
"""The longest distance an int32 x holds at that scale (~214 km)."""
SPEED_TYPE_GROUND = 1.0
DISTANCE_WAIT_FACTOR = 2.0
DISTANCE_WAIT_MARGIN_S = 5.0
_TOP_KEYS = frozenset({"name", "segment"})
_SEGMENT_KEYS = frozenset({"speed_m_s", "duration_s", "distance_m"})
_Fail = Callable[[str], "ProfileError"]


class ProfileError(InputError):
    """A profile file that is missing, unreadable or not a valid profile (exit 2)."""


@dataclass(frozen=True, slots=True)
class Segment:
    """Drive at ``speed_m_s`` for ``duration_s`` seconds or for ``distance_m`` metres."""

    speed_m_s: float
    duration_s: float | None = None
    distance_m: float | None = None

    @property
    def nominal_s(self) -> float:
        """How long the segment lasts on a step reference (T, or D / v)."""
        if self.duration_s is not None:
            return self.duration_s
        return float(self.distance_m or 0.0) / self.speed_m_s

    def to_json(self) -> dict[str, float]:
        length = ({"duration_s": self.duration_s} if self.duration_s is not None
                  else {"distance_m": float(self.distance_m or 0.0)})
        return {"speed_m_s": self.speed_m_s, **length}

    def describe(self) -> str:
        """``1.5 m/s for 3 s`` or ``2.5 m/s for 4 m``."""
        if self.duration_s is not None:
            return f"{self.speed_m_s:g} m/s for {self.duration_s:g} s"
        return f"{self.speed_m_s:g} m/s for {self.distance_m:g} m"


@dataclass(frozen=True, slots=True)
class Profile:
    """A parsed profile file (``path`` as given, made absolute)."""

    name: str
    path: Path
    segments: tuple[Segment, ...]

    @property
    def nominal_s(self) -> float:
        """The profile's length on a step reference (sum of T and D / v)."""
        return sum(s.nominal_s for s in self.segments)

    @property
    def wait_s(self) -> float:
        """How long (vehicle time) to let AUTO run before stopping it: the timed total plus,
        per distance segment, :data:`DISTANCE_WAIT_FACTOR` x D / v + a margin (a ramped
        reference, a slow start)."""
        return sum(s.nominal_s if s.duration_s is not None
                   else DISTANCE_WAIT_FACTOR * s.nominal_s + DISTANCE_WAIT_MARGIN_S
                   for s in self.segments)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "path": str(self.path),
                "segments": [s.to_json() for s in self.segments]}

    def describe(self) -> str:
        return f"profile {self.name!r} ({', then '.join(s.describe() for s in self.segments)})"

    def mission_items(self) -> list[MissionItem]:
        """The mission: DO_CHANGE_SPEED, then NAV_DELAY or NAV_WAYPOINT, per segment."""
        return [item for seg in self.segments for item in segment_items(seg)]


def segment_items(seg: Segment) -> list[MissionItem]:
    """The two mission items of one segment (see the module docstring)."""
    speed = MissionItem(mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=SPEED_TYPE_GROUND,
                        param2=seg.speed_m_s, param3=-1.0)
    if seg.duration_s is not None:
        return [speed, MissionItem(mavlink2.MAV_CMD_NAV_DELAY, param1=seg.duration_s,
                                   param2=-1.0, param3=-1.0, param4=-1.0)]
    return [speed, MissionItem(mavlink2.MAV_CMD_NAV_WAYPOINT,
                               frame=mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
                               x=int(round(float(seg.distance_m or 0.0) * LOCAL_SCALE)))]


def load_profile(path: str | Path) -> Profile:
    """Read and check the profile at ``path`` (:class:`ProfileError`, one line, if bad)."""
    where = Path(path)
    try:
        text = where.read_bytes()
    except FileNotFoundError:
        raise ProfileError(f"profile {path} not found") from None
    except OSError as exc:
        raise ProfileError(f"profile {path} cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProfileError(f"profile {path}: not UTF-8 text (a TOML file is)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"profile {path}: not valid TOML: {exc}") from None
    return parse_profile(data, where.expanduser().absolute(), shown=str(path))


def parse_profile(data: Mapping[str, Any], path: Path, *, shown: str | None = None) -> Profile:
    """The :class:`Profile` a parsed TOML document describes (``path``: where it came from;
    errors name it as ``shown``, default ``path``)."""
    def fail(what: str) -> ProfileError:
        return ProfileError(f"profile {path if shown is None else shown}: {what}")

    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise fail(f"unknown key {_names(unknown)} (a profile has name and [[segment]] "
                   "tables)")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name.strip():
        raise fail("name must be a non-empty string")
    raw = data.get("segment")
    if raw is None or raw == []:
        raise fail("no segments: add [[segment]] tables with speed_m_s and duration_s or "
                   "distance_m")
    if not isinstance(raw, list) or not all(isinstance(s, dict) for s in raw):
        raise fail("segment must be an array of tables: write each as [[segment]]")
    if len(raw) > MAX_SEGMENTS:
        raise fail(f"{len(raw)} segments, at most {MAX_SEGMENTS}")
    segments = tuple(_segment(i, s, fail) for i, s in enumerate(raw, start=1))
    return Profile(" ".join(name.split()), path, segments)


def _segment(index: int, raw: Mapping[str, Any], fail: _Fail) -> Segment:
    def bad(what: str) -> ProfileError:
        return fail(f"segment {index}: {what}")

    unknown = sorted(set(raw) - _SEGMENT_KEYS)
    if unknown:
        raise bad(f"unknown key {_names(unknown)} (use speed_m_s and duration_s or "
                  "distance_m)")
    if "speed_m_s" not in raw:
        raise bad("speed_m_s is missing")
    lengths = [k for k in ("duration_s", "distance_m") if k in raw]
    if len(lengths) == 2:
        raise bad("has both duration_s and distance_m: keep one (a timed or a distance "
                  "segment)")
    if not lengths:
        raise bad("needs duration_s (a timed segment) or distance_m (a distance segment)")
    values = {k: _positive(k, raw[k], bad) for k in ("speed_m_s", *lengths)}
    if values.get("distance_m", 0.0) > MAX_DISTANCE_M:
        raise bad(f"distance_m {values['distance_m']:g} is over {MAX_DISTANCE_M:.0f} m "
                  "(what MISSION_ITEM_INT holds)")
    return Segment(values["speed_m_s"], values.get("duration_s"), values.get("distance_m"))


def _positive(key: str, value: Any, bad: _Fail) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise bad(f"{key} must be a number, not {value!r}")
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise bad(f"{key} must be a finite number > 0, not {value!r}")
    return number


def _names(keys: list[str]) -> str:
    return ", ".join(repr(k) for k in keys)
