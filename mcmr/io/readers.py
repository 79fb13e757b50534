"""Motion file readers behind one protocol: a new capture format is one module.

A reader is a function ``read(path, limits, quote, source_fps) -> MotionData`` registered for
its file suffixes with :func:`register_reader`, in any module of :mod:`mcmr.io` (every module
there is imported before a suffix is looked up, so the reader's own file is all it takes).
What it returns satisfies :class:`MotionData`: a joint tree in file order and the per-frame
local transforms of any frame range; :mod:`mcmr.io.motion_file` turns that into a motion the
same way for every format (units, up axis, handedness, resampling, joint selection).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.core.errors import ConfigError
from mcmr.core.limits import Limits


class MotionData(Protocol):
    """What a reader returns. ``names``/``parents``/``offsets``/``is_end_site``: the file's
    joint tree, parents first (offsets in file units); ``fps``: its frame rate;
    ``has_rotations``: False where the file holds positions only (the exports then choose the
    minimal rotation for each bone: no twist)."""

    path: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    is_end_site: np.ndarray
    has_rotations: bool

    @property
    def fps(self) -> float: ...

    @property
    def n_frames(self) -> int: ...

    def local_transforms(self, start: int, stop: int, unit: float) -> tuple[Rotation, np.ndarray]:
        """Local rotations (Rotation of shape (n*J,), frame-major) and translations
        (n, J, 3), metres (times ``unit``), of frames [start, stop)."""
        ...


Reader = Callable[[Path, Limits, bool, float | None], MotionData]
"""``read(path, limits, quote, source_fps)``: ``quote`` whether errors may quote the file's
lines; ``source_fps`` the file's frame rate where the caller knows better (None: the file's)."""

READERS: dict[str, Reader] = {}
"""Lower-case file suffix -> reader."""


def register_reader(*suffixes: str) -> Callable[[Reader], Reader]:
    """Function decorator: the reader of files ending in ``suffixes`` (e.g. ``".bvh"``)."""

    def add(read: Reader) -> Reader:
        for s in suffixes:
            if READERS.get(s.lower(), read) is not read:
                raise ValueError(f"two readers for {s!r} files")
            READERS[s.lower()] = read
        return read

    return add


def known_suffixes() -> tuple[str, ...]:
    """Every registered reader's file suffix (lower case, sorted), every module of
    :mod:`mcmr.io` imported first so that each reader has registered itself."""
    import importlib
    import pkgutil

    import mcmr.io as package

    for info in pkgutil.iter_modules(package.__path__):
        importlib.import_module(f"{package.__name__}.{info.name}")
    return tuple(sorted(READERS))


def reader_for(path: Path) -> Reader:
    """The reader of ``path`` by its suffix; ConfigError naming the file and the known types."""
    suffix = path.suffix.lower()
    if suffix not in READERS:
        known_suffixes()
    if suffix not in READERS:
        known = ", ".join(sorted(READERS))
        raise ConfigError(
            f"{path}: unknown motion file type {path.suffix!r} (readers: {known}; an .amc "
            "needs its .asf beside it)"
        )
    return READERS[suffix]
