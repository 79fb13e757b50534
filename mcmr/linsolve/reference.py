"""Reference solver: the full KKT system factorised from scratch at every solve (SuperLU).

The yardstick and test oracle: simple, general, slow.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mcmr.core.errors import SolverError
from mcmr.energy.operators import BoneLinearisation, FrameRows
from mcmr.linsolve.base import RESIDUAL_TOL, KKTSolution


class ReferenceSolver:
    name = "reference"
    linear_iterations = 0  # direct

    def __init__(self) -> None:
        self.Q: sp.csc_matrix | None = None

    def prepare(self, Q: sp.csc_matrix, n_frames: int = 0, n_joints: int = 0) -> None:
        self.Q = Q.tocsc()

    def solve(
        self,
        c: np.ndarray,
        lin: BoneLinearisation,
        extra: FrameRows | None = None,
        rtol: float | None = None,
    ) -> KKTSolution:
        del rtol  # exact
        if self.Q is None:
            raise SolverError("solver used before prepare()")
        H, h = lin.H, lin.h
        n_bone_rows = H.shape[0]
        if extra is not None and extra.total:
            He, he = extra.sparse()
            H, h = sp.vstack([H, He], format="csr"), np.concatenate([h, he])
        N = self.Q.shape[0]
        K = sp.bmat([[self.Q, H.T], [H, None]], format="csc")
        rhs = np.concatenate([c, h])
        with warnings.catch_warnings():
            warnings.simplefilter("error", spla.MatrixRankWarning)
            try:
                z = spla.splu(K).solve(rhs)
            except (RuntimeError, spla.MatrixRankWarning) as e:
                raise SolverError(
                    f"the KKT system ({K.shape[0]} unknowns) is singular: {e}. Is every "
                    f"character pinned and every joint in a mesh?"
                ) from None
        check_residual(K, z, rhs)
        lam = z[N:]
        if extra is None:
            return KKTSolution(z[:N], lam, np.zeros((lin.u.shape[0], 0)))
        lam_extra = np.zeros(extra.r.shape)
        lam_extra[extra.mask()] = lam[n_bone_rows:]
        return KKTSolution(z[:N], lam[:n_bone_rows], lam_extra)


def check_residual(K: sp.spmatrix, z: np.ndarray, rhs: np.ndarray) -> None:
    """Fail loudly when a solve is not a solution (singular or badly conditioned system)."""
    if not np.all(np.isfinite(z)):
        raise SolverError("the KKT solve produced non-finite values (singular system)")
    res = np.linalg.norm(K @ z - rhs) / max(np.linalg.norm(rhs), 1e-300)
    if res > RESIDUAL_TOL:
        raise SolverError(
            f"the KKT solve has relative residual {res:.2e} > {RESIDUAL_TOL:.0e}: the system is "
            f"singular or too badly conditioned"
        )
