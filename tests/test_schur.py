"""The Schur-complement solver (energy factorised once, constraints by PCG) reaches the
reference solver's solution, exactly when asked to and within its tolerance when not."""

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import CLASSES, two_sticks
from test_banded import W
from test_motion_quality import FOOT, MCMR, _sticks_pushed_together

from mcmr.core.errors import ConfigError, SolverError
from mcmr.energy.operators import FrameRows, linearise_bones
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, solve
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.linsolve.schur import SchurSolver
from mcmr.model.methods import MESH_METHODS, get_method
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize import SolverConfig, retarget

GROUPS = {True: [[0, 1, 2]], False: [[0], [1], [2]], "xz": [[0, 2], [1]]}


def _random_energy(n, m, rng, same_axes):
    """An SPD Q shaped like the energy: dense per-axis joint blocks per frame, diagonal
    couplings to the frames one and two away, no cross-axis terms. ``same_axes``: True (one
    block for all axes), False (three) or 'xz' (x and z alike, y different)."""
    blocks = []
    for _ in range(n):
        blk = np.zeros((3 * m, 3 * m))
        X = [rng.normal(size=(m, m)) for _ in range(3)]
        pick = {True: [0, 0, 0], False: [0, 1, 2], "xz": [0, 1, 0]}[same_axes]
        for a in range(3):
            Xa = X[pick[a]]
            blk[a::3, a::3] = Xa @ Xa.T + np.eye(m)
        blocks.append(blk)
    Q = sp.block_diag(blocks)
    for off in (1, 2):
        d = 0.3 * np.ones(3 * m * (n - off))
        Q = Q + sp.diags([d, d], [off * 3 * m, -off * 3 * m])
    return Q.tocsc()


@pytest.mark.parametrize("precond", ["pairs", "frame"])
@pytest.mark.parametrize("same_axes", [True, False, "xz"])
def test_schur_solves_the_kkt_system_with_extra_rows(same_axes, precond):
    scene = two_sticks(7)
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(5)
    Q = _random_energy(n, m, rng, same_axes)
    lin = linearise_bones(scene.positions, scene.bones, 1.3 * scene.source_lengths)
    c = rng.normal(size=3 * m * n)
    rows = []  # a different number of rows per frame, none in frame 0
    for f in range(1, n):
        for _ in range(f % 3 + 1):
            a = np.zeros(3 * m)
            a[rng.integers(0, 3 * m, size=3)] = rng.normal(size=3)
            rows.append((f, a, float(rng.normal())))
    extra = FrameRows.from_rows(n, m, rows)
    s, ref = SchurSolver(precond), ReferenceSolver()
    s.prepare(Q, n, m)
    ref.prepare(Q)
    assert s.groups == GROUPS[same_axes] and len(s.factors) == len(s.groups)
    for e in (None, extra):
        got, want = s.solve(c, lin, e), ref.solve(c, lin, e)
        np.testing.assert_allclose(got.x, want.x, atol=1e-9, rtol=0)
        np.testing.assert_allclose(got.lam, want.lam, atol=1e-8, rtol=0)
        np.testing.assert_allclose(got.lam_extra, want.lam_extra, atol=1e-8, rtol=0)
    first = s.cg_iterations[-1]
    s.solve(c, lin, extra)  # warm start from the same problem's multipliers: nothing to do
    assert first > 5 and s.cg_iterations[-1] <= 1
    loose = SchurSolver(precond)
    loose.prepare(Q, n, m)
    approx = loose.solve(c, lin, extra, rtol=1e-3)
    He, he = extra.sparse()
    H = sp.vstack([lin.H, He])
    res = np.linalg.norm(H @ approx.x - np.concatenate([lin.h, he]))
    assert 0 < loose.cg_iterations[-1] < first
    assert res > 1e-8 * np.linalg.norm(he)  # it really stopped early...
    assert np.abs(approx.x - want.x).max() < 0.05 * np.abs(want.x).max()  # ...near the answer


@pytest.mark.parametrize("name", MESH_METHODS)
@pytest.mark.parametrize("accel", ["absolute", "relative"])
def test_schur_equals_reference_in_retargeting(name, accel):
    scene = two_sticks(9)
    S = stiffness_weights(scene.joint_names, CLASSES, W)  # anisotropic: three factors
    lengths = target_lengths(scene, [1.5, 0.8])
    out = {}
    for kind, rtol in (("reference", None), ("schur", None), ("schur_inexact", 1e-5)):
        cfg = SolverConfig(kind=kind.split("_")[0], acceleration=accel, inexact_rtol=rtol)
        out[kind] = retarget(scene, lengths, get_method(name), S, cfg, n_neighbors=5)
    ref = out["reference"].positions
    assert out["schur"].stats["solver"] == "schur"
    assert out["schur"].stats["iterations"] == out["reference"].stats["iterations"]
    np.testing.assert_allclose(out["schur"].positions, ref, atol=1e-9, rtol=0)
    inexact = np.abs(out["schur_inexact"].positions - ref).max()
    assert 0 < inexact < 1e-6
    assert out["schur_inexact"].stats["bone_err_max"] < 1e-6


