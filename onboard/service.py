"""``spherepilot-onboard run``: the composition root of the autopilot service.

Opens the devices, builds the parameter store (persisted), estimator, vehicle, MAVLink
endpoint, onboard log and loop, runs until SIGINT/SIGTERM, then shuts down in order: disarm,
zero torque, drives to IDLE, stop the endpoint, close the log, save the parameters.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal, TypeVar

from onboard.control.params import controller_params
from onboard.drivers import CanDriveClient, DriveClientConfig, ImuReader, RtkReader, open_can_bus
from onboard.drivers.io_poller import IoPoller
from onboard.estimation import PlanarEstimator
from onboard.estimation.params import estimator_params, estimator_params_from_store
from onboard.failsafes.checks import SAFETY_PARAMS
from onboard.failsafes.device_watch import (
    DEVICE_WATCH_PARAMS,
    DevicesGone,
    DeviceWatch,
    device_probes,
)
from onboard.failsafes.estimator import EKF_FAILSAFE_PARAMS
from onboard.failsafes.loop_watchdog import LoopWatchdog
from onboard.log import LogWriter
from onboard.log.recording import LOG_PARAMS, WINDOW_S, ArmedRecording
from onboard.loop.clock import Clock, LockstepClock, WallClock, try_realtime_scheduling
from onboard.loop.control_loop import LOOP_PARAMS, ControlLoop, OverrunWindow
from onboard.mavlink.endpoint import MavlinkEndpoint
from onboard.mavlink.signing import SigningConfig, read_key_file
from onboard.mavlink.signing_store import TimestampStore
from onboard.modes import MODE_PARAMS
from onboard.msgs import Reference
from onboard.params import ParamStore
from onboard.protocols.odrive_can import AxisState
from onboard.sensors.failure_injection import FAILURE_PARAMS
from onboard.setup.config import VehicleConfig
from onboard.setup.devices import DeviceConfig
from onboard.support.errors import ConfigError
from onboard.vehicle import LONG_AXIS_NODE, Devices, Vehicle

log = logging.getLogger("spherepilot.onboard")
LOG_COLUMNS = (
    ("t_s", "s"), ("x_m", "m"), ("xd_m_s", "m/s"), ("phi_rad", "rad"), ("phid_rad_s", "rad/s"),
    ("d_m_s2", "m/s/s"), ("x_ref_m", "m"), ("v_ref_m_s", "m/s"), ("a_ref_m_s2", "m/s/s"),
    ("torque_nm", "N.m"), ("enc_pos_rad", "rad"), ("enc_vel_rad_s", "rad/s"),
    ("imu_pitch_rad", "rad"), ("armed", ""), ("mode", ""), ("compute_us", "us"),
    ("mono_s", "s"), ("enc_age_us", "us"), ("enc_frames", ""), ("late_frames", ""),
)
DIAGNOSTIC_COLUMNS = ("S", "S1", "S2", "Sd1", "Sd2", "mu1", "mu2", "eta1", "eta2", "u_raw",
                      "sat", "s1", "s2", "eta", "v_ref", "phi_ref", "i")
STATS_EVERY_S = 1.0
WALL_ENCODER_JITTER_S = 5e-4  # an encoder frame's reception stamp on the wall clock (1 sigma)
LOCKSTEP_BURST_S = 0.005  # wall time for the rest of a period's frames once the first came
LOCKSTEP_ANSWER_S = 0.25  # no frame of the period in this long: its frames were lost on the bus
LOCKSTEP_LOST_S = 1.0  # no answer at all for this long (wall): the simulator is gone
LOCKSTEP_MAX_OWED = 4  # late periods caught up at most (LOCKSTEP_LOST_S / LOCKSTEP_ANSWER_S)
SAVE_DEBOUNCE_S = 0.5
_Device = TypeVar("_Device", CanDriveClient, ImuReader, RtkReader)


class SimTime:
    """Vehicle time as the drivers see it in lockstep (set by the loop each tick)."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


@dataclass
class ServiceOptions:
    """``signing_key`` (32 raw bytes) wins over the configuration's ``[signing] key`` file;
    the configuration also says whether unsigned reads are admitted and where the signing
    timestamp persists."""

    config: VehicleConfig
    devices: DeviceConfig
    signing_key: bytes | None = None


def signing_setup(options: ServiceOptions) -> tuple[SigningConfig | None, TimestampStore | None]:
    """The endpoint's signing policy and timestamp store (None, None: signing is off)."""
    config = options.config
    key = options.signing_key
    if key is None and config.signing_key_path is not None:
        key = read_key_file(config.signing_key_path)
    if key is None:
        if config.signing_allow_unsigned_read:
            log.warning("signing: allow_unsigned_read without a key has no effect")
        return None, None
    try:
        policy = SigningConfig(key, allow_unsigned_readonly=config.signing_allow_unsigned_read)
    except ValueError as exc:
        raise ConfigError(f"bad signing key: {exc}") from exc
    path = config.signing_timestamp_path
    store = TimestampStore(path) if path is not None else None
    log.info("signing: on (unsigned reads %s; timestamp in %s)",
             "admitted" if policy.allow_unsigned_readonly else "refused", path)
    return policy, store


