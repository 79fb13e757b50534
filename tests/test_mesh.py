import numpy as np
import pytest

from mcmr.core.errors import ConfigError, ValidationError
from mcmr.model.mesh import (
    build_meshes,
    delaunay_edges,
    distance_matrices,
    knn_edges,
    laplacian_matrix,
    laplacian_weights,
)

rng = np.random.default_rng(7)


def _degree(edges, m):
    return np.bincount(edges[:, 0], minlength=m)


def test_knn_gives_exactly_n_nearest():
    p = rng.normal(size=(30, 3))
    d = distance_matrices(p[None])[0]
    e = knn_edges(d, 5)
    assert (_degree(e, 30) == 5).all()
    for j in range(30):
        mine = set(e[e[:, 0] == j, 1])
        others = np.argsort(np.where(np.arange(30) == j, np.inf, d[j]))[:5]
        assert mine == set(others) and j not in mine


def test_knn_is_asymmetric_in_general():
    # A far point picks near points as neighbours, they do not pick it.
    p = np.concatenate([rng.normal(size=(10, 3)) * 0.1, [[5.0, 0, 0]]])
    e = knn_edges(distance_matrices(p[None])[0], 3)
    assert (e[:, 0] == 10).sum() == 3
    assert (e[:, 1] == 10).sum() == 0


@pytest.mark.parametrize("n", [0, 30, 31])
def test_knn_rejects_bad_n(n):
    with pytest.raises(ConfigError, match="mesh.n_neighbors"):
        build_meshes(rng.normal(size=(2, 30, 3)), "knn", n)


def test_delaunay_symmetric_every_joint_connected():
    p = rng.normal(size=(40, 3))
    e = delaunay_edges(p)
    s = set(map(tuple, e))
    assert all((b, a) in s for a, b in s)
    assert (_degree(e, 40) >= 3).all()
    assert len(e) == len(s)


def test_delaunay_cube_has_known_edges():
    # A cube plus its centre: every corner links to the centre; 9 points, all connected.
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    p = np.concatenate([cube, [[0.5, 0.5, 0.5]]])
    e = delaunay_edges(p)
    assert set(e[e[:, 0] == 8, 1]) == set(range(8))


@pytest.mark.parametrize(
    "points",
    [
        np.c_[rng.normal(size=(12, 2)), np.zeros(12)],  # coplanar
        np.outer(np.linspace(0, 1, 8), [1.0, 2.0, 3.0]),  # collinear
        np.repeat(rng.normal(size=(6, 3)), 2, axis=0),  # every joint duplicated
        rng.normal(size=(3, 3)),  # too few points for a tetrahedron
    ],
    ids=["coplanar", "collinear", "coincident", "three-points"],
)
def test_delaunay_degenerate_frames_still_connect_every_joint(points):
    e = delaunay_edges(points, frame=0)
    assert (_degree(e, len(points)) >= 1).all()
    assert (e[:, 0] != e[:, 1]).all()


def test_delaunay_all_coincident_is_an_error():
    with pytest.raises(ValidationError, match="coincide at frame 3"):
        delaunay_edges(np.zeros((5, 3)), frame=3)


def test_mean_connections_reported():
    pos = rng.normal(size=(4, 25, 3))
    knn, dist = build_meshes(pos, "knn", 7)
    assert knn.mean_connections == 7.0 and dist.shape == (4, 25, 25)
    dl, none = build_meshes(pos, "delaunay")
    assert none is None
    expected = np.mean([len(delaunay_edges(f)) / 25 for f in pos])
    assert dl.mean_connections == pytest.approx(expected)
    assert 6 < dl.mean_connections < 16


def test_laplacian_weights_sum_to_one_inverse_distance():
    p = rng.normal(size=(20, 3))
    e = knn_edges(distance_matrices(p[None])[0], 6)
    w = laplacian_weights(p, e)
    np.testing.assert_allclose(np.bincount(e[:, 0], weights=w), 1.0, atol=1e-12)
    d = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    j = e[:, 0] == 0
    np.testing.assert_allclose(w[j] * d[j], (w[j] * d[j])[0])  # w proportional to 1/d
    M = laplacian_matrix(p, e).toarray()
    np.testing.assert_allclose(M.sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(M), 1.0)


def test_laplacian_weights_finite_for_coincident_neighbours():
    p = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    e = np.array([[0, 1], [0, 2], [0, 3]])
    w = laplacian_weights(p, e)
    assert np.isfinite(w).all() and w.sum() == pytest.approx(1.0)


def test_unknown_mesh_kind():
    with pytest.raises(ConfigError, match="mesh kind"):
        build_meshes(rng.normal(size=(1, 5, 3)), "voronoi")


def test_delaunay_matches_scipy_on_generic_points():
    from scipy.spatial import Delaunay

    p = rng.normal(size=(30, 3))
    ref = set()
    for s in Delaunay(p).simplices:
        for a in range(4):
            for b in range(4):
                if a != b:
                    ref.add((s[a], s[b]))
    assert set(map(tuple, delaunay_edges(p))) == ref
