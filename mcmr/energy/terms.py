"""Energy terms of the space-time problem: each a weighted least-squares term with a fixed
operator and weights and a target that may change per morph step.

A term is ``1/2 (A x - t)^T diag(w) (A x - t)``; the optimiser sums their normal matrices once
(the Hessian Q) and their right-hand sides ``A^T W t`` per step, never naming a term. Each term
says whether it couples characters other than through the interaction mesh's edges (which the
group split reads itself), so that splitting a scene into independent groups stays exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mcmr.core.conventions import UP_AXIS
from mcmr.core.scene import Scene
from mcmr.energy.operators import (
    QuadraticTerm,
    flat_index,
    joint_selector,
    laplacian_operator,
    second_difference_operator,
)
from mcmr.energy.structure import TermStructure
from mcmr.model.mesh import InteractionMeshes, laplacian_weights

PLUGIN_TERMS: dict[str, type[Term]] = {}
"""Energy terms a method switches on by name (``method.terms: {name: weight}``), each built as
``cls(scene, weight)``; filled by :func:`register_term` in the modules of :mod:`mcmr.energy`."""


def registrar(registry: dict, what: str):
    """A class decorator factory filling ``registry`` (``what``: for the error on a key
    registered twice)."""

    def register(key: str):
        def add(cls: type) -> type:
            if registry.get(key, cls) is not cls:
                raise ValueError(f"{what} {key!r} is registered twice")
            registry[key] = cls
            return cls

        return add

    return register


register_term = registrar(PLUGIN_TERMS, "energy term")
"""Class decorator: ``@register_term(key)``, the term ``method.terms.<key>`` switches on (one
file per term)."""


def import_plugins() -> None:
    """Import every module of :mod:`mcmr.energy`, so that a plug-in term's or constraint's own
    file is all that registers it."""
    import importlib
    import pkgutil

    import mcmr.energy as package

    for info in pkgutil.iter_modules(package.__path__):
        importlib.import_module(f"{package.__name__}.{info.name}")


def plugin_term(key: str) -> type[Term]:
    """The term class registered as ``key`` (:func:`import_plugins` first). ConfigError for an
    unknown key."""
    return registered(PLUGIN_TERMS, key, "method.terms", "energy term")


def registered(registry: dict, key: str, config_key: str, what: str) -> type:
    """``registry[key]``, the plug-in modules imported first; a ConfigError naming
    ``config_key`` and the registered keys for an unknown one."""
    if key not in registry:
        import_plugins()
    if key not in registry:
        from mcmr.core.errors import ConfigError

        raise ConfigError(f"{config_key}: no {what} {key!r}; registered: {sorted(registry)}")
    return registry[key]


@dataclass(frozen=True)
class StepContext:
    """What a morph step asks for.

    Attributes:
        step: 1..n_steps; frac = step / n_steps.
        lengths: (B,) bone lengths of this step, metres.
        scale: (C,) each character's size factor at this step (1 at the source).
        roots: (n, C, 3) root targets of this step (height scaled about the floor).
        final_scale: (C,) each character's size factor at the last step.
        prev_scale: (C,) each character's size factor at the previous step (1 before the
            first).
    """

    step: int
    n_steps: int
    lengths: np.ndarray
    scale: np.ndarray
    roots: np.ndarray
    final_scale: np.ndarray
    prev_scale: np.ndarray | None = None

    @property
    def frac(self) -> float:
        return self.step / self.n_steps

    @property
    def last(self) -> bool:
        return self.step == self.n_steps


class Term:
    """An energy term: fixed ``quad`` (operator, weights) and a per-step target, and what its
    operator couples (``structure``, checked when the term is added to a problem)."""

    name: str = "term"
    couples_characters: bool = False
    structure: TermStructure = TermStructure()
    quad: QuadraticTerm

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        """The target at morph step ``ctx`` given the previous step's result ``x`` (n, m, 3)."""
        return self.quad.target

    def rhs(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        return self.quad.A.T @ (self.quad.w * self.target(ctx, x))


class LaplacianTerm(Term):
    """Stiffness-weighted Laplacian deformation on the interaction meshes.

    Targets (``mode``), all with the weights of the source's meshes:

    - 'source': the source's Laplacian coordinates (the paper's Eq. 3).
    - 'previous_step': measured on the previous morph step's result (mcmr's default for the
      paper's methods; docs/method.md).
    - 'scaled': the source's, with each edge inside character c scaled by c's size factor at
      the step, and edges between characters by ``cross`` ('one': unscaled; 'mean': the mean
      of the two factors).
    - 'scaled_previous': the previous step's result, each edge scaled by the growth of its
      character(s) since that step (the same ``cross`` rule on the ratios): as consistent
      with the bones as 'scaled', and as gradual as 'previous_step'.
    """

    name = "laplacian"
    couples_characters = False  # only through the mesh edges: the group split reads those

    def __init__(
        self, scene: Scene, meshes: InteractionMeshes, S: np.ndarray, mode: str, cross: str
    ) -> None:
        n, m = scene.n_frames, scene.n_joints
        V = scene.positions
        self.L = laplacian_operator(meshes, V)
        self.source_target = self.L @ V.ravel()
        self.quad = QuadraticTerm("laplacian", self.L, np.tile(S.ravel(), n), self.source_target)
        self.source = V
        self.mode, self.cross = mode, cross
        self.n_characters = scene.n_characters
        if mode in ("scaled", "scaled_previous"):
            fr = np.concatenate([np.full(len(e), i) for i, e in enumerate(meshes.edges)])
            e = np.concatenate(meshes.edges)
            w = np.concatenate([laplacian_weights(V[i], ed) for i, ed in enumerate(meshes.edges)])
            # One weighted edge-difference operator per (character, character) class of edges:
            # a step's target is their sum, each times its class's factor.
            j, k = fr * m + e[:, 0], fr * m + e[:, 1]  # row j: w (x_j - x_k)
            cj, ck = scene.character[e[:, 0]], scene.character[e[:, 1]]
            self._classes = []
            for a, b in sorted(set(zip(cj.tolist(), ck.tolist(), strict=True))):
                on = (cj == a) & (ck == b)
                D = sp.csr_matrix(
                    (np.r_[w[on], -w[on]], (np.r_[j[on], j[on]], np.r_[j[on], k[on]])),
                    shape=(n * m, n * m),
                )
                self._classes.append((a, b, D))

    def _class_factor(self, a: int, b: int, factor: np.ndarray) -> float:
        if a == b:
            return float(factor[a])
        return 1.0 if self.cross == "one" else 0.5 * float(factor[a] + factor[b])

    def scaled_target(self, X: np.ndarray, factor: np.ndarray) -> np.ndarray:
        """Laplacian coordinates of positions X (n, m, 3) with edges scaled by ``factor`` (C,)."""
        X2 = X.reshape(-1, 3)
        out = sum(self._class_factor(a, b, factor) * (D @ X2) for a, b, D in self._classes)
        return np.asarray(out).ravel()

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        if self.mode == "scaled":
            return self.scaled_target(self.source, ctx.scale)
        if self.mode == "scaled_previous":
            prev = ctx.prev_scale
            if prev is None:  # a context built by hand
                prev = 1.0 + (ctx.step - 1) / ctx.n_steps * (ctx.final_scale - 1.0)
            base = self.source if ctx.step == 1 else x
            return self.scaled_target(base, ctx.scale / prev)
        if self.mode == "previous_step" and ctx.step > 1:
            return self.L @ x.ravel()
        return self.source_target


class AccelerationTerm(Term):
    """Second differences of every joint: absolute (target 0) or relative to the source's."""

    name = "acceleration"
    structure = TermStructure(frame_offset=2)  # x[i-1] - 2 x[i] + x[i+1]

    def __init__(self, scene: Scene, w_acc: float, relative: bool, dt: float | None) -> None:
        n, m = scene.n_frames, scene.n_joints
        D = second_difference_operator(n, m, dt)
        t = D @ scene.positions.ravel() if relative else np.zeros(D.shape[0])
        self.quad = QuadraticTerm("acceleration", D, np.full(D.shape[0], w_acc), t)


class PinTerm(Term):
    """Soft pull of every root toward its height-scaled source trajectory (the step's)."""

    name = "pin"

    def __init__(self, scene: Scene, weight: float) -> None:
        P = joint_selector(scene.roots, scene.n_frames, scene.n_joints)
        self.quad = QuadraticTerm(
            "pin", P, np.full(P.shape[0], weight), P @ scene.positions.ravel()
        )

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        return ctx.roots.ravel()


def planted_height(src_h: np.ndarray, char: np.ndarray, floor: float, scale: np.ndarray):
    """Height of planted foot joints at a morph step (metres): the source's height ``src_h``,
    scaled about the floor with each joint's character ``char`` (``scale[char]``), never
    below the floor."""
    return np.maximum(floor + scale[char] * (src_h - floor), floor)


def slide_weights(weight: float, char: np.ndarray, final_scale: np.ndarray) -> np.ndarray:
    """(J,) slide weight of each foot joint (``char``: its character): ``weight`` for a
    character at least its source's size, ``weight / s^2`` for one of size factor s < 1. The
    term is in metres, and a slide that is nothing on a giant is a stride on a character a
    quarter of the size: the test scales the source's slide with the character (salsa with A
    at 0.25x: A's feet slide 0.088 m in a stance with one weight, 0.009 m with this)."""
    s = np.asarray(final_scale, dtype=np.float64)[char]
    return weight * np.maximum(1.0, 1.0 / s**2)


class SlideTerm(Term):
    """Planted feet do not slide: frame-to-frame motion of a foot joint within a stance
    (consecutive planted frames). Horizontal target 0; vertical target the change of the
    planted height the contact constraint holds at both frames, so the vertical part is zero
    on the feasible set and changes no solution. It is there so that every axis block of Q is
    the same (the schur solver then factors one matrix for the three axes: docs/performance.md).
    Couples frames one apart, joint by joint and axis by axis (diagonal blocks), as the banded
    solver needs.

    ``w``: the weight, or (J,) one per foot joint (:func:`slide_weights`)."""

    name = "slide"
    structure = TermStructure(frame_offset=1)  # frame-to-frame motion of a foot

    def __init__(
        self, scene: Scene, joints: np.ndarray, planted: np.ndarray, w: float, floor: float
    ) -> None:
        m = scene.n_joints
        both = planted[:-1] & planted[1:]  # (n-1, J): frames i and i+1 of one stance
        f, j = np.nonzero(both)
        k = np.arange(len(f))
        rows, cols, vals = [], [], []
        for a in range(3):
            rows += [a * len(f) + k] * 2
            cols += [flat_index(f + 1, joints[j], a, m), flat_index(f, joints[j], a, m)]
            vals += [np.ones(len(f)), -np.ones(len(f))]
        A = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(3 * len(f), 3 * m * scene.n_frames),
        )
        wj = np.broadcast_to(np.asarray(w, dtype=np.float64), (len(joints),))[j]
        self.quad = QuadraticTerm("slide", A, np.tile(wj, 3), np.zeros(3 * len(f)))
        self._f, self._j, self._floor = f, j, floor
        self._src_h = scene.positions[:, joints, UP_AXIS]  # (n, J)
        self._char = scene.character[joints]

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        h = planted_height(self._src_h, self._char, self._floor, ctx.scale)
        t = np.zeros(self.quad.A.shape[0])
        n_pairs = len(self._f)
        t[UP_AXIS * n_pairs : (UP_AXIS + 1) * n_pairs] = (
            h[self._f + 1, self._j] - h[self._f, self._j]
        )
        return t


