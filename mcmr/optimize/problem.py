"""One scene's problem: its energy terms and constraints in lists, and the Hessian built once.

What a method switches on decides which terms and constraints are in the lists; the optimiser
(:mod:`mcmr.optimize.optimizer`) only iterates over them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from mcmr.core.scene import Scene
from mcmr.energy.constraints import (
    CollisionConstraint,
    Constraint,
    ContactConstraint,
    FloorConstraint,
    LiftConstraint,
    plugin_constraint,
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
from mcmr.optimize.groups import frame_range, subproblem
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
            remap = _new_index(joints, pairs[:, 1:])
            pairs = pairs[keep]
            pairs = np.stack([pairs[:, 0] - start, remap[pairs[:, 1]], remap[pairs[:, 2]]], 1)
            pairs = pairs[(pairs[:, 1] >= 0) & (pairs[:, 2] >= 0)]
        legs = self.legs
        if legs is not None:
            legs = _new_index(joints, legs)[legs].reshape(-1, 2)
            legs = legs[(legs >= 0).all(axis=1)]
        return SceneExtras(
            None if self.planted is None else self.planted[frames][:, joints],
            None if self.radius is None else self.radius[bones],
            pairs,
            legs,
        )


def _new_index(joints: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Old stacked joint index -> its index among the kept ``joints`` (-1: dropped), for every
    index up to the largest in ``joints`` or ``used``."""
    remap = -np.ones(int(max(joints.max(initial=0), used.max(initial=0))) + 1, int)
    remap[joints] = np.arange(len(joints))
    return remap


@dataclass(frozen=True)
class ProblemInputs:
    """Everything one retargeting problem is built from, sliced as one for groups of
    characters and temporal windows (:meth:`select`).

    Attributes:
        scene: the source scene. meshes: its interaction meshes (one per frame).
        lengths: (B,) target bone lengths, metres. S: (m, 3) stiffness weights.
        method, cfg: the method and the solver settings. floor_height: metres.
        extras: per-scene inputs of mcmr's own parts (:class:`SceneExtras`).
    """

    scene: Scene
    meshes: InteractionMeshes
    lengths: np.ndarray
    S: np.ndarray
    method: Method
    cfg: SolverConfig
    floor_height: float
    extras: SceneExtras = field(default_factory=SceneExtras)

    def select(
        self, frames: slice = slice(None), characters: np.ndarray | None = None
    ) -> tuple[ProblemInputs, np.ndarray]:
        """The inputs of frames ``frames`` (a slice) and of the characters ``characters``
        (indices; None: all), and the stacked joint indices they keep."""
        scene, meshes, lengths, S, extras = (
            self.scene,
            self.meshes,
            self.lengths,
            self.S,
            self.extras,
        )
        joints = np.arange(scene.n_joints)
        if frames != slice(None):
            start, stop, _ = frames.indices(scene.n_frames)
            scene = frame_range(scene, start, stop)
            meshes = InteractionMeshes(meshes.kind, meshes.edges[frames], meshes.n_joints)
            extras = extras.select(frames, joints, slice(None))
        if characters is not None:
            scene, joints, bones, meshes = subproblem(scene, meshes, characters)
            lengths, S = lengths[bones], S[joints]
            extras = extras.select(slice(None), joints, bones)
        return (
            dataclasses.replace(
                self, scene=scene, meshes=meshes, lengths=lengths, S=S, extras=extras
            ),
            joints,
        )

    def build(self) -> Problem:
        """The problem's terms, constraints and Hessian (:func:`build_problem`)."""
        return build_problem(self)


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
    plugins = [plugin_term(k) for k, w in method.terms.items() if w > 0]
    plugins += [plugin_constraint(k) for k in method.constraints]
    return n_characters > 1 and (
        (interaction and InteractionTerm.couples_characters)
        or (_collisions_on(method, extras, n_characters) and CollisionConstraint.couples_characters)
        or any(cls.couples_characters for cls in plugins)
    )


def _laplacian(p: ProblemInputs) -> Term:
    mode = p.method.laplacian if p.method.laplacian != "paper" else p.cfg.laplacian_target
    return LaplacianTerm(p.scene, p.meshes, p.S, mode, p.method.cross_scale)


def _acceleration(p: ProblemInputs) -> Term:
    dt = 1.0 / p.scene.fps if p.cfg.acceleration_units == "per_second2" else None
    return AccelerationTerm(p.scene, p.cfg.w_acc, p.cfg.acceleration == "relative", dt)


