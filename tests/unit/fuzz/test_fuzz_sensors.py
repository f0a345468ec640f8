"""Hostile sensor input against the REAL drivers and the REAL vehicle.

Given the CAN drive client (in-memory bus), the IMU and RTK readers (a port that never
delivers: bytes go in through the reader's own ``_on_bytes`` hook, under its lock, as the
reader thread does) and the vehicle built on them, when CAN frames of any id, length and flags
with absurd floats (NaN, infinities, 1e38), Xbus byte streams (random, mutated, bad checksums,
absurd values) and NMEA streams (random, mutated, bad checksums, absurd fields) arrive, then:
nothing raises, every frame is accounted for, stored values are finite or absent, and the
torque sent to the drive is always finite and within the drive client's limit (zero while
disarmed). The codec-level properties (round trips, decode never raises) live in
``tests/unit/protocols``; this is the layer above them. Bounded: each test takes a few seconds.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader, RtkReader
from onboard.drivers.serial_reader import SerialReader
from onboard.estimation import PlanarEstimator
from onboard.estimation.params import estimator_params_from_store
from onboard.protocols import nmea, xbus
from onboard.protocols import odrive_can as oc
from onboard.protocols.errors import EncodeError
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.support.errors import CommandError
from onboard.vehicle import Devices, Vehicle

FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
ABSURD = [math.nan, math.inf, -math.inf, 1e38, -1e38, 3.4e38, 1e-45, -0.0, 0.0, 1.0, 25.0]
absurd_f32 = st.one_of(st.sampled_from(ABSURD), st.floats(width=32))
LIMIT_NM = 8.0
TORQUE_CMD = int(oc.CmdId.SET_INPUT_TORQUE)
ORIGIN = (47.397742, 8.545594)  # VehicleConfig's default origin


class MemoryBus(can.BusABC):
    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        self.channel_info = "memory"
        super().__init__(channel="memory")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class SilentPort:
    """A serial port with nothing to read (the test feeds the reader directly)."""

    in_waiting = 0

    def read(self, size: int = 1) -> bytes:
        time.sleep(0.01)
        return b""

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        pass


class Clock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


def feed(reader: SerialReader, data: bytes, now_s: float) -> None:
    """What the reader thread does with bytes it read."""
    with reader._lock:
        reader._on_bytes(data, now_s)


def torques(bus: MemoryBus) -> list[float]:
    return [struct.unpack_from("<f", bytes(m.data))[0] for m in bus.sent
            if not m.is_remote_frame and m.arbitration_id & 0x1F == TORQUE_CMD]


def frame(arb: int, data: bytes, **flags: Any) -> can.Message:
    return can.Message(arbitration_id=arb, data=data, timestamp=0.0, **flags)


# --- CAN -------------------------------------------------------------------------------------
def f32_pair(a: float, b: float) -> bytes:
    return struct.pack("<ff", a, b)


@st.composite
def can_frames(draw: st.DrawFn) -> can.Message:
    """Any classic, extended, remote, error or FD frame; drive answers with absurd floats."""
    kind = draw(st.sampled_from(["random", "random", "answer", "answer", "flags"]))
    node = draw(st.sampled_from([0, 1, 2, 63]))
    if kind == "answer":
        cmd = draw(st.sampled_from([oc.CmdId.GET_ENCODER_ESTIMATES,
                                    oc.CmdId.GET_BUS_VOLTAGE_CURRENT, oc.CmdId.HEARTBEAT]))
        if cmd == oc.CmdId.HEARTBEAT:
            data = struct.pack("<IBBBB", draw(st.integers(0, 2**32 - 1)),
                               draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                               draw(st.integers(0, 255)), 0)
        else:
            data = f32_pair(draw(absurd_f32), draw(absurd_f32))
        data = data[: draw(st.integers(0, 8))] if draw(st.booleans()) else data
        return frame(node << 5 | int(cmd), data, is_extended_id=False)
    if kind == "flags":
        flag = draw(st.sampled_from(["is_extended_id", "is_remote_frame", "is_error_frame",
                                     "is_fd"]))
        size = 64 if flag == "is_fd" else 8
        return frame(draw(st.integers(0, 0x1FFFFFFF if flag == "is_extended_id" else 0x7FF)),
                     draw(st.binary(max_size=size)), **{flag: True})
    return frame(draw(st.integers(0, 0x7FF)), draw(st.binary(max_size=8)),
                 is_extended_id=False)


@FUZZ
@given(st.lists(can_frames(), max_size=40))
def test_any_can_frames_are_counted_and_never_store_a_non_finite_value(
    frames: list[can.Message],
) -> None:
    bus = MemoryBus()
    client = CanDriveClient(bus, DriveClientConfig((0, 1)))
    try:
        for msg in frames:
            client.on_message_received(msg)
        s = client.bus_stats()
        nodes = client.snapshots()
        applied = sum(n.encoder_frames + n.heartbeat_frames + n.bus_frames
                      for n in nodes.values())
        assert s.frames == len(frames)
        assert s.frames == (s.error_frames + s.unknown_frames + s.malformed_frames
                            + s.ignored_frames + applied)
        for snap in nodes.values():
            for value in (snap.pos_turns, snap.vel_turns_s, snap.bus_voltage_v,
                          snap.bus_current_a):
                assert value is None or math.isfinite(value)
    finally:
        client.close()
        bus.shutdown()


@FUZZ
@given(st.lists(st.one_of(absurd_f32, st.floats(), st.integers(-10**40, 10**40),
                          st.sampled_from([None, "1.0", "nan", b"\x00", [], True])),
                max_size=20))
def test_torque_commands_never_leave_the_limits(values: list[Any]) -> None:
    bus = MemoryBus()
    client = CanDriveClient(bus, DriveClientConfig((0, 1), torque_limit_nm=LIMIT_NM))
    try:
        refused = 0
        for value in values:
            try:
                client.set_input_torque(0, value)
            except CommandError:
                refused += 1
        sent = torques(bus)
        assert len(sent) + refused == len(values)
        assert all(math.isfinite(t) and abs(t) <= LIMIT_NM for t in sent)
    finally:
        client.close()
        bus.shutdown()


# --- IMU (Xbus) ------------------------------------------------------------------------------
quaternions = st.builds(xbus.Quaternion, absurd_f32, absurd_f32, absurd_f32, absurd_f32)
eulers = st.builds(xbus.EulerAngles, absurd_f32, absurd_f32, absurd_f32)
vectors = st.builds(xbus.Vector3, absurd_f32, absurd_f32, absurd_f32)
samples = st.builds(
    xbus.ImuSample, st.none() | st.integers(0, 65535), st.none() | st.integers(0, 2**32 - 1),
    st.none() | quaternions, st.none() | eulers, st.none() | vectors, st.none() | vectors,
    st.none() | st.integers(0, 2**32 - 1))


def encodable(encode: Callable[[Any], bytes], value: Any) -> bytes:
    try:
        return encode(value)
    except EncodeError:
        return b""


@st.composite
def mutations(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` unchanged, with bit flips, truncated, or cut short and followed by noise."""
    if not data:
        return data
    out = bytearray(data)
    kind = draw(st.sampled_from(["keep", "flip", "truncate", "splice", "checksum"]))
    if kind == "flip":
        for _ in range(draw(st.integers(1, 4))):
            out[draw(st.integers(0, len(out) - 1))] ^= 1 << draw(st.integers(0, 7))
    elif kind == "truncate":
        out = out[: draw(st.integers(0, len(out) - 1))]
    elif kind == "splice":
        out = out[: draw(st.integers(0, len(out)))] + draw(st.binary(max_size=40))
    elif kind == "checksum":  # Xbus: the last byte; NMEA: the hex digit before CR LF
        out[-3 if data.endswith(b"\r\n") and len(data) >= 3 else -1] ^= 0x01
    return bytes(out)


