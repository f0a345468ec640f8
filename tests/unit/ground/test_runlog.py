"""tlogs (both directions, read by pymavlink's own tools) and the SQLite run catalog, including
killed and concurrent writers."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

import ground
from ground.runlog import (
    CatalogVersionError,
    RunCatalog,
    RunLogError,
    RunNotFoundError,
    TlogReader,
    TlogWriter,
    default_catalog_path,
)
from ground.runlog.schema import MIGRATIONS, migrate, schema_version

ROOT = Path(ground.__file__).resolve().parents[1]
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"
T0 = 1_797_000_000.0  # a Unix time in December 2026


def vehicle() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def gcs() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)


def heartbeat(mav: mavlink2.MAVLink, custom_mode: int = 4) -> bytes:
    return bytes(mav.heartbeat_encode(mavlink2.MAV_TYPE_GROUND_ROVER,
                                      mavlink2.MAV_AUTOPILOT_GENERIC, 0, custom_mode, 3).pack(mav))


def position(mav: mavlink2.MAVLink, t_ms: int, x: float) -> bytes:
    return bytes(mav.local_position_ned_encode(t_ms, x, 0.0, 0.0, 3.0, 0.0, 0.0).pack(mav))


def gcs_heartbeat(mav: mavlink2.MAVLink) -> bytes:
    return bytes(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                      0, 0, 0).pack(mav))


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def write_sample_tlog(path: Path, n: int = 20) -> list[bytes]:
    """n rounds of (vehicle HEARTBEAT, vehicle LOCAL_POSITION_NED, our HEARTBEAT)."""
    veh, us = vehicle(), gcs()
    packets = []
    with TlogWriter(path, fsync_interval_s=0) as log:
        for k in range(n):
            for packet, sent in ((heartbeat(veh), False), (position(veh, 20 * k, 0.1 * k), False),
                                 (gcs_heartbeat(us), True)):
                log.write(packet, sent=sent, time_s=T0 + 0.02 * k)
                packets.append(packet)
    return packets


# --- tlog -----------------------------------------------------------------------------------

def test_round_trip_keeps_bytes_times_and_directions(tmp_path):
    # given packets of both directions, MAVLink 1 and 2, one of them signed
    veh, us = vehicle(), gcs()
    signer = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    v1 = mavlink1.MAVLink(None, srcSystem=1, srcComponent=1)
    sent_cmd = us.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(us)
    records = [
        (heartbeat(veh), False, 0, T0),
        (position(veh, 1234, 5.5), False, 1, T0 + 0.001),
        (bytes(sent_cmd), True, 0, T0 + 0.002),
        (bytes(signer.attitude_encode(99, 0, 0.2, 0, 0, 0, 0).pack(signer)), False, 2, T0 + 0.5),
        (bytes(v1.sys_status_encode(0, 0, 0, 0, 12000, 0, 0, 0, 0, 0, 0, 0, 0).pack(v1)),
         False, 0, T0 + 1.0),
    ]
    path = tmp_path / "a.tlog"
    # when written and read back
    with TlogWriter(path) as log:
        for packet, sent, link, t in records:
            log.write(packet, sent=sent, link=link, time_s=t)
    got = list(TlogReader(path))
    # then every packet comes back whole, with its time (4 us resolution) and direction
    assert [r.packet for r in got] == [p for p, *_ in records]
    assert [r.sent for r in got] == [s for _, s, *_ in records]
    assert [r.link for r in got] == [3 if s else link for _, s, link, _ in records]
    assert all(abs(r.time_s - t) <= 4e-6 for r, (*_, t) in zip(got, records, strict=True))
    types = [r.message.get_type() for r in got]
    assert types == ["HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_LONG", "ATTITUDE", "SYS_STATUS"]
    assert got[1].message.x == pytest.approx(5.5) and got[1].message.time_boot_ms == 1234
    assert got[2].message.get_srcSystem() == 255 and got[2].message.command == 400
    assert path.stat().st_size == sum(8 + len(p) for p, *_ in records)


def test_write_message_logs_what_went_over_the_wire(tmp_path):
    us = gcs()
    msg = us.heartbeat_encode(6, 8, 0, 0, 0)
    wire = bytes(msg.pack(us))
    with TlogWriter(tmp_path / "m.tlog") as log:
        log.write_message(msg, sent=True)
    (record,) = TlogReader(tmp_path / "m.tlog")
    assert record.packet == wire and record.sent


def test_mavlogdump_reads_heartbeat_and_local_position(tmp_path):
    path = tmp_path / "run.tlog"
    write_sample_tlog(path)
    out = subprocess.run([sys.executable, str(MAVLOGDUMP), "--types",
                          "HEARTBEAT,LOCAL_POSITION_NED", str(path)],
                         capture_output=True, text=True, timeout=30, check=True).stdout
    lines = out.splitlines()
    assert sum("HEARTBEAT" in line for line in lines) == 40  # 20 the vehicle's, 20 ours
    assert sum("LOCAL_POSITION_NED" in line for line in lines) == 20
    assert "2026-12-" in lines[0]  # the timestamps are read as Unix microseconds


def test_mavutil_sees_our_packets_on_link_3_as_mavproxy_writes_them(tmp_path):
    path = tmp_path / "run.tlog"
    write_sample_tlog(path, n=3)
    script = textwrap.dedent(f"""
        import os
        os.environ["MAVLINK20"] = "1"
        from pymavlink import mavutil
        log = mavutil.mavlink_connection({str(path)!r})
        while (m := log.recv_match()) is not None:
            print(m.get_type(), m.get_srcSystem(), m._link, int(m._timestamp))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=30, check=True).stdout.split("\n")
    rows = [line.split() for line in out if line]
    assert [r[:3] for r in rows[:3]] == [["HEARTBEAT", "1", "0"], ["LOCAL_POSITION_NED", "1", "0"],
                                         ["HEARTBEAT", "255", "3"]]
    assert len(rows) == 9 and {int(r[3]) for r in rows} == {int(T0)}


