"""ODrive "CANSimple" drive frames (firmware 0.6 layout), as pure byte codecs.

Reference: ODrive documentation, "CAN Protocol" (CANSimple) and the ``odrive-cansimple-0.6.x``
DBC it ships. Classic CAN, 11-bit ``arbitration_id = node_id << 5 | cmd_id`` (node 0..63,
command 0..31), payload little-endian, floats IEEE-754 binary32. Get_* messages are answered
when the host sends a remote (RTR) frame with the same id; Heartbeat and Get_Encoder_Estimates
are also sent cyclically by the drive.

Heartbeat (0x001) follows 0.6: ``axis_error`` u32 @ byte 0, ``axis_state`` u8 @ 4,
``procedure_result`` u8 @ 5, ``trajectory_done`` bit 0 of byte 6, byte 7 reserved (0.5.x put
motor/encoder/controller error flags in bytes 5..7 instead).

Encoding emits exactly the DBC length (data zero-padded to 8 bytes; Estop 0, Reboot and
Clear_Errors 1), so it agrees with ``odrive_cansimple.dbc`` bit for bit.

Decoding never raises. It returns a message, a :class:`RemoteRequest` for an RTR frame, or a
:class:`DecodeError` value saying why the frame was rejected. A frame is accepted when its length
covers every signal and is at most 8 (padding beyond the signals is ignored);
non-finite floats are rejected unless ``allow_non_finite=True`` (fault-injection tooling).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum, IntEnum, IntFlag
from importlib.resources import files
from importlib.resources.abc import Traversable
from math import isfinite
from typing import ClassVar, NamedTuple

from onboard.protocols.errors import EncodeError

MAX_NODE_ID = 0x3F
MAX_DLC = 8
DBC_RESOURCE = "odrive_cansimple.dbc"  # package data next to this module (nodes 0 and 1)


class CmdId(IntEnum):
    """CANSimple command ids (low 5 bits of the arbitration id) implemented here."""

    GET_VERSION = 0x00
    HEARTBEAT = 0x01
    ESTOP = 0x02
    GET_ERROR = 0x03
    SET_AXIS_STATE = 0x07
    GET_ENCODER_ESTIMATES = 0x09
    SET_CONTROLLER_MODE = 0x0B
    SET_INPUT_TORQUE = 0x0E
    SET_LIMITS = 0x0F
    GET_IQ = 0x14
    GET_TEMPERATURE = 0x15
    REBOOT = 0x16
    GET_BUS_VOLTAGE_CURRENT = 0x17
    CLEAR_ERRORS = 0x18
    GET_TORQUES = 0x1C


class AxisState(IntEnum):
    """``ODrive.Axis.AxisState``."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    SENSORLESS_CONTROL = 5
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13
    ANTICOGGING_CALIBRATION = 14


class ControlMode(IntEnum):
    """``ODrive.Controller.ControlMode``."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """``ODrive.Controller.InputMode``."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class ProcedureResult(IntEnum):
    """``ODrive.ProcedureResult`` (Heartbeat byte 5)."""

    SUCCESS = 0
    BUSY = 1
    CANCELLED = 2
    DISARMED = 3
    NO_RESPONSE = 4
    POLE_PAIR_CPR_MISMATCH = 5
    PHASE_RESISTANCE_OUT_OF_RANGE = 6
    PHASE_INDUCTANCE_OUT_OF_RANGE = 7
    UNBALANCED_PHASES = 8
    INVALID_MOTOR_TYPE = 9
    ILLEGAL_HALL_STATE = 10
    TIMEOUT = 11
    HOMING_WITHOUT_ENDSTOP = 12
    INVALID_STATE = 13
    NOT_CALIBRATED = 14
    NOT_CONVERGING = 15


class AxisError(IntFlag):
    """``ODrive.Error`` bits (Heartbeat ``axis_error``, Get_Error words). Kept as plain ``int``
    in messages; wrap with ``AxisError(value)`` to print names."""

    NONE = 0
    INITIALIZING = 0x1
    SYSTEM_LEVEL = 0x2
    TIMING_ERROR = 0x4
    MISSING_ESTIMATE = 0x8
    BAD_CONFIG = 0x10
    DRV_FAULT = 0x20
    MISSING_INPUT = 0x40
    DC_BUS_OVER_VOLTAGE = 0x100
    DC_BUS_UNDER_VOLTAGE = 0x200
    DC_BUS_OVER_CURRENT = 0x400
    DC_BUS_OVER_REGEN_CURRENT = 0x800
    CURRENT_LIMIT_VIOLATION = 0x1000
    MOTOR_OVER_TEMP = 0x2000
    INVERTER_OVER_TEMP = 0x4000
    VELOCITY_LIMIT_VIOLATION = 0x8000
    POSITION_LIMIT_VIOLATION = 0x10000
    WATCHDOG_TIMER_EXPIRED = 0x1000000
    ESTOP_REQUESTED = 0x2000000
    SPINOUT_DETECTED = 0x4000000
    BRAKE_RESISTOR_DISARMED = 0x8000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


