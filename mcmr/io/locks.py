"""One process at a time per sweep folder and per job folder.

A sweep (``mcmr run -m``, :func:`mcmr.experiments.sweep.run_sweep`, ``mcmr reproduce``) holds the
lock of its
sweep folder from start to end; every job holds the lock of its own folder while it runs. A
second process that finds a folder locked is refused at once with a :class:`BusyError` naming
the folder and the process holding it: it neither waits nor runs anything there, so the first
process's jobs are solved once and timed uncontended (docs/robustness.md, "Concurrency").

The locks are operating-system locks on a ``.mcmr.lock`` file in the folder (``filelock``: flock
on POSIX, msvcrt on Windows): a process that dies, even by SIGKILL, releases them, so no stale
lock is ever left to clear by hand. Network file systems that do not implement flock (some NFS
setups) cannot enforce them across machines.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from filelock import FileLock, Timeout

from mcmr.core.errors import McmrError

LOCK_FILE = ".mcmr.lock"
OWNER_FILE = ".mcmr.lock.owner"
"""Who holds the lock (pid, host, since, what), written after it is taken; only for messages
(the lock file itself is truncated by every process that tries it)."""


class BusyError(McmrError):
    """Another process holds the folder's lock (a sweep or job running there)."""


def _owner(folder: Path) -> str:
    try:
        o = json.loads((folder / OWNER_FILE).read_text())
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(o["since"])))
        return f"{o['what']}, pid {int(o['pid'])} on {o['host']}, since {since}"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


@contextmanager
def folder_lock(folder: str | os.PathLike, what: str) -> Iterator[None]:
    """Hold ``folder``'s lock (created if absent) for the ``with`` block; ``what`` says what holds
    it ("sweep", "job"), for the message another process gets. Raises :class:`BusyError` at once
    if another process holds it."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    lock = FileLock(d / LOCK_FILE, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise BusyError(
            f"{d}: in use by {_owner(d)}: a {what} cannot run in a folder another mcmr process "
            "is writing (it would solve the same jobs again, timed against each other); wait "
            "for it to finish, or give this run another directory"
        ) from None
    try:
        owner = {"what": what, "pid": os.getpid(), "host": socket.gethostname()}
        try:
            (d / OWNER_FILE).write_text(json.dumps({**owner, "since": time.time()}))
        except OSError:  # only the message would lack the owner
            pass
        yield
    finally:
        (d / OWNER_FILE).unlink(missing_ok=True)
        lock.release()