def all_params() -> ParamStore:
    """Every parameter of the vehicle, registered in one store."""
    store = ParamStore()
    for group in (controller_params(), SAFETY_PARAMS, MODE_PARAMS, LOOP_PARAMS,
                  estimator_params(), EKF_FAILSAFE_PARAMS, FAILURE_PARAMS,
                  DEVICE_WATCH_PARAMS, LOG_PARAMS):
        store.register(group)
    return store


class ParamSaver:
    """Saves the store to its file shortly after changes (never from the loop thread)."""

    def __init__(self, store: ParamStore, path: Path) -> None:
        self._store, self._path = store, path
        self._timer: threading.Timer | None = None
        self._lock = threading.Lock()
        store.subscribe("", lambda name, value: self.schedule())

    def schedule(self) -> None:
        with self._lock:
            if self._timer is None:
                self._timer = threading.Timer(SAVE_DEBOUNCE_S, self.save)
                self._timer.daemon = True
                self._timer.start()

    def save(self) -> None:
        with self._lock:
            self._timer = None
        try:
            self._store.save(self._path)
        except OSError as exc:
            log.error("parameters not saved to %s: %s", self._path, exc)


def run_service(options: ServiceOptions) -> int:
    """Run until SIGINT/SIGTERM; returns the exit status."""
    config, devices = options.config, options.devices
    if devices.can is None:
        raise ConfigError("no CAN bus configured: the drives are needed to run")
    signing, signing_store = signing_setup(options)
    store = all_params()
    saver = None
    if config.params_path is not None:
        config.params_path.parent.mkdir(parents=True, exist_ok=True)
        if config.params_path.exists():
            report = store.load(config.params_path)
            log.info("parameters: %s", report.summary())
        saver = ParamSaver(store, config.params_path)
    lockstep = devices.sim_clock == "lockstep"
    rate_hz = devices.sim_rate_hz or store.get("LOOP_RATE_HZ")
    sim_time = SimTime()
    time_fn = sim_time if lockstep else time.monotonic
    if config.realtime and not lockstep:
        log.info("scheduling: %s", try_realtime_scheduling())
    if not lockstep:
        sys.setswitchinterval(store.get("LOOP_SWITCH_US") * 1e-6)
    poller = IoPoller() if store.get("LOOP_IO_POLL") >= 1.0 else None
    bus = open_can_bus(devices.can.interface, devices.can.channel, devices.can.bitrate)
    opened: list[ImuReader | RtkReader] = []
    # in lockstep the drive client keeps its thread (the lockstep clock waits on it) and the
    # loop drains the serial ports once a period's frames came: the simulator writes the
    # period's IMU and RTK bytes first, so every tick fuses its own samples, however loaded
    # the machine (reader threads fell up to 1.8 s behind at load 8)
    drives = _read_by(None if lockstep else poller,
                      CanDriveClient(bus, drive_config(store, devices.drives), time_fn=time_fn,
                                     bus_time_fn=None if lockstep else time.time))
    try:
        imu = rtk = None
        if devices.imu is not None:
            imu = _read_by(poller, ImuReader.open(
                devices.imu.port, devices.imu.baud, time_fn=time_fn, start=False,
                timeout_s=store.get("FS_IMU_TIMEOUT")))
            opened.append(imu)
        if devices.rtk is not None:
            rtk = _read_by(poller, RtkReader.open(
                devices.rtk.port, devices.rtk.baud, time_fn=time_fn, start=False,
                timeout_s=store.get("FS_RTK_TIMEOUT")))
            opened.append(rtk)
        if poller is not None:
            log.info("I/O: the loop thread reads %d devices (selector); switch interval "
                     "%.0f us", poller.sources, sys.getswitchinterval() * 1e6)
        estimator = PlanarEstimator(
            estimator_params_from_store(store, encoder_sign=config.mounting.encoder_sign,
                                        encoder_time_jitter_s=0.0 if lockstep
                                        else WALL_ENCODER_JITTER_S)
        )
        vehicle = Vehicle(config, Devices(drives, imu, rtk, devices.drives), estimator, store,
                          rate_hz=rate_hz, stamp_by_reception=not lockstep)
        endpoint = MavlinkEndpoint(vehicle, store, config.mavlink_urls, sysid=config.sysid,
                                   signing_key=signing, signing_store=signing_store)
        vehicle._statustext = endpoint.push_statustext
        return _run(vehicle, endpoint, drives, config, lockstep, rate_hz, sim_time, poller)
    finally:
        for reader in opened:
            reader.close()
        drives.close()
        bus.shutdown()
        if poller is not None:
            poller.close()
        if saver is not None:
            saver.save()