class RebootAction(IntEnum):
    """Reboot (0x016) ``action`` byte."""

    REBOOT = 0
    SAVE_CONFIGURATION = 1
    ERASE_CONFIGURATION = 2
    ENTER_DFU_MODE = 3


# Precompiled layouts. *_TX: the full DBC-length payload; *_RX: only the bytes the signals span.
_B8 = struct.Struct("<8B")
_HEARTBEAT_TX = struct.Struct("<IBBBx")
_HEARTBEAT_RX = struct.Struct("<IBBB")
_U32_TX = struct.Struct("<I4x")
_U32_RX = struct.Struct("<I")
_U32X2 = struct.Struct("<II")
_F32_TX = struct.Struct("<f4x")
_F32_RX = struct.Struct("<f")
_F32X2 = struct.Struct("<ff")
_U8 = struct.Struct("<B")

_AXIS_STATES = {m.value: m for m in AxisState}
_CONTROL_MODES = {m.value: m for m in ControlMode}
_INPUT_MODES = {m.value: m for m in InputMode}
_PROCEDURE_RESULTS = {m.value: m for m in ProcedureResult}
_REBOOT_ACTIONS = {m.value: m for m in RebootAction}
_CMD_IDS = {m.value: m for m in CmdId}


@dataclass(frozen=True, slots=True)
class GetVersion:
    """0x000 (drive -> host, on RTR): protocol, hardware and firmware version bytes."""

    protocol_version: int
    hw_version_major: int
    hw_version_minor: int
    hw_version_variant: int
    fw_version_major: int
    fw_version_minor: int
    fw_version_revision: int
    fw_version_unreleased: int
    CMD_ID: ClassVar[CmdId] = CmdId.GET_VERSION

    def _pack(self) -> bytes:
        return _B8.pack(
            self.protocol_version, self.hw_version_major, self.hw_version_minor,
            self.hw_version_variant, self.fw_version_major, self.fw_version_minor,
            self.fw_version_revision, self.fw_version_unreleased,
        )


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """0x001 (drive -> host, cyclic, default 100 ms). ``axis_error``: :class:`AxisError` bits.
    Unknown ``axis_state`` / ``procedure_result`` values decode as plain ints."""

    axis_error: int
    axis_state: AxisState | int
    procedure_result: ProcedureResult | int
    trajectory_done: bool
    CMD_ID: ClassVar[CmdId] = CmdId.HEARTBEAT

    def _pack(self) -> bytes:
        done = 1 if self.trajectory_done else 0
        return _HEARTBEAT_TX.pack(self.axis_error, self.axis_state, self.procedure_result, done)


@dataclass(frozen=True, slots=True)
class Estop:
    """0x002 (host -> drive): disarm with ESTOP_REQUESTED. No payload."""

    CMD_ID: ClassVar[CmdId] = CmdId.ESTOP

    def _pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class GetError:
    """0x003 (drive -> host, on RTR): active errors and the reason of the last disarm
    (both :class:`AxisError` bits)."""

    active_errors: int
    disarm_reason: int
    CMD_ID: ClassVar[CmdId] = CmdId.GET_ERROR

    def _pack(self) -> bytes:
        return _U32X2.pack(self.active_errors, self.disarm_reason)


@dataclass(frozen=True, slots=True)
class SetAxisState:
    """0x007 (host -> drive): request an axis state (u32)."""

    axis_requested_state: AxisState | int
    CMD_ID: ClassVar[CmdId] = CmdId.SET_AXIS_STATE

    def _pack(self) -> bytes:
        return _U32_TX.pack(self.axis_requested_state)


