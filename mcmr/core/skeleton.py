"""Skeleton: joint names, a parent array and rest offsets (metres)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from mcmr.core.errors import ValidationError


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree.

    Attributes:
        names: joint names, unique, length J.
        parents: (J,) int array, index of each joint's parent, -1 for a root; parents precede
            children (topological order).
        offsets: (J, 3) rest offset of each joint from its parent, metres (root: its rest position).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray

    def __post_init__(self) -> None:
        parents = np.asarray(self.parents, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.float64)
        n = len(self.names)
        index = {name: j for j, name in enumerate(self.names)}
        if len(index) != n:
            dup = sorted(name for name, c in Counter(self.names).items() if c > 1)
            raise ValidationError(f"skeleton has duplicate joint names: {dup}")
        if parents.shape != (n,) or offsets.shape != (n, 3):
            raise ValidationError(
                f"skeleton arrays disagree: {n} names, parents {parents.shape}, "
                f"offsets {offsets.shape}"
            )
        for j, p in enumerate(parents):
            if p >= j or p < -1:
                raise ValidationError(
                    f"joint {self.names[j]!r}: parent index {p} must be -1 or precede it"
                )
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "_index", index)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", offsets)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def bones(self) -> np.ndarray:
        """(B, 2) int array of (child, parent) joint indices, one row per non-root joint."""
        child = np.flatnonzero(self.parents >= 0)
        return np.stack([child, self.parents[child]], axis=1)

    @property
    def bone_names(self) -> tuple[str, ...]:
        """Bone names: the child joint's name."""
        return tuple(self.names[c] for c in self.bones[:, 0])

    @property
    def rest_lengths(self) -> np.ndarray:
        """(B,) rest bone lengths in metres."""
        return np.linalg.norm(self.offsets[self.bones[:, 0]], axis=1)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise ValidationError(f"no joint named {name!r} in skeleton") from None

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions in the rest pose (all rotations zero), metres."""
        pos = np.zeros((self.n_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos
