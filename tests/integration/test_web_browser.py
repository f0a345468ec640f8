"""The browser ground station in a real browser: Debian's headless Chromium, driven over the
Chrome DevTools Protocol by Playwright, against the whole simulated stack (``spherepilot-sim
serve --lockstep`` on the paper's course with its truth log, ``spherepilot-onboard run``) and
``spherepilot-gcs web`` as processes, MAVLink over loopback UDP, the page on a free TCP port.

Given the page, then: the live plots receive data; experiment 1 started on the Fly page flies
through ``run``'s procedure and appears on the Runs page with its indicators beside the
paper's (and ``/api/runs`` is ``logs list --json``); arming, GUIDED and a speed set on the page
move the simulated robot (the simulator's truth log says so) and Stop holds it. A screenshot of
each page is kept in ``build/web-screenshots/`` (``$SPHEREPILOT_SCREENSHOTS`` overrides).

Chromium comes from Debian (``make browser``, or installed here by apt-get when running as
root); without it, or without Playwright, the test is skipped and says why.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from ground.analysis.truth import TruthError, read_truth

ROOT = Path(__file__).resolve().parents[2]
SCREENSHOTS = Path(os.environ.get("SPHEREPILOT_SCREENSHOTS", ROOT / "build" / "web-screenshots"))
APT_TIMEOUT_S = 900.0
WEB_START_S = 90.0
RUN_LIMIT_S = 300.0
MOVE_LIMIT_S = 90.0
SPEED_M_S = 1.0
MOVED_M = 1.5  # the truth must show the robot this far beyond where the speed was set

pytestmark = pytest.mark.slow


def _chromium() -> str | None:
    for name in (os.environ.get("SPHEREPILOT_CHROMIUM", ""), "chromium", "chromium-browser"):
        if name and (found := shutil.which(name)):
            return found
    return None


def _apt_install_chromium() -> str:
    """Install Debian's chromium when we are root and have apt-get; '' or why not."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("apt-get") is None:
        return "not root or no apt-get: run `make browser` (apt-get install chromium)"
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    install = ["apt-get", "install", "-y", "-q", "--no-install-recommends", "chromium"]
    for step in ([], ["apt-get", "update", "-q"]):
        if step:
            subprocess.run(step, env=env, capture_output=True, timeout=APT_TIMEOUT_S,
                           check=False, stdin=subprocess.DEVNULL)
        done = subprocess.run(install, env=env, capture_output=True, text=True,
                              timeout=APT_TIMEOUT_S, check=False, stdin=subprocess.DEVNULL)
        if done.returncode == 0 and _chromium():
            return ""
    return f"apt-get install chromium failed: {done.stderr.strip()[-300:]}"


@pytest.fixture(scope="module")
def chromium_path() -> str:
    """Debian's chromium (installed by apt-get when root and missing), else a skip."""
    pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (it comes "
                        "with the test extra: pip install -e '.[test]')")
    pytest.importorskip("starlette", reason="the 'web' extra is not installed")
    path = _chromium()
    if path is None:
        why = _apt_install_chromium()
        path = _chromium()
        if path is None:
            pytest.skip(f"no Chromium for the browser test: {why}")
    return path


class WebStack:
    """The simulator, the onboard service and ``spherepilot-gcs web`` on them."""

    def __init__(self, tmp: Path, serve: Callable[..., Any], tools: Any) -> None:
        self.tmp, self.truth_log, self.tools = tmp, tmp / "truth.splog", tools
        self.catalog = tmp / "runs.sqlite"
        endpoints = tmp / "endpoints.json"
        serve("--lockstep", "--speedup", "2", "--course", "paper", "--seed", "0",
              "--endpoints", str(endpoints), "--truth-log", str(self.truth_log))
        self.port = _free_udp_port()
        self.procs: list[subprocess.Popen[bytes]] = []
        self.env = {**tools.env(), "XDG_DATA_HOME": str(tmp / "xdg")}
        self._spawn("onboard", [sys.executable, "-m", "onboard", "run", "--sim-endpoints",
                                str(endpoints), "--mavlink", f"udpout:127.0.0.1:{self.port}",
                                "--log-dir", str(tmp / "logs"), "--params",
                                str(tmp / "vehicle.parm")])
        web = self._spawn("web", [sys.executable, "-m", "ground.cli", "--master",
                                  f"udpin:127.0.0.1:{self.port}", "--timeout", "30", "web",
                                  "--port", "0", "--json", "--catalog", str(self.catalog)],
                          stdout=subprocess.PIPE)
        assert web.stdout is not None
        ready, _, _ = select.select([web.stdout], [], [], WEB_START_S)
        line = web.stdout.readline() if ready else b""
        assert line, f"spherepilot-gcs web did not start: {self.stderr('web')}"
        self.info = json.loads(line)
        self.url = str(self.info["url"])

    def _spawn(self, name: str, argv: list[str], stdout: int = subprocess.DEVNULL
               ) -> subprocess.Popen[bytes]:
        with open(self.tmp / f"{name}.stderr", "wb") as err:
            proc = subprocess.Popen(argv, stdout=stdout, stderr=err, stdin=subprocess.DEVNULL,
                                    env=self.env)
        self.procs.append(proc)
        return proc

    def stderr(self, name: str) -> str:
        return (self.tmp / f"{name}.stderr").read_text(errors="replace")[-3000:]

    def truth_x_m(self) -> float:
        """The plant's true position now (the truth log's newest block)."""
        return float(read_truth(self.truth_log).x_m[-1])

    def stop(self) -> list[int | None]:
        codes = []
        for proc in reversed(self.procs):
            codes.append(self.tools.stop_process(proc, 20.0))
        return codes


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def web_stack(tmp_path: Path, serve: Callable[..., Any], tools: Any) -> Iterator[WebStack]:
    stack = WebStack(tmp_path, serve, tools)
    try:
        yield stack
    finally:
        stack.stop()


