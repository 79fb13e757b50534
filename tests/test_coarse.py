"""The schur solver's coarse correction along held chains (mcmr.linsolve.coarse): which rows
make a chain, the deflation's consistency with the Schur system, the same solution as the
reference solver in fewer PCG iterations, and the same retargeting without it."""

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import CLASSES, two_sticks
from test_banded import W
from test_motion_quality import FOOT as FOOT_SPEC
from test_motion_quality import MCMR

from mcmr.energy.operators import BoneLinearisation, FrameRows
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
            assert s.deflator.size == 2  # each character's foot height, over all 45 frames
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
    defl = s.deflator.deflation(RowSet(lin.u, lin.bones, extra.A, live), changed=True)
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
    # On these 70 frames of high_five: 175 against 242 (28% fewer), positions 2.8e-8 m apart.
    assert out[1].stats["linear_iterations"] < 0.85 * out[0].stats["linear_iterations"]


def _three_axis_problem(n=14, m=4, seed=0):
    """An energy whose three axis blocks differ (three factors) and extra rows holding joint 1
    along x on every frame (coefficient 2), joint 2 along z on frames 0-9 (-0.5) and joint 3
    along y on frames 3-13 (1.3), each frame's rows in a shuffled order, and rows with two
    nonzeros every fourth frame."""
    rng = np.random.default_rng(seed)
    N = n * m
    Q = sp.lil_matrix((3 * N, 3 * N))
    for a, scale in enumerate((1.0, 2.5, 0.7)):
        L = sp.diags([np.full(N - m, -1.0), np.full(N - 2 * m, 0.3)], [m, 2 * m], shape=(N, N))
        G = rng.normal(size=(m, m)) * 0.1
        A = (L + L.T) * scale + sp.diags(np.full(N, 3.0 * scale + 0.5))
        A = (A + sp.kron(sp.identity(n), G @ G.T)).toarray()
        idx = np.arange(N) * 3 + a
        Q[np.ix_(idx, idx)] = A
    rows = []
    for f in range(n):
        frame = []
        for col, coef, ok in ((3, 2.0, True), (8, -0.5, f < 10), (10, 1.3, f >= 3)):
            if ok:
                a = np.zeros(3 * m)
                a[col] = coef
                frame.append((f, a, 0.1))
        if f % 4 == 0:
            a = np.zeros(3 * m)
            a[[1, 6]] = [1.0, 0.4]
            frame.append((f, a, 0.0))
        rng.shuffle(frame)
        rows += frame
    return Q.tocsc(), n, m, rows, rng


def test_deflation_is_exact_on_every_call_with_chains_on_three_axes():
    """(S W)^T and E = W^T S W against the dense Schur matrix over a run of calls: new bone
    directions with the same rows (the extra rows' part reused), padded rows, a row gone
    (a chain split and one part too short), then the first rows again; and the solve equals
    the dense KKT solution."""
    Q, n, m, rows, rng = _three_axis_problem()
    bones = np.array([[1, 0], [2, 1], [3, 1]])
    B = len(bones)
    s = SchurSolver("pairs", coarse=True)
    s.prepare(Q, n, m)
    assert len(s.groups) == 3
    Qd = Q.toarray()
    c = rng.normal(size=3 * m * n)

    def lin(seed):
        u = np.random.default_rng(seed).normal(size=(n, B, 3))
        return BoneLinearisation(u / np.linalg.norm(u, axis=2, keepdims=True), bones, np.ones(B), m)

    def check(L, extra, pad=0, changed=True):
        A = np.pad(extra.A, ((0, 0), (0, pad), (0, 0)))
        R = B + A.shape[1]
        live = np.arange(R)[None, :] < (B + extra.count)[:, None]
        defl = s.deflator.deflation(RowSet(L.u, L.bones, A, live), changed)
        C = np.zeros((n * R, 3 * m * n))
        Hb = L.H.toarray()
        for f in range(n):
            C[f * R : f * R + B] = Hb[f * B : (f + 1) * B]
            C[f * R + B : (f + 1) * R, 3 * m * f : 3 * m * (f + 1)] = A[f]
        S = C @ np.linalg.solve(Qd, C.T)
        W = np.zeros((n * R, len(defl.Einv)))
        W[defl.row, defl.col] = defl.val
        np.testing.assert_allclose(defl.SWt, (S @ W).T, atol=1e-12)
        np.testing.assert_allclose(np.linalg.inv(defl.Einv), W.T @ S @ W, atol=1e-12)
        return defl

    extra = FrameRows.from_rows(n, m, rows)
    d = check(lin(1), extra)
    assert s.deflator.size == 3 and sorted(np.bincount(d.col)) == [10, 11, 14]
    check(lin(2), extra, changed=False)  # the extra rows' part reused, the bones' recomputed
    check(lin(3), extra, pad=2)
    fewer = FrameRows.from_rows(n, m, [r for r in rows if not (r[0] == 5 and r[1][10])])
    d = check(lin(4), fewer)
    assert sorted(np.bincount(d.col)) == [8, 10, 14]  # frames 3-4 of joint 3: too short
    check(lin(5), extra)
    for L, e in ((lin(6), extra), (lin(7), fewer)):
        He, he = e.sparse()
        H = sp.vstack([L.H, He]).toarray()
        K = np.block([[Qd, H.T], [H, np.zeros((len(H), len(H)))]])
        want = np.linalg.solve(K, np.r_[c, L.h, he])[: 3 * m * n]
        np.testing.assert_allclose(s.solve(c, L, e).x, want, atol=1e-9)
