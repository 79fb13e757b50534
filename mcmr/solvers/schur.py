"""Schur-complement solver: the energy factorised once, only the constraints solved per call.

The Hessian Q is the same for every morph step and linearisation; only the constraint rows C
(bones, then each frame's extra rows) and the right-hand sides change. So Q is factorised once,
in :meth:`SchurSolver.prepare` (banded Cholesky of its per-axis blocks: Q has no cross-axis
terms, and with isotropic stiffness the three are identical and one factor serves all three),
and each solve runs preconditioned conjugate gradients on the multipliers:

    (C Q^-1 C^T) lam = C Q^-1 c - h,    x = Q^-1 (c - C^T lam).

Preconditioner: per frame, ``P_i = C_i Q_ii^-1 C_i^T`` with Q_ii frame i's own (3m x 3m) block
(its inverse computed once), factorised by a batched Cholesky. ``lam`` is warm-started from the
previous call's multipliers of the same rows. Rows padded to a common per-frame count are
fixed at zero. Iterations stop at the relative residual ``rtol`` of the Schur system (exact
solves use :data:`EXACT_RTOL`), so x meets the constraints to that accuracy and is stationary
by construction.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from mcmr.energy import BoneLinearisation, FrameRows
from mcmr.errors import SolverError
from mcmr.solvers.base import KKTSolution

MAX_FRAME_OFFSET = 2
EXACT_RTOL = 1e-12
"""Relative residual of the Schur system at which a solve counts as exact."""
MAX_CG_ITER = 2000


class SchurSolver:
    name = "schur"

    def __init__(self) -> None:
        self.Q: sp.csr_matrix | None = None
        self.lam_prev: np.ndarray | None = None
        self.cg_iterations: list[int] = []

    # ---------------------------------------------------------------- once per run
    def prepare(self, Q: sp.csc_matrix, n_frames: int, n_joints: int) -> None:
        n, m = n_frames, n_joints
        s = 3 * m
        Q = Q.tocsr()
        coo = Q.tocoo()
        if (coo.row % 3 != coo.col % 3).any():
            raise SolverError("the schur solver needs an energy without cross-axis terms")
        if (np.abs(coo.row // s - coo.col // s) > MAX_FRAME_OFFSET).any():
            raise SolverError(
                "the schur solver needs frame couplings of at most two frames: use "
                "solver.kind=reference"
            )
        # Per-axis matrices over (frame, joint): unknown 3 (i m + j) + a -> i m + j.
        axes = [Q[a::3, a::3].tocsr() for a in range(3)]
        same = all((axes[0] != axes[a]).nnz == 0 for a in (1, 2))
        u = MAX_FRAME_OFFSET * m  # upper bandwidth over (frame, joint): same joint 2 frames on
        self.factors = []
        for a in range(1 if same else 3):
            try:
                self.factors.append(
                    sla.cholesky_banded(_upper_band(axes[a], u), lower=False, check_finite=False)
                )
            except np.linalg.LinAlgError:
                raise SolverError(
                    "the energy Hessian is not positive definite (the schur solver needs every "
                    "motion pinned by the energy alone): use solver.kind=banded"
                ) from None
        self.same_axes = same
        # Each frame's own per-axis (m x m) block, inverted: the preconditioner's Q_ii^-1.
        blocks = np.zeros((3, n, m, m))
        for a in range(3):
            c = axes[a].tocoo()  # canonical: no duplicate entries
            fr = c.row // m
            own = fr == c.col // m
            blocks[a, fr[own], c.row[own] % m, c.col[own] % m] = c.data[own]
        self.block_inv = np.linalg.inv(blocks)  # (3, n, m, m)
        self.Q, self.n, self.m, self.s = Q, n, m, s
        self.lam_prev = None
        self.cg_iterations = []
        self._G: np.ndarray | None = None
        self._G_bones: np.ndarray | None = None

    def _bone_blocks(self, bones: np.ndarray) -> np.ndarray:
        """(3, n, B, B): per axis and frame, (e_c - e_p)^T Q_ii^-1 (e_c' - e_p') for the bone
        pairs (c, p), (c', p'); the bones are the same at every call of a run."""
        if self._G is None or not np.array_equal(self._G_bones, bones):
            ch, pa = bones[:, 0], bones[:, 1]
            K = self.block_inv
            Kc = K[..., ch] - K[..., pa]  # (3, n, m, B): Q_ii^-1 (e_c - e_p)
            self._G = Kc[:, :, ch] - Kc[:, :, pa]
            self._G_bones = bones.copy()
        return self._G

    def _qinv(self, v: np.ndarray) -> np.ndarray:
        """Q^-1 v for v (n, 3m) (frame, joint-major then axis)."""
        n, m = self.n, self.m
        V = v.reshape(n * m, 3)
        if self.same_axes:
            X = sla.cho_solve_banded((self.factors[0], False), V, check_finite=False)
        else:
            X = np.column_stack(
                [
                    sla.cho_solve_banded((f, False), V[:, a], check_finite=False)
                    for a, f in enumerate(self.factors)
                ]
            )
        return X.reshape(n, 3 * m)

    # ---------------------------------------------------------------- per linearisation
    def solve(
        self,
        c: np.ndarray,
        lin: BoneLinearisation,
        extra: FrameRows | None = None,
        rtol: float | None = None,
    ) -> KKTSolution:
        if self.Q is None:
            raise SolverError("solver used before prepare()")
        n, s = self.n, self.s
        rtol = EXACT_RTOL if rtol is None else rtol
        bones, u = lin.bones, lin.u  # u: (n, B, 3)
        B = u.shape[1]
        h = np.broadcast_to(lin.lengths, (n, B))
        E = 0 if extra is None else extra.A.shape[1]
        R = B + E
        # All rows as one sparse (n R, 3 m n) matrix, row f R + r: bone rows have 6 entries.
        Hc = lin.H.tocoo()
        rows, cols, vals = [(Hc.row // B) * R + Hc.row % B], [Hc.col], [Hc.data]
        if E:
            h = np.concatenate([h, extra.r], axis=1)
            live = np.arange(R)[None, :] < (B + extra.count)[:, None]
            f, e, col = np.nonzero(extra.A)
            rows.append(f * R + B + e), cols.append(f * s + col), vals.append(extra.A[f, e, col])
        else:
            live = np.ones((n, B), dtype=bool)
        Cs = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n * R, n * s),
        )
        CsT = Cs.T.tocsr()

        def op(lam: np.ndarray) -> np.ndarray:  # (n, R) -> C Q^-1 C^T lam (dead rows are 0)
            return (Cs @ self._qinv(CsT @ lam.ravel()).ravel()).reshape(n, R)

        # Preconditioner P_i = C_i Q_ii^-1 C_i^T (dead rows: identity). Bone rows from the
        # bone-pair blocks of Q_ii^-1 (fixed per run, gathered once) and the directions.
        G = self._bone_blocks(bones)  # (3, n, B, B)
        P = np.zeros((n, R, R))
        for a in range(3):
            P[:, :B, :B] += u[:, :, None, a] * u[:, None, :, a] * G[a]
        if E:
            ch, pa = bones[:, 0], bones[:, 1]
            for a in range(3):
                K = self.block_inv[a]  # (n, m, m)
                CbK = u[:, :, a, None] * (K[:, ch] - K[:, pa])  # (n, B, m): bone rows x K
                Xa = extra.A[:, :, a::3]  # (n, E, m)
                P[:, :B, B:] += CbK @ np.swapaxes(Xa, 1, 2)
                P[:, B:, B:] += Xa @ K @ np.swapaxes(Xa, 1, 2)
            P[:, B:, :B] = np.swapaxes(P[:, :B, B:], 1, 2)
            P = np.where(live[:, :, None] & live[:, None, :], P, 0.0)
            f, r = np.nonzero(~live)
            P[f, r, r] = 1.0
        # P is SPD unless a frame's rows are (nearly) dependent: a Cholesky pivot that keeps
        # less than 1e-10 of its diagonal says so (round-off alone keeps ~1e-16 of it).
        try:
            L = np.linalg.cholesky(P)
            ok = (np.diagonal(L, axis1=1, axis2=2) ** 2 / np.diagonal(P, axis1=1, axis2=2)).min()
        except np.linalg.LinAlgError:
            ok = 0.0
        if not ok > 1e-10:
            raise SolverError(
                "the constraint rows of a frame are linearly dependent (schur preconditioner "
                "singular)"
            )
        Pinv = np.linalg.inv(P)  # applied ~30-100 times: one product beats two solves

        def prec(r: np.ndarray) -> np.ndarray:
            return np.matmul(Pinv, r[..., None])[..., 0]

        qc = self._qinv(c.reshape(n, s))
        b = np.where(live, (Cs @ qc.ravel()).reshape(n, R) - h, 0.0)
        lam = np.zeros((n, R))
        if self.lam_prev is not None and self.lam_prev.shape[0] == n:
            k = min(R, self.lam_prev.shape[1])
            lam[:, :k] = self.lam_prev[:, :k]
            lam = np.where(live, lam, 0.0)
        lam, its, rel = _pcg(op, prec, b, lam, rtol)
        self.cg_iterations.append(its)
        if not np.isfinite(rel) or rel > max(rtol, EXACT_RTOL) * 10:
            raise SolverError(
                f"the schur solve did not converge: relative residual {rel:.2e} after {its} "
                f"conjugate-gradient iterations (singular or badly conditioned constraints)"
            )
        self.lam_prev = lam
        x = qc - self._qinv(CsT @ lam.ravel())
        return KKTSolution(x.ravel(), lam[:, :B].ravel(), lam[:, B:])


def _pcg(op, prec, b: np.ndarray, x: np.ndarray, rtol: float):
    """Preconditioned conjugate gradients from ``x``; returns (x, iterations, relative
    residual)."""
    bn = np.linalg.norm(b)
    if bn == 0.0:
        return np.zeros_like(b), 0, 0.0
    r = b - op(x)
    rel = np.linalg.norm(r) / bn
    z = prec(r)
    p = z.copy()
    rz = float(np.vdot(r, z))
    its = 0
    while rel > rtol and its < MAX_CG_ITER:
        Ap = op(p)
        alpha = rz / float(np.vdot(p, Ap))
        x = x + alpha * p
        r = r - alpha * Ap
        rel = np.linalg.norm(r) / bn
        its += 1
        if rel <= rtol:
            break
        z = prec(r)
        rz_new = float(np.vdot(r, z))
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, its, rel


def _upper_band(A: sp.csr_matrix, u: int) -> np.ndarray:
    """LAPACK upper band storage of the symmetric matrix A with upper bandwidth u."""
    N = A.shape[0]
    coo = sp.triu(A).tocoo()
    if (coo.col - coo.row > u).any():
        raise SolverError("the energy's bandwidth exceeds the schur solver's assumption")
    ab = np.zeros((u + 1, N))
    ab[u + coo.row - coo.col, coo.col] = coo.data
    return ab
