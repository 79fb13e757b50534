"""Positions-only input (mcmr.io.positions): joint positions with the joint tree, read through
the same boundary as a BVH, and refused with the file, key, frame and joint named."""

from __future__ import annotations

import numpy as np
import pytest

from mcmr.body.kinematics import forward_kinematics
from mcmr.core.errors import FileFormatError
from mcmr.core.limits import Limits
from mcmr.io.motion_file import read_motion_data
from mcmr.io.positions import read_positions, write_positions


def _positions_of(bvh_path, out):
    """A positions file with every joint of a BVH (end sites too), in file units."""
    data = read_motion_data(bvh_path)
    rot, trans = data.local_transforms(0, data.n_frames, 1.0)
    pos, _ = forward_kinematics(data.parents, rot, trans)
    return write_positions(out, pos, data.names, data.parents, data.fps, data.is_end_site), pos


@pytest.mark.realdata
def test_a_positions_file_retargets_to_the_bvh_result(data_dir, tmp_path):
    """The high_five pair written as positions (every joint, the file's units, 120 fps, the
    T-pose row kept) and read with the same sequence settings: mcmr at A 2.0x gives the BVH
    run's positions to 1e-6 m."""
    from mcmr.experiments.compose import compose_run_config
    from mcmr.experiments.pipeline import load_scene, solve

    files = {}
    for c, name in ((0, "20_11"), (1, "21_11")):
        files[c], _ = _positions_of(f"{data_dir}/cmu_cgspeed_mb2010/{name}.bvh",
                                    tmp_path / f"{name}.npz")  # fmt: skip
    args = (f"data_dir={data_dir}", "sequence=high_five", "method=mcmr", "target.scales=[2.0,1.0]")
    out = {}
    for kind, extra in (("bvh", ()), ("npz", tuple(
            f"sequence.characters.{c}.file={f}" for c, f in files.items()))):  # fmt: skip
        run = compose_run_config(*args, *extra)
        scene = load_scene(run.sequence, run.skeleton, run.data_dir)
        out[kind] = (scene, solve(run, scene)[0])
    (s_bvh, r_bvh), (s_npz, r_npz) = out["bvh"], out["npz"]
    assert s_npz.joint_names == s_bvh.joint_names and s_npz.n_frames == s_bvh.n_frames == 116
    np.testing.assert_allclose(s_npz.positions, s_bvh.positions, atol=1e-9)
    assert r_npz.stats["converged"]
    np.testing.assert_allclose(r_npz.positions, r_bvh.positions, atol=1e-6)


def _write(tmp_path, **over):
    rng = np.random.default_rng(0)
    arrays = {
        "positions": rng.normal(size=(5, 3, 3)),
        "joint_names": np.array(["Hips", "Knee", "Foot"]),
        "parents": np.array([-1, 0, 1]),
        "fps": np.float64(30.0),
    }
    arrays.update(over)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    p = tmp_path / "p.npz"
    np.savez(p, **arrays)
    return p


def _read(p):
    return read_positions(p, Limits(), True, None)


def test_positions_come_back_through_forward_kinematics(tmp_path):
    p = _write(tmp_path)
    data = _read(p)
    rot, trans = data.local_transforms(1, 4, 2.0)
    pos, _ = forward_kinematics(data.parents, rot, trans)
    np.testing.assert_allclose(pos, 2.0 * np.load(p)["positions"][1:4], atol=1e-12)
    assert data.fps == 30.0 and data.n_frames == 5 and not data.has_rotations


@pytest.mark.parametrize(
    "over, message",
    [
        ({"fps": None}, r"p.npz: no 'fps' array \(a positions file holds positions, joint_names"),
        (
            {"positions": np.zeros((5, 3))},
            r"positions must be \(n_frames, joints, 3\), got \(5, 3\)",
        ),
        ({"parents": np.array([-1, 2, 1])}, r"parents\[1\] \(joint 'Knee'\) is 2: a parent must"),
        ({"joint_names": np.array(["Hips", "Knee", "Hips"])}, r"joint name 'Hips' repeated"),
        ({"joint_names": np.array(["a", "b"])}, r"joint_names must be 3 strings"),
        ({"fps": np.float64(-1)}, r"fps must be one number > 0"),
        ({"end_site": np.array([False, True, True])}, r"end_site: joint 'Knee' has children"),
        (
            {"joint_names": np.array(["Hips", 1, None], dtype=object)},
            r"cannot be read without pickle",
        ),
    ],
)
def test_bad_positions_files_are_refused_naming_what(tmp_path, over, message):
    with pytest.raises(FileFormatError, match=message):
        _read(_write(tmp_path, **over))


