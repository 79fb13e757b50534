"""BVH and CSV export, and animations, of real jobs."""

import numpy as np
import pandas as pd
import pytest
from helpers import mcmr
from scipy.spatial.transform import Rotation

from mcmr.body.kinematics import forward_kinematics, min_rotation
from mcmr.io.bvh import local_transforms, read_bvh
from mcmr.io.export import export_nodes
from mcmr.present.export import character_sources, export_run, load_run


def _job(data_dir, out, *overrides):
    r = mcmr("run", *overrides, f"hydra.run.dir={out}", env={"MCMR_DATA_DIR": str(data_dir)})
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def giant(data_dir, tmp_path_factory):
    """high_five, DB-WS, A at 2.0x (all 116 frames), exported through the command."""
    out = _job(data_dir, tmp_path_factory.mktemp("giant") / "job", "method=db_ws",
               "target.scales=[2.0,1.0]")  # fmt: skip
    r = mcmr("export", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _kept(z, c):
    return [str(n) for n in z["joint_names"][z["character"] == c]], z["positions"][
        :, z["character"] == c
    ]


@pytest.mark.parametrize("c, name", [(0, "A"), (1, "B")])
def test_bvh_read_back_by_our_reader_gives_solver_positions(giant, c, name):
    z = np.load(giant / "retargeted.npz")
    d = read_bvh(giant / "export" / f"{name}.bvh")
    assert d.n_frames == 116 and d.fps == pytest.approx(60.0)
    rot, tr = local_transforms(d, 0.01)  # written in centimetres
    pos, _ = forward_kinematics(d.parents, rot, tr)
    names, want = _kept(z, c)
    idx = [list(d.names).index(n) for n in names]
    assert np.abs(pos[:, idx] - want).max() <= 1e-6


@pytest.mark.parametrize("c, name", [(0, "A"), (1, "B")])
def test_bvh_read_back_by_pybvh_gives_solver_positions(giant, c, name):
    pybvh = pytest.importorskip("pybvh")
    b = pybvh.read_bvh_file(giant / "export" / f"{name}.bvh")
    nodes = [n.name for n in b.nodes]
    z = np.load(giant / "retargeted.npz")
    names, want = _kept(z, c)
    idx = [nodes.index("EndSite" + n[:-4] if n.endswith("_End") else n) for n in names]
    assert np.abs(b.node_positions()[:, idx] * 0.01 - want).max() <= 1e-6


def test_bvh_hierarchy_keeps_cmu_branch_joints_and_scales_bones(giant):
    d = read_bvh(giant / "export" / "A.bvh")
    names = list(d.names)
    for j in ("LHipJoint", "RHipJoint", "LowerBack", "LeftShoulder", "RightShoulder"):
        assert j in names  # the file's own zero-offset joints carry the branch rotations
    src = read_bvh(giant / "export" / "B.bvh")
    leg = names.index("LeftLeg")
    a_len = np.linalg.norm(d.offsets[leg])
    b_len = np.linalg.norm(src.offsets[list(src.names).index("LeftLeg")])
    assert a_len / b_len == pytest.approx(2.0 * _thigh_ratio(giant), rel=1e-6)


def _thigh_ratio(job):
    run, z = load_run(job)
    srcs = character_sources(run, z)
    la = np.linalg.norm(srcs[0].motion.skeleton.offsets[srcs[0].motion.skeleton.index("LeftLeg")])
    lb = np.linalg.norm(srcs[1].motion.skeleton.offsets[srcs[1].motion.skeleton.index("LeftLeg")])
    return la / lb


def test_csv_export(giant):
    df = pd.read_csv(giant / "export" / "positions.csv")
    z = np.load(giant / "retargeted.npz")
    n, m, _ = z["positions"].shape
    assert list(df.columns) == ["frame", "time_s", "character", "joint", "parent", "x", "y", "z"]
    assert len(df) == n * m and set(df.character) == {"A", "B"}
    row = df[(df.frame == 10) & (df.character == "A") & (df.joint == "RightHand")]
    j = [i for i, nm in enumerate(z["joint_names"]) if nm == "RightHand"][0]
    assert row[["x", "y", "z"]].to_numpy()[0] == pytest.approx(z["positions"][10, j], abs=1e-8)
    assert row["time_s"].item() == pytest.approx(10 / 60)
    assert row["parent"].item() == "RightForeArm"
    hips = df[(df.frame == 0) & (df.joint == "Hips")]
    assert len(hips) == 2 and hips["parent"].isna().all()  # the two roots: empty


def test_unchanged_motion_exports_the_source_rotations(data_dir, tmp_path):
    """Identity retarget: the exported rotations are the source's (its twist is kept)."""
    out = _job(data_dir, tmp_path / "id", "method=srp_wos", "solver=reference",
               "solver.acceleration=relative", "sequence.stop=40")  # fmt: skip
    run, z = load_run(out)
    src = character_sources(run, z)[0]
    pos = z["positions"][:, z["character"] == 0]
    assert np.abs(pos - src.motion.positions).max() <= 1e-6
    nodes = export_nodes(pos, src)
    for j, name in enumerate(src.motion.skeleton.names):
        nd = next(n for n in nodes if n.name == name)
        if nd.glob is None:  # end site
            continue
        kids = np.flatnonzero(src.motion.skeleton.parents == j)
        if len(kids) != 1:
            continue
        rel = Rotation.from_matrix(np.swapaxes(src.bone_frames[:, kids[0]], 1, 2) @ nd.glob)
        assert rel.magnitude().max() < 1e-5, name  # same rotation, twist included


def test_min_rotation_maps_directions_and_handles_opposites():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(50, 3))
    b = rng.normal(size=(50, 3))
    b[0] = -a[0]
    R = min_rotation(a, b)
    got = np.einsum("nij,nj->ni", R, a / np.linalg.norm(a, axis=1, keepdims=True))
    assert got == pytest.approx(b / np.linalg.norm(b, axis=1, keepdims=True), abs=1e-12)
    axis = Rotation.from_matrix(R[1:]).as_rotvec()
    assert np.abs(np.einsum("ni,ni->n", axis, a[1:])).max() < 1e-9  # no twist added