@st.composite
def xbus_chunks(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["frame", "frame", "random", "header"]))
    if kind == "random":
        return draw(st.binary(max_size=300))
    if kind == "header":  # preambles, bogus lengths, extended lengths out of range
        return bytes([0xFA, 0xFF, draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                      draw(st.integers(0, 255)), draw(st.integers(0, 255))])
    return draw(mutations(encodable(xbus.encode_mtdata2, draw(samples))))


def assert_finite_sample(sample: xbus.ImuSample) -> None:
    for part in (sample.quaternion, sample.euler, sample.acceleration_m_s2,
                 sample.rate_of_turn_rad_s):
        if part is not None:
            assert all(math.isfinite(v) for v in vars_of(part))


def vars_of(obj: Any) -> list[float]:
    return [getattr(obj, name) for name in obj.__slots__]


MARKER = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=4242, euler=xbus.EulerAngles(
    0.0, 0.25, 0.0)))
PADDING = bytes(xbus.MAX_PAYLOAD + 8)  # completes any pending (false) frame: zeros never start one


@FUZZ
@given(st.lists(xbus_chunks(), max_size=12))
def test_xbus_streams_never_raise_keep_only_finite_samples_and_recover(
    chunks: list[bytes],
) -> None:
    reader = ImuReader(SilentPort())
    for i, chunk in enumerate(chunks):
        feed(reader, chunk, float(i))
        snap = reader.snapshot()
        if snap.latest is not None:
            assert_finite_sample(snap.latest.sample)
    before = reader.snapshot()
    feed(reader, PADDING + MARKER + PADDING, 99.0)  # then a good frame after any garbage
    snap = reader.snapshot()
    assert snap.latest is not None and snap.latest.sample.packet_counter == 4242
    assert snap.samples >= before.samples + 1  # (+ a valid frame the garbage left pending)