class InteractionTerm(Term):
    """End effectors of different characters in contact in the source (closer than the
    contact threshold) keep their source offset: ``x_a - x_b -> v_a - v_b`` per axis, on
    those frames. Within one frame, axis by axis: the banded structure is kept."""

    name = "interaction"
    couples_characters = True

    def __init__(self, scene: Scene, pairs: np.ndarray, w: float) -> None:
        n, m = scene.n_frames, scene.n_joints
        f, a, b = pairs[:, 0], pairs[:, 1], pairs[:, 2]
        K = len(f)
        rows = np.arange(3 * K)
        fa = np.repeat(f, 3)
        ax = np.tile(np.arange(3), K)
        ca = flat_index(fa, np.repeat(a, 3), ax, m)
        cb = flat_index(fa, np.repeat(b, 3), ax, m)
        A = sp.csr_matrix(
            (np.r_[np.ones(3 * K), -np.ones(3 * K)], (np.r_[rows, rows], np.r_[ca, cb])),
            shape=(3 * K, 3 * m * n),
        )
        V = scene.positions
        t = (V[f, a] - V[f, b]).ravel()
        self.quad = QuadraticTerm("interaction", A, np.full(3 * K, w), t)


class AnchorTerm(Term):
    """An unscaled character away from every other character stays its source: joint by joint
    ``1/2 w(f) |x_j - v_j|^2`` for the joints of every character whose size factor is 1, with
    ``w(f) = weight * clip((d(f) - near) / (far - near), 0, 1)``, d(f) the source distance from
    the character's joints to the nearest joint of another character at frame f: no pull where
    they interact, the full pull where they are ``far`` apart. Diagonal (within a frame, one
    joint, every axis alike): the linear solvers' structure is kept."""

    name = "anchor"

    def __init__(
        self, scene: Scene, final_scale: np.ndarray, weight: float, near: float, far: float
    ) -> None:
        n, m = scene.n_frames, scene.n_joints
        V = scene.positions
        w = np.zeros((n, m))
        for c in np.flatnonzero(np.isclose(final_scale, 1.0)):
            own = scene.character == c
            if own.all():
                continue
            a, b = V[:, own], V[:, ~own]
            d = np.sqrt(((a[:, :, None] - b[:, None]) ** 2).sum(-1)).min(axis=(1, 2))  # (n,)
            ramp = np.clip((d - near) / max(far - near, 1e-9), 0.0, 1.0)
            w[:, own] = weight * ramp[:, None]
        on = np.flatnonzero(np.repeat(w.ravel(), 3) > 0)
        A = sp.csr_matrix((np.ones(len(on)), (np.arange(len(on)), on)), shape=(len(on), 3 * m * n))
        self.quad = QuadraticTerm("anchor", A, np.repeat(w.ravel(), 3)[on], V.ravel()[on])


