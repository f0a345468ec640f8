"""Given the endpoint over a real ParamStore: list, read, set, refused set, 16-char ids."""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2
LONG_NAME = "CTL_LONGNAME_16C"


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_request_list_streams_every_parameter_once(link, store) -> None:
    _endpoint, gcs = link
    gcs.mav.param_request_list_send(1, 1)
    values = gcs.collect_n("PARAM_VALUE", len(store))
    assert gcs.recv("PARAM_VALUE", 0.2) is None  # and no more
    assert len(values) == len(store)
    assert sorted(v.param_index for v in values) == list(range(len(store)))
    assert {v.param_count for v in values} == {len(store)}
    assert {v.param_type for v in values} == {M.MAV_PARAM_TYPE_REAL32}
    by_name = {v.param_id: v for v in values}
    assert set(by_name) == set(store.names())
    assert by_name["FAI_K1"].param_value == 2.5
    assert by_name[LONG_NAME].param_index == store.index(LONG_NAME)


def test_read_by_name_and_by_index(link, store) -> None:
    _endpoint, gcs = link
    gcs.mav.param_request_read_send(1, 1, b"FAI_LAMBDA", -1)
    v = gcs.recv("PARAM_VALUE")
    assert (v.param_id, v.param_value) == ("FAI_LAMBDA", f32(0.8))
    assert v.param_index == store.index("FAI_LAMBDA")
    gcs.mav.param_request_read_send(1, 1, b"", store.index("CTL_TYPE"))
    v = gcs.recv("PARAM_VALUE")
    assert v.param_id == "CTL_TYPE" and v.param_value == 0.0


def test_a_16_character_id_travels_without_terminator_both_ways(link, store) -> None:
    _endpoint, gcs = link
    gcs.mav.param_request_read_send(1, 1, LONG_NAME.encode(), -1)
    v = gcs.recv("PARAM_VALUE")
    assert v.param_id == LONG_NAME
    assert bytes(v._param_id_raw) == LONG_NAME.encode()  # 16 bytes, no NUL
    gcs.mav.param_set_send(1, 1, LONG_NAME.encode(), 3.0, M.MAV_PARAM_TYPE_REAL32)
    v = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == LONG_NAME)
    assert v.param_value == 3.0 and store.get(LONG_NAME) == 3.0


def test_set_is_echoed_with_the_value_in_force(link, store) -> None:
    _endpoint, gcs = link
    gcs.mav.param_set_send(1, 1, b"FAI_K1", 7.25, M.MAV_PARAM_TYPE_REAL32)
    v = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "FAI_K1")
    assert v.param_value == 7.25
    assert store.get("FAI_K1") == 7.25
    assert gcs.recv("PARAM_VALUE", 0.3, lambda m: m.param_id == "FAI_K1") is None  # one echo


def test_refused_set_echoes_the_unchanged_value_and_says_why(link, store) -> None:
    _endpoint, gcs = link
    gcs.mav.param_set_send(1, 1, b"FAI_K1", 1000.0, M.MAV_PARAM_TYPE_REAL32)
    v = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "FAI_K1")
    assert v.param_value == 2.5 and store.get("FAI_K1") == 2.5
    text = gcs.recv("STATUSTEXT", 2.0)
    assert text.severity == M.MAV_SEVERITY_WARNING
    assert text.text.startswith("PARAM_SET refused: FAI_K1")
    gcs.mav.param_set_send(1, 1, b"CTL_TYPE", 1.5, M.MAV_PARAM_TYPE_REAL32)  # not whole
    v = gcs.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "CTL_TYPE")
    assert v.param_value == 0.0


def test_unknown_parameter_set_gets_a_statustext_only(link) -> None:
    _endpoint, gcs = link
    gcs.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32)
    text = gcs.recv("STATUSTEXT", 2.0)
    assert "unknown parameter NO_SUCH" in text.text
    assert gcs.recv("PARAM_VALUE", 0.3) is None


def test_changes_made_elsewhere_are_broadcast(link, store) -> None:
    _endpoint, gcs = link
    store.set("FAI_LAMBDA", 1.5)
    v = gcs.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "FAI_LAMBDA")
    assert v.param_value == 1.5
