"""One writer per output folder: an exclusive lock held for a whole build.

The lock is an operating-system file lock (``flock``, through the ``filelock`` package)
on ``<folder>/.vaserender.lock``. The kernel drops it when its process ends, however
it ends, so a lock left by a killed build is never in the way: the next build takes
it. Beside it, ``.vaserender.lock.json`` names the holder (pid, host, start time,
command line) for the message a second build prints. A holder removes that file when
it stops; one found on taking the lock tells of a build that was killed, and
:attr:`FolderLock.previous` returns it so the new build can log the take-over.
"""

from __future__ import annotations

import contextlib
import math
import os
import shlex
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import filelock

from vaserender import io
from vaserender.errors import FolderBusy, InputError

LOCK_FILE = ".vaserender.lock"
HOLDER_FILE = ".vaserender.lock.json"


@dataclass(frozen=True, kw_only=True)
class FolderLock:
    """A held lock: the folder, and the holder record a killed build left (None if none)."""

    folder: Path
    previous: dict[str, Any] | None


def read_holder(folder: Path) -> dict[str, Any] | None:
    """The holder record in ``folder`` (pid, host, started, command), or None when absent or unreadable."""
    try:
        holder = io.read_json(folder / HOLDER_FILE)
    except (InputError, OSError):
        return None
    return holder if isinstance(holder, dict) else None


def describe_holder(holder: dict[str, Any] | None) -> str:
    """``"pid 412 on host farm1 since 2026-03-02T10:14:03 (vaserender dataset build ...)"``."""
    if holder is None:
        return "another process (it has not recorded itself yet)"
    return (f"pid {holder.get('pid')} on host {holder.get('host')} since {holder.get('started')} "
            f"({holder.get('command')})")


@contextlib.contextmanager
def hold_folder(folder: Path, *, wait: float | None = None) -> Iterator[FolderLock]:
    """Create ``folder`` if needed and hold its lock until the block ends.

    ``wait``: None refuses at once when another process holds the lock
    (:class:`~vaserender.errors.FolderBusy`, naming the holder); a number of seconds
    waits that long for it (``math.inf``: until it is free).
    """
    folder.mkdir(parents=True, exist_ok=True)
    lock = filelock.FileLock(folder / LOCK_FILE)
    timeout = 0 if wait is None else (-1 if math.isinf(wait) else wait)
    try:
        lock.acquire(timeout=timeout)
    except filelock.Timeout:
        hint = "wait for it to finish, or run with --wait" if wait is None else f"gave up after {wait:g} s"
        raise FolderBusy(f"{folder} is being written by {describe_holder(read_holder(folder))}; {hint}") from None
    try:
        previous = read_holder(folder)
        io.write_json(folder / HOLDER_FILE, {
            "pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": shlex.join(["vaserender", *sys.argv[1:]]),
        })
        try:
            yield FolderLock(folder=folder, previous=previous)
        finally:
            (folder / HOLDER_FILE).unlink(missing_ok=True)
    finally:
        lock.release()
