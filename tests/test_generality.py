"""mcmr on captures it was not built on: any rig with no skeleton config, dependent rows
dropped, touch that is not penetration, everyone on the ground, contacts declared or detected,
and a method that the metrics never steer."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from mcmr.energy.operators import FrameRows, linearise_bones
from mcmr.experiments.compose import compose_run_config, conf_dir
from mcmr.experiments.pipeline import complete_skeleton, load_scene, quality_metrics, solve
from mcmr.linsolve.frames import independent_rows
from mcmr.metrics.quality import MetricsSpec, Skeletons, approach_metrics, penetration_metrics
from mcmr.model.methods import get_method, method_stiffness
from mcmr.optimize import SolverConfig
from mcmr.report.summary import _accept
from tests.helpers import two_sticks

SHORT = ["sequence.stop=80", "solver.morph_steps=5"]


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MCMR_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "mcmr_cache"))


def _run(data_dir, *over):
    run = compose_run_config(f"data_dir={data_dir}", *over)
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    return run, scene


@pytest.mark.parametrize("seq", ["high_five", "threat"])
def test_skeleton_auto_on_cmu_files_is_cmu_mb(data_dir, seq):
    run, scene = _run(data_dir, f"sequence={seq}")
    auto, ascene = _run(data_dir, f"sequence={seq}", "skeleton=auto")
    assert ascene.joint_names == scene.joint_names
    np.testing.assert_array_equal(ascene.positions, scene.positions)
    got, want = complete_skeleton(auto.skeleton, ascene), run.skeleton
    assert got.stiffness == dict(want.stiffness) and got.bone_class == dict(want.bone_class)
    for key in ("spine", "feet", "end_effectors", "knees", "elbows"):
        assert list(getattr(got, key)) == list(getattr(want, key)), key


@pytest.mark.parametrize(
    "variant, joints, knees, elbows, feet, absent",
    [
        ("smpl2", 18, ["lknee", "rknee"], ["lelbow", "relbow"], ["ltoe", "rtoe"], "Head_End"),
        ("lab2", 23, ["LeftLeg", "RightLeg"], ["LeftForeArm", "RightForeArm"],
         ["LeftToeBase", "RightToeBase"], "LeftHandThumb1"),
    ],
)  # fmt: skip
def test_other_rigs_need_no_skeleton_config(data_dir, variant, joints, knees, elbows, feet, absent):
    """A's file rewritten as another lab's rig (Z-up metres, 30 fps) is read with the default
    skeleton config, which does not fit it: its joints and body parts are inferred."""
    run, scene = _run(data_dir, "sequence=high_five", f"+variant={variant}")
    a = scene.characters[0].motion.skeleton
    # zero offsets merged (SMPL-like: lowerback, lowerneck, clavicles; lab: Spine, Spine3), thumbs
    # (3 cm) dropped, hand ends (9 cm) kept
    assert a.n_joints == joints and absent not in a.names
    assert scene.fps == 30
    skel = complete_skeleton(run.skeleton, scene)
    for name in knees:
        assert skel.stiffness[name] == "loose" and name in skel.knees
    for name in elbows:
        assert skel.stiffness[name] == "loose" and name in skel.elbows
    assert set(feet) <= set(skel.feet)
    # the Z-up metre file gives the same motion as the CMU original at the shared joints
    ref, rscene = _run(data_dir, "sequence=high_five", "sequence.fps=30")
    if variant == "smpl2":
        pairs = {"lknee": "LeftLeg", "rwrist": "RightHand", "upperneck": "Neck1"}
        for new, old in pairs.items():
            i = rscene.characters[0].motion.skeleton.index(old)
            np.testing.assert_allclose(
                scene.positions[:, a.index(new)], rscene.positions[:, i], atol=1e-6
            )


def test_lab_rig_retargets_and_keeps_the_motion(data_dir):
    run, scene = _run(data_dir, "sequence=high_five", "+variant=lab2", "method=mcmr")
    result, lengths = solve(run, scene)
    q = quality_metrics(run, scene, result, lengths)
    assert result.stats["bone_err_max"] < 1e-6 and result.stats["converged"]
    assert q["lowest_joint_lift_max_c1"] <= 0.03 and q["floor_penetration_max"] <= 0.01
    assert abs(q["knee_flex_change_mean_deg_c0"]) <= 10


def test_lift_keeps_the_partner_on_the_ground(data_dir):
    """The paper's DB-WS drags the unscaled partner up with the giant; with the lift bound
    switched on (nothing else of mcmr's) its lowest joint stays within the margin of its
    source height on every frame."""
    over = ["sequence=high_five", "method=db_ws", "target.scales=[2.0,1.0]"]
    run, scene = _run(data_dir, *over)
    off, L = solve(run, scene)
    on_run = dataclasses.replace(run, method=dataclasses.replace(run.method, lift=True))
    on, _ = solve(on_run, scene)
    lift_off = quality_metrics(run, scene, off, L)["lowest_joint_lift_max_c1"]
    lift_on = quality_metrics(on_run, scene, on, L)["lowest_joint_lift_max_c1"]
    assert lift_off > 0.1
    assert lift_on <= run.method.lift_margin + 1e-4
    assert on.stats["bone_err_max"] < 1e-6


def test_metrics_never_steer_the_method(data_dir):
    over = ["sequence=high_five", "method=mcmr", "target.scales=[2.0,1.0]", *SHORT]
    run, scene = _run(data_dir, *over)
    other, _ = _run(
        data_dir, *over, "metrics.contact_threshold=0.05", "metrics.interaction_threshold=0.1",
        "+metrics.capsule_radius={forearm: 0.2, torso: 0.3}", "metrics.approach_threshold=0.5",
    )  # fmt: skip
    a, _ = solve(run, scene)
    b, _ = solve(other, scene)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_declared_contact_kept_whatever_its_distance(data_dir):
    """The handshake's hands are 0.38 m apart at their closest (no fingers in the CMU data):
    above any detection threshold, yet the declared pair keeps its source gap."""
    over = ["sequence=handshake", "method=mcmr", "target.scales=[2.0,1.0]",
            "sequence.contact_threshold=0.05", "solver.morph_steps=5"]  # fmt: skip
    run, scene = _run(data_dir, *over)
    result, L = solve(run, scene)
    q = quality_metrics(run, scene, result, L)
    assert q["contact_gap_source"] > 0.3
    assert q["contact_gap_change"] <= 0.05


def test_dependent_rows_are_dropped_not_an_error():
    scene = two_sticks(n=3)
    x = scene.positions
    lin = linearise_bones(x, scene.bones, scene.source_lengths)
    m = scene.n_joints
    row = np.zeros(3 * m)
    row[3 * 2 + 1] = 1.0  # y of joint 2
    bone = lin.frame_blocks()[1, 0]  # a bone row itself
    A = np.zeros((3, 3, 3 * m))
    A[1, 0], A[1, 1], A[1, 2] = row, 2 * row, bone  # a duplicate (inconsistent) and a bone row
    A[2, 0] = row
    r = np.array([[0, 0, 0], [0.1, 0.5, 0.3], [0.2, 0, 0]])
    extra = FrameRows(A, r, np.array([0, 3, 1]))
    kept, keep = independent_rows(lin, extra)
    np.testing.assert_array_equal(keep, [[0, 0, 0], [1, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(kept.count, [0, 1, 1])
    np.testing.assert_allclose(kept.r[:, 0], [0, 0.1, 0.2])


def test_approach_metric_known_answer():
    names = ("a0", "a1", "b0", "b1")
    sk = Skeletons(names, np.array([-1, 0, -1, 2]), np.array([0, 0, 1, 1]))
    src = np.zeros((3, 4, 3))
    src[:, 1, 0] = [0.0, 0.1, 0.2]  # a1 at x; b1 fixed at x = 0.3: closest at frame 2 (0.1 m)
    src[:, 3, 0] = 0.3
    src[:, 2, 0] = 1.0
    out = src.copy()
    out[2, 3, 0] = 0.34  # 4 cm further apart at the closest approach
    spec = MetricsSpec(end_effectors=("a1", "b1"), approach_threshold=0.25)
    res = approach_metrics(out, src, sk, spec)
    assert res["approach_pairs"] == 1
    assert res["approach_change_max"] == pytest.approx(0.04)


def test_acceptance_reads_every_character():
    row = {"scales": "1,2", "knee_flex_change_mean_deg_c1": 20.0, "converged": True,
           "knee_flexed30_frac_c1": 0.0, "bone_err_max": 1e-8, "disp_mean_outside_c0": 0.01,
           "penetration_max": 0.0}  # fmt: skip
    a = _accept(pd.Series(row))
    assert not a["knee"]  # B is the scaled one here
    assert a["partner"] and a["capsules"] and a["contact"]
    row["knee_flex_change_mean_deg_c1"] = 5.0
    assert _accept(pd.Series(row))["knee"]
    row["disp_mean_outside_c0"] = 0.09
    assert not _accept(pd.Series(row))["partner"]
    # what should have been measured and is missing fails
    row["contact_frame"] = 12  # a declared contact without its gap
    missing = _accept(pd.Series({k: v for k, v in row.items() if k != "penetration_max"}))
    assert not missing["contact"] and not missing["capsules"]
    row["knee_flexed30_frac_c1"] = None
    assert not _accept(pd.Series(row))["knee"]


@pytest.mark.parametrize("name", sorted(p.stem for p in (conf_dir() / "method").glob("*.yaml")))
def test_library_method_is_the_command_lines(name):
    run = compose_run_config(f"method={name}")
    assert get_method(name) == run.method
    assert method_stiffness(name) == dict(run.stiffness.weights)


def test_library_solver_default_is_the_command_lines():
    assert SolverConfig() == compose_run_config().solver


def test_sqp_step_solves_the_kkt_system_with_the_bones_curvature():
    """The banded solver with the bones' curvature gives the exact solution of
    [Q + C, H^T; H, 0] (a dense solve), C built bone by bone."""
    import scipy.sparse as sp

    from mcmr.linsolve.banded import BandedSolver, bone_curvature, curvature_apply

    scene = two_sticks(n=5)
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(3)
    x = scene.positions + 0.02 * rng.standard_normal(scene.positions.shape)
    lin = linearise_bones(x, scene.bones, scene.source_lengths * 1.1)
    lam = rng.standard_normal(n * len(scene.bones))
    curv = bone_curvature(lin, lam, x)
    # C by loops: lam_b+ (I - u u^T) / |d| on the joint pair's blocks
    C = np.zeros((3 * m * n, 3 * m * n))
    for f in range(n):
        for b, (ja, jb) in enumerate(scene.bones):
            d = x[f, ja] - x[f, jb]
            u = d / np.linalg.norm(d)
            P = (
                max(lam[f * len(scene.bones) + b], 0)
                * (np.eye(3) - np.outer(u, u))
                / np.linalg.norm(d)
            )
            ia, ib = 3 * (f * m + ja), 3 * (f * m + jb)
            for r, s_, sign in ((ia, ia, 1), (ib, ib, 1), (ia, ib, -1), (ib, ia, -1)):
                C[r : r + 3, s_ : s_ + 3] += sign * P
    V = rng.standard_normal((n, 3 * m, 4))
    got = curvature_apply(curv, scene.bones, V)
    np.testing.assert_allclose(got.reshape(n * 3 * m, 4), C @ V.reshape(n * 3 * m, 4), atol=1e-12)
    # one SQP step: the KKT system with W = Q + C
    Q = sp.identity(3 * m * n, format="csc") * 2.0 + sp.diags(rng.uniform(0.1, 1, 3 * m * n))
    c = rng.standard_normal(3 * m * n)
    solver = BandedSolver()
    solver.prepare(Q.tocsc(), n, m)
    sol = solver.solve(c, lin, FrameRows.empty(n, m), None, curv)
    H = lin.H.toarray()
    K = np.block([[Q.toarray() + C, H.T], [H, np.zeros((H.shape[0], H.shape[0]))]])
    want = np.linalg.solve(K, np.concatenate([c, lin.h]))
    np.testing.assert_allclose(sol.x, want[: 3 * m * n], atol=1e-9)
    np.testing.assert_allclose(sol.lam, want[3 * m * n :], atol=1e-7)


def test_anchor_holds_an_unscaled_partner_only_away_from_the_others():
    from mcmr.energy.terms import AnchorTerm

    scene = two_sticks(n=6)
    final = np.array([2.0, 1.0])
    term = AnchorTerm(scene, final, weight=1.0, near=0.0, far=1e-6)  # every frame far enough
    w = term.quad.w
    partner = np.flatnonzero(scene.character == 1)
    assert len(w) == 3 * scene.n_frames * len(partner)  # only the unscaled character's joints
    np.testing.assert_allclose(w, 1.0)
    none = AnchorTerm(scene, final, weight=1.0, near=50.0, far=60.0)  # always "interacting"
    assert len(none.quad.w) == 0


def test_penetration_beyond_the_source_is_what_counts():
    names = ("a0", "a1", "b0", "b1")
    sk = Skeletons(names, np.array([-1, 0, -1, 2]), np.array([0, 0, 1, 1]))
    src = np.zeros((1, 4, 3))
    src[0, 1] = [1, 0, 0]
    src[0, 2] = [0, 0.05, 0]  # b's bone parallel to a's, 5 cm away: overlapping capsules
    src[0, 3] = [1, 0.05, 0]
    spec = MetricsSpec(bone_class={"a1": "x", "b1": "x"}, radius={"x": 0.05})
    out = src.copy()
    out[0, 2:, 1] = 0.03  # 2 cm closer than in the source
    assert penetration_metrics(src, sk, spec)[0] == pytest.approx(0.05)  # plain overlap
    assert penetration_metrics(out, sk, spec, src=src)[0] == pytest.approx(0.02)
    assert penetration_metrics(src, sk, spec, src=src)[0] == pytest.approx(0.0)


def test_stress_table_and_verdict():
    from mcmr.report.stress import per_variant, stress_claim, stress_table

    good = {"status": "ok", "scales": "2,1", "bone_err_max": 1e-8, "converged": True,
            "t_retarget_per_frame": 0.006, "penetration_max": 0.0,
            "knee_flex_change_mean_deg_c0": 1.0, "knee_flexed30_frac_c0": 0.0}  # fmt: skip
    rows = [
        {**good, "sequence": "s", "override.variant": "a2", "method": "mcmr"},
        {**good, "sequence": "s", "override.variant": "a2", "method": "db_ws",
         "t_retarget_per_frame": 0.003},
        {**good, "sequence": "s", "override.variant": "a4", "method": "mcmr",
         "knee_flex_change_mean_deg_c0": 25.0},
        {"status": "failed", "sequence": "s", "override.variant": "a0.25", "method": "mcmr",
         "error": "did not converge"},
        {**good, "sequence": "s", "override.variant": "close2", "method": "mcmr",
         "kkt_residual": 2e-6, "kkt_residual_exact": 1.9e-3},  # held rows, not polished
        {**good, "sequence": "s", "override.variant": "lying1", "method": "mcmr",
         "kkt_residual": 9.6e-6, "kkt_residual_exact": 9.6e-6},  # polished
    ]  # fmt: skip
    t = stress_table(pd.DataFrame(rows))
    assert list(t["variant"]) == ["a2", "a4", "a0.25", "close2", "lying1"]
    assert list(t["solved"]) == ["yes", "yes", "no", "held", "yes"]
    assert t.loc[0, "mcmr / DB-WS"] == pytest.approx(2.0)
    assert t.loc[1, "failed"] == "knee" and t.loc[1, "passed"] == "8/9"
    assert per_variant(t)["passed_every_test"].tolist() == [1, 0, 0, 1, 1]
    assert per_variant(t)["solved"].tolist() == [1, 1, 0, 1, 1]
    c = stress_claim(t)
    assert c.verdict == "not reproduced"
    assert ("3/5 cases pass every test, 4/5 solve (1 of them stationary on held rows only, "
            "3/5 on the exact ones)") in c.measured  # fmt: skip
    assert stress_claim(t.iloc[:1]).verdict == "reproduced"
    assert "held rows" not in stress_claim(t.iloc[:3]).measured


def test_approach_variant_overlaps_and_exports(data_dir, tmp_path):
    """B moved into A's capsules: the closest body bones end up 0.10 m apart (0.02 m inside two
    0.06 m capsules); the job records the move as B's offset, so its export reads back."""
    from mcmr.body.geometry import segment_closest
    from mcmr.experiments.pipeline import resolve_variant
    from mcmr.present.export import character_sources

    run, scene = _run(data_dir, "sequence=handshake", "+variant=close2")
    plain, pscene = _run(data_dir, "sequence=handshake", "+variant=a2")
    resolved = resolve_variant(run)
    off = np.asarray(resolved.sequence.characters[1].offset)
    assert np.linalg.norm(off) > 0.05 and off[1] == 0.0  # horizontal
    np.testing.assert_allclose(scene.positions[:, 20:] - off, pscene.positions[:, 20:], atol=1e-9)
    body = [b for b in scene.bones if b[0] in set(scene.parents.tolist())]  # not to an end
    ba = np.array([b for b in body if b[0] < 20])
    bb = np.array([b for b in body if b[0] >= 20])
    P = scene.positions
    d = segment_closest(P[:, ba[:, 0]][:, :, None], P[:, ba[:, 1]][:, :, None],
                        P[:, bb[:, 0]][:, None], P[:, bb[:, 1]][:, None])[2]  # fmt: skip
    assert d.min() == pytest.approx(0.10, abs=1e-4)
    srcs = character_sources(resolved, {"source": scene.positions, "character": scene.character})
    assert len(srcs) == 2


