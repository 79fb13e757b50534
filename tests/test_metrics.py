"""Each metric on a constructed case with a known answer."""

import numpy as np
import pytest
from helpers import CLASSES, two_sticks

from mcmr.errors import ConfigError
from mcmr.metrics import (
    MetricsSpec,
    Skeletons,
    compute_metrics,
    ground_metrics,
    interaction_metrics,
    penetration_metrics,
    posture_metrics,
    segment_distances,
    smoothness_metrics,
)

BONE_CLASS = {n: "limb" for n in ("Spine", "Head", "Hand", "Knee", "Foot")}
SPEC = MetricsSpec(
    stiffness=CLASSES,
    end_effectors=("Hand", "Head"),
    spine=("Hips", "Spine", "Head"),
    feet=("Foot",),
    bone_class=BONE_CLASS,
    radius={"limb": 0.05},
    planted_speed=5.0,
    planted_height=0.5,
)


def _sk(scene):
    return Skeletons(scene.joint_names, scene.parents, scene.character)


def test_unchanged_motion_gives_zeros_and_unit_ratios():
    s = two_sticks(12)
    m = compute_metrics(s.positions, s.positions, s.fps, _sk(s), s.source_lengths, SPEC)
    for k in (
        "bone_err_max",
        "bone_err_mean",
        "pose_dev_stiff_deg",
        "pose_dev_normal_deg",
        "pose_dev_loose_deg",
        "spine_bend_deg",
        "laplacian_energy",
        "foot_skate",
    ):
        assert m[k] == pytest.approx(0.0, abs=1e-6), k
    for k in ("spine_squash", "accel_ratio", "jerk_ratio"):
        assert m[k] == pytest.approx(1.0, abs=1e-9), k
    assert m["interaction_err_mean"] in (None, 0.0) and m["interaction_err_max"] in (None, 0.0)
    assert m["floor_penetration_max"] == 0.0
    assert m["foot_planted_frames"] > 0


def _bones_only_scene():
    """Two characters of 3 joints each; explicit positions (one frame unless stacked)."""
    names = ["Hips", "Spine", "Hand"]
    sk = Skeletons(names * 2, np.array([-1, 0, 1, -1, 3, 4]), np.array([0, 0, 0, 1, 1, 1]))
    return sk


def test_hands_moved_5cm_apart():
    sk = _bones_only_scene()
    src = np.array(
        [[[0, 1, 0], [0, 1.5, 0], [0.45, 1.5, 0], [1.0, 1, 0], [1.0, 1.5, 0], [0.55, 1.5, 0]]],
        float,
    )
    out = src.copy()
    out[0, 5, 0] += 0.05  # B's hand 5 cm further from A's
    spec = MetricsSpec(
        stiffness={"Hips": "stiff", "Spine": "stiff", "Hand": "normal"}, end_effectors=("Hand",)
    )
    m = interaction_metrics(out, src, sk, spec)
    assert m["interaction_pairs"] == 1
    assert m["interaction_err_max"] == pytest.approx(0.05)
    assert m["interaction_err_mean"] == pytest.approx(0.05)
    assert m["contact_pairs"] == 1 and m["contact_kept"] == 1.0  # 0.15 m: still in contact
    out[0, 5, 0] += 0.1  # 0.25 m apart: contact lost
    assert interaction_metrics(out, src, sk, spec)["contact_kept"] == 0.0


def test_spine_bent_by_known_angle():
    sk = _bones_only_scene()
    src = np.array(
        [[[0, 1, 0], [0, 1.5, 0], [0, 2.0, 0], [5, 1, 0], [5, 1.5, 0], [5, 2.0, 0]]], float
    )
    out = src.copy()
    a = np.radians(30)
    out[0, 2] = out[0, 1] + 0.5 * np.array([np.sin(a), np.cos(a), 0])  # top bone bent 30 deg
    spec = MetricsSpec(
        stiffness={"Hips": "stiff", "Spine": "normal", "Hand": "normal"},
        spine=("Hips", "Spine", "Hand"),
    )
    m = posture_metrics(out, src, sk, spec)
    assert m["spine_bend_deg_c0"] == pytest.approx(30.0)
    assert m["spine_bend_deg_c1"] == pytest.approx(0.0)
    assert m["spine_bend_deg"] == pytest.approx(15.0)
    # The bent bone hangs from 'Spine' (normal): 2 normal bones, one turned by 30 deg.
    assert m["pose_dev_normal_deg"] == pytest.approx(15.0)
    assert m["pose_dev_stiff_deg"] == pytest.approx(0.0)
    # Squash: end-to-end over bone sum = cos(15 deg) in the output, 1 in the source.
    assert m["spine_squash_c0"] == pytest.approx(np.cos(np.radians(15)))


