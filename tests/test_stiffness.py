import numpy as np
import pytest

from mcmr.core.errors import ConfigError
from mcmr.model.stiffness import stiffness_weights

W = {"stiff": 10.0, "normal": 1.0, "loose": 0.1}


def test_classes_map_to_weights_and_axes():
    names = ["Hips", "Knee", "Hand", "Hips"]
    classes = {"Hips": "stiff", "Knee": "loose", "Hand": "normal"}
    S = stiffness_weights(names, classes, {**W, "loose": [0.1, 0.2, 0.3]})
    np.testing.assert_allclose(S, [[10] * 3, [0.1, 0.2, 0.3], [1] * 3, [10] * 3])


def test_disabled_is_identity():
    assert (stiffness_weights(["x"], {}, W, enabled=False) == 1).all()


def test_unmapped_joint_is_named():
    with pytest.raises(ConfigError, match="joint 'Elbow' has no stiffness class"):
        stiffness_weights(["Hips", "Elbow"], {"Hips": "stiff"}, W)


@pytest.mark.parametrize("bad", [{"stiff": -1.0}, {"stiff": [1, 2]}, {"rigid": 1.0}])
def test_bad_weights(bad):
    with pytest.raises(ConfigError, match="stiffness.weights"):
        stiffness_weights(["Hips"], {"Hips": "stiff"}, bad)
