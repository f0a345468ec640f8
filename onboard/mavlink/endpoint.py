"""The MAVLink endpoint: links, one receive thread per link, one scheduler thread, dispatch.

Receive threads parse each datagram on its own (:mod:`link`), drop what is not for us (another
sysid/compid; target 0 is broadcast), apply the signing policy and hand each message to its
service. Replies (acks, parameter values, mission items) go out from the receive thread on the
link the request came from; streams, STATUSTEXTs and parameter changes go out on every link
from the scheduler thread. Every send holds one lock (sequence numbers, signing timestamps).
Bad input never raises out of a thread: it is counted (``stats()``) and logged.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import telemetry as tm
from onboard.mavlink.commands import CommandService
from onboard.mavlink.heartbeat import HeartbeatService
from onboard.mavlink.link import COMPONENT_ID, Inbound, Link, Message
from onboard.mavlink.missions import MissionService
from onboard.mavlink.params_service import ParamsService
from onboard.mavlink.signing import Check, SigningConfig, SigningState, wall_ticks
from onboard.mavlink.signing_store import SAVE_EVERY_S, TimestampStore
from onboard.mavlink.statustext import SEVERITY_WARNING, StatusTextQueue, Throttle
from onboard.mavlink.vehicle_api import CommandOutcome, VehicleCommands
from onboard.params import ParamStore
from onboard.support.errors import ConfigError

log = logging.getLogger(__name__)

DEFAULT_URL = "udpout:127.0.0.1:14550"
_IDLE_S = 0.1  # longest scheduler sleep / receive wait (bounds stop() latency)
_COUNTERS = (
    "rx_datagrams", "rx_bytes", "rx_packets", "tx_packets", "tx_errors", "rx_errors",
    "garbage_datagrams", "bad_frames", "unknown_messages", "not_for_us", "own_echo",
    "ignored", "handler_errors", "refused_unsigned", "refused_bad_signature",
    "refused_replay", "scheduler_errors",
)
SIGNING_TEXT_PERIOD_S = 3.0
"""At most one "Signing: refused ..." STATUSTEXT per this period (the counts are cumulative)."""
SIGNING_REPORT_PERIOD_S = 1.0
SIGNING_VALUES = (("SIG_REJ", ""), ("SIG_UNSIGN", "refused_unsigned"),
                  ("SIG_BADSIG", "refused_bad_signature"), ("SIG_REPLAY", "refused_replay"))
"""NAMED_VALUE_FLOATs sent at 1 Hz while signing is on: refusals in total and per kind."""
_REFUSAL_COUNTER = {Check.UNSIGNED: "refused_unsigned", Check.BAD: "refused_bad_signature",
                    Check.REPLAY: "refused_replay"}


class _Counters:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._values = dict.fromkeys(_COUNTERS, 0)

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._values[name] += n

    def get(self, name: str) -> int:
        with self._lock:
            return self._values[name]

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._values)


def default_uid(sysid: int) -> int:
    """AUTOPILOT_VERSION.uid: this machine's node id (MAC or random per boot) and sysid."""
    return ((uuid.getnode() & 0xFFFF_FFFF_FFFF) << 8 | (sysid & 0xFF)) & 0xFFFF_FFFF_FFFF_FFFF


