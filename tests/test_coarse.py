"""The schur solver's coarse correction along held chains (mcmr.linsolve.coarse): which rows
make a chain, the deflation's consistency with the Schur system, the same solution as the
reference solver in fewer PCG iterations, and the same retargeting without it."""

import numpy as np
import pytest
from helpers import CLASSES, two_sticks
from test_banded import W
from test_motion_quality import FOOT as FOOT_SPEC
from test_motion_quality import MCMR

from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, solve
from mcmr.linsolve import SOLVERS, coarse
from mcmr.linsolve.preconditioners import RowSet
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.linsolve.schur import SchurSolver
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize import SolverConfig, retarget


def _held_foot_problem(anisotropic=False, n=45):
    """The last linearisation of mcmr's method on two stick figures, A at 2.0x, both feet
    planted on every frame (their heights held, the no-slide term tying them frame to frame):
    (Q, n, m, lin, extra, c) as the schur solver sees them. ``anisotropic``: per-axis
    stiffness, so that the three axis blocks of Q differ (three factors)."""
    scene = two_sticks(n)
    seen = {}

    class Capture(SchurSolver):
        def prepare(self, Q, n_frames, n_joints):
            seen["Q"] = Q
            super().prepare(Q, n_frames, n_joints)

        def solve(self, c, lin, extra=None, rtol=None):
            seen["call"] = (c, lin, extra)
            return super().solve(c, lin, extra, rtol)

    S = stiffness_weights(scene.joint_names, CLASSES, W) if anisotropic else None
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(SOLVERS, "schur", Capture)
        retarget(
            scene, target_lengths(scene, [2.0, 1.0]), MCMR, S, SolverConfig(kind="schur"),
            n_neighbors=4, foot_contact=FOOT_SPEC, capsule_radius=np.full(len(scene.bones), 0.05),
        )  # fmt: skip
    return (seen["Q"], n, scene.n_joints, *seen["call"][1:], seen["call"][0])


@pytest.mark.parametrize("anisotropic", [False, True])
def test_deflation_reaches_the_reference_solution_in_fewer_iterations(anisotropic):
    Q, n, m, lin, extra, c = _held_foot_problem(anisotropic)
    ref = ReferenceSolver()
    ref.prepare(Q)
    want = ref.solve(c, lin, extra)
    its = {}
    for on in (False, True):
        s = SchurSolver("pairs", coarse=on)
        s.prepare(Q, n, m)
        got = s.solve(c, lin, extra)
        np.testing.assert_allclose(got.x, want.x, atol=1e-9, rtol=0)
        np.testing.assert_allclose(got.lam_extra, want.lam_extra, atol=1e-8, rtol=0)
        its[on] = s.cg_iterations[-1]
        if on:
            assert s._coarse.size == 2  # each character's foot height, over all 45 frames
        assert len(s.groups) == (2 if anisotropic else 1)
    # 38 against 44 (one factor), 58 against 66 (two): the sticks' stances are the whole clip
    # and their bodies are small; on the shipped clips 20-33% fewer (docs/performance.md).
    assert its[True] < 0.9 * its[False], its


