"""The browser view's server without a browser: access rules, the JSON endpoints against the
CLI's documents, and Fly actions against the scripted vehicle (tests/unit/ground/conftest.py)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("starlette", reason="the 'web' extra (starlette, uvicorn) is not installed")
from starlette.applications import Starlette  # noqa: E402
from starlette.responses import PlainTextResponse  # noqa: E402
from starlette.routing import Route  # noqa: E402
from starlette.testclient import TestClient  # noqa: E402

from ground.cli import main  # noqa: E402
from ground.errors import InputError  # noqa: E402
from ground.mavlink.link import Link, LinkOptions  # noqa: E402
from ground.runlog import RunCatalog  # noqa: E402
from ground.web import command  # noqa: E402
from ground.web.app import WebGroundStation  # noqa: E402
from ground.web.security import TOKEN_COOKIE, AccessGuard, AccessPolicy  # noqa: E402
from ground.web.session import VehicleSession  # noqa: E402

Factory = Callable[..., Any]
PORT = 8080


def _guarded(policy: AccessPolicy) -> TestClient:
    async def hello(_request: Any) -> PlainTextResponse:
        return PlainTextResponse("hello")

    app = Starlette(routes=[Route("/", hello, methods=["GET", "POST"])])
    return TestClient(AccessGuard(app, policy), base_url=f"http://127.0.0.1:{PORT}")


def test_given_a_loopback_bind_then_no_token_but_a_host_check() -> None:
    client = _guarded(AccessPolicy.for_bind("127.0.0.1", PORT))
    assert client.get("/").text == "hello"
    assert client.get("/", headers={"Host": "localhost:8080"}).status_code == 200
    refused = client.get("/", headers={"Host": "rebound.example:8080"})
    assert refused.status_code == 421 and "not served" in refused.text


def test_given_another_bind_then_every_request_needs_the_token() -> None:
    policy = AccessPolicy.for_bind("0.0.0.0", PORT)
    assert policy.token is not None
    client = _guarded(policy)
    assert client.get("/").status_code == 401
    assert client.get("/?token=wrong").status_code == 401
    first = client.get(f"/?token={policy.token}", follow_redirects=False)
    assert first.status_code == 303 and first.headers["location"] == "/"
    assert "HttpOnly" in first.headers["set-cookie"]
    assert client.get("/").text == "hello"  # the cookie from now on
    other = _guarded(policy)
    assert other.get("/", headers={"Authorization": f"Bearer {policy.token}"}).status_code == 200
    other.cookies.set(TOKEN_COOKIE, "wrong")
    assert other.get("/").status_code == 401


def test_given_a_post_then_it_needs_this_origin_and_the_csrf_token() -> None:
    policy = AccessPolicy.for_bind("127.0.0.1", PORT)
    client = _guarded(policy)
    origin = f"http://127.0.0.1:{PORT}"
    assert client.post("/").status_code == 403  # no Origin
    assert client.post("/", headers={"Origin": "http://evil.example",
                                     "X-CSRF-Token": policy.csrf_token}).status_code == 403
    assert client.post("/", headers={"Origin": origin, "X-CSRF-Token": "x"}).status_code == 403
    assert client.post("/", headers={"Origin": origin,
                                     "X-CSRF-Token": policy.csrf_token}).text == "hello"


def test_given_a_bad_master_then_web_fails_at_once_with_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["--master", "nosuchscheme:1.2.3", "web", "--port", "0",
                 "--catalog", str(tmp_path / "runs.sqlite")])
    err = capsys.readouterr().err
    assert code in (1, 2) and err.count("\n") == 1 and "nosuchscheme" in err


def test_given_no_web_extra_then_a_clear_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(command, "find_spec", lambda _name: None)
    with pytest.raises(InputError, match=r"pip install 'spherepilot\[web\]'"):
        command.require_web_extra()


@pytest.fixture
def web(fake_vehicle: Factory, tmp_path: Path) -> Iterator[Callable[[], tuple[TestClient, Any,
                                                                           VehicleSession]]]:
    """``web()`` -> (client, fake vehicle, session): the app on a started fake vehicle."""
    sessions: list[VehicleSession] = []

    def start(key: bytes | None = None) -> tuple[TestClient, Any, VehicleSession]:
        vehicle = fake_vehicle(key=key).start()
        options = LinkOptions(master=f"udpin:127.0.0.1:{vehicle.gcs[1]}", timeout_s=3.0,
                              signing_key=key)
        session = VehicleSession(Link(options), tmp_path / "runs.sqlite")
        sessions.append(session)
        policy = AccessPolicy.for_bind("127.0.0.1", PORT)
        app = WebGroundStation(session, policy, {"D1": 45.0}).app()
        client = TestClient(app, base_url=f"http://127.0.0.1:{PORT}",
                            headers={"Origin": f"http://127.0.0.1:{PORT}",
                                     "X-CSRF-Token": policy.csrf_token})
        session.start()
        deadline = time.monotonic() + 15.0
        while session.status() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert session.status() is not None, session.link_state()
        return client, vehicle, session

    yield start
    for session in sessions:
        session.close()


def test_given_runs_then_api_runs_is_logs_list_json(web: Callable[..., Any], tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with RunCatalog(tmp_path / "runs.sqlite") as catalog:
        run = catalog.start_run(controller="pid", experiment=2)
        catalog.finish(run.id, "aborted")
    assert main(["logs", "list", "--json", "--catalog", str(tmp_path / "runs.sqlite")]) == 0
    cli_rows = json.loads(capsys.readouterr().out)
    client, _vehicle, _session = web()
    assert client.get("/api/runs").json() == cli_rows
    shown = client.get(f"/api/runs/{run.id}").json()
    assert shown["id"] == run.id and shown["outcome"] == "aborted"
    assert client.get("/api/runs/nosuchrun").status_code == 404


def test_given_a_vehicle_then_api_status_is_the_status_json_document(
        web: Callable[..., Any], fake_vehicle: Factory,
        capsys: pytest.CaptureFixture[str]) -> None:
    other = fake_vehicle().start()
    assert main(["--master", f"udpin:127.0.0.1:{other.gcs[1]}", "status", "--json"]) == 0
    cli_doc = json.loads(capsys.readouterr().out)
    client, _vehicle, _session = web()
    doc = client.get("/api/status").json()
    assert set(doc) == set(cli_doc)
    assert doc["vehicle"] == cli_doc["vehicle"] and doc["mode"] == "HOLD"


def test_given_a_refused_arm_then_the_answer_has_the_ack_and_its_text(
        web: Callable[..., Any]) -> None:
    client, vehicle, _session = web()
    vehicle.arm_refusal = "PreArm: estimator not ready"
    answer = client.post("/api/arm", json={}).json()
    assert answer["ok"] is False and answer["acks"][0]["result"] != "ACCEPTED"
    assert "PreArm: estimator not ready" in answer["text"]
    vehicle.arm_refusal = None
    answer = client.post("/api/arm", json={}).json()
    assert answer["ok"] is True
    assert answer["acks"] == [{"command": "COMPONENT_ARM_DISARM", "result": "ACCEPTED",
                               "attempts": 1}]
    sent = [m for m in vehicle.of_type("COMMAND_LONG") if m.command == 400]
    assert [m.param1 for m in sent][-1] == 1.0


def test_given_a_signing_key_then_the_page_signs_what_it_sends(web: Callable[..., Any]) -> None:
    key = bytes(range(32))
    client, vehicle, _session = web(key)
    assert client.get("/api/meta").json()["link"]["signing"] is True
    assert client.get("/api/status").json()["vehicle"]["signed"] is True
    assert client.post("/api/arm", json={}).json()["ok"] is True
    frames = [f for m, f in zip(vehicle.received, vehicle.raw_frames, strict=True)
              if m.get_type() == "COMMAND_LONG"]
    assert frames and all(f[2] & 0x01 for f in frames)  # MAVLINK_IFLAG_SIGNED


def test_given_a_flying_run_then_stop_aborts_it_in_the_catalog(web: Callable[..., Any],
                                                               tmp_path: Path) -> None:
    client, vehicle, session = web()
    started = client.post("/api/run", json={"experiment": 1, "controller": "pid"})
    assert started.status_code == 202 and started.json()["run"]["state"] == "running"
    deadline = time.monotonic() + 20.0
    while not [m for m in vehicle.of_type("COMMAND_LONG") if m.command == 176 and
               m.param2 == 10] and time.monotonic() < deadline:
        time.sleep(0.05)  # until the run asked for AUTO
    assert client.post("/api/arm", json={}).status_code == 409  # busy: stop it first
    stopped = client.post("/api/stop", json={}).json()
    assert stopped["ok"] is True and len(stopped["acks"]) == 2
    assert session.run_state()["outcome"] == "aborted"
    with RunCatalog(tmp_path / "runs.sqlite") as catalog:
        (run,) = catalog.list()
    assert (run.outcome, run.controller, run.parameters["source"]) == ("aborted", "pid", "web")
    assert vehicle.params["CTL_TYPE"] == 3.0 and len(vehicle.mission) == 2


def test_given_bad_input_then_400_and_nothing_sent(web: Callable[..., Any]) -> None:
    client, vehicle, _session = web()

    def commands() -> list[int]:  # but the session's own stream-rate requests (511, 512)
        return [m.command for m in vehicle.of_type("COMMAND_LONG") if m.command not in (511, 512)]

    before = commands()
    assert client.post("/api/speed", json={"speed_m_s": "fast"}).status_code == 400
    assert client.post("/api/mode", json={"mode": "LOITERX"}).status_code == 400
    assert client.post("/api/run", json={"experiment": 7}).status_code == 400
    assert client.post("/api/run", json={"profile_toml": "segment = 3"}).status_code == 400
    assert client.get("/api/arm").status_code == 405  # state changes are POSTs only
    assert commands() == before


def test_given_the_page_then_it_carries_the_csrf_token_and_the_vendored_chart_library(
        web: Callable[..., Any]) -> None:
    client, _vehicle, _session = web()
    page = client.get("/").text
    assert client.headers["X-CSRF-Token"] in page
    lib = client.get("/static/vendor/uPlot.iife.min.js")
    assert lib.status_code == 200 and "uPlot" in lib.text[:2000]
    assert "MIT" in client.get("/static/vendor/uPlot.LICENSE").text


def test_given_the_package_data_patterns_then_every_static_file_is_in_the_wheel() -> None:
    import fnmatch
    import tomllib

    root = Path(__file__).resolve().parents[3]
    patterns = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["ground.web"]
    static = root / "ground" / "web"
    files = [p.relative_to(static).as_posix() for p in (static / "static").rglob("*")
             if p.is_file()]
    assert "static/vendor/uPlot.iife.min.js" in files
    assert [f for f in files if not any(fnmatch.fnmatchcase(f, pat) for pat in patterns)] == []
