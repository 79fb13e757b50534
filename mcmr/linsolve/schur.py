"""Schur-complement solver: the energy factorised once, only the constraints solved per call.

The Hessian Q is the same for every morph step and linearisation; only the constraint rows C
(bones, then each frame's extra rows) and the right-hand sides change. So Q is factorised once,
in :meth:`SchurSolver.prepare` (banded Cholesky of its per-axis blocks: Q has no cross-axis
terms; identical axis blocks share one factor: all three with isotropic stiffness),
and each solve runs preconditioned conjugate gradients on the multipliers:

    (C Q^-1 C^T) lam = C Q^-1 c - h,    x = Q^-1 (c - C^T lam).

Preconditioner (:mod:`mcmr.linsolve.preconditioners`, ``solver.preconditioner``): by default
additive Schwarz over overlapping two-frame windows with the exact blocks of the Schur system;
it is rebuilt every :data:`REBUILD_EVERY` calls (a preconditioner a few linearisations old costs
hardly any extra iterations: docs/performance.md), and in between only for the frames whose
extra rows changed. ``lam`` is warm-started from the previous call's multipliers, slot by slot.
Rows padded to a common per-frame count are fixed at zero. Where rows hold one coordinate
of a joint over a run of frames (a planted foot's height), the iteration is deflated along
those runs (:mod:`mcmr.linsolve.coarse`, ``solver.coarse``). Iterations stop at the relative
residual ``rtol`` of the Schur system (exact solves use :data:`EXACT_RTOL`), so x meets the
constraints to that accuracy and is stationary by construction.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from mcmr.core.errors import ConfigError, LinearSolveError, SolverError
from mcmr.energy.operators import BoneLinearisation, FrameRows
from mcmr.energy.structure import MAX_FRAME_OFFSET
from mcmr.linsolve.base import KKTSolution
from mcmr.linsolve.coarse import Deflation, HeldChainCoarse
from mcmr.linsolve.preconditioners import PRECONDITIONERS, RowSet

EXACT_RTOL = 1e-12
"""Relative residual of the Schur system at which a solve counts as exact."""
MAX_CG_ITER = 2000
_pbtrs = sla.get_lapack_funcs("pbtrs", dtype=np.float64)
REBUILD_EVERY = 5
"""Calls between full preconditioner rebuilds (partial ones in between)."""


class SchurSolver:
    name = "schur"

    def __init__(self, preconditioner: str = "pairs", coarse: bool = True) -> None:
        if preconditioner not in PRECONDITIONERS:
            raise ConfigError(
                f"solver.preconditioner must be one of {sorted(PRECONDITIONERS)}, got "
                f"{preconditioner!r}"
            )
        self.precond = PRECONDITIONERS[preconditioner]()
        self.coarse = coarse  # deflation along held chains (self.deflator, from prepare)
        self.deflator: HeldChainCoarse | None = None
        self.Q: sp.csr_matrix | None = None
        self.lam_prev: np.ndarray | None = None
        self.cg_iterations: list[int] = []

    # ---------------------------------------------------------------- once per run
    @property
    def linear_iterations(self) -> int:
        return int(sum(self.cg_iterations))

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
        # Identical axis blocks share one factor (isotropic energy: all three; per-axis
        # stiffness: one each). group[a] is axis a's factor.
        self.groups: list[list[int]] = []
        for a in range(3):
            for g in self.groups:
                if (axes[g[0]] != axes[a]).nnz == 0:
                    g.append(a)
                    break
            else:
                self.groups.append([a])
        self.group = [next(i for i, g in enumerate(self.groups) if a in g) for a in range(3)]
        u = MAX_FRAME_OFFSET * m  # upper bandwidth over (frame, joint): same joint 2 frames on
        self.factors = []
        for g in self.groups:
            try:
                self.factors.append(
                    sla.cholesky_banded(_upper_band(axes[g[0]], u), lower=False, check_finite=False)
                )
            except np.linalg.LinAlgError:
                raise LinearSolveError(
                    "the energy Hessian is not positive definite (the schur solver needs every "
                    "motion pinned by the energy alone): use solver.kind=banded"
                ) from None
        self.precond.prepare(axes, self.factors, self.group, n, m)
        self.deflator = (
            HeldChainCoarse(lambda a, V: _pbtrs(self.factors[self.group[a]], V)[0], n, m)
            if self.coarse
            else None
        )
        self.Q, self.n, self.m, self.s = Q, n, m, s
        self.lam_prev = None
        self.cg_iterations = []
        self.builds = self.partial_builds = 0  # preconditioner builds this run
        self._prec_live: np.ndarray | None = None
        self._prec_X: np.ndarray | None = None
        self._prec_age = 0
        self._rows_padded = 0
        self.rows_changed = True  # the extra rows differ from the last call's (or are the first)

    def _qinv(self, v: np.ndarray) -> np.ndarray:
        """Q^-1 v for v (n, 3m) (frame, joint-major then axis); LAPACK pbtrs called directly
        (scipy's cho_solve_banded adds 0.1 ms of checks a call, 8% of the solve here)."""
        n, m = self.n, self.m
        V = v.reshape(n * m, 3)
        if len(self.groups) == 1:
            X, _ = _pbtrs(self.factors[0], V)
        else:
            X = np.empty_like(V)
            for g, f in zip(self.groups, self.factors, strict=True):
                X[:, g] = _pbtrs(f, V[:, g])[0]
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
        E0 = 0 if extra is None else extra.A.shape[1]
        # Never fewer extra-row slots than at the last call that had extra rows, so that rows
        # coming and going do not change the shapes back and forth (each forces a full rebuild).
        E = max(E0, self._rows_padded if E0 else 0)
        self._rows_padded = E
        R = B + E
        # All rows as one sparse (n R, 3 m n) matrix, row f R + r: bone rows have 6 entries.
        Hc = lin.H.tocoo()
        rows, cols, vals = [(Hc.row // B) * R + Hc.row % B], [Hc.col], [Hc.data]
        if E:
            if E > E0:
                pad = ((0, 0), (0, E - E0))
                extra = FrameRows(
                    np.pad(extra.A, pad + ((0, 0),)), np.pad(extra.r, pad), extra.count
                )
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

        rowset = RowSet(u, bones, extra.A if E else None, live)
        prec = self._preconditioner(rowset)
        defl = None if self.deflator is None else self.deflator.deflation(rowset, self.rows_changed)
        qc = self._qinv(c.reshape(n, s))
        b = np.where(live, (Cs @ qc.ravel()).reshape(n, R) - h, 0.0)
        lam = np.zeros((n, R))
        if self.lam_prev is not None:
            k = min(R, self.lam_prev.shape[1])
            lam[:, :k] = self.lam_prev[:, :k]
            lam = np.where(live, lam, 0.0)
        lam, its, rel = _pcg(op, prec, b, lam, rtol, defl)
        self.cg_iterations.append(its)
        if not np.isfinite(rel) or rel > max(rtol, EXACT_RTOL) * 10:
            raise LinearSolveError(
                f"the schur solve did not converge: relative residual {rel:.2e} after {its} "
                f"conjugate-gradient iterations (singular or badly conditioned constraints)"
            )
        self.lam_prev = lam
        x = qc - self._qinv(CsT @ lam.ravel())
        return KKTSolution(x.ravel(), lam[:, :B].ravel(), lam[:, B : B + E0])

    def _preconditioner(self, rows: RowSet):
        """The preconditioner of these rows. Rebuilt in full every REBUILD_EVERY calls or when
        the row count changes; otherwise only for the frames whose extra rows changed (rows
        come and go, and collision rows are re-linearised, a few frames at a time), so every
        frame's rows have passed the dependence test of a build."""
        live, X = rows.live, rows.X
        reshaped = self._prec_live is None or self._prec_live.shape != live.shape
        if not reshaped:  # the frames whose extra rows changed since the last call
            differs = (self._prec_live != live).any(axis=1)
            if X is not None:
                differs |= (self._prec_X != X).any(axis=(1, 2))
        self.rows_changed = reshaped or bool(differs.any())
        if reshaped or self._prec_age >= REBUILD_EVERY:
            self._prec, self._prec_age = self.precond.build(rows), 0
            self.builds += 1
        else:
            changed = np.flatnonzero(differs)
            if len(changed):
                self._prec = self.precond.build(rows, changed)
                self.partial_builds += 1
        self._prec_live, self._prec_X = live.copy(), None if X is None else X.copy()
        self._prec_age += 1
        return self._prec


def _pcg(
    op, prec, b: np.ndarray, x: np.ndarray, rtol: float, defl: Deflation | None = None
) -> tuple[np.ndarray, int, float]:
    """Preconditioned conjugate gradients from ``x``, deflated by ``defl`` if given (its start
    makes the residual orthogonal to the coarse vectors, its correction keeps the search
    directions S-orthogonal to them); returns (x, iterations, relative residual)."""
    bn = np.linalg.norm(b)
    if bn == 0.0:
        return np.zeros_like(b), 0, 0.0
    r = b - op(x)
    if defl is not None:
        x, r = defl.start(x, r)
    rel = np.linalg.norm(r) / bn
    z = prec(r)
    p = z.copy() if defl is None else defl.correct(z)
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
        p = (z if defl is None else defl.correct(z)) + (rz_new / rz) * p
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
