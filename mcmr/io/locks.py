"""One process at a time per sweep folder and per job folder.

A sweep (``mcmr run -m``, :func:`mcmr.experiments.sweep.run_sweep`, ``mcmr reproduce``) holds
the lock of its sweep folder from start to end; every job holds the lock of its own folder while
it runs. A second process that finds a folder locked is refused at once with a
:class:`BusyError` naming the folder and the process holding it: it neither waits nor runs
anything there, so the first process's jobs are solved once and timed uncontended
(docs/robustness.md, "Concurrency"). The process that holds a folder may take its lock again
(a job whose folder is its sweep's folder; ``mcmr reproduce --out X --work X``).

The locks are ``flock`` locks on a ``.mcmr.lock`` file in the folder, which also says who holds
it: a process that dies, even by SIGKILL, releases them, so no stale lock is ever left to clear
by hand. Where the file system cannot lock (some network file systems) or the platform has no
``flock``, the folder is used unlocked with a warning, never with a lock that only looks like
one.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mcmr.core.errors import McmrError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger("mcmr")

LOCK_FILE = ".mcmr.lock"
"""The lock file of a folder; while locked, it holds its owner (what, pid, host, since)."""

_BUSY = {errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK}
_HELD: dict[str, int] = {}
"""Folders (real paths) this process holds, with how many times it took each."""


class BusyError(McmrError):
    """Another process holds the folder's lock (a sweep or job running there)."""


def _owner(fd: int) -> str:
    try:
        o = json.loads(os.pread(fd, 4096, 0).decode())
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(o["since"])))
        return f"{o['what']}, pid {int(o['pid'])} on {o['host']}, since {since}"
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "another process"


def is_locked_elsewhere(folder: str | os.PathLike) -> str | None:
    """Who holds ``folder``'s lock if another process does (a description), else None. Does not
    create anything."""
    f = Path(folder) / LOCK_FILE
    if fcntl is None or os.path.realpath(folder) in _HELD or not f.is_file():
        return None
    try:
        fd = os.open(f, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as e:
            return _owner(fd) if e.errno in _BUSY else None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def busy_message(folder: str | os.PathLike, owner: str, what: str) -> str:
    return (
        f"{folder}: in use by {owner}: a {what} cannot run in a folder another mcmr process is "
        "writing (it would solve the same jobs again, timed against each other); wait for it to "
        "finish, or give this run another directory"
    )


@contextmanager
def folder_lock(folder: str | os.PathLike, what: str) -> Iterator[None]:
    """Hold ``folder``'s lock (the folder is created if absent) for the ``with`` block; ``what``
    says what holds it ("job", "sweep ..."), for the message another process gets.

    Raises :class:`BusyError` at once if another process holds it; an OSError if the lock file
    cannot be created (a read-only folder, a directory in its place)."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(d)
    if key in _HELD:  # this process holds it already
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    fd = os.open(d / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        locked = False
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                locked = True
            except OSError as e:
                if e.errno in _BUSY:
                    raise BusyError(busy_message(d, _owner(fd), what)) from None
                log.warning("%s: the file system cannot lock (%s): used unlocked", d, e.strerror)
        else:  # pragma: no cover - not POSIX
            log.warning("%s: no flock on this platform: used unlocked", d)
        if locked:  # the owner, for another process's message (contenders never truncate it)
            owner = {"what": what, "pid": os.getpid(), "host": socket.gethostname()}
            data = json.dumps({**owner, "since": time.time()}).encode()
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, data, 0)
            except OSError:  # only the message would lack the owner
                pass
        _HELD[key] = 1
        try:
            yield
        finally:
            del _HELD[key]
            if locked:
                try:
                    os.ftruncate(fd, 0)
                except OSError:
                    pass
    finally:
        os.close(fd)  # closing the descriptor releases the flock