def test_lying_variant_lays_the_partner_on_the_floor(data_dir):
    """+variant=lying2: B's file rewritten lying (its head as low as its hips, its lowest point
    on the floor on every frame), A the source's; the skeleton still fits B (no other rig)."""
    run, scene = _run(data_dir, "sequence=handshake", "+variant=lying2")
    plain, pscene = _run(data_dir, "sequence=handshake", "+variant=a2")
    b = scene.character == 1
    np.testing.assert_allclose(scene.positions[:, ~b], pscene.positions[:, ~b], atol=1e-6)
    names = np.array(scene.joint_names)
    head, hips = (np.flatnonzero(b & (names == n))[0] for n in ("Head", "Hips"))
    assert np.abs(scene.positions[:, head, 1] - scene.positions[:, hips, 1]).max() < 0.35
    low = scene.positions[:, b, 1].min(axis=1)
    assert low.max() - low.min() < 0.03 and abs(low.mean() - pscene.positions[:, b, 1].min()) < 0.03
    assert not scene.characters[1].inferred
    # laid down away from A: B's head further from A's root than B's hips, on every frame
    ra = scene.roots[0]
    g = [0, 2]
    away = np.linalg.norm(scene.positions[:, head, g] - scene.positions[:, ra, g], axis=1)
    near = np.linalg.norm(scene.positions[:, hips, g] - scene.positions[:, ra, g], axis=1)
    assert (away > near + 0.3).all()
    np.testing.assert_allclose(
        scene.source_lengths[scene.bone_character == 1],
        pscene.source_lengths[pscene.bone_character == 1], atol=1e-6,
    )  # fmt: skip