@pytest.fixture
def page(chromium_path: str, web_stack: WebStack) -> Iterator[Any]:
    """A headless Chromium page on the web stack (closed, with the browser, afterwards)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path, headless=True,
                                     args=["--no-sandbox", "--disable-gpu",
                                           "--disable-dev-shm-usage"])
        try:
            tab = browser.new_page(viewport={"width": 1400, "height": 1000})
            errors: list[str] = []
            tab.on("pageerror", lambda exc: errors.append(str(exc)))
            tab.goto(web_stack.url + "#live")
            yield tab
            assert not errors, f"JavaScript errors on the page: {errors}"
        finally:
            browser.close()


def _shot(page: Any, name: str) -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    out = SCREENSHOTS / f"{name}.png"
    page.screenshot(path=str(out), full_page=True)
    return out


def _answers_after(page: Any, count: int, timeout_s: float) -> list[dict[str, Any]]:
    page.wait_for_function(f"window.spherepilot.answers.length > {count}",
                           timeout=timeout_s * 1000)
    return list(page.evaluate("window.spherepilot.answers"))


def _act(page: Any, selector: str, timeout_s: float = 30.0) -> dict[str, Any]:
    """Click a Fly button; the vehicle's answer the page lists for it."""
    count = int(page.evaluate("window.spherepilot.answers.length"))
    page.click(selector)
    return _answers_after(page, count, timeout_s)[-1]


def _arm(page: Any, limit_s: float = 60.0) -> dict[str, Any]:
    """Arm from the page, again while the vehicle says it is not ready (as `run` does)."""
    deadline = time.monotonic() + limit_s
    while True:
        answer = _act(page, "#btn-arm")
        if answer["ok"] or time.monotonic() > deadline or "not ready" not in answer["text"]:
            return answer
        time.sleep(1.0)


def _until(check: Callable[[], bool], limit_s: float, what: str) -> None:
    deadline = time.monotonic() + limit_s
    while not check():
        assert time.monotonic() < deadline, what
        time.sleep(0.5)


def _truth_x(stack: WebStack) -> float:
    with contextlib.suppress(TruthError, IndexError):
        return stack.truth_x_m()
    return float("nan")


