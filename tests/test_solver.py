import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import CLASSES, two_sticks
from scipy.optimize import NonlinearConstraint, minimize

from mcmr.core.conventions import FLOOR_HEIGHT
from mcmr.core.errors import ConfigError, ConvergenceError, SolverError
from mcmr.energy.operators import linearise_bones, relative_bone_error
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.model.methods import MESH_METHODS, get_method
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import height_scales, target_lengths
from mcmr.optimize import ProblemInputs, SolverConfig, retarget, scmr_retarget

W = {"stiff": 10.0, "normal": 1.0, "loose": 0.1}


@pytest.fixture(scope="module")
def scene():
    return two_sticks(10)


def _S(scene):
    return stiffness_weights(scene.joint_names, CLASSES, W)


def _exact_bone_constraint(scene, lengths):
    """|x_a - x_b| = L_b for every bone and frame: the exact (nonlinear) equality, for scipy,
    with its Jacobian and Hessian; x flattened frame-major, joint, axis."""
    n, m, b = scene.n_frames, scene.n_joints, scene.bones
    N, B = 3 * m * n, len(b)
    ia = (np.arange(n)[:, None] * m + b[:, 0]) * 3  # (n, B) first unknown of each child
    ib = (np.arange(n)[:, None] * m + b[:, 1]) * 3
    rows = np.arange(n * B)

    def d(x):
        X = x.reshape(n, m, 3)
        return X[:, b[:, 0]] - X[:, b[:, 1]]

    def fun(x):
        return np.linalg.norm(d(x), axis=-1).ravel()

    def jac(x):
        u = d(x) / np.linalg.norm(d(x), axis=-1, keepdims=True)
        J = np.zeros((n * B, N))
        for a in range(3):
            J[rows, (ia + a).ravel()] += u[..., a].ravel()
            J[rows, (ib + a).ravel()] -= u[..., a].ravel()
        return J

    def hess(x, lam):
        dd = d(x)
        ln = np.linalg.norm(dd, axis=-1)
        u = dd / ln[..., None]
        blocks = (lam.reshape(n, B) / ln)[..., None, None] * (
            np.eye(3) - u[..., :, None] * u[..., None, :]
        )
        H = np.zeros((N, N))
        for f in range(n):
            for k in range(B):
                sa, sb = slice(ia[f, k], ia[f, k] + 3), slice(ib[f, k], ib[f, k] + 3)
                H[sa, sa] += blocks[f, k]
                H[sb, sb] += blocks[f, k]
                H[sa, sb] -= blocks[f, k]
                H[sb, sa] -= blocks[f, k]
        return H

    target = np.tile(lengths, n)
    return NonlinearConstraint(fun, target, target, jac=jac, hess=hess)


