"""Bad input through the ``mcmr run`` command: our own error naming the file and line, frame,
joint or config key; a non-zero exit; no output that looks complete."""

import json
import re
import shutil

import pytest
from helpers import mcmr

SUB = "cmu_cgspeed_mb2010"
FILES = ("20_11.bvh", "21_11.bvh")


@pytest.fixture()
def bad_data(data_dir, tmp_path):
    """A private copy of the high-five pair; tests mutate 20_11.bvh (character A)."""
    d = tmp_path / "data" / SUB
    d.mkdir(parents=True)
    for f in FILES:
        shutil.copy(data_dir / SUB / f, d / f)
    return tmp_path / "data"


def _mutate(root, fn):
    p = root / SUB / "20_11.bvh"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(fn(lines)) + "\n")


def _motion_start(lines):
    return next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")


def _run(data, out, *overrides):
    return mcmr(
        "run", "sequence.stop=30", *overrides, f"hydra.run.dir={out}",
        env={"MCMR_DATA_DIR": str(data)},
    )  # fmt: skip


def _assert_clean_failure(r, out, *needles):
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert re.search(n, r.stderr), (n, r.stderr)
    assert not (out / "metrics.json").exists() and not (out / "retargeted.npz").exists()
    if (out / "status.json").exists():
        assert json.loads((out / "status.json").read_text())["status"] == "failed"


def _bad_channels(lines):
    i = next(i for i, ln in enumerate(lines) if "CHANNELS 3" in ln)
    lines[i] = lines[i].replace("CHANNELS 3", "CHANNELS 4")
    return lines


def _short_frame(lines):
    k = _motion_start(lines) + 3 + 5  # frame 5 (row 0 is the T-pose)
    lines[k] = " ".join(lines[k].split()[:-1])
    return lines


def _token(word):
    """Replace one value of frame 2 with ``word``."""

    def mutate(lines):
        k = _motion_start(lines) + 3 + 2
        toks = lines[k].split()
        toks[7] = word
        lines[k] = " ".join(toks)
        return lines

    return mutate


def _no_motion(lines):
    return lines[: _motion_start(lines)]


def _truncated(lines):
    return lines[:40]


def _fewer_frames(lines):
    m = _motion_start(lines)
    lines[m + 1] = "Frames: 100"
    return lines[: m + 3 + 100]


def _other_rate(lines):
    m = _motion_start(lines)
    lines[m + 2] = "Frame Time: 0.01"
    return lines


@pytest.mark.parametrize(
    "mutate, needles",
    [
        (_bad_channels, [r"20_11\.bvh:\d+:", "channel"]),
        (_short_frame, [r"20_11\.bvh:\d+:", "frame 5 has 95 values"]),
        (_token("abc"), [r"20_11\.bvh:\d+:", "non-numeric"]),
        (_token("nan"), [r"20_11\.bvh:\d+:", "non-finite"]),
        (_no_motion, [r"20_11\.bvh", "MOTION"]),
        (_truncated, [r"20_11\.bvh", "end of file"]),
    ],
    ids=["channel-count", "short-frame", "non-numeric", "nan", "no-motion", "truncated"],
)
def test_malformed_bvh(bad_data, tmp_path, mutate, needles):
    _mutate(bad_data, mutate)
    out = tmp_path / "out"
    _assert_clean_failure(_run(bad_data, out), out, "BvhError|error", *needles)


def test_unknown_file(bad_data, tmp_path):
    (bad_data / SUB / "20_11.bvh").unlink()
    out = tmp_path / "out"
    _assert_clean_failure(_run(bad_data, out), out, r"20_11\.bvh", "mcmr data fetch")


def test_characters_with_different_frame_counts(bad_data, tmp_path):
    _mutate(bad_data, _fewer_frames)
    out = tmp_path / "out"
    r = _run(bad_data, out, "sequence.stop=null")
    _assert_clean_failure(r, out, "20_11.bvh", "21_11.bvh", "frame", "'A'|'B'")


