"""``spherepilot-gcs web`` (and ``demo --web``): bind, print the address (with the access
token off loopback), serve the browser view until Ctrl-C or SIGTERM, close the link."""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import socket
import sys
import tempfile
from collections.abc import Mapping
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from ground.commands.common import PROG, link_options
from ground.errors import GcsError, InputError
from ground.mavlink.link import Link, LinkOptions

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8080
COURSES = ("paper", "flat")
INSTALL_HINT = ("the browser view needs the 'web' extra: pip install 'spherepilot[web]' "
                "(starlette and uvicorn)")


def add_web_options(p: argparse.ArgumentParser, *, port: int = DEFAULT_PORT) -> None:
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to serve on (default {DEFAULT_HOST}; any other address "
                        "requires the access token printed at start)")
    p.add_argument("--port", type=int, default=port,
                   help=f"TCP port (default {port}; 0 picks a free one)")


def add_web(sub: Any, subcommand: Any) -> None:
    """Register ``web``; ``subcommand(sub, name, help, description)`` adds the link options."""
    from ground.commands.common import add_catalog_option

    p = subcommand(sub, "web", "the ground station in the browser (live, fly, runs)",
                   "Serve the browser ground station: Live (state and plots at 20 Hz), Fly "
                   "(arm, mode, speed, stop, experiments and profiles logged like `run`), "
                   "Runs (the `logs` catalog); JSON at /api/status and /api/runs.")
    add_web_options(p)
    p.add_argument("--course", choices=COURSES, default="paper",
                   help="whose features (D1-D3) the live position plot marks (default paper)")
    add_catalog_option(p)
    p.set_defaults(handler=web_handler)


def require_web_extra() -> None:
    """InputError with the install hint when starlette or uvicorn is missing."""
    missing = [m for m in ("starlette", "uvicorn") if find_spec(m) is None]
    if missing:
        raise InputError(f"{INSTALL_HINT}; missing: {', '.join(missing)}")


def _features(course: str) -> Mapping[str, float]:
    from paper.course import COURSE_FEATURES

    return COURSE_FEATURES[course]


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(64)
    except OSError as exc:
        sock.close()
        raise GcsError(f"cannot serve on {host}:{port}: {exc.strerror or exc} (choose "
                       "another --port)") from exc
    sock.set_inheritable(True)
    return sock


def serve_web(options: LinkOptions, catalog_path: Path, host: str, port: int, *,
              course: str = "paper", as_json: bool = False) -> int:
    """Serve until interrupted; prints ``serving URL`` (or one JSON line) when listening."""
    require_web_extra()
    import uvicorn

    from ground.web.app import WebGroundStation
    from ground.web.security import AccessPolicy
    from ground.web.session import VehicleSession

    if not 0 <= port <= 65535:
        raise InputError(f"--port must be 0-65535, not {port}")
    link = Link(options)  # a bad --master or a busy port fails here, with one line
    try:
        sock = _bind(host, port)
    except BaseException:
        link.close()
        raise
    bound = int(sock.getsockname()[1])
    policy = AccessPolicy.for_bind(host, bound)
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{bound}/" + ("" if policy.token is None else f"?token={policy.token}")
    session = VehicleSession(link, catalog_path)
    app = WebGroundStation(session, policy, _features(course)).app()
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off",
                                           timeout_graceful_shutdown=2))
    if as_json:
        print(json.dumps({"url": url, "host": host, "port": bound,
                          "token_required": policy.token is not None,
                          "master": options.master, "catalog": str(catalog_path)}), flush=True)
    else:
        print(f"serving the ground station at {url}", flush=True)
        if policy.token is not None:
            print(f"{PROG}: not loopback: every request needs the access token in that URL",
                  file=sys.stderr, flush=True)
    session.start()
    try:
        server.run(sockets=[sock])
    finally:
        session.close()
        sock.close()
    return 0


def web_handler(args: argparse.Namespace) -> int:
    """``spherepilot-gcs web``."""
    from ground.commands.common import catalog_path

    require_web_extra()
    return serve_web(link_options(args), catalog_path(args), args.host, args.port,
                     course=args.course, as_json=bool(getattr(args, "json", False)))


def web_demo(args: argparse.Namespace) -> int:
    """``spherepilot-gcs demo --web``: the simulator (paper course, lockstep at real time
    unless ``--realtime``) and the onboard service as processes, the browser view on them."""
    from ground.commands.common import catalog_path
    from ground.demo.processes import DEMO_START_TIMEOUT_S, demo_stack

    require_web_extra()
    workdir = Path(tempfile.mkdtemp(prefix="spherepilot-web-demo-"))
    try:
        with demo_stack(workdir, args.realtime, args.seed, speedup=1.0) as stack:
            base = link_options(args)
            options = LinkOptions(master=stack.master, sysid=base.sysid,
                                  signing_key=base.signing_key,
                                  timeout_s=max(base.timeout_s, DEMO_START_TIMEOUT_S))
            with contextlib.suppress(KeyboardInterrupt):
                return serve_web(options, catalog_path(args), args.host, args.port,
                                 course="paper", as_json=bool(getattr(args, "json", False)))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0
