"""The outer iteration: k morph steps, each a sequence of linearised solves.

Per linearisation the bone lengths are linearised at the iterate, every constraint gives its
rows at the iterate, the linear solver solves the equality-constrained QP, inequality
constraints take their multipliers back (active set), and a step that raised the bone error is
shortened (backtracking), or, with ``method.merit``, judged by a merit function where
backtracking would cut it hard (:mod:`mcmr.optimize.merit`). A final step that has not
converged in ``solver.hold_after`` linearisations holds its inequality rows from then on
(:meth:`mcmr.energy.constraints.Inequality.hold`: a row released twice stays, collision rows
stay the planes they were first handed out at until the capsules overlap), so that an active
set of bodies pressed together stops coming and going; where a held final step converges on
its held rows but not on the exact ones, it is polished on the exact rows for up to
``solver.polish`` linearisations (kept where that converges, the held solution otherwise).
The final step stops when the bones
are within ``tol``, every constraint is met to ``VIOLATION_TOL`` and the iterate is stationary
(relative KKT residual below ``kkt_tol``: on the exact constraints, or on the held rows where
a held solution could not be polished).
"""

from __future__ import annotations

import copy
import dataclasses
import logging

import numpy as np

from mcmr.core.errors import DependentRowsError, LinearSolveError, SolverError
from mcmr.energy.constraints import ActiveSet, stack_rows
from mcmr.energy.operators import linearise_bones, relative_bone_error
from mcmr.energy.terms import StepContext
from mcmr.linsolve import make_solver
from mcmr.linsolve.banded import bone_curvature
from mcmr.linsolve.base import KKTSolver
from mcmr.linsolve.frames import independent_rows, row_space_bases
from mcmr.optimize.auto import may_hand_over, may_take_sqp_steps, resolve_kind
from mcmr.optimize.merit import MAX_STEPS as MERIT_MAX_STEPS
from mcmr.optimize.merit import merit_step
from mcmr.optimize.problem import Problem
from mcmr.optimize.result import Solution
from mcmr.optimize.settings import DIVERGENCE_ERR, SolverConfig

log = logging.getLogger("mcmr")

VIOLATION_TOL = 1e-4
"""Contact, floor and lift constraints must hold to this (metres) at the final step
(``Constraint.tolerance``; collisions to 1 mm)."""
POLISH_LEAVE = 100.0
"""Polishing a held solution on the exact rows (``solver.polish``) stops, keeping the held
solution, at a linearisation whose bone error exceeds this many times ``solver.tol``: the exact
rows have pulled the bodies away from it (in the stress corpus, 1e-3 to 9e-3 after the first
polishing linearisation where polishing did not converge in 10; at most 2e-5 where it did)."""


def kkt_residual(
    problem: Problem,
    x: np.ndarray,
    c: np.ndarray,
    ctx: StepContext,
    states: list[ActiveSet | None] | None = None,
    exact: bool = False,
) -> float:
    """Relative KKT residual at ``x`` (n, m, 3): the part of the energy gradient Q x - c outside
    the span of the gradients of the active constraints (bones, contacts, floor, collisions;
    the active sets ``states`` of a solve, which are not changed, or those the iterate alone
    makes active), frame by frame, over max(|c|, |Q x|). The rows are the solve's: where a
    long final step holds its rows (``solver.hold_after``) a collision row is the plane it was
    frozen at; with ``exact`` every row is the exact gradient at ``x``."""
    sc = problem.scene
    n, m = sc.n_frames, sc.n_joints
    xf = x.ravel()
    Qx = problem.Q @ xf
    g = (Qx - c).reshape(n, 3 * m)
    if states is None:
        states = new_states(problem)
    blocks = [
        con.rows(x, ctx, _unheld(st) if exact else copy.deepcopy(st))
        for con, st in zip(problem.constraints, states, strict=True)
    ]
    extra, _ = stack_rows(n, m, blocks)
    lin = linearise_bones(x, sc.bones, ctx.lengths)
    Y = row_space_bases(lin, independent_rows(lin, extra)[0])
    r = g - np.einsum("nij,nj->ni", Y, np.einsum("nij,ni->nj", Y, g))
    return float(np.linalg.norm(r) / max(np.linalg.norm(c), np.linalg.norm(Qx), 1e-300))


