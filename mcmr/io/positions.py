"""Positions-only motion files: joint positions per frame with the joint tree, no rotations.

Two-person datasets and video pose estimators give joint positions, not BVH rotations.
mcmr's method works on positions, so a file of them goes through the same boundary as a BVH
(:mod:`mcmr.io.motion_file`: units, up axis, handedness, resampling, joint selection, skeleton
inference).

``.npz`` (``numpy.savez``, no pickled objects), keys:

- ``positions``: (n_frames, J, 3) joint positions in file units (declared as for a BVH:
  ``--unit``, ``--up-axis``);
- ``joint_names``: (J,) unique names (strings);
- ``parents``: (J,) parent index of each joint, -1 for a root, every parent before its
  children;
- ``fps``: the frame rate (a number > 0);
- optionally ``end_site``: (J,) bool, joints that are end sites (leaves carrying no rotation).

The reader turns positions into the reader protocol's local transforms exactly: every local
rotation is the identity and every joint's local translation is its offset from its parent on
that frame, so forward kinematics gives the file's positions back (to rounding) and bone
lengths may vary from frame to frame, as they do in estimated poses. The rest offsets are the
first frame's. A file has no twist about its bones: an export of a run read from one chooses
the minimal rotation (:func:`mcmr.body.kinematics.min_rotation`) and says so.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.core.errors import FileFormatError
from mcmr.core.limits import MAX_ABS_VALUE, Limits, check_load
from mcmr.io.readers import register_reader


class PositionsError(FileFormatError):
    """A positions file cannot be read (the message names the file, key, frame and joint)."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(path, None, message)


MAX_NAME = 100
"""Longest joint name (characters)."""

KEYS = ("positions", "joint_names", "parents", "fps")
"""The keys a positions ``.npz`` must hold (``end_site`` is optional)."""


@dataclass(frozen=True)
class PositionsData:
    """A positions file's contents (the reader protocol's :class:`mcmr.io.readers.MotionData`).

    Attributes:
        path: where it was read from. names: (J,) joint names. parents: (J,) parent indices.
        positions: (n, J, 3) file units. offsets: (J, 3) the first frame's offsets from each
        joint's parent (the root's position for a root). is_end_site: (J,) bool.
        frame_rate: frames per second.
    """

    path: str
    names: tuple[str, ...]
    parents: np.ndarray
    positions: np.ndarray
    offsets: np.ndarray
    is_end_site: np.ndarray
    frame_rate: float
    has_rotations = False  # the exports choose a twist (minimal rotation)

    @property
    def fps(self) -> float:
        return self.frame_rate

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def local_transforms(self, start: int, stop: int, unit: float) -> tuple[Rotation, np.ndarray]:
        p = self.positions[start:stop] * unit
        roots = self.parents < 0
        parent = np.where(roots, 0, self.parents)
        trans = p - np.where(roots[None, :, None], 0.0, p[:, parent])
        return Rotation.identity(trans.shape[0] * trans.shape[1]), trans


MAX_ARRAY_BYTES = 2**31
"""Largest array a positions file may hold once read (bytes), beside ``limits.memory_gb``:
checked from each member's header before it is decompressed."""


