"""How a scene is cut into problems: independent groups of characters, and temporal windows."""

from __future__ import annotations

import numpy as np

from mcmr.body.kinematics import set_bone_lengths
from mcmr.energy.operators import relative_bone_error
from mcmr.optimize.groups import character_groups
from mcmr.optimize.optimizer import solve_problem
from mcmr.optimize.problem import ProblemInputs, couples_characters
from mcmr.optimize.result import Solution


def solve_scene(inputs: ProblemInputs) -> Solution:
    """Solve a scene, group by independent group of characters.

    Characters that no mesh edge connects are solved apart unless a term or constraint of the
    problem couples characters in another way (collisions, source contacts)."""
    scene, cfg = inputs.scene, inputs.cfg
    coupled = couples_characters(inputs.method, inputs.extras, scene.n_characters)
    groups = character_groups(scene, inputs.meshes) if cfg.split_groups and not coupled else []
    if len(groups) <= 1:
        return solve_problem(inputs.build(), cfg)
    x = np.empty_like(scene.positions)
    parts = []
    for group in groups:
        sub, joints = inputs.select(characters=group)
        part = solve_problem(sub.build(), cfg)
        x[:, joints] = part.x
        parts.append(part)
    return Solution.combine(parts, x)


def _solve_window(inputs: ProblemInputs, start: int, stop: int, threads: int) -> Solution:
    from mcmr.core.threads import fixed_blas_threads

    sub, _ = inputs.select(frames=slice(start, stop))
    # A joblib worker starts with its own BLAS thread count: use the caller's (mcmr.core.threads).
    with fixed_blas_threads(threads):
        return solve_scene(sub)


def solve_windowed(inputs: ProblemInputs) -> tuple[Solution, dict]:
    """Overlapping windows solved independently (joblib), cross-faded, bones re-projected.

    Returns the solution and the window diagnostics."""
    from mcmr.core.threads import blas_state
    from mcmr.optimize.windowed import blend_windows, window_ranges

    scene, cfg, lengths = inputs.scene, inputs.cfg, inputs.lengths
    ranges = window_ranges(scene.n_frames, cfg.window, cfg.window_overlap)
    threads = max(1, blas_state()["blas_threads_actual"])
    args = [(inputs, s, e, threads) for s, e in ranges]
    if cfg.n_jobs == 1 or len(ranges) == 1:
        parts = [_solve_window(*a) for a in args]
    else:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=cfg.n_jobs)(delayed(_solve_window)(*a) for a in args)
    blended, mask = blend_windows(scene.n_frames, ranges, [p.x for p in parts])
    x = set_bone_lengths(blended, scene.bones, lengths, scene.roots)
    extra = {
        "windows": len(ranges),
        "window_projection_shift_max": float(np.abs(x - blended).max()),
        "window_blended_frames": int(mask.sum()),
    }
    sol = Solution.combine(parts, x)
    sol.bone_err = float(relative_bone_error(x, scene.bones, lengths).max())
    sol.groups = max(p.groups for p in parts)
    return sol, extra
