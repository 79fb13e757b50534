"""Scene builders for scaling studies: longer scenes from a real one, more characters."""

from __future__ import annotations

import numpy as np

from mcmr.core.errors import ConfigError
from mcmr.core.motion import Motion
from mcmr.core.scene import Character, Scene, make_scene


def ping_pong_indices(n_source: int, n_frames: int) -> np.ndarray:
    """Frame indices that play 0..n-1, then n-2..1, then 0.. again, until ``n_frames`` long.

    Consecutive indices differ by one, so the looped motion stays continuous.
    """
    if n_source < 2:
        raise ConfigError(f"looping needs at least 2 source frames, got {n_source}")
    period = np.concatenate([np.arange(n_source), np.arange(n_source - 2, 0, -1)])
    return np.resize(period, n_frames)


def loop_with_reverse(scene: Scene, n_frames: int) -> Scene:
    """The scene played forward and backward in turn until it has ``n_frames`` frames."""
    if n_frames < 1:
        raise ConfigError(f"n_frames must be >= 1, got {n_frames}")
    idx = ping_pong_indices(scene.n_frames, n_frames)
    chars = [
        Character(
            c.name, Motion(c.motion.skeleton, c.motion.positions[idx], c.motion.fps), c.inferred
        )
        for c in scene.characters
    ]
    return make_scene(chars)


def side_by_side(scene: Scene, copies: int, spacing: float = 4.0) -> Scene:
    """``copies`` copies of the scene's characters, copy k shifted by k * spacing metres along X.

    Characters are renamed ``<name><k>``; 2 characters x 4 copies = 8 characters.
    """
    if copies < 1:
        raise ConfigError(f"copies must be >= 1, got {copies}")
    chars = []
    for k in range(copies):
        shift = np.array([k * spacing, 0.0, 0.0])
        for c in scene.characters:
            m = c.motion
            chars.append(Character(f"{c.name}{k}", Motion(m.skeleton, m.positions + shift, m.fps)))
    return make_scene(chars)