def test_export_of_a_non_job_directory_fails_cleanly(tmp_path):
    r = mcmr("export", str(tmp_path))
    assert r.returncode == 1 and "not a finished job directory" in r.stderr
    assert "Traceback" not in r.stderr


def test_export_rejects_changed_source(giant, data_dir, tmp_path):
    import shutil

    d = tmp_path / "data" / "cmu_cgspeed_mb2010"
    d.mkdir(parents=True)
    for f in ("20_11.bvh", "21_11.bvh"):
        shutil.copy(data_dir / "cmu_cgspeed_mb2010" / f, d / f)
    text = (d / "20_11.bvh").read_text().replace("OFFSET", "OFFSET ", 1)
    lines = text.splitlines()
    k = lines.index("MOTION") + 4
    lines[k] = " ".join(str(float(v) + 5.0) for v in lines[k].split())
    (d / "20_11.bvh").write_text("\n".join(lines) + "\n")
    with pytest.raises(Exception, match="no longer gives the job's source motion"):
        export_run(giant, tmp_path / "x", data_dir=str(tmp_path / "data"))


def _extent(img, rgb, tol=40):
    """Vertical pixel extent of the pixels close to colour ``rgb``."""
    a = np.asarray(img.convert("RGB")).astype(int)
    rows = np.flatnonzero((np.abs(a - rgb).sum(axis=2) < tol).any(axis=1))
    return rows.max() - rows.min() if len(rows) else 0


GREEN, BLUE = (44, 160, 44), (31, 119, 180)  # characters A and B


