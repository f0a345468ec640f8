"""An emulated ODrive axis (firmware 0.6 behaviour) speaking CANSimple, as pure logic.

No bus here: :meth:`DriveEmulator.handle` takes one received :class:`Frame` and returns the
frames the drive answers with, :meth:`DriveEmulator.tick` advances its timers to ``now_s``
(simulated seconds) and returns the cyclic frames that became due. The bridge moves frames
between this object and a python-can bus, and feeds the motor's output angle from the plant.

Behaviour emulated:
- axis states IDLE / CLOSED_LOOP_CONTROL (calibration requests succeed at once: the drive is
  pre-calibrated; other states are refused with ``procedure_result`` INVALID_STATE); arming
  is refused while errors are active (``procedure_result`` DISARMED);
- torque reaches the motor only in CLOSED_LOOP_CONTROL with control mode TORQUE_CONTROL (the
  input mode is stored and reported but always acts as PASSTHROUGH; position and velocity
  loops are not emulated, their torque is 0), limited to ``min(torque_limit_nm,
  torque_constant * current_limit)`` and cut to 0 when pushing beyond the velocity limit
  (ODrive's ``enable_torque_mode_vel_limit``);
- watchdog (``axis.config.watchdog_timeout``, saved on the drive): fed by EVERY frame
  addressed to the axis, as CANSimple's ``do_command`` calls ``axis.watchdog_feed()`` before
  dispatching; no frame for ``watchdog_timeout_s`` in closed loop -> IDLE with
  WATCHDOG_TIMER_EXPIRED (active error and disarm reason); Estop -> IDLE with
  ESTOP_REQUESTED; Clear_Errors clears both words; Reboot (or :meth:`reboot`) -> silent for
  ``reboot_s``, then IDLE, errors cleared, settings back to the configured defaults;
- Heartbeat every ``heartbeat_period_s`` and Get_Encoder_Estimates every
  ``encoder_period_s``; answers to every RTR request of the codec; bus voltage and current
  from a shared :class:`~sim_bridge.emulators.battery.Battery`.

Encoder: ``pos_turns = mount_sign * gear_ratio * angle / 2 pi + mount_offset_turns`` where
``angle`` is the RELATIVE angle ``theta + phi`` of shell and pendulum (docs/paper.md s. 1);
positive motor torque turns the encoder positive, so the plant receives
``mount_sign * gear_ratio * motor_torque`` (see :attr:`output_torque_nm`).
Malformed, unknown and foreign frames are counted in :class:`DriveStats` and ignored; nothing
here raises on input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from onboard.protocols import odrive_can as oc
from sim_bridge.emulators.battery import Battery

_EPS_S = 1e-9
_TWO_PI = 2.0 * math.pi
_CALIBRATIONS = frozenset({
    oc.AxisState.STARTUP_SEQUENCE, oc.AxisState.FULL_CALIBRATION_SEQUENCE,
    oc.AxisState.MOTOR_CALIBRATION, oc.AxisState.ENCODER_INDEX_SEARCH,
    oc.AxisState.ENCODER_OFFSET_CALIBRATION, oc.AxisState.ENCODER_DIR_FIND,
    oc.AxisState.HOMING, oc.AxisState.ENCODER_HALL_POLARITY_CALIBRATION,
    oc.AxisState.ENCODER_HALL_PHASE_CALIBRATION, oc.AxisState.ANTICOGGING_CALIBRATION,
})


class Frame(NamedTuple):
    """A classic CAN frame as the emulators see it (``data`` empty for a remote frame)."""

    arbitration_id: int
    data: bytes = b""
    is_remote: bool = False
    is_extended: bool = False


@dataclass(frozen=True, slots=True)
class DriveConfig:
    """Configuration of one emulated axis (what would be saved on the ODrive)."""

    node_id: int
    torque_limit_nm: float = 8.0
    torque_constant_nm_a: float = 0.2
    current_limit_a: float = 40.0
    velocity_limit_turns_s: float = 20.0
    watchdog_timeout_s: float = 0.1  # 0 disables the watchdog
    heartbeat_period_s: float = 0.1
    encoder_period_s: float = 0.002
    bus_vi_period_s: float = 0.0  # 0: Get_Bus_Voltage_Current only on request
    reboot_s: float = 0.3
    mount_sign: int = 1
    mount_offset_turns: float = 0.0
    gear_ratio: float = 1.0
    efficiency: float = 0.85
    phase_resistance_ohm: float = 0.05
    quiescent_power_w: float = 2.0
    fet_temperature_c: float = 35.0
    motor_temperature_c: float = 30.0
    control_mode: oc.ControlMode = oc.ControlMode.TORQUE_CONTROL
    input_mode: oc.InputMode = oc.InputMode.PASSTHROUGH
    version: tuple[int, ...] = (2, 4, 4, 58, 0, 6, 10, 0)  # protocol, hw 4.4-58, fw 0.6.10

    def __post_init__(self) -> None:
        if not 0 <= self.node_id <= oc.MAX_NODE_ID:
            raise ValueError(f"node id {self.node_id} not in 0..63")
        if self.mount_sign not in (1, -1):
            raise ValueError("mount_sign must be +1 or -1")
        if self.encoder_period_s <= 0.0 or self.heartbeat_period_s <= 0.0:
            raise ValueError("encoder and heartbeat periods must be > 0")


@dataclass(slots=True)
class DriveStats:
    """Counters of one emulated drive."""

    rx_frames: int = 0
    tx_frames: int = 0
    torque_commands: int = 0
    malformed: int = 0  # bad length, non-finite value, RTR for a Set_* message
    unknown: int = 0  # command id the codec does not know
    ignored: int = 0  # extended ids, other nodes, drive->host messages, input while rebooting
    refused: int = 0  # state requests refused, bad limits
    watchdog_trips: int = 0
    reboots: int = 0


class _Schedule:
    """Due instants ``anchor + n * period`` (no accumulated float error)."""

    __slots__ = ("period_s", "_anchor_s", "_n")

    def __init__(self, period_s: float, anchor_s: float) -> None:
        self.period_s = period_s
        self._anchor_s = anchor_s
        self._n = 0

    def due(self, now_s: float) -> bool:
        """True (once) when ``now_s`` reached the next instant; skips missed ones."""
        if self.period_s <= 0.0 or now_s + _EPS_S < self._anchor_s + self._n * self.period_s:
            return False
        self._n = math.floor((now_s + _EPS_S - self._anchor_s) / self.period_s) + 1
        return True

    def restart(self, anchor_s: float) -> None:
        """Next instant at ``anchor_s``."""
        self._anchor_s, self._n = anchor_s, 0


class DriveEmulator:
    """One ODrive axis on CANSimple; see the module docstring for the behaviour."""

    def __init__(self, config: DriveConfig, battery: Battery | None = None,
                 now_s: float = 0.0) -> None:
        self.config = config
        self.battery = battery or Battery(time_s=now_s)
        self.stats = DriveStats()
        self._heartbeat = _Schedule(config.heartbeat_period_s, now_s)
        self._encoder = _Schedule(config.encoder_period_s, now_s)
        self._bus_vi = _Schedule(config.bus_vi_period_s, now_s)
        self._angle_rad = 0.0
        self._rate_rad_s = 0.0
        self._boot_until_s: float | None = None
        self._power_on(now_s)

    # -- state ---------------------------------------------------------------------------

    def _power_on(self, now_s: float) -> None:
        c = self.config
        self.axis_state = oc.AxisState.IDLE
        self.procedure_result = oc.ProcedureResult.SUCCESS
        self.active_errors = 0
        self.disarm_reason = 0
        self.control_mode: oc.ControlMode | int = c.control_mode
        self.input_mode: oc.InputMode | int = c.input_mode
        self.input_torque_nm = 0.0
        self.current_limit_a = c.current_limit_a
        self.velocity_limit_turns_s = c.velocity_limit_turns_s
        self._last_feed_s = now_s
        self._heartbeat.restart(now_s)
        self._encoder.restart(now_s)
        self._bus_vi.restart(now_s)

    @property
    def node_id(self) -> int:
        """CAN node id."""
        return self.config.node_id

    @property
    def last_feed_s(self) -> float:
        """Simulated time the watchdog was last fed (the last frame to this axis)."""
        return self._last_feed_s

    @property
    def rebooting(self) -> bool:
        """True while the drive is silent after a reboot."""
        return self._boot_until_s is not None

    @property
    def pos_turns(self) -> float:
        """Encoder position estimate [turns]."""
        c = self.config
        return c.mount_sign * c.gear_ratio * self._angle_rad / _TWO_PI + c.mount_offset_turns

    @property
    def vel_turns_s(self) -> float:
        """Encoder velocity estimate [turns/s]."""
        c = self.config
        return c.mount_sign * c.gear_ratio * self._rate_rad_s / _TWO_PI

    @property
    def torque_limit_nm(self) -> float:
        """Effective motor torque limit."""
        c = self.config
        return min(c.torque_limit_nm, c.torque_constant_nm_a * self.current_limit_a)

    @property
    def torque_nm(self) -> float:
        """Torque the motor produces now (0 unless armed in torque control)."""
        if (self.axis_state != oc.AxisState.CLOSED_LOOP_CONTROL or self.rebooting
                or self.control_mode != oc.ControlMode.TORQUE_CONTROL):
            return 0.0
        lim = self.torque_limit_nm
        t = min(max(self.input_torque_nm, -lim), lim)
        vel = self.vel_turns_s
        if abs(vel) >= self.velocity_limit_turns_s and t * vel > 0.0:
            return 0.0
        return t

    @property
    def output_torque_nm(self) -> float:
        """Torque on the plant's joint, in the plant's sign convention (+ raises theta+phi)."""
        c = self.config
        return c.mount_sign * c.gear_ratio * self.torque_nm

    def set_output_motion(self, angle_rad: float, rate_rad_s: float) -> None:
        """Joint angle ``theta + phi`` and its rate, from the plant."""
        self._angle_rad = angle_rad
        self._rate_rad_s = rate_rad_s

    def reboot(self, now_s: float) -> None:
        """Reboot: silent for ``reboot_s``, then IDLE with errors cleared."""
        self.stats.reboots += 1
        self._power_on(now_s)
        self._boot_until_s = now_s + self.config.reboot_s
        self._update_power()

    def _disarm(self, error: int) -> None:
        self.axis_state = oc.AxisState.IDLE
        self.input_torque_nm = 0.0
        self.active_errors |= error
        self.disarm_reason = error
        self.procedure_result = oc.ProcedureResult.DISARMED

    # -- frames in -----------------------------------------------------------------------

    def handle(self, frame: Frame, now_s: float) -> list[Frame]:
        """React to one received frame at ``now_s``; return the answer frames (never raises)."""
        st = self.stats
        st.rx_frames += 1
        self._check_boot(now_s)
        node, _cmd = oc.split_id(frame.arbitration_id)
        if self.rebooting or frame.is_extended or node != self.config.node_id:
            st.ignored += 1
            return []
        self._last_feed_s = now_s
        msg = oc.decode(frame.arbitration_id, frame.data, frame.is_remote)
        if isinstance(msg, oc.DecodeError):
            if msg.reason is oc.DecodeReason.UNKNOWN_COMMAND:
                st.unknown += 1
            else:
                st.malformed += 1
            return []
        if isinstance(msg, oc.RemoteRequest):
            return self._send([self._answer(msg.cmd_id)])
        if isinstance(msg, oc.SetInputTorque):
            self.input_torque_nm = msg.torque_nm
            st.torque_commands += 1
        elif isinstance(msg, oc.SetAxisState):
            self._request_state(msg.axis_requested_state, now_s)
        elif isinstance(msg, oc.SetControllerMode):
            self.control_mode, self.input_mode = msg.control_mode, msg.input_mode
        elif isinstance(msg, oc.SetLimits):
            if msg.velocity_limit_turns_s > 0.0 and msg.current_limit_a >= 0.0:
                self.velocity_limit_turns_s = msg.velocity_limit_turns_s
                self.current_limit_a = msg.current_limit_a
            else:
                st.refused += 1
        elif isinstance(msg, oc.ClearErrors):
            self.active_errors = self.disarm_reason = 0
        elif isinstance(msg, oc.Estop):
            self._disarm(oc.AxisError.ESTOP_REQUESTED)
        elif isinstance(msg, oc.Reboot):
            if msg.action == oc.RebootAction.ENTER_DFU_MODE:
                st.refused += 1
            else:
                self.reboot(now_s)
        else:  # a drive -> host message (another drive with our id, or a replay)
            st.ignored += 1
        return []

    def _request_state(self, state: oc.AxisState | int, now_s: float) -> None:
        if state == oc.AxisState.CLOSED_LOOP_CONTROL:
            if self.active_errors:
                self.procedure_result = oc.ProcedureResult.DISARMED
                self.stats.refused += 1
                return
            if self.axis_state != oc.AxisState.CLOSED_LOOP_CONTROL:
                self.input_torque_nm = 0.0
            self.axis_state = oc.AxisState.CLOSED_LOOP_CONTROL
            self.procedure_result = oc.ProcedureResult.BUSY
        elif state == oc.AxisState.IDLE or state in _CALIBRATIONS:
            self.axis_state = oc.AxisState.IDLE
            self.input_torque_nm = 0.0
            self.procedure_result = oc.ProcedureResult.SUCCESS
        else:
            self.procedure_result = oc.ProcedureResult.INVALID_STATE
            self.stats.refused += 1

    def _answer(self, cmd: oc.CmdId) -> Frame:
        c = self.config
        torque = self.torque_nm
        kt = c.torque_constant_nm_a
        msg: oc.Message
        if cmd == oc.CmdId.GET_VERSION:
            msg = oc.GetVersion(*c.version)
        elif cmd == oc.CmdId.GET_ERROR:
            msg = oc.GetError(self.active_errors, self.disarm_reason)
        elif cmd == oc.CmdId.GET_ENCODER_ESTIMATES:
            msg = oc.GetEncoderEstimates(self.pos_turns, self.vel_turns_s)
        elif cmd == oc.CmdId.GET_IQ:
            armed = self.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL
            msg = oc.GetIq((self.input_torque_nm if armed else 0.0) / kt, torque / kt)
        elif cmd == oc.CmdId.GET_TEMPERATURE:
            msg = oc.GetTemperature(c.fet_temperature_c, c.motor_temperature_c)
        elif cmd == oc.CmdId.GET_BUS_VOLTAGE_CURRENT:
            msg = self._bus_vi_msg()
        else:  # GET_TORQUES, the last requestable command
            msg = oc.GetTorques(self.input_torque_nm, torque)
        return _frame(msg, c.node_id)

    def _bus_vi_msg(self) -> oc.GetBusVoltageCurrent:
        bat = self.battery
        return oc.GetBusVoltageCurrent(bat.voltage_v, bat.current_of(self.config.node_id))

    # -- time ----------------------------------------------------------------------------

    def _check_boot(self, now_s: float) -> None:
        if self._boot_until_s is not None and now_s + _EPS_S >= self._boot_until_s:
            self._boot_until_s = None
            self._power_on(now_s)

    def tick(self, now_s: float) -> list[Frame]:
        """Advance the timers to ``now_s``; return the cyclic frames now due."""
        self._check_boot(now_s)
        if self.rebooting:
            return []
        c = self.config
        if (self.axis_state == oc.AxisState.CLOSED_LOOP_CONTROL and c.watchdog_timeout_s > 0.0
                and now_s - self._last_feed_s > c.watchdog_timeout_s + _EPS_S):
            self._disarm(oc.AxisError.WATCHDOG_TIMER_EXPIRED)
            self.stats.watchdog_trips += 1
        self._update_power()
        out: list[Frame] = []
        if self._heartbeat.due(now_s):
            out.append(self.heartbeat_frame())
        if self._encoder.due(now_s):
            out.append(_frame(oc.GetEncoderEstimates(self.pos_turns, self.vel_turns_s),
                              c.node_id))
        if self._bus_vi.due(now_s):
            out.append(_frame(self._bus_vi_msg(), c.node_id))
        return self._send(out)

    def heartbeat_frame(self) -> Frame:
        """The Heartbeat the drive would send now (also used for wall-clock heartbeats)."""
        return _frame(oc.Heartbeat(self.active_errors, self.axis_state, self.procedure_result,
                                   True), self.config.node_id)

    def _send(self, frames: list[Frame]) -> list[Frame]:
        self.stats.tx_frames += len(frames)
        return frames

    def _update_power(self) -> None:
        """Report this drive's electrical power to the battery."""
        c = self.config
        torque = self.torque_nm
        mech_w = torque * c.mount_sign * c.gear_ratio * self._rate_rad_s
        elec_w = mech_w / c.efficiency if mech_w >= 0.0 else mech_w * c.efficiency
        current = torque / c.torque_constant_nm_a
        copper_w = current * current * c.phase_resistance_ohm
        self.battery.set_power(c.node_id, elec_w + copper_w + c.quiescent_power_w)


def _frame(msg: oc.Message, node_id: int) -> Frame:
    arbitration_id, data = oc.encode(msg, node_id)
    return Frame(arbitration_id, data)
