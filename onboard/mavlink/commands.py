"""COMMAND_LONG / COMMAND_INT (a COMMAND_ACK for every one), SET_MODE, velocity setpoints.

Supported: ARM_DISARM 400 (param2 21196 = force), DO_SET_MODE 176 (param1 base mode with
CUSTOM_MODE_ENABLED, param2 Rover mode number; a PX4 main/sub mode pair in param2/param3, as
MAVSDK sends to any autopilot but ArduPilot, is read as the mode it names: AUTO/LOITER = HOLD,
AUTO/MISSION = AUTO), DO_CHANGE_SPEED 178 (param2 m/s, -1 = no change), MISSION_START 300
(whole mission: param1 = 0), GET_HOME_POSITION 410, INJECT_FAILURE 420 (param1 unit, param2
type, param3 instance; with SYS_FAILURE_EN), SET_MESSAGE_INTERVAL 511, REQUEST_MESSAGE 512
(param2 = mode index for AVAILABLE_MODES), REQUEST_PROTOCOL_VERSION 519,
REQUEST_AUTOPILOT_CAPABILITIES 520; anything else is UNSUPPORTED.

Parameters follow MAVLink's command protocol: NaN in a parameter the command does not need
means "default" (MAVSDK and QGroundControl send NaN in every parameter they do not set); a
parameter the command needs must be a number, otherwise the command is DENIED with a text naming
the parameter. The vehicle decides (its CommandOutcome); its text goes out as STATUSTEXT
(WARNING when refused, INFO otherwise).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from onboard.mavlink import status_messages as sm
from onboard.mavlink import telemetry as tm
from onboard.mavlink.link import Inbound, Message, Outbox
from onboard.mavlink.statustext import SEVERITY_INFO, SEVERITY_WARNING, Throttle
from onboard.mavlink.vehicle_api import CommandOutcome, Telemetry, VehicleCommands

log = logging.getLogger(__name__)

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
DENIED = mavlink2.MAV_RESULT_DENIED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
FAILED = mavlink2.MAV_RESULT_FAILED
FORCE_MAGIC = 21196

CMD_ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
CMD_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
CMD_MISSION_START = mavlink2.MAV_CMD_MISSION_START
CMD_SET_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE
CMD_REQUEST_CAPS = mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
CMD_INJECT_FAILURE = mavlink2.MAV_CMD_INJECT_FAILURE
CMD_GET_HOME = mavlink2.MAV_CMD_GET_HOME_POSITION
CMD_REQUEST_PROTOCOL = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION

PX4_MAIN_AUTO = 4
PX4_AUTO_SUB_MODES = {3: 4, 4: 10}
"""PX4 AUTO sub modes -> our Rover mode numbers: LOITER -> HOLD, MISSION -> AUTO."""

# SET_POSITION_TARGET_LOCAL_NED.type_mask bits (1 = ignore the field)
_POS_IGNORE = 0x1 | 0x2 | 0x4
_VX_IGNORE, _VY_IGNORE, _VZ_IGNORE = 0x8, 0x10, 0x20
_ACCEL_IGNORE = 0x40 | 0x80 | 0x100
VELOCITY_FRAMES = frozenset({1, 7, 8, 9, 12})
"""LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED, BODY_FRD: for a robot whose forward
axis is local x (north) all mean vx = forward speed."""

Result = tuple[CommandOutcome, list[Message]]
_Handler = Callable[[Sequence[float]], Result]


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """What a command reads: ``required`` (index, label) must be numbers; ``defaults``
    (index, value) are optional and take the value when NaN. Other parameters are unused.
    The refusal texts fit one STATUSTEXT (50 characters)."""

    name: str
    handler: _Handler
    required: tuple[tuple[int, str], ...] = ()
    defaults: tuple[tuple[int, float], ...] = ()

    def resolve(self, params: Sequence[float]) -> tuple[list[float], str]:
        """The parameters with defaults filled in, and why they are unusable ("" if usable)."""
        values = list(params)
        for index, label in self.required:
            if not math.isfinite(values[index]):
                return values, f"{self.name}: {label} not a number"
        for index, default in self.defaults:
            if math.isnan(values[index]):
                values[index] = default
            elif not math.isfinite(values[index]):
                return values, f"{self.name}: param{index + 1} not finite"
        return values, ""


def _whole(value: float) -> bool:
    return math.isfinite(value) and value == int(value)


def check_velocity_target(msg: Message) -> str:
    """Why a SET_POSITION_TARGET_LOCAL_NED is not a usable forward-velocity setpoint ("" if it
    is): velocity in a supported frame, positions and accelerations ignored, no sideways or
    vertical speed (yaw fields are ignored: the robot cannot yaw)."""
    mask = int(msg.type_mask)
    if msg.coordinate_frame not in VELOCITY_FRAMES:
        return f"frame {msg.coordinate_frame} unsupported (use 1 LOCAL_NED or 12 BODY_FRD)"
    if mask & _VX_IGNORE:
        return "no vx (type_mask ignores it)"
    if mask & _POS_IGNORE != _POS_IGNORE:
        return "position targets unsupported (type_mask must ignore x, y, z)"
    if mask & _ACCEL_IGNORE != _ACCEL_IGNORE:
        return "acceleration targets unsupported (type_mask must ignore afx, afy, afz)"
    if not math.isfinite(msg.vx):
        return "vx is not finite"
    for bit, value, label in ((_VY_IGNORE, msg.vy, "vy"), (_VZ_IGNORE, msg.vz, "vz")):
        if not mask & bit and not (math.isfinite(value) and abs(value) < 1e-6):
            return f"{label} must be 0 (the robot moves along x only)"
    return ""


class CommandService:
    """Executes commands for the receive threads."""

    def __init__(
        self,
        vehicle: VehicleCommands,
        outbox: Outbox,
        streams: tm.TelemetryStreams,
        *,
        time_fn: Callable[[], float],
        uid: int,
        errors_fn: Callable[[], int] = lambda: 0,
    ) -> None:
        self._vehicle = vehicle
        self._outbox = outbox
        self._streams = streams
        self._time_fn = time_fn
        self._uid = uid
        self._errors_fn = errors_fn
        self._throttle = Throttle(1.0)
        self._table: dict[int, CommandSpec] = {spec_id: spec for spec_id, spec in (
            (CMD_ARM, CommandSpec("ARM_DISARM", self._arm, ((0, "param1 (arm)"),),
                                  ((1, 0.0),))),
            (CMD_SET_MODE, CommandSpec(
                "DO_SET_MODE", self._set_mode,
                ((0, "param1 (base mode)"), (1, "param2 (custom mode)")), ((2, 0.0),))),
            (CMD_CHANGE_SPEED, CommandSpec("DO_CHANGE_SPEED", self._change_speed,
                                           ((1, "param2 (speed)"),))),
            (CMD_MISSION_START, CommandSpec("MISSION_START", self._mission_start,
                                            defaults=((0, 0.0),))),
            (CMD_SET_INTERVAL, CommandSpec(
                "SET_MSG_INTERVAL", self._set_interval,
                ((0, "param1 (message id)"), (1, "param2 (interval)")))),
            (CMD_REQUEST_MESSAGE, CommandSpec("REQUEST_MESSAGE", self._request_message,
                                              ((0, "param1 (message id)"),), ((1, 0.0),))),
            (CMD_REQUEST_CAPS, CommandSpec("REQUEST_AUTOPILOT_CAPABILITIES", self._request_caps)),
            (CMD_REQUEST_PROTOCOL, CommandSpec("REQUEST_PROTOCOL_VERSION",
                                               self._request_protocol)),
            (CMD_GET_HOME, CommandSpec("GET_HOME_POSITION", self._get_home)),
            (CMD_INJECT_FAILURE, CommandSpec(
                "INJECT_FAILURE", self._inject_failure,
                ((0, "param1 (failure unit)"), (1, "param2 (failure type)")), ((2, 0.0),))),
        )}

    def handlers(self) -> dict[str, Callable[[Inbound], None]]:
        return {
            "COMMAND_LONG": self.on_command_long,
            "COMMAND_INT": self.on_command_int,
            "SET_MODE": self.on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self.on_position_target,
        }

    # --- commands ----------------------------------------------------------------------------
    def on_command_long(self, inbound: Inbound) -> None:
        m = inbound.msg
        params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self.execute(inbound, int(m.command), [float(p) for p in params])

    def on_command_int(self, inbound: Inbound) -> None:
        m = inbound.msg
        params = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        self.execute(inbound, int(m.command), [float(p) for p in params])

    def execute(self, inbound: Inbound, command: int, params: Sequence[float]) -> None:
        """Run one command, then COMMAND_ACK, STATUSTEXT (if any), follow-up messages."""
        spec = self._table.get(command)
        follow: list[Message] = []
        if spec is None:
            outcome = CommandOutcome(UNSUPPORTED)
        else:
            values, problem = spec.resolve(params)
            if problem:
                outcome = CommandOutcome(DENIED, problem)
            else:
                try:
                    outcome, follow = spec.handler(values)
                except Exception:  # a vehicle bug must not kill the receive thread
                    log.exception("command %d failed", command)
                    outcome = CommandOutcome(FAILED, f"Command {command} failed (internal error)")
        self.reply(inbound, command, outcome)
        for msg in follow:
            self._outbox.send(msg, inbound.link)

    def reply(self, inbound: Inbound, command: int, outcome: CommandOutcome) -> None:
        """COMMAND_ACK to the sender, then the outcome's text."""
        ack = mavlink2.MAVLink_command_ack_message(
            command, int(outcome.result), 0, 0, inbound.src_system, inbound.src_component
        )
        self._outbox.send(ack, inbound.link)
        if outcome.text:
            severity = SEVERITY_INFO if outcome.result == ACCEPTED else SEVERITY_WARNING
            self._outbox.statustext(severity, outcome.text)

    def _arm(self, p: Sequence[float]) -> Result:
        if p[0] not in (0.0, 1.0):
            return CommandOutcome(DENIED, "ARM_DISARM: param1 must be 1 (arm) or 0 (disarm)"), []
        return self._vehicle.arm(p[0] == 1.0, force=p[1] == FORCE_MAGIC), []

    def _set_mode(self, p: Sequence[float]) -> Result:
        return self._mode(p[0], p[1], p[2]), []

    def _mode(self, base: float, custom: float, sub: float = 0.0) -> CommandOutcome:
        if not _whole(base) or not int(base) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return CommandOutcome(DENIED, "Set mode: base mode needs CUSTOM_MODE_ENABLED (1)")
        if not _whole(custom) or not 0 <= custom <= 0xFFFFFFFF:
            return CommandOutcome(DENIED, f"Set mode: bad custom mode {custom:g}")
        if sub != 0.0:  # Rover modes have no sub mode: a PX4 main/sub pair (MAVSDK's way)
            mode = PX4_AUTO_SUB_MODES.get(int(sub)) if custom == PX4_MAIN_AUTO else None
            if mode is None or not _whole(sub):
                return CommandOutcome(DENIED, f"Set mode: no mode {custom:g}/{sub:g} "
                                      "(HOLD 4, AUTO 10, GUIDED 15; no sub modes)")
            custom = float(mode)
        return self._vehicle.set_mode(int(custom))

    def _change_speed(self, p: Sequence[float]) -> Result:
        if p[1] == -1.0:
            return CommandOutcome(ACCEPTED), []  # MAVLink: -1 = no change
        if p[1] == -2.0:
            return CommandOutcome(DENIED, "Change speed: no default speed (-2)"), []
        return self._vehicle.change_speed(p[1]), []

    def _mission_start(self, p: Sequence[float]) -> Result:
        if p[0] != 0.0:  # param2 (last item) is not read: the mission runs to its end
            return CommandOutcome(DENIED, "MISSION_START runs the whole mission (param1 0)"), []
        return self._vehicle.start_mission(), []

    def _set_interval(self, p: Sequence[float]) -> Result:
        return self._streams.set_interval(p[0], p[1], self._time_fn()), []

    def _request_message(self, p: Sequence[float]) -> Result:
        """One instance of ``p[0]``: the streams, AUTOPILOT_VERSION, PROTOCOL_VERSION and
        AVAILABLE_MODES (``p[1]`` = mode index, 0 = all). No text for a message we never send:
        QGroundControl asks for several on every connection."""
        if not _whole(p[0]):
            return CommandOutcome(DENIED), []
        msg_id = int(p[0])
        if msg_id == tm.MSG_AUTOPILOT_VERSION:
            return CommandOutcome(ACCEPTED), [tm.autopilot_version(self._uid)]
        if msg_id == sm.MSG_PROTOCOL_VERSION:
            return CommandOutcome(ACCEPTED), [sm.protocol_version()]
        if msg_id == sm.MSG_AVAILABLE_MODES:
            modes = sm.available_modes(p[1]) if _whole(p[1]) else []
            return (CommandOutcome(ACCEPTED), modes) if modes else (CommandOutcome(DENIED), [])
        if msg_id not in tm.BUILDERS:
            return CommandOutcome(DENIED), []
        snapshot: Telemetry = self._vehicle.telemetry()
        messages = tm.build(msg_id, snapshot, self._errors_fn())
        if not messages:
            return CommandOutcome(FAILED), []  # e.g. GLOBAL_POSITION_INT with no position
        return CommandOutcome(ACCEPTED), messages

    def _request_protocol(self, _p: Sequence[float]) -> Result:
        return CommandOutcome(ACCEPTED), [sm.protocol_version()]

    def _get_home(self, _p: Sequence[float]) -> Result:
        home = sm.home_position(self._vehicle.telemetry())
        return (CommandOutcome(ACCEPTED), [home]) if home else (CommandOutcome(FAILED), [])

    def _inject_failure(self, p: Sequence[float]) -> Result:
        return self._vehicle.inject_failure(p[0], p[1], p[2]), []

    def _request_caps(self, _p: Sequence[float]) -> Result:
        return CommandOutcome(ACCEPTED), [tm.autopilot_version(self._uid)]

    # --- legacy SET_MODE and setpoints ------------------------------------------------------
    def on_set_mode(self, inbound: Inbound) -> None:
        """SET_MODE (message 11); acknowledged like ArduPilot: COMMAND_ACK with command 11."""
        m = inbound.msg
        outcome = self._mode(float(m.base_mode), float(m.custom_mode))
        self.reply(inbound, mavlink2.MAVLINK_MSG_ID_SET_MODE, outcome)

    def on_position_target(self, inbound: Inbound) -> None:
        """A forward-velocity setpoint; the vehicle decides (only GUIDED takes it). There is
        no ACK in MAVLink for it: refusals go out as throttled STATUSTEXTs."""
        m = inbound.msg
        reason = check_velocity_target(m)
        if reason:
            outcome = CommandOutcome(DENIED, f"Setpoint refused: {reason}")
        else:
            outcome = self._vehicle.velocity_setpoint(float(m.vx))
        if outcome.result != ACCEPTED and self._throttle.allow("setpoint", self._time_fn()):
            self._outbox.statustext(
                SEVERITY_WARNING, outcome.text or "Setpoint refused by the vehicle"
            )
