"""Per-frame bases of the constraint rows: the null space every frame-wise solve works in.

The bone rows of frame i and its extra rows (contacts, floor, collisions) involve frame i's
unknowns only, so one QR per frame, ``H_i^T = [Y_i N_i] [R_i; 0]``, gives a particular solution
(through Y_i, R_i) and the free directions N_i.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mcmr.core.errors import DependentRowsError, SolverError
from mcmr.energy.operators import BoneLinearisation, FrameRows


class FrameBases(NamedTuple):
    """Per-frame QR bases of the constraint rows, H_i^T = [Y_i N_i] [R_i; 0] (shapes in
    :func:`frame_bases`)."""

    Y: np.ndarray
    R: np.ndarray
    N: np.ndarray
    pad: np.ndarray


def frame_bases(lin: BoneLinearisation, extra: FrameRows | None = None) -> FrameBases:
    """Per frame, a QR of the frame's constraint rows: bone rows, then its extra rows.

    Returns :class:`FrameBases` (Y, R, N, pad): H_i^T = [Y_i N_i] [R_i; 0]. Frames with fewer
    extra rows than the most are padded so that every frame has the same shapes: Y (n, s, B+E) and R
    (n, B+E, B+E) with zero columns and an identity past the frame's rows; N (n, s, k),
    k = s - B, with zero columns past k - E_i, which ``pad`` (n, k) marks.
    """
    Hb = lin.frame_blocks()  # (n, B, s)
    n, B, s = Hb.shape
    E = 0 if extra is None else extra.A.shape[1]
    k = s - B
    counts = np.zeros(n, dtype=np.int64) if extra is None else extra.count
    if E == 0:  # the paper's problem: one batched QR
        Qf, Rf = np.linalg.qr(np.swapaxes(Hb, 1, 2), mode="complete")
        Y, N, R = Qf[:, :, :B], np.ascontiguousarray(Qf[:, :, B:]), Rf[:, :B, :]
    else:
        Y, N = np.zeros((n, s, B + E)), np.zeros((n, s, k))
        R = np.broadcast_to(np.eye(B + E), (n, B + E, B + E)).copy()
        for e in np.unique(counts):
            fr = np.flatnonzero(counts == e)
            if B + e >= s:
                raise SolverError(
                    f"frame {fr[0]} has {B + e} constraint rows for {s} unknowns: no freedom"
                )
            H = np.concatenate([Hb[fr], extra.A[fr, :e]], axis=1)
            Qf, Rf = np.linalg.qr(np.swapaxes(H, 1, 2), mode="complete")
            Y[fr, :, : B + e], R[fr, : B + e, : B + e] = Qf[:, :, : B + e], Rf[:, : B + e]
            N[fr, :, : s - B - e] = Qf[:, :, B + e :]
    small = np.abs(np.diagonal(R, axis1=1, axis2=2)) < 1e-12
    if small.any():
        f, row = np.argwhere(small)[0]
        what = "bone" if row < B else "contact/floor/collision"
        raise DependentRowsError(
            f"the constraints of frame {f} are linearly dependent (a {what} row, "
            f"{row} of {B + int(counts[f])})"
        )
    pad = np.arange(k)[None, :] >= (k - counts)[:, None]
    return FrameBases(Y=Y, R=R, N=N, pad=pad)


def row_space_bases(lin: BoneLinearisation, extra: FrameRows | None = None) -> np.ndarray:
    """(n, s, B+E): per frame, an orthonormal basis of the span of its constraint rows (zero
    columns past the frame's rows), by a reduced QR: what a projection onto the rows needs,
    without :func:`frame_bases`' null-space columns (a third of the memory at 40 joints)."""
    Hb = lin.frame_blocks()  # (n, B, s)
    n, B, s = Hb.shape
    E = 0 if extra is None else extra.A.shape[1]
    if E == 0:
        return np.linalg.qr(np.swapaxes(Hb, 1, 2), mode="reduced")[0]
    Y = np.zeros((n, s, B + E))
    for e in np.unique(extra.count):
        fr = np.flatnonzero(extra.count == e)
        H = np.concatenate([Hb[fr], extra.A[fr, :e]], axis=1)
        Y[fr, :, : B + e] = np.linalg.qr(np.swapaxes(H, 1, 2), mode="reduced")[0]
    return Y


DEPENDENT_TOL = 1e-4
"""An extra row whose part outside the span of its frame's bone rows and earlier extra rows is
smaller than this fraction of its norm is dependent on them, and dropped (the schur solver's
preconditioner calls a frame singular below about 1e-5)."""


def independent_rows(
    lin: BoneLinearisation, extra: FrameRows, tol: float = DEPENDENT_TOL
) -> tuple[FrameRows, np.ndarray]:
    """``extra`` without the rows that depend on their frame's bone rows and earlier rows (a
    floor row and a contact row on one joint, the collision rows of adjacent bones, a
    collision row along a planted joint's vertical): they add nothing when consistent and
    cannot be met when not, and they make the per-frame systems singular. Rows keep their
    order (earlier rows win: contacts, then floor, lift, collisions).

    Returns the kept rows and ``keep`` (n, E): True for the slots of ``extra`` kept; a kept
    slot's row is in the new rows at its rank among the frame's kept slots.
    """
    n, E, s = extra.A.shape
    used = extra.mask()
    keep = used.copy()
    frames = np.flatnonzero(extra.count > 0)
    if not len(frames):
        return extra, keep
    Hb = lin.frame_blocks()[frames]  # (F, B, s)
    Qb = np.linalg.qr(np.swapaxes(Hb, 1, 2), mode="reduced")[0]  # (F, s, B)
    A = extra.A[frames]
    P = A - np.einsum("fsb,feb->fes", Qb, np.einsum("fes,fsb->feb", A, Qb))
    norm = np.linalg.norm(A, axis=2)
    basis = np.zeros((len(frames), E, s))
    for e in range(E):
        b = basis[:, :e]
        v = P[:, e] - np.einsum("fks,fk->fs", b, np.einsum("fks,fs->fk", b, P[:, e]))
        r = np.linalg.norm(v, axis=1)
        ok = used[frames, e] & (r > tol * np.maximum(norm[:, e], 1e-300))
        keep[frames, e] = ok
        basis[ok, e] = v[ok] / r[ok, None]
    if keep.sum() == used.sum():
        return extra, keep
    count = keep.sum(axis=1)
    A2, r2 = np.zeros((n, int(count.max(initial=0)), s)), np.zeros((n, int(count.max(initial=0))))
    f, e = np.nonzero(keep)
    slot = np.cumsum(keep, axis=1)[f, e] - 1
    A2[f, slot], r2[f, slot] = extra.A[f, e], extra.r[f, e]
    return FrameRows(A2, r2, count.astype(np.int64)), keep
