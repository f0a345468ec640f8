"""The simulated robot as the wire sees it, without any I/O: plant + course, the two drives on
a shared battery, the IMU and the RTK receiver, and the scheduled faults.

:class:`Simulation` is deterministic for a seed: the same frames in give the same frames and
bytes out. The bridge (:mod:`sim_bridge.service.bridge`) moves them to the CAN bus and the ptys and
decides when to :meth:`Simulation.step` (wall-clock deadlines or one step per torque command).
Simulated time is ``step_index / rate_hz`` (an integer count: no drift).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.battery import Battery, BatteryConfig
from sim_bridge.emulators.drive import DriveConfig, DriveEmulator, Frame
from sim_bridge.emulators.imu import ImuConfig, ImuEmulator
from sim_bridge.emulators.motion import MotionHistory
from sim_bridge.emulators.rtk import RtkConfig, RtkEmulator
from sim_bridge.plant import Course, Plant, PlantParams, PlantState
from sim_bridge.service.faults import FaultConfig

_EPS_S = 1e-9
LONG_AXIS_NODE = 0
SHORT_AXIS_NODE = 1
COURSES = ("paper", "flat")
TRUTH_COLUMNS = (
    ("t_s", "s"), ("x_m", "m"), ("xd_m_s", "m/s"), ("phi_rad", "rad"), ("phid_rad_s", "rad/s"),
    ("motor_torque_nm", "N.m"), ("drive_torque_nm", "N.m"), ("axis_state", ""),
    ("torque_commands", ""), ("watchdog_trips", ""),
)
"""Columns of :meth:`Simulation.truth_row` (motor torque: applied during the step; drive
torque, axis state and counters: drive 0 after it)."""


@dataclass(frozen=True, slots=True)
class SimConfig:
    """What to simulate. ``drives`` None: nodes 0 (long axis, drives the plant) and 1 (short
    axis, no plant: encoder at rest) with default settings and one encoder frame per period.
    The course's orientation is ``rtk.origin`` (position and heading); the IMU's
    ``heading_deg`` is taken from it."""

    rate_hz: float = 500.0
    course: str = "paper"
    course_height_scale: float = 1.0
    """The course's feature heights times this (robustness studies)."""
    seed: int = 0
    plant: PlantParams = field(default_factory=PlantParams)
    drives: tuple[DriveConfig, ...] | None = None
    imu: ImuConfig = field(default_factory=ImuConfig)
    rtk: RtkConfig = field(default_factory=RtkConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not self.rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")

    def drive_configs(self) -> tuple[DriveConfig, ...]:
        """The drives to emulate (node 0 must be among them)."""
        if self.drives is not None:
            return self.drives
        period = 1.0 / self.rate_hz
        return tuple(DriveConfig(node_id=n, encoder_period_s=period)
                     for n in (LONG_AXIS_NODE, SHORT_AXIS_NODE))


@dataclass(slots=True)
class StepOutput:
    """What one control period produced, in emission order: serial bytes, then CAN frames."""

    imu: list[bytes]
    rtk: list[bytes]
    frames: list[Frame]


@dataclass(slots=True)
class SimStats:
    """Counters of the simulation core."""

    steps: int = 0
    rx_frames: int = 0
    rx_dropped: int = 0
    tx_frames: int = 0
    tx_dropped: int = 0
    unrouted: int = 0  # frames for a node id nobody emulates
    resets_done: int = 0
    encoder_silenced: int = 0  # encoder estimates withheld by an encoder dropout


class Simulation:
    """Plant, emulators and fault schedule advanced one control period at a time."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.dt_s = 1.0 / config.rate_hz
        self.stats = SimStats()
        self.step_index = 0
        self.plant = Plant(config.plant, Course.named(config.course, config.course_height_scale))
        state = self.plant.reset()
        self.history = MotionHistory(state, 0.0)
        self.battery = Battery(config.battery)
        self.drives = {c.node_id: DriveEmulator(c, self.battery) for c in config.drive_configs()}
        if LONG_AXIS_NODE not in self.drives:
            raise ValueError("the long-axis drive (node 0) must be emulated")
        f = config.faults
        imu_rng, rtk_rng, can_rng = (np.random.default_rng(s) for s in
                                     np.random.SeedSequence(config.seed).spawn(3))
        self.imu = ImuEmulator(replace(  # one course orientation: the RTK origin's heading
            config.imu, dropouts=config.imu.dropouts + f.imu_dropouts,
            heading_deg=config.rtk.origin.heading_deg), imu_rng)
        self.rtk = RtkEmulator(replace(
            config.rtk, dropouts=config.rtk.dropouts + f.rtk_dropouts,
            outages=config.rtk.outages + f.rtk_outages, fixes=config.rtk.fixes + f.rtk_fixes,
            jumps=config.rtk.jumps + f.rtk_jumps), rtk_rng)
        self._can_rng = can_rng
        self._resets = sorted(f.drive_resets, key=lambda r: r.at_s)
        self._encoder_dropouts = f.encoder_dropouts
        self._encoder_cmd = int(oc.CmdId.GET_ENCODER_ESTIMATES)
        self._torque_id = oc.make_id(LONG_AXIS_NODE, oc.CmdId.SET_INPUT_TORQUE)

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return self.step_index / self.config.rate_hz

    @property
    def state(self) -> PlantState:
        """The plant's latest state."""
        return self.history.latest

    def receive(self, frame: Frame) -> tuple[list[Frame], bool]:
        """Deliver one host frame at the present time: ``(answers, advances)``, where
        ``advances`` says it was a Set_Input_Torque for node 0 (a lockstep tick; it ticks even
        when the fault injector drops it, as real time would pass)."""
        st = self.stats
        st.rx_frames += 1
        advances = (frame.arbitration_id == self._torque_id and not frame.is_remote
                    and not frame.is_extended)
        rate = self.config.faults.can_rx_drop_rate
        if rate > 0.0 and self._can_rng.random() < rate:
            st.rx_dropped += 1
            return [], advances
        drive = self.drives.get(oc.split_id(frame.arbitration_id)[0])
        if drive is None or frame.is_extended:
            st.unrouted += 1
            return [], advances
        return self._transmit(drive.handle(frame, self.time_s)), advances

    def step(self) -> StepOutput:
        """Advance one control period holding node 0's torque; return what became due."""
        state = self.plant.step(self.drives[LONG_AXIS_NODE].output_torque_nm, self.dt_s)
        self.step_index += 1
        self.stats.steps += 1
        now = self.time_s
        self.history.push(state, now)
        self.drives[LONG_AXIS_NODE].set_output_motion(state.theta_rad + state.phi_rad,
                                                       state.thetad_rad_s + state.phid_rad_s)
        self.battery.update(now)
        while self._resets and self._resets[0].at_s <= now + _EPS_S:
            reset = self._resets.pop(0)
            if reset.node in self.drives:
                self.drives[reset.node].reboot(now)
                self.stats.resets_done += 1
        imu = self.imu.poll(now, self.history)
        rtk = self.rtk.poll(now, self.history)
        frames: list[Frame] = []
        for node in sorted(self.drives):
            frames += self.drives[node].tick(now)
        return StepOutput(imu, rtk, self._transmit(frames))

    def idle_heartbeats(self) -> list[Frame]:
        """Heartbeats of every drive that is up (sent on the wall clock while lockstep waits;
        not subject to frame drops, so they cannot perturb the seeded fault sequence)."""
        return [d.heartbeat_frame() for _n, d in sorted(self.drives.items()) if not d.rebooting]

    def truth_row(self) -> list[float]:
        """The true state now, in :data:`TRUTH_COLUMNS` order."""
        s, d = self.state, self.drives[LONG_AXIS_NODE]
        return [self.time_s, s.x_m, s.xd_m_s, s.phi_rad, s.phid_rad_s, s.motor_torque_nm,
                d.torque_nm, float(d.axis_state), float(d.stats.torque_commands),
                float(d.stats.watchdog_trips)]

    def _silenced(self, frame: Frame) -> bool:
        node, cmd = oc.split_id(frame.arbitration_id)
        return cmd == self._encoder_cmd and any(
            d.node == node and self.time_s in d for d in self._encoder_dropouts)

    def _transmit(self, frames: list[Frame]) -> list[Frame]:
        if self._encoder_dropouts and frames:
            kept = [f for f in frames if not self._silenced(f)]
            self.stats.encoder_silenced += len(frames) - len(kept)
            frames = kept
        rate = self.config.faults.can_tx_drop_rate
        if rate > 0.0 and frames:
            kept = [f for f in frames if self._can_rng.random() >= rate]
            self.stats.tx_dropped += len(frames) - len(kept)
            frames = kept
        self.stats.tx_frames += len(frames)
        return frames

    def summary(self) -> dict[str, Any]:
        """Counters of the core and every emulator (JSON-friendly)."""
        s = self.state
        return {
            "time_s": round(self.time_s, 6), "x_m": round(s.x_m, 4), "phi_rad": round(s.phi_rad, 4),
            "core": asdict(self.stats),
            "drives": {str(n): asdict(d.stats) for n, d in sorted(self.drives.items())},
            "imu": asdict(self.imu.stats), "rtk": asdict(self.rtk.stats),
            "battery": {"voltage_v": round(self.battery.voltage_v, 3),
                        "soc": round(self.battery.soc, 5)},
        }
