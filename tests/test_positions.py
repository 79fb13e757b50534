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


HIGH_FIVE_MCMR = ("sequence=high_five", "method=mcmr", "target.scales=[2.0,1.0]")


def _solved(data_dir, *extra):
    from mcmr.experiments.compose import compose_run_config
    from mcmr.experiments.pipeline import load_scene, solve

    run = compose_run_config(f"data_dir={data_dir}", *HIGH_FIVE_MCMR, *extra)
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    return scene, solve(run, scene)[0]


@pytest.fixture(scope="module")
def bvh_result(data_dir):
    """high_five from its BVH files, mcmr at A 2.0x: what the positions files must give."""
    return _solved(data_dir)


def _same_as_bvh(data_dir, bvh_result, files: dict, atol_scene: float) -> None:
    s_bvh, r_bvh = bvh_result
    s, r = _solved(data_dir, *(f"sequence.characters.{c}.file={f}" for c, f in files.items()))
    assert s.joint_names == s_bvh.joint_names and s.n_frames == s_bvh.n_frames == 116
    np.testing.assert_allclose(s.positions, s_bvh.positions, atol=atol_scene)
    assert r.stats["converged"]
    np.testing.assert_allclose(r.positions, r_bvh.positions, atol=1e-6)


@pytest.mark.realdata
def test_a_positions_file_retargets_to_the_bvh_result(data_dir, bvh_result, tmp_path):
    """The high_five pair written as positions (every joint, the file's units, 120 fps, the
    T-pose row kept) and read with the same sequence settings: mcmr at A 2.0x gives the BVH
    run's positions to 1e-6 m."""
    files = {}
    for c, name in ((0, "20_11"), (1, "21_11")):
        files[c], _ = _positions_of(f"{data_dir}/cmu_cgspeed_mb2010/{name}.bvh",
                                    tmp_path / f"{name}.npz")  # fmt: skip
    _same_as_bvh(data_dir, bvh_result, files, 1e-9)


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
    """The high_five pair as positions files, A an .npz and B a .csv, added as sequence
    ``name`` (the documented route: ``mcmr sequence add``); returns the environment that
    finds it."""
    from helpers import mcmr

    (tmp_path / "pos").mkdir()
    _positions_of(f"{data_dir}/cmu_cgspeed_mb2010/20_11.bvh", tmp_path / "pos" / "20_11.npz")
    _csv_of(f"{data_dir}/cmu_cgspeed_mb2010/21_11.bvh", tmp_path / "pos" / "21_11.csv")
    env = {"MCMR_DATA_DIR": str(tmp_path), "MCMR_CONF_DIR": str(tmp_path / "conf")}
    r = mcmr("sequence", "add", name, "pos/20_11.npz", "pos/21_11.csv", "--unit", "0.056444",
             "--fps", "60", "--drop-first-frame", env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return env


@pytest.mark.realdata
def test_sequence_add_and_run_take_positions_files(data_dir, tmp_path):
    """The documented route for a positions capture: ``mcmr sequence add`` then ``mcmr run``
    (.npz and .csv: every registered reader's suffix); an unknown suffix is refused naming the
    ones it knows."""
    import json

    from helpers import mcmr

    env = _added_pair(data_dir, tmp_path, "pos_pair")
    out = tmp_path / "run"
    r = mcmr("run", "sequence=pos_pair", "method=mcmr", "sequence.stop=40", f"hydra.run.dir={out}",
             env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_frames"] == 20 and m["converged"] and m["bone_err_max"] < 1e-6
    r = mcmr("sequence", "add", "other", "a.fbx", env=env)
    assert r.returncode != 0 and "a.fbx: not a motion file (.amc, .bvh, .csv, .npz)" in r.stderr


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


# ---------------------------------------------------------------- CSV
def _csv_of(bvh_path, out, shuffle: bool = True):
    """The BVH's every joint as a positions CSV (file units, time_s at the file's rate), its
    rows after frame 0 shuffled (any order is allowed; frame 0 gives the joint order)."""
    import pandas as pd

    data = read_motion_data(bvh_path)
    rot, trans = data.local_transforms(0, data.n_frames, 1.0)
    pos, _ = forward_kinematics(data.parents, rot, trans)
    n, J, _ = pos.shape
    names = np.asarray(data.names)
    df = pd.DataFrame({
        "frame": np.repeat(np.arange(n), J),
        "time_s": np.repeat(np.arange(n) / data.fps, J),
        "joint": np.tile(names, n),
        "parent": np.tile(np.where(data.parents >= 0, names[np.maximum(data.parents, 0)], ""), n),
        "x": pos[..., 0].ravel(), "y": pos[..., 1].ravel(), "z": pos[..., 2].ravel(),
        "end_site": np.tile(np.asarray(data.is_end_site, dtype=int), n),
    })  # fmt: skip
    if shuffle:
        rest = np.random.default_rng(1).permutation(np.arange(J, n * J))
        df = df.iloc[np.r_[np.arange(J), rest]]
    df.to_csv(out, index=False, float_format="%.12g")
    return out


@pytest.mark.realdata
def test_a_positions_csv_retargets_to_the_bvh_result(data_dir, bvh_result, tmp_path):
    """The high_five pair as CSV (rows shuffled, the rate from time_s): the same scene as the
    BVH files and mcmr at A 2.0x gives the BVH run's positions to 1e-6 m."""
    files = {c: _csv_of(f"{data_dir}/cmu_cgspeed_mb2010/{name}.bvh", tmp_path / f"{name}.csv")
             for c, name in ((0, "20_11"), (1, "21_11"))}  # fmt: skip
    _same_as_bvh(data_dir, bvh_result, files, 1e-8)


def _csv(tmp_path, text: str):
    p = tmp_path / "p.csv"
    p.write_text(text)
    return p


GOOD_CSV = """frame,time_s,joint,parent,x,y,z
0,0.0,Hips,,0,1,0
0,0.0,Knee,Hips,0,0.5,0
0,0.0,Foot,Knee,0,0,0.1
1,0.5,Hips,,0,1.1,0
1,0.5,Knee,Hips,0,0.6,0
1,0.5,Foot,Knee,0,0.1,0.1
"""


def test_a_positions_csv_is_read_with_its_tree_and_rate(tmp_path):
    from mcmr.io.positions import read_positions_csv

    # Children listed before their parents, rows out of order: parents first after reading.
    text = GOOD_CSV.splitlines()
    body = [text[3], text[2], text[1], text[6], text[4], text[5]]
    d = read_positions_csv(_csv(tmp_path, "\n".join([text[0], *body]) + "\n"), Limits(), True,
                           None)  # fmt: skip
    assert d.names == ("Hips", "Knee", "Foot") and list(d.parents) == [-1, 0, 1]
    assert d.fps == pytest.approx(2.0) and d.n_frames == 2
    np.testing.assert_allclose(d.positions[1, 2], [0, 0.1, 0.1])
    np.testing.assert_allclose(d.offsets[2], [0, -0.5, 0.1])
    # source_fps wins over time_s (as over a BVH header); without either, a clear error.
    assert read_positions_csv(_csv(tmp_path, GOOD_CSV), Limits(), True, 30.0).fps == 30.0
    no_time = "\n".join(",".join(r.split(",")[:1] + r.split(",")[2:]) for r in GOOD_CSV.split("\n"))
    with pytest.raises(FileFormatError, match=r"p.csv: no time_s column and no source_fps"):
        read_positions_csv(_csv(tmp_path, no_time), Limits(), True, None)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("0,0.5,0\n", "0,zero,0\n", 1),
         r"p.csv: line 3: y 'zero' is not a finite number .*frame '0', joint 'Knee'"),
        (lambda t: t.replace(",Knee,Hips,", ",Knee,Foot,", 1),
         r"line 6: joint 'Knee' has parent 'Hips', but 'Foot' on line 3"),
        (lambda t: t.replace("1,0.5,Foot,Knee", "1,0.5,Foot,Ankle"),
         r"line 7: joint 'Foot' has parent 'Ankle', but 'Knee' on line 4"),
        (lambda t: t.replace("Knee,Hips", "Knee,Shin"),
         r"line 3: parent 'Shin' of joint 'Knee' is not a joint of the file"),
        (lambda t: t + "1,0.5,Knee,Hips,0,0.6,0\n",
         r"line 8: frame 1, joint 'Knee' again \(first on line 6\)"),
        (lambda t: t.replace("1,0.5,Foot,Knee,0,0.1,0.1\n", ""),
         r"frame 1 has no row for joint 'Foot'"),
        (lambda t: t.replace(",Hips,,", ",Hips,Foot,"),
         r"joint 'Hips' is on a cycle of parents"),
        (lambda t: t.replace("time_s,", "tim,"),
         r"no 'time_s' column|no time_s column"),
        (lambda t: t.replace("joint,", "name,"),
         r"no 'joint' column \(a positions CSV has frame, joint, parent, x, y, z"),
        (lambda t: t.replace("1,0.5,", "1,0.7,").replace("0,0.0,Foot", "0,0.0,Foot"),
         None),  # a rate of 1/0.7 s: fine
        (lambda t: t.replace("1,0.5,", "1.5,0.5,"), r"line 5: frame '1.5' is not a whole"),
        (lambda t: "frame,character,joint,parent,x,y,z\n0,A,Hips,,0,1,0\n0,B,Hips,,1,1,0\n",
         r"holds several characters \('A', 'B'\): give one file per character"),
        (lambda t: t.replace("1,0.5,", "1,0.0,"), r"time_s does not increase"),
        (lambda t: t.replace("x,y,z", "x,y,X"), r"column 'x' appears more than once"),
        (lambda t: t.replace("1,0.5,Knee", "1,0.6,Knee"),
         r"line 6: time_s of frame 1 differs from its other rows"),
        (lambda t: t.split("1,0.5,Hips")[0], r"one frame: time_s cannot give the frame rate"),
        (lambda t: t.replace('0,0.0,Foot,Knee,0,0,0.1', '0,0.0,"Foot\nX",Knee,0,0,0.1'),
         r"row 3 has a quoted field with a line break"),
    ],
)  # fmt: skip
def test_bad_positions_csvs_are_refused_naming_the_line(tmp_path, edit, message):
    from mcmr.io.positions import read_positions_csv

    p = _csv(tmp_path, edit(GOOD_CSV))
    if message is None:
        assert read_positions_csv(p, Limits(), True, None).fps == pytest.approx(1 / 0.7)
        return
    with pytest.raises(FileFormatError, match=message):
        read_positions_csv(p, Limits(), True, None)