def _panels(gif, k):
    """Frame ``k`` of a source | result GIF: the two panels, legend strip cut off."""
    gif.seek(k)
    w, h = gif.size
    frame = gif.convert("RGB")
    return frame.crop((0, 0, w // 2, h - 30)), frame.crop((w // 2, 0, w, h - 30))


def _height(pos, character, c):
    """Vertical extent (m) of character ``c`` in one frame of positions."""
    y = pos[character == c, 1]
    return y.max() - y.min()


def test_animate_one_run_gif_and_mp4(giant, tmp_path):
    """The panels are drawn to scale: the ratio of A's to B's drawn height is the ratio of
    their heights in the source and in the job's positions (lines 2 px wide on ~100-150 px)."""
    from PIL import Image

    r = mcmr("animate", str(giant), "--out", str(tmp_path / "anim"), "--step", "4")
    assert r.returncode == 0, r.stderr
    gif = Image.open(tmp_path / "anim.gif")
    assert gif.n_frames == 29  # ceil(116 / 4)
    assert gif.size[0] > gif.size[1]  # source | result side by side
    z = np.load(giant / "retargeted.npz")
    for k in (0, 16):  # frames 0 and 64 (the high five)
        src, res = _panels(gif, k)
        for img, pos in ((src, z["source"][4 * k]), (res, z["positions"][4 * k])):
            want = _height(pos, z["character"], 0) / _height(pos, z["character"], 1)
            assert _extent(img, GREEN) / _extent(img, BLUE) == pytest.approx(want, rel=0.03)
    # DB-WS draws its 2.0x giant only 1.5x as tall as B at frame 0 (the source: 0.98x): it
    # squats, knees flexed 101 deg against the source's 27 (docs/metrics.md). That is the
    # paper's method failing, not the drawing: see the next test for method=mcmr.
    mp4 = tmp_path / "anim.mp4"
    assert mp4.is_file() and mp4.stat().st_size > 1000  # imageio-ffmpeg is a test dependency


def _knee_flexion_deg(pos, names, parents, joints):
    """(n, k) angle (deg) between the bone into each knee and the bone out of it, 0 = straight;
    computed here from positions (the knee's only child is its foot)."""
    out = []
    for j in joints:
        child = int(np.flatnonzero(parents == j)[0])
        a, b = pos[:, j] - pos[:, parents[j]], pos[:, child] - pos[:, j]
        cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.stack(out, axis=1)


@pytest.fixture(scope="module")
def mcmr_giant(data_dir, tmp_path_factory):
    """high_five, the project's own method, A at 2.0x (all 116 frames)."""
    return _job(data_dir, tmp_path_factory.mktemp("mcmr") / "job", "method=mcmr",
                "target.scales=[2.0,1.0]")  # fmt: skip


def test_mcmr_giant_stands_on_straight_legs(mcmr_giant, tmp_path):
    """method=mcmr keeps the giant's knees as the source's (no squat): its knee flexion stays
    within a few degrees of the source's on average, and it is drawn twice as tall as the
    source's A relative to B (frame 0: measured 1.98x; DB-WS's squatting giant: 1.53x)."""
    import json

    from PIL import Image

    z = np.load(mcmr_giant / "retargeted.npz")
    names = [str(n) for n in z["joint_names"]]
    parents, character = z["parents"], z["character"]
    knees = [j for j, n in enumerate(names) if n in ("LeftLeg", "RightLeg") and character[j] == 0]
    assert len(knees) == 2
    out = _knee_flexion_deg(z["positions"], names, parents, knees)
    src = _knee_flexion_deg(z["source"], names, parents, knees)
    assert 20 < src.mean() < 35  # the source's knees: about 27 deg on average
    assert abs(out.mean() - src.mean()) < 5.0  # measured 1.7 deg (DB-WS: 73.5)
    assert (out - src).max() < 30.0  # measured 16.3 deg at most (DB-WS: 102.5)
    m = json.loads((mcmr_giant / "metrics.json").read_text())  # the same, as the job reports it
    assert m["knee_flex_mean_deg_c0"] == pytest.approx(out.mean(), abs=1e-6)
    assert m["knee_flex_mean_deg_source_c0"] == pytest.approx(src.mean(), abs=1e-6)
    assert m["knee_flex_change_mean_deg_c0"] < 5.0 and m["knee_flexed30_frac_c0"] == 0.0
    r = mcmr("animate", str(mcmr_giant), "--out", str(tmp_path / "m"), "--step", "20",
             "--no-mp4")  # fmt: skip
    assert r.returncode == 0, r.stderr
    src_img, res_img = _panels(Image.open(tmp_path / "m.gif"), 0)
    grown = (_extent(res_img, GREEN) / _extent(res_img, BLUE)) / (
        _extent(src_img, GREEN) / _extent(src_img, BLUE)
    )
    assert 1.85 < grown < 2.1


def test_animate_grid_of_runs(giant, data_dir, tmp_path):
    from PIL import Image

    other = _job(data_dir, tmp_path / "scmr", "method=scmr", "target.scales=[2.0,1.0]")
    r = mcmr("animate", str(giant), str(other), "--out", str(tmp_path / "g"), "--step", "20",
             "--no-mp4")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert Image.open(tmp_path / "g.gif").n_frames == 6
    assert not (tmp_path / "g.mp4").exists()


def test_animate_rejects_runs_of_different_sequences(giant, data_dir, tmp_path):
    other = _job(data_dir, tmp_path / "hs", "sequence=handshake", "method=scmr",
                 "sequence.stop=40")  # fmt: skip
    r = mcmr("animate", str(giant), str(other), "--out", str(tmp_path / "bad"))
    assert r.returncode == 1 and "not the same sequence" in r.stderr
    assert not (tmp_path / "bad.gif").exists()


def test_export_of_a_run_whose_character_comes_from_asf_amc(data_dir, tmp_path):
    """high_five_asf: A read from CMU's ASF/AMC (21 joints, the thorax kept); the export of A
    reproduces the solver's positions like a BVH-sourced character's."""
    out = _job(data_dir, tmp_path / "job", "sequence=high_five_asf", "sequence.stop=40",
               "solver.morph_steps=3", "method=db_ws", "target.scales=[1.5,1.0]")  # fmt: skip
    r = mcmr("export", str(out))
    assert r.returncode == 0, r.stderr
    z = np.load(out / "retargeted.npz")
    d = read_bvh(out / "export" / "A.bvh")
    rot, tr = local_transforms(d, 0.01)
    pos, _ = forward_kinematics(d.parents, rot, tr)
    names, want = _kept(z, 0)
    assert len(names) == 21 and "Neck" in names
    idx = [list(d.names).index(n) for n in names]
    assert np.abs(pos[:, idx] - want).max() <= 1e-6


def test_export_refuses_a_character_name_that_leaves_the_export_folder(giant, tmp_path):
    """A crafted job directory (character renamed to a path) writes nothing outside export/."""
    import shutil

    job = tmp_path / "crafted" / "job"
    shutil.copytree(giant, job, ignore=shutil.ignore_patterns("export"))
    cfg = (job / "run_config.yaml").read_text()
    assert "name: A\n" in cfg
    (job / "run_config.yaml").write_text(cfg.replace("name: A\n", "name: ../../evil\n", 1))
    r = mcmr("export", str(job))
    assert r.returncode == 1 and "name '../../evil' must be letters" in r.stderr
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.rglob("evil*")) and not (job / "export").exists()