def test_skeleton_auto_on_asf_is_cmu_mb(data_dir):
    run, scene = _run(data_dir, "sequence=high_five_asf")
    auto, ascene = _run(data_dir, "sequence=high_five_asf", "skeleton=auto")
    assert ascene.joint_names == scene.joint_names
    np.testing.assert_array_equal(ascene.positions, scene.positions)
    got = complete_skeleton(auto.skeleton, ascene)
    assert got.knees == ["LeftLeg", "RightLeg"] and got.elbows == ["LeftForeArm", "RightForeArm"]


def test_lift_bound_only_where_the_character_is_on_the_ground():
    """A character carried or in the air in the source (its lowest joint more than
    ``lift_height`` above the floor) may be lifted by another: no bound on those frames."""
    from mcmr.core.motion import Motion
    from mcmr.core.scene import Character, make_scene
    from mcmr.energy.constraints import LiftConstraint

    scene = two_sticks(n=6)
    b = scene.characters[1].motion
    up = b.positions.copy()
    up[3:, :, 1] += 0.5  # B off the ground from frame 3 on
    scene = make_scene([scene.characters[0], Character("B", Motion(b.skeleton, up, b.fps))])
    every = LiftConstraint(scene, 0.0, 0.01, None)
    grounded = LiftConstraint(scene, 0.0, 0.01, None, height=0.3)
    lowest_b = (up[..., 1].min(axis=1) <= 0.3).sum()
    assert len(every.f) == 2 * scene.n_frames
    assert len(grounded.f) == scene.n_frames + lowest_b  # A on every frame, B where grounded
    assert set(grounded.f[scene.character[grounded.j] == 1]) == set(range(3))


