"""The public entry point: :func:`retarget` a scene with a method."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from mcmr.body.topology import tree_span
from mcmr.core.conventions import FLOOR_HEIGHT
from mcmr.core.errors import ConfigError, ConvergenceError
from mcmr.core.scene import Scene
from mcmr.energy.operators import relative_bone_error
from mcmr.model.footplants import FootContactSpec, source_contacts
from mcmr.model.mesh import build_meshes
from mcmr.model.methods import Method
from mcmr.optimize.baseline import base_stats, scmr_retarget
from mcmr.optimize.problem import ProblemInputs, SceneExtras
from mcmr.optimize.result import RetargetResult
from mcmr.optimize.settings import SolverConfig
from mcmr.optimize.strategies import solve_scene, solve_windowed

DECLARED_SLACK = 0.05
"""The declared contact pair is kept on the frames where it is within this (m) of its closest
approach in the source."""


def character_spans(scene: Scene) -> np.ndarray:
    """(C,) each character's span in the source: its longest joint-to-joint path (metres),
    about 1.25 standing heights (:func:`mcmr.body.topology.tree_span`)."""
    out = np.zeros(scene.n_characters)
    for c in range(scene.n_characters):
        sl = scene.joint_slice(c)
        parents = scene.parents[sl] - sl.start
        parents[parents < -1] = -1
        lengths = np.zeros(sl.stop - sl.start)
        own = scene.bone_character == c
        lengths[scene.bones[own, 0] - sl.start] = scene.source_lengths[own]
        out[c] = tree_span(parents, lengths)
    return out


def contact_pairs(
    scene: Scene,
    end_effectors: Sequence[str],
    threshold: float,
    declared: Sequence[str] | None = None,
) -> np.ndarray:
    """(K, 3) (frame, joint a, joint b), a < b: end effectors of different characters closer
    than ``threshold`` (m) in the source, and the ``declared`` pair (one joint name for each of
    the first two characters) on the frames within :data:`DECLARED_SLACK` of its closest
    approach, whatever that distance."""
    eff = np.flatnonzero(np.isin(np.asarray(scene.joint_names), list(end_effectors)))
    a, b = np.triu_indices(len(eff), 1)
    a, b = eff[a], eff[b]
    cross = scene.character[a] != scene.character[b]
    a, b = a[cross], b[cross]
    d = np.linalg.norm(scene.positions[:, a] - scene.positions[:, b], axis=-1)
    f, k = np.nonzero(d < threshold)
    out = [np.stack([f, a[k], b[k]], axis=1)]
    if declared and len(declared) >= 2 and scene.n_characters >= 2:
        ja, jb = (_joint_of(scene, c, name) for c, name in enumerate(declared[:2]))
        dd = np.linalg.norm(scene.positions[:, ja] - scene.positions[:, jb], axis=-1)
        near = np.flatnonzero(dd <= dd.min() + DECLARED_SLACK)
        lo, hi = min(ja, jb), max(ja, jb)
        out.append(np.stack([near, np.full(len(near), lo), np.full(len(near), hi)], axis=1))
    pairs = np.unique(np.concatenate(out).astype(np.int64), axis=0)
    return pairs.reshape(-1, 3)


def _joint_of(scene: Scene, c: int, name: str) -> int:
    sl = scene.joint_slice(c)
    hit = [j for j in range(sl.start, sl.stop) if scene.joint_names[j] == name]
    if not hit:
        raise ConfigError(
            f"sequence.contact: no joint {name!r} in character {scene.characters[c].name!r}"
        )
    return hit[0]


def scene_extras(
    scene: Scene,
    method: Method,
    foot_contact: FootContactSpec | None = None,
    capsule_radius: np.ndarray | None = None,
    end_effectors: Sequence[str] = (),
    contact_threshold: float | None = None,
    contact: Sequence[str] | None = None,
    knees: Sequence[str] = (),
) -> SceneExtras:
    """The planted source feet, capsule radii, source contacts and legs that ``method``'s parts
    need.

    ``contact_threshold``: metres (None: ``method.contact_distance`` times the characters'
    mean span); ``contact``: the declared pair (:func:`contact_pairs`); ``knees``: the knee
    joints' names (:func:`leg_joints`).

    Raises ConfigError when the method needs what the skeleton config does not give.
    """
    planted = None
    if method.contacts:
        names = list(foot_contact.joints) if foot_contact else []
        if not names:
            raise ConfigError(
                f"method {method.name!r} holds planted feet (method.contacts) but "
                f"skeleton.foot_contact.joints is empty: name the foot joints"
            )
        joints = np.flatnonzero(np.isin(np.asarray(scene.joint_names), names))
        missing = sorted(set(names) - {scene.joint_names[j] for j in joints})
        if missing:
            raise ConfigError(f"skeleton.foot_contact.joints: no joint {missing[0]!r} in the scene")
        planted = np.zeros((scene.n_frames, scene.n_joints), dtype=bool)
        planted[:, joints] = source_contacts(scene.positions, joints, scene.fps, foot_contact)
    if method.collisions and capsule_radius is None:
        raise ConfigError(
            f"method {method.name!r} keeps characters apart (method.collisions) but no capsule "
            f"radius is given for the bones (skeleton.bone_class and skeleton.capsule_radius)"
        )
    pairs = None
    if method.interaction_contacts:
        if not end_effectors:
            raise ConfigError(
                f"method {method.name!r} keeps contacts (method.interaction_contacts) but "
                f"skeleton.end_effectors is empty"
            )
        if contact_threshold is None:
            contact_threshold = method.contact_distance * float(character_spans(scene).mean())
        pairs = contact_pairs(scene, end_effectors, contact_threshold, contact)
    legs = None
    if method.leg_weight > 0:
        if not knees:
            raise ConfigError(
                f"method {method.name!r} holds the legs (method.leg_weight) but skeleton.knees "
                f"is empty"
            )
        legs = leg_joints(scene, knees)
    return SceneExtras(planted, capsule_radius if method.collisions else None, pairs, legs)


def leg_joints(scene: Scene, knees: Sequence[str]) -> np.ndarray:
    """(L, 2) stacked (hip, ankle) of every joint named in ``knees``: its parent and its one
    child. Raises ConfigError naming the knee when it is a root or has not exactly one child,
    and when no joint of the scene is named in ``knees``."""
    names = np.asarray(scene.joint_names)
    out = []
    for k in np.flatnonzero(np.isin(names, list(knees))):
        children = np.flatnonzero(scene.parents == k)
        if scene.parents[k] < 0 or len(children) != 1:
            who = scene.characters[scene.character[k]].name
            raise ConfigError(
                f"skeleton.knees: {str(names[k])!r} of character {who!r} must have a parent and "
                f"exactly one child (it has {len(children)} children)"
            )
        out.append((scene.parents[k], children[0]))
    if not out:
        raise ConfigError(f"skeleton.knees: no joint named {list(knees)[:4]} in the scene")
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def retarget(
    scene: Scene,
    lengths: np.ndarray,
    method: Method,
    stiffness: np.ndarray | None = None,
    solver: SolverConfig | None = None,
    n_neighbors: int = 12,
    floor_height: float = FLOOR_HEIGHT,
    raise_on_failure: bool = True,
    foot_contact: FootContactSpec | None = None,
    capsule_radius: np.ndarray | None = None,
    end_effectors: Sequence[str] = (),
    contact_threshold: float | None = None,
    contact: Sequence[str] | None = None,
    knees: Sequence[str] = (),
) -> RetargetResult:
    """Retarget ``scene`` to the target bone ``lengths`` (B,) with ``method``.

    Args:
        stiffness: (m, 3) per-joint, per-axis weights (ignored unless ``method.stiffness``).
        solver: solver settings (defaults: the paper's).
        n_neighbors: N of the distance-based mesh.
        raise_on_failure: raise :class:`ConvergenceError` when the tolerance is not reached
            (otherwise return the result with ``stats['converged'] = False``).
        foot_contact: which joints are feet and the planted thresholds (``method.contacts``).
        capsule_radius: (B,) bone capsule radii at scale 1, metres (``method.collisions``).
        end_effectors, contact_threshold, contact: joints whose source contacts between
            characters (closer than the threshold, m; None: ``method.contact_distance`` of the
            characters' span) are kept, and the declared pair ``contact`` near its closest
            approach (``method.interaction_contacts``; :func:`scene_extras`).
        knees: the knee joints whose legs ``method.leg_weight`` holds.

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
    extras = scene_extras(
        scene, method, foot_contact, capsule_radius, end_effectors, contact_threshold, contact,
        knees,
    )  # fmt: skip

    t0 = time.perf_counter()
    meshes, _ = build_meshes(scene.positions, method.mesh, n_neighbors)
    t_pre = time.perf_counter() - t0

    t0 = time.perf_counter()
    S = stiffness if (method.stiffness and stiffness is not None) else np.ones((m, 3))
    if S.shape != (m, 3):
        raise ConfigError(f"stiffness weights must be ({m}, 3), got {S.shape}")
    inputs = ProblemInputs(scene, meshes, lengths, S, method, cfg, floor_height, extras)
    if cfg.window and n > cfg.window:
        sol, extra = solve_windowed(inputs)
    else:
        sol, extra = solve_scene(inputs), {}
    t_ret = time.perf_counter() - t0
    ok = sol.converged(cfg.tol, cfg.kkt_tol)
    if extra:  # windows: blending re-projects the bones; stationarity is each window's
        ok = sol.bone_err < cfg.tol
    stats = base_stats(scene, t_pre, t_ret, sol.iterations, sol.bone_err, ok)
    stats.update(
        mean_connections=meshes.mean_connections,
        solver=sol.solver,
        linear_iterations=sol.linear_iterations,
        morph_steps=cfg.morph_steps,
        morph_steps_used=sol.morph_steps or cfg.morph_steps,
        independent_groups=sol.groups,
        kkt_residual=sol.kkt,
        kkt_residual_exact=sol.kkt_exact,
        constraint_violation=sol.violation,
        active_rows=sol.active_rows,
        planted_frames=int(extras.planted.sum()) if extras.planted is not None else 0,
        **extra,
        step_bone_err=[float(e) for e in sol.step_errors],
    )
    if not ok and raise_on_failure:
        used = sol.morph_steps or cfg.morph_steps
        refined = f" (with {used} morph steps, refined from {cfg.morph_steps})" if (
            used != cfg.morph_steps) else ""  # fmt: skip
        err = relative_bone_error(sol.x, scene.bones, lengths)
        f, b = np.unravel_index(int(np.argmax(err)), err.shape)
        child = scene.bones[b, 0]
        where = (
            f"worst bone {scene.joint_names[child]!r} of character "
            f"{scene.characters[scene.character[child]].name!r} at frame {f}"
        )
        raise ConvergenceError(
            f"the outer iteration did not converge after {cfg.max_iter} iterations at the final "
            f"step{refined}: relative bone error {sol.bone_err:.3g} (tol {cfg.tol:g}; {where}), "
            f"KKT residual {sol.kkt:.3g} (solver.kkt_tol {cfg.kkt_tol:g}), contact/floor/collision "
            f"violation {sol.violation:.3g} m"
            + (f"; {sol.diagnosis}" if sol.diagnosis else "")
            + " (raise solver.max_iter? contradictory contacts?)",
            stats,
        )
    return RetargetResult(sol.x, stats, meshes)
