"""Preconditioners of the Schur system S = C Q^-1 C^T (multipliers, frame-major rows).

Both see the rows of one linearisation as a :class:`RowSet` and return ``apply(r) -> z`` for r
of shape (n, R). ``prepare`` runs once per retargeting run with Q's banded factors (one per group
of identical axis blocks; ``group[a]`` is axis a's); ``build(rows, frames)`` rebuilds only what
involves ``frames`` (whose extra rows changed) and keeps the rest.

- ``frame``: per frame, C_i Q_ii^-1 C_i^T with Q_ii frame i's own block of Q (block Jacobi with
  a local approximation of Q^-1). Cheap to build; blind to the coupling of frames through Q.
- ``pairs`` (default): additive Schwarz over overlapping two-frame windows with the *exact*
  blocks of S, from the blocks of Q^-1 within two frames (selected inversion of the factor,
  once per run). Measured on high_five at 2.0x (docs/performance.md): 2.3x fewer PCG
  iterations than ``frame`` on DB-WS, 4.6x on mcmr's method, whose no-slide term couples a
  planted foot across frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs

from mcmr.core.errors import DependentRowsError, LinearSolveError
from mcmr.linsolve.selected_inverse import block_band_inverse

potrf, trtri = get_lapack_funcs(("potrf", "trtri"), dtype=np.float64)

Apply = Callable[[np.ndarray], np.ndarray]


@dataclass
class RowSet:
    """The constraint rows of one linearisation, per frame: B bone rows then E extra rows.

    Attributes:
        u: (n, B, 3) bone directions; bone row b of frame i is u[i, b] . (x_child - x_parent).
        bones: (B, 2) (child, parent) joint indices.
        X: (n, E, 3m) extra rows over the frame's unknowns (joint-major, then axis) or None.
        live: (n, R) rows in use (padded extra rows are not; they are fixed at zero).
    """

    u: np.ndarray
    bones: np.ndarray
    X: np.ndarray | None
    live: np.ndarray

    @property
    def B(self) -> int:
        return self.u.shape[1]


def spd_inverse(P: np.ndarray) -> np.ndarray:
    """Inverses of SPD matrices (b, k, k): per matrix LAPACK potrf (P = U^T U) and trtri, then
    U^-1 U^-T in one batched product (exactly symmetric; 2.5x faster here than NumPy's batched
    LU inverse with a separate Cholesky test). LinearSolveError when one is (nearly) singular: a
    Cholesky pivot that keeps less than 1e-10 of its diagonal (round-off alone keeps ~1e-16)
    says the frame's rows are (nearly) dependent."""
    if not np.isfinite(P).all():
        raise LinearSolveError("the schur preconditioner has non-finite entries (NaN or inf rows)")
    Ui = np.empty_like(P)
    piv = np.zeros(P.shape[:2])
    for i, Pi in enumerate(P):
        c, info = potrf(Pi, lower=False)
        if info == 0:
            piv[i] = np.diagonal(c)
            Ui[i], _ = trtri(c, lower=False)
    d = np.diagonal(P, axis1=1, axis2=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        kept = np.where(d > 0, piv**2 / np.where(d > 0, d, 1.0), 0.0)
    if P.size and not kept.min() > 1e-10:
        raise DependentRowsError(
            "the constraint rows of a frame are linearly dependent (schur preconditioner singular)"
        )
    return Ui @ np.swapaxes(Ui, 1, 2)


def _unit_dead(P: np.ndarray, live: np.ndarray) -> np.ndarray:
    """Unit diagonal for the unused rows of each frame's own block (their entries are 0:
    unused extra rows are zero rows)."""
    f, r = np.nonzero(~live)
    P[f, r, r] = 1.0
    return P


class PairPreconditioner:
    """Additive Schwarz over the overlapping windows of frames (k, k+1), exact blocks of S.

    With Z = Q^-1, S's block of frames (i, j) is sum_a C_i,a Z_a[i, j] C_j,a^T. The bone rows
    are u-scaled differences of joints, so their part is (u_a u_a^T) * (G Z_a[i, j] G^T), G the
    fixed (bone x joint) difference operator: the bracket is built once per run, only the
    directions change per linearisation. Each window's inverse is kept as the 2 x 2 block
    formula's pieces: its first frame's block inverse, D^-1 O and the inverse Schur complement.
    """

    name = "pairs"

    def prepare(self, axes: list, factors: list, group: list[int], n: int, m: int) -> None:
        del axes
        self.group = group
        # Z[g][:, d]: blocks (k, k + d) of Q^-1 for axis group g, d = 0, 1 (2 only recurs).
        self.Z = [block_band_inverse(f, n, m, 2)[:, :2].copy() for f in factors]
        self.n, self.m = n, m
        self._bones: np.ndarray | None = None
        self._M: list | None = None
        self._GZ: list | None = None
        self._ZG: list | None = None

    def _bone_parts(self, bones: np.ndarray, extra: bool):
        """Per axis group: M = G Z G^T (n, 2, B, B) and, for extra rows, GZ = G Z
        (n, 2, B, m) and ZG = Z[:, 1] G^T (n, m, B); fixed per run, computed when first
        needed."""
        if self._M is None or not np.array_equal(self._bones, bones):
            ch, pa = bones[:, 0], bones[:, 1]
            self._M = []
            for Z in self.Z:
                GZ = Z[:, :, ch] - Z[:, :, pa]
                self._M.append(GZ[..., ch] - GZ[..., pa])
            self._bones, self._GZ = bones.copy(), None
        if extra and self._GZ is None:
            ch, pa = bones[:, 0], bones[:, 1]
            self._GZ = [Z[:, :, ch] - Z[:, :, pa] for Z in self.Z]
            self._ZG = [Z[:, 1][:, :, ch] - Z[:, 1][:, :, pa] for Z in self.Z]
        return self._M, self._GZ, self._ZG

    def blocks(self, rows: RowSet, f, w0, w1) -> tuple[np.ndarray, np.ndarray]:
        """S's diagonal blocks (k, k) for the frames ``f`` and its blocks (k, k + 1) for the
        window starts ``w0`` (``w1`` = w0 + 1); each an index array or slice."""
        u, B, X, live = rows.u, rows.B, rows.X, rows.live
        R = live.shape[1]
        E = 0 if X is None else X.shape[1]
        M, GZ, ZG = self._bone_parts(rows.bones, E > 0)
        uf, u0, u1 = u[f], u[w0], u[w1]
        D = np.zeros((len(uf), R, R))
        O = np.zeros((len(u0), R, R))
        for i in range(len(self.Z)):  # bone rows: direction products times G Z G^T
            ax = [a for a in range(3) if self.group[a] == i]
            g, g0, g1 = uf[:, :, ax], u0[:, :, ax], u1[:, :, ax]
            D[:, :B, :B] += (g @ np.swapaxes(g, 1, 2)) * M[i][f, 0]
            O[:, :B, :B] += (g0 @ np.swapaxes(g1, 1, 2)) * M[i][w0, 1]
        for a in range(3 if E else 0):  # extra rows, axis by axis
            i = self.group[a]
            Xa = np.ascontiguousarray(X[:, :, a::3])  # (n, E, m)
            Xf, X0, X1 = Xa[f], Xa[w0], Xa[w1]
            Z0, Z1 = self.Z[i][f, 0], self.Z[i][w0, 1]
            D[:, :B, B:] += (GZ[i][f, 0] @ np.swapaxes(Xf, 1, 2)) * uf[:, :, a, None]
            D[:, B:, B:] += Xf @ Z0 @ np.swapaxes(Xf, 1, 2)
            O[:, :B, B:] += (GZ[i][w0, 1] @ np.swapaxes(X1, 1, 2)) * u0[:, :, a, None]
            O[:, B:, :B] += (X0 @ ZG[i][w0]) * u1[:, None, :, a]
            O[:, B:, B:] += X0 @ Z1 @ np.swapaxes(X1, 1, 2)
        if E:
            D[:, B:, :B] = np.swapaxes(D[:, :B, B:], 1, 2)
        return _unit_dead(D, live[f]), O

    def build(self, rows: RowSet, frames: np.ndarray | None = None) -> Apply:
        """Build for ``rows``; with ``frames``, only the windows containing those frames are
        rebuilt (each window's data are its own, so the others stay valid)."""
        n = rows.live.shape[0]
        if n == 1:
            Dinv = spd_inverse(self.blocks(rows, slice(None), slice(0), slice(0))[0])
            return lambda r: np.matmul(Dinv, r[..., None])[..., 0]
        # Window k = frames (k, k+1), W_k = [[D_k, O_k], [O_k^T, D_k+1]]; with F = D_k^-1 O_k
        # and T = D_k+1 - O_k^T F (SPD iff W_k is): W_k^-1 [r_k; r_k+1] = [y - F t; t],
        # y = D_k^-1 r_k, t = T^-1 (r_k+1 - F^T r_k).
        if frames is None:
            D, O = self.blocks(rows, slice(None), slice(0, n - 1), slice(1, n))
            D0, D1, k = D[:-1], D[1:], slice(None)
            self.Dinv = np.empty((n - 1,) + D.shape[1:])
            self.F, self.Tinv = np.empty_like(self.Dinv), np.empty_like(self.Dinv)
        else:
            k = np.unique(np.concatenate([frames - 1, frames]).clip(0, n - 2))
            both = np.concatenate([k, k + 1])
            D, O = self.blocks(rows, both, k, k + 1)
            D0, D1 = D[: len(k)], D[len(k) :]
        self.Dinv[k] = Dinv = spd_inverse(D0)
        self.F[k] = F = Dinv @ O
        self.Tinv[k] = spd_inverse(D1 - np.swapaxes(O, 1, 2) @ F)

        def apply(r: np.ndarray) -> np.ndarray:
            Ftr = np.matmul(r[:-1, None, :], self.F)[:, 0]  # F^T r_k, F read as stored
            t = np.matmul(self.Tinv, (r[1:] - Ftr)[..., None])
            z = np.empty_like(r)
            z[:-1] = np.matmul(self.Dinv, r[:-1, :, None])[..., 0]
            z[:-1] -= np.matmul(self.F, t)[..., 0]
            z[-1] = 0.0
            z[1:] += t[..., 0]
            return z

        return apply


class FramePreconditioner(PairPreconditioner):
    """Block Jacobi over frames with P_i = C_i Q_ii^-1 C_i^T (Q_ii: frame i's own block of Q):
    the pairs preconditioner's frame blocks, with Q_ii^-1 in place of the blocks of Q^-1 and
    no windows."""

    name = "frame"

    def prepare(self, axes: list, factors: list, group: list[int], n: int, m: int) -> None:
        self.group, self.n, self.m = group, n, m
        self.Z = []
        for g in range(len(factors)):  # each axis group's frame blocks of Q, inverted
            c = axes[group.index(g)].tocoo()  # canonical: no duplicate entries
            fr = c.row // m
            own = fr == c.col // m
            Z = np.zeros((n, 2, m, m))  # [:, 1] (the next frame) stays 0: no windows
            Z[fr[own], 0, c.row[own] % m, c.col[own] % m] = c.data[own]
            Z[:, 0] = np.linalg.inv(Z[:, 0])
            self.Z.append(Z)
        self._bones = self._M = self._GZ = self._ZG = None

    def build(self, rows: RowSet, frames: np.ndarray | None = None) -> Apply:
        """Build for ``rows``; with ``frames``, only those frames' blocks are rebuilt."""
        f = slice(None) if frames is None else frames
        P = self.blocks(rows, f, slice(0), slice(0))[0]
        if frames is None:
            self.Pinv = np.empty_like(P)
        self.Pinv[f] = spd_inverse(P)  # applied tens of times: one product beats two solves

        def apply(r: np.ndarray) -> np.ndarray:
            return np.matmul(self.Pinv, r[..., None])[..., 0]

        return apply


PRECONDITIONERS = {"frame": FramePreconditioner, "pairs": PairPreconditioner}
