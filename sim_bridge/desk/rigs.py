"""What a desk experiment's controller is attached to: the plant with ideal sensing, or the
whole emulated robot (drives, IMU, RTK as bytes and frames) seen through the Kalman filter.

A rig answers three questions per control period: what the controller sees (``observe``),
what really happened (``truth``), and how to apply a torque for one period (``apply``).
"""

from __future__ import annotations

import math
from typing import Protocol

from onboard.estimation import EstimatorParams, PlanarEstimator
from onboard.msgs import PlanarState
from onboard.protocols import odrive_can as oc
from onboard.protocols.nmea import Gga, Gst, NmeaReader, Vtg
from onboard.protocols.xbus import ImuSample, XbusDeframer
from onboard.sensors.inputs import SensorInputs
from onboard.setup.config import Mounting
from sim_bridge.emulators.drive import Frame
from sim_bridge.plant import Course, Plant, PlantParams, PlantState
from sim_bridge.service.simulation import LONG_AXIS_NODE, SimConfig, Simulation

TWO_PI = 2.0 * math.pi
WARM_UP_MAX_S = 10.0  # the estimator must be ready within this, or the run is refused


class Rig(Protocol):
    def observe(self) -> PlanarState: ...

    def truth(self) -> PlantState: ...

    def apply(self, torque_nm: float, dt_s: float) -> None: ...


class IdealRig:
    """The plant alone; the controller sees the true state."""

    def __init__(self, params: PlantParams, course: Course) -> None:
        self.plant = Plant(params, course)
        self._state = self.plant.reset()

    def observe(self) -> PlanarState:
        s = self._state
        return PlanarState(s.x_m, s.xd_m_s, s.phi_rad, s.phid_rad_s)

    def truth(self) -> PlantState:
        return self._state

    def apply(self, torque_nm: float, dt_s: float) -> None:
        self._state = self.plant.step(torque_nm, dt_s)


class SensedRig:
    """The emulated robot of :class:`~sim_bridge.service.simulation.Simulation` with the onboard
    estimator in the loop: torque goes out as a CANSimple frame, encoder frames, Xbus and NMEA
    bytes come back and are decoded with the project's codecs, exactly as on the robot.

    The robot first sits still (drive IDLE) until the estimator is ready; that warm-up is not
    part of the experiment (``warm_up_s`` says how long it took)."""

    def __init__(self, config: SimConfig, mounting: Mounting | None = None) -> None:
        self.sim = Simulation(config)
        self.dt_s = self.sim.dt_s
        self.estimator = PlanarEstimator(EstimatorParams())
        self.inputs = SensorInputs(self.estimator, config.rtk.origin, mounting or Mounting())
        self._imu = XbusDeframer()
        self._nmea = NmeaReader()
        self._epoch: dict[type, Gga | Vtg | Gst] = {}
        self._torque_nm = 0.0
        self._torque_id = oc.make_id(LONG_AXIS_NODE, oc.CmdId.SET_INPUT_TORQUE)
        self.warm_up_s = self._warm_up()
        self._send(oc.SetControllerMode(oc.ControlMode.TORQUE_CONTROL, oc.InputMode.PASSTHROUGH))
        self._send(oc.SetAxisState(oc.AxisState.CLOSED_LOOP_CONTROL))

    def _send(self, message: oc.Message) -> None:
        arbitration_id, data = oc.encode(message, LONG_AXIS_NODE)
        self._absorb(self.sim.receive(Frame(arbitration_id, data))[0])

    def _warm_up(self) -> float:
        steps = int(WARM_UP_MAX_S / self.dt_s)
        for _ in range(steps):
            self.apply(0.0, self.dt_s)
            if self.estimator.health().ready:
                return self.sim.time_s
        raise RuntimeError(f"the estimator was not ready after {WARM_UP_MAX_S:g} s of warm-up")

    def observe(self) -> PlanarState:
        return self.estimator.estimate().planar

    def truth(self) -> PlantState:
        return self.sim.state

    def apply(self, torque_nm: float, dt_s: float) -> None:
        """Command ``torque_nm`` (one lockstep period) and fuse what the robot sends back."""
        data = oc.encode(oc.SetInputTorque(torque_nm), LONG_AXIS_NODE)[1]
        self._absorb(self.sim.receive(Frame(self._torque_id, data))[0])
        out = self.sim.step()
        now = self.sim.time_s
        self.estimator.predict(now, self._torque_nm)
        self._torque_nm = torque_nm
        for chunk in out.imu:
            for sample in self._imu.feed(chunk):
                if isinstance(sample, ImuSample):
                    self.inputs.imu(now, sample)
        for chunk in out.rtk:
            for message in self._nmea.feed(chunk):
                self._rtk_message(now, message)
        self._absorb(out.frames)

    def _rtk_message(self, now_s: float, message: Gga | Vtg | Gst) -> None:
        """GGA, VTG and GST of one epoch arrive together; fuse when the epoch is complete."""
        self._epoch[type(message)] = message
        if isinstance(message, Gst) and Gga in self._epoch:
            gga = self._epoch.pop(Gga)
            vtg = self._epoch.pop(Vtg, None)
            self._epoch.clear()
            assert isinstance(gga, Gga)
            self.inputs.rtk(now_s, gga, vtg if isinstance(vtg, Vtg) else None, message)

    def _absorb(self, frames: list[Frame]) -> None:
        for frame in frames:
            msg = oc.decode(frame.arbitration_id, frame.data, frame.is_remote)
            if isinstance(msg, oc.GetEncoderEstimates) and (
                oc.split_id(frame.arbitration_id)[0] == LONG_AXIS_NODE
            ):
                self.inputs.encoder(
                    self.sim.time_s, msg.pos_turns * TWO_PI, msg.vel_turns_s * TWO_PI
                )
