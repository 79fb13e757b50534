import numpy as np
import pytest

from mcmr.body.joints import JointSelection
from mcmr.core.errors import BvhError
from mcmr.core.limits import Limits
from mcmr.io.bvh import parse_bvh, read_bvh
from mcmr.io.motion_file import LoadOptions, motion_from_bvh

# Channel orders differ on purpose (root: Z X Y, joint: X Z Y). Lines mix CRLF and LF.
SYNTH = (
    "HIERARCHY\r\nROOT root\r\n{\n  OFFSET 0 0 0\r\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n"
    "  JOINT a\n  {\r\n    OFFSET 1 0 0\r\n    CHANNELS 3 Xrotation Zrotation Yrotation\n"
    "    End Site\r\n    {\r\n      OFFSET 0 2 0\r\n    }\r\n  }\r\n"
    "  JOINT b\r\n  {\r\n    OFFSET 0 0 1\r\n    CHANNELS 3 Zrotation Yrotation Xrotation\r\n"
    "  }\r\n}\r\n"
    "MOTION\nFrames: 3\r\nFrame Time: 0.5\n"
    "1 2 3 90 0 0  0 0 0  0 0 0\r\n"
    "0 0 0 0 0 0  0 90 0  0 0 0\n"
    "0 0 0 90 90 0  0 0 0  0 0 0\r\n"
)
# Hand-computed FK (unit 1): joints root, a, a_End, b.
EXPECTED = np.array(
    [
        # frame 0: root at (1,2,3), rotated Rz(90): x -> y, y -> -x, z -> z
        [[1, 2, 3], [1, 3, 3], [-1, 3, 3], [1, 2, 4]],
        # frame 1: a rotated Rz(90) (its Z channel is listed second): end site (0,2,0) -> (-2,0,0)
        [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1]],
        # frame 2: root R = Rz(90) @ Rx(90) (intrinsic, in listed order):
        # (1,0,0) -> (0,1,0); (0,2,0) -> Rz(0,0,2) = (0,0,2); (0,0,1) -> Rz(0,-1,0) = (1,0,0)
        [[0, 0, 0], [0, 1, 0], [0, 1, 2], [1, 0, 0]],
    ],
    dtype=float,
)


def test_parse_structure():
    d = parse_bvh(SYNTH, "synth.bvh")
    assert d.names == ("root", "a", "a_End", "b")
    assert list(d.parents) == [-1, 0, 1, 0]
    assert list(d.is_end_site) == [False, False, True, False]
    assert d.frames.shape == (3, 12)
    assert d.fps == pytest.approx(2.0)


@pytest.mark.parametrize("unit", [1.0, 0.056444])
def test_forward_kinematics_matches_hand_computation(unit):
    d = parse_bvh(SYNTH, "synth.bvh")
    m = motion_from_bvh(d, LoadOptions(unit=unit), JointSelection(end_sites=("a",)))
    assert m.skeleton.names == ("root", "a", "a_End", "b")
    np.testing.assert_allclose(m.positions, EXPECTED * unit, atol=1e-12)


def test_end_sites_dropped_unless_listed():
    d = parse_bvh(SYNTH, "synth.bvh")
    m = motion_from_bvh(d, LoadOptions(), JointSelection())
    assert m.skeleton.names == ("root", "a", "b")
    np.testing.assert_allclose(m.positions, EXPECTED[:, [0, 1, 3]], atol=1e-12)


def test_drop_first_frame_and_range():
    d = parse_bvh(SYNTH, "synth.bvh")
    m = motion_from_bvh(d, LoadOptions(drop_first_frame=True, start=1), JointSelection())
    assert m.n_frames == 1
    np.testing.assert_allclose(m.positions[0], EXPECTED[2, [0, 1, 3]], atol=1e-12)


def test_resample_halves_rate_exactly_on_integer_ratio():
    d = parse_bvh(SYNTH, "synth.bvh")
    m = motion_from_bvh(d, LoadOptions(fps=1.0), JointSelection())
    assert m.fps == 1.0 and m.n_frames == 2
    np.testing.assert_allclose(m.positions, EXPECTED[[0, 2]][:, [0, 1, 3]], atol=1e-12)


def test_resample_keeps_bones_rigid():
    d = parse_bvh(SYNTH, "synth.bvh")
    m = motion_from_bvh(d, LoadOptions(fps=5.0), JointSelection(end_sites=("a",)))
    assert m.n_frames == 6  # 1 s of motion at 5 fps
    lengths = m.bone_lengths()
    np.testing.assert_allclose(lengths, np.broadcast_to([1.0, 2.0, 1.0], lengths.shape), atol=1e-9)


def test_zero_offset_joint_is_merged():
    text = SYNTH.replace("OFFSET 0 0 1", "OFFSET 0 0 0").replace(
        "    CHANNELS 3 Zrotation Yrotation Xrotation\r\n  }",
        "    CHANNELS 3 Zrotation Yrotation Xrotation\r\n"
        "    JOINT c\r\n    {\r\n      OFFSET 0 1 0\r\n"
        "      CHANNELS 3 Zrotation Yrotation Xrotation\r\n    }\r\n  }",
    )
    text = text.replace("0 0 0  0 0 0\r\n", "0 0 0  0 0 0  0 0 0\r\n").replace(
        "0 0 0  0 90 0  0 0 0\n", "0 0 0  0 90 0  0 0 0  0 0 0\n"
    )
    d = parse_bvh(text, "merge.bvh")
    m = motion_from_bvh(d, LoadOptions(), JointSelection())
    assert m.skeleton.names == ("root", "a", "c")
    assert list(m.skeleton.parents) == [-1, 0, 0]


