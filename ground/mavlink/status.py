"""``status``: the vehicle's state from its telemetry, as one JSON document or a table.

Sources (MAVLink units converted to SI at this edge): HEARTBEAT (mode, armed, system status),
SYS_STATUS (sensor bits, load, battery), LOCAL_POSITION_NED (x, vx: the robot's forward axis
is local x), GLOBAL_POSITION_INT, ATTITUDE (pitch = pendulum angle phi on SpherePilot),
GPS_RAW_INT, BATTERY_STATUS, NAMED_VALUE_FLOAT (controller internals), STATUSTEXT. A vehicle
that does not stream a message is asked once with MAV_CMD_REQUEST_MESSAGE; what never comes
is ``null``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ground.mavlink.commands import mode_label
from ground.mavlink.link import Link
from ground.mavlink.mavtypes import Message, enum_name
from ground.mavlink.statustext import StatusText
from paper.text_table import pairs, table

WANTED = ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GPS_RAW_INT", "LOCAL_POSITION_NED")
REQUEST_AFTER_S = 0.6
COLLECT_MAX_S = 2.5
UINT16_UNKNOWN = 0xFFFF
TEXTS_SHOWN = 8
_IDS = {"SYS_STATUS": mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        "ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
        "GPS_RAW_INT": mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
        "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED}


class TelemetryCache:
    """The newest message of each type from the link's vehicle (a :class:`Link` listener)."""

    def __init__(self, link: Link) -> None:
        self._link = link
        self.latest: dict[str, Message] = {}
        self.named: dict[str, float] = {}

    def __call__(self, msg: Message, sent: bool) -> None:
        if sent or not self._link.from_vehicle(msg):
            return
        mtype = msg.get_type()
        self.latest[mtype] = msg
        if mtype == "NAMED_VALUE_FLOAT":
            self.named[str(msg.name)] = float(msg.value)

    def missing(self) -> list[str]:
        return [t for t in WANTED if t not in self.latest]


def collect(link: Link, cache: TelemetryCache, max_s: float = COLLECT_MAX_S) -> None:
    """Listen until every wanted message came (asking for the missing ones after a moment)."""
    start = time.monotonic()
    asked = False
    while cache.missing() and (elapsed := time.monotonic() - start) < max_s:
        if not asked and elapsed >= REQUEST_AFTER_S:
            asked = True
            v = link.vehicle
            for name in cache.missing():
                if name in _IDS:
                    link.send(mavlink2.MAVLink_command_long_message(
                        v.sysid, v.compid, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0,
                        float(_IDS[name]), 0, 0, 0, 0, 0, 0))
        link.pump(0.05)


def _known(value: float, scale: float, unknown: float | None = None) -> float | None:
    if unknown is not None and value == unknown:
        return None
    result = value * scale
    return result if math.isfinite(result) else None


def _sensors(msg: Message) -> list[dict[str, Any]]:
    out = []
    for bit, entry in sorted(mavlink2.enums["MAV_SYS_STATUS_SENSOR"].items()):
        if bit & (bit - 1) or bit >= 1 << 31 or not msg.onboard_control_sensors_present & bit:
            continue
        name = entry.name.removeprefix("MAV_SYS_STATUS_SENSOR_").removeprefix("MAV_SYS_STATUS_")
        out.append({"name": name,
                    "enabled": bool(msg.onboard_control_sensors_enabled & bit),
                    "healthy": bool(msg.onboard_control_sensors_health & bit)})
    return out


def _battery(latest: dict[str, Message]) -> dict[str, Any] | None:
    sys_status, battery = latest.get("SYS_STATUS"), latest.get("BATTERY_STATUS")
    if sys_status is None and battery is None:
        return None
    volts = amps = remaining = None
    if sys_status is not None:
        volts = _known(sys_status.voltage_battery, 1e-3, UINT16_UNKNOWN)
        amps = _known(sys_status.current_battery, 1e-2, -1)
        remaining = _known(sys_status.battery_remaining, 1.0, -1)
    if battery is not None:
        volts = volts if volts is not None else _known(battery.voltages[0], 1e-3,
                                                       UINT16_UNKNOWN)
        amps = amps if amps is not None else _known(battery.current_battery, 1e-2, -1)
    return {"voltage_v": volts, "current_a": amps, "remaining_pct": remaining}


