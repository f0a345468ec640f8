"""A small scripted MAVLink 2 vehicle on loopback UDP, for the ground station's link tests.

It is a raw UDP socket with its own pymavlink v2 packer/parser (no mavutil), sending to the
GCS port like ``udpout`` does; the ground station under test listens there with ``udpin``.
Behaviour knobs are plain attributes; everything the GCS sent is recorded in ``received``.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FakeVehicle:
    """Heartbeats, the parameter protocol, commands and missions, with scripted faults."""

    def __init__(self, gcs_port: int, *, sysid: int = 1, compid: int = 1,
                 heartbeat_s: float = 0.1, key: bytes | None = None) -> None:
        self.gcs = ("127.0.0.1", gcs_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = self._packer(sysid, compid, key)
        self.parser = M.MAVLink(None, srcSystem=0, srcComponent=0)
        self.parser.robust_parsing = True
        if key is not None:
            self.parser.signing.secret_key = key
        self.sysid, self.compid, self.heartbeat_s = sysid, compid, heartbeat_s
        self.lock = threading.Lock()
        self.received: list[Any] = []
        self.raw_frames: list[bytes] = []
        self.params: dict[str, float] = {"CTL_TYPE": 0.0, "FAI_K1": 0.697, "FAI_K2": 2.187,
                                         "SPD_MAX": 8.0, "CTL_LONGNAME_16C": 1.5}
        self.drop_listing: set[int] = set()
        self.drop_commands = 0
        self.arm_refusal: str | None = None
        self.decoy_acks = False
        self.answer_commands = True
        self.ignore_counts = 0
        self.mission: list[Any] = []
        self.extra_heartbeats: list[tuple[int, int, int, int]] = []  # sysid, compid, type, ap
        self._upload: dict[str, Any] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    @staticmethod
    def _packer(sysid: int, compid: int, key: bytes | None = None) -> Any:
        mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if key is not None:
            mav.signing.secret_key = key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = 0
            mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
        return mav

    # --- wire --------------------------------------------------------------------------------
    def send(self, msg: Any, mav: Any = None) -> None:
        with contextlib.suppress(OSError):  # nobody listening yet
            self.sock.sendto(msg.pack(mav or self.mav), self.gcs)

    def text(self, severity: int, text: str) -> None:
        self.send(M.MAVLink_statustext_message(severity, text.encode(), 0, 0))

    def of_type(self, mtype: str) -> list[Any]:
        with self.lock:
            return [m for m in self.received if m.get_type() == mtype]

    def start(self) -> FakeVehicle:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.sock.close()

    def _loop(self) -> None:
        others: dict[tuple[int, int], Any] = {}
        next_beat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                next_beat = now + self.heartbeat_s
                for sysid, compid, kind, autopilot in self.extra_heartbeats:
                    mav = others.setdefault((sysid, compid), self._packer(sysid, compid))
                    self.send(M.MAVLink_heartbeat_message(kind, autopilot, 0, 0, 4, 3), mav)
                self.send(M.MAVLink_heartbeat_message(
                    M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_GENERIC,
                    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, M.MAV_STATE_STANDBY, 3))
            ready, _, _ = select.select([self.sock], [], [], 0.01)
            if not ready:
                continue
            with contextlib.suppress(OSError):
                data = self.sock.recv(65535)
                for msg in self.parser.parse_buffer(data) or []:
                    if msg.get_type() == "BAD_DATA":
                        continue
                    with self.lock:
                        self.received.append(msg)
                        self.raw_frames.append(bytes(msg.get_msgbuf()))
                    self._handle(msg)

    # --- behaviour ---------------------------------------------------------------------------
    def _handle(self, msg: Any) -> None:
        handler = getattr(self, "_on_" + msg.get_type().lower(), None)
        if handler is not None:
            handler(msg)

    def _value(self, name: str) -> Any:
        names = list(self.params)
        return M.MAVLink_param_value_message(name.encode(), self.params[name],
                                             M.MAV_PARAM_TYPE_REAL32, len(names),
                                             names.index(name))

    def _on_param_request_list(self, _msg: Any) -> None:
        for i, name in enumerate(self.params):
            if i not in self.drop_listing:
                self.send(self._value(name))

    def _on_param_request_read(self, msg: Any) -> None:
        names = list(self.params)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self.send(self._value(names[msg.param_index]))
        elif msg.param_id in self.params:
            self.send(self._value(msg.param_id))

    def _on_param_set(self, msg: Any) -> None:
        if msg.param_id not in self.params:
            return
        if msg.param_value < 0:
            self.send(self._value(msg.param_id))
            self.text(M.MAV_SEVERITY_WARNING,
                      f"PARAM_SET refused: {msg.param_id}: {msg.param_value:g} outside [0, 10]")
            return
        self.params[msg.param_id] = msg.param_value
        self.send(self._value(msg.param_id))

    def _ack(self, msg: Any, result: int, target: int | None = None, command: int | None = None
             ) -> None:
        self.send(M.MAVLink_command_ack_message(
            msg.command if command is None else command, result, 0, 0,
            msg.get_srcSystem() if target is None else target, msg.get_srcComponent()))

    def _on_command_long(self, msg: Any) -> None:
        if not self.answer_commands:
            return
        if self.drop_commands > 0:
            self.drop_commands -= 1
            return
        if self.decoy_acks:
            self._ack(msg, M.MAV_RESULT_DENIED, command=msg.command + 1)  # another command
            self._ack(msg, M.MAV_RESULT_DENIED, target=77)  # for another GCS
        if msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 1 and (
                self.arm_refusal):
            self._ack(msg, M.MAV_RESULT_FAILED)
            time.sleep(0.1)  # the text follows the ACK, as the SpherePilot vehicle's does
            self.text(M.MAV_SEVERITY_WARNING, self.arm_refusal)
            return
        self._ack(msg, M.MAV_RESULT_ACCEPTED)

    def _on_mission_count(self, msg: Any) -> None:
        if self.ignore_counts > 0:
            self.ignore_counts -= 1
            return
        self._upload = {"count": msg.count, "items": []}
        if msg.count == 0:
            self.mission = []
            self.send(M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                   M.MAV_MISSION_ACCEPTED, 0))
            return
        self.send(M.MAVLink_mission_request_int_message(msg.get_srcSystem(),
                                                        msg.get_srcComponent(), 0, 0))

    def _on_mission_item_int(self, msg: Any) -> None:
        up = self._upload
        if up is None or msg.seq != len(up["items"]):
            return
        up["items"].append(msg)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if len(up["items"]) == up["count"]:
            self.mission = up["items"]
            self._upload = None
            self.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0))
        else:
            self.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), 0))

    def _on_mission_request_list(self, msg: Any) -> None:
        self.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                  len(self.mission), 0))

    def _on_mission_request_int(self, msg: Any) -> None:
        item = self.mission[msg.seq]
        self.send(M.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), msg.seq, item.frame, item.command, 0,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x,
            item.y, item.z, 0))


@pytest.fixture
def fake_vehicle() -> Iterator[Callable[..., FakeVehicle]]:
    """``fake_vehicle(**kwargs)`` -> a :class:`FakeVehicle` for a free GCS port
    (``vehicle.gcs[1]``), not started yet (set its knobs, then ``start()``); stopped after."""
    started: list[FakeVehicle] = []

    def start(**kwargs: Any) -> FakeVehicle:
        vehicle = FakeVehicle(free_udp_port(), **kwargs)
        started.append(vehicle)
        return vehicle

    yield start
    for vehicle in started:
        vehicle.stop()