@dataclass(frozen=True, slots=True)
class GetEncoderEstimates:
    """0x009 (drive -> host, cyclic, default 10 ms): position [turns], velocity [turns/s]."""

    pos_turns: float
    vel_turns_s: float
    CMD_ID: ClassVar[CmdId] = CmdId.GET_ENCODER_ESTIMATES

    def _pack(self) -> bytes:
        return _F32X2.pack(self.pos_turns, self.vel_turns_s)


@dataclass(frozen=True, slots=True)
class SetControllerMode:
    """0x00B (host -> drive): control mode and input mode (u32 each)."""

    control_mode: ControlMode | int
    input_mode: InputMode | int
    CMD_ID: ClassVar[CmdId] = CmdId.SET_CONTROLLER_MODE

    def _pack(self) -> bytes:
        return _U32X2.pack(self.control_mode, self.input_mode)


@dataclass(frozen=True, slots=True)
class SetInputTorque:
    """0x00E (host -> drive): torque setpoint [N m] (TORQUE_CONTROL)."""

    torque_nm: float
    CMD_ID: ClassVar[CmdId] = CmdId.SET_INPUT_TORQUE

    def _pack(self) -> bytes:
        return _F32_TX.pack(self.torque_nm)


@dataclass(frozen=True, slots=True)
class SetLimits:
    """0x00F (host -> drive): velocity limit [turns/s] and current limit [A]."""

    velocity_limit_turns_s: float
    current_limit_a: float
    CMD_ID: ClassVar[CmdId] = CmdId.SET_LIMITS

    def _pack(self) -> bytes:
        return _F32X2.pack(self.velocity_limit_turns_s, self.current_limit_a)


@dataclass(frozen=True, slots=True)
class GetIq:
    """0x014 (drive -> host, on RTR): q-axis current setpoint and measurement [A]."""

    iq_setpoint_a: float
    iq_measured_a: float
    CMD_ID: ClassVar[CmdId] = CmdId.GET_IQ

    def _pack(self) -> bytes:
        return _F32X2.pack(self.iq_setpoint_a, self.iq_measured_a)


@dataclass(frozen=True, slots=True)
class GetTemperature:
    """0x015 (drive -> host, on RTR): FET and motor temperatures [degC]."""

    fet_temperature_c: float
    motor_temperature_c: float
    CMD_ID: ClassVar[CmdId] = CmdId.GET_TEMPERATURE

    def _pack(self) -> bytes:
        return _F32X2.pack(self.fet_temperature_c, self.motor_temperature_c)


@dataclass(frozen=True, slots=True)
class Reboot:
    """0x016 (host -> drive): reboot / save / erase configuration / DFU (1 byte)."""

    action: RebootAction | int = RebootAction.REBOOT
    CMD_ID: ClassVar[CmdId] = CmdId.REBOOT

    def _pack(self) -> bytes:
        return _U8.pack(self.action)


@dataclass(frozen=True, slots=True)
class GetBusVoltageCurrent:
    """0x017 (drive -> host, on RTR or cyclic): DC bus voltage [V] and current [A]."""

    bus_voltage_v: float
    bus_current_a: float
    CMD_ID: ClassVar[CmdId] = CmdId.GET_BUS_VOLTAGE_CURRENT

    def _pack(self) -> bytes:
        return _F32X2.pack(self.bus_voltage_v, self.bus_current_a)


@dataclass(frozen=True, slots=True)
class ClearErrors:
    """0x018 (host -> drive): clear errors; ``identify`` blinks the LED (1 byte; an empty
    payload, as older hosts send, decodes as ``identify=False``)."""

    identify: bool = False
    CMD_ID: ClassVar[CmdId] = CmdId.CLEAR_ERRORS

    def _pack(self) -> bytes:
        return b"\x01" if self.identify else b"\x00"


@dataclass(frozen=True, slots=True)
class GetTorques:
    """0x01C (drive -> host, on RTR or cyclic): torque target and estimate [N m]."""

    torque_target_nm: float
    torque_estimate_nm: float
    CMD_ID: ClassVar[CmdId] = CmdId.GET_TORQUES

    def _pack(self) -> bytes:
        return _F32X2.pack(self.torque_target_nm, self.torque_estimate_nm)


Message = (
    GetVersion | Heartbeat | Estop | GetError | SetAxisState | GetEncoderEstimates
    | SetControllerMode | SetInputTorque | SetLimits | GetIq | GetTemperature | Reboot
    | GetBusVoltageCurrent | ClearErrors | GetTorques
)