def test_characters_with_different_frame_rates(bad_data, tmp_path):
    _mutate(bad_data, _other_rate)
    out = tmp_path / "out"
    r = _run(bad_data, out, "sequence.fps=null")
    _assert_clean_failure(r, out, "20_11.bvh", "fps|frame rate")


def test_zero_length_bone(bad_data, tmp_path):
    out = tmp_path / "out"
    # Without merging, CMU's zero-offset joints (LHipJoint, ...) are zero-length bones.
    r = _run(bad_data, out, "skeleton.merge_coincident=false")
    _assert_clean_failure(r, out, "zero|length", "LHipJoint|RHipJoint|LowerBack|Neck|Shoulder")


def test_joint_missing_from_stiffness_map(bad_data, tmp_path):
    out = tmp_path / "out"
    r = _run(bad_data, out, "method=db_ws", "~skeleton.stiffness.LeftLeg")
    _assert_clean_failure(r, out, "LeftLeg", "stiffness")


@pytest.mark.parametrize(
    "override, needle",
    [
        ("target.scales=[-2.0,1.0]", r"target\.scales\[0\]"),
        ("target.scales=[0,1.0]", r"target\.scales\[0\]"),
        ("mesh.n_neighbors=0", r"mesh\.n_neighbors"),
        ("mesh.n_neighbors=40", r"mesh\.n_neighbors"),
        ("solver.morph_steps=0", r"solver\.morph_steps"),
        ("solver.w_acc=-0.2", r"solver\.w_acc"),
        ("solver.pin_weight=-1", r"solver\.pin_weight"),
        ("stiffness.weights.loose=-0.1", "loose"),
        ("method=teleport", "method=teleport: no such config"),
        ("sequence=atlantis", "sequence=atlantis: no such config"),
        ("solver.tol=abc", r"solver\.tol"),
    ],
)
def test_nonsense_config_values(bad_data, tmp_path, override, needle):
    out = tmp_path / "out"
    method = [] if override.startswith("method=") else ["method=db_ws"]
    _assert_clean_failure(_run(bad_data, out, *method, override), out, needle)


def test_non_converging_solve_is_reported(bad_data, tmp_path):
    out = tmp_path / "out"
    r = _run(bad_data, out, "method=srp_wos", "target.scales=[2.0,1.0]", "solver.max_iter=1")
    _assert_clean_failure(r, out, "did not converge", "ConvergenceError|converge")
    st = json.loads((out / "status.json").read_text())
    assert st["error_type"] == "ConvergenceError" and st["stats"]["converged"] is False
    assert st["stats"]["bone_err_max"] > 1e-6


@pytest.mark.parametrize(
    "overrides, needles",
    [
        # an empty skeleton.foot_contact.joints is inferred from the topology (test_topology)
        (["skeleton.foot_contact.joints=[LeftHeel]"], ["no joint 'LeftHeel'"]),
        (["skeleton.foot_contact.height_off=0.01"], [r"skeleton\.foot_contact\.height_off"]),
        (["skeleton.foot_contact.speed_on=-1"], [r"skeleton\.foot_contact\.speed_on"]),
        (["method.slide_weight=-1"], [r"method\.slide_weight"]),
        (["method.laplacian=bigger"], [r"method\.laplacian must be one of"]),
        (["~skeleton.bone_class.LeftLeg"], ["bone 'LeftLeg' has no capsule class"]),
        (["solver.kkt_tol=0"], [r"solver\.kkt_tol"]),
        (["solver.max_iter=1"], ["did not converge", "worst bone '", "at frame"]),
    ],
)
def test_mcmr_method_bad_input(bad_data, tmp_path, overrides, needles):
    out = tmp_path / "out"
    r = _run(bad_data, out, "method=mcmr", "target.scales=[2.0,1.0]", *overrides)
    _assert_clean_failure(r, out, *needles)
