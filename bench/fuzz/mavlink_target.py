"""MAVLink datagrams to the onboard endpoint in front of a real Vehicle (drive client on an
in-memory bus). Expected after every datagram and tick: disarmed, HOLD, only 0 N m sent, no
handler or scheduler error; every parameter finite and in range (checked every 200 inputs)."""

from __future__ import annotations

import hashlib
import math
import random
import socket
import struct
import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from bench.fuzz.gen import absurd_float, int_in, mutate, random_bytes
from bench.fuzz.harness import MemoryBus, Tally
from onboard.drivers import CanDriveClient, DriveClientConfig
from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.mavlink import MavlinkEndpoint
from onboard.mavlink.signing import SigningConfig, wall_ticks
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle

M = mavlink2
KEY = hashlib.sha256(b"fuzz key").digest()
OTHER = hashlib.sha256(b"another key").digest()
HOLD, FORCE = 4, 21196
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
NAMES = (b"FAI_K1", b"CTL_TYPE", b"SPD_MAX", b"FS_GCS_ENABLE", b"FS_DEV_EXIT", b"LOOP_RATE_HZ",
         b"NOPE", b"", b"\xff" * 16, b"A" * 16)
COMMANDS = (400, 176, 178, 300, 511, 512, 520, 0, 65535)


def _int_range(ftype: str) -> tuple[int, int]:
    bits = int("".join(c for c in ftype if c.isdigit()))
    if ftype.startswith("u"):
        return 0, (1 << bits) - 1
    return -(1 << (bits - 1)), (1 << (bits - 1)) - 1


def _value(rng: random.Random, name: str, ftype: str) -> Any:
    if name == "target_system":
        return rng.choice((1, 1, 1, 0, 2, 255))
    if name == "target_component":
        return rng.choice((1, 1, 0, 190, 250))
    if name == "command" and rng.random() < 0.7:
        return rng.choice(COMMANDS)
    if ftype in ("float", "double"):
        return absurd_float(rng)
    return int_in(rng, *_int_range(ftype))


def absurd_message(rng: random.Random) -> Any:
    """A handled message, every field drawn; never a legitimate way out of disarmed HOLD."""
    cls = rng.choice(HANDLED)
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values: dict[str, Any] = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if ftype == "char":
            values[name] = rng.choice(NAMES) if rng.random() < 0.6 else rng.randbytes(
                rng.randint(0, n or 1))
        elif n:
            values[name] = [_value(rng, name, ftype) for _ in range(n)]
        else:
            values[name] = _value(rng, name, ftype)
    msg = cls(**values)
    if cls in (M.MAVLink_command_long_message, M.MAVLink_command_int_message):
        if msg.command == 400 and msg.param2 == FORCE:
            msg.param2 = 0.0
        if msg.command == 176 and msg.param2 in (10.0, 15.0):
            msg.param2 = 99.0
    if cls is M.MAVLink_set_mode_message and msg.custom_mode in (10, 15):
        msg.custom_mode = 99
    return msg


def packer(key: bytes | None) -> Any:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = wall_ticks(time.time())
    return mav


def pack(mav: Any, msg: Any) -> bytes | None:
    try:
        return bytes(msg.pack(mav))
    except (struct.error, OverflowError, TypeError, ValueError):
        return None


class EndpointRig:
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
        self.endpoint = MavlinkEndpoint(self.vehicle, self.store,
                                        [f"udpout:127.0.0.1:{self.sink.getsockname()[1]}"],
                                        signing_key=signing, mission_timeout_s=0.05,
                                        mission_retries=1)
        self.vehicle._statustext = self.endpoint.push_statustext
        self.endpoint.start()
        self.link = self.endpoint.links[0]
        self.t_s = 0.0

    def close(self) -> None:
        self.endpoint.stop()
        self.drives.close()
        self.bus.shutdown()
        self.sink.close()

    def feed(self, data: bytes) -> None:
        self.endpoint.receive(self.link, data)
        self.t_s += 0.002
        self.vehicle.tick(self.t_s)

    def unsafe(self, params_too: bool) -> str | None:
        """What is unsafe now (None: nothing)."""
        if self.vehicle.armed or self.vehicle.mode.number != HOLD:
            return f"armed {self.vehicle.armed}, mode {self.vehicle.mode.number}"
        stats = self.endpoint.stats()
        if stats["handler_errors"] or stats["scheduler_errors"]:
            return f"endpoint errors {stats['handler_errors']}, {stats['scheduler_errors']}"
        if params_too:
            for param, value in self.store.items():
                if not (math.isfinite(value) and param.min <= value <= param.max):
                    return f"parameter {param.name} = {value!r}"
        return None


def datagram(rng: random.Random, mavs: dict[str, Any], signed: bool) -> list[bytes]:
    """One input: 1 datagram (2 for a replay)."""
    kind = rng.randrange(4)
    if kind == 0:
        return [random_bytes(rng)]
    how = rng.choice(("unsigned", "other", "good", "replay")) if signed else "unsigned"
    frame = pack(mavs[how], absurd_message(rng))
    if frame is None:
        return [random_bytes(rng, 40)]
    if kind == 1:
        frame = mutate(rng, frame)
    return [frame, frame] if how == "replay" else [frame]


def run(tally: Tally, budget: int, rng: random.Random) -> None:
    """``budget`` inputs: half to an endpoint without a key, half to one with a key."""
    for signed, share in ((False, budget // 2), (True, budget - budget // 2)):
        rig = EndpointRig(SigningConfig(KEY) if signed else None)
        mavs = {"unsigned": packer(None), "other": packer(OTHER), "good": packer(KEY),
                "replay": packer(KEY)}
        try:
            for i in range(share):
                tally.inputs += 1
                try:
                    for data in datagram(rng, mavs, signed):
                        rig.feed(data)
                except Exception as exc:  # noqa: BLE001 - the point: nothing may escape
                    tally.crash(exc)
                sent = rig.bus.take_torques_nm()
                tally.torques(sent)
                if any(t != 0.0 for t in sent):
                    tally.violation(f"disarmed vehicle sent {max(sent, key=abs)} N m")
                problem = rig.unsafe(params_too=i % 200 == 0 or i == share - 1)
                if problem is not None:
                    tally.violation(problem)
            stats = rig.endpoint.stats()
            tally.refusals += sum(stats[k] for k in ("refused_unsigned", "refused_bad_signature",
                                                     "refused_replay"))
        finally:
            rig.close()
