"""What the estimator hands out: the estimate, its health, per-sensor statistics, fusion results.

State vector (SI; signs as in docs/paper.md section 1): ``s = [x, xd, phi, phid, d, b, c]`` with
``x`` the forward position of the shell centre (m, local frame), ``phi`` the ABSOLUTE pendulum
angle (rad), ``d`` a disturbance acceleration on the x-row (m/s^2), ``b`` the drive encoder
offset (rad), calibrated at start-up and tracked as a slow random walk (odometry slip), and
``c`` the IMU's pitch error (rad), a first-order Gauss-Markov process (an AHRS's slowly
wandering attitude error).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

from onboard.msgs import PlanarState

IX, IXD, IPHI, IPHID, ID, IB, IC = range(7)
STATE_DIM = 7


class Fusion(enum.Enum):
    """What happened to one measurement."""

    ACCEPTED = "accepted"
    """Passed the gate and was fused."""
    REJECTED = "rejected"
    """Failed the chi-square gate; the state is unchanged."""
    INVALID = "invalid"
    """Non-finite value, time or sigma (or a numerically failed update); refused and counted."""
    IGNORED = "ignored"
    """Not usable now: before initialisation, older than the history, or from the future."""
    HELD = "held"
    """Kept for initialisation (first IMU / RTK sample while waiting for the other)."""
    RESET = "reset"
    """Used to (re)initialise state: start-up, encoder calibration, RTK position reset."""


@dataclass(frozen=True, slots=True)
class SensorStats:
    """Innovation statistics of one measurement stream.

    ``nis_mean`` is the running mean of the normalised innovation squared ``y' S^-1 y`` of the
    accepted samples (consistent filter: about the measurement's dof); ``nis_recent`` is an
    exponentially weighted mean over every gated sample (capped), used for divergence."""

    accepted: int
    rejected: int
    invalid: int
    ignored: int
    nis_mean: float
    nis_recent: float
    dof_recent: float
    """Exponentially weighted mean dof of the samples in ``nis_recent``."""


class EstimatorHealth(NamedTuple):
    """Flags and counters for the loop, safety and STATUSTEXT (a counter change = an event).

    Immutable; a NamedTuple, as :class:`Estimate`: built every tick, ~5x cheaper to construct
    than a frozen dataclass."""

    initialised: bool
    """First IMU and RTK samples received; the state exists."""
    encoder_calibrated: bool
    """Encoder offset calibrated so that ``theta = x / R``."""
    ready: bool
    """Initialised, calibrated, covariances below the ready thresholds, not diverged, not
    inconsistent and no sensor locked out."""
    rtk_ok: bool
    imu_ok: bool
    encoder_ok: bool
    """Last accepted sample of the sensor within its timeout."""
    dead_reckoning: bool
    """Initialised without a recently accepted RTK fix (encoders + IMU only)."""
    diverged: bool
    """State/covariance non-finite or too large: the filter itself has failed."""
    inconsistent: bool
    """IMU or encoder NIS persistently huge (5 s window): a sensor disagrees with the model
    (a stuck IMU, a wrong mounting sign, or the rolling model broken by flight and soft
    ground). Refuses arming; while armed it is a warning, not a disarm."""
    last_encoder_s: float | None
    last_imu_s: float | None
    last_rtk_s: float | None
    """Measurement time of the last accepted sample (None if none yet)."""
    rtk_rejecting_s: float
    """How long RTK position fixes have been rejected without interruption (0 if not)."""
    rtk_reacquire_resets: int
    """Position resets by the first good fix after an outage."""
    rtk_jump_resets: int
    """Declared RTK jumps (persistent rejection) followed by a reset to RTK."""
    disturbed: bool = False
    """Rolling contact broken now (impact or flight seen by the IMU): noises inflated."""
    lockout: str = ""
    """The sensors ("imu", "encoder", "rtk", comma-separated) still delivering with no sample
    accepted for longer than their ``*_lockout_s``; empty when none (the estimate is then
    not to be trusted: the vehicle's estimator failsafe acts on it)."""
    imu_resets: int = 0
    encoder_resets: int = 0
    """Lockout resets of ``phi, phid`` from the IMU and of ``b, xd`` from the encoder."""
    disturbed_events: int = 0
    """Disturbed-contact episodes begun (impacts, flights)."""


class Estimate(NamedTuple):
    """The estimated planar state at ``t_s`` with 1-sigma uncertainties and health.

    ``sigma`` is ``(x_m, xd_m_s, phi_rad, phid_rad_s, d_m_s2)``. Before initialisation values
    are NaN and sigmas infinite: check ``health.ready`` before giving it to a controller.
    Immutable (a NamedTuple: built every tick)."""

    t_s: float
    x_m: float
    xd_m_s: float
    phi_rad: float
    phid_rad_s: float
    d_m_s2: float
    sigma: tuple[float, float, float, float, float]
    encoder_offset_rad: float
    encoder_offset_sigma_rad: float
    health: EstimatorHealth
    imu_pitch_bias_rad: float = 0.0
    imu_pitch_bias_sigma_rad: float = 0.0

    @property
    def planar(self) -> PlanarState:
        """The state a controller takes."""
        return PlanarState(self.x_m, self.xd_m_s, self.phi_rad, self.phid_rad_s)
