"""Joint stiffness: per-joint classes (from the skeleton config) -> diagonal weights."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mcmr.core.errors import ConfigError

STIFFNESS_CLASSES = ("stiff", "normal", "loose")


def _axis_weights(value: float | Sequence[float], key: str) -> np.ndarray:
    w = np.asarray(value, dtype=np.float64)
    if w.ndim == 0:
        w = np.full(3, float(w))
    if w.shape != (3,):
        raise ConfigError(f"{key} must be a number or a list of 3 (x, y, z), got {value!r}")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ConfigError(f"{key} must be positive and finite, got {value!r}")
    return w


PAPER_WEIGHTS = {"stiff": 10.0, "normal": 1.0, "loose": 0.1}
"""The paper's stiffness class weights: the default of every run (``conf/stiffness/paper.yaml``
states nothing else)."""


def stiffness_weights(
    joint_names: Sequence[str],
    classes: Mapping[str, str],
    weights: Mapping[str, float | Sequence[float]],
    enabled: bool = True,
    source: str = "skeleton.stiffness",
) -> np.ndarray:
    """(m, 3) stiffness weight of each joint and axis.

    Args:
        joint_names: the m scene joints (names may repeat across characters).
        classes: joint name -> 'stiff' | 'normal' | 'loose' (from the skeleton config).
        weights: class -> weight, a number or per-axis triple (from the stiffness config).
        enabled: False gives S = I (the paper's 'without stiffness').
        source: config key named in errors.
    """
    m = len(joint_names)
    if not enabled:
        return np.ones((m, 3))
    for cls in weights:
        if cls not in STIFFNESS_CLASSES:
            raise ConfigError(f"stiffness.weights: unknown class {cls!r}; use {STIFFNESS_CLASSES}")
    table = {c: _axis_weights(v, f"stiffness.weights.{c}") for c, v in weights.items()}
    out = np.empty((m, 3))
    for j, name in enumerate(joint_names):
        if name not in classes:
            raise ConfigError(f"{source}: joint {name!r} has no stiffness class")
        cls = classes[name]
        if cls not in table:
            raise ConfigError(
                f"{source}.{name}: class {cls!r} has no weight in stiffness.weights "
                f"(known: {sorted(table)})"
            )
        out[j] = table[cls]
    return out
