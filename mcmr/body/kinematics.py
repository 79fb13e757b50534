"""Kinematics, in one module every reader, writer and solver uses: forward kinematics, resampling
of local transforms, positions with given bone lengths, and the rotation taking one direction
onto another (how export recovers joint rotations from positions).

Conventions are :mod:`mcmr.core.conventions`': metres, +Y up, right-handed; rotations are
:class:`scipy.spatial.transform.Rotation` (frame-major stacks of (n * J,) where per joint).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def forward_kinematics(parents: np.ndarray, rotations: Rotation, translations: np.ndarray):
    """Global joint positions from local transforms.

    Args:
        parents: (J,) parent indices (parents precede children).
        rotations: Rotation of shape (n*J,), frame-major local rotations.
        translations: (n, J, 3) local translations (metres).

    Returns:
        positions (n, J, 3) and global rotation matrices (n, J, 3, 3).
    """
    n, J, _ = translations.shape
    local = rotations.as_matrix().reshape(n, J, 3, 3)
    glob = np.empty_like(local)
    pos = np.empty((n, J, 3))
    for j, p in enumerate(parents):
        if p < 0:
            glob[:, j] = local[:, j]
            pos[:, j] = translations[:, j]
        else:
            glob[:, j] = glob[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + np.einsum("nab,nb->na", glob[:, p], translations[:, j])
    return pos, glob


def resample_transforms(
    rotations: Rotation, translations: np.ndarray, fps_in: float, fps_out: float
) -> tuple[Rotation, np.ndarray]:
    """Resample local transforms in time: slerp for rotations, linear for translations.

    Output frame t sits at time t / fps_out, for all t with t / fps_out <= (n-1) / fps_in.
    """
    n, J, _ = translations.shape
    t_in = np.arange(n) / fps_in
    n_out = int(np.floor((n - 1) / fps_in * fps_out + 1e-9)) + 1
    t_out = np.minimum(np.arange(n_out) / fps_out, t_in[-1])
    if n == 1:
        return rotations, translations.copy()
    quats = rotations.as_quat().reshape(n, J, 4)
    q_out = np.empty((n_out, J, 4))
    tr_out = np.empty((n_out, J, 3))
    for j in range(J):
        q_out[:, j] = Slerp(t_in, Rotation.from_quat(quats[:, j]))(t_out).as_quat()
        for a in range(3):
            tr_out[:, j, a] = np.interp(t_out, t_in, translations[:, j, a])
    return Rotation.from_quat(q_out.reshape(-1, 4)), tr_out


def set_bone_lengths(
    directions_from: np.ndarray,
    bones: np.ndarray,
    lengths: np.ndarray,
    roots: np.ndarray,
    root_positions: np.ndarray | None = None,
) -> np.ndarray:
    """Positions whose bones point as in ``directions_from`` (n, m, 3) with the given lengths.

    Built outward from the roots (placed at ``root_positions`` (n, C, 3), default: where they
    are in ``directions_from``); bones are processed parents first (the stacked order).
    """
    out = np.empty_like(directions_from)
    out[:, roots] = directions_from[:, roots] if root_positions is None else root_positions
    for b, (j, p) in enumerate(bones):
        d = directions_from[:, j] - directions_from[:, p]
        out[:, j] = out[:, p] + lengths[b] * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return out


def min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 3, 3) smallest rotations taking directions a (n, 3) onto b (n, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("ni,ni->n", a, b)
    angle = np.arctan2(s, c)
    # Opposite directions: any axis perpendicular to a.
    flip = s < 1e-12
    if flip.any():
        trial = np.where(np.abs(a[flip, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        axis[flip] = np.cross(a[flip], trial)
        axis[flip] /= np.linalg.norm(axis[flip], axis=-1, keepdims=True)
    unit = np.where(s[:, None] > 1e-12, axis / np.maximum(s, 1e-300)[:, None], axis)
    return Rotation.from_rotvec(unit * angle[:, None]).as_matrix()
