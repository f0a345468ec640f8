"""Hostile MAVLink datagrams against the onboard endpoint in front of the REAL vehicle.

Given the endpoint (with and without a signing key) and the real :class:`Vehicle` (real drive
client on an in-memory CAN bus, no estimate yet), when random bytes, mutated valid packets (bit
flips, truncation, splices) and CRC-valid packets with absurd fields (NaN, infinities, 1e38,
unknown commands, modes and parameter names, impossible mission counts) arrive, then: nothing
escapes the receive path (``handler_errors`` stays 0), every datagram is counted, the vehicle
stays disarmed in HOLD, no torque but 0 is ever commanded, every parameter stays finite and
within its range, and with a key every refusal is counted by kind.

Datagrams go through :meth:`MavlinkEndpoint.receive` (what the receive thread runs for each
datagram), synchronously, so one example costs microseconds; the endpoint's threads run as in
service. Bounded: each test takes a few seconds.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import socket
import struct
import time
from collections.abc import Iterator
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from onboard.drivers import CanDriveClient, DriveClientConfig
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.mavlink import MavlinkEndpoint
from onboard.mavlink.signing import Check, SigningConfig, SigningState, wall_ticks
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle

M = mavlink2
KEY = hashlib.sha256(b"fuzz key").digest()
OTHER = hashlib.sha256(b"another key").digest()
HOLD = 4
FORCE = 21196
TORQUE_CMD = 0x00E
FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

HANDLED = (
    M.MAVLink_heartbeat_message, M.MAVLink_command_long_message, M.MAVLink_command_int_message,
    M.MAVLink_set_mode_message, M.MAVLink_set_position_target_local_ned_message,
    M.MAVLink_param_request_list_message, M.MAVLink_param_request_read_message,
    M.MAVLink_param_set_message, M.MAVLink_mission_count_message,
    M.MAVLink_mission_item_int_message, M.MAVLink_mission_item_message,
    M.MAVLink_mission_request_list_message, M.MAVLink_mission_request_int_message,
    M.MAVLink_mission_request_message, M.MAVLink_mission_ack_message,
    M.MAVLink_mission_clear_all_message, M.MAVLink_timesync_message,
    M.MAVLink_attitude_message, M.MAVLink_ping_message,
)
STATE_CHANGING = frozenset({"COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET",
                            "SET_POSITION_TARGET_LOCAL_NED", "MISSION_COUNT", "MISSION_ITEM_INT",
                            "MISSION_ITEM", "MISSION_CLEAR_ALL"})
ABSURD = [math.nan, math.inf, -math.inf, 1e38, -1e38, 3.4e38, -3.4e38, 1e-45, -0.0, 0.0, 1.0,
          -1.0, 4.0, 2.0**24 + 1, 1e9]


# --- the vehicle behind the endpoint ---------------------------------------------------------
class MemoryBus(can.BusABC):
    """Records what the drive client sends; receives nothing."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        self.channel_info = "memory"
        super().__init__(channel="memory")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class Rig:
    """Real vehicle + endpoint on ``udpout`` to a sink socket nobody reads."""

    def __init__(self, signing: SigningConfig | None) -> None:
        self.bus = MemoryBus()
        self.store = all_params()
        self.drives = CanDriveClient(self.bus, DriveClientConfig((0, 1)))
        self.vehicle = Vehicle(VehicleConfig(params_path=None, log_dir=None),
                               Devices(self.drives, None, None, (0, 1)),
                               PlanarEstimator(EstimatorParams()), self.store, rate_hz=500.0)
        self.sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sink.bind(("127.0.0.1", 0))
        port = self.sink.getsockname()[1]
        self.endpoint = MavlinkEndpoint(self.vehicle, self.store, [f"udpout:127.0.0.1:{port}"],
                                        signing_key=signing, mission_timeout_s=0.05,
                                        mission_retries=1)
        self.vehicle._statustext = self.endpoint.push_statustext
        self.endpoint.start()
        self.link = self.endpoint.links[0]
        self.t_s = 0.0

    def feed(self, data: bytes) -> None:
        """One datagram, then one control tick (modes and failsafes run as in service)."""
        self.endpoint.receive(self.link, data)
        self.t_s += 0.002
        self.vehicle.tick(self.t_s)

    def close(self) -> None:
        self.endpoint.stop()
        self.drives.close()
        self.bus.shutdown()
        self.sink.close()

    def assert_safe(self) -> None:
        """Disarmed, HOLD, only zero torque, every parameter finite and in range, no handler
        or scheduler failure."""
        assert not self.vehicle.armed
        assert self.vehicle.mode.number == HOLD
        for msg in self.bus.sent:
            if msg.arbitration_id & 0x1F == TORQUE_CMD:
                assert struct.unpack_from("<f", bytes(msg.data))[0] == 0.0
        for param, value in self.store.items():
            assert math.isfinite(value) and param.min <= value <= param.max, param.name
        stats = self.endpoint.stats()
        assert stats["handler_errors"] == 0 and stats["scheduler_errors"] == 0


