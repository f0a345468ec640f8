"""``spherepilot-onboard probe``: open every configured device, listen, report.

The bring-up tool: it asks each drive for its bus voltage, listens for ``seconds`` and reports
per device whether it was found, its message rates over the listening window, its errors and
its last values, as the JSON of docs/interfaces.md (plus extra keys) or as a table. A device that
cannot be opened (missing, or a serial port another process holds: ports are opened
exclusively) is reported ``found: false`` with an ``error`` string; ``missing`` lists every
configured device not found, and the command then exits 1 after its report.

Against a ``serve --lockstep`` simulator nothing streams: the plant (and with it every
encoder, IMU and RTK message) advances only when a torque command steps it, and probe sends
none, so the report says so (``note``) rather than leave "IMU NO" unexplained.
"""

from __future__ import annotations

import math
import time
from contextlib import ExitStack
from typing import Any

from onboard.drivers.can_bus_health import interface_name
from onboard.drivers.can_drive import CanDriveClient, open_can_bus
from onboard.drivers.drive_types import DriveClientConfig, DriveSnapshot
from onboard.drivers.imu import ImuReader, ImuSnapshot
from onboard.drivers.rtk import RtkReader, RtkSnapshot
from onboard.setup.devices import DeviceConfig
from onboard.support.errors import DeviceError

LOCKSTEP_NOTE = ("lockstep simulator: it sends encoders, IMU and RTK only when a torque "
                 "command steps the plant, and probe sends none, so it sees nothing; probe "
                 "'spherepilot-sim serve --realtime' to see them")
VOLTAGE_RETRY_S = 0.5  # re-ask drives that have not answered yet
_TICK_S = 0.05

Report = dict[str, Any]


def run_probe(devices: DeviceConfig, seconds: float) -> Report:
    """Open ``devices``, listen ``seconds`` [s], close everything, return the report."""
    with ExitStack() as stack:
        client: CanDriveClient | None = None
        errors: dict[str, str] = {}
        if devices.can is not None:
            try:
                bus = open_can_bus(devices.can.interface, devices.can.channel,
                                   devices.can.bitrate)
            except DeviceError as exc:
                errors["can"] = exc.message
            else:
                stack.callback(bus.shutdown)
                client = CanDriveClient(bus, DriveClientConfig(nodes=devices.drives)).start()
                stack.callback(client.close)
        imu: ImuReader | None = None
        rtk: RtkReader | None = None
        if devices.imu is not None:
            try:
                imu = stack.enter_context(ImuReader.open(devices.imu.port, devices.imu.baud))
            except DeviceError as exc:
                errors["imu"] = exc.message
        if devices.rtk is not None:
            try:
                rtk = stack.enter_context(RtkReader.open(devices.rtk.port, devices.rtk.baud))
            except DeviceError as exc:
                errors["rtk"] = exc.message

        t0 = time.monotonic()
        base = client.snapshots() if client else {}
        imu0 = imu.snapshot().samples if imu else 0
        rtk0 = rtk.snapshot().fix.sequence if rtk else -1
        asked = -math.inf
        while (now := time.monotonic()) - t0 < seconds:
            if client is not None and now - asked >= VOLTAGE_RETRY_S:
                asked = now
                for node, snap in client.snapshots().items():
                    if snap.bus_voltage_v is None:
                        client.request_bus_voltage(node)
            time.sleep(min(_TICK_S, max(0.0, seconds - (now - t0))))
        elapsed = max(time.monotonic() - t0, 1e-9)

        report: Report = {"seconds": round(elapsed, 3)}
        if devices.sim_clock == "lockstep":
            report["note"] = LOCKSTEP_NOTE
        report["drives"] = [_drive(s, base[n], elapsed)
                            for n, s in client.snapshots().items()] if client else [
            _missing_drive(n, errors.get("can", "CAN bus not configured"))
            for n in devices.drives]
        report["can"] = _can(devices, client, errors.get("can"))
        report["imu"] = _imu(devices, imu.snapshot() if imu else None, imu0, elapsed,
                             errors.get("imu"))
        report["rtk"] = _rtk(devices, rtk.snapshot() if rtk else None, rtk0, elapsed,
                             errors.get("rtk"))
        report["missing"] = missing_devices(devices, report)
    return report


