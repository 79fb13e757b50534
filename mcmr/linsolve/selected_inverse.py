"""Selected inversion of a block-banded SPD matrix from its banded Cholesky factor.

For Q = U^T U (U upper triangular, LAPACK band storage), the blocks of Z = Q^-1 within the
block band follow from U Z = U^-T (lower triangular, diagonal blocks U_kk^-T) by a backward
recurrence over block rows (Takahashi et al. 1973):

    Z_kj = U_kk^-1 (delta_kj U_kk^-T - sum_{l=k+1}^{k+p} U_kl Z_lj),   j = k+p, ..., k,

which only needs Z's blocks within the band of the block rows after k. Cost O(n p^2 m^3),
the same order as the factorisation; the dense inverse is never formed.
"""

from __future__ import annotations

import numpy as np


def upper_band_blocks(ab: np.ndarray, n: int, m: int, p: int) -> np.ndarray:
    """(n, p + 1, m, m) blocks U[k, k + d] of the upper factor in LAPACK band storage ``ab``
    ((u + 1, n m), entry (i, j) at ab[u + i - j, j], upper bandwidth u <= p m); blocks past
    the last frame are zero."""
    u = ab.shape[0] - 1
    if u > p * m:
        raise ValueError(f"bandwidth {u} exceeds {p} blocks of {m}")
    ab3 = ab.reshape(u + 1, n, m)  # [band row, block column, column within the block]
    out = np.zeros((n, p + 1, m, m))
    for d in range(p + 1):
        for c in range(m):
            # Column c of block (k, k + d): rows r = 0..m-1 sit at band rows u - d m - c + r.
            lo = u - d * m - c
            r0, r1 = max(0, -lo), min(m, u + 1 - lo)
            if r1 > r0:
                out[: n - d, d, r0:r1, c] = ab3[lo + r0 : lo + r1, d:, c].T
    return out


def block_band_inverse(ab: np.ndarray, n: int, m: int, p: int = 2) -> np.ndarray:
    """Blocks of Q^-1 within ``p`` block diagonals, from Q's upper banded Cholesky factor.

    Args:
        ab: the factor from ``scipy.linalg.cholesky_banded(..., lower=False)`` of Q (n m x n m),
            upper bandwidth at most p m.
        n, m: number of block rows and block size.
        p: block bandwidth of Q.

    Returns:
        Z: (n, p + 1, m, m) with Z[k, d] = (Q^-1)[block k, block k + d] (zero past the end).
    """
    U = upper_band_blocks(ab, n, m, p)
    Uinv = np.linalg.inv(U[:, 0])  # (n, m, m) inverses of the diagonal blocks
    Z = np.zeros((n, p + 1, m, m))
    for k in range(n - 1, -1, -1):
        t = min(p, n - 1 - k)
        # Z[k, k+d] for d = t..1 from the known blocks of rows/columns k+1..k+t, then Z[k, k].
        for d in range(t, 0, -1):
            acc = np.zeros((m, m))
            for e in range(1, t + 1):  # sum_e U[k, k+e] Z[k+e, k+d]
                acc += U[k, e] @ (Z[k + e, d - e] if d >= e else Z[k + d, e - d].T)
            Z[k, d] = -Uinv[k] @ acc
        acc = Uinv[k].T.copy()
        for e in range(1, t + 1):
            acc -= U[k, e] @ Z[k, e].T
        zkk = Uinv[k] @ acc
        Z[k, 0] = 0.5 * (zkk + zkk.T)
    return Z
