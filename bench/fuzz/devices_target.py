"""The drivers on hostile input: CanDriveClient (frames in, torque commands out), ImuReader
(Xbus bytes) and RtkReader (NMEA bytes). Bytes reach a reader through its ``_on_bytes`` hook
under its lock, as its thread does; the port delivers nothing."""

from __future__ import annotations

import math
import random
from typing import Any

from bench.fuzz.gen import absurd_float
from bench.fuzz.harness import LIMIT_NM, MemoryBus, SilentPort, Tally
from bench.fuzz.streams import can_frame, nmea_line, xbus_chunk
from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader, RtkReader
from onboard.drivers.serial_reader import SerialReader
from onboard.protocols import nmea, xbus
from onboard.support.errors import CommandError

RECOVERY_EVERY = 100  # a good frame / sentence after the garbage must still decode
MARKER = xbus.encode_mtdata2(xbus.ImuSample(packet_counter=4242,
                                            euler=xbus.EulerAngles(0.0, 0.25, 0.0)))
PADDING = bytes(xbus.MAX_PAYLOAD + 8)  # completes any pending (false) frame
GOOD_GGA = nmea.encode(nmea.Gga(43200.0, 47.397742, 8.545594, nmea.FixQuality(4), 14, 0.7,
                                488.0, 47.4))
ODD_TORQUES: tuple[Any, ...] = (None, "1.0", "nan", b"\x00", [], True, 10**40, -(10**40),
                                2**63, 1e308, -1e308)


def _feed(reader: SerialReader, data: bytes, now_s: float) -> None:
    with reader._lock:
        reader._on_bytes(data, now_s)


def _finite(obj: Any, names: tuple[str, ...]) -> bool:
    return all(v is None or math.isfinite(v) for v in (getattr(obj, n) for n in names))


def run_can(tally: Tally, budget: int, rng: random.Random) -> None:
    """Every frame in exactly one counter; no non-finite value stored."""
    bus = MemoryBus()
    client = CanDriveClient(bus, DriveClientConfig((0, 1)))
    names = ("pos_turns", "vel_turns_s", "bus_voltage_v", "bus_current_a")
    try:
        for _ in range(budget):
            tally.inputs += 1
            try:
                client.on_message_received(can_frame(rng))
                s = client.bus_stats()
                nodes = client.snapshots().values()
            except Exception as exc:  # noqa: BLE001
                tally.crash(exc)
                continue
            applied = sum(n.encoder_frames + n.heartbeat_frames + n.bus_frames for n in nodes)
            if s.frames != tally.inputs or s.frames != (
                    s.error_frames + s.unknown_frames + s.malformed_frames + s.ignored_frames
                    + applied):
                tally.violation(f"frame accounting off after {tally.inputs} frames: {s}")
            if not all(_finite(n, names) for n in nodes):
                tally.violation("a non-finite drive value was stored")
    finally:
        client.close()
        bus.shutdown()


def run_torque(tally: Tally, budget: int, rng: random.Random) -> None:
    """Set_Input_Torque with any value: CommandError, or one finite frame within the limit."""
    bus = MemoryBus()
    client = CanDriveClient(bus, DriveClientConfig((0, 1), torque_limit_nm=LIMIT_NM))
    try:
        for _ in range(budget):
            tally.inputs += 1
            value: Any = absurd_float(rng) * rng.choice((1.0, 1.0, 3.0, 1e3))
            if rng.random() < 0.2:
                value = rng.choice(ODD_TORQUES)
            try:
                client.set_input_torque(rng.choice((0, 1)), value)
            except CommandError:
                tally.refusals += 1
                continue
            except Exception as exc:  # noqa: BLE001
                tally.crash(exc)
                continue
            sent = bus.take_torques_nm()
            if len(sent) != 1:
                tally.violation(f"{len(sent)} frames for one torque command {value!r}")
            tally.torques(sent)
    finally:
        client.close()
        bus.shutdown()


def run_imu(tally: Tally, budget: int, rng: random.Random) -> None:
    """Xbus chunks: only finite samples kept; a good frame after the garbage decodes."""
    reader = ImuReader(SilentPort())  # type: ignore[arg-type]
    for i in range(budget):
        tally.inputs += 1
        try:
            _feed(reader, xbus_chunk(rng), float(i))
            latest = reader.snapshot().latest
            if i % RECOVERY_EVERY == RECOVERY_EVERY - 1:
                _feed(reader, PADDING + MARKER + PADDING, float(i))
                marker = reader.snapshot().latest
                if marker is None or marker.sample.packet_counter != 4242:
                    tally.violation(f"no recovery after chunk {i}")
        except Exception as exc:  # noqa: BLE001
            tally.crash(exc)
            continue
        if latest is not None:
            s = latest.sample
            parts = (s.quaternion, s.euler, s.acceleration_m_s2, s.rate_of_turn_rad_s)
            if not all(p is None or _finite(p, p.__slots__) for p in parts):
                tally.violation("a non-finite IMU sample was kept")


FIX_NAMES = ("lat_deg", "lon_deg", "altitude_msl_m", "hdop", "speed_m_s", "lat_sigma_m",
             "lon_sigma_m", "alt_sigma_m", "course_true_rad", "utc_time_s")


def run_rtk(tally: Tally, budget: int, rng: random.Random) -> None:
    """NMEA lines split at random: every fix finite and in range; a good GGA then decodes."""
    reader = RtkReader(SilentPort())  # type: ignore[arg-type]
    for i in range(budget):
        tally.inputs += 1
        line = nmea_line(rng)
        step = rng.randint(1, 64)
        try:
            for k in range(0, len(line), step):
                _feed(reader, line[k:k + step], float(i))
            fix = reader.snapshot().fix
            if i % RECOVERY_EVERY == RECOVERY_EVERY - 1:
                _feed(reader, b"\r\n" + GOOD_GGA, 1e6 + i)
                good = reader.snapshot().fix
                if good.gga is None or good.gga_rx_time_s != 1e6 + i or good.fix_quality != 4:
                    tally.violation(f"no recovery after line {i}")
        except Exception as exc:  # noqa: BLE001
            tally.crash(exc)
            continue
        lat, lon = fix.lat_deg, fix.lon_deg
        if not _finite(fix, FIX_NAMES) or (lat is not None and not (
                abs(lat) <= 90.0 and lon is not None and abs(lon) <= 180.0)):
            tally.violation(f"an absurd fix was kept: {fix}")