def test_csv_text_is_tolerated_as_the_other_readers_tolerate_it(tmp_path):
    """Spaces around fields, a trailing comma, a UTF-8 BOM, Latin-1 names, CRLF: read; the
    rate from time_s is the whole span's (rounded times do not make 120 fps 120.0000048)."""
    from mcmr.io.positions import read_positions_csv

    rows = ["frame , time_s, joint, parent, x, y, z, end_site"]
    for f in range(5):
        t = f"{f / 120:.9f}"
        rows += [f"{f}, {t}, Hüfte , ,0,1,0,0,", f"{f},{t},Knie,Hüfte ,0,0.5,0, 0,",
                 f"{f},{t},Fuß,Knie,0,0,0.1,1,"]  # fmt: skip
    p = tmp_path / "p.csv"
    p.write_bytes(("\r\n".join(rows) + "\r\n").encode("latin-1"))
    d = read_positions_csv(p, Limits(), True, None)
    assert d.names == ("Hüfte", "Knie", "Fuß") and list(d.parents) == [-1, 0, 1]
    assert d.fps == 120.0 and list(d.is_end_site) == [False, False, True]
    p.write_bytes(b"\xef\xbb\xbf" + ("\n".join(rows) + "\n").encode("utf-8"))
    assert read_positions_csv(p, Limits(), True, None).names == ("Hüfte", "Knie", "Fuß")