def test_a_torn_last_record_is_skipped(tmp_path):
    # given a tlog whose writer died in the middle of its last record
    path = tmp_path / "torn.tlog"
    packets = write_sample_tlog(path, n=5)
    with path.open("r+b") as fh:
        fh.truncate(path.stat().st_size - 7)
    # when read
    reader = TlogReader(path)
    got = list(reader)
    # then all whole records come back and the tail is reported
    assert [r.packet for r in got] == packets[:-1]
    assert reader.torn_tail and reader.skipped_bytes == 8 + len(packets[-1]) - 7
    done = subprocess.run([sys.executable, str(MAVLOGDUMP), str(path)], capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 0 and done.stdout.count("HEARTBEAT") == 9  # 5 + 4 whole
    # and a writer appending after the torn tail (a restarted ground station) is read on
    with TlogWriter(path) as log:
        log.write(packets[0], time_s=T0 + 1.0)
    reread = TlogReader(path)
    assert [r.packet for r in reread] == [*packets[:-1], packets[0]] and not reread.torn_tail


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.text("abcdefghij_", min_size=1, max_size=10),
                          st.floats(-1e6, 1e6, width=32), st.booleans(), st.integers(0, 2),
                          st.floats(0.0, 4e9, allow_nan=False)), max_size=30))
