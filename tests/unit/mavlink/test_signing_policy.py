"""Given an endpoint with a signing key: the unsigned-read option, every kind of state change
refused, the refusal counters as telemetry, the rate-limited summary STATUSTEXT and the signing
timestamp persisted across restarts."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink.signing import TICKS_PER_S, SigningConfig, wall_ticks
from onboard.mavlink.signing_store import MARGIN_TICKS, MAX_TIMESTAMP, TimestampStore

M = mavlink2
KEY = hashlib.sha256(b"spherepilot test key").digest()
WRONG = hashlib.sha256(b"not the key").digest()
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
VELOCITY_ONLY = 0x1 | 0x2 | 0x4 | 0x40 | 0x80 | 0x100 | 0x400 | 0x800


def accept_all(_mav, _msg_id) -> bool:
    return True


def sign(gcs, key: bytes) -> None:
    gcs.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=accept_all,
                           link_id=0)


def unsign(gcs) -> None:
    gcs.mav.signing.sign_outgoing = False


def stamp(msg) -> int:
    """The signing timestamp of a received signed frame."""
    buf = bytes(msg._msgbuf)
    assert buf[2] & M.MAVLINK_IFLAG_SIGNED
    return int.from_bytes(buf[-12:-6], "little")


def setpoint(gcs, vx: float = 1.0) -> None:
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, VELOCITY_ONLY, 0, 0, 0, vx, 0, 0,
                                               0, 0, 0, 0, 0)


@pytest.fixture
def signed_link_default(link_factory):
    """An endpoint with a key and the default policy (nothing unsigned but heartbeats)."""
    return link_factory(signing_key=KEY)


def named_values(gcs, seconds: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in gcs.collect("NAMED_VALUE_FLOAT", seconds):
        if m.name.startswith("SIG_"):
            out[m.name] = m.value
    return out


def test_given_unsigned_reads_allowed_then_a_keyless_gcs_reads_but_changes_nothing(
    link_factory, vehicle, store
) -> None:
    endpoint, gcs = link_factory(signing_key=SigningConfig(KEY, allow_unsigned_readonly=True))
    # it hears the (signed) telemetry without the key, and may choose what is streamed
    assert gcs.recv("ATTITUDE", 2.0) is not None
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv("AUTOPILOT_VERSION", 2.0) is not None
    gcs.mav.param_request_read_send(1, 1, b"FAI_K1", -1)
    assert gcs.recv("PARAM_VALUE", 2.0).param_value == 2.5
    # but it can neither arm, nor change the mode, a parameter, the mission or the speed
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_DENIED
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 15).result == M.MAV_RESULT_DENIED
    gcs.mav.param_set_send(1, 1, b"FAI_K1", 5.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.mav.mission_count_send(1, 1, 2, 0)
    assert gcs.recv("MISSION_ACK", 2.0).type == M.MAV_MISSION_DENIED
    setpoint(gcs)
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    assert gcs.recv("COMMAND_ACK", 2.0, lambda m: m.command == 11).result == M.MAV_RESULT_DENIED
    time.sleep(0.2)
    assert vehicle.calls == []
    assert store.get("FAI_K1") == 2.5
    assert endpoint.stats()["refused_unsigned"] == 6


def test_given_no_option_then_unsigned_reads_and_rate_requests_are_refused(
    signed_link_default, vehicle
) -> None:
    endpoint, gcs = signed_link_default
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000)
    assert ack.result == M.MAV_RESULT_DENIED
    gcs.mav.param_request_read_send(1, 1, b"FAI_K1", -1)
    assert gcs.recv("PARAM_VALUE", 0.5) is None
    assert endpoint.stats()["refused_unsigned"] == 2


def test_given_signed_setpoints_and_set_mode_then_they_reach_the_vehicle(
    signed_link_default, vehicle, until
) -> None:
    _endpoint, gcs = signed_link_default
    setpoint(gcs, 1.0)  # unsigned: dropped
    sign(gcs, KEY)
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    assert gcs.recv("COMMAND_ACK", 2.0, lambda m: m.command == 11).result == 0
    setpoint(gcs, 2.0)
    assert until(lambda: vehicle.called("velocity_setpoint") == [2.0])


def test_given_refusals_then_their_counts_are_telemetry(signed_link_default) -> None:
    endpoint, gcs = signed_link_default
    gcs.command(ARM, 1)
    setpoint(gcs)
    sign(gcs, WRONG)
    gcs.command(ARM, 1)
    sign(gcs, KEY)
    frame = bytes(gcs.mav.command_long_encode(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs.mav))
    gcs.conn.write(frame)
    assert gcs.recv("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    gcs.conn.write(frame)  # the same bytes again: a replay
    assert gcs.recv("COMMAND_ACK").result == M.MAV_RESULT_DENIED
    values = named_values(gcs, 1.5)
    assert values == {"SIG_REJ": 4.0, "SIG_UNSIGN": 2.0, "SIG_BADSIG": 1.0, "SIG_REPLAY": 1.0}
    stats = endpoint.stats()
    assert (stats["refused_unsigned"], stats["refused_bad_signature"],
            stats["refused_replay"]) == (2, 1, 1)


def test_given_a_flood_of_unsigned_commands_then_one_summary_text_per_period(
    link_factory,
) -> None:
    endpoint, gcs = link_factory(signing_key=KEY, signing_text_period_s=0.6)
    for _ in range(20):
        gcs.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    texts = [m.text for m in gcs.collect("STATUSTEXT", 1.6)]
    assert texts[0] == "Signing: refused 1 unsigned, 0 bad, 0 replayed"
    assert texts[-1] == "Signing: refused 20 unsigned, 0 bad, 0 replayed"
    assert 2 <= len(texts) <= 3
    assert endpoint.stats()["refused_unsigned"] == 20


def test_given_a_persisted_timestamp_then_the_next_run_signs_above_it(
    link_factory, tmp_path: Path
) -> None:
    path = tmp_path / "state" / "signing-timestamp"
    future = wall_ticks(time.time()) + 3600 * TICKS_PER_S  # as after a clock going back 1 h
    path.parent.mkdir()
    path.write_text(f"{future}\n")
    endpoint, gcs = link_factory(signing_key=KEY, signing_store=TimestampStore(path))
    first = stamp(gcs.recv("HEARTBEAT", 2.0))
    assert first >= future + MARGIN_TICKS
    assert int(path.read_text()) >= future + MARGIN_TICKS  # saved at start, not only at stop
    last = max(stamp(m) for m in gcs.collect(["ATTITUDE", "HEARTBEAT"], 0.3))
    endpoint.stop()
    saved = int(path.read_text())
    assert saved >= last
    assert endpoint.signing_timestamp is not None and endpoint.signing_timestamp >= last
    gcs.drain()
    _again, gcs2 = link_factory(signing_key=KEY, signing_store=TimestampStore(path))
    assert stamp(gcs2.recv("HEARTBEAT", 2.0)) > saved


def test_timestamp_store_never_raises_and_only_goes_up(tmp_path: Path) -> None:
    path = tmp_path / "ts"
    store = TimestampStore(path)
    now = wall_ticks(time.time())
    assert store.load() == 0 and store.initial(now) == now  # no file: the clock
    assert store.save(now) and int(path.read_text()) == now
    assert store.save(now - 5) and int(path.read_text()) == now  # never goes back
    assert TimestampStore(path).initial(0) == now + MARGIN_TICKS
    for damaged in ("", "garbage", "-5", str(MAX_TIMESTAMP + 1), "\xff"):
        path.write_text(damaged, encoding="latin-1")
        assert TimestampStore(path).load() == 0
    path.write_bytes(b"\xff\xfe\x00")
    assert TimestampStore(path).load() == 0
    blocked = TimestampStore(tmp_path / "ts" / "below-a-file")
    assert blocked.save(now) is False  # logged once, never raised
    assert TimestampStore(tmp_path / "ts").initial(now + 10**12) <= MAX_TIMESTAMP


def test_after_a_restart_a_gcs_whose_clock_is_30_s_behind_is_not_a_replay(
    link_factory, vehicle, tmp_path: Path
) -> None:
    """The start margin must leave room within the receivers' 60 s new-stream tolerance."""
    path = tmp_path / "signing-timestamp"
    path.write_text(f"{wall_ticks(time.time())}\n")  # saved at the stop a moment ago
    _endpoint, gcs = link_factory(signing_key=KEY, signing_store=TimestampStore(path))
    assert stamp(gcs.recv("HEARTBEAT", 2.0)) >= wall_ticks(time.time())  # ahead of the clock
    gcs.conn.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=accept_all,
                           link_id=0, initial_timestamp=wall_ticks(time.time()) - 30 * TICKS_PER_S)
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_ACCEPTED
