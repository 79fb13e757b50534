"""Scene: several characters in one world frame, and the one validation gate for them.

:func:`make_scene` checks every input once (shapes, finite values, equal frame counts and rates,
non-degenerate bones, rigid bones) and returns the canonical stacked form; everything downstream
trusts it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mcmr.core.errors import ValidationError
from mcmr.core.motion import Motion

MIN_BONE_M = 1e-4
"""Bones shorter than this (metres) are rejected: they have no direction."""

RIGID_TOL = 1e-6
"""Relative spread of a bone's length over the frames tolerated as 'rigid'."""


@dataclass(frozen=True)
class Character:
    """One named character: a motion (which holds its skeleton).

    ``inferred``: its joints were chosen from its file's tree because the skeleton config does
    not describe that file (another rig): its body parts are inferred too.
    """

    name: str
    motion: Motion
    inferred: bool = False


@dataclass(frozen=True)
class Scene:
    """Validated multi-character scene in canonical stacked form.

    Attributes:
        characters: the characters in order.
        positions: (n_frames, m, 3) all joints of all characters, metres.
        fps: common frame rate.
        parents: (m,) parent of each stacked joint (stacked index), -1 for roots.
        character: (m,) character index of each stacked joint.
        joint_names: (m,) joint names (not prefixed; ``character`` tells them apart).
        bones: (B, 2) stacked (child, parent) pairs over all characters.
        bone_character: (B,) character index of each bone.
        source_lengths: (B,) bone lengths of the source, metres.
        roots: (C,) stacked index of each character's root joint.
    """

    characters: tuple[Character, ...]
    positions: np.ndarray
    fps: float
    parents: np.ndarray
    character: np.ndarray
    joint_names: tuple[str, ...]
    bones: np.ndarray
    bone_character: np.ndarray
    source_lengths: np.ndarray
    roots: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.positions.shape[1])

    @property
    def n_characters(self) -> int:
        return len(self.characters)

    def joint_slice(self, c: int) -> slice:
        """Stacked joint indices of character ``c`` (contiguous)."""
        idx = np.flatnonzero(self.character == c)
        return slice(int(idx[0]), int(idx[-1]) + 1)

    def bone_label(self, b: int) -> str:
        """Human-readable name of stacked bone ``b``: 'character/joint'."""
        c = int(self.bone_character[b])
        return f"{self.characters[c].name}/{self.joint_names[self.bones[b, 0]]}"


def make_scene(characters: Sequence[Character], *, require_rigid: bool = True) -> Scene:
    """Validate characters and stack them into a :class:`Scene`.

    Raises:
        ValidationError: naming the character, frame or joint at fault.
    """
    if len(characters) < 1:
        raise ValidationError("a scene needs at least one character")
    names = [c.name for c in characters]
    if len(set(names)) != len(names):
        raise ValidationError(f"character names must be unique, got {names}")
    first = characters[0].motion
    pos_list, parents, charidx, jnames, roots = [], [], [], [], []
    offset = 0
    for ci, ch in enumerate(characters):
        m = ch.motion
        p = np.asarray(m.positions, dtype=np.float64)
        J = m.skeleton.n_joints
        if p.ndim != 3 or p.shape[1:] != (J, 3):
            raise ValidationError(
                f"character {ch.name!r}: positions must be (n_frames, {J}, 3), got {p.shape}"
            )
        if p.shape[0] < 1:
            raise ValidationError(f"character {ch.name!r}: motion has no frames")
        if p.shape[0] != first.n_frames:
            raise ValidationError(
                f"character {ch.name!r} has {p.shape[0]} frames but {characters[0].name!r} has "
                f"{first.n_frames}: all characters need the same frame count"
            )
        if not np.isclose(m.fps, first.fps, rtol=1e-9):
            raise ValidationError(
                f"character {ch.name!r} runs at {m.fps} fps but {characters[0].name!r} at "
                f"{first.fps} fps: resample to one rate"
            )
        if not np.isfinite(m.fps) or m.fps <= 0:
            raise ValidationError(f"character {ch.name!r}: fps must be positive, got {m.fps}")
        bad = ~np.isfinite(p)
        if bad.any():
            f, j, _ = np.argwhere(bad)[0]
            raise ValidationError(
                f"character {ch.name!r}: non-finite position at frame {f}, joint "
                f"{m.skeleton.names[j]!r}"
            )
        bones = m.skeleton.bones
        if len(bones):
            lengths = np.linalg.norm(p[:, bones[:, 0]] - p[:, bones[:, 1]], axis=-1)
            f, b = np.unravel_index(np.argmin(lengths), lengths.shape)
            if lengths[f, b] < MIN_BONE_M:
                raise ValidationError(
                    f"character {ch.name!r}: bone {m.skeleton.names[bones[b, 0]]!r} has length "
                    f"{lengths[f, b]:.3g} m at frame {f} (zero-length bones have no direction; "
                    f"merge the joint into its parent)"
                )
            if require_rigid:
                spread = (lengths.max(0) - lengths.min(0)) / lengths.mean(0)
                b = int(np.argmax(spread))
                if spread[b] > RIGID_TOL:
                    raise ValidationError(
                        f"character {ch.name!r}: bone {m.skeleton.names[bones[b, 0]]!r} changes "
                        f"length by {spread[b]:.2%} over the motion; bones must be rigid"
                    )
        pos_list.append(p)
        par = m.skeleton.parents.copy()
        par[par >= 0] += offset
        parents.append(par)
        charidx.append(np.full(J, ci))
        jnames.extend(m.skeleton.names)
        roots.append(offset + int(np.flatnonzero(m.skeleton.parents < 0)[0]))
        offset += J
    positions = np.ascontiguousarray(np.concatenate(pos_list, axis=1))
    parents_a = np.concatenate(parents)
    char_a = np.concatenate(charidx)
    child = np.flatnonzero(parents_a >= 0)
    bones_a = np.stack([child, parents_a[child]], axis=1)
    lengths = np.linalg.norm(positions[:, bones_a[:, 0]] - positions[:, bones_a[:, 1]], axis=-1)
    return Scene(
        characters=tuple(characters),
        positions=positions,
        fps=float(first.fps),
        parents=parents_a,
        character=char_a,
        joint_names=tuple(jnames),
        bones=bones_a,
        bone_character=char_a[child],
        source_lengths=lengths.mean(axis=0),
        roots=np.asarray(roots, dtype=np.int64),
    )
