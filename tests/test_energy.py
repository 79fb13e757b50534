"""The sparse assembly against dense, loop-built references on a tiny problem."""

import numpy as np
import pytest
from helpers import two_sticks

from mcmr.energy.operators import (
    QuadraticTerm,
    assemble,
    joint_selector,
    laplacian_operator,
    linearise_bones,
    second_difference_operator,
)
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.model.mesh import build_meshes
from mcmr.model.methods import get_method
from mcmr.model.targets import target_lengths
from mcmr.optimize import ProblemInputs, SolverConfig

N_FRAMES = 4


@pytest.fixture(scope="module")
def tiny():
    scene = two_sticks(N_FRAMES)
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    return scene, meshes


def dense_laplacian(scene, meshes):
    n, m = scene.n_frames, scene.n_joints
    A = np.zeros((3 * m * n, 3 * m * n))
    for i in range(n):
        p = scene.positions[i]
        for j in range(m):
            nb = [k for (jj, k) in meshes.edges[i] if jj == j]
            inv = np.array([1.0 / np.linalg.norm(p[j] - p[k]) for k in nb])
            w = inv / inv.sum()
            for a in range(3):
                r = (i * m + j) * 3 + a
                A[r, r] += 1.0
                for k, wk in zip(nb, w, strict=True):
                    A[r, (i * m + k) * 3 + a] -= wk
    return A


def dense_second_difference(n, m):
    D = np.zeros((3 * m * (n - 2), 3 * m * n))
    for i in range(1, n - 1):
        for q in range(3 * m):
            r = (i - 1) * 3 * m + q
            D[r, (i - 1) * 3 * m + q] = 1
            D[r, i * 3 * m + q] = -2
            D[r, (i + 1) * 3 * m + q] = 1
    return D


def test_laplacian_operator_equals_dense(tiny):
    scene, meshes = tiny
    L = laplacian_operator(meshes, scene.positions).toarray()
    np.testing.assert_allclose(L, dense_laplacian(scene, meshes), atol=1e-13)


def test_second_difference_equals_dense():
    np.testing.assert_array_equal(
        second_difference_operator(5, 3).toarray(), dense_second_difference(5, 3)
    )
    np.testing.assert_allclose(
        second_difference_operator(5, 3, dt=0.5).toarray(), dense_second_difference(5, 3) * 4
    )


def test_assembled_system_equals_dense(tiny):
    scene, meshes = tiny
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(1)
    v = scene.positions.ravel()
    s = rng.uniform(0.1, 10, size=(m, 3))
    L = laplacian_operator(meshes, scene.positions)
    D = second_difference_operator(n, m)
    P = joint_selector(scene.roots, n, m)
    r = rng.normal(size=P.shape[0])
    terms = [
        QuadraticTerm("lap", L, np.tile(s.ravel(), n), L @ v),
        QuadraticTerm("acc", D, np.full(D.shape[0], 0.2), np.zeros(D.shape[0])),
        QuadraticTerm("pin", P, np.full(P.shape[0], 0.01), r),
    ]
    Q, c = assemble(terms)
    Ld = dense_laplacian(scene, meshes)
    Dd = dense_second_difference(n, m)
    Pd = np.zeros((3 * n * 2, 3 * m * n))
    row = 0
    for i in range(n):
        for j in scene.roots:
            for a in range(3):
                Pd[row, (i * m + j) * 3 + a] = 1
                row += 1
    Sd = np.diag(np.tile(s.ravel(), n))
    Qd = Ld.T @ Sd @ Ld + 0.2 * Dd.T @ Dd + 0.01 * Pd.T @ Pd
    cd = Ld.T @ Sd @ (Ld @ v) + 0.01 * Pd.T @ r
    np.testing.assert_allclose(Q.toarray(), Qd, atol=1e-10)
    np.testing.assert_allclose(c, cd, atol=1e-10)
    # Energy value: E(x) = sum of terms = 1/2 x'Qx - c'x + const.
    x = v + rng.normal(scale=0.1, size=v.shape)
    e = sum(t.value(x) for t in terms) - sum(t.value(np.zeros_like(x)) for t in terms)
    assert e == pytest.approx(0.5 * x @ (Qd @ x) - cd @ x, rel=1e-10)


