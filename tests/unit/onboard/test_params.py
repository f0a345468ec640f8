"""Param declarations and the ParamStore: validation, set/refuse, listeners, files, diff."""

from __future__ import annotations

import math
import os
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.params import (
    Param,
    ParamDiff,
    ParamStore,
    UnknownParamError,
    format_value,
    read_param_file,
)
from onboard.support.errors import ConfigError

GAIN = Param("TST_GAIN", 1.5, 0.0, 20.0, "1/s", "a gain")
MODE = Param("TST_MODE", 0, 0, 2, "", "an enum: 0 a, 1 b, 2 c", integer=True)
NEG = Param("TST_OFFSET", -0.25, -10.0, 10.0, "m", "a signed offset")
BOOT = Param("TST_PORT", 1, 0, 3, "", "needs a reboot", integer=True, reboot_required=True)
ALL = (GAIN, MODE, NEG, BOOT)


def make_store() -> ParamStore:
    return ParamStore(ALL)


# --- declarations ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["A", "FAI_K1", "X" * 16, "CTL_TYPE", "A1_B2"])
def test_given_a_valid_name_then_the_param_is_declared(name: str) -> None:
    assert Param(name, 0.0, 0.0, 1.0, "", "doc").name == name


@pytest.mark.parametrize(
    "name", ["", "X" * 17, "fai_k1", "1ABC", "_ABC", "ABC_", "FAI-K1", "FAI K1", "FAÏ_K1"]
)
def test_given_a_bad_name_then_declaring_raises(name: str) -> None:
    with pytest.raises(ValueError, match="bad parameter name"):
        Param(name, 0.0, 0.0, 1.0, "", "doc")


@pytest.mark.parametrize(
    ("default", "low", "high", "integer"),
    [(2.0, 0.0, 1.0, False), (math.nan, 0.0, 1.0, False), (0.0, -math.inf, 1.0, False),
     (0.5, 0.0, 1.0, True), (0.0, 0.0, 2.5, True)],
)
def test_given_an_inconsistent_declaration_then_it_raises(
    default: float, low: float, high: float, integer: bool
) -> None:
    with pytest.raises(ValueError):
        Param("TST_X", default, low, high, "", "doc", integer=integer)


def test_given_a_name_registered_twice_then_register_raises_and_adds_nothing() -> None:
    store = make_store()
    with pytest.raises(ValueError, match="TST_GAIN"):
        store.register([Param("TST_NEW", 0, 0, 1, "", "d"), GAIN])
    assert "TST_NEW" not in store
    with pytest.raises(ValueError, match="TST_A"):
        ParamStore([Param("TST_A", 0, 0, 1, "", "d"), Param("TST_A", 0, 0, 1, "", "d")])


# --- set / refuse ---------------------------------------------------------------------------
def test_given_defaults_then_get_returns_them() -> None:
    store = make_store()
    assert store.get("TST_GAIN") == 1.5
    assert store.get("TST_OFFSET") == -0.25
    assert store.param("TST_MODE") is MODE


@pytest.mark.parametrize(
    ("name", "value", "why"),
    [("TST_GAIN", math.nan, "finite"), ("TST_GAIN", math.inf, "finite"),
     ("TST_GAIN", -math.inf, "finite"), ("TST_GAIN", -5.0, "outside"),
     ("TST_GAIN", 20.5, "outside"), ("TST_MODE", 1.5, "whole"), ("TST_MODE", 3, "outside"),
     ("TST_GAIN", "3", "number"), ("TST_GAIN", True, "number"), ("TST_NOPE", 1.0, "unknown")],
)
def test_given_a_bad_value_then_set_refuses_it_and_keeps_the_old_one(
    name: str, value: float, why: str
) -> None:
    store = make_store()
    before = store.as_dict()
    result = store.set(name, value)
    assert not result.accepted
    assert why in result.reason
    assert store.as_dict() == before
    if name in store:
        assert result.value == before[name]


def test_given_a_valid_value_then_set_applies_it() -> None:
    store = make_store()
    result = store.set("TST_GAIN", 0.8)
    assert (result.accepted, result.value, result.reason) == (True, 0.8, "")
    assert store.get("TST_GAIN") == 0.8
    assert store.set("TST_MODE", 2.0).accepted and store.get("TST_MODE") == 2.0
    assert store.set("TST_GAIN", np.float32(3.0)).value == 3.0
    assert store.set("TST_GAIN", 0).accepted and store.get("TST_GAIN") == 0.0  # bounds inclusive