def status_document(link: Link, cache: TelemetryCache,
                    texts: list[StatusText]) -> dict[str, Any]:
    """The status as one JSON-ready document (schema: see the module docstring / report)."""
    v = link.vehicle
    latest = cache.latest
    hb = latest.get("HEARTBEAT") or link.last_heartbeat()
    pos, glob, att = latest.get("LOCAL_POSITION_NED"), latest.get("GLOBAL_POSITION_INT"), \
        latest.get("ATTITUDE")
    gps, sys_status = latest.get("GPS_RAW_INT"), latest.get("SYS_STATUS")
    return {
        "vehicle": {"sysid": v.sysid, "compid": v.compid, "type": v.type_name,
                    "autopilot": v.autopilot_name, "signed": v.signed},
        "heartbeat_age_s": None if hb is None else round(max(0.0, time.time() - hb._timestamp),
                                                         3),
        "mode": None if hb is None else mode_label(hb),
        "custom_mode": None if hb is None else int(hb.custom_mode),
        "armed": None if hb is None else bool(hb.base_mode
                                              & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
        "system_status": None if hb is None else enum_name("MAV_STATE", hb.system_status,
                                                            "MAV_STATE_"),
        "position": None if pos is None else {
            "x_m": pos.x, "y_m": pos.y, "z_m": pos.z,
            "vx_m_s": pos.vx, "vy_m_s": pos.vy, "vz_m_s": pos.vz},
        "global_position": None if glob is None else {
            "lat_deg": glob.lat * 1e-7, "lon_deg": glob.lon * 1e-7, "alt_m": glob.alt * 1e-3},
        "pendulum": None if att is None else {
            "phi_rad": att.pitch, "phi_deg": math.degrees(att.pitch),
            "phid_rad_s": att.pitchspeed},
        "gps": None if gps is None else {
            "fix_type": int(gps.fix_type),
            "fix": enum_name("GPS_FIX_TYPE", gps.fix_type, "GPS_FIX_TYPE_"),
            "satellites": None if gps.satellites_visible == 255 else int(gps.satellites_visible),
            "hdop": _known(gps.eph, 1e-2, UINT16_UNKNOWN),
            "speed_m_s": _known(gps.vel, 1e-2, UINT16_UNKNOWN)},
        "battery": _battery(latest),
        "load_pct": None if sys_status is None else _known(sys_status.load, 0.1),
        "sensors": None if sys_status is None else _sensors(sys_status),
        "controller": dict(sorted(cache.named.items())),
        "statustexts": [t.as_dict() for t in texts[-TEXTS_SHOWN:]],
    }


def current_status(link: Link, cache: TelemetryCache) -> dict[str, Any]:
    """The document of ``status --json`` (and ``GET /api/status``) from what ``cache`` holds,
    with the vehicle's recent STATUSTEXTs."""
    return status_document(link, cache, link.texts.since(0, sysid=link.vehicle.sysid))


def _num(value: float | None, fmt: str, unit: str) -> str:
    return "?" if value is None else f"{value:{fmt}} {unit}".rstrip()


def format_status(doc: dict[str, Any]) -> str:
    """The status document as key/value lines, a sensor table and the recent texts."""
    v = doc["vehicle"]
    rows = [("vehicle", f"sysid {v['sysid']} comp {v['compid']}  {v['type']} / "
                        f"{v['autopilot']}{'  signed' if v['signed'] else ''}")]
    if doc["mode"] is not None:
        rows.append(("mode", f"{doc['mode']} ({doc['custom_mode']})  "
                             f"{'ARMED' if doc['armed'] else 'disarmed'}  "
                             f"{doc['system_status']}  (heartbeat {doc['heartbeat_age_s']:.1f} s"
                             " ago)"))
    if (p := doc["position"]) is not None:
        rows.append(("position", f"x {p['x_m']:.3f} m  vx {p['vx_m_s']:.3f} m/s"))
    if (g := doc["global_position"]) is not None:
        rows.append(("global", f"{g['lat_deg']:.7f} {g['lon_deg']:.7f}  alt {g['alt_m']:.2f} m"))
    if (a := doc["pendulum"]) is not None:
        rows.append(("pendulum", f"phi {a['phi_deg']:.2f} deg ({a['phi_rad']:.4f} rad)  "
                                 f"rate {a['phid_rad_s']:.3f} rad/s"))
    if (s := doc["gps"]) is not None:
        sats = "?" if s["satellites"] is None else s["satellites"]
        rows.append(("gps", f"{s['fix']}  {sats} sats  hdop {_num(s['hdop'], '.2f', '')}"))
    if (b := doc["battery"]) is not None:
        known = [(v, fmt, unit) for v, fmt, unit in ((b["voltage_v"], ".2f", "V"),
                 (b["current_a"], ".2f", "A"), (b["remaining_pct"], ".0f", "%")) if v is not None]
        rows.append(("battery", "  ".join(_num(v, f, u) for v, f, u in known)
                     or "not reported"))
    if doc["load_pct"] is not None:
        rows.append(("load", f"{doc['load_pct']:.1f} %"))
    if doc["controller"]:
        rows.append(("controller", "  ".join(f"{n} {v:.4g}" for n, v in
                                             doc["controller"].items())))
    parts = [pairs(rows)]
    if doc["sensors"]:
        parts.append(table(("SENSOR", "ENABLED", "HEALTHY"),
                           [(s["name"], s["enabled"], s["healthy"]) for s in doc["sensors"]]))
    missing = [k for k in ("position", "pendulum", "gps", "sensors") if doc[k] is None]
    if missing:
        parts.append(f"not received: {', '.join(missing)}")
    if doc["statustexts"]:
        parts.append("\n".join(f"{t['severity']:<9} {t['text']}" for t in doc["statustexts"]))
    return "\n\n".join(parts)