def _pin(p: ProblemInputs) -> Term:
    weight = p.cfg.pin_weight if p.method.pin_weight is None else p.method.pin_weight
    return PinTerm(p.scene, weight)


def _planted(p: ProblemInputs) -> np.ndarray | None:
    planted = p.extras.planted if p.method.contacts else None
    return planted if planted is not None and planted.any() else None


def _slide(p: ProblemInputs) -> Term | None:
    planted = _planted(p)
    if planted is None or p.method.slide_weight <= 0:
        return None
    joints = np.flatnonzero(planted.any(axis=0))
    final = height_scales(p.scene, p.lengths)
    w = slide_weights(p.method.slide_weight, p.scene.character[joints], final)
    return SlideTerm(p.scene, joints, planted[:, joints], w, p.floor_height)


def _anchor(p: ProblemInputs) -> Term | None:
    if p.method.anchor_weight <= 0 or p.scene.n_characters < 2:
        return None
    final = height_scales(p.scene, p.lengths)
    if not np.isclose(final, 1.0).any():
        return None
    return AnchorTerm(p.scene, final, p.method.anchor_weight, *p.method.anchor_distance)


def _interaction(p: ProblemInputs) -> Term | None:
    if not (_interaction_on(p.method, p.extras) and p.method.interaction_weight > 0):
        return None
    return InteractionTerm(p.scene, p.extras.contact_pairs, p.method.interaction_weight)


def _legs(p: ProblemInputs) -> Term | None:
    legs = p.extras.legs
    if p.method.leg_weight <= 0 or legs is None or not len(legs):
        return None
    return LegTerm(p.scene, legs, p.method.leg_weight)


def _contacts(p: ProblemInputs) -> Constraint | None:
    planted = _planted(p)
    return None if planted is None else ContactConstraint(p.scene, planted, p.floor_height)


def _floor(p: ProblemInputs) -> Constraint | None:
    if not p.method.floor:
        return None
    sc = p.scene
    return FloorConstraint(sc.n_frames, sc.n_joints, p.floor_height, _planted(p))


def _lift(p: ProblemInputs) -> Constraint | None:
    if not p.method.lift:
        return None
    m = p.method
    return LiftConstraint(p.scene, p.floor_height, m.lift_margin, _planted(p), m.lift_height)


def _collisions(p: ProblemInputs) -> Constraint | None:
    if not _collisions_on(p.method, p.extras, p.scene.n_characters):
        return None
    return CollisionConstraint(p.scene, p.extras.radius, p.method.touch)


def _plugins(p: ProblemInputs) -> list[Term]:
    """The plug-in terms a method names (``method.terms``; one file each in mcmr.energy)."""
    return [plugin_term(k)(p.scene, float(w)) for k, w in p.method.terms.items() if w > 0]


def _plugin_constraints(p: ProblemInputs) -> list[Constraint]:
    """The plug-in constraints a method names (``method.constraints``; one file each)."""
    return [plugin_constraint(k)(p.scene, float(v)) for k, v in p.method.constraints.items()]


BUILT_IN_TERMS: tuple[Callable[[ProblemInputs], Term | None], ...] = (
    _laplacian, _acceleration, _pin, _slide, _anchor, _interaction, _legs,
)  # fmt: skip
"""The built-in energy terms, each a function of the problem's inputs that returns the term or
None where the method (or the scene) does not switch it on. The order is the order in which
the Hessian is summed (kept, so that results stay bit-identical); plug-in terms follow."""

BUILT_IN_CONSTRAINTS: tuple[Callable[[ProblemInputs], Constraint | None], ...] = (
    _contacts, _floor, _lift, _collisions,
)  # fmt: skip
"""The built-in hard constraints, as :data:`BUILT_IN_TERMS`."""


def build_problem(inputs: ProblemInputs) -> Problem:
    """The terms and constraints ``inputs.method`` switches on, in lists the optimiser never
    names one by one, and the Hessian summed once."""
    built = [make(inputs) for make in BUILT_IN_TERMS]
    terms: list[Term] = [t for t in built if t is not None] + _plugins(inputs)
    constraints = [c for c in (make(inputs) for make in BUILT_IN_CONSTRAINTS) if c is not None]
    constraints += _plugin_constraints(inputs)
    for t in terms:  # what the linear solvers can take, refused here naming the term
        check_structure(t.name, t.structure, t.quad.A, inputs.scene.n_joints)
    Q, _ = assemble([t.quad for t in terms])
    m = inputs.method
    return Problem(
        inputs.scene, np.asarray(inputs.lengths, float), terms, constraints, Q,
        inputs.floor_height, m.curvature_after, m.merit,
    )  # fmt: skip