def test_a_bad_checksum_is_counted_and_the_next_frame_still_decodes() -> None:
    reader = ImuReader(SilentPort())
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=7,
                                              euler=xbus.EulerAngles(0.0, 0.1, 0.0)))
    bad = good[:-1] + bytes([good[-1] ^ 0x55])
    feed(reader, bad + good[:5], 0.0)
    feed(reader, good[5:], 0.1)
    snap = reader.snapshot()
    assert snap.checksum_errors == 1 and snap.samples == 1
    assert snap.latest is not None and snap.latest.sample.packet_counter == 7


def test_the_reader_thread_survives_a_megabyte_of_hostile_bytes() -> None:
    import random

    rng = random.Random(5)
    good = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=1, quaternion=xbus.Quaternion(
        1.0, 0.0, 0.0, 0.0)))
    chunks = [bytes(rng.randrange(256) for _ in range(4096)) + good for _ in range(256)]

    class Hostile(SilentPort):
        def __init__(self) -> None:
            self.left = list(chunks)
            self.lock = threading.Lock()

        @property
        def in_waiting(self) -> int:  # type: ignore[override]
            with self.lock:
                return len(self.left[0]) if self.left else 0

        def read(self, size: int = 1) -> bytes:
            with self.lock:
                if not self.left:
                    time.sleep(0.01)
                    return b""
                return self.left.pop(0)

    with ImuReader(Hostile()) as reader:
        deadline = time.monotonic() + 20.0
        while reader.snapshot().bytes_received < sum(map(len, chunks)):
            assert time.monotonic() < deadline, "the reader stopped reading"
            time.sleep(0.02)
        assert reader._thread is not None and reader._thread.is_alive()
        snap = reader.snapshot()
    assert snap.samples >= 240 and snap.read_errors == 0 and snap.garbage_bytes > 900_000


# --- RTK (NMEA) ------------------------------------------------------------------------------
def sentence(body: str) -> bytes:
    raw = body.encode("ascii", errors="replace")
    return b"$%s*%02X\r\n" % (raw, nmea.checksum(raw))


NUMBERS = st.sampled_from(["", "0", "1", "-1", "nan", "NaN", "inf", "-inf", "1e38", "-1e38",
                           "9999999999999999999999", "0.7", "488.0", "12.5", "1e", ".", "--1",
                           "99", "4", "5", "x"])


