"""Motion: joint positions over time for one skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcmr.core.skeleton import Skeleton


@dataclass(frozen=True)
class Motion:
    """Joint positions of one character.

    Attributes:
        skeleton: the character's skeleton (J joints).
        positions: (n_frames, J, 3) float64, metres, world frame (+Y up).
        fps: frames per second.
    """

    skeleton: Skeleton
    positions: np.ndarray
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def bone_lengths(self) -> np.ndarray:
        """(n_frames, B) bone lengths in metres."""
        b = self.skeleton.bones
        return np.linalg.norm(self.positions[:, b[:, 0]] - self.positions[:, b[:, 1]], axis=-1)
