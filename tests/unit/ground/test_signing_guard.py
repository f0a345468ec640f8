"""The ground station's own signature check: a forged or far-future-stamped frame must not lock
the real vehicle's stream out (pymavlink's check, kept here as the "before", does)."""

from __future__ import annotations

import hashlib
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.mavlink.link import Link, LinkOptions
from ground.mavlink.signing import GuardedMAVLink, SignatureGuard, Verdict, signing_ticks

KEY = hashlib.sha256(b"spherepilot").digest()
OTHER = hashlib.sha256(b"forger").digest()
DAY_TICKS = 86_400 * 100_000


def packer(key: bytes, stamp: int, sysid: int = 1, link_id: int = 0) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = link_id, stamp
    return mav


def heartbeat(mav: Any) -> bytes:
    return bytes(mavlink2.MAVLink_heartbeat_message(10, 0, 0, 0, 3, 3).pack(mav))


def parser(cls: type) -> Any:
    mav = cls(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    mav.signing.secret_key, mav.signing.timestamp = KEY, signing_ticks(time.time())
    if isinstance(mav, GuardedMAVLink):
        mav.guard = SignatureGuard(KEY)
    return mav


def accepted(mav: Any, frame: bytes) -> bool:
    msgs = mav.parse_buffer(frame) or []
    return any(m.get_type() == "HEARTBEAT" for m in msgs)


def lockout_sequence(cls: type) -> list[bool]:
    """A real frame, a forged far-future one (no key), a good-key far-future one (a replayed
    recording stamped ahead), then the real stream goes on: which frames are accepted."""
    now = signing_ticks(time.time())
    real = packer(KEY, now)
    mav = parser(cls)
    out = [accepted(mav, heartbeat(real))]
    out.append(accepted(mav, heartbeat(packer(OTHER, now + DAY_TICKS))))
    out.append(accepted(mav, heartbeat(real)))
    out.append(accepted(mav, heartbeat(packer(KEY, now + DAY_TICKS))))
    out += [accepted(mav, heartbeat(real)) for _ in range(3)]
    return out


def test_given_pymavlinks_check_then_a_forged_future_frame_locks_the_stream_out() -> None:
    assert lockout_sequence(mavlink2.MAVLink) == [True] + [False] * 6


def test_given_the_guard_then_forged_and_future_frames_are_refused_and_the_stream_goes_on() -> None:
    assert lockout_sequence(GuardedMAVLink) == [True, False, True, False, True, True, True]


def test_given_a_stream_then_timestamps_must_increase_and_a_new_one_be_recent() -> None:
    clock = [1_700_000_000.0]
    guard = SignatureGuard(KEY, future_s=60.0, wall_fn=lambda: clock[0])
    now = signing_ticks(clock[0])
    frame = heartbeat(packer(KEY, now))
    assert guard.check(frame, 1, 1, now) is Verdict.GOOD
    assert guard.check(frame, 1, 1, now) is Verdict.REPLAY  # the same bytes again
    old = heartbeat(packer(KEY, now - 61 * 100_000, link_id=2))
    assert guard.check(old, 1, 1, now) is Verdict.REPLAY  # a new stream over a minute behind
    ahead = heartbeat(packer(KEY, now + 59 * 100_000, link_id=3))
    assert guard.check(ahead, 1, 1, now) is Verdict.GOOD  # within the bound
    far = heartbeat(packer(KEY, now + 61 * 100_000, link_id=4))
    assert guard.check(far, 1, 1, now) is Verdict.FUTURE
    clock[0] += 2.0  # our clock caught up: the same frame is now within the bound
    assert guard.check(far, 1, 1, now) is Verdict.GOOD
    assert guard.check(b"\xfd" + bytes(30), 1, 1, now) is Verdict.BAD
    assert guard.check(b"", 1, 1, now) is Verdict.BAD
    assert guard.counts == {Verdict.GOOD: 3, Verdict.REPLAY: 2, Verdict.FUTURE: 1,
                            Verdict.BAD: 2}


def test_given_a_link_then_a_replayed_future_stream_does_not_lock_out_the_vehicle(
    fake_vehicle: Any,
) -> None:
    vehicle = fake_vehicle(key=KEY).start()
    options = LinkOptions(master=f"udpin:127.0.0.1:{vehicle.gcs[1]}", signing_key=KEY,
                          timeout_s=3.0, heartbeat_period_s=0.2)
    with Link.connect(options) as link:
        stamp = signing_ticks(time.time()) + DAY_TICKS
        forger = packer(KEY, stamp, sysid=vehicle.sysid)  # the vehicle's own stream id
        vehicle.send(mavlink2.MAVLink_heartbeat_message(10, 0, 0, 0, 3, 3), forger)
        vehicle.send(mavlink2.MAVLink_heartbeat_message(10, 0, 0, 0, 3, 3),
                     packer(OTHER, stamp, sysid=vehicle.sysid))
        marked = time.time()
        link.pump(0.6)
        beat = link.last_heartbeat()
        guard = link._conn.mav.guard
    assert beat is not None and beat._timestamp > marked  # the real stream still heard
    assert guard.counts[Verdict.FUTURE] == 1 and guard.counts[Verdict.BAD] >= 1
