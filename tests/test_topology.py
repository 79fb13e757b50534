"""Body parts inferred from a skeleton's topology equal cmu_mb's explicit maps on CMU skeletons,
and a run with every body-part map left empty gives the explicit config's result."""

import numpy as np
import pytest
from helpers import without_maps

from mcmr.body.topology import infer_parts
from mcmr.core.errors import ConfigError
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import complete_skeleton, load_scene, solve

EMPTY = [
    "skeleton.spine=[]", "skeleton.feet=[]",
    "skeleton.end_effectors=[]", "skeleton.knees=[]", "skeleton.elbows=[]",
    "skeleton.foot_contact.joints=[]",
]  # fmt: skip


@pytest.mark.parametrize("seq", ["high_five", "handshake", "threat"])
def test_inferred_parts_equal_the_cmu_mb_config(data_dir, seq):
    run = compose_run_config(f"data_dir={data_dir}", f"sequence={seq}")
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    empty = without_maps(compose_run_config(f"data_dir={data_dir}", f"sequence={seq}", *EMPTY))
    empty = empty.skeleton
    assert not empty.stiffness and not empty.bone_class and not empty.foot_contact.joints
    got, want = complete_skeleton(empty, scene), run.skeleton
    assert got.stiffness == dict(want.stiffness)
    assert got.bone_class == dict(want.bone_class)
    for key in ("spine", "feet", "end_effectors", "knees", "elbows"):
        assert list(getattr(got, key)) == list(getattr(want, key)), key
    assert list(got.foot_contact.joints) == list(want.foot_contact.joints)
    # a map the config names is kept as it is
    assert complete_skeleton(want, scene) is want


def test_a_run_without_body_part_maps_equals_the_explicit_one(data_dir):
    base = [f"data_dir={data_dir}", "method=mcmr", "target.scales=[2.0,1.0]",
            "sequence.stop=60", "solver.morph_steps=4"]  # fmt: skip
    explicit = compose_run_config(*base)
    inferred = without_maps(compose_run_config(*base, *EMPTY))
    assert not inferred.skeleton.stiffness and not inferred.skeleton.knees
    scene = load_scene(explicit.sequence, explicit.skeleton, explicit.data_dir)
    a, _ = solve(explicit, scene)
    b, _ = solve(inferred, scene)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_a_skeleton_too_simple_to_infer_is_an_error():
    names = ("root", "a", "b")
    with pytest.raises(ConfigError, match="cannot infer the body parts"):
        infer_parts(names, np.array([-1, 0, 0]), np.zeros((3, 3)), "character 'X'")


def test_legs_told_from_arms_when_every_limb_leaves_at_one_joint():
    # a star: root with a head, two arms and two legs all hanging from it
    names = ("root", "head", "la", "la2", "ra", "ra2", "ll", "ll2", "rl", "rl2")
    parents = np.array([-1, 0, 0, 2, 0, 4, 0, 6, 0, 8])
    pose = np.array(
        [[0, 1, 0], [0, 1.6, 0], [-0.2, 1.3, 0], [-0.5, 1.3, 0], [0.2, 1.3, 0], [0.5, 1.3, 0],
         [-0.1, 0.5, 0], [-0.1, 0.0, 0], [0.1, 0.5, 0], [0.1, 0.0, 0]], float,
    )  # fmt: skip
    p = infer_parts(names, parents, pose)
    assert p.feet == ["ll2", "rl2"] and p.hands == ["la2", "ra2"]
    # each limb is two bones from the root: the knee (elbow) is the joint between them
    assert p.knees == ["ll", "rl"] and p.elbows == ["la", "ra"]
    assert p.stiffness["root"] == "stiff" and p.stiffness["head"] == "normal"


def test_a_job_infers_a_foreign_rigs_parts_once(data_dir, tmp_path, monkeypatch):
    """The skeleton is completed once per job, not again in the solve and the metrics (three
    inferences per character before, each logged)."""
    import mcmr.experiments.pipeline as pipeline

    calls = []
    real = pipeline.infer_parts
    monkeypatch.setattr(
        pipeline, "infer_parts", lambda *a, **k: calls.append(a[-1]) or real(*a, **k)
    )
    monkeypatch.setenv("MCMR_CACHE_DIR", str(tmp_path / "cache"))
    run = compose_run_config(
        f"data_dir={data_dir}", "+variant=lab2", "sequence.stop=40", "solver.morph_steps=2"
    )
    metrics = pipeline.run_to_dir(run, tmp_path / "job")
    assert metrics["bone_err_max"] <= 1e-6
    assert sorted(calls) == ["character 'A'", "character 'B'"]