@contextlib.contextmanager
def rig(signing: SigningConfig | None = None) -> Iterator[Rig]:
    r = Rig(signing)
    try:
        yield r
    finally:
        r.close()


# --- strategies ------------------------------------------------------------------------------
floats32 = st.one_of(st.sampled_from(ABSURD), st.floats(width=32))


def _int_range(ftype: str) -> tuple[int, int]:
    bits = int("".join(c for c in ftype if c.isdigit()))
    if ftype.startswith("u"):
        return 0, (1 << bits) - 1
    return -(1 << (bits - 1)), (1 << (bits - 1)) - 1


def _field(name: str, ftype: str, length: int) -> st.SearchStrategy[Any]:
    if name == "target_system":
        return st.sampled_from([1, 1, 1, 0, 2, 255])
    if name == "target_component":
        return st.sampled_from([1, 1, 0, 190, 250])
    if ftype == "char":
        known = st.sampled_from([b"FAI_K1", b"CTL_TYPE", b"SPD_MAX", b"FS_GCS_ENABLE",
                                 b"LOOP_RATE_HZ", b"NOPE", b"", b"\xff" * 16, b"A" * 16])
        return st.one_of(known, st.binary(max_size=length or 1))
    if ftype in ("float", "double"):
        element: st.SearchStrategy[Any] = floats32
    else:
        lo, hi = _int_range(ftype)
        element = st.one_of(st.sampled_from([lo, hi, 0, 1]), st.integers(lo, hi))
    if name == "command":
        element = st.one_of(st.sampled_from([400, 176, 178, 300, 511, 512, 520, 0, 65535]),
                            element)
    if length:
        return st.lists(element, min_size=length, max_size=length)
    return element


@st.composite
def absurd_message(draw: st.DrawFn) -> Any:
    """A message the endpoint handles (or ignores), every field drawn, absurd values first."""
    cls = draw(st.sampled_from(HANDLED))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values = {name: draw(_field(name, ftype, lengths[name]))
              for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)}
    msg = cls(**values)
    cmd = getattr(msg, "command", None)
    # Never a legitimate way out of "disarmed in HOLD": a forced arm, a real mode change.
    if cls is M.MAVLink_command_long_message or cls is M.MAVLink_command_int_message:
        if cmd == 400 and msg.param2 == FORCE:
            msg.param2 = 0.0
        if cmd == 176 and msg.param2 in (10.0, 15.0):
            msg.param2 = 99.0
    if cls is M.MAVLink_set_mode_message and msg.custom_mode in (10, 15):
        msg.custom_mode = 99
    return msg


