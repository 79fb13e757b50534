"""The schur solver's pieces: selected inversion of the banded factor, the exact two-frame
blocks of the Schur system, partial rebuilds, the SPD inverse, and the collision broad phase."""

import copy
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from helpers import two_sticks
from test_motion_quality import _sticks_pushed_together
from test_schur import _random_energy

from mcmr.body.geometry import segment_closest
from mcmr.core.errors import SolverError
from mcmr.energy.constraints import CollisionConstraint
from mcmr.energy.operators import FrameRows, linearise_bones
from mcmr.energy.terms import StepContext
from mcmr.linsolve.preconditioners import PairPreconditioner, RowSet, spd_inverse
from mcmr.linsolve.schur import SchurSolver, _upper_band
from mcmr.linsolve.selected_inverse import block_band_inverse, upper_band_blocks


@pytest.mark.parametrize("n", [1, 2, 3, 9])
def test_block_band_inverse_equals_the_dense_inverse_within_the_band(n):
    m = 4
    N = n * m
    rng = np.random.default_rng(n)
    i, j = np.indices((N, N))
    A = np.where(np.abs(i - j) <= 2 * m, rng.uniform(-1, 1, (N, N)), 0.0)
    Q = A + A.T + 2 * (4 * m + 1) * np.eye(N)  # the full band, SPD by diagonal dominance
    ab = sla.cholesky_banded(_upper_band(sp.csr_matrix(Q), 2 * m))
    U = upper_band_blocks(ab, n, m, 2)
    dense_U = np.linalg.cholesky(Q).T
    Zd = np.linalg.inv(Q)
    Z = block_band_inverse(ab, n, m, 2)
    for k in range(n):
        for d in range(3):
            if k + d < n:
                blk = np.s_[k * m : (k + 1) * m, (k + d) * m : (k + d + 1) * m]
                np.testing.assert_allclose(U[k, d], dense_U[blk], atol=1e-12)
                np.testing.assert_allclose(Z[k, d], Zd[blk], atol=1e-12 * np.abs(Zd).max())
            else:
                assert not Z[k, d].any()


def _rows_and_dense_schur(same_axes, seed=3, n=6):
    """A solver prepared on a random energy, a RowSet with bone rows and 0-3 extra rows per
    frame (so padded rows too), and the dense Schur matrix C Q^-1 C^T built independently."""
    scene = two_sticks(n)
    m = scene.n_joints
    rng = np.random.default_rng(seed)
    Q = _random_energy(n, m, rng, same_axes)
    s = SchurSolver("pairs")
    s.prepare(Q, n, m)
    lin = linearise_bones(scene.positions, scene.bones, scene.source_lengths)
    rows = []
    for f in range(n):
        for _ in range((f * 7) % 4):
            a = np.zeros(3 * m)
            a[rng.integers(0, 3 * m, size=4)] = rng.normal(size=4)
            rows.append((f, a, 0.0))
    extra = FrameRows.from_rows(n, m, rows)
    B, E = lin.u.shape[1], extra.A.shape[1]
    R = B + E
    live = np.arange(R)[None, :] < (B + extra.count)[:, None]
    C = np.zeros((n, R, n, 3 * m))
    for f in range(n):
        for b, (ch, pa) in enumerate(scene.bones):
            C[f, b, f, 3 * ch : 3 * ch + 3] = lin.u[f, b]
            C[f, b, f, 3 * pa : 3 * pa + 3] = -lin.u[f, b]
        C[f, B:, f] = extra.A[f]
    C = C.reshape(n * R, n * 3 * m)
    S = C @ np.linalg.inv(Q.toarray()) @ C.T
    return s, RowSet(lin.u, scene.bones, extra.A, live), S.reshape(n, R, n, R), live


@pytest.mark.parametrize("same_axes", [True, False, "xz"])
def test_pair_blocks_are_the_exact_blocks_of_the_schur_system(same_axes):
    s, rows, S, live = _rows_and_dense_schur(same_axes)
    n = live.shape[0]
    D, O = s.precond.blocks(rows, slice(None), slice(0, n - 1), slice(1, n))
    for k in range(n):
        on = live[k]
        np.testing.assert_allclose(D[k][np.ix_(on, on)], S[k, :, k][np.ix_(on, on)], atol=1e-10)
        np.testing.assert_array_equal(D[k][~on][:, ~on], np.eye((~on).sum()))  # unused rows
        if k + 1 < n:
            np.testing.assert_allclose(O[k], S[k, :, k + 1], atol=1e-10)