@st.composite
def nmea_lines(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["gga", "vtg", "gst", "random", "overlong", "talker"]))
    n = draw
    if kind == "gga":
        lat = n(st.sampled_from(["4723.8645", "9123.0000", "4799.9999", "", "nan", "1e38"]))
        lon = n(st.sampled_from(["00832.7356", "18100.0000", "", "inf", "-00832.7"]))
        body = (f"GPGGA,{n(st.sampled_from(['120000.00', '250000.00', '', 'nan']))},{lat},"
                f"{n(st.sampled_from(['N', 'S', 'X', '']))},{lon},"
                f"{n(st.sampled_from(['E', 'W', '']))},{n(NUMBERS)},{n(NUMBERS)},{n(NUMBERS)},"
                f"{n(NUMBERS)},M,{n(NUMBERS)},M,{n(NUMBERS)},{n(NUMBERS)}")
        line = sentence(body)
    elif kind == "vtg":
        line = sentence(f"GPVTG,{n(NUMBERS)},T,{n(NUMBERS)},M,{n(NUMBERS)},N,{n(NUMBERS)},K,"
                        f"{n(st.sampled_from(['A', 'D', 'N', 'Z', '']))}")
    elif kind == "gst":
        line = sentence("GPGST," + ",".join(n(NUMBERS) for _ in range(8)))
    elif kind == "random":
        line = n(st.binary(max_size=120))
    elif kind == "overlong":
        line = b"$GPGGA," + b"1" * n(st.integers(80, 3000)) + b"\r\n"
    else:
        line = sentence(n(st.sampled_from(["XXGGA,", "gpgga,", "GP", "", "GPRMC,1,2,3"])))
    return n(mutations(line))


def assert_finite_fix(fix: Any) -> None:
    for name in ("lat_deg", "lon_deg", "altitude_msl_m", "hdop", "speed_m_s", "lat_sigma_m",
                 "lon_sigma_m", "alt_sigma_m", "course_true_rad", "utc_time_s"):
        value = getattr(fix, name)
        assert value is None or math.isfinite(value), name
    if fix.lat_deg is not None:
        assert abs(fix.lat_deg) <= 90.0 and abs(fix.lon_deg) <= 180.0


GOOD_GGA = nmea.encode(nmea.Gga(43200.0, *ORIGIN, nmea.FixQuality(4), 14, 0.7, 488.0, 47.4))


@FUZZ
@given(st.lists(nmea_lines(), max_size=15), st.integers(1, 64))
def test_nmea_streams_never_raise_keep_only_sane_fixes_and_recover(lines: list[bytes],
                                                                   chunk: int) -> None:
    reader = RtkReader(SilentPort())
    stream = b"".join(lines)
    for i in range(0, len(stream), chunk):  # any split across reads
        feed(reader, stream[i:i + chunk], float(i))
        assert_finite_fix(reader.snapshot().fix)
    snap = reader.snapshot()
    assert snap.sentences + snap.checksum_errors + snap.malformed + snap.unsupported <= (
        stream.count(b"\n"))
    feed(reader, b"\r\n" + GOOD_GGA, 1e6)  # a good sentence after any garbage is read
    fix = reader.snapshot().fix
    assert fix.gga is not None and fix.gga_rx_time_s == 1e6 and fix.fix_quality == 4


