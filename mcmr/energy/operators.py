"""Energy terms and constraints of the space-time problem as sparse blocks.

Unknowns x are all positions of all frames, flattened frame-major, joint, axis (3 m n values,
metres). Every energy term is a weighted least-squares term

    E(x) = 1/2 (A x - t)^T diag(w) (A x - t),

so the assembled problem is min 1/2 x^T Q x - c^T x with Q = sum A^T W A and c = sum A^T W t,
subject to the linearised bone constraints H x = h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mcmr.model.mesh import InteractionMeshes, laplacian_weights


@dataclass(frozen=True)
class QuadraticTerm:
    """E(x) = 1/2 (A x - t)^T diag(w) (A x - t)."""

    name: str
    A: sp.csr_matrix
    w: np.ndarray
    target: np.ndarray

    def normal_matrix(self) -> sp.csr_matrix:
        return (self.A.T @ sp.diags(self.w) @ self.A).tocsr()

    def rhs(self) -> np.ndarray:
        return self.A.T @ (self.w * self.target)

    def value(self, x: np.ndarray) -> float:
        r = self.A @ x - self.target
        return 0.5 * float(r @ (self.w * r))

    def with_target(self, target: np.ndarray) -> QuadraticTerm:
        return QuadraticTerm(self.name, self.A, self.w, target)


def flat_index(frames: np.ndarray, joints: np.ndarray, axes: np.ndarray, m: int) -> np.ndarray:
    """Flat unknown index of (frame, joint, axis), see :mod:`mcmr.core.conventions`."""
    return (frames * m + joints) * 3 + axes


def laplacian_operator(meshes: InteractionMeshes, positions: np.ndarray) -> sp.csr_matrix:
    """L = blockdiag_i(M_i kron I_3), (3mn, 3mn): maps positions to Laplacian coordinates.

    M_i = I - W_i with inverse-distance weights measured on ``positions`` (the source, (n, m, 3)).
    """
    n, m, _ = positions.shape
    rows, cols, vals = [], [], []
    for i, e in enumerate(meshes.edges):
        w = laplacian_weights(positions[i], e)
        rows.append(i * m + e[:, 0])
        cols.append(i * m + e[:, 1])
        vals.append(-w)
    r = np.concatenate(rows + [np.arange(n * m)])
    c = np.concatenate(cols + [np.arange(n * m)])
    v = np.concatenate(vals + [np.ones(n * m)])
    # Expand each joint entry to the 3 axes (kron with I_3).
    r3 = (r[:, None] * 3 + np.arange(3)).ravel()
    c3 = (c[:, None] * 3 + np.arange(3)).ravel()
    v3 = np.repeat(v, 3)
    return sp.csr_matrix((v3, (r3, c3)), shape=(3 * m * n, 3 * m * n))


def second_difference_operator(n: int, m: int, dt: float | None = None) -> sp.csr_matrix:
    """D, (3m(n-2), 3mn): rows x[i-1] - 2 x[i] + x[i+1], i = 1..n-2 (over dt^2 if given)."""
    if n < 3:
        return sp.csr_matrix((0, 3 * m * n))
    d1 = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n))
    D = sp.kron(d1, sp.identity(3 * m), format="csr")
    return D / dt**2 if dt else D


def joint_selector(joints: np.ndarray, n: int, m: int) -> sp.csr_matrix:
    """P, (3 n len(joints), 3mn): picks the given joints' positions in every frame."""
    k = len(joints)
    f = np.repeat(np.arange(n), k * 3)
    j = np.tile(np.repeat(joints, 3), n)
    a = np.tile(np.arange(3), n * k)
    cols = flat_index(f, j, a, m)
    return sp.csr_matrix(
        (np.ones(len(cols)), (np.arange(len(cols)), cols)), shape=(len(cols), 3 * m * n)
    )


