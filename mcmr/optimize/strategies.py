"""How a scene is cut into problems: independent groups of characters, and temporal windows."""

from __future__ import annotations

import numpy as np

from mcmr.body.kinematics import set_bone_lengths
from mcmr.core.scene import Scene
from mcmr.energy.operators import relative_bone_error
from mcmr.model.mesh import InteractionMeshes
from mcmr.model.methods import Method
from mcmr.optimize.groups import character_groups, frame_range, subproblem
from mcmr.optimize.optimizer import solve_problem
from mcmr.optimize.problem import SceneExtras, build_problem, couples_characters
from mcmr.optimize.result import Solution
from mcmr.optimize.settings import SolverConfig


def solve_scene(
    scene: Scene,
    meshes: InteractionMeshes,
    lengths: np.ndarray,
    S: np.ndarray,
    method: Method,
    cfg: SolverConfig,
    floor_height: float,
    extras: SceneExtras,
) -> Solution:
    """Solve a scene, group by independent group of characters.

    Characters that no mesh edge connects are solved apart unless a term or constraint of the
    problem couples characters in another way (collisions, source contacts)."""
    coupled = couples_characters(method, extras, scene.n_characters)
    groups = character_groups(scene, meshes) if cfg.split_groups and not coupled else []
    if len(groups) <= 1:
        whole = build_problem(scene, meshes, lengths, S, method, cfg, floor_height, extras)
        return solve_problem(whole, cfg)
    x = np.empty_like(scene.positions)
    parts = []
    for group in groups:
        sub, joints, bones, sub_meshes = subproblem(scene, meshes, group)
        sub_extras = extras.select(slice(None), joints, bones)
        problem = build_problem(
            sub, sub_meshes, lengths[bones], S[joints], method, cfg, floor_height, sub_extras
        )
        part = solve_problem(problem, cfg)
        x[:, joints] = part.x
        parts.append(part)
    return Solution.combine(parts, x)


def _solve_window(scene, meshes, lengths, S, method, cfg, floor, extras, start, stop, threads):
    from mcmr.core.threads import fixed_blas_threads

    sub = frame_range(scene, start, stop)
    sub_meshes = InteractionMeshes(meshes.kind, meshes.edges[start:stop], meshes.n_joints)
    sub_extras = extras.select(slice(start, stop), np.arange(scene.n_joints), slice(None))
    # A joblib worker starts with its own BLAS thread count: use the caller's (mcmr.core.threads).
    with fixed_blas_threads(threads):
        return solve_scene(sub, sub_meshes, lengths, S, method, cfg, floor, sub_extras)


def solve_windowed(scene, meshes, lengths, S, method, cfg, floor_height, extras):
    """Overlapping windows solved independently (joblib), cross-faded, bones re-projected.

    Returns the solution and the window diagnostics."""
    from mcmr.core.threads import blas_state
    from mcmr.optimize.windowed import blend_windows, window_ranges

    ranges = window_ranges(scene.n_frames, cfg.window, cfg.window_overlap)
    threads = max(1, blas_state()["blas_threads_actual"])
    args = [
        (scene, meshes, lengths, S, method, cfg, floor_height, extras, s, e, threads)
        for s, e in ranges
    ]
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
