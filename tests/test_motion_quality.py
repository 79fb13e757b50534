"""mcmr's own method (method=mcmr): planted-foot detection, the per-frame constraints in both
linear solvers, the stationarity test, and the motion it returns on the real data."""

import numpy as np
import pytest
from helpers import two_sticks

from mcmr.core.errors import ConfigError
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, quality_metrics, solve
from mcmr.model.footplants import FootContactSpec, planted, stances
from mcmr.model.mesh import build_meshes
from mcmr.model.methods import Method, get_method
from mcmr.model.targets import target_lengths
from mcmr.optimize import ProblemInputs, SolverConfig, retarget
from mcmr.optimize.optimizer import kkt_residual
from mcmr.optimize.problem import SceneExtras


def test_planted_feet_with_hysteresis():
    spec = FootContactSpec(["Foot"], 0.03, 0.05, 0.3, 0.5, min_duration=0.0)
    h = np.array([0.00, 0.02, 0.04, 0.04, 0.06, 0.04, 0.02, 0.00, 0.00, 0.01])[:, None]
    v = np.array([0.10, 0.10, 0.40, 0.10, 0.10, 0.10, 0.10, 0.60, 0.10, 0.10])[:, None]
    got = planted(h, v, spec)[:, 0]
    # in at 0; stays in through 0.04 m and 0.4 m/s (below the off thresholds); out at 0.06 m;
    # back in at 0.02 m (frame 6); out at 0.6 m/s (frame 7); in again at 8.
    want = [1, 1, 1, 1, 0, 0, 1, 0, 1, 1]
    assert got.astype(int).tolist() == want
    assert stances(got) == [(0, 4), (6, 7), (8, 10)]
    # a touch shorter than min_duration is not a stance: 0.05 s is 3 frames at 60 fps, 2 at 30
    spec3 = FootContactSpec(["Foot"], 0.03, 0.05, 0.3, 0.5, min_duration=0.05)
    three = planted(h, v, spec3, fps=60.0)[:, 0]
    assert three.astype(int).tolist() == [1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    two = planted(h, v, spec3, fps=30.0)[:, 0]
    assert two.astype(int).tolist() == [1, 1, 1, 1, 0, 0, 0, 0, 1, 1]


def test_foot_contact_thresholds_are_checked():
    with pytest.raises(ConfigError, match=r"skeleton.foot_contact.height_off \(0.01\) must be"):
        FootContactSpec(["Foot"], height_on=0.03, height_off=0.01).validate()
    with pytest.raises(ConfigError, match="skeleton.foot_contact.speed_on must be in"):
        FootContactSpec(["Foot"], speed_on=-1.0).validate()
    with pytest.raises(ConfigError, match="skeleton.foot_contact.height_on"):
        compose_run_config("skeleton.foot_contact.height_on=20")


def _sticks_pushed_together():
    """Two stick figures 0.12 m apart (their capsules overlap), A at 1.6x, B at 1.0."""
    scene = two_sticks(8)
    pos = scene.positions.copy()
    from mcmr.core.motion import Motion
    from mcmr.core.scene import Character, make_scene

    pos[:, scene.character == 0, 0] += 0.24  # A walks into B
    pos[..., 1] -= pos[..., 1].min() - 0.02  # feet 2 cm above the floor
    chars = []
    for c, ch in enumerate(scene.characters):
        chars.append(
            Character(ch.name, Motion(ch.motion.skeleton, pos[:, scene.character == c], 30.0))
        )
    return make_scene(chars)


FOOT = FootContactSpec(["Foot"], 0.03, 0.05, 5.0, 6.0, min_duration=2 / 30)  # 2 frames at 30 fps
MCMR = Method("mcmr", "knn", True, "MCMR", "scaled_previous", "one", True, True, True, 100.0, False)


def test_mcmr_banded_equals_reference_with_every_constraint():
    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    out = {}
    for kind in ("banded", "reference"):
        out[kind] = retarget(
            scene, lengths, MCMR, None, SolverConfig(kind=kind, max_iter=300), n_neighbors=4,
            foot_contact=FOOT, capsule_radius=radius,
        )  # fmt: skip
    a, b = out["banded"], out["reference"]
    assert a.stats["active_rows"] > 0 and a.stats["planted_frames"] > 0
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-8)
    # stationary by the solver's own test (9.3e-6 since a step's first linearisation is
    # backtracked too; 1e-6 before)
    assert a.stats["converged"] and a.stats["kkt_residual"] < SolverConfig().kkt_tol
    assert a.stats["constraint_violation"] < 1e-4
    assert a.positions[..., 1].min() >= -1e-9  # the floor