def test_given_a_bound_rounded_to_real32_then_set_takes_the_bound() -> None:
    # a GCS sends the documented max 0.3 as float32(0.3) = 0.30000001192...
    store = ParamStore([Param("TST_LIM", 0.1, 0.0, 0.3, "rad", "limit")])
    wire = struct.unpack("<f", struct.pack("<f", 0.3))[0]
    assert wire > 0.3
    result = store.set("TST_LIM", wire)
    assert result.accepted and result.value == 0.3
    assert not store.set("TST_LIM", 0.3001).accepted


def test_given_a_reboot_param_then_set_says_so() -> None:
    result = make_store().set("TST_PORT", 2)
    assert result.accepted and result.reboot_required and "reboot" in result.reason


def test_given_unknown_names_then_get_and_index_raise_a_one_line_key_error() -> None:
    store = make_store()
    for call in (store.get, store.index, store.param):
        with pytest.raises(KeyError) as info:
            call("TST_NOPE")
        assert isinstance(info.value, UnknownParamError | ConfigError)
        assert str(info.value) == "unknown parameter 'TST_NOPE'"


# --- order ----------------------------------------------------------------------------------
def test_names_are_sorted_and_index_matches_whatever_the_registration_order() -> None:
    a, b = ParamStore(ALL), ParamStore(reversed(ALL))
    assert a.names() == b.names() == tuple(sorted(p.name for p in ALL))
    assert [a.index(n) for n in a.names()] == list(range(len(a)))
    assert [p.name for p, _v in a.items()] == list(a.names()) == list(a.as_dict())


# --- listeners ------------------------------------------------------------------------------
def test_given_listeners_then_only_matching_changes_are_heard() -> None:
    store = make_store()
    store.register([Param("OTHER_X", 0, 0, 1, "", "d")])
    exact: list[tuple[str, float]] = []
    prefix: list[str] = []
    every: list[str] = []
    store.subscribe("TST_GAIN", lambda n, v: exact.append((n, v)))
    store.subscribe("TST_", lambda n, v: prefix.append(n))
    stop = store.subscribe("*", lambda n, v: every.append(n))
    store.set("TST_GAIN", 2.0)
    store.set("TST_GAIN", 2.0)  # unchanged: not heard
    store.set("TST_GAIN", -1.0)  # refused: not heard
    store.set("TST_MODE", 1)
    store.set("OTHER_X", 1)
    stop()
    store.set("OTHER_X", 0)
    assert exact == [("TST_GAIN", 2.0)]
    assert prefix == ["TST_GAIN", "TST_MODE"]
    assert every == ["TST_GAIN", "TST_MODE", "OTHER_X"]


def test_given_a_failing_listener_then_the_others_still_run_and_the_value_is_set() -> None:
    store = make_store()
    heard: list[str] = []

    def broken(name: str, value: float) -> None:
        raise RuntimeError("listener bug")

    store.subscribe("TST_", broken)
    store.subscribe("TST_", lambda n, v: heard.append(n))
    with pytest.raises(RuntimeError, match="listener bug"):
        store.set("TST_GAIN", 3.0)
    assert heard == ["TST_GAIN"] and store.get("TST_GAIN") == 3.0


# --- files ----------------------------------------------------------------------------------
def mavproxy_read(path: Path) -> dict[str, float]:
    """pymavlink mavparm.MAVParmDict.load's parsing, as MAVProxy's ``param load`` does it."""
    out: dict[str, float] = {}
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line[0] == "#":
            continue
        a = line.replace(",", " ").split()
        assert len(a) == 2, f"MAVProxy would reject {line!r}"
        out[a[0]] = float(a[1])
    return out


def test_given_a_saved_store_then_the_file_is_in_mavproxy_layout(tmp_path: Path) -> None:
    store = make_store()
    store.set("TST_GAIN", 1e-7)
    path = tmp_path / "p.param"
    store.save(path)
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    assert [ln.split()[0] for ln in lines] == sorted(store.names())
    for line in lines:  # "%-16.16s %f"
        assert re.fullmatch(r"[A-Z0-9_ ]{16} \S+", line), line
    assert "TST_OFFSET       -0.250000" in lines
    assert mavproxy_read(path) == store.as_dict()  # 1e-7 kept exactly (%f would give 0)
    assert [p.name for p in tmp_path.iterdir()] == ["p.param"]  # no temp file left


