"""Atomic file writes: a reader sees the old file or the complete new one, never a partial one.

Every output of the project (job files, reports, exports, fetched data) is written through
:func:`atomic_write`: into a temporary file beside the target, flushed to disk (fsync), renamed
over it, and the directory flushed too, so a file that says ``ok`` survives a power cut.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

PART_SUFFIX = ".part"


def process_umask() -> int:
    """The process's umask, read without changing it (``/proc/self/status``); where that is
    not available, 0o022."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # a platform without directory fds: nothing more can be done
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def remove_stale_parts(directory: Path) -> list[Path]:
    """Remove temporary files an interrupted write left in ``directory``; returns them."""
    stale = list(Path(directory).glob(f".*{PART_SUFFIX}"))
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def atomic_write(path: Path, write: Callable[[str], Any]) -> Any:
    """Call ``write(tmp_path)``, then rename the temporary file to ``path``; returns what
    ``write`` returned. If ``write`` raises, ``path`` is untouched and the temporary removed."""
    return atomic_write_all([(path, write)])[0]


def atomic_write_all(items: list[tuple[Path, Callable[[str], Any]]]) -> list[Any]:
    """Every ``write(tmp)`` first, each to a temporary beside its path and flushed; only when
    all have succeeded are they renamed into place (and their directories fsynced). If any
    raises, no path is touched and every temporary is removed (a set of files installed all or
    none, up to the renames). Returns what each ``write`` returned."""
    temps: list[tuple[str, Path]] = []
    results = []
    try:
        for path, write in items:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=PART_SUFFIX)
            os.close(fd)
            temps.append((tmp, path))
            os.chmod(tmp, 0o666 & ~process_umask())  # mkstemp makes 0600: the usual permissions
            results.append(write(tmp))
            with open(tmp, "rb+") as f:  # the content on disk before the name points at it
                os.fsync(f.fileno())
        for tmp, path in temps:
            os.replace(tmp, path)
        for parent in {path.parent for _, path in temps}:
            _fsync_dir(parent)  # and the renames themselves
        return results
    finally:
        for tmp, _ in temps:
            Path(tmp).unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON atomically (NumPy scalars converted)."""

    def w(tmp: str) -> None:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, sort_keys=False, default=_json_default)
            f.write("\n")

    atomic_write(path, w)