def test_real_file_joint_selection(data_dir):
    sel = JointSelection(
        drop=("LeftFingerBase", "LThumb", "RightFingerBase", "RThumb"), end_sites=("Head",)
    )
    d = read_bvh(data_dir / "cmu_cgspeed_mb2010/20_11.bvh")
    assert len(d.names) == 38 and d.frames.shape == (233, 96)
    m = motion_from_bvh(d, LoadOptions(unit=0.056444, drop_first_frame=True, fps=60), sel)
    assert m.skeleton.n_joints == 20 and m.n_frames == 116
    for gone in ("LHipJoint", "LowerBack", "Neck", "LeftShoulder", "LThumb", "LeftHandIndex1"):
        assert gone not in m.skeleton.names
    # SOURCES.md: first-frame root of 20_11 at (-0.067, 1.010, 1.290) m; toes near the floor.
    np.testing.assert_allclose(m.positions[0, 0], [-0.067, 1.010, 1.290], atol=2e-3)
    assert -0.05 < m.positions[..., 1].min() < 0.08
    lengths = m.bone_lengths()
    assert np.ptp(lengths, axis=0).max() < 1e-9


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda s: s.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), "says 4 but lists 3"),
        (lambda s: s.replace("0 0 0 90 90 0  0 0 0  0 0 0\r\n", ""), "only 2 rows"),
        (
            lambda s: s.replace("0 0 0 90 90 0  0 0 0  0 0 0\r\n", "0 0 0 90\r\n"),
            "bad.bvh:26: frame 2 has 4 values",
        ),
        (lambda s: s.replace("0 0 0 0 0 0  0 90 0", "0 0 0 0 0 0  0 x 0"), "non-numeric"),
        (lambda s: s.split("MOTION")[0], "missing MOTION"),
        (
            lambda s: s.replace("1 2 3 90 0 0  0 0 0  0 0 0", "1 2 3 90 0 0  0 0 0  0 0"),
            "frame 0 has 11 values",
        ),
        (lambda s: s.replace("Frame Time: 0.5", "Frame Time: -1"), "frame time must be positive"),
    ],
)
def test_malformed_input_names_file_and_line(mutate, needle):
    with pytest.raises(BvhError, match=needle) as info:
        parse_bvh(mutate(SYNTH), "bad.bvh")
    assert str(info.value).startswith("bad.bvh")


def test_missing_file():
    with pytest.raises(BvhError, match="nope.bvh: file not found"):
        read_bvh("nope.bvh")


def test_rounded_frame_time_snaps_to_integer_rate():
    d = parse_bvh(SYNTH.replace("Frame Time: 0.5", "Frame Time: .0083333"), "cmu.bvh")
    assert d.fps == 120.0
    d = parse_bvh(SYNTH.replace("Frame Time: 0.5", "Frame Time: 0.0123"), "odd.bvh")
    assert d.fps == pytest.approx(1 / 0.0123)


def _chain_bvh(depth: int) -> str:
    lines = [
        "HIERARCHY",
        "ROOT j0",
        "{",
        "  OFFSET 0 0 0",
        "  CHANNELS 3 Xposition Yposition Zposition",
    ]
    for k in range(1, depth):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    lines += ["}"] * depth
    n_ch = 3 + 3 * (depth - 1)
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.0333333", " ".join(["0"] * n_ch)]
    return "\n".join(lines) + "\n"


def test_deep_nesting_is_a_bvh_error_with_file_and_line_not_a_recursion_error():
    from mcmr.io.bvh import MAX_DEPTH

    ok = parse_bvh(_chain_bvh(200), "deep.bvh")  # deeper than any body, within the limit
    assert len(ok.names) == 200 and ok.parents[199] == 198
    with pytest.raises(BvhError, match=rf"deep\.bvh:\d+: joints nested deeper than {MAX_DEPTH}"):
        parse_bvh(_chain_bvh(1000), "deep.bvh")


def test_many_joints_parse_with_unique_names():
    body = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Xposition Yposition Zposition"]
    n = 20000
    for k in range(n):
        body += [f"JOINT k{k}", "{", "OFFSET 0 1 0", "End Site", "{", "OFFSET 0 1 0", "}", "}"]
    body += ["}", "MOTION", "Frames: 1", "Frame Time: 0.0333333", "0 0 0"]
    lim = Limits(max_joints=10**6)
    d = parse_bvh("\n".join(body) + "\n", "wide.bvh", lim)
    assert len(d.names) == 1 + 2 * n and len(set(d.names)) == len(d.names)
    dup = "\n".join(body).replace("JOINT k7\n", "JOINT k3\n", 1)
    with pytest.raises(BvhError, match="duplicate joint name 'k3'"):
        parse_bvh(dup + "\n", "wide.bvh", lim)
