"""The run catalog's SQLite schema, its migrations and how a connection is opened.

The schema version is ``PRAGMA user_version`` (0 = an empty or new file). ``MIGRATIONS[i]``
takes version ``i`` to ``i + 1``; append new ones, never edit a released one. Migrating runs
in one ``BEGIN IMMEDIATE`` transaction, so two ground stations opening a new catalog at once
migrate it exactly once, and a killed migration leaves the previous version intact.

Durability: WAL journal (readers never block the writer; a commit is one append to the WAL)
with ``synchronous=FULL`` (the WAL is fsync-ed at every commit). NORMAL would already survive
a killed process; FULL also survives a power cut or kernel crash, and the catalog commits a few
times per run, so the fsync costs nothing that matters. ``busy_timeout`` makes a second writer
wait for the lock instead of failing.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ground.runlog.errors import CatalogVersionError

BUSY_TIMEOUT_S = 10.0

Migration = tuple[str, ...]

MIGRATIONS: tuple[Migration, ...] = (
    (  # 0 -> 1
        """CREATE TABLE runs (
            id            TEXT PRIMARY KEY,  -- YYYYMMDD-HHMMSS-xxxx (UTC start, random suffix)
            started       TEXT NOT NULL,     -- ISO 8601 UTC
            ended         TEXT,              -- NULL while running
            outcome       TEXT NOT NULL DEFAULT 'running'
                          CHECK (outcome IN ('running', 'complete', 'failed', 'aborted')),
            vehicle_sysid INTEGER,
            vehicle       TEXT NOT NULL DEFAULT '',   -- e.g. 'GROUND_ROVER / GENERIC'
            controller    TEXT NOT NULL DEFAULT '',
            experiment    INTEGER,           -- the paper's experiment number, if any
            profile       TEXT,              -- speed-profile file, if any
            parameters    TEXT NOT NULL DEFAULT '{}',  -- JSON: vehicle parameters at start
            indicators    TEXT,              -- JSON: the indicator report, NULL until computed
            writer_host   TEXT NOT NULL,
            writer_pid    INTEGER NOT NULL,
            writer_boot   TEXT NOT NULL DEFAULT '',
            writer_start  TEXT NOT NULL DEFAULT '',
            CHECK ((outcome = 'running') = (ended IS NULL))
        )""",
        "CREATE INDEX runs_by_start ON runs (started)",
        """CREATE TABLE artifacts (
            run_id   TEXT NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
            kind     TEXT NOT NULL,          -- tlog, plot, export, ...
            path     TEXT NOT NULL,          -- relative to the catalog's folder when inside it
            attached TEXT NOT NULL,          -- ISO 8601 UTC
            PRIMARY KEY (run_id, kind, path)
        )""",
    ),
)
"""Statements per version step (SQLite auto-commits DDL only outside a transaction, so each
step is a list of single statements, not a script)."""


def schema_version(conn: sqlite3.Connection) -> int:
    return int(conn.execute("PRAGMA user_version").fetchone()[0])


def migrate(conn: sqlite3.Connection, migrations: Sequence[Migration] = MIGRATIONS) -> int:
    """Bring the database to ``len(migrations)``; returns the version it was at.

    ``conn`` must be in autocommit mode (``isolation_level=None``).
    """
    target = len(migrations)
    if schema_version(conn) == target:
        return target
    conn.execute("BEGIN IMMEDIATE")
    try:
        found = schema_version(conn)  # re-read under the write lock: another process may have
        if found > target:
            raise CatalogVersionError(
                f"the run catalog has schema version {found}, newer than this spherepilot "
                f"understands ({target}): upgrade spherepilot or use another catalog")
        for step in migrations[found:]:
            for statement in step:
                conn.execute(statement)
        conn.execute(f"PRAGMA user_version = {target:d}")
        conn.execute("COMMIT")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    return found


def connect(path: Path, migrations: Sequence[Migration] = MIGRATIONS) -> sqlite3.Connection:
    """Open (creating) the catalog at ``path``: WAL, FULL sync, foreign keys, busy timeout,
    migrated. The connection is in autocommit mode: write with ``BEGIN IMMEDIATE``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    conn = sqlite3.connect(path, timeout=BUSY_TIMEOUT_S, isolation_level=None,
                           check_same_thread=False)
    try:
        conn.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
        _retry_locked(lambda: conn.execute("PRAGMA journal_mode = WAL"))
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")
        _retry_locked(lambda: migrate(conn, migrations))
    except BaseException:
        conn.close()
        raise
    return conn


def _retry_locked(action: Callable[[], object]) -> None:
    """Run ``action``, retrying while the database is locked, up to ``BUSY_TIMEOUT_S``.

    Two stations opening a NEW catalog at once race to switch it to WAL and to migrate it;
    SQLite reports SQLITE_BUSY at once (without its busy handler) where waiting could
    deadlock, so the retry is ours."""
    deadline = time.monotonic() + BUSY_TIMEOUT_S
    delay = 0.005
    while True:
        try:
            action()
            return
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(delay)
            delay = min(delay * 2.0, 0.2)
