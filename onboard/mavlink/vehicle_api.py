"""The contract between the MAVLink endpoint and the vehicle (:mod:`onboard.vehicle`; both are
built and wired by :mod:`onboard.service`, the composition root).

The endpoint never reaches into the loop: it reads a frozen :class:`Telemetry` snapshot that the
loop publishes each tick, and asks for changes through :class:`VehicleCommands`, which answer
with a :class:`CommandOutcome` (MAV_RESULT plus an optional STATUSTEXT reason). Units are SI;
the forward axis of the robot is local x (NED north), phi is the pendulum pitch.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

from onboard.modes import Mission

# MAV_RESULT and MAV_STATE values, named here so the vehicle needs no pymavlink import
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 3, 4, 5


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """``result`` is a MAV_RESULT value (0 ACCEPTED, 1 TEMPORARILY_REJECTED, 2 DENIED,
    3 UNSUPPORTED, 4 FAILED); ``text`` goes out as STATUSTEXT when set."""

    result: int
    text: str | None = None


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """SYS_STATUS sensor bits, set truthfully: present / enabled / healthy per sensor."""

    imu_present: bool = False
    imu_healthy: bool = False
    gps_present: bool = False
    gps_healthy: bool = False
    motors_present: bool = False
    motors_healthy: bool = False
    estimator_healthy: bool = False
    rc_present: bool = False
    prearm_ok: bool = False
    """The arming checks pass now (SYS_STATUS PREARM_CHECK: MAVSDK's is_armable, QGC's
    "Ready")."""


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """ESTIMATOR_STATUS: ``flags`` (ESTIMATOR_STATUS_FLAGS) and the innovation test ratios
    (recent NIS over the gate: above 1 the sensor fails its check), as EKF3 reports them."""

    flags: int = 0
    vel_ratio: float = 0.0
    pos_horiz_ratio: float = 0.0
    pos_horiz_accuracy_m: float = 0.0


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One tick's published state (all fields plain numbers, safe to read from any thread)."""

    time_s: float = 0.0
    """Vehicle time since boot (simulated in lockstep)."""
    armed: bool = False
    custom_mode: int = 4
    system_status: int = 3  # MAV_STATE_STANDBY
    x_m: float = 0.0
    vx_m_s: float = 0.0
    phi_rad: float = 0.0
    phid_rad_s: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    gps_fix_type: int = 0  # GPS_FIX_TYPE (6 = RTK fixed, 5 = RTK float)
    gps_satellites: int = 0
    gps_hdop: float = 0.0
    gps_time_s: float = 0.0
    gps_speed_m_s: float = float("nan")
    """GNSS ground speed (GPS_RAW_INT ``vel``); NaN = unknown."""
    origin_lat_deg: float = float("nan")
    origin_lon_deg: float = float("nan")
    origin_alt_m: float = float("nan")
    """The configured origin of the local frame (x = north); GLOBAL_POSITION_INT is this origin
    moved ``x_m`` north. NaN = no origin configured (then the GNSS fix is reported, if any)."""
    home_lat_deg: float = float("nan")
    home_lon_deg: float = float("nan")
    home_alt_m: float = float("nan")
    home_heading_deg: float = 0.0
    """HOME_POSITION: where local x = 0 is (the course origin) and the course's +x heading
    (degrees clockwise from north). NaN = unknown."""
    mission_items: int = 0
    """Items of the loaded mission (two per segment)."""
    mission_run: int = 0
    mission_segment: int = 0
    """AUTO's starts so far and the segment it is on (== the segment count once finished)."""
    battery_voltage_v: float = float("nan")
    battery_current_a: float = float("nan")
    torque_nm: float = 0.0
    reference_x_m: float = 0.0
    reference_v_m_s: float = 0.0
    reference_phi_rad: float = 0.0
    """The pendulum reference: the nominal balance angle at the reference speed (eq. 13)."""
    loop_period_p99_us: float = 0.0
    loop_overruns: int = 0
    loop_load_pct: float = 0.0
    sensors: SensorHealth = field(default_factory=SensorHealth)
    estimator: EstimatorStatus = field(default_factory=lambda: EstimatorStatus())
    controller: str = "fai-hsmc"
    diagnostics: tuple[tuple[str, float], ...] = ()
    """Controller internals (names <= 10 chars) for NAMED_VALUE_FLOAT."""
    stale: bool = False
    """No control tick for a while (:func:`stale_safe`): nothing here is current."""


def stale_safe(t: Telemetry) -> Telemetry:
    """``t`` as it must be published when the control loop stopped ticking (the simulator or
    the drives' bus died, the loop hangs): every sensor still present but unhealthy, the
    estimator unhealthy, the system CRITICAL, as ArduPilot reports a failed sensor; the last
    values stay, marked ``stale``."""
    sensors = replace(t.sensors, imu_healthy=False, gps_healthy=False, motors_healthy=False,
                      estimator_healthy=False, prearm_ok=False)
    return replace(t, system_status=MAV_STATE_CRITICAL, sensors=sensors, stale=True)


class VehicleCommands(Protocol):
    """What the endpoint may ask of the vehicle; each call is thread-safe and quick."""

    def telemetry(self) -> Telemetry: ...

    def arm(self, arm: bool, *, force: bool = False) -> CommandOutcome: ...

    def set_mode(self, custom_mode: int) -> CommandOutcome: ...

    def change_speed(self, speed_m_s: float) -> CommandOutcome: ...

    def velocity_setpoint(self, vx_m_s: float) -> CommandOutcome: ...

    def start_mission(self) -> CommandOutcome: ...

    def upload_mission(self, mission: Mission) -> CommandOutcome: ...

    def mission(self) -> Mission: ...

    def inject_failure(self, unit: float, kind: float, instance: float) -> CommandOutcome:
        """MAV_CMD_INJECT_FAILURE into the estimator's inputs
        (:mod:`onboard.sensors.failure_injection`)."""
        ...

    def gcs_heartbeat(self, wall_time_s: float) -> None:
        """A GCS heartbeat arrived (feeds the GCS failsafe). ``wall_time_s`` is the endpoint's
        real-time clock (its ``time_fn``, ``time.monotonic`` by default), never simulated time.
        With signing on, only correctly signed heartbeats are reported."""
