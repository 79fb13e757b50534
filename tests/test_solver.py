import numpy as np
import pytest
import scipy.sparse as sp
from helpers import CLASSES, two_sticks

from mcmr.energy import linearise_bones, relative_bone_error
from mcmr.errors import ConfigError, ConvergenceError, SolverError
from mcmr.methods import MESH_METHODS, get_method
from mcmr.solve import SolverConfig, retarget, scmr_retarget
from mcmr.solvers.reference import ReferenceSolver
from mcmr.stiffness import stiffness_weights
from mcmr.targets import height_scales, target_lengths

W = {"stiff": 10.0, "normal": 1.0, "loose": 0.1}


@pytest.fixture(scope="module")
def scene():
    return two_sticks(10)


def _S(scene):
    return stiffness_weights(scene.joint_names, CLASSES, W)


@pytest.mark.parametrize("name", MESH_METHODS)
def test_mesh_methods_reach_bone_tolerance(scene, name):
    lengths = target_lengths(scene, [2.0, 1.0])
    r = retarget(scene, lengths, get_method(name), _S(scene), SolverConfig(), n_neighbors=5)
    err = relative_bone_error(r.positions, scene.bones, lengths)
    assert err.max() <= 1e-6
    assert r.stats["converged"] and r.stats["bone_err_max"] == pytest.approx(err.max())
    assert r.stats["iterations"] >= 10
    assert np.isfinite(r.positions).all()
    for k in ("t_pre_per_frame", "t_retarget_per_frame", "t_total_per_frame"):
        assert r.stats[k] > 0
    assert r.stats["t_total_per_frame"] == pytest.approx(
        r.stats["t_pre_per_frame"] + r.stats["t_retarget_per_frame"]
    )


@pytest.mark.parametrize("name", MESH_METHODS)
@pytest.mark.parametrize("target", ["source", "previous_step"])
def test_identity_target_returns_source_with_relative_acceleration(scene, name, target):
    cfg = SolverConfig(acceleration="relative", laplacian_target=target)
    r = retarget(scene, scene.source_lengths, get_method(name), _S(scene), cfg, n_neighbors=5)
    assert np.abs(r.positions - scene.positions).max() < 1e-9


def test_absolute_acceleration_smooths(scene):
    cfg = SolverConfig(acceleration="absolute", w_acc=5.0)
    r = retarget(scene, scene.source_lengths, get_method("db_wos"), None, cfg, n_neighbors=5)
    acc = lambda p: np.abs(np.diff(p, 2, axis=0)).sum()  # noqa: E731
    assert acc(r.positions) < acc(scene.positions)


def test_per_bone_target_lengths(scene):
    lengths = target_lengths(scene, None, {"A": {"Knee": 0.9, "Foot": 0.6}, "B": {"Hand": 0.2}})
    assert lengths[3] == 0.9 and lengths[4] == 0.6 and lengths[7] == 0.2
    r = retarget(scene, lengths, get_method("db_ws"), _S(scene), n_neighbors=5)
    assert relative_bone_error(r.positions, scene.bones, lengths).max() <= 1e-6
    # The size factor used for root heights follows the total bone length.
    hs = height_scales(scene, lengths)
    assert hs[0] > 1.0 and hs[1] < 1.0


def test_scmr_keeps_directions_and_scales_root_height(scene):
    lengths = target_lengths(scene, [2.0, 1.0])
    r = scmr_retarget(scene, lengths)
    assert relative_bone_error(r.positions, scene.bones, lengths).max() < 1e-12
    np.testing.assert_allclose(r.positions[:, 0, 1], 2.0 * scene.positions[:, 0, 1])
    np.testing.assert_allclose(r.positions[:, 0, [0, 2]], scene.positions[:, 0, [0, 2]])
    np.testing.assert_allclose(r.positions[:, 6:], scene.positions[:, 6:], atol=1e-12)
    b = scene.bones
    d0 = scene.positions[:, b[:, 0]] - scene.positions[:, b[:, 1]]
    d1 = r.positions[:, b[:, 0]] - r.positions[:, b[:, 1]]
    cos = (d0 * d1).sum(-1) / np.linalg.norm(d0, axis=-1) / np.linalg.norm(d1, axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)


def test_non_convergence_is_reported(scene):
    lengths = target_lengths(scene, [2.5, 1.0])
    cfg = SolverConfig(morph_steps=1, max_iter=1)
    with pytest.raises(ConvergenceError, match="did not converge") as info:
        retarget(scene, lengths, get_method("srp_wos"), None, cfg)
    assert info.value.stats["converged"] is False
    r = retarget(scene, lengths, get_method("srp_wos"), None, cfg, raise_on_failure=False)
    assert r.stats["converged"] is False and r.stats["bone_err_max"] > cfg.tol


def test_singular_system_is_an_error():
    s = ReferenceSolver()
    s.prepare(sp.csc_matrix((6, 6)))  # no energy at all: nothing pins x
    lin = linearise_bones(np.array([[[0.0, 0, 0], [1, 0, 0]]]), np.array([[1, 0]]), np.ones(1))
    with pytest.raises(SolverError, match="singular"):
        s.solve(np.zeros(6), lin)


@pytest.mark.parametrize(
    "kw, key",
    [
        ({"morph_steps": 0}, "solver.morph_steps"),
        ({"w_acc": -1.0}, "solver.w_acc"),
        ({"acceleration": "jerk"}, "solver.acceleration"),
        ({"laplacian_target": "x"}, "solver.laplacian_target"),
        ({"tol": 0.0}, "solver.tol"),
        ({"pin_weight": 0.0}, "solver.pin_weight"),
    ],
)
def test_bad_solver_config(kw, key):
    with pytest.raises(ConfigError, match=key):
        SolverConfig(**kw)


@pytest.mark.parametrize("scales", [[0.0, 1.0], [-1.0, 1.0], [1.0]])
def test_bad_scales(scene, scales):
    with pytest.raises(ConfigError, match="target.scales"):
        target_lengths(scene, scales)


def test_unconnected_characters_split_into_groups_with_the_same_solution():
    from mcmr.scenes import side_by_side

    base = two_sticks(8)
    far = side_by_side(base, 2, spacing=50.0)  # copies never share a kNN edge
    lengths = target_lengths(far, [2.0, 1.0, 2.0, 1.0])
    S = stiffness_weights(far.joint_names, CLASSES, W)
    split = retarget(far, lengths, get_method("db_ws"), S, SolverConfig(), n_neighbors=5)
    joint = retarget(
        far, lengths, get_method("db_ws"), S, SolverConfig(split_groups=False), n_neighbors=5
    )
    assert split.stats["independent_groups"] == 2 and joint.stats["independent_groups"] == 1
    assert np.abs(split.positions - joint.positions).max() < 1e-6
    alone = retarget(
        base,
        target_lengths(base, [2.0, 1.0]),
        get_method("db_ws"),
        S[:12],
        SolverConfig(),
        n_neighbors=5,
    )
    np.testing.assert_allclose(split.positions[:, 12:] - [50.0, 0, 0], alone.positions, atol=1e-9)
    # Delaunay connects everything: one group.
    d = retarget(far, lengths, get_method("srp_ws"), S, SolverConfig())
    assert d.stats["independent_groups"] == 1