def pack(msg: Any, key: bytes | None = None, sysid: int = 255, compid: int = 190,
         stamp: int | None = None) -> bytes | None:
    """The packed frame (None if pymavlink cannot pack these values)."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = stamp if stamp is not None else wall_ticks(time.time())
    try:
        return bytes(msg.pack(mav))
    except (struct.error, OverflowError, TypeError, ValueError):
        return None


@st.composite
def mutated(draw: st.DrawFn, frame: bytes) -> bytes:
    """``frame`` with bit flips, a truncation, a splice or a duplication."""
    data = bytearray(frame)
    kind = draw(st.sampled_from(["flip", "truncate", "splice", "double", "flip+truncate"]))
    if "flip" in kind:
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
    if "truncate" in kind:
        data = data[: draw(st.integers(0, len(data) - 1))]
    if kind == "splice":
        data = data[: draw(st.integers(0, len(data)))] + draw(st.binary(max_size=64))
    if kind == "double":
        data = data + data
    return bytes(data)


# --- tests -----------------------------------------------------------------------------------
def test_random_bytes_are_counted_and_change_nothing() -> None:
    with rig() as r:
        @FUZZ
        @given(st.lists(st.binary(min_size=1, max_size=600) | st.sampled_from(
            [b"\xfd", b"\xfe", b"\xfd" * 300, b"\xfd\xff" + b"\x00" * 8]), max_size=8))
        def check(datagrams: list[bytes]) -> None:
            before = r.endpoint.stats()
            for data in datagrams:
                r.feed(data)
            after = r.endpoint.stats()
            assert after["rx_datagrams"] - before["rx_datagrams"] == len(datagrams)
            assert after["rx_bytes"] - before["rx_bytes"] == sum(map(len, datagrams))
            r.assert_safe()

        check()


def test_absurd_field_values_in_valid_packets_never_escape_the_checks() -> None:
    with rig() as r:
        @FUZZ
        @given(st.lists(absurd_message(), min_size=1, max_size=6))
        def check(messages: list[Any]) -> None:
            frames = [f for f in (pack(m) for m in messages) if f is not None]
            before = r.endpoint.stats()
            for frame in frames:
                r.feed(frame)
            after = r.endpoint.stats()
            assert after["rx_packets"] - before["rx_packets"] == len(frames)
            r.assert_safe()

        check()


def test_mutated_packets_are_dropped_or_handled_never_crash() -> None:
    with rig() as r:
        @FUZZ
        @given(st.data())
        def check(data: st.DataObject) -> None:
            for _ in range(data.draw(st.integers(1, 4))):
                frame = pack(data.draw(absurd_message()))
                if frame is None:
                    continue
                damaged = data.draw(mutated(frame))
                before = r.endpoint.stats()
                r.feed(damaged)
                after = r.endpoint.stats()
                touched = sum(after[k] - before[k] for k in ("rx_packets", "bad_frames",
                                                             "unknown_messages"))
                assert touched >= 1 or not damaged  # every non-empty datagram leaves a trace
            r.assert_safe()

        check()


@pytest.mark.parametrize("allow_reads", [False, True])
def test_with_a_key_every_refusal_is_counted_by_kind(allow_reads: bool) -> None:
    policy = SigningConfig(KEY, allow_unsigned_readonly=allow_reads)
    with rig(policy) as r:
        @settings(FUZZ, max_examples=200)
        @given(st.data())
        def check(data: st.DataObject) -> None:
            msg = data.draw(absurd_message())
            how = data.draw(st.sampled_from(["unsigned", "other", "good", "replay"]))
            key = {"unsigned": None, "other": OTHER}.get(how, KEY)
            frame = pack(msg, key)
            if frame is None:
                return
            for_us = getattr(msg, "target_system", 0) in (0, 1) and getattr(
                msg, "target_component", 0) in (0, 1)
            before = r.endpoint.stats()
            r.feed(frame)
            if how == "replay":
                r.feed(frame)
            after = r.endpoint.stats()
            delta = {k: after[k] - before[k] for k in
                     ("refused_unsigned", "refused_bad_signature", "refused_replay")}
            mtype = msg.get_type()
            refusable = for_us and mtype in STATE_CHANGING
            if refusable and how == "unsigned":
                assert delta == {"refused_unsigned": 1, "refused_bad_signature": 0,
                                 "refused_replay": 0}
            elif refusable and how == "other":
                assert delta == {"refused_unsigned": 0, "refused_bad_signature": 1,
                                 "refused_replay": 0}
            elif refusable and how == "replay":
                assert delta == {"refused_unsigned": 0, "refused_bad_signature": 0,
                                 "refused_replay": 1}
            elif how == "good":
                assert sum(delta.values()) == 0
            r.assert_safe()

        check()


@settings(max_examples=300, deadline=None)
@given(frame=st.binary(max_size=300), src=st.tuples(st.integers(0, 255), st.integers(0, 255)))
def test_signature_check_never_raises_on_any_bytes(frame: bytes, src: tuple[int, int]) -> None:
    state = SigningState(SigningConfig(KEY))
    assert state.check(frame, *src) in (Check.UNSIGNED, Check.BAD, Check.REPLAY, Check.GOOD)
    if len(frame) > 2 and frame[0] == 0xFD and frame[2] & 1 and len(frame) >= 23:
        assert state.check(frame, *src) is Check.BAD  # nobody forges SHA-256 by chance


@settings(max_examples=200, deadline=None)
@given(offsets=st.lists(st.integers(-2 * 60 * 100_000, 10**6), min_size=1, max_size=30),
       links=st.lists(st.integers(0, 2), min_size=30, max_size=30))
def test_accepted_timestamps_strictly_increase_per_stream(
    offsets: list[int], links: list[int]
) -> None:
    """Whatever order signed frames arrive in, a stream (link id, sysid, compid) never has a
    timestamp accepted twice or going back, and a new stream older than a minute is refused."""
    now = 1_700_000_000.0
    state = SigningState(SigningConfig(KEY), wall_fn=lambda: now)
    base = wall_ticks(now)
    ours = base  # the receiver's timestamp: the clock, raised by every accepted stamp
    accepted: dict[int, list[int]] = {}
    msg = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    for stamp_offset, link in zip(offsets, links, strict=False):
        mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        mav.signing.secret_key = KEY
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link
        mav.signing.timestamp = base + stamp_offset
        frame = bytes(msg.pack(mav))
        result = state.check(frame, 255, 190)
        stamp = base + stamp_offset
        history = accepted.setdefault(link, [])
        if history:
            expected = Check.GOOD if stamp > history[-1] else Check.REPLAY
        else:  # a new stream: at most one minute behind us
            expected = Check.GOOD if stamp + 60 * 100_000 >= ours else Check.REPLAY
        assert result is expected
        if result is Check.GOOD:
            history.append(stamp)
            ours = max(ours, stamp)