def test_the_deflation_start_leaves_no_residual_on_the_coarse_vectors():
    """After the start, W^T (b - S x) = 0 with S applied exactly: E = W^T S W and S W are
    those of the Schur system (a wrong weight, axis or coarse matrix leaves a residual)."""
    Q, n, m, lin, extra, c = _held_foot_problem(anisotropic=True)
    s = SchurSolver("pairs", coarse=True)
    s.prepare(Q, n, m)
    B, E = lin.u.shape[1], extra.A.shape[1]
    R = B + E
    live = np.arange(R)[None, :] < (B + extra.count)[:, None]
    defl = s._coarse.deflation(RowSet(lin.u, lin.bones, extra.A, live))
    He, _ = extra.sparse()
    # Rows in the solver's (frame, slot) order: bones then the frame's extra rows, padded.
    C = np.zeros((n * R, 3 * m * n))
    Hb = lin.H.toarray()
    for f in range(n):
        C[f * R : f * R + B] = Hb[f * B : (f + 1) * B]
    k = 0
    for f in range(n):
        for e in range(extra.count[f]):
            C[f * R + B + e] = He[k].toarray()
            k += 1
    S = C @ np.linalg.solve(Q.toarray(), C.T)
    rng = np.random.default_rng(2)
    b = rng.normal(size=(n, R)) * live
    x0 = rng.normal(size=(n, R)) * live
    x, r = defl.start(x0, b - (S @ x0.ravel()).reshape(n, R))
    np.testing.assert_allclose(r.ravel(), b.ravel() - S @ x.ravel(), atol=1e-10)
    Wt_r = np.bincount(defl.col, weights=defl.val * r.ravel()[defl.row])
    assert np.abs(Wt_r).max() < 1e-10 * np.abs(b).max()
    W = np.zeros((n * R, len(defl.Einv)))
    W[defl.row, defl.col] = defl.val
    np.testing.assert_allclose(defl.SWt, (S @ W).T, atol=1e-10)
    np.testing.assert_allclose(np.linalg.inv(defl.Einv), W.T @ S @ W, rtol=1e-8)


def test_chains_are_runs_of_one_held_coordinate(monkeypatch):
    n, m, B = 12, 4, 3
    X = np.zeros((n, 3, 3 * m))
    live = np.zeros((n, B + 3), dtype=bool)
    live[:, :B] = True

    def hold(f, slot, col, v=1.0):
        X[f, slot, col] = v
        live[f, B + slot] = True

    for f in [0, 1, 2, 3, 4, 6, 7, 8, 9, 10]:  # joint 1 height, broken at frame 5
        hold(f, 0, 3 * 1 + 1, 0.5)
    for f in range(2, 11):  # joint 2 along x, in slot 1 or 2
        hold(f, 1 + f % 2, 3 * 2)
    hold(0, 1, 3 * 3 + 2)
    hold(1, 1, 3 * 3 + 2)  # two frames: too short
    hold(7, 1, 3 * 3)
    X[7, 1, 3 * 3 + 1] = 0.3  # two nonzeros: not a held coordinate
    hold(11, 0, 3 * 1 + 1)
    live[11, B] = False  # a dead row holds nothing
    u = np.zeros((n, B, 3))
    bones = np.array([[1, 0], [2, 1], [3, 1]])
    monkeypatch.setattr(coarse, "MIN_CHAIN", 3)
    c = coarse.HeldChainCoarse(lambda a, V: V, n, m)
    got = c.chains(RowSet(u, bones, X, live))
    assert [(col, f.tolist()) for col, f, _, _ in got] == [
        (6, list(range(2, 11))),
        (4, [0, 1, 2, 3, 4]),
        (4, [6, 7, 8, 9, 10]),
    ]
    assert got[0][2].tolist() == [1 + f % 2 for f in range(2, 11)]  # each frame's own slot
    assert np.all(got[1][3] == 0.5)
    monkeypatch.setattr(coarse, "MAX_CHAINS", 2)
    monkeypatch.setattr(coarse, "MIN_CHAIN", 6)
    got = c.chains(RowSet(u, bones, X, live))
    assert [(col, len(f)) for col, f, _, _ in got] == [(6, 9)]


def test_the_coarse_correction_changes_iterations_not_the_retargeting(data_dir):
    base = [
        f"data_dir={data_dir}", "sequence.stop=70", "method=mcmr", "target.scales=[2.0,1.0]",
        "solver=schur",
    ]  # fmt: skip
    runs = {on: compose_run_config(*base, f"solver.coarse={str(on).lower()}") for on in (0, 1)}
    assert runs[1].solver.coarse is True and runs[0].solver.coarse is False
    scene = load_scene(runs[1].sequence, runs[1].skeleton, runs[1].data_dir)
    out = {on: solve(run, scene)[0] for on, run in runs.items()}
    assert out[1].stats["converged"] and out[0].stats["converged"]
    d = np.abs(out[1].positions - out[0].positions).max()
    assert d < 1e-6, d
    # Measured on 70 frames of high_five: about 30% fewer (docs/performance.md).
    assert out[1].stats["linear_iterations"] < 0.85 * out[0].stats["linear_iterations"]