#: Commands a host may request with a remote (RTR) frame; the drive answers with data.
REQUESTABLE: frozenset[CmdId] = frozenset({
    CmdId.GET_VERSION, CmdId.GET_ERROR, CmdId.GET_ENCODER_ESTIMATES, CmdId.GET_IQ,
    CmdId.GET_TEMPERATURE, CmdId.GET_BUS_VOLTAGE_CURRENT, CmdId.GET_TORQUES,
})


@dataclass(frozen=True, slots=True)
class RemoteRequest:
    """An RTR frame: the host asks node ``node_id`` for message ``cmd_id``."""

    node_id: int
    cmd_id: CmdId


class DecodeReason(Enum):
    """Why :func:`decode` rejected a frame."""

    BAD_ID = "arbitration id is not an 11-bit id"
    UNKNOWN_COMMAND = "command id not implemented by this codec"
    BAD_LENGTH = "payload shorter than its signals or longer than 8 bytes"
    NON_FINITE = "a float signal is NaN or infinite"
    NOT_REQUESTABLE = "remote frame for a command that is not a Get_* message"


@dataclass(frozen=True, slots=True)
class DecodeError:
    """A rejected frame (a value, never raised)."""

    arbitration_id: int
    reason: DecodeReason
    length: int


def _dec_floats2(cls: Callable[[float, float], Message]) -> Callable[[bytes, bool], Message | None]:
    unpack = _F32X2.unpack_from

    def dec(data: bytes, allow_non_finite: bool) -> Message | None:
        a, b = unpack(data)
        if not allow_non_finite and not (isfinite(a) and isfinite(b)):
            return None
        return cls(a, b)

    return dec


def _dec_torque(data: bytes, allow_non_finite: bool) -> Message | None:
    (t,) = _F32_RX.unpack_from(data)
    return SetInputTorque(t) if allow_non_finite or isfinite(t) else None


def _dec_heartbeat(data: bytes, allow_non_finite: bool) -> Message:
    err, state, result, flags = _HEARTBEAT_RX.unpack_from(data)
    return Heartbeat(
        err, _AXIS_STATES.get(state, state), _PROCEDURE_RESULTS.get(result, result),
        bool(flags & 1),
    )


def _dec_axis_state(data: bytes, allow_non_finite: bool) -> Message:
    (state,) = _U32_RX.unpack_from(data)
    return SetAxisState(_AXIS_STATES.get(state, state))


def _dec_controller_mode(data: bytes, allow_non_finite: bool) -> Message:
    cm, im = _U32X2.unpack_from(data)
    return SetControllerMode(_CONTROL_MODES.get(cm, cm), _INPUT_MODES.get(im, im))


def _dec_reboot(data: bytes, allow_non_finite: bool) -> Message:
    (action,) = _U8.unpack_from(data)
    return Reboot(_REBOOT_ACTIONS.get(action, action))


class _Codec(NamedTuple):
    dbc_length: int  # length the encoder emits (and the DBC declares)
    min_length: int  # shortest payload the decoder accepts
    decode: Callable[[bytes, bool], Message | None]  # None: non-finite float


_CODECS: dict[int, _Codec] = {
    CmdId.GET_VERSION: _Codec(8, 8, lambda d, _: GetVersion(*_B8.unpack_from(d))),
    CmdId.HEARTBEAT: _Codec(8, 7, _dec_heartbeat),
    CmdId.ESTOP: _Codec(0, 0, lambda d, _: Estop()),
    CmdId.GET_ERROR: _Codec(8, 8, lambda d, _: GetError(*_U32X2.unpack_from(d))),
    CmdId.SET_AXIS_STATE: _Codec(8, 4, _dec_axis_state),
    CmdId.GET_ENCODER_ESTIMATES: _Codec(8, 8, _dec_floats2(GetEncoderEstimates)),
    CmdId.SET_CONTROLLER_MODE: _Codec(8, 8, _dec_controller_mode),
    CmdId.SET_INPUT_TORQUE: _Codec(8, 4, _dec_torque),
    CmdId.SET_LIMITS: _Codec(8, 8, _dec_floats2(SetLimits)),
    CmdId.GET_IQ: _Codec(8, 8, _dec_floats2(GetIq)),
    CmdId.GET_TEMPERATURE: _Codec(8, 8, _dec_floats2(GetTemperature)),
    CmdId.REBOOT: _Codec(1, 1, _dec_reboot),
    CmdId.GET_BUS_VOLTAGE_CURRENT: _Codec(8, 8, _dec_floats2(GetBusVoltageCurrent)),
    CmdId.CLEAR_ERRORS: _Codec(1, 0, lambda d, _: ClearErrors(bool(d[0]) if d else False)),
    CmdId.GET_TORQUES: _Codec(8, 8, _dec_floats2(GetTorques)),
}