@pytest.mark.parametrize("name", MESH_METHODS)
def test_final_step_is_the_constrained_minimiser(monkeypatch, name):
    """The final morph step's answer is the minimiser of that step's quadratic energy under the
    exact bone lengths: scipy's trust-constr, started from the source, reaches the same point.

    The final step (default laplacian_target=previous_step, docs/method.md) minimises
    E(x) = 1/2 x^T Q x - c^T x + const with Q from build_problem and c = rhs(last step, x_prev),
    x_prev the previous step's result (its Laplacian coordinates are the target), recorded here
    by a spy on Problem.rhs. Stopping is tightened (tol 1e-12, kkt_tol 1e-10): with the default
    tol 1e-6 / kkt_tol 1e-5 the answer is stationary only to 1e-5 and lies up to 2.4e-4 m (energy
    6e-7 relative) from the exact minimiser on this case, measured, which would need tolerances
    too loose to catch a wrong answer. Measured with the tight stopping: positions agree to
    <= 6.2e-9 m, energies to <= 7e-13 relative (both within 6.2e-9 m of a Newton-KKT polish of
    trust-constr's answer); asserted 1e-7 m and 1e-10. A 1% change of w_acc moves the exact
    minimiser by 1.5e-7 to 1.3e-5 m.
    """
    from mcmr.optimize import problem as problem_mod

    scene = two_sticks(5)
    n = scene.n_frames
    method = get_method(name)
    lengths = target_lengths(scene, [2.0, 1.0])
    S = _S(scene) if method.stiffness else np.ones((scene.n_joints, 3))
    cfg = SolverConfig(tol=1e-12, kkt_tol=1e-10)
    seen = []
    rhs = problem_mod.Problem.rhs

    def spy(self, ctx, x):
        if ctx.last:
            seen.append(x.copy())
        return rhs(self, ctx, x)

    monkeypatch.setattr(problem_mod.Problem, "rhs", spy)
    r = retarget(scene, lengths, method, S, cfg, n_neighbors=5)
    monkeypatch.undo()
    assert r.stats["independent_groups"] == 1 and len(seen) == 1
    assert r.stats["step_bone_err"][-1] < 1e-12
    for k in ("t_pre_per_frame", "t_retarget_per_frame", "t_total_per_frame"):
        assert r.stats[k] > 0

    prob = ProblemInputs(scene, r.meshes, lengths, S, method, cfg, FLOOR_HEIGHT).build()
    ctx = prob.context(cfg.morph_steps, cfg.morph_steps)
    x_prev = seen[0]
    Q, c = prob.Q.toarray(), prob.rhs(ctx, x_prev)
    terms = [t.quad.with_target(t.target(ctx, x_prev)) for t in prob.terms]

    def energy(x):  # the full energy (>= 0), sum of the terms' 1/2 (A x - t)^T W (A x - t)
        return sum(t.value(x) for t in terms)

    ref = minimize(
        lambda x: 0.5 * x @ (Q @ x) - c @ x,
        scene.positions.ravel(),
        jac=lambda x: Q @ x - c,
        hess=lambda x: Q,
        method="trust-constr",
        constraints=[_exact_bone_constraint(scene, lengths)],
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 2000},
    )
    assert ref.status in (1, 2) and ref.constr_violation < 1e-12
    x = r.positions.ravel()
    assert abs(energy(x) - energy(ref.x)) <= 1e-10 * energy(ref.x)
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-7)
    assert relative_bone_error(ref.x.reshape(n, -1, 3), scene.bones, lengths).max() < 1e-12


@pytest.mark.parametrize("name", MESH_METHODS)
@pytest.mark.parametrize("target", ["source", "previous_step"])
def test_identity_target_returns_source_with_relative_acceleration(scene, name, target):
    cfg = SolverConfig(acceleration="relative", laplacian_target=target)
    r = retarget(scene, scene.source_lengths, get_method(name), _S(scene), cfg, n_neighbors=5)
    assert np.abs(r.positions - scene.positions).max() < 1e-9


@pytest.mark.parametrize("name", MESH_METHODS)
@pytest.mark.parametrize("target", ["source", "previous_step"])
def test_identity_target_with_absolute_acceleration_moves_joints_a_little(scene, name, target):
    """Unit scale, default (absolute) acceleration: the source is feasible and has zero
    Laplacian and pin energy, so the answer is the source smoothed a little.

    Upper bound, derived: with e = x - v and g = w_acc D^T D v (the energy's gradient at the
    source v), E(x) - E(v) = 1/2 e^T Q e + g^T e. A minimiser reached from v has E(x) <= E(v),
    so |e|_Q <= 2 |g|_{Q^-1} and each coordinate |e_i| <= 2 |g|_{Q^-1} sqrt((Q^-1)_ii) =: B_i
    (2.9-3.7 mm here, about 1% of the shortest bone). This is a theorem for 'source' targets (one
    energy at every step; measured |e_i| <= 0.13 B_i). With 'previous_step' each morph step
    re-measures the targets on the last result, so the smoothing compounds over the 10 steps
    (about twice as far: measured <= 0.29 B_i) and B_i is the single-solve bound, not a theorem.
    Lower side: where the source accelerates (hand, foot) joints must move well above the
    solver's precision (identity answers are the source to 1e-9 m; measured >= 8.8e-5 m,
    asserted 1e-5 m), and the output's acceleration must fall (measured to 0.82-0.93 of the
    source's, asserted <= 0.95), so ignoring the acceleration term fails. On high_five with the
    default config the same smoothing moves joints up to 3.6 cm (mean 3.5 mm): its source
    accelerates far more (up to 4.8 cm per frame^2 against 0.7 mm here).
    """
    method = get_method(name)
    S = _S(scene) if method.stiffness else np.ones((scene.n_joints, 3))
    cfg = SolverConfig(laplacian_target=target)
    assert cfg.acceleration == "absolute"
    r = retarget(scene, scene.source_lengths, method, S, cfg, n_neighbors=5)
    v = scene.positions
    e = (r.positions - v).ravel()

    acc = v[:-2] - 2 * v[1:-1] + v[2:]  # (n-2, m, 3) per-frame second differences
    g = np.zeros_like(v)
    g[:-2] += acc
    g[1:-1] -= 2 * acc
    g[2:] += acc
    g = cfg.w_acc * g.ravel()
    Q = ProblemInputs(scene, r.meshes, scene.source_lengths, S, method, cfg, FLOOR_HEIGHT).build().Q
    Qi = np.linalg.inv(Q.toarray())
    bound = 2 * np.sqrt(g @ Qi @ g) * np.sqrt(np.diag(Qi))
    assert bound.max() < 0.015 * scene.source_lengths.min()
    assert np.all(np.abs(e) <= bound)
    if target == "source":  # one energy: E(x) - E(v) < 0 (measured -0.10 E(v))
        e_source = 0.5 * cfg.w_acc * (acc**2).sum()
        assert 0.5 * e @ (Q @ e) + g @ e < -0.01 * e_source

    moving = np.abs(acc).max(axis=(0, 2)) > 1e-9
    assert np.asarray(scene.joint_names)[moving].tolist() == ["Hand", "Foot"] * 2
    assert np.linalg.norm(r.positions - v, axis=-1)[:, moving].max(axis=0).min() > 1e-5
    out = r.positions[:-2] - 2 * r.positions[1:-1] + r.positions[2:]
    assert np.linalg.norm(out) <= 0.95 * np.linalg.norm(acc)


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


