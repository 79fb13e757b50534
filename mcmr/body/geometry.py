"""Capsule geometry: closest points between segments (capsule axes), broadcast over leading
axes, and a capsule's triangle mesh (the bodies of the exports and the 3D page)."""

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
    # The second segment a point: the closest point of the first to it.
    s = np.where(e > EPS, s, np.clip(-c / np.maximum(a, EPS), 0, 1))
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    g = cp - cq
    return s, t, np.sqrt(dot(g, g))


def capsule_mesh(
    a: np.ndarray, b: np.ndarray, radius: float, segments: int = 12, rings: int = 4
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed triangle mesh of the capsule of ``radius`` (metres) around segment [a, b] (3,).

    Returns (vertices (V, 3), unit outward normals (V, 3), triangles (T, 3) of vertex indices,
    counter-clockwise seen from outside): a cylinder of ``segments`` sides capped by two
    hemispheres of ``rings`` latitude bands each: ``segments * 2 * rings + 2`` vertices (a
    pole at each end) and ``segments * 4 * rings`` triangles.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    w = axis / length if length > EPS else np.array([0.0, 1.0, 0.0])
    trial = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(w, trial)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    phi = 2 * np.pi * np.arange(segments) / segments
    around = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v  # (S, 3)
    # Latitudes from the pole at a (-pi/2) to the pole at b (+pi/2), the equator doubled (one
    # ring at each end of the cylinder); the poles are single vertices.
    lat = np.concatenate(
        [np.linspace(-np.pi / 2, 0, rings + 1)[1:], np.linspace(0, np.pi / 2, rings + 1)[:-1]]
    )
    centre = np.where(np.arange(2 * rings) < rings, 0.0, 1.0)  # 0: around a, 1: around b
    normals = np.cos(lat)[:, None, None] * around[None] + np.sin(lat)[:, None, None] * w
    verts = a + centre[:, None, None] * axis + radius * normals  # (2R, S, 3)
    verts = np.concatenate([[a - radius * w], verts.reshape(-1, 3), [b + radius * w]])
    normals = np.concatenate([[-w], normals.reshape(-1, 3), [w]])
    n_ring = 2 * rings
    tris = []
    ring = lambda k, s: 1 + k * segments + s % segments  # noqa: E731
    for s in range(segments):
        tris.append((0, ring(0, s + 1), ring(0, s)))
        for k in range(n_ring - 1):
            tris.append((ring(k, s), ring(k, s + 1), ring(k + 1, s + 1)))
            tris.append((ring(k, s), ring(k + 1, s + 1), ring(k + 1, s)))
        top = len(verts) - 1
        tris.append((ring(n_ring - 1, s), ring(n_ring - 1, s + 1), top))
    return verts, normals, np.asarray(tris, dtype=np.int64)