class MavlinkEndpoint:
    """The onboard side of MAVLink 2 (sysid ``sysid``, component 1) on every URL in ``urls``.

    ``signing_key``: a 32-byte key (or a :class:`SigningConfig` for the policy and a persisted
    ``initial_timestamp``); then every message sent is signed and unsigned, badly signed and
    replayed commands, PARAM_SETs, mission uploads, SET_MODE and setpoints are refused: counted
    (``stats()``: refused_unsigned / refused_bad_signature / refused_replay), reported as
    NAMED_VALUE_FLOAT ``SIG_REJ``, ``SIG_UNSIGN``, ``SIG_BADSIG``, ``SIG_REPLAY`` at 1 Hz and
    as a STATUSTEXT "Signing: refused N unsigned, N bad, N replayed" at most every
    ``signing_text_period_s``. ``signing_store`` persists the signing timestamp (loaded here,
    saved every 10 s and at :meth:`stop`)."""

    def __init__(
        self,
        vehicle: VehicleCommands,
        params: ParamStore,
        urls: Sequence[str] = (DEFAULT_URL,),
        *,
        sysid: int = 1,
        signing_key: bytes | SigningConfig | None = None,
        time_fn: Callable[[], float] = time.monotonic,
        wall_fn: Callable[[], float] = time.time,
        rates_hz: dict[int, float] | None = None,
        uid: int | None = None,
        param_burst: int = 20,
        param_period_s: float = 0.02,
        statustext_rate_hz: float = 10.0,
        mission_timeout_s: float = 1.0,
        mission_retries: int = 5,
        signing_store: TimestampStore | None = None,
        signing_text_period_s: float = SIGNING_TEXT_PERIOD_S,
    ) -> None:
        if isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255:
            raise ConfigError(f"bad MAVLink sysid {sysid!r}: use 1-255")
        if isinstance(urls, str) or not urls:
            raise ConfigError("no MAVLink endpoint: give at least one URL (udpout:HOST:PORT)")
        self.sysid = sysid
        self.urls = tuple(urls)
        self._vehicle = vehicle
        self._time_fn = time_fn
        config = signing_key
        if isinstance(config, bytes | bytearray):
            try:
                config = SigningConfig(bytes(config))
            except ValueError as exc:
                raise ConfigError(f"bad signing key: {exc}") from exc
        self._store = signing_store if config is not None else None
        if config is not None and self._store is not None:
            start = self._store.initial(wall_ticks(wall_fn()))
            config = replace(config, initial_timestamp=max(config.initial_timestamp, start))
        self._signing = SigningState(config, wall_fn) if config is not None else None
        self._signing_text_period_s = signing_text_period_s
        self._signing_lock = threading.Lock()
        self._signing_text_at: float | None = None  # when the last summary was queued
        self._signing_text_due = False  # refusals since that summary
        self._signing_report_at = self._store_saved_at = -1e18
        self._counters = _Counters()
        self._stale = False  # the vehicle's telemetry was stale at the last scheduler step
        self._statustexts = StatusTextQueue(rate_hz=statustext_rate_hz)
        self._throttle = Throttle(1.0)
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._stop = threading.Event()
        self._wake_event = threading.Event()
        self._links: list[Link] = []
        self._threads: list[threading.Thread] = []
        self._started = self._stopped = False
        self.streams = tm.TelemetryStreams(rates_hz)
        self.heartbeats = HeartbeatService(vehicle, time_fn)
        self.params = ParamsService(
            params, self, time_fn, burst=param_burst, period_s=param_period_s
        )
        self.commands = CommandService(
            vehicle, self, self.streams, time_fn=time_fn,
            uid=default_uid(sysid) if uid is None else uid, errors_fn=self._comm_errors,
        )
        self.missions = MissionService(
            vehicle, self, time_fn, timeout_s=mission_timeout_s, retries=mission_retries
        )
        self._handlers: dict[str, Callable[[Inbound], None]] = {}
        for service in (self.heartbeats, self.params, self.commands, self.missions):
            self._handlers.update(service.handlers())
        self._handlers["TIMESYNC"] = self._on_timesync
        self._handlers["PING"] = self._on_ping

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Open every link and start the threads (ConfigError / DeviceError on a bad URL).
        An endpoint runs once: after :meth:`stop`, build a new one."""
        with self._state_lock:
            if self._started:
                return
            self._started = True
            try:
                for i, url in enumerate(self.urls):
                    self._links.append(Link(url, i, sysid=self.sysid))
            except Exception:
                for link in self._links:
                    link.close()
                self._links.clear()
                self._started = False
                raise
            self.params.start()
            if self._signing is not None:
                for link in self._links:
                    link.setup_signing(self._signing.config.key, link.index, self._signing.floor())
            for link in self._links:
                self._spawn(f"mavlink-rx-{link.index}", partial(self._rx_loop, link))
            self._spawn("mavlink-scheduler", self._scheduler_loop)

    def _spawn(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        self._threads.append(thread)
        thread.start()

    def stop(self) -> None:
        """Stop the threads, close the sockets (idempotent)."""
        with self._state_lock:
            if self._stopped:
                return
            self._stopped = True
            self._stop.set()
            self._wake_event.set()
            for thread in self._threads:
                thread.join(timeout=2.0)
            for link in self._links:
                link.close()
            self.params.close()
            self._save_timestamp()

    def __enter__(self) -> MavlinkEndpoint:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    # --- outbox (used by the services) -------------------------------------------------------
    def send(self, msg: Message, link: Link | None = None) -> None:
        """Send ``msg`` on ``link`` (None: every link); never raises."""
        targets = self._links if link is None else [link]
        floor = self._signing.floor if self._signing is not None else None
        with self._send_lock:
            for target in targets:
                try:
                    target.send(msg, floor)
                    self._counters.add("tx_packets")
                except Exception:  # a closed socket, an unpackable value: count, go on
                    self._counters.add("tx_errors")
                    if self._throttle.allow("tx:" + msg.get_type(), self._time_fn()):
                        log.exception("cannot send %s on %s", msg.get_type(), target.url)

    def statustext(self, severity: int, text: str) -> None:
        self.push_statustext(severity, text)

    def push_statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY); sent at a limited rate, in order."""
        self._statustexts.push(severity, text)
        self.wake()

    def wake(self) -> None:
        self._wake_event.set()

    # --- introspection -----------------------------------------------------------------------
    def stats(self) -> dict[str, int]:
        """Counters: packets rx/tx, garbage datagrams, refused unsigned, etc."""
        out = self._counters.snapshot()
        out["statustext_dropped"] = self._statustexts.dropped
        out["statustext_pending"] = self._statustexts.pending()
        out["peers"] = len(self.heartbeats.peers())
        return out

    @property
    def links(self) -> tuple[Link, ...]:
        """The open links (empty before :meth:`start`)."""
        return tuple(self._links)

    @property
    def signing_timestamp(self) -> int | None:
        """The signing timestamp to persist across restarts (None when signing is off): at
        least every timestamp already sent on any link."""
        if self._signing is None:
            return None
        sent = [int(link.mav.signing.timestamp) for link in list(self._links)]
        return max([self._signing.timestamp, *sent])

    def _save_timestamp(self) -> None:
        stamp = self.signing_timestamp
        if self._store is not None and stamp is not None:
            self._store.save(stamp)

    def _comm_errors(self) -> int:
        return self._counters.get("bad_frames")

    # --- receive -----------------------------------------------------------------------------
    def _rx_loop(self, link: Link) -> None:
        while not self._stop.is_set():
            try:
                chunks = link.read(_IDLE_S)
            except Exception:
                self._counters.add("rx_errors")
                if self._throttle.allow(f"rx:{link.index}", self._time_fn()):
                    log.warning("receive error on %s", link.url, exc_info=True)
                self._stop.wait(_IDLE_S)
                continue
            for data in chunks:
                self.receive(link, data)

    def receive(self, link: Link, data: bytes) -> None:
        """Handle one datagram (or stream chunk) that arrived on ``link``; never raises (the
        receive threads call this; tests may too)."""
        self._counters.add("rx_datagrams")
        self._counters.add("rx_bytes", len(data))
        try:
            result = link.parse(data)
        except Exception:  # the parser itself failed: drop the datagram
            self._counters.add("garbage_datagrams")
            log.debug("parser failure on %s", link.url, exc_info=True)
            return
        if result.bad_frames:
            self._counters.add("bad_frames", result.bad_frames)
            if link.datagrams:
                self._counters.add("garbage_datagrams")
        if result.unknown:
            self._counters.add("unknown_messages", result.unknown)
        for msg in result.messages:
            self._dispatch(link, msg)

    def _dispatch(self, link: Link, msg: Message) -> None:
        self._counters.add("rx_packets")
        try:
            header = msg.get_header()
            src = (int(header.srcSystem), int(header.srcComponent))
            mtype = msg.get_type()
            if src == (self.sysid, COMPONENT_ID):
                self._counters.add("own_echo")
                return
            if not self._for_us(msg):
                self._counters.add("not_for_us")
                return
            handler = self._handlers.get(mtype)
            if handler is None:
                self._counters.add("ignored")
                return
            inbound = Inbound(msg, link, src[0], src[1], True)
            admitted = inbound if self._signing is None else self._admit(inbound)
            if admitted is not None:
                handler(admitted)
        except Exception:
            self._counters.add("handler_errors")
            if self._throttle.allow("handler:" + str(msg.get_type()), self._time_fn()):
                log.exception("handling %s failed", msg.get_type())

    def _for_us(self, msg: Message) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.sysid) and component in (0, COMPONENT_ID)

    def _admit(self, inbound: Inbound) -> Inbound | None:
        """Signing policy: the message to handle (marked unauthenticated when admitted
        unsigned), or None when refused (counted, throttled STATUSTEXT, a NO for the sender)."""
        assert self._signing is not None
        msg = inbound.msg
        check = self._signing.check(msg._msgbuf, inbound.src_system, inbound.src_component)
        mtype = msg.get_type()
        if check is Check.GOOD:
            return inbound
        command = int(msg.command) if mtype in ("COMMAND_LONG", "COMMAND_INT") else None
        if check is Check.UNSIGNED and self._signing.config.admits_unsigned(mtype, command):
            return replace(inbound, authenticated=False)
        self._counters.add(_REFUSAL_COUNTER[check])
        now = self._time_fn()
        if self._throttle.allow("signing:" + check.value, now):
            log.warning("signing: %s %s from %d/%d on %s refused", check.value, mtype,
                        inbound.src_system, inbound.src_component, inbound.link.url)
        with self._signing_lock:
            self._signing_text_due = True
        self._signing_summary(now)
        self._deny(inbound)
        return None

    def _signing_summary(self, now: float) -> None:
        """Queue "Signing: refused ..." when refusals happened since the last one and the
        period allows (the receive threads call this at once, the scheduler later)."""
        with self._signing_lock:
            last = self._signing_text_at
            if not self._signing_text_due or (
                    last is not None and now - last < self._signing_text_period_s):
                return
            self._signing_text_at, self._signing_text_due = now, False
        c = self._counters.snapshot()
        self.push_statustext(
            SEVERITY_WARNING,
            f"Signing: refused {c['refused_unsigned']} unsigned, "
            f"{c['refused_bad_signature']} bad, {c['refused_replay']} replayed",
        )

    def _signing_report(self, now: float, vehicle_time_s: float) -> float:
        """1 Hz refusal counters, the pending summary, the periodic timestamp save; returns
        when the next report is due. The counters carry the vehicle's time since boot, as
        every other message does (MAVProxy reports "Time has wrapped" otherwise)."""
        self._signing_summary(now)
        if now - self._store_saved_at >= SAVE_EVERY_S:
            self._store_saved_at = now
            self._save_timestamp()
        if now - self._signing_report_at >= SIGNING_REPORT_PERIOD_S:
            self._signing_report_at = now
            c = self._counters.snapshot()
            total = sum(c[name] for name in _REFUSAL_COUNTER.values())
            t_ms = int(max(0.0, vehicle_time_s) * 1000.0) & 0xFFFFFFFF
            for name, counter in SIGNING_VALUES:
                value = c[counter] if counter else total
                self.send(mavlink2.MAVLink_named_value_float_message(
                    t_ms, name.encode("ascii"), float(value)))
        next_s = self._signing_report_at + SIGNING_REPORT_PERIOD_S
        with self._signing_lock:
            if self._signing_text_due and self._signing_text_at is not None:
                next_s = min(next_s, self._signing_text_at + self._signing_text_period_s)
        return next_s

    def _deny(self, inbound: Inbound) -> None:
        """Tell a refused sender no (commands, SET_MODE, mission uploads) instead of silence."""
        msg, mtype = inbound.msg, inbound.msg.get_type()
        denied = CommandOutcome(mavlink2.MAV_RESULT_DENIED)
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.reply(inbound, int(msg.command), denied)
        elif mtype == "SET_MODE":
            self.commands.reply(inbound, mavlink2.MAVLINK_MSG_ID_SET_MODE, denied)
        elif mtype == "MISSION_COUNT":
            ack = mavlink2.MAVLink_mission_ack_message(
                inbound.src_system, inbound.src_component, mavlink2.MAV_MISSION_DENIED,
                int(getattr(msg, "mission_type", 0)),
            )
            self.send(ack, inbound.link)

    def _on_timesync(self, inbound: Inbound) -> None:
        reply = tm.timesync_reply(inbound.msg, int(self._time_fn() * 1e9))
        if reply is not None:
            self.send(reply, inbound.link)

    def _on_ping(self, inbound: Inbound) -> None:
        """A PING request (target 0/0) is answered with the same time and seq, to the sender
        (MAVSDK measures the link latency so)."""
        msg = inbound.msg
        if msg.target_system == 0 and msg.target_component == 0:
            self.send(mavlink2.MAVLink_ping_message(int(msg.time_usec), int(msg.seq),
                                                    inbound.src_system, inbound.src_component),
                      inbound.link)

    # --- scheduler ---------------------------------------------------------------------------
    def _scheduler_loop(self) -> None:
        while not self._stop.is_set():
            self._wake_event.clear()
            now = self._time_fn()
            next_s = now + _IDLE_S
            try:
                next_s = min(next_s, self._tick(now))
            except Exception:
                self._counters.add("scheduler_errors")
                if self._throttle.allow("scheduler", now):
                    log.exception("MAVLink scheduler step failed")
            self._wake_event.wait(max(0.0, next_s - self._time_fn()))

    def _tick(self, now: float) -> float:
        """One scheduler step; returns when the next one is wanted."""
        due = self.streams.due(now)
        snapshot = self._vehicle.telemetry()
        if snapshot.stale != self._stale:  # the loop stopped or came back: say so at once
            self._stale = snapshot.stale
            due = [*dict.fromkeys([*due, tm.MSG_HEARTBEAT, tm.MSG_SYS_STATUS])]
        for reached in self.missions.progress(snapshot):
            self.send(reached)
        if due:
            errors = self._comm_errors()
            for msg_id in due:
                for msg in tm.build(msg_id, snapshot, errors):
                    self.send(msg)
        next_s = self.streams.next_deadline()
        next_s = min(next_s, self.params.poll(now), self.missions.poll(now))
        if self._signing is not None:
            next_s = min(next_s, self._signing_report(now, snapshot.time_s))
        for chunk in self._statustexts.pop_ready(now):
            self.send(
                mavlink2.MAVLink_statustext_message(
                    chunk.severity, chunk.text, chunk.id, chunk.chunk_seq
                )
            )
        if self._statustexts.pending():
            next_s = min(next_s, now + 1.0 / max(self._statustexts.rate_hz, 1e-3))
        return next_s
