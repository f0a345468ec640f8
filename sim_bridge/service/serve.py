"""``spherepilot-sim serve``: run the plant and the emulated devices until stopped.

``serve [--lockstep | --realtime] [--speedup X] [--rate-hz N] [--course {paper,flat}]
[--seed N] [--endpoints FILE] [--faults FILE] [fault flags] [--duration S]
[--free-run-after S] [--truth-log FILE] [--config FILE] [--can-interface NAME
--can-channel CHANNEL [--can-bitrate BIT_S]]``

Default clock: lockstep (what the demo and the tests use: deterministic, as fast as the client
commands). When ready, the endpoints JSON is written atomically to FILE (if given) and printed
as one line on stdout; logs go to stderr. SIGINT/SIGTERM stop it cleanly (exit 0), so does
``--duration`` (simulated seconds). Exit 1 when the service fails, 2 on bad usage.
``--free-run-after S``: in lockstep, once the client (after its first simulated second) has
gone S wall seconds without a torque command, time goes on by itself (as for a robot whose
computer died: the drives' watchdogs then act). ``--truth-log FILE``: the plant's true state
every step as a ``.splog``. ``--can-interface``/``--can-channel`` (or the ``[can]`` table of
``--config FILE``) put the emulated drives on that python-can bus instead of the built-in hub
(:mod:`sim_bridge.service.sim_can`).
Fault flags and the fault file: :mod:`sim_bridge.service.faults`.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from sim_bridge.service.faults import FaultConfig, FaultConfigError, faults_from_flags, load_faults
from sim_bridge.service.simulation import COURSES, SimConfig


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a probability in 0..1")
    return value


def add_serve_parser(sub: Any) -> None:
    """Register the ``serve`` subcommand on the CLI's subparsers."""
    p = sub.add_parser("serve", help="run the plant and the emulated devices (CAN + serial)",
                       description=__doc__.splitlines()[0])
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="clock", action="store_const", const="lockstep",
                       help="one control period per torque command to node 0 (default)")
    clock.add_argument("--realtime", dest="clock", action="store_const", const="realtime",
                       help="advance on the wall clock, holding the last torque")
    p.set_defaults(clock="lockstep", handler=serve)
    p.add_argument("--speedup", type=_positive, metavar="X",
                   help="realtime: run X times faster; lockstep: at most X times real time")
    p.add_argument("--rate-hz", type=_positive, default=500.0, metavar="N",
                   help="control rate: plant step and encoder frames (default 500)")
    p.add_argument("--course", choices=COURSES, default="paper")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise and fault seed")
    p.add_argument("--endpoints", type=Path, metavar="FILE",
                   help="write the endpoints JSON here (atomically)")
    p.add_argument("--duration", type=_positive, metavar="S",
                   help="stop after S simulated seconds")
    p.add_argument("--free-run-after", type=_positive, metavar="S",
                   help="lockstep: advance on the wall clock (holding the last torque) after "
                        "S wall seconds without a torque command")
    p.add_argument("--truth-log", type=Path, metavar="FILE",
                   help="write the true plant and drive-0 state every step (.splog)")
    b = p.add_argument_group("CAN bus of the emulated drives (default: the built-in hub)")
    b.add_argument("--config", type=Path, metavar="FILE",
                   help="a simulator configuration TOML file ([can] interface, channel, "
                        "bitrate); the flags below win")
    b.add_argument("--can-interface", metavar="NAME",
                   help="python-can interface: socketcan, spherepilot_vcan, virtual, ...")
    b.add_argument("--can-channel", metavar="CHANNEL",
                   help="its channel: vcan0, can1, 127.0.0.1:PORT (a hub), ...")
    b.add_argument("--can-bitrate", type=int, metavar="BIT_S",
                   help="bit rate for interfaces python-can configures (not socketcan: "
                        "'ip link' sets it)")
    p.add_argument("--log-level", default="INFO",
                   choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    f = p.add_argument_group("fault injection (simulated seconds; see sim_bridge.service.faults)")
    f.add_argument("--faults", type=Path, metavar="FILE", help="a fault TOML file")
    f.add_argument("--can-drop-rate", type=_rate, metavar="P",
                   help="drop this fraction of CAN frames in both directions")
    f.add_argument("--can-rx-drop-rate", type=_rate, metavar="P",
                   help="drop this fraction of host -> drive frames")
    f.add_argument("--can-tx-drop-rate", type=_rate, metavar="P",
                   help="drop this fraction of drive -> host frames")
    for flag, meta, text in (
        ("--imu-dropout", "START:END", "IMU silent in this window"),
        ("--rtk-dropout", "START:END", "RTK receiver silent in this window"),
        ("--rtk-outage", "START:END", "no RTK fix in this window (then float)"),
        ("--rtk-fix", "START:END:Q", "force fix quality Q (5 float, 1 single, 0 none)"),
        ("--rtk-jump", "AT:FORWARD_M[:DURATION_S]", "RTK position offset from AT"),
        ("--drive-reset", "NODE@AT", "reboot drive NODE at AT"),
        ("--encoder-dropout", "NODE@START:END", "drive NODE sends no encoder estimates"),
    ):
        f.add_argument(flag, action="append", default=[], metavar=meta, help=f"{text} "
                       "(repeatable)")


def faults_from_args(args: argparse.Namespace) -> FaultConfig:
    """The fault file plus the flags (raise FaultConfigError)."""
    base = load_faults(args.faults) if args.faults else FaultConfig()
    flags = faults_from_flags(args.imu_dropout, args.rtk_dropout, args.rtk_outage,
                              args.rtk_fix, args.rtk_jump, args.drive_reset,
                              args.encoder_dropout)
    rx = args.can_rx_drop_rate if args.can_rx_drop_rate is not None else args.can_drop_rate
    tx = args.can_tx_drop_rate if args.can_tx_drop_rate is not None else args.can_drop_rate
    return base.plus(flags, rx_rate=rx, tx_rate=tx)


def serve(args: argparse.Namespace) -> int:
    """Run the service; the exit status."""
    from sim_bridge.service.bridge import Bridge, BridgeConfig, BridgeError
    from sim_bridge.service.sim_can import SimCanConfigError, bus_from_options

    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    log = logging.getLogger("spherepilot-sim.serve")
    try:
        faults = faults_from_args(args)
        can_bus = bus_from_options(args.can_interface, args.can_channel, args.can_bitrate,
                                   args.config)
    except (FaultConfigError, SimCanConfigError) as exc:
        print(f"spherepilot-sim serve: error: {exc}", file=sys.stderr)
        return 2
    sim = SimConfig(rate_hz=args.rate_hz, course=args.course, seed=args.seed, faults=faults)
    config = BridgeConfig(sim=sim, clock=args.clock, speedup=args.speedup,
                          endpoints_path=args.endpoints, duration_s=args.duration,
                          free_run_after_s=args.free_run_after, truth_log_path=args.truth_log,
                          can=can_bus)
    bridge = Bridge(config)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        bridge.request_stop()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        endpoints = bridge.start()
        print(json.dumps(endpoints), flush=True)
        bridge.run()
        return 0
    except BridgeError as exc:
        print(f"spherepilot-sim serve: error: {exc}", file=sys.stderr)
        return 1
    finally:
        try:
            bridge.close()
            log.info("stopped: %s", json.dumps(bridge.summary()))
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
