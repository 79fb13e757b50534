"""Windowed solve for long sequences: overlapping temporal windows solved independently (in
parallel with joblib) and cross-faded, after the multi-resolution idea of Ho et al. 2014.

Blending two windows' solutions does not keep bone lengths, so the blended frames are
re-projected (:func:`mcmr.body.kinematics.set_bone_lengths`): every bone keeps its blended direction
and
gets its target length, outward from the blended root. Frames outside the overlaps are
exactly their window's solution.
"""

from __future__ import annotations

import numpy as np

from mcmr.core.errors import ConfigError


def window_ranges(n_frames: int, size: int, overlap: int) -> list[tuple[int, int]]:
    """Half-open frame ranges of length ``size`` covering ``n_frames``, evenly spaced so that
    consecutive ranges share at least ``overlap`` frames."""
    if size < 3 or not 0 < overlap < size:
        raise ConfigError(
            f"solver.window must be >= 3 and 0 < solver.window_overlap < solver.window, got "
            f"{size} and {overlap}"
        )
    if n_frames <= size:
        return [(0, n_frames)]
    count = int(np.ceil((n_frames - overlap) / (size - overlap)))
    starts = np.round(np.linspace(0, n_frames - size, count)).astype(int)
    return [(int(s), int(s) + size) for s in starts]


def blend_windows(
    n_frames: int, ranges: list[tuple[int, int]], solutions: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Cross-fade window solutions (each (len, m, 3)) linearly over their overlaps.

    Returns the blended (n, m, 3) positions and a bool mask of the frames that were blended.
    """
    m = solutions[0].shape[1]
    acc = np.zeros((n_frames, m, 3))
    wsum = np.zeros(n_frames)
    for k, ((s, e), x) in enumerate(zip(ranges, solutions, strict=True)):
        w = np.ones(e - s)
        if k > 0:
            ov = ranges[k - 1][1] - s
            if ov > 0:
                w[:ov] = np.arange(1, ov + 1) / (ov + 1)
        if k + 1 < len(ranges):
            ov = e - ranges[k + 1][0]
            if ov > 0:
                w[-ov:] = np.minimum(w[-ov:], np.arange(ov, 0, -1) / (ov + 1))
        acc[s:e] += w[:, None, None] * x
        wsum[s:e] += w
    counts = np.zeros(n_frames, int)
    for s, e in ranges:
        counts[s:e] += 1
    return acc / wsum[:, None, None], counts > 1
