"""The issue's acceptance checks on the real CMU high-five (needs MCMR_DATA_DIR)."""

import os

import numpy as np
import pytest

from mcmr.compose import compose_run_config
from mcmr.energy import relative_bone_error
from mcmr.methods import MESH_METHODS, METHODS
from mcmr.pipeline import load_scene, solve


def _run_config(conf_dir, data_dir, *overrides):
    return compose_run_config(f"data_dir={data_dir}", *overrides)


@pytest.fixture(scope="module")
def high_five(conf_dir, data_dir):
    run = _run_config(conf_dir, data_dir, "sequence=high_five")
    return load_scene(run.sequence, run.skeleton, run.data_dir)


@pytest.fixture(scope="module")
def giant_results(conf_dir, data_dir, high_five):
    """All five methods on high_five with character A at 2.0x (default solver settings)."""
    out = {}
    for name in METHODS:
        run = _run_config(conf_dir, data_dir, f"method={name}", "target.scales=[2.0,1.0]")
        out[name] = solve(run, high_five)
    return out


def test_sequences_have_paper_sized_frame_counts(conf_dir, data_dir):
    for seq in ("high_five", "handshake"):
        run = _run_config(conf_dir, data_dir, f"sequence={seq}")
        scene = load_scene(run.sequence, run.skeleton, run.data_dir)
        assert 85 <= scene.n_frames <= 255
        assert scene.n_characters == 2 and scene.n_joints == 40 and scene.fps == 60
        assert scene.n_frames == {"high_five": 116, "handshake": 152}[seq]


@pytest.mark.parametrize("name", list(METHODS))
def test_all_methods_finish_exact_bones_finite(giant_results, high_five, name):
    result, lengths = giant_results[name]
    assert np.isfinite(result.positions).all()
    err = relative_bone_error(result.positions, high_five.bones, lengths)
    assert err.max() <= 1e-6
    assert result.stats["converged"]
    # A is twice as large: its bones are exactly 2x the source's.
    a = high_five.bone_character == 0
    np.testing.assert_allclose(lengths[a], 2 * high_five.source_lengths[a])


def test_mesh_methods_report_connections(giant_results):
    assert giant_results["db_ws"][0].stats["mean_connections"] == 12.0
    assert 8 < giant_results["srp_wos"][0].stats["mean_connections"] < 14


def _contact_frame(scene):
    a = scene.joint_names.index("RightHand")
    b = scene.n_joints // 2 + scene.joint_names[scene.n_joints // 2 :].index("RightHand")
    d = np.linalg.norm(scene.positions[:, a] - scene.positions[:, b], axis=-1)
    return int(np.argmin(d)), a, b


def test_interaction_mesh_keeps_the_high_five(giant_results, high_five):
    f, a, b = _contact_frame(high_five)
    d_src = np.linalg.norm(high_five.positions[f, a] - high_five.positions[f, b])
    assert d_src < 0.2  # SOURCES.md: wrists 0.156 m apart at the contact

    def change(name):
        p = giant_results[name][0].positions
        return abs(np.linalg.norm(p[f, a] - p[f, b]) - d_src)

    assert change("scmr") > 0.5  # the giant's hand is far above the partner's
    assert change("db_ws") <= 0.5 * change("scmr")


@pytest.mark.parametrize("name", MESH_METHODS)
def test_unit_scale_relative_acceleration_returns_source(conf_dir, data_dir, high_five, name):
    run = _run_config(conf_dir, data_dir, f"method={name}", "solver.acceleration=relative")
    result, _ = solve(run, high_five)
    assert np.abs(result.positions - high_five.positions).max() <= 1e-6


def test_ci_has_the_data():
    if os.environ.get("CI"):
        assert os.environ.get("MCMR_DATA_DIR"), "CI must set MCMR_DATA_DIR"


@pytest.fixture(scope="module")
def giant_quality(conf_dir, data_dir, high_five, giant_results):
    from mcmr.pipeline import quality_metrics

    out = {}
    for name, (result, lengths) in giant_results.items():
        run = _run_config(conf_dir, data_dir, f"method={name}", "target.scales=[2.0,1.0]")
        out[name] = quality_metrics(run, high_five, result, lengths)
    return out


def test_metrics_tell_interaction_apart(giant_quality):
    db, sc = giant_quality["db_ws"], giant_quality["scmr"]
    assert db["interaction_err_mean"] < 0.5 * sc["interaction_err_mean"]
    assert db["contact_kept"] > sc["contact_kept"]
    assert sc["contact_kept"] < 0.5 and db["contact_kept"] >= 0.5


def test_metrics_see_the_paper_posture_claims(giant_quality):
    # Paper, Fig. 4: SRP-WOS bends and squashes the giant's spine, DB-WS keeps it straight.
    assert giant_quality["srp_wos"]["spine_bend_deg"] > 2 * giant_quality["db_ws"]["spine_bend_deg"]
    assert giant_quality["srp_wos"]["spine_squash_c0"] < giant_quality["db_ws"]["spine_squash_c0"]
    # SCMR keeps every bone direction: no posture change at all.
    assert giant_quality["scmr"]["pose_dev_stiff_deg"] == pytest.approx(0.0, abs=1e-6)


def test_scmr_is_the_scaled_reference(giant_quality):
    # SCMR keeps every bone direction and scales each root's height about the floor: it *is* the
    # scaled reference the new metrics compare against, so they read zero (ratios one) for it.
    sc = giant_quality["scmr"]
    for c in (0, 1):
        for kind in ("knee", "elbow"):
            assert sc[f"{kind}_flex_change_mean_deg_c{c}"] == pytest.approx(0.0, abs=1e-6)
            assert sc[f"{kind}_flex_change_max_deg_c{c}"] == pytest.approx(0.0, abs=1e-6)
            assert sc[f"{kind}_flexed30_frac_c{c}"] == 0.0
        for k in ("foot_lift_max", "foot_sink_max", "lowest_joint_lift_max", "disp_max"):
            assert sc[f"{k}_c{c}"] == pytest.approx(0.0, abs=1e-9), (k, c)
        assert sc[f"root_height_ratio_c{c}"] == pytest.approx(1.0, abs=1e-9)
    # The giant's knee flexion is the source's, about 27 deg on average.
    assert 20 < sc["knee_flex_mean_deg_c0"] < 35
    # B is unscaled: its feet slide as in the source. The giant's planted feet do slide under
    # SCMR: its root keeps the source's horizontal path while its legs are twice as long.
    assert sc["foot_slide_c1"] == pytest.approx(sc["foot_slide_source_c1"], abs=1e-9)
    assert sc["foot_slide_c0"] > 5 * sc["foot_slide_source_c0"]
    # DB-WS squats the giant and lifts the partner, which the old metrics did not see.
    db = giant_quality["db_ws"]
    assert db["knee_flex_change_mean_deg_c0"] > 30
    assert db["lowest_joint_lift_max_c1"] > 0.2
