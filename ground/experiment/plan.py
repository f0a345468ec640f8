"""What one experiment run drives and how it is analysed: one of the paper's experiments
(``paper.experiments``, on a course of ``paper.course``) or a speed-profile file
(``ground.experiment.profile``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.experiment.profile import Profile
from ground.mavlink.mission_client import MissionItem


def mission_items(speed_m_s: float, duration_s: float) -> list[MissionItem]:
    """One timed segment (docs/interfaces.md / the onboard mission codec's encoding)."""
    return [
        MissionItem(mavlink2.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=speed_m_s, param3=-1.0),
        MissionItem(mavlink2.MAV_CMD_NAV_DELAY, param1=duration_s, param2=-1.0, param3=-1.0,
                    param4=-1.0),
    ]


@dataclass(frozen=True, slots=True)
class Plan:
    """What one run drives and how it is analysed: the paper's experiment or a profile."""

    what: str  # for the progress lines, e.g. "experiment 1 (3 m/s for 20 s)"
    word: str  # "experiment" or "profile"
    items: list[MissionItem]
    wait_s: float  # vehicle seconds of AUTO before we stop it ourselves (+ END_MARGIN_S)
    parameters: dict[str, Any]
    analyse: Callable[[Path, str, int, dict[str, Any]], dict[str, Any]]  # tlog, ctl, sysid, extra


def experiment_plan(experiment: int, course: str) -> Plan:
    from ground.analysis.telemetry import telemetry_indicators
    from paper.course import COURSE_FEATURES
    from paper.experiments import EXPERIMENTS

    exp = EXPERIMENTS[experiment]

    def analyse(tlog: Path, controller: str, sysid: int, extra: dict[str, Any]) -> dict[str, Any]:
        return telemetry_indicators(tlog, exp, controller=controller, sysid=sysid,
                                    features=COURSE_FEATURES[course],
                                    extra={"course": course, **extra})

    return Plan(f"experiment {experiment} ({exp.speed_mps:g} m/s for {exp.duration_s:g} s)",
                 "experiment", mission_items(exp.speed_mps, exp.duration_s), exp.duration_s,
                 {"experiment": experiment, "speed_mps": exp.speed_mps, "course": course,
                  "duration_s": exp.duration_s,
                  "mission": [{"speed_mps": exp.speed_mps, "duration_s": exp.duration_s}]},
                 analyse)


def profile_plan(profile: Profile) -> Plan:
    from ground.analysis.profile_metrics import profile_indicators

    def analyse(tlog: Path, controller: str, sysid: int, extra: dict[str, Any]) -> dict[str, Any]:
        return profile_indicators(tlog, profile.segments, profile=profile.to_json(),
                                  controller=controller, sysid=sysid, extra=extra)

    return Plan(profile.describe(), "profile", profile.mission_items(), profile.wait_s,
                 {"profile": profile.to_json(), "nominal_s": profile.nominal_s,
                  "mission": [s.to_json() for s in profile.segments]}, analyse)