def make_id(node_id: int, cmd_id: int) -> int:
    """``node_id << 5 | cmd_id``; raises :class:`EncodeError` outside 0..63 / 0..31."""
    if not (0 <= node_id <= MAX_NODE_ID and 0 <= cmd_id <= 0x1F):
        raise EncodeError(f"node id {node_id} / command {cmd_id} out of range (0..63 / 0..31)")
    return node_id << 5 | cmd_id


def split_id(arbitration_id: int) -> tuple[int, int]:
    """``(node_id, cmd_id)`` of an 11-bit arbitration id."""
    return (arbitration_id >> 5) & MAX_NODE_ID, arbitration_id & 0x1F


def encode(msg: Message, node_id: int) -> tuple[int, bytes]:
    """``(arbitration_id, data)`` of a data frame carrying ``msg`` for ``node_id``.

    Raises :class:`EncodeError` for a node id outside 0..63 or a value the field cannot hold
    (integer out of range, float beyond binary32 range). NaN and infinities are encoded as
    such: refusing a non-finite setpoint is the safety layer's job, and emulators use them to
    inject faults.
    """
    if not 0 <= node_id <= MAX_NODE_ID:
        raise EncodeError(f"node id {node_id} out of range 0..63")
    try:
        data = msg._pack()
    except (struct.error, OverflowError, TypeError) as exc:
        raise EncodeError(f"{type(msg).__name__} cannot be encoded: {exc}") from exc
    return node_id << 5 | msg.CMD_ID, data


def input_torque_data(torque_nm: float) -> bytes:
    """Set_Input_Torque's data field, as ``encode(SetInputTorque(torque_nm), node)[1]``: the
    per-tick command without the message object (``struct.error``/``OverflowError`` beyond
    binary32's range, where ``encode`` raises :class:`EncodeError`)."""
    return _F32_TX.pack(torque_nm)


def encode_request(cmd_id: CmdId, node_id: int) -> tuple[int, int]:
    """``(arbitration_id, dlc)`` of the remote (RTR) frame that asks ``node_id`` for a Get_*
    message; the DLC is the length of the answer. Send it with ``is_remote_frame=True``."""
    if cmd_id not in REQUESTABLE:
        raise EncodeError(f"{cmd_id!r} cannot be requested with a remote frame")
    return make_id(node_id, cmd_id), _CODECS[cmd_id].dbc_length


def decode(
    arbitration_id: int,
    data: bytes | bytearray | memoryview,
    is_remote: bool = False,
    *,
    allow_non_finite: bool = False,
) -> Message | RemoteRequest | DecodeError:
    """The message in one received frame, or a :class:`DecodeError` value; never raises.

    ``is_remote``: the frame is an RTR request (its data is ignored). The node id is
    ``split_id(arbitration_id)[0]``; filter on it before decoding.
    """
    n = len(data)
    if not 0 <= arbitration_id <= 0x7FF:
        return DecodeError(arbitration_id, DecodeReason.BAD_ID, n)
    cmd = arbitration_id & 0x1F
    codec = _CODECS.get(cmd)
    if codec is None:
        return DecodeError(arbitration_id, DecodeReason.UNKNOWN_COMMAND, n)
    if is_remote:
        if cmd not in REQUESTABLE:
            return DecodeError(arbitration_id, DecodeReason.NOT_REQUESTABLE, n)
        return RemoteRequest(arbitration_id >> 5, _CMD_IDS[cmd])
    if n < codec.min_length or n > MAX_DLC:
        return DecodeError(arbitration_id, DecodeReason.BAD_LENGTH, n)
    msg = codec.decode(data, allow_non_finite)  # type: ignore[arg-type]
    if msg is None:
        return DecodeError(arbitration_id, DecodeReason.NON_FINITE, n)
    return msg


def dbc_length(cmd_id: CmdId) -> int:
    """Payload length the encoder emits for ``cmd_id`` (the DBC's message length)."""
    return _CODECS[cmd_id].dbc_length


def dbc_file() -> Traversable:
    """The shipped DBC (package data) describing these frames for nodes 0 and 1."""
    return files(__package__) / DBC_RESOURCE
