"""Retargeting: k morph steps of the space-time problem, the outer linearisation loop, and the
single-character (SCMR) baseline.

The problem (see docs/method.md): per morph step s with bone lengths l_s,

    min_x  sum_i 1/2 (M_i x_i - b_i)^T S (M_i x_i - b_i)               (deformation)
         + w_acc/2 sum_i |x_{i-1} - 2 x_i + x_{i+1} - a_i|^2           (acceleration)
         + w_pin/2 sum_i sum_c |x_{i,root c} - r_{i,c}(s)|^2           (translation pin)
    s.t.  u_ab . (x_a - x_b) = l_ab  for every bone, every frame       (linearised bones)

with a_i = 0 ('absolute') or the source's second difference ('relative').
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mcmr.conventions import FLOOR_HEIGHT
from mcmr.energy import (
    QuadraticTerm,
    assemble,
    joint_selector,
    laplacian_operator,
    linearise_bones,
    relative_bone_error,
    second_difference_operator,
)
from mcmr.errors import ConfigError, ConvergenceError, SolverError
from mcmr.mesh import InteractionMeshes, build_meshes
from mcmr.methods import Method
from mcmr.motion import Motion
from mcmr.scene import Character, Scene, make_scene
from mcmr.solvers import make_solver
from mcmr.targets import height_scales, root_targets, set_bone_lengths

ACCELERATION_MODES = ("absolute", "relative")
ACCELERATION_UNITS = ("per_frame", "per_second2")
LAPLACIAN_TARGETS = ("source", "previous_step")
DIVERGENCE_ERR = 10.0
"""A relative bone error above this (1000%) during the outer loop counts as divergence."""


@dataclass
class SolverConfig:
    """Solver settings (values come from ``conf/solver/*.yaml``).

    Attributes:
        kind: linear solver: 'banded' (default, exact, linear in frames) or 'reference' (full KKT).
        morph_steps: k, equal steps from source to target bone lengths.
        w_acc: acceleration weight (paper: 0.2), on per-frame differences in metres by default.
        acceleration: 'absolute' (penalise output acceleration) or 'relative' (penalise deviation
            from the source's acceleration).
        acceleration_units: 'per_frame' (x[i-1]-2x[i]+x[i+1], m) or 'per_second2' (divided by dt^2).
        laplacian_target: 'previous_step' (b re-measured on the previous morph step's result;
            default, see docs/method.md) or 'source' (b from the source frame).
        pin_weight: weight of the soft pull of every root toward its height-scaled source trajectory
            (removes the translation null space).
        tol: relative bone-length tolerance reached at the final step.
        max_iter: linearisations allowed at the final step.
        iters_per_step: linearisations at each intermediate step.
        backtrack: when a linearisation raises the bone error within a step, shorten the step
            from the previous iterate (halving, at most 4 times); see docs/method.md.
    """

    kind: str = "banded"
    morph_steps: int = 10
    w_acc: float = 0.2
    acceleration: str = "absolute"
    acceleration_units: str = "per_frame"
    laplacian_target: str = "previous_step"
    pin_weight: float = 0.01
    tol: float = 1e-6
    max_iter: int = 100
    iters_per_step: int = 1
    backtrack: bool = True
    split_groups: bool = True
    window: int | None = None
    window_overlap: int = 20
    n_jobs: int = 1

    def __post_init__(self) -> None:
        checks = [
            ("morph_steps", self.morph_steps >= 1, "an integer >= 1"),
            ("w_acc", np.isfinite(self.w_acc) and self.w_acc >= 0, "a number >= 0"),
            (
                "acceleration",
                self.acceleration in ACCELERATION_MODES,
                f"one of {ACCELERATION_MODES}",
            ),
            (
                "acceleration_units",
                self.acceleration_units in ACCELERATION_UNITS,
                f"one of {ACCELERATION_UNITS}",
            ),
            (
                "laplacian_target",
                self.laplacian_target in LAPLACIAN_TARGETS,
                f"one of {LAPLACIAN_TARGETS}",
            ),
            ("pin_weight", np.isfinite(self.pin_weight) and self.pin_weight > 0, "a number > 0"),
            ("tol", np.isfinite(self.tol) and self.tol > 0, "a number > 0"),
            ("max_iter", self.max_iter >= 1, "an integer >= 1"),
            ("iters_per_step", self.iters_per_step >= 1, "an integer >= 1"),
            ("window", self.window is None or self.window >= 3, "null or an integer >= 3"),
            ("window_overlap", self.window_overlap >= 1, "an integer >= 1"),
            ("n_jobs", self.n_jobs >= 1 or self.n_jobs == -1, "an integer >= 1 (or -1: all)"),
        ]
        for key, ok, want in checks:
            if not ok:
                raise ConfigError(f"solver.{key} must be {want}, got {getattr(self, key)!r}")


@dataclass
class RetargetResult:
    """Output of a retargeting run.

    Attributes:
        positions: (n, m, 3) retargeted positions, metres.
        stats: flat diagnostics (times in seconds, iterations, bone error, convergence).
        meshes: the interaction meshes used (None for the baseline).
    """

    positions: np.ndarray
    stats: dict = field(default_factory=dict)
    meshes: InteractionMeshes | None = None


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
    stats = _base_stats(scene, 0.0, t, 0, float(err.max()), True)
    stats["mean_connections"] = 0.0
    return RetargetResult(out, stats, None)


def _base_stats(scene: Scene, t_pre: float, t_ret: float, iters: int, err: float, ok: bool):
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


def character_groups(scene: Scene, meshes: InteractionMeshes) -> list[np.ndarray]:
    """Characters that no mesh edge of any frame connects, as independent groups.

    Nothing else couples characters (bones, pin and acceleration act within one), so each group
    is an independent problem with the same solution as the joint one.
    """
    C = scene.n_characters
    parent = list(range(C))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    ch = scene.character
    pairs = np.unique(
        np.concatenate([np.stack([ch[e[:, 0]], ch[e[:, 1]]], 1) for e in meshes.edges]), axis=0
    )
    for a, b in pairs:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
    roots = np.array([find(c) for c in range(C)])
    return [np.flatnonzero(roots == r) for r in np.unique(roots)]


def _subproblem(scene: Scene, meshes: InteractionMeshes, group: np.ndarray):
    """The scene, joint indices, bone indices and meshes of one group of characters."""
    if len(group) == scene.n_characters:
        return scene, np.arange(scene.n_joints), np.arange(len(scene.bones)), meshes
    joints = np.flatnonzero(np.isin(scene.character, group))
    bones = np.flatnonzero(np.isin(scene.bone_character, group))
    remap = -np.ones(scene.n_joints, dtype=np.int64)
    remap[joints] = np.arange(len(joints))
    edges = tuple(remap[e[(remap[e[:, 0]] >= 0) & (remap[e[:, 1]] >= 0)]] for e in meshes.edges)
    sub = make_scene([scene.characters[c] for c in group])
    return sub, joints, bones, InteractionMeshes(meshes.kind, edges, len(joints))


@dataclass
class SpaceTimeEnergy:
    """The fixed quadratic part of one scene's problem (built once per run).

    Attributes:
        Q: (3mn, 3mn) assembled Hessian of the Laplacian, acceleration and pin terms.
        L: the Laplacian operator (its target is re-measured per morph step).
        lap, acc, pin: the terms, whose targets give the right-hand side.
    """

    Q: sp.csc_matrix
    L: sp.csr_matrix
    lap: QuadraticTerm
    acc: QuadraticTerm
    pin: QuadraticTerm


def space_time_energy(
    scene: Scene, meshes: InteractionMeshes, S: np.ndarray, cfg: SolverConfig
) -> SpaceTimeEnergy:
    """Assemble the energy terms of ``scene`` with stiffness ``S`` (m, 3)."""
    n, m = scene.n_frames, scene.n_joints
    V = scene.positions
    v = V.ravel()
    L = laplacian_operator(meshes, V)
    lap = QuadraticTerm("laplacian", L, np.tile(S.ravel(), n), L @ v)
    dt = 1.0 / scene.fps if cfg.acceleration_units == "per_second2" else None
    D = second_difference_operator(n, m, dt)
    acc_target = D @ v if cfg.acceleration == "relative" else np.zeros(D.shape[0])
    acc = QuadraticTerm("acceleration", D, np.full(D.shape[0], cfg.w_acc), acc_target)
    P = joint_selector(scene.roots, n, m)
    pin = QuadraticTerm("pin", P, np.full(P.shape[0], cfg.pin_weight), P @ v)
    Q, _ = assemble([lap, acc, pin])
    return SpaceTimeEnergy(Q, L, lap, acc, pin)


def _space_time(
    scene: Scene,
    meshes: InteractionMeshes,
    lengths: np.ndarray,
    S: np.ndarray,
    cfg: SolverConfig,
    floor_height: float,
) -> tuple[np.ndarray, int, float, np.ndarray, str]:
    """The morph-step loop on one (connected) problem; returns x, iterations, error, per-step
    errors and the linear solver's name."""
    n, m = scene.n_frames, scene.n_joints
    V = scene.positions
    energy = space_time_energy(scene, meshes, S, cfg)
    L, lap, pin = energy.L, energy.lap, energy.pin
    linear_solver = make_solver(cfg.kind)
    linear_solver.prepare(energy.Q, n, m)
    c_fixed = energy.acc.rhs()

    final_scale = height_scales(scene, lengths)
    src_len = scene.source_lengths
    x = V.copy()
    iters = 0
    err = float("inf")
    step_errors = np.zeros(cfg.morph_steps)
    for s in range(1, cfg.morph_steps + 1):
        frac = s / cfg.morph_steps
        l_s = src_len + frac * (lengths - src_len)
        r_s = root_targets(scene, 1.0 + frac * (final_scale - 1.0), floor_height)
        if cfg.laplacian_target == "previous_step" and s > 1:
            lap = lap.with_target(L @ x.ravel())
        c = lap.rhs() + c_fixed + pin.with_target(r_s.ravel()).rhs()
        last = s == cfg.morph_steps
        budget = cfg.max_iter if last else cfg.iters_per_step
        prev = float("inf")
        for _ in range(budget):
            xf, _ = linear_solver.solve(c, linearise_bones(x, scene.bones, l_s))
            xn = xf.reshape(n, m, 3)
            iters += 1
            err = float(relative_bone_error(xn, scene.bones, l_s).max())
            if cfg.backtrack and err > prev:
                xn, err = _backtrack(x, xn, err, prev, scene.bones, l_s)
            x, prev = xn, err
            if not np.isfinite(err) or err > DIVERGENCE_ERR:
                raise SolverError(
                    f"the outer iteration diverged at morph step {s}/{cfg.morph_steps}, "
                    f"iteration {iters}: relative bone error {err:.3g}"
                )
            if last and err < cfg.tol:
                break
        step_errors[s - 1] = err
    return x, iters, err, step_errors, linear_solver.name


def _backtrack(x, xn, err, prev, bones, lengths, min_step: float = 1.0 / 16):
    """Halve the step x -> xn while the bone error is above the previous iterate's.

    The linearised iteration ignores the constraints' curvature and can oscillate (shrinking a
    character to 0.5x on real data: bone error stuck at 0.07-0.25); a shorter step from the
    previous iterate restores convergence. Used only when the error grew, so iterations whose
    error falls are untouched.
    """
    a = 1.0
    xt = xn
    while err > prev and a > min_step:
        a /= 2
        xt = x + a * (xn - x)
        err = float(relative_bone_error(xt, bones, lengths).max())
    return xt, err


def _solve_scene(scene, meshes, lengths, S, cfg, floor_height):
    """Solve a scene, group by independent group; returns x, iterations, error, per-step errors,
    solver name and the number of groups."""
    all_chars = [np.arange(scene.n_characters)]
    groups = character_groups(scene, meshes) if cfg.split_groups else all_chars
    x = np.empty_like(scene.positions)
    iters, err, step_errors, name = 0, 0.0, np.zeros(cfg.morph_steps), cfg.kind
    for group in groups:
        sub, joints, bones, sub_meshes = _subproblem(scene, meshes, group)
        gx, g_iters, g_err, g_steps, name = _space_time(
            sub, sub_meshes, lengths[bones], S[joints], cfg, floor_height
        )
        x[:, joints] = gx
        iters, err = max(iters, g_iters), max(err, g_err)
        step_errors = np.maximum(step_errors, g_steps)
    return x, iters, err, step_errors, name, len(groups)


def _frames(scene: Scene, start: int, stop: int) -> Scene:
    chars = [
        Character(c.name, Motion(c.motion.skeleton, c.motion.positions[start:stop], c.motion.fps))
        for c in scene.characters
    ]
    return make_scene(chars)


def _solve_window(scene, meshes, lengths, S, cfg, floor_height, start, stop, blas_threads):
    from mcmr.threads import fixed_blas_threads

    sub = _frames(scene, start, stop)
    sub_meshes = InteractionMeshes(meshes.kind, meshes.edges[start:stop], meshes.n_joints)
    # A joblib worker starts with its own BLAS thread count: use the caller's (mcmr.threads).
    with fixed_blas_threads(blas_threads):
        return _solve_scene(sub, sub_meshes, lengths, S, cfg, floor_height)


def _solve_windowed(scene, meshes, lengths, S, cfg, floor_height):
    """Overlapping windows solved independently (joblib), cross-faded, bones re-projected."""
    from mcmr.windowed import blend_windows, window_ranges

    from mcmr.threads import blas_state

    ranges = window_ranges(scene.n_frames, cfg.window, cfg.window_overlap)
    threads = max(1, blas_state()["blas_threads_actual"])
    args = [(scene, meshes, lengths, S, cfg, floor_height, s, e, threads) for s, e in ranges]
    if cfg.n_jobs == 1 or len(ranges) == 1:
        parts = [_solve_window(*a) for a in args]
    else:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=cfg.n_jobs)(delayed(_solve_window)(*a) for a in args)
    blended, mask = blend_windows(scene.n_frames, ranges, [p[0] for p in parts])
    x = set_bone_lengths(blended, scene.bones, lengths, scene.roots)
    extra = {
        "windows": len(ranges),
        "window_projection_shift_max": float(np.abs(x - blended).max()),
        "window_blended_frames": int(mask.sum()),
    }
    err = float(relative_bone_error(x, scene.bones, lengths).max())
    steps = np.max([p[3] for p in parts], axis=0)
    iters = max(p[1] for p in parts)
    return x, iters, err, steps, parts[0][4], max(p[5] for p in parts), extra


def retarget(
    scene: Scene,
    lengths: np.ndarray,
    method: Method,
    stiffness: np.ndarray | None = None,
    solver: SolverConfig | None = None,
    n_neighbors: int = 12,
    floor_height: float = FLOOR_HEIGHT,
    raise_on_failure: bool = True,
) -> RetargetResult:
    """Retarget ``scene`` to the target bone ``lengths`` (B,) with ``method``.

    Args:
        stiffness: (m, 3) per-joint, per-axis weights (ignored unless ``method.stiffness``).
        solver: solver settings (defaults: the paper's).
        n_neighbors: N of the distance-based mesh.
        raise_on_failure: raise :class:`ConvergenceError` when the tolerance is not reached
            (otherwise return the result with ``stats['converged'] = False``).

    Raises:
        SolverError: singular system or divergence. ConvergenceError: see above.
    """
    cfg = solver or SolverConfig()
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.shape != (len(scene.bones),) or not np.all(lengths > 0):
        raise ConfigError(
            f"target lengths must be {len(scene.bones)} positive values, got shape {lengths.shape}"
        )
    if method.is_baseline:
        return scmr_retarget(scene, lengths, floor_height)
    n, m = scene.n_frames, scene.n_joints
    V = scene.positions

    t0 = time.perf_counter()
    meshes, _ = build_meshes(V, method.mesh, n_neighbors)
    t_pre = time.perf_counter() - t0

    t0 = time.perf_counter()
    S = stiffness if (method.stiffness and stiffness is not None) else np.ones((m, 3))
    if S.shape != (m, 3):
        raise ConfigError(f"stiffness weights must be ({m}, 3), got {S.shape}")
    if cfg.window and n > cfg.window:
        x, iters, err, step_errors, name, n_groups, extra = _solve_windowed(
            scene, meshes, lengths, S, cfg, floor_height
        )
    else:
        x, iters, err, step_errors, name, n_groups = _solve_scene(
            scene, meshes, lengths, S, cfg, floor_height
        )
        extra = {}
    t_ret = time.perf_counter() - t0
    ok = err < cfg.tol
    stats = _base_stats(scene, t_pre, t_ret, iters, err, ok)
    stats.update(
        mean_connections=meshes.mean_connections,
        solver=name,
        morph_steps=cfg.morph_steps,
        independent_groups=n_groups,
        **extra,
        step_bone_err=[float(e) for e in step_errors],
    )
    if not ok and raise_on_failure:
        raise ConvergenceError(
            f"bone lengths did not converge: relative error {err:.3g} > tol {cfg.tol:g} after "
            f"{cfg.max_iter} iterations at the final step (raise solver.max_iter?)",
            stats,
        )
    return RetargetResult(x, stats, meshes)