def test_given_the_page_then_live_fly_and_runs_work_in_chromium(page: Any,
                                                                  web_stack: WebStack) -> None:
    began = time.monotonic()
    # Live: the plots receive telemetry.
    page.wait_for_function("window.spherepilot.live.samples > 100 && "
                           "window.spherepilot.live.updates > 20", timeout=90_000)
    page.wait_for_function("document.getElementById('link-state').textContent"
                           ".includes('connected')", timeout=30_000)
    assert page.evaluate("window.spherepilot.status.mode") == "HOLD"
    _shot(page, "live")

    # Fly: experiment 1 through `run`'s procedure, watched live, then in the catalog.
    page.goto(web_stack.url + "#fly")
    page.wait_for_selector("#exp-select option[value='1']", state="attached")
    page.select_option("#exp-select", "1")
    started = _act(page, "#btn-run")
    assert started["ok"], started
    page.wait_for_function("window.spherepilot.status && window.spherepilot.status.armed",
                           timeout=90_000)
    page.wait_for_function("(window.spherepilot.status.position || {}).x_m > 10",
                           timeout=120_000)
    page.goto(web_stack.url + "#live")
    _shot(page, "live-during-experiment")
    rate_hz = float(page.evaluate("window.spherepilot.live.rateHz"))
    page.goto(web_stack.url + "#fly")
    page.wait_for_function("(window.spherepilot.run || {}).state === 'finished'",
                           timeout=RUN_LIMIT_S * 1000)
    run = page.evaluate("window.spherepilot.run")
    # A vehicle failsafe on an overloaded machine (docs/reliability.md) ends a run early: it
    # is still a finished run with indicators, which is what this page must show.
    ended_by_vehicle = "failsafe" in str(run.get("error") or "").lower()
    assert run["outcome"] == "complete" or ended_by_vehicle, (run, web_stack.stderr("web"))
    _shot(page, "fly")

    # Runs: the run with its indicators beside the paper's; /api/runs is `logs list --json`.
    page.goto(web_stack.url + "#runs")
    page.wait_for_selector(f"a[data-run='{run['run_id']}']", timeout=30_000)
    page.click(f"a[data-run='{run['run_id']}']")
    page.wait_for_function("window.spherepilot.runsPage.detail !== null", timeout=60_000)
    detail = page.evaluate("window.spherepilot.runsPage.detail")
    assert detail["report"]["experiment"] == 1 and detail["report"]["source"] == "telemetry"
    assert detail["report"]["stage1"]["ex_max_m"] is not None
    assert detail["paper"]["stage1"]["t_r_s"] == pytest.approx(7.21)
    cells = page.locator("#indicator-table td.ours").all_inner_texts()
    assert len(cells) >= 12 and any(c not in ("-", "") for c in cells)
    page.check(f"input.pick[value='{run['run_id']}']")
    page.click("#btn-compare")
    page.wait_for_selector("#compare-table:not(:empty)", timeout=30_000)
    _shot(page, "runs")
    listed = page.evaluate("window.spherepilot.getJson('/api/runs')")
    cli = subprocess.run([sys.executable, "-m", "ground.cli", "logs", "list", "--json",
                          "--catalog", str(web_stack.catalog)], capture_output=True,
                         text=True, env=web_stack.env, timeout=120, check=True)
    assert listed == json.loads(cli.stdout) and listed[0]["id"] == run["run_id"]

    # Fly by hand: arm, GUIDED, a speed; the simulated robot moves; stop, disarm.
    page.goto(web_stack.url + "#fly")
    armed = _arm(page)
    assert armed["ok"] and armed["acks"][0]["result"] == "ACCEPTED", armed
    page.select_option("#mode-select", "GUIDED")
    assert _act(page, "#btn-mode")["ok"]
    page.fill("#speed-input", f"{SPEED_M_S:g}")
    x0_m = _truth_x(web_stack)
    speed = _act(page, "#btn-speed")
    assert speed["ok"] and speed["acks"][0]["command"] == "DO_CHANGE_SPEED", speed
    _until(lambda: _truth_x(web_stack) > x0_m + MOVED_M, MOVE_LIMIT_S,
           f"the simulated robot did not move from x = {x0_m:.2f} m")
    stopped = _act(page, "#btn-stop")
    assert stopped["ok"] and [a["result"] for a in stopped["acks"]] == ["ACCEPTED"] * 2
    assert _act(page, "#btn-disarm")["ok"]
    page.wait_for_function("window.spherepilot.status.armed === false", timeout=30_000)
    _shot(page, "fly-by-hand")
    print(f"\nweb browser test: {time.monotonic() - began:.1f} s, live plots "
          f"{rate_hz:.1f} updates/s during the experiment, screenshots in {SCREENSHOTS}")


def test_given_a_script_that_loads_after_the_vehicle_meta_then_its_lists_still_fill(
        chromium_path: str, tmp_path: Path, tools: Any) -> None:
    # given the web station alone (no vehicle: /api/meta answers from the paper's definitions)
    # and fly.js held back 1.5 s, so that the meta arrives before fly.js listens for it
    from playwright.sync_api import sync_playwright

    web = subprocess.Popen(
        [sys.executable, "-m", "ground.cli", "--master", f"udpin:127.0.0.1:{_free_udp_port()}",
         "web", "--port", "0", "--json", "--catalog", str(tmp_path / "runs.sqlite")],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
        env={**tools.env(), "XDG_DATA_HOME": str(tmp_path / "xdg")})
    try:
        assert web.stdout is not None
        ready, _, _ = select.select([web.stdout], [], [], WEB_START_S)
        url = str(json.loads(web.stdout.readline())["url"]) if ready else ""
        assert url, "spherepilot-gcs web did not start"
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium_path, headless=True,
                                         args=["--no-sandbox", "--disable-gpu"])
            try:
                tab = browser.new_page()
                tab.route("**/static/fly.js",
                          lambda route: (time.sleep(1.5), route.continue_()))
                tab.goto(url + "#fly")
                # then the Fly page still lists the three experiments (it listed none before)
                tab.wait_for_selector("#exp-select option[value='3']", state="attached",
                                      timeout=30_000)
                assert tab.evaluate("document.querySelectorAll('#exp-select option').length") == 3
            finally:
                browser.close()
    finally:
        tools.stop_process(web)
