"""QGroundControl's connection handshake, replayed with pymavlink against serve + onboard run,
every answer checked, then QGC's way of flying: mode, arm, speed, a mission, disarm.

The scripted ground station sends what QGroundControl sends.

Recorded from QGroundControl's source: the GCS heartbeat (MAVLinkProtocol: MAV_TYPE_GCS,
MAV_AUTOPILOT_INVALID, MAV_MODE_MANUAL_ARMED, MAV_STATE_ACTIVE, sysid 255 / compid 190), the
InitialConnectStateMachine (REQUEST_MESSAGE AUTOPILOT_VERSION, then PROTOCOL_VERSION, then
COMPONENT_METADATA, then AVAILABLE_MODES one index at a time from 1 (StandardModes), then
PARAM_REQUEST_LIST (ParameterManager), then MISSION_REQUEST_LIST per mission type (PlanManager:
fence and rally only when AUTOPILOT_VERSION has their capability bits). Commands carry 0 in
the parameters QGroundControl does not set (its sendMavCommand defaults), as QGC does.

Its own parser: pymavlink's ``development`` module (common + standard modes); PROTOCOL_VERSION,
which no pymavlink module defines, is decoded from the raw frame and its CRC checked.
"""

from __future__ import annotations

import select
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest
from pymavlink.dialects.v20 import development as dialect
from pymavlink.generator.mavcrc import x25crc

PROTOCOL_VERSION_ID, PROTOCOL_VERSION_CRC_EXTRA = 300, 217
COMPONENT_METADATA_ID = 397  # QGC's ComponentInformationManager asks for it (not in pymavlink)


@dataclass
class ProtocolVersion:
    version: int
    min_version: int
    max_version: int


@dataclass
class Seen:
    """Everything received so far, in order."""

    messages: list[Any] = field(default_factory=list)
    protocol_versions: list[ProtocolVersion] = field(default_factory=list)

    def texts(self) -> list[tuple[int, str]]:
        return [(m.severity, m.text) for m in self.messages if m.get_type() == "STATUSTEXT"]


def decode_protocol_version(frame: bytes) -> ProtocolVersion | None:
    """A MAVLink 2 PROTOCOL_VERSION frame (None if ``frame`` is another message or its CRC
    is wrong)."""
    if len(frame) < 12 or frame[0] != 0xFD or int.from_bytes(frame[7:10], "little") != 300:
        return None
    length = frame[1]
    body = frame[1:10 + length]
    crc = x25crc(body)
    crc.accumulate([PROTOCOL_VERSION_CRC_EXTRA])
    if frame[10 + length:12 + length] != struct.pack("<H", crc.crc):
        return None
    payload = frame[10:10 + length].ljust(22, b"\x00")
    return ProtocolVersion(*struct.unpack_from("<HHH", payload))


