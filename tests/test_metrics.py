"""Each metric on a constructed case with a known answer."""

import dataclasses

import numpy as np
import pytest
from helpers import CLASSES, stick_motion, two_sticks

from mcmr.core.errors import ConfigError
from mcmr.core.scene import Character, make_scene
from mcmr.metrics.quality import (
    MetricsSpec,
    Skeletons,
    compute_metrics,
    displacement_metrics,
    foot_contact_metrics,
    ground_metrics,
    interaction_frames,
    interaction_metrics,
    penetration_metrics,
    posture_metrics,
    scaled_reference,
    segment_distances,
    size_factors,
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
    # Known answer, counted here joint pair by joint pair: the sticks, 0.6 m apart, have 36
    # (frame, A joint, B joint) samples closer than 0.3 m, all of them unchanged.
    a, b = np.flatnonzero(s.character == 0), np.flatnonzero(s.character == 1)
    close = sum(
        np.linalg.norm(s.positions[f, i] - s.positions[f, j]) < SPEC.interaction_threshold
        for f in range(s.n_frames)
        for i in a
        for j in b
    )
    assert close == 36 and m["interaction_pairs"] == close
    assert m["interaction_err_mean"] == 0.0 and m["interaction_err_max"] == 0.0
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
    assert m["pose_dev_normal_deg_c0"] == pytest.approx(30.0)
    assert m["pose_dev_normal_deg_c1"] == pytest.approx(0.0)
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
    q = np.array([[0.5, 0.5, 0], [0.3, 0.9, 0], [-1.0, 1.0, 0]])
    # a point as the second segment (was: its distance to p0, 0.71 and 0.95 for the first two)
    assert segment_distances(p0, p1, q, q) == pytest.approx([0.5, 0.9, np.sqrt(2)])
    # and as the first
    assert segment_distances(q, q, p0, p1) == pytest.approx([0.5, 0.9, np.sqrt(2)])


def test_smoothness_known_acceleration():
    t = np.arange(10) / 10.0
    src = np.zeros((10, 1, 3))
    src[:, 0, 0] = 0.5 * 1.0 * t**2  # constant acceleration 1 m/s^2 along x
    out = src.copy()
    out[:, 0, 1] = 0.5 * 2.0 * t**2  # plus 2 m/s^2 along y: |a| = sqrt(1 + 4)
    m = smoothness_metrics(out, src, fps=10.0)
    assert m["accel_rms"] == pytest.approx(np.sqrt(5.0), rel=1e-9)
    assert m["accel_rms_source"] == pytest.approx(1.0, rel=1e-9)
    assert m["accel_ratio"] == pytest.approx(np.sqrt(5.0), rel=1e-9)
    assert m["jerk_rms"] == pytest.approx(0.0, abs=1e-6)


def test_smoothness_known_jerk_and_a_still_source():
    t = np.arange(12) / 30.0
    src = np.zeros((12, 2, 3))
    src[:, 0, 2] = t**3  # jerk 6 m/s^3 on one of two joints: RMS over joints sqrt(36 / 2)
    out = 2.0 * src  # jerk 12
    m = smoothness_metrics(out, src, fps=30.0)
    assert m["jerk_rms_source"] == pytest.approx(np.sqrt(18.0), rel=1e-9)
    assert m["jerk_rms"] == pytest.approx(np.sqrt(72.0), rel=1e-9)
    assert m["jerk_ratio"] == pytest.approx(2.0, rel=1e-9)
    # Acceleration 6 t: RMS over the interior frames t_1..t_10 and both joints.
    accel = 6 * t[1:-1]
    assert m["accel_rms"] == pytest.approx(2 * np.sqrt((accel**2).mean() / 2), rel=1e-9)
    # A source that does not move at all: the ratios are undefined (None), the RMS is not.
    still = np.zeros_like(src)
    m = smoothness_metrics(out, still, fps=30.0)
    assert m["accel_ratio"] is None and m["jerk_ratio"] is None
    assert m["accel_rms_source"] == 0.0 and m["jerk_rms"] == pytest.approx(np.sqrt(72.0))
    # Too few frames for a third difference: undefined, and only that.
    m = smoothness_metrics(out[:3], src[:3], fps=30.0)
    assert m["jerk_rms"] is None and m["jerk_ratio"] is None
    assert m["accel_rms"] == pytest.approx(2 * np.sqrt(accel[0] ** 2 / 2), rel=1e-9)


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


# --- Metrics against the scaled reference (squatting, floating, lifted partners) -------------

KNEE_SPEC = dataclasses.replace(SPEC, knees=("Knee",))


def _scaled_scene(n: int = 12, scale_a: float = 2.0):
    """two_sticks with A at ``scale_a``: scene, skeletons, target lengths, and the scaled
    reference built by hand (floor 0: every joint of c at root_ref + s_c (src - src_root))."""
    s = two_sticks(n)
    scales = np.array([scale_a, 1.0])
    lengths = s.source_lengths * scales[s.bone_character]
    ref = s.positions.copy()
    for c, r in enumerate(s.roots):
        jc = s.character == c
        root = s.positions[:, r].copy()
        root[:, 1] *= scales[c]
        ref[:, jc] = root[:, None] + scales[c] * (s.positions[:, jc] - s.positions[:, [r]])
    return s, _sk(s), lengths, ref


def _rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotate vectors v (n, 3) about unit axes (n, 3) by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * (axis * v).sum(-1, keepdims=True) * (1 - c)


def _squat(ref: np.ndarray, knee: int, hip: int, foot: int, deg: float) -> np.ndarray:
    """``ref`` with the shin (knee -> foot) turned ``deg`` further from the thigh on every frame."""
    out = ref.copy()
    thigh, shin = ref[:, knee] - ref[:, hip], ref[:, foot] - ref[:, knee]
    axis = np.cross(thigh, shin)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    out[:, foot] = ref[:, knee] + _rotate_about(shin, axis, np.radians(deg))
    return out


def _metrics(s, out, lengths, spec=KNEE_SPEC):
    return compute_metrics(out, s.positions, s.fps, _sk(s), lengths, spec)


def test_scaled_reference_is_the_scmr_baseline():
    s, sk, lengths, ref = _scaled_scene()
    scale = size_factors(s.positions, sk, lengths)
    np.testing.assert_allclose(scale, [2.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(
        scaled_reference(s.positions, sk, lengths, scale, 0.0), ref, rtol=0, atol=1e-12
    )
    # Foot target heights: floor + s (src height - floor); about a raised floor too.
    r = scaled_reference(s.positions, sk, lengths, scale, 0.05)
    np.testing.assert_allclose(r[:, 5, 1], 0.05 + 2.0 * (s.positions[:, 5, 1] - 0.05), atol=1e-12)


def test_unsquatted_giant_is_clean():
    s, _, lengths, ref = _scaled_scene()
    m = _metrics(s, ref, lengths)
    for c in (0, 1):
        assert m[f"knee_flex_change_mean_deg_c{c}"] == pytest.approx(0.0, abs=1e-9)
        assert m[f"knee_flex_change_max_deg_c{c}"] == pytest.approx(0.0, abs=1e-9)
        assert m[f"knee_flexed30_frac_c{c}"] == 0.0
        assert m[f"disp_mean_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"disp_max_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"root_height_ratio_c{c}"] == pytest.approx(1.0, abs=1e-12)
        assert m[f"lowest_joint_lift_max_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"lowest_joint_lift_mean_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"foot_lift_max_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"foot_sink_max_c{c}"] == pytest.approx(0.0, abs=1e-12)
        assert m[f"foot_height_err_mean_c{c}"] == pytest.approx(0.0, abs=1e-12)
        for cls in ("stiff", "normal", "loose"):
            assert m[f"pose_dev_{cls}_deg_c{c}"] == pytest.approx(0.0, abs=1e-6)
    # The giant's lowest joint (its foot) is twice as high above the floor as the source's.
    assert m["lowest_joint_height_ref_mean_c0"] == pytest.approx(0.2)
    assert m["lowest_joint_height_mean_c0"] == pytest.approx(0.2)
    # No elbows named: undefined. The sticks' hands are within 0.3 m on every frame: every
    # frame interacts, so nothing is outside.
    assert m["elbow_flex_change_mean_deg_c0"] is None
    a, b = s.character == 0, s.character == 1
    gaps = np.linalg.norm(s.positions[:, a, None] - s.positions[:, None, b], axis=-1)
    assert (gaps.min(axis=(1, 2)) < SPEC.interaction_threshold).all()  # every frame interacts
    assert m["disp_mean_outside_c0"] is None and m["disp_max_outside_c1"] is None


def test_squatting_giant_knee_flexed_40_deg():
    s, _, lengths, ref = _scaled_scene()
    out = _squat(ref, knee=4, hip=0, foot=5, deg=40.0)
    m, m_ref = _metrics(s, out, lengths), _metrics(s, ref, lengths)
    assert m["knee_flex_change_mean_deg_c0"] == pytest.approx(40.0, abs=1e-6)
    assert m["knee_flex_change_max_deg_c0"] == pytest.approx(40.0, abs=1e-6)
    assert m["knee_flexed30_frac_c0"] == 1.0
    assert m["knee_flex_mean_deg_c0"] == pytest.approx(m["knee_flex_mean_deg_source_c0"] + 40)
    assert m["knee_flex_change_mean_deg_c1"] == pytest.approx(0.0, abs=1e-9)
    assert m["knee_flexed30_frac_c1"] == 0.0
    # The bones keep their lengths: the old bone metric passes.
    assert m["bone_err_max"] < 1e-12
    # The moved foot (one of A's 6 joints) is 2 sin(20 deg) |shin| = 2 sin(20) * 0.9028 m away.
    shin = 2 * np.linalg.norm([0, -0.45, 0.05])
    assert m["disp_max_c0"] == pytest.approx(2 * np.sin(np.radians(20)) * shin)
    assert m["disp_mean_c0"] == pytest.approx(m["disp_max_c0"] / 6)
    assert m["laplacian_energy_scaled"] > m_ref["laplacian_energy_scaled"] + 1e-3


def _shift_b(ref: np.ndarray, s, dy: float) -> np.ndarray:
    out = ref.copy()
    out[:, s.character == 1, 1] += dy
    return out


def test_lifted_partner():
    s, _, lengths, ref = _scaled_scene()
    m = _metrics(s, _shift_b(ref, s, 0.3), lengths)
    assert m["foot_planted_frames"] > 0
    assert m["lowest_joint_lift_max_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["lowest_joint_lift_mean_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["root_height_ratio_c1"] == pytest.approx((1.0 + 0.3) / 1.0, rel=1e-12)
    assert m["disp_mean_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["disp_max_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["foot_lift_max_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["foot_height_err_mean_c1"] == pytest.approx(0.3, abs=1e-12)
    assert m["foot_sink_max_c1"] == 0.0
    # A, at its scaled reference, is untouched.
    assert m["foot_lift_max_c0"] == pytest.approx(0.0, abs=1e-12)
    assert m["disp_mean_c0"] == pytest.approx(0.0, abs=1e-12)
    assert m["root_height_ratio_c0"] == pytest.approx(1.0, abs=1e-12)


def test_sunk_partner():
    s, _, lengths, ref = _scaled_scene()
    m = _metrics(s, _shift_b(ref, s, -0.13), lengths)
    assert m["foot_sink_max_c1"] == pytest.approx(0.13, abs=1e-12)
    assert m["foot_lift_max_c1"] == 0.0
    assert m["lowest_joint_lift_max_c1"] == pytest.approx(-0.13, abs=1e-12)
    assert m["root_height_ratio_c1"] == pytest.approx(0.87, rel=1e-12)


def test_foot_slides_5cm_within_a_stance():
    sk = Skeletons(["Hips", "Foot"], np.array([-1, 0]), np.array([0, 0]))
    n = 10
    src = np.zeros((n, 2, 3))
    src[:, 0] = [0, 1, 0]
    src[:, 1] = [0, 0.02, 0]
    src[5, 1, 1] = 0.3  # the foot lifts at frame 5: stances are frames 1-4 and 6-9
    out = src.copy()
    out[1:5, 1, 0] = [0.0, 0.01, 0.03, 0.02]  # stance 1: 3 cm at most
    out[5:, 1, 0] += 1.0  # a 1 m step during the swing is no slide
    out[8, 1, [0, 2]] += [0.03, 0.04]  # stance 2: 5 cm at frame 8
    spec = MetricsSpec(feet=("Foot",))
    m = foot_contact_metrics(out, src, src, sk, spec, fps=30.0)
    assert m["foot_slide_c0"] == pytest.approx(0.05, abs=1e-12)
    assert m["foot_slide_source_c0"] == 0.0
    assert m["foot_lift_max_c0"] == 0.0 and m["foot_sink_max_c0"] == 0.0
    # No planted frame at all: undefined.
    src[:, 1, 1] = 0.5
    m = foot_contact_metrics(out, src, src, sk, spec, fps=30.0)
    assert m["foot_slide_c0"] is None and m["foot_lift_max_c0"] is None


def test_displacement_outside_the_interaction_frames():
    sk = _bones_only_scene()
    n = 10
    src = np.zeros((n, 6, 3))
    src[:, :3] = [[0, 1, 0], [0, 1.5, 0], [0.2, 1.5, 0]]
    src[:, 3:] = [[2, 1, 0], [2, 1.5, 0], [1.8, 1.5, 0]]
    src[5:, 3:, 0] -= 1.45  # from frame 5 on, B's hand is 0.15 m from A's: interaction
    out = src.copy()
    out[:5, 3:, 2] += 0.02
    out[5:, 3:, 2] += 0.1
    m = displacement_metrics(out, src, sk, interaction_frames(src, sk, 0.3))
    assert m["disp_mean_c1"] == pytest.approx(0.06)
    assert m["disp_max_c1"] == pytest.approx(0.1)
    assert m["disp_mean_outside_c1"] == pytest.approx(0.02)
    assert m["disp_max_outside_c1"] == pytest.approx(0.02)
    assert m["disp_mean_c0"] == 0.0 and m["disp_max_outside_c0"] == 0.0


def test_scaled_laplacian_energy_of_the_scaled_reference():
    # One character at 2x: every mesh edge lies inside it, so its scaled reference meets every
    # scaled Laplacian target exactly; the unscaled energy does not vanish.
    s = make_scene([Character("A", stick_motion(12, 0.0, 0.0, 0.0))])
    lengths = 2.0 * s.source_lengths
    sk = _sk(s)
    ref = scaled_reference(s.positions, sk, lengths, np.array([2.0]), 0.0)
    m = _metrics(s, ref, lengths)
    assert m["laplacian_energy_scaled"] < 1e-20
    assert m["laplacian_energy"] > 1e-2
    squat = _metrics(s, _squat(ref, knee=4, hip=0, foot=5, deg=40.0), lengths)
    assert squat["laplacian_energy_scaled"] > 1e-3
    # Two characters: Delaunay always links them, and a cross-character edge keeps its
    # unscaled source target, so the 2x reference (which moves A's joints away from B's)
    # pays for those edges only; it is not zero.
    s2, _, lengths2, ref2 = _scaled_scene()
    m2 = _metrics(s2, ref2, lengths2)
    assert 0 < m2["laplacian_energy_scaled"]
    assert m2["laplacian_energy_scaled"] < m2["laplacian_energy"]


def test_pose_dev_per_character():
    s, _, lengths, ref = _scaled_scene()
    out = ref.copy()
    out[:, 11] = _squat(ref, knee=10, hip=6, foot=11, deg=40.0)[:, 11]  # B's shin turned 40
    m = _metrics(s, out, lengths)
    # B's shin hangs from its knee (loose); each character has one loose bone.
    assert m["pose_dev_loose_deg_c1"] == pytest.approx(40.0)
    assert m["pose_dev_loose_deg_c0"] == pytest.approx(0.0, abs=1e-6)
    assert m["pose_dev_loose_deg"] == pytest.approx(20.0)
    assert m["knee_flex_change_mean_deg_c1"] == pytest.approx(40.0)


def test_flexion_joints_need_exactly_one_child():
    s = two_sticks(4)

    def run(**kw):
        spec = dataclasses.replace(SPEC, **kw)
        return compute_metrics(s.positions, s.positions, s.fps, _sk(s), s.source_lengths, spec)

    with pytest.raises(ConfigError, match=r"skeleton\.knees: joint 'Spine' must have exactly one"):
        run(knees=("Spine",))  # Spine carries Head and Hand
    with pytest.raises(ConfigError, match=r"skeleton\.elbows: joint 'Hand' .* has 0"):
        run(elbows=("Hand",))
    with pytest.raises(ConfigError, match=r"skeleton\.knees: no joint 'Shin'"):
        run(knees=("Shin",))
    m = run(knees=("Knee",))
    assert m["knee_flex_change_mean_deg_c0"] == 0.0 and m["elbow_flex_mean_deg_c0"] is None


def test_knees_and_elbows_come_from_the_skeleton_config():
    from mcmr.experiments.config import MetricsConfig, SkeletonConfig

    spec = MetricsConfig().to_spec(SkeletonConfig(knees=["LeftLeg"], elbows=["LeftForeArm"]))
    assert spec.knees == ("LeftLeg",) and spec.elbows == ("LeftForeArm",)
    assert MetricsConfig().to_spec(SkeletonConfig()).knees == ()