def test_csv_errors_quote_nothing_from_a_file_outside_the_data_directory(tmp_path):
    from mcmr.io.positions import read_positions_csv

    p = _csv(tmp_path, GOOD_CSV.replace("0,0.5,0\n", "0,secret-diary,0\n", 1))
    with pytest.raises(FileFormatError) as e:
        read_positions_csv(p, Limits(), False, None)
    assert "line 3: y (not shown" in str(e.value) and "secret" not in str(e.value)
    p = _csv(tmp_path, GOOD_CSV.replace("joint,", "my secret diary,"))
    with pytest.raises(FileFormatError) as e:
        read_positions_csv(p, Limits(), False, None)
    assert "no 'joint' column" in str(e.value) and "secret" not in str(e.value)


def test_a_one_character_export_csv_reads_back_as_positions(tmp_path):
    """``positions.csv`` of ``mcmr export`` holds a character's rows in the input format
    (metres): one character's rows read back as its joint tree and positions."""
    from mcmr.io.export import write_positions_csv
    from mcmr.io.positions import read_positions_csv

    rng = np.random.default_rng(3)
    pos = rng.normal(size=(4, 3, 3))
    write_positions_csv(tmp_path / "p.csv", pos, ["Hips", "Knee", "Foot"], [0, 0, 0], ["A"], 25.0,
                        [-1, 0, 1])  # fmt: skip
    d = read_positions_csv(tmp_path / "p.csv", Limits(), True, None)
    assert d.names == ("Hips", "Knee", "Foot") and list(d.parents) == [-1, 0, 1]
    assert d.fps == pytest.approx(25.0)
    np.testing.assert_allclose(d.positions, pos, atol=1e-8)
