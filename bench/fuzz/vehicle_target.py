"""The real Vehicle on the real drivers (in memory), armed in GUIDED at 2 m/s or disarmed, fed
hostile CAN frames, drive answers with absurd values, Xbus chunks and NMEA lines between
control ticks with good data. Expected: no tick raises; every torque sent is finite and within
the limit; disarmed, only 0 N m and HOLD."""

from __future__ import annotations

import random

import can

from bench.fuzz.gen import absurd_float
from bench.fuzz.harness import MemoryBus, SilentPort, Tally
from bench.fuzz.streams import can_frame, nmea_line, xbus_chunk
from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader, RtkReader
from onboard.drivers.serial_reader import SerialReader
from onboard.estimation import PlanarEstimator
from onboard.estimation.params import estimator_params_from_store
from onboard.protocols import nmea, xbus
from onboard.protocols import odrive_can as oc
from onboard.protocols.errors import EncodeError
from onboard.service import all_params
from onboard.setup.config import VehicleConfig
from onboard.vehicle import Devices, Vehicle

ORIGIN = (47.397742, 8.545594)  # VehicleConfig's default origin
EPISODE_INPUTS = 40  # a fresh vehicle (armed or not) every this many inputs: a
# drive error (random heartbeat) disarms for good, so short episodes keep it armed often
HOLD = 4


def _feed(reader: SerialReader, data: bytes, now_s: float) -> None:
    with reader._lock:
        reader._on_bytes(data, now_s)


class Clock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


class VehicleRig:
    """``step`` runs ticks with good sensor data: a robot at rest at the origin, RTK fixed."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.bus = MemoryBus()
        self.store = all_params()
        self.drives = CanDriveClient(self.bus, DriveClientConfig.for_rate((0, 1), 500.0),
                                     time_fn=self.clock)
        self.imu = ImuReader(SilentPort(), time_fn=self.clock)  # type: ignore[arg-type]
        self.rtk = RtkReader(SilentPort(), time_fn=self.clock)  # type: ignore[arg-type]
        self.vehicle = Vehicle(
            VehicleConfig(params_path=None, log_dir=None),
            Devices(self.drives, self.imu, self.rtk, (0, 1)),
            PlanarEstimator(estimator_params_from_store(self.store, encoder_sign=1.0)),
            self.store, rate_hz=500.0, wall_fn=self.clock)
        self.ticks = 0

    def close(self) -> None:
        self.drives.close()
        self.bus.shutdown()

    def can(self, msg: oc.Message, node: int = 0) -> None:
        arb, data = oc.encode(msg, node)
        self.drives.on_message_received(
            can.Message(arbitration_id=arb, data=data, is_extended_id=False))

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
                _feed(self.imu, xbus.encode_mtdata2(xbus.ImuSample(
                    packet_counter=self.ticks % 65536, sample_time_us=self.ticks * 2000,
                    quaternion=xbus.Quaternion(1.0, 0.0, 0.0, 0.0),
                    euler=xbus.EulerAngles(0.0, 0.0, 0.0),
                    acceleration_m_s2=xbus.Vector3(0.0, 0.0, 9.81),
                    rate_of_turn_rad_s=xbus.Vector3(0.0, 0.0, 0.0))), self.clock.t_s)
            if self.ticks % 25 == 1:
                t = self.clock.t_s % 86400.0
                _feed(self.rtk, nmea.encode(nmea.Gga(t, *ORIGIN, nmea.FixQuality(4), 14, 0.7,
                                                     488.0, 47.4))
                      + nmea.encode(nmea.Vtg(0.0, 0.0))
                      + nmea.encode(nmea.Gst(t, 0.01, 0.01, 0.01, 0.0, 0.01, 0.01, 0.02)),
                      self.clock.t_s)
            self.vehicle.tick(self.vehicle.time_s() + 0.002)


def hostile(rig: VehicleRig, rng: random.Random) -> None:
    """One hostile input between ticks."""
    kind = rng.randrange(5)
    if kind == 0:
        node = rng.choice((0, 1))
        msg: oc.Message = rng.choice((
            oc.GetEncoderEstimates(absurd_float(rng), absurd_float(rng)),
            oc.GetBusVoltageCurrent(absurd_float(rng), absurd_float(rng)),
            oc.Heartbeat(rng.getrandbits(32) if rng.random() < 0.2 else 0,
                         rng.choice(list(oc.AxisState)),
                         rng.randrange(256), rng.random() < 0.5)))
        try:
            rig.can(msg, node)
        except EncodeError:  # a value the frame cannot hold: not a frame
            return
    elif kind == 1:
        rig.drives.on_message_received(can_frame(rng))
    elif kind == 2:
        _feed(rig.imu, xbus_chunk(rng), rig.clock.t_s)
    elif kind == 3:
        _feed(rig.rtk, nmea_line(rng), rig.clock.t_s)
    else:
        rig.step(rng.randint(5, 25))
        return
    rig.step(rng.randint(1, 3))


def run(tally: Tally, budget: int, rng: random.Random) -> None:
    done = 0
    episode = 0
    while done < budget:
        armed = episode % 2 == 0
        episode += 1
        rig = VehicleRig()
        try:
            rig.step(60)  # the estimator is ready after a few RTK epochs
            if armed and not (rig.vehicle.arm(True).result == 0
                              and rig.vehicle.set_mode(15).result == 0
                              and rig.vehicle.velocity_setpoint(2.0).result == 0):
                tally.violation("the clean vehicle could not be armed in GUIDED")
            rig.bus.take_torques_nm()
            for _ in range(min(EPISODE_INPUTS, budget - done)):
                done += 1
                tally.inputs += 1
                try:
                    hostile(rig, rng)
                except Exception as exc:  # noqa: BLE001
                    tally.crash(exc)
                sent = rig.bus.take_torques_nm()
                tally.torques(sent)
                if not armed and (rig.vehicle.armed or rig.vehicle.mode.number != HOLD
                                  or any(t != 0.0 for t in sent)):
                    tally.violation("the disarmed vehicle armed, moved or left HOLD")
        finally:
            rig.close()
