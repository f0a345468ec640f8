"""Session-wide: say in the pytest header which CAN bus the process tests run on."""

from __future__ import annotations

import os
import socket


def pytest_report_header() -> list[str]:
    """One line: ``$SPHEREPILOT_TEST_CAN`` (or the built-in hub) and whether kernel CAN exists."""
    named = os.environ.get("SPHEREPILOT_TEST_CAN", "").strip()
    try:
        socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        kernel = "kernel CAN available"
    except (OSError, AttributeError) as exc:
        kernel = f"no kernel CAN ({exc}): socketcan variants are skipped"
    bus = f"SPHEREPILOT_TEST_CAN={named}" if named else "built-in vcan hub"
    return [f"CAN bus of the process tests: {bus}; {kernel}"]