# --- the vehicle on hostile sensors ----------------------------------------------------------
class Rig:
    """The real vehicle on the real drivers, in memory; ``step`` runs ticks with good sensor
    data (a robot at rest at the origin, RTK fixed)."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.bus = MemoryBus()
        self.store = all_params()
        self.drives = CanDriveClient(self.bus, DriveClientConfig.for_rate((0, 1), 500.0),
                                     time_fn=self.clock)
        self.imu = ImuReader(SilentPort(), time_fn=self.clock)
        self.rtk = RtkReader(SilentPort(), time_fn=self.clock)
        self.texts: list[str] = []
        self.vehicle = Vehicle(
            VehicleConfig(params_path=None, log_dir=None),
            Devices(self.drives, self.imu, self.rtk, (0, 1)),
            PlanarEstimator(estimator_params_from_store(self.store, encoder_sign=1.0)),
            self.store, rate_hz=500.0, statustext=lambda _s, text: self.texts.append(text),
            wall_fn=self.clock)
        self.ticks = 0

    def close(self) -> None:
        self.drives.close()
        self.bus.shutdown()

    def can(self, msg: oc.Message, node: int = 0) -> None:
        arb, data = oc.encode(msg, node)
        self.drives.on_message_received(frame(arb, data, is_extended_id=False))

    def step(self, ticks: int) -> None:
        for _ in range(ticks):
            self.ticks += 1
            self.clock.t_s += 0.002
            for node in (0, 1):
                self.can(oc.GetEncoderEstimates(0.0, 0.0), node)
                if self.ticks % 50 == 1:
                    state = (oc.AxisState.CLOSED_LOOP_CONTROL if self.vehicle.armed
                             else oc.AxisState.IDLE)
                    self.can(oc.Heartbeat(0, state, 0, False), node)
            if self.ticks % 5 == 1:
                feed(self.imu, xbus.encode_mtdata2(xbus.ImuSample(
                    packet_counter=self.ticks % 65536, sample_time_us=self.ticks * 2000,
                    quaternion=xbus.Quaternion(1.0, 0.0, 0.0, 0.0),
                    euler=xbus.EulerAngles(0.0, 0.0, 0.0),
                    acceleration_m_s2=xbus.Vector3(0.0, 0.0, 9.81),
                    rate_of_turn_rad_s=xbus.Vector3(0.0, 0.0, 0.0))), self.clock.t_s)
            if self.ticks % 25 == 1:
                feed(self.rtk, self.good_rtk(), self.clock.t_s)
            self.vehicle.tick(self.vehicle.time_s() + 0.002)

    def good_rtk(self) -> bytes:
        t = self.clock.t_s % 86400.0
        return (nmea.encode(nmea.Gga(t, *ORIGIN, nmea.FixQuality(4), 14, 0.7, 488.0, 47.4))
                + nmea.encode(nmea.Vtg(0.0, 0.0))
                + nmea.encode(nmea.Gst(t, 0.01, 0.01, 0.01, 0.0, 0.01, 0.01, 0.02)))


encoder_answers = st.builds(oc.GetEncoderEstimates, absurd_f32, absurd_f32)
heartbeats = st.builds(oc.Heartbeat, st.integers(0, 2**32 - 1), st.sampled_from(
    list(oc.AxisState)), st.integers(0, 255), st.booleans())
bus_answers = st.builds(oc.GetBusVoltageCurrent, absurd_f32, absurd_f32)
events = st.one_of(
    st.tuples(st.just("can"), st.sampled_from([0, 1]), st.one_of(encoder_answers, heartbeats,
                                                                  bus_answers)),
    st.tuples(st.just("can_raw"), can_frames()),
    st.tuples(st.just("imu"), xbus_chunks()),
    st.tuples(st.just("rtk"), nmea_lines()),
    st.tuples(st.just("ticks"), st.integers(1, 25)),
)


@pytest.mark.parametrize("armed", [True, False])
def test_the_vehicle_on_hostile_sensors_never_raises_and_bounds_its_torque(armed: bool) -> None:
    @settings(FUZZ, max_examples=60)
    @given(st.lists(events, max_size=30))
    def check(script: list[tuple[Any, ...]]) -> None:
        rig = Rig()
        try:
            rig.step(60)  # the estimator is ready after a few RTK epochs
            if armed:
                assert rig.vehicle.arm(True).result == 0, rig.texts[-3:]
                assert rig.vehicle.set_mode(15).result == 0
                assert rig.vehicle.velocity_setpoint(2.0).result == 0
            for event in script:
                if event[0] == "can":
                    try:
                        rig.can(event[2], event[1])
                    except EncodeError:  # a value the frame cannot hold: not a frame
                        continue
                elif event[0] == "can_raw":
                    rig.drives.on_message_received(event[1])
                elif event[0] == "imu":
                    feed(rig.imu, event[1], rig.clock.t_s)
                elif event[0] == "rtk":
                    feed(rig.rtk, event[1], rig.clock.t_s)
                else:
                    rig.step(event[1])
            rig.step(5)
            sent = torques(rig.bus)
            assert all(math.isfinite(t) and abs(t) <= LIMIT_NM for t in sent)
            if not armed:
                assert not rig.vehicle.armed and all(t == 0.0 for t in sent)
                assert rig.vehicle.mode.number == 4
        finally:
            rig.close()

    check()
