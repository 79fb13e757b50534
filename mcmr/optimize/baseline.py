"""The single-character baseline (SCMR): each character alone, scaled about the floor."""

from __future__ import annotations

import time

import numpy as np

from mcmr.body.kinematics import set_bone_lengths
from mcmr.core.conventions import FLOOR_HEIGHT
from mcmr.core.scene import Scene
from mcmr.energy.operators import relative_bone_error
from mcmr.model.targets import height_scales, root_targets
from mcmr.optimize.result import RetargetResult


def base_stats(scene: Scene, t_pre: float, t_ret: float, iters: int, err: float, ok: bool):
    """The stats every run reports (sizes, times per frame, iterations, bone error)."""
    n = scene.n_frames
    return {
        "n_frames": n,
        "n_joints": scene.n_joints,
        "n_characters": scene.n_characters,
        "t_pre": t_pre,
        "t_retarget": t_ret,
        "t_pre_per_frame": t_pre / n,
        "t_retarget_per_frame": t_ret / n,
        "t_total_per_frame": (t_pre + t_ret) / n,
        "iterations": iters,
        "bone_err_max": err,
        "converged": bool(ok),
    }


def scmr_retarget(
    scene: Scene, lengths: np.ndarray, floor_height: float = FLOOR_HEIGHT
) -> RetargetResult:
    """Each character alone: bone directions kept, lengths set, root height scaled about the floor.

    Interactions are ignored. Bone lengths are exact by construction.
    """
    t0 = time.perf_counter()
    scale = height_scales(scene, lengths)
    roots = root_targets(scene, scale, floor_height)
    out = set_bone_lengths(scene.positions, scene.bones, lengths, scene.roots, roots)
    t = time.perf_counter() - t0
    err = relative_bone_error(out, scene.bones, lengths)
    stats = base_stats(scene, 0.0, t, 0, float(err.max()), True)
    stats["mean_connections"] = 0.0
    return RetargetResult(out, stats, None)
