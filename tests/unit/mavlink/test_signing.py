"""Given an endpoint with a signing key: what it signs, what it refuses, what it admits."""

from __future__ import annotations

import hashlib
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink.signing import (
    TICKS_PER_S,
    Check,
    SigningConfig,
    SigningState,
    wall_ticks,
)

M = mavlink2
KEY = hashlib.sha256(b"spherepilot test key").digest()
WRONG = hashlib.sha256(b"not the key").digest()
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def accept_all(_mav, _msg_id) -> bool:
    return True


def sign(gcs, key: bytes, **kwargs) -> None:
    """Sign what the GCS sends (it still reads anything the endpoint sends)."""
    gcs.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=accept_all,
                           link_id=0, **kwargs)


@pytest.fixture
def signed_link(link_factory):
    return link_factory(signing_key=KEY)


def test_everything_sent_is_signed(link_factory) -> None:
    fast = {M.MAVLINK_MSG_ID_HEARTBEAT: 10.0, M.MAVLINK_MSG_ID_SYS_STATUS: 10.0}
    _endpoint, gcs = link_factory(signing_key=KEY, rates_hz=fast)
    sign(gcs, KEY)
    for kind in ("HEARTBEAT", "ATTITUDE", "SYS_STATUS"):
        m = gcs.recv(kind, 2.5)
        assert m._msgbuf[2] & M.MAVLINK_IFLAG_SIGNED
        assert m._signed  # verified by pymavlink with the key


def test_unsigned_command_is_refused_and_counted(signed_link, vehicle) -> None:
    endpoint, gcs = signed_link
    ack = gcs.command(ARM, 1)
    assert ack.result == M.MAV_RESULT_DENIED
    assert vehicle.called("arm") == []
    assert endpoint.stats()["refused_unsigned"] == 1
    # queued at the refusal, so it may come before the ACK that command() waited for (pymavlink
    # keeps the last message of each type it skipped)
    text = gcs.recv("STATUSTEXT", 1.0) or gcs.conn.messages.get("STATUSTEXT")
    assert text is not None and text.text == "Signing: refused 1 unsigned, 0 bad, 0 replayed"
    gcs.mav.param_set_send(1, 1, b"FAI_K1", 5.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.mav.mission_count_send(1, 1, 2, 0)
    assert gcs.recv("MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert endpoint.stats()["refused_unsigned"] == 3


def test_wrongly_signed_command_is_refused(signed_link, vehicle) -> None:
    endpoint, gcs = signed_link
    sign(gcs, WRONG)
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_DENIED
    assert vehicle.called("arm") == []
    assert endpoint.stats()["refused_bad_signature"] == 1


def test_correctly_signed_command_is_accepted(signed_link, vehicle, until) -> None:
    _endpoint, gcs = signed_link
    sign(gcs, KEY)
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.called("arm") == [(True, False)]
    gcs.heartbeat()
    assert until(lambda: vehicle.gcs_heartbeats == 1)


def test_unsigned_heartbeat_and_reads_are_admitted_but_do_not_feed_the_failsafe(
    link_factory, vehicle, until
) -> None:
    endpoint, gcs = link_factory(signing_key=SigningConfig(KEY, allow_unsigned_readonly=True))
    gcs.heartbeat()
    assert until(lambda: endpoint.stats()["peers"] == 1)
    assert vehicle.gcs_heartbeats == 0
    gcs.mav.param_request_read_send(1, 1, b"FAI_K1", -1)
    assert gcs.recv("PARAM_VALUE").param_value == 2.5


def test_replayed_frame_is_refused(signed_link, vehicle) -> None:
    endpoint, gcs = signed_link
    sign(gcs, KEY)
    frame = gcs.mav.command_long_encode(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 2, -1, 0, 0, 0, 0)
    data = bytes(frame.pack(gcs.mav))
    gcs.conn.write(data)
    assert gcs.recv("COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    gcs.conn.write(data)
    assert gcs.recv("COMMAND_ACK").result == M.MAV_RESULT_DENIED
    assert vehicle.called("change_speed") == [2.0]
    assert endpoint.stats()["refused_replay"] == 1
    assert endpoint.stats()["refused_bad_signature"] == 0


def test_a_forged_future_timestamp_does_not_lock_the_real_gcs_out(signed_link, vehicle) -> None:
    _endpoint, gcs = signed_link
    sign(gcs, WRONG, initial_timestamp=wall_ticks(time.time()) + 10**9)
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_DENIED
    sign(gcs, KEY)  # same link id, sysid, compid: the same signing stream
    assert gcs.command(ARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_signing_state_timestamp_and_policy() -> None:
    now = [1_700_000_000.0]
    state = SigningState(SigningConfig(KEY), wall_fn=lambda: now[0])
    first = state.floor()
    assert first == wall_ticks(now[0])
    now[0] += 3600.0
    assert state.floor() == first + 3600 * TICKS_PER_S  # follows the wall clock
    ahead = SigningState(SigningConfig(KEY, initial_timestamp=first + 10**9), lambda: now[0])
    assert ahead.timestamp == first + 10**9  # a persisted timestamp is never gone back on
    assert state.check(b"\xfe\x09" + b"\x00" * 20, 255, 190) is Check.UNSIGNED
    cfg = SigningConfig(KEY)  # the default: nothing unsigned but heartbeats
    assert cfg.admits_unsigned("HEARTBEAT") and not cfg.admits_unsigned("PARAM_REQUEST_LIST")
    assert not cfg.admits_unsigned("COMMAND_LONG", M.MAV_CMD_SET_MESSAGE_INTERVAL)
    reads = SigningConfig(KEY, allow_unsigned_readonly=True)
    assert reads.admits_unsigned("PARAM_REQUEST_LIST")
    assert reads.admits_unsigned("COMMAND_LONG", M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert reads.admits_unsigned("COMMAND_INT", M.MAV_CMD_REQUEST_MESSAGE)
    for mtype, command in (("COMMAND_LONG", ARM), ("COMMAND_INT", M.MAV_CMD_DO_SET_MODE),
                           ("PARAM_SET", None), ("MISSION_COUNT", None), ("SET_MODE", None),
                           ("SET_POSITION_TARGET_LOCAL_NED", None), ("COMMAND_LONG", None)):
        assert not reads.admits_unsigned(mtype, command), mtype
    with pytest.raises(ValueError):
        SigningConfig(b"too short")
