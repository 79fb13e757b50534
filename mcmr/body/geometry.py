"""Closest points between segments (capsule axes), broadcast over leading axes."""

from __future__ import annotations

import numpy as np

EPS = 1e-12


def segment_closest(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameters (s, t) in [0, 1] of the closest points p0 + s (p1 - p0) and q0 + t (q1 - q0)
    of segments [p0, p1] and [q0, q1] (..., 3), and their distance (...)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0

    def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.einsum("...i,...i->...", u, v)

    a, e, f, c, b = dot(d1, d1), dot(d2, d2), dot(d2, r), dot(d1, r), dot(d1, d2)
    denom = a * e - b * b
    s = np.where(denom > EPS, np.clip((b * f - c * e) / np.maximum(denom, EPS), 0, 1), 0.0)
    t = np.where(e > EPS, (b * s + f) / np.maximum(e, EPS), 0.0)
    # Clamp t to [0, 1] and recompute s for the clamped t (standard closest-point algorithm).
    t_lo, t_hi = t < 0, t > 1
    t = np.clip(t, 0, 1)
    s = np.where(t_lo, np.clip(-c / np.maximum(a, EPS), 0, 1), s)
    s = np.where(t_hi, np.clip((b - c) / np.maximum(a, EPS), 0, 1), s)
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    g = cp - cq
    return s, t, np.sqrt(dot(g, g))
