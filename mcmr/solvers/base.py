"""The solver interface: min 1/2 x^T Q x - c^T x  subject to  H x = h."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.sparse as sp

from mcmr.energy import BoneLinearisation

RESIDUAL_TOL = 1e-8
"""Relative KKT residual above which a solve is rejected as (near-)singular."""


class KKTSolver(Protocol):
    """Solves the equality-constrained QP of one linearisation.

    ``prepare`` is called once per retargeting run with the fixed Hessian Q (unknowns ordered
    frame, joint, axis; ``n_frames`` x ``n_joints``); ``solve`` once per linearisation with the
    right-hand side c and the linearised bone constraints.
    """

    name: str

    def prepare(self, Q: sp.csc_matrix, n_frames: int, n_joints: int) -> None: ...

    def solve(self, c: np.ndarray, lin: BoneLinearisation) -> tuple[np.ndarray, np.ndarray]:
        """Return (x, lambda) with Q x + H^T lambda = c and H x = h."""
        ...
