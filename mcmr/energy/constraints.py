"""Hard per-frame constraints beside the bone lengths: planted feet (equalities), the floor and
non-penetration between characters (inequalities, by an active set inside the outer loop).

Each constraint gives, at the current iterate, rows ``a . x_i = r`` over one frame's unknowns
(:class:`RowBlock`); the optimiser stacks every constraint's rows into the solver's per-frame
null space and hands each constraint the multipliers of its own rows back. Sign convention:
``Q x - c + A^T lam = 0``; a row written as ``a . x >= r`` that holds the solution (the energy
would cross it) has ``lam < 0``; one with ``lam > 0`` is released.

A constraint is fixed once built; what changes during a solve, an inequality's active set, is
an :class:`ActiveSet` the optimiser asks for (:meth:`Constraint.new_state`) and hands back to
``rows``, ``release`` and ``describe``: a solve that starts again (the ``auto`` solver's
fallback) starts from new states, and measuring at an iterate changes nothing. A new
inequality (an :class:`Inequality`) says which candidates it has, which of them the iterate
violates and the rows of the active ones; the bookkeeping (activation, release by the
multipliers' sign, merged rows) is the base class's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mcmr.body.geometry import segment_closest
from mcmr.core.conventions import UP_AXIS
from mcmr.core.scene import Scene
from mcmr.energy.operators import FrameRows
from mcmr.energy.terms import StepContext, planted_height, registered, registrar

PLUGIN_CONSTRAINTS: dict[str, type[Constraint]] = {}
"""Hard constraints a method switches on by name (``method.constraints: {name: value}``), each
built as ``cls(scene, value)``; filled by :func:`register_constraint` in the modules of
:mod:`mcmr.energy` (worked example: :mod:`mcmr.energy.ceiling`)."""


register_constraint = registrar(PLUGIN_CONSTRAINTS, "constraint")
"""Class decorator: ``@register_constraint(key)``, the constraint ``method.constraints.<key>``
switches on (one file per constraint)."""


def plugin_constraint(key: str) -> type[Constraint]:
    """The constraint class registered as ``key``. ConfigError for an unknown key."""
    return registered(PLUGIN_CONSTRAINTS, key, "method.constraints", "constraint")


RELEASE_EPS = 1e-9
"""A multiplier above this releases an inequality row (it pushes the solution into it)."""
MAX_RELEASES = 2
"""Where the optimiser counts releases (:attr:`ActiveSet.released`), a candidate released this
often is held from then on: the linearised rows of two bodies pressed together (a giant's
planted foot on its lying partner's toes) otherwise come and go every linearisation, and the
final step cycles without converging."""

PARALLEL_COS = 0.999
"""Rows of one frame closer than this in direction (cosine) count as one constraint."""


def _distinct_rows(frames: np.ndarray, A: np.ndarray, rhs: np.ndarray):
    """Per frame, the rows to keep (most demanding first) among nearly parallel ones, and for
    every row the index (into the kept rows) of the row that stands for it."""
    unit = A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
    order = np.lexsort((-rhs, frames))
    keep: list[int] = []
    owner = np.empty(len(frames), dtype=np.int64)
    start = 0
    for i in order:
        if keep and frames[keep[-1]] != frames[i]:
            start = len(keep)
        hit = -1
        for q in range(start, len(keep)):
            if unit[keep[q]] @ unit[i] > PARALLEL_COS:
                hit = q
                break
        if hit < 0:
            keep.append(int(i))
            hit = len(keep) - 1
        owner[i] = hit
    return np.asarray(keep, dtype=np.int64), owner


@dataclass
class RowBlock:
    """Rows of one constraint: ``A[r] . x_{frames[r]} = rhs[r]`` (A over one frame, (R, 3m))."""

    frames: np.ndarray
    A: np.ndarray
    rhs: np.ndarray

    @staticmethod
    def empty(m: int) -> RowBlock:
        return RowBlock(np.zeros(0, dtype=np.int64), np.zeros((0, 3 * m)), np.zeros(0))


def stack_rows(n: int, m: int, blocks: list[RowBlock]) -> tuple[FrameRows, list[tuple]]:
    """All blocks as one :class:`FrameRows`, and each block's (frame, slot) of its rows."""
    frames = np.concatenate([b.frames for b in blocks]) if blocks else np.zeros(0, np.int64)
    count = np.bincount(frames, minlength=n).astype(np.int64)
    E = int(count.max()) if len(frames) else 0
    A, r = np.zeros((n, E, 3 * m)), np.zeros((n, E))
    order = np.argsort(frames, kind="stable")
    slot = np.empty(len(frames), dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    slot[order] = np.arange(len(frames)) - start[frames[order]]
    rows = np.concatenate([b.A for b in blocks]) if blocks else np.zeros((0, 3 * m))
    rhs = np.concatenate([b.rhs for b in blocks]) if blocks else np.zeros(0)
    A[frames, slot], r[frames, slot] = rows, rhs
    where, k = [], 0
    for b in blocks:
        where.append((frames[k : k + len(b.frames)], slot[k : k + len(b.frames)]))
        k += len(b.frames)
    return FrameRows(A, r, count), where


@dataclass
class ActiveSet:
    """An inequality's state in one solve.

    Attributes:
        on: bool array over the constraint's candidates: the rows it holds.
        last: index arrays (into ``on``) of the candidates of the rows last handed out.
        owner: for each of those candidates, the row (of the rows handed out) standing for it
            where nearly parallel rows were merged (None: one row each).
        released: how often each candidate has been released since the optimiser started
            counting (None: not counting); one released :data:`MAX_RELEASES` times is held
            from then on, whatever its multiplier (anti-cycling, ``solver.hold_after``).
        frozen: where a constraint re-linearises its rows (collisions), each candidate's row
            (over the frame's unknowns) and right-hand side as first handed out after
            :meth:`Inequality.hold`, renewed at an iterate where the pair's capsules overlap by
            more than the tolerance, by flat candidate index (None: rows re-linearised).
    """

    on: np.ndarray
    last: tuple[np.ndarray, ...] = ()
    owner: np.ndarray | None = None
    released: np.ndarray | None = None
    frozen: dict[int, tuple[np.ndarray, float]] | None = None


class Constraint:
    """Rows at the current iterate; ``release`` takes their multipliers (inequalities).

    ``tolerance``: the violation (m) the final step accepts."""

    name = "constraint"
    couples_characters = False
    tolerance = 1e-4

    def new_state(self) -> ActiveSet | None:
        """The state a solve starts from (None: an equality has none)."""
        return None

    def rows(self, x: np.ndarray, ctx: StepContext, state: ActiveSet | None) -> RowBlock:
        raise NotImplementedError

    def release(self, lam: np.ndarray, state: ActiveSet | None) -> None:
        """Multipliers of the rows last returned by :meth:`rows` (same order)."""

    def violation(self, x: np.ndarray, ctx: StepContext) -> float:
        """Largest violation at ``x`` (n, m, 3), metres (0 if satisfied)."""
        raise NotImplementedError

    def frame_violation(self, x: np.ndarray, ctx: StepContext) -> np.ndarray:
        """(n,) largest violation per frame, metres."""
        return np.zeros(x.shape[0])

    def describe(
        self, frame: int, scene: Scene, ctx: StepContext, state: ActiveSet | None
    ) -> list[str]:
        """This constraint's rows at ``frame``, in words (for an error that says what holds a
        frame that does not converge)."""
        return []

    def hold(self, state: ActiveSet) -> None:
        """From now on (a long final step, ``solver.hold_after``) keep the rows steady; nothing
        to do for a constraint without an active set of its own."""


class Inequality(Constraint):
    """An inequality by an active set over a fixed array of candidates (shape ``shape``): a
    candidate the iterate violates becomes active and stays active until its row's multiplier
    releases it (``sign`` +1: a row ``a . x >= r``, released by ``lam > 0``; -1: ``a . x <=
    r``, released by ``lam < 0``)."""

    sign = 1.0
    shape: tuple[int, ...] = (0,)

    def new_state(self) -> ActiveSet:
        empty = tuple(np.zeros(0, np.int64) for _ in self.shape)
        return ActiveSet(np.zeros(self.shape, dtype=bool), empty)

    def hand_out(self, state: ActiveSet, last: tuple[np.ndarray, ...], block: RowBlock,
                 owner: np.ndarray | None = None) -> RowBlock:  # fmt: skip
        """Record that ``block``'s rows are those of candidates ``last`` and return it."""
        state.last, state.owner = last, owner
        return block

    def hold(self, state: ActiveSet) -> None:
        """From now on (a long final step, ``solver.hold_after``), count releases: a row
        released :data:`MAX_RELEASES` times stays held (a second call keeps the counts)."""
        if state.released is None:
            state.released = np.zeros(state.on.shape, np.int64)

    def release(self, lam, state):
        if state.owner is not None:
            if not len(state.last[0]):
                return
            lam = lam[state.owner]
        out = self.sign * lam > RELEASE_EPS
        idx = tuple(ix[out] for ix in state.last)
        if state.released is not None:  # anti-cycling: a row released too often stays held
            free = state.released[idx] < MAX_RELEASES
            idx = tuple(ix[free] for ix in idx)
            np.add.at(state.released, idx, 1)
        state.on[idx] = False


def _who(scene: Scene, j: int) -> str:
    return f"{scene.characters[scene.character[j]].name}/{scene.joint_names[j]}"


def unit_rows(m: int, joints: np.ndarray, axis: int) -> np.ndarray:
    A = np.zeros((len(joints), 3 * m))
    A[np.arange(len(joints)), 3 * joints + axis] = 1.0
    return A


class ContactConstraint(Constraint):
    """A planted foot joint's height is the source's, scaled about the floor with its character
    (the step's factor): ``y = floor + s_c (y_src - floor)``, never below the floor."""

    name = "contacts"

    def __init__(self, scene: Scene, planted: np.ndarray, floor: float) -> None:
        self.f, self.j = np.nonzero(planted)  # planted: (n, m) over stacked joints
        self.src_h = scene.positions[self.f, self.j, UP_AXIS]
        self.char = scene.character[self.j]
        self.floor = floor
        self.A = unit_rows(scene.n_joints, self.j, UP_AXIS)

    def targets(self, ctx: StepContext) -> np.ndarray:
        return planted_height(self.src_h, self.char, self.floor, ctx.scale)

    def rows(self, x, ctx, state):
        return RowBlock(self.f, self.A, self.targets(ctx))

    def violation(self, x, ctx):
        if not len(self.f):
            return 0.0
        return float(np.abs(x[self.f, self.j, UP_AXIS] - self.targets(ctx)).max())

    def frame_violation(self, x, ctx):
        out = np.zeros(x.shape[0])
        if len(self.f):
            np.maximum.at(out, self.f, np.abs(x[self.f, self.j, UP_AXIS] - self.targets(ctx)))
        return out

    def describe(self, frame, scene, ctx, state):
        on = self.f == frame
        h = self.targets(ctx)[on]
        pairs = zip(self.j[on], h, strict=True)
        return [f"planted foot {_who(scene, j)} held at {v:.3f} m" for j, v in pairs]


class FloorConstraint(Inequality):
    """No joint below the floor: ``y >= floor``, rows for the active (frame, joint) pairs.

    A pair becomes active when the iterate puts it below the floor and stays active until its
    multiplier releases it. Pairs that a contact already fixes are left out (their target is
    never below the floor).
    """

    name = "floor"

    def __init__(self, n: int, m: int, floor: float, skip: np.ndarray | None = None) -> None:
        self.shape = (n, m)  # candidates: every (frame, joint)
        self.skip = np.zeros((n, m), dtype=bool) if skip is None else skip
        self.floor, self.m = floor, m

    def rows(self, x, ctx, state):
        state.on |= (x[..., UP_AXIS] < self.floor - 1e-9) & ~self.skip
        f, j = np.nonzero(state.on)
        block = RowBlock(f, unit_rows(self.m, j, UP_AXIS), np.full(len(f), self.floor))
        return self.hand_out(state, (f, j), block)

    def violation(self, x, ctx):
        return float(max(0.0, (self.floor - x[..., UP_AXIS]).max()))

    def frame_violation(self, x, ctx):
        return np.maximum(0.0, (self.floor - x[..., UP_AXIS]).max(axis=1))

    def describe(self, frame, scene, ctx, state):
        js = np.flatnonzero(state.on[frame])
        return [f"{_who(scene, j)} on the floor" for j in js]


class LiftConstraint(Inequality):
    """No character rises above its scaled source height over the floor: on every frame, the
    joint of each character that is lowest in the source stays at most ``margin`` above its
    source height scaled about the floor with the character (the step's factor):
    ``y <= max(floor + s_c (y_src - floor), floor) + margin``, rows for the active (frame,
    character) pairs (active set as for the floor). A bound on the lowest source joint bounds
    the lowest output joint: ``min_j y_j <= y_{j*}``. Planted joints (held by their contact
    row) are left out, and, with ``height``, frames where the character's lowest source joint
    is more than ``height`` above the floor (carried, or in the air: another character may
    have to lift it, as a giant's back lifts the person it carries)."""

    name = "lift"

    def __init__(
        self,
        scene: Scene,
        floor: float,
        margin: float,
        skip: np.ndarray | None,
        height: float | None = None,
    ) -> None:
        y = scene.positions[..., UP_AXIS]  # (n, m)
        f_all, j_all = [], []
        for c in range(scene.n_characters):
            sl = scene.joint_slice(c)
            low = sl.start + np.argmin(y[:, sl], axis=1)
            frames = np.arange(scene.n_frames)
            if height is not None:  # only where the character is on the ground in the source
                on = y[frames, low] - floor <= height
                frames, low = frames[on], low[on]
            f_all.append(frames)
            j_all.append(low)
        f, j = np.concatenate(f_all), np.concatenate(j_all)
        if skip is not None:
            keep = ~skip[f, j]
            f, j = f[keep], j[keep]
        self.f, self.j = f, j
        self.src_h = y[f, j]
        self.char = scene.character[j]
        self.floor, self.margin, self.m = floor, margin, scene.n_joints
        self.shape = (len(f),)  # candidates: the (frame, lowest joint) pairs

    sign = -1.0  # y <= bound: the row holds the joint down while lam > 0

    def bounds(self, ctx: StepContext) -> np.ndarray:
        return planted_height(self.src_h, self.char, self.floor, ctx.scale) + self.margin

    def rows(self, x, ctx, state):
        h = self.bounds(ctx)
        state.on |= x[self.f, self.j, UP_AXIS] > h + 1e-9
        on = np.flatnonzero(state.on)
        block = RowBlock(self.f[on], unit_rows(self.m, self.j[on], UP_AXIS), h[on])
        return self.hand_out(state, (on,), block)

    def violation(self, x, ctx):
        if not len(self.f):
            return 0.0
        return float(max(0.0, (x[self.f, self.j, UP_AXIS] - self.bounds(ctx)).max()))

    def frame_violation(self, x, ctx):
        out = np.zeros(x.shape[0])
        if len(self.f):
            np.maximum.at(
                out, self.f, np.maximum(0.0, x[self.f, self.j, UP_AXIS] - self.bounds(ctx))
            )
        return out

    def describe(self, frame, scene, ctx, state):
        on = (self.f == frame) & state.on
        h = self.bounds(ctx)[on]
        return [f"{_who(scene, j)} held down at {v:.3f} m (no lift above the source)"
                for j, v in zip(self.j[on], h, strict=True)]  # fmt: skip


TOUCH_MIN = 0.005
"""A touching bone pair whose axes come closer than this (m) in the source gets no row (its
normal is undefined there)."""


class CapsulePairs(NamedTuple):
    """The candidate bone pairs of one evaluation of :class:`CollisionConstraint`, (c,) each:
    frame ``f`` and pair index ``k``, the axes' end points ``ends`` (a0, a1, b0, b1; (c, 3)
    each), closest-point parameters ``s``, ``t``, axis distance ``d`` and radius sum ``rr``
    (metres; -inf where touching axes get no row)."""

    f: np.ndarray
    k: np.ndarray
    ends: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    s: np.ndarray
    t: np.ndarray
    d: np.ndarray
    rr: np.ndarray


class CollisionConstraint(Inequality):
    """Capsules (one per bone, radius scaled with its character) of different characters do
    not overlap: ``n . (p - q) >= r_a + r_b`` at the closest points p, q of the two axes, with
    n, p's and q's bone parameters fixed at the iterate (re-linearised every iteration).
    """

    name = "collisions"
    couples_characters = True
    tolerance = 1e-3  # capsules are a body's approximation at the centimetre level

    def __init__(self, scene: Scene, radius: np.ndarray, touch: bool = False) -> None:
        self.source, self.touch = scene.positions, touch
        bc = scene.bone_character
        self.ia, self.ib = np.nonzero(bc[:, None] < bc[None, :])  # bone pairs across characters
        self.bones, self.radius, self.bc = scene.bones, radius, bc
        self.m = scene.n_joints
        self.shape = (scene.n_frames, len(self.ia))  # candidates: (frame, bone pair)

    def _geometry(
        self, x: np.ndarray, ctx: StepContext, active: np.ndarray | None = None
    ) -> CapsulePairs:
        """Closest points of the bone pairs that can touch, and of the ``active`` ones.

        Broad phase (exact): a pair whose axes' midpoints are farther apart than the two half
        lengths plus the radii cannot overlap, since every point of an axis lies within half
        its length of its midpoint."""
        b = self.bones
        j0, j1 = x[:, b[:, 0]], x[:, b[:, 1]]  # (n, bones, 3)
        mid, half = 0.5 * (j0 + j1), 0.5 * np.linalg.norm(j1 - j0, axis=-1)
        r = self.radius * ctx.scale[self.bc]
        reach = half[:, self.ia] + half[:, self.ib] + (r[self.ia] + r[self.ib])
        g = mid[:, self.ia] - mid[:, self.ib]
        near = np.einsum("...i,...i->...", g, g) < reach * reach
        f, k = np.nonzero(near if active is None else near | active)
        ia, ib = self.ia[k], self.ib[k]
        ends = j0[f, ia], j1[f, ia], j0[f, ib], j1[f, ib]
        s, t, d = segment_closest(*ends)
        rr = r[ia] + r[ib]
        if self.touch:  # as close as the axes are in the source, where that is closer
            v = self.source
            src_ends = v[f, b[ia, 0]], v[f, b[ia, 1]], v[f, b[ib, 0]], v[f, b[ib, 1]]
            d_src = segment_closest(*src_ends)[2]
            rr = np.minimum(rr, d_src)
            rr = np.where(rr < TOUCH_MIN, -np.inf, rr)  # touching axes: no row
        return CapsulePairs(f=f, k=k, ends=ends, s=s, t=t, d=d, rr=rr)

    def rows(self, x, ctx, state):
        if not len(self.ia):
            return RowBlock.empty(self.m)
        g = self._geometry(x, ctx, state.on)
        f, k, (a0, a1, b0, b1), s, t, d, rr = g.f, g.k, g.ends, g.s, g.t, g.d, g.rr
        state.on[f[d < rr], k[d < rr]] = True
        on = state.on[f, k] & np.isfinite(rr)
        f, k, a0, a1, b0, b1, s, t, rr = (v[on] for v in (f, k, a0, a1, b0, b1, s, t, rr))
        if not len(f):
            return self.hand_out(state, (f, k), RowBlock.empty(self.m), np.zeros(0, np.int64))
        p = a0 + s[:, None] * (a1 - a0)
        q = b0 + t[:, None] * (b1 - b0)
        nrm = p - q
        ln = np.linalg.norm(nrm, axis=-1, keepdims=True)
        # Coincident axes have no normal: push along the line between the two bones' midpoints.
        mid = 0.5 * (a0 + a1 - b0 - b1)
        nrm = np.where(ln > 1e-9, nrm / np.maximum(ln, 1e-300), mid)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-300)
        A = np.zeros((len(f), 3 * self.m))
        b = self.bones
        r = np.arange(len(f))
        for joint, coef in (
            (b[self.ia[k], 0], 1 - s),
            (b[self.ia[k], 1], s),
            (b[self.ib[k], 0], -(1 - t)),
            (b[self.ib[k], 1], -t),
        ):
            for a in range(3):
                np.add.at(A, (r, 3 * joint + a), coef * nrm[:, a])
        rhs = rr
        if state.frozen is not None:  # held: each pair's plane, renewed where it lets through
            stale = rr - d[on] > self.tolerance
            A, rhs = self._frozen_rows(state.frozen, f * len(self.ia) + k, A, rhs, stale)
        # Pairs of adjacent bones whose closest points sit at their shared joint give (nearly)
        # the same row with different radii: keep, per frame, the most demanding of rows that
        # are parallel to within PARALLEL_COS (they share its multiplier).
        keep, owner = _distinct_rows(f, A, rhs)
        return self.hand_out(state, (f, k), RowBlock(f[keep], A[keep], rhs[keep]), owner)

    def hold(self, state: ActiveSet) -> None:
        """Besides counting releases, freeze each pair's row where it is first handed out from
        now on: re-linearised every iteration, the rows of two bodies pressed together (their
        normals and closest points moving a little each time) keep the bones from converging.
        A frozen row is the plane the pair touched at; the final tests measure the capsules'
        true distances."""
        super().hold(state)
        if state.frozen is None:
            state.frozen = {}

    @staticmethod
    def _frozen_rows(frozen: dict, key: np.ndarray, A: np.ndarray, rhs: np.ndarray,
                     stale: np.ndarray):  # fmt: skip
        """Each pair's frozen row in place of its row at the iterate, and the iterate's row
        frozen where the pair has none yet or is ``stale`` (its capsules overlap by more than
        the tolerance: the plane lets the bodies slide into each other)."""
        A, rhs = A.copy(), rhs.copy()
        for i, kk in enumerate(key.tolist()):
            row = frozen.get(kk)
            if row is None or stale[i]:
                frozen[kk] = (A[i].copy(), float(rhs[i]))
            else:
                A[i], rhs[i] = row
        return A, rhs

    def violation(self, x, ctx):
        if not len(self.ia):
            return 0.0
        g = self._geometry(x, ctx)
        return float(max(0.0, (g.rr - g.d).max(initial=0.0)))

    def frame_violation(self, x, ctx):
        out = np.zeros(x.shape[0])
        if len(self.ia):
            g = self._geometry(x, ctx)
            np.maximum.at(out, g.f, np.maximum(0.0, g.rr - g.d))
        return out

    def describe(self, frame, scene, ctx, state):
        ks = np.flatnonzero(state.on[frame])
        b = self.bones
        return [f"{_who(scene, b[self.ia[k], 0])} kept clear of {_who(scene, b[self.ib[k], 0])}"
                for k in ks]  # fmt: skip
