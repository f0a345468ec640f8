"""MAVLink 2 signing end to end: ``spherepilot-sim serve`` and ``spherepilot-onboard run
--signing-key`` as processes, ground stations with the key, with another key and without one.

The test's ground station parses with a key-less pymavlink parser (it reads anything, as a
MAVLink 2 library without the key does) and packs each message with the packer it is told to
use: unsigned, signed with the vehicle's key, or signed with another key.
"""

from __future__ import annotations

import hashlib
import json
import random
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2
KEY = hashlib.sha256(b"spherepilot integration key").digest()
OTHER = hashlib.sha256(b"somebody else's key").digest()
ARM, SET_MODE, CHANGE_SPEED = 400, 176, 178
GUIDED, HOLD = 15, 4
START_S = 40.0  # the first heartbeat on a loaded machine
DENIED, ACCEPTED = M.MAV_RESULT_DENIED, M.MAV_RESULT_ACCEPTED


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def signing_stamp(msg: Any) -> int | None:
    """The signing timestamp of a received frame (None when unsigned)."""
    buf = bytes(msg.get_msgbuf())
    if buf[0] != 0xFD or not buf[2] & M.MAVLINK_IFLAG_SIGNED:
        return None
    return int.from_bytes(buf[-12:-6], "little")


def signed_with(msg: Any, key: bytes) -> bool:
    buf = bytes(msg.get_msgbuf())
    return hashlib.sha256(key + buf[:-6]).digest()[:6] == buf[-6:]


