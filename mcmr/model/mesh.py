"""Interaction meshes per frame, and their Laplacian weights.

A mesh of one frame is a set of directed edges (j, k): k is a neighbour of j, so joint j's
Laplacian coordinate is p_j - sum_k w_jk p_k. Delaunay meshes are symmetric (both directions
present); distance-based (kNN) meshes are not in general.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import Delaunay, QhullError

from mcmr.core.conventions import MIN_DISTANCE_M
from mcmr.core.errors import ConfigError, ValidationError

MESH_KINDS = ("delaunay", "knn")
DEDUP_TOL_M = 1e-9
"""Joints closer than this are treated as one point by the Delaunay builder."""


@dataclass(frozen=True)
class InteractionMeshes:
    """Per-frame interaction meshes of a scene.

    Attributes:
        kind: 'delaunay' or 'knn'.
        edges: one (E_i, 2) int array of directed edges (joint, neighbour) per frame.
        n_joints: m, the number of joints each frame's mesh spans.
    """

    kind: str
    edges: tuple[np.ndarray, ...]
    n_joints: int

    @property
    def connections_per_frame(self) -> np.ndarray:
        """(n_frames,) mean number of neighbours per joint in each frame."""
        return np.array([len(e) / self.n_joints for e in self.edges])

    @property
    def mean_connections(self) -> float:
        """Mean number of neighbours per joint over all frames (the paper's Table 1a column)."""
        return float(self.connections_per_frame.mean())


def distance_matrices(positions: np.ndarray) -> np.ndarray:
    """(n, m, m) Euclidean distances between all joint pairs of each frame (metres)."""
    diff = positions[:, :, None, :] - positions[:, None, :, :]
    return np.sqrt(np.einsum("nijk,nijk->nij", diff, diff))


def knn_edges(dist: np.ndarray, n_neighbors: int) -> np.ndarray:
    """Directed edges from each joint to its ``n_neighbors`` nearest other joints.

    Args:
        dist: (m, m) distance matrix of one frame.
    Returns:
        (m * n_neighbors, 2) edges; ties are broken by joint index (stable).
    """
    m = dist.shape[0]
    if not 1 <= n_neighbors < m:
        raise ConfigError(
            f"mesh.n_neighbors must be between 1 and {m - 1} (joints in the scene minus one), "
            f"got {n_neighbors}"
        )
    d = dist.copy()
    np.fill_diagonal(d, np.inf)
    nbrs = np.argsort(d, axis=1, kind="stable")[:, :n_neighbors]
    return np.stack([np.repeat(np.arange(m), n_neighbors), nbrs.ravel()], axis=1)


def delaunay_edges(points: np.ndarray, frame: int | None = None) -> np.ndarray:
    """Directed edges (both directions) of the Delaunay tetrahedralisation of ``points``.

    Robust to coincident points (deduplicated; a duplicate inherits its twin's neighbours) and to
    coplanar or collinear sets (Qhull's joggle, ``QJ``; fewer than 5 distinct points: all pairs).

    Args:
        points: (m, 3) joint positions of one frame, metres.
    """
    m = len(points)
    where = f" at frame {frame}" if frame is not None else ""
    # float keys: integers to 2^53 exactly, and no int64 overflow at absurd coordinates
    key = np.round(points / DEDUP_TOL_M) if m else points
    uniq, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    u = len(uniq)
    if u < 2:
        raise ValidationError(f"all {m} joints coincide{where}: no interaction mesh possible")
    upts = points[first]
    if u < 5:
        a, b = np.triu_indices(u, 1)
        und = np.stack([a, b], axis=1)
    else:
        try:
            tri = Delaunay(upts, qhull_options="QJ")
        except QhullError as e:  # pragma: no cover - QJ makes this very unlikely
            raise ValidationError(f"Delaunay tetrahedralisation failed{where}: {e}") from None
        s = tri.simplices
        pairs = np.concatenate([s[:, [a, b]] for a in range(4) for b in range(a + 1, 4)])
        pairs.sort(axis=1)
        code = np.unique(pairs[:, 0] * u + pairs[:, 1])
        und = np.stack([code // u, code % u], axis=1)
    if u == m:
        und = first[und]  # unique-point index -> joint index
        edges = np.concatenate([und, und[:, ::-1]])
    else:
        # Map unique-point edges back to joints: every joint of a point links to every joint of
        # the other point.
        members = [np.flatnonzero(inverse == k) for k in range(u)]
        out = []
        for a, b in und:
            ea = np.stack(np.meshgrid(members[a], members[b], indexing="ij"), -1).reshape(-1, 2)
            out += [ea, ea[:, ::-1]]
        edges = np.concatenate(out)
    deg = np.bincount(edges[:, 0], minlength=m)
    if (deg == 0).any():
        raise ValidationError(
            f"Delaunay mesh left joint {int(np.flatnonzero(deg == 0)[0])} without neighbours{where}"
        )
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    return edges[order]


def build_meshes(
    positions: np.ndarray, kind: str, n_neighbors: int = 12
) -> tuple[InteractionMeshes, np.ndarray | None]:
    """Build one interaction mesh per frame of ``positions`` (n, m, 3).

    Returns the meshes and, for 'knn', the distance matrices it used (None for 'delaunay').
    """
    n, m, _ = positions.shape
    if kind == "knn":
        if not 1 <= n_neighbors < m:
            raise ConfigError(
                f"mesh.n_neighbors must be between 1 and {m - 1} (joints in the scene minus "
                f"one), got {n_neighbors}"
            )
        dist = distance_matrices(positions)
        edges = tuple(knn_edges(dist[i], n_neighbors) for i in range(n))
        return InteractionMeshes(kind, edges, m), dist
    if kind == "delaunay":
        edges = tuple(delaunay_edges(positions[i], frame=i) for i in range(n))
        return InteractionMeshes(kind, edges, m), None
    raise ConfigError(f"mesh kind must be one of {MESH_KINDS}, got {kind!r}")


def laplacian_weights(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Inverse-distance weights of ``edges`` (E, 2), normalised to sum to 1 over each joint.

    Distances below ``MIN_DISTANCE_M`` are clamped so coincident neighbours stay finite.
    """
    d = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    inv = 1.0 / np.maximum(d, MIN_DISTANCE_M)
    total = np.bincount(edges[:, 0], weights=inv, minlength=len(points))
    return inv / total[edges[:, 0]]


def laplacian_matrix(points: np.ndarray, edges: np.ndarray) -> sp.csr_matrix:
    """(m, m) Laplacian M = I - W of one frame; rows of joints with neighbours sum to zero."""
    m = len(points)
    w = laplacian_weights(points, edges)
    W = sp.csr_matrix((w, (edges[:, 0], edges[:, 1])), shape=(m, m))
    return (sp.identity(m, format="csr") - W).tocsr()
