"""Merit-function steps: where the bone-error backtracking would cut a step hard.

The outer iteration shortens a step that raised the bone error (:func:`mcmr.optimize.optimizer.
_backtrack`). Where the energy pulls a short bone round a large angle (a 4x giant's hand
meeting its partner's, a character shrunk to 0.25x), every full step raises the bone error at
second order, is cut to 1/16, and the iteration creeps: high_five at A 4.0x took 56
linearisations. With ``method.merit`` such a step is judged instead by an exact-penalty merit
function (Nocedal & Wright, *Numerical Optimization*, 2nd ed., section 15.4):

    phi(x) = E(x) + sum_(f,b) nu_fb |l_fb(x) - L_b| + sum_f nu_f v_f(x),

E the quadratic energy 1/2 x^T Q x - c^T x, l_fb the length of bone b at frame f, v_f the
largest violation of the frame's contact, floor, lift and collision constraints (m), and the
weights twice the magnitudes of the step's multipliers (bone rows: per bone and frame; extra
rows: the frame's largest). A step (or a halving of it, down to 1/16) is taken where phi falls
and the bone error stays below :data:`MAX_ERROR`. Three safeguards keep the plain iteration
where it works: the merit is consulted only when the half step does not already satisfy the
monotone rule (halving damps the iteration's two-cycles, which the merit does not see); at
most :data:`MAX_STEPS` merit steps per morph step, so that no cycle between them lasts; and the
final convergence test is unchanged (bones within ``tol``, constraints, stationarity).
"""

from __future__ import annotations

import numpy as np

from mcmr.energy.operators import relative_bone_error
from mcmr.energy.terms import StepContext
from mcmr.linsolve.base import KKTSolution
from mcmr.optimize.problem import Problem

MAX_ERROR = 1e-2
"""A merit step never leaves a relative bone error above this."""
MAX_STEPS = 10
"""Merit steps allowed per morph step (then the monotone rule alone)."""
NU = 2.0
"""Penalty weights: this times the multipliers' magnitudes (an exact penalty needs > 1)."""
MIN_STEP = 1.0 / 16


class Merit:
    """The merit function of one linearisation: the energy, and the bone and constraint
    violations weighted by twice the solve's multipliers."""

    def __init__(self, problem: Problem, c: np.ndarray, ctx: StepContext, sol: KKTSolution):
        n = problem.scene.n_frames
        self.problem, self.c, self.ctx = problem, c, ctx
        self.nu_bones = NU * np.abs(sol.lam).reshape(n, -1)  # (n, B)
        extra = np.abs(sol.lam_extra)
        self.nu_frames = NU * (extra.max(axis=1) if extra.shape[1] else np.zeros(n))  # (n,)

    def __call__(self, x: np.ndarray) -> float:
        """phi at positions x (n, m, 3)."""
        p, ctx = self.problem, self.ctx
        xf = x.ravel()
        energy = 0.5 * float(xf @ (p.Q @ xf)) - float(self.c @ xf)
        b = p.scene.bones
        lengths = np.linalg.norm(x[:, b[:, 0]] - x[:, b[:, 1]], axis=-1)
        bones = float((self.nu_bones * np.abs(lengths - ctx.lengths)).sum())
        v = sum((con.frame_violation(x, ctx) for con in p.constraints), np.zeros(x.shape[0]))
        return energy + bones + float((self.nu_frames * v).sum())


def merit_step(
    problem: Problem,
    x: np.ndarray,
    xn: np.ndarray,
    ref: float,
    c: np.ndarray,
    ctx: StepContext,
    sol: KKTSolution,
) -> tuple[np.ndarray, float] | None:
    """The step from x to xn (n, m, 3), or its first halving, that lowers the merit function
    with a bone error of at most :data:`MAX_ERROR`; None where the half step already meets
    the monotone rule (bone error at most ``ref``: the plain backtracking takes it) or no
    halving down to 1/16 lowers the merit."""
    bones, lengths = problem.scene.bones, ctx.lengths

    def error(z: np.ndarray) -> float:
        return float(relative_bone_error(z, bones, lengths).max())

    if error(x + 0.5 * (xn - x)) <= ref:
        return None
    phi = Merit(problem, c, ctx, sol)
    phi0 = phi(x)
    a = 1.0
    while a >= MIN_STEP:
        xt = x + a * (xn - x)
        et = error(xt)
        if et <= MAX_ERROR and phi(xt) < phi0:
            return xt, et
        a /= 2
    return None
