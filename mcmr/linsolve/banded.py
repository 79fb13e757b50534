"""Banded null-space solver: exact, linear in frames in time and memory.

Structure used (all checked in :meth:`BandedSolver.prepare`):
- Q couples a frame only to itself (dense 3m x 3m block: Laplacian, pin) and to the frames
  within two (acceleration), through *diagonal* blocks;
- the bone constraints of frame i involve only frame i's unknowns (H_i, B x 3m).

Per linearisation, each frame's constraints are eliminated with a QR of H_i^T: x_i = x_i^p +
N_i y_i with H_i N_i = 0, N_i orthonormal (3m x k, k = 3m - B). The reduced Hessian Z^T Q Z is
SPD and block-pentadiagonal in frames, so it is factorised by LAPACK's banded Cholesky (pbtrf,
bandwidth 3k - 1). Cost per solve O(n k^3), memory O(n k^2); no fill beyond the band.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from mcmr.core.errors import SolverError
from mcmr.energy.operators import BoneLinearisation, FrameRows
from mcmr.energy.structure import MAX_FRAME_OFFSET
from mcmr.linsolve.base import RESIDUAL_TOL, KKTSolution
from mcmr.linsolve.frames import frame_bases


class Reduced(NamedTuple):
    """One linearisation with each frame's constraints eliminated (:meth:`BandedSolver.reduce`):
    the frame bases Y, R, N and the reduced Hessian's band ``ab``."""

    Y: np.ndarray
    R: np.ndarray
    N: np.ndarray
    ab: np.ndarray


