"""The vehicle's state as the MAVLink side encodes it: the vehicle hands a frozen
:class:`VehicleState` over at each telemetry tick (50 Hz) and :func:`encode_telemetry` turns it
into the published :class:`~onboard.mavlink.vehicle_api.Telemetry`: MAV_STATE, the SYS_STATUS
sensor bits, GPS_FIX_TYPE, the position as latitude/longitude, ESTIMATOR_STATUS, the
NAMED_VALUE_FLOAT names. :class:`PublishedTelemetry` holds the last one for the endpoint's
threads and makes it stale-safe when the loop stops ticking.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

from onboard.drivers.drive_types import DriveSnapshot
from onboard.drivers.imu import ImuSnapshot
from onboard.estimation import Estimate, EstimatorParams, SensorStats
from onboard.failsafes.checks import VehicleHealth
from onboard.mavlink.estimator_status import estimator_status
from onboard.mavlink.vehicle_api import (
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    SensorHealth,
    Telemetry,
    stale_safe,
)
from onboard.msgs import Reference
from onboard.protocols.nmea import Gga
from onboard.sensors.geo import GeoOrigin

GPS_FIX_BY_QUALITY = {0: 1, 1: 3, 2: 4, 4: 6, 5: 5}  # GGA quality -> GPS_FIX_TYPE
TELEMETRY_STALE_S = 0.5  # wall time without a tick: telemetry goes stale-safe (a lockstep
# period whose frames were lost waits 0.25 s and still ticks; a live loop ticks every 2 ms)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """One telemetry tick of the vehicle: its decisions and its devices' last samples."""

    time_s: float
    armed: bool
    custom_mode: int
    mission_segments: int
    mission_run: int
    mission_segment: int
    health: VehicleHealth
    prearm_ok: bool
    rtk_fix_min: int
    """``ARM_RTK_MIN``: the lowest GGA fix quality that counts as a healthy GPS."""
    estimate: Estimate
    estimator_stats: Mapping[str, SensorStats]
    estimator_params: EstimatorParams
    ekf_failsafe_engaged: bool
    imu: ImuSnapshot | None
    gga: Gga | None
    drive: DriveSnapshot
    """The long-axis drive's snapshot (its bus voltage and current are the battery's)."""
    torque_nm: float
    reference: Reference
    reference_phi_rad: float
    controller: str
    diagnostics: Mapping[str, float]


def encode_telemetry(state: VehicleState, previous: Telemetry, origin: GeoOrigin) -> Telemetry:
    """``previous`` (home, loop statistics) updated with ``state``; the position is ``origin``
    moved ``x_m`` along the course heading (the origin itself until the estimate is ready)."""
    est, health, gga, drive = state.estimate, state.health, state.gga, state.drive
    lat, lon = origin.to_lat_lon(*origin.to_north_east(est.x_m if est.health.ready else 0.0,
                                                       0.0))
    status = MAV_STATE_ACTIVE if state.armed else MAV_STATE_STANDBY
    if health.estimator_diverged or not all(health.drives_healthy) or state.ekf_failsafe_engaged:
        status = MAV_STATE_CRITICAL if state.armed else status
    imu = state.imu
    sensors = SensorHealth(
        imu_present=imu is not None and imu.found,
        imu_healthy=imu is not None and imu.healthy,
        gps_present=gga is not None,
        gps_healthy=health.rtk_fix_quality >= state.rtk_fix_min,
        motors_present=all(health.drives_found),
        motors_healthy=all(health.drives_healthy) and not any(health.drive_errors),
        estimator_healthy=(est.health.ready and not est.health.diverged
                           and not state.ekf_failsafe_engaged),
        prearm_ok=state.prearm_ok,
    )
    return replace(
        previous,
        time_s=state.time_s,
        armed=state.armed,
        custom_mode=state.custom_mode,
        system_status=status,
        mission_items=2 * state.mission_segments,
        mission_run=state.mission_run,
        mission_segment=state.mission_segment,
        x_m=_finite_or(est.x_m, 0.0),
        vx_m_s=_finite_or(est.xd_m_s, 0.0),
        phi_rad=_finite_or(est.phi_rad, 0.0),
        phid_rad_s=_finite_or(est.phid_rad_s, 0.0),
        lat_deg=lat,
        lon_deg=lon,
        alt_m=origin.altitude_msl_m,
        gps_fix_type=GPS_FIX_BY_QUALITY.get(health.rtk_fix_quality, 0),
        gps_satellites=(gga.satellites or 0) if gga is not None else 0,
        gps_hdop=(gga.hdop or 0.0) if gga is not None else 0.0,
        battery_voltage_v=drive.bus_voltage_v if drive.bus_voltage_v is not None else math.nan,
        battery_current_a=drive.bus_current_a if drive.bus_current_a is not None else math.nan,
        torque_nm=state.torque_nm,
        reference_x_m=state.reference.x_m,
        reference_v_m_s=state.reference.xd_m_s,
        reference_phi_rad=state.reference_phi_rad,
        sensors=sensors,
        estimator=estimator_status(est, state.estimator_stats, state.estimator_params,
                                   state.ekf_failsafe_engaged),
        controller=state.controller,
        diagnostics=tuple((k[:10], v) for k, v in state.diagnostics.items()),
    )


class PublishedTelemetry:
    """The vehicle's last :class:`Telemetry`, read by the endpoint's threads (one reference,
    swapped whole), home at ``origin``."""

    def __init__(self, origin: GeoOrigin, wall_fn: Callable[[], float] = time.monotonic) -> None:
        self._origin = origin
        self._wall_fn = wall_fn
        self._telemetry = Telemetry(home_lat_deg=origin.lat_deg, home_lon_deg=origin.lon_deg,
                                    home_alt_m=origin.altitude_msl_m,
                                    home_heading_deg=origin.heading_deg)
        self._tick_wall_s = wall_fn()  # when the last tick ran (stale telemetry after it)

    def ticked(self) -> None:
        """A control tick runs now (the telemetry is current again)."""
        self._tick_wall_s = self._wall_fn()

    def publish(self, state: VehicleState) -> None:
        self._telemetry = encode_telemetry(state, self._telemetry, self._origin)

    def disarmed(self) -> None:
        """Published at once on a disarm (before the next telemetry tick)."""
        self._telemetry = replace(self._telemetry, armed=False, system_status=MAV_STATE_STANDBY)

    def loop_stats(self, period_p99_us: float, overruns: int, load_pct: float) -> None:
        """Loop statistics for SYS_STATUS."""
        self._telemetry = replace(self._telemetry, loop_period_p99_us=period_p99_us,
                                  loop_overruns=overruns, loop_load_pct=load_pct)

    def current(self) -> Telemetry:
        """The last tick's snapshot; stale-safe (sensors unhealthy, CRITICAL) once no tick has
        run for ``TELEMETRY_STALE_S``: the health it holds is no longer known."""
        if self._wall_fn() - self._tick_wall_s > TELEMETRY_STALE_S:
            return stale_safe(self._telemetry)
        return self._telemetry


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default