def test_any_records_round_trip(tmp_path_factory, records):
    path = tmp_path_factory.mktemp("prop") / "p.tlog"
    mav = vehicle()
    packets = [bytes(mav.named_value_float_encode(7, n.encode(), v).pack(mav))
               for n, v, *_ in records]
    with TlogWriter(path, fsync_interval_s=0) as log:
        for packet, (_, _, sent, link, t) in zip(packets, records, strict=True):
            log.write(packet, sent=sent, link=link, time_s=t)
    got = list(TlogReader(path))
    assert [(r.message.name, r.message.value) for r in got] == [(n, v) for n, v, *_ in records]
    assert [r.link for r in got] == [3 if sent else link for _, _, sent, link, _ in records]
    assert all(abs(r.time_s - t) < 1e-5 * max(1.0, t) for r, (*_, t) in zip(got, records,
                                                                                 strict=True))


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=600))
def test_arbitrary_bytes_never_break_the_reader(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("junk") / "j.tlog"
    path.write_bytes(data)
    reader = TlogReader(path)
    got = list(reader)
    assert reader.skipped_bytes + sum(8 + len(r.packet) for r in got) == len(data)


def test_garbage_between_records_is_skipped(tmp_path):
    path = tmp_path / "garbage.tlog"
    packets = write_sample_tlog(path, n=4)
    data = path.read_bytes()
    cut = 8 + len(packets[0])
    noise = bytes([0xFD, 0x09, 0x00]) + os.urandom(40) + bytes([0xFE, 0x05])
    path.write_bytes(data[:cut] + noise + data[cut:])
    reader = TlogReader(path)
    assert [r.packet for r in reader] == packets
    assert reader.skipped_bytes == len(noise) and not reader.torn_tail


def test_writer_refuses_anything_but_one_packet(tmp_path):
    veh = vehicle()
    log = TlogWriter(tmp_path / "x.tlog")
    with pytest.raises(ValueError, match="exactly one"):
        log.write(heartbeat(veh) + heartbeat(veh))
    with pytest.raises(ValueError, match="exactly one"):
        log.write(b"\x00garbage")
    with pytest.raises(ValueError, match="link"):
        log.write(heartbeat(veh), link=3)
    log.close()
    log.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        log.write(heartbeat(veh))
    assert log.records == 0 and (tmp_path / "x.tlog").stat().st_size == 0


def test_concurrent_writers_never_interleave_records(tmp_path):
    path = tmp_path / "threads.tlog"
    log = TlogWriter(path, fsync_interval_s=0.01)

    def pump(sysid: int) -> None:
        mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        for k in range(300):
            log.write(position(mav, k, float(k)), sent=sysid % 2 == 0)

    threads = [threading.Thread(target=pump, args=(s,)) for s in (1, 2, 3, 4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    log.close()
    reader = TlogReader(path)
    got = list(reader)
    assert len(got) == 1200 and reader.skipped_bytes == 0
    for sysid in (1, 2, 3, 4):
        mine = [r for r in got if r.message.get_srcSystem() == sysid]
        assert [r.message.time_boot_ms for r in mine] == list(range(300))
        assert all(r.sent == (sysid % 2 == 0) for r in mine)


def test_the_writer_fsyncs_periodically_and_on_close(tmp_path, monkeypatch):
    calls: list[int] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    log = TlogWriter(tmp_path / "s.tlog", fsync_interval_s=0.01)
    log.write(heartbeat(vehicle()))
    deadline = threading.Event()
    for _ in range(200):
        if calls:
            break
        deadline.wait(0.01)
    assert calls, "the background fsync never ran"
    before = len(calls)
    log.close()
    assert len(calls) == before + 1 and log.closed


# --- catalog --------------------------------------------------------------------------------

def test_run_lifecycle(tmp_path):
    cat = RunCatalog(tmp_path / "data" / "runs.sqlite")
    # given a run started by this process
    run = cat.start_run(controller="fai-hsmc", experiment=1, vehicle_sysid=1,
                        vehicle="GROUND_ROVER / GENERIC", parameters={"CTL_TYPE": 0.0})
    assert run.outcome == "running" and run.ended is None and run.indicators is None
    assert run.tlog == tmp_path / "data" / "runs" / run.id / f"{run.id}.tlog"
    assert run.tlog.parent.is_dir()
    assert len(run.id) == 20 and run.id[8] == "-" and run.id[15] == "-"
    # when its files are attached and it is finished with indicators
    plot = run.tlog.parent / "plot.png"
    cat.attach(run.id, "plot", plot)
    cat.attach(run.id, "plot", plot)  # twice is once
    done = cat.finish(run.id[:13], "complete", {"experiment": 1, "converged": True,
                                                "stage1": {"t_r_s": float("nan")}})
    # then the catalog shows it closed, with everything it was given
    assert done.outcome == done.recorded_outcome == "complete" and done.ended is not None
    assert done.indicators == {"experiment": 1, "converged": True, "stage1": {"t_r_s": None}}
    assert done.paths["plot"] == (plot,)
    shown = cat.show(run.id[:17]).to_json()
    assert shown["tlog"] == str(run.tlog) and shown["parameters"] == {"CTL_TYPE": 0.0}
    assert shown["vehicle"] == {"sysid": 1, "description": "GROUND_ROVER / GENERIC"}
    assert [r.id for r in cat.list()] == [run.id]
    with pytest.raises(RunLogError, match="already closed"):
        cat.finish(run.id, "failed")
    # and deleting it removes the row and its folder
    cat.delete(run.id)
    assert cat.list() == [] and not run.tlog.parent.exists()
    with pytest.raises(RunNotFoundError):
        cat.show(run.id)


def test_listing_is_newest_first_and_prefixes_must_be_unique(tmp_path):
    from datetime import UTC, datetime

    cat = RunCatalog(tmp_path / "runs.sqlite")
    ids = [cat.start_run(started=datetime(2026, 12, 14, 22, 15, s, tzinfo=UTC)).id
           for s in (1, 2, 3)]
    assert [r.id for r in cat.list()] == ids[::-1]
    assert [r.id for r in cat.list(limit=2)] == ids[:0:-1]
    with pytest.raises(RunLogError, match="ambiguous"):
        cat.show("20261214-2215")
    assert cat.show(ids[1][:16]).id == ids[1]
    with pytest.raises(RunNotFoundError):
        cat.show("1999")
    with pytest.raises(RunLogError, match="outcome"):
        cat.finish(ids[0], "great")
    with pytest.raises(RunLogError, match="still being written"):
        cat.delete(ids[0])
    cat.delete(ids[0], force=True)
    assert len(cat.list()) == 2


def test_paths_inside_the_catalog_folder_move_with_it(tmp_path):
    cat = RunCatalog(tmp_path / "a" / "runs.sqlite")
    run = cat.start_run()
    cat.attach(run.id, "export", tmp_path / "elsewhere.csv")
    cat.close()
    (tmp_path / "a").rename(tmp_path / "b")
    moved = RunCatalog(tmp_path / "b" / "runs.sqlite").show(run.id)
    assert moved.tlog == tmp_path / "b" / "runs" / run.id / f"{run.id}.tlog"
    assert moved.paths["export"] == (tmp_path / "elsewhere.csv",)


def test_default_location_follows_xdg_data_home(tmp_path):
    assert default_catalog_path({"XDG_DATA_HOME": str(tmp_path)}) == \
        tmp_path / "spherepilot" / "runs.sqlite"
    assert default_catalog_path({}) == Path.home() / ".local/share/spherepilot/runs.sqlite"


def test_the_catalog_is_wal_with_full_sync(tmp_path):
    cat = RunCatalog(tmp_path / "runs.sqlite")
    conn = cat._conn
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    assert conn.execute("PRAGMA busy_timeout").fetchone()[0] >= 5000


# --- schema migrations ----------------------------------------------------------------------

def test_an_empty_file_is_migrated_to_the_current_schema(tmp_path):
    path = tmp_path / "runs.sqlite"
    path.touch()
    RunCatalog(path).start_run()
    conn = sqlite3.connect(path)
    assert schema_version(conn) == len(MIGRATIONS)
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"runs", "artifacts"} <= tables


def test_migrations_run_once_in_order_and_keep_data(tmp_path):
    conn = sqlite3.connect(tmp_path / "m.sqlite", isolation_level=None)
    steps = (("CREATE TABLE t (a INTEGER)", "INSERT INTO t VALUES (1)"),
             ("ALTER TABLE t ADD COLUMN b TEXT DEFAULT 'x'",))
    assert migrate(conn, steps[:1]) == 0
    assert migrate(conn, steps[:1]) == 1  # already there: nothing runs twice
    assert migrate(conn, steps) == 1
    assert schema_version(conn) == 2
    assert conn.execute("SELECT a, b FROM t").fetchall() == [(1, "x")]


def test_a_failed_migration_leaves_the_previous_version(tmp_path):
    conn = sqlite3.connect(tmp_path / "m.sqlite", isolation_level=None)
    migrate(conn, (("CREATE TABLE t (a INTEGER)",),))
    with pytest.raises(sqlite3.OperationalError):
        migrate(conn, (("CREATE TABLE t (a INTEGER)",), ("CREATE TABLE u (a)", "BAD SQL")))
    assert schema_version(conn) == 1
    assert conn.execute("SELECT count(*) FROM sqlite_master WHERE name = 'u'").fetchone()[0] == 0


def test_a_newer_catalog_or_a_foreign_file_is_refused(tmp_path):
    newer = tmp_path / "newer.sqlite"
    sqlite3.connect(newer).execute(f"PRAGMA user_version = {len(MIGRATIONS) + 1}")
    with pytest.raises(CatalogVersionError, match="upgrade spherepilot"):
        RunCatalog(newer)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(RunLogError, match="cannot open the run catalog"):
        RunCatalog(junk)


# --- dead writers ---------------------------------------------------------------------------

def _set_writer(path: Path, run_id: str, **columns: object) -> None:
    conn = sqlite3.connect(path)
    for name, value in columns.items():
        conn.execute(f"UPDATE runs SET writer_{name} = ? WHERE id = ?", (value, run_id))
    conn.commit()
    conn.close()


def test_a_run_whose_writer_is_gone_is_listed_incomplete(tmp_path):
    path = tmp_path / "runs.sqlite"
    cat = RunCatalog(path)
    alive, dead, zombie, reused, remote = (cat.start_run() for _ in range(5))
    gone = subprocess.Popen(["true"])
    gone.wait()
    undead = subprocess.Popen(["true"])  # exits, never reaped while we look: a zombie
    for _ in range(200):
        if Path(f"/proc/{undead.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
            break
        threading.Event().wait(0.01)
    _set_writer(path, dead.id, pid=gone.pid, start="")
    _set_writer(path, zombie.id, pid=undead.pid, start="")
    _set_writer(path, reused.id, start="1")  # our pid, but started at another time
    _set_writer(path, remote.id, host="another-host", pid=1)
    shown = {r.id: r.outcome for r in cat.list()}
    undead.wait()
    assert shown == {alive.id: "running", dead.id: "incomplete", zombie.id: "incomplete",
                     reused.id: "incomplete", remote.id: "running"}
    assert cat.show(dead.id).recorded_outcome == "running"
    assert cat.finish(dead.id, "aborted").outcome == "aborted"  # an incomplete run can be closed


def test_sigkill_leaves_an_incomplete_run_and_a_readable_tlog(tmp_path):
    # given a ground station that started a run and logs telemetry
    catalog = tmp_path / "runs.sqlite"
    script = textwrap.dedent(f"""
        import sys
        from pymavlink.dialects.v20 import common as m
        from ground.runlog import RunCatalog, TlogWriter
        run = RunCatalog({str(catalog)!r}).start_run(controller="pid", experiment=2)
        veh = m.MAVLink(None, srcSystem=1, srcComponent=1)
        log = TlogWriter(run.tlog, fsync_interval_s=0.05)
        k = 0
        while True:
            log.write(veh.heartbeat_encode(10, 0, 129, 10, 4).pack(veh))
            log.write(veh.local_position_ned_encode(k, 0.01 * k, 0, 0, 1, 0, 0).pack(veh))
            k += 1
            if k == 500:
                print(run.id, flush=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                            env=child_env())
    try:
        assert proc.stdout is not None
        run_id = proc.stdout.readline().strip()
        assert run_id, "the child never started its run"
    finally:
        # when it is killed without a chance to clean up
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    # then the catalog lists the run as incomplete and the tlog reads up to the kill
    (run,) = RunCatalog(catalog).list()
    assert run.id == run_id and run.outcome == "incomplete" and run.controller == "pid"
    assert run.tlog is not None
    reader = TlogReader(run.tlog)
    types = [r.message.get_type() for r in reader]
    assert len(types) >= 1000 and reader.skipped_bytes <= 8 + 280
    assert {"HEARTBEAT", "LOCAL_POSITION_NED"} == set(types)


def test_two_ground_stations_writing_at_once_corrupt_nothing(tmp_path):
    # given two processes hammering a catalog that does not exist yet
    catalog = tmp_path / "new" / "runs.sqlite"
    script = textwrap.dedent(f"""
        import sys
        from ground.runlog import RunCatalog
        cat = RunCatalog({str(catalog)!r})
        sys.stdin.readline()  # start together
        for k in range(40):
            run = cat.start_run(controller=sys.argv[1], parameters={{"k": k}})
            cat.attach(run.id, "plot", run.tlog.with_suffix(".png"))
            cat.finish(run.id, "complete", {{"k": k}})
            cat.list(limit=5)
    """)
    procs = [subprocess.Popen([sys.executable, "-c", script, name], stdin=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=child_env())
             for name in ("gcs-a", "gcs-b")]
    outs = [p.communicate("go\n", timeout=60)[1] for p in procs]
    # then both succeed and every run is there, whole
    assert [p.returncode for p in procs] == [0, 0], outs
    runs = RunCatalog(catalog).list()
    assert len(runs) == 80 and {r.outcome for r in runs} == {"complete"}
    for name in ("gcs-a", "gcs-b"):
        mine = [r for r in runs if r.controller == name]
        assert sorted(r.parameters["k"] for r in mine) == list(range(40))
        assert all(r.indicators == r.parameters and len(r.paths["plot"]) == 1 for r in mine)
    conn = sqlite3.connect(catalog)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
