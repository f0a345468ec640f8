"""The vehicle: one control tick (read -> estimate -> mode -> control -> write) and the commands
the MAVLink endpoint may give (arm, mode, speed, mission), behind safety checks.

Built by :mod:`onboard.service` (the composition root); receives its devices, estimator,
parameters and log. It composes and ticks: the sensor readout (:mod:`onboard.sensors`), the
modes, the controller, the failsafes' reactions (:mod:`onboard.failsafes.reactions`) and, every
telemetry tick, a :class:`~onboard.mavlink.vehicle_state.VehicleState` for the MAVLink side to
encode. Commands come from the endpoint's threads and take ``_lock``, which the tick holds
throughout: a command acts between two ticks.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from onboard.control.base import Controller
from onboard.control.params import make_controller_from_params
from onboard.drivers import CanDriveClient, ImuReader, RtkReader
from onboard.drivers.drive_types import DriveFault, DriveSnapshot
from onboard.estimation import EstimatorHealth, PlanarEstimator
from onboard.events import transitions
from onboard.events.can_bus_events import CanBusEvents
from onboard.events.rtk_events import RtkEvents
from onboard.failsafes.checks import VehicleHealth, check_speed_setpoint, prearm_failures
from onboard.failsafes.drive_axis_watch import DriveAxisWatch
from onboard.failsafes.estimator import RawSensors
from onboard.failsafes.reactions import FailsafeReactions
from onboard.mavlink.vehicle_api import (
    ACCEPTED,
    DENIED,
    FAILED,
    CommandOutcome,
    Telemetry,
)
from onboard.mavlink.vehicle_state import PublishedTelemetry, VehicleState
from onboard.model import NominalModel
from onboard.modes import AutoMode, GuidedMode, HoldMode, Mission, Mode
from onboard.msgs import Reference
from onboard.params import Param, ParamStore
from onboard.protocols.odrive_can import AxisState, ControlMode, InputMode
from onboard.sensors.failure_injection import FailureInjector
from onboard.sensors.inputs import SensorInputs
from onboard.sensors.readout import SensorReadout
from onboard.setup.config import VehicleConfig
from onboard.support.errors import CommandError, SpherePilotError

log = logging.getLogger("spherepilot.vehicle")
LONG_AXIS_NODE = 0
# a lost, not failed, drive (bus-off included: it may come back; the drive-loss brake decides)
_SILENT = DriveFault.ENCODER_TIMEOUT | DriveFault.HEARTBEAT_TIMEOUT | DriveFault.BUS_OFF
_NOT_SILENT_BITS = ~int(_SILENT)  # int arithmetic: an IntFlag's ``&`` and ``~`` cost ~2 us each
_BUS_OFF_BIT = int(DriveFault.BUS_OFF)
TELEMETRY_HZ = 50.0
BUS_POLL_HZ = 1.0  # Get_Bus_Voltage_Current requests (the battery in SYS_STATUS)


@dataclass(frozen=True, slots=True)
class Devices:
    """The opened devices (the service owns and closes them)."""

    drives: CanDriveClient
    imu: ImuReader | None
    rtk: RtkReader | None
    nodes: tuple[int, ...]


class Vehicle:
    """Safety-checked vehicle state machine around the controller (implements
    :class:`~onboard.mavlink.vehicle_api.VehicleCommands`)."""

    def __init__(
        self,
        config: VehicleConfig,
        devices: Devices,
        estimator: PlanarEstimator,
        params: ParamStore,
        *,
        rate_hz: float,
        statustext: Callable[[int, str], None] = lambda severity, text: None,
        wall_fn: Callable[[], float] = time.monotonic,
        stamp_by_reception: bool = False,
    ) -> None:
        self.config = config
        self.devices = devices
        self.estimator = estimator
        self.inputs = SensorInputs(estimator, config.origin, config.mounting)
        self.params = params
        self.dt_s = 1.0 / rate_hz
        self._statustext = statustext
        self._lock = threading.RLock()
        self.armed = False
        self.hold = HoldMode(params.get("HOLD_DECEL"))
        self.guided = GuidedMode(ramp=params.get("GUID_REF") >= 1.0,
                                 accel_max_m_s2=params.get("REF_ACC_MAX"),
                                 setpoint_timeout_s=params.get("GUID_TIMEOUT"))
        self.auto = AutoMode(ramp=params.get("AUTO_REF") >= 1.0,
                             accel_max_m_s2=params.get("REF_ACC_MAX"))
        self._modes: dict[int, Mode] = {m.number: m for m in (self.hold, self.guided, self.auto)}
        self.mode: Mode = self.hold
        self._mode_started = False
        self.controller: Controller = make_controller_from_params(params)
        self._balance = NominalModel()
        self._controller_stale = False
        params.subscribe("", self._on_param_change)
        params.add_guard(self._refuse_structural_while_armed)
        self.failures = FailureInjector()
        self._t_s = 0.0
        self._torque_nm = 0.0
        self._reference = Reference(0.0, 0.0)
        self._diagnostics: dict[str, float] = {}
        self._rtk_events = RtkEvents()
        self._telemetry = PublishedTelemetry(config.origin, wall_fn)
        self._telemetry_every = max(1, round(rate_hz / TELEMETRY_HZ))
        self._bus_poll_every = max(1, round(rate_hz / BUS_POLL_HZ))
        self._ticks = 0
        self.snaps: list[DriveSnapshot] = []  # this tick's drive snapshots, in node order
        # the last VehicleHealth and what it was built of, in one attribute: the commands'
        # threads (arm) build one too
        self._last_health: tuple[tuple[object, ...], VehicleHealth] | None = None
        self._can_events = CanBusEvents()
        self.loop_healthy = True
        self._readout = SensorReadout(self.inputs, self.failures,
                                      stamp_by_reception=stamp_by_reception)
        self.raw = self._readout.raw  # the last raw samples (the onboard log's)
        self._disarm_request: str | None = None
        self._axis = DriveAxisWatch(devices.drives, LONG_AXIS_NODE)
        self.reactions = FailsafeReactions(
            params, config.mounting.encoder_sign, devices.drives, self._axis,
            statustext=lambda severity, text: self._statustext(severity, text),
            hold=lambda t_s, cause: self._switch(self.hold, t_s, cause),
            disarm=lambda cause: self._disarm(cause), wall_fn=wall_fn,
        )
        self.failsafes = self.reactions.failsafes  # the limits the commands are checked against
        self.log_row: Callable[[float, float, Reference, dict[str, float]], None] | None = None

    # --- parameters -------------------------------------------------------------------------
    def _on_param_change(self, name: str, value: float) -> None:
        gains = name == "CTL_TYPE" or name.split("_")[0] in ("FAI", "HSMC", "AHSMC", "PID")
        built: Controller | SpherePilotError | None = None
        if gains and not self.armed:  # built outside the lock: F-AIHSMC takes ~150 ms, and
            try:  # the tick waits for the lock (one 147 ms tick in a real-time run)
                built = make_controller_from_params(self.params)
            except SpherePilotError as exc:
                built = exc
        with self._lock:
            self.reactions.configure(self.params)
            if gains:
                if self.armed or built is None:
                    self._controller_stale = True
                    self._statustext(5, f"{name} takes effect when disarmed")
                elif isinstance(built, SpherePilotError):
                    self._statustext(4, f"controller unchanged: {built}")
                else:
                    self.controller, self._controller_stale = built, False

    def _refuse_structural_while_armed(self, param: Param, _value: float) -> str:
        """A structural parameter (``CTL_TYPE``, a variant) would swap the law under a moving
        robot: refused while armed, as ArduPilot refuses some changes while armed."""
        if self.armed and param.structural:
            return f"{param.name}: not while armed (changes the law)"
        return ""

    def _rebuild_controller(self) -> None:
        try:
            self.controller = make_controller_from_params(self.params)
            self._controller_stale = False
        except SpherePilotError as exc:
            self._statustext(4, f"controller unchanged: {exc}")

    # --- the tick ---------------------------------------------------------------------------
    def time_s(self) -> float:
        """Vehicle time of the current tick (the drivers' clock in lockstep)."""
        return self._t_s

    def tick(self, t_s: float) -> None:
        """One control period at vehicle time ``t_s``, ``_lock`` held throughout: a command
        acts between two ticks, never inside one (it could land between the estimate and the
        decision, so one arm between the same two ticks entered the mode on either tick's
        state: two lockstep runs of one seed parted there)."""
        with self._lock:
            self._t_s = t_s
            self._telemetry.ticked()
            self.estimator.predict(t_s, self._torque_nm)
            drives = self.devices.drives
            snaps = drives.snapshot_list(self.devices.nodes)  # once per tick, for all below
            self.snaps = snaps
            drive = self._long_axis(snaps)
            self._readout.read(t_s, drive or drives.snapshot(LONG_AXIS_NODE), self.devices.imu,
                               self.devices.rtk)
            estimate = self.estimator.estimate()
            health = self._health(snaps)
            if self._disarm_request is not None and self.armed:
                self._statustext(2, f"Failsafe: {self._disarm_request}: disarming")
                self._disarm(transitions.failsafe(self._disarm_request))
            self._disarm_request = None
            if self.armed:  # the raw samples are the armed failsafes' only
                raw = self._raw_sensors()
                self.reactions.watch_estimator(t_s, estimate, raw)
                self.reactions.run(t_s, health, estimate.xd_m_s, estimate.phi_rad, raw, snaps,
                                   drive, in_hold=self.mode is self.hold)
            if self.mode.finished:
                self._switch(self.hold, t_s, transitions.MISSION_COMPLETE)
            self._follow_rtk_events(estimate.health)
            planar = estimate.planar
            if _usable(estimate.health):
                if not self._mode_started:
                    self.mode.enter(t_s, planar)
                    self._mode_started = True
                self._reference = self.mode.update(t_s, planar)
            torque, self._diagnostics = 0.0, {}
            if self.armed and self.reactions.ekf_failsafe.engaged:
                torque, self._diagnostics = self.reactions.brake_on_raw_sensors(
                    t_s, self.dt_s, self._raw_sensors())
            elif self.armed:
                try:
                    torque, self._diagnostics = self.controller.step(
                        planar, self._reference, self.dt_s
                    )
                except Exception as exc:  # a controller bug must stop the motor, not the loop
                    log.exception("controller %s failed", self.controller.name)
                    self._statustext(2, f"controller failed ({type(exc).__name__}): disarming")
                    self._disarm(transitions.controller_failed(type(exc).__name__))
                    torque = 0.0
            if not self.armed and drive is not None:
                self._axis.keep_idle(drive)
            self._torque_nm = torque if math.isfinite(torque) else 0.0
            self.devices.drives.set_input_torque(LONG_AXIS_NODE, self._torque_nm)
            if self.log_row is not None:
                self.log_row(t_s, self._torque_nm, self._reference, self._diagnostics)
            self._ticks += 1
            if self._ticks % self._telemetry_every == 0:
                self._telemetry.publish(self._state(health, snaps))
                for severity, text in self._can_events.update(drives.bus_health()):
                    self._statustext(severity, text)
            if self._ticks % self._bus_poll_every == 0:
                drives.request_bus_voltage(LONG_AXIS_NODE)
                drives.poll_bus_state()

    def _follow_rtk_events(self, health: EstimatorHealth) -> None:
        """A position reset moves the active mode's reference with the estimate; RTK resets,
        losses and reacquisitions are reported (``onboard.events.rtk_events``)."""
        dx_m, texts = self._rtk_events.update(self.estimator.position_shift_m, health)
        if dx_m != 0.0 and self._mode_started:
            self.mode.shift(dx_m)
        for severity, text in texts:
            self._statustext(severity, text)

    def _long_axis(self, snaps: list[DriveSnapshot]) -> DriveSnapshot | None:
        """Drive 0's snapshot in ``snaps`` (None when it is not configured)."""
        nodes = self.devices.nodes
        return snaps[nodes.index(LONG_AXIS_NODE)] if LONG_AXIS_NODE in nodes and snaps else None

    def _health(self, snaps: list[DriveSnapshot] | None = None) -> VehicleHealth:
        """Health now; ``snaps`` are this tick's drive snapshots (taken now if None). The
        last tick's (immutable) health again when its inputs are the same: they change a few
        times per flight, and building it costs ~5 us every tick."""
        if snaps is None:
            snaps = [self.devices.drives.snapshot(n) for n in self.devices.nodes]
        est = self.estimator.health()
        fix = self.devices.rtk.latest() if self.devices.rtk is not None else None
        quality = int(fix.gga.fix_quality) if fix is not None and fix.gga is not None else 0
        inputs = (*[(s.found, s.faults, s.axis_error) for s in snaps], est.ready, est.diverged,
                  est.inconsistent, quality, self.loop_healthy)
        last = self._last_health
        if last is not None and last[0] == inputs:
            return last[1]
        faults = [int(s.faults) for s in snaps]
        health = VehicleHealth(  # positional, in field order
            tuple([s.found for s in snaps]), tuple([not f for f in faults]),
            tuple([s.axis_error or 0 for s in snaps]), est.ready, est.diverged,
            est.inconsistent, quality, self.loop_healthy,
            tuple([bool(f) and not f & _NOT_SILENT_BITS for f in faults]),
            any(f & _BUS_OFF_BIT for f in faults),
        )  # fmt: skip
        self._last_health = (inputs, health)
        return health

    def _raw_sensors(self) -> RawSensors:
        """The raw IMU and encoder samples with the mounting signs (the estimator failsafe's)."""
        raw, sign = self.raw, self.config.mounting.imu_pitch_sign
        return RawSensors(raw["imu_t_s"], sign * raw["imu_pitch_rad"],
                          sign * raw["imu_rate_rad_s"], raw["enc_vel_rad_s"])  # fmt: skip

    # --- state changes (call with the lock held) --------------------------------------------
    def _switch(self, mode: Mode, t_s: float, cause: transitions.Cause) -> None:
        """Enter ``mode``; a change of mode says why (``onboard.events.transitions``)."""
        if mode is not self.mode:
            text = transitions.mode_change_text(self.mode.name, mode.name, cause)
            self._statustext(cause.severity, text)
        self.mode.exit()
        self.mode = mode
        estimate = self.estimator.estimate()
        self._mode_started = _usable(estimate.health)
        if self._mode_started:
            mode.enter(t_s, estimate.planar)

    def _disarm(self, cause: transitions.Cause) -> None:
        """Disarm (IDLE); an armed vehicle says why (``onboard.events.transitions``)."""
        if self.armed:
            self._statustext(cause.severity, transitions.disarm_text(cause))
        self.armed = False
        self.reactions.reset()
        self._torque_nm = 0.0
        self._telemetry.disarmed()
        # IDLE cuts the motor; the tick sends 0 N m every period from now on. No extra torque
        # command here: on the simulator's lockstep clock each one is a period (it put the
        # simulator a period ahead of the vehicle at every disarm).
        self.devices.drives.set_axis_state(LONG_AXIS_NODE, AxisState.IDLE)
        if self._controller_stale:
            self._rebuild_controller()

    # --- VehicleCommands --------------------------------------------------------------------
    def arm(self, arm: bool, *, force: bool = False) -> CommandOutcome:
        with self._lock:
            if not arm:
                self._disarm(transitions.COMMANDED)  # "Disarmed: commanded" if it was armed
                return CommandOutcome(ACCEPTED)
            if self.armed:
                return CommandOutcome(ACCEPTED)
            failures = prearm_failures(self._health(), self.failsafes.config)
            if failures and not force:
                return CommandOutcome(FAILED, failures[0])
            drives = self.devices.drives
            drives.clear_errors(LONG_AXIS_NODE)
            drives.set_controller_mode(
                LONG_AXIS_NODE, ControlMode.TORQUE_CONTROL, InputMode.PASSTHROUGH
            )
            drives.set_axis_state(LONG_AXIS_NODE, AxisState.CLOSED_LOOP_CONTROL)
            heartbeats = (drives.snapshot(LONG_AXIS_NODE).heartbeat_frames
                          if LONG_AXIS_NODE in self.devices.nodes else 0)
            self._axis.armed(heartbeats)
            self.controller.reset()
            self.armed = True
            self._switch(self.mode, self._t_s, transitions.COMMANDED)
            return CommandOutcome(ACCEPTED, "Armed" + (" (forced)" if failures else ""))

    def set_mode(self, custom_mode: int) -> CommandOutcome:
        with self._lock:
            mode = self._modes.get(custom_mode)
            if mode is None:
                return CommandOutcome(DENIED, f"unknown mode {custom_mode}")
            if mode is self.auto and not self.auto.mission.segments:
                return CommandOutcome(DENIED, "AUTO: no mission loaded")
            if mode is not self.mode or mode is self.auto:
                self._switch(mode, self._t_s, transitions.COMMANDED)
            return CommandOutcome(ACCEPTED)

    def change_speed(self, speed_m_s: float) -> CommandOutcome:
        """GUIDED: the speed to hold; AUTO: the current segment's speed until the next one
        (ArduPilot Rover's DO_CHANGE_SPEED in a mission); HOLD stands still: 0 is accepted
        (nothing to change), any other speed refused."""
        reason = check_speed_setpoint(speed_m_s, self.failsafes.config)
        if reason is not None:
            return CommandOutcome(DENIED, f"speed refused: {reason}")
        with self._lock:
            if self.mode is self.auto:
                self.auto.set_speed(speed_m_s)
            elif self.mode is self.guided:
                self.guided.set_speed(speed_m_s)
            elif speed_m_s != 0.0:
                return CommandOutcome(DENIED, f"speed refused: {self.mode.name} stands still "
                                      "(switch to GUIDED or AUTO)")
            return CommandOutcome(ACCEPTED)

    def velocity_setpoint(self, vx_m_s: float) -> CommandOutcome:
        reason = check_speed_setpoint(vx_m_s, self.failsafes.config)
        if reason is not None:
            return CommandOutcome(DENIED, f"velocity refused: {reason}")
        with self._lock:
            if self.mode is not self.guided:
                return CommandOutcome(DENIED, "velocity setpoints need GUIDED")
            self.guided.set_velocity(self._t_s, vx_m_s)
            return CommandOutcome(ACCEPTED)

    def start_mission(self) -> CommandOutcome:
        with self._lock:
            if not self.auto.mission.segments:
                return CommandOutcome(DENIED, "no mission loaded")
            if not self.armed:
                return CommandOutcome(DENIED, "arm before starting the mission")
            self._switch(self.auto, self._t_s, transitions.COMMANDED)
            return CommandOutcome(ACCEPTED)

    def upload_mission(self, mission: Mission) -> CommandOutcome:
        for segment in mission.segments:
            reason = check_speed_setpoint(segment.speed_m_s, self.failsafes.config)
            if reason is not None:
                return CommandOutcome(DENIED, f"mission refused: {reason}")
        with self._lock:
            self.auto.load(mission)
            return CommandOutcome(ACCEPTED)

    def mission(self) -> Mission:
        return self.auto.mission

    def inject_failure(self, unit: float, kind: float, instance: float) -> CommandOutcome:
        if self.params.get("SYS_FAILURE_EN") < 1.0:
            return CommandOutcome(DENIED, "Failure injection disabled (SYS_FAILURE_EN 0)")
        with self._lock:
            reason = self.failures.inject(unit, kind, instance)
            if reason is not None:
                return CommandOutcome(DENIED, f"Failure injection: {reason}")
            text = f"Failure injected into the estimator: {self.failures.describe(unit)}"
        log.warning(text)
        return CommandOutcome(ACCEPTED, text)

    def gcs_heartbeat(self, wall_time_s: float) -> None:
        self.reactions.gcs_heartbeat(wall_time_s)

    def telemetry(self) -> Telemetry:
        """The last tick's snapshot (stale-safe once no tick has run for a while:
        :meth:`~onboard.mavlink.vehicle_state.PublishedTelemetry.current`)."""
        return self._telemetry.current()

    # --- telemetry --------------------------------------------------------------------------
    def _state(self, health: VehicleHealth, snaps: list[DriveSnapshot]) -> VehicleState:
        """This tick's state for the MAVLink side (:mod:`onboard.mavlink.vehicle_state`)."""
        fix = self.devices.rtk.latest() if self.devices.rtk is not None else None
        nodes = self.devices.nodes
        drive = (snaps[nodes.index(LONG_AXIS_NODE)] if LONG_AXIS_NODE in nodes
                 else self.devices.drives.snapshot(LONG_AXIS_NODE))
        return VehicleState(
            time_s=self._t_s,
            armed=self.armed,
            custom_mode=self.mode.number,
            mission_segments=len(self.auto.mission.segments),
            mission_run=self.auto.runs,
            mission_segment=self.auto.current,
            health=health,
            prearm_ok=not prearm_failures(health, self.failsafes.config),
            rtk_fix_min=self.failsafes.config.rtk_fix_min,
            estimate=self.estimator.estimate(),
            estimator_stats=self.estimator.stats(),
            estimator_params=self.estimator.params,
            ekf_failsafe_engaged=self.reactions.ekf_failsafe.engaged,
            imu=self.devices.imu.snapshot() if self.devices.imu is not None else None,
            gga=fix.gga if fix is not None else None,
            drive=drive,
            torque_nm=self._torque_nm,
            reference=self._reference,
            reference_phi_rad=self._balance.balance_angle_rad(self._reference.xd_m_s),
            controller=self.controller.name,
            diagnostics=self._diagnostics,
        )

    def publish_loop_stats(self, period_p99_us: float, overruns: int, load_pct: float) -> None:
        """Loop statistics for SYS_STATUS (called by the service now and then)."""
        self._telemetry.loop_stats(period_p99_us, overruns, load_pct)

    def request_disarm(self, reason: str) -> None:
        """Ask for a disarm at the next tick (safe from any thread, e.g. a watchdog)."""
        self._disarm_request = reason

    def shutdown(self, reason: str | None = None) -> None:
        """Disarm and leave the drives IDLE (the service calls it on the way out, or with the
        ``reason`` when the devices are gone)."""
        cause = transitions.SERVICE_STOPPING if reason is None else transitions.failsafe(reason)
        with self._lock, contextlib.suppress(CommandError):
            self._disarm(cause)


def _usable(health: EstimatorHealth) -> bool:
    """An estimate the modes and the controller may use: ``ready`` gates ARMING; once armed a
    passing inconsistency (flight over a ramp) must not freeze the reference."""
    return health.initialised and health.encoder_calibrated and not health.diverged
