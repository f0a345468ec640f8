"""A reader that goes away (``spherepilot-sim compare | head``) ends a program quietly.

Python turns the closed pipe into BrokenPipeError at the next write, and once more when the
interpreter flushes stdout at exit; both would print a traceback. The programs' ``main`` runs
its body through :func:`run_quietly_on_closed_pipe`, once, so no subcommand needs to care.
(``ground.closed_pipe`` is the ground station's copy: ``ground`` never imports ``onboard``.)
SIGPIPE stays ignored: the onboard service and the simulator must never die of a socket.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable

EXIT_CLOSED_PIPE = 1  # the output was not all delivered


def run_quietly_on_closed_pipe(body: Callable[[], int]) -> int:
    """``body()``'s exit status, or EXIT_CLOSED_PIPE (no traceback) when stdout or stderr
    was closed by its reader."""
    try:
        status = body()
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        for stream in (sys.stdout, sys.stderr):  # nothing more can reach the reader
            with contextlib.suppress(OSError, ValueError):
                os.dup2(devnull, stream.fileno())
        os.close(devnull)
        return EXIT_CLOSED_PIPE
