"""Deflation of the Schur system's conjugate gradients along held chains (``solver.coarse``).

Why. A planted foot's height is a hard row on every frame of its stance, and the no-slide
term (weight 1000) ties the foot from frame to frame across it. Through Q^-1 those rows are
coupled over the whole stance and beyond (the body is only weakly pinned), which overlapping
two-frame windows cannot see. Measured on handshake with A at 2.0x (docs/performance.md): the
windows leave 53 eigenvalues of the preconditioned system above 5 (up to 84; the bulk lies in
[0.9, 3]), their eigenvectors smooth along the stances on those rows; PCG needs 28 iterations
a linearisation where DB-WS, without the term, needs 16.

What. A *held chain* is a run of at least :data:`MIN_CHAIN` consecutive frames on which a live
row holds one coordinate (one nonzero: a planted height, a floor or lift row) of the same
(joint, axis). Each chain is one coarse vector w_c over its rows, weighted by 1 / coefficient
so that C^T w_c = t_c, the unit indicator of that coordinate on those frames. Then

    S w_c = C (Q^-1 t_c),   E = W^T S W = T^T Q^-1 T,

so ``Q^-1 t_c`` is solved once per chain (cached: floor rows come and go), E is exact, SPD and
independent of the linearisation, and S W follows each linearisation's rows exactly (its bone
rows' part every call, its extra rows' part when they change). PCG is deflated by W (Saad,
Yeung, Erhel and Guyomarc'h 2000): the start removes the residual's part on W, and every
search direction is kept S-orthogonal to W, at one product with (S W)^T per iteration. The
balancing (Neumann-Neumann) preconditioner around the windows needs the same iterations and
two such products. S W must be exact: Q^-1 t_c cut off 32 frames past its chain multiplied
the iterations by 3 to 7 (docs/performance.md), so it is dense, n R x K. At most
:data:`MAX_CHAINS` chains are used, the longest.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from mcmr.linsolve.preconditioners import RowSet

MIN_CHAIN = 8
"""Frames a held chain needs to become a coarse vector (3 and 16 measured: 3 costs as many
iterations and more set-up, 16 more iterations on some clips; docs/performance.md)."""
MAX_CHAINS = 48
"""Coarse vectors at most (the longest chains)."""

log = logging.getLogger("mcmr")

Chain = tuple[int, np.ndarray, np.ndarray, np.ndarray]
"""(column over a frame's unknowns 3 j + a, frames, extra-row slots, coefficients)."""


class HeldChainCoarse:
    """The held chains of a Schur system's rows and the deflation they give.

    Args:
        solve_axis: ``solve_axis(a, V) -> Q_a^-1 V`` for V (n m, k) over (frame, joint) of
            axis a (Q has no cross-axis terms).
        n, m: frames and joints.
    """

    def __init__(self, solve_axis: Callable[[int, np.ndarray], np.ndarray], n: int, m: int):
        self.solve_axis, self.n, self.m = solve_axis, n, m
        self.size = 0  # coarse vectors of the last call (0: none)
        self._Y: dict[tuple[int, int, int], np.ndarray] = {}  # (col, first, last) -> (n, m)
        # For the current set of chains (ordered by axis): their key, the bones, E^-1 (K, K),
        # Y stacked (n, m, K), its bone differences (K, n, B), axis a's columns
        # [axes[a], axes[a + 1]).
        self._key: tuple | None = None
        self._bones: np.ndarray | None = None
        self._Einv: np.ndarray | None = None
        self._Ys = self._dY = np.zeros(0)
        self._axes: list[int] = []
        # For the extra rows of the last call: W as a gather, (S W)^T (K, n, R).
        self._W: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._SWt = np.zeros(0)

    def chains(self, rows: RowSet) -> list[Chain]:
        """Held chains of ``rows``: (column over the frame's unknowns, frames, extra-row
        slots, coefficients) each, longest first, at most :data:`MAX_CHAINS`."""
        X = rows.X
        if X is None or X.shape[0] < MIN_CHAIN:
            return []
        nz = X != 0
        single = (nz.sum(axis=2) == 1) & rows.live[:, rows.B :]
        f, e = np.nonzero(single)
        if not len(f):
            return []
        col = np.argmax(nz[f, e], axis=1)
        order = np.lexsort((f, col))
        f, e, col = f[order], e[order], col[order]
        new = np.r_[True, (np.diff(col) != 0) | (np.diff(f) != 1)]
        starts = np.flatnonzero(new)
        ends = np.r_[starts[1:], len(f)]
        out = []
        for s0, s1 in zip(starts, ends, strict=True):
            if s1 - s0 >= MIN_CHAIN:
                out.append((int(col[s0]), f[s0:s1], e[s0:s1], X[f[s0:s1], e[s0:s1], col[s0]]))
        out.sort(key=lambda c: -len(c[1]))
        return out[:MAX_CHAINS]

    def _coarse_matrix(self, chains: list[Chain], bones: np.ndarray) -> None:
        """For the chains (ordered by axis): Q^-1 t_c (cached per chain), and, when the set of
        chains changed, E^-1 (None if E is not numerically SPD), Y and its bone differences."""
        n, m = self.n, self.m
        keys = tuple((c[0], int(c[1][0]), int(c[1][-1])) for c in chains)
        if keys == self._key and np.array_equal(bones, self._bones):
            return
        axis = np.array([k[0] % 3 for k in keys])
        if np.any(np.diff(axis) < 0):
            raise ValueError("held chains must be ordered by axis")
        if len(self._Y) > 2 * MAX_CHAINS:  # chains that came and went: keep the current ones
            self._Y = {k: self._Y[k] for k in keys if k in self._Y}
        missing = [k for k in keys if k not in self._Y]
        for a in range(3):
            todo = [k for k in missing if k[0] % 3 == a]
            if not todo:
                continue
            T = np.zeros((n, m, len(todo)))
            for i, (col, f0, f1) in enumerate(todo):
                T[f0 : f1 + 1, col // 3, i] = 1.0
            Y = self.solve_axis(a, T.reshape(n * m, len(todo))).reshape(n, m, len(todo))
            for i, k in enumerate(todo):
                self._Y[k] = Y[:, :, i].copy()
        Ys = np.stack([self._Y[k] for k in keys], axis=-1)  # (n, m, K)
        E = np.stack([Ys[f0 : f1 + 1, col // 3].sum(axis=0) for col, f0, f1 in keys])
        E *= axis[:, None] == axis[None, :]  # no cross-axis terms in Q
        E = 0.5 * (E + E.T)
        try:  # SPD: distinct coordinates, Q^-1 SPD
            self._Einv = sla.cho_solve(sla.cho_factor(E), np.eye(len(keys)))
        except np.linalg.LinAlgError:  # only by round-off: solve without deflation
            log.debug("held chains: the coarse matrix is not positive definite; no deflation")
            self._Einv = None
        self._Ys = Ys
        self._dY = np.ascontiguousarray(np.moveaxis(Ys[:, bones[:, 0]] - Ys[:, bones[:, 1]], 2, 0))
        self._axes = [int(np.searchsorted(axis, a)) for a in range(4)]
        self._key, self._bones = keys, bones.copy()

    def deflation(self, rows: RowSet, changed: bool) -> Deflation | None:
        """The deflation of these rows' Schur system along their held chains (None: no
        chain). ``changed``: whether the extra rows (X, live) differ from the last call's
        (True on the first); where they do not, the chains, W and the extra rows' part of S W
        are reused (the bones are the run's). The bone rows' part follows the directions every
        call."""
        if changed:
            self._W = None
            chains = sorted(self.chains(rows), key=lambda c: c[0] % 3)  # stable: longest first
            if chains:
                self._coarse_matrix(chains, rows.bones)
            if not chains or self._Einv is None:
                self.size = 0
                return None
            self.size = K = len(chains)
            n, B = self.n, rows.B
            R = rows.live.shape[1]
            # W as a gather: row (flat over (n, R)), its chain, its weight 1 / coefficient.
            self._W = (
                np.concatenate([c[1] * R + B + c[2] for c in chains]),
                np.repeat(np.arange(K), [len(c[1]) for c in chains]),
                np.concatenate([1.0 / c[3] for c in chains]),
            )
            # (S W)^T = (C Y)^T on each chain's axis: extra rows X_a Y here, bone rows below.
            self._SWt = np.zeros((K, n, R))
            for a in range(3):
                sl = slice(self._axes[a], self._axes[a + 1])
                if sl.start < sl.stop:
                    XY = rows.X[:, :, a::3] @ self._Ys[:, :, sl]  # (n, E, Ka)
                    self._SWt[sl, :, B:] = np.moveaxis(XY, 2, 0)
            self._SWt[:, :, B:] *= rows.live[None, :, B:]
        if self._W is None:
            return None
        for a in range(3):  # bone rows: u_a (Y[child] - Y[parent])
            sl = slice(self._axes[a], self._axes[a + 1])
            if sl.start < sl.stop:
                self._SWt[sl, :, : rows.B] = rows.u[None, :, :, a] * self._dY[sl]
        K = len(self._SWt)
        return Deflation(*self._W, self._SWt.reshape(K, -1), self._Einv)


@dataclass
class Deflation:
    """Deflated conjugate gradients' data (Saad, Yeung, Erhel and Guyomarc'h 2000) for a
    Schur system over multipliers (n, R): the K coarse vectors W as a gather (``row``: flat
    index over (n, R); ``col``: its vector; ``val``: its weight), ``SWt`` = (S W)^T (K, n R)
    and ``Einv`` = (W^T S W)^-1 (K, K)."""

    row: np.ndarray
    col: np.ndarray
    val: np.ndarray
    SWt: np.ndarray
    Einv: np.ndarray

    def _scatter(self, a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """W a (K,) as an array of ``shape``."""
        out = np.zeros(shape).ravel()
        out[self.row] = self.val * a[self.col]
        return out.reshape(shape)

    def start(self, x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x + W E^-1 W^T r and its residual r - S W E^-1 W^T r, for x and its residual r
        (n, R): W^T r = 0 from then on."""
        K = len(self.Einv)
        a = self.Einv @ np.bincount(self.col, weights=self.val * r.ravel()[self.row], minlength=K)
        return x + self._scatter(a, x.shape), r - (a @ self.SWt).reshape(r.shape)

    def correct(self, z: np.ndarray) -> np.ndarray:
        """z - W E^-1 (S W)^T z for a preconditioned residual z (n, R): the search direction
        kept S-orthogonal to W."""
        zv = z.ravel().copy()
        zv[self.row] -= self.val * (self.Einv @ (self.SWt @ zv))[self.col]
        return zv.reshape(z.shape)
