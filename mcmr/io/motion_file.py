"""Load one character's motion from a BVH or ASF/AMC file into the canonical :class:`Motion`.

Both formats go through the same kinematics: the reader gives a joint tree (names, parents,
offsets, end sites) and local transforms; :func:`_fk` does frame range, resampling, forward
kinematics and joint selection for either.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mcmr.body.joints import JointSelection, select_joints
from mcmr.body.kinematics import forward_kinematics, resample_transforms
from mcmr.core.checks import is_positive
from mcmr.core.conventions import (
    DEFAULT_HANDEDNESS,
    DEFAULT_UP_AXIS,
    HANDEDNESS,
    MIRROR_X,
    check_choice,
    to_canonical,
)
from mcmr.core.errors import ConfigError
from mcmr.core.limits import Limits, check_load
from mcmr.core.motion import Motion
from mcmr.io import readers
from mcmr.io.bvh import read_bvh


@dataclass(frozen=True)
class LoadOptions:
    """How to turn a motion file into a motion.

    Attributes:
        unit: metres per file unit (CMU: 0.056444).
        drop_first_frame: drop row 0 (the cgspeed converter's added T-pose).
        start, stop: frame range [start, stop) in file frames after dropping row 0 (stop None: end).
        fps: resample to this rate (None: keep the file's).
        up_axis: the file's up axis ('y' or 'z'): the root's transform is turned into mcmr's
            +Y-up frame before forward kinematics (:func:`mcmr.core.conventions.to_canonical`).
        handedness: 'right', or 'left': every local transform is mirrored in x first
            (rotations conjugated by the mirror, offsets and translations mirrored), so the
            motion is the same motion in a right-handed frame, with proper rotations.
        source_fps: the file's own frame rate, overriding its header (BVH) or the default
            (AMC, which has none: 120 fps); None: the file's.
        rename: file joint name -> name used from then on (end sites ``<joint>_End`` follow
            their joint), e.g. :data:`mcmr.io.asf.CMU_ASF_TO_MB`.
        attach: joint -> joint at the same rest position (names after ``rename``) that it is
            merged into, although that is not its parent: joint selection sees it as a
            zero-offset child of the target, FK is unchanged (e.g.
            :data:`mcmr.io.asf.CMU_MB_ATTACH`: the ASF clavicles, siblings of the lower neck at
            the thorax bone's end). Needs ``JointSelection.merge_coincident``.
        quote_lines: whether read errors may quote the file's lines (at most 40 characters);
            the pipeline sets False for a file outside the data directory
            (:func:`mcmr.io.data.inside_data_dir`), whose content does not belong in messages.
    """

    unit: float = 1.0
    drop_first_frame: bool = False
    start: int = 0
    stop: int | None = None
    fps: float | None = None
    source_fps: float | None = None
    rename: Mapping[str, str] | None = None
    attach: Mapping[str, str] | None = None
    up_axis: str = DEFAULT_UP_AXIS
    handedness: str = DEFAULT_HANDEDNESS
    limits: Limits = field(default_factory=Limits)
    quote_lines: bool = True


MotionData = readers.MotionData
"""What a reader returns: a joint tree and its per-frame local transforms
(:mod:`mcmr.io.readers`; :class:`~mcmr.io.bvh.BvhData`, :class:`~mcmr.io.asf.AsfAmcData`)."""


def motion_from_bvh(data: MotionData, options: LoadOptions, selection: JointSelection) -> Motion:
    """FK, frame range, resampling and joint selection of parsed BVH (or ASF/AMC) data."""
    return _fk(renamed(data, options.rename), options, selection)[0]


def renamed(data: MotionData, rename: Mapping[str, str] | None) -> MotionData:
    """``data`` with its joints renamed; an end site named ``<joint>_End...`` follows its joint."""
    if not rename:
        return data
    known = set(data.names)
    unknown = [k for k in rename if k not in known]
    if unknown:
        raise ConfigError(f"{data.path}: rename names joints not in the file: {unknown}")
    new: list[str] = []
    for j, n in enumerate(data.names):
        p = int(data.parents[j])
        if data.is_end_site[j] and p >= 0 and n.startswith(f"{data.names[p]}_End"):
            new.append(new[p] + n[len(data.names[p]) :])
        else:
            new.append(rename.get(n, n))
    if len(set(new)) != len(new):
        dup = sorted(n for n, c in Counter(new).items() if c > 1)
        raise ConfigError(f"{data.path}: rename gives several joints the name(s) {dup}")
    return dataclasses.replace(data, names=tuple(new))


def selection_tree(
    data: MotionData, options: LoadOptions, selection: JointSelection
) -> tuple[np.ndarray, np.ndarray]:
    """Parents and rest offsets (metres) that joint selection sees: each ``options.attach``
    joint hangs from its target with a zero offset, so it merges into it as coincident."""
    parents = np.asarray(data.parents, dtype=np.int64)
    off = np.asarray(data.offsets, dtype=np.float64) * options.unit
    if options.handedness == "left":
        off = off @ np.asarray(MIRROR_X)
    if not options.attach:
        return parents, off
    if not selection.merge_coincident:
        raise ConfigError(f"{data.path}: attach {dict(options.attach)} needs merge_coincident")
    index = {n: j for j, n in enumerate(data.names)}
    bad = [f"{a}->{b}" for a, b in options.attach.items() if a not in index or b not in index]
    if bad:
        raise ConfigError(f"{data.path}: attach names joints not in the file: {bad}")
    rest = np.zeros_like(off)
    for j, p in enumerate(parents):
        rest[j] = off[j] + (rest[p] if p >= 0 else 0.0)
    parents, off = parents.copy(), off.copy()
    for a, b in options.attach.items():
        ja, jb = index[a], index[b]
        gap = float(np.linalg.norm(rest[ja] - rest[jb]))
        if jb >= ja or gap >= selection.coincident_tol:
            raise ConfigError(
                f"{data.path}: cannot attach {a!r} to {b!r}: the target must come earlier in the "
                f"file and sit at the same rest position (they are {gap:.3g} m apart)"
            )
        parents[ja], off[ja] = jb, 0.0
    return parents, off


@dataclass(frozen=True)
class SourceFrames:
    """Rotations of the source behind a loaded motion (for exporting with the source's twist).

    Attributes:
        motion: the motion, as :func:`motion_from_bvh` returns it.
        joint_frames: (n, m, 3, 3) global rotation of every kept joint.
        bone_frames: (n, m, 3, 3) global rotation of the frame each kept joint's offset is
            expressed in (its parent in the file: a merged zero-offset joint or the kept parent);
            the root's own rotation for the root.
        offset_parent: (m,) file name of that frame's joint.
        is_end_site: (m,) kept joints that are end sites in the file.
        leaf_offsets: (m, 3) rest offset (metres) of the first child in the file of every kept
            joint (zero if none): the end-site direction of kept leaves.
    """

    motion: Motion
    joint_frames: np.ndarray
    bone_frames: np.ndarray
    offset_parent: tuple[str, ...]
    is_end_site: np.ndarray
    leaf_offsets: np.ndarray


def source_frames(
    data: MotionData, options: LoadOptions, selection: JointSelection
) -> SourceFrames:
    """The motion of ``data`` and the source rotations of its kept joints."""
    from mcmr.body.joints import selection_indices

    data = renamed(data, options.rename)
    motion, glob = _fk(data, options, selection)
    sel_parents, sel_offsets = selection_tree(data, options, selection)
    idx, _, _, _ = selection_indices(
        data.names, sel_parents, sel_offsets, data.is_end_site, selection
    )
    orig_parent = np.where(data.parents[idx] >= 0, data.parents[idx], idx)
    leaf = np.zeros((len(idx), 3))
    for k, j in enumerate(idx):
        kids = np.flatnonzero(data.parents == j)
        if len(kids):
            leaf[k] = data.offsets[kids[0]] * options.unit
            if options.handedness == "left":
                leaf[k] = leaf[k] @ np.asarray(MIRROR_X)
    return SourceFrames(
        motion=motion,
        joint_frames=glob[:, idx],
        bone_frames=glob[:, orig_parent],
        offset_parent=tuple(data.names[p] for p in orig_parent),
        is_end_site=np.asarray(data.is_end_site)[idx],
        leaf_offsets=leaf,
    )


def _fk(
    data: MotionData, options: LoadOptions, selection: JointSelection
) -> tuple[Motion, np.ndarray]:
    where = data.path
    if not is_positive(options.unit):
        raise ConfigError(f"{where}: unit must be a finite number > 0, got {options.unit}")
    first = 1 if options.drop_first_frame else 0
    n_avail = data.n_frames - first
    if n_avail < 1:
        raise ConfigError(
            f"{where}: the file has no motion frames ({data.n_frames} in the file"
            + (", and its first row is dropped as the T-pose)" if first else ")")
        )
    stop = n_avail if options.stop is None else options.stop
    if not (0 <= options.start < stop <= n_avail):
        raise ConfigError(
            f"{where}: frame range [{options.start}, {stop}) is outside the file's {n_avail} "
            f"frames{' (after dropping the T-pose row)' if first else ''}"
        )
    lo, hi = first + options.start, first + stop
    rot, trans = data.local_transforms(lo, hi, options.unit)
    fps = data.fps
    if options.source_fps is not None:
        if not is_positive(options.source_fps):
            raise ConfigError(
                f"{where}: source_fps must be a finite number > 0, got {options.source_fps}"
            )
        fps = float(options.source_fps)
    lim = options.limits
    for key, v in (("source_fps", fps), ("fps", options.fps)):
        if v is not None and v > lim.max_fps:
            raise ConfigError(f"{where}: {key} {v:g} exceeds limits.max_fps = {lim.max_fps:g}")
    if options.fps is not None:
        if not is_positive(options.fps):
            raise ConfigError(f"{where}: fps must be a finite number > 0, got {options.fps}")
        n_out = int(np.floor((hi - lo - 1) / fps * options.fps + 1e-9)) + 1
        if n_out > lim.max_frames:
            raise ConfigError(
                f"{where}: resampling {hi - lo} frames from {fps:g} to {options.fps:g} frames/s "
                f"gives {n_out} frames, more than limits.max_frames = {lim.max_frames}"
            )
        if (msg := check_load(lim, n_out, len(data.names))) is not None:
            raise ConfigError(f"{where}: resampled to {options.fps:g} frames/s, {msg}")
        if not np.isclose(options.fps, fps, rtol=1e-6):
            rot, trans = resample_transforms(rot, trans, fps, options.fps)
        fps = float(options.fps)
    if options.handedness == "left":
        M = np.asarray(MIRROR_X)
        n, J = trans.shape[:2]
        mats = M @ rot.as_matrix().reshape(n, J, 3, 3) @ M
        rot = type(rot).from_matrix(mats.reshape(-1, 3, 3))
        trans = trans @ M
    else:
        check_choice(options.handedness, HANDEDNESS, f"{where}: handedness")
    if options.up_axis != DEFAULT_UP_AXIS:  # the skeleton turns with its root(s): offsets local
        C = to_canonical(options.up_axis)
        roots = np.flatnonzero(np.asarray(data.parents) < 0)
        n, J = trans.shape[:2]
        mats = rot.as_matrix().reshape(n, J, 3, 3)
        mats[:, roots] = C @ mats[:, roots]
        rot = type(rot).from_matrix(mats.reshape(-1, 3, 3))
        trans = trans.copy()
        trans[:, roots] = trans[:, roots] @ C.T
    positions, glob = forward_kinematics(data.parents, rot, trans)
    sel_parents, sel_offsets = selection_tree(data, options, selection)
    skel, pos = select_joints(
        data.names,
        sel_parents,
        sel_offsets,
        data.is_end_site,
        positions,
        selection,
    )
    return Motion(skeleton=skel, positions=pos, fps=fps), glob


def read_motion_data(path: str | Path, options: LoadOptions | None = None) -> MotionData:
    """Parse a motion file with the reader registered for its suffix (:mod:`mcmr.io.readers`:
    ``.bvh``; ``.amc`` with the ASF skeleton :func:`mcmr.io.asf.find_asf` finds); an unknown
    type is a :class:`ConfigError`."""
    p = Path(path)
    options = options or LoadOptions()
    return readers.reader_for(p)(p, options.limits, options.quote_lines, options.source_fps)


def load_motion(
    path: str | Path, options: LoadOptions, selection: JointSelection | None = None
) -> Motion:
    """Read a ``.bvh`` or ``.amc`` motion file and return its motion in metres."""
    return motion_from_bvh(read_motion_data(path, options), options, selection or JointSelection())


def load_bvh_motion(
    path: str | Path, options: LoadOptions, selection: JointSelection | None = None
) -> Motion:
    """Read ``path`` and return its motion in metres (see :func:`motion_from_bvh`)."""
    data = read_bvh(path, options.limits, options.quote_lines)
    return motion_from_bvh(data, options, selection or JointSelection())