def test_a_run_that_does_not_converge_says_what_holds_it(data_dir):
    from mcmr.core.errors import ConvergenceError

    over = ["sequence=high_five", "method=mcmr", "target.scales=[2.0,1.0]", *SHORT,
            "solver.max_iter=1", "method.curvature_after=null"]  # fmt: skip
    run, scene = _run(data_dir, *over)
    with pytest.raises(ConvergenceError) as e:
        solve(run, scene)
    msg = str(e.value)
    assert "at frame" in msg and "the constraints that hold it" in msg
    assert "planted foot A/" in msg or "planted foot B/" in msg  # named by character and joint


def test_merit_function_known_answer():
    """phi = energy where bones and constraints hold; each bone off by delta adds twice its
    multiplier's magnitude times delta."""
    from mcmr.linsolve.base import KKTSolution
    from mcmr.model.mesh import build_meshes
    from mcmr.model.methods import Method
    from mcmr.optimize.merit import NU, Merit
    from mcmr.optimize.problem import ProblemInputs

    scene = two_sticks(n=4)
    n, m, B = scene.n_frames, scene.n_joints, len(scene.bones)
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    problem = ProblemInputs(
        scene, meshes, scene.source_lengths, np.ones((m, 3)), Method(), SolverConfig(), 0.0
    ).build()
    ctx = problem.context(1, 1)
    rng = np.random.default_rng(0)
    c = rng.standard_normal(3 * m * n)
    lam = rng.standard_normal(n * B)
    phi = Merit(problem, c, ctx, KKTSolution(np.zeros(3 * m * n), lam, np.zeros((n, 0))))
    x = scene.positions.copy()
    xf = x.ravel()
    energy = 0.5 * xf @ (problem.Q @ xf) - c @ xf
    assert phi(x) == pytest.approx(energy, rel=1e-12)
    # frame 2: a leaf joint moved 1 cm further along its bone
    b = next(i for i, (j, _) in enumerate(scene.bones) if j not in scene.bones[:, 1])
    ja, jb = scene.bones[b]
    u = x[2, ja] - x[2, jb]
    x[2, ja] += 0.01 * u / np.linalg.norm(u)
    xf = x.ravel()
    energy = 0.5 * xf @ (problem.Q @ xf) - c @ xf
    assert phi(x) == pytest.approx(energy + NU * abs(lam[2 * B + b]) * 0.01, rel=1e-9)


