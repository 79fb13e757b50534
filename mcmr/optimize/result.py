"""Typed results of a retargeting run and of one solved problem."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcmr.model.mesh import InteractionMeshes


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


@dataclass(kw_only=True)
class Solution:
    """One problem (a group of characters, or a window) solved by the outer iteration.

    Attributes:
        x: (n, m, 3) positions, metres.
        iterations: linearisations over all morph steps.
        bone_err: largest relative bone error at the end.
        kkt: relative KKT residual at the end on the solve's rows (the stationarity test; where
            a long final step held its rows, ``solver.hold_after``, and polishing on the exact
            rows, ``solver.polish``, did not converge, on the frozen collision planes).
        kkt_exact: the same on the exact constraint gradients at the end (equal to ``kkt``
            where no row was held or the held solution was polished).
        violation: largest violation of the contact, floor and collision constraints (m).
        step_errors: (k,) largest relative bone error after each morph step.
        active_rows: contact, floor and collision rows active at the end.
        solver: name of the linear solver ('banded+schur' when parts used different ones).
        groups: independent problems solved (1 for one group).
        linear_iterations: conjugate-gradient iterations of an iterative linear solver
            (``schur``), summed over the linearisations (0 for the direct solvers).
        feasible: every constraint holds to its own tolerance (``Constraint.tolerance``).
        diagnosis: where the final step did not converge, why in words (violated constraints,
            what holds the worst frame; :func:`mcmr.optimize.optimizer.diagnose`).
        morph_steps: the morph steps the solution took (``solver.morph_steps``, or a multiple
            of it after ``solver.morph_refinements``; the most over parts).
    """

    x: np.ndarray
    iterations: int
    bone_err: float
    kkt: float
    kkt_exact: float
    violation: float
    step_errors: np.ndarray
    active_rows: int
    solver: str
    groups: int = 1
    linear_iterations: int = 0
    feasible: bool = True
    diagnosis: str = ""
    morph_steps: int = 0

    def converged(self, tol: float, kkt_tol: float) -> bool:
        """Bones within ``tol``, stationary (KKT residual below ``kkt_tol``) and feasible."""
        return self.bone_err < tol and self.kkt < kkt_tol and self.feasible

    @staticmethod
    def combine(parts: list[Solution], x: np.ndarray) -> Solution:
        """Several groups' solutions as one (worst error, most iterations)."""
        return Solution(
            x=x,
            iterations=max(p.iterations for p in parts),
            bone_err=max(p.bone_err for p in parts),
            kkt=max(p.kkt for p in parts),
            kkt_exact=max(p.kkt_exact for p in parts),
            violation=max(p.violation for p in parts),
            step_errors=np.max([p.step_errors for p in parts], axis=0),
            active_rows=sum(p.active_rows for p in parts),
            solver="+".join(sorted({p.solver for p in parts})),  # 'banded+schur' after a fallback
            groups=sum(p.groups for p in parts),
            linear_iterations=sum(p.linear_iterations for p in parts),
            feasible=all(p.feasible for p in parts),
            diagnosis="; ".join(p.diagnosis for p in parts if p.diagnosis),
            morph_steps=max(p.morph_steps for p in parts),
        )
