"""What the Fly page asks of the vehicle, each through the command line's own function
(``ground.mavlink.commands``, ``ground.commands.run.execute_run``), and the answer it shows: the
COMMAND_ACK's result and the vehicle's text."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ground.errors import GcsError, InputError, NoReplyError, RefusedError
from ground.experiment.procedure import CONTROLLERS, execute_run
from ground.experiment.profile import Profile, ProfileError, parse_profile
from ground.mavlink import commands
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import CommandReply, command_name
from ground.runlog import RunCatalog

Answer = dict[str, Any]
Action = Callable[[Link], Answer]


def _acks(command: str, replies: list[CommandReply], texts: list[str], **extra: Any) -> Answer:
    return {"command": command, "ok": all(r.accepted for r in replies),
            "acks": [{"command": command_name(r.command), "result": r.result_name,
                      "attempts": r.attempts} for r in replies],
            "text": "; ".join(texts), **extra}


def answered(command: str, action: Callable[[Link], list[CommandReply]],
             **extra: Any) -> Action:
    """``action`` as a page action: its ACKs and the vehicle's texts meanwhile, or the
    refusal (its ACK result and one-line reason) or the missing answer."""
    def run(link: Link) -> Answer:
        mark = link.texts.last_seq
        try:
            replies = action(link)
        except RefusedError as exc:
            reply = exc.reply if isinstance(exc.reply, CommandReply) else None
            answer = _acks(command, [] if reply is None else [reply], [exc.message], **extra)
            answer["ok"] = False
            return answer
        except NoReplyError as exc:
            return {"command": command, "ok": False, "acks": [], "text": exc.message, **extra}
        texts = [t.text for t in link.texts.since(mark, sysid=link.vehicle.sysid)]
        return _acks(command, replies, texts, **extra)
    return run


def arm(force: bool) -> Action:
    return answered("arm", lambda link: [commands.arm(link, force=force)], force=force)


def disarm(force: bool) -> Action:
    return answered("disarm", lambda link: [commands.disarm(link, force=force)], force=force)


def set_mode(text: str) -> Action:
    try:
        request = commands.ModeRequest.parse(text)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return answered("mode", lambda link: [commands.set_mode(link, request)[0]], mode=text)


def change_speed(value: Any) -> Action:
    try:
        speed_m_s = commands.parse_speed(str(value))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return answered("speed", lambda link: [commands.change_speed(link, speed_m_s)],
                    speed_m_s=speed_m_s)


def stop() -> Action:
    return answered("stop", lambda link: list(commands.stop(link)))


def profile_from_text(text: str, name: str) -> Profile:
    """A speed profile typed or uploaded on the page (TOML, as ``run --profile FILE``)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"profile {name}: not valid TOML: {exc}") from None
    return parse_profile(data, Path(name))


def run_action(catalog_path: Path, experiment: int | None, controller: str | None,
               profile: Profile | None, abort: Any) -> Callable[[Link], dict[str, Any]]:
    """``spherepilot-gcs run`` from the page: the same :func:`execute_run`, the same catalog."""
    if experiment is not None and experiment not in (1, 2, 3):
        raise InputError(f"experiment must be 1, 2 or 3, not {experiment}")
    if controller is not None and controller not in CONTROLLERS:
        raise InputError(f"unknown controller {controller!r}: choose {', '.join(CONTROLLERS)}")

    def run(link: Link) -> dict[str, Any]:
        with RunCatalog(catalog_path) as catalog:
            return execute_run(link, catalog, experiment, controller, profile=profile,
                               extra_parameters={"source": "web"}, abort=abort)
    return run


def describe_error(exc: Exception) -> Answer:
    """An action's exception as the page's answer (one line; never a traceback)."""
    text = exc.message if isinstance(exc, GcsError) else f"{type(exc).__name__}: {exc}"
    return {"ok": False, "acks": [], "text": text}
