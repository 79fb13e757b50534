import numpy as np
import pytest
from helpers import stick_motion, two_sticks

from mcmr.core.errors import ValidationError
from mcmr.core.motion import Motion
from mcmr.core.scene import Character, make_scene


def test_stacked_scene():
    s = two_sticks(5)
    assert s.positions.shape == (5, 12, 3)
    assert list(s.character) == [0] * 6 + [1] * 6
    assert list(s.roots) == [0, 6]
    assert s.parents[7] == 6 and s.parents[6] == -1
    assert s.bones.shape == (10, 2)
    np.testing.assert_allclose(
        s.source_lengths[:5],
        [
            0.5,
            np.hypot(0.3, 0.05),
            np.linalg.norm([0.4, 0, 0.1]),
            np.linalg.norm([0.1, -0.45, 0.02]),
            np.hypot(0.45, 0.05),
        ],
    )


def test_frame_count_mismatch():
    a, b = stick_motion(5, 0, 0, 0), stick_motion(6, 1, 0, 0)
    with pytest.raises(ValidationError, match="'B' has 6 frames but 'A' has 5"):
        make_scene([Character("A", a), Character("B", b)])


def test_fps_mismatch():
    a, b = stick_motion(5, 0, 0, 0), stick_motion(5, 1, 0, 0)
    b = Motion(b.skeleton, b.positions, 60.0)
    with pytest.raises(ValidationError, match="60.0 fps"):
        make_scene([Character("A", a), Character("B", b)])


def test_nan_named_by_frame_and_joint():
    a = stick_motion(5, 0, 0, 0)
    p = a.positions.copy()
    p[3, 2, 1] = np.nan
    with pytest.raises(ValidationError, match="frame 3, joint 'Head'"):
        make_scene([Character("A", Motion(a.skeleton, p, 30.0))])


def test_zero_length_bone():
    a = stick_motion(5, 0, 0, 0)
    p = a.positions.copy()
    p[:, 2] = p[:, 1]
    with pytest.raises(ValidationError, match="bone 'Head' has length 0"):
        make_scene([Character("A", Motion(a.skeleton, p, 30.0))])


def test_non_rigid_bone():
    a = stick_motion(5, 0, 0, 0)
    p = a.positions.copy()
    p[2, 5] += [0, -0.1, 0]
    with pytest.raises(ValidationError, match="bone 'Foot' changes length"):
        make_scene([Character("A", Motion(a.skeleton, p, 30.0))])