class LegTerm(Term):
    """A character does not squat: each leg's hip-to-ankle distance, which with hard bone
    lengths fixes its knee flexion, stays the source's scaled with the character. Rows
    ``x_ankle - x_hip -> s_c L_src u`` per leg and frame, every axis, with ``L_src`` the
    source's hip-to-ankle distance on that frame and ``u`` the leg's direction in the previous
    morph step's result: the operator is fixed (Q is built once), the length is held and the
    direction follows the solve one step behind (docs/method.md, part 14). Within one frame,
    axis by axis, the same on every axis: both linear solvers keep their structure.

    ``legs``: (L, 2) stacked (hip, ankle) joints, the knee's parent and its child.
    """

    name = "legs"

    def __init__(self, scene: Scene, legs: np.ndarray, w: float) -> None:
        n, m = scene.n_frames, scene.n_joints
        hip, ankle = legs[:, 0], legs[:, 1]
        L = len(legs)
        f = np.repeat(np.arange(n), 3 * L)
        ax = np.tile(np.arange(3), n * L)
        h = np.tile(np.repeat(hip, 3), n)
        a = np.tile(np.repeat(ankle, 3), n)
        rows = np.arange(len(f))
        A = sp.csr_matrix(
            (
                np.r_[np.ones(len(f)), -np.ones(len(f))],
                (np.r_[rows, rows], np.r_[flat_index(f, a, ax, m), flat_index(f, h, ax, m)]),
            ),
            shape=(len(f), 3 * m * n),
        )
        P = scene.positions
        self._hip, self._ankle = hip, ankle
        self._length = np.linalg.norm(P[:, ankle] - P[:, hip], axis=-1)  # (n, L)
        self._char = scene.character[hip]
        self.quad = QuadraticTerm("legs", A, np.full(len(f), float(w)), A @ P.ravel())

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        d = x[:, self._ankle] - x[:, self._hip]  # (n, L, 3)
        norm = np.linalg.norm(d, axis=-1, keepdims=True)
        u = d / np.maximum(norm, 1e-12)
        return (u * (self._length * ctx.scale[self._char])[..., None]).ravel()