class QgcLikeGcs:
    """One UDP socket on 127.0.0.1:``port`` (where the vehicle sends)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.peer: tuple[str, int] | None = None
        self.mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = dialect.MAVLink(None)
        self.parser.robust_parsing = True
        self.seen = Seen()
        self.mark = 0  # where in seen.messages the last send happened
        self._last_heartbeat = 0.0

    def close(self) -> None:
        self.sock.close()

    # --- receive -----------------------------------------------------------------------------
    def pump(self, timeout_s: float) -> list[Any]:
        """Receive for up to ``timeout_s`` (heartbeating at 1 Hz meanwhile); new messages."""
        new: list[Any] = []
        deadline = time.monotonic() + timeout_s
        while True:
            if self.peer is not None and time.monotonic() - self._last_heartbeat >= 1.0:
                self.heartbeat()
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.sock], [], [], max(0.0, min(left, 0.1)))
            if ready:
                data, self.peer = self.sock.recvfrom(65536)
                version = decode_protocol_version(data)
                if version is not None:
                    self.seen.protocol_versions.append(version)
                for msg in self.parser.parse_buffer(data) or []:
                    if msg.get_type() != "BAD_DATA":
                        new.append(msg)
                self.parser.buf = bytearray()
                self.parser.buf_index = 0
            if left <= 0:
                break
        self.seen.messages += new
        return new

    def wait(self, mtype: str, timeout_s: float = 10.0,
             cond: Callable[[Any], bool] | None = None) -> Any:
        """The first ``mtype`` message (satisfying ``cond``) since the last send, or None
        after ``timeout_s``."""
        return self._first(lambda m: m.get_type() == mtype and (cond is None or cond(m)),
                           timeout_s)

    def wait_any(self, types: tuple[str, ...], mission_type: int,
                 timeout_s: float = 10.0) -> Any:
        return self._first(lambda m: m.get_type() in types
                           and getattr(m, "mission_type", 0) == mission_type, timeout_s)

    def _first(self, match: Callable[[Any], bool], timeout_s: float) -> Any:
        start = self.mark
        deadline = time.monotonic() + timeout_s
        while True:
            for msg in self.seen.messages[start:]:
                if match(msg):
                    return msg
            start = len(self.seen.messages)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.pump(min(left, 0.2))

    # --- send --------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        assert self.peer is not None, "no datagram from the vehicle yet"
        self.mark = len(self.seen.messages)
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def heartbeat(self) -> None:
        self._last_heartbeat = time.monotonic()
        assert self.peer is not None
        beat = dialect.MAVLink_heartbeat_message(
            dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, dialect.MAV_MODE_MANUAL_ARMED,
            0, dialect.MAV_STATE_ACTIVE, 3)
        self.sock.sendto(beat.pack(self.mav), self.peer)

    def command(self, command: int, *params: float, timeout_s: float = 10.0) -> Any:
        """COMMAND_LONG to 1/1 (unset parameters 0, as QGroundControl sends); its ACK. Resent
        with ``confirmation`` counting up when no ACK comes, three tries as QGC's
        MavCommandQueue does (a UDP datagram can be lost)."""
        values = [*params, *([0.0] * (7 - len(params)))]
        for confirmation in range(3):
            self.send(dialect.MAVLink_command_long_message(1, 1, command, confirmation, *values))
            ack = self.wait("COMMAND_ACK", timeout_s / 3, lambda m: m.command == command)
            if ack is not None:
                return ack
        return None

    def request_message(self, msg_id: int, *params: float) -> Any:
        return self.command(dialect.MAV_CMD_REQUEST_MESSAGE, float(msg_id), *params)

    def connect(self, timeout_s: float = 30.0) -> Any:
        """Wait for the vehicle's heartbeat, answer with ours."""
        beat = self.wait("HEARTBEAT", timeout_s)
        assert beat is not None, "no heartbeat from the vehicle"
        self.heartbeat()
        return beat

    # --- the parameter and mission managers ------------------------------------------------
    def load_parameters(self, timeout_s: float = 30.0) -> dict[str, Any]:
        """PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for any missing (QGC's retry)."""
        self.send(dialect.MAVLink_param_request_list_message(1, 1))
        params: dict[int, Any] = {}
        count = None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and (count is None or len(params) < count):
            for msg in self.pump(0.5):
                if msg.get_type() == "PARAM_VALUE":
                    params[msg.param_index] = msg
                    count = msg.param_count
            if count is not None and len(params) < count and not self.pump(0.0):
                for index in sorted(set(range(count)) - set(params))[:10]:
                    self.send(dialect.MAVLink_param_request_read_message(1, 1, b"", index))
        return {m.param_id: m for m in params.values()}

    def download_mission(self, mission_type: int) -> tuple[list[Any], Any]:
        """(items, the vehicle's MISSION_ACK if it refused instead of counting)."""
        self.send(dialect.MAVLink_mission_request_list_message(1, 1, mission_type))
        reply = self.wait_any(("MISSION_COUNT", "MISSION_ACK"), mission_type)
        assert reply is not None, f"no answer to MISSION_REQUEST_LIST type {mission_type}"
        if reply.get_type() == "MISSION_ACK":
            return [], reply
        items = []
        for seq in range(reply.count):
            self.send(dialect.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
            item = self.wait("MISSION_ITEM_INT", 10.0, lambda m, s=seq: m.seq == s)
            assert item is not None, f"no MISSION_ITEM_INT {seq}"
            items.append(item)
        self.send(dialect.MAVLink_mission_ack_message(1, 1, dialect.MAV_MISSION_ACCEPTED,
                                                      mission_type))
        return items, None

    def upload_mission(self, items: list[tuple[int, float, float, float, float]]) -> Any:
        """(command, param1..4) items in MAV_FRAME_MISSION; the vehicle's MISSION_ACK."""
        self.send(dialect.MAVLink_mission_count_message(1, 1, len(items), 0))
        while True:
            request = self.wait_any(("MISSION_REQUEST_INT", "MISSION_ACK"), 0)
            if request is None or request.get_type() == "MISSION_ACK":
                return request
            command, *p = items[request.seq]
            self.send(dialect.MAVLink_mission_item_int_message(
                1, 1, request.seq, dialect.MAV_FRAME_MISSION, command, int(request.seq == 0),
                1, *p, 0, 0, 0.0, 0))


# --- the test --------------------------------------------------------------------------------

D = dialect
HOLD, AUTO, GUIDED = 4, 10, 15
CUSTOM = D.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def handshake(gcs: QgcLikeGcs) -> dict[str, Any]:
    """QGC's InitialConnectStateMachine, in its order; what came back."""
    out: dict[str, Any] = {"heartbeat": gcs.connect()}
    gcs.mark = len(gcs.seen.messages)
    ack = gcs.request_message(D.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    out["version_ack"], out["version"] = ack, gcs.wait("AUTOPILOT_VERSION")
    out["protocol_ack"] = gcs.request_message(PROTOCOL_VERSION_ID)
    gcs.pump(0.5)
    out["metadata_ack"] = gcs.request_message(COMPONENT_METADATA_ID)
    modes = []
    index = 1
    while index <= 10:  # StandardModes: one index at a time until mode_index == number_modes
        if gcs.request_message(D.MAVLINK_MSG_ID_AVAILABLE_MODES, 0.0, float(index)).result:
            break
        mode = gcs.wait("AVAILABLE_MODES", 5.0, lambda m, i=index: m.mode_index == i)
        modes.append(mode)
        if mode is None or mode.mode_index >= mode.number_modes:
            break
        index += 1
    out["modes"] = modes
    out["params"] = gcs.load_parameters()
    out["missions"] = {t: gcs.download_mission(t) for t in (D.MAV_MISSION_TYPE_MISSION,
                                                            D.MAV_MISSION_TYPE_FENCE,
                                                            D.MAV_MISSION_TYPE_RALLY)}
    return out


def test_given_qgroundcontrols_handshake_then_every_answer_is_right(client_stack: Any) -> None:
    gcs = QgcLikeGcs(client_stack().port)
    try:
        got = handshake(gcs)
        beat = got["heartbeat"]
        assert (beat.type, beat.autopilot) == (D.MAV_TYPE_GROUND_ROVER, D.MAV_AUTOPILOT_GENERIC)
        assert beat.base_mode & CUSTOM and beat.custom_mode == HOLD

        assert got["version_ack"].result == D.MAV_RESULT_ACCEPTED
        caps = got["version"].capabilities
        for bit in (D.MAV_PROTOCOL_CAPABILITY_MAVLINK2, D.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                    D.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, D.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT):
            assert caps & bit, bit
        for bit in (D.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                    D.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, D.MAV_PROTOCOL_CAPABILITY_FTP):
            assert not caps & bit, bit  # QGC then asks for no fence or rally plan
        assert got["version"].uid != 0 and got["version"].flight_sw_version != 0

        assert got["protocol_ack"].result == D.MAV_RESULT_ACCEPTED
        assert [(v.version, v.min_version, v.max_version)
                for v in gcs.seen.protocol_versions] == [(200, 200, 200)]
        assert got["metadata_ack"].result != D.MAV_RESULT_ACCEPTED  # QGC goes on without it

        assert [(m.custom_mode, m.mode_name) for m in got["modes"]] == [
            (HOLD, "HOLD"), (AUTO, "AUTO"), (GUIDED, "GUIDED")]
        assert got["modes"][1].standard_mode == D.MAV_STANDARD_MODE_MISSION

        params = got["params"]
        assert {"CTL_TYPE", "FAI_K1"} <= set(params)
        assert {m.param_type for m in params.values()} == {D.MAV_PARAM_TYPE_REAL32}
        assert sorted(m.param_index for m in params.values()) == list(range(len(params)))

        mission, refusal = got["missions"][D.MAV_MISSION_TYPE_MISSION]
        assert refusal is None and mission == []
        for kind in (D.MAV_MISSION_TYPE_FENCE, D.MAV_MISSION_TYPE_RALLY):
            assert got["missions"][kind][1].type == D.MAV_MISSION_UNSUPPORTED

        assert not [t for t in gcs.seen.texts() if t[0] <= D.MAV_SEVERITY_WARNING], (
            "QGC pops up every warning: the handshake must raise none")
        check_parameter_edges(gcs, params)
        check_requests(gcs)
        fly_like_qgc(gcs)
    finally:
        gcs.close()


def check_parameter_edges(gcs: QgcLikeGcs, params: dict[str, Any]) -> None:
    """By name (index -1), by index, an unknown name (no answer), a set with an INT32 type."""
    gcs.send(D.MAVLink_param_request_read_message(1, 1, b"FAI_K1", -1))
    by_name = gcs.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == "FAI_K1")
    assert by_name.param_index == params["FAI_K1"].param_index
    gcs.send(D.MAVLink_param_request_read_message(1, 1, b"", by_name.param_index))
    assert gcs.wait("PARAM_VALUE", 5.0, lambda m: m.param_index == by_name.param_index)
    gcs.send(D.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    assert gcs.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == "NO_SUCH_PARAM") is None
    gcs.send(D.MAVLink_param_set_message(1, 1, b"CTL_TYPE", 0.0, D.MAV_PARAM_TYPE_INT32))
    echo = gcs.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == "CTL_TYPE")
    assert echo.param_type == D.MAV_PARAM_TYPE_REAL32 and echo.param_value == 0.0


