"""Planted feet of the source: per foot joint, height and speed thresholds with hysteresis.

A joint is planted from the frame it comes within ``height_on`` of its own lowest height in the
clip (its sole height) while slower than ``speed_on`` (horizontal, m/s), until it rises above
``height_off`` or moves faster than ``speed_off``. Two thresholds each way keep a foot that
hovers about one threshold from flickering in and out of contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcmr.core.conventions import GROUND_AXES, UP_AXIS
from mcmr.core.errors import ConfigError


@dataclass
class FootContactSpec:
    """Which joints are feet for contacts, and the thresholds (``skeleton.foot_contact``).

    Heights are metres above the joint's lowest height in the clip; speeds m/s, horizontal.
    """

    joints: list[str] = field(default_factory=list)
    height_on: float = 0.03
    height_off: float = 0.05
    speed_on: float = 0.3
    speed_off: float = 0.5
    min_duration: float = 0.05

    def validate(self, key: str = "skeleton.foot_contact") -> None:
        for name in ("height_on", "height_off", "speed_on", "speed_off"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 < v < 10):
                raise ConfigError(f"{key}.{name} must be in (0, 10), got {v!r}")
        if self.height_off < self.height_on:
            raise ConfigError(
                f"{key}.height_off ({self.height_off}) must be >= height_on ({self.height_on})"
            )
        if self.speed_off < self.speed_on:
            raise ConfigError(
                f"{key}.speed_off ({self.speed_off}) must be >= speed_on ({self.speed_on})"
            )
        if not (np.isfinite(self.min_duration) and 0 <= self.min_duration < 10):
            raise ConfigError(
                f"{key}.min_duration must be in [0, 10) seconds, got {self.min_duration!r}"
            )


def min_frames(spec: FootContactSpec, fps: float) -> int:
    """Frames a stance must last at ``fps``: ``spec.min_duration`` seconds (3 frames at the
    60 fps of the shipped sequences, 2 at 30, 6 at 120), at least 1."""
    return max(1, int(np.ceil(spec.min_duration * fps - 1e-9)))


def planted(
    heights: np.ndarray, speeds: np.ndarray, spec: FootContactSpec, fps: float = 60.0
) -> np.ndarray:
    """(n, J) planted flags from heights above each joint's sole (n, J) and speeds (n, J) at
    ``fps`` frames per second.

    Runs shorter than ``spec.min_duration`` are dropped (a touch is not a stance).
    """
    n, J = heights.shape
    on = (heights <= spec.height_on) & (speeds <= spec.speed_on)
    off = (heights > spec.height_off) | (speeds > spec.speed_off)
    out = np.zeros((n, J), dtype=bool)
    shortest = min_frames(spec, fps)
    state = on[0].copy()
    for i in range(n):
        state = (state & ~off[i]) | on[i]
        out[i] = state
    for j in range(J):
        for a, b in stances(out[:, j]):
            if b - a < shortest:
                out[a:b, j] = False
    return out


def stances(flags: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ranges of consecutive True frames of a (n,) flag array."""
    d = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def source_contacts(
    positions: np.ndarray, joints: np.ndarray, fps: float, spec: FootContactSpec
) -> np.ndarray:
    """(n, len(joints)) planted flags of the given stacked joints in ``positions`` (n, m, 3)."""
    p = positions[:, joints]
    h = p[..., UP_AXIS] - p[..., UP_AXIS].min(axis=0, keepdims=True)
    g = p[..., list(GROUND_AXES)]
    v = np.zeros(h.shape)
    if len(p) > 1:
        step = np.linalg.norm(np.diff(g, axis=0), axis=-1) * fps
        # speed of a frame: the slower of its two neighbouring differences (a foot that lands
        # or lifts is planted on its last still frame)
        v[1:-1] = np.minimum(step[:-1], step[1:])
        v[0], v[-1] = step[0], step[-1]
    return planted(h, v, spec, fps)


def moving_slowly_near_floor(
    positions: np.ndarray, joints: np.ndarray, fps: float, floor: float, speed: float, height: float
) -> np.ndarray:
    """(n-1, len(joints)) bool: the simple planted-foot test of the metrics, without
    hysteresis: joint ``joints[k]`` is planted at frame i+1 when its horizontal speed from frame
    i to i+1 is below ``speed`` (m/s) and its height at i+1 is below ``height`` (m) above the
    ``floor``. (:func:`source_contacts` is the detection mcmr's method holds feet with.)"""
    g = list(GROUND_AXES)
    v = np.linalg.norm(np.diff(positions[:, joints][..., g], axis=0), axis=-1) * fps
    h = positions[1:, joints, UP_AXIS] - floor
    return (v < speed) & (h < height)