def drive_config(store: ParamStore, nodes: tuple[int, ...]) -> DriveClientConfig:
    """The drive client's timeouts from the ``FS_*`` parameters (seconds of vehicle time)."""
    return DriveClientConfig(nodes=nodes, encoder_timeout_s=store.get("FS_ENC_TIMEOUT"),
                             heartbeat_timeout_s=store.get("FS_HB_TIMEOUT"),
                             encoder_late_s=store.get("FS_ENC_LATE"))


def _read_by(poller: IoPoller | None, device: _Device) -> _Device:
    """The loop's poller reads ``device`` if it can; otherwise its own thread does."""
    if poller is None or not poller.add(device):
        device.start()
    return device


def _run(vehicle: Vehicle, endpoint: MavlinkEndpoint, drives: CanDriveClient,
         config: VehicleConfig, lockstep: bool, rate_hz: float, sim_time: SimTime,
         poller: IoPoller | None = None) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.set())
    timer_holder: list[ControlLoop] = []
    tick_start = [math.nan]
    writer = _open_log(config, vehicle, "wait" if lockstep else "drop",
                       lambda: timer_holder[0].timer.last_compute_s if timer_holder else 0.0,
                       tick_start)
    clock: Clock
    if lockstep:
        wait_for_step = _lockstep_waiter(drives, vehicle.devices.nodes)
        clock = LockstepClock(rate_hz, wait_for_step, LOCKSTEP_ANSWER_S,
                              lost_after_s=LOCKSTEP_LOST_S)
    else:
        clock = WallClock(rate_hz, wait_until=poller.wait_until if poller else None)
    watchdog = None
    if not lockstep:
        watchdog = LoopWatchdog(0.2, lambda silence: _stall(vehicle, drives, silence))
    stats_every = max(1, round(STATS_EVERY_S * rate_hz))
    ticks = [0]
    store = vehicle.params
    window = OverrunWindow(store.get("LOOP_OVR_WIN"), int(store.get("LOOP_OVR_MAX")),
                           1.0 / rate_hz)

    def tick(t_s: float) -> None:
        tick_start[0] = time.monotonic()
        sim_time.now_s = t_s
        if poller is not None:
            poller.drain()
        vehicle.tick(t_s)
        if watchdog is not None:
            watchdog.kick(vehicle.armed)
        ticks[0] += 1
        if ticks[0] % stats_every == 0:
            s = loop.stats()
            window.window_s = store.get("LOOP_OVR_WIN")
            window.max_overruns = int(store.get("LOOP_OVR_MAX"))
            vehicle.loop_healthy = window.update(time.monotonic(), s.overruns, s.period_p99_us)
            vehicle.publish_loop_stats(s.period_p99_us, s.overruns, s.load_pct)

    loop = ControlLoop(clock, tick, on_clock_lost=lambda: _clock_lost(vehicle))
    timer_holder.append(loop)
    status = [0]

    def gone(reason: str) -> None:  # devices gone: tell the GCS, exit 1 for the supervisor
        endpoint.push_statustext(2, f"Devices gone ({reason}): restarting")
        time.sleep(0.5)  # the scheduler sends it first
        status[0] = 1
        stop.set()

    device_watch = DeviceWatch(
        DevicesGone(device_probes(drives, vehicle.devices.imu, vehicle.devices.rtk)),
        ticks=lambda: ticks[0], armed=lambda: vehicle.armed, on_gone=gone,
        exit_after_s=lambda: vehicle.params.get("FS_DEV_EXIT"))
    endpoint.start()
    device_watch.start()
    if watchdog is not None:
        watchdog.start()
    log.info("running at %g Hz on the %s clock", rate_hz, "lockstep" if lockstep else "wall")
    _freeze_heap()
    try:
        loop.run(stop.is_set)
    finally:
        device_watch.stop()
        vehicle.shutdown()
        log.info("loop stats %s", json.dumps(loop.run_stats()))
        if watchdog is not None:
            watchdog.stop()
        endpoint.stop()
        if writer is not None:
            writer.close()
    return status[0]


def _freeze_heap() -> None:
    """Collect once, then move every object alive now (modules, numpy, pymavlink's tables:
    ~95,000 objects) out of the collector's reach. A full collection walks them all with the
    interpreter lock held, whatever the switch interval: 50-150 ms on this machine, in any
    thread, at an allocation nobody chose (measured: the 73-220 ms loop stalls of the
    real-time runs). Later collections see only objects made while running."""
    gc.collect()
    gc.freeze()
    log.info("heap frozen: %d objects out of the collector's reach", gc.get_freeze_count())


