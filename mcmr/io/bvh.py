"""BVH reading: hierarchy and motion parsing, forward kinematics, resampling.

Any channel order is accepted. Position channels are a translation added to the joint's OFFSET;
rotation channels are composed intrinsically in the order listed (see :mod:`mcmr.core.conventions`).
End sites become joints named ``<parent>_End`` (``_End2``... when a joint has several).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.core.errors import BvhError, ConfigError
from mcmr.core.limits import MAX_ABS_VALUE, Limits, check_load
from mcmr.io.readers import register_reader
from mcmr.io.text import MAX_NAME_CHARS, TextLines, open_text

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass(frozen=True)
class BvhData:
    """The contents of a BVH file, in file units.

    Attributes:
        path: where it was read from (for messages).
        names: joint names including end sites, in file order (parents first).
        parents: (J,) parent indices, -1 for the root(s).
        offsets: (J, 3) OFFSET of each joint, file units.
        channels: per joint, its channel names in file order (empty for end sites).
        channel_start: (J,) index of each joint's first channel in a frame row.
        is_end_site: (J,) bool.
        frame_time: seconds per frame.
        frames: (n_frames, n_channels) raw channel values (degrees / file units).
    """

    path: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    channel_start: np.ndarray
    is_end_site: np.ndarray
    frame_time: float
    frames: np.ndarray
    has_rotations = True

    @property
    def fps(self) -> float:
        """Frame rate; snapped to the nearest integer when within 0.01% of it.

        Files store a rounded frame time (CMU: ``.0083333`` for 120 Hz), which would otherwise
        make resampling interpolate between nearly coincident frames.
        """
        raw = 1.0 / self.frame_time
        near = round(raw)
        return float(near) if near > 0 and abs(raw - near) <= 1e-4 * near else raw

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    def local_transforms(self, start: int, stop: int, unit: float) -> tuple[Rotation, np.ndarray]:
        """:func:`local_transforms` of frames [start, stop) (the reader protocol's)."""
        return local_transforms(dataclasses.replace(self, frames=self.frames[start:stop]), unit)


class _Lines:
    """The file's non-blank lines, streamed (:class:`mcmr.io.text.TextLines`), split into
    tokens by :meth:`next`."""

    def __init__(self, src: TextLines) -> None:
        self.src = src
        self.path = src.path
        self.show = src.show

    def peek(self) -> tuple[int, str] | None:
        return self.src.peek()

    def next(self, what: str) -> tuple[int, list[str]]:
        item = self.src.next()
        if item is None:
            raise BvhError(self.path, self.src.last, f"unexpected end of file, expected {what}")
        return item[0], item[1].split()

    def fail(self, line: int, msg: str) -> BvhError:
        return BvhError(self.path, line, msg)


def _floats(lines: _Lines, line: int, toks: list[str], n: int, what: str) -> list[float]:
    if len(toks) != n:
        raise lines.fail(line, f"{what} needs {n} numbers, got {len(toks)}")
    try:
        vals = [float(t) for t in toks]
    except ValueError:
        raise lines.fail(line, f"{what} has a non-numeric value in {lines.show(toks)}") from None
    if not all(np.isfinite(vals)):
        raise lines.fail(line, f"{what} has a non-finite value in {lines.show(toks)}")
    if max(abs(v) for v in vals) > MAX_ABS_VALUE:
        raise lines.fail(
            line, f"{what} has a value beyond +-{MAX_ABS_VALUE:g} in {lines.show(toks)}"
        )
    return vals


MAX_DEPTH = 256
"""Deepest joint nesting a BVH file may have (a human skeleton needs about 10)."""


def parse_bvh(
    text: str | TextLines, path: str = "<string>", limits: Limits | None = None
) -> BvhData:
    """Parse BVH text (a string, or the lines of a file streamed by :func:`read_bvh`). Raises
    :class:`BvhError` naming the file and line on malformed input, at the first bad line, or on
    more joints, frames or frames per second than ``limits`` allow (default :class:`Limits`).

    In three steps: the hierarchy (:func:`_read_hierarchy`), the motion header
    (:func:`_read_motion_header`), the frame rows (:func:`_read_frames`)."""
    limits = limits or Limits()
    src = TextLines.from_string(text, path, BvhError) if isinstance(text, str) else text
    lines = _Lines(src)
    tree = _read_hierarchy(lines, limits)
    n_frames, frame_time = _read_motion_header(lines, limits, len(tree.names))
    channels = tree.channels
    frames = _read_frames(lines, n_frames, sum(len(c) for c in channels))
    starts = np.cumsum([0] + [len(c) for c in channels[:-1]]).astype(np.int64)
    return BvhData(
        path=path,
        names=tuple(tree.names),
        parents=np.asarray(tree.parents, dtype=np.int64),
        offsets=np.asarray(tree.offsets, dtype=np.float64),
        channels=tuple(channels),
        channel_start=starts,
        is_end_site=np.asarray(tree.end_site, dtype=bool),
        frame_time=frame_time,
        frames=frames,
    )


@dataclass
class _Tree:
    """The hierarchy as parsed: per joint in file order (end sites included)."""

    names: list[str]
    parents: list[int]
    offsets: list[list[float]]
    channels: list[tuple[str, ...]]
    end_site: list[bool]


def _read_hierarchy(lines: _Lines, limits: Limits) -> _Tree:
    """``HIERARCHY`` and every ``ROOT`` tree (iteratively, at most :data:`MAX_DEPTH` deep)."""
    no, toks = lines.next("HIERARCHY")
    if toks != ["HIERARCHY"]:
        raise lines.fail(no, f"expected 'HIERARCHY', got {lines.show(toks)}")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_site: list[bool] = []

    taken: set[str] = set()

    def open_joint(kind_line: int, name: str, parent: int, is_end: bool) -> list:
        """Register a joint and read its '{'; returns its parse frame [index, name, is_end,
        line, seen OFFSET]."""
        idx = len(names)
        if len(name) > MAX_NAME_CHARS:
            raise lines.fail(kind_line, f"joint name longer than {MAX_NAME_CHARS} characters")
        if idx >= limits.max_joints:
            raise lines.fail(kind_line, f"more than limits.max_joints = {limits.max_joints} joints")
        if is_end:
            base = f"{names[parent]}_End"
            name, k = base, 1
            while name in taken:
                k += 1
                name = f"{base}{k}"
        elif name in taken:
            raise lines.fail(kind_line, f"duplicate joint name {name!r}")
        names.append(name)
        taken.add(name)
        parents.append(parent)
        offsets.append([0.0, 0.0, 0.0])
        channels.append(())
        end_site.append(is_end)
        no, toks = lines.next("'{'")
        if toks != ["{"]:
            raise lines.fail(no, f"expected '{{' after joint {name!r}, got {lines.show(toks)}")
        return [idx, name, is_end, kind_line, False]

    def parse_tree(kind_line: int, name: str) -> None:
        """One ROOT and its subtree, iteratively (an explicit stack, at most MAX_DEPTH deep)."""
        stack = [open_joint(kind_line, name, -1, False)]
        while stack:
            frame = stack[-1]
            idx, name, is_end, joint_line, _ = frame
            no, toks = lines.next(f"'}}' closing joint {name!r}")
            key = toks[0]
            if key == "}":
                if not frame[4]:
                    raise lines.fail(joint_line, f"joint {name!r} has no OFFSET")
                stack.pop()
                continue
            if key == "OFFSET":
                offsets[idx] = _floats(lines, no, toks[1:], 3, f"OFFSET of {name!r}")
                frame[4] = True
            elif key == "CHANNELS" and not is_end:
                try:
                    count = int(toks[1])
                except (IndexError, ValueError):
                    raise lines.fail(no, f"CHANNELS of {name!r} needs a count") from None
                chans = tuple(toks[2:])
                if count != len(chans):
                    raise lines.fail(
                        no, f"CHANNELS of {name!r} says {count} but lists {len(chans)} names"
                    )
                bad = [c for c in chans if c not in _ROT and c not in _POS]
                if bad:
                    raise lines.fail(no, f"unknown channel {lines.show(bad[0])} for joint {name!r}")
                if len(set(chans)) != len(chans):
                    raise lines.fail(
                        no, f"repeated channel for joint {name!r}: {lines.show(chans)}"
                    )
                channels[idx] = chans
            elif (key == "JOINT" or (key == "End" and toks[1:2] == ["Site"])) and not is_end:
                if key == "JOINT" and len(toks) < 2:
                    raise lines.fail(no, "JOINT needs a name")
                if len(stack) >= MAX_DEPTH:
                    raise lines.fail(no, f"joints nested deeper than {MAX_DEPTH} levels")
                child = " ".join(toks[1:]) if key == "JOINT" else ""
                stack.append(open_joint(no, child, idx, key == "End"))
            else:
                raise lines.fail(no, f"unexpected {lines.show(toks)} in joint {name!r}")

    no, toks = lines.next("ROOT")
    if toks[0] != "ROOT" or len(toks) < 2:
        raise lines.fail(no, f"expected 'ROOT name', got {lines.show(toks)}")
    parse_tree(no, " ".join(toks[1:]))
    while (nxt := lines.peek()) is not None and nxt[1].split()[0] == "ROOT":
        no, toks = lines.next("ROOT")
        parse_tree(no, " ".join(toks[1:]))

    return _Tree(names, parents, offsets, channels, end_site)


def _read_motion_header(lines: _Lines, limits: Limits, n_joints: int) -> tuple[int, float]:
    """``MOTION``, ``Frames: N`` and ``Frame Time: t``: (N, t), checked against ``limits``
    before any row is read."""
    if lines.peek() is None:
        raise BvhError(lines.path, None, "missing MOTION section")
    no, toks = lines.next("MOTION")
    if toks != ["MOTION"]:
        raise lines.fail(no, f"expected 'MOTION', got {lines.show(toks)}")
    no, toks = lines.next("'Frames: N'")
    if len(toks) != 2 or toks[0] != "Frames:":
        raise lines.fail(no, f"expected 'Frames: N', got {lines.show(toks)}")
    try:
        n_frames = int(toks[1])
    except ValueError:
        raise lines.fail(no, f"frame count {lines.show(toks[1])} is not an integer") from None
    if n_frames < 0:
        raise lines.fail(no, f"negative frame count {n_frames}")
    if n_frames > limits.max_frames:
        raise lines.fail(no, f"{n_frames} frames exceed limits.max_frames = {limits.max_frames}")
    if (msg := check_load(limits, n_frames, n_joints)) is not None:
        raise lines.fail(no, msg)
    no, toks = lines.next("'Frame Time: t'")
    if len(toks) != 3 or toks[:2] != ["Frame", "Time:"]:
        raise lines.fail(no, f"expected 'Frame Time: t', got {lines.show(toks)}")
    try:
        frame_time = float(toks[2])
    except ValueError:
        raise lines.fail(no, f"frame time {lines.show(toks[2])} is not a number") from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise lines.fail(no, f"frame time must be positive, got {lines.show(toks[2])}")
    if 1.0 / frame_time > limits.max_fps:
        raise lines.fail(
            no,
            f"frame time {lines.show(toks[2])} s is {1.0 / frame_time:g} frames/s, more than "
            f"limits.max_fps = {limits.max_fps:g}",
        )

    return n_frames, frame_time


def _read_frames(lines: _Lines, n_frames: int, n_ch: int) -> np.ndarray:
    """The (n_frames, n_ch) frame rows, streamed into an array sized from the header."""
    src = lines.src
    frames = np.empty((n_frames, n_ch))  # bounded above by check_load
    row_line = np.empty(n_frames, dtype=np.int64)
    k = 0
    while (item := src.next()) is not None:
        ln_no, ln = item
        if k == n_frames:
            raise lines.fail(ln_no, f"more rows than the {n_frames} frames declared")
        toks = ln.split()
        if len(toks) != n_ch:
            raise lines.fail(
                ln_no, f"frame {k} has {len(toks)} values, the hierarchy has {n_ch} channels"
            )
        try:
            frames[k] = [float(t) for t in toks]
        except ValueError:
            raise lines.fail(ln_no, f"frame {k} has a non-numeric value") from None
        row_line[k] = ln_no
        k += 1
    if k < n_frames:
        raise lines.fail(src.last, f"file says {n_frames} frames but has only {k} rows")
    bad = ~np.isfinite(frames)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise lines.fail(int(row_line[k]), f"frame {k} has a non-finite value")
    big = np.abs(frames) > MAX_ABS_VALUE
    if big.any():
        k = int(np.argwhere(big)[0, 0])
        raise lines.fail(int(row_line[k]), f"frame {k} has a value beyond +-{MAX_ABS_VALUE:g}")

    return frames


@register_reader(".bvh")
def read_bvh_motion(path: Path, limits: Limits, quote: bool, source_fps: float | None) -> BvhData:
    """The BVH reader (:mod:`mcmr.io.readers`): :func:`read_bvh`, refusing a file whose offsets
    are all zero (it has no skeleton). ``source_fps`` is applied by the caller."""
    data = read_bvh(path, limits, quote)
    if not np.abs(data.offsets).any():
        raise ConfigError(f"{path}: every joint's OFFSET is zero: the file has no skeleton")
    return data


def read_bvh(path: str | Path, limits: Limits | None = None, quote: bool = True) -> BvhData:
    """Read a BVH file from disk, streamed (any of CRLF, LF or CR line endings); a file larger
    than ``limits.max_file_mb`` is refused before it is read. ``quote``: whether errors may quote
    the file's lines (:mod:`mcmr.io.text`)."""
    p = Path(path)
    limits = limits or Limits()
    with open_text(p, limits.max_file_bytes, BvhError, quote=quote) as src:
        return parse_bvh(src, str(p), limits)


def local_transforms(data: BvhData, unit: float = 1.0) -> tuple[Rotation, np.ndarray]:
    """Per-frame local rotations and translations of every joint.

    Returns:
        rotations: a Rotation of shape (n_frames * J,), frame-major.
        translations: (n_frames, J, 3) offset plus position channels, metres (times ``unit``).
    """
    n, J = data.n_frames, len(data.names)
    trans = np.broadcast_to(data.offsets * unit, (n, J, 3)).copy()
    quats = np.zeros((n, J, 4))
    quats[..., 3] = 1.0
    for j, chans in enumerate(data.channels):
        if not chans:
            continue
        s = data.channel_start[j]
        axes = "".join(_ROT[c] for c in chans if c in _ROT)
        rot_cols = [s + k for k, c in enumerate(chans) if c in _ROT]
        for k, c in enumerate(chans):
            if c in _POS:
                trans[:, j, _POS[c]] += data.frames[:, s + k] * unit
        if axes:
            # Upper-case axes = intrinsic rotations: R = R_axis0 @ R_axis1 @ R_axis2.
            quats[:, j] = Rotation.from_euler(
                axes, data.frames[:, rot_cols], degrees=True
            ).as_quat()
    return Rotation.from_quat(quats.reshape(-1, 4)), trans
