"""The MAVLink mission protocol (mission_type MISSION only) <-> the vehicle's Mission.

Upload: MISSION_COUNT -> we request each item with MISSION_REQUEST_INT (re-requested after
``timeout_s``, up to ``retries`` times, then MISSION_ACK OPERATION_CANCELLED) -> MISSION_ITEM_INT
(MISSION_ITEM accepted too) -> decode -> ``vehicle.upload_mission`` -> MISSION_ACK. An item
outside the encoding (see :mod:`mission_codec`) ends the upload at once with the specific
MAV_MISSION_RESULT and a STATUSTEXT. One upload at a time: another GCS gets DENIED meanwhile.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT (0 for no mission) -> MISSION_REQUEST_INT /
MISSION_REQUEST -> MISSION_ITEM_INT / MISSION_ITEM -> the GCS's MISSION_ACK.
MISSION_CLEAR_ALL uploads the empty mission.
Progress (:meth:`MissionService.progress`): MISSION_ITEM_REACHED for each NAV item whose
segment AUTO finished (MISSION_CURRENT is a stream, :mod:`status_messages`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import mission_codec as codec
from onboard.mavlink.link import Inbound, Link, Outbox
from onboard.mavlink.statustext import SEVERITY_INFO, SEVERITY_WARNING
from onboard.mavlink.vehicle_api import CommandOutcome, Telemetry, VehicleCommands
from onboard.modes import Mission

TYPE_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
TYPE_ALL = mavlink2.MAV_MISSION_TYPE_ALL
R = mavlink2


@dataclass(slots=True)
class _Upload:
    link: Link
    peer: tuple[int, int]
    count: int
    deadline_s: float
    items: list[codec.Item] = field(default_factory=list)
    tries: int = 0


@dataclass(slots=True)
class _Download:
    peer: tuple[int, int]
    items: list[codec.Item]


def mission_result(outcome: CommandOutcome) -> int:
    """MAV_MISSION_RESULT for the vehicle's answer to an upload."""
    if outcome.result == R.MAV_RESULT_ACCEPTED:
        return R.MAV_MISSION_ACCEPTED
    if outcome.result == R.MAV_RESULT_DENIED:
        return R.MAV_MISSION_INVALID
    return R.MAV_MISSION_ERROR