def test_pairs_is_the_exact_inverse_when_one_window_covers_the_clip():
    s, rows, S, live = _rows_and_dense_schur(True, n=2)
    R = live.shape[1]
    Sl = S.reshape(2 * R, 2 * R).copy()
    dead = ~live.ravel()
    Sl[dead] = 0.0
    Sl[:, dead] = 0.0
    Sl[dead, dead] = 1.0
    r = np.where(live, np.random.default_rng(0).normal(size=live.shape), 0.0)
    z = s.precond.build(rows)(r)
    np.testing.assert_allclose(z.ravel(), np.linalg.solve(Sl, r.ravel()), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "n, changed", [(8, [2, 5]), (8, [0, 1]), (8, [7]), (8, [0, 6, 7]), (2, [1]), (2, [0, 1])]
)
def test_a_partial_rebuild_equals_a_full_one_for_the_frames_that_changed(n, changed):
    s, rows, _, live = _rows_and_dense_schur(False, n=n)
    changed = np.array(changed)
    u2 = rows.u.copy()
    u2[changed] = np.roll(u2[changed], 1, axis=2)  # other directions in frames 2 and 5
    live2 = live.copy()
    live2[changed, -1] = ~live2[changed, -1]
    X2 = rows.X.copy()
    X2[changed, -1] = np.where(live2[changed, -1, None], 0.3, 0.0)
    rows2 = RowSet(u2, rows.bones, X2, live2)
    s.precond.build(rows)
    partial = s.precond.build(rows2, changed)
    fresh = PairPreconditioner()
    fresh.prepare(None, s.factors, s.group, live.shape[0], s.m)
    full = fresh.build(rows2)
    r = np.where(live2, np.random.default_rng(1).normal(size=live2.shape), 0.0)
    np.testing.assert_allclose(partial(r), full(r), rtol=1e-12, atol=1e-12)
    assert np.abs(full(r) - s.precond.build(rows)(r)).max() > 1e-3  # the change mattered


def test_spd_inverse_is_exact_and_symmetric_and_names_dependent_rows():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(5, 7, 7))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(7)
    inv = spd_inverse(P)
    np.testing.assert_allclose(inv @ P, np.broadcast_to(np.eye(7), P.shape), atol=1e-9)
    assert (inv == np.swapaxes(inv, 1, 2)).all()
    near = P.copy()  # rows 5 and 6 of matrix 3 nearly the same: pivot keeps ~1e-12
    near[3, :, 6] = near[3, :, 5] * (1 + 1e-6)
    near[3, 6, :] = near[3, 5, :] * (1 + 1e-6)
    near[3, 6, 6] = near[3, 5, 5] * (1 + 1e-6) ** 2 + 1e-12 * near[3, 5, 5]
    np.linalg.cholesky(near[3])  # still positive definite...
    with pytest.raises(SolverError, match="linearly dependent"):  # ...but below the 1e-10 test
        spd_inverse(near)
    P[3, :, 6] = P[3, :, 5]  # exactly the same: singular
    P[3, 6, :] = P[3, 5, :]
    with pytest.raises(SolverError, match="linearly dependent"):
        spd_inverse(P)
    P[1, 2, 2] = np.nan
    with pytest.raises(SolverError, match="non-finite"):
        spd_inverse(P)