def test_merit_steps_where_backtracking_creeps(data_dir):
    """high_five with A at 4.0x: every full step of the final morph step swings the partner's
    forearm round and is cut to 1/16 by the monotone backtracking (57 linearisations with the
    leg term, 56 before it); with the merit function (mcmr's default) the same solution
    quality in 41 (31 before the leg term)."""
    run, scene = _run(data_dir, "sequence=high_five", "method=mcmr", "target.scales=[4.0,1.0]")
    assert run.method.merit
    result, lengths = solve(run, scene)
    assert result.stats["converged"] and result.stats["bone_err_max"] < 1e-6
    assert result.stats["iterations"] <= 45
    q = quality_metrics(run, scene, result, lengths)
    assert all(_accept(pd.Series({**result.stats, **q, "scales": "4,1"})).values())


@pytest.mark.slow
def test_without_merit_steps_backtracking_creeps(data_dir):
    """The same case with the paper's monotone backtracking alone: 57 linearisations."""
    run, scene = _run(data_dir, "sequence=high_five", "method=mcmr", "target.scales=[4.0,1.0]",
                      "method.merit=false")  # fmt: skip
    result, _ = solve(run, scene)
    assert result.stats["converged"] and result.stats["iterations"] > 50


@pytest.mark.slow
def test_the_close_handshake_converges_with_a_finer_continuation(data_dir, tmp_path):
    """handshake with the characters moved together until their capsules overlap, A at 2.0x
    (stress variant close2), without held rows (``solver.hold_after=null``; with them it
    converges at 10 steps): with 10 morph steps the final step stalls (bone error 1.1e-3
    after 100 linearisations); solved again with 20 it converges. The knees fold to get there
    (the stress corpus' knee test fails on this case: +14.8 deg on average)."""
    import json

    from mcmr.experiments.pipeline import run_to_dir

    run = compose_run_config(f"data_dir={data_dir}", "sequence=handshake", "+variant=close2",
                             "method=mcmr", "solver.hold_after=null")  # fmt: skip
    run_to_dir(run, tmp_path / "job")
    m = json.loads((tmp_path / "job" / "metrics.json").read_text())
    assert m["converged"] and m["bone_err_max"] < 1e-6
    assert (m["morph_steps"], m["morph_steps_used"]) == (10, 20)