def test_held_rows_are_reported_with_the_exact_stationarity_and_polished():
    """The sticks pushed together take 24-26 final linearisations: without held rows the
    stationarity test is on the exact gradients (the exact residual is the solve's own); held
    from the 20th (the default) with no polishing, the test is on the held rows, and the
    residual on the exact gradients is reported beside it (measured 4.5e-5 against 8.5e-6).
    Polished (``solver.polish``, the default 10) the held solution converges on the exact rows
    in two more linearisations (5.5e-6), and nearer the solution found without holding (66 um
    against 118 um)."""
    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    out = {}
    for h, polish in ((None, 0), (20, 0), (20, 1), (20, SolverConfig().polish)):
        cfg = SolverConfig(kind="banded", max_iter=300, hold_after=h, polish=polish)
        out[h, polish] = retarget(scene, lengths, MCMR, None, cfg, n_neighbors=4,
                                  foot_contact=FOOT, capsule_radius=radius)  # fmt: skip
    free, held, polished = (out[k].stats for k in ((None, 0), (20, 0), (20, 10)))
    tol = SolverConfig().kkt_tol
    assert free["converged"] and held["converged"] and held["iterations"] > 9 + 20
    assert free["kkt_residual_exact"] == free["kkt_residual"] < tol
    assert held["kkt_residual"] < tol < held["kkt_residual_exact"] < 1e-3
    assert polished["converged"] and polished["kkt_residual_exact"] == polished["kkt_residual"]
    assert polished["kkt_residual"] < tol and held["iterations"] < polished["iterations"]
    x0 = out[None, 0].positions
    apart = [np.abs(out[k].positions - x0).max() for k in ((20, 0), (20, 10))]
    assert apart[1] < 0.7 * apart[0]
    # one polishing linearisation is not enough: the held solution, that linearisation counted
    short = out[20, 1]
    np.testing.assert_array_equal(short.positions, out[20, 0].positions)
    assert short.stats["kkt_residual_exact"] == held["kkt_residual_exact"]
    assert short.stats["converged"] and short.stats["iterations"] == held["iterations"] + 1


def test_collision_rows_separate_overlapping_characters():
    from mcmr.metrics.quality import segment_distances

    scene = _sticks_pushed_together()
    lengths = target_lengths(scene, [1.6, 1.0])
    radius = np.full(len(scene.bones), 0.05)
    b = scene.bones
    ia, ib = np.nonzero(scene.bone_character[:, None] < scene.bone_character[None, :])

    def depth(pos, scale_a):
        d = segment_distances(
            pos[:, b[ia, 0]], pos[:, b[ia, 1]], pos[:, b[ib, 0]], pos[:, b[ib, 1]]
        )
        return (0.05 * scale_a + 0.05 - d).max()

    assert depth(scene.positions, 1.0) > 0.02  # the source overlaps by more than 2 cm
    free = Method("x", "knn", True, "X", "scaled_previous", "one", False, False, False)
    without = retarget(scene, lengths, free, None, SolverConfig(), n_neighbors=4)
    assert depth(without.positions, 1.6) > 0.02
    apart = Method("x", "knn", True, "X", collisions=True)
    cfg = SolverConfig(max_iter=300)
    res = retarget(scene, lengths, apart, None, cfg, n_neighbors=4, capsule_radius=radius)
    assert depth(res.positions, 1.6) <= 1e-4  # capsules of A grow with it
    assert res.stats["converged"]


def test_kkt_residual_tells_the_minimiser_from_a_feasible_point():
    scene = two_sticks(8)
    lengths = scene.source_lengths.copy()
    meshes, _ = build_meshes(scene.positions, "knn", 4)
    S = np.ones((scene.n_joints, 3))
    for relative, stationary in ((True, True), (False, False)):
        cfg = SolverConfig(acceleration="relative" if relative else "absolute", w_acc=5.0)
        problem = ProblemInputs(scene, meshes, lengths, S, get_method("db_ws"), cfg, 0.0).build()
        ctx = problem.context(1, 1)
        c = problem.rhs(ctx, scene.positions)
        r = kkt_residual(problem, scene.positions, c, ctx)
        # the source is feasible for its own bones; it is the minimiser only when the
        # acceleration term asks for the source's own acceleration
        assert (r < 1e-12) if stationary else (r > 1e-3), (relative, r)


def test_mcmr_needs_feet_and_capsules():
    scene = two_sticks(6)
    lengths = target_lengths(scene, [1.5, 1.0])
    with pytest.raises(ConfigError, match="skeleton.foot_contact.joints is empty"):
        retarget(scene, lengths, MCMR, foot_contact=FootContactSpec([]))
    with pytest.raises(ConfigError, match="skeleton.foot_contact.joints: no joint 'Toe'"):
        retarget(scene, lengths, MCMR, foot_contact=FootContactSpec(["Toe"]))
    with pytest.raises(ConfigError, match="no capsule radius"):
        retarget(scene, lengths, MCMR, foot_contact=FOOT)


def test_extras_select_windows_and_joints():
    pairs = np.array([[1, 0, 5], [4, 2, 7], [6, 3, 8]])
    ex = SceneExtras(np.zeros((8, 10), bool), np.arange(9.0), pairs)
    sub = ex.select(slice(2, 7), np.arange(10), slice(None))
    assert sub.contact_pairs.tolist() == [[2, 2, 7], [4, 3, 8]]
    assert sub.planted.shape == (5, 10)