def check_requests(gcs: QgcLikeGcs) -> None:
    """HOME_POSITION, EXTENDED_SYS_STATE, SET_MESSAGE_INTERVAL, TIMESYNC, PING."""
    assert gcs.request_message(D.MAVLINK_MSG_ID_HOME_POSITION).result == D.MAV_RESULT_ACCEPTED
    home = gcs.wait("HOME_POSITION")
    assert home.latitude != 0 and (home.x, home.y, home.z) == (0.0, 0.0, 0.0)
    interval = gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL,
                           float(D.MAVLINK_MSG_ID_EXTENDED_SYS_STATE), 2e5)
    assert interval.result == D.MAV_RESULT_ACCEPTED
    state = gcs.wait("EXTENDED_SYS_STATE")
    assert state.landed_state == D.MAV_LANDED_STATE_ON_GROUND
    gcs.send(D.MAVLink_timesync_message(0, 987654321))
    assert gcs.wait("TIMESYNC", 5.0, lambda m: m.ts1 == 987654321).tc1 > 0
    gcs.send(D.MAVLink_ping_message(42, 3, 0, 0))
    assert gcs.wait("PING", 5.0, lambda m: m.seq == 3 and m.target_system == 255)


def fly_like_qgc(gcs: QgcLikeGcs) -> None:
    """GUIDED, arm when ready, "Change speed", a mission, "Start mission", disarm."""
    assert gcs.command(D.MAV_CMD_DO_SET_MODE, float(CUSTOM), GUIDED).result == 0
    deadline = time.monotonic() + 60.0
    while gcs.command(D.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result != D.MAV_RESULT_ACCEPTED:
        assert time.monotonic() < deadline, gcs.seen.texts()[-3:]
        gcs.pump(0.5)
    assert gcs.command(D.MAV_CMD_DO_CHANGE_SPEED, 1.0, 1.0, -1.0, 0.0).result == 0
    moving = gcs.wait("LOCAL_POSITION_NED", 30.0, lambda m: abs(m.vx - 1.0) < 0.15)
    assert moving is not None
    ack = gcs.upload_mission([(D.MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.5, -1.0, 0.0),
                              (D.MAV_CMD_NAV_DELAY, 3.0, -1.0, -1.0, -1.0)])
    assert ack.type == D.MAV_MISSION_ACCEPTED
    assert gcs.command(D.MAV_CMD_MISSION_START, 0.0, 0.0).result == D.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", 5.0, lambda m: m.custom_mode == AUTO)
    assert gcs.wait("MISSION_ITEM_REACHED", 30.0, lambda m: m.seq == 1)
    assert gcs.wait("HEARTBEAT", 10.0, lambda m: m.custom_mode == HOLD)  # the mission ended
    current = gcs.wait("MISSION_CURRENT", 5.0,
                       lambda m: m.mission_state == D.MISSION_STATE_COMPLETE)
    assert (current.seq, current.total, current.mission_mode) == (1, 2, 2)
    assert gcs.command(D.MAV_CMD_COMPONENT_ARM_DISARM, 0.0).result == D.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", 5.0, lambda m: not m.base_mode & D.MAV_MODE_FLAG_SAFETY_ARMED)
    items, _ = gcs.download_mission(D.MAV_MISSION_TYPE_MISSION)
    assert [(i.command, i.param1, i.param2) for i in items] == [
        (D.MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.5), (D.MAV_CMD_NAV_DELAY, 3.0, -1.0)]


pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
