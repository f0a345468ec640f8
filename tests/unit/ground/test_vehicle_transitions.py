"""The ground station picks the vehicle's stated cause out of its STATUSTEXTs."""

from __future__ import annotations

from ground.mavlink.statustext import StatusText
from ground.mavlink.vehicle_transitions import DISARMED, parse_transition, why_auto_ended


def texts(*lines: str) -> list[StatusText]:
    return [StatusText(i + 1, float(i), 1, 1, 6, line) for i, line in enumerate(lines)]


def test_given_the_two_prefixes_then_they_parse_and_other_texts_do_not() -> None:
    change = parse_transition("Mode AUTO->HOLD: failsafe: GCS heartbeat lost")
    assert change is not None
    assert (change.old, change.new) == ("AUTO", "HOLD")
    assert change.cause == "failsafe: GCS heartbeat lost"
    disarm = parse_transition("Disarmed: EKF failsafe: stopped")
    assert disarm is not None and (disarm.new, disarm.cause) == (DISARMED, "EKF failsafe: stopped")
    for other in ("Disarmed", "Failsafe: GCS heartbeat lost: HOLD", "RTK: fix lost, dead reckoning",
                  "Mode AUTO: x"):
        assert parse_transition(other) is None


def test_given_a_warning_after_the_mode_change_then_the_mode_change_is_the_cause() -> None:
    seen = texts("Mode HOLD->AUTO: commanded", "Failsafe: lean 12 deg over LEAN_MAX: HOLD",
                 "Mode AUTO->HOLD: failsafe: lean 12 deg over LEAN_MAX",
                 "RTK: position reset by -0.85 m (jump)", "Disarmed: commanded")
    ended = why_auto_ended(seen)
    assert ended is not None
    assert ended.text == "Mode AUTO->HOLD: failsafe: lean 12 deg over LEAN_MAX"


def test_given_a_disarm_in_auto_then_the_disarm_is_the_cause() -> None:
    ended = why_auto_ended(texts("Mode HOLD->AUTO: commanded",
                                 "Disarmed: failsafe: drive 0 out of closed loop",
                                 "Mode AUTO->HOLD: commanded"))
    assert ended is not None and ended.as_dict() == {
        "from": None, "to": DISARMED, "cause": "failsafe: drive 0 out of closed loop",
        "text": "Disarmed: failsafe: drive 0 out of closed loop"}
    assert why_auto_ended(texts("Armed", "RTK: fix lost, dead reckoning")) is None