finite_in_range = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(
    gain=st.floats(0.0, 20.0), mode=st.integers(0, 2), offset=finite_in_range,
    port=st.integers(0, 3),
)
def test_save_load_round_trip_is_exact(
    tmp_path_factory: pytest.TempPathFactory, gain: float, mode: int, offset: float, port: int
) -> None:
    path = tmp_path_factory.mktemp("rt") / "p.param"
    store = make_store()
    for name, value in zip(("TST_GAIN", "TST_MODE", "TST_OFFSET", "TST_PORT"),
                           (gain, mode, offset, port), strict=True):
        assert store.set(name, value).accepted
    store.save(path)
    other = make_store()
    report = other.load(path)
    assert report.ok and set(report.applied) == set(store.names())
    assert other.as_dict() == store.as_dict()
    assert other.diff(store) == [] and store.diff(path) == []
    assert float(format_value(gain)) == gain


def test_given_unknown_names_and_bad_values_then_load_applies_the_rest_and_reports(
    tmp_path: Path,
) -> None:
    path = tmp_path / "p.param"
    path.write_text(
        "# a comment\n\nTST_GAIN 2.5\nTST_NOPE 1\nTST_MODE 1.5\nTST_OFFSET nan\n"
        "TST_PORT,2   # Mission Planner comma, inline comment\n"
        "1\t1\tTST_MODE\t2\t9\n"  # QGroundControl line
    )
    store = make_store()
    report = store.load(path)
    assert store.get("TST_GAIN") == 2.5 and store.get("TST_PORT") == 2.0
    assert store.get("TST_MODE") == 2.0 and store.get("TST_OFFSET") == -0.25
    assert [(i.line, i.name) for i in report.unknown] == [(4, "TST_NOPE")]
    assert [(i.line, i.name) for i in report.refused] == [(5, "TST_MODE"), (6, "TST_OFFSET")]
    assert set(report.changed) == {"TST_GAIN", "TST_PORT", "TST_MODE"}
    assert not report.ok
    assert "\n" not in report.summary() and "TST_NOPE" in report.summary()


@pytest.mark.parametrize(
    ("text", "line"),
    [("TST_GAIN 1\nTST_MODE\n", 2), ("TST_GAIN one\n", 1), ("TST_GAIN 1 2\n", 1),
     ("# ok\nTST_GAIN 0x1G\n", 2)],
)
def test_given_a_broken_file_then_load_raises_one_line_naming_file_and_line_and_applies_nothing(
    tmp_path: Path, text: str, line: int
) -> None:
    path = tmp_path / "broken.param"
    path.write_text("TST_OFFSET 3\n" + text)
    store = make_store()
    with pytest.raises(ConfigError) as info:
        store.load(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and f"line {line + 1}" in message
    assert store.get("TST_OFFSET") == -0.25


def test_given_a_missing_or_binary_file_then_load_raises_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        make_store().load(tmp_path / "missing.param")
    binary = tmp_path / "bin.param"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="UTF-8"):
        make_store().load(binary)


def test_given_hex_values_then_they_load_like_mavproxy(tmp_path: Path) -> None:
    path = tmp_path / "hex.param"
    path.write_text("TST_MODE 0x2\n")
    assert read_param_file(path) == [(1, "TST_MODE", 2.0)]


def test_given_an_unwritable_target_then_save_raises_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot write"):
        make_store().save(tmp_path / "no-such-dir" / "p.param")


def test_given_an_existing_file_then_save_replaces_it_whole(tmp_path: Path) -> None:
    path = tmp_path / "p.param"
    path.write_text("old content that is longer than the new one " * 100)
    make_store().save(path)
    assert mavproxy_read(path) == make_store().as_dict()
    assert os.listdir(tmp_path) == ["p.param"]


# --- diff -----------------------------------------------------------------------------------
def test_diff_lists_changed_and_one_sided_names_and_ignores_real32_rounding(
    tmp_path: Path,
) -> None:
    store = make_store()
    other = {"TST_GAIN": struct.unpack("<f", struct.pack("<f", 1.5))[0], "TST_MODE": 1.0,
             "TST_OFFSET": -0.25, "TST_EXTRA": 4.0}
    assert store.diff(other) == [
        ParamDiff("TST_EXTRA", None, 4.0),
        ParamDiff("TST_MODE", 0.0, 1.0),
        ParamDiff("TST_PORT", 1.0, None),
    ]
    path = tmp_path / "p.param"
    store.save(path)
    store.set("TST_GAIN", 0.697)
    assert store.diff(path) == [ParamDiff("TST_GAIN", 0.697, 1.5)]
    twin = make_store()
    twin.set("TST_GAIN", float(np.float32(0.697)))  # what a GCS round trip leaves
    assert store.diff(twin) == []


def test_reset_defaults_restores_every_default() -> None:
    store = make_store()
    store.set("TST_GAIN", 9.0)
    store.set("TST_MODE", 2)
    store.reset_defaults()
    assert store.as_dict() == make_store().as_dict()