class Gcs:
    """A pymavlink ground station on ``udpin:127.0.0.1:PORT`` (sysid 255, compid 190)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190)
        self.conn.mav = M.MAVLink(self.conn, srcSystem=255, srcComponent=190)
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self._packers: dict[bytes | None, Any] = {}

    def packer(self, key: bytes | None) -> Any:
        if key not in self._packers:
            mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
            if key is not None:
                mav.signing.secret_key = key
                mav.signing.sign_outgoing = True
                mav.signing.link_id = 7
                mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
            self._packers[key] = mav
        return self._packers[key]

    def pack(self, msg: Any, key: bytes | None = None) -> bytes:
        return bytes(msg.pack(self.packer(key)))

    def write(self, data: bytes) -> None:
        self.conn.write(data)

    def send(self, msg: Any, key: bytes | None = None) -> bytes:
        data = self.pack(msg, key)
        self.write(data)
        return data

    def recv(self, types: str | list[str], timeout_s: float = 5.0,
             cond: Callable[[Any], bool] | None = None) -> Any:
        wanted = [types] if isinstance(types, str) else types
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            m = self.conn.recv_match(type=wanted, blocking=True, timeout=min(left, 0.2))
            if m is not None and (cond is None or cond(m)):
                return m
        return None

    def collect(self, types: str | list[str], seconds: float) -> list[Any]:
        wanted = [types] if isinstance(types, str) else types
        out = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            m = self.conn.recv_match(type=wanted, blocking=True, timeout=min(left, 0.1))
            if m is not None:
                out.append(m)
        return out

    def command(self, command: int, *params: float, key: bytes | None = None,
                timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG once (no retries: a retry would be a new, fresh message); the ACK."""
        values = [*params, *([0.0] * (7 - len(params)))]
        self.send(M.MAVLink_command_long_message(1, 1, command, 0, *values), key)
        return self.ack(command, timeout_s)

    def ack(self, command: int, timeout_s: float = 5.0) -> int | None:
        ack = self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return None if ack is None else int(ack.result)

    def heartbeat(self, timeout_s: float = START_S) -> Any:
        return self.recv("HEARTBEAT", timeout_s, lambda m: m.get_srcSystem() == 1)

    def signing_counts(self, timeout_s: float = 4.0) -> dict[str, float]:
        """The vehicle's latest SIG_* NAMED_VALUE_FLOATs (sent at 1 Hz)."""
        values: dict[str, float] = {}
        deadline = time.monotonic() + timeout_s
        while len(values) < 4 and time.monotonic() < deadline:
            m = self.recv("NAMED_VALUE_FLOAT", 0.5, lambda m: m.name.startswith("SIG_"))
            if m is not None:
                values[m.name] = m.value
        return values

    def param(self, name: str, key: bytes | None = KEY) -> float | None:
        self.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1), key)
        m = self.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == name)
        return None if m is None else float(m.param_value)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def vehicle(serve: Callable[..., Any], onboard: Callable[..., Any], tmp_path: Path,
            monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[..., tuple[Any, Gcs]]]:
    """``vehicle(*onboard_args)``: serve + onboard run --signing-key KEY with the
    state directory in tmp_path; returns (Onboard, the test's Gcs on a second endpoint)."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    key_path = tmp_path / "vehicle.key"
    key_path.write_bytes(KEY)
    key_path.chmod(0o600)
    stations: list[Gcs] = []
    count = [0]

    def start(*extra: str) -> tuple[Any, Gcs]:
        count[0] += 1
        endpoints = tmp_path / f"endpoints-{count[0]}.json"
        serve("--lockstep", "--speedup", "2", "--course", "flat", "--endpoints", str(endpoints))
        gcs = Gcs(free_udp_port())
        stations.append(gcs)
        robot = onboard(endpoints, "--params", str(tmp_path / "vehicle.parm"),
                        "--signing-key", str(key_path),
                        "--mavlink", f"udpout:127.0.0.1:{gcs.port}", *extra)
        first = gcs.heartbeat()
        assert first is not None, f"no heartbeat: {robot.stderr[-2000:]}"
        assert signed_with(first, KEY)
        return robot, gcs

    yield start
    for gcs in stations:
        gcs.close()


def mode_of(gcs: Gcs) -> tuple[int, bool]:
    hb = gcs.heartbeat(5.0)
    assert hb is not None
    return int(hb.custom_mode), bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def summaries(gcs: Gcs, seconds: float) -> list[str]:
    return [m.text for m in gcs.collect("STATUSTEXT", seconds) if m.text.startswith("Signing:")]


def test_unsigned_other_key_and_replayed_commands_are_refused_a_signed_one_accepted(
    vehicle: Callable[..., tuple[Any, Gcs]], tmp_path: Path
) -> None:
    robot, gcs = vehicle()
    # given the vehicle in HOLD, everything it sends signed with its key
    assert mode_of(gcs) == (HOLD, False)
    assert all(signed_with(m, KEY) for m in gcs.collect(["ATTITUDE", "SYS_STATUS"], 0.5))
    # when an unsigned and an other-key DO_SET_MODE GUIDED come, they are refused
    assert gcs.command(SET_MODE, 1, GUIDED) == DENIED
    assert gcs.command(SET_MODE, 1, GUIDED, key=OTHER) == DENIED
    texts = summaries(gcs, 4.5)
    assert texts and texts[-1] == "Signing: refused 1 unsigned, 1 bad, 0 replayed", texts
    assert mode_of(gcs)[0] == HOLD
    # and an unsigned PARAM_SET changes nothing
    before = gcs.param("FAI_K1")
    assert before is not None
    gcs.send(M.MAVLink_param_set_message(1, 1, b"FAI_K1", before + 0.1,
                                         M.MAV_PARAM_TYPE_REAL32))
    time.sleep(0.5)
    assert gcs.param("FAI_K1") == before
    counts = gcs.signing_counts()
    assert counts == {"SIG_REJ": 3.0, "SIG_UNSIGN": 2.0, "SIG_BADSIG": 1.0, "SIG_REPLAY": 0.0}
    # a correctly signed one is accepted; the same bytes again are a replay
    frame = gcs.send(M.MAVLink_command_long_message(1, 1, SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0,
                                                    0), KEY)
    assert gcs.ack(SET_MODE) == ACCEPTED
    assert mode_of(gcs)[0] == GUIDED
    assert gcs.command(SET_MODE, 1, HOLD, key=KEY) == ACCEPTED
    gcs.write(frame)  # replayed GUIDED
    assert gcs.ack(SET_MODE) == DENIED
    assert mode_of(gcs)[0] == HOLD
    assert gcs.signing_counts()["SIG_REPLAY"] == 1.0
    assert robot.proc.poll() is None


def gcs_cli(tools: Any, tmp_path: Path, port: int, *args: str, timeout_s: float = 90.0
            ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{port}",
         "--timeout", "30", *args], capture_output=True, text=True, timeout=timeout_s,
        cwd=tmp_path, stdin=subprocess.DEVNULL, env=tools.env())


def test_the_ground_station_with_the_key_reads_status_and_keygen_makes_0600_keys(
    vehicle: Callable[..., tuple[Any, Gcs]], tmp_path: Path, tools: Any
) -> None:
    key_file = tmp_path / "station.key"
    made = gcs_cli(tools, tmp_path, 1, "keygen", str(key_file))
    assert made.returncode == 0, made.stderr
    assert key_file.stat().st_mode & 0o777 == 0o600 and len(key_file.read_bytes()) == 32
    key_file.write_bytes(KEY)  # the station gets the vehicle's key
    cli_port = free_udp_port()
    robot, gcs = vehicle("--mavlink", f"udpout:127.0.0.1:{cli_port}")
    status = gcs_cli(tools, tmp_path, cli_port, "--signing-key", str(key_file), "status", "--json")
    assert status.returncode == 0, status.stderr + robot.stderr[-1500:]
    doc = json.loads(status.stdout)
    assert doc["vehicle"]["signed"] is True and doc["mode"] == "HOLD"
    stranger = gcs_cli(tools, tmp_path, cli_port, "arm", timeout_s=60.0)  # no key: refused
    assert stranger.returncode == 1 and "Traceback" not in stranger.stderr
    assert mode_of(gcs) == (HOLD, False)


def test_the_signing_timestamp_persists_across_a_restart(
    vehicle: Callable[..., tuple[Any, Gcs]], tmp_path: Path
) -> None:
    state = tmp_path / "state" / "spherepilot" / "signing-timestamp"
    state.parent.mkdir(parents=True)
    future = int((time.time() - 1_420_070_400) * 100_000) + 3600 * 100_000  # clock went back
    state.write_text(f"{future}\n")
    robot, gcs = vehicle()
    stamps = [signing_stamp(m) for m in gcs.collect(["HEARTBEAT", "ATTITUDE"], 1.0)]
    assert stamps and all(s is not None and s >= future for s in stamps)
    last = max(s for s in stamps if s is not None)
    assert robot.stop() == 0
    saved = int(state.read_text())
    assert saved >= last
    gcs.close()
    _robot2, gcs2 = vehicle()
    msgs = gcs2.collect(["HEARTBEAT", "ATTITUDE"], 0.5)
    first_again = signing_stamp(msgs[0]) if msgs else None
    assert first_again is not None and first_again >= saved >= last


def test_with_unsigned_reads_allowed_a_keyless_gcs_watches_but_cannot_arm(
    vehicle: Callable[..., tuple[Any, Gcs]],
) -> None:
    robot, gcs = vehicle("--signing-allow-unsigned-read")
    assert gcs.recv("ATTITUDE", 3.0) is not None  # telemetry, signed, read without the key
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                       200_000) == ACCEPTED
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    assert gcs.recv("AUTOPILOT_VERSION", 3.0) is not None
    assert gcs.param("FAI_K1", key=None) is not None  # parameter reads too
    assert gcs.command(ARM, 1, 21196) == DENIED  # even forced
    assert gcs.command(SET_MODE, 1, GUIDED) == DENIED
    assert mode_of(gcs) == (HOLD, False)
    assert gcs.signing_counts()["SIG_UNSIGN"] == 2.0
    assert robot.proc.poll() is None


def absurd_messages(rng: random.Random) -> list[Any]:
    """CRC-valid messages with absurd fields: NaN, infinities, huge values, unknown
    commands, modes and parameter names, impossible mission counts."""
    nan, inf = float("nan"), float("inf")
    absurd = [nan, inf, -inf, 1e38, -1e38, 3.4e38, 1e-45, -0.0, 0.0, 1.0]
    a = rng.choice
    return [
        M.MAVLink_command_long_message(1, 1, a([ARM, SET_MODE, CHANGE_SPEED, 300, 511, 512,
                                                rng.randrange(65536)]), 0,
                                       a(absurd), a(absurd), a(absurd), 0, 0, 0, a(absurd)),
        M.MAVLink_command_int_message(1, 1, 0, a([SET_MODE, CHANGE_SPEED, 31000]), 0, 0,
                                      a(absurd), a(absurd), 0, 0, rng.randrange(-2**31, 2**31),
                                      0, a(absurd)),
        M.MAVLink_set_mode_message(1, rng.randrange(256), rng.randrange(2**32)),
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, rng.randrange(256), rng.randrange(65536), a(absurd), a(absurd),
            a(absurd), a(absurd), a(absurd), a(absurd), 0, 0, 0, a(absurd), a(absurd)),
        M.MAVLink_param_set_message(1, 1, a([b"FAI_K1", b"CTL_TYPE", b"SPD_MAX", b"NOPE",
                                             bytes(rng.randrange(1, 256) for _ in range(16))]),
                                    a(absurd), rng.randrange(256)),
        M.MAVLink_mission_count_message(1, 1, rng.randrange(65536), rng.randrange(256)),
        M.MAVLink_mission_item_int_message(1, 1, rng.randrange(65536), 0, 178, 0, 0,
                                           a(absurd), a(absurd), a(absurd), a(absurd), 0, 0,
                                           a(absurd)),
        M.MAVLink_heartbeat_message(rng.randrange(256), rng.randrange(256), 255, 2**32 - 1,
                                    rng.randrange(256), 3),
    ]


def refusable_signed(rng: random.Random) -> Any:
    """A correctly signed message whose VALUES the vehicle must refuse (it may not arm,
    change mode, speed or a parameter): the checks behind the signature."""
    nan, inf = float("nan"), float("inf")
    huge = [nan, inf, -inf, 1e38, -1e38]
    a = rng.choice
    return a([
        M.MAVLink_command_long_message(1, 1, ARM, 0, a([*huge, 2.0, -1.0]), 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, SET_MODE, 0, a([nan, 1.0]),
                                       a([*huge, 99.0, 2.0**32 + 5]), 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, CHANGE_SPEED, 0, 1, a([*huge, 50.0]), -1, 0, 0,
                                       0, 0),
        M.MAVLink_command_int_message(1, 1, 0, rng.randrange(31000, 32000), 0, 0, 0, 0, 0, 0,
                                      0, 0, 0),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0xDC7, 0, 0, 0, a(huge),
                                                        0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_param_set_message(1, 1, a([b"FAI_K1", b"CTL_TYPE", b"SPD_MAX"]), a(huge),
                                    M.MAV_PARAM_TYPE_REAL32),
    ])


def hostile_datagrams(gcs: Gcs, rng: random.Random, n: int) -> list[bytes]:
    """Random bytes, mutated valid packets (bit flips, truncation, splices), CRC-valid absurd
    packets unsigned or signed with another key, refusable values signed with the key, and
    replays of those."""
    out: list[bytes] = []
    replays: list[bytes] = []
    while len(out) < n:
        kind = len(out) % 8
        if kind == 0:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400))))
            continue
        key: bytes | None = KEY
        if kind == 7:
            msg = refusable_signed(rng)
        else:
            msg, key = rng.choice(absurd_messages(rng)), rng.choice([None, OTHER])
        try:
            data = bytearray(gcs.pack(msg, key))
        except Exception:  # a value pymavlink cannot pack (struct.error): not a datagram
            continue
        if key is KEY:
            replays.append(bytes(data))
        if kind in (1, 2):  # bit flips
            for _ in range(rng.randrange(1, 6)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif kind == 3:
            data = data[: rng.randrange(1, len(data))]
        elif kind == 4 and out:
            data = data[: rng.randrange(len(data))] + bytearray(rng.choice(out))
        elif kind == 5 and replays:
            data = bytearray(rng.choice(replays))
        out.append(bytes(data))
    return out


def test_2000_hostile_datagrams_do_not_stop_the_heartbeat_or_the_signed_link(
    vehicle: Callable[..., tuple[Any, Gcs]],
) -> None:
    robot, gcs = vehicle()
    target = next(iter(gcs.conn.clients))  # where the vehicle sends from
    before = gcs.param("FAI_K1")
    rng = random.Random(2024)
    datagrams = hostile_datagrams(gcs, rng, 2000)
    assert len(datagrams) == 2000
    beats = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for i, data in enumerate(datagrams):
            raw.sendto(data, target)
            if i % 25 == 24:  # 80 bursts over ~3.5 s: the vehicle must keep beating
                time.sleep(0.04)
                while (m := gcs.conn.recv_match(blocking=False)) is not None:
                    beats += m.get_type() == "HEARTBEAT"
    # then the heartbeat went on, the robot is disarmed in HOLD, parameters are unchanged
    assert beats >= 2
    assert gcs.heartbeat(5.0) is not None
    assert mode_of(gcs) == (HOLD, False)
    assert gcs.param("FAI_K1") == before
    counts = gcs.signing_counts()
    assert min(counts["SIG_UNSIGN"], counts["SIG_BADSIG"], counts["SIG_REPLAY"]) >= 50, counts
    # and a correctly signed command is still accepted
    assert gcs.command(SET_MODE, 1, GUIDED, key=KEY) == ACCEPTED
    assert gcs.command(SET_MODE, 1, HOLD, key=KEY) == ACCEPTED
    assert robot.proc.poll() is None
    assert "Traceback" not in robot.stderr