def test_bone_jacobian_is_the_derivative_of_length(tiny):
    scene, _ = tiny
    rng = np.random.default_rng(2)
    x = scene.positions + rng.normal(scale=0.05, size=scene.positions.shape)
    lin = linearise_bones(x, scene.bones, scene.source_lengths)
    H, h = lin.H, lin.h
    b = scene.bones
    length = lambda y: np.linalg.norm(y[:, b[:, 0]] - y[:, b[:, 1]], axis=-1).ravel()  # noqa: E731
    # |d| is homogeneous of degree one, so H x equals the current lengths exactly.
    np.testing.assert_allclose(H @ x.ravel(), length(x), rtol=1e-12)
    eps = 1e-6
    dx = rng.normal(size=x.shape)
    fd = (length(x + eps * dx) - length(x - eps * dx)) / (2 * eps)
    np.testing.assert_allclose(H @ dx.ravel(), fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(h, np.tile(scene.source_lengths, N_FRAMES))


def test_solution_satisfies_kkt_and_linearised_constraints(tiny):
    scene, meshes = tiny
    n, m = scene.n_frames, scene.n_joints
    v = scene.positions.ravel()
    L = laplacian_operator(meshes, scene.positions)
    D = second_difference_operator(n, m)
    P = joint_selector(scene.roots, n, m)
    Q, c = assemble(
        [
            QuadraticTerm("lap", L, np.ones(L.shape[0]), L @ v),
            QuadraticTerm("acc", D, np.full(D.shape[0], 0.2), np.zeros(D.shape[0])),
            QuadraticTerm("pin", P, np.full(P.shape[0], 0.01), P @ v),
        ]
    )
    lin = linearise_bones(scene.positions, scene.bones, 1.5 * scene.source_lengths)
    H, h = lin.H, lin.h
    solver = ReferenceSolver()
    solver.prepare(Q)
    sol = solver.solve(c, lin)
    x, lam = sol.x, sol.lam
    np.testing.assert_allclose(H @ x, h, atol=1e-10)
    np.testing.assert_allclose(Q @ x + H.T @ lam, c, atol=1e-9)
    assert not np.allclose(x, v)  # the constraints moved it


def dense_step_energy(scene, meshes, S, lengths, cfg, step, x_prev, floor):
    """One morph step's energy, loop-built from docs/method.md ("Energy of one morph step"):

        E = sum_i 1/2 (M_i x_i - b_i)^T S (M_i x_i - b_i)
          + w_acc/2 sum_i |x_{i-1} - 2 x_i + x_{i+1} - a_i|^2   (over dt^2 in per_second2)
          + w_pin/2 sum_i sum_c |x_{i,root_c} - r_{i,c}|^2

    as 1/2 x^T Q x - c^T x + const. b_i: the source's Laplacian coordinates, or (previous_step,
    step > 1) those of ``x_prev``; a_i: 0 (absolute) or the source's (relative); r: the source
    root with its height above the floor scaled by 1 + step/k (s_c - 1), s_c = total target over
    total source bone length of the root's character.
    """
    n, m = scene.n_frames, scene.n_joints
    N = 3 * m * n
    V = scene.positions
    Q, c = np.zeros((N, N)), np.zeros(N)
    const = 0.0

    def idx(i, j, a):
        return (i * m + j) * 3 + a

    def add(row, w, t):  # 1/2 w (row . x - t)^2
        nonlocal const
        Q[:, :] += w * np.outer(row, row)
        c[:] += w * t * row
        const += 0.5 * w * t * t

    ref = x_prev if (cfg.laplacian_target == "previous_step" and step > 1) else V
    for i in range(n):
        for j in range(m):
            nb = [k for (jj, k) in meshes.edges[i] if jj == j]
            inv = np.array([1.0 / np.linalg.norm(V[i, j] - V[i, k]) for k in nb])
            wts = inv / inv.sum()  # weights always from the source frame
            for a in range(3):
                row = np.zeros(N)
                row[idx(i, j, a)] += 1.0
                t = ref[i, j, a]
                for k, wk in zip(nb, wts, strict=True):
                    row[idx(i, k, a)] -= wk
                    t -= wk * ref[i, k, a]
                add(row, S[j, a], t)
    s = (scene.fps**2) if cfg.acceleration_units == "per_second2" else 1.0
    for i in range(1, n - 1):
        for j in range(m):
            for a in range(3):
                row = np.zeros(N)
                row[idx(i - 1, j, a)] = s
                row[idx(i, j, a)] = -2 * s
                row[idx(i + 1, j, a)] = s
                t = 0.0
                if cfg.acceleration == "relative":
                    t = s * (V[i - 1, j, a] - 2 * V[i, j, a] + V[i + 1, j, a])
                add(row, cfg.w_acc, t)
    for root in scene.roots:
        ch = scene.character[root]
        mine = [b for b in range(len(scene.bones)) if scene.character[scene.bones[b, 0]] == ch]
        size = sum(lengths[b] for b in mine) / sum(scene.source_lengths[b] for b in mine)
        f = 1.0 + step / cfg.morph_steps * (size - 1.0)
        for i in range(n):
            for a in range(3):
                row = np.zeros(N)
                row[idx(i, root, a)] = 1.0
                t = V[i, root, a] if a != 1 else floor + f * (V[i, root, 1] - floor)
                add(row, cfg.pin_weight, t)
    return Q, c, const


@pytest.mark.parametrize(
    "acceleration, units, laplacian_target, step",
    [
        ("absolute", "per_frame", "previous_step", 3),
        ("relative", "per_frame", "previous_step", 1),
        ("relative", "per_second2", "source", 3),
        ("absolute", "per_second2", "previous_step", 4),
    ],
)
def test_problem_energy_equals_loop_built_reference(
    tiny, acceleration, units, laplacian_target, step
):
    """build_problem's Q and a step's right-hand side and energy against the loop-built
    formula: the stiffness tiling (frame-major, joint, axis), the acceleration target and dt
    scaling, the root pin and its scaled height, the Laplacian target of the step."""
    scene, meshes = tiny
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(7)
    S = rng.uniform(0.1, 10, size=(m, 3))  # every joint and axis its own weight
    cfg = SolverConfig(
        w_acc=0.3,
        acceleration=acceleration,
        acceleration_units=units,
        laplacian_target=laplacian_target,
        pin_weight=0.07,
        morph_steps=4,
    )
    lengths = target_lengths(scene, [2.0, 0.5])
    floor = -0.2
    prob = ProblemInputs(scene, meshes, lengths, S, get_method("db_ws"), cfg, floor).build()
    x_prev = scene.positions + rng.normal(scale=0.05, size=scene.positions.shape)
    ctx = prob.context(step, cfg.morph_steps)
    Qd, cd, const = dense_step_energy(scene, meshes, S, lengths, cfg, step, x_prev, floor)

    Q = prob.Q.toarray()
    np.testing.assert_allclose(Q, Qd, rtol=0, atol=1e-10 * np.abs(Qd).max())
    c = prob.rhs(ctx, x_prev)
    np.testing.assert_allclose(c, cd, rtol=0, atol=1e-10 * np.abs(cd).max())
    terms = [t.quad.with_target(t.target(ctx, x_prev)) for t in prob.terms]
    for _ in range(3):
        x = scene.positions.ravel() + rng.normal(scale=0.1, size=3 * m * n)
        e_ref = 0.5 * x @ (Qd @ x) - cd @ x + const
        assert sum(t.value(x) for t in terms) == pytest.approx(e_ref, rel=1e-10)
