"""The simulator and the onboard service in ONE process, on python-can's ``virtual`` bus.

python-can's virtual bus joins only buses of the same process, so this is the one way to run
the whole stack on it: the bridge serves from a thread, the onboard service runs in the main
thread (it installs the signal handlers; SIGTERM stops both). The ground station stays a
separate process on MAVLink. Usage (test helper)::

    python tests/integration/one_process_stack.py ENDPOINTS.json -- [onboard run arguments]
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

from onboard.cli import main as onboard_main
from sim_bridge.service.bridge import Bridge, BridgeConfig
from sim_bridge.service.sim_can import SimCanBus
from sim_bridge.service.simulation import SimConfig


def main(argv: list[str]) -> int:
    """Serve on a virtual bus, run the onboard service against it; its exit status."""
    if len(argv) < 2 or argv[1] != "--":
        print(__doc__, file=sys.stderr)
        return 2
    endpoints = Path(argv[0])
    bridge = Bridge(BridgeConfig(sim=SimConfig(course="flat"), speedup=10.0,
                                 endpoints_path=endpoints,
                                 can=SimCanBus("virtual", f"one-process-{os.getpid()}")))
    bridge.start()
    thread = threading.Thread(target=bridge.run, name="simulator", daemon=True)
    thread.start()
    try:
        return onboard_main(["run", "--sim-endpoints", str(endpoints), *argv[2:]])
    finally:
        bridge.request_stop()
        thread.join(5.0)
        bridge.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