@pytest.mark.slow
def test_held_rows_let_bodies_pressed_together_converge(data_dir):
    """salsa with B lying on the floor and A at 2.0x (stress variant lying2): the giant's
    planted foot presses on the partner's foot, and re-linearised collision rows come and go
    every linearisation. With held rows from the 20th final linearisation (the solver's
    default) it converges at the configured 10 morph steps and keeps the motion (without them
    it did not converge in 3 x 100 final linearisations at 10, 20 and 40 morph steps in the
    661cf3b reproduce, and converged in another run: chaotic, so not asserted)."""
    run, scene = _run(data_dir, "sequence=salsa", "+variant=lying2", "method=mcmr",
                      "solver.morph_refinements=0")  # fmt: skip
    assert run.solver.hold_after == 20
    result, lengths = solve(run, scene)
    assert result.stats["converged"] and result.stats["bone_err_max"] < 1e-6
    assert result.stats["iterations"] <= 60
    # stationary on the held rows; on the exact gradients 2.7e-4 (measured): the price
    assert result.stats["kkt_residual"] < 1e-5 < result.stats["kkt_residual_exact"] < 1e-3
    q = quality_metrics(run, scene, result, lengths)
    assert all(_accept(pd.Series({**result.stats, **q, "scales": "2,1"})).values())
