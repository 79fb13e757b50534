"""One linearised subproblem of mcmr's method, solved by general QP solvers and by mcmr's own.

The question (issue: a solver that does not give up): would a well-kept QP solver for the
subproblem (inequalities handled inside it, no active set in the outer iteration) beat the
exact fast path? This builds the subproblem of the first linearisation at the final morph
step (source positions, the clip's final bone lengths) and times: mcmr's schur solver (cold:
its preconditioner built; warm: called again, as in the outer iteration) and banded solver
with the rows active there as equalities, and qpsolvers' Clarabel, PIQP and OSQP with the
contact rows as equalities and every floor, lift and collision row that could become active
(every joint and frame, the broad phase's bone pairs) as inequalities.

Not part of the test suite (qpsolvers is not a dependency):

    pip install "qpsolvers[clarabel,osqp,piqp]"
    MCMR_DATA_DIR=... python benchmarks/qp_subproblem.py high_five a2 salsa a2

Arguments: pairs of sequence and stress variant (``-`` for none). Results: docs/performance.md.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
import scipy.sparse as sp

from mcmr.energy.constraints import stack_rows
from mcmr.energy.operators import linearise_bones
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import capsule_radii, complete_skeleton, load_scene, resolve_variant
from mcmr.linsolve import make_solver
from mcmr.model.mesh import build_meshes
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize.api import scene_extras
from mcmr.optimize.problem import ProblemInputs

SIGN = {"contacts": 0, "floor": -1, "lift": 1, "collisions": -1}
"""Row A x = r of each constraint as a QP row: 0 equality, -1 A x >= r, +1 A x <= r."""


def subproblem(seq: str, variant: str):
    over = [f"sequence={seq}", "method=mcmr"] + ([f"+variant={variant}"] if variant != "-" else [])
    run = resolve_variant(compose_run_config(*over))
    scene = load_scene(run.sequence, run.skeleton, run.data_dir, run.limits)
    run = dataclasses.replace(run, skeleton=complete_skeleton(run.skeleton, scene))
    lengths = target_lengths(scene, run.target.scales, run.target.bone_lengths)
    S = stiffness_weights(
        scene.joint_names, run.skeleton.stiffness, run.stiffness.weights,
        enabled=run.method.stiffness, source="skeleton config (stiffness)",
    )  # fmt: skip
    meshes, _ = build_meshes(scene.positions, run.method.mesh, run.mesh.n_neighbors)
    extras = scene_extras(
        scene, run.method, run.skeleton.foot_contact, capsule_radii(run, scene),
        tuple(run.skeleton.end_effectors), run.sequence.contact_threshold, run.sequence.contact,
    )  # fmt: skip
    problem = ProblemInputs(
        scene, meshes, lengths, S, run.method, run.solver, run.skeleton.floor_height, extras
    ).build()
    k = run.solver.morph_steps
    ctx = problem.context(k, k)
    x = scene.positions
    cons = problem.constraints
    pairs = list(zip(cons, [c.new_state() for c in cons], strict=True))
    active = [con.rows(x, ctx, st) for con, st in pairs]  # mcmr's first active set
    for con, st in pairs:  # the QP's candidates: every row that could become active
        if con.name == "floor":
            st.on[:] = ~con.skip
        elif con.name == "lift":
            st.on[:] = True
        elif con.name == "collisions":
            f, k = con._geometry(x, ctx)[:2]  # the broad phase's pairs
            st.on[f, k] = True
    candidates = [con.rows(x, ctx, st) for con, st in pairs]
    return problem, ctx, x, active, candidates


def main(argv: list[str]) -> None:
    from qpsolvers import solve_qp

    for seq, variant in zip(argv[::2], argv[1::2], strict=True):
        problem, ctx, x, blocks, candidates = subproblem(seq, variant)
        n, m = x.shape[:2]
        N = n * 3 * m
        c = problem.rhs(ctx, x)
        lin = linearise_bones(x, problem.scene.bones, ctx.lengths)
        extra, _ = stack_rows(n, m, blocks)
        eq = [lin.H.tocsr()]
        beq = [np.broadcast_to(ctx.lengths, lin.u.shape[:2]).ravel()]
        G, h = [], []
        for con, b in zip(problem.constraints, candidates, strict=True):
            r, col = np.nonzero(b.A)
            M = sp.csr_matrix((b.A[r, col], (r, b.frames[r] * 3 * m + col)), (len(b.frames), N))
            sign = SIGN[con.name]
            if sign == 0:
                eq.append(M), beq.append(b.rhs)
            else:
                G.append(sign * M), h.append(sign * b.rhs)
        A, bA = sp.vstack(eq).tocsc(), np.concatenate(beq)
        Gi = sp.vstack(G).tocsc() if G else None
        hi = np.concatenate(h) if h else None
        n_ineq = 0 if Gi is None else Gi.shape[0]
        print(f"{seq} {variant}: {n} frames, {N} unknowns, {A.shape[0]} equalities, "
              f"{n_ineq} inequalities")  # fmt: skip
        for kind in ("schur", "banded"):
            solver = make_solver(kind, "pairs") if kind == "schur" else make_solver(kind)
            solver.prepare(problem.Q, n, m)
            rtol = 1e-5 if kind == "schur" else None
            times = []
            for _ in range(2):
                t = time.perf_counter()
                ref = solver.solve(c, lin, extra, rtol).x
                times.append(time.perf_counter() - t)
            print(f"  {kind:9s} cold {1e3 * times[0]:8.1f} ms   warm {1e3 * times[1]:8.1f} ms")
        for name in ("clarabel", "piqp", "osqp"):
            kw = {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 20000} if name == "osqp" else {}
            t = time.perf_counter()
            z = solve_qp(problem.Q, -c, Gi, hi, A, bA, solver=name, **kw)
            dt = time.perf_counter() - t
            if z is None:
                print(f"  {name:9s} {1e3 * dt:8.1f} ms   no solution")
                continue
            iv = 0.0 if Gi is None else max(0.0, float((Gi @ z - hi).max()))
            print(f"  {name:9s} {1e3 * dt:8.1f} ms   equalities to {np.abs(A @ z - bA).max():.1e}, "
                  f"inequalities to {iv:.1e}, {np.abs(z - ref).max():.1e} m from the active-set "
                  "solve")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:] or ["high_five", "a2", "salsa", "a2"])
