"""Atomic file writes: a reader sees the old file or the complete new one, never a partial one.

Every output of the project (job files, reports, exports, fetched data) is written through
:func:`atomic_write`: into a temporary file beside the target, then renamed over it.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write(path: Path, write: Callable[[str], Any]) -> Any:
    """Call ``write(tmp_path)``, then rename the temporary file to ``path``; returns what
    ``write`` returned. If ``write`` raises, ``path`` is untouched and the temporary removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual permissions
    try:
        out = write(tmp)
        os.replace(tmp, path)
        return out
    finally:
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
