"""The experiment run over MAVLink, the same for ``spherepilot-gcs run``, ``demo`` and the browser.

Open ONE link for the whole run (the vehicle's GCS failsafe holds it when our heartbeat stops),
start a catalog run, log a tlog of both directions (``Link.add_listener``), optionally set
``CTL_TYPE``, raise the telemetry rates, upload the speed profile (MAV_CMD_DO_CHANGE_SPEED +
MAV_CMD_NAV_DELAY, see docs/interfaces.md), arm (retrying while the estimator is not ready),
AUTO, wait for the mission to end, HOLD, disarm, compute the indicators from the tlog and close
the run (complete / failed / aborted). A refused upload (MISSION_ACK with a MAV_MISSION_RESULT)
fails the run before anything is armed. What is driven and analysed: ``ground.experiment.plan``.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Mapping
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.commands.common import say
from ground.errors import GcsError, InputError, NoReplyError, RefusedError
from ground.experiment.plan import experiment_plan, profile_plan
from ground.experiment.profile import Profile
from ground.mavlink import commands
from ground.mavlink.commands import AUTO_MODE
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import Message
from ground.mavlink.mission_client import MissionClient
from ground.mavlink.params_client import ParamClient
from ground.mavlink.statustext import SEVERITY_WARNING
from ground.mavlink.vehicle_transitions import why_auto_ended
from ground.runlog import RunCatalog, TlogWriter
from paper.experiments import CONTROLLERS as PAPER_CONTROLLERS

CONTROLLERS = {name: ctl_type for ctl_type, name in enumerate(PAPER_CONTROLLERS)}  # CTL_TYPE
CONTROLLER_NAMES = {v: k for k, v in CONTROLLERS.items()}
STREAM_RATE_HZ = 50.0
FAST_STREAMS = {"NAMED_VALUE_FLOAT": 251, "LOCAL_POSITION_NED": 32, "ATTITUDE": 30}
ARM_READY_TIMEOUT_S = 40.0
ARM_RETRY_S = 0.5
END_MARGIN_S = 3.0  # vehicle seconds past the profile before we stop it ourselves
TAIL_S = 0.5  # keep logging this long after the disarm (last heartbeats, texts)


class StageError(GcsError):
    """A step of the run failed (the message says which)."""


class RunAbortedError(GcsError):
    """The run was stopped by the operator before it ended (recorded ``aborted``)."""


def _is_armed(hb: Message | None) -> bool:
    return hb is not None and bool(int(hb.base_mode) & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def _arm_when_ready(link: Link) -> int:
    """Arm, retrying while the vehicle's pre-arm checks fail (an estimator not ready yet, a
    drive whose heartbeat a loaded start-up delayed), up to ``ARM_READY_TIMEOUT_S``; any other
    refusal at once. Returns the attempts."""
    deadline = time.monotonic() + ARM_READY_TIMEOUT_S
    tries = 0
    while True:
        tries += 1
        reply = link.command_long(commands.CMD_ARM, (1.0, 0.0))
        if reply.accepted:
            return tries
        reason = reply.reason
        prearm = reason.startswith("PreArm:") or "not ready" in reason.lower()
        if not prearm or time.monotonic() >= deadline:
            raise RefusedError(f"arm refused after {tries} tries: {reason}")
        if tries == 1:
            say(f"waiting for the vehicle to be ready to arm ({reason})")
        link.pump(ARM_RETRY_S)


def raise_stream_rates(link: Link) -> dict[str, float]:
    """Ask for position, attitude and the controller internals at STREAM_RATE_HZ; returns the
    streams the vehicle accepted."""
    interval_us = 1e6 / STREAM_RATE_HZ
    rates: dict[str, float] = {}
    for name, msg_id in FAST_STREAMS.items():
        reply = link.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                  (float(msg_id), interval_us))
        if reply.accepted:
            rates[name] = STREAM_RATE_HZ
        else:
            say(f"warning: {name} rate not raised ({reply.reason}); indicators use the default")
    return rates


def _wait_mission(link: Link, duration_s: float, abort: threading.Event | None = None,
                  text_mark: int | None = None) -> str:
    """Until the vehicle leaves AUTO (or disarms: its heartbeat, or its own ``Mode AUTO->...``
    / ``Disarmed: ...`` text after ``text_mark``, which also catches an AUTO that ended before
    a heartbeat showed it) or ``duration_s`` + margin of vehicle time passed since AUTO began;
    progress on stderr. Returns why it stopped waiting (RunAbortedError once ``abort`` is
    set)."""
    start_boot_s: float | None = None
    wall_deadline = time.monotonic() + 3.0 * duration_s + 30.0  # a frozen vehicle clock
    next_note = 0.0
    x_m = 0.0
    seen_auto = False
    while True:
        if time.monotonic() > wall_deadline:
            raise NoReplyError(f"the mission did not end within {3 * duration_s + 30:g} s")
        if abort is not None and abort.is_set():
            raise RunAbortedError("the run was stopped by the operator")
        msg = link.recv(0.1 if abort is not None else 0.5)
        if msg is None or not link.from_vehicle(msg):
            continue
        mtype = msg.get_type()
        if mtype == "STATUSTEXT" and text_mark is not None:
            ended = why_auto_ended(link.texts.since(text_mark, sysid=msg.get_srcSystem()))
            if ended is not None:
                return f"the vehicle: {ended.text}"
        elif mtype == "HEARTBEAT":
            auto = int(msg.custom_mode) == AUTO_MODE and _is_armed(msg)
            if auto:
                seen_auto = True
            elif seen_auto:
                return "vehicle left AUTO" if _is_armed(msg) else "vehicle disarmed"
        elif mtype == "LOCAL_POSITION_NED" and seen_auto:
            now_s = float(msg.time_boot_ms) / 1000.0
            x_m = float(msg.x)
            if start_boot_s is None:
                start_boot_s = now_s
            elapsed = now_s - start_boot_s
            if elapsed >= next_note:
                say(f"t = {elapsed:5.1f} s  x = {x_m:6.2f} m  vx = {float(msg.vx):4.2f} m/s")
                next_note = elapsed + 2.0
            if elapsed > duration_s + END_MARGIN_S:
                return "profile time elapsed"


def _safe_stop(link: Link) -> None:
    """HOLD and disarm, ignoring failures (used on errors and Ctrl-C)."""
    with contextlib.suppress(Exception):
        commands.set_mode(link, commands.ModeRequest(name="HOLD"))
    with contextlib.suppress(Exception):
        commands.disarm(link)


def _controller_on_vehicle(params: ParamClient) -> str:
    try:
        return CONTROLLER_NAMES.get(int(params.get("CTL_TYPE").value), "")
    except (GcsError, ValueError):
        return ""


def execute_run(link: Link, catalog: RunCatalog, experiment: int | None, controller: str | None,
                *, profile: Profile | None = None, course: str = "paper",
                extra_parameters: dict[str, Any] | None = None,
                param_values: Mapping[str, float] | None = None,
                abort: threading.Event | None = None) -> dict[str, Any]:
    """The whole run on an open link: the paper's ``experiment`` or, instead, a speed
    ``profile``; ``param_values`` (e.g. a gains file's) are set before ``CTL_TYPE``. Setting
    ``abort`` stops the run (HOLD, disarm, recorded ``aborted``, RunAbortedError raised). Returns
    the indicator report (+ run_id, tlog)."""
    from ground.analysis.telemetry import TelemetryError

    if (profile is None) == (experiment is None):
        raise InputError("give exactly one of an experiment (--exp) or a profile (--profile)")
    plan = profile_plan(profile) if profile is not None else experiment_plan(int(
        experiment or 0), course)
    params = ParamClient(link)
    for param, value in (param_values or {}).items():
        params.set(param, float(value))
    if controller is not None:
        params.set("CTL_TYPE", float(CONTROLLERS[controller]))
        name = controller
    else:
        name = _controller_on_vehicle(params)
    v = link.vehicle
    parameters: dict[str, Any] = {
        **plan.parameters, "controller": name, "ctl_type": CONTROLLERS.get(name),
        "master": link.options.master, "stream_rate_hz": STREAM_RATE_HZ,
        **(extra_parameters or {}),
    }
    run = catalog.start_run(controller=name, experiment=experiment,
                            profile=None if profile is None else str(profile.path),
                            vehicle_sysid=v.sysid,
                            vehicle=f"{v.type_name} / {v.autopilot_name}",
                            parameters=parameters)
    assert run.tlog is not None
    say(f"run {run.id}: {plan.what}, controller {name or '?'}; tlog {run.tlog}")
    writer = TlogWriter(run.tlog)

    def log(msg: Message, sent: bool) -> None:
        with contextlib.suppress(ValueError):  # a closed writer or an odd frame: skip it
            writer.write_message(msg, sent=sent)

    unsubscribe = link.add_listener(log)
    text_mark = link.texts.last_seq
    outcome = "failed"
    report: dict[str, Any] | None = None
    try:
        rates = raise_stream_rates(link)
        MissionClient(link).upload(plan.items)
        say(f"mission uploaded ({len(plan.items)} items); arming")
        _arm_when_ready(link)
        commands.set_mode(link, commands.ModeRequest(name="AUTO"))
        say("armed, AUTO: running")
        why = _wait_mission(link, plan.wait_s, abort, text_mark)
        say(f"mission over ({why}): HOLD, disarm")
        commands.set_mode(link, commands.ModeRequest(name="HOLD"))
        if _is_armed(link.last_heartbeat()):
            commands.disarm(link)
        link.pump(TAIL_S)
        unsubscribe()
        writer.close()
        try:
            report = plan.analyse(run.tlog, name, v.sysid, {
                "run_id": run.id, "tlog": str(run.tlog), "stream_rates_hz": rates})
        except TelemetryError as exc:  # e.g. AUTO ended before a heartbeat showed it
            ended = why_auto_ended(link.texts.since(text_mark, sysid=v.sysid))
            cause = "" if ended is None else f" (the vehicle: {ended.text})"
            raise StageError(f"indicators from {run.tlog}: {exc}{cause}") from exc
        texts = [t.text for t in link.texts.since(text_mark, sysid=v.sysid,
                                                  max_severity=SEVERITY_WARNING)]
        report["vehicle_warnings"] = texts
        ended = why_auto_ended(link.texts.since(text_mark, sysid=v.sysid))
        report["auto_ended"] = None if ended is None else ended.as_dict()
        if ended is not None:
            say(f"the vehicle: {ended.text}")
        complete = bool(report.get("telemetry", {}).get("complete", True))
        if not complete:
            left = report.get("telemetry", {}).get("left_auto_s")
            cause = ended.text if ended is not None else (
                "the vehicle stated no cause" + (f"; last warning: {texts[-1]}" if texts else ""))
            report["ended_early"] = (f"the vehicle ended the {plan.word} at t = "
                                     f"{left if left is None else round(left, 2)} s: {cause}")
        outcome = "complete" if complete else "failed"
    except (KeyboardInterrupt, RunAbortedError):
        outcome = "aborted"
        say("interrupted: HOLD, disarm")
        _safe_stop(link)
        raise
    except BaseException:
        _safe_stop(link)
        raise
    finally:
        unsubscribe()
        writer.close()
        catalog.finish(run.id, outcome, None if report is None else {
            **report, "run_id": run.id, "tlog": str(run.tlog)})
        say(f"run {run.id} {outcome}")
    report = dict(report or {})
    report["run_id"], report["tlog"] = run.id, str(run.tlog)
    return report
