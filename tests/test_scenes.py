import numpy as np
import pytest
from helpers import two_sticks

from mcmr.core.errors import ConfigError
from mcmr.model.repeat import loop_with_reverse, ping_pong_indices, side_by_side


def test_ping_pong_is_continuous():
    idx = ping_pong_indices(4, 12)
    assert list(idx) == [0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1]
    assert (np.abs(np.diff(idx)) == 1).all()


def test_loop_keeps_bones_and_length():
    s = two_sticks(5)
    long = loop_with_reverse(s, 23)
    assert long.n_frames == 23
    np.testing.assert_allclose(long.source_lengths, s.source_lengths)
    np.testing.assert_allclose(long.positions[8], s.positions[0])  # period 2n-2 = 8


def test_side_by_side_characters():
    s = two_sticks(4)
    many = side_by_side(s, 4, spacing=3.0)
    assert many.n_characters == 8 and many.n_joints == 48
    assert [c.name for c in many.characters][:3] == ["A0", "B0", "A1"]
    shift = many.positions[:, 12:24] - s.positions
    np.testing.assert_allclose(shift, np.broadcast_to([3.0, 0, 0], shift.shape), atol=1e-12)


def test_bad_sizes():
    with pytest.raises(ConfigError):
        loop_with_reverse(two_sticks(4), 0)
    with pytest.raises(ConfigError):
        side_by_side(two_sticks(4), 0)