def test_collision_broad_phase_finds_every_overlap_brute_force_does():
    """Over many placements of A against B (tip to tip, side by side, apart), the candidates
    the broad phase keeps hold every pair brute force finds overlapping, with its distance."""
    scene = _sticks_pushed_together()
    radius = np.full(len(scene.bones), 0.05)
    n = scene.n_frames
    ctx = StepContext(1, 1, scene.source_lengths, np.ones(2), np.zeros((n, 2, 3)), np.ones(2))
    b = scene.bones
    a_joints = scene.character == 0
    skipped = overlaps = 0
    for dx in np.linspace(-0.5, 0.5, 11):
        for dy in np.linspace(-1.0, 1.0, 11):
            con = CollisionConstraint(scene, radius)
            x = scene.positions.copy()
            x[:, a_joints, 0] += dx
            x[:, a_joints, 1] += dy
            ia, ib = b[con.ia], b[con.ib]
            _, _, d_all = segment_closest(
                x[:, ia[:, 0]], x[:, ia[:, 1]], x[:, ib[:, 0]], x[:, ib[:, 1]]
            )
            want = d_all < 0.1
            f, k, _, _, _, d, rr = con._geometry(x, ctx)
            got = np.zeros_like(want)
            got[f[d < rr], k[d < rr]] = True
            np.testing.assert_array_equal(got, want)
            np.testing.assert_allclose(d, d_all[f, k], atol=1e-15)
            assert con.violation(x, ctx) == pytest.approx(max(0.0, (0.1 - d_all).max()), abs=1e-15)
            skipped += want.size - len(f)
            overlaps += want.sum()
    assert skipped > 0 and overlaps > 0  # the broad phase skipped pairs, and some overlapped


def test_vertical_slide_rows_vanish_wherever_the_contact_rows_hold():
    """The no-slide term's vertical target is the change of the height the contact rows hold,
    per planted pair of frames (heights varying within the stance, some source heights below
    the floor and clamped to it, characters at different scales): at any positions meeting
    the contact rows, the vertical residual is zero."""
    from mcmr.energy.constraints import ContactConstraint
    from mcmr.energy.terms import SlideTerm

    scene = two_sticks(10)
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(4)
    pos = scene.positions.copy()
    pos[..., 1] = rng.uniform(-0.02, 0.03, size=(n, m))  # near the floor (0), some below
    scene = dataclasses.replace(scene, positions=pos)
    planted = rng.random((n, m)) < 0.6
    joints = np.flatnonzero(planted.any(axis=0))
    slide = SlideTerm(scene, joints, planted[:, joints], 1000.0, 0.0)
    contact = ContactConstraint(scene, planted, 0.0)
    ctx = StepContext(
        3, 5, scene.source_lengths, np.array([1.6, 0.8]), np.zeros((n, 2, 3)), np.ones(2)
    )
    x = rng.normal(size=(n, m, 3))
    x[contact.f, contact.j, 1] = contact.targets(ctx)  # the contact rows hold
    A, t = slide.quad.A, slide.target(ctx, x)
    k = len(slide._f)
    resid = A @ x.ravel() - t
    assert k > 10 and (contact.targets(ctx) == 0.0).any()  # pairs, and clamped heights
    np.testing.assert_allclose(resid[k : 2 * k], 0.0, atol=1e-15)
    assert np.abs(t[k : 2 * k]).max() > 1e-3  # the heights do change within stances
    np.testing.assert_array_equal(t[:k], 0.0)
    np.testing.assert_array_equal(t[2 * k :], 0.0)


def test_collision_rows_stay_for_active_pairs_the_broad_phase_would_skip():
    scene = _sticks_pushed_together()
    radius = np.full(len(scene.bones), 0.05)
    n = scene.n_frames
    ctx = StepContext(1, 1, scene.source_lengths, np.ones(2), np.zeros((n, 2, 3)), np.ones(2))
    con = CollisionConstraint(scene, radius)
    x = scene.positions.copy()
    x[:, scene.character == 0, 0] -= 3.0  # far apart: nothing near
    assert len(con._geometry(x, ctx)[0]) == 0
    state = con.new_state()
    state.on[2, 5] = True  # still active from an earlier iterate
    block = con.rows(x, ctx, state)
    assert list(block.frames) == [2] and block.A.shape[0] == 1
    assert len(con.rows(x, ctx, con.new_state()).frames) == 0  # a new solve: none


