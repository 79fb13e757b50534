import numpy as np
import pytest
from helpers import CLASSES, two_sticks

from mcmr.body.kinematics import set_bone_lengths
from mcmr.core.errors import ConfigError
from mcmr.energy.operators import relative_bone_error
from mcmr.model.methods import get_method
from mcmr.model.repeat import loop_with_reverse
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize import SolverConfig, retarget
from mcmr.optimize.windowed import blend_windows, window_ranges

W = {"stiff": 10.0, "normal": 1.0, "loose": 0.1}


def test_window_ranges_cover_with_overlap():
    r = window_ranges(100, 30, 10)
    assert r[0][0] == 0 and r[-1][1] == 100
    for (_s0, e0), (s1, e1) in zip(r, r[1:], strict=False):
        assert e0 - s1 >= 10 and e1 - s1 == 30
    assert window_ranges(20, 30, 10) == [(0, 20)]
    with pytest.raises(ConfigError, match="solver.window"):
        window_ranges(100, 10, 10)


def test_blend_of_equal_solutions_is_identity_and_weights_sum_to_one():
    x = np.random.default_rng(0).normal(size=(50, 4, 3))
    r = window_ranges(50, 20, 6)
    out, mask = blend_windows(50, r, [x[s:e] for s, e in r])
    np.testing.assert_allclose(out, x, atol=1e-12)
    counts = np.zeros(50, int)
    for s, e in r:
        counts[s:e] += 1
    assert (mask == (counts > 1)).all() and mask.any()


def test_set_bone_lengths_keeps_directions_and_roots():
    s = two_sticks(5)
    noisy = s.positions + np.random.default_rng(1).normal(scale=0.01, size=s.positions.shape)
    out = set_bone_lengths(noisy, s.bones, 1.5 * s.source_lengths, s.roots)
    assert relative_bone_error(out, s.bones, 1.5 * s.source_lengths).max() < 1e-12
    np.testing.assert_allclose(out[:, s.roots], noisy[:, s.roots])


@pytest.fixture(scope="module")
def long_scene():
    return loop_with_reverse(two_sticks(20), 90)


def test_windowed_close_to_full_and_exact_bones(long_scene):
    s = long_scene
    S = stiffness_weights(s.joint_names, CLASSES, W)
    lengths = target_lengths(s, [1.6, 1.0])
    full = retarget(s, lengths, get_method("db_ws"), S, SolverConfig(), n_neighbors=5)
    cfg = SolverConfig(window=40, window_overlap=12)
    win = retarget(s, lengths, get_method("db_ws"), S, cfg, n_neighbors=5)
    assert win.stats["windows"] == len(window_ranges(90, 40, 12))
    assert relative_bone_error(win.positions, s.bones, lengths).max() <= 1e-6
    assert np.abs(win.positions - full.positions).max() < 0.02  # metres; measured ~1e-3
    # Frames seen by one window only are exactly that window's solution: windowing is not a no-op.
    assert np.abs(win.positions - full.positions).max() > 1e-9


def test_parallel_windows_equal_sequential(long_scene):
    s = long_scene
    lengths = target_lengths(s, [1.6, 1.0])
    a = retarget(
        s, lengths, get_method("db_wos"), None, SolverConfig(window=40, n_jobs=1), n_neighbors=5
    )
    b = retarget(
        s, lengths, get_method("db_wos"), None, SolverConfig(window=40, n_jobs=2), n_neighbors=5
    )
    np.testing.assert_array_equal(a.positions, b.positions)