def missing_devices(devices: DeviceConfig, report: Report) -> list[str]:
    """The configured devices the report did not find (``drive 0``, ``imu``, ``rtk``)."""
    missing = [f"drive {d['node_id']}" for d in report["drives"] if not d["found"]]
    for name, configured in (("imu", devices.imu), ("rtk", devices.rtk)):
        if configured is not None and not report[name]["found"]:
            missing.append(name)
    return missing


def _r(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(value, digits)


def _drive(s: DriveSnapshot, base: DriveSnapshot, elapsed: float) -> Report:
    return {
        "node_id": s.node_id, "found": s.found,
        "encoder_hz": round((s.encoder_frames - base.encoder_frames) / elapsed, 2),
        "heartbeat_hz": round((s.heartbeat_frames - base.heartbeat_frames) / elapsed, 2),
        "axis_state": s.axis_state_name, "errors": s.axis_error,
        "bus_voltage_v": _r(s.bus_voltage_v),
        "axis_error_names": s.axis_error_names, "bus_current_a": _r(s.bus_current_a),
        "procedure_result": None if s.procedure_result is None else int(s.procedure_result),
        "pos_turns": _r(s.pos_turns, 6), "vel_turns_s": _r(s.vel_turns_s, 6),
        "encoder_frames": s.encoder_frames, "heartbeat_frames": s.heartbeat_frames,
        "malformed_frames": s.malformed_frames, "send_errors": s.send_errors,
        "healthy": s.healthy, "faults": [f.name for f in type(s.faults) if f & s.faults],
    }


def _missing_drive(node: int, error: str) -> Report:
    return {"node_id": node, "found": False, "encoder_hz": 0.0, "heartbeat_hz": 0.0,
            "axis_state": None, "errors": 0, "bus_voltage_v": None, "error": error}


def _can(devices: DeviceConfig, client: CanDriveClient | None, error: str | None) -> Report:
    cfg = devices.can
    out: Report = {"configured": cfg is not None,
                   "interface": cfg.interface if cfg else None,
                   "channel": cfg.channel if cfg else None}
    if client is not None:  # the bus opened: name what python-can found (also from $CAN_*)
        client.poll_bus_state()
        st, health = client.bus_stats(), client.bus_health()
        out.update(interface=out["interface"] or interface_name(client.bus),
                   channel_info=health.interface, state=health.state.value,
                   bus_off_events=health.bus_off_events, last_error_frame=health.last_error,
                   timestamps="bus" if st.bus_stamped_frames else "reception")
        out.update(frames=st.frames, unknown_frames=st.unknown_frames,
                   malformed_frames=st.malformed_frames, error_frames=st.error_frames,
                   other_nodes=sorted(st.other_nodes), send_errors=st.send_errors,
                   receive_errors=st.receive_errors, last_error=st.last_error)
    if error is not None:
        out["error"] = error
    return out


def _imu(devices: DeviceConfig, s: ImuSnapshot | None, base: int, elapsed: float,
         error: str | None) -> Report:
    if s is None:
        return {"found": False, "rate_hz": 0.0, "checksum_errors": 0, "pitch_rad": None,
                "port": devices.imu.port if devices.imu else None,
                "error": error or "IMU not configured"}
    latest = s.latest
    euler = latest.sample.euler if latest else None
    return {
        "found": s.found, "rate_hz": round((s.samples - base) / elapsed, 2),
        "checksum_errors": s.checksum_errors, "pitch_rad": _r(s.pitch_rad, 6), "port": s.port,
        "roll_rad": _r(euler.roll_rad, 6) if euler else None,
        "yaw_rad": _r(euler.yaw_rad, 6) if euler else None,
        "samples": s.samples, "packet_counter": latest.sample.packet_counter if latest else None,
        "sample_time_us": latest.sample.sample_time_us if latest else None,
        "garbage_bytes": s.garbage_bytes, "counter_gaps": s.counter_gaps,
        "lost_samples": s.lost_samples, "read_errors": s.read_errors, "healthy": s.healthy,
    }


def _rtk(devices: DeviceConfig, s: RtkSnapshot | None, base: int, elapsed: float,
         error: str | None) -> Report:
    if s is None:
        return {"found": False, "rate_hz": 0.0, "fix_quality": None, "checksum_errors": 0,
                "port": devices.rtk.port if devices.rtk else None,
                "error": error or "RTK not configured"}
    f = s.fix
    return {
        "found": s.found, "rate_hz": round((f.sequence - base) / elapsed, 2),
        "fix_quality": None if f.fix_quality is None else int(f.fix_quality),
        "checksum_errors": s.checksum_errors, "port": s.port,
        "lat_deg": _r(f.lat_deg, 9), "lon_deg": _r(f.lon_deg, 9),
        "altitude_msl_m": _r(f.altitude_msl_m), "satellites": f.satellites, "hdop": f.hdop,
        "utc_time_s": _r(f.utc_time_s), "lat_sigma_m": _r(f.lat_sigma_m),
        "lon_sigma_m": _r(f.lon_sigma_m), "alt_sigma_m": _r(f.alt_sigma_m),
        "speed_m_s": _r(f.speed_m_s), "course_true_rad": _r(f.course_true_rad, 6),
        "sentences": s.sentences, "malformed": s.malformed, "garbage_bytes": s.garbage_bytes,
        "read_errors": s.read_errors, "healthy": s.healthy,
    }


def format_report(report: Report) -> str:
    """The report as a table for people (degrees at this edge only)."""
    rows = [("device", "found", "rate", "errors", "last values")]
    can_error = report["can"].get("error")
    for d in report["drives"]:
        rate = f"enc {d['encoder_hz']:.1f} Hz, hb {d['heartbeat_hz']:.1f} Hz"
        volts = "" if d["bus_voltage_v"] is None else f", {d['bus_voltage_v']:.2f} V"
        if d["found"]:
            names = ",".join(d.get("axis_error_names", [])) or "none"
            last = f"{d['axis_state'] or 'no heartbeat'}{volts}"
            errs = f"0x{d['errors']:X} {names}" if d["errors"] else "0"
        else:
            last, errs = d.get("error") or can_error or "no frames from this node", "-"
        rows.append((f"drive {d['node_id']}", _yes(d["found"]), rate, errs, last))
    imu = report["imu"]
    if imu["found"]:
        pitch = imu["pitch_rad"]
        last = "no attitude" if pitch is None else f"pitch {math.degrees(pitch):.2f} deg"
    else:
        last = imu.get("error") or "no samples"
    rows.append((f"imu {imu['port'] or ''}".strip(), _yes(imu["found"]),
                 f"{imu['rate_hz']:.1f} Hz", f"{imu['checksum_errors']} checksum", last))
    rtk = report["rtk"]
    if rtk["found"]:
        q = rtk["fix_quality"]
        last = "no GGA" if q is None else f"fix {q}, {rtk.get('satellites')} sats, " \
            f"hdop {rtk.get('hdop')}"
    else:
        last = rtk.get("error") or "no sentences"
    rows.append((f"rtk {rtk['port'] or ''}".strip(), _yes(rtk["found"]),
                 f"{rtk['rate_hz']:.1f} Hz", f"{rtk['checksum_errors']} checksum", last))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4]
             for r in rows]
    can = report["can"]
    if can.get("configured"):
        where = can.get("channel_info") or f"{can['interface']} {can['channel']}"
        state = f" ({can['state']})" if can.get("state") not in (None, "active") else ""
        lines.append(f"CAN {where}{state}: {can.get('frames', 0)} frames, "
                     f"{can.get('unknown_frames', 0)} unknown, "
                     f"{can.get('malformed_frames', 0)} malformed"
                     + (f", other nodes {can['other_nodes']}" if can.get("other_nodes") else "")
                     + (f"; {can_error}" if can_error else ""))
    if report.get("missing"):
        lines.append(f"not found: {', '.join(report['missing'])}")
    if report.get("note"):
        lines.append(f"note: {report['note']}")
    return "\n".join(lines)


def _yes(found: bool) -> str:
    return "yes" if found else "NO"