def test_schur_with_every_constraint_of_mcmr():
    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    out = {}
    for kind in ("banded", "schur"):
        out[kind] = retarget(
            scene, lengths, MCMR, None,
            SolverConfig(kind=kind, max_iter=300, inexact_rtol=None), n_neighbors=4,
            foot_contact=FOOT, capsule_radius=radius,
        )  # fmt: skip
    a, b = out["schur"], out["banded"]
    assert a.stats["active_rows"] > 0 and a.stats["planted_frames"] > 0
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-8)
    assert a.stats["converged"] and a.positions[..., 1].min() >= -1e-9


def test_schur_on_real_data_within_a_micrometre(data_dir):
    base = [f"data_dir={data_dir}", "sequence.stop=70", "target.scales=[2.0,1.0]"]
    banded = compose_run_config(*base, "solver=banded")
    fast = compose_run_config(*base, "solver=schur")
    assert fast.solver.inexact_rtol == 1e-5  # the schur config's own default
    framewise = compose_run_config(*base, "solver=schur", "solver.preconditioner=frame")
    scene = load_scene(banded.sequence, banded.skeleton, banded.data_dir)
    a, _ = solve(banded, scene)
    b, _ = solve(fast, scene)
    c, _ = solve(framewise, scene)
    for out in (b, c):
        d = np.abs(a.positions - out.positions).max()
        assert 1e-10 < d < 1e-6, d
        assert out.stats["bone_err_max"] < 1e-6 and out.stats["kkt_residual"] < 1e-5
    # The exact two-frame windows need far fewer iterations than per-frame blocks (measured
    # on 70 frames: see docs/performance.md); the direct solver reports none.
    assert a.stats["linear_iterations"] == 0
    assert 0 < b.stats["linear_iterations"] < 0.7 * c.stats["linear_iterations"]


def test_schur_rejects_what_it_cannot_solve():
    scene = two_sticks(6)
    n, m = scene.n_frames, scene.n_joints
    N = 3 * m * n
    cross = sp.identity(N) + sp.csr_matrix(([0.1, 0.1], ([0, 1], [1, 0])), shape=(N, N))
    with pytest.raises(SolverError, match="cross-axis"):
        SchurSolver().prepare(cross.tocsc(), n, m)
    far = sp.identity(N) + sp.diags([np.full(N - 9 * m, 0.1)] * 2, [9 * m, -9 * m])
    with pytest.raises(SolverError, match="at most two frames"):
        SchurSolver().prepare(far.tocsc(), n, m)
    with pytest.raises(SolverError, match="not positive definite.*solver.kind=banded"):
        SchurSolver().prepare(sp.csc_matrix((N, N)), n, m)
    with pytest.raises(ConfigError, match="solver.inexact_rtol"):
        SolverConfig(inexact_rtol=2.0)
    s = SchurSolver()
    s.prepare(_random_energy(n, m, np.random.default_rng(1), True), n, m)
    a = np.zeros(3 * m)
    a[4] = 1.0
    twice = FrameRows.from_rows(n, m, [(2, a, 0.1), (2, a, 0.1)])  # the same row twice
    lin = linearise_bones(scene.positions, scene.bones, scene.source_lengths)
    with pytest.raises(SolverError, match="frame are linearly dependent"):
        s.solve(np.zeros(N), lin, twice)


def test_vertical_slide_changes_no_solution_and_makes_the_axes_alike(monkeypatch):
    """The no-slide term's vertical rows target the change of the planted height the contact
    rows hold at both frames: zero on the feasible set. Without them the answer is the same,
    but y's block of Q differs from x's and z's (two factors instead of one)."""
    from mcmr.energy.terms import SlideTerm
    from mcmr.linsolve import make_solver
    from mcmr.optimize import optimizer

    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    made = []

    def recording(kind, preconditioner="pairs", coarse=True):
        made.append(make_solver(kind, preconditioner, coarse))
        return made[-1]

    monkeypatch.setattr(optimizer, "make_solver", recording)

    def run():
        return retarget(
            scene, lengths, MCMR, None,
            SolverConfig(kind="schur", max_iter=300, inexact_rtol=None), n_neighbors=4,
            foot_contact=FOOT, capsule_radius=radius,
        )  # fmt: skip

    full = run()
    init = SlideTerm.__init__

    def horizontal_only(self, *args, **kw):
        init(self, *args, **kw)
        k = len(self._f)
        self.quad.w[k : 2 * k] = 0.0  # rows of axis 1 (up) weigh nothing

    monkeypatch.setattr(SlideTerm, "__init__", horizontal_only)
    horizontal = run()
    assert full.stats["planted_frames"] > 0
    assert made[0].groups == [[0, 1, 2]] and made[1].groups == [[0, 2], [1]]
    np.testing.assert_allclose(full.positions, horizontal.positions, atol=1e-8)


