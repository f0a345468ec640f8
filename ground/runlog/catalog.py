"""The run catalog: one SQLite row per run (what, when, how it ended, where its files are).

Default location ``$XDG_DATA_HOME/spherepilot/runs.sqlite`` (``~/.local/share`` when unset);
each run's files live next to it in ``runs/<id>/`` (the tlog is ``runs/<id>/<id>.tlog``). Paths
inside the catalog's folder are stored relative to it, so the folder can be moved or copied.

A run starts ``running`` and is closed ``complete``, ``failed`` or ``aborted``. A row left
``running`` whose writer process is gone (killed, crashed, rebooted) is listed ``incomplete``;
a writer on another host cannot be checked and keeps showing ``running``.
"""

from __future__ import annotations

import builtins
import json
import math
import os
import secrets
import shutil
import sqlite3
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ground.runlog.errors import AmbiguousRunError, RunLogError, RunNotFoundError
from ground.runlog.process import ProcessId, current_process, is_alive
from ground.runlog.schema import connect

CATALOG_FILE = "runs.sqlite"
RUNS_DIR = "runs"
OUTCOMES = ("complete", "failed", "aborted")
RUNNING, INCOMPLETE = "running", "incomplete"
_KIND_CHARS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789_-")
_ID_ATTEMPTS = 8


def default_data_dir(env: Mapping[str, str] | None = None) -> Path:
    """``$XDG_DATA_HOME/spherepilot`` (``~/.local/share/spherepilot`` by default)."""
    env = os.environ if env is None else env
    root = env.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(root) / "spherepilot"


def default_catalog_path(env: Mapping[str, str] | None = None) -> Path:
    return default_data_dir(env) / CATALOG_FILE


def utc_now() -> datetime:
    return datetime.now(UTC)