def _lockstep_waiter(drives: CanDriveClient, nodes: tuple[int, ...]) -> Callable[[float], bool]:
    """``wait(timeout_s) -> bool``: the simulator answered the last torque command.

    It answers every command with one encoder frame per drive, in ascending node order, so
    the highest node's frame means the whole period has arrived. A drive that is rebooting
    sends none: then any other drive's frame marks the period too. After an unanswered wait
    (the clock ticked on without it) the late period may still come: the next wait takes it
    together with the new one, so the vehicle never runs a period behind its data."""
    order = sorted(nodes, reverse=True)
    seen = {n: drives.encoder_frames(n) for n in order}
    owed = [0]  # unanswered waits whose periods may still arrive

    def refresh() -> bool:
        for n in order:
            seen[n] = drives.encoder_frames(n)
        return True

    def wait(timeout_s: float) -> bool:
        # Any node's frame starts the period's burst (a frame lost on the bus or a rebooting
        # drive must not cost a long wait); the highest node's frame ends it.
        if not drives.wait_for_any_encoder(seen, timeout_s):
            owed[0] = min(owed[0] + 1, LOCKSTEP_MAX_OWED)
            return False
        if owed[0]:
            drives.wait_for_any_encoder({n: c + owed[0] for n, c in seen.items()},
                                        LOCKSTEP_ANSWER_S)
            owed[0] = 0
        else:
            last = order[0]
            drives.wait_for_encoder_count(last, LOCKSTEP_BURST_S, seen[last])
        return refresh()

    return wait


def _open_log(
    config: VehicleConfig,
    vehicle: Vehicle,
    on_full: Literal["drop", "wait"],
    compute_s: Callable[[], float],
    tick_start: list[float] | None = None,
) -> LogWriter | None:
    """The onboard log (one file per service run); ``compute_s`` gives the previous tick's
    compute time, ``tick_start[0]`` this tick's start (``time.monotonic``, shared by every
    process of the machine: the simulator's truth log has it too). ``enc_age_us``: drive 0's
    newest encoder estimate's age at the tick; ``late_frames``: late encoder estimates of
    every drive so far."""
    if config.log_dir is None:
        return None
    config.log_dir.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    columns = [*LOG_COLUMNS, *((f"diag_{n}", "") for n in DIAGNOSTIC_COLUMNS)]
    writer = LogWriter(config.log_dir / f"onboard-{stamp}.splog", columns, on_full=on_full,
                       meta={"controller": vehicle.controller.name})

    nans = (math.nan,) * len(DIAGNOSTIC_COLUMNS)
    recording = ArmedRecording(writer.append, vehicle.params,
                               round(WINDOW_S / vehicle.dt_s))  # armed + 2 s around (LOG_DISARMED)

    start = tick_start if tick_start is not None else [math.nan]

    def row(t_s: float, torque: float, reference: Reference, diag: dict[str, float]) -> None:
        est = vehicle.estimator.estimate()
        raw = vehicle.raw
        snaps = vehicle.snaps
        drive = snaps[0] if snaps else None
        age_us = math.nan
        if drive is not None and drive.encoder_rx_time_s is not None:
            age_us = (drive.time_s - drive.encoder_rx_time_s) * 1e6
        recording.row([
            t_s, est.x_m, est.xd_m_s, est.phi_rad, est.phid_rad_s, est.d_m_s2,
            reference.x_m, reference.xd_m_s, reference.xdd_m_s2, torque,
            raw["enc_pos_rad"], raw["enc_vel_rad_s"], raw["imu_pitch_rad"],
            1.0 if vehicle.armed else 0.0, float(vehicle.mode.number),
            compute_s() * 1e6, start[0], age_us,
            float(drive.encoder_frames) if drive is not None else math.nan,
            float(sum([d.late_frames for d in snaps])),
            *map(diag.get, DIAGNOSTIC_COLUMNS, nans),  # diag.get(name, nan), at C speed
        ], vehicle.armed)

    vehicle.log_row = row
    return writer


def _stall(vehicle: Vehicle, drives: CanDriveClient, silence_s: float) -> None:
    """The loop stalled while armed: stop the motor from the watchdog thread."""
    log.critical("control loop stalled for %.0f ms: disarming", silence_s * 1e3)
    drives.set_input_torque(LONG_AXIS_NODE, 0.0)
    drives.set_axis_state(LONG_AXIS_NODE, AxisState.IDLE)
    vehicle.request_disarm(f"control loop stalled for {silence_s * 1e3:.0f} ms")


def _clock_lost(vehicle: Vehicle) -> None:
    log.error("no encoder frame from the simulator: disarming")
    vehicle.shutdown("no encoder frame from the simulator")
