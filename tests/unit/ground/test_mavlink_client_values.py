"""Pure pieces of the ground station: STATUSTEXT chunks, parameter files, mode and speed
parsing, REAL32 values."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError
from ground.mavlink import paramfile
from ground.mavlink.commands import ModeRequest, parse_speed
from ground.mavlink.params_client import float32, same_value, shortest
from ground.mavlink.statustext import StatusTexts

PACKER = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def wire(msg: object) -> object:
    """``msg`` as a receiver sees it (packed and parsed)."""
    parser = mavlink2.MAVLink(None)
    (out,) = parser.parse_buffer(msg.pack(PACKER))  # type: ignore[attr-defined]
    return out


def statustext(text: bytes, text_id: int = 0, seq: int = 0, severity: int = 4) -> object:
    return wire(mavlink2.MAVLink_statustext_message(severity, text, text_id, seq))


# --- STATUSTEXT -----------------------------------------------------------------------------
def test_given_chunks_then_one_text_is_reassembled() -> None:
    texts = StatusTexts()
    long = ("PreArm: " + "x" * 60).encode()
    assert texts.add(statustext(long[:50], 7, 0), 0.0) is None
    done = texts.add(statustext(long[50:], 7, 1), 0.0)
    assert done is not None and done.text == long.decode() and done.severity_name == "WARNING"
    assert [t.text for t in texts.since(0)] == [long.decode()]


def test_given_a_lost_chunk_then_the_text_is_dropped() -> None:
    texts = StatusTexts()
    texts.add(statustext(b"a" * 50, 3, 0), 0.0)
    assert texts.add(statustext(b"tail", 3, 2), 0.0) is None
    assert texts.since(0) == []


def test_given_texts_then_since_filters_by_mark_and_severity() -> None:
    texts = StatusTexts()
    texts.add(statustext(b"Armed", severity=6), 0.0)
    mark = texts.last_seq
    texts.add(statustext(b"PreArm: estimator not ready", severity=4), 0.0)
    texts.add(statustext(b"info", severity=6), 0.0)
    assert [t.text for t in texts.since(mark, max_severity=4)] == ["PreArm: estimator not ready"]


# --- values and files ------------------------------------------------------------------------
finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@given(finite32)
def test_property_shortest_and_file_values_keep_the_real32(value: float) -> None:
    assert float32(shortest(value)) == float32(value)
    assert float32(float(paramfile.format_value(value))) == float32(value)


@given(st.dictionaries(st.from_regex(r"[A-Z][A-Z0-9_]{0,15}", fullmatch=True), finite32,
                       max_size=20))
def test_property_a_saved_file_reads_back(tmp_path_factory: pytest.TempPathFactory,
                                          values: dict[str, float]) -> None:
    path = tmp_path_factory.mktemp("params") / "p.parm"
    paramfile.write_params(path, values)
    back = paramfile.read_params(path)
    assert set(back) == set(values)
    assert all(same_value(back[n], values[n]) for n in values)


def test_given_mavproxy_mission_planner_and_qgc_lines_then_all_are_read(tmp_path: Path) -> None:
    path = tmp_path / "mixed.parm"
    path.write_text("# comment\nFAI_K1 0.8\nfai_k2,1.5\n1\t1\tSPD_MAX\t6.0\t9\n"
                    "CTL_TYPE 0x2  # hex\n\n")
    assert paramfile.read_params(path) == {"FAI_K1": 0.8, "FAI_K2": 1.5, "SPD_MAX": 6.0,
                                           "CTL_TYPE": 2.0}
    assert paramfile.format_value(0.697) == "0.697000"
    assert paramfile.format_value(1e-7) == "1e-07"


@pytest.mark.parametrize(("body", "reason"), [
    ("FAI_K1\n", "expected 'NAME VALUE'"),
    ("FAI_K1 abc\n", "not a number"),
    ("FAI_K1 nan\n", "must be finite"),
    ("A_NAME_LONGER_THAN_16 1\n", "bad parameter name"),
])
def test_given_a_bad_line_then_input_error_names_the_line(tmp_path: Path, body: str,
                                                          reason: str) -> None:
    path = tmp_path / "bad.parm"
    path.write_text("OK 1\n" + body)
    with pytest.raises(InputError, match=f"line 2: .*{reason}"):
        paramfile.read_params(path)


def test_given_a_missing_file_then_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        paramfile.read_params(tmp_path / "none.parm")


def test_diff_compares_at_real32_precision() -> None:
    result = paramfile.diff({"A": 0.697, "B": 2.0, "C": 1.0}, {"A": float32(0.697), "B": 3.0,
                                                                 "D": 0.0})
    assert result.as_dict() == {"differ": [{"name": "B", "file": 2.0, "vehicle": 3.0}],
                                "missing_on_vehicle": ["C"], "not_in_file": ["D"]}


# --- modes and speeds ------------------------------------------------------------------------
def test_mode_names_resolve_per_vehicle_type() -> None:
    assert ModeRequest.parse("hold").resolve(mavlink2.MAV_TYPE_GROUND_ROVER) == (4, "HOLD")
    assert ModeRequest.parse("GUIDED").resolve(mavlink2.MAV_TYPE_GROUND_ROVER) == (15, "GUIDED")
    assert ModeRequest.parse("GUIDED").resolve(mavlink2.MAV_TYPE_QUADROTOR) == (4, "GUIDED")
    assert ModeRequest.parse("10").resolve(mavlink2.MAV_TYPE_GROUND_ROVER) == (10, "AUTO")
    with pytest.raises(ValueError, match="unknown mode"):
        ModeRequest.parse("FLY")
    with pytest.raises(InputError, match="not a mode of this vehicle"):
        ModeRequest.parse("ALT_HOLD").resolve(mavlink2.MAV_TYPE_GROUND_ROVER)


@pytest.mark.parametrize("text", ["abc", "nan", "inf", "-1", "-2"])
def test_speed_refuses_non_numbers_and_mavlink_markers(text: str) -> None:
    with pytest.raises(ValueError):
        parse_speed(text)


def test_speed_takes_numbers() -> None:
    assert parse_speed("2") == 2.0 and parse_speed("-0.5") == -0.5
    assert math.isclose(parse_speed("1e-1"), 0.1)
