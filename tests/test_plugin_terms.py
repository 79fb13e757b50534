"""Adding an energy term is one file and one config key (docs/method.md, "Adding an energy
term"): the worked example :mod:`mcmr.energy.velocity`, the structure check a term passes when
it is added, and the errors for what the linear solvers cannot take."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import two_sticks

from mcmr.core.errors import ConfigError
from mcmr.energy.operators import QuadraticTerm
from mcmr.energy.structure import TermStructure, check_structure, measured_structure
from mcmr.energy.terms import PLUGIN_TERMS, Term, register_term
from mcmr.model.mesh import build_meshes
from mcmr.model.methods import get_method
from mcmr.model.targets import target_lengths
from mcmr.optimize import ProblemInputs, SolverConfig, retarget


@pytest.fixture(scope="module")
def walk():
    scene = two_sticks(24)
    return scene, target_lengths(scene, [2.0, 1.0])


def _velocity_error(scene, result, scale):
    """RMS of the output's frame-to-frame motion minus the scaled source's, metres."""
    want = np.diff(scene.positions, axis=0) * np.asarray(scale)[scene.character][None, :, None]
    return float(np.sqrt(np.mean((np.diff(result.positions, axis=0) - want) ** 2)))


def test_the_velocity_term_is_switched_on_by_one_config_key(walk):
    scene, lengths = walk
    base = get_method("db_ws")
    cfg = SolverConfig(kind="banded")
    plain = retarget(scene, lengths, base, solver=cfg, n_neighbors=4)
    off = retarget(
        scene,
        lengths,
        dataclasses.replace(base, terms={"velocity": 0.0}),
        solver=cfg,
        n_neighbors=4,
    )
    on = retarget(
        scene,
        lengths,
        dataclasses.replace(base, terms={"velocity": 50.0}),
        solver=cfg,
        n_neighbors=4,
    )
    np.testing.assert_array_equal(off.positions, plain.positions)  # weight 0: not added
    assert on.stats["converged"] and on.stats["bone_err_max"] <= 1e-6
    scale = [2.0, 1.0]
    e_plain, e_on = _velocity_error(scene, plain, scale), _velocity_error(scene, on, scale)
    assert e_on < 0.7 * e_plain, (e_on, e_plain)


def test_the_velocity_term_through_the_command_line_config():
    from mcmr.experiments.compose import compose_run_config

    run = compose_run_config("+method.terms.velocity=0.5")
    assert run.method.terms == {"velocity": 0.5}
    with pytest.raises(ConfigError, match=r"method\.terms\.velocity must be a weight >= 0"):
        compose_run_config("+method.terms.velocity=-1")


def _problem(scene, lengths, method):
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    S = np.ones((scene.n_joints, 3))
    return ProblemInputs(scene, meshes, lengths, S, method, SolverConfig(), 0.0).build()


def test_an_unknown_term_is_refused_with_the_registered_ones(walk):
    scene, lengths = walk
    with pytest.raises(ConfigError, match=r"no energy term 'nope'; registered: \[.*'velocity'"):
        _problem(scene, lengths, dataclasses.replace(get_method("db_ws"), terms={"nope": 1.0}))


class _Misdeclared(Term):
    """Second differences (three frames), declared as a frame-by-frame term."""

    name = "misdeclared"

    def __init__(self, scene, weight):
        n, m = scene.n_frames, scene.n_joints
        A = sp.kron(sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n)), sp.identity(3 * m))
        self.quad = QuadraticTerm(
            self.name, A.tocsr(), np.full(A.shape[0], weight), np.zeros(A.shape[0])
        )


class _CrossAxis(Term):
    """x of each joint tied to its y: no linear solver takes it."""

    name = "cross_axis"
    structure = TermStructure(cross_axis=True)

    def __init__(self, scene, weight):
        k = scene.n_frames * scene.n_joints
        rows = np.repeat(np.arange(k), 2)
        cols = np.stack([3 * np.arange(k), 3 * np.arange(k) + 1], 1).ravel()
        A = sp.csr_matrix((np.tile([1.0, -1.0], k), (rows, cols)), shape=(k, 3 * k))
        self.quad = QuadraticTerm(self.name, A, np.full(k, weight), np.zeros(k))


@pytest.mark.parametrize(
    "cls, message",
    [
        (_Misdeclared, r"'misdeclared' declares .*frame_offset=0.* couples frames 2 apart"),
        (_CrossAxis, r"'cross_axis' couples axes: the linear solvers take"),
    ],
)
def test_a_term_is_checked_when_it_is_added_not_in_a_solver(walk, cls, message):
    scene, lengths = walk
    register_term(cls.name)(cls)
    try:
        method = dataclasses.replace(get_method("db_ws"), terms={cls.name: 1.0})
        with pytest.raises(ConfigError, match=message):
            _problem(scene, lengths, method)
    finally:
        del PLUGIN_TERMS[cls.name]


def test_measured_structure_of_the_built_in_operators(walk):
    scene, lengths = walk
    prob = _problem(scene, lengths, get_method("db_ws"))
    got = {t.name: measured_structure(t.quad.A, scene.n_joints) for t in prob.terms}
    assert got["acceleration"] == (2, False, True)
    assert got["laplacian"][:2] == (0, False)
    for t in prob.terms:  # every built-in term declares what its operator does
        check_structure(t.name, t.structure, t.quad.A, scene.n_joints)
        assert got[t.name][0] == t.structure.frame_offset


def test_problem_inputs_select_frames_and_characters(walk):
    """One frozen bundle of a problem's inputs, cut as one for windows and groups."""
    from mcmr.optimize.problem import ProblemInputs, SceneExtras

    scene, lengths = walk
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    S = np.arange(scene.n_joints * 3, dtype=float).reshape(-1, 3)
    inputs = ProblemInputs(
        scene, meshes, lengths, S, get_method("db_ws"), SolverConfig(), 0.0, SceneExtras()
    )
    win, joints = inputs.select(frames=slice(5, 9))
    assert win.scene.n_frames == 4 and len(win.meshes.edges) == 4
    np.testing.assert_array_equal(win.scene.positions, scene.positions[5:9])
    np.testing.assert_array_equal(joints, np.arange(scene.n_joints))
    b, joints = inputs.select(characters=np.array([1]))
    np.testing.assert_array_equal(joints, np.flatnonzero(scene.character == 1))
    np.testing.assert_array_equal(b.S, S[joints])
    np.testing.assert_array_equal(b.lengths, lengths[scene.bone_character == 1])
    np.testing.assert_array_equal(b.scene.positions, scene.positions[:, joints])
    with pytest.raises(dataclasses.FrozenInstanceError):
        inputs.cfg = SolverConfig(kind="banded")


