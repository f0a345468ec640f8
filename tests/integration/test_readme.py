"""README.md is a tested document: every ```sh block runs as written, in order, as a newcomer
would type it in a fresh clone (here a scratch copy of the repository with this checkout's
``.venv``), with a scratch HOME, free loopback ports and the small sizes the README names. A block
fails when it exits non-zero (unless its note expects it) or prints a traceback; background
blocks (the simulator, the onboard service) run until a later block replaces them or the end,
then get Ctrl-C (SIGINT) as the README says, and every process is gone afterwards.

The MAVLink ports 14550 and 14551 become free ports (other tests run beside this one), and the
ground station's commands that talk to the vehicle get ``--master udpin:127.0.0.1:PORT``: what
the README's default endpoint is, on the free port.

The hidden notes, an HTML comment right before a ```sh block (invisible when the README is read)::

A note is an HTML comment right before a ```sh block (invisible when the README is read)::

    <!-- readme-test
    background NAME          run the block as a long-lived process (a terminal of its own);
                             a later block with the same NAME stops it first (Ctrl-C: SIGINT)
    ready "TEXT"             a background block is ready once TEXT appears in its output
    skip REASON              do not run the block (shown as the skip reason)
    skip-line PREFIX: REASON do not run the block's lines that start with PREFIX
    replace OLD => NEW       run with OLD replaced by NEW (the small sizes the README names)
    expect-exit N            the block is expected to exit with N (default 0)
    expect-output "TEXT"     its output must contain TEXT
    stdin "TEXT"             feed TEXT (\\n = newline) on standard input
    -->

"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

FENCE = re.compile(r"^```(sh|bash|shell)\s*$")
NOTE_START = "<!-- readme-test"


@dataclass(slots=True)
class Block:
    """One shell block: its first line number in the README, its code and its note."""

    line: int
    code: str
    background: str | None = None
    ready: str | None = None
    skip: str | None = None
    skip_lines: list[tuple[str, str]] = field(default_factory=list)
    replace: list[tuple[str, str]] = field(default_factory=list)
    expect_exit: int = 0
    expect_output: str | None = None
    stdin: str | None = None

    @property
    def name(self) -> str:
        first = next((ln for ln in self.code.splitlines() if ln.strip()), "")
        return f"L{self.line}: {first[:60]}"

    def commands(self) -> tuple[str, list[str]]:
        """The code to run (replacements applied, skipped lines left out) and the reasons of
        the lines left out."""
        kept, reasons = [], []
        for ln in self.code.splitlines():
            hit = next((why for prefix, why in self.skip_lines
                        if ln.strip().startswith(prefix)), None)
            if hit is not None:
                reasons.append(f"{ln.split('#')[0].strip()}: {hit}")
                continue
            for old, new in self.replace:
                ln = ln.replace(old, new)
            kept.append(ln)
        return "\n".join(kept) + "\n", reasons


def _apply_note(block: Block, note: list[str]) -> None:
    for raw in note:
        text = raw.strip()
        if not text:
            continue
        key, _, rest = text.partition(" ")
        if key == "background":
            block.background = rest.strip()
        elif key == "ready":
            block.ready = shlex.split(rest)[0]
        elif key == "skip":
            block.skip = rest.strip()
        elif key == "skip-line":
            prefix, _, why = rest.partition(":")
            block.skip_lines.append((prefix.strip(), why.strip()))
        elif key == "replace":
            old, sep, new = rest.partition(" => ")
            if not sep:
                raise ValueError(f"readme-test note: replace needs OLD => NEW: {text!r}")
            block.replace.append((old, new))
        elif key == "expect-exit":
            block.expect_exit = int(rest)
        elif key == "expect-output":
            block.expect_output = shlex.split(rest)[0]
        elif key == "stdin":
            block.stdin = shlex.split(rest)[0].replace("\\n", "\n")
        else:
            raise ValueError(f"readme-test note: unknown directive {text!r}")


def parse_blocks(text: str) -> list[Block]:
    """Every ```sh block of ``text`` in order, each with the note right before it."""
    lines = text.splitlines()
    blocks: list[Block] = []
    note: list[str] | None = None
    pending: list[str] | None = None  # the note of the next block
    i = 0
    while i < len(lines):
        ln = lines[i]
        if note is not None:
            if ln.strip() == "-->":
                pending, note = note, None
            else:
                note.append(ln)
            i += 1
            continue
        if ln.strip() == NOTE_START:
            note = []
            i += 1
            continue
        if FENCE.match(ln.strip()):
            start = i + 1
            end = start
            while end < len(lines) and lines[end].strip() != "```":
                end += 1
            block = Block(line=start + 1, code="\n".join(lines[start:end]))
            _apply_note(block, pending or [])
            blocks.append(block)
            pending = None
            i = end + 1
            continue
        if ln.startswith("```"):  # another language: skip the whole fence
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                i += 1
        elif ln.strip() and pending is not None:
            raise ValueError(f"README line {i + 1}: a readme-test note must come right "
                             "before its ```sh block")
        i += 1
    return blocks


# --- running them ------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
BLOCKS = parse_blocks((ROOT / "README.md").read_text())
TRACEBACK = "Traceback (most recent call last)"
READY_TIMEOUT_S = 180.0
BLOCK_TIMEOUT_S = 900.0
STOP_WAIT_S = 30.0
VEHICLE_COMMANDS = r"(?:status|arm|disarm|mode|speed|stop|params|run)\b"
GONE = (ProcessLookupError, PermissionError)
NOT_COPIED = (".venv", ".git", "__pycache__", "*.egg-info", ".pytest_cache", ".mypy_cache",
              ".ruff_cache", ".hypothesis", "build", "dist", "fullstack-mc", "sim.json", "mav.*")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(slots=True)