class MissionService:
    """Mission transactions; :meth:`poll` (scheduler thread) handles upload timeouts."""

    def __init__(
        self,
        vehicle: VehicleCommands,
        outbox: Outbox,
        time_fn: Callable[[], float],
        *,
        timeout_s: float = 1.0,
        retries: int = 5,
    ) -> None:
        self._vehicle = vehicle
        self._outbox = outbox
        self._time_fn = time_fn
        self._timeout_s = timeout_s
        self._retries = retries
        self._lock = threading.Lock()
        self._upload: _Upload | None = None
        self._downloads: dict[int, _Download] = {}
        self._reached = (0, 0)  # (mission_run, mission_segment) last reported

    def handlers(self) -> dict[str, Callable[[Inbound], None]]:
        return {
            "MISSION_COUNT": self.on_count,
            "MISSION_ITEM_INT": self.on_item,
            "MISSION_ITEM": self.on_item,
            "MISSION_REQUEST_LIST": self.on_request_list,
            "MISSION_REQUEST_INT": self.on_request,
            "MISSION_REQUEST": self.on_request,
            "MISSION_ACK": self.on_ack,
            "MISSION_CLEAR_ALL": self.on_clear_all,
        }

    # --- helpers -----------------------------------------------------------------------------
    @staticmethod
    def _peer(inbound: Inbound) -> tuple[int, int]:
        return inbound.src_system, inbound.src_component

    def _ack(self, link: Link, peer: tuple[int, int], result: int, mission_type: int = 0) -> None:
        ack = R.MAVLink_mission_ack_message(peer[0], peer[1], result, mission_type)
        self._outbox.send(ack, link)

    def _request(self, up: _Upload) -> None:
        seq = len(up.items)
        req = R.MAVLink_mission_request_int_message(up.peer[0], up.peer[1], seq, TYPE_MISSION)
        self._outbox.send(req, up.link)

    def _install(self, link: Link, peer: tuple[int, int], mission: Mission) -> None:
        outcome = self._vehicle.upload_mission(mission)
        self._ack(link, peer, mission_result(outcome))
        if outcome.text:
            accepted = outcome.result == R.MAV_RESULT_ACCEPTED
            self._outbox.statustext(SEVERITY_INFO if accepted else SEVERITY_WARNING, outcome.text)

    def _refuse_type(self, inbound: Inbound) -> bool:
        """MISSION_ACK UNSUPPORTED for fence / rally (True when refused)."""
        mission_type = int(getattr(inbound.msg, "mission_type", TYPE_MISSION))
        if mission_type == TYPE_MISSION:
            return False
        self._ack(inbound.link, self._peer(inbound), R.MAV_MISSION_UNSUPPORTED, mission_type)
        return True

    # --- upload ------------------------------------------------------------------------------
    def on_count(self, inbound: Inbound) -> None:
        if self._refuse_type(inbound):
            return
        peer, count, now = self._peer(inbound), int(inbound.msg.count), self._time_fn()
        if count > codec.MAX_ITEMS:
            self._ack(inbound.link, peer, R.MAV_MISSION_NO_SPACE)
            return
        with self._lock:
            busy = self._upload is not None and self._upload.peer != peer
            if not busy:
                self._upload = None
                if count:
                    self._upload = _Upload(inbound.link, peer, count, now + self._timeout_s)
            upload = self._upload
        if busy:
            self._ack(inbound.link, peer, R.MAV_MISSION_DENIED)
            self._outbox.statustext(SEVERITY_WARNING, "Mission upload refused: another in progress")
        elif upload is None:
            self._install(inbound.link, peer, Mission())
        else:
            self._request(upload)
        self._outbox.wake()

    def on_item(self, inbound: Inbound) -> None:
        msg, peer = inbound.msg, self._peer(inbound)
        if int(getattr(msg, "mission_type", TYPE_MISSION)) != TYPE_MISSION:
            return
        with self._lock:
            up = self._upload
            if up is None or up.peer != peer:
                return
            if int(msg.seq) != len(up.items):
                expected_ok = False
            else:
                expected_ok = True
                item = codec.from_message(msg)
                try:
                    codec.check_item(int(msg.seq), item)
                except codec.MissionItemError as exc:
                    self._upload = None
                    error: codec.MissionItemError | None = exc
                else:
                    error = None
                    up.items.append(item)
                    up.tries = 0
                    up.deadline_s = self._time_fn() + self._timeout_s
                done = error is None and len(up.items) == up.count
                if done:
                    self._upload = None
        if not expected_ok:
            self._request(up)  # duplicate or out of order: ask again for the one we need
            return
        if error is not None:
            self._ack(up.link, peer, error.result)
            self._outbox.statustext(SEVERITY_WARNING, f"Mission {error}")
        elif done:
            try:
                mission = codec.decode(up.items)
            except codec.MissionItemError as exc:
                self._ack(up.link, peer, exc.result)
                self._outbox.statustext(SEVERITY_WARNING, f"Mission {exc}")
                return
            self._install(up.link, peer, mission)
        else:
            self._request(up)

    def on_clear_all(self, inbound: Inbound) -> None:
        mission_type = int(getattr(inbound.msg, "mission_type", TYPE_MISSION))
        if mission_type not in (TYPE_MISSION, TYPE_ALL):
            self._ack(inbound.link, self._peer(inbound), R.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        with self._lock:
            self._upload = None
        self._install(inbound.link, self._peer(inbound), Mission())

    # --- download ----------------------------------------------------------------------------
    def on_request_list(self, inbound: Inbound) -> None:
        if self._refuse_type(inbound):
            return
        peer = self._peer(inbound)
        items = codec.encode(self._vehicle.mission())
        with self._lock:
            self._downloads[inbound.link.index] = _Download(peer, items)
        self._outbox.send(R.MAVLink_mission_count_message(peer[0], peer[1], len(items), 0),
                          inbound.link)

    def on_request(self, inbound: Inbound) -> None:
        if self._refuse_type(inbound):
            return
        msg, peer = inbound.msg, self._peer(inbound)
        with self._lock:
            dl = self._downloads.get(inbound.link.index)
        if dl is None or dl.peer != peer:
            dl = _Download(peer, codec.encode(self._vehicle.mission()))
            with self._lock:
                self._downloads[inbound.link.index] = dl
        seq = int(msg.seq)
        if not 0 <= seq < len(dl.items):
            self._ack(inbound.link, peer, R.MAV_MISSION_INVALID_SEQUENCE)
            return
        as_int = msg.get_type() == "MISSION_REQUEST_INT"
        self._outbox.send(codec.to_message(dl.items[seq], seq, peer, as_int=as_int), inbound.link)

    def on_ack(self, inbound: Inbound) -> None:
        """The GCS ends a download (or cancels our upload)."""
        peer = self._peer(inbound)
        with self._lock:
            dl = self._downloads.get(inbound.link.index)
            if dl is not None and dl.peer == peer:
                del self._downloads[inbound.link.index]
            if self._upload is not None and self._upload.peer == peer:
                self._upload = None

    # --- scheduler ---------------------------------------------------------------------------
    def progress(self, t: Telemetry) -> list[object]:
        """MISSION_ITEM_REACHED (seq 2k+1) for every segment k finished since the last call."""
        run, segment = int(t.mission_run), int(t.mission_segment)
        last_run, last_segment = self._reached
        self._reached = (run, segment)
        first = last_segment if run == last_run else 0
        return [R.MAVLink_mission_item_reached_message(2 * k + 1)
                for k in range(first, segment) if 2 * k + 1 < t.mission_items]

    def poll(self, now_s: float) -> float:
        """Re-request a late item, or give the upload up; return when to poll next."""
        with self._lock:
            up = self._upload
            if up is None:
                return math.inf
            if now_s < up.deadline_s:
                return up.deadline_s
            up.tries += 1
            give_up = up.tries > self._retries
            if give_up:
                self._upload = None
            else:
                up.deadline_s = now_s + self._timeout_s
        if give_up:
            self._ack(up.link, up.peer, R.MAV_MISSION_OPERATION_CANCELLED)
            self._outbox.statustext(
                SEVERITY_WARNING, f"Mission upload timed out at item {len(up.items)}"
            )
            return math.inf
        self._request(up)
        return up.deadline_s
