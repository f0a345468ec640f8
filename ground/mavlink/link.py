"""The MAVLink client: one connection by URL, MAVLink 2, the vehicle found by its heartbeat, a
GCS heartbeat of our own, commands with COMMAND_ACK matching, STATUSTEXT history, signing.

- Any mavutil URL (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, serial ``/dev/ttyUSB0``, ...).
- MAVLink 2 always: the connection gets its own v2 ``ardupilotmega`` packer/parser (a superset
  of ``common``), so mavutil's process-wide dialect is never switched (no ``MAVLINK20``
  environment variable needed or set).
- The vehicle is the first autopilot heartbeat (GCS, gimbal, camera, ADS-B and companion
  heartbeats are ignored), or the one with ``sysid`` when several vehicles share the link.
- A daemon thread sends our GCS heartbeat every second (the vehicle's GCS failsafe needs it).
- Receiving happens in the caller's thread: every wait goes through :meth:`Link.recv`, which
  records STATUSTEXTs and heartbeats and hands each message to the listeners (e.g. a tlog).
  One lock covers every send and every parse (sequence numbers, signing timestamps).
- Incoming signatures are checked by :class:`ground.mavlink.signing.SignatureGuard`, not pymavlink:
  signature first, then the timestamp (per stream, never far ahead of our clock).
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.errors import InputError, LinkError, NoReplyError, NoVehicleError
from ground.mavlink.mavtypes import (
    CommandReply,
    Message,
    Vehicle,
    command_name,
    frame_signed,
    is_vehicle_heartbeat,
)
from ground.mavlink.signing import DEFAULT_FUTURE_S, GuardedMAVLink, SignatureGuard, Verdict
from ground.mavlink.signing import signing_ticks as signing_ticks
from ground.mavlink.statustext import SEVERITY_WARNING, StatusText, StatusTexts

DEFAULT_MASTER = "udpin:127.0.0.1:14550"
DEFAULT_TIMEOUT_S = 5.0
GCS_SYSID = 255
GCS_COMPID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190, as MAVProxy and QGroundControl use
HEARTBEAT_PERIOD_S = 1.0
ACK_TIMEOUT_S = 1.0  # per attempt; attempts repeat until the operation's time-out
TEXT_GRACE_S = 0.6  # a refusal's STATUSTEXT may follow its COMMAND_ACK by this much
SIGNING_LINK_ID = 1
_POLL_S = 0.05
Listener = Callable[[Message, bool], None]
"""Called with every message received (``False``) and sent (``True``, already packed)."""


@dataclass(frozen=True, slots=True)
class LinkOptions:
    """How to reach the vehicle. ``timeout_s`` bounds the wait for the vehicle and for each
    operation's answers; ``sysid`` picks one vehicle when several share the link; a signed
    frame stamped more than ``signing_future_s`` ahead of our clock is refused."""

    master: str = DEFAULT_MASTER
    sysid: int | None = None
    signing_key: bytes | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S
    source_system: int = GCS_SYSID
    source_component: int = GCS_COMPID
    heartbeat_period_s: float = HEARTBEAT_PERIOD_S
    signing_future_s: float = DEFAULT_FUTURE_S


class Link:
    """One MAVLink connection to one vehicle; use as a context manager (closes cleanly)."""

    def __init__(self, options: LinkOptions) -> None:
        self.options = options
        self.texts = StatusTexts()
        self._lock = threading.Lock()
        self._notify_lock = threading.Lock()
        self._listeners: list[Listener] = []
        self._heartbeats: dict[tuple[int, int], Message] = {}
        self._vehicle: Vehicle | None = None
        self._received = 0
        self._refused_frames = 0  # frames our signing check dropped (unsigned or bad)
        self._closed = threading.Event()
        self._conn = self._open(options)
        self._beat = threading.Thread(target=self._beat_loop, name="gcs-heartbeat", daemon=True)
        self._beat.start()

    @classmethod
    def connect(cls, options: LinkOptions) -> Link:
        """Open the link and find the vehicle (NoVehicleError after ``timeout_s``)."""
        link = cls(options)
        try:
            link.discover()
        except BaseException:
            link.close()
            raise
        return link

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @staticmethod
    def _open(options: LinkOptions) -> Any:
        try:
            with contextlib.redirect_stdout(sys.stderr):  # stdout belongs to --json
                conn = mavutil.mavlink_connection(
                    options.master, source_system=options.source_system,
                    source_component=options.source_component, autoreconnect=False)
        except ValueError as exc:
            raise InputError(f"bad --master {options.master!r}: {exc}") from exc
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise LinkError(f"cannot open {options.master}: {reason}") from exc
        conn.mav = GuardedMAVLink(conn, srcSystem=options.source_system,
                                  srcComponent=options.source_component)
        conn.mav.robust_parsing = True
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.first_byte = False  # never let mavutil switch the process-wide dialect
        if options.signing_key is not None:
            conn.setup_signing(bytes(options.signing_key), sign_outgoing=True,
                               allow_unsigned_callback=None, link_id=SIGNING_LINK_ID)
            conn.mav.guard = SignatureGuard(bytes(options.signing_key),
                                            options.signing_future_s)
        return conn

    # --- vehicle -----------------------------------------------------------------------------
    @property
    def vehicle(self) -> Vehicle:
        """The vehicle found by :meth:`discover` (LinkError before)."""
        if self._vehicle is None:
            raise LinkError("no vehicle yet (discover() first)")
        return self._vehicle

    def discover(self, timeout_s: float | None = None) -> Vehicle:
        """Wait for a vehicle heartbeat (with ``options.sysid`` when given)."""
        timeout = self.options.timeout_s if timeout_s is None else timeout_s
        wanted = self.options.sysid
        msg = self.wait_for(lambda m: is_vehicle_heartbeat(m) and (
            wanted is None or m.get_srcSystem() == wanted), timeout)
        if msg is None:
            raise NoVehicleError(self._no_vehicle_message(timeout))
        self._vehicle = Vehicle(msg.get_srcSystem(), msg.get_srcComponent(), int(msg.type),
                                int(msg.autopilot), frame_signed(msg))
        # Heard at once (a udpin link only now knows where the vehicle is): a command sent
        # next must not meet a GCS failsafe still counting from a previous session.
        self.send(self._heartbeat)
        return self._vehicle

    def _no_vehicle_message(self, timeout_s: float) -> str:
        text = f"no vehicle heartbeat on {self.options.master} within {timeout_s:g} s"
        signing = self._conn.mav.signing
        others = sorted(k for k, m in self._heartbeats.items() if is_vehicle_heartbeat(m))
        if others and self.options.sysid is not None:
            seen = ", ".join(str(s) for s in sorted({k[0] for k in others}))
            return f"{text} from sysid {self.options.sysid} (heard vehicle sysid {seen})"
        guard = self._conn.mav.guard
        if guard is not None and guard.counts[Verdict.FUTURE]:
            return f"{text} ({guard.counts[Verdict.FUTURE]} signed frames stamped more than " \
                   f"{self.options.signing_future_s:g} s ahead of this computer's clock: " \
                   "check both clocks)"
        if self.options.signing_key is not None and signing.badsig_count:
            return f"{text} ({signing.badsig_count} frames failed the signature check: " \
                   "wrong --signing-key?)"
        if self.options.signing_key is not None and self._refused_frames:
            return f"{text} ({self._refused_frames} unsigned frames dropped: does the " \
                   "vehicle sign? drop --signing-key or give the vehicle the same key)"
        if self._heartbeats:
            who = ", ".join(f"{s}/{c}" for s, c in sorted(self._heartbeats))
            return f"{text} (heard only non-vehicle heartbeats from {who})"
        if self._received == 0:
            return f"{text} (nothing received: is the vehicle sending to this address?)"
        return f"{text} (messages but no heartbeat received)"

    def other_vehicles(self) -> list[int]:
        """Sysids of vehicles heard besides ours (a reason to pass ``--sysid``)."""
        ours = self._vehicle.sysid if self._vehicle else None
        return sorted({s for (s, _c), m in self._heartbeats.items()
                       if s != ours and is_vehicle_heartbeat(m)})

    def from_vehicle(self, msg: Message) -> bool:
        """True when ``msg`` comes from our vehicle's autopilot component."""
        v = self._vehicle
        return v is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (
            v.sysid, v.compid)

    def for_us(self, msg: Message) -> bool:
        """True when a targeted message (ACK, mission) is addressed to us or broadcast."""
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.options.source_system) and component in (
            0, self.options.source_component)

    def last_heartbeat(self) -> Message | None:
        """The newest heartbeat of our vehicle (``msg._timestamp`` is its wall time)."""
        v = self._vehicle
        return None if v is None else self._heartbeats.get((v.sysid, v.compid))

    # --- send / receive ----------------------------------------------------------------------
    def add_listener(self, listener: Listener) -> Callable[[], None]:
        """Call ``listener(msg, sent)`` for every message; returns the unsubscribe function."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener) if listener in self._listeners else None

    def send(self, msg: Message) -> None:
        """Pack (sign) and write one message (LinkError if the link is closed). A signed
        message's timestamp is first raised to the wall clock: pymavlink only adds one per
        message, so a long session would fall minutes behind, and a vehicle that restarted
        (every sender is then a new stream) refuses streams over a minute old as replays."""
        with self._lock:
            if self._closed.is_set():
                raise LinkError("the MAVLink link is closed")
            signing = self._conn.mav.signing
            if signing.sign_outgoing:
                signing.timestamp = max(signing.timestamp, signing_ticks(time.time()))
            self._conn.mav.send(msg)
        self._notify(msg, True)

    def _notify(self, msg: Message, sent: bool) -> None:
        with self._notify_lock:  # the heartbeat thread sends too: one listener call at a time
            for listener in list(self._listeners):
                listener(msg, sent)

    def recv(self, timeout_s: float) -> Message | None:
        """The next valid message from anyone within ``timeout_s`` (None when none came)."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            with self._lock:
                if self._closed.is_set():
                    raise LinkError("the MAVLink link is closed")
                try:
                    msg = self._conn.recv_msg()
                except OSError as exc:
                    raise LinkError(f"{self.options.master}: {exc.strerror or exc}") from exc
            if msg is not None:
                if self._observe(msg):
                    return msg
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            self._conn.select(min(remaining, _POLL_S))

    def wait_for(self, predicate: Callable[[Message], bool], timeout_s: float) -> Message | None:
        """The first message satisfying ``predicate`` within ``timeout_s``, else None."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            msg = self.recv(deadline - time.monotonic())
            if msg is None:
                return None
            if predicate(msg):
                return msg

    def pump(self, seconds: float) -> None:
        """Receive (and record) everything for ``seconds``."""
        self.wait_for(lambda _m: False, seconds)

    def _observe(self, msg: Message) -> bool:
        """Record one parsed message; False for one to skip (bad data, our own echo)."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")):
                self._refused_frames += 1
            return False
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (self.options.source_system, self.options.source_component):
            return False  # our own message echoed back (a shared bus or a router)
        self._received += 1
        if mtype == "HEARTBEAT":
            self._heartbeats[src] = msg
        elif mtype == "STATUSTEXT":
            self.texts.add(msg, time.time())
        self._notify(msg, False)
        return True

    # --- commands ----------------------------------------------------------------------------
    def command_long(self, command: int, params: Sequence[float] = (), *,
                     timeout_s: float | None = None) -> CommandReply:
        """Send COMMAND_LONG until its COMMAND_ACK comes (``confirmation`` counts the
        retries, so only for idempotent commands), at most ``timeout_s``. A refusal waits
        briefly for the vehicle's STATUSTEXT (``PreArm: ...``). NoReplyError without ACK."""
        v = self.vehicle
        values = [float(p) for p in params][:7]
        values += [0.0] * (7 - len(values))
        timeout = self.options.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout
        mark = self.texts.last_seq
        attempts = 0
        while True:
            self.send(mavlink2.MAVLink_command_long_message(
                v.sysid, v.compid, command, min(attempts, 255), *values))
            attempts += 1
            until = min(deadline, time.monotonic() + ACK_TIMEOUT_S)
            while (ack := self.wait_for(lambda m: self._is_ack(m, command),
                                        until - time.monotonic())) is not None:
                if ack.result != mavlink2.MAV_RESULT_IN_PROGRESS:
                    return self._reply(command, int(ack.result), attempts, mark)
                until = deadline  # the vehicle works on it: wait for the final ACK
            if time.monotonic() >= deadline:
                hint = self.warning_hint(mark)
                raise NoReplyError(
                    f"no COMMAND_ACK for {command_name(command)} from vehicle {v.sysid} after "
                    f"{attempts} tries in {timeout:g} s{hint}")

    def _is_ack(self, msg: Message, command: int) -> bool:
        return (msg.get_type() == "COMMAND_ACK" and int(msg.command) == command
                and self.from_vehicle(msg) and self.for_us(msg))

    def _reply(self, command: int, result: int, attempts: int, mark: int) -> CommandReply:
        texts = self.warnings_since(mark)
        if result != mavlink2.MAV_RESULT_ACCEPTED and not texts:
            texts = self.await_warnings(mark, TEXT_GRACE_S)
        return CommandReply(command, result, attempts, tuple(texts))

    # --- STATUSTEXT --------------------------------------------------------------------------
    def warnings_since(self, mark: int) -> list[StatusText]:
        """The vehicle's WARNING-or-worse texts newer than ``mark`` (a ``texts.last_seq``)."""
        sysid = self._vehicle.sysid if self._vehicle else None
        return self.texts.since(mark, sysid=sysid, max_severity=SEVERITY_WARNING)

    def await_warnings(self, mark: int, grace_s: float) -> list[StatusText]:
        """Wait up to ``grace_s`` for the vehicle's first warning after ``mark``, then collect
        the ones right behind it."""
        deadline = time.monotonic() + grace_s
        while not self.warnings_since(mark) and time.monotonic() < deadline:
            self.recv(min(_POLL_S, deadline - time.monotonic()))
        if self.warnings_since(mark):
            self.pump(0.1)
        return self.warnings_since(mark)

    def warning_hint(self, mark: int) -> str:
        """`` (vehicle: <last warning>)`` for an error message, or ``""``."""
        texts = self.warnings_since(mark)
        hint = f" (vehicle: {texts[-1].text})" if texts else ""
        v = self._vehicle
        if v is not None and v.signed and self.options.signing_key is None:
            hint += " (the vehicle signs its messages: give --signing-key)"
        return hint

    # --- lifecycle ---------------------------------------------------------------------------
    @property
    def _heartbeat(self) -> Message:
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink2.MAV_STATE_ACTIVE, 3)

    def _beat_loop(self) -> None:
        period = self.options.heartbeat_period_s
        while not self._closed.is_set():
            with contextlib.suppress(LinkError, OSError):
                self.send(self._heartbeat)
            if not math.isfinite(period) or self._closed.wait(period):
                return

    def close(self) -> None:
        """Stop the heartbeat thread and close the connection (idempotent)."""
        if self._closed.is_set():
            return
        self._closed.set()
        if self._beat is not threading.current_thread():
            self._beat.join(timeout=2.0)
        with self._lock, contextlib.suppress(OSError):
            self._conn.close()