@pytest.fixture(scope="module")
def high_five_runs(data_dir):
    out = {}
    for method, extra in (("db_ws", ()), ("mcmr", ()), ("db_ws", ("solver.kkt_tol=1e9",))):
        run = compose_run_config(
            f"data_dir={data_dir}", f"method={method}", "target.scales=[2.0,1.0]", *extra
        )
        scene = load_scene(run.sequence, run.skeleton, run.data_dir)
        result, lengths = solve(run, scene)
        out[(method, extra)] = (result, quality_metrics(run, scene, result, lengths))
    return out


@pytest.mark.realdata
def test_mcmr_keeps_the_motion_on_high_five(high_five_runs):
    r, q = high_five_runs[("mcmr", ())]
    _, base = high_five_runs[("db_ws", ())]
    assert r.stats["converged"] and r.stats["bone_err_max"] < 1e-6
    assert r.stats["kkt_residual"] < 1e-5  # solver.kkt_tol
    # the giant does not squat (DB-WS: knees 74 deg more flexed on average)
    assert abs(q["knee_flex_change_mean_deg_c0"]) <= 10 and q["knee_flexed30_frac_c0"] <= 0.05
    assert base["knee_flex_change_mean_deg_c0"] > 30
    # both on the floor, the partner not lifted (DB-WS lifts it by more than 0.2 m)
    for c in (0, 1):
        assert q[f"foot_lift_max_c{c}"] <= 0.02 and q[f"foot_sink_max_c{c}"] <= 0.02
        assert q[f"foot_slide_c{c}"] <= max(0.01, q[f"foot_slide_source_c{c}"])
    assert q["floor_penetration_max"] <= 0.01
    assert q["lowest_joint_lift_max_c1"] <= 0.03 and base["lowest_joint_lift_max_c1"] > 0.2
    assert q["disp_mean_outside_c1"] <= 0.05
    # the high-five kept, with the partner on the floor
    assert q["contact_kept"] == 1.0 and q["contact_gap_change"] <= 0.05
    assert q["penetration_max"] <= 0.01


@pytest.mark.realdata
def test_stationarity_test_moves_the_paper_methods_by_under_a_millimetre(high_five_runs):
    a, _ = high_five_runs[("db_ws", ())]
    b, _ = high_five_runs[("db_ws", ("solver.kkt_tol=1e9",))]  # the old, bones-only test
    assert a.stats["iterations"] >= b.stats["iterations"]
    assert np.abs(a.positions - b.positions).max() <= 1e-3


def _handshake(data_dir, *overrides):
    run = compose_run_config(f"data_dir={data_dir}", "sequence=handshake", *overrides)
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    result, lengths = solve(run, scene)
    return result, quality_metrics(run, scene, result, lengths)


@pytest.mark.realdata
def test_a_4x_giant_does_not_squat_to_shake_a_hand(data_dir):
    """handshake, A at 4.0x: without the leg term the giant lowers itself to the partner's hand
    by folding its knees (about 15 deg more flexed than the source on average, a quarter of
    the samples 30 deg more); with it within 10 deg (7.4 measured), the handshake kept."""
    args = ("method=mcmr", "target.scales=[4.0,1.0]")
    r, q = _handshake(data_dir, *args)
    _, without = _handshake(data_dir, *args, "method.leg_weight=0")
    assert without["knee_flex_change_mean_deg_c0"] > 12 and without["knee_flexed30_frac_c0"] > 0.2
    assert abs(q["knee_flex_change_mean_deg_c0"]) <= 9 and q["knee_flexed30_frac_c0"] <= 0.02
    assert r.stats["converged"] and r.stats["bone_err_max"] < 1e-6
    assert q["contact_gap_change"] <= 0.05 and q["lowest_joint_lift_max_c1"] <= 0.03


def test_leg_joints_are_the_knees_parent_and_child():
    from mcmr.optimize.api import leg_joints

    scene = two_sticks(4)  # per character: Hips, Spine, Head, Hand, Knee (of Hips), Foot
    assert leg_joints(scene, ["Knee"]).tolist() == [[0, 5], [6, 11]]
    with pytest.raises(ConfigError, match=r"skeleton.knees: 'Spine' of character 'A' must have"):
        leg_joints(scene, ["Spine"])  # two children (Head, Hand)
    with pytest.raises(ConfigError, match=r"skeleton.knees: 'Hips' of character 'A' must have"):
        leg_joints(scene, ["Hips"])  # a root
    with pytest.raises(ConfigError, match=r"skeleton.knees: no joint named \['Nope'\]"):
        leg_joints(scene, ["Nope"])


def test_select_keeps_the_legs_inside_the_selection():
    legs = np.array([[1, 2], [5, 6]])
    ex = SceneExtras(legs=legs).select(slice(0, 3), np.array([4, 5, 6, 7]), np.arange(3))
    assert ex.legs.tolist() == [[1, 2]]


def test_small_characters_hold_their_feet_tighter():
    from mcmr.energy.terms import slide_weights

    w = slide_weights(1000.0, np.array([0, 0, 1, 2]), np.array([2.0, 1.0, 0.25]))
    assert w.tolist() == [1000.0, 1000.0, 1000.0, 16000.0]