def test_a_nan_is_refused_naming_its_frame_and_joint(tmp_path):
    pos = np.zeros((5, 3, 3))
    pos[3, 2, 1] = np.nan
    with pytest.raises(FileFormatError, match=r"positions at frame 3, joint 'Foot' are not fin"):
        _read(_write(tmp_path, positions=pos))


def test_not_an_npz_is_refused(tmp_path):
    p = tmp_path / "x.npz"
    p.write_text("hello")
    with pytest.raises(FileFormatError, match=r"x.npz: not a numpy .npz archive"):
        _read(p)


def _added_pair(data_dir, tmp_path, name):
    """The high_five pair as positions files, added as sequence ``name`` (the documented route:
    ``mcmr sequence add``); returns the environment that finds it."""
    from helpers import mcmr

    (tmp_path / "pos").mkdir()
    for f in ("20_11", "21_11"):
        _positions_of(f"{data_dir}/cmu_cgspeed_mb2010/{f}.bvh", tmp_path / "pos" / f"{f}.npz")
    env = {"MCMR_DATA_DIR": str(tmp_path), "MCMR_CONF_DIR": str(tmp_path / "conf")}
    r = mcmr("sequence", "add", name, "pos/20_11.npz", "pos/21_11.npz", "--unit", "0.056444",
             "--fps", "60", "--drop-first-frame", env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return env


@pytest.mark.realdata
def test_sequence_add_and_run_take_positions_files(data_dir, tmp_path):
    """The documented route for a positions capture: ``mcmr sequence add`` then ``mcmr run``."""
    import json

    from helpers import mcmr

    env = _added_pair(data_dir, tmp_path, "pos_pair")
    out = tmp_path / "run"
    r = mcmr("run", "sequence=pos_pair", "method=mcmr", "sequence.stop=40", f"hydra.run.dir={out}",
             env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_frames"] == 20 and m["converged"] and m["bone_err_max"] < 1e-6


@pytest.mark.realdata
def test_the_bvh_export_of_a_positions_run_says_it_chose_the_twist(data_dir, tmp_path):
    """A positions source has no twist about its bones: the export takes the minimal rotation,
    says so, and the written BVH's forward kinematics is the retargeted motion."""
    from helpers import mcmr

    env = _added_pair(data_dir, tmp_path, "pp")
    out = tmp_path / "run"
    r = mcmr("run", "sequence=pp", "method=mcmr", "target.scales=[2.0,1.0]", "sequence.stop=60",
             f"hydra.run.dir={out}", env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = mcmr("export", str(out), env=env)
    assert r.returncode == 0, r.stderr
    assert "holds joint positions only" in r.stderr and "minimal rotation" in r.stderr
    z = np.load(out / "retargeted.npz")
    names = [str(n) for n in z["joint_names"]]
    for c, who in enumerate(str(v) for v in z["character_names"]):
        d = read_motion_data(out / "export" / f"{who}.bvh")
        rot, trans = d.local_transforms(0, d.n_frames, 0.01)
        pos, _ = forward_kinematics(d.parents, rot, trans)
        for j in np.flatnonzero(z["character"] == c):
            k = d.names.index(names[j])
            np.testing.assert_allclose(pos[:, k], z["positions"][:, j], atol=1e-6)


def test_a_corrupt_member_is_refused_naming_the_file(tmp_path):
    import zipfile

    p = tmp_path / "bad.npz"
    with zipfile.ZipFile(p, "w") as zf:
        for k in ("positions", "joint_names", "parents", "fps"):
            zf.writestr(f"{k}.npy", b"not an npy file")
    with pytest.raises(FileFormatError, match=r"bad.npz: cannot be read as a numpy .npz arch"):
        _read(p)


def test_a_small_file_that_would_expand_past_the_limits_is_refused_before_reading(tmp_path):
    """70 KB compressed, 72 MB once read: refused from its header (limits.memory_gb)."""
    import tracemalloc

    p = tmp_path / "bomb.npz"
    np.savez_compressed(p, positions=np.zeros((1_000_000, 3, 3)),
                        joint_names=np.array(["a", "b", "c"]), parents=np.array([-1, 0, 1]),
                        fps=np.float64(30))  # fmt: skip
    assert p.stat().st_size < 200_000
    tracemalloc.start()
    with pytest.raises(FileFormatError, match=r"1000000 frames x 3 joints need about"):
        read_positions(p, Limits(memory_gb=0.05), True, None)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 5_000_000


def test_byte_string_names_are_read_as_text(tmp_path):
    data = _read(_write(tmp_path, joint_names=np.array([b"Hips", b"Knee", b"Foot"])))
    assert data.names == ("Hips", "Knee", "Foot")
