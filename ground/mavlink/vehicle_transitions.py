"""The vehicle's own word on why it left a mode or disarmed.

SpherePilot's vehicle sends one STATUSTEXT per change with a fixed prefix:
``Mode AUTO->HOLD: <cause>`` for a mode change, ``Disarmed: <cause>`` for a disarm (cause e.g.
``mission complete``, ``failsafe: GCS heartbeat lost``, ``EKF failsafe: ...``, ``commanded``).
Another vehicle may send neither: then there is no stated cause.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ground.mavlink.statustext import StatusText

_MODE_CHANGE = re.compile(r"Mode (?P<old>[A-Z_]+)->(?P<new>[A-Z_]+): (?P<cause>.+)")
_DISARMED = re.compile(r"Disarmed: (?P<cause>.+)")
DISARMED = "DISARMED"  # ``new`` of a disarm


@dataclass(frozen=True, slots=True)
class Transition:
    """One announced change: ``old`` -> ``new`` mode (``new`` = DISARMED for a disarm)."""

    old: str | None
    new: str
    cause: str
    text: str

    def as_dict(self) -> dict[str, Any]:
        return {"from": self.old, "to": self.new, "cause": self.cause, "text": self.text}


def parse_transition(text: str) -> Transition | None:
    """The change ``text`` announces, or None when it is no such text."""
    match = _MODE_CHANGE.fullmatch(text.strip())
    if match is not None:
        return Transition(match["old"], match["new"], match["cause"], text)
    match = _DISARMED.fullmatch(text.strip())
    if match is not None:
        return Transition(None, DISARMED, match["cause"], text)
    return None


def why_auto_ended(texts: Iterable[StatusText]) -> Transition | None:
    """The first announced change that ended AUTO (a mode change out of AUTO, or a disarm)
    among ``texts`` (in arrival order), or None when the vehicle announced none."""
    for entry in texts:
        change = parse_transition(entry.text)
        if change is not None and (change.new == DISARMED or change.old == "AUTO"):
            return change
    return None
