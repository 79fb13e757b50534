"""Load one character's motion from a BVH file into the canonical :class:`Motion`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mcmr.errors import ConfigError
from mcmr.io.bvh import BvhData, forward_kinematics, local_transforms, read_bvh, resample_transforms
from mcmr.joints import JointSelection, select_joints
from mcmr.motion import Motion


@dataclass(frozen=True)
class LoadOptions:
    """How to turn a BVH file into a motion.

    Attributes:
        unit: metres per file unit (CMU: 0.056444).
        drop_first_frame: drop row 0 (the cgspeed converter's added T-pose).
        start, stop: frame range [start, stop) in file frames after dropping row 0 (stop None: end).
        fps: resample to this rate (None: keep the file's).
    """

    unit: float = 1.0
    drop_first_frame: bool = False
    start: int = 0
    stop: int | None = None
    fps: float | None = None


def motion_from_bvh(data: BvhData, options: LoadOptions, selection: JointSelection) -> Motion:
    """FK, frame range, resampling and joint selection of parsed BVH data."""
    return _fk(data, options, selection)[0]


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


def source_frames(data: BvhData, options: LoadOptions, selection: JointSelection) -> SourceFrames:
    """The motion of ``data`` and the source rotations of its kept joints."""
    from mcmr.joints import selection_indices

    motion, glob = _fk(data, options, selection)
    idx, _, _, _ = selection_indices(
        data.names, data.parents, data.offsets * options.unit, data.is_end_site, selection
    )
    orig_parent = np.where(data.parents[idx] >= 0, data.parents[idx], idx)
    leaf = np.zeros((len(idx), 3))
    for k, j in enumerate(idx):
        kids = np.flatnonzero(data.parents == j)
        if len(kids):
            leaf[k] = data.offsets[kids[0]] * options.unit
    return SourceFrames(
        motion=motion,
        joint_frames=glob[:, idx],
        bone_frames=glob[:, orig_parent],
        offset_parent=tuple(data.names[p] for p in orig_parent),
        is_end_site=np.asarray(data.is_end_site)[idx],
        leaf_offsets=leaf,
    )


def _fk(
    data: BvhData, options: LoadOptions, selection: JointSelection
) -> tuple[Motion, np.ndarray]:
    where = data.path
    if options.unit <= 0:
        raise ConfigError(f"{where}: unit must be positive, got {options.unit}")
    first = 1 if options.drop_first_frame else 0
    n_avail = data.n_frames - first
    stop = n_avail if options.stop is None else options.stop
    if not (0 <= options.start < stop <= n_avail):
        raise ConfigError(
            f"{where}: frame range [{options.start}, {stop}) is outside the file's {n_avail} "
            f"frames{' (after dropping the T-pose row)' if first else ''}"
        )
    sub = BvhData(**{**data.__dict__, "frames": data.frames[first + options.start : first + stop]})
    rot, trans = local_transforms(sub, options.unit)
    fps = data.fps
    if options.fps is not None:
        if options.fps <= 0:
            raise ConfigError(f"{where}: fps must be positive, got {options.fps}")
        if not np.isclose(options.fps, fps, rtol=1e-6):
            rot, trans = resample_transforms(rot, trans, fps, options.fps)
        fps = float(options.fps)
    positions, glob = forward_kinematics(data.parents, rot, trans)
    skel, pos = select_joints(
        data.names,
        data.parents,
        data.offsets * options.unit,
        data.is_end_site,
        positions,
        selection,
    )
    return Motion(skeleton=skel, positions=pos, fps=fps), glob


def load_bvh_motion(
    path: str | Path, options: LoadOptions, selection: JointSelection | None = None
) -> Motion:
    """Read ``path`` and return its motion in metres (see :func:`motion_from_bvh`)."""
    return motion_from_bvh(read_bvh(path), options, selection or JointSelection())
