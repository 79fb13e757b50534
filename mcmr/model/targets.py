"""Target characters: bone lengths per character (uniform scale or per bone), root trajectories."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mcmr.core.conventions import FLOOR_HEIGHT, UP_AXIS
from mcmr.core.errors import ConfigError
from mcmr.core.scene import Scene


def target_lengths(
    scene: Scene,
    scales: Sequence[float] | None = None,
    bone_lengths: Mapping[str, Mapping[str, float]] | None = None,
) -> np.ndarray:
    """(B,) target bone lengths in metres.

    Args:
        scales: one uniform scale per character (None: all 1.0).
        bone_lengths: optional per-bone overrides, ``{character_name: {bone_name: metres}}``; a
            bone is named by its child joint. Applied after the scales.
    """
    C = scene.n_characters
    if scales is None:
        scales = [1.0] * C
    scales = list(scales)
    if len(scales) != C:
        raise ConfigError(
            f"target.scales has {len(scales)} values but the scene has {C} characters"
        )
    for c, s in enumerate(scales):
        if not (isinstance(s, int | float) and np.isfinite(s) and s > 0):
            raise ConfigError(f"target.scales[{c}] must be a positive number, got {s!r}")
    lengths = scene.source_lengths * np.asarray(scales, dtype=float)[scene.bone_character]
    names = [c.name for c in scene.characters]
    for cname, table in (bone_lengths or {}).items():
        if cname not in names:
            raise ConfigError(f"target.bone_lengths: no character {cname!r} (have {names})")
        c = names.index(cname)
        for bname, L in table.items():
            hit = [
                b
                for b in np.flatnonzero(scene.bone_character == c)
                if scene.joint_names[scene.bones[b, 0]] == bname
            ]
            if not hit:
                raise ConfigError(f"target.bone_lengths.{cname}: no bone {bname!r}")
            if not (isinstance(L, int | float) and np.isfinite(L) and L > 0):
                raise ConfigError(
                    f"target.bone_lengths.{cname}.{bname} must be positive, got {L!r}"
                )
            lengths[hit[0]] = float(L)
    return lengths


def height_scales(scene: Scene, lengths: np.ndarray) -> np.ndarray:
    """(C,) per-character size factor: total target bone length over total source bone length.

    Equals the uniform scale when all bones are scaled alike.
    """
    C = scene.n_characters
    src = np.bincount(scene.bone_character, weights=scene.source_lengths, minlength=C)
    tgt = np.bincount(scene.bone_character, weights=lengths, minlength=C)
    return tgt / src


def root_targets(scene: Scene, scale: np.ndarray, floor_height: float = FLOOR_HEIGHT) -> np.ndarray:
    """(n, C, 3) each root's source trajectory with its height above the floor scaled.

    "Scaled about the ground": horizontal motion kept, height multiplied by ``scale[c]``.
    """
    roots = scene.positions[:, scene.roots].copy()
    roots[..., UP_AXIS] = floor_height + scale[None, :] * (roots[..., UP_AXIS] - floor_height)
    return roots