@pytest.mark.parametrize("fail_at", [1, 8])
def test_auto_hands_over_to_banded_from_the_start_where_schur_cannot_solve(
    monkeypatch, caplog, fail_at
):
    """auto runs schur; when a linearisation fails (at the first call, or at the eighth, once
    the floor and collision active sets have moved), banded solves the problem again from its
    initial state: the same answer as banded alone."""
    from mcmr.core.errors import LinearSolveError

    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)

    def run(kind, **kw):
        return retarget(
            scene, lengths, MCMR, None,
            SolverConfig(kind=kind, max_iter=300, **{"inexact_rtol": None, **kw}),
            n_neighbors=4, foot_contact=FOOT, capsule_radius=radius,
        )  # fmt: skip

    auto = run("auto")
    banded = run("banded")
    assert auto.stats["solver"] == "schur" and auto.stats["linear_iterations"] > 0
    solve, calls = SchurSolver.solve, []

    def failing(self, *a, **kw):
        calls.append(1)
        if len(calls) == fail_at:
            raise LinearSolveError("the schur solve did not converge (made to fail)")
        return solve(self, *a, **kw)

    monkeypatch.setattr(SchurSolver, "solve", failing)
    with pytest.raises(LinearSolveError, match="made to fail"):
        run("schur")
    calls.clear()
    with caplog.at_level("WARNING", logger="mcmr"):
        handed = run("auto")
    assert handed.stats["solver"] == "banded" and handed.stats["linear_iterations"] == 0
    assert "solving with the banded solver instead" in caplog.text
    np.testing.assert_allclose(handed.positions, banded.positions, atol=1e-12)
    calls.clear()
    with pytest.raises(LinearSolveError, match="would need more memory than limits.memory_gb"):
        run("auto", fallback=False)


def test_schur_finds_dependent_rows_that_appear_without_changing_the_row_count():
    """The preconditioner is rebuilt for frames whose rows changed, not only their count, so
    rows that become dependent at a later call are named, not left to a stalled PCG."""
    scene = two_sticks(6)
    n, m = scene.n_frames, scene.n_joints
    s = SchurSolver()
    s.prepare(_random_energy(n, m, np.random.default_rng(1), True), n, m)
    lin = linearise_bones(scene.positions, scene.bones, scene.source_lengths)
    a, b = np.zeros(3 * m), np.zeros(3 * m)
    a[4], b[7] = 1.0, 1.0
    s.solve(np.zeros(3 * m * n), lin, FrameRows.from_rows(n, m, [(2, a, 0.1), (2, b, 0.1)]))
    with pytest.raises(SolverError, match="frame are linearly dependent"):
        s.solve(np.zeros(3 * m * n), lin, FrameRows.from_rows(n, m, [(2, a, 0.1), (2, a, 0.2)]))


def test_a_problem_solved_twice_gives_the_same_answer_and_measuring_changes_nothing():
    """The constraints hold no state: the active sets are the solve's (a second solve of the
    same problem starts from empty ones, as the auto fallback does), and the stationarity test
    reads them without changing them."""
    import copy

    from mcmr.model.mesh import build_meshes
    from mcmr.optimize import ProblemInputs
    from mcmr.optimize.api import scene_extras
    from mcmr.optimize.optimizer import kkt_residual, new_states, solve_problem

    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    cfg = SolverConfig(kind="banded", max_iter=300)
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    extras = scene_extras(scene, MCMR, FOOT, radius)
    problem = ProblemInputs(scene, meshes, lengths, np.ones((scene.n_joints, 3)), MCMR, cfg,
                            0.0, extras).build()  # fmt: skip
    first, second = solve_problem(problem, cfg), solve_problem(problem, cfg)
    assert first.active_rows > 0  # the floor or collision rows were active at the end
    np.testing.assert_array_equal(first.x, second.x)
    assert first.iterations == second.iterations
    ctx = problem.context(cfg.morph_steps, cfg.morph_steps)
    states = new_states(problem)
    before = copy.deepcopy(states)
    c = problem.rhs(ctx, first.x)
    kkt_residual(problem, first.x, c, ctx, states)
    for a, b in zip(states, before, strict=True):
        assert (a is None and b is None) or np.array_equal(a.on, b.on)