def _unheld(state: ActiveSet | None) -> ActiveSet | None:
    """A copy of ``state`` whose rows are the exact gradients at the iterate (no frozen
    collision planes): the stationarity test is on the true constraints."""
    return None if state is None else copy.deepcopy(dataclasses.replace(state, frozen=None))


def new_states(problem: Problem) -> list[ActiveSet | None]:
    """Each constraint's state at the start of a solve (the inequalities' empty active sets)."""
    return [con.new_state() for con in problem.constraints]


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


def solve_problem(problem: Problem, cfg: SolverConfig) -> Solution:
    """Solve one connected problem (:func:`solve_once`); where the final step does not
    converge, or the iteration diverges, solve it again from its start with twice the morph
    steps, up to ``cfg.morph_refinements`` times (a finer continuation from the source to the
    target lengths: each step's single linearisation then starts nearer its answer). The
    result's ``morph_steps`` says which k it took, its ``iterations`` count every attempt's
    linearisations, and its ``step_errors`` are those after each of the configured k steps'
    ends."""
    k = cfg.morph_steps
    try:
        sol, failure = solve_once(problem, cfg), None
    except LinearSolveError:
        raise
    except SolverError as e:  # diverged
        if cfg.morph_refinements == 0:
            raise
        sol, failure = None, e
    spent = 0  # linearisations of the attempts given up
    for _ in range(cfg.morph_refinements):
        if sol is not None and sol.converged(cfg.tol, cfg.kkt_tol):
            break
        spent += sol.iterations if sol is not None else 0
        k *= 2
        why = str(failure) if sol is None else (
            f"bone error {sol.bone_err:.3g}, KKT residual {sol.kkt:.3g}"
            + ("" if sol.feasible else ", constraints violated")
        )  # fmt: skip
        log.info("not converged with %d morph steps (%s): solving again with %d",
                 k // 2, why, k)  # fmt: skip
        try:
            sol, failure = solve_once(problem, dataclasses.replace(cfg, morph_steps=k)), None
        except LinearSolveError:
            raise
        except SolverError as e:
            sol, failure = None, e
    if sol is None:
        raise failure
    sol.iterations += spent
    if k != cfg.morph_steps:  # the error after each configured step's end
        sol.step_errors = sol.step_errors[k // cfg.morph_steps - 1 :: k // cfg.morph_steps]
    sol.morph_steps = k
    return sol


def solve_once(problem: Problem, cfg: SolverConfig) -> Solution:
    """Run the morph steps on one connected problem. With ``solver.kind=auto`` the schur
    solver runs, and where it cannot solve a linearisation (an energy that does not pin every
    motion alone, dependent rows, conjugate gradients that do not converge) the exact banded
    solver starts the problem again from its initial state (new active sets: the constraints
    themselves hold none), if ``cfg.fallback`` allows it; the result names the solver that
    produced it."""
    kind = resolve_kind(cfg.kind)
    if cfg.kind != "auto":
        return _morph(problem, cfg, kind)
    try:
        return _morph(problem, cfg, kind)
    except LinearSolveError as e:
        if not may_hand_over(cfg):
            raise LinearSolveError(
                f"{e}; the banded solver could take over but would need more memory than "
                "limits.memory_gb (set solver.window, or raise limits.memory_gb)"
            ) from None
        log.warning("solver.kind=auto: %s; solving with the banded solver instead", e)
        return _morph(problem, cfg, "banded")


def _morph(problem: Problem, cfg: SolverConfig, kind: str) -> Solution:
    sc = problem.scene
    n, m = sc.n_frames, sc.n_joints
    linear = make_solver(kind, cfg.preconditioner, cfg.coarse)
    linear.prepare(problem.Q, n, m)
    x = sc.positions.copy()
    states = new_states(problem)
    iters, err, rows = 0, float("inf"), 0
    step_errors = np.zeros(cfg.morph_steps)
    sqp, lam_bones, final_iters = None, None, 0
    filtering = False  # set once a linear solve meets dependent rows
    held_done: Solution | None = None  # converged on held rows, being polished on exact ones
    polish_left = 0
    for s in range(1, cfg.morph_steps + 1):
        ctx = problem.context(s, cfg.morph_steps)
        c = problem.rhs(ctx, x)
        budget = cfg.max_iter if ctx.last else cfg.iters_per_step
        prev = float("inf")
        merit_steps = 0
        # a step's first linearisation must not leave the bones worse than not moving at all
        start = float(relative_bone_error(x, sc.bones, ctx.lengths).max())
        for _ in range(budget):
            blocks = [
                con.rows(x, ctx, st) for con, st in zip(problem.constraints, states, strict=True)
            ]
            extra, where = stack_rows(n, m, blocks)
            lin = linearise_bones(x, sc.bones, ctx.lengths)
            kept, keep = extra, extra.mask()
            if filtering:  # dependent rows seen earlier in this run: drop them first
                kept, keep = independent_rows(lin, extra)
            rtol = _inner_rtol(cfg, ctx.last, prev)
            after = problem.curvature_after
            curv = None
            sqp_ok = may_take_sqp_steps(cfg, kind)  # banded fits limits.memory_gb
            if (
                ctx.last and sqp_ok and after is not None and final_iters >= after
                and lam_bones is not None
            ):  # fmt: skip
                # a final step that has not converged in `after` linearisations: SQP steps
                # (the bones' curvature added to the energy; the exact banded solver)
                if sqp is None:
                    sqp = make_solver("banded")
                    sqp.prepare(problem.Q, n, m)
                curv = bone_curvature(lin, lam_bones, x)

            def attempt(rows, curv=curv, lin=lin, rtol=rtol, c=c, sqp=sqp):
                if curv is not None:
                    return sqp.solve(c, lin, rows, None, curv)
                return linear.solve(c, lin, rows, rtol)

            try:
                try:
                    sol = attempt(kept)
                except DependentRowsError:  # dropped, never an error; from now on every call
                    filtering = True
                    kept, keep = independent_rows(lin, extra)
                    try:
                        sol = attempt(kept)
                    except DependentRowsError:  # nearly dependent: a stricter test
                        kept, keep = independent_rows(lin, extra, 1e-2)
                        sol = attempt(kept)
            except SolverError as e:  # a linear solve that fails while polishing: held kept
                if held_done is None:
                    raise
                log.debug("final step: polishing stopped (%s); the held solution kept", e)
                return _polished_failed(held_done, iters, linear)
            lam_bones = sol.lam
            final_iters += int(ctx.last)
            held = ctx.last and cfg.hold_after is not None and final_iters >= cfg.hold_after
            if ctx.last and final_iters == cfg.hold_after:  # anti-cycling from now on
                for con, st in zip(problem.constraints, states, strict=True):
                    if st is not None:
                        con.hold(st)
            lam = np.zeros(keep.shape)
            f, e = np.nonzero(keep)
            lam[f, e] = sol.lam_extra[f, np.cumsum(keep, axis=1)[f, e] - 1]
            for con, st, (f, e) in zip(problem.constraints, states, where, strict=True):
                con.release(lam[f, e], st)
            rows = extra.total
            xn = sol.x.reshape(n, m, 3)
            iters += 1
            err = float(relative_bone_error(xn, sc.bones, ctx.lengths).max())
            if cfg.backtrack and err > min(prev, max(start, cfg.tol)):
                ref = prev if np.isfinite(prev) else max(start, cfg.tol)
                taken = None
                if problem.merit and np.isfinite(prev) and merit_steps < MERIT_MAX_STEPS:
                    taken = merit_step(problem, x, xn, ref, c, ctx, sol)
                if taken is not None:  # a step the merit function accepts (mcmr.optimize.merit)
                    (xn, err), merit_steps = taken, merit_steps + 1
                else:
                    xn, err = _backtrack(x, xn, err, ref, sc.bones, ctx.lengths)
            x, prev = xn, err
            if ctx.last and log.isEnabledFor(logging.DEBUG):
                log.debug(
                    "final step, linearisation %d: bone error %.3g, rows %s%s", final_iters, err,
                    {con.name: int(st.on.sum()) for con, st in zip(problem.constraints, states,
                     strict=True) if st is not None}, " (sqp)" if curv is not None else "",
                )  # fmt: skip
            if held_done is not None and not (np.isfinite(err) and err <= POLISH_LEAVE * cfg.tol):
                log.debug("final step: polishing did not converge (bone error %.3g); the held "
                          "solution kept", err)  # fmt: skip
                return _polished_failed(held_done, iters, linear)
            if not np.isfinite(err) or err > DIVERGENCE_ERR:
                raise SolverError(
                    f"the outer iteration diverged at morph step {s}/{cfg.morph_steps}, "
                    f"iteration {iters}: relative bone error {err:.3g}"
                )
            if ctx.last and err < cfg.tol:  # then the stationarity test
                viol = _violation(problem, x, ctx)
                feasible = _feasible(problem, x, ctx)
                kkt = kkt_residual(problem, x, c, ctx, states) if feasible else None
                if kkt is not None and kkt < cfg.kkt_tol:
                    exact = kkt
                    if held and held_done is None:
                        exact = kkt_residual(problem, x, c, ctx, states, exact=True)
                    done = _done(x, iters, err, kkt, viol, step_errors, rows, linear, sqp, exact)
                    if exact < cfg.kkt_tol or cfg.polish == 0 or held_done is not None:
                        return done
                    # stationary on the held rows only: polish on the exact rows
                    held_done, polish_left = copy.deepcopy(done), cfg.polish
                    for st in states:
                        if st is not None:
                            st.frozen = None
                    log.debug("final step: stationary on the held rows (exact KKT %.3g); "
                              "polishing on the exact rows", exact)  # fmt: skip
                    continue
            if held_done is not None:
                polish_left -= 1
                if polish_left == 0:
                    log.debug(
                        "final step: polishing did not converge in %d linearisations (bone "
                        "error %.3g); the held solution kept", cfg.polish, err,
                    )  # fmt: skip
                    return _polished_failed(held_done, iters, linear)
        step_errors[s - 1] = err
    if held_done is not None:  # solver.max_iter reached while polishing
        log.debug("final step: polishing stopped at solver.max_iter; the held solution kept")
        return _polished_failed(held_done, iters, linear)
    viol = _violation(problem, x, ctx)
    kkt = kkt_residual(problem, x, c, ctx, states)
    if cfg.hold_after is not None and final_iters >= cfg.hold_after:  # rows were held
        kkt_exact = kkt_residual(problem, x, c, ctx, states, exact=True)
    else:  # the same rows: the same residual
        kkt_exact = kkt
    name = linear.name + ("+sqp" if sqp is not None else "")
    return Solution(
        x=x, iterations=iters, bone_err=err, kkt=kkt, violation=viol, step_errors=step_errors,
        kkt_exact=kkt_exact,
        active_rows=rows, solver=name, linear_iterations=_linear_iterations(linear),
        feasible=_feasible(problem, x, ctx), diagnosis=diagnose(problem, x, ctx, states),
    )  # fmt: skip


def diagnose(
    problem: Problem,
    x: np.ndarray,
    ctx: StepContext,
    states: list[ActiveSet | None] | None = None,
    most: int = 6,
) -> str:
    """In words, why a final step did not converge: the constraints violated (by how much, at
    which frames) and, at the frame with the worst bone, what holds it there."""
    sc = problem.scene
    out = []
    for con in problem.constraints:
        v = con.frame_violation(x, ctx)
        bad = np.flatnonzero(v > con.tolerance)
        if len(bad):
            f = int(bad[np.argmax(v[bad])])
            out.append(
                f"{con.name} violated by up to {1e3 * v[f]:.2g} mm on {len(bad)} frame(s) "
                f"({_frames(bad)}; worst {f})"
            )
    err = relative_bone_error(x, sc.bones, ctx.lengths)
    f, b = np.unravel_index(int(np.argmax(err)), err.shape)
    if states is None:
        states = new_states(problem)
    held = [
        d
        for con, st in zip(problem.constraints, states, strict=True)
        for d in con.describe(int(f), sc, ctx, st)
    ]
    bone = f"{sc.characters[sc.bone_character[b]].name}/{sc.joint_names[sc.bones[b, 0]]}"
    text = f"at frame {f}, where bone {bone} is {err[f, b]:.2g} off, "
    if held:
        extra = f" and {len(held) - most} more" if len(held) > most else ""
        text += "the constraints that hold it: " + "; ".join(held[:most]) + extra
    else:
        text += "no contact, floor, lift or collision row holds the frame"
    return "; ".join([*out, text])


def _frames(f: np.ndarray) -> str:
    """Frame numbers as ranges: '3-7, 12'."""
    runs, start = [], int(f[0])
    for a, b in zip(f[:-1], f[1:], strict=True):
        if b != a + 1:
            runs.append(f"{start}-{a}" if a > start else f"{start}")
            start = int(b)
    runs.append(f"{start}-{f[-1]}" if f[-1] > start else f"{start}")
    return ", ".join(runs[:5]) + (" ..." if len(runs) > 5 else "")


def _inner_rtol(cfg: SolverConfig, last: bool, prev_err: float) -> float | None:
    """Accuracy asked of an iterative linear solve (None: exact). Only the final step is
    judged, so intermediate steps stop at ``inexact_rtol``; in the final step the tolerance
    follows the outer iteration (inexact Newton): three orders below the current bone error,
    so the linear error never limits the outer convergence, whose tests (bone error, KKT
    residual) are computed exactly from the iterate."""
    if cfg.inexact_rtol is None:
        return None
    if not last:
        return cfg.inexact_rtol
    return max(1e-12, min(cfg.inexact_rtol, 1e-3 * prev_err))


def _done(x, iters, err, kkt, viol, step_errors, rows, linear, sqp, kkt_exact) -> Solution:
    """The converged final step (its error is the last step's); the solver named ``+sqp``
    where SQP steps finished it."""
    step_errors[-1] = err
    name = linear.name + ("+sqp" if sqp is not None else "")
    return Solution(
        x=x, iterations=iters, bone_err=err, kkt=kkt, violation=viol, step_errors=step_errors,
        kkt_exact=kkt_exact,
        active_rows=rows, solver=name, linear_iterations=_linear_iterations(linear),
    )  # fmt: skip


def _polished_failed(held: Solution, iters: int, linear: KKTSolver) -> Solution:
    """The held solution, where polishing it on the exact rows did not converge (the
    polishing's linearisations counted)."""
    held.iterations = iters
    held.linear_iterations = _linear_iterations(linear)
    return held


def _linear_iterations(linear: KKTSolver) -> int:
    return linear.linear_iterations


def _feasible(problem: Problem, x: np.ndarray, ctx: StepContext) -> bool:
    """Every constraint holds to its own tolerance (collisions 1 mm, the rest 0.1 mm)."""
    return all(con.violation(x, ctx) <= con.tolerance for con in problem.constraints)


def _violation(problem: Problem, x: np.ndarray, ctx: StepContext) -> float:
    return max((con.violation(x, ctx) for con in problem.constraints), default=0.0)