@dataclass
class BoneLinearisation:
    """Bone-length constraints linearised at x (n, m, 3): u_b . (x'_a - x'_b) = l_b per frame.

    Attributes:
        u: (n, B, 3) unit bone directions at the linearisation point.
        bones: (B, 2) stacked (child, parent) pairs.
        lengths: (B,) target lengths (metres).
        n_joints: m.
    """

    u: np.ndarray
    bones: np.ndarray
    lengths: np.ndarray
    n_joints: int

    @property
    def h(self) -> np.ndarray:
        """(n B,) right-hand side, rows frame-major then bone."""
        return np.tile(self.lengths, self.u.shape[0])

    @property
    def H(self) -> sp.csr_matrix:
        """(n B, 3mn) sparse Jacobian, rows frame-major then bone."""
        n, B, _ = self.u.shape
        m, bones = self.n_joints, self.bones
        row = np.repeat(np.arange(n * B), 3)
        f = np.repeat(np.arange(n), B * 3)
        a = np.tile(np.arange(3), n * B)
        ca = flat_index(f, np.tile(np.repeat(bones[:, 0], 3), n), a, m)
        cb = flat_index(f, np.tile(np.repeat(bones[:, 1], 3), n), a, m)
        uv = self.u.ravel()
        return sp.csr_matrix(
            (np.concatenate([uv, -uv]), (np.concatenate([row, row]), np.concatenate([ca, cb]))),
            shape=(n * B, 3 * m * n),
        )

    def frame_blocks(self) -> np.ndarray:
        """(n, B, 3m) dense per-frame Jacobian blocks (columns joint-major, then axis)."""
        n, B, _ = self.u.shape
        out = np.zeros((n, B, 3 * self.n_joints))
        r = np.arange(B)
        for a in range(3):
            out[:, r, 3 * self.bones[:, 0] + a] = self.u[:, :, a]
            out[:, r, 3 * self.bones[:, 1] + a] = -self.u[:, :, a]
        return out


def linearise_bones(x: np.ndarray, bones: np.ndarray, lengths: np.ndarray) -> BoneLinearisation:
    """Linearise the bone-length constraints at positions ``x`` (n, m, 3)."""
    d = x[:, bones[:, 0]] - x[:, bones[:, 1]]
    u = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return BoneLinearisation(u, bones, np.asarray(lengths, dtype=np.float64), x.shape[1])


def relative_bone_error(x: np.ndarray, bones: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(n, B) |len - target| / target for positions ``x`` (n, m, 3)."""
    cur = np.linalg.norm(x[:, bones[:, 0]] - x[:, bones[:, 1]], axis=-1)
    return np.abs(cur - lengths) / lengths


def assemble(terms: list[QuadraticTerm]) -> tuple[sp.csc_matrix, np.ndarray]:
    """Q = sum A^T W A (csc) and c = sum A^T W t of the given terms."""
    Q = terms[0].normal_matrix()
    c = terms[0].rhs()
    for t in terms[1:]:
        Q = Q + t.normal_matrix()
        c = c + t.rhs()
    return Q.tocsc(), c


@dataclass
class FrameRows:
    """Extra linear equality rows of each frame, ``A[i, e] . x_i = r[i, e]`` for e < count[i].

    Contacts, active floor and collision constraints: each row involves one frame's unknowns
    only, so it joins that frame's bone rows in the banded solver's per-frame null space.

    Attributes:
        A: (n, E, 3m) rows over frame i's unknowns (joint-major, then axis); rows past
            ``count[i]`` are zero.
        r: (n, E) right-hand sides, metres.
        count: (n,) number of rows used in each frame.
    """

    A: np.ndarray
    r: np.ndarray
    count: np.ndarray

    @staticmethod
    def empty(n: int, m: int) -> FrameRows:
        return FrameRows(np.zeros((n, 0, 3 * m)), np.zeros((n, 0)), np.zeros(n, dtype=np.int64))

    @staticmethod
    def from_rows(n: int, m: int, rows: list[tuple[int, np.ndarray, float]]) -> FrameRows:
        """From ``(frame, row (3m,), rhs)`` triples, in order within each frame."""
        count = np.bincount([f for f, _, _ in rows], minlength=n).astype(np.int64)
        E = int(count.max()) if len(rows) else 0
        A, r = np.zeros((n, E, 3 * m)), np.zeros((n, E))
        fill = np.zeros(n, dtype=np.int64)
        for f, a, v in rows:
            A[f, fill[f]], r[f, fill[f]] = a, v
            fill[f] += 1
        return FrameRows(A, r, count)

    @property
    def total(self) -> int:
        return int(self.count.sum())

    def mask(self) -> np.ndarray:
        """(n, E) True where a row is used."""
        return np.arange(self.A.shape[1])[None, :] < self.count[:, None]

    def sparse(self) -> tuple[sp.csr_matrix, np.ndarray]:
        """The used rows as a sparse (total, 3mn) matrix in frame order, and their rhs."""
        n, _, s = self.A.shape
        f, e = np.nonzero(self.mask())
        rows = self.A[f, e]
        r_idx, c_idx = np.nonzero(rows)
        H = sp.csr_matrix(
            (rows[r_idx, c_idx], (r_idx, f[r_idx] * s + c_idx)), shape=(len(f), n * s)
        )
        return H, self.r[f, e]