def test_capsules_overlapping_by_2cm():
    sk = _bones_only_scene()
    # A's Spine->Hand and B's Spine->Hand bones are parallel, 8 cm apart; radius 5 cm each.
    pos = np.array(
        [[[0, 0, 0], [0, 1, 0], [0, 1, 1], [0.08, 5, 0], [0.08, 1, 0], [0.08, 1, 1]]], float
    )
    spec = MetricsSpec(
        stiffness={}, bone_class={"Spine": "far", "Hand": "arm"}, radius={"arm": 0.05, "far": 0.01}
    )
    depth, frac = penetration_metrics(pos, sk, spec)
    assert depth == pytest.approx(0.02)
    assert frac == 1.0
    spec = MetricsSpec(
        stiffness={}, bone_class={"Spine": "far", "Hand": "arm"}, radius={"arm": 0.035, "far": 0.01}
    )
    assert penetration_metrics(pos, sk, spec) == (0.0, 0.0)


def test_segment_distance_cases():
    p0, p1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    assert segment_distances(p0, p1, np.array([0.5, 1, 0]), np.array([0.5, 2, 0])) == (
        pytest.approx(1.0)
    )  # perpendicular, closest at an end point of the second
    assert segment_distances(p0, p1, np.array([2.0, 0, 0]), np.array([3.0, 0, 0])) == (
        pytest.approx(1.0)
    )  # collinear, disjoint
    assert segment_distances(p0, p1, np.array([0.5, -1, 1]), np.array([0.5, 1, 1])) == (
        pytest.approx(1.0)
    )  # crossing at height 1


def test_smoothness_known_acceleration():
    t = np.arange(10) / 10.0
    src = np.zeros((10, 1, 3))
    src[:, 0, 0] = t  # constant velocity
    out = src.copy()
    out[:, 0, 1] = 0.5 * 2.0 * t**2  # constant acceleration 2 m/s^2
    m = smoothness_metrics(out, src, fps=10.0)
    assert m["accel_rms"] == pytest.approx(2.0)
    assert m["accel_rms_source"] == pytest.approx(0.0, abs=1e-9)
    assert m["accel_ratio"] is None or m["accel_ratio"] > 1e6
    assert m["jerk_rms"] == pytest.approx(0.0, abs=1e-6)


def test_floor_and_skate():
    sk = Skeletons(["Hips", "Foot"], np.array([-1, 0]), np.array([0, 0]))
    n = 5
    src = np.zeros((n, 2, 3))
    src[:, 0] = [0, 1, 0]
    src[:, 1] = [0, 0.02, 0]  # planted foot
    out = src.copy()
    out[:, 1, 0] = np.arange(n) * 0.01  # slides 1 cm per frame at 30 fps = 0.3 m/s
    out[2, 1, 1] = -0.04  # 4 cm below the floor once
    spec = MetricsSpec(feet=("Foot",))
    m = ground_metrics(out, src, sk, spec, fps=30.0)
    assert m["floor_penetration_max"] == pytest.approx(0.04)
    assert m["foot_planted_frames"] == n - 1
    assert m["foot_skate"] == pytest.approx(0.3)


def test_missing_config_is_named():
    s = two_sticks(4)
    with pytest.raises(ConfigError, match="bone 'Spine' has no capsule class"):
        compute_metrics(
            s.positions,
            s.positions,
            s.fps,
            _sk(s),
            s.source_lengths,
            MetricsSpec(stiffness=CLASSES, radius={"x": 0.1}),
        )
    with pytest.raises(ConfigError, match="metrics.contact_threshold"):
        MetricsSpec(contact_threshold=0.0)