def test_held_collision_rows_stay_planes_until_they_let_the_capsules_overlap():
    """After ``hold`` (a long final step, solver.hold_after): each pair's row is the plane it
    was first handed out at, wherever the bodies move, unless the capsules then overlap by more
    than the tolerance (the plane let them slide into each other): then the row is renewed at
    the iterate. A row released twice stays active whatever its multiplier; before ``hold``
    rows follow the iterate and one release takes a row out."""
    from mcmr.energy.constraints import MAX_RELEASES

    scene = _sticks_pushed_together()
    radius = np.full(len(scene.bones), 0.05)
    n = scene.n_frames
    ctx = StepContext(1, 1, scene.source_lengths, np.ones(2), np.zeros((n, 2, 3)), np.ones(2))
    con = CollisionConstraint(scene, radius)
    K = len(con.ia)
    a_joints = scene.character == 0
    x0 = scene.positions.copy()
    x0[:, a_joints, 0] += 0.02  # capsules just apart (0.14 m between axes, radii 0.1) ...
    state = con.new_state()
    state.on[:] = True  # ... every pair still held from earlier iterates
    x1 = x0.copy()  # A slides along B and tilts: some pairs now overlap, others stay apart
    x1[:, a_joints, 2] += 0.03
    x1[:, np.flatnonzero(a_joints)[0], 0] -= 0.06

    ref = copy.deepcopy(state)
    con.hold(ref)
    con.rows(x1, ctx, ref)  # every pair's row at x1
    on_all = state.on.copy()
    con.hold(state)
    con.rows(x0, ctx, state)
    at0 = {k: (a.copy(), r) for k, (a, r) in state.frozen.items()}
    con.rows(x1, ctx, state)
    g = con._geometry(x1, ctx, state.on)
    overlap = dict(zip((g.f * K + g.k).tolist(), (g.rr - g.d).tolist(), strict=True))
    renewed = kept = 0
    for key, (a, r) in state.frozen.items():
        if overlap[key] > con.tolerance:
            np.testing.assert_array_equal(a, ref.frozen[key][0])
            renewed += 1
        else:
            np.testing.assert_array_equal(a, at0[key][0])
            assert r == at0[key][1]
            kept += np.abs(a - ref.frozen[key][0]).max() > 1e-2  # x1's own row differs
    assert renewed > 0 and kept > 0
    # the rows handed out are the frozen ones: each kept row is some candidate's frozen row
    block = con.rows(x1, ctx, state)
    cand = (state.last[0] * K + state.last[1]).tolist()
    for r in range(len(block.frames)):
        mine = [c for c, o in zip(cand, state.owner.tolist(), strict=True) if o == r]
        assert any(np.array_equal(block.A[r], state.frozen[c][0]) for c in mine)

    # mixed-sign multipliers: exactly the candidates whose (merged) row says release are
    # released and counted, non-owner members of a merged row included
    from mcmr.energy.constraints import RELEASE_EPS

    rng = np.random.default_rng(0)
    lam = rng.choice([-1.0, 1.0], size=len(block.frames))
    per_cand = lam[state.owner]
    assert len(per_cand) > len(lam) and (per_cand > 0).any() and (per_cand < 0).any()
    before = state.released.copy()
    con.release(lam, state)
    freed = np.zeros_like(state.on)
    freed[state.last[0][per_cand > RELEASE_EPS], state.last[1][per_cand > RELEASE_EPS]] = True
    np.testing.assert_array_equal(state.released - before, freed.astype(np.int64))
    np.testing.assert_array_equal(state.on[freed], False)
    np.testing.assert_array_equal(state.on[state.last][per_cand < 0], True)
    state.on |= on_all

    # releases: every row's multiplier says release, MAX_RELEASES times, then once more
    state.released[:] = 0
    on_before = state.on.copy()
    for _ in range(MAX_RELEASES):
        b = con.rows(x0, ctx, state)
        con.release(np.ones(len(b.frames)), state)  # lam > 0 releases a '>=' row
        assert not state.on[on_before].any()
        state.on |= on_before  # the iterate violates them again
    b = con.rows(x0, ctx, state)
    con.release(np.ones(len(b.frames)), state)
    np.testing.assert_array_equal(state.on[on_before], True)  # held from now on

    fresh = con.new_state()  # not held: a single release takes every row out
    fresh.on[:] = True
    b = con.rows(x0, ctx, fresh)
    con.release(np.ones(len(b.frames)), fresh)
    assert not fresh.on.any()