def test_a_built_in_term_is_one_function_in_the_list(walk, monkeypatch):
    """build_problem runs BUILT_IN_TERMS and names no term: a function appended to the list
    is in the problem, in order, with nothing else changed."""
    from mcmr.energy.velocity import VelocityTerm
    from mcmr.optimize import problem as problem_module

    plain = _problem(*walk, get_method("db_ws"))
    names = [t.name for t in plain.terms]
    assert names == ["laplacian", "acceleration", "pin"]
    extra = (*problem_module.BUILT_IN_TERMS, lambda p: VelocityTerm(p.scene, 2.0))
    monkeypatch.setattr(problem_module, "BUILT_IN_TERMS", extra)
    more = _problem(*walk, get_method("db_ws"))
    assert [t.name for t in more.terms] == [*names, "velocity"]
    assert (more.Q - plain.Q).count_nonzero() > 0


def test_a_plugin_inequality_is_one_class_and_one_config_key(walk):
    """The worked example mcmr.energy.ceiling: ``method.constraints.ceiling`` keeps every joint
    under a height; the active set is the Inequality base class's. A at 2.0x rises to its
    scaled height without it, stays under the ceiling with it (to the constraints' 0.1 mm)."""
    scene, lengths = walk
    cfg = SolverConfig(kind="banded")
    base = get_method("db_ws")
    free = retarget(scene, lengths, base, solver=cfg, n_neighbors=4)
    top = float(free.positions[..., 1].max())
    ceiling = round(0.9 * top, 3)
    under = dataclasses.replace(base, constraints={"ceiling": ceiling})
    held = retarget(scene, lengths, under, solver=cfg, n_neighbors=4)
    assert held.stats["converged"] and held.stats["bone_err_max"] < 1e-6
    assert float(held.positions[..., 1].max()) <= ceiling + 1e-4 < top - 0.05
    with pytest.raises(ConfigError, match=r"method.constraints: no constraint 'roof'; regis"):
        retarget(scene, lengths, dataclasses.replace(base, constraints={"roof": 1.0}),
                 solver=cfg, n_neighbors=4)  # fmt: skip


def test_the_ceiling_is_one_config_key_on_the_command_line():
    from mcmr.experiments.compose import compose_run_config

    run = compose_run_config("method=mcmr", "+method.constraints.ceiling=2.6")
    assert run.method.constraints == {"ceiling": 2.6}