def _iso(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def new_run_id(started: datetime) -> str:
    """``YYYYMMDD-HHMMSS-xxxx``: the UTC start (sorts by time) and 16 random bits."""
    return f"{started.astimezone(UTC):%Y%m%d-%H%M%S}-{secrets.token_hex(2)}"


@dataclass(frozen=True, slots=True)
class Run:
    """One catalog row. ``outcome`` is what listings show (``incomplete`` for a dead writer);
    ``recorded_outcome`` is what is stored. ``paths`` maps a kind to its files."""

    id: str
    started: str
    ended: str | None
    outcome: str
    recorded_outcome: str
    vehicle_sysid: int | None
    vehicle: str
    controller: str
    experiment: int | None
    profile: str | None
    parameters: dict[str, Any]
    indicators: dict[str, Any] | None
    writer: ProcessId
    paths: dict[str, tuple[Path, ...]] = field(default_factory=dict)

    @property
    def tlog(self) -> Path | None:
        """The run's telemetry log."""
        tlogs = self.paths.get("tlog", ())
        return tlogs[0] if tlogs else None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (``logs list/show --json``)."""
        return {
            "id": self.id, "started": self.started, "ended": self.ended,
            "outcome": self.outcome, "recorded_outcome": self.recorded_outcome,
            "vehicle": {"sysid": self.vehicle_sysid, "description": self.vehicle},
            "controller": self.controller, "experiment": self.experiment,
            "profile": self.profile, "parameters": self.parameters,
            "indicators": self.indicators,
            "tlog": None if self.tlog is None else str(self.tlog),
            "paths": {kind: [str(p) for p in paths] for kind, paths in self.paths.items()},
            "writer": {"host": self.writer.host, "pid": self.writer.pid},
        }


_COLUMNS = ("id, started, ended, outcome, vehicle_sysid, vehicle, controller, experiment, "
            "profile, parameters, indicators, writer_host, writer_pid, writer_boot, writer_start")


class RunCatalog:
    """The catalog at ``path`` (default :func:`default_catalog_path`), created and migrated
    on open. Thread-safe; several processes may use the same file at once."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else default_catalog_path()
        self.root = self.path.parent
        self.runs_dir = self.root / RUNS_DIR
        self._lock = threading.Lock()
        try:
            self._conn = connect(self.path)
        except sqlite3.DatabaseError as exc:
            raise RunLogError(f"cannot open the run catalog {self.path}: {exc} "
                              "(move the file away to start a new catalog)") from exc

    def close(self) -> None:
        with self._lock:
            self._conn.close()

    def __enter__(self) -> RunCatalog:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # --- writing -----------------------------------------------------------------------------

    def start_run(self, *, controller: str = "", experiment: int | None = None,
                  profile: str | None = None, vehicle_sysid: int | None = None,
                  vehicle: str = "", parameters: Mapping[str, Any] | None = None,
                  started: datetime | None = None) -> Run:
        """Record a new ``running`` run written by this process; creates ``runs/<id>/`` and
        attaches its (not yet created) tlog path."""
        moment = started or utc_now()
        writer = current_process()
        params = _json_or_null(parameters or {})
        for _ in range(_ID_ATTEMPTS):
            run_id = new_run_id(moment)
            run_dir = self.runs_dir / run_id
            tlog = run_dir / f"{run_id}.tlog"
            try:
                with self._write() as conn:
                    conn.execute(
                        f"INSERT INTO runs ({_COLUMNS}) VALUES "
                        "(?, ?, NULL, 'running', ?, ?, ?, ?, ?, ?, NULL, ?, ?, ?, ?)",
                        (run_id, _iso(moment), vehicle_sysid, vehicle, controller, experiment,
                         profile, params, writer.host, writer.pid, writer.boot, writer.start))
                    conn.execute("INSERT INTO artifacts VALUES (?, 'tlog', ?, ?)",
                                 (run_id, self._store_path(tlog), _iso(utc_now())))
                    run_dir.mkdir(parents=True, exist_ok=True)  # before the commit
            except sqlite3.IntegrityError:
                continue  # same second and same random suffix: draw again
            return self.show(run_id)
        raise RunLogError("could not draw a unique run id; try again")

    def finish(self, run_id: str, outcome: str,
               indicators: Mapping[str, Any] | None = None) -> Run:
        """Close a ``running`` (or incomplete) run as ``complete``, ``failed`` or ``aborted``."""
        if outcome not in OUTCOMES:
            raise RunLogError(f"outcome must be one of {', '.join(OUTCOMES)}, got {outcome!r}")
        with self._write() as conn:
            run_id, recorded = self._resolve(conn, run_id)
            if recorded != RUNNING:
                raise RunLogError(f"run {run_id} is already closed ({recorded})")
            conn.execute("UPDATE runs SET outcome = ?, ended = ?, indicators = ? WHERE id = ?",
                         (outcome, _iso(utc_now()), _json_or_null(indicators), run_id))
        return self.show(run_id)

    def set_indicators(self, run_id: str, indicators: Mapping[str, Any] | None) -> Run:
        """Store (or clear) a run's indicator report, e.g. recomputed from its tlog."""
        with self._write() as conn:
            run_id, _ = self._resolve(conn, run_id)
            conn.execute("UPDATE runs SET indicators = ? WHERE id = ?",
                         (_json_or_null(indicators), run_id))
        return self.show(run_id)

    def attach(self, run_id: str, kind: str, path: str | Path) -> Run:
        """Record a file of the run (``plot``, ``export``, ...); attaching twice is a no-op."""
        if not kind or not set(kind) <= _KIND_CHARS:
            raise RunLogError(f"artifact kind must be lower-case letters, digits, - or _: {kind!r}")
        with self._write() as conn:
            run_id, _ = self._resolve(conn, run_id)
            conn.execute("INSERT OR IGNORE INTO artifacts VALUES (?, ?, ?, ?)",
                         (run_id, kind, self._store_path(Path(path)), _iso(utc_now())))
        return self.show(run_id)

    def delete(self, run_id: str, *, remove_files: bool = True, force: bool = False) -> Run:
        """Remove a run from the catalog (and its ``runs/<id>/`` folder); files attached from
        elsewhere stay. A run whose writer is alive needs ``force``."""
        run = self.show(run_id)
        if run.outcome == RUNNING and not force:
            raise RunLogError(f"run {run.id} is still being written (pid {run.writer.pid} on "
                              f"{run.writer.host}); stop it first or force the deletion")
        with self._write() as conn:
            conn.execute("DELETE FROM runs WHERE id = ?", (run.id,))
        run_dir = self.runs_dir / run.id
        if remove_files and run_dir.is_dir():
            shutil.rmtree(run_dir)
        return run

    # --- reading -----------------------------------------------------------------------------

    def list(self, limit: int | None = None) -> builtins.list[Run]:
        """Runs, newest first (at most ``limit``)."""
        sql = f"SELECT {_COLUMNS} FROM runs ORDER BY started DESC, id DESC"
        args: tuple[int, ...] = ()
        if limit is not None:
            sql, args = sql + " LIMIT ?", (max(0, int(limit)),)
        with self._lock:
            rows = self._conn.execute(sql, args).fetchall()
            paths = self._paths(row[0] for row in rows)
        return [self._run(row, paths.get(row[0], {})) for row in rows]

    def show(self, run_id: str) -> Run:
        """The run whose id is ``run_id`` or starts with it."""
        with self._lock:
            full, _ = self._resolve(self._conn, run_id)
            row = self._conn.execute(f"SELECT {_COLUMNS} FROM runs WHERE id = ?",
                                     (full,)).fetchone()
            paths = self._paths([full])
        return self._run(row, paths.get(full, {}))

    # --- helpers -----------------------------------------------------------------------------

    def _write(self) -> _Transaction:
        return _Transaction(self._conn, self._lock)

    @staticmethod
    def _resolve(conn: sqlite3.Connection, prefix: str) -> tuple[str, str]:
        """(full id, recorded outcome) of the one run matching ``prefix``."""
        prefix = prefix.strip()
        if not prefix:
            raise RunNotFoundError("give a run id (see `spherepilot-gcs logs list`)")
        rows = conn.execute("SELECT id, outcome FROM runs WHERE substr(id, 1, ?) = ? "
                            "ORDER BY id LIMIT 6", (len(prefix), prefix)).fetchall()
        exact = [r for r in rows if r[0] == prefix]
        if exact or len(rows) == 1:
            return (exact or rows)[0]
        if not rows:
            raise RunNotFoundError(f"no run {prefix!r} in the catalog (see `logs list`)")
        some = ", ".join(r[0] for r in rows[:5])
        raise AmbiguousRunError(f"run id {prefix!r} is ambiguous ({some}...): give more of it")

    def _paths(self, run_ids: Iterable[str]) -> dict[str, dict[str, builtins.list[Path]]]:
        ids = builtins.list(run_ids)
        out: dict[str, dict[str, builtins.list[Path]]] = {}
        for start in range(0, len(ids), 500):  # SQLite's bound-parameter limit
            chunk = ids[start:start + 500]
            marks = ", ".join("?" * len(chunk))
            for run_id, kind, path in self._conn.execute(
                f"SELECT run_id, kind, path FROM artifacts WHERE run_id IN ({marks}) "
                "ORDER BY attached, rowid", chunk):
                out.setdefault(run_id, {}).setdefault(kind, []).append(self._load_path(path))
        return out

    def _store_path(self, path: Path) -> str:
        path = path.expanduser().absolute()
        try:
            return path.relative_to(self.root.absolute()).as_posix()
        except ValueError:
            return str(path)

    def _load_path(self, stored: str) -> Path:
        path = Path(stored)
        return path if path.is_absolute() else self.root / path

    @staticmethod
    def _run(row: tuple[Any, ...], paths: Mapping[str, builtins.list[Path]]) -> Run:
        (run_id, started, ended, recorded, sysid, vehicle, controller, experiment, profile,
         parameters, indicators, host, pid, boot, start) = row
        writer = ProcessId(host, int(pid), boot, start)
        outcome = recorded
        if recorded == RUNNING and is_alive(writer) is False:
            outcome = INCOMPLETE
        return Run(run_id, started, ended, outcome, recorded, sysid, vehicle, controller,
                   experiment, profile, json.loads(parameters),
                   None if indicators is None else json.loads(indicators), writer,
                   {kind: tuple(p) for kind, p in paths.items()})


def _finite(value: Any) -> Any:
    """JSON-safe copy: NaN and infinities become ``null`` (strict JSON has no NaN)."""
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_or_null(value: Mapping[str, Any] | None) -> str | None:
    return None if value is None else json.dumps(_finite(value), sort_keys=True)


class _Transaction:
    """``with``: hold the catalog lock and a ``BEGIN IMMEDIATE`` write transaction (taken up
    front, so a busy database waits ``busy_timeout`` instead of failing on lock upgrade)."""

    def __init__(self, conn: sqlite3.Connection, lock: threading.Lock) -> None:
        self._conn, self._lock = conn, lock

    def __enter__(self) -> sqlite3.Connection:
        self._lock.acquire()
        try:
            self._conn.execute("BEGIN IMMEDIATE")
        except BaseException:
            self._lock.release()
            raise
        return self._conn

    def __exit__(self, exc_type: object, *_rest: object) -> None:
        try:
            self._conn.execute("ROLLBACK" if exc_type is not None else "COMMIT")
        finally:
            self._lock.release()