class BandedSolver:
    name = "banded"
    linear_iterations = 0  # direct

    def __init__(self) -> None:
        self.Q: sp.csr_matrix | None = None

    def prepare(self, Q: sp.csc_matrix, n_frames: int, n_joints: int) -> None:
        n, s = n_frames, 3 * n_joints
        Q = Q.tocsr()
        coo = Q.tocoo()
        fr, fc = coo.row // s, coo.col // s
        d = np.abs(fr - fc)
        off = d > 0
        if (d > MAX_FRAME_OFFSET).any() or (coo.row[off] % s != coo.col[off] % s).any():
            raise SolverError(
                "the banded solver needs frame couplings of at most two frames through diagonal "
                "blocks (acceleration); this energy has others: use solver.kind=reference"
            )
        on = ~off
        r, c = coo.row[on] % s, coo.col[on] % s
        if (r % 3 != c % 3).any():
            raise SolverError("the banded solver needs an energy without cross-axis terms")
        # Per-axis blocks of each frame: diag[i, a] is the (m x m) block of axis a.
        diag = np.zeros((n, 3, n_joints, n_joints))
        diag[fr[on], r % 3, r // 3, c // 3] = coo.data[on]
        offd = np.zeros((MAX_FRAME_OFFSET, n, s))
        for k in range(1, MAX_FRAME_OFFSET + 1):
            offd[k - 1, : n - k] = Q.diagonal(k * s).reshape(n - k, s) if n > k else 0.0
        self.Q, self.n, self.s, self.diag, self.offd = Q, n, s, diag, offd

    def _band(self, blocks: list[np.ndarray], k: int) -> np.ndarray:
        """LAPACK upper band storage (bandwidth 3k-1) of the block-pentadiagonal reduced Hessian.

        Entry (r, c), r <= c, goes to ab[u + r - c, c]; for the block of frames (f, f + off) and
        a fixed column q the rows p = 0..k-1 land on consecutive band rows.
        """
        n, u = self.n, 3 * k - 1
        ab = np.zeros((u + 1, n, k))
        for off, blk in enumerate(blocks):
            if n - off <= 0:
                continue
            for q in range(k):
                top = u - off * k - q
                rows = q + 1 if off == 0 else k  # diagonal blocks: upper triangle only
                ab[top : top + rows, off:, q] = blk[:, :rows, q].T
        return ab.reshape(u + 1, n * k)

    def bases(self, lin: BoneLinearisation, extra: FrameRows | None = None):
        """Per-frame QR of the constraint rows (:func:`mcmr.linsolve.frames.frame_bases`)."""
        if self.Q is None:
            raise SolverError("solver used before prepare()")
        return frame_bases(lin, extra)

    def reduce(
        self, lin: BoneLinearisation, extra: FrameRows | None = None, curv: np.ndarray | None = None
    ):
        """Eliminate each frame's constraints.

        Returns :class:`Reduced`: the bases of :meth:`bases`, and ``ab`` the reduced Hessian
        N^T (Q + C) N in LAPACK upper band storage (padded columns get a unit diagonal); C is
        the bones' curvature ``curv`` (:func:`curvature_apply`), within frames, or none.
        """
        Y, R, N, pad = self.bases(lin, extra)
        n, k = self.n, N.shape[2]
        Nt = np.ascontiguousarray(np.swapaxes(N, 1, 2))
        QN = np.empty_like(N)
        for a in range(3):  # Q has no cross-axis terms: one (m x m) product per axis
            QN[:, a::3] = self.diag[:, a] @ N[:, a::3]
        if curv is not None:
            QN += curvature_apply(curv, lin.bones, N)
        blocks = [Nt @ QN]
        for off in range(1, MAX_FRAME_OFFSET + 1):
            blocks.append((Nt[: n - off] * self.offd[off - 1, : n - off, None, :]) @ N[off:])
        ab = self._band(blocks, k)
        if pad.any():
            ab[-1, pad.ravel()] = 1.0
        return Reduced(Y=Y, R=R, N=N, ab=ab)

    def solve(
        self,
        c: np.ndarray,
        lin: BoneLinearisation,
        extra: FrameRows | None = None,
        rtol: float | None = None,
        curv: np.ndarray | None = None,
    ) -> KKTSolution:
        """See :class:`mcmr.linsolve.base.KKTSolver`; ``curv`` (n, B, 3, 3): the bones'
        curvature added to Q within each frame (an SQP step: :func:`bone_curvature`)."""
        del rtol  # exact
        n, s = self.n, self.s
        Y, R, N, ab = self.reduce(lin, extra, curv)

        def W(v: np.ndarray) -> np.ndarray:
            out = self.Q @ v
            if curv is not None:
                out = out + curvature_apply(curv, lin.bones, v.reshape(n, s, 1)).ravel()
            return out

        k = N.shape[2]
        B = lin.u.shape[1]
        h = np.broadcast_to(lin.lengths, (n, B))
        if extra is not None and extra.A.shape[1]:
            h = np.concatenate([h, extra.r], axis=1)
        xp = np.einsum("nij,nj->ni", Y, np.linalg.solve(np.swapaxes(R, 1, 2), h[..., None])[..., 0])
        try:
            cf = sla.cholesky_banded(ab, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            raise SolverError(
                "the reduced Hessian is not positive definite: the energy does not pin every "
                "motion the bone constraints allow (singular KKT system)"
            ) from None
        xp = xp.ravel()
        g = np.einsum("nik,ni->nk", N, (c - W(xp)).reshape(n, s)).ravel()
        y = sla.cho_solve_banded((cf, False), g, check_finite=False)
        x = xp + np.einsum("nik,nk->ni", N, y.reshape(n, k)).ravel()
        # Multipliers from the frame-wise stationarity: H_i^T lam_i = (c - W x)_i.
        r = (c - W(x)).reshape(n, s)
        lam = np.linalg.solve(R, np.einsum("nij,ni->nj", Y, r)[..., None])[..., 0]
        resid = r - np.einsum("nij,nj->ni", Y, np.einsum("nij,nj->ni", R, lam))
        rel = np.linalg.norm(resid) / max(np.linalg.norm(c), 1e-300)
        if not np.isfinite(rel) or rel > RESIDUAL_TOL:
            raise SolverError(f"the banded solve has relative residual {rel:.2e}")
        return KKTSolution(x, lam[:, :B].ravel(), lam[:, B:])


def bone_curvature(lin: BoneLinearisation, lam: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(n, B, 3, 3) the bone constraints' curvature, ``lam_b (I - u u^T) / |d_b|`` per frame and
    bone at positions ``x`` (n, m, 3), with multipliers ``lam`` (n B,) clipped at zero (a bone the
    energy stretches: its curvature is positive; one it compresses would make the Hessian
    indefinite and is left out). Added to Q it makes a linearised solve an SQP step."""
    n, B, _ = lin.u.shape
    d = np.linalg.norm(x[:, lin.bones[:, 0]] - x[:, lin.bones[:, 1]], axis=-1)  # (n, B)
    w = np.maximum(lam.reshape(n, B), 0.0) / d
    P = np.eye(3)[None, None] - lin.u[..., :, None] * lin.u[..., None, :]
    return w[..., None, None] * P


def curvature_apply(curv: np.ndarray, bones: np.ndarray, V: np.ndarray) -> np.ndarray:
    """C V for the curvature ``curv`` (n, B, 3, 3) and V (n, 3m, k): bone b's block acts on
    the difference of its two joints' rows."""
    n, s, k = V.shape
    Vj = V.reshape(n, s // 3, 3, k)
    D = Vj[:, bones[:, 0]] - Vj[:, bones[:, 1]]  # (n, B, 3, k)
    F = np.einsum("nbij,nbjk->nbik", curv, D)
    out = np.zeros_like(Vj)
    np.add.at(out, (slice(None), bones[:, 0]), F)
    np.add.at(out, (slice(None), bones[:, 1]), -F)
    return out.reshape(n, s, k)
