"""One scene's problem: its energy terms and constraints in lists, and the Hessian built once.

What a method switches on decides which terms and constraints are in the lists; the optimiser
(:mod:`mcmr.optimize.optimizer`) only iterates over them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mcmr.core.scene import Scene
from mcmr.energy.constraints import (
    CollisionConstraint,
    Constraint,
    ContactConstraint,
    FloorConstraint,
    LiftConstraint,
)
from mcmr.energy.operators import assemble
from mcmr.energy.structure import check_structure
from mcmr.energy.terms import (
    AccelerationTerm,
    AnchorTerm,
    InteractionTerm,
    LaplacianTerm,
    LegTerm,
    PinTerm,
    SlideTerm,
    StepContext,
    Term,
    plugin_term,
    slide_weights,
)
from mcmr.model.mesh import InteractionMeshes
from mcmr.model.methods import Method
from mcmr.model.targets import height_scales, root_targets
from mcmr.optimize.settings import SolverConfig


@dataclass
class SceneExtras:
    """Per-scene inputs of mcmr's own parts, sliced with the scene for groups and windows.

    Attributes:
        planted: (n, m) True where a stacked joint is a planted source foot (None: no contacts).
        radius: (B,) capsule radius of each bone at scale 1, metres (None: no collisions).
        contact_pairs: (K, 3) (frame, joint a, joint b) end effectors of different characters
            in contact in the source (None: no interaction term).
        legs: (L, 2) stacked (hip, ankle) of each knee (None: no leg term).
    """

    planted: np.ndarray | None = None
    radius: np.ndarray | None = None
    contact_pairs: np.ndarray | None = None
    legs: np.ndarray | None = None

    def select(self, frames: slice, joints: np.ndarray, bones: np.ndarray) -> SceneExtras:
        """The extras of frames ``frames`` (a slice) and stacked ``joints``/``bones``."""
        pairs = self.contact_pairs
        if pairs is not None:
            start = frames.start or 0
            stop = frames.stop if frames.stop is not None else pairs[:, 0].max(initial=0) + 1
            keep = (pairs[:, 0] >= start) & (pairs[:, 0] < stop)
            remap = -np.ones(int(max(joints.max(initial=0), pairs[:, 1:].max(initial=0))) + 1, int)
            remap[joints] = np.arange(len(joints))
            pairs = pairs[keep]
            pairs = np.stack([pairs[:, 0] - start, remap[pairs[:, 1]], remap[pairs[:, 2]]], 1)
            pairs = pairs[(pairs[:, 1] >= 0) & (pairs[:, 2] >= 0)]
        legs = self.legs
        if legs is not None:
            remap = -np.ones(int(max(joints.max(initial=0), legs.max(initial=0))) + 1, int)
            remap[joints] = np.arange(len(joints))
            legs = remap[legs].reshape(-1, 2)
            legs = legs[(legs >= 0).all(axis=1)]
        return SceneExtras(
            None if self.planted is None else self.planted[frames][:, joints],
            None if self.radius is None else self.radius[bones],
            pairs,
            legs,
        )


@dataclass
class Problem:
    """Terms, constraints and the fixed Hessian of one (connected) scene.

    Attributes:
        Q: (3mn, 3mn) sum of the terms' normal matrices (built once per run).
    """

    scene: Scene
    lengths: np.ndarray
    terms: list[Term]
    constraints: list[Constraint]
    Q: sp.csc_matrix
    floor_height: float
    curvature_after: int | None = None
    merit: bool = False

    def context(self, step: int, n_steps: int) -> StepContext:
        """Bone lengths, size factors and root targets of morph step ``step``."""
        sc = self.scene
        frac = step / n_steps
        final = height_scales(sc, self.lengths)
        scale = 1.0 + frac * (final - 1.0)
        l_s = sc.source_lengths + frac * (self.lengths - sc.source_lengths)
        roots = root_targets(sc, scale, self.floor_height)
        prev = 1.0 + (step - 1) / n_steps * (final - 1.0)
        return StepContext(step, n_steps, l_s, scale, roots, final, prev)

    def rhs(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        return sum(t.rhs(ctx, x) for t in self.terms)


def _interaction_on(method: Method, extras: SceneExtras) -> bool:
    pairs = extras.contact_pairs
    return bool(method.interaction_contacts and pairs is not None and len(pairs))


def _collisions_on(method: Method, extras: SceneExtras, n_characters: int) -> bool:
    return method.collisions and extras.radius is not None and n_characters > 1


def couples_characters(method: Method, extras: SceneExtras, n_characters: int) -> bool:
    """True if a part :func:`build_problem` switches on couples characters other than through
    the mesh (source contacts, collisions): such a scene is not split into groups. Decided
    from the switches, without building the problem."""
    interaction = _interaction_on(method, extras) and method.interaction_weight > 0
    return n_characters > 1 and (
        (interaction and InteractionTerm.couples_characters)
        or (_collisions_on(method, extras, n_characters) and CollisionConstraint.couples_characters)
    )


def build_problem(
    scene: Scene,
    meshes: InteractionMeshes,
    lengths: np.ndarray,
    S: np.ndarray,
    method: Method,
    cfg: SolverConfig,
    floor_height: float,
    extras: SceneExtras | None = None,
) -> Problem:
    """The terms and constraints ``method`` switches on, for ``scene`` with stiffness S (m, 3)."""
    extras = extras or SceneExtras()
    mode = method.laplacian if method.laplacian != "paper" else cfg.laplacian_target
    dt = 1.0 / scene.fps if cfg.acceleration_units == "per_second2" else None
    terms: list[Term] = [
        LaplacianTerm(scene, meshes, S, mode, method.cross_scale),
        AccelerationTerm(scene, cfg.w_acc, cfg.acceleration == "relative", dt),
        PinTerm(scene, cfg.pin_weight if method.pin_weight is None else method.pin_weight),
    ]
    constraints: list[Constraint] = []
    planted = extras.planted if method.contacts else None
    if planted is not None and planted.any():
        joints = np.flatnonzero(planted.any(axis=0))
        if method.slide_weight > 0:
            w = slide_weights(
                method.slide_weight, scene.character[joints], height_scales(scene, lengths)
            )
            terms.append(SlideTerm(scene, joints, planted[:, joints], w, floor_height))
        constraints.append(ContactConstraint(scene, planted, floor_height))
    if method.anchor_weight > 0 and scene.n_characters > 1:
        final = height_scales(scene, lengths)
        if np.isclose(final, 1.0).any():
            terms.append(AnchorTerm(scene, final, method.anchor_weight, *method.anchor_distance))
    if _interaction_on(method, extras) and method.interaction_weight > 0:
        terms.append(InteractionTerm(scene, extras.contact_pairs, method.interaction_weight))
    if method.leg_weight > 0 and extras.legs is not None and len(extras.legs):
        terms.append(LegTerm(scene, extras.legs, method.leg_weight))
    if method.floor:
        constraints.append(FloorConstraint(scene.n_frames, scene.n_joints, floor_height, planted))
    if method.lift:
        constraints.append(
            LiftConstraint(scene, floor_height, method.lift_margin, planted, method.lift_height)
        )
    if _collisions_on(method, extras, scene.n_characters):
        constraints.append(CollisionConstraint(scene, extras.radius, method.touch))
    for key, weight in method.terms.items():  # plug-in terms, one file each (mcmr.energy)
        if weight > 0:
            terms.append(plugin_term(key)(scene, float(weight)))
    for t in terms:  # what the linear solvers can take, refused here naming the term
        check_structure(t.name, t.structure, t.quad.A, scene.n_joints)
    Q, _ = assemble([t.quad for t in terms])
    return Problem(
        scene, np.asarray(lengths, float), terms, constraints, Q, floor_height,
        method.curvature_after, method.merit,
    )  # fmt: skip
