"""The Starlette app: the page, its static files, ``/api/status``, the live stream (server-sent
events), the Fly actions (POST, guarded by :mod:`ground.web.security`) and the run catalog
(:mod:`ground.web.runs_api`)."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator, Mapping
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from ground.commands.common import finite
from ground.errors import GcsError, InputError
from ground.experiment.procedure import CONTROLLERS
from ground.mavlink.commands import SPHEREPILOT_MODES
from ground.web import actions, runs_api
from ground.web.security import AccessGuard, AccessPolicy
from ground.web.session import BusyError, VehicleSession
from paper.experiments import EXPERIMENTS

PUSH_PERIOD_S = 0.05  # the live stream's cadence: 20 Hz
STATUS_PERIOD_S = 0.5
HISTORY_SAMPLES = 1500  # what a newly opened page gets at once (30 s at 50 Hz)
STATIC = "ground.web"


def json_response(doc: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(finite(doc), status_code=status)


def error_response(exc: GcsError) -> JSONResponse:
    code = 409 if isinstance(exc, BusyError) else 400 if isinstance(exc, InputError) else 422
    return json_response({"ok": False, "error": exc.message, "text": exc.message}, code)


class WebGroundStation:
    """The routes, over one :class:`VehicleSession` and one :class:`AccessPolicy`."""

    def __init__(self, session: VehicleSession, policy: AccessPolicy,
                 features_m: Mapping[str, float]) -> None:
        self.session, self.policy, self.features_m = session, policy, dict(features_m)

    def app(self) -> AccessGuard:
        static = StaticFiles(packages=[(STATIC, "static")])
        routes = [
            Route("/", self.index), Route("/favicon.ico", lambda _r: Response(status_code=204)),
            Route("/api/meta", self.meta),
            Route("/api/status", self.status), Route("/api/live", self.live),
            *[Route(f"/api/{name}", self.action, methods=["POST"], name=name)
              for name in ("arm", "disarm", "mode", "speed", "stop", "run")],
            *runs_api.routes(self.session.catalog_path),
            Mount("/static", static, name="static"),
        ]
        return AccessGuard(Starlette(routes=routes), self.policy)

    async def index(self, _request: Request) -> Response:
        page = resources.files(STATIC).joinpath("static/index.html").read_text("utf-8")
        return HTMLResponse(page.replace("{{CSRF_TOKEN}}", self.policy.csrf_token),
                            headers={"Cache-Control": "no-store"})

    async def meta(self, _request: Request) -> Response:
        return json_response({
            "experiments": {n: {"speed_m_s": e.speed_mps, "duration_s": e.duration_s}
                            for n, e in EXPERIMENTS.items()},
            "controllers": list(CONTROLLERS), "modes": list(SPHEREPILOT_MODES),
            "features_m": self.features_m, "link": self.session.link_state()})

    async def status(self, _request: Request) -> Response:
        doc = self.session.status()
        if doc is None:
            return json_response({"error": "no vehicle yet", "link": self.session.link_state()},
                                 503)
        return json_response(doc)

    def _snapshot(self) -> dict[str, Any]:
        return {"link": self.session.link_state(), "status": self.session.status(),
                "run": self.session.run_state()}

    async def live(self, request: Request) -> Response:
        async def events() -> AsyncIterator[str]:
            seq = -1
            next_status = 0.0
            while not await request.is_disconnected():
                recorder = self.session.live
                if recorder is not None:
                    if seq < 0:
                        seq = max(0, recorder.last_seq - HISTORY_SAMPLES)
                    batch = recorder.since(seq)
                    if batch["seq"]:
                        seq = batch["seq"][-1]
                        yield f"event: samples\ndata: {json.dumps(finite(batch))}\n\n"
                if time.monotonic() >= next_status:
                    next_status = time.monotonic() + STATUS_PERIOD_S
                    yield f"event: status\ndata: {json.dumps(finite(self._snapshot()))}\n\n"
                await asyncio.sleep(PUSH_PERIOD_S)

        return StreamingResponse(events(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store",
                                          "X-Accel-Buffering": "no"})

    async def action(self, request: Request) -> Response:
        name = str(request.scope["route"].name)
        try:
            body = await request.json() if await request.body() else {}
        except ValueError:
            return json_response({"ok": False, "error": "the body is not JSON"}, 400)
        if not isinstance(body, dict):
            return json_response({"ok": False, "error": "the body must be a JSON object"}, 400)
        try:
            if name == "run":
                return json_response(self._start_run(body), 202)
            future = self.session.submit_stop(actions.stop()) if name == "stop" else \
                self.session.submit(self._action(name, body))
        except GcsError as exc:
            return error_response(exc)
        try:
            answer = await asyncio.wrap_future(future)
        except Exception as exc:  # one line for the page, never a traceback
            answer = actions.describe_error(exc)
            answer["command"] = name
        return json_response(answer)

    @staticmethod
    def _action(name: str, body: dict[str, Any]) -> actions.Action:
        force = bool(body.get("force", False))
        if name == "arm":
            return actions.arm(force)
        if name == "disarm":
            return actions.disarm(force)
        if name == "mode":
            return actions.set_mode(str(body.get("mode", "")))
        return actions.change_speed(body.get("speed_m_s", ""))

    def _start_run(self, body: dict[str, Any]) -> dict[str, Any]:
        controller = body.get("controller") or None
        profile = None
        experiment: int | None = None
        if body.get("profile_toml"):
            profile = actions.profile_from_text(str(body["profile_toml"]),
                                                str(body.get("profile_name") or "web-profile"))
            what = f"profile {profile.name}"
        else:
            try:
                experiment = int(body.get("experiment", 1))
            except (TypeError, ValueError):
                raise InputError("experiment must be 1, 2 or 3") from None
            what = f"experiment {experiment}"
        run = actions.run_action(self.session.catalog_path, experiment, controller, profile,
                                 self.session.abort_run)
        self.session.start_run(what, run)
        return {"ok": True, "command": "run", "text": f"{what} started", "run":
                self.session.run_state()}