def test_a_finer_continuation_where_k_morph_steps_do_not_converge(scene):
    """solver.morph_refinements: one morph step to A at 2.5x with 5 final linearisations does
    not converge; solved again with 2, 4, then 8 steps it does, every attempt's linearisations
    counted. Where k steps converge, nothing changes (bit for bit)."""
    lengths = target_lengths(scene, [2.5, 1.0])
    m = get_method("srp_wos")
    with pytest.raises(ConvergenceError, match="did not converge"):
        retarget(scene, lengths, m, None, SolverConfig(morph_steps=1, max_iter=5,
                                                       morph_refinements=0))  # fmt: skip
    with pytest.raises(ConvergenceError, match=r"with 4 morph steps, refined from 1"):
        retarget(scene, lengths, m, None, SolverConfig(morph_steps=1, max_iter=5))  # 2: 1, 2, 4
    r = retarget(scene, lengths, m, None, SolverConfig(morph_steps=1, max_iter=5,
                                                       morph_refinements=4))  # fmt: skip
    assert r.stats["converged"] and r.stats["bone_err_max"] < 1e-6
    assert r.stats["morph_steps_used"] == 8 and r.stats["morph_steps"] == 1
    assert r.stats["iterations"] >= 5 + 6 + 8 + 8  # the attempts with 1, 2 and 4 steps too
    assert len(r.stats["step_bone_err"]) == 1
    a = retarget(scene, lengths, m, None, SolverConfig(morph_refinements=0))
    b = retarget(scene, lengths, m, None, SolverConfig())
    assert b.stats["morph_steps_used"] == 10 and np.array_equal(a.positions, b.positions)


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
        ({"hold_after": 0}, "solver.hold_after"),
        ({"polish": -1}, "solver.polish"),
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
    from mcmr.model.repeat import side_by_side

    base = two_sticks(8)
    far = side_by_side(base, 2, spacing=50.0)  # copies never share a kNN edge
    lengths = target_lengths(far, [2.0, 1.0, 2.0, 1.0])
    S = stiffness_weights(far.joint_names, CLASSES, W)
    EXACT = SolverConfig(kind="banded", inexact_rtol=None)  # every step exact
    split = retarget(far, lengths, get_method("db_ws"), S, EXACT, n_neighbors=5)
    joint = retarget(
        far,
        lengths,
        get_method("db_ws"),
        S,
        dataclasses.replace(EXACT, split_groups=False),
        n_neighbors=5,
    )
    assert split.stats["independent_groups"] == 2 and joint.stats["independent_groups"] == 1
    assert np.abs(split.positions - joint.positions).max() < 1e-6
    alone = retarget(
        base,
        target_lengths(base, [2.0, 1.0]),
        get_method("db_ws"),
        S[:12],
        EXACT,
        n_neighbors=5,
    )
    np.testing.assert_allclose(split.positions[:, 12:] - [50.0, 0, 0], alone.positions, atol=1e-9)
    # Delaunay connects everything: one group.
    d = retarget(far, lengths, get_method("srp_ws"), S, EXACT)
    assert d.stats["independent_groups"] == 1