class Background:
    """A background block: its process group and where its output goes."""

    proc: subprocess.Popen[bytes]
    out: Path

    def text(self) -> str:
        return self.out.read_text(errors="replace")

    def stop(self) -> None:
        """Ctrl-C to its process group, then SIGKILL if it does not stop in time."""
        if self.proc.poll() is None:
            with contextlib.suppress(*GONE):
                os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(*GONE):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        # anything of its group still alive (a child of the program)
        with contextlib.suppress(*GONE):
            os.killpg(self.proc.pid, signal.SIGKILL)


class Session:
    """The newcomer's machine: a scratch clone, home and ports, and the background programs."""

    def __init__(self, scratch: Path) -> None:
        self.work = scratch / "clone"
        home, tmp = scratch / "home", scratch / "tmp"
        home.mkdir()
        tmp.mkdir()
        shutil.copytree(ROOT, self.work, symlinks=True,
                        ignore=shutil.ignore_patterns(*NOT_COPIED))
        venv = Path(sys.prefix)
        (self.work / ".venv").symlink_to(venv, target_is_directory=True)
        stamp = venv / ".installed"  # the Makefile's: never let make reinstall from the copy
        if stamp.exists():
            t = stamp.stat().st_mtime - 1.0
            os.utime(self.work / "pyproject.toml", (t, t))
        self.env = {k: v for k, v in os.environ.items()
                    if not k.startswith(("XDG_", "CAN_", "PYTHONPATH", "PYTEST_"))}
        self.env.update(HOME=str(home), TMPDIR=str(tmp), MPLBACKEND="Agg")
        self.ports = {"14550": str(free_udp_port()), "14551": str(free_udp_port())}
        self.background: dict[str, Background] = {}
        self.outputs = scratch / "outputs"
        self.outputs.mkdir()

    def localise(self, code: str) -> str:
        """Free ports for 14550/14551, and the ground station pointed at the first."""
        for port, free in self.ports.items():
            code = code.replace(port, free)
        master = f"--master udpin:127.0.0.1:{self.ports['14550']}"
        lines = []
        for ln in code.splitlines():
            if "--master" not in ln:
                ln = re.sub(r"(spherepilot-gcs)(\s+)(?=(?:--signing-key\s+\S+\s+)?"
                            + VEHICLE_COMMANDS + ")", rf"\1 {master}\2", ln)
            lines.append(ln)
        return "\n".join(lines) + "\n"

    def run(self, block: Block, code: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", code], cwd=self.work, env=self.env,
            input=block.stdin or "", capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S,
            start_new_session=True, check=False)

    def start(self, block: Block, code: str) -> Background:
        name = block.background or ""
        if name in self.background:
            self.stop(name)
        out = self.outputs / f"{name}-{block.line}.log"
        with open(out, "wb") as fh:
            proc = subprocess.Popen(["bash", "-e", "-c", code], cwd=self.work, env=self.env,
                                    stdin=subprocess.DEVNULL, stdout=fh,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        bg = Background(proc, out)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while block.ready is not None and block.ready not in bg.text():
            why = (f"exited {proc.returncode}" if proc.poll() is not None
                   else f"not ready ({block.ready!r}) after {READY_TIMEOUT_S:g} s"
                   if time.monotonic() > deadline else "")
            if why:
                bg.stop()
                pytest.fail(f"{name} {why}:\n{bg.text()[-3000:]}")
            time.sleep(0.2)
        self.background[name] = bg
        return bg

    def stop(self, name: str) -> None:
        bg = self.background.pop(name)
        bg.stop()
        assert TRACEBACK not in bg.text(), f"{name} printed a traceback:\n{bg.text()[-3000:]}"

    def close(self) -> None:
        for bg in self.background.values():
            bg.stop()
        self.background.clear()


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    s = Session(tmp_path_factory.mktemp("readme"))
    try:
        yield s
    finally:
        s.close()


def test_the_readme_has_blocks_with_notes() -> None:
    assert len(BLOCKS) >= 10
    assert any(b.background for b in BLOCKS) and any(b.skip for b in BLOCKS)


@pytest.mark.slow
@pytest.mark.timeout(BLOCK_TIMEOUT_S + READY_TIMEOUT_S)
@pytest.mark.parametrize("block", BLOCKS, ids=[b.name for b in BLOCKS])
def test_readme_block(block: Block, session: Session) -> None:
    if block.skip:
        pytest.skip(block.skip)
    code, left_out = block.commands()
    for reason in left_out:
        print(f"not run: {reason}")
    if not code.strip():
        pytest.skip("; ".join(left_out))
    code = session.localise(code)
    began = time.monotonic()
    if block.background is not None:
        session.start(block, code)
        return
    for name, bg in session.background.items():
        assert bg.proc.poll() is None, f"{name} died before this block:\n{bg.text()[-3000:]}"
    done = session.run(block, code)
    output = done.stdout + done.stderr
    print(f"{time.monotonic() - began:.1f} s")
    assert done.returncode == block.expect_exit, (
        f"exit {done.returncode} (expected {block.expect_exit}) running\n{code}\n"
        f"{output[-4000:]}")
    assert TRACEBACK not in output, f"a traceback running\n{code}\n{output[-4000:]}"
    if block.expect_output is not None:
        assert block.expect_output in output, f"no {block.expect_output!r} in\n{output[-4000:]}"
