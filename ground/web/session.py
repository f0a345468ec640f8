"""The browser view's one MAVLink link: a worker thread owns it, receives telemetry between
actions and runs the queued actions (commands, runs) one at a time, so every message passes
through the same :class:`~ground.mavlink.link.Link` listeners as on the command line."""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from ground.errors import GcsError, NoVehicleError
from ground.experiment.procedure import raise_stream_rates
from ground.mavlink.link import Link, LinkOptions
from ground.mavlink.status import TelemetryCache, collect, current_status
from ground.web.live import LiveRecorder

PUMP_S = 0.05
LINK_LOST_S = 3.0  # no vehicle heartbeat for this long: the page says the link is lost
Action = Callable[[Link], Any]


class BusyError(GcsError):
    """An action came while a run is flying (stop it first)."""


class VehicleSession:
    """Over an open ``link`` (``Link(options)``: a bad URL or a busy port fails before the
    server starts), waits for a vehicle (as long as it takes), then serves actions.

    ``catalog_path`` is where runs started from the page are logged (the catalog of
    ``logs list``). Use :meth:`start` and :meth:`close` (which closes the link)."""

    def __init__(self, link: Link, catalog_path: Path) -> None:
        self.options: LinkOptions = link.options
        self.catalog_path = catalog_path
        self._opened = link
        self.abort_run = threading.Event()
        self._jobs: queue.Queue[tuple[Action, Future[Any]]] = queue.Queue()
        self._closed = threading.Event()
        self._link: Link | None = None
        self._cache: TelemetryCache | None = None
        self._live: LiveRecorder | None = None
        self._last_error = ""
        self._run: dict[str, Any] = {"state": "idle"}
        self._thread = threading.Thread(target=self._work, name="web-vehicle", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        """Stop a flying run, end the worker, close the link."""
        self.abort_run.set()
        self._closed.set()
        if self._thread.ident is None:  # never started: the worker will not close it
            self._opened.close()
        else:
            self._thread.join(timeout=30.0)

    # --- what the pages read -----------------------------------------------------------------
    @property
    def live(self) -> LiveRecorder | None:
        return self._live

    def link_state(self) -> dict[str, Any]:
        """``connecting`` / ``connected`` / ``lost`` (no heartbeat for LINK_LOST_S), the
        master URL, whether we sign, and the last connection error."""
        link = self._link
        state = "connecting"
        if link is not None:
            hb = link.last_heartbeat()
            age = None if hb is None else time.time() - hb._timestamp
            state = "connected" if age is not None and age < LINK_LOST_S else "lost"
        return {"state": state, "master": self.options.master,
                "signing": self.options.signing_key is not None, "error": self._last_error}

    def status(self) -> dict[str, Any] | None:
        """The ``status --json`` document, None before a vehicle was found."""
        link, cache = self._link, self._cache
        return None if link is None or cache is None else current_status(link, cache)

    def run_state(self) -> dict[str, Any]:
        """The run started from the page: ``idle``, ``running`` (what) or ``finished``
        (``run_id``, ``outcome``, ``error``)."""
        return dict(self._run)

    # --- actions -----------------------------------------------------------------------------
    def submit(self, action: Action) -> Future[Any]:
        """Queue ``action(link)`` for the worker; BusyError while a run flies."""
        if self._run.get("state") == "running":
            raise BusyError("a run is flying: stop it first")
        future: Future[Any] = Future()
        self._jobs.put((action, future))
        return future

    def submit_stop(self, action: Action) -> Future[Any]:
        """Stop a flying run (it holds and disarms itself), then queue ``action(link)``."""
        if self._run.get("state") == "running":
            self.abort_run.set()
        future: Future[Any] = Future()
        self._jobs.put((action, future))
        return future

    def start_run(self, what: str, run: Action) -> None:
        """Queue ``run(link)`` (an ``execute_run`` call) as the page's run; its end is kept
        in :meth:`run_state`."""
        if self._run.get("state") == "running":
            raise BusyError("a run is already flying")
        self.abort_run.clear()
        self._run = {"state": "running", "what": what}

        def job(link: Link) -> None:
            try:
                report = run(link)
                self._run = {"state": "finished", "what": what, "run_id": report["run_id"],
                             "outcome": "failed" if report.get("ended_early") else "complete",
                             "error": report.get("ended_early")}
            except GcsError as exc:
                self._run = {"state": "finished", "what": what, "error": exc.message,
                             "outcome": "aborted" if self.abort_run.is_set() else "failed"}

        self._jobs.put((job, Future()))

    # --- the worker --------------------------------------------------------------------------
    def _discover(self, link: Link) -> bool:
        """Wait for the vehicle's heartbeat until found (True) or closed (False)."""
        while not self._closed.is_set():
            try:
                link.discover()
            except NoVehicleError as exc:
                self._last_error = exc.message
                continue
            self._last_error = ""
            return True
        return False

    def _work(self) -> None:
        link = self._opened
        try:
            if not self._discover(link):
                return
            cache, live = TelemetryCache(link), LiveRecorder(link)
            link.add_listener(cache)
            link.add_listener(live)
            self._cache, self._live, self._link = cache, live, link
            with contextlib.suppress(GcsError):
                raise_stream_rates(link)
            collect(link, cache)
            while not self._closed.is_set():
                try:
                    action, future = self._jobs.get_nowait()
                except queue.Empty:
                    link.pump(PUMP_S)
                    continue
                if future.set_running_or_notify_cancel():
                    try:
                        future.set_result(action(link))
                    except Exception as exc:  # the page shows it; the worker goes on
                        future.set_exception(exc)
        except GcsError as exc:
            self._last_error = exc.message
        finally:
            link.close()
