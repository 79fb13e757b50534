"""The issue's acceptance checks on the real CMU high-five (needs MCMR_DATA_DIR)."""

import os
from pathlib import Path

import numpy as np
import pytest

from mcmr.energy.operators import relative_bone_error
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, solve
from mcmr.model.methods import MESH_METHODS, METHODS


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
    # Delaunay on high_five's 40 joints: 10.55 neighbours per joint (9.8-11.6 per frame).
    assert 10.0 < giant_results["srp_wos"][0].stats["mean_connections"] < 11.0


def test_distance_mesh_links_each_joint_to_its_nearest_joints(giant_results, high_five):
    """The distance-based mesh the solver used (source frames, N = 12) against an independent
    k-d tree: on every frame each joint's neighbours are exactly its 12 nearest other joints
    (the 12th and 13th nearest differ by at least 3e-5 m on high_five: no ties)."""
    from scipy.spatial import cKDTree

    meshes = giant_results["db_ws"][0].meshes
    assert meshes.kind == "knn" and len(meshes.edges) == high_five.n_frames
    undirected = []
    for f, e in enumerate(meshes.edges):
        pts = high_five.positions[f]
        dist, nearest = cKDTree(pts).query(pts, k=14)
        assert (dist[:, 13] - dist[:, 12]).min() > 1e-6  # no tie at the 12th neighbour
        for j in range(high_five.n_joints):
            assert set(e[e[:, 0] == j, 1]) == set(nearest[j, 1:13]) - {j}, (f, j)
        undirected.append(2 * len({tuple(sorted(x)) for x in e.tolist()}) / high_five.n_joints)
    # kNN is not symmetric: 14.0-14.6 distinct neighbours per joint (mean 14.3), not 12.
    assert 13.5 < np.mean(undirected) < 15.0 and min(undirected) > 13.0
    # At the high five the mesh links the characters, the two right hands to each other.
    f, a, b = _contact_frame(high_five)
    e = meshes.edges[f]
    assert b in e[e[:, 0] == a, 1] and a in e[e[:, 0] == b, 1]
    cross = high_five.character[e[:, 0]] != high_five.character[e[:, 1]]
    assert 20 <= cross.sum() <= 60  # 36 of the 480 edges join A and B at frame 65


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


@pytest.mark.skipif(
    not os.environ.get("CI"),
    reason="off CI the real data is optional: tests that need it skip when it is absent",
)
def test_ci_has_the_data():
    """On CI every pinned data file is present, with its pinned size and SHA-256."""
    import hashlib

    from mcmr.io.data import MANIFEST

    d = os.environ.get("MCMR_DATA_DIR")
    assert d, "CI must set MCMR_DATA_DIR"
    assert len(MANIFEST) >= 6
    for entry in MANIFEST:
        f = Path(d) / entry.path
        assert f.is_file(), f"{entry.path} missing from MCMR_DATA_DIR={d}"
        raw = f.read_bytes()
        assert len(raw) == entry.size, entry.path
        assert hashlib.sha256(raw).hexdigest() == entry.sha256, entry.path


@pytest.fixture(scope="module")
def giant_quality(conf_dir, data_dir, high_five, giant_results):
    from mcmr.experiments.pipeline import quality_metrics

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


@pytest.mark.parametrize("floor", [None, 0.05])
def test_scmr_scales_each_character_about_the_floor(conf_dir, data_dir, high_five, floor):
    """SCMR, checked against a scaled copy of the source built here: each root keeps its
    horizontal path and its height above the floor is multiplied by the character's scale,
    every joint sits at root + scale * (its source offset from the root), so every bone has
    its target length (exact to 1e-12) and the giant's feet are twice as high above the
    (raised) floor as the source's."""
    over = ["method=scmr", "target.scales=[2.0,1.0]"]
    if floor is not None:
        over.append(f"skeleton.floor_height={floor}")
    run = _run_config(conf_dir, data_dir, *over)
    floor_y = run.skeleton.floor_height
    assert floor_y == (floor or 0.0)
    result, lengths = solve(run, high_five)
    out, src = result.positions, high_five.positions
    for c, scale in enumerate((2.0, 1.0)):
        r, jc = high_five.roots[c], high_five.character == c
        root = src[:, r].copy()
        root[:, 1] = floor_y + scale * (root[:, 1] - floor_y)
        want = root[:, None] + scale * (src[:, jc] - src[:, [r]])
        np.testing.assert_allclose(out[:, r], root, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out[:, jc], want, rtol=0, atol=1e-9)
        feet = [j for j in np.flatnonzero(jc) if high_five.joint_names[j] == "LeftToeBase"]
        lift = out[:, feet, 1] - floor_y
        np.testing.assert_allclose(lift, scale * (src[:, feet, 1] - floor_y), atol=1e-12)
    b = high_five.bones
    got = np.linalg.norm(out[:, b[:, 0]] - out[:, b[:, 1]], axis=-1)
    want_len = high_five.source_lengths * np.where(high_five.bone_character == 0, 2.0, 1.0)
    np.testing.assert_allclose(lengths, want_len, rtol=1e-15)
    assert (np.abs(got - want_len) / want_len).max() <= 1e-12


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
