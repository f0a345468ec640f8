"""``spherepilot-sim serve --realtime`` seen by independent clients: python-can and pyserial."""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import can
import pytest

from onboard.protocols import nmea, xbus
from onboard.protocols import odrive_can as oc

serial = pytest.importorskip("serial", reason="pyserial is needed for the serial-port tests")

WINDOW_S = 2.0


@pytest.mark.alone
def test_independent_clients_see_can_and_serial_at_their_rates(
        serve: Callable[..., object], tmp_path: Path) -> None:
    path = tmp_path / "endpoints.json"
    served = serve("--realtime", "--course", "flat", "--endpoints", str(path))
    ep = json.loads(path.read_text())
    assert ep == served.endpoints  # type: ignore[attr-defined]
    bus = can.Bus(interface=ep["can"]["interface"], channel=ep["can"]["channel"])
    imu = serial.Serial(ep["imu"]["port"], ep["imu"]["baud"], timeout=0)
    rtk = serial.Serial(ep["rtk"]["port"], ep["rtk"]["baud"], timeout=0)
    try:
        time.sleep(0.2)
        imu.reset_input_buffer()  # drop what queued while nobody read
        rtk.reset_input_buffer()
        deframer, reader = xbus.XbusDeframer(), nmea.NmeaReader()
        frames: Counter[tuple[int, int]] = Counter()
        imu_samples: list[xbus.ImuSample] = []
        ggas: list[nmea.Gga] = []
        warmup_end = time.monotonic() + 0.3
        end = warmup_end + WINDOW_S
        while (now := time.monotonic()) < end:
            counting = now >= warmup_end
            while (msg := bus.recv(0.0)) is not None:
                if counting and not msg.is_remote_frame:
                    frames[oc.split_id(msg.arbitration_id)] += 1
            got_imu = [s for s in deframer.feed(imu.read(65536)) if isinstance(s, xbus.ImuSample)]
            got_gga = [m for m in reader.feed(rtk.read(65536)) if isinstance(m, nmea.Gga)]
            if counting:
                imu_samples += got_imu
                ggas += got_gga
            time.sleep(0.002)
    finally:
        imu.close()
        rtk.close()
        bus.shutdown()
    rates = {
        "gga_hz": len(ggas) / WINDOW_S,
        "imu_hz": len(imu_samples) / WINDOW_S,
        **{f"node{n}_{name}_hz": frames[(n, cmd)] / WINDOW_S for n in (0, 1)
           for name, cmd in (("encoder", oc.CmdId.GET_ENCODER_ESTIMATES),
                             ("heartbeat", oc.CmdId.HEARTBEAT))},
    }
    print(json.dumps(rates))
    assert 15.0 <= rates["gga_hz"] <= 25.0
    assert 300.0 <= rates["imu_hz"] <= 500.0
    for n in (0, 1):
        assert 350.0 <= rates[f"node{n}_encoder_hz"] <= 650.0
        assert 7.0 <= rates[f"node{n}_heartbeat_hz"] <= 13.0
    assert deframer.stats.checksum_errors == 0 and reader.stats.checksum_errors == 0
    assert all(g.fix_quality == nmea.FixQuality.RTK_FIXED for g in ggas)
    assert all(s.status_word == 0x3 for s in imu_samples)
