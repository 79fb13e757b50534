"""Small synthetic scenes for fast tests (no data files needed)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from mcmr.core.motion import Motion
from mcmr.core.scene import Character, Scene, make_scene
from mcmr.core.skeleton import Skeleton

# A 6-joint stick figure: hips, spine, head, hand (off the spine), knee, foot.
NAMES = ("Hips", "Spine", "Head", "Hand", "Knee", "Foot")
PARENTS = np.array([-1, 0, 1, 1, 0, 4])
OFFSETS = np.array(
    [[0, 1.0, 0], [0, 0.5, 0], [0, 0.3, 0.05], [0.4, 0, 0.1], [0.1, -0.45, 0.02], [0, -0.45, 0.05]]
)
CLASSES = {
    "Hips": "stiff",
    "Spine": "normal",
    "Head": "normal",
    "Hand": "normal",
    "Knee": "loose",
    "Foot": "normal",
}


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((len(a), 3, 3))
    R[:, 0, 0] = c
    R[:, 0, 2] = s
    R[:, 1, 1] = 1
    R[:, 2, 0] = -s
    R[:, 2, 2] = c
    return R


def stick_motion(n: int, x0: float, facing: float, phase: float) -> Motion:
    """A rigid-bone stick figure at x0 swinging its limbs; bones rotate about Y by small angles."""
    skel = Skeleton(NAMES, PARENTS, OFFSETS)
    t = np.arange(n) / 30.0
    pos = np.zeros((n, 6, 3))
    pos[:, 0] = [x0, 1.0, 0.0]
    pos[:, 0, 2] += 0.1 * t
    base = _rot_y(np.full(n, facing))
    swing = _rot_y(0.4 * np.sin(2 * t + phase))
    for j in range(1, 6):
        R = base @ swing if j in (3, 5) else base
        pos[:, j] = pos[:, PARENTS[j]] + np.einsum("nab,b->na", R, OFFSETS[j])
    return Motion(skel, pos, 30.0)


def two_sticks(n: int = 8) -> Scene:
    """Two stick figures 0.6 m apart facing each other, n frames at 30 fps."""
    return make_scene(
        [
            Character("A", stick_motion(n, -0.3, 0.0, 0.0)),
            Character("B", stick_motion(n, 0.3, np.pi, 1.0)),
        ]
    )


def mcmr(*args: str, env: dict | None = None, cwd=None, timeout: float = 600):
    """Run the ``mcmr`` command (as ``python -m mcmr.cli``) and capture its output."""
    e = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "mcmr.cli", *args],
        capture_output=True,
        text=True,
        env=e,
        cwd=cwd,
        timeout=timeout,
    )


def without_maps(run):
    """``run`` with its skeleton's stiffness and capsule-class maps emptied: what a skeleton
    config without them gives (a typed schema field cannot be deleted with ``~`` on the command
    line, and ``key={}`` merges)."""
    import dataclasses

    skel = dataclasses.replace(run.skeleton, stiffness={}, bone_class={})
    return dataclasses.replace(run, skeleton=skel)
