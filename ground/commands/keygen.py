"""``spherepilot-gcs keygen FILE [--force] [--from-passphrase]``: a MAVLink 2 signing key file.

The key file is the raw 32-byte secret, the one format every SpherePilot program reads
(``spherepilot-onboard run --signing-key FILE``, ``spherepilot-gcs --signing-key FILE``). It is
created with mode 0600 in one step (``O_CREAT | O_EXCL``, so an existing file, or a symlink
planted there, is never written through), in a directory created with mode 0700 when
missing; ``--force`` replaces an existing file atomically (a new 0600 file renamed over it).
``--from-passphrase`` reads a passphrase from stdin and stores its SHA-256, the key MAVProxy's
``signing setup PASSPHRASE`` derives, so a vehicle can be shared with MAVProxy.
"""

from __future__ import annotations

import argparse
import contextlib
import getpass
import hashlib
import os
import secrets
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ground.commands.common import emit
from ground.errors import GcsError, InputError
from ground.mavlink.mavtypes import KEY_BYTES

KEY_MODE = 0o600
KEY_DIR_MODE = 0o700  # a directory keygen creates for the key


def passphrase_key(passphrase: str) -> bytes:
    """MAVProxy's key for ``passphrase``: SHA-256 of its bytes."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def new_key() -> bytes:
    """32 random bytes from the operating system's CSPRNG."""
    return secrets.token_bytes(KEY_BYTES)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]
    os.fchmod(fd, KEY_MODE)  # exactly 0600 whatever the umask
    os.fsync(fd)


def _make_key_directory(directory: Path) -> None:
    """Create ``directory`` (and its parents) with mode 0700 when missing (``ssh-keygen``
    does the same for ``~/.ssh``); an existing one is left as it is."""
    if directory.is_dir():
        return
    try:
        directory.mkdir(mode=KEY_DIR_MODE, parents=True)
        os.chmod(directory, KEY_DIR_MODE)  # exactly 0700 whatever the umask
    except FileExistsError:
        if not directory.is_dir():
            raise InputError(f"cannot write a key in {directory}: not a directory") from None
    except OSError as exc:
        raise GcsError(f"cannot create directory {directory}: {exc.strerror or exc}") from exc


def write_key(path: str | os.PathLike[str], key: bytes, *, force: bool = False) -> bool:
    """Write ``key`` to ``path`` with mode 0600; returns True when a file was replaced.

    A missing directory is created with mode 0700. InputError (one line) when the file exists
    and ``force`` is not given; GcsError when the file system refuses."""
    if len(key) != KEY_BYTES:
        raise InputError(f"a signing key has {KEY_BYTES} bytes, not {len(key)}")
    target = Path(path)
    _make_key_directory(target.parent)
    if target.is_dir():
        raise InputError(f"{target} is a directory: give a file name")
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_MODE)
    except FileExistsError:
        if not force:
            raise InputError(f"{target} exists: use --force to replace it (the vehicle and "
                             "every ground station then need the new key)") from None
        _replace(target, key)
        return True
    except OSError as exc:
        raise GcsError(f"cannot create {target}: {exc.strerror or exc}") from exc
    try:
        _write_all(fd, key)
    except OSError as exc:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(target)
        raise GcsError(f"cannot write {target}: {exc.strerror or exc}") from exc
    os.close(fd)
    return False


def _replace(target: Path, key: bytes) -> None:
    """A new 0600 file beside ``target``, renamed over it (never half a key)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise GcsError(f"cannot write beside {target}: {exc.strerror or exc}") from exc
    try:
        try:
            _write_all(fd, key)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise GcsError(f"cannot replace {target}: {exc.strerror or exc}") from exc


def _read_passphrase() -> str:
    if sys.stdin.isatty():
        text = getpass.getpass("passphrase: ", stream=sys.stderr)
    else:
        text = sys.stdin.readline()
    text = text.rstrip("\r\n")
    if not text:
        raise InputError("empty passphrase on stdin (--from-passphrase reads one line)")
    return text


def keygen_handler(args: argparse.Namespace) -> int:
    key = passphrase_key(_read_passphrase()) if args.from_passphrase else new_key()
    replaced = write_key(args.file, key, force=args.force)
    path = str(Path(args.file).resolve())
    source = "passphrase" if args.from_passphrase else "random"
    emit(args, {"path": path, "bytes": KEY_BYTES, "mode": f"{KEY_MODE:04o}", "source": source,
                "replaced": replaced},
         f"{'replaced' if replaced else 'wrote'} {KEY_BYTES}-byte signing key {path} (mode "
         f"{KEY_MODE:04o}); use it with spherepilot-onboard run --signing-key and "
         "spherepilot-gcs --signing-key")
    return 0


def add_keygen(sub: Any, add_json: Callable[[argparse.ArgumentParser], None]) -> None:
    """Register ``keygen`` on the subcommand parsers ``sub``."""
    p = sub.add_parser(
        "keygen", help="write a new MAVLink 2 signing key file (32 bytes, mode 0600)",
        description="Write a MAVLink 2 signing key: 32 random bytes (secrets.token_bytes) in "
        "FILE, created with mode 0600; an existing FILE is kept unless --force. Give the same "
        "file to 'spherepilot-onboard run --signing-key FILE' and to 'spherepilot-gcs "
        "--signing-key FILE ...'.")
    p.add_argument("file", metavar="FILE", help="the key file to create")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument("--from-passphrase", action="store_true",
                   help="read a passphrase from stdin and store its SHA-256 instead of random "
                        "bytes (the key MAVProxy's 'signing setup PASSPHRASE' uses)")
    add_json(p)
    p.set_defaults(handler=keygen_handler)
