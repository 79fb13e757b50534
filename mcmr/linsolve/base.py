"""The solver interface: min 1/2 x^T Q x - c^T x  subject to  H x = h."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.sparse as sp

from mcmr.energy.operators import BoneLinearisation, FrameRows

RESIDUAL_TOL = 1e-8
"""Relative KKT residual above which a solve is rejected as (near-)singular."""


@dataclass
class KKTSolution:
    """Solution of one linearisation: Q x + H^T lam + A^T lam_extra = c, H x = h, A x = r.

    Attributes:
        x: (3mn,) positions, flat (frame, joint, axis), metres.
        lam: (n B,) multipliers of the bone rows, frame-major.
        lam_extra: (n, E) multipliers of the extra rows (:class:`FrameRows`), 0 past the count.
    """

    x: np.ndarray
    lam: np.ndarray
    lam_extra: np.ndarray


class KKTSolver(Protocol):
    """Solves the equality-constrained QP of one linearisation.

    ``prepare`` is called once per retargeting run with the fixed Hessian Q (unknowns ordered
    frame, joint, axis; ``n_frames`` x ``n_joints``); ``solve`` once per linearisation with the
    right-hand side c, the linearised bone constraints and any extra per-frame rows.
    """

    name: str

    @property
    def linear_iterations(self) -> int:
        """Iterations of an iterative solver (conjugate gradients) since :meth:`prepare`,
        summed over its solves; 0 for a direct solver."""
        ...

    def prepare(self, Q: sp.csc_matrix, n_frames: int, n_joints: int) -> None: ...

    def solve(
        self,
        c: np.ndarray,
        lin: BoneLinearisation,
        extra: FrameRows | None = None,
        rtol: float | None = None,
    ) -> KKTSolution:
        """The x and multipliers with Q x + H^T lam + A^T lam_extra = c, H x = h, A x = r.

        ``rtol``: an iterative solver may stop at this relative residual (None: exact; direct
        solvers are always exact)."""
        ...
