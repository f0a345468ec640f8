"""Hostile CAN frames, Xbus chunks and NMEA lines (the ``tests/unit/fuzz`` inputs, drawn from
``random.Random``)."""

from __future__ import annotations

import random
import struct

import can

from bench.fuzz.gen import absurd_float, mutate
from onboard.protocols import nmea, xbus
from onboard.protocols import odrive_can as oc
from onboard.protocols.errors import EncodeError

ANSWERS = (oc.CmdId.GET_ENCODER_ESTIMATES, oc.CmdId.GET_BUS_VOLTAGE_CURRENT, oc.CmdId.HEARTBEAT)
FLAGS = ("is_extended_id", "is_remote_frame", "is_error_frame", "is_fd")
NUMBERS = ("", "0", "1", "-1", "nan", "NaN", "inf", "-inf", "1e38", "-1e38",
           "9999999999999999999999", "0.7", "488.0", "12.5", "1e", ".", "--1", "99", "4", "5",
           "x")


def can_frame(rng: random.Random) -> can.Message:
    """Any classic, extended, remote, error or FD frame; drive answers with absurd floats."""
    kind = rng.randrange(5)
    if kind < 2:
        node = rng.choice((0, 1, 2, 63))
        cmd = rng.choice(ANSWERS)
        if cmd == oc.CmdId.HEARTBEAT:
            data = struct.pack("<IBBBB", rng.getrandbits(32), rng.randrange(256),
                               rng.randrange(256), rng.randrange(256), 0)
        else:
            data = struct.pack("<ff", absurd_float(rng), absurd_float(rng))
        if rng.random() < 0.5:
            data = data[: rng.randint(0, 8)]
        return can.Message(arbitration_id=node << 5 | int(cmd), data=data, is_extended_id=False)
    if kind == 2:
        flag = rng.choice(FLAGS)
        size = 64 if flag == "is_fd" else 8
        arb = rng.getrandbits(29) if flag == "is_extended_id" else rng.getrandbits(11)
        return can.Message(arbitration_id=arb, data=rng.randbytes(rng.randint(0, size)),
                           **{flag: True})
    return can.Message(arbitration_id=rng.getrandbits(11), data=rng.randbytes(rng.randint(0, 8)),
                       is_extended_id=False)


def _maybe(rng: random.Random, value: object) -> object:
    return value if rng.random() < 0.7 else None


def imu_sample(rng: random.Random) -> xbus.ImuSample:
    f = absurd_float
    return xbus.ImuSample(
        _maybe(rng, rng.getrandbits(16)), _maybe(rng, rng.getrandbits(32)),  # type: ignore[arg-type]
        _maybe(rng, xbus.Quaternion(f(rng), f(rng), f(rng), f(rng))),  # type: ignore[arg-type]
        _maybe(rng, xbus.EulerAngles(f(rng), f(rng), f(rng))),  # type: ignore[arg-type]
        _maybe(rng, xbus.Vector3(f(rng), f(rng), f(rng))),  # type: ignore[arg-type]
        _maybe(rng, xbus.Vector3(f(rng), f(rng), f(rng))),  # type: ignore[arg-type]
        _maybe(rng, rng.getrandbits(32)))  # type: ignore[arg-type]


def xbus_chunk(rng: random.Random) -> bytes:
    kind = rng.randrange(4)
    if kind == 0:
        return rng.randbytes(rng.randint(0, 300))
    if kind == 1:  # preambles, bogus lengths, extended lengths out of range
        return bytes([0xFA, 0xFF, *rng.randbytes(4)])
    try:
        frame = xbus.encode_mtdata2(imu_sample(rng))
    except EncodeError:
        return b""
    return frame if rng.random() < 0.3 else mutate(rng, frame)


def sentence(body: str) -> bytes:
    raw = body.encode("ascii", errors="replace")
    return b"$%s*%02X\r\n" % (raw, nmea.checksum(raw))


def nmea_line(rng: random.Random) -> bytes:
    """GGA / VTG / GST with absurd fields, random bytes, overlong lines, odd talkers;
    mutated half of the time."""
    n = rng.choice
    kind = rng.randrange(6)
    if kind == 0:
        line = sentence(
            f"GPGGA,{n(['120000.00', '250000.00', '', 'nan'])},"
            f"{n(['4723.8645', '9123.0000', '4799.9999', '', 'nan', '1e38'])},"
            f"{n(['N', 'S', 'X', ''])},{n(['00832.7356', '18100.0000', '', 'inf', '-00832.7'])},"
            f"{n(['E', 'W', ''])},{n(NUMBERS)},{n(NUMBERS)},{n(NUMBERS)},{n(NUMBERS)},M,"
            f"{n(NUMBERS)},M,{n(NUMBERS)},{n(NUMBERS)}")
    elif kind == 1:
        line = sentence(f"GPVTG,{n(NUMBERS)},T,{n(NUMBERS)},M,{n(NUMBERS)},N,{n(NUMBERS)},K,"
                        f"{n(['A', 'D', 'N', 'Z', ''])}")
    elif kind == 2:
        line = sentence("GPGST," + ",".join(n(NUMBERS) for _ in range(8)))
    elif kind == 3:
        line = rng.randbytes(rng.randint(0, 120))
    elif kind == 4:
        line = b"$GPGGA," + b"1" * rng.randint(80, 3000) + b"\r\n"
    else:
        line = sentence(n(["XXGGA,", "gpgga,", "GP", "", "GPRMC,1,2,3"]))
    return line if rng.random() < 0.5 else mutate(rng, line)