def _header(zf: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of an ``.npy`` member, from its header alone."""
    with zf.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        read = {(1, 0): np.lib.format.read_array_header_1_0}.get(
            version, np.lib.format.read_array_header_2_0
        )
        shape, _, dtype = read(fh)
    return tuple(shape), np.dtype(dtype)


def _load(path: Path, limits: Limits) -> dict[str, np.ndarray]:
    """The arrays of a positions ``.npz``; every member's header is read and bounded first, so
    that a small file cannot expand into more memory than the limits allow."""
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        mib = size / 2**20
        raise PositionsError(str(path), f"{mib:.1f} MiB, more than limits.max_file_mb")
    if not zipfile.is_zipfile(path):
        raise PositionsError(str(path), "not a numpy .npz archive (numpy.savez writes one)")
    wanted = (*KEYS, "end_site")
    try:
        with zipfile.ZipFile(path) as zf:  # one pass: every header bounded, then the arrays
            members = {m[:-4]: m for m in zf.namelist() if m.endswith(".npy")}
            missing = [k for k in KEYS if k not in members]
            if missing:
                raise PositionsError(
                    str(path),
                    f"no {missing[0]!r} array (a positions file holds {', '.join(KEYS)} and "
                    f"optionally end_site; it has {sorted(members)[:8]})",
                )
            for key in (k for k in wanted if k in members):
                shape, dtype = _header(zf, members[key])
                if dtype.hasobject:
                    raise PositionsError(
                        str(path), f"{key!r} holds Python objects: it cannot be read without "
                        f"pickle (write strings and numbers)"
                    )  # fmt: skip
                nbytes = int(np.prod(shape, dtype=np.float64)) * max(dtype.itemsize, 1)
                if nbytes > MAX_ARRAY_BYTES:
                    raise PositionsError(str(path), f"{key!r} is {shape}, too large to read")
                if key == "positions" and len(shape) == 3:
                    if (msg := check_load(limits, shape[0], shape[1])) is not None:
                        raise PositionsError(str(path), msg)
            arrays = {}
            for key in (k for k in wanted if k in members):
                with zf.open(members[key]) as fh:
                    arrays[key] = np.lib.format.read_array(fh, allow_pickle=False)
            return arrays
    except PositionsError:
        raise
    except Exception as e:  # a corrupt, encrypted or truncated member: the file, not a traceback
        raise PositionsError(str(path), f"cannot be read as a numpy .npz archive ({e})") from None


def parse_positions(arrays: dict[str, np.ndarray], path: str, limits: Limits) -> PositionsData:
    """Check and make canonical the arrays of a positions file (see the module docstring)."""
    pos = np.asarray(arrays["positions"])
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
        raise PositionsError(path, f"positions must be (n_frames, joints, 3), got {pos.shape}")
    if pos.dtype.kind not in "iuf":
        raise PositionsError(path, f"positions must be real numbers, got {pos.dtype}")
    n, J, _ = pos.shape
    if J > limits.max_joints:
        raise PositionsError(path, f"{J} joints, more than limits.max_joints = {limits.max_joints}")
    if n > limits.max_frames:
        raise PositionsError(path, f"{n} frames, more than limits.max_frames = {limits.max_frames}")
    pos = pos.astype(np.float64)
    bad = ~np.isfinite(pos).all(axis=2) | (np.abs(pos) > MAX_ABS_VALUE).any(axis=2)
    names_arr = np.asarray(arrays["joint_names"])
    if names_arr.shape != (J,) or names_arr.dtype.kind not in "US":
        raise PositionsError(
            path, f"joint_names must be {J} strings (one per joint), got {names_arr.dtype} "
            f"{names_arr.shape}"
        )  # fmt: skip
    try:
        names = tuple(v.decode() if isinstance(v, bytes) else str(v) for v in names_arr.tolist())
    except UnicodeDecodeError:
        raise PositionsError(path, "joint_names are bytes that are not UTF-8 text") from None
    for j, name in enumerate(names):
        if len(name) > MAX_NAME:
            raise PositionsError(path, f"joint_names[{j}] is longer than {MAX_NAME} characters")
    if bad.any():
        f, j = np.argwhere(bad)[0]
        raise PositionsError(
            path, f"positions at frame {f}, joint {names[j]!r} are not finite numbers within "
            f"{MAX_ABS_VALUE:g} ({int(bad.sum())} such entries)"
        )  # fmt: skip
    seen: dict[str, int] = {}
    for j, name in enumerate(names):
        if not name.strip():
            raise PositionsError(path, f"joint_names[{j}] is empty")
        if name in seen:
            raise PositionsError(path, f"joint name {name!r} repeated (joints {seen[name]}, {j})")
        seen[name] = j
    par = np.asarray(arrays["parents"])
    if par.shape != (J,) or par.dtype.kind not in "iu":
        raise PositionsError(path, f"parents must be {J} integers, got {par.dtype} {par.shape}")
    par = par.astype(np.int64)
    for j, p in enumerate(par):
        if not (-1 <= p < j):
            raise PositionsError(
                path, f"parents[{j}] (joint {names[j]!r}) is {p}: a parent must be -1 (a root) "
                f"or a joint listed before it"
            )  # fmt: skip
    fps = np.asarray(arrays["fps"])
    if fps.size != 1 or fps.dtype.kind not in "iuf" or not (0 < float(fps.ravel()[0]) < 1e6):
        raise PositionsError(path, f"fps must be one number > 0, got {fps.ravel()[:3]}")
    fps_v = float(fps.ravel()[0])
    if fps_v > limits.max_fps:
        raise PositionsError(path, f"fps {fps_v:g} exceeds limits.max_fps = {limits.max_fps:g}")
    end = np.zeros(J, dtype=bool)
    if "end_site" in arrays:
        e = np.asarray(arrays["end_site"])
        if e.shape != (J,) or e.dtype.kind != "b":
            raise PositionsError(path, f"end_site must be {J} booleans, got {e.dtype} {e.shape}")
        has_child = np.isin(np.arange(J), par)
        if (e & has_child).any():
            j = int(np.flatnonzero(e & has_child)[0])
            raise PositionsError(path, f"end_site: joint {names[j]!r} has children")
        end = e.copy()
    offsets = pos[0] - np.where((par < 0)[:, None], 0.0, pos[0, np.maximum(par, 0)])
    return PositionsData(path, names, par, pos, offsets, end, fps_v)


@register_reader(".npz")
def read_positions(
    path: Path, limits: Limits, quote: bool, source_fps: float | None
) -> PositionsData:
    """The positions reader (:mod:`mcmr.io.readers`). ``source_fps`` is applied by the caller."""
    p = Path(path)
    return parse_positions(_load(p, limits), str(p), limits)


def write_positions(
    path: str | Path,
    positions: np.ndarray,
    joint_names: tuple[str, ...] | list[str],
    parents: np.ndarray,
    fps: float,
    end_site: np.ndarray | None = None,
) -> Path:
    """Write a positions file (the format :func:`read_positions` reads), atomically."""
    from mcmr.io.atomic import atomic_write

    out = Path(path)
    arrays = {
        "positions": np.asarray(positions, dtype=np.float64),
        "joint_names": np.asarray([str(v) for v in joint_names]),
        "parents": np.asarray(parents, dtype=np.int64),
        "fps": np.float64(fps),
    }
    if end_site is not None:
        arrays["end_site"] = np.asarray(end_site, dtype=bool)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_write(out, write)
    return out
